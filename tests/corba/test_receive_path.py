"""The corba_cdr receive path (issue 10's receiver CPU): the ORB thread leaves each datum in the servant's
backlog and wakes the event loop only when something waits for the arrival; the reader takes the backlog in
at its look. Real puts from threads (as omniORB's) and from a plain omniORB client process, real bytes."""

from __future__ import annotations

import asyncio
import json
import struct
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rtcpy import DataFlowComponent, InPort, OutPort, cdr
from rtcpy._ports.listeners import Listener
from rtcpy._ports.ports import connect
from rtcpy_idl import RTC, registry

from ..conftest import require_corba
from .test_cdr_transport import Counted, inport_rig, long_body, put_from_a_thread, received, settle, transports_kept

ROOT = Path(__file__).resolve().parents[2]


class Longs(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


class Writer(DataFlowComponent):
    out = OutPort(RTC.TimedLong)


def test_nobody_waiting_no_wake_up_and_the_reader_takes_the_data_at_its_look() -> None:
    """No observer, listener or awaited next(): the puts wake nothing (OpenRTM's provider writes its buffer in
    put and the reader finds the data there); is_new/read see every datum, in order, counted delivered/read."""
    with transports_kept():
        got = asyncio.run(_quiet())
    assert got["wakeups"] == 0, got
    assert got["values"] == [0, 1, 2, 3, 4] and got["delivered"] == got["read"] == 5


async def _quiet() -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 8})
    with Counted(asyncio.get_running_loop()) as counted:
        status = put_from_a_thread(servant, range(5))
        await settle()
        assert status == ["PORT_OK"] * 5
        values = received(c.inp)
    got = {"wakeups": counted.wakeups, "values": values, "delivered": conn.stats.delivered, "read": conn.stats.read}
    conn.close()
    return got


def test_a_full_buffer_wakes_the_loop_so_its_policy_and_counters_act_at_once() -> None:
    """The reader does not read: once the buffer and the backlog hold its length, the put wakes the loop (the
    full policy, ON_BUFFER_FULL and the counters act then, not at some later read); overwrite keeps the newest."""
    with transports_kept():
        got = asyncio.run(_full())
    assert got["wakeups"] >= 1 and got["overwritten"] == 7, got
    assert got["values"] == [7, 8, 9]


async def _full() -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 3})
    with Counted(asyncio.get_running_loop()) as counted:
        for i in range(10):
            put_from_a_thread(servant, [i])
            await settle()
        overwritten = conn.stats.overwritten  # before any read
    got = {"wakeups": counted.wakeups, "overwritten": overwritten, "values": received(c.inp)}
    conn.close()
    return got


def test_a_listener_fires_once_per_datum_on_the_loop() -> None:
    """ON_BUFFER_WRITE and ON_RECEIVED listeners: one call per datum, in order, on the loop's thread (never the
    ORB thread's), in the turn the put woke."""
    with transports_kept():
        got = asyncio.run(_listened())
    assert got["write"] == got["received"] == list(range(12)), got
    assert got["threads"] == {got["loop"]}
    assert got["before_read"] == 12  # fired on arrival, before the reader looked


async def _listened() -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 100})
    seen: dict[str, list[int]] = {"write": [], "received": []}
    threads: set[int] = set()

    def on(kind: str) -> Any:
        def listener(_: Any, value: Any) -> None:
            threads.add(threading.get_ident())
            seen[kind].append(value.data)

        return listener

    c.inp.add_listener(Listener.ON_BUFFER_WRITE, on("write"))
    c.inp.add_listener(Listener.ON_RECEIVED, on("received"))
    for batch in (range(0, 5), range(5, 6), range(6, 12)):
        put_from_a_thread(servant, batch)
        await settle()
    before_read = len(seen["received"])
    assert received(c.inp) == list(range(12))
    conn.close()
    return {**seen, "threads": threads, "loop": threading.get_ident(), "before_read": before_read}


def test_an_awaited_next_is_woken_even_by_a_put_between_its_look_and_its_wait() -> None:
    """next() looks (nothing new), then registers its waiter. A put that lands between the two sees no waiter
    and wakes nothing; next() must still return it (it looks again once registered), not wait for the next
    datum or its timeout."""
    with transports_kept():
        got = asyncio.run(_window())
    assert got == {"value": 7, "wakeups": 0, "timed_out": False}, got


async def _window() -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {})
    looks = 0
    real = c.inp.is_new

    def is_new() -> bool:
        nonlocal looks
        looks += 1
        new = real()
        if looks == 1 and not new:
            put_from_a_thread(servant, [7])  # the ORB thread runs in the window: no waiter yet
        return new

    c.inp.is_new = is_new  # type: ignore[method-assign]
    timed_out = False
    with Counted(asyncio.get_running_loop()) as counted:
        try:
            value = (await c.inp.next(timeout=2.0)).data
        except TimeoutError:
            timed_out, value = True, None
    conn.close()
    return {"value": value, "wakeups": counted.wakeups, "timed_out": timed_out}


def test_a_next_awaiting_before_the_put_is_woken() -> None:
    with transports_kept():
        got = asyncio.run(_awaited())
    assert got["value"] == 3 and got["wakeups"] == 1


async def _awaited() -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {})
    with Counted(asyncio.get_running_loop()) as counted:
        waiting = asyncio.ensure_future(c.inp.next(timeout=5.0))
        await settle()  # next() is waiting
        put_from_a_thread(servant, [3])  # the loop blocked meanwhile: the one wake-up is the put's
        value = (await waiting).data
    conn.close()
    return {"value": value, "wakeups": counted.wakeups}


def test_fan_in_reads_in_arrival_order_however_late_the_backlog_is_taken_in() -> None:
    """An InPort fed by a corba_cdr connector and a local one: a datum put by the ORB thread before a local
    write is read first, although the loop takes the backlog in only at the read (the arrival number is the
    put's)."""
    with transports_kept():
        got = asyncio.run(_fan_in())
    assert got == [1, 100, 2], got


async def _fan_in() -> list[int]:
    c, w = Longs("Longs0"), Writer("Writer0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 8})
    local = connect(w.out, c.inp)
    put_from_a_thread(servant, [1])
    w.out.write(RTC.TimedLong(RTC.Time(1, 2), 100))
    put_from_a_thread(servant, [2])
    await settle()  # whatever wake-ups were asked run before the read
    values = received(c.inp)
    conn.close()
    local.close()
    return values


@pytest.mark.parametrize("looker", ["listener", "observer"])
def test_a_listener_looking_at_its_port_during_a_drain_keeps_the_arrival_order(looker: str) -> None:
    """Issue 10's probe: an ON_RECEIVED listener calls is_new() (a look, which takes the backlog in) while the
    drain puts its batch 0 1 2 3, and an ORB thread's put of 99 lands during that drain. The look must not
    start a second drain that stores 99 ahead of 1 2 3 (it did: [0, 99, 1, 2, 3]), and the count of data the
    drain still holds stays exact (buffer + in flight = the batch) through the whole batch."""
    with transports_kept():
        got = asyncio.run(_looked_at(looker))
    assert got["values"] == [0, 1, 2, 3, 99], got
    assert got["held"] == [4, 4, 4, 4, 5], got  # the 5th: 99's own drain (the batch 0..3 already in the buffer)
    assert got["delivered"] == 5 and got["read"] == 5


async def _looked_at(looker: str) -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 8})
    held: list[int] = []

    def look(value: Any) -> None:
        held.append(servant.in_flight + len(servant.buffer._items))
        if value.data == 0:
            put_from_a_thread(servant, [99])  # lands in the backlog while the drain of 0..3 runs
        c.inp.is_new()

    if looker == "listener":
        c.inp.add_listener(Listener.ON_RECEIVED, lambda _, value: look(value))
    else:
        c.inp.observe(look)
    put_from_a_thread(servant, range(4))
    await settle()
    values = received(c.inp)
    got = {"values": values, "held": held, "delivered": conn.stats.delivered, "read": conn.stats.read}
    conn.close()
    return got


def test_every_reader_of_the_counters_takes_the_backlog_in_first() -> None:
    """Five puts answered PORT_OK, nobody reads and nobody waits (no wake-up): the report (report.json's
    connectors) says delivered 5 as describe() does (it said 0 while describe said buffered 5, delivered 5)."""
    with transports_kept():
        got = asyncio.run(_unread())
    assert got["report"]["delivered"] == 5 and got["report"]["read"] == 0, got
    assert got["described"]["buffered"] == 5 and got["described"]["stats"] == got["report"], got
    assert got["backlog"] == 0


async def _unread() -> dict[str, Any]:
    from rtcpy._system.build import System

    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 8})
    assert put_from_a_thread(servant, range(5)) == ["PORT_OK"] * 5
    await settle()
    system = System(spec=None, source=None, base_dir=ROOT, components={}, contexts={}, activation_order=[],  # type: ignore[arg-type]
                    connectors=[conn])  # fmt: skip
    report = system.connector_report()[conn.id]["stats"]
    backlog = len(servant.backlog)
    described = conn.describe()
    conn.close()
    return {"report": report, "described": described, "backlog": backlog}


def test_a_closed_connector_counts_its_backlog_lost_and_refuses_later_puts() -> None:
    with transports_kept():
        got = asyncio.run(_closed())
    assert got == {"closed_lost": 4, "after": "PORT_ERROR", "backlog": 0}, got


async def _closed() -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 8})
    put_from_a_thread(servant, range(4))
    conn.close()
    conn.closed = False  # as if the put had passed its check just before the close: the backlog refuses it
    after = put_from_a_thread(servant, [9])[0]
    return {"closed_lost": conn.stats.closed_lost, "after": after, "backlog": len(servant.backlog)}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    policy=st.sampled_from(["overwrite", "do_nothing", "block"]),
    length=st.integers(1, 6),
    backlog=st.integers(1, 6),
    threads=st.lists(st.integers(1, 40), min_size=1, max_size=3),
    reads=st.lists(st.integers(0, 3), min_size=1, max_size=20),
    watched=st.booleans(),
    newest=st.booleans(),
)
def test_counters_add_up_and_order_is_kept_while_orb_threads_put_and_the_loop_reads(
    policy: str, length: int, backlog: int, threads: list[int], reads: list[int], watched: bool, newest: bool
) -> None:
    """ORB-like threads put while the loop reads a few data per turn (read or read_newest), watched on
    arrival or not, under every full policy and small bounds: each thread's data are read in its order, only
    data answered PORT_OK are read, and every datum is accounted for once the connector closes:
    puts = read + superseded + overwritten + backlog_overwritten + dropped + timeouts + closed_lost."""
    with transports_kept():
        got = asyncio.run(_race(policy, length, backlog, threads, reads, watched, newest))
    for t, statuses in enumerate(got["status"]):
        mine = [v for v in got["values"] if v // 1000 == t]
        assert mine == sorted(set(mine))  # per-thread order, none twice
        ok = {t * 1000 + i for i, s in enumerate(statuses) if s == "PORT_OK"}
        assert set(mine) <= ok
        assert set(statuses) <= {"PORT_OK", "BUFFER_FULL", "BUFFER_TIMEOUT"}
    s = got["stats"]
    fates = s["read"] + s["superseded"] + s["overwritten"] + s["backlog_overwritten"] + s["dropped"] + s["timeouts"]
    assert fates + s["closed_lost"] == sum(threads), s
    assert s["read"] == len(got["values"])


async def _race(
    policy: str, length: int, backlog: int, threads: list[int], reads: list[int], watched: bool, newest: bool
) -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.RECEIVE_BACKLOG = backlog
    c = Longs("Longs0")
    props = {"dataport.buffer.length": length, "dataport.buffer.write.full_policy": policy,
             "dataport.buffer.write.timeout": 0}  # fmt: skip
    conn, servant = inport_rig(c, props)
    if watched:
        c.inp.observe(lambda v: None)

    def sender(t: int, n: int) -> list[str]:
        return [str(servant.put(long_body(t * 1000 + i))) for i in range(n)]

    puts = asyncio.gather(*(asyncio.to_thread(sender, t, n) for t, n in enumerate(threads)))
    values: list[int] = []
    turn = 0
    while not puts.done():
        for _ in range(reads[turn % len(reads)]):
            v = c.inp.read_newest() if newest else (c.inp.read() if c.inp.is_new() else None)
            if v is not None:
                values.append(v.data)
        turn += 1
        await asyncio.sleep(0)
    status = await puts
    await settle()
    values += [v.data for v in iter(lambda: c.inp.read() if c.inp.is_new() and len(values) % 2 else None, None)]
    conn.close()  # what is still buffered, waiting or in the backlog is closed_lost
    return {"status": status, "values": values, "stats": conn.stats.as_dict()}


def test_a_flood_from_a_plain_omniorb_client_stays_bounded_and_every_loss_is_counted() -> None:
    """A plain omniORB process puts 3,000 TimedLongs back to back into an InPortCdr whose reader does not read
    (an inactive component): the backlog never holds more than RECEIVE_BACKLOG (64 here) nor the buffer more
    than its length; every put is answered PORT_OK (overwrite) and counted: the newest `length` are read, all
    the others counted overwritten."""
    with transports_kept():
        got = asyncio.run(_flood(3000))
    assert got["answers"] == {"PORT_OK": 3000}, got
    assert got["max_backlog"] <= 64 and got["max_buffer"] <= 16, got
    assert got["values"] == list(range(3000 - 16, 3000))
    assert got["overwritten"] + got["backlog_overwritten"] == 3000 - 16 and got["closed_lost"] == 0
    # the backlog's drops apart: what entered the buffer is read or overwritten there
    assert got["delivered"] == len(got["values"]) + got["overwritten"], got


async def _flood(n: int) -> dict[str, Any]:
    require_corba()
    from rtcpy.corba import cdr_transport, orb

    cdr_transport.RECEIVE_BACKLOG = 64
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 16})
    poa = orb.root_poa()
    oid = poa.activate_object(servant)
    ior = orb.orb().object_to_string(poa.id_to_reference(oid))
    high = {"backlog": 0, "buffer": 0}
    hand_over = servant._hand_over

    def watched(*args: Any) -> str:
        status: str = hand_over(*args)
        high["backlog"] = max(high["backlog"], len(servant.backlog))
        high["buffer"] = max(high["buffer"], len(servant.buffer._items))
        return status

    servant._hand_over = watched
    client = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "tests.corba.flood", ior, str(n), cwd=ROOT, stdout=asyncio.subprocess.PIPE
    )
    async with asyncio.timeout(120):
        out, _ = await client.communicate()
    await settle()
    values = received(c.inp)
    poa.deactivate_object(oid)
    conn.close()
    return {"answers": json.loads(out), "max_backlog": high["backlog"], "max_buffer": high["buffer"],
            "values": values, "overwritten": conn.stats.overwritten, "closed_lost": conn.stats.closed_lost,
            "backlog_overwritten": conn.stats.backlog_overwritten, "delivered": conn.stats.delivered}  # fmt: skip


# -- the decoder's fixed-layout path ------------------------------------------------------------------------
FIXED = [i.cls for i in registry.entries() if i.kind == "struct" and cdr._fixed(i.cls) is not None]


def test_the_fixed_layout_path_covers_the_timed_types() -> None:
    names = {t.__name__ for t in FIXED}
    assert {"TimedLong", "TimedLongSeq", "TimedDoubleSeq", "TimedVelocity2D", "TimedPose2D"} <= names
    assert not {"TimedString", "TimedObstacles", "TimedChar"} & names  # strings, struct sequences, chars: walked


@settings(max_examples=300, deadline=None)
@given(data=st.data(), endian=st.sampled_from(["little", "big"]))
def test_the_fixed_layout_path_decodes_as_the_field_walk(data: Any, endian: str) -> None:
    """Random bodies (random bytes, a sequence length that fits or not, truncated or with trailing bytes): the
    fixed-layout decoder gives the field walk's value (compared by re-encoding: NaN-safe), or the walk's
    refusal."""
    cls = data.draw(st.sampled_from(FIXED))
    fixed = cdr._fixed(cls)
    assert fixed is not None
    head = fixed.layouts["<"].size
    n = data.draw(st.integers(0, 6))
    size = fixed.element.size if fixed.element is not None else 0
    body = bytearray(data.draw(st.binary(min_size=head, max_size=head)))
    if fixed.element is not None:
        struct.pack_into("<I" if endian == "little" else ">I", body, head - 4, n)
        body += bytes(-head % size if n else 0) + data.draw(st.binary(min_size=n * size, max_size=n * size))
    cut = data.draw(st.sampled_from([0, 0, 0, -1, 1]))
    raw = bytes(body[:cut] if cut < 0 else body + bytes(cut))
    codec = cdr.codec_for(cls)
    try:
        want = codec.walk(raw, endian)
    except cdr.CdrError as e:
        try:
            codec.decode(raw, endian)
        except cdr.CdrError as f:
            assert str(f) == str(e)
            return
        raise AssertionError(f"the fixed path took what the walk refuses: {e}") from None
    got = codec.decode(raw, endian)
    assert type(got) is type(want) and cdr.encode(got, endian) == cdr.encode(want, endian)


def test_a_timed_long_seq_decodes_into_a_writable_native_array() -> None:
    v = RTC.TimedLongSeq(RTC.Time(3, 4), np.arange(1081, dtype="i4"))
    for endian in ("little", "big"):
        got = cdr.decode(RTC.TimedLongSeq, cdr.encode(v, endian), endian)
        assert got.tm == v.tm and got.data.dtype == np.dtype("i4") and np.array_equal(got.data, v.data)
        got.data[0] = 7  # a copy, not a view of the body


def test_the_stored_probe_fires_once_the_datum_is_readable_and_only_for_data_taken(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """bench/corba.py measures the far end at OpenRTM's delivery point (the datum in the buffer when put
    returns) with the probe stage "stored": at that moment the datum must already be in the servant's backlog
    (the reader's next look takes it in), its body the one put; a put refused (do_nothing, buffer full) is
    not "stored"; a probe that raises there is logged and the put still answers PORT_OK."""
    from rtcpy.corba import cdr_transport

    seen: list[tuple[str, bytes, list[int]]] = []
    servants: list[Any] = []

    def probe(stage: str, body: bytes) -> None:
        seen.append((stage, body, [v.data for v, _, _ in servants[0].backlog]))
        if stage == "stored" and body == long_body(1):
            raise RuntimeError("a measurement's fault")

    monkeypatch.setattr(cdr_transport, "PROBE", probe)

    async def run() -> tuple[list[str], list[int]]:
        c = Longs("Longs0")
        conn, servant = inport_rig(c, {"dataport.buffer.length": 2, "dataport.buffer.write.full_policy": "do_nothing"})
        servants.append(servant)
        status = put_from_a_thread(servant, range(3))
        await settle()
        values = received(c.inp)
        conn.close()
        return status, values

    with transports_kept():
        status, values = asyncio.run(run())
    assert status == ["PORT_OK", "PORT_OK", "BUFFER_FULL"] and values == [0, 1]
    stored = [(body, backlog) for stage, body, backlog in seen if stage == "stored"]
    assert stored == [(long_body(0), [0]), (long_body(1), [0, 1])]
    assert [body for stage, body, _ in seen if stage == "arrived"] == [long_body(n) for n in range(3)]
