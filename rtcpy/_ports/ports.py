"""Typed data ports: `InPort[T]` and `OutPort[T]`, declared at the top of a component class.

    class Urg_to_Obstacles(DataFlowComponent):
        urg = InPort(RTC.TimedLongSeq)
        obstacle = OutPort(RTC.TimedObstacles)

The class attribute is a declaration; each component instance gets its own bound port of the same class
(`self.urg`). A port may have several connectors (fan-out from an OutPort, fan-in to an InPort); unlike
OpenRTM-aist, `is_new()` and `read()` look at *all* connectors of an InPort, oldest datum first, and the
empty-side properties (`empty_policy`, `read_timeout`) are the InPort's: its connectors must agree on them
(a connector that disagrees is refused at connect time, naming both values).

Ports see connectors only through their halves (`connector.py`): an OutPort writes to `OutHalf.write`, an
InPort reads `InHalf.peek/pop`. Observers (`observe`) see every datum once, connected or not.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable, Sequence
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from ..cdr import idl_name
from .connector import Connector, InHalf
from .declared import Declared
from .listeners import Listener, Listeners, Observer
from .profile import ConnectorProfile
from .transports import Transport, transport

if TYPE_CHECKING:
    from .._core.component import DataFlowComponent

T = TypeVar("T")

__all__ = ["MAX_CONNECTORS", "InPort", "OutPort", "PortError", "check_connectable", "connect", "disconnect"]


class PortError(Exception):
    """A port cannot be connected or used as asked."""


class _Port(Declared, Generic[T]):
    direction = ""

    def __init__(self, data_type: type[T]) -> None:
        self.data_type = data_type
        self.name = ""
        self.owner: DataFlowComponent | None = None
        self.connectors: list[Connector] = []
        self.listeners = Listeners()
        self._observers: tuple[Observer, ...] = ()

    def _bound(self) -> None:
        self.connectors = []
        self.listeners = Listeners(self.full_name)
        self._observers = ()

    @property
    def type_name(self) -> str:
        return idl_name(self.data_type)

    def add_listener(self, kind: Listener, callback: Callable[..., Any]) -> None:
        """Call `callback(connector, value)` on `kind` (OpenRTM's addConnectorDataListener /
        addConnectorListener). A failing listener is logged and counted, never reaches the port's user."""
        self.listeners.add(kind, callback)

    def remove_listener(self, kind: Listener, callback: Callable[..., Any]) -> None:
        self.listeners.remove(kind, callback)

    def connector(self, connector_id: str) -> Connector:
        for c in self.connectors:
            if c.id == connector_id:
                return c
        raise KeyError(f"{self.full_name} has no connector {connector_id!r}")

    def _attach(self, c: Connector) -> None:
        self.connectors.append(c)

    def _detach(self, c: Connector) -> None:
        if c in self.connectors:
            self.connectors.remove(c)

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "direction": self.direction,
            "type": self.type_name,
            "connectors": [c.describe() for c in self.connectors],
            "listener_errors": self.listeners.errors,
        }

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.full_name} {self.type_name}>"


class OutPort(_Port[T]):
    """Writes go to every connector at once (fan-out) and to every observer."""

    direction = "out"

    def __init__(self, data_type: type[T]) -> None:
        super().__init__(data_type)
        self.last: T | None = None
        self.writes = 0
        self._writers: tuple[Callable[[Any], None], ...] = ()

    def _bound(self) -> None:
        super()._bound()
        self.last = None
        self.writes = 0
        self._writers = ()

    def write(self, value: T) -> None:
        """Send `value` through every connector. The value must not be mutated afterwards."""
        self.last = value
        self.writes += 1
        if self._observers:
            for obs in self._observers:
                obs(value)
        for w in self._writers:
            w(value)

    def observe(self, callback: Callable[[T], Any]) -> Observer:
        """Call `callback(value)` once for every datum written, connected or not (recorders, print)."""
        obs = Observer(self, callback)
        self._observers = (*self._observers, obs)
        return obs

    def _attach(self, c: Connector) -> None:
        super()._attach(c)
        self._refresh()

    def _detach(self, c: Connector) -> None:
        super()._detach(c)
        self._refresh()

    def _refresh(self) -> None:
        self._writers = tuple(c.out_half.write for c in self.connectors if c.out_half is not None)


class InPort(_Port[T]):
    """Reads the oldest unread datum over all connectors; `read()` on empty follows `empty_policy`."""

    direction = "in"

    def __init__(self, data_type: type[T]) -> None:
        super().__init__(data_type)
        self.last: T | None = None
        self._halves: tuple[InHalf, ...] = ()
        self._waiters: list[asyncio.Future[None]] = []

    def _bound(self) -> None:
        super()._bound()
        self.last = None
        self._halves = ()
        self._waiters = []

    # -- the empty side: the port's, agreed by its connectors -------------------------------------------
    @property
    def empty_policy(self) -> str:
        return self.connectors[0].profile.empty_policy if self.connectors else "readback"

    @property
    def read_timeout(self) -> float:
        return self.connectors[0].profile.read_timeout if self.connectors else 1.0

    def _agrees(self, profile: ConnectorProfile, connectors: Sequence[Any] | None = None) -> None:
        """PortError unless `profile`'s empty side is that of this port's connectors (or of `connectors`)."""
        conns = self.connectors if connectors is None else connectors
        if not conns:
            return
        mine = (conns[0].profile.empty_policy, conns[0].profile.read_timeout)
        theirs = (profile.empty_policy, profile.read_timeout)
        if mine != theirs:
            raise PortError(
                f"{self.full_name}: its connectors read with empty_policy={mine[0]}, read_timeout={mine[1]} s; "
                f"a connector with empty_policy={theirs[0]}, read_timeout={theirs[1]} s would disagree "
                "(an InPort has one empty side: give every connector the same)"
            )

    # -- reading ------------------------------------------------------------------------------------------
    def is_new(self) -> bool:
        """True when some connector holds data not yet read (OpenRTM `isNew`, over all connectors)."""
        return any(len(h) for h in self._halves)

    def _oldest(self) -> InHalf | None:
        halves = self._halves
        if len(halves) == 1:  # the common case, without the comparison loop
            h = halves[0]
            return h if h.peek() is not None else None
        best: InHalf | None = None
        best_seq = 0
        for h in self._halves:
            seq = h.peek()
            if seq is not None and (best is None or seq < best_seq):
                best, best_seq = h, seq
        return best

    def read(self) -> T | None:
        """The oldest unread datum. When there is none: the last datum read under `readback` (the OpenRTM
        default; None before the first), None under `do_nothing`; `block` needs `await next()`."""
        h = self._oldest()
        if h is None:
            for c in self.connectors:
                c.stats.read_empty += 1
                c.fire(Listener.ON_BUFFER_EMPTY, None)
            return self.last if self.empty_policy == "readback" else None
        value: T = h.pop()
        self.last = value
        if self.listeners.active:
            self.listeners.fire(Listener.ON_BUFFER_READ, h.connector, value)
        return value

    def read_newest(self) -> T | None:
        """The newest datum over all connectors; everything older is passed over (counted `superseded`).
        None when nothing is new (nothing is counted as empty: this is a poll)."""
        newest: InHalf | None = None
        newest_seq = -1
        for h in self._halves:
            seq = h.buffer.newest() if h.buffer is not None else None
            if seq is not None and seq > newest_seq:
                newest, newest_seq = h, seq
        if newest is None:
            return None
        for h in self._halves:
            n = len(h) - (1 if h is newest else 0)
            for _ in range(n):
                h.pop_superseded()
        value: T = newest.pop()
        self.last = value
        if self.listeners.active:
            self.listeners.fire(Listener.ON_BUFFER_READ, newest.connector, value)
        return value

    async def next(self, timeout: float | None = None) -> T:
        """Wait for a new datum (OpenRTM's `block` empty policy). `timeout` defaults to the port's
        `dataport.buffer.read.timeout` under `block`, else waits for ever; raises TimeoutError."""
        if timeout is None and self.empty_policy == "block":
            timeout = self.read_timeout
        while not self.is_new():
            fut = asyncio.get_running_loop().create_future()
            self._waiters.append(fut)
            if self.is_new():  # a remote half's ORB thread may have put a datum since the look above, seen
                if fut in self._waiters:  # no waiter and not woken the loop (corba_cdr): take it now
                    self._waiters.remove(fut)
                continue
            try:
                async with asyncio.timeout(timeout):
                    await fut
            except TimeoutError:
                for c in self.connectors:
                    c.fire(Listener.ON_BUFFER_READ_TIMEOUT, None)
                raise TimeoutError(f"{self.full_name}: no data within {timeout} s") from None
            finally:
                if fut in self._waiters:
                    self._waiters.remove(fut)
        value = self.read()
        assert value is not None
        return value

    async def __aiter__(self) -> AsyncIterator[T]:
        while True:
            yield await self.next()

    def observe(self, callback: Callable[[T], Any]) -> Observer:
        """Call `callback(value)` once for every datum this port receives, from any connector."""
        obs = Observer(self, callback)
        self._observers = (*self._observers, obs)
        return obs

    def _received(self, value: Any) -> None:
        """A connector stored `value`: observers see it, waiters of `next()` wake."""
        if self._observers:
            for obs in self._observers:
                obs(value)
        if self._waiters:
            waiters, self._waiters = self._waiters, []
            for f in waiters:
                if not f.done():
                    f.set_result(None)

    def _attach(self, c: Connector) -> None:
        super()._attach(c)
        self._refresh()

    def _detach(self, c: Connector) -> None:
        super()._detach(c)
        self._refresh()

    def _refresh(self) -> None:
        self._halves = tuple(c.in_half for c in self.connectors if c.in_half is not None)


MAX_CONNECTORS = 1000  # per port: every connector of an OutPort costs its writer's cycle


def check_connectable(
    outport: OutPort[Any],
    inport: InPort[Any],
    profile: ConnectorProfile,
    *,
    connector_id: str | None = None,
    out_connectors: Sequence[Any] | None = None,
    in_connectors: Sequence[Any] | None = None,
) -> Transport:
    """Every check `connect` makes, without connecting (`rtcpy check` runs it on the connections of a file
    against those it already checked: `out_connectors` / `in_connectors` stand for the ports' connectors, objects
    with `outport`, `inport`, `id` and `profile`). Raises PortError or PropertyError; returns the transport."""
    if not isinstance(outport, OutPort) or not isinstance(inport, InPort):
        raise PortError(f"a connection goes from an OutPort to an InPort: {outport!r} → {inport!r}")
    if outport.data_type is not inport.data_type:
        raise PortError(
            f"type mismatch: {outport.full_name} is {outport.type_name}, {inport.full_name} is {inport.type_name}"
        )
    t = transport(profile.interface_type)
    if not t.local:
        raise PortError(f"{profile.interface_type} joins ports of different processes; both ports are local here")
    outs = outport.connectors if out_connectors is None else out_connectors
    ins = inport.connectors if in_connectors is None else in_connectors
    for port, conns in ((outport, outs), (inport, ins)):
        if len(conns) >= MAX_CONNECTORS:
            raise PortError(f"{port.full_name} has {len(conns)} connectors: at most {MAX_CONNECTORS}")
    if connector_id is not None:
        for c in (*outs, *ins):
            if c.id == connector_id:
                raise PortError(f"connector id {connector_id!r} is already used by {c.outport.full_name}")
    if not profile.allow_dup_connection:
        for c in outs:
            if c.inport is inport:
                raise PortError(
                    f"PRECONDITION_NOT_MET: {outport.full_name} → {inport.full_name} is already connected "
                    f"(connector {c.id}); give dataport.allow_dup_connection=YES for a second connector"
                )
    inport._agrees(profile, ins)
    if t.check is not None:
        t.check(profile)
    return t


def connect(
    outport: OutPort[Any],
    inport: InPort[Any],
    profile: ConnectorProfile | None = None,
    *,
    connector_id: str | None = None,
    name: str = "",
) -> Connector:
    """Connect two ports of this process (refused as `check_connectable` says: different data types, a second
    connector between the same ports unless `dataport.allow_dup_connection: YES` (OpenRTM:
    PRECONDITION_NOT_MET), an id already used on either port, an empty side that disagrees with the InPort's
    other connectors, more than MAX_CONNECTORS on a port)."""
    profile = profile or ConnectorProfile()
    t = check_connectable(outport, inport, profile, connector_id=connector_id)
    c = Connector(profile, source=outport.full_name, target=inport.full_name, connector_id=connector_id, name=name)
    c.outport, c.inport = outport, inport
    t.build(c, outport, inport)
    outport._attach(c)
    inport._attach(c)
    c.fire(Listener.ON_CONNECT, None)
    return c


def disconnect(connector: Connector) -> None:
    connector.close()
