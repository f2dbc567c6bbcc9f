"""Faults of a pull corba_cdr connector at an InPort are visible (BC7 finding 4): bodies the far OutPortCdr's
``get`` answers that do not decode, or carry nsec = 1e9, are counted in the connector's `refused` and logged
through its RefusalLog, as pushed ones; a far end that is gone is CONNECTION_LOST, as OpenRTM's pull consumer
answers it: the connector is dropped, counted, logged once. A real OutPortCdr servant on the POA, real bytes."""

from __future__ import annotations

import asyncio
import logging
import struct
from collections import deque
from typing import Any

import pytest

from rtcpy import DataFlowComponent, InPort
from rtcpy._ports.connector import Connector
from rtcpy._ports.profile import ConnectorProfile
from rtcpy_idl import RTC

from ..conftest import require_corba
from .test_cdr_transport import transports_kept


class Longs(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


GOOD = struct.pack("<IIi", 1, 2, 7)
GARBAGE = b"\x01\x02\x03"
BAD_TIME = struct.pack("<IIi", 1, 1_000_000_000, 7)


def test_refused_bodies_are_counted_and_a_dead_far_end_drops_the_connector(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="rtcpy.corba.cdr")
    with transports_kept():
        got = asyncio.run(_pull([GARBAGE] * 4 + [BAD_TIME] * 3 + [GOOD]))
    assert got["refused"] == 7 and got["values"] == [7], got
    assert got["closed"] and got["lost"] == 1 and not got["listed"], got
    lines = [r.getMessage() for r in caplog.records]
    assert sum("does not decode" in x for x in lines) == 1 and sum("has a bad time" in x for x in lines) == 1
    assert sum("CONNECTION_LOST" in x for x in lines) == 1, lines


async def _pull(bodies: list[bytes]) -> dict[str, Any]:
    require_corba()
    from rtcpy.corba import cdr_transport, orb, stubs

    poa = orb.root_poa()
    cdr_transport.register(asyncio.get_running_loop())
    c = Longs("Longs0")
    props = {"dataport.interface_type": "corba_cdr", "dataport.dataflow_type": "pull",
             "dataport.publisher.push_rate": 1000}  # fmt: skip
    conn = Connector(ConnectorProfile.from_properties(props), source="far.out", target="Longs0.inp")
    far = cdr_transport.make_outport_servant()
    far.queue = deque(bodies)
    oid = poa.activate_object(far)
    ref = poa.id_to_reference(oid)._narrow(stubs.openrtm().OpenRTM.OutPortCdr)
    cdr_transport.TRANSPORT.pending_consumers[cdr_transport.key(c.inp.full_name, conn.id)] = ref
    conn.inport = c.inp
    cdr_transport._build(conn, None, c.inp)
    c.inp._attach(conn)
    lost_before = cdr_transport.TRANSPORT.lost
    values = []
    async with asyncio.timeout(20):
        while far.queue or not c.inp.is_new():
            await asyncio.sleep(0.01)
        while c.inp.is_new():
            v = c.inp.read()
            assert v is not None
            values.append(v.data)
        refused = conn.stats.refused
        poa.deactivate_object(oid)  # the far end is gone: its get raises OBJECT_NOT_EXIST
        while not conn.closed:
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.05)  # (a second CONNECTION_LOST, were the thread still pulling, would be logged)
    return {"refused": refused, "values": values, "closed": conn.closed,
            "lost": cdr_transport.TRANSPORT.lost - lost_before, "listed": conn in c.inp.connectors}  # fmt: skip
