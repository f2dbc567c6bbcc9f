"""The transport registry: the one authority on `dataport.interface_type`.

A `Transport` joins a connector's halves. `in_process` (and OpenRTM's `direct`, the same thing) joins an
OutPort and an InPort of this process: the publisher sends straight into the InPort's buffer, Python objects
without copying. A remote transport (the CORBA CDR one of `rtcpy.corba`, registered when that optional
package is imported) builds the local half and a proxy of the far end.

    register_transport(Transport("corba_cdr", build=..., local=False, check=...))

`check(profile)` validates the properties a transport cares about (raise PropertyError); `build(connector,
outport, inport)` attaches the halves (either port may be None for a remote transport).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .buffer import Buffer
from .connector import Connector, InHalf, OutHalf
from .profile import ConnectorProfile, PropertyError
from .publisher import Publisher, make_publisher

if TYPE_CHECKING:
    from .ports import InPort, OutPort

__all__ = ["TRANSPORTS", "Transport", "register_transport", "transport"]


@dataclass(frozen=True)
class Transport:
    name: str
    build: Callable[[Connector, OutPort[Any] | None, InPort[Any] | None], None]
    local: bool  # both ends in this process
    description: str = ""
    check: Callable[[ConnectorProfile], None] | None = None


TRANSPORTS: dict[str, Transport] = {}


def register_transport(t: Transport) -> None:
    TRANSPORTS[t.name] = t


def transport(name: str) -> Transport:
    try:
        return TRANSPORTS[name]
    except KeyError:
        hint = (
            " here: it joins ports of different processes (rtcpy[corba]; name the far end PATH/INSTANCE.PORT and add"
            " a corba: section)"
            if name == "corba_cdr"
            else ""
        )
        raise PropertyError(
            f"dataport.interface_type {name!r} is not available{hint}; available: {', '.join(sorted(TRANSPORTS))}"
        ) from None


def _build_in_process(connector: Connector, outport: OutPort[Any] | None, inport: InPort[Any] | None) -> None:
    """Push: publisher → the InPort's buffer. Pull: the writer stores into the OutPort side's buffer
    (`dataport.outport.buffer.*`) and the reader takes from it when it reads; nothing is sent in between."""
    assert outport is not None and inport is not None
    profile = connector.profile
    pull = profile.dataflow_type == "pull"
    policy = profile.outport if pull else profile.inport
    buffer = Buffer(policy, connector.stats, connector.fire, inport._received, (outport.listeners, inport.listeners))

    def send(value: Any) -> bool:
        buffer.put(value)
        return True  # the buffer accounts for every datum itself

    publisher = Publisher(profile, connector.stats, send) if pull else make_publisher(profile, connector.stats, send)
    if type(publisher) is Publisher:
        publisher.write = _flush_into(buffer, connector)  # type: ignore[method-assign, assignment]  # hot path
    connector.out_half = OutHalf(connector, publisher)
    connector.in_half = InHalf(connector, buffer)


def _flush_into(buffer: Buffer, connector: Connector) -> Callable[[Any], None]:
    stats, put = connector.stats, buffer.put

    def write(value: Any) -> None:
        stats.written += 1
        put(value)

    return write


for _name, _desc in (("in_process", "Python objects inside one process"), ("direct", "OpenRTM's name for in_process")):
    register_transport(Transport(_name, _build_in_process, local=True, description=_desc))
