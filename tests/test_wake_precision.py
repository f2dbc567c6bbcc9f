"""The periodic context's opt-in wake-up options (rtcpy/_core/waker.py `WakePrecision`): the PM QoS request
`cpu_dma_latency` [µs] (a descriptor of /dev/cpu_dma_latency held open while a real-clock context runs) and the
busy wait `spin_us` [µs] before each deadline. Bounds named, parsed from the system file and rtc.conf, refused
with a warning where the file is absent or not permitted (the context runs on), released at stop (the descriptor
gone from /proc/self/fd), never applied on the virtual clock or to a stepped context. The thread fallback's timer
slack. No timing in pass/fail: cycles and calls are counted, descriptors and arguments looked at."""

from __future__ import annotations

import asyncio
import ctypes
import os
import sys
import threading
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rtcpy import DataFlowComponent, PeriodicExecutionContext
from rtcpy._config.properties import read_rtc_conf
from rtcpy._config.yaml import SourceError
from rtcpy._core import context as context_mod
from rtcpy._core import waker as waker_mod
from rtcpy._core.waker import MAX_DMA_LATENCY_US, MAX_SPIN_US, ThreadWaker, WakePrecision
from rtcpy._system.build import load_system
from rtcpy._system.spec import SpecErrors

from .context_files import periodic as _ec
from .context_files import run_until, system_file

linux_only = pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc/self/fd (Linux)")


def _fds_to(path: str) -> list[int]:
    """This process's descriptors open on `path` (from /proc/self/fd)."""
    found = []
    for name in os.listdir("/proc/self/fd"):
        try:
            if os.readlink(f"/proc/self/fd/{name}") == path:
                found.append(int(name))
        except OSError:  # the listing's own descriptor, closed meanwhile
            continue
    return found


# -- bounds ------------------------------------------------------------------------------------------------
@given(st.one_of(st.none(), st.integers(0, MAX_DMA_LATENCY_US)), st.integers(0, MAX_SPIN_US))
def test_values_within_the_bounds_are_kept(latency: int | None, spin: int) -> None:
    p = WakePrecision(latency, spin)
    assert (p.cpu_dma_latency, p.spin_us) == (latency, spin)
    assert p.enabled == (latency is not None or spin > 0)


@given(st.one_of(st.integers(max_value=-1), st.integers(min_value=MAX_DMA_LATENCY_US + 1)))
def test_a_latency_outside_0_to_2000000_is_refused_naming_the_bound(v: int) -> None:
    with pytest.raises(ValueError, match=r"cpu_dma_latency .*\[0, 2000000\] µs"):
        WakePrecision(v)


@given(st.one_of(st.integers(max_value=-1), st.integers(min_value=MAX_SPIN_US + 1)))
def test_a_spin_outside_0_to_1000_is_refused_naming_the_bound(v: int) -> None:
    with pytest.raises(ValueError, match=r"spin_us .*\[0, 1000\] µs"):
        WakePrecision(spin_us=v)


@pytest.mark.parametrize("v", [True, 1.5, "0", float("nan")])
def test_values_that_are_not_integers_are_refused(v: Any) -> None:
    with pytest.raises(ValueError, match="cpu_dma_latency"):
        WakePrecision(v)
    with pytest.raises(ValueError, match="spin_us"):
        WakePrecision(spin_us=v)


@given(st.integers(0, MAX_SPIN_US), st.floats(1.0, 10_000.0))
def test_the_busy_wait_is_at_most_half_the_period(spin: int, rate: float) -> None:
    s = WakePrecision(spin_us=spin).spin_s(1 / rate)
    assert 0 <= s <= 1 / rate / 2 and s <= spin * 1e-6
    assert s == min(spin * 1e-6, 0.5 / rate)


# -- the configuration keys ---------------------------------------------------------------------------------
def test_the_default_is_off(tmp_path: Path) -> None:
    s = load_system(system_file(tmp_path, "contexts:\n  main: {type: periodic}\n"))
    assert _ec(s).precision == WakePrecision() and not _ec(s).precision.enabled
    assert "precision" not in _ec(s).describe()


def test_the_system_file_sets_them(tmp_path: Path) -> None:
    s = load_system(system_file(tmp_path, "contexts:\n  main: {type: periodic, cpu_dma_latency: 0, spin_us: 200}\n"))
    assert _ec(s).precision == WakePrecision(0, 200)


@pytest.mark.parametrize(
    ("entry", "bound"),
    [("cpu_dma_latency: -1", "0"), ("cpu_dma_latency: 2000001", "2000000"), ("cpu_dma_latency: 0.5", "integer"),
     ("cpu_dma_latency: '0'", "integer"), ("spin_us: 1001", "1000"), ("spin_us: -1", "0"),
     ("spin_us: 1.5", "integer")],
)  # fmt: skip
def test_the_system_file_refuses_a_bad_value_naming_the_bound(tmp_path: Path, entry: str, bound: str) -> None:
    with pytest.raises((SpecErrors, SourceError)) as e:
        load_system(system_file(tmp_path, f"contexts:\n  main: {{type: periodic, {entry}}}\n"))
    assert bound in str(e.value) and ":3" in str(e.value)


@pytest.mark.parametrize("entry", ["cpu_dma_latency: 0", "spin_us: 100", "spin_us: 0"])
def test_a_stepped_context_refuses_them(tmp_path: Path, entry: str) -> None:
    with pytest.raises((SpecErrors, SourceError)) as e:
        load_system(system_file(tmp_path, f"contexts:\n  main: {{type: stepped, {entry}}}\n"))
    assert "applies to periodic contexts only" in str(e.value) and ":3" in str(e.value)


def test_rtc_conf_sets_them_and_the_system_file_wins(tmp_path: Path) -> None:
    conf = "exec_cxt.periodic.cpu_dma_latency: 10\nexec_cxt.periodic.spin_us: 300\n"
    s = load_system(system_file(tmp_path, "contexts:\n  main: {type: periodic}\n  other: {spin_us: 0}\n", conf))
    assert _ec(s).precision == WakePrecision(10, 300)
    assert _ec(s, "other").precision == WakePrecision(10, 0)
    c = read_rtc_conf(tmp_path / "rtc.conf")
    assert (c.periodic_cpu_dma_latency, c.periodic_spin_us) == (10, 300)


@pytest.mark.parametrize(
    ("line", "bound"),
    [("exec_cxt.periodic.cpu_dma_latency: 2000001", "2000000"), ("exec_cxt.periodic.cpu_dma_latency: -1", "2000000"),
     ("exec_cxt.periodic.spin_us: 1001", "1000"), ("exec_cxt.periodic.spin_us: 1e2", "1000"),
     ("exec_cxt.periodic.spin_us: " + "9" * 50, "1000")],
)  # fmt: skip
def test_rtc_conf_refuses_a_bad_value_at_its_line(tmp_path: Path, line: str, bound: str) -> None:
    (tmp_path / "rtc.conf").write_text(f"logger.enable: NO\n{line}\n", encoding="utf-8")
    with pytest.raises(SourceError) as e:
        read_rtc_conf(tmp_path / "rtc.conf")
    assert f"[0, {bound}]" in str(e.value) and ":2" in str(e.value)


# -- held while a real-clock context runs ---------------------------------------------------------------------
class Counter(DataFlowComponent):
    def on_initialize(self) -> None:
        self.n = 0
        self.early = 0  # cycles that started before their deadline (never: the busy wait ends at it)

    def on_execute(self, ec_id: int) -> None:
        self.n += 1
        ec = self.ec
        assert isinstance(ec, PeriodicExecutionContext)
        self.early += ec.started < ec.deadline


async def _run(ec: PeriodicExecutionContext, cycles: int, during: Any = None) -> Counter:
    """Run `ec` with a Counter until it counted `cycles` (counted, not timed); `during()` once it runs."""
    c = Counter("C0")
    return await run_until(ec, c, lambda: c.n >= cycles, during)  # type: ignore[no-any-return]


@linux_only
def test_the_request_is_written_held_while_the_context_runs_and_released_at_stop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A regular file stands in for /dev/cpu_dma_latency: the int32 written to it is the request, and its
    descriptor in /proc/self/fd is the hold."""
    qos = tmp_path / "cpu_dma_latency"
    qos.write_bytes(b"")
    monkeypatch.setattr(waker_mod, "CPU_DMA_LATENCY", str(qos))
    seen: list[list[int]] = []
    ec = PeriodicExecutionContext("q", 200.0, precision=WakePrecision(cpu_dma_latency=7))
    assert _fds_to(str(qos)) == []
    c = asyncio.run(_run(ec, 5, lambda: seen.append(_fds_to(str(qos)))))
    assert c.n >= 5 and ec.precision_warnings == []
    assert len(seen[0]) == 1  # held while it ran
    assert _fds_to(str(qos)) == []  # released at stop
    assert qos.read_bytes() == (7).to_bytes(4, sys.byteorder, signed=True)


@linux_only
def test_a_context_started_again_holds_it_again_and_two_contexts_hold_one_each(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    qos = tmp_path / "cpu_dma_latency"
    qos.write_bytes(b"")
    monkeypatch.setattr(waker_mod, "CPU_DMA_LATENCY", str(qos))

    async def main() -> list[int]:
        a = PeriodicExecutionContext("a", 100.0, precision=WakePrecision(0))
        b = PeriodicExecutionContext("b", 100.0, precision=WakePrecision(0))
        counts = []
        for _ in range(2):
            await a.start()
            await b.start()
            counts.append(len(_fds_to(str(qos))))
            assert a.describe()["precision"]["held"] is True
            await a.stop()
            counts.append(len(_fds_to(str(qos))))
            await b.stop()
            counts.append(len(_fds_to(str(qos))))
        return counts

    assert asyncio.run(main()) == [2, 1, 0, 2, 1, 0]


@linux_only
def test_a_context_whose_task_fails_releases_it(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    qos = tmp_path / "cpu_dma_latency"
    qos.write_bytes(b"")
    monkeypatch.setattr(waker_mod, "CPU_DMA_LATENCY", str(qos))

    async def main() -> int:
        ec = PeriodicExecutionContext("f", 100.0, precision=WakePrecision(0))

        def broken(*a: Any) -> None:
            raise RuntimeError("a framework bug")

        monkeypatch.setattr(ec.stats, "record", broken)
        await ec.start()
        assert ec._task is not None
        with pytest.raises(RuntimeError):
            await ec._task
        await asyncio.sleep(0)  # the task's done callbacks
        return len(_fds_to(str(qos)))

    assert asyncio.run(main()) == 0


@pytest.mark.parametrize(
    ("error", "why"),
    [(FileNotFoundError(2, "No such file or directory"), "absent"),
     (PermissionError(13, "Permission denied"), "not permitted")],
)  # fmt: skip
def test_a_refused_request_is_a_warning_and_the_context_runs_on(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, error: OSError, why: str
) -> None:
    real_open = os.open

    def refusing_open(path: Any, *a: Any, **k: Any) -> int:
        if path == waker_mod.CPU_DMA_LATENCY:
            raise error
        return real_open(path, *a, **k)

    monkeypatch.setattr(os, "open", refusing_open)
    ec = PeriodicExecutionContext("r", 200.0, precision=WakePrecision(cpu_dma_latency=0))
    with caplog.at_level("WARNING", logger="rtcpy.context"):
        c = asyncio.run(_run(ec, 5))
    assert c.n >= 5  # ran on
    assert len(ec.precision_warnings) == 1 and why in ec.precision_warnings[0]
    assert "cpu_dma_latency 0 µs refused" in ec.precision_warnings[0] and "/dev/cpu_dma_latency" in caplog.text
    assert ec.describe()["precision"]["refused"] == ec.precision_warnings
    assert ec.describe()["precision"]["held"] is False


def test_a_refused_write_closes_what_it_opened(tmp_path: Path) -> None:
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full here")
    fd, warnings = WakePrecision(0).hold_latency("t", "/dev/full")  # every write: ENOSPC
    assert fd is None and len(warnings) == 1 and "writing /dev/full" in warnings[0]
    assert _fds_to("/dev/full") == []


@linux_only
def test_the_real_device_is_held_and_released_where_permitted() -> None:
    """On /dev/cpu_dma_latency itself (root: held for a few cycles): one descriptor while it runs, none after."""
    path = waker_mod.CPU_DMA_LATENCY
    if not os.access(path, os.W_OK):
        pytest.skip(f"{path} is absent or not writable here")
    seen: list[list[int]] = []
    ec = PeriodicExecutionContext("d", 200.0, precision=WakePrecision(cpu_dma_latency=0))
    asyncio.run(_run(ec, 3, lambda: seen.append(_fds_to(path))))
    assert len(seen[0]) == 1 and ec.precision_warnings == []
    assert _fds_to(path) == []


# -- never on the virtual clock -------------------------------------------------------------------------------
def test_the_virtual_clock_takes_no_request_and_spins_never(monkeypatch: pytest.MonkeyPatch, vrun: Any) -> None:
    calls: list[str] = []

    def hold(self: WakePrecision, who: str, path: str | None = None) -> tuple[None, list[str]]:
        calls.append("hold")
        return None, []

    monkeypatch.setattr(WakePrecision, "hold_latency", hold)
    monkeypatch.setattr(context_mod, "spin_until", lambda deadline: calls.append("spin"))

    async def main() -> tuple[int, float]:
        ec = PeriodicExecutionContext("v", 40.0, precision=WakePrecision(0, 1000))
        refused: list[str] = []

        async def ten_seconds() -> None:
            await asyncio.sleep(10.0)  # virtual: 400 deadlines in no real time
            refused.extend(ec.describe()["precision"]["refused"])

        await run_until(ec, Counter("C0"), lambda: True, ten_seconds)
        return ec.stats.cycles, ec.stats.jitter_max, refused

    cycles, jitter, refused = vrun(main())
    assert calls == []
    assert cycles == 400 and jitter == 0.0  # exact deadlines, as without the options
    assert refused == ["not applied on the virtual clock (its time is not the machine's)"]  # said, not silent


# -- the busy wait -------------------------------------------------------------------------------------------
def _spy_spins(monkeypatch: pytest.MonkeyPatch) -> list[tuple[float, float, float]]:
    """(asked deadline, its period, the busy wait's deadline) of every sleep followed by a busy wait: a sleep
    not followed by one (a cycle that ended past deadline - spin sleeps to the deadline itself) is not listed."""
    asked: list[tuple[float, float]] = []
    pairs: list[tuple[float, float, float]] = []
    real_make, real_spin = context_mod.make_waker, context_mod.spin_until

    def spy_make(loop: asyncio.AbstractEventLoop, name: str = "waker") -> Any:
        w = real_make(loop, name)
        real_sleep = w.sleep_until

        async def sleep_until(deadline: float, period: float = 0.0) -> None:
            asked.append((deadline, period))
            await real_sleep(deadline, period)

        w.sleep_until = sleep_until  # type: ignore[method-assign]
        return w

    def spy_spin(deadline: float) -> None:
        pairs.append((*asked[-1], deadline))
        real_spin(deadline)

    monkeypatch.setattr(context_mod, "make_waker", spy_make)
    monkeypatch.setattr(context_mod, "spin_until", spy_spin)
    return pairs


async def _run_until(ec: PeriodicExecutionContext, done: Any, during: Any = None, then: Any = None) -> Counter:
    """Run `ec` with a Counter until `done()` (counted, not timed); `during()` then once, and on until `then()`."""
    return await run_until(ec, Counter("C0"), done, during, then)  # type: ignore[no-any-return]


def test_with_spin_the_waker_is_asked_for_deadline_minus_spin_and_no_cycle_starts_early(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pairs = _spy_spins(monkeypatch)
    ec = PeriodicExecutionContext("s", 250.0, precision=WakePrecision(spin_us=300))
    c = asyncio.run(_run_until(ec, lambda: len(pairs) >= 6))
    assert c.early == 0  # the busy wait ends at the deadline, never before
    for asked_for, period, deadline in pairs:
        assert period == pytest.approx(1 / 250)
        assert deadline - asked_for == pytest.approx(300e-6, abs=1e-12)  # woken spin_us before each deadline


def test_a_rate_change_caps_the_busy_wait_at_half_the_new_period(monkeypatch: pytest.MonkeyPatch) -> None:
    """spin_us 1000 at 100 Hz spins 1 ms; after set_rate(1000) it must spin 0.5 ms (half the new period), not go
    on busy-waiting the whole 1 ms period (RW8: removing the recomputation at a rate change passed every test)."""
    pairs = _spy_spins(monkeypatch)
    ec = PeriodicExecutionContext("r", 100.0, precision=WakePrecision(spin_us=1000))
    at: list[int] = []

    async def faster() -> None:
        await ec.set_rate(1000.0)
        at.append(len(pairs))

    asyncio.run(_run_until(ec, lambda: len(pairs) >= 3, faster, lambda: len(pairs) >= at[0] + 5))
    gaps = [d - a for a, _p, d in pairs]
    assert gaps[0] == pytest.approx(1e-3, abs=1e-9)
    assert gaps[-1] == pytest.approx(0.5e-3, abs=1e-9)


class Busy(Counter):
    """A cycle that takes 0.7 of its period (time.sleep: the loop thread is held, as by a long computation)."""

    def on_execute(self, ec_id: int) -> None:
        super().on_execute(ec_id)
        import time

        time.sleep(0.7 / self.ec.rate)  # type: ignore[union-attr]


def test_a_cycle_that_ends_past_deadline_minus_spin_sleeps_instead_of_spinning(monkeypatch: pytest.MonkeyPatch) -> None:
    """BW8: a cycle longer than period - spin left no sleep at all (the busy wait filled the rest of each period:
    under SCHED_FIFO 95-100 % of a CPU). Each cycle here takes 0.7 period (1.75 ms), past the next deadline -
    spin (0.6 period): a busy wait may only follow a real sleep (its wake-up still ahead when asked for)."""
    import time

    asked: list[tuple[float, float]] = []  # (the deadline asked for, when it was asked)
    spins: list[tuple[float, float]] = []
    real_make = context_mod.make_waker

    def spy_make(loop: asyncio.AbstractEventLoop, name: str = "waker") -> Any:
        w = real_make(loop, name)
        real_sleep = w.sleep_until

        async def sleep_until(deadline: float, period: float = 0.0) -> None:
            asked.append((deadline, time.monotonic()))
            await real_sleep(deadline, period)

        w.sleep_until = sleep_until  # type: ignore[method-assign]
        return w

    monkeypatch.setattr(context_mod, "make_waker", spy_make)
    monkeypatch.setattr(context_mod, "spin_until", lambda deadline: spins.append(asked[-1]))
    ec = PeriodicExecutionContext("b", 400.0, precision=WakePrecision(spin_us=1000))  # 1 ms of a 2.5 ms period
    c = Busy("B0")

    asyncio.run(run_until(ec, c, lambda: c.n >= 8))
    assert len(asked) >= 8
    assert all(wake > when for wake, when in spins), spins  # every busy wait came after a real sleep


def test_spin_until_returns_at_or_after_the_deadline() -> None:
    import time

    for ahead in (0.0, 50e-6, -1.0):
        deadline = time.monotonic() + ahead
        waker_mod.spin_until(deadline)
        assert time.monotonic() >= deadline


# -- the thread fallback's timer slack -------------------------------------------------------------------------
PR_GET_TIMERSLACK = 30


def _slack() -> int:
    return int(ctypes.CDLL(None, use_errno=True).prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0))


@pytest.mark.skipif(sys.platform != "linux", reason="prctl is Linux's")
def test_timer_slack_is_set_for_the_calling_thread_only() -> None:
    before, got = _slack(), list[int]()

    def run() -> None:
        got.append(int(waker_mod._set_timer_slack(1)))
        got.append(_slack())

    t = threading.Thread(target=run)
    t.start()
    t.join()
    assert got == [1, 1]  # set (True), and read back as 1 ns
    assert _slack() == before  # this thread's own slack is unchanged


def test_the_thread_waker_sets_its_own_threads_slack(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[tuple[str, int]] = []
    monkeypatch.setattr(waker_mod, "_set_timer_slack", lambda ns: calls.append((threading.current_thread().name, ns)))

    async def main() -> None:
        w = ThreadWaker(asyncio.get_running_loop(), "tw")
        await w.sleep_until(asyncio.get_running_loop().time() + 0.001)
        w.close()

        class Inherited(ThreadWaker):
            timer_slack_ns = None

        w2 = Inherited(asyncio.get_running_loop(), "tw2")
        w2.close()

    asyncio.run(main())
    assert calls == [("tw", 1)]


# -- the bench's rows of the options ---------------------------------------------------------------------------
def test_the_bench_reports_a_refused_request_as_not_measured_and_says_which_run_meets_which_figure(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """A run whose PM QoS request was refused ran without it: no figures under its name, its row "not
    measured"; the "which" row names, per run, the figures of the target it meets."""
    import numpy as np

    from bench import framework, targets

    def run(late_s: float, cpu_s: float, refused: list[str] | None = None) -> framework.Deadlines:
        return framework.Deadlines(np.full(40, late_s), 40, 40, cpu_s, 1.0, refused=refused or [])

    assert framework.fifo_figures("ec_40Hz_dma", run(1e-4, 0.01, ["cpu_dma_latency 0 µs refused"])) == {}
    figures: dict[str, float] = {}
    for prefix, d in (("ec_40Hz", run(5e-4, 0.005)), ("bare_40Hz", run(1e-3, 0.01)), ("floor_40Hz", run(2e-4, 0)),
                      ("loop_timerfd_40Hz", run(3e-4, 0.01)), ("ec_40Hz_spin500", run(5e-5, 0.03)),
                      ("ec_40Hz_spin100", run(2e-4, 0.008))):  # fmt: skip
        figures.update(framework._figures(prefix, d))
    targets.summary(figures)
    out = capsys.readouterr().out
    dma_row = out[out.index("cpu_dma_latency 0 (PM QoS") :].splitlines()[1]
    assert "not measured: refused" in dma_row and "[not measured]" in dma_row
    which = out[out.index("which run meets") :].splitlines()[1]
    assert "default: CPU;" in which and "spin_us 100: p99+CPU;" in which and "spin_us 500: mean+p99 " in which
    assert "[NOT met]" in which  # no run meets all three
    figures.update(framework._figures("ec_40Hz_dma", run(5e-5, 0.005)))
    targets.summary(figures)
    out = capsys.readouterr().out
    assert "cpu_dma_latency 0: mean+p99+CPU" in out and "[met]" in out[out.index("which run meets") :].splitlines()[1]
    figures["ec_40Hz_dma_machine_poll_pct"] = 30.0  # its idle CPUs polled: the machine's CPU counts against it
    targets.summary(figures)
    out = capsys.readouterr().out
    which = out[out.index("which run meets") :].splitlines()[1]
    assert "cpu_dma_latency 0: mean+p99;" in which and "[NOT met]" in which


def test_the_machine_cpu_snapshot_counts_every_cpu() -> None:
    from bench.framework import MachineCpu

    a = MachineCpu.now()
    b = MachineCpu.now()
    if not a.total:
        pytest.skip("no /proc/stat here")
    use = b.since(a, 1.0)
    assert b.total >= a.total and b.busy >= a.busy and 0 <= use["busy_pct"] <= 100
    assert use["poll_pct"] >= 0 and use["halted_pct"] >= 0
