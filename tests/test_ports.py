"""Data ports and connectors: policies, fan-in/out, counters, listeners, type checks."""

from __future__ import annotations

import asyncio
import contextlib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rtcpy
from rtcpy import ConnectorProfile, DataFlowComponent, InPort, Listener, OutPort, PortError, connect
from rtcpy_idl import RTC


class Src(DataFlowComponent):
    out = OutPort(RTC.TimedLong)
    other = OutPort(RTC.TimedDouble)


class Dst(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


def v(i: int) -> RTC.TimedLong:
    return RTC.TimedLong(RTC.Time(i, 0), i)


def pair(**props: object) -> tuple[Src, Dst, object]:
    s, d = Src("S0"), Dst("D0")
    c = connect(s.out, d.inp, ConnectorProfile.from_properties(props))
    return s, d, c


def test_ports_are_per_instance() -> None:
    a, b = Dst("A"), Dst("B")
    assert a.inp is not b.inp and a.inp.owner is a and a.inp.full_name == "A.inp"


def test_type_mismatch_names_both_types() -> None:
    s, d = Src("S0"), Dst("D0")
    with pytest.raises(PortError, match=r"S0.other is RTC::TimedDouble, D0.inp is RTC::TimedLong"):
        connect(s.other, d.inp)


def test_flush_default_readback_and_is_new() -> None:
    s, d, c = pair()
    assert not d.inp.is_new() and d.inp.read() is None
    s.out.write(v(1))
    assert d.inp.is_new()
    assert d.inp.read().data == 1
    assert not d.inp.is_new()
    assert d.inp.read().data == 1  # readback: the last value again
    assert c.stats.read_empty == 2


def test_do_nothing_empty_policy_returns_none() -> None:
    s, d, _ = pair(**{"dataport.buffer.read.empty_policy": "do_nothing"})
    s.out.write(v(1))
    d.inp.read()
    assert d.inp.read() is None


def test_overwrite_counts_every_lost_sample() -> None:
    s, d, c = pair(buffer_length=3)
    for i in range(10):
        s.out.write(v(i))
    assert c.stats.overwritten == 7
    assert [d.inp.read().data for _ in range(3)] == [7, 8, 9]
    assert c.stats.written == 10 and c.stats.read == 3


def test_do_nothing_full_policy_keeps_oldest_and_counts_drops() -> None:
    s, d, c = pair(buffer_length=2, full_policy="do_nothing")
    for i in range(5):
        s.out.write(v(i))
    assert c.stats.dropped == 3
    assert [d.inp.read().data for _ in range(2)] == [0, 1]


def test_block_full_policy_waits_then_times_out(vrun) -> None:
    async def main() -> None:
        s, d, c = pair(buffer_length=1, full_policy="block", write_timeout=0.5)
        s.out.write(v(0))
        s.out.write(v(1))  # waits for room
        await asyncio.sleep(0.1)
        assert d.inp.read().data == 0
        await asyncio.sleep(0.01)  # the waiting datum moves in as soon as there is room
        assert d.inp.read().data == 1
        s.out.write(v(2))
        s.out.write(v(3))  # nobody reads: times out after 0.5 s
        await asyncio.sleep(1.0)
        assert c.stats.timeouts == 1
        assert d.inp.read().data == 2

    vrun(main())


def test_new_subscription_delivers_only_newest(vrun) -> None:
    async def main() -> None:
        s, d, c = pair(subscription="new")
        for i in range(5):
            s.out.write(v(i))
        assert not d.inp.is_new()  # delivered on the next loop iteration
        await asyncio.sleep(0)
        assert d.inp.read().data == 4
        assert c.stats.skipped == 4 and c.stats.delivered == 1

    vrun(main())


@pytest.mark.parametrize(
    ("policy", "expected_first", "skipped"),
    [("all", [0, 1, 2, 3], 0), ("fifo", [0], 0), ("new", [3], 3), ("skip", [0, 2], 2)],
)
def test_periodic_push_policies(vrun, policy: str, expected_first: list[int], skipped: int) -> None:
    async def main() -> None:
        s, d, c = pair(subscription="periodic", push_rate=10, push_policy=policy, skip_count=1)
        for i in range(4):
            s.out.write(v(i))
        await asyncio.sleep(0.15)  # one publisher period
        got = []
        while d.inp.is_new():
            got.append(d.inp.read().data)
        assert got == expected_first
        assert c.stats.skipped == skipped

    vrun(main())


def test_fan_out_and_fan_in_in_arrival_order() -> None:
    a, b = Src("A"), Src("B")
    d1, d2 = Dst("D1"), Dst("D2")
    connect(a.out, d1.inp)
    connect(a.out, d2.inp)
    connect(b.out, d1.inp)
    a.out.write(v(1))
    b.out.write(v(2))
    a.out.write(v(3))
    assert [d1.inp.read().data for _ in range(3)] == [1, 2, 3]
    assert d2.inp.read().data == 1 and d2.inp.read().data == 3


def test_fan_in_second_connector_is_seen_by_is_new() -> None:
    """OpenRTM-aist-Python's isNew looks only at the first connector; rtcpy looks at all."""
    a, b, d = Src("A"), Src("B"), Dst("D")
    connect(a.out, d.inp)
    connect(b.out, d.inp)
    b.out.write(v(7))
    assert d.inp.is_new() and d.inp.read().data == 7


def test_read_newest_marks_older_read() -> None:
    s, d, c = pair()
    for i in range(4):
        s.out.write(v(i))
    assert d.inp.read_newest().data == 3
    assert not d.inp.is_new() and c.stats.read == 1 and c.stats.superseded == 3


def test_listeners_receive_decoded_value_once() -> None:
    """Each listener is called once per event with the very object written (no copy, no second decode),
    and the connector it happened on."""
    s, d, c = pair(buffer_length=1)
    seen: list[tuple[str, object, object]] = []
    d.inp.add_listener(Listener.ON_RECEIVED, lambda con, x: seen.append(("rx", x, con)))
    d.inp.add_listener(Listener.ON_BUFFER_OVERWRITE, lambda con, x: seen.append(("ow", x, con)))
    d.inp.add_listener(Listener.ON_BUFFER_EMPTY, lambda con, x: seen.append(("empty", x, con)))
    one, two = v(1), v(2)
    s.out.write(one)
    s.out.write(two)
    assert d.inp.read() is two
    d.inp.read()
    assert [(k, x, con) for k, x, con in seen] == [("rx", one, c), ("ow", two, c), ("rx", two, c), ("empty", None, c)]
    assert seen[0][1] is one and seen[1][1] is two and seen[2][1] is two


def test_await_next_and_timeout(vrun) -> None:
    async def main() -> None:
        s, d, _ = pair(empty_policy="block", read_timeout=0.2)
        asyncio.get_running_loop().call_later(0.1, s.out.write, v(5))
        assert (await d.inp.next()).data == 5
        with pytest.raises(TimeoutError, match="D0.inp: no data within 0.2 s"):
            await d.inp.next()

    vrun(main())


@pytest.mark.parametrize(
    ("props", "message"),
    [
        ({"subscription": "sometimes"}, "subscription: 'sometimes': Input should be 'flush', 'new' or 'periodic'"),
        ({"dataport.buffer.length": "eight"}, "dataport.buffer.length: 'eight': Input should be a valid integer"),
        ({"buffer_length": 0}, "buffer_length: 0: Input should be greater than or equal to 1"),
        ({"dataport.bufer.length": 3}, "did you mean 'dataport.buffer.length'"),
        ({"bufer_length": 3}, "unknown connector property 'bufer_length'; known:"),
        ({"push_rate": 1e9}, "push_rate: 1000000000.0: Input should be less than or equal to 1000"),
        ({"push_rate": "nan"}, "push_rate: 'nan': Input should be a finite number"),
        ({"dataport.inport.buffer.length": 0}, "dataport.inport.buffer.length: 0: Input should be greater"),
        ({"write_timeout": -1}, "write_timeout: -1: Input should be greater than or equal to 0"),
        ({"dataport.interface_type": "x" * 100}, "at most 64 characters"),
    ],
)
def test_bad_properties_are_refused(props: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ConnectorProfile.from_properties(props)


def test_long_and_short_names_are_the_same_property() -> None:
    a = ConnectorProfile.from_properties({"dataport.subscription_type": "new", "dataport.buffer.length": "1"})
    b = ConnectorProfile.from_properties({"subscription": "new", "buffer_length": 1})
    assert a == b
    assert a.properties()["dataport.buffer.length"] == 1
    assert ConnectorProfile.from_properties({"endian": "little,big"}).endian == "little"


# -- the defects of issue 8 §1, one test each -------------------------------------------------------------
def test_block_keeps_fifo_order(vrun) -> None:
    """(1) buffer 1: write 0, write 1 waits, read, write 2 → reads 0, 1, 2 (was 0, 2, 1)."""

    async def main() -> None:
        s, d, c = pair(buffer_length=1, full_policy="block", write_timeout=1.0)
        s.out.write(v(0))
        s.out.write(v(1))
        assert d.inp.read().data == 0
        s.out.write(v(2))
        got = [d.inp.read().data, d.inp.read().data]
        assert [0, *got] == [0, 1, 2]
        assert c.stats.timeouts == 0

    vrun(main())


def test_pull_reads_from_the_writer_side() -> None:
    """(2) dataflow_type pull is implemented: data wait on the OutPort side, sized by dataport.outport.*."""
    s, d, c = pair(dataflow_type="pull", **{"dataport.outport.buffer.length": 2})
    assert c.profile.dataflow_type == "pull" and c.profile.outport.length == 2
    for i in range(3):
        s.out.write(v(i))
    assert c.stats.overwritten == 1
    assert [d.inp.read().data, d.inp.read().data] == [1, 2]


def test_empty_policy_is_the_ports_and_connectors_must_agree() -> None:
    """(3) read()/next() no longer take the empty policy of connectors[0] only: a disagreeing connector is
    refused, naming both values; agreeing ones share it."""
    a, b, d = Src("A"), Src("B"), Dst("D")
    connect(a.out, d.inp, ConnectorProfile.from_properties({"empty_policy": "do_nothing"}))
    with pytest.raises(PortError, match="empty_policy=do_nothing.*empty_policy=readback"):
        connect(b.out, d.inp)
    c2 = connect(b.out, d.inp, ConnectorProfile.from_properties({"empty_policy": "do_nothing"}))
    b.out.write(v(1))
    assert d.inp.read().data == 1 and d.inp.read() is None
    assert c2.stats.read_empty == 1


def test_read_newest_fires_buffer_read() -> None:
    """(4) read_newest fires ON_BUFFER_READ as read does."""
    s, d, c = pair()
    seen = []
    d.inp.add_listener(Listener.ON_BUFFER_READ, lambda con, x: seen.append((con, x.data)))
    s.out.write(v(1))
    s.out.write(v(2))
    assert d.inp.read_newest().data == 2
    assert seen == [(c, 2)]


def test_connectors_have_ids_and_duplicates_are_refused() -> None:
    """(5) every connector has an id; a second connector between the same ports is refused unless
    dataport.allow_dup_connection is YES (OpenRTM: PRECONDITION_NOT_MET)."""
    s, d = Src("S0"), Dst("D0")
    c1 = connect(s.out, d.inp, connector_id="first")
    assert c1.id == "first" and s.out.connector("first") is c1
    with pytest.raises(PortError, match="already connected \\(connector first\\)"):
        connect(s.out, d.inp)
    c2 = connect(s.out, d.inp, ConnectorProfile.from_properties({"dataport.allow_dup_connection": "YES"}))
    assert c2.id != c1.id and len(c2.id) == 36
    with pytest.raises(PortError, match="id 'first' is already used"):
        connect(s.out, d.inp, ConnectorProfile.from_properties({"allow_dup_connection": True}), connector_id="first")
    c1.close()
    assert s.out.connectors == [c2] and d.inp.connectors == [c2]


def test_superseded_scans_are_counted() -> None:
    """(6) data passed over by read_newest inside one cycle are counted (superseded), not lost silently."""
    s, d, c = pair()
    for i in range(5):
        s.out.write(v(i))
    d.inp.read_newest()
    assert c.stats.superseded == 4 and c.stats.read == 1


def test_a_failing_listener_does_not_reach_the_writer() -> None:
    """(10) a listener's exception is logged and counted; the writer's write() returns normally."""
    s, d, c = pair()

    def boom(con: object, x: object) -> None:
        raise RuntimeError("listener bug")

    d.inp.add_listener(Listener.ON_RECEIVED, boom)
    s.out.write(v(1))
    s.out.write(v(2))
    assert d.inp.listeners.errors == 2 and c.stats.delivered == 2


def test_observer_sees_every_written_datum_once_connected_or_not() -> None:
    s = Src("S0")
    seen: list[int] = []
    obs = s.out.observe(lambda x: seen.append(x.data))
    s.out.write(v(1))  # not connected
    d = Dst("D0")
    connect(s.out, d.inp)
    s.out.write(v(2))
    bad = s.out.observe(lambda x: 1 / 0)
    s.out.write(v(3))
    obs.close()
    s.out.write(v(4))
    assert seen == [1, 2, 3] and bad.errors == 2 and bad.calls == 2
    got = []
    d.inp.observe(lambda x: got.append(x.data))
    s.out.write(v(5))
    assert got == [5]


def test_openrtm_keys_are_carried_not_refused() -> None:
    p = ConnectorProfile.from_properties(
        {
            "dataport.data_type": "IDL:RTC/TimedLong:1.0",
            "dataport.corba_cdr.inport_ior": "IOR:0000",
            "dataport.serializer.cdr.endian": "big,little",
            "dataport.inport.buffer.length": "3",
            "dataport.outport.buffer.write.full_policy": "do_nothing",
            "dataport.buffer.length": "5",
        }
    )
    assert p.endian == "big" and p.inport.length == 3 and p.outport.length == 5
    assert p.outport.full_policy == "do_nothing" and p.inport.full_policy == "overwrite"
    assert p.extra == {"dataport.data_type": "IDL:RTC/TimedLong:1.0", "dataport.corba_cdr.inport_ior": "IOR:0000"}
    assert p.properties()["dataport.data_type"] == "IDL:RTC/TimedLong:1.0"


_POLICY = st.fixed_dictionaries(
    {
        "subscription": st.sampled_from(["flush", "new", "periodic"]),
        "dataflow_type": st.sampled_from(["push", "pull"]),
        "push_policy": st.sampled_from(["all", "fifo", "skip", "new"]),
        "skip_count": st.integers(0, 3),
        "buffer_length": st.integers(1, 4),
        "full_policy": st.sampled_from(["overwrite", "do_nothing", "block"]),
        "write_timeout": st.sampled_from([0.0, 0.05, 0.5]),
        "push_rate": st.sampled_from([5.0, 50.0, 500.0]),
    }
)


@settings(max_examples=60, deadline=None)
@given(
    policies=st.lists(_POLICY, min_size=1, max_size=4),
    script=st.lists(st.tuples(st.sampled_from(["w", "r", "n", "s", "x"]), st.integers(0, 3)), max_size=40),
)
def test_counters_account_for_every_datum(policies: list[dict[str, object]], script: list[tuple[str, int]]) -> None:
    """Property: under random policies, fan-in and fan-out, every datum written is accounted for:
    written = read + superseded + overwritten + skipped + dropped + timeouts + send_failed + closed_lost
              + pending + blocked + buffered."""
    srcs = [Src(f"S{i}") for i in range(2)]
    dsts = [Dst(f"D{i}") for i in range(2)]
    conns = []
    for k, props in enumerate(policies):
        props = {**props, "allow_dup_connection": True}
        with contextlib.suppress(PortError):  # an empty side that disagrees is refused: fine here
            conns.append(connect(srcs[k % 2].out, dsts[(k // 2) % 2].inp, ConnectorProfile.from_properties(props)))

    def check() -> None:
        for c in conns:
            st_ = c.stats
            fates = (
                st_.read + st_.superseded + st_.overwritten + st_.skipped + st_.dropped + st_.timeouts
                + st_.send_failed + st_.closed_lost + c.pending + c.blocked + c.buffered
            )  # fmt: skip
            assert st_.written == fates, (c.profile, st_, c.pending, c.blocked, c.buffered)

    async def main() -> None:
        n = 0
        for op, arg in script:
            if op == "w":
                srcs[arg % 2].out.write(v(n))
                n += 1
            elif op == "r":
                dsts[arg % 2].inp.read()
            elif op == "n":
                dsts[arg % 2].inp.read_newest()
            elif op == "s":
                await asyncio.sleep(0.01 * (arg + 1))
            elif op == "x" and conns:
                conns[arg % len(conns)].close()
            check()
        await asyncio.sleep(1.0)
        check()

    rtcpy.run(main(), clock="virtual")
