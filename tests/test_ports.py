"""Data ports and connectors: policies, fan-in/out, counters, listeners, type checks."""

from __future__ import annotations

import asyncio

import pytest

from idl_types import RTC
from rtcpy import ConnectorProfile, DataFlowComponent, InPort, Listener, OutPort, PortError, connect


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
    assert not d.inp.is_new() and c.stats.read == 4


def test_listeners_receive_decoded_value_once() -> None:
    s, d, _ = pair(buffer_length=1)
    seen: list[tuple[str, int]] = []
    d.inp.add_listener(Listener.ON_RECEIVED, lambda c, x: seen.append(("rx", x.data)))
    d.inp.add_listener(Listener.ON_BUFFER_OVERWRITE, lambda c, x: seen.append(("ow", x.data)))
    d.inp.add_listener(Listener.ON_BUFFER_EMPTY, lambda c, x: seen.append(("empty", -1)))
    s.out.write(v(1))
    s.out.write(v(2))
    d.inp.read()
    d.inp.read()
    assert seen == [("rx", 1), ("ow", 2), ("rx", 2), ("empty", -1)]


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
        ({"subscription": "sometimes"}, "not one of flush, new, periodic"),
        ({"dataport.buffer.length": "eight"}, "not a whole number"),
        ({"buffer_length": 0}, "must be ≥ 1"),
        ({"dataport.bufer.length": 3}, "unknown connector property 'dataport.bufer.length'; known:"),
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
