"""Connectors: what carries data from one OutPort to one InPort, with OpenRTM's connector properties.

`Connector` is the one interface (as httpx's `BaseTransport`): an OutPort calls `write`, an InPort calls
`pop` / `peek`, and `close` ends it. `InProcessConnector` is the first implementation; an inter-process one
(OpenRTM's CORBA CDR `InPortCdr::put`) implements the same four methods, encoding with `rtcpy.cdr` and the
profile's `endian`.

Property names and defaults are OpenRTM's (`dataport.subscription_type`, `dataport.buffer.length`, ...);
short YAML spellings (`subscription: new`, `buffer_length: 1`) are aliases of the same keys.

Nothing is dropped silently: every datum that does not reach a reader is counted in `ConnectorStats`.
"""

from __future__ import annotations

import asyncio
import enum
import itertools
import math
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, fields
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from .._ports.ports import InPort, OutPort

__all__ = [
    "Connector",
    "ConnectorProfile",
    "ConnectorStats",
    "InProcessConnector",
    "Listener",
]


class Listener(enum.Enum):
    """Listener kinds, named as OpenRTM's ConnectorDataListenerType / ConnectorListenerType."""

    ON_BUFFER_WRITE = "on_buffer_write"
    ON_BUFFER_FULL = "on_buffer_full"
    ON_BUFFER_OVERWRITE = "on_buffer_overwrite"
    ON_BUFFER_WRITE_TIMEOUT = "on_buffer_write_timeout"
    ON_RECEIVED = "on_received"
    ON_BUFFER_READ = "on_buffer_read"
    ON_BUFFER_EMPTY = "on_buffer_empty"
    ON_BUFFER_READ_TIMEOUT = "on_buffer_read_timeout"
    ON_CONNECT = "on_connect"
    ON_DISCONNECT = "on_disconnect"


# (OpenRTM property key, attribute, short aliases)
_KEYS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("dataport.dataflow_type", "dataflow_type", ("dataflow_type", "dataflow")),
    ("dataport.interface_type", "interface_type", ("interface_type", "interface")),
    ("dataport.subscription_type", "subscription_type", ("subscription_type", "subscription")),
    ("dataport.publisher.push_rate", "push_rate", ("push_rate",)),
    ("dataport.publisher.push_policy", "push_policy", ("push_policy",)),
    ("dataport.publisher.skip_count", "skip_count", ("skip_count",)),
    ("dataport.buffer.length", "buffer_length", ("buffer_length",)),
    ("dataport.buffer.write.full_policy", "full_policy", ("full_policy", "write_full_policy")),
    ("dataport.buffer.write.timeout", "write_timeout", ("write_timeout",)),
    ("dataport.buffer.read.empty_policy", "empty_policy", ("empty_policy", "read_empty_policy")),
    ("dataport.buffer.read.timeout", "read_timeout", ("read_timeout",)),
    ("dataport.serializer.cdr.endian", "endian", ("endian",)),
)
_BY_NAME: dict[str, str] = {}
for _long, _attr, _aliases in _KEYS:
    _BY_NAME[_long] = _attr
    for _a in _aliases:
        _BY_NAME[_a] = _attr

_CHOICES: dict[str, tuple[str, ...]] = {
    "dataflow_type": ("push", "pull"),
    "interface_type": ("in_process", "corba_cdr", "direct"),
    "subscription_type": ("flush", "new", "periodic"),
    "push_policy": ("all", "fifo", "skip", "new"),
    "full_policy": ("overwrite", "do_nothing", "block"),
    "empty_policy": ("readback", "do_nothing", "block"),
    "endian": ("little", "big"),
}


@dataclass(frozen=True)
class ConnectorProfile:
    """Connector properties (OpenRTM defaults). Build from a property mapping with `from_properties`."""

    dataflow_type: Literal["push", "pull"] = "push"
    interface_type: str = "in_process"
    subscription_type: Literal["flush", "new", "periodic"] = "flush"
    push_rate: float = 100.0  # [Hz], periodic subscription
    push_policy: Literal["all", "fifo", "skip", "new"] = "new"
    skip_count: int = 0
    buffer_length: int = 8
    full_policy: Literal["overwrite", "do_nothing", "block"] = "overwrite"
    write_timeout: float = 1.0  # [s]
    empty_policy: Literal["readback", "do_nothing", "block"] = "readback"
    read_timeout: float = 1.0  # [s]
    endian: Literal["little", "big"] = "little"

    @staticmethod
    def known_keys() -> list[str]:
        return [k for k, _, _ in _KEYS] + sorted({a for _, _, al in _KEYS for a in al})

    @classmethod
    def from_properties(cls, props: Mapping[str, Any]) -> ConnectorProfile:
        """Validate OpenRTM-named or short properties; raise ValueError naming the bad key or value."""
        values: dict[str, Any] = {}
        for key, raw in props.items():
            attr = _BY_NAME.get(key)
            if attr is None:
                raise ValueError(
                    f"unknown connector property {key!r}; known: {', '.join(k for k, _, _ in _KEYS)} "
                    f"(or short: {', '.join(sorted({a for _, _, al in _KEYS for a in al}))})"
                )
            values[attr] = _convert(attr, key, raw)
        profile = cls(**values)
        if profile.buffer_length < 1:
            raise ValueError(f"dataport.buffer.length must be ≥ 1, not {profile.buffer_length}")
        if profile.push_rate <= 0:
            raise ValueError(f"dataport.publisher.push_rate must be > 0, not {profile.push_rate}")
        if profile.interface_type not in ("in_process", "direct"):
            raise ValueError(
                f"dataport.interface_type {profile.interface_type!r} is not available yet; "
                "in-process connectors only (corba_cdr comes with the CORBA transport)"
            )
        return profile

    def properties(self) -> dict[str, Any]:
        """The profile as OpenRTM property names."""
        d = asdict(self)
        return {long: d[attr] for long, attr, _ in _KEYS}


def _convert(attr: str, key: str, raw: Any) -> Any:
    ftype = {f.name: f.type for f in fields(ConnectorProfile)}[attr]
    text = str(raw).strip()
    if attr in _CHOICES:
        value = text.lower()
        if attr == "endian":
            value = value.split(",")[0].strip()  # OpenRTM writes "little,big": the first is used
        if value not in _CHOICES[attr]:
            raise ValueError(f"{key}: {raw!r} is not one of {', '.join(_CHOICES[attr])}")
        return value
    try:
        if ftype == "int":
            return int(text)
        if ftype == "float":
            value_f = float(text)
            if not math.isfinite(value_f):
                raise ValueError
            return value_f
    except ValueError:
        raise ValueError(f"{key}: {raw!r} is not a {'whole number' if ftype == 'int' else 'number'}") from None
    return text


@dataclass
class ConnectorStats:
    """Counters of one connector. written = delivered + skipped + dropped + timeouts + pending;
    delivered = read + overwritten + buffered."""

    written: int = 0
    delivered: int = 0
    read: int = 0
    overwritten: int = 0  # buffer full, full_policy overwrite: the oldest was lost
    dropped: int = 0  # buffer full, full_policy do_nothing: the new one was lost
    timeouts: int = 0  # buffer full, full_policy block: waited write_timeout and lost it
    skipped: int = 0  # publisher policy (new / skip / periodic new) passed it over
    read_empty: int = 0  # read() found the buffer empty

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


_arrival = itertools.count()  # global arrival order, so fan-in reads stay in time order


class Connector(ABC):
    """One OutPort → InPort link. Implementations decide how data travel; ports see only this API."""

    def __init__(self, name: str, outport: OutPort[Any], inport: InPort[Any], profile: ConnectorProfile):
        self.name = name
        self.outport = outport
        self.inport = inport
        self.profile = profile
        self.stats = ConnectorStats()

    @abstractmethod
    def write(self, value: Any) -> None:
        """Called by the OutPort for every datum written."""

    @abstractmethod
    def peek(self) -> int | None:
        """Arrival number of the oldest unread datum, or None when the buffer is empty."""

    @abstractmethod
    def pop(self) -> Any:
        """Remove and return the oldest unread datum (only after `peek` said there is one)."""

    @abstractmethod
    def buffered(self) -> int:
        """How many data wait to be read."""

    @abstractmethod
    def discard(self) -> int:
        """Mark every buffered datum read without returning it; return how many."""

    @abstractmethod
    def close(self) -> None:
        """Stop delivering; pending data are counted as dropped."""

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "from": self.outport.full_name,
            "to": self.inport.full_name,
            "properties": self.profile.properties(),
            "buffered": self.buffered(),
            "stats": self.stats.as_dict(),
        }

    def _fire(self, kind: Listener, value: Any = None) -> None:
        self.outport._fire(kind, self, value)
        self.inport._fire(kind, self, value)


class InProcessConnector(Connector):
    """Data stay Python objects (no copy, no encoding): a writer must not mutate a datum after writing it.

    The InPort-side buffer (`buffer_length`, `full_policy`) receives data through the publisher chosen by
    `subscription_type`: flush (at once, in `write`), new (the newest, on the next loop iteration; older
    ones not yet sent are skipped) or periodic (a task at `push_rate` that sends by `push_policy`).
    """

    def __init__(self, name: str, outport: OutPort[Any], inport: InPort[Any], profile: ConnectorProfile):
        super().__init__(name, outport, inport, profile)
        self._buffer: deque[tuple[int, Any]] = deque()
        self._pending: deque[Any] = deque()  # publisher side (new / periodic)
        self._blocked: deque[tuple[float, Any]] = deque()  # waiting for room (full_policy block)
        self._scheduled = False
        self._task: asyncio.Task[None] | None = None
        self._room: asyncio.Event | None = None
        self._skip_counter = 0
        self._closed = False
        # Chosen once, so the flush hot path has no branch on the subscription type.
        self.write = self._write_flush if profile.subscription_type == "flush" else self._write_queued  # type: ignore[method-assign]

    # -- publisher side ---------------------------------------------------------------------------------
    def write(self, value: Any) -> None:  # replaced per instance in __init__
        raise NotImplementedError

    def _write_flush(self, value: Any) -> None:
        self.stats.written += 1
        self._deliver(value)

    def _write_queued(self, value: Any) -> None:
        if self._closed:
            return
        self.stats.written += 1
        if self.profile.subscription_type == "new":
            if self._pending:
                self.stats.skipped += len(self._pending)
                self._pending.clear()
            self._pending.append(value)
            if not self._scheduled:
                self._scheduled = True
                asyncio.get_running_loop().call_soon(self._publish_new)
            return
        # periodic: a publisher-side buffer as long as the connector's buffer
        if len(self._pending) >= self.profile.buffer_length:
            self._pending.popleft()
            self.stats.skipped += 1
        self._pending.append(value)
        if self._task is None:
            self._task = asyncio.get_running_loop().create_task(self._publish_periodic())

    def _publish_new(self) -> None:
        self._scheduled = False
        if self._pending and not self._closed:
            self._deliver(self._pending.popleft())

    async def _publish_periodic(self) -> None:
        loop = asyncio.get_running_loop()
        period = 1.0 / self.profile.push_rate
        next_t = loop.time()
        policy = self.profile.push_policy
        while not self._closed:
            next_t += period
            await asyncio.sleep(max(0.0, next_t - loop.time()))
            if not self._pending:
                continue
            if policy == "all":
                while self._pending:
                    self._deliver(self._pending.popleft())
            elif policy == "fifo":
                self._deliver(self._pending.popleft())
            elif policy == "new":
                self.stats.skipped += len(self._pending) - 1
                newest = self._pending.pop()
                self._pending.clear()
                self._deliver(newest)
            else:  # skip: send one, then pass over skip_count
                while self._pending:
                    value = self._pending.popleft()
                    if self._skip_counter == 0:
                        self._deliver(value)
                    else:
                        self.stats.skipped += 1
                    self._skip_counter = (self._skip_counter + 1) % (self.profile.skip_count + 1)

    # -- buffer -------------------------------------------------------------------------------------------
    def _deliver(self, value: Any) -> None:
        if self._closed:
            self.stats.dropped += 1
            return
        buf = self._buffer
        if len(buf) >= self.profile.buffer_length:
            policy = self.profile.full_policy
            self._fire(Listener.ON_BUFFER_FULL, value)
            if policy == "overwrite":
                buf.popleft()
                self.stats.overwritten += 1
                self._fire(Listener.ON_BUFFER_OVERWRITE, value)
            elif policy == "do_nothing":
                self.stats.dropped += 1
                return
            else:
                self._block(value)
                return
        buf.append((next(_arrival), value))
        self.stats.delivered += 1
        if self.outport._listeners or self.inport._listeners:
            self._fire(Listener.ON_BUFFER_WRITE, value)
            self._fire(Listener.ON_RECEIVED, value)
        self.inport._notify()

    def _block(self, value: Any) -> None:
        loop = asyncio.get_running_loop()
        self._blocked.append((loop.time() + self.profile.write_timeout, value))
        if self._room is None:
            self._room = asyncio.Event()
            self._drain_task = loop.create_task(self._drain_blocked())

    async def _drain_blocked(self) -> None:
        assert self._room is not None
        loop = asyncio.get_running_loop()
        while self._blocked and not self._closed:
            deadline, value = self._blocked[0]
            if len(self._buffer) < self.profile.buffer_length:
                self._blocked.popleft()
                self._deliver(value)
                continue
            self._room.clear()
            try:
                await asyncio.wait_for(self._room.wait(), max(0.0, deadline - loop.time()))
            except TimeoutError:
                self._blocked.popleft()
                self.stats.timeouts += 1
                self._fire(Listener.ON_BUFFER_WRITE_TIMEOUT, value)
        self._room = None

    # -- reader side ----------------------------------------------------------------------------------
    def peek(self) -> int | None:
        return self._buffer[0][0] if self._buffer else None

    def pop(self) -> Any:
        value = self._buffer.popleft()[1]
        self.stats.read += 1
        if self._room is not None:
            self._room.set()
        return value

    def buffered(self) -> int:
        return len(self._buffer)

    def discard(self) -> int:
        n = len(self._buffer)
        self._buffer.clear()
        self.stats.read += n
        if self._room is not None:
            self._room.set()
        return n

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self.stats.dropped += len(self._pending) + len(self._blocked)
        self._pending.clear()
        self._blocked.clear()
        if self._task is not None:
            self._task.cancel()
        if self._room is not None:
            self._room.set()


ConnectorFactory = Callable[[str, "OutPort[Any]", "InPort[Any]", ConnectorProfile], Connector]
#: interface_type → implementation; a CORBA transport registers "corba_cdr" here.
TRANSPORTS: dict[str, ConnectorFactory] = {"in_process": InProcessConnector, "direct": InProcessConnector}
