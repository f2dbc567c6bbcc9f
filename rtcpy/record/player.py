"""`rtcpy play run.mcap --into FILE [--ports INST.PORT ...] [--rate N] [--clock virtual]`: recorded OutPorts
feed a system in place of their writers, as `ros2 bag play` feeds a graph.

Every recorded channel whose topic is an OutPort of the system (or those `--ports` names) is *replayed*: the
instance that owns it leaves its execution context (it stays INACTIVE and writes nothing; a service it provides
still answers what it can unactivated), and a stand-in component ``OWNER_replay`` takes its place in the
context's execution order. In each cycle the stand-in writes into the owner's OutPorts the recorded data that
are due, so readers see each datum at the same point of the same cycle as in the recording; the system's
connectors take it on as if the owner had written it. Other OutPorts of a replaced owner are replayed too when
the file has them (otherwise they stay silent, said once at start).

Timing: a datum recorded at log time ``log_i`` is due in the first cycle at loop time
``≥ base + (log_i - log_0) / rate - 1 µs``. Replay is aligned to the first message, as ``ros2 bag play`` is:
``base`` = the loop time of the stand-in's first cycle, so the first datum comes at once whatever clock the
file was timed on (`rtcpy record` stamps CLOCK_MONOTONIC: log times of hours). One exception keeps the
recorded instants: a file recorded on the virtual clock (metadata ``rtcpy.clock`` = ``virtual``: `rtcpy run
--clock virtual --record`, which starts with the run) replayed at rate 1 on the virtual clock, whose first
datum lies from 0 to `KEEP_WITHIN` s after the first cycle: then ``base = log_0``, each datum comes in the
very cycle it was written in, replay is deterministic, and a system fed every input of a component reproduces
that component's outputs datum by datum. The file is read in the stand-in's cycle, one batch of `BATCH`
messages at a time (a thread's wake-up would let the virtual clock jump past a deadline).

What was replayed is said: where the first datum lands (and by how much the recording was shifted), and at the
end, or when the run stops first (``--duration``, a signal), the data written per port, the undecodable ones
and those not replayed.

Refused: a channel whose schema is not a registered rtcpy type or not the port's type, a port of the file
that is an InPort of the system; a message that does not decode is counted and skipped, never written.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import rtcpy_idl  # noqa: F401  (registers every IDL type)
from rtcpy_idl import registry

from .._core.component import DataFlowComponent
from .._ports.ports import OutPort
from .._system.build import System
from . import schema
from .info import RecordingError, info, read_messages, topic_list

__all__ = ["Player", "PlayerError"]

log = logging.getLogger("rtcpy.play")

BATCH = 256  # messages read at a time
EARLY = 1e-6  # [s] a datum is written this much before the instant it was recorded at
KEEP_WITHIN = 10.0  # [s of the loop] a virtual-clock file whose first datum is this close keeps its instants


class PlayerError(Exception):
    """A recording that cannot feed this system (the message says why)."""


class Player:
    """Replay `path` into `system` (module docstring). Call `prepare()` before `system.start()`, then
    `await run()`."""

    def __init__(
        self, system: System, path: Path, ports: list[str] | None = None, *, rate: float = 1.0, virtual: bool = False
    ) -> None:
        if not (rate > 0 and rate < 1e6):
            raise PlayerError(f"--rate is a speed factor (N times the recorded speed) > 0 and < 1e6, got {rate}")
        self.system, self.path, self.rate, self.virtual = system, Path(path), rate, virtual
        try:
            self.summary = info(self.path)
        except OSError as e:
            raise PlayerError(f"cannot read {self.path}: {e.strerror}") from None
        except RecordingError as e:
            raise PlayerError(str(e)) from None
        self.topics = self._replayed(ports)
        self.written = dict.fromkeys(self.topics, 0)
        self.undecodable = 0
        self._owner_of = {t: self.system.port(t).owner.instance_name for t in self.topics}
        self.owners = sorted(set(self._owner_of.values()))
        self._pending: dict[str, deque[tuple[float, str, bytes]]] = {o: deque() for o in self.owners}
        self._it = self._messages()
        self.total = sum(c["count"] for c in self.summary["channels"] if c["topic"] in self.topics)
        self.recorded_clock = str(self.summary["metadata"].get("rtcpy", {}).get("clock", ""))
        self._first: int | None = None
        self._base = 0.0
        self._aligned = False
        self.shift_s: float | None = None  # [s] loop time minus log time of every replayed datum, once known
        self._last_due: float | None = None
        self._exhausted = False
        self.finished = asyncio.Event()
        self._said_stop = False

    def _replayed(self, ports: list[str] | None) -> dict[str, type]:
        recorded = {c["topic"]: c["type"] for c in self.summary["channels"] if c["encoding"] == "cdr"}
        wanted = ports if ports else list(recorded)
        topics: dict[str, type] = {}
        for ref in wanted:
            if ref not in recorded:
                if ports:
                    raise PlayerError(f"{self.path} has no channel {ref}; channels: {topic_list(list(recorded))}")
                continue
            try:
                port = self.system.port(ref)
            except KeyError:
                if ports:
                    raise PlayerError(f"{ref} is not a port of {self.system.name}") from None
                continue  # recorded from another system: not ours to feed
            if not isinstance(port, OutPort):
                raise PlayerError(f"{ref} is not an OutPort of {self.system.name}: only an OutPort can be replayed")
            try:
                cls = registry.by_name(recorded[ref]).cls
            except KeyError as e:
                raise PlayerError(f"{ref}: {e.args[0]}") from None
            if cls is not port.data_type:
                raise PlayerError(f"{ref} was recorded as {recorded[ref]}; the system's port is {port.type_name}")
            topics[ref] = cls
        if not topics:
            channels = topic_list(list(recorded))
            raise PlayerError(f"nothing of {self.path} feeds {self.system.name} (channels: {channels})")
        return topics

    def prepare(self) -> None:
        """Put a stand-in in each owner's place (module docstring); call before `system.start()`."""
        self._aligned = self.virtual and self.rate == 1.0 and self.recorded_clock == "virtual"
        for name in self.owners:
            owner = self.system.components[name]
            ec = owner.ec
            if ec is None:
                raise PlayerError(f"{name} has no execution context")
            stand_in = Replay(f"{name}_replay", base_dir=owner.base_dir)
            stand_in.feed = (self, name)
            i = ec.components.index(owner)
            ec.remove_component(owner)
            ec.add_component(stand_in)
            ec.components.remove(stand_in)
            ec.components.insert(i, stand_in)
            self.system.components[stand_in.instance_name] = stand_in
            self.system.activation_order = [
                stand_in.instance_name if n == name else n for n in self.system.activation_order
            ]
            silent = [
                p.full_name for p in owner.ports.values() if isinstance(p, OutPort) and p.full_name not in self.topics
            ]
            if silent:
                log.warning("%s is replaced by the recording; its ports %s stay silent", name, ", ".join(silent))
        log.info("replaying %s into %s (%s replaced)", ", ".join(self.topics), self.system.name, ", ".join(self.owners))

    def _messages(self) -> Iterator[tuple[int, str, bytes]]:
        for _, ch, msg in read_messages(self.path, list(self.topics)):
            yield msg.log_time, ch.topic, bytes(msg.data)

    def _fill(self, until: float) -> None:
        """Read the file on until a message is due after `until` [s of the loop] or the file ends."""
        while not self._exhausted and (self._last_due is None or self._last_due <= until):
            for n, (log_ns, topic, data) in enumerate(self._it, 1):
                if self._first is None:
                    self._first = self._start(log_ns, until)
                due = self._base + (log_ns - self._first) / 1e9 / self.rate - EARLY
                self._pending[self._owner_of[topic]].append((due, topic, data))
                self._last_due = due
                if n >= BATCH or due > until:
                    break
            else:
                self._exhausted = True

    def _start(self, log_ns: int, now: float) -> int:
        """Place the first datum (module docstring, Timing) and say where it lands; its log time [ns]."""
        log0 = log_ns / 1e9
        keep = self._aligned and 0.0 <= log0 - now <= KEEP_WITHIN
        self._base = log0 if keep else now
        self.shift_s = self._base - log0
        how = "at its recorded instant" if keep else "at once (the replay is aligned to the first message)"
        clock = self.recorded_clock or "unknown"
        log.info(
            "replay starts: the first datum (log time %.3f s, clock %s) comes %s, at loop time %.3f s "
            "(every datum shifted by %.3f s; %g times the recorded speed)",
            *(log0, clock, how, self._base, self.shift_s, self.rate),
        )
        return log_ns

    def counts_text(self) -> str:
        """What was replayed so far: written per port, undecodable, the rest of the recording not replayed."""
        written = sum(self.written.values())
        left = max(0, self.total - written - self.undecodable)
        ports = ", ".join(f"{t} {n}" for t, n in self.written.items())
        return f"{written} of {self.total} data written ({ports}), {self.undecodable} undecodable, {left} not replayed"

    def stopped(self) -> None:
        """The run stops (a stand-in is deactivated): say what was replayed when the recording is not done."""
        if self.finished.is_set() or self._said_stop:
            return
        self._said_stop = True
        pending = [q[0][0] for q in self._pending.values() if q]
        nxt = f"; the next datum was due at loop time {min(pending):.3f} s" if pending else ""
        log.warning("replay stopped before the end of the recording: %s%s", self.counts_text(), nxt)

    def due(self, owner: str, now: float) -> list[tuple[str, Any]]:
        """The (port, value) pairs of `owner` due at loop time `now`, decoded, in recorded order."""
        self._fill(now)
        q = self._pending[owner]
        out = []
        while q and q[0][0] <= now:
            _, topic, data = q.popleft()
            try:
                out.append((topic, schema.decode(self.topics[topic], data)))
            except ValueError as e:
                if not self.undecodable:
                    log.warning("play %s: a message does not decode (%s); skipped (counted)", topic, e)
                self.undecodable += 1
                continue
            self.written[topic] += 1
        if self._exhausted and not any(self._pending.values()) and not self.finished.is_set():
            log.info("replay done: %s", self.counts_text())
            self.finished.set()
        return out

    async def run(self) -> dict[str, Any]:
        """Wait until every recorded datum was written; the counts written per port."""
        await self.finished.wait()
        return {"written": dict(self.written), "undecodable": self.undecodable}


class Replay(DataFlowComponent):
    """The stand-in of an instance whose OutPorts a recording replays (`rtcpy play`): in each cycle it writes
    the data that are due into those OutPorts."""

    feed: tuple[Player, str] | None = None

    def on_deactivated(self, ec_id: int) -> None:
        if self.feed is not None:
            self.feed[0].stopped()

    def on_execute(self, ec_id: int) -> None:
        if self.feed is None:
            return
        player, owner = self.feed
        for topic, value in player.due(owner, asyncio.get_running_loop().time()):
            player.system.port(topic).write(value)
