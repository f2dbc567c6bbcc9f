"""Typed data ports: `InPort[T]` and `OutPort[T]`, declared at the top of a component class.

    class Urg_to_Obstacles(DataFlowComponent):
        urg = InPort(RTC.TimedLongSeq)
        obstacle = OutPort(RTC.TimedObstacles)

The class attribute is a declaration; each component instance gets its own bound port of the same class
(`self.urg`). A port may have several connectors (fan-out from an OutPort, fan-in to an InPort); unlike
OpenRTM-aist, `is_new()` and `read()` look at *all* connectors of an InPort, oldest datum first.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator, Callable
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from .._ports.connector import TRANSPORTS, Connector, ConnectorProfile, Listener
from .._ports.declared import Declared
from ..cdr import idl_name

if TYPE_CHECKING:
    from .._core.component import DataFlowComponent

T = TypeVar("T")

__all__ = ["InPort", "OutPort", "PortError", "connect"]


class PortError(Exception):
    """A port cannot be connected or used as asked."""


class _Port(Declared, Generic[T]):
    direction = ""

    def __init__(self, data_type: type[T]) -> None:
        self.data_type = data_type
        self.name = ""
        self.owner: DataFlowComponent | None = None
        self.connectors: list[Connector] = []
        self._listeners: dict[Listener, list[Callable[..., Any]]] = {}

    def _bound(self) -> None:
        self.connectors = []
        self._listeners = {}

    # -- common -----------------------------------------------------------------------------------------
    @property
    def type_name(self) -> str:
        return idl_name(self.data_type)

    def add_listener(self, kind: Listener, callback: Callable[..., Any]) -> None:
        """Call `callback(connector, value)` on `kind` (OpenRTM's addConnectorDataListener)."""
        self._listeners.setdefault(kind, []).append(callback)

    def _fire(self, kind: Listener, connector: Connector, value: Any) -> None:
        for cb in self._listeners.get(kind, ()):
            cb(connector, value)

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "direction": self.direction,
            "type": self.type_name,
            "connectors": [c.describe() for c in self.connectors],
        }

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.full_name} {self.type_name}>"


class OutPort(_Port[T]):
    """Writes go to every connector at once (fan-out)."""

    direction = "out"

    def __init__(self, data_type: type[T]) -> None:
        super().__init__(data_type)
        self.last: T | None = None
        self.writes = 0

    def _bound(self) -> None:
        super()._bound()
        self.last = None
        self.writes = 0

    def write(self, value: T) -> None:
        """Send `value` through every connector. The value must not be mutated afterwards."""
        self.last = value
        self.writes += 1
        for c in self.connectors:
            c.write(value)


class InPort(_Port[T]):
    """Reads the oldest unread datum over all connectors; `read()` on empty follows `empty_policy`."""

    direction = "in"

    def __init__(self, data_type: type[T]) -> None:
        super().__init__(data_type)
        self.last: T | None = None
        self._waiters: list[asyncio.Future[None]] = []

    def _bound(self) -> None:
        super()._bound()
        self.last = None
        self._waiters = []

    def is_new(self) -> bool:
        """True when some connector holds data not yet read (OpenRTM `isNew`, over all connectors)."""
        return any(c.buffered() for c in self.connectors)

    def _oldest(self) -> Connector | None:
        best: Connector | None = None
        best_seq = 0
        for c in self.connectors:
            seq = c.peek()
            if seq is not None and (best is None or seq < best_seq):
                best, best_seq = c, seq
        return best

    def read(self) -> T | None:
        """The oldest unread datum. When there is none: the last datum read under `readback` (the OpenRTM
        default; None before the first), None under `do_nothing`; `block` needs `await next()`."""
        c = self._oldest()
        if c is None:
            policy = self.connectors[0].profile.empty_policy if self.connectors else "readback"
            for conn in self.connectors:
                conn.stats.read_empty += 1
                conn._fire(Listener.ON_BUFFER_EMPTY, None)
            return self.last if policy == "readback" else None
        value: T = c.pop()
        self.last = value
        if self._listeners:
            self._fire(Listener.ON_BUFFER_READ, c, value)
        return value

    def read_newest(self) -> T | None:
        """The newest datum over all connectors, marking everything older read; None if nothing is new."""
        newest: T | None = None
        newest_seq = -1
        for c in self.connectors:
            while c.peek() is not None:
                seq = c.peek()
                value = c.pop()
                if seq is not None and seq > newest_seq:
                    newest, newest_seq = value, seq
        if newest is not None:
            self.last = newest
        return newest

    async def next(self, timeout: float | None = None) -> T:
        """Wait for a new datum (OpenRTM's `block` empty policy). `timeout` defaults to the first
        connector's `dataport.buffer.read.timeout` under `block`, else waits for ever; raises TimeoutError."""
        if timeout is None and self.connectors and self.connectors[0].profile.empty_policy == "block":
            timeout = self.connectors[0].profile.read_timeout
        while not self.is_new():
            fut = asyncio.get_running_loop().create_future()
            self._waiters.append(fut)
            try:
                await asyncio.wait_for(fut, timeout)
            except TimeoutError:
                for c in self.connectors:
                    c._fire(Listener.ON_BUFFER_READ_TIMEOUT, None)
                raise TimeoutError(f"{self.full_name}: no data within {timeout} s") from None
        value = self.read()
        assert value is not None
        return value

    async def __aiter__(self) -> AsyncIterator[T]:
        while True:
            yield await self.next()

    def _notify(self) -> None:
        if self._waiters:
            waiters, self._waiters = self._waiters, []
            for f in waiters:
                if not f.done():
                    f.set_result(None)


def connect(
    outport: OutPort[Any], inport: InPort[Any], profile: ConnectorProfile | None = None, name: str = ""
) -> Connector:
    """Connect two ports; the data types must be the same IDL type."""
    if not isinstance(outport, OutPort) or not isinstance(inport, InPort):
        raise PortError(f"a connection goes from an OutPort to an InPort: {outport!r} → {inport!r}")
    if outport.data_type is not inport.data_type:
        raise PortError(
            f"type mismatch: {outport.full_name} is {outport.type_name}, {inport.full_name} is {inport.type_name}"
        )
    profile = profile or ConnectorProfile()
    factory = TRANSPORTS[profile.interface_type]
    connector = factory(name or f"{outport.full_name}→{inport.full_name}", outport, inport, profile)
    outport.connectors.append(connector)
    inport.connectors.append(connector)
    connector._fire(Listener.ON_CONNECT, None)
    return connector


def disconnect(connector: Connector) -> None:
    connector._fire(Listener.ON_DISCONNECT, None)
    connector.close()
    if connector in connector.outport.connectors:
        connector.outport.connectors.remove(connector)
    if connector in connector.inport.connectors:
        connector.inport.connectors.remove(connector)
