"""OpenRTM-aist-Python component files run unchanged (`type: openrtm:File.py`): the facade, its types, its
threads, its refusals."""

from __future__ import annotations

import asyncio
import math
import sys
import textwrap
import threading
import time
import types
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import (
    DataFlowComponent,
    InPort,
    LifeCycleState,
    OutPort,
    ServiceConsumer,
    ServiceProvider,
    SourceError,
    cdr,
    load_system,
    run,
)
from rtcpy.openrtm import idl
from rtcpy.openrtm.facade import FacadeError
from rtcpy.openrtm.loader import LegacyLoadError, load_component_file
from rtcpy.openrtm.modules import facade_modules
from rtcpy_idl import RTC, LRFInfo

HEADER = '''\
import sys
import time
sys.path.append(".")
import RTC
import OpenRTM_aist
'''

FOOTER = '''
def {name}Init(manager):
    profile = OpenRTM_aist.Properties(defaults_str={name_lower}_spec)
    manager.registerFactory(profile, {name}, OpenRTM_aist.Delete)

def MyModuleInit(manager):
    {name}Init(manager)
    comp = manager.createComponent("{name}")

def main():
    mgr = OpenRTM_aist.Manager.init(sys.argv)
    mgr.setModuleInitProc(MyModuleInit)
    mgr.activateManager()
    mgr.runManager()

if __name__ == "__main__":
    main()
'''


def legacy_file(directory: Path, name: str, body: str, spec: str = "", imports: str = "") -> Path:
    """A component file as rtc-template writes them: `<name>_spec`, the class, `<name>Init`."""
    spec_list = (
        f'{name.lower()}_spec = ["implementation_id", "{name}", "type_name", "{name}", "description", "test", '
        f'"version", "1.0.0", "vendor", "Test", "category", "example", "activity_type", "STATIC", '
        f'"max_instance", "1", "language", "Python", "lang_type", "SCRIPT", {spec} ""]\n'
    )
    text = HEADER + imports + "\n" + spec_list + "\n" + textwrap.dedent(body) + FOOTER.format(
        name=name, name_lower=name.lower()
    )
    path = directory / f"{name}.py"
    path.write_text(text)
    return path


COUNTER = '''
class Counter(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)
        self._step = [1]
        self._n = 0

    def onInitialize(self):
        self._d_out = RTC.TimedDouble(RTC.Time(0, 0), 0.0)
        self._outOut = OpenRTM_aist.OutPort("out", self._d_out)
        self.addOutPort("out", self._outOut)
        self.bindParameter("step", self._step, "1")
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        self._n += self._step[0]
        self._d_out.data = float(self._n)
        OpenRTM_aist.setTimestamp(self._d_out)
        self._outOut.write()
        self._d_out.data = -1.0  # mutated after write: what was written must not change
        return RTC.RTC_OK
'''
COUNTER_SPEC = '"conf.default.step", "1", "conf.__widget__.step", "text", "conf.__constraints__.step", "0<=x<=100",'


class Sink(DataFlowComponent):
    """Keeps what arrives, with the virtual time it arrived at."""

    inp = InPort(RTC.TimedDouble)

    def on_initialize(self) -> None:
        self.got: list[tuple[float, RTC.TimedDouble]] = []

    def on_execute(self, ec_id: int) -> None:
        while self.inp.is_new():
            v = self.inp.read()
            assert v is not None
            self.got.append((self.now(), v))


class Ticker(DataFlowComponent):
    """A native component that counts its cycles (and can wake a waiting legacy component)."""

    min_rate = 10.0  # [Hz] (for the test that a legacy component cannot slow its context below it)

    out = OutPort(RTC.TimedDouble)

    def on_initialize(self) -> None:
        self.cycles = 0
        self.release_at: tuple[int, threading.Event] | None = None

    def on_execute(self, ec_id: int) -> None:
        self.cycles += 1
        self.out.write(RTC.TimedDouble(RTC.Time.from_seconds(self.now()), float(self.cycles)))
        if self.release_at is not None and self.cycles >= self.release_at[0]:
            self.release_at[1].set()


def system_file(tmp_path: Path, components: str, connections: str = "", rate: float = 10, extra: str = "") -> Path:
    f = tmp_path / "sys.yaml"
    f.write_text(
        f"name: t\ncontexts:\n  main: {{type: periodic, rate: {rate}}}\ncomponents:\n{components}"
        + (f"connections:\n{connections}" if connections else "")
        + extra
    )
    return f


def run_for(path: Path, seconds: float, clock: str = "virtual", during: Any = None) -> Any:
    async def main() -> Any:
        system = load_system(path)
        await system.start()
        try:
            if during is not None:
                await during(system)
            await asyncio.sleep(seconds)
        finally:
            await system.stop()
        return system

    return run(main(), clock=clock)


SINK = "tests.test_openrtm_facade:Sink"
TICKER = "tests.test_openrtm_facade:Ticker"


# -- running a legacy file ------------------------------------------------------------------------------------
def test_counter_runs_with_its_parameter_and_copy_on_write(tmp_path: Path) -> None:
    legacy_file(tmp_path, "Counter", COUNTER, COUNTER_SPEC)
    f = system_file(
        tmp_path,
        f"  Counter0: {{type: 'openrtm:Counter.py', config: {{step: 3}}}}\n  Sink0: {{type: '{SINK}'}}\n",
        "  - {from: Counter0.out, to: Sink0.inp}\n",
    )
    system = run_for(f, 1.0)
    sink, counter = system.components["Sink0"], system.components["Counter0"]
    values = [v.data for _, v in sink.got]
    assert values[:5] == [3.0, 6.0, 9.0, 12.0, 15.0]  # bound by bindParameter, set in the system file
    assert -1.0 not in values  # the legacy file mutated its data after write(): the written datum stayed
    assert counter.type_name == "Counter"
    assert counter.lifecycle_state is LifeCycleState.INACTIVE and counter.last_error is None
    assert counter.extra_status()["legacy_cycles"] >= 9
    # setTimestamp follows the system's (virtual) clock: the stamp is the time of the cycle that wrote it
    for t, v in sink.got:
        assert 0 <= t - v.tm.to_seconds() <= 0.1 + 1e-9


def test_constraint_of_the_spec_is_enforced_at_check(tmp_path: Path) -> None:
    legacy_file(tmp_path, "Counter", COUNTER, COUNTER_SPEC)
    f = system_file(tmp_path, "  Counter0: {type: 'openrtm:Counter.py', config: {step: 500}}\n")
    with pytest.raises(Exception, match=r"step.*0<=x<=100"):
        run_for(f, 0.1)


def test_spec_defaults_and_conf_file_precedence(tmp_path: Path) -> None:
    spec = COUNTER_SPEC.replace('"conf.default.step", "1"', '"conf.default.step", "2"')
    legacy_file(tmp_path, "Counter", COUNTER, spec)
    conf = tmp_path / "counter.conf"
    conf.write_text("configuration.active_config: fast\nconf.fast.step: 7\n")
    f = system_file(
        tmp_path,
        "  Counter0: {type: 'openrtm:Counter.py'}\n"
        "  Counter1: {type: 'openrtm:Counter.py', config_file: counter.conf}\n"
        f"  Sink0: {{type: '{SINK}'}}\n  Sink1: {{type: '{SINK}'}}\n",
        "  - {from: Counter0.out, to: Sink0.inp}\n  - {from: Counter1.out, to: Sink1.inp}\n",
    )
    system = run_for(f, 0.5)
    assert [v.data for _, v in system.components["Sink0"].got][:2] == [2.0, 4.0]  # the spec's default
    assert [v.data for _, v in system.components["Sink1"].got][:2] == [7.0, 14.0]  # the conf file's active set
    assert system.components["Counter1"].active_set == "fast"


def test_runtime_configuration_change_reaches_the_bound_variable(tmp_path: Path) -> None:
    legacy_file(tmp_path, "Counter", COUNTER, COUNTER_SPEC)
    f = system_file(
        tmp_path, f"  Counter0: {{type: 'openrtm:Counter.py'}}\n  Sink0: {{type: '{SINK}'}}\n",
        "  - {from: Counter0.out, to: Sink0.inp}\n",
    )  # fmt: skip

    async def change(system: Any) -> None:
        await asyncio.sleep(0.45)
        await system.components["Counter0"].set_config("step", "10")
        with pytest.raises(Exception, match="step"):
            await system.components["Counter0"].set_config("step", "1000")  # refused: 0<=x<=100

    system = run_for(f, 0.5, during=change)
    values = [v.data for _, v in system.components["Sink0"].got]
    steps = np.diff([0.0, *values])
    assert steps[0] == 1 and steps[-1] == 10 and set(steps) == {1.0, 10.0}


ERRORS = '''
class Faulty(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)
        self._mode = ["error"]
        self._n = 0

    def onInitialize(self):
        self.bindParameter("mode", self._mode, "error")
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        self._n += 1
        if self._n < 3:
            return RTC.RTC_OK
        if self._mode[0] == "error":
            return RTC.RTC_ERROR
        if self._mode[0] == "none":
            return None
        raise ValueError("sensor on fire")
'''


@pytest.mark.parametrize(
    ("mode", "message"),
    [("error", "onExecute returned RTC_ERROR"), ("none", "onExecute returned None"), ("raise", "sensor on fire")],
)
def test_a_failing_legacy_component_goes_to_error_alone(tmp_path: Path, mode: str, message: str) -> None:
    legacy_file(tmp_path, "Faulty", ERRORS)
    legacy_file(tmp_path, "Counter", COUNTER, COUNTER_SPEC)
    f = system_file(
        tmp_path,
        f"  Faulty0: {{type: 'openrtm:Faulty.py', config: {{mode: {mode}}}}}\n"
        "  Counter0: {type: 'openrtm:Counter.py'}\n"
        f"  Sink0: {{type: '{SINK}'}}\n",
        "  - {from: Counter0.out, to: Sink0.inp}\n",
    )
    system = run_for(f, 1.0)
    faulty = system.components["Faulty0"]
    assert faulty.lifecycle_state is LifeCycleState.ERROR
    assert message in (faulty.last_error or "")
    assert system.components["Counter0"].last_error is None
    assert len(system.components["Sink0"].got) >= 9  # the others ran on


BLOCKING = '''
class Blocking(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)

    def onInitialize(self):
        self._d = RTC.TimedDouble(RTC.Time(0, 0), 0.0)
        self._in = OpenRTM_aist.InPort("in", self._d)
        self.addInPort("in", self._in)
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        RELEASE.wait(10)   # a blocking call: input(), a serial read, ...
        while self._in.isNew():
            self._in.read()
        return RTC.RTC_OK
'''


def test_a_blocking_legacy_callback_stalls_nobody_else(tmp_path: Path) -> None:
    """On the real clock the legacy onExecute blocks until the native ticker (same context) has run 8 more
    cycles: it can only get there if the loop runs while the legacy thread blocks. Cycles of the legacy
    component are skipped meanwhile and counted."""
    path = legacy_file(tmp_path, "Blocking", BLOCKING)
    f = system_file(
        tmp_path,
        f"  Blocking0: {{type: 'openrtm:Blocking.py'}}\n  Ticker0: {{type: '{TICKER}'}}\n",
        "  - {from: Ticker0.out, to: Blocking0.in}\n",
        rate=50,
    )
    release = threading.Event()
    module = sys.modules[load_component_file(path.name, tmp_path).__module__]
    module.RELEASE = release  # type: ignore[attr-defined]

    async def wait_for_release(system: Any) -> None:
        ticker = system.components["Ticker0"]
        ticker.release_at = (ticker.cycles + 8, release)
        async with asyncio.timeout(5):
            while not release.is_set():
                await asyncio.sleep(0.01)

    system = run_for(f, 0.0, clock="real", during=wait_for_release)
    blocking = system.components["Blocking0"]
    assert system.components["Ticker0"].cycles >= 8
    assert blocking.skipped_cycles >= 5
    assert blocking.last_error is None


# -- data: types, read, write ---------------------------------------------------------------------------------
BASIC = ["State", "Short", "Long", "UShort", "ULong", "Float", "Double", "Char", "WChar", "Boolean", "Octet",
         "String", "WString"]  # fmt: skip
EXTENDED = ["RGBColour", "Point2D", "Vector2D", "Pose2D", "Velocity2D", "Acceleration2D", "PoseVel2D", "Size2D",
            "Geometry2D", "Covariance2D", "PointCovariance2D", "Carlike", "SpeedHeading2D", "Point3D", "Vector3D",
            "Orientation3D", "Pose3D", "Velocity3D", "AngularVelocity3D", "Acceleration3D", "AngularAcceleration3D",
            "PoseVel3D", "Size3D", "Geometry3D", "Covariance3D", "SpeedHeading3D", "OAP"]  # fmt: skip
TIMED = [f"Timed{n}" for n in BASIC] + [f"Timed{n}Seq" for n in BASIC if n != "State"] + [f"Timed{n}" for n in EXTENDED]


def test_every_timed_type_of_basic_and_extended_data_types() -> None:
    rtc = facade_modules()["RTC"]
    assert len(TIMED) == 13 + 12 + 27
    for name in TIMED:
        cls = getattr(rtc, name)
        obj = cls()
        assert obj.tm == rtc.Time(0, 0)
        if name.endswith("Seq"):
            assert obj.data == [] and isinstance(obj.data, list)
            assert not obj.data
        back = idl.from_legacy(obj, cls._rtcpy)
        assert cdr.decode(type(back), cdr.encode(back)) is not None  # a CDR codec for every type
        assert cls._NP_RepositoryId == f"IDL:RTC/{name}:1.0"


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.integers(-(2**31), 2**31 - 1), max_size=40),
    st.lists(st.floats(allow_nan=False, width=64), max_size=40),
    st.integers(0, 2**32 - 1),
)
def test_sequences_round_trip_as_lists(longs: list[int], doubles: list[float], sec: int) -> None:
    rtc = facade_modules()["RTC"]
    a = rtc.TimedLongSeq(rtc.Time(sec, 7), list(longs))
    a.data.append(5)  # a list, as omniORB gives it
    v = idl.from_legacy(a, RTC.TimedLongSeq)
    assert v.data.dtype == np.int32 and v.data.tolist() == [*longs, 5] and v.tm == RTC.Time(sec, 7)
    assert idl.to_legacy(v) == a
    b = rtc.TimedDoubleSeq(rtc.Time(0, 0), doubles)
    assert idl.to_legacy(idl.from_legacy(b, RTC.TimedDoubleSeq)).data == doubles


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda r: r.TimedDouble(r.Time(0, 0), float("nan")), "NaN never reaches an output"),
        (lambda r: r.TimedLong(r.Time(0, 0), 1.5), "is not an integer"),
        (lambda r: r.TimedLong(r.Time(0, 0), 2**40), "outside long"),
        (lambda r: r.TimedDoubleSeq(r.Time(0, 0), [1.0, float("nan")]), r"data\[1\]: NaN"),
        (lambda r: r.TimedLongSeq(r.Time(0, 0), ["1"]), "is not a number"),
        (lambda r: r.TimedObstacles(r.Time(0, 0), [r.TimedObstacle(1.0, "x", 0.1, r.Time(0, 0))]), r"obstacles\[\].y"),
        (lambda r: r.TimedString(r.Time(0, 0), 5), "is not a string"),
    ],
)
def test_what_omniorb_refuses_is_refused_naming_the_field(make: Any, message: str) -> None:
    obj = make(facade_modules()["RTC"])
    with pytest.raises(idl.DataError, match=message):
        idl.from_legacy(obj, type(obj)._rtcpy, "X0.out")


ECHO = '''
class Echo(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)
        self._d_in = RTC.TimedDouble(RTC.Time(0, 0), 0.0)
        self._in = OpenRTM_aist.InPort("in", self._d_in)
        self._d_out = RTC.TimedDouble(RTC.Time(0, 0), 0.0)
        self._out = OpenRTM_aist.OutPort("out", self._d_out)
        self.kept = []
        self.bound = []
        self.received = []

    def onInitialize(self):
        self.addInPort("in", self._in)
        self.addOutPort("out", self._out)
        self._in.addConnectorDataListener(OpenRTM_aist.ConnectorDataListenerType.ON_RECEIVED, Heard(self))
        self._in.addConnectorListener(OpenRTM_aist.ConnectorListenerType.ON_CONNECT, Connected(self))
        self.connected = 0
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        if self._in.isNew():
            d = self._in.read()
            self.kept.append(d)               # kept across reads: read() gives a fresh object each time
            self.bound.append(self._d_in.data) # ... and fills the bound object too
            self._d_out.data = d.data * 2
            self._d_out.tm = d.tm
            self._out.write()
        return RTC.RTC_OK


class Heard(OpenRTM_aist.ConnectorDataListenerT):
    def __init__(self, comp):
        self._comp = comp

    def __call__(self, info, cdrdata):
        data = OpenRTM_aist.ConnectorDataListenerT.__call__(self, info, cdrdata, RTC.TimedDouble(RTC.Time(0, 0), 0.0))
        self._comp.received.append((info.name, info.properties.getProperty("buffer.length"), data.data))
        return OpenRTM_aist.ConnectorListenerStatus.NO_CHANGE


class Connected(OpenRTM_aist.ConnectorListener):
    def __init__(self, comp):
        self._comp = comp

    def __call__(self, info):
        self._comp.connected += 1
'''


def test_read_write_and_listeners(tmp_path: Path) -> None:
    legacy_file(tmp_path, "Echo", ECHO)
    f = system_file(
        tmp_path,
        f"  Ticker0: {{type: '{TICKER}'}}\n  Echo0: {{type: 'openrtm:Echo.py'}}\n  Sink0: {{type: '{SINK}'}}\n",
        "  - {from: Ticker0.out, to: Echo0.in, properties: {buffer_length: 4}, name: feed}\n"
        "  - {from: Echo0.out, to: Sink0.inp}\n",
    )
    system = run_for(f, 1.0)
    echo = system.components["Echo0"].legacy
    got = [v.data for _, v in system.components["Sink0"].got]
    assert got[:3] == [2.0, 4.0, 6.0]
    assert [d.data for d in echo.kept][:3] == [1.0, 2.0, 3.0]  # distinct objects, each kept its value
    assert echo.bound[:3] == [1.0, 2.0, 3.0]
    assert echo.received[:2] == [("feed", "4", 1.0), ("feed", "4", 2.0)]  # typed, with the connector's info
    assert echo.connected == 1


def test_virtual_time_inside_legacy_code(tmp_path: Path) -> None:
    body = '''
class Clock(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)
        self.seen = []

    def onExecute(self, ec_id):
        self.seen.append((time.time(), self.getExecutionContext(0).get_rate()))
        time.sleep(0.01)   # a real sleep: virtual time does not move during the callback
        self.seen.append((time.time(), 0))
        return RTC.RTC_OK
'''
    legacy_file(tmp_path, "Clock", body)
    system = run_for(system_file(tmp_path, "  Clock0: {type: 'openrtm:Clock.py'}\n", rate=4), 1.0)
    seen = system.components["Clock0"].legacy.seen
    starts = [t for t, rate in seen[0::2]]
    assert [rate for _, rate in seen[0::2]] == [4.0] * len(starts)
    assert np.allclose(np.diff(starts), 0.25)  # virtual seconds: one cycle of 4 Hz apart
    assert all(a == b for (a, _), (b, _) in zip(seen[0::2], seen[1::2], strict=True))  # time stood still


# -- service ports --------------------------------------------------------------------------------------------
SERVICES = '''
import _GlobalIDL, _GlobalIDL__POA


class Info_i(_GlobalIDL__POA.LRFInfo):
    def getTotalScanPoints(self):
        return 721

    def getResolution(self):
        return 0.25

    def getOffsetFOV(self):
        return -1.0


class Both(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)
        self._provided = OpenRTM_aist.CorbaPort("Provided")
        self._required = OpenRTM_aist.CorbaPort("Required")
        self._lrf = OpenRTM_aist.CorbaConsumer(interfaceType=_GlobalIDL.LRFInfo)
        self.answers = []

    def onInitialize(self):
        self._provided.registerProvider("info", "LRFInfo", Info_i())
        self.addPort(self._provided)
        self._required.registerConsumer("info", "LRFInfo", self._lrf)
        self.addPort(self._required)
        return RTC.RTC_OK

    def onExecute(self, ec_id):
        ptr = self._lrf._ptr()
        self.answers.append(None if ptr is None else ptr.getTotalScanPoints())
        return RTC.RTC_OK
'''


class NativeLRF(DataFlowComponent):
    LRF: ServiceProvider[LRFInfo] = ServiceProvider(LRFInfo)
    Asker: ServiceConsumer[LRFInfo] = ServiceConsumer(LRFInfo)

    def on_initialize(self) -> None:
        self.LRF.register(_Fixed())
        self.asked: list[int] = []

    async def on_execute(self, ec_id: int) -> None:
        if self.Asker.provider is not None:
            self.asked.append(await self.Asker.getTotalScanPoints())


class _Fixed:
    def getTotalScanPoints(self) -> int:
        return 1081

    def getResolution(self) -> float:
        return 0.0043

    def getOffsetFOV(self) -> float:
        return -0.78


def test_service_ports_both_ways(tmp_path: Path) -> None:
    legacy_file(tmp_path, "Both", SERVICES, imports="")
    f = system_file(
        tmp_path,
        "  Both0: {type: 'openrtm:Both.py'}\n  Native0: {type: 'tests.test_openrtm_facade:NativeLRF'}\n",
        extra="services:\n  - {provider: Native0.LRF, consumer: Both0.Required}\n"
        "  - {provider: Both0.Provided, consumer: Native0.Asker}\n",
    )
    system = run_for(f, 0.5)
    assert set(system.components["Both0"].legacy.answers) == {1081}  # legacy consumer → native provider
    assert set(system.components["Native0"].asked) == {721}  # native consumer → legacy servant
    # unconnected, _ptr() is None, as OpenRTM's
    f2 = system_file(tmp_path, "  Both0: {type: 'openrtm:Both.py'}\n")
    assert set(run_for(f2, 0.3).components["Both0"].legacy.answers) == {None}


# -- refusals -------------------------------------------------------------------------------------------------
UNSUPPORTED = '''
import SimpleService


class Bad(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)
        self._d = RTC.TimedLong(RTC.Time(0, 0), 0)
        self._in = OpenRTM_aist.InPort("in", self._d)

    def onInitialize(self):
        self.addInPort("in", self._in)
        self._in.addConnectorDataListener(OpenRTM_aist.ConnectorDataListenerType.ON_SEND, None)
        self.addConfigurationSetListener(0, None)
        self._in.setOnRead(None)
        ec = self.getExecutionContext(0)
        self.getExecutionContext(0).activate_component(None)
        return RTC.RTC_OK
'''


def test_unsupported_api_fails_at_load_with_file_and_line(tmp_path: Path) -> None:
    path = legacy_file(tmp_path, "Bad", UNSUPPORTED)
    lines = path.read_text().splitlines()

    def line_of(text: str) -> int:
        return next(i for i, s in enumerate(lines, 1) if text in s)

    with pytest.raises(LegacyLoadError) as e:
        load_component_file("Bad.py", tmp_path)
    msg = str(e.value)
    for fragment, needle in [
        ("import SimpleService: no such module", "import SimpleService"),
        ("OpenRTM_aist.ConnectorDataListenerType.ON_SEND is not provided", "ON_SEND"),
        ("self.addConfigurationSetListener (OpenRTM RTObject) is not provided", "addConfigurationSetListener"),
        ("self._in.setOnRead (InPort.setOnRead) is not provided", "setOnRead"),
        ("(_ExecutionContext.activate_component) is not provided", "activate_component"),
    ]:
        assert f"{path}:{line_of(needle)}: " in msg and fragment in msg, (fragment, msg)
    # main() and MyModuleInit use OpenRTM's own manager: rtcpy never runs them, and does not complain
    assert "createComponent" not in msg and "runManager" not in msg
    # in a system file: the error is the type's, at its line
    f = system_file(tmp_path, "  Bad0: {type: 'openrtm:Bad.py'}\n")
    with pytest.raises(SourceError, match=r"(?s)sys.yaml:5: .*ON_SEND"):
        load_system(f)


def test_unsupported_api_reached_dynamically_names_file_and_line(tmp_path: Path) -> None:
    body = '''
class Sneaky(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)

    def onInitialize(self):
        name = "Connector" + "DataListenerType"
        kind = getattr(OpenRTM_aist, name).ON_RECEIVED
        getattr(OpenRTM_aist, "Cdr" + "RingBuffer")
        return RTC.RTC_OK
'''
    path = legacy_file(tmp_path, "Sneaky", body)
    line = next(i for i, s in enumerate(path.read_text().splitlines(), 1) if "RingBuffer" in s)
    f = system_file(tmp_path, "  Sneaky0: {type: 'openrtm:Sneaky.py'}\n")
    with pytest.raises(Exception, match=rf"Sneaky.py:{line}: OpenRTM_aist.CdrRingBuffer is not provided"):
        run_for(f, 0.1)
    with pytest.raises(FacadeError):
        facade_modules()["OpenRTM_aist"].NoSuchThing  # noqa: B018


def test_a_real_openrtm_installation_is_not_shadowed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = {name: types.ModuleType(name) for name in ("OpenRTM_aist", "RTC")}
    for name, mod in real.items():
        monkeypatch.setitem(sys.modules, name, mod)
    legacy_file(tmp_path, "Counter", COUNTER, COUNTER_SPEC)
    cls = load_component_file("Counter.py", tmp_path)
    legacy_module = sys.modules[cls.__module__]
    assert legacy_module.OpenRTM_aist is facade_modules()["OpenRTM_aist"]  # the file got the facade ...
    assert sys.modules["OpenRTM_aist"] is real["OpenRTM_aist"]  # ... and the process kept its own
    assert sys.modules["RTC"] is real["RTC"]
    facades = {id(m) for m in facade_modules().values()}
    assert not any(id(m) in facades for m in list(sys.modules.values()))  # no facade module in sys.modules


def test_properties_as_openrtm() -> None:
    p = facade_modules()["OpenRTM_aist"].Properties(defaults_str=["a.b", "1", "a.c", " x ", "", "ignored"])
    assert p.getProperty("a.b") == "1" and p.getProperty("a.c") == "x" and p.getProperty("ignored") == ""
    assert p.getProperty("nope", "d") == "d"
    p.setProperty("a.b", 2)
    node = p.getNode("a")
    assert sorted(node.propertyNames()) == ["b", "c"] and node.getProperty("b") == "2"
    node.setProperty("z", "3")
    assert p.getProperty("a.z") == "3"  # a view, as coil::Properties' nodes


def test_time_stamps_and_conversion_helpers() -> None:
    oa = facade_modules()["OpenRTM_aist"]
    r = facade_modules()["RTC"]
    d = r.TimedLong(r.Time(0, 0), 0)
    oa.setTimestamp(d)
    assert abs(d.tm.sec + d.tm.nsec * 1e-9 - __import__("time").time()) < 5
    v = [[0.0]]
    assert oa.stringTo(v, "1,2.5,3") and v[0] == [1.0, 2.5, 3.0]
    b = [True]
    assert oa.stringTo(b, "NO") and b[0] is False
    assert not oa.stringTo([1], "1.5")
    assert math.isclose(idl.from_legacy(r.TimedDouble(r.Time(1, 500_000_000), 3), RTC.TimedDouble).tm.to_seconds(), 1.5)


def test_virtual_time_stands_still_while_held() -> None:
    """The clock hook the worker threads use: while held, the virtual loop waits for real events instead of
    jumping; released, it jumps again."""

    async def main() -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        loop.hold()  # type: ignore[attr-defined]
        released_at: list[float] = []

        def worker() -> None:
            import time as real_time

            real_time.sleep(0.05)
            loop.call_soon_threadsafe(lambda: (released_at.append(loop.time()), loop.release()))  # type: ignore[attr-defined]

        threading.Thread(target=worker).start()
        await asyncio.sleep(10)  # virtual: would be instant without the hold
        return released_at[0], loop.time()

    released, end = run(main(), clock="virtual")
    assert released == 0.0 and end == 10.0  # no virtual time passed while the thread worked


# -- the worker's pump: a legacy job is one step of the virtual loop -----------------------------------------
def test_a_pumped_job_runs_before_anything_else_of_the_same_instant() -> None:
    """A job to an idle worker on the virtual clock: its reads and writes on the loop, in order, and nothing
    else of the loop between them (the callback queued before it runs after it): the same run every time."""
    from rtcpy.openrtm.worker import Worker

    async def main() -> list[str]:
        loop = asyncio.get_running_loop()
        seen: list[str] = []
        worker = Worker("w", loop)
        loop.call_soon(seen.append, "other")

        def job() -> str:
            worker.to_loop(seen.append, "write 1")
            seen.append(f"read {worker.on_loop(len, seen)}")
            worker.to_loop(seen.append, "write 2")
            return "done"

        fut = worker.submit(job)
        assert fut.done() and fut.result() == "done" and worker.pumped
        await asyncio.sleep(0)
        worker.stop()
        return seen

    assert run(main(), clock="virtual") == ["write 1", "read 1", "write 2", "other"]


def test_a_job_waiting_for_the_loop_is_given_the_loop(monkeypatch: pytest.MonkeyPatch) -> None:
    """A job that waits for something only the loop does (here an event a loop callback sets; a simulated
    device behind a pty in real use) ends its pump after PUMP_WAIT and is never pumped again; a service call
    from a job (await_on_loop) runs its coroutine with the loop free, and the job goes on."""
    from rtcpy.openrtm import worker as worker_module

    monkeypatch.setattr(worker_module, "PUMP_WAIT", 0.05)

    async def main() -> tuple[Any, Any, bool, float]:
        loop = asyncio.get_running_loop()
        w = worker_module.Worker("w", loop)
        served = threading.Event()
        loop.call_soon(served.set)
        waiting = w.submit(lambda: served.wait(5))
        assert not waiting.done() and not w.pumped
        first = await waiting
        monkeypatch.undo()  # the service call below must not depend on how soon its thread runs

        w2 = worker_module.Worker("w2", loop)

        async def service() -> float:
            await asyncio.sleep(1.0)  # virtual: the job's call takes one virtual second on the loop
            return loop.time()

        calling = w2.submit(lambda: w2.await_on_loop(service))
        second = await calling
        w.stop()
        w2.stop()
        return first, second, w2.pumped, loop.time()

    first, second, pumped, end = run(main(), clock="virtual")
    assert first is True and second == 1.0 and pumped and end == 1.0


def test_a_pumped_job_wakes_the_loop_for_none_of_its_requests(monkeypatch: pytest.MonkeyPatch) -> None:
    """While the loop's thread pumps a job, the job's requests (three reads and its result) wake nobody: the
    pump reads them (before, each was a self-pipe write and a loop round for nothing: 4 wake-ups here)."""
    from rtcpy.openrtm import worker as worker_module

    async def main() -> tuple[int, list[str], bool]:
        loop = asyncio.get_running_loop()
        w = worker_module.Worker("w", loop)
        wakes = 0
        real = loop.call_soon_threadsafe

        def counted(callback: Any, *args: Any, **kwargs: Any) -> Any:
            nonlocal wakes
            wakes += callback == w._drain  # (the hold watchdog's tick is not one)
            return real(callback, *args, **kwargs)

        monkeypatch.setattr(loop, "call_soon_threadsafe", counted)
        seen: list[str] = []

        def job() -> str:
            for _ in range(3):
                seen.append(f"read {w.on_loop(len, seen)}")
            return "done"

        assert w.submit(job).result() == "done"
        w.stop()
        return wakes, seen, w.pumped

    wakes, seen, pumped = run(main(), clock="virtual")
    assert wakes == 0 and seen == ["read 0", "read 1", "read 2"] and pumped


def _left_by_its_pump(delay: float) -> str:
    """A job whose pump gives up as soon as the job's result is being sent (`_pump_inbox` replaced: PUMP_BUDGET's
    give-up path), the result's put into the inbox taking `delay` [s]: the job's outcome (JobAbandoned after
    2 s of real time if its result was lost)."""
    from rtcpy.openrtm import worker as worker_module

    sending = threading.Event()

    class Inbox:
        def __init__(self, real: Any) -> None:
            self.real = real

        def put(self, item: Any) -> None:
            sending.set()
            time.sleep(delay)
            self.real.put(item)

        def __getattr__(self, name: str) -> Any:
            return getattr(self.real, name)

    async def main() -> str:
        w = worker_module.Worker("w", asyncio.get_running_loop())
        w._inbox = Inbox(w._inbox)  # type: ignore[assignment]

        def give_up(fut: asyncio.Future[Any]) -> None:
            assert sending.wait(5)

        w._pump_inbox = give_up  # type: ignore[method-assign]
        left = w.submit(lambda: "left", limit=2.0)
        assert not left.done()
        try:
            return str(await left)
        finally:
            w.stop()

    return run(main(), clock="virtual")


def test_a_request_a_pump_left_when_it_gave_up_is_run() -> None:
    """The job's result put in the inbox while the pump still reads, but not taken by it (it gave up at that
    very moment): run at the loop's next round all the same."""
    assert _left_by_its_pump(0.0) == "left"


def test_a_request_sent_while_its_pump_ends_is_run_whichever_comes_first() -> None:
    """The worst interleaving for the sender: its put is slow (50 ms) while the pump ends (flag down, a last
    look at the inbox). The request is run: the pump's end waits for the send and then finds the request, or
    the sender finds the flag down and wakes the loop (a sender that read the flag before its put was lost)."""
    assert _left_by_its_pump(0.05) == "left"


def test_a_foreign_threads_write_comes_before_its_later_read_while_a_job_is_pumped() -> None:
    """A thread of the legacy file's own (a reader thread, say) writes, then reads, while the worker's job is
    pumped: the write is on the loop before the read looks (BW9: its write went outside the inbox and the pump
    ran the read first, on the virtual clock only)."""
    from rtcpy.openrtm.worker import Worker

    async def main() -> list[str]:
        w = Worker("w", asyncio.get_running_loop())
        seen: list[str] = []

        def foreign() -> None:
            w.to_loop(seen.append, "foreign write")
            seen.append(f"foreign read sees {w.on_loop(lambda: list(seen))}")

        def job() -> str:
            t = threading.Thread(target=foreign)
            t.start()
            t.join(5)
            return "done"

        assert await w.submit(job) == "done"
        w.stop()
        return seen

    assert run(main(), clock="virtual") == ["foreign write", "foreign read sees ['foreign write']"]


@pytest.mark.parametrize("call", ["on_loop", "await_on_loop"])
def test_a_thread_the_worker_starts_sees_the_workers_queued_writes(
    call: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The worker's queued writes (`to_loop` from its thread) travel with the next request of any thread, so a
    thread the worker starts after a write sees it, as in OpenRTM (the outbox under a lock: BW9 saw another
    thread's `on_loop` or `await_on_loop` swap it while the worker appended to it; RW10: without the lock's
    sharing, that thread saw nothing). (The service call waits for the job's pump, which gives up after
    PUMP_WAIT: the job waits for that thread.)"""
    from rtcpy.openrtm import worker as worker_module
    from rtcpy.openrtm.worker import Worker

    monkeypatch.setattr(worker_module, "PUMP_WAIT", 0.05)

    async def main() -> list[str]:
        w = Worker("w", asyncio.get_running_loop())
        seen: list[str] = []

        async def look() -> list[str]:
            return list(seen)

        def foreign() -> None:
            got = w.on_loop(lambda: list(seen)) if call == "on_loop" else w.await_on_loop(look)
            seen.append(f"foreign read sees {got}")

        def job() -> str:
            w.to_loop(seen.append, "worker write")
            t = threading.Thread(target=foreign)
            t.start()
            t.join(5)
            seen.append(f"worker read sees {w.on_loop(lambda: list(seen))}")
            return "done"

        assert await w.submit(job) == "done"
        w.stop()
        return seen

    seen = run(main(), clock="virtual")
    worker_read = "worker read sees ['worker write', \"foreign read sees ['worker write']\"]"
    assert seen == ["worker write", "foreign read sees ['worker write']", worker_read]


def test_a_foreign_threads_service_call_ends_no_pump() -> None:
    """A service call from a thread of the legacy file's own, while the worker's job (which does not wait for
    it) is pumped: the job stays one step of the loop (a callback queued before it runs after it) and the call
    runs after the job; the worker stays pumped (BW9: the call ended the job's pump, silently)."""
    from rtcpy.openrtm.worker import Worker

    async def main() -> tuple[list[str], bool, bool]:
        loop = asyncio.get_running_loop()
        w = Worker("w", loop)
        seen: list[str] = []
        loop.call_soon(seen.append, "other")
        sent = threading.Event()  # the helper's start request is in the inbox

        class Inbox:
            def __init__(self, real: Any) -> None:
                self.real = real

            def put(self, item: Any) -> None:
                self.real.put(item)
                if threading.current_thread() is helper:
                    sent.set()

            def __getattr__(self, name: str) -> Any:
                return getattr(self.real, name)

        w._inbox = Inbox(w._inbox)  # type: ignore[assignment]

        async def service() -> None:
            seen.append("service")

        def call() -> None:
            w.await_on_loop(service)

        helper = threading.Thread(target=call)

        def job() -> str:
            helper.start()
            assert sent.wait(5)
            w.to_loop(seen.append, "job write")
            seen.append(f"job read sees {len(w.on_loop(lambda: list(seen)))}")
            return "done"

        fut = w.submit(job)
        whole = fut.done()
        assert await fut == "done"
        await asyncio.to_thread(helper.join, 5)
        w.stop()
        return seen, whole, w.pumped

    seen, whole, pumped = run(main(), clock="virtual")
    assert whole and pumped and seen[:3] == ["job write", "job read sees 1", "other"] and "service" in seen


def test_hold_and_release_stay_balanced_when_a_service_call_times_out() -> None:
    """A job whose service call times out (the callee never answers) leaves no hold behind, so virtual time
    moves on afterwards, and its callee is cancelled; a job submitted after stop() fails at once."""
    from rtcpy.openrtm.worker import Worker

    async def main() -> tuple[str, int, bool]:
        loop = asyncio.get_running_loop()
        w = Worker("w", loop)

        never = asyncio.Event()

        async def slow() -> None:
            await never.wait()  # a callee that never answers (virtual time would not help it)

        def job() -> str:
            try:
                w.await_on_loop(slow, timeout=0.2)
            except TimeoutError:
                return "timed out"
            return "answered"

        outcome = await w.submit(job)
        await asyncio.sleep(7200)  # virtual time moves: no hold is left
        w.stop()
        late = w.submit(lambda: None)
        return outcome, loop._holds, late.done() and isinstance(late.exception(), RuntimeError)  # type: ignore[attr-defined]

    outcome, holds, refused = run(main(), clock="virtual")
    assert outcome == "timed out" and holds == 0 and refused


STUCK = '''
class Stuck(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)

    def onExecute(self, ec_id):
        RELEASE.wait()   # blocks for good: input() with nobody at the keyboard
        return RTC.RTC_OK
'''


@pytest.mark.parametrize("clock", ["virtual", "real"])
def test_a_legacy_cycle_that_never_returns_cannot_keep_the_run_from_stopping(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, clock: str
) -> None:
    """Breaker of issue 11: an onExecute blocked for good kept `rtcpy run` from ending (SIGTERM, --duration):
    deactivation waited for it without a bound, and on the virtual clock its hold froze time. Now its hold is
    dropped after HOLD_LIMIT real seconds, stopping waits CYCLE_WAIT for it, and the component is in ERROR
    saying its thread is abandoned; the native component beside it ran on."""
    from rtcpy.openrtm import host, worker

    monkeypatch.setattr(worker, "HOLD_LIMIT", 0.3)
    monkeypatch.setattr(host, "CYCLE_WAIT", 0.3)
    path = legacy_file(tmp_path, "Stuck", STUCK)
    f = system_file(tmp_path, f"  Stuck0: {{type: 'openrtm:Stuck.py'}}\n  Ticker0: {{type: '{TICKER}'}}\n", "")
    release = threading.Event()
    module = sys.modules[load_component_file(path.name, tmp_path).__module__]
    module.RELEASE = release  # type: ignore[attr-defined]
    ran: list[Any] = []
    runner = threading.Thread(target=lambda: ran.append(run_for(f, 1.0, clock=clock)), daemon=True)
    runner.start()
    runner.join(60)  # a regression hangs: fail it instead of hanging the suite
    release.set()
    assert ran, "the run did not end within 60 s"
    stuck = ran[0].components["Stuck0"]
    assert stuck.lifecycle_state is LifeCycleState.ERROR
    assert "abandoned" in (stuck.last_error or "")
    assert ran[0].components["Ticker0"].last_error is None


@pytest.mark.parametrize(
    ("first_line", "message"),
    [
        ("import sys; sys.exit(5)", "loading failed: SystemExit: 5"),
        ("import threading; threading.Event().wait()", "did not finish loading"),
    ],
    ids=["exit", "spin"],
)
def test_a_file_that_exits_or_spins_while_loading_is_refused_naming_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, first_line: str, message: str
) -> None:
    """Breaker of issue 11: `sys.exit(5)` at module level ended `rtcpy check` with exit 5 and no word; a loop
    there hung it for good (here a wait that never ends: a spinning thread would slow the rest of the
    suite)."""
    from rtcpy.openrtm import loader

    monkeypatch.setattr(loader, "LOAD_TIMEOUT", 0.3)
    (tmp_path / "Bad.py").write_text(first_line + "\n")
    with pytest.raises(LegacyLoadError, match=message) as refused:
        load_component_file("Bad.py", tmp_path)
    assert "Bad.py" in str(refused.value)


def test_a_worker_whose_job_was_given_up_refuses_new_jobs_until_its_thread_is_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Review of the hold limit: jobs queued behind a job given up each kept a hold until they expired (one
    virtual cycle per watchdog tick), and abandon() left their futures pending. Now: the job given up and those
    queued behind it fail with JobAbandoned at once, a new one fails without holding anything, no hold is left,
    and once the thread is back the worker takes jobs again."""
    from rtcpy.openrtm import worker as worker_module

    monkeypatch.setattr(worker_module, "HOLD_LIMIT", 0.2)
    release = threading.Event()

    async def main() -> tuple[list[str], int, str]:
        loop = asyncio.get_running_loop()
        w = worker_module.Worker("w", loop)
        blocked = w.submit(release.wait)
        queued = w.submit(lambda: "late")
        outcomes = []
        for fut in (blocked, queued):
            try:
                await fut
                outcomes.append("done")
            except worker_module.JobAbandoned:
                outcomes.append("given up")
        refused = w.submit(lambda: "refused")
        outcomes.append("given up" if isinstance(refused.exception(), worker_module.JobAbandoned) else "taken")
        holds = loop._holds  # type: ignore[attr-defined]
        release.set()
        while w.busy:
            await asyncio.sleep(0.01)
        again = await w.submit(lambda: "again")
        w.stop()
        return outcomes, holds, again

    outcomes, holds, again = run(main(), clock="virtual")
    assert outcomes == ["given up", "given up", "given up"] and holds == 0 and again == "again"


def test_a_signal_handler_installed_at_module_level_loads_and_is_not_installed(tmp_path: Path) -> None:
    """Review of the loading thread: `signal.signal(...)` at module level (OpenRTM examples catch SIGINT) gave
    "signal only works in main thread"; and rtcpy must own the process's signals anyway."""
    import signal

    body = STUCK.replace("Stuck", "Sig") + "\nPREVIOUS = signal.signal(signal.SIGINT, lambda *a: None)\n"
    legacy_file(tmp_path, "Sig", body, imports="import signal\n")
    before = signal.getsignal(signal.SIGINT)
    module = sys.modules[load_component_file("Sig.py", tmp_path).__module__]
    assert before == module.PREVIOUS  # type: ignore[attr-defined]
    assert signal.getsignal(signal.SIGINT) is before


SLOWER = '''
class Slower(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)
        self.answers = []

    def onExecute(self, ec_id):
        if not self.answers:
            self.answers.append(str(self.getExecutionContext(0).set_rate(1.0)))
        return RTC.RTC_OK
'''


def test_a_legacy_component_cannot_slow_its_context_below_a_participants_min_rate(tmp_path: Path) -> None:
    """Issue 9's breaker: `getExecutionContext(0).set_rate(1.0)` from a legacy file reached the context
    directly and the control loop ran at 1 Hz, nothing said. The context itself refuses a rate below a
    participant's min_rate, whoever asks: the legacy call gets BAD_PARAMETER and the rate stays."""
    legacy_file(tmp_path, "Slower", SLOWER)
    f = system_file(tmp_path, f"  Slower0: {{type: 'openrtm:Slower.py'}}\n  Ticker0: {{type: '{TICKER}'}}\n", "")
    system = run_for(f, 1.0)
    assert system.components["Slower0"].legacy.answers == ["BAD_PARAMETER"]
    assert system.contexts["main"].rate == 10 and system.components["Ticker0"].cycles >= 9
