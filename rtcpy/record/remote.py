"""`rtcpy record -o run.mcap [INST.PORT ...]`: record a system that runs in another process, through its
control socket (the same service as `rtcpy run --record`, reached by the `observe` stream).

One thread per port reads its stream (JSON lines: the socket's encoding) and rebuilds each datum as its IDL
type (`schema.from_jsonable`, exact for every type: floats travel as their shortest repr; a NaN comes back as the
canonical NaN, without its payload bits) to write its CDR.
The socket drops data a slow reader cannot take (counted by the stream's sequence numbers: `dropped_upstream`).

Log time is this process's CLOCK_MONOTONIC in ns, the clock a real-time system's loop reads, so the two agree
to within the socket's latency; a system under the virtual clock is better recorded in process
(`rtcpy run --clock virtual --record`), whose log time is the virtual clock itself.
"""

from __future__ import annotations

import logging
import re
import threading
import time
from pathlib import Path
from typing import Any

import rtcpy_idl  # noqa: F401  (registers every IDL type)
from rtcpy_idl import registry

from .._front.client import ControlError, request, stream
from . import schema
from .changes import changes_between, snapshot_entry, start_metadata
from .recorder import ChannelStats, McapSink, RecorderError

__all__ = ["record_remote"]

log = logging.getLogger("rtcpy.record")


def _outports(sock: Path, wanted: list[str] | None) -> dict[str, type]:
    """{INST.PORT: IDL class} of the OutPorts to record (all when `wanted` is empty), from `ls` and `cat`."""
    found: dict[str, type] = {}
    ports: dict[str, str] = {}
    for row in request(sock, {"verb": "ls"}):
        prof = request(sock, {"verb": "cat", "instance": row["instance"]})
        for p in prof["ports"]:
            ports[f"{row['instance']}.{p['name']}"] = p["direction"] + " " + p["type"]
    for ref, what in ports.items():
        direction, _, type_name = what.partition(" ")
        if wanted and ref not in wanted:
            continue
        if direction != "out":
            if wanted:
                raise RecorderError(f"{ref} is not an OutPort: a recording has one channel per OutPort")
            continue
        try:
            found[ref] = registry.by_name(type_name).cls
        except KeyError as e:
            raise RecorderError(f"{ref}: {e.args[0]}") from None
    missing = [w for w in wanted or [] if w not in ports]
    if missing:
        raise RecorderError(f"no port {', '.join(missing)}; ports: {', '.join(ports)}")
    return found


def _snapshot(sock: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """({instance: snapshot entry} (`changes.snapshot_entry`), {instance: its `cat`}) through the socket."""
    snap, profiles = {}, {}
    for row in request(sock, {"verb": "ls"}):
        prof = profiles[row["instance"]] = request(sock, {"verb": "cat", "instance": row["instance"]})
        snap[row["instance"]] = snapshot_entry(row, prof.get("config"), prof)
    return snap, profiles


def _start_metadata(sock: Path, snap: dict[str, Any], profiles: dict[str, Any]) -> dict[str, dict[str, str]]:
    """The start-up metadata of `rtcpy run --record` (`changes.start_metadata`), from the socket's answers."""
    ping = request(sock, {"verb": "ping"})
    try:  # the system's own text, as it loaded it (a system of an older rtcpy has no `source` verb)
        source = request(sock, {"verb": "source"})
    except ControlError as e:
        source = {"file": ping.get("file"), "text": None, "error": f"the system did not give its text: {e}"}
    return start_metadata(
        system=str(ping.get("system", "")),
        file=str(source.get("file") or ""),
        text=source.get("text") if isinstance(source.get("text"), str) else None,
        text_error=str(source.get("error") or "") or None,
        clock="real (recorded through the control socket)",
        worlds=[str(p["config"]["world"]) for p in profiles.values() if "world" in (p.get("config") or {})],
        configuration={n: {"active_set": s["active_set"], "values": s.get("config")} for n, s in snap.items()},
        log_time="ns of CLOCK_MONOTONIC of the recording host",
    )


# how the control socket says that the system stops (`control.py`), and that its connection was lost without
# that (`client.stream`: the system's process ended without a word, SIGKILL say, or it closed the socket)
_SYSTEM_STOPS = re.compile(r"^system \S+ stopped$|: system \S+ is stopping$")
_CONNECTION_LOST = re.compile(r"closed the connection")


class _Ends:
    """How the streams ended: `stopped` (some stream had the system's stop message), `lost` (a stream's
    connection ended without it)."""

    def __init__(self) -> None:
        self.stopped = self.lost = 0


class _Gate:
    """Shut once before the sink closes: a stream thread puts only while it is open, under its lock, so no datum
    is queued (and counted) after the close began (they were counted as recorded, never written)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.open = True

    def shut(self) -> None:
        with self.lock:
            self.open = False


def _reader(
    sock: Path, sink: McapSink, ch: ChannelStats, cls: type, errors: list[str], gate: _Gate, ends: _Ends
) -> None:
    last = [0]

    def on_data(seq: int, data: Any) -> None:
        if not gate.open:
            return
        if last[0] and seq > last[0] + 1:
            ch.dropped_queue += seq - last[0] - 1  # the socket dropped them: this reader was slow
        last[0] = seq
        log_ns = time.monotonic_ns()
        try:
            value = schema.from_jsonable(cls, data)
            payload = schema.encode(value)
        except (ValueError, TypeError):
            ch.dropped_encode += 1
            return
        with gate.lock:
            if gate.open:
                sink.put(ch, log_ns, schema.publish_time_ns(value, log_ns), payload)

    try:
        stream(sock, {"verb": "observe", "port": ch.topic}, on_data)
    except (ControlError, OSError) as e:  # refused (the socket's stream slots are taken), or broken
        why = str(e) or type(e).__name__
        if _SYSTEM_STOPS.search(why):  # the system stops: the normal end of a recording
            ends.stopped += 1
            log.info("stream ended: %s: %s", ch.topic, why)
            return
        if _CONNECTION_LOST.search(why):  # the system stopped or vanished: `record_remote` tells which
            ends.lost += 1
            log.info("stream ended: %s: %s", ch.topic, why)
            return
        ch.failed = why
        errors.append(f"{ch.topic}: {why}")
        log.warning("record %s: no data stream: %s; this channel stays empty (rtcpy record will exit 1)", ch.topic, why)


def _vanished(sock: Path, ends: _Ends, error: BaseException | None) -> str | None:
    """None when the system stopped as it says it does (its stop message on a stream, or a refusal that says
    it stops); else why it is taken to have vanished: its connections ended without that and it does not
    answer a `ping` (killed, SIGKILL say)."""
    if ends.stopped or (error is not None and _SYSTEM_STOPS.search(str(error))):
        return None
    try:
        request(sock, {"verb": "ping"})
    except (ControlError, OSError) as e:
        if _SYSTEM_STOPS.search(str(e)):
            return None
        return f"the system vanished: its connection was lost without its stop message (killed?): {e}"
    return None


def record_remote(
    sock: Path, path: Path, ports: list[str] | None, *, duration: float | None = None, poll_interval: float = 0.5
) -> dict[str, Any]:
    """Record until Ctrl-C (KeyboardInterrupt), `duration` seconds, or the system stops; close the file."""
    if Path(path).exists():  # said before asking the system anything; the exclusive open is the guard
        raise RecorderError(f"{path} exists: a recording never overwrites a file (remove it first)")
    wanted = _outports(sock, ports)
    sink = McapSink(path)
    for ref, cls in wanted.items():
        sink.channel(ref, cls)
    snap, profiles = _snapshot(sock)
    sink.begin(_start_metadata(sock, snap, profiles))
    errors: list[str] = []
    gate = _Gate()
    ends = _Ends()
    threads = [
        threading.Thread(
            target=_reader, args=(sock, sink, ch, wanted[t], errors, gate, ends), daemon=True, name=f"record {t}"
        )
        for t, ch in sink.channels.items()
    ]
    for t in threads:
        t.start()
    t_end = time.monotonic() + duration if duration is not None else None
    vanished: str | None = None
    try:
        while t_end is None or time.monotonic() < t_end:
            if sink.failure.wait(poll_interval):
                break  # the writer died or the file failed: said by the close below, exit 1
            try:
                now, _ = _snapshot(sock)
            except (ControlError, OSError) as e:
                settle = time.monotonic() + 1.0  # a stream may be reading the stop message still: 1 s in all
                for t in threads:
                    t.join(max(0.0, settle - time.monotonic()))
                vanished = _vanished(sock, ends, e)
                break  # the system stopped, or vanished
            for change in changes_between(snap, now):
                sink.change(time.monotonic_ns(), change)
            if threads and not any(t.is_alive() for t in threads):
                break
        if vanished is None and threads and not any(t.is_alive() for t in threads) and not ends.stopped:
            vanished = _vanished(sock, ends, None)
    except KeyboardInterrupt:  # Ctrl-C: the way to end a recording; the file is closed below
        pass
    finally:
        gate.shut()
        stats = sink.close()
    if vanished is not None:  # never a normal end: the recording stops where the system did, unannounced
        n = sum(c["queued"] for c in stats["channels"].values())
        raise RecorderError(f"{vanished}; {path} holds the {n} data recorded until then ({stats['dropped']} dropped)")
    failed = [t for t, c in stats["channels"].items() if c["failed"] is not None]
    if failed:  # never silent: the file is closed and holds the others, but the recording is not what was asked
        named = ", ".join(failed[:5]) + (f" and {len(failed) - 5} more" if len(failed) > 5 else "")
        raise RecorderError(
            f"{len(failed)} of {len(stats['channels'])} channels got no data stream ({named}: "
            f"{stats['channels'][failed[0]]['failed']}); "
            f"{path} holds the others (its closing record counts each as failed)"
        )
    return stats
