"""What one remote connector may hold at a corba_cdr InPort (issue 10, breaker BC7 findings 1, 2, 5): the
puts answer as an OpenRTM InPort's (openrtm-wire.md §6.4) and what waits or is buffered is bounded in count
and bytes. Real puts from threads (as omniORB's ORB threads), real CDR bodies."""

from __future__ import annotations

import asyncio
import struct
import threading
from typing import Any

import numpy as np

from rtcpy import DataFlowComponent, InPort
from rtcpy_idl import RTC

from .test_cdr_transport import inport_rig, long_body, put_from_a_thread, received, settle, transports_kept


class Longs(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


class Seqs(DataFlowComponent):
    inp = InPort(RTC.TimedLongSeq)


def seq_body(n: int, count: int) -> bytes:
    """A little-endian TimedLongSeq body of `count` longs, all `n`: 12 + 4 * count bytes."""
    return struct.pack("<III", 1, 2, count) + np.full(count, n, "<i4").tobytes()


def test_do_nothing_answers_buffer_full_once_the_buffer_is_full() -> None:
    """length 2, do_nothing, the reader not reading, the loop running between the puts: OK, OK, then
    BUFFER_FULL (OpenRTM's answers, §6.4; before: PORT_OK x5, the drops counted only at the InPort)."""
    with transports_kept():
        got = asyncio.run(_do_nothing())
    assert got["status"] == ["PORT_OK"] * 2 + ["BUFFER_FULL"] * 3, got
    assert got["dropped"] == 3 and got["values"] == [0, 1]


async def _do_nothing() -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 2, "dataport.buffer.write.full_policy": "do_nothing"})
    status = []
    for i in range(5):
        status += put_from_a_thread(servant, [i])
        await settle()
    got = {"status": status, "dropped": conn.stats.dropped, "values": received(c.inp)}
    conn.close()
    return got


def test_block_waits_on_the_orb_thread_and_what_waits_is_bounded() -> None:
    """length 1, block, the reader not reading: the first put is stored; at most RECEIVE_WAITING (2 here) puts
    wait, each answers BUFFER_TIMEOUT at write.timeout (as OpenRTM's put); the others BUFFER_TIMEOUT at once.
    Nothing waits in the buffer's queue on the loop (before: every put PORT_OK, 4999 of 5000 kept waiting
    there for up to an hour, +479 MiB)."""
    with transports_kept():
        got = asyncio.run(_block_flood(puts=8, waiting=2))
    assert got["status"] == ["PORT_OK"] + ["BUFFER_TIMEOUT"] * 7, got
    assert got["timeouts"] == 7 and got["delivered"] == 1 and got["blocked"] == 0
    assert got["max_waiting"] <= 2, got


async def _block_flood(puts: int, waiting: int) -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.RECEIVE_WAITING = waiting
    c = Longs("Longs0")
    props = {"dataport.buffer.length": 1, "dataport.buffer.write.full_policy": "block",
             "dataport.buffer.write.timeout": 0.05}  # fmt: skip
    conn, servant = inport_rig(c, props)
    status = put_from_a_thread(servant, [0])
    await settle()
    high = [0]
    results: list[str] = [""] * (puts - 1)

    def one(i: int) -> None:
        results[i] = str(servant.put(long_body(i + 1)))
        high[0] = max(high[0], servant.waiting + 1)  # this one and those still waiting: an upper bound

    threads = [threading.Thread(target=one, args=(i,)) for i in range(puts - 1)]
    for t in threads:
        t.start()
    await asyncio.to_thread(lambda: [t.join() for t in threads])
    await settle()
    got = {"status": status + results, "timeouts": conn.stats.timeouts, "delivered": conn.stats.delivered,
           "blocked": conn.in_half.buffer.blocked if conn.in_half else -1, "max_waiting": high[0] - 1}  # fmt: skip
    conn.close()
    return got


def test_a_waiting_put_is_stored_when_a_read_makes_room() -> None:
    """block, length 1: the second put waits on its ORB thread; a read on the loop wakes it and it is stored,
    PORT_OK, in order, nothing counted lost."""
    with transports_kept():
        got = asyncio.run(_read_makes_room())
    assert got["status"] == ["PORT_OK", "PORT_OK"] and got["values"] == [0, 1], got
    assert got["timeouts"] == 0


async def _read_makes_room() -> dict[str, Any]:
    c = Longs("Longs0")
    props = {"dataport.buffer.length": 1, "dataport.buffer.write.full_policy": "block",
             "dataport.buffer.write.timeout": 30}  # fmt: skip
    conn, servant = inport_rig(c, props)
    first = put_from_a_thread(servant, [0])
    second = asyncio.create_task(asyncio.to_thread(lambda: str(servant.put(long_body(1)))))
    async with asyncio.timeout(10):
        while servant.waiting == 0:
            await asyncio.sleep(0.001)
        values = received(c.inp)  # the read makes room: the waiting put enters
        status = [*first, await second]
        await settle()
        values += received(c.inp)
    got = {"status": status, "values": values, "timeouts": conn.stats.timeouts}
    conn.close()
    return got


def test_a_closing_connector_ends_the_waits_with_port_error() -> None:
    """block with a long write.timeout: a put waiting when the connector closes answers PORT_ERROR at once
    (not a timeout), so no ORB thread stays held by a closed connector."""
    with transports_kept():
        got = asyncio.run(_close_while_waiting())
    assert got == {"status": "PORT_ERROR", "timeouts": 0}, got


async def _close_while_waiting() -> dict[str, Any]:
    c = Longs("Longs0")
    props = {"dataport.buffer.length": 1, "dataport.buffer.write.full_policy": "block",
             "dataport.buffer.write.timeout": 3600}  # fmt: skip
    conn, servant = inport_rig(c, props)
    put_from_a_thread(servant, [0])
    waiting = asyncio.create_task(asyncio.to_thread(lambda: str(servant.put(long_body(1)))))
    async with asyncio.timeout(10):
        while servant.waiting == 0:
            await asyncio.sleep(0.001)
        conn.close()
        status = await waiting
    return {"status": status, "timeouts": conn.stats.timeouts}


def test_block_waiting_bytes_are_bounded() -> None:
    """Beyond RECEIVE_WAITING_BYTES of waiting bodies a put answers BUFFER_TIMEOUT at once, however few wait."""
    from rtcpy.corba import cdr_transport

    with transports_kept():
        cdr_transport.RECEIVE_WAITING_BYTES = len(long_body(0)) - 1  # no body fits: nothing may wait
        got = asyncio.run(_block_flood(puts=4, waiting=16))
    assert got["status"] == ["PORT_OK"] + ["BUFFER_TIMEOUT"] * 3 and got["max_waiting"] == 0, got


def test_one_connector_holds_at_most_receive_buffer_bytes() -> None:
    """A buffer of length 10000 and 2 MB bodies (BC7 s6: 300 of them held 577 MiB): the bytes a remote
    connector's buffer holds are bounded by RECEIVE_BUFFER_BYTES (8 bodies here); beyond it the full policy
    applies as to a full buffer: overwrite keeps the newest (counted overwritten), do_nothing answers
    BUFFER_FULL (counted dropped)."""
    with transports_kept():
        over = asyncio.run(_big(20, "overwrite"))
        keep = asyncio.run(_big(20, "do_nothing"))
    assert over["status"] == ["PORT_OK"] * 20 and over["max_held"] <= 8 * over["size"], over
    assert over["values"] == list(range(12, 20)) and over["overwritten"] == 12
    assert keep["status"] == ["PORT_OK"] * 8 + ["BUFFER_FULL"] * 12 and keep["dropped"] == 12
    assert keep["values"] == list(range(8))


async def _big(n: int, policy: str) -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    count = 500_000  # 2,000,012-byte bodies
    size = len(seq_body(0, count))
    cdr_transport.RECEIVE_BUFFER_BYTES = 8 * size
    c = Seqs("Seqs0")
    props = {"dataport.buffer.length": 10000, "dataport.buffer.write.full_policy": policy}
    conn, servant = inport_rig(c, props)
    status, high = [], 0
    for i in range(n):
        status += await asyncio.to_thread(lambda i=i: [str(servant.put(seq_body(i, count)))])
        await settle()
        assert conn.in_half is not None
        len(conn.in_half)  # a look: the backlog taken in
        high = max(high, conn.in_half.buffer.held)  # type: ignore[attr-defined]
    values = []
    while c.inp.is_new():
        v = c.inp.read()
        assert v is not None
        values.append(int(v.data[0]))
    got = {"status": status, "values": values, "max_held": high, "size": size,
           "overwritten": conn.stats.overwritten, "dropped": conn.stats.dropped}  # fmt: skip
    conn.close()
    return got
