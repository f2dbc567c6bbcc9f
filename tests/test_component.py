"""Lifecycle, callbacks, error isolation, execution contexts on the virtual clock."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
from unittest import mock

import pytest

from rtcpy import (
    ConfigModel,
    ContextStats,
    DataFlowComponent,
    LifeCycleState,
    OutPort,
    PeriodicExecutionContext,
    ReturnCode,
    StateError,
    SteppedExecutionContext,
)
from rtcpy_idl import RTC


class Probe(DataFlowComponent):
    """Records every callback; `fail_in` names callbacks that raise."""

    out = OutPort(RTC.TimedLong)

    class Config(ConfigModel):
        level: int = 0

    def __init__(self, name: str, fail_in: tuple[str, ...] = (), work: float = 0.0) -> None:
        super().__init__(name)
        self.calls: list[str] = []
        self.fail_in = fail_in
        self.times: list[float] = []

    def _hit(self, name: str) -> None:
        self.calls.append(name)
        if name in self.fail_in:
            raise RuntimeError(f"boom in {name}")

    def on_initialize(self) -> None:
        self._hit("on_initialize")

    def on_finalize(self) -> None:
        self._hit("on_finalize")

    def on_startup(self, ec_id: int) -> None:
        self._hit("on_startup")

    def on_shutdown(self, ec_id: int) -> None:
        self._hit("on_shutdown")

    async def on_activated(self, ec_id: int) -> None:
        await asyncio.sleep(0)
        self._hit("on_activated")

    def on_deactivated(self, ec_id: int) -> None:
        self._hit("on_deactivated")

    def on_execute(self, ec_id: int) -> None:
        self.times.append(asyncio.get_running_loop().time())
        self._hit("on_execute")

    def on_state_update(self, ec_id: int) -> None:
        self._hit("on_state_update")

    def on_rate_changed(self, ec_id: int) -> None:
        self._hit("on_rate_changed")

    def on_aborting(self, ec_id: int) -> None:
        self._hit("on_aborting")

    def on_error(self, ec_id: int) -> None:
        self._hit("on_error")

    def on_reset(self, ec_id: int) -> None:
        self._hit("on_reset")

    def on_config_changed(self, changed: frozenset[str]) -> None:
        self._hit(f"config:{sorted(changed)}")


async def running(ec: PeriodicExecutionContext | SteppedExecutionContext, *comps: Probe) -> None:
    for c in comps:
        ec.add_component(c)
        await c._initialize()
    await ec.startup()
    for c in comps:
        await ec.activate_component(c)
    await ec.start()


def test_full_lifecycle_order(vrun) -> None:
    async def main() -> Probe:
        ec = SteppedExecutionContext("s")
        p = Probe("P0")
        await running(ec, p)
        await ec.tick(2)
        await ec.deactivate_component(p)
        await ec.tick()
        await ec.stop()
        await p._finalize()
        return p

    p = vrun(main())
    assert p.calls == [
        "on_initialize",
        "on_startup",
        "on_activated",
        "on_execute",
        "on_state_update",
        "on_execute",
        "on_state_update",
        "on_deactivated",
        "on_shutdown",
        "on_finalize",
    ]


def test_exception_puts_only_that_component_in_error_logged_once(vrun, caplog) -> None:
    async def main() -> tuple[Probe, Probe]:
        ec = SteppedExecutionContext("s")
        bad, good = Probe("Bad0", fail_in=("on_execute",)), Probe("Good0")
        await running(ec, bad, good)
        await ec.tick(5)
        return bad, good

    with caplog.at_level(logging.ERROR):
        bad, good = vrun(main())
    assert bad.lifecycle_state is LifeCycleState.ERROR and good.lifecycle_state is LifeCycleState.ACTIVE
    assert good.calls.count("on_execute") == 5
    assert bad.calls.count("on_execute") == 1 and bad.calls.count("on_aborting") == 1
    assert bad.calls.count("on_error") == 4
    tracebacks = [r for r in caplog.records if "boom in on_execute" in r.getMessage()]
    assert len(tracebacks) == 1 and "Traceback" in tracebacks[0].getMessage()
    assert bad.last_error == "on_execute: RuntimeError: boom in on_execute"


def test_returning_error_is_a_failure_and_reset_recovers(vrun) -> None:
    class Sulky(Probe):
        def on_execute(self, ec_id: int) -> ReturnCode:
            return ReturnCode.ERROR

    async def main() -> Sulky:
        ec = SteppedExecutionContext("s")
        s = Sulky("S0")
        await running(ec, s)
        await ec.tick()
        assert s.lifecycle_state is LifeCycleState.ERROR
        with pytest.raises(StateError, match="activate needs INACTIVE"):
            await ec.activate_component(s)
        await ec.reset_component(s)
        assert s.lifecycle_state is LifeCycleState.INACTIVE and s.calls[-1] == "on_reset"
        await ec.activate_component(s)
        return s

    assert vrun(main()).lifecycle_state is LifeCycleState.ACTIVE


def test_failed_activation_goes_to_error(vrun) -> None:
    async def main() -> Probe:
        ec = SteppedExecutionContext("s")
        p = Probe("P0", fail_in=("on_activated",))
        await running(ec, p)
        return p

    p = vrun(main())
    assert p.lifecycle_state is LifeCycleState.ERROR and "boom in on_activated" in (p.last_error or "")


def test_periodic_absolute_deadlines_no_drift(vrun) -> None:
    class Slow(Probe):
        def on_execute(self, ec_id: int) -> None:
            super().on_execute(ec_id)
            asyncio.get_running_loop().advance(0.004)  # 4 ms of work, in virtual time

    async def main() -> tuple[Slow, PeriodicExecutionContext]:
        ec = PeriodicExecutionContext("p", rate=40)
        s = Slow("S0")
        await running(ec, s)
        await asyncio.sleep(60.0)
        await ec.stop()
        return s, ec

    spans: list[float] = []  # each cycle's wall time, as the context judges it
    record = ContextStats.record

    def recording(self: ContextStats, exec_s: float, jitter_s: float | None) -> None:
        spans.append(exec_s)
        record(self, exec_s, jitter_s)

    with mock.patch.object(ContextStats, "record", recording):
        s, ec = vrun(main())
    t = s.times
    t0 = t[0]
    # every cycle starts exactly on t0 + k/40: a relative sleep would drift by 4 ms per cycle
    assert len(t) in (2400, 2401)
    assert max(abs(ti - (t0 + k / 40)) for k, ti in enumerate(t)) < 1e-6
    # virtual time spent in a cycle is no overrun; a cycle whose *wall* time passes the period is one (it would
    # overrun on the real clock), which a machine under heavy load can cause: exactly those are counted
    assert len(spans) == len(t) and ec.stats.overruns == sum(e > 1 / 40 for e in spans)


def test_overrun_counted_and_no_catch_up_burst(vrun) -> None:
    class Stall(Probe):
        def on_execute(self, ec_id: int) -> None:
            super().on_execute(ec_id)
            if len(self.times) == 3:
                asyncio.get_running_loop().advance(0.1)  # a 100 ms stall at 40 Hz: 4 deadlines missed

    async def main() -> tuple[Stall, PeriodicExecutionContext]:
        ec = PeriodicExecutionContext("p", rate=40)
        s = Stall("S0")
        await running(ec, s)
        await asyncio.sleep(0.5)
        return s, ec

    s, ec = vrun(main())
    gaps = [b - a for a, b in zip(s.times, s.times[1:], strict=False)]
    assert ec.stats.overruns == 1 and ec.stats.missed_deadlines == 4
    assert min(gaps) > 0.02  # no burst of cycles closer than a period
    assert s.times[3] == pytest.approx(s.times[0] + 0.175)  # resumes on the grid, at the next deadline ahead


def test_rate_change_at_runtime(vrun) -> None:
    async def main() -> Probe:
        ec = PeriodicExecutionContext("p", rate=10)
        p = Probe("P0")
        await running(ec, p)
        await asyncio.sleep(1.0)
        await ec.set_rate(100)
        await asyncio.sleep(1.0)
        return p

    p = vrun(main())
    assert "on_rate_changed" in p.calls
    late = [b - a for a, b in zip(p.times[-20:], p.times[-19:], strict=False)]
    assert all(g == pytest.approx(0.01) for g in late)
    with pytest.raises(ValueError, match=r"rate must be in \[0.001, 10000\] Hz"):
        PeriodicExecutionContext("x", rate=0)


def test_a_faster_rate_takes_effect_at_once_on_the_grid_of_the_last_cycle(vrun) -> None:
    """BW8: 0.01 Hz, then 40 Hz: the sleep toward the old deadline (100 s away) ran on, and no cycle came for up
    to 100 s. Now the sleep ends, and the cycles follow the new period from the last cycle's deadline (t = 0),
    its first deadline not yet past (no false lateness); a slower rate still waits for the pending deadline."""

    async def main() -> tuple[Probe, PeriodicExecutionContext, float]:
        ec = PeriodicExecutionContext("p", rate=0.01)
        p = Probe("P0")
        t0 = asyncio.get_running_loop().time()
        await running(ec, p)
        await asyncio.sleep(1.01)
        await ec.set_rate(40)
        await asyncio.sleep(1.0)
        await ec.stop()  # (RL8: left running, a context still asleep toward t = 100 s hung the loop's end)
        return p, ec, t0

    p, ec, t0 = vrun(main())
    times = [t - t0 for t in p.times]
    assert times[0] == pytest.approx(0.0) and len(times) >= 40  # before: the first cycle only, up to t = 100 s
    assert times[1] == pytest.approx(1.025)  # the first deadline of 0 + k/40 s not yet past at t = 1.01
    assert all(b - a == pytest.approx(0.025) for a, b in itertools.pairwise(times[1:]))
    assert ec.stats.overruns == 0 and ec.stats.missed_deadlines == 0


def test_two_faster_rates_in_a_row_keep_the_context_running(vrun) -> None:
    """RL8: two faster set_rate calls with no loop round between them cancelled the sleeping task twice, which
    read as a stop: the context's task ended and no cycle ran again. The second takes the pending wake-up."""

    async def main() -> tuple[Probe, bool]:
        ec = PeriodicExecutionContext("p", rate=0.01)
        p = Probe("P0")
        await running(ec, p)
        await asyncio.sleep(1.01)
        await ec.set_rate(20)
        await ec.set_rate(40)
        await asyncio.sleep(1.0)
        dead = ec._task is not None and ec._task.done()
        await ec.stop()
        return p, dead

    p, dead = vrun(main())
    assert not dead and p.calls.count("on_execute") >= 40


def test_several_components_run_in_order(vrun) -> None:
    order: list[str] = []

    class Tagged(Probe):
        def on_execute(self, ec_id: int) -> None:
            order.append(self.instance_name)

    async def main() -> None:
        ec = SteppedExecutionContext("s")
        await running(ec, Tagged("A"), Tagged("B"), Tagged("C"))
        await ec.tick(2)

    vrun(main())
    assert order == ["A", "B", "C", "A", "B", "C"]


def test_transition_waits_for_cycle_end_and_times_out(vrun) -> None:
    class Hog(Probe):
        async def on_execute(self, ec_id: int) -> None:
            await asyncio.sleep(10)

    async def main() -> None:
        ec = PeriodicExecutionContext("p", rate=40, transition_timeout=0.5)
        h = Hog("H0")
        await running(ec, h)
        await asyncio.sleep(0.1)
        with pytest.raises(TimeoutError, match="did not end within 0.5 s"):
            await ec.deactivate_component(h)
        await ec.stop()

    vrun(main())


def test_statistics_have_mean_p99_max(vrun) -> None:
    async def main() -> dict:
        ec = PeriodicExecutionContext("p", rate=100)
        await running(ec, Probe("P0"))
        await asyncio.sleep(1)
        return ec.stats.as_dict()

    d = vrun(main())
    assert d["cycles"] >= 100
    assert d["jitter_s"] == {"mean": 0.0, "p99": 0.0, "max": 0.0}  # virtual clock: every cycle on its deadline
    assert 0 < d["exec_time_s"]["mean"] <= d["exec_time_s"]["p99"] <= d["exec_time_s"]["max"]


def test_statistics_summaries_are_computed_from_the_samples() -> None:
    from rtcpy import ContextStats

    st = ContextStats()
    for i in range(1, 101):  # exec 1..100 ms, jitter 0..99 µs
        st.record(i / 1000, (i - 1) / 1e6)
    d = st.as_dict()
    assert d["cycles"] == 100
    assert d["exec_time_s"]["mean"] == pytest.approx(0.0505)
    assert d["exec_time_s"]["p99"] == pytest.approx(0.09901)
    assert d["exec_time_s"]["max"] == pytest.approx(0.1)
    assert d["jitter_s"]["max"] == pytest.approx(99e-6)


def test_config_change_applied_between_cycles_with_hook(vrun) -> None:
    async def main() -> Probe:
        ec = PeriodicExecutionContext("p", rate=40)
        p = Probe("P0")
        p.configuration.add_set("high", {"level": 5})
        await running(ec, p)
        await asyncio.sleep(0.1)
        await p.activate_config_set("high")
        assert p.config.level == 5
        return p

    p = vrun(main())
    i = p.calls.index("config:['level']")
    assert p.calls[i - 1] == "on_state_update"  # between two cycles, never inside one


# -- issue 8 §2: every callback and task owned and loud ---------------------------------------------------
def _decorated(fn):  # any decorator that returns a plain function returning a coroutine
    def wrapper(*args, **kw):
        return fn(*args, **kw)

    return wrapper


class CoroutineReturner(DataFlowComponent):
    @_decorated
    async def on_execute(self, ec_id: int) -> None:
        raise RuntimeError("inside a coroutine returned by a plain callable")


def test_a_plain_callable_returning_a_coroutine_is_awaited(vrun) -> None:
    """(7) was silently dropped: the component stayed ACTIVE."""

    async def main() -> CoroutineReturner:
        ec = SteppedExecutionContext("s")
        c = CoroutineReturner("C0")
        await running(ec, c)
        await ec.tick()
        return c

    c = vrun(main())
    assert c.lifecycle_state is LifeCycleState.ERROR
    assert c.last_error == "on_execute: RuntimeError: inside a coroutine returned by a plain callable"


def test_an_error_in_on_state_update_is_reported_as_such(vrun) -> None:
    """(8) was reported as on_execute."""

    async def main() -> Probe:
        ec = SteppedExecutionContext("s")
        p = Probe("P0", fail_in=("on_state_update",))
        await running(ec, p)
        await ec.tick()
        return p

    p = vrun(main())
    assert p.last_error == "on_state_update: RuntimeError: boom in on_state_update"


def test_a_failing_on_reset_stays_in_error_without_a_second_on_aborting(vrun) -> None:
    """(9) on_aborting was called twice."""

    async def main() -> Probe:
        ec = SteppedExecutionContext("s")
        p = Probe("P0", fail_in=("on_execute", "on_reset"))
        await running(ec, p)
        await ec.tick()
        await ec.reset_component(p)
        return p

    p = vrun(main())
    assert p.calls.count("on_aborting") == 1 and p.calls.count("on_reset") == 1
    assert p.lifecycle_state is LifeCycleState.ERROR and p.last_error.startswith("on_reset: RuntimeError")


class Spawner(DataFlowComponent):
    """Starts an owned task at activation; `die_after` makes it raise."""

    class Config(ConfigModel):
        die_after: float = -1.0

    def on_activated(self, ec_id: int) -> None:
        self.ticks = 0
        self.cancelled = False
        self.spawn(self._loop(), "loop")

    async def _loop(self) -> None:
        try:
            while True:
                await asyncio.sleep(0.1)
                self.ticks += 1
                if 0 <= self.config.die_after <= self.ticks * 0.1:
                    raise ValueError("the device said SCAN:0")
        except asyncio.CancelledError:
            self.cancelled = True
            raise


def test_an_owned_task_that_dies_puts_its_component_in_error_with_the_cause(vrun) -> None:
    async def main() -> Spawner:
        ec = PeriodicExecutionContext("p", rate=10)
        s = Spawner("S0")
        s.configuration.set_override("die_after", 0.3)
        s.config = s.configuration.resolve("default")
        await running(ec, s)
        await asyncio.sleep(1.0)
        await ec.stop()
        return s

    s = vrun(main())
    assert s.lifecycle_state is LifeCycleState.ERROR
    assert s.last_error == "task loop: ValueError: the device said SCAN:0"
    assert len(s._tasks) == 0


def test_owned_tasks_are_cancelled_and_awaited_at_deactivate_and_finalize(vrun) -> None:
    async def main() -> tuple[Spawner, int, int]:
        ec = PeriodicExecutionContext("p", rate=10)
        s = Spawner("S0")
        await running(ec, s)
        await asyncio.sleep(0.35)
        await ec.deactivate_component(s)
        ticks = s.ticks
        assert s.cancelled and len(s._tasks) == 0
        await asyncio.sleep(0.5)
        await ec.activate_component(s)
        await asyncio.sleep(0.25)
        await ec.stop()
        await s._finalize()
        return s, ticks, s.ticks

    s, at_deactivate, at_end = vrun(main())
    assert at_deactivate == 3 and at_end == 2  # nothing ran while inactive; the second activation restarted it
    assert len(s._tasks) == 0


def test_a_config_change_that_times_out_is_never_applied_later(vrun) -> None:
    """(13) it was applied at the next cycle although the caller was told it failed."""

    class Slow(Probe):
        def on_execute(self, ec_id: int) -> None:
            import time

            time.sleep(0.0)
            super().on_execute(ec_id)

    async def main() -> Probe:
        ec = PeriodicExecutionContext("p", rate=40, transition_timeout=0.2)
        p = Slow("P0")
        p.configuration.add_set("high", {"level": 5})
        await running(ec, p)
        await ec._lock.acquire()  # a cycle that never ends, as far as the change can tell
        with pytest.raises(TimeoutError):
            await p.activate_config_set("high")
        with pytest.raises(TimeoutError):
            await p.set_config("level", 7)
        ec._lock.release()
        await asyncio.sleep(0.2)
        await ec.stop()
        return p

    p = vrun(main())
    assert p.config.level == 0 and p.active_set == "default"
    assert "level" not in p.configuration.sets["default"]
    assert not any(c.startswith("config:") for c in p.calls)


def test_a_cycle_longer_than_its_period_is_an_overrun_on_the_virtual_clock(vrun) -> None:
    import time

    class Busy(DataFlowComponent):
        def on_execute(self, ec_id: int) -> None:
            time.sleep(0.03)  # wall time; the virtual clock stands still meanwhile

    async def main() -> dict:
        ec = PeriodicExecutionContext("p", rate=40)
        await running(ec, Busy("B0"))
        await asyncio.sleep(0.1)
        await ec.stop()
        return ec.stats.as_dict()

    d = vrun(main())
    assert d["cycles"] >= 4 and d["overruns"] == d["cycles"]


def test_wait_for_is_used_nowhere() -> None:
    """(15) asyncio.wait_for can swallow a cancellation on 3.11 (DEVELOPERS.md): the code must not use it."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    users = [
        str(p.relative_to(root))
        for d in ("rtcpy", "components", "bench")
        for p in (root / d).rglob("*.py")
        if re.search(r"\bwait_for\(", p.read_text())
    ]
    assert users == []


def test_config_model_refuses_nan_and_inf_unless_allowed() -> None:
    from rtcpy import ConfigurationError, ConfigurationSets, param

    class C(ConfigModel):
        a: float = param(1.0, gt=0, le=10, unit="m", description="a length")
        b: float = param(float("inf"), allow_inf=True, description="unbounded")

    sets = ConfigurationSets(C, "X0")
    for bad in ({"a": "nan"}, {"a": "inf"}, {"a": "-1"}, {"a": "11"}, {"b": "nan"}):
        with pytest.raises(ConfigurationError):
            sets.resolve("default", bad)
    assert sets.resolve("default", {"b": "inf"}).b == float("inf")


def test_the_public_surface_is_one_list_imported_on_first_use() -> None:
    import subprocess
    import sys

    import rtcpy

    assert sorted(rtcpy.__all__) == sorted(rtcpy._LAZY), "__all__ and _LAZY must name the same things"
    for name in rtcpy.__all__:
        assert getattr(rtcpy, name) is not None
    out = subprocess.run(
        [sys.executable, "-c", "import sys, rtcpy; print('numpy' in sys.modules, 'pydantic' in sys.modules)"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    assert out == ["False", "False"]


# -- found in review ------------------------------------------------------------------------------------
def test_concurrent_configuration_changes_are_serialised_and_none_is_lost(vrun) -> None:
    class Two(Probe):
        class Config(ConfigModel):
            a: int = 0
            b: int = 0

        async def on_execute(self, ec_id: int) -> None:
            await asyncio.sleep(0.005)  # a cycle that awaits: the changes queue behind it

    async def main() -> Two:
        ec = PeriodicExecutionContext("p", rate=40)
        t = Two("T0")
        await running(ec, t)
        await asyncio.sleep(0.05)
        await asyncio.gather(t.set_config("a", 1), t.set_config("b", 2))
        await ec.stop()
        return t

    t = vrun(main())
    assert (t.config.a, t.config.b) == (1, 2)
    assert t.configuration.sets["default"] == {"a": 1, "b": 2}


def test_a_failing_on_finalize_leaves_no_task_behind(vrun) -> None:
    async def main() -> Probe:
        p = Probe("P0", fail_in=("on_finalize",))
        await p._initialize()
        await p._finalize()
        await asyncio.sleep(0.1)
        return p

    p = vrun(main())
    assert p.last_error == "on_finalize: RuntimeError: boom in on_finalize"
    assert "on_aborting" not in p.calls and p._aborting is None


def test_a_task_that_ignores_its_cancel_cannot_hold_the_context(vrun) -> None:
    class Stubborn(DataFlowComponent):
        def on_activated(self, ec_id: int) -> None:
            self.spawn(self._never(), "stubborn")

        async def _never(self) -> None:
            for _ in range(20):  # swallows its first 20 cancels (about 20 s of the group's re-cancels)
                with contextlib.suppress(asyncio.CancelledError):
                    await asyncio.sleep(10)

    async def main() -> tuple[Stubborn, float]:
        ec = PeriodicExecutionContext("p", rate=10)
        s = Stubborn("S0")
        await running(ec, s)
        await asyncio.sleep(0.1)  # the task is inside its sleep
        loop = asyncio.get_running_loop()
        t = loop.time()
        await ec.deactivate_component(s)
        took = loop.time() - t
        await ec.stop()
        await asyncio.sleep(30)  # let the abandoned task give up, so the loop can close
        return s, took

    s, took = vrun(main())
    assert took <= 6.0  # the task group's limit (5 s), not for ever
    assert s.lifecycle_state is LifeCycleState.ERROR and "did not end within 5.0 s" in (s.last_error or "")


def test_a_context_rate_is_bounded() -> None:
    for bad in (0, -1, 1e9, float("nan"), float("inf"), 1e-300, 0.0009, True):
        with pytest.raises(ValueError, match=r"rate must be in \[0.001, 10000\] Hz"):
            PeriodicExecutionContext("p", rate=bad)


def test_async_listeners_and_observers_are_refused_and_an_awaitable_result_counted() -> None:
    from rtcpy import InPort, Listener, connect

    class Src(DataFlowComponent):
        out = OutPort(RTC.TimedLong)

    class Dst(DataFlowComponent):
        inp = InPort(RTC.TimedLong)

    s, d = Src("S0"), Dst("D0")
    connect(s.out, d.inp)

    async def listener(con: object, x: object) -> None: ...

    with pytest.raises(TypeError, match="is async; listeners and observers are plain functions"):
        d.inp.add_listener(Listener.ON_RECEIVED, listener)
    with pytest.raises(TypeError, match="is async"):
        s.out.observe(listener)  # type: ignore[arg-type]

    def sneaky(con: object, x: object) -> object:  # a plain function that returns a coroutine
        return listener(con, x)

    d.inp.add_listener(Listener.ON_RECEIVED, sneaky)
    s.out.write(RTC.TimedLong(RTC.Time(0, 0), 1))
    assert d.inp.listeners.errors == 1  # counted, the coroutine closed (no "never awaited" warning)


@pytest.mark.parametrize("name", ["lifecycle_state", "change_listeners", "config"])
def test_a_port_cannot_take_the_name_of_a_framework_attribute(name: str) -> None:
    """A port named `change_listeners` replaced the recorder's list of change listeners on the instance (the
    next state change iterated the port): such names are refused when the class is made."""
    with pytest.raises(TypeError, match=f"port name {name!r} is taken by DataFlowComponent"):
        type("Clash", (DataFlowComponent,), {name: OutPort(RTC.TimedLong)})
