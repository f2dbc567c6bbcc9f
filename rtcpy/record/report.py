"""`rtcpy report run.mcap -o DIR`: the report.json of a recorded run, with the keys of a live report that a
recording can answer.

One pass over the file's messages in log-time order (a truncated file up to its last complete chunk). Times
`t` are seconds of the recording's clock (the system's loop clock, `--clock virtual` included) since the first
message, so a run recorded from its first cycle counts them as the live report does (from activation, within
one cycle). Only what is needed is decoded: every datum of an `IIS::TimedState` channel (the state history),
and the last datum of every other channel (its last value).

report.json keys (the live report's keys first, where they apply):

    system        the system's name (metadata ``rtcpy``)
    sim_time_s    [s] from the first to the last message
    components    {instance: lifecycle state at the end of the recording} from the ``/rtcpy/changes`` channel
                  (the recorder stops before the system deactivates: ACTIVE where the live report says INACTIVE)
    states        [[t s, state]] the changes (from INITIAL) of the first `IIS::TimedState` channel, as
                  ObstacleMonitor's own `states` key
    from_recording  {file, truncated, clock, world, start_ns, end_ns}
    ports         {INST.PORT: {type, count, rate_hz [1/s over sim_time_s], first_s, last_s, last (the value)}}
    state_history {INST.PORT: [[t s, state]]} every `IIS::TimedState` channel
    active_sets   {instance: active configuration set at the end} (start-up metadata, then the changes)
    changes       [{t, kind, instance, value, was}] every runtime change recorded
    recording     what the recorder counted at the end (queued and dropped per channel), when it closed the file

Not in a recording, so not in this report: events (goal, collision), context statistics, connector counters.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rtcpy_idl import IIS, registry

from .._jsonable import jsonable
from . import schema
from .info import RecordingError, info, read_messages
from .recorder import CHANGES_TOPIC

__all__ = ["MAX_HISTORY", "recorded_report", "write_recorded_report"]

MAX_HISTORY = 100_000  # entries kept per state history and in `changes` (the rest is counted, `*_cut`)
_STATE = "IIS::TimedState"


def _state_name(state_id: int) -> str:
    try:
        return IIS.State(state_id).name
    except ValueError:
        return f"state {state_id}"


class _Port:
    """What the pass keeps of one channel: counts, first and last log time, last message."""

    def __init__(self, type_name: str, encoding: str) -> None:
        self.type_name, self.encoding = type_name, encoding
        self.count = 0
        self.first_ns = self.last_ns = 0
        self.last: bytes = b""
        self.history: list[list[Any]] = []
        self.cut = 0

    def value(self) -> Any:
        """The last datum as JSON data; None when it cannot be decoded (counted as such in the report)."""
        if not self.count:
            return None
        try:
            if self.encoding == "cdr":
                return jsonable(schema.decode(registry.by_name(self.type_name).cls, self.last))
            return json.loads(self.last)
        except Exception as e:  # a bad message costs its value, not the report
            return {"error": f"{type(e).__name__}: {e}"}


def recorded_report(path: Path) -> dict[str, Any]:
    """The report of the run recorded in `path` (module docstring: keys and units)."""
    d = info(path)
    meta = d["metadata"].get("rtcpy", {})
    start = d["start_ns"]
    ports: dict[str, _Port] = {c["topic"]: _Port(c["type"], c["encoding"]) for c in d["channels"]}
    changes: list[dict[str, Any]] = []
    changes_cut = 0
    for _, channel, msg in read_messages(path):
        topic = channel.topic
        data = bytes(msg.data)
        t = round((msg.log_time - start) / 1e9, 9)
        try:
            if topic == CHANGES_TOPIC:
                if len(changes) < MAX_HISTORY:
                    changes.append(_change(t, json.loads(data)))
                else:
                    changes_cut += 1
                continue
            p = ports[topic]
            if not p.count:
                p.first_ns = msg.log_time
            p.count += 1
            p.last_ns, p.last = msg.log_time, data
            if p.type_name == _STATE and p.encoding == "cdr":
                _add_state(p, t, schema.decode(IIS.TimedState, data).id)
        except Exception as e:  # CdrError, a JSON error, a change that is not an object: one line, not a trace
            raise RecordingError(
                f"{path}: the message of {topic} at {t:.3f} s does not decode: {type(e).__name__}: {e}"
            ) from None
    return _assemble(d, meta, ports, changes, changes_cut)


def _change(t: float, change: Any) -> dict[str, Any]:
    """One entry of `changes`: the recorded change with `t` [s since the first message] computed from its log
    time; a ``t`` the message itself carries is not the recording's and does not replace it."""
    if not isinstance(change, dict):
        raise TypeError(f"a change is a JSON object, not {type(change).__name__}")
    return {"t": t, **{k: v for k, v in change.items() if k != "t"}}


def _json_field(text: str, key: str) -> Any:
    """`key` of the JSON object `text` (a metadata value); None when `text` is not one (a hand-made file)."""
    try:
        obj = json.loads(text)
    except ValueError:
        return None
    return obj.get(key) if isinstance(obj, dict) else None


def _add_state(p: _Port, t: float, state_id: int) -> None:
    """A change of state, counted from INITIAL as ObstacleMonitor's own history is (so a first INITIAL is
    no change, and the list is the live report's `states`)."""
    name = _state_name(state_id)
    if (p.history[-1][1] if p.history else _state_name(IIS.State.INITIAL)) == name:
        return
    if len(p.history) < MAX_HISTORY:
        p.history.append([t, name])
    else:
        p.cut += 1


def _assemble(
    d: dict[str, Any], meta: dict[str, str], ports: dict[str, _Port], changes: list[dict[str, Any]], cut: int
) -> dict[str, Any]:
    start, duration = d["start_ns"], d["duration_s"]
    components: dict[str, str] = {}
    active_sets = {
        name: _json_field(text, "active_set") for name, text in d["metadata"].get("configuration", {}).items()
    }
    for c in changes:
        if not isinstance(c.get("instance"), str):
            continue  # not a change the recorder writes (it names an instance): kept in `changes`, nothing more
        if c.get("kind") == "state":
            components[c["instance"]] = c["value"]
        elif c.get("kind") == "active_set":
            active_sets[c["instance"]] = c["value"]
    recorded = {t: p for t, p in ports.items() if t != CHANGES_TOPIC}
    histories = {t: p.history for t, p in recorded.items() if p.type_name == _STATE}
    out: dict[str, Any] = {
        "system": meta.get("system", ""),
        "sim_time_s": duration,
        "components": components,
        "states": next(iter(histories.values()), []),
        "from_recording": {
            "file": d["file"],
            "truncated": d["truncated"],
            "clock": meta.get("clock", ""),
            "world": meta.get("world", ""),
            "start_ns": start,
            "end_ns": d["end_ns"],
        },
        "ports": {
            t: {
                "type": p.type_name,
                "count": p.count,
                "rate_hz": p.count / duration if duration > 0 else 0.0,
                "first_s": round((p.first_ns - start) / 1e9, 9) if p.count else None,
                "last_s": round((p.last_ns - start) / 1e9, 9) if p.count else None,
                "last": p.value(),
            }
            for t, p in recorded.items()
        },
        "state_history": histories,
        "active_sets": active_sets,
        "changes": changes,
    }
    if cut or any(p.cut for p in recorded.values()):
        out["history_cut"] = {"changes": cut, **{t: p.cut for t, p in recorded.items() if p.cut}}
    stats = d["metadata"].get("rtcpy.recording", {}).get("stats")
    if stats:
        try:
            out["recording"] = json.loads(stats)
        except ValueError:
            out["recording"] = {"error": "the recorder's closing statistics are not JSON"}
    return out


def write_recorded_report(path: Path, directory: Path) -> Path:
    """Write `directory`/report.json for the recording `path`; its path."""
    report = recorded_report(path)
    directory.mkdir(parents=True, exist_ok=True)
    out = directory / "report.json"
    out.write_text(json.dumps(jsonable(report), indent=2))
    return out
