"""The corba_cdr InPort half on real bytes: a TimedString put as OpenRTM-aist-Python sends it (ISO-8859-1) or as
UTF-8, per the connector's code set; bytes that do not decode are refused (PORT_ERROR) and counted, never raised."""

from __future__ import annotations

import asyncio
import struct
from typing import Any

import pytest

from rtcpy import DataFlowComponent, InPort
from rtcpy._ports.connector import Connector
from rtcpy._ports.profile import ConnectorProfile
from rtcpy_idl import RTC

from ..conftest import require_corba


class Strings(DataFlowComponent):
    inp = InPort(RTC.TimedString)


def body(raw: bytes) -> bytes:
    """A little-endian TimedString CDR body: sec, nsec, then the string with its NUL and length."""
    return struct.pack("<III", 1, 2, len(raw) + 1) + raw + b"\0"


@pytest.mark.parametrize(
    ("codeset", "raw", "text"),
    [
        (None, "héllo".encode("latin-1"), "héllo"),  # OpenRTM-aist-Python's default
        ("UTF-8", "héllo 日本語".encode(), "héllo 日本語"),
    ],
)
def test_put_decodes_per_the_code_set(codeset: str | None, raw: bytes, text: str) -> None:
    from rtcpy._ports.transports import TRANSPORTS

    before = dict(TRANSPORTS)
    try:
        got = asyncio.run(_put(codeset, [body(raw), body(b"\xff\xfe bad")]))
    finally:  # corba_cdr stays what it was in this process (unregistered outside a CORBA front end)
        TRANSPORTS.clear()
        TRANSPORTS.update(before)
    assert got["values"][0] == text
    if codeset == "UTF-8":  # 0xff is no UTF-8: refused and counted; in ISO-8859-1 every byte is a character
        assert got["status"][1] == "PORT_ERROR" and got["decode_errors"] == 1 and len(got["values"]) == 1


async def _put(codeset: str | None, bodies: list[bytes]) -> dict[str, Any]:
    require_corba()
    from rtcpy.corba import cdr_transport, orb

    orb.root_poa()
    cdr_transport.register(asyncio.get_running_loop())
    cdr_transport.TRANSPORT.decode_errors = 0
    c = Strings("Strings0")
    props = {"dataport.interface_type": "corba_cdr"} | ({cdr_transport.CODESET_KEY: codeset} if codeset else {})
    conn = Connector(ConnectorProfile.from_properties(props), source="far.out", target="Strings0.inp")
    servant = cdr_transport.make_inport_servant()
    cdr_transport.TRANSPORT.servants[conn.id] = servant
    conn.inport = c.inp
    cdr_transport._build(conn, None, c.inp)
    c.inp._attach(conn)
    statuses = await asyncio.to_thread(lambda: [str(servant.put(b)) for b in bodies])  # as an ORB thread does
    await asyncio.sleep(0)  # the loop runs what call_soon_threadsafe handed it (scheduled before the thread ended)
    values = []
    while c.inp.is_new():
        v = c.inp.read()
        assert v is not None
        values.append(v.data)
    conn.close()
    return {"status": statuses, "values": values, "decode_errors": cdr_transport.TRANSPORT.decode_errors}


class Longs(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


def long_body(n: int) -> bytes:
    return struct.pack("<IIi", 1, 2, n)


def test_puts_that_arrive_together_wake_the_loop_once_and_keep_their_order() -> None:
    """ORB threads put while the loop is busy (blocked here on purpose): one wake-up for the whole batch, every
    value in order; beyond the backlog's bound the far end is told BUFFER_FULL (and nothing is lost silently)."""
    from rtcpy._ports.transports import TRANSPORTS

    before = dict(TRANSPORTS)
    try:
        got = asyncio.run(_batch())
    finally:
        TRANSPORTS.clear()
        TRANSPORTS.update(before)
    n, backlog = got["n"], got["backlog"]
    assert got["wakeups"] == 1, got["wakeups"]
    assert got["status"] == ["PORT_OK"] * backlog + ["BUFFER_FULL"] * (n - backlog)
    assert got["values"] == list(range(backlog))


async def _batch() -> dict[str, Any]:
    require_corba()
    import threading

    from rtcpy.corba import cdr_transport, orb

    orb.root_poa()
    loop = asyncio.get_running_loop()
    cdr_transport.register(loop)
    backlog = cdr_transport.RECEIVE_BACKLOG
    n = backlog + 5
    c = Longs("Longs0")
    props = {"dataport.interface_type": "corba_cdr", "dataport.buffer.length": n}
    conn = Connector(ConnectorProfile.from_properties(props), source="far.out", target="Longs0.inp")
    servant = cdr_transport.make_inport_servant()
    cdr_transport.TRANSPORT.servants[conn.id] = servant
    conn.inport = c.inp
    cdr_transport._build(conn, None, c.inp)
    c.inp._attach(conn)
    wakeups = 0
    threadsafe = loop.call_soon_threadsafe

    def counted(*args: Any) -> Any:
        nonlocal wakeups
        wakeups += 1
        return threadsafe(*args)

    loop.call_soon_threadsafe = counted  # type: ignore[method-assign]
    statuses: list[str] = []
    orb_thread = threading.Thread(target=lambda: statuses.extend(str(servant.put(long_body(i))) for i in range(n)))
    orb_thread.start()
    orb_thread.join()  # the loop is blocked meanwhile: nothing is drained until the thread is done
    for _ in range(3):
        await asyncio.sleep(0)
    values = []
    while c.inp.is_new():
        v = c.inp.read()
        assert v is not None
        values.append(v.data)
    conn.close()
    loop.call_soon_threadsafe = threadsafe  # type: ignore[method-assign]
    return {"n": n, "backlog": backlog, "wakeups": wakeups, "status": statuses, "values": values}
