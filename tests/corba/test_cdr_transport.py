"""The corba_cdr InPort half on real bytes: a TimedString put as OpenRTM-aist-Python sends it (ISO-8859-1) or as
UTF-8, per the connector's code set; bytes that do not decode are refused (PORT_ERROR) and counted, never raised."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import struct
import threading
import time
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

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


@contextlib.contextmanager
def transports_kept() -> Iterator[None]:
    """corba_cdr and the module's bounds stay what they were in this process (unregistered outside a CORBA
    front end), whatever a test patched."""
    from rtcpy._ports.transports import TRANSPORTS
    from rtcpy.corba import cdr_transport

    before = dict(TRANSPORTS)
    names = ("RECEIVE_BACKLOG", "RECEIVE_BACKLOG_BYTES", "RECEIVE_BUFFER_BYTES", "RECEIVE_WAITING",
             "RECEIVE_WAITING_BYTES")  # fmt: skip
    bounds = {name: getattr(cdr_transport, name) for name in names}
    try:
        yield
    finally:
        TRANSPORTS.clear()
        TRANSPORTS.update(before)
        for name, bound in bounds.items():
            setattr(cdr_transport, name, bound)


def inport_rig(component: DataFlowComponent, props: dict[str, Any]) -> tuple[Connector, Any]:
    """On the running loop: a corba_cdr connector into `component.inp` and its InPortCdr servant, as the
    handshake makes them (the servant published, then the connector built and attached)."""
    require_corba()
    from rtcpy.corba import cdr_transport, orb

    orb.root_poa()
    cdr_transport.register(asyncio.get_running_loop())
    conn = Connector(
        ConnectorProfile.from_properties({"dataport.interface_type": "corba_cdr", **props}),
        source="far.out",
        target=f"{component.instance_name}.inp",
    )
    servant = cdr_transport.make_inport_servant()
    cdr_transport.TRANSPORT.servants[cdr_transport.key(component.inp.full_name, conn.id)] = servant
    conn.inport = component.inp
    cdr_transport._build(conn, None, component.inp)
    component.inp._attach(conn)
    return conn, servant


def received(port: InPort[Any]) -> list[Any]:
    values = []
    while port.is_new():
        v = port.read()
        assert v is not None
        values.append(v.data)
    return values


async def settle() -> None:
    """Let the loop run what ORB threads handed it (a drain scheduled by call_soon_threadsafe)."""
    for _ in range(3):
        await asyncio.sleep(0)


@pytest.mark.parametrize(
    ("codeset", "raw", "text"),
    [
        (None, "héllo".encode("latin-1"), "héllo"),  # OpenRTM-aist-Python's default
        ("UTF-8", "héllo 日本語".encode(), "héllo 日本語"),
    ],
)
def test_put_decodes_per_the_code_set(codeset: str | None, raw: bytes, text: str) -> None:
    with transports_kept():
        got = asyncio.run(_put(codeset, [body(raw), body(b"\xff\xfe bad")]))
    assert got["values"][0] == text
    if codeset == "UTF-8":  # 0xff is no UTF-8: refused and counted; in ISO-8859-1 every byte is a character
        assert got["status"][1] == "PORT_ERROR" and got["decode_errors"] == 1 and len(got["values"]) == 1


async def _put(codeset: str | None, bodies: list[bytes]) -> dict[str, Any]:
    require_corba()
    from rtcpy.corba import cdr_transport

    cdr_transport.TRANSPORT.decode_errors = 0
    c = Strings("Strings0")
    conn, servant = inport_rig(c, {cdr_transport.CODESET_KEY: codeset} if codeset else {})
    statuses = await asyncio.to_thread(lambda: [str(servant.put(b)) for b in bodies])  # as an ORB thread does
    await settle()
    values = received(c.inp)
    conn.close()
    return {"status": statuses, "values": values, "decode_errors": cdr_transport.TRANSPORT.decode_errors}


class Longs(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


def long_body(n: int) -> bytes:
    return struct.pack("<IIi", 1, 2, n)


class Counted:
    """`loop.call_soon_threadsafe` counted (the wake-ups), and put back when done."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self.loop, self.real, self.wakeups = loop, loop.call_soon_threadsafe, 0

    def __call__(self, *args: Any) -> Any:
        self.wakeups += 1
        return self.real(*args)

    def __enter__(self) -> Counted:
        self.loop.call_soon_threadsafe = self  # type: ignore[method-assign]
        return self

    def __exit__(self, *exc: object) -> None:
        self.loop.call_soon_threadsafe = self.real  # type: ignore[method-assign]


def put_from_a_thread(servant: Any, values: Iterable[int]) -> list[str]:
    """Puts from one ORB-like thread while the loop is blocked (joined before returning): nothing drains."""
    statuses: list[str] = []
    t = threading.Thread(target=lambda: statuses.extend(str(servant.put(long_body(i))) for i in values))
    t.start()
    t.join()
    return statuses


@pytest.mark.parametrize("policy", ["overwrite", "do_nothing", "block"])
def test_puts_that_arrive_together_wake_the_loop_once_per_batch_and_keep_their_order(policy: str) -> None:
    """ORB threads put while the loop is busy (blocked here on purpose) into a port that is watched on arrival
    (an observer: without one the loop is not woken at all, test_receive_path.py): one wake-up for the whole
    batch, every value in order; a second batch after the drain wakes the loop again. Beyond the backlog's bound the
    connector's full policy decides, as at an OpenRTM InPort (openrtm-wire.md §6.4): overwrite keeps the newest
    and answers PORT_OK, do_nothing answers BUFFER_FULL, block BUFFER_TIMEOUT (write.timeout 0 here)."""
    with transports_kept():
        got = asyncio.run(_batches(policy))
    n, backlog = got["n"], got["backlog"]
    assert got["wakeups"] == 2, got["wakeups"]
    second = list(range(n, n + 3))
    if policy == "overwrite":
        # dropped from the backlog, never delivered: counted apart from the buffer's drops
        assert got["first"] == ["PORT_OK"] * n and got["backlog_overwritten"] == n - backlog
        assert got["overwritten"] == 0
        assert got["values"] == list(range(n - backlog, n)) + second
    else:
        refusal = "BUFFER_FULL" if policy == "do_nothing" else "BUFFER_TIMEOUT"
        assert got["first"] == ["PORT_OK"] * backlog + [refusal] * (n - backlog)
        assert got["values"] == list(range(backlog)) + second and got["overwritten"] == 0
        assert got["dropped" if policy == "do_nothing" else "timeouts"] == n - backlog
    assert got["second"] == ["PORT_OK"] * 3


async def _batches(policy: str) -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.RECEIVE_BACKLOG = backlog = 16
    n = backlog + 5
    c = Longs("Longs0")
    props = {"dataport.buffer.length": n + 3, "dataport.buffer.write.full_policy": policy,
             "dataport.buffer.write.timeout": 0}  # fmt: skip
    conn, servant = inport_rig(c, props)
    c.inp.observe(lambda v: None)  # something waits for each arrival: the loop is woken
    with Counted(asyncio.get_running_loop()) as counted:
        first = put_from_a_thread(servant, range(n))
        await settle()
        second = put_from_a_thread(servant, range(n, n + 3))  # a drain has run: this batch must wake it again
        await settle()
    values = received(c.inp)
    stats = conn.stats
    conn.close()
    return {"n": n, "backlog": backlog, "wakeups": counted.wakeups, "first": first, "second": second,
            "values": values, "overwritten": stats.overwritten, "dropped": stats.dropped,
            "timeouts": stats.timeouts, "backlog_overwritten": stats.backlog_overwritten}  # fmt: skip


def test_the_backlog_is_bounded_in_bytes_too() -> None:
    """A backlog of few but large bodies is bounded by RECEIVE_BACKLOG_BYTES: under overwrite the oldest go."""
    with transports_kept():
        got = asyncio.run(_bytes_bound())
    assert got["status"] == ["PORT_OK"] * 10 and got["values"] == [7, 8, 9] and got["backlog_overwritten"] == 7


async def _bytes_bound() -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.RECEIVE_BACKLOG_BYTES = 3 * len(long_body(0))  # three bodies fit
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 10})
    status = put_from_a_thread(servant, range(10))
    await settle()
    got = {"status": status, "values": received(c.inp), "backlog_overwritten": conn.stats.backlog_overwritten}
    conn.close()
    return got


def test_a_blocked_put_waits_for_the_drain_and_is_stored() -> None:
    """full_policy block: a put that finds the backlog full waits (on its ORB thread) until the loop drains,
    then answers PORT_OK; nothing lost, order kept."""
    with transports_kept():
        got = asyncio.run(_blocked())
    assert got["status"] == ["PORT_OK"] * 3 and got["values"] == [0, 1, 2]


async def _blocked() -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.RECEIVE_BACKLOG = 2
    c = Longs("Longs0")
    props = {"dataport.buffer.write.full_policy": "block", "dataport.buffer.write.timeout": 60}
    conn, servant = inport_rig(c, props)
    waiting = asyncio.ensure_future(asyncio.to_thread(lambda: [str(servant.put(long_body(i))) for i in range(3)]))
    while not waiting.done():  # the third put waits until the loop runs the drain the first one scheduled
        await asyncio.sleep(0.01)
    status = await waiting
    await settle()
    got = {"status": status, "values": received(c.inp)}
    conn.close()
    return got


def test_a_put_blocked_when_the_connector_closes_answers_port_error_at_once() -> None:
    """full_policy block, a write.timeout of 60 s: a put waiting for room when the connector closes is woken by
    the close (which empties the backlog: its datum closed_lost) and answers PORT_ERROR, as every put after the
    close; it is not counted a timeout (the room came, the connector did not stay). `_make_room` needs no check
    of `closed` for this (it had one that no put could reach: the backlog is empty once closed)."""
    with transports_kept():
        got = asyncio.run(_closed_while_blocked())
    assert got == {"waited": True, "status": "PORT_ERROR", "woken": True, "timeouts": 0, "closed_lost": 1}, got


async def _closed_while_blocked() -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.RECEIVE_BACKLOG = 1
    c = Longs("Longs0")
    props = {"dataport.buffer.write.full_policy": "block", "dataport.buffer.write.timeout": 60}
    conn, servant = inport_rig(c, props)
    assert put_from_a_thread(servant, [0]) == ["PORT_OK"]  # the backlog full; its drain waits for the loop
    status: list[str] = []
    t = threading.Thread(target=lambda: status.append(str(servant.put(long_body(1)))))
    t.start()
    waited = False
    for _ in range(10_000):  # the loop stays blocked until the put waits on the backlog's condition
        with servant.lock:
            waited = bool(servant.lock._waiters)  # type: ignore[attr-defined]
        if waited:
            break
        time.sleep(0.001)
    conn.close()
    t.join(30)
    return {
        "waited": waited,
        "status": status[0] if status else None,
        "woken": not t.is_alive(),
        "timeouts": conn.stats.timeouts,
        "closed_lost": conn.stats.closed_lost,
    }


def test_puts_after_the_loop_has_closed_answer_port_error() -> None:
    """Nothing will ever drain the backlog of a closed loop: every put says PORT_ERROR (not only the first),
    and a wake-up that could not be scheduled takes its value back and leaves no drain marked pending."""
    with transports_kept():
        got = asyncio.run(_closing())
    assert got["refused"] == ("PORT_ERROR", 0, False), got
    assert got["after"] == ["PORT_ERROR", "PORT_ERROR"]


async def _closing() -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {})
    c.inp.observe(lambda v: None)  # watched on arrival: the put wakes the loop (else it wakes nothing)
    loop = asyncio.get_running_loop()

    def closing(*args: Any) -> Any:
        raise RuntimeError("Event loop is closed")  # the loop closes between the check and the wake-up

    loop.call_soon_threadsafe = closing  # type: ignore[method-assign]
    try:
        status = str(servant.put(long_body(1)))
    finally:
        del loop.call_soon_threadsafe  # the class's method again
    refused = (status, len(servant.backlog), servant.woken)
    other = asyncio.new_event_loop()
    from rtcpy.corba import cdr_transport

    cdr_transport.TRANSPORT.loop = other
    other.close()
    after = [str(servant.put(long_body(i))) for i in (2, 3)]
    cdr_transport.TRANSPORT.loop = loop
    conn.close()
    return {"refused": refused, "after": after}


@settings(max_examples=15, deadline=None)
@given(
    per_thread=st.lists(st.integers(1, 60), min_size=1, max_size=4),
    backlog=st.integers(1, 8),
    policy=st.sampled_from(["do_nothing", "overwrite"]),
)
def test_concurrent_puts_arrive_in_per_thread_order(per_thread: list[int], backlog: int, policy: str) -> None:
    """N threads put while the loop runs: under do_nothing every value answered PORT_OK arrives, once; under
    overwrite every one is answered PORT_OK and what arrives is in each thread's order (the oldest dropped)."""
    with transports_kept():
        got = asyncio.run(_concurrent(per_thread, backlog, policy))
    for t, statuses in enumerate(got["status"]):
        ok = [t * 1000 + i for i, s in enumerate(statuses) if s == "PORT_OK"]
        arrived = [v for v in got["values"] if v // 1000 == t]
        assert arrived == sorted(arrived)  # per-thread order
        if policy == "do_nothing":
            assert arrived == ok and set(statuses) <= {"PORT_OK", "BUFFER_FULL"}
        else:
            assert statuses == ["PORT_OK"] * len(statuses) and set(arrived) <= set(ok)
    total = sum(per_thread)
    assert len(got["values"]) + got["overwritten"] + got["dropped"] == total


async def _concurrent(per_thread: list[int], backlog: int, policy: str) -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.RECEIVE_BACKLOG = backlog
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 10000, "dataport.buffer.write.full_policy": policy})

    def sender(t: int, n: int) -> list[str]:
        return [str(servant.put(long_body(t * 1000 + i))) for i in range(n)]

    status = await asyncio.gather(*(asyncio.to_thread(sender, t, n) for t, n in enumerate(per_thread)))
    await settle()
    got = {"status": status, "values": received(c.inp),
           "overwritten": conn.stats.overwritten + conn.stats.backlog_overwritten,
           "dropped": conn.stats.dropped}  # fmt: skip
    conn.close()
    return got


class _Lines(logging.Handler):
    """The records of rtcpy.corba.cdr, kept while attached."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)

    def __enter__(self) -> _Lines:
        logging.getLogger("rtcpy.corba.cdr").addHandler(self)
        return self

    def __exit__(self, *_: object) -> None:
        logging.getLogger("rtcpy.corba.cdr").removeHandler(self)


class _Clock:
    """A clock [s] that moves only when told."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_a_flood_of_malformed_puts_is_logged_once_counted_and_summed_up() -> None:
    """4 threads putting b"" (no TimedLong decodes from it) 2,500 times each: every put answers PORT_ERROR and
    is counted in the connector's stats (`refused`, as `rtcpy cat` shows them); the log has one line for it,
    not 10,000. An oversize put is another reason: one line of its own. Once the summary interval has passed,
    the next refusal logs one summary with the count; a good put still goes through."""
    with transports_kept(), _Lines() as lines:
        got = asyncio.run(_flood())
    texts = [r.getMessage() for r in lines.records]
    assert got["status"] == {"PORT_ERROR"} and got["after"] == "PORT_OK" and got["values"] == [7], got
    assert got["refused"] == 10_002 and got["described"] == 10_002 and got["decode_errors"] == 10_001
    first = [t for t in texts if "a put does not decode" in t]
    large = [t for t in texts if "a put is too large" in t]
    summaries = [t for t in texts if "more puts refused" in t]
    assert len(first) == 1 and len(large) == 1 and len(summaries) == 1 and len(texts) == 3, texts
    assert "10000 more puts refused in the last 10 s (does not decode x10000); 10002 in all" in summaries[0]


async def _flood() -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.TRANSPORT.decode_errors = 0
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 10})
    clock = _Clock()
    servant.refusals.clock = clock
    servant.refusals._last = clock.now

    def hammer() -> set[str]:
        return {str(servant.put(b"")) for _ in range(2_500)}

    results = await asyncio.gather(*(asyncio.to_thread(hammer) for _ in range(4)))
    bound, cdr_transport.RECEIVE_BACKLOG_BYTES = cdr_transport.RECEIVE_BACKLOG_BYTES, 8
    status = set().union(*results) | {str(servant.put(b"\0" * 9))}
    cdr_transport.RECEIVE_BACKLOG_BYTES = bound
    clock.now = cdr_transport.REFUSAL_SUMMARY_S
    status |= {str(servant.put(b""))}
    after = str(await asyncio.to_thread(servant.put, long_body(7)))
    await settle()
    got = {
        "status": status,
        "after": after,
        "values": received(c.inp),
        "refused": conn.stats.refused,
        "described": conn.describe()["stats"]["refused"],
        "decode_errors": cdr_transport.TRANSPORT.decode_errors,
    }
    conn.close()
    return got


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(["a", "b", "c"]), st.floats(0, 25)), max_size=60))
def test_refusal_log_lines_are_few_and_every_refusal_is_accounted_for(events: list[tuple[str, float]]) -> None:
    """Any sequence of refusals (reason, seconds since the previous one): `total` counts each; the first of
    each reason is one line; summaries come at least `interval` apart; and the refusals in the first lines,
    in the summaries and still pending add up to the total (none is lost from the count)."""
    require_corba()
    from rtcpy.corba.cdr_transport import RefusalLog

    clock = _Clock()
    refusals = RefusalLog("conn", interval=10.0, clock=clock)
    with _Lines() as lines:
        for reason, dt in events:
            clock.now += dt
            refusals.note(reason, "detail")
    assert refusals.total == len(events)
    firsts = [r for r in lines.records if "more are counted" in r.getMessage()]
    summaries = [r for r in lines.records if "more puts refused" in r.getMessage()]
    assert len(firsts) == len({reason for reason, _ in events}) and len(firsts) + len(summaries) == len(lines.records)
    times = [r.created for r in summaries]
    assert times == sorted(times)
    summed = sum(int(r.args[1]) for r in summaries)  # type: ignore[index]
    assert len(firsts) + summed + sum(refusals._since.values()) == len(events)
    # at most one summary per interval of the (virtual) clock since the first refusal
    assert len(summaries) <= clock.now / 10.0 + 1


# --- RTC::Time with nsec >= 1e9 (issue 10) ------------------------------------------------------------------
class Obstacles(DataFlowComponent):
    inp = InPort(RTC.TimedObstacles)


def test_a_time_whose_nsec_is_not_below_1e9_is_refused_as_a_bad_datum() -> None:
    """Bytes from omniORB's cdrMarshal (what an OpenRTM-aist-Python peer puts) of a TimedLong whose tm.nsec is
    1e9 or more, and of a TimedObstacles with one such stamp in its sequence: each put answers PORT_ERROR, is
    counted in the connector's `refused` and logged once for the reason (as every refused put); 999,999,999 ns
    and a good datum after them go through. OpenRTM takes them as they come: rtcpy refuses (README)."""
    with transports_kept(), _Lines() as lines:
        got = asyncio.run(_bad_times())
    assert got["longs"] == ["PORT_ERROR", "PORT_ERROR", "PORT_OK", "PORT_OK"], got
    assert got["long_values"] == [(999_999_999, 3), (0, 4)] and got["long_refused"] == 2
    assert got["obstacles"] == ["PORT_ERROR", "PORT_OK"] and got["obstacle_refused"] == 1, got
    texts = [r.getMessage() for r in lines.records]
    bad = [t for t in texts if "a put has a bad time" in t]
    assert len(bad) == 2, texts  # one line per connector for the reason; the second refusal only counted
    assert "tm.nsec = 1000000000 ns, not below 1e9" in bad[0], bad
    assert "obstacles[1].tm.nsec = 4294967295 ns, not below 1e9" in bad[1], bad


async def _bad_times() -> dict[str, Any]:
    import omniORB

    from rtcpy.corba import stubs

    got: dict[str, Any] = {}
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {"dataport.buffer.length": 10})
    tc = stubs.typecode("IDL:RTC/TimedLong:1.0")
    stamps = [(1, 1_000_000_000, 1), (1, 4_294_967_295, 2), (1, 999_999_999, 3), (2, 0, 4)]
    bodies = [omniORB.cdrMarshal(tc, stubs.to_stub(RTC.TimedLong(RTC.Time(s, ns), n)), True) for s, ns, n in stamps]
    got["longs"] = await asyncio.to_thread(lambda: [str(servant.put(b)) for b in bodies])
    await settle()
    values = []
    while c.inp.is_new():
        v = c.inp.read()
        values.append((v.tm.nsec, v.data))
    got["long_values"], got["long_refused"] = values, conn.stats.refused
    conn.close()
    o = Obstacles("Obstacles0")
    conn, servant = inport_rig(o, {})
    tc = stubs.typecode("IDL:RTC/TimedObstacles:1.0")
    good = RTC.TimedObstacles.from_xyr(np.array([[1.0, 2.0, 0.1], [3.0, 4.0, 0.2]]), RTC.Time(5, 6))
    broken = RTC.TimedObstacles.from_xyr(good.xyr, RTC.Time(5, 6))
    broken.obstacles["tm"]["nsec"][1] = 4_294_967_295
    bodies = [omniORB.cdrMarshal(tc, stubs.to_stub(v), True) for v in (broken, good)]
    got["obstacles"] = await asyncio.to_thread(lambda: [str(servant.put(b)) for b in bodies])
    got["obstacle_refused"] = conn.stats.refused
    conn.close()
    return got


@given(sec=st.integers(0, 2**32 - 1), nsec=st.integers(0, 2**32 - 1))
def test_time_fault_names_every_nsec_not_below_1e9_and_no_other(sec: int, nsec: int) -> None:
    require_corba()
    from rtcpy.corba.cdr_transport import time_fault

    fault = time_fault(RTC.TimedDoubleSeq(RTC.Time(sec, nsec), np.zeros(3)))
    assert (fault is not None) == (nsec >= 1_000_000_000)
    obstacles = RTC.TimedObstacles.from_xyr(np.zeros((4, 3)), RTC.Time(0, 0))
    obstacles.obstacles["tm"]["nsec"][2] = nsec
    assert (time_fault(obstacles) is not None) == (nsec >= 1_000_000_000)


# --- code sets: an unknown one is refused, the known ones named (issue 10) ----------------------------------
@pytest.mark.parametrize("name", ["EBCDIC", "latin-1", "", "UTF-16"])
def test_an_unknown_code_set_refuses_the_connector_naming_the_known_ones(name: str) -> None:
    """``dataport.serializer.cdr.codeset: EBCDIC`` was taken for ISO-8859-1 in silence: now the connector is not
    built (a ValueError naming ISO-8859-1 and UTF-8), and nothing is attached to the port."""
    with transports_kept():
        got = asyncio.run(_build_with_codeset(name))
    assert got["error"] is not None and "ISO-8859-1, UTF-8" in got["error"] and repr(name) in got["error"], got
    assert got["connectors"] == 0


@pytest.mark.parametrize(("name", "codeset"), [("utf-8", "UTF-8"), ("UTF8", "UTF-8"), ("iso-8859-1", "ISO-8859-1")])
def test_known_code_sets_are_taken_whatever_their_case(name: str, codeset: str) -> None:
    with transports_kept():
        got = asyncio.run(_build_with_codeset(name))
    assert got["error"] is None and got["codeset"] == codeset, got


async def _build_with_codeset(name: str) -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    c = Strings("Strings0")
    try:
        conn, servant = inport_rig(c, {cdr_transport.CODESET_KEY: name})
    except ValueError as e:
        return {"error": str(e), "connectors": len(c.inp.connectors)}
    got = {"error": None, "codeset": servant.codeset, "connectors": len(c.inp.connectors)}
    conn.close()
    return got


def test_rtcon_with_an_unknown_code_set_is_refused_by_rtcpy(
    running: Any, peers: Any, rtshell: Any, name_server: Any
) -> None:
    """The real rtcon from an OpenRTM-style peer to a running rtcpy with ``-p dataport.serializer.cdr.codeset=
    EBCDIC``: rtcpy answers BAD_PARAMETER before the peer makes its half, says why in its log (the known code
    sets named), and neither end keeps a connector; the same rtcon with UTF-8 connects."""
    run = running("corbacodeset")
    ns = f"/{name_server.endpoint}"
    src = peers("Codes", "--type", "TimedDouble")
    key = "dataport.serializer.cdr.codeset"
    refused = rtshell("rtcon", src.path + ":out", f"{ns}/Recorder0.rtc:inp", "-p", f"{key}=EBCDIC", check=False)
    assert refused.returncode != 0, refused.stdout
    run.wait_for(r"not a code set rtcpy speaks \(ISO-8859-1, UTF-8\)")
    assert src.path not in rtshell("rtcat", "-ll", f"{ns}/Recorder0.rtc:inp").stdout  # Scaler0's connector only
    assert "Connected to" not in rtshell("rtcat", "-ll", src.path + ":out").stdout
    # rtcpy's port first: its notify_connect refuses before the next port (the peer's) is asked, so the peer
    # never makes a half (without the check, the half was made and taken back when the build refused)
    taken_back = len(src.of("disconnected"))  # the peer's own half of the first rtcon, dropped by the peer
    first = rtshell("rtcon", f"{ns}/Recorder0.rtc:inp", src.path + ":out", "-p", f"{key}=EBCDIC", check=False)
    assert first.returncode != 0, first.stdout
    assert "Connected to" not in rtshell("rtcat", "-ll", src.path + ":out").stdout
    assert src.of("connected") == [] and len(src.of("disconnected")) == taken_back, src.events
    rtshell("rtcon", src.path + ":out", f"{ns}/Recorder0.rtc:inp", "-p", f"{key}=UTF-8")
    assert f"Connected to  {src.path}:out" in rtshell("rtcat", "-ll", f"{ns}/Recorder0.rtc:inp").stdout


# --- the servant's reply does not wait for the loop; a raising probe ends nothing (review of issue 10) -------
def test_a_put_that_wakes_the_loop_does_not_let_go_of_the_gil(monkeypatch: pytest.MonkeyPatch) -> None:
    """A ``time.sleep(0)`` after waking the loop made put's reply wait for the GIL until the woken loop's
    whole turn ended (or 5 ms): counted here, none is called on the servant's path, and the value arrives."""
    require_corba()
    from rtcpy.corba import cdr_transport

    sleeps: list[float] = []
    real = cdr_transport.time.sleep
    monkeypatch.setattr(cdr_transport.time, "sleep", lambda s: (sleeps.append(s), real(s))[1])
    with transports_kept():
        got = asyncio.run(_longs_put([7, 8]))
    assert got["values"] == [7, 8] and got["status"] == ["PORT_OK", "PORT_OK"]
    assert sleeps == []


async def _longs_put(values: list[int]) -> dict[str, Any]:
    c = Longs("Longs0")
    conn, servant = inport_rig(c, {})
    statuses = []
    for n in values:  # one at a time, each waking the loop
        statuses.append(await asyncio.to_thread(lambda n=n: str(servant.put(long_body(n)))))
        await settle()
    values_in = received(c.inp)
    conn.close()
    return {"status": statuses, "values": values_in}


class _Consumer:
    """A far InPortCdr as the sender thread sees it: each put's body kept, PORT_OK answered."""

    def __init__(self) -> None:
        self.bodies: list[bytes] = []
        self.got = threading.Event()

    def put(self, body: bytes) -> Any:
        from rtcpy.corba import stubs

        self.bodies.append(body)
        if len(self.bodies) == 2:
            self.got.set()
        return stubs.openrtm().OpenRTM.PORT_OK


def test_a_raising_probe_does_not_end_the_sender_thread(monkeypatch: pytest.MonkeyPatch) -> None:
    """`cdr_transport.PROBE` was called outside the sender thread's ``try``: a probe that raises ended the
    thread, leaving the connector up and silent. Now it is logged and both data are put."""
    require_corba()
    from rtcpy import cdr
    from rtcpy.corba import cdr_transport

    def probe(stage: str, body: bytes) -> None:
        raise RuntimeError(f"probe at {stage}")

    monkeypatch.setattr(cdr_transport, "PROBE", probe)

    async def run() -> tuple[list[bytes], bool]:
        conn = Connector(ConnectorProfile.from_properties({"dataport.interface_type": "corba_cdr"}),
                         source="here.out", target="far.inp")  # fmt: skip
        consumer = _Consumer()
        sender = cdr_transport._Sender(conn, consumer, True, cdr.code_set_named("ISO-8859-1"))
        for n in (1, 2):
            sender.send(RTC.TimedLong(RTC.Time(0, 0), n))
        got = await asyncio.to_thread(consumer.got.wait, 10.0)
        alive = sender.thread.is_alive()
        sender.stop()
        return consumer.bodies, got and alive

    bodies, ok = asyncio.run(run())
    assert ok and bodies == [struct.pack("<IIi", 0, 0, n) for n in (1, 2)]
