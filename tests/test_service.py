"""The system service, in process, on the virtual clock: what every front end (socket, CORBA, recorder) calls."""

from __future__ import annotations

import asyncio
import itertools
import re
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rtcpy import ConfigModel, DataFlowComponent, InPort, Listener, OutPort, ServiceProvider, load_system, param
from rtcpy._system.service import Datum, SystemService, SystemServiceError
from rtcpy_idl import RTC
from rtcpy_idl.lrf import LRFInfo

SYSTEM = """\
name: svc
contexts:
  main: {type: periodic, rate: 20}
components:
  Source0: {type: ConstantSource, config: {value: 1.0, step: 1.0}}
  Slow0: {type: 'tests.test_service:SlowCycle'}
  Sink0: {type: Recorder}
  Info0: {type: 'tests.test_service:InfoProvider'}
connections:
  - {from: Source0.out, to: Slow0.inp, id: c1}
  - {from: Slow0.out, to: Sink0.inp, id: c2}
"""


class SlowCycle(DataFlowComponent):
    """Passes data on; each cycle awaits 10 ms in the middle, so a change that did not wait for the cycle's
    end would land inside it. Records the order of cycle starts, ends and connects."""

    inp = InPort(RTC.TimedDouble)
    out = OutPort(RTC.TimedDouble)

    class Config(ConfigModel):
        pause: float = param(0.01, ge=0, le=1, unit="s", description="await inside each cycle")

    def on_initialize(self) -> None:
        self.trace: list[str] = []
        self.inp.add_listener(Listener.ON_CONNECT, lambda *_: self.trace.append("connect"))
        self.inp.add_listener(Listener.ON_DISCONNECT, lambda *_: self.trace.append("disconnect"))

    async def on_execute(self, ec_id: int) -> None:
        self.trace.append("start")
        await asyncio.sleep(self.config.pause)
        while self.inp.is_new():
            v = self.inp.read()
            assert v is not None
            self.out.write(v)
        self.trace.append("end")


class _Info:
    def getTotalScanPoints(self) -> int:
        return 1081

    def getResolution(self) -> float:
        raise ZeroDivisionError("no scan yet")

    def getOffsetFOV(self) -> float:
        return 0.0


class InfoProvider(DataFlowComponent):
    LRF = ServiceProvider(LRFInfo)

    def on_initialize(self) -> None:
        self.LRF.register(_Info())


def build(tmp_path: Path, text: str = SYSTEM) -> Any:
    f = tmp_path / "svc.yaml"
    f.write_text(text)
    return load_system(f)


async def started(tmp_path: Path, **kw: Any) -> tuple[Any, SystemService]:
    system = build(tmp_path)
    service = SystemService(system, **kw)
    await system.start()
    service.started()
    return system, service


async def within(fut: Any, seconds: float = 10.0) -> Any:
    async with asyncio.timeout(seconds):
        return await fut


async def stop(system: Any, service: SystemService) -> None:
    await service.close()
    await system.stop()


def test_profile_has_connector_ids_counters_configuration_and_context(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        await asyncio.sleep(0.5)
        ls = await service.handle("ls", {})
        assert [r["instance"] for r in ls] == ["Source0", "Slow0", "Sink0", "Info0"]
        p = await service.handle("profile", {"instance": "Slow0"})
        inp = next(x for x in p["ports"] if x["name"] == "inp")
        assert inp["type"] == "RTC::TimedDouble" and inp["observers"] == 0
        (conn,) = inp["connectors"]
        assert conn["id"] == "c1" and conn["from"] == "Source0.out" and conn["to"] == "Slow0.inp"
        assert conn["stats"]["written"] >= 5 and "dataport.buffer.length" in conn["properties"]
        assert p["configuration"]["sets"] == {"default": {}} and p["config"] == {"pause": 0.01}
        ec = p["execution_context"]
        assert ec["kind"] == "periodic" and ec["rate"] == 20 and ec["stats"]["cycles"] >= 5
        info = await service.handle("cat", {"instance": "Info0"})
        lrf = next(x for x in info["ports"] if x["name"] == "LRF")
        assert lrf["operations"][0] == "getTotalScanPoints() -> short"
        await stop(system, service)

    vrun(main())


def test_a_second_connector_of_a_pair_needs_allow_dup(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        pair = {"source": "Source0.out", "target": "Slow0.inp"}
        with pytest.raises(SystemServiceError, match=r"PRECONDITION_NOT_MET.*connector c1.*allow_dup_connection"):
            await service.handle("con", pair)
        assert len(system.connectors) == 2
        dup = await service.handle(
            "con", {**pair, "properties": {"dataport.allow_dup_connection": "YES"}, "connector_id": "c3"}
        )
        named = await service.handle(
            "con", {**pair, "properties": {"allow_dup_connection": "YES", "buffer_length": 2}, "connector_id": "mine"}
        )
        assert dup["id"] == "c3" and named["id"] == "mine"
        assert named["properties"]["dataport.buffer.length"] == 2
        with pytest.raises(SystemServiceError, match="id 'c1' is already used"):
            await service.handle("con", {**pair, "properties": {"allow_dup_connection": "YES"}, "connector_id": "c1"})
        # by id: exactly one goes, its counters with it
        assert await service.handle("dis", {"connector_id": "c3"}) == {"removed": ["c3"]}
        with pytest.raises(SystemServiceError, match="no connector 'c3'; connectors: c1, c2, mine"):
            await service.handle("dis", {"connector_id": "c3"})
        # by ports: all of the pair, their ids said
        assert await service.handle("dis", pair) == {"removed": ["c1", "mine"]}
        with pytest.raises(SystemServiceError, match="are not connected"):
            await service.handle("dis", pair)
        with pytest.raises(SystemServiceError, match="not both"):
            await service.handle("dis", {**pair, "connector_id": "c2"})
        await stop(system, service)

    vrun(main())


def test_connect_and_disconnect_wait_for_the_running_cycle_to_end(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        slow = system.components["Slow0"]
        for _ in range(5):
            while not slow.trace or slow.trace[-1] != "start":  # a cycle is inside its await
                await asyncio.sleep(0.001)
            await service.handle(
                "con", {"source": "Source0.out", "target": "Slow0.inp", "properties": {"allow_dup_connection": "YES"}}
            )
            while not slow.trace or slow.trace[-1] != "start":
                await asyncio.sleep(0.001)
            await service.handle("dis", {"connector_id": system.connectors[-1].id})
        assert slow.trace[0] == "connect"  # the system's own connection, made after on_initialize
        changes = [i for i, t in enumerate(slow.trace) if t in ("connect", "disconnect") and i > 0]
        assert len(changes) == 10
        for i in changes:  # never between a cycle's start and its end
            before = [t for t in slow.trace[:i] if t in ("start", "end")]
            assert before[-1] == "end", slow.trace
        await stop(system, service)

    vrun(main())


def test_observe_gives_every_datum_once_in_order_then_lets_the_port_go(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        port = system.components["Source0"].port("out")
        got: list[Datum] = []
        sub = await service.subscribe({"port": "Source0.out", "count": 30}, lambda d: got.append(d) or True)
        assert len(port._observers) == 1  # one observer of the port for every subscriber
        assert await within(sub.done) == "count"
        seqs = [d.seq for d in got]
        values = [d.value.data for d in got]
        assert len(got) == 30 and seqs == list(range(seqs[0], seqs[0] + 30))
        assert all(b - a == 1.0 for a, b in itertools.pairwise(values))
        assert sub.stats() == {"port": "Source0.out", "sent": 30, "dropped": 0, "dropped_upstream": 0}
        await asyncio.sleep(0.2)  # the observer is removed between cycles
        assert port._observers == () and service.observed() == {}
        await stop(system, service)

    vrun(main())


def test_observe_an_inport_sees_what_each_connector_delivers(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        got: list[float] = []
        sub = await service.subscribe({"port": "Sink0.inp", "count": 5}, lambda d: got.append(d.value.data) or True)
        await within(sub.done)
        assert len(got) == 5 and got == sorted(got)
        await asyncio.sleep(0.2)
        assert system.components["Sink0"].port("inp")._observers == ()
        await stop(system, service)

    vrun(main())


def test_many_subscribers_share_one_observer_and_a_slow_one_only_loses_its_own(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        fast: list[list[int]] = [[] for _ in range(100)]
        subs = [
            await service.subscribe({"port": "Source0.out"}, lambda d, mine=mine: mine.append(d.seq) or True)
            for mine in fast
        ]
        slow = await service.subscribe({"port": "Source0.out"}, lambda d: False)  # never has room
        assert service.observed()["Source0.out"]["subscribers"] == 101
        await asyncio.sleep(1.0)
        # every subscriber got every datum from when it joined, without a gap, up to the same last one
        assert all(f == list(range(f[0], f[-1] + 1)) and f[-1] == fast[0][-1] and len(f) >= 15 for f in fast)
        assert slow.dropped >= 15 and slow.sent == 0
        stats = system.contexts["main"].stats
        assert stats.missed_deadlines == 0 and system.components["Source0"].lifecycle_state.value == "ACTIVE"
        for s in [*subs, slow]:
            s.close()
        await asyncio.sleep(0.2)
        assert service.observed() == {}
        await stop(system, service)

    vrun(main())


def test_a_failing_subscriber_ends_alone_and_never_reaches_the_writer(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)

        def broken(d: Datum) -> bool:
            raise RuntimeError("front end bug")

        bad = await service.subscribe({"port": "Source0.out"}, broken)
        good: list[int] = []
        ok = await service.subscribe({"port": "Source0.out", "count": 10}, lambda d: good.append(d.seq) or True)
        assert await within(bad.done) == "failed"
        assert await within(ok.done) == "count" and len(good) == 10
        assert system.components["Source0"].lifecycle_state.value == "ACTIVE"
        await stop(system, service)

    vrun(main())


def test_close_ends_every_stream_as_stopped(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        sub = await service.subscribe({"port": "Slow0.out"}, lambda d: True)
        await service.close()
        assert sub.done.result() == "stopped" and service.observed() == {}
        assert "write" not in vars(system.components["Slow0"].port("out"))
        with pytest.raises(SystemServiceError, match="stopping"):
            await service.handle("act", {"instance": "Sink0"})
        with pytest.raises(SystemServiceError, match="stopping"):
            await service.subscribe({"port": "Slow0.out"}, lambda d: True)
        assert (await service.handle("ping", {}))["phase"] == "stopped"
        await system.stop()

    vrun(main())


@pytest.mark.parametrize(
    ("verb", "payload", "message"),
    [
        ("cat", {}, "cat: instance: Field required"),
        ("cat", {"instance": 5}, "cat: instance: Input should be a valid string (found 5)"),
        ("cat", {"instance": "x" * 300}, "at most 256 characters"),
        ("cat", {"instance": "Nobody0"}, "no instance 'Nobody0'; instances: Source0"),
        ("cat", {"instance": "Sink0", "extra": 1}, "unknown field 'extra'"),
        ("con", {"source": "Source0.out", "target": "Sink0.inp", "properties": [1]}, "properties: Input should be"),
        ("con", {"source": "Source0.out", "target": "Sink0.inp", "properties": {"k": {"a": 1}}}, "properties.k"),
        ("con", {"source": "Source0.out", "target": "Sink0.inp", "properties": {"buffer_length": 0}}, "buffer"),
        ("con", {"source": "Source0", "target": "Sink0.inp"}, "'Source0' is not INSTANCE.PORT"),
        ("con", {"source": "Sink0.inp", "target": "Source0.out"}, "from an OutPort to an InPort"),
        ("conf", {"instance": "Slow0", "action": "set", "param": "pause", "value": "-1"}, "greater than or equal"),
        ("conf", {"instance": "Slow0", "action": "set", "param": "nope", "value": "1"}, "no configuration param"),
        ("conf", {"instance": "Slow0", "action": "act"}, "which set"),
        ("conf", {"instance": "Slow0", "action": "fly"}, "action: Input should be 'list', 'act', 'set'"),
        ("set_rate", {"context": "main", "rate": 0}, "rate: Input should be greater than or equal to 0.001"),
        ("set_rate", {"context": "main", "rate": 1e9}, "less than or equal to 10000"),
        ("set_rate", {"context": "other", "rate": 10}, "no context 'other'; contexts: main"),
        ("call", {"port": "Sink0.inp", "method": "x"}, "not a provided service port"),
        ("call", {"port": "Info0.LRF"}, "name an operation of Info0.LRF (LRFInfo): getTotalScanPoints() -> short, "),
        (
            "call",
            {"port": "Info0.LRF", "method": "getTotalScanPoints", "args": [1, 2]},
            r"Info0.LRF getTotalScanPoints\(\) -> short takes no arguments; given 2 \(1, 2\)",
        ),
        ("call", {"port": "Info0.LRF", "method": "getScan"}, "LRFInfo has no operation 'getScan'"),
        ("call", {"port": "Info0.LRF", "method": "getResolution"}, "raised ZeroDivisionError: no scan yet"),
        ("act", {"instance": "Sink0"}, "is ACTIVE; activate needs INACTIVE"),
        ("fly", {}, "unknown verb 'fly'; verbs: ping, ls"),
    ],
)
def test_bad_requests_are_refused_with_a_message(tmp_path, vrun, verb, payload, message) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        with pytest.raises(SystemServiceError) as e:
            await service.handle(verb, payload)
        assert message in str(e.value) or re.search(message, str(e.value)), str(e.value)
        await stop(system, service)

    vrun(main())


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    verb=st.sampled_from(["ls", "cat", "conf", "con", "dis", "set_rate", "call", "act", "deact", "reset", "zz"]),
    payload=st.dictionaries(
        st.sampled_from(
            [
                "instance",
                "source",
                "target",
                "properties",
                "connector_id",
                "port",
                "method",
                "args",
                "action",
                "param",
                "value",
                "set",
                "context",
                "rate",
                "x",
            ]
        ),
        json_values,
        max_size=5,
    ),
)
def test_any_request_gets_a_result_or_a_refusal_never_anything_else(tmp_path, vrun, verb, payload) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        try:
            await service.handle(verb, payload)
        except SystemServiceError as e:
            assert str(e)
        assert all(c.lifecycle_state.value in ("ACTIVE", "INACTIVE") for c in system.components.values())
        await stop(system, service)

    vrun(main())


def test_call_and_set_rate(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        assert await service.handle("call", {"port": "Info0.LRF", "method": "getTotalScanPoints"}) == 1081
        assert await service.handle("set_rate", {"context": "main", "rate": 40}) == {"context": "main", "rate": 40}
        assert system.contexts["main"].rate == 40
        await stop(system, service)

    vrun(main())


def test_conf_describe_gives_bounds_units_and_descriptions(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        d = await service.handle("conf", {"instance": "Slow0", "action": "describe"})
        (pause,) = d["describe"]["parameters"]
        assert pause == {
            "name": "pause",
            "type": "double",
            "default": 0.01,
            "unit": "s",
            "description": "await inside each cycle",
            "constraint": "0<=x<=1",
            "ge": 0,
            "le": 1,
        }
        assert d["values"] == {"pause": 0.01} and d["describe"]["class"] == "tests.test_service:SlowCycle"
        ports = {p["name"]: p["type"] for p in d["describe"]["ports"]}
        assert ports == {"inp": "RTC::TimedDouble", "out": "RTC::TimedDouble"}
        await stop(system, service)

    vrun(main())


def test_before_the_system_is_up_reads_answer_and_changes_wait(tmp_path, vrun) -> None:
    """The socket serves before the system has started: an early `act` must not race the start-up."""

    async def main() -> None:
        system = build(tmp_path)
        service = SystemService(system, start_wait=5.0)
        assert (await service.handle("ping", {}))["phase"] == "starting"
        assert {r["state"] for r in await service.handle("ls", {})} == {"CREATED"}
        early = asyncio.ensure_future(service.handle("deact", {"instance": "Sink0"}))
        await asyncio.sleep(1.0)
        assert not early.done()
        await system.start()
        service.started()
        assert (await early)["state"] == "INACTIVE"
        await stop(system, service)

        system = build(tmp_path)
        service = SystemService(system, start_wait=0.5)
        with pytest.raises(SystemServiceError, match="still starting after 0.5 s; try again"):
            await service.handle("act", {"instance": "Sink0"})
        await service.close()

    vrun(main())


def test_an_operation_over_its_timeout_is_answered_and_goes_on(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        await service.handle("conf", {"instance": "Slow0", "action": "set", "param": "pause", "value": 0.5})
        service.timeout = 0.05
        slow = system.components["Slow0"]
        while slow.trace[-1] != "start":  # inside a 0.5 s cycle
            await asyncio.sleep(0.001)
        with pytest.raises(SystemServiceError, match="did not finish within 0.05 s; it goes on"):
            await service.handle("deact", {"instance": "Sink0"})  # waits for a 0.5 s cycle
        await asyncio.sleep(1.0)
        assert system.components["Sink0"].lifecycle_state.value == "INACTIVE"
        await stop(system, service)

    vrun(main())


def test_exit_asks_the_runner_to_stop(tmp_path, vrun) -> None:
    async def main() -> None:
        system, service = await started(tmp_path)
        with pytest.raises(SystemServiceError, match="cannot be stopped from here"):
            await service.handle("exit", {})
        asked: list[bool] = []
        service.on_exit = lambda: asked.append(True)
        assert await service.handle("exit", {}) == {"stopping": True}
        await asyncio.sleep(0)
        assert asked == [True]
        await stop(system, service)

    vrun(main())
