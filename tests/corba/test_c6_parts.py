"""The parts of corba_cdr connector halves in one process, on a real POA (issues 10 and 11, breaker BC4):

- two halves of one connector id on two ports each keep their own InPortCdr servant: closing one (a remake,
  an ``rtdis -i``) never deactivates the other's, and the closed one's servant is deactivated (it stayed
  active for ever, a leak).
"""

from __future__ import annotations

import asyncio
from typing import Any

from rtcpy import DataFlowComponent, InPort
from rtcpy._ports.connector import Connector
from rtcpy._ports.profile import ConnectorProfile
from rtcpy_idl import RTC

from ..conftest import require_corba
from .test_cdr_transport import long_body, received, settle, transports_kept


class Reader(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


def activated(servant: Any) -> Any:
    """`servant` active on the process's root POA and released as the CORBA front end releases it (deactivated
    with its connector); its InPortCdr object reference."""
    from rtcpy.corba import orb, stubs

    poa = orb.root_poa()
    oid = poa.activate_object(servant)
    servant.oid = oid
    servant.release = lambda: poa.deactivate_object(oid)
    return poa.id_to_reference(oid)._narrow(stubs.openrtm().OpenRTM.InPortCdr)


def in_half(component: Reader, connector_id: str) -> tuple[Connector, Any]:
    """On the running loop: a corba_cdr connector half into `component.inp` with this id, made as the
    handshake makes it (servant published under (port, id), then the half built); the servant's reference."""
    from rtcpy.corba import cdr_transport

    cdr_transport.register(asyncio.get_running_loop())
    servant = cdr_transport.make_inport_servant()
    ref = activated(servant)
    cdr_transport.TRANSPORT.servants[cdr_transport.key(component.inp.full_name, connector_id)] = servant
    conn = Connector(
        ConnectorProfile.from_properties({"dataport.interface_type": "corba_cdr"}),
        source="far.out",
        target=component.inp.full_name,
        connector_id=connector_id,
    )
    conn.inport = component.inp
    cdr_transport._build(conn, None, component.inp)
    component.inp._attach(conn)
    return conn, ref


def test_closing_one_of_two_halves_with_one_id_leaves_the_other_whole_and_releases_its_own() -> None:
    """Two readers, one connector id: closing the first's half (what a remake or ``rtdis -i`` does) popped the
    *second's* servant (keyed by id alone), whose writer then met OBJECT_NOT_EXIST, and left the first's
    servant active (a leak). Now each half has its own parts: the second still takes puts, the first's object
    is gone."""
    require_corba()
    with transports_kept():
        got = asyncio.run(_two_halves())
    assert got["first_gone"] and got["second"] == "PORT_OK" and got["values"] == [7], got
    assert got["left"] == [("Reader1.inp", "same")], got


async def _two_halves() -> dict[str, Any]:
    from omniORB import CORBA

    from rtcpy.corba import cdr_transport

    a, b = Reader("Reader0"), Reader("Reader1")
    conn_a, ref_a = in_half(a, "same")
    conn_b, ref_b = in_half(b, "same")
    conn_a.close()

    def after() -> tuple[bool, str]:
        try:
            gone = bool(ref_a._non_existent())
        except CORBA.Exception:
            gone = True
        return gone, str(ref_b.put(long_body(7)))

    first_gone, second = await asyncio.to_thread(after)
    await settle()
    left = sorted(cdr_transport.TRANSPORT.servants)
    values = [v for v in received(b.inp)]
    conn_b.close()
    return {"first_gone": first_gone, "second": second, "values": values, "left": left,
            "after_close": sorted(cdr_transport.TRANSPORT.servants)}  # fmt: skip
