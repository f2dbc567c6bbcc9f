"""Connectors: one connection from an OutPort to an InPort, made of parts.

    OutPort ──write──▶ OutHalf (publisher) ──send──▶ transport ──put──▶ InHalf (buffer) ──read──▶ InPort

A `Connector` is one connection as this process sees it: an id (OpenRTM's connector_id), a name, the
validated `ConnectorProfile`, the `ConnectorStats`, and one half per local end. The halves are the only
things ports touch:

- `OutHalf` (at an OutPort): `write(value)` hands the datum to its publisher (`publisher.py`), which sends
  it by subscription and push policy;
- `InHalf` (at an InPort): the reader's side, `peek` / `pop` / `pop_superseded` / `__len__`, over a `Buffer`:
  under `push` the InPort side's buffer that the transport puts into; under `pull` in-process, the OutPort
  side's buffer (`dataport.outport.buffer.*`) that the writer stores into and the reader takes from.

How the halves are joined is the transport's business (`transports.py`): the in-process transport joins
both halves in this process; a remote one (CORBA CDR) builds only the local half and a proxy of the far end.
A recorder tap or a test fake is one more pair of halves over the same parts.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from .buffer import Buffer
from .listeners import Listener
from .profile import ConnectorProfile
from .publisher import Publisher
from .stats import ConnectorStats

if TYPE_CHECKING:
    from .ports import InPort, OutPort

__all__ = ["Connector", "InHalf", "OutHalf", "new_connector_id"]


def new_connector_id() -> str:
    """A fresh connector id, in the uuid layout OpenRTM uses."""
    return str(uuid.uuid4())


class OutHalf:
    """A connector's end at an OutPort: `write` goes to the publisher."""

    __slots__ = ("connector", "publisher", "write")

    def __init__(self, connector: Connector, publisher: Publisher) -> None:
        self.connector = connector
        self.publisher = publisher
        self.write: Callable[[Any], None] = publisher.write

    def close(self) -> None:
        self.publisher.close()


class InHalf:
    """A connector's end at an InPort, over a Buffer (module docstring)."""

    __slots__ = ("buffer", "connector", "peek", "pop", "pop_superseded")

    def __init__(self, connector: Connector, buffer: Buffer) -> None:
        self.connector = connector
        self.buffer = buffer
        self.peek: Callable[[], int | None] = buffer.peek
        self.pop: Callable[[], Any] = buffer.pop
        self.pop_superseded: Callable[[], Any] = buffer.pop_superseded

    def __len__(self) -> int:
        return len(self.buffer)

    def close(self) -> None:
        self.buffer.close()


class Connector:
    """One connection (module docstring)."""

    def __init__(
        self,
        profile: ConnectorProfile,
        *,
        source: str,
        target: str,
        connector_id: str | None = None,
        name: str = "",
    ) -> None:
        self.id = connector_id or new_connector_id()
        self.name = name or f"{source}→{target}"
        self.profile = profile
        self.source = source  # "Inst.port", or how the far end is known
        self.target = target
        self.stats = ConnectorStats()
        self.outport: OutPort[Any] | None = None
        self.inport: InPort[Any] | None = None
        self.out_half: OutHalf | None = None
        self.in_half: InHalf | None = None
        self.closed = False
        self._on_close: list[Callable[[Connector], None]] = []

    # -- events -------------------------------------------------------------------------------------------
    def fire(self, kind: Listener, value: Any = None) -> None:
        """Tell both local ports' listeners."""
        for port in (self.outport, self.inport):
            if port is not None and port.listeners.active:
                port.listeners.fire(kind, self, value)



    def on_close(self, callback: Callable[[Connector], None]) -> None:
        """Call `callback(connector)` once when the connector closes (transports release resources here)."""
        self._on_close.append(callback)

    # -- state --------------------------------------------------------------------------------------------
    @property
    def pending(self) -> int:
        return self.out_half.publisher.pending if self.out_half is not None else 0

    @property
    def buffered(self) -> int:
        return len(self.in_half) if self.in_half is not None else 0

    @property
    def blocked(self) -> int:
        return self.in_half.buffer.blocked if self.in_half is not None else 0

    def counters(self) -> dict[str, int]:
        """The stats as of now, by name [data]: every reader of a connector's counters goes through here
        (describe → ``rtcpy cat``, the view, the CORBA ConnectorProfile; the run's report). A buffer fed by
        another process (corba_cdr) first takes in what its ORB threads answered PORT_OK for, as it does at
        any count of its data; otherwise delivered would lag the puts until the reader's next look."""
        if self.in_half is not None:
            len(self.in_half)  # the look that takes a backlog in (cdr_transport._LazyBuffer); else only a count
        return self.stats.as_dict()

    def close(self, reason: str = "") -> None:
        """End the connection: the halves stop, what was on its way is counted, the ports forget it."""
        if self.closed:
            return
        self.fire(Listener.ON_DISCONNECT, reason or None)
        self.closed = True
        if self.out_half is not None:
            self.out_half.close()
        if self.in_half is not None:
            self.in_half.close()
        if self.outport is not None:
            self.outport._detach(self)
        if self.inport is not None:
            self.inport._detach(self)
        for cb in self._on_close:
            cb(self)
        self._on_close.clear()

    def describe(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "name": self.name,
            "from": self.source,
            "to": self.target,
            "properties": self.profile.properties(),
            "pending": self.pending,
            "blocked": self.blocked,
            "buffered": self.buffered,
            "stats": self.counters(),
        }

    def __repr__(self) -> str:
        return f"<Connector {self.id[:8]} {self.name} {self.profile.interface_type}>"
