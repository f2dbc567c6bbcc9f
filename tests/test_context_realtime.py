"""The periodic context's opt-in real-time scheduling (rtcpy/_core/waker.py `RealtimeScheduling`, OpenRTM's
`exec_cxt.periodic.priority` / `cpu_affinity`): bounds named, parsed from the system file and rtc.conf, applied to
the loop thread while the context runs and given back after, refused with a warning (the context runs on at
normal priority) where the system does not permit it, and never applied on the virtual clock. The real
scheduler is changed only in child processes (a test that fails half-way cannot leave pytest under SCHED_FIFO);
in this process the sched_* calls are replaced by a fake that records them. No timing in pass/fail."""

from __future__ import annotations

import asyncio
import json
import logging
import os
import subprocess
import sys
import textwrap
import threading
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from rtcpy import DataFlowComponent, PeriodicExecutionContext
from rtcpy._config.properties import read_rtc_conf
from rtcpy._config.yaml import SourceError
from rtcpy._core import waker as waker_mod
from rtcpy._core.waker import MAX_CPU, MAX_PRIORITY, RealtimeScheduling
from rtcpy._system.build import load_system
from rtcpy._system.spec import SpecErrors

from .context_files import periodic as _ec
from .context_files import run_until, system_file

linux_sched = pytest.mark.skipif(not hasattr(os, "sched_setscheduler"), reason="no sched_setscheduler here")
FIFO = getattr(os, "SCHED_FIFO", 1) | getattr(os, "SCHED_RESET_ON_FORK", 0)  # what the loop thread is given


# -- bounds ------------------------------------------------------------------------------------------------
@given(st.integers(0, MAX_PRIORITY))
def test_a_priority_within_0_to_99_is_kept(p: int) -> None:
    assert RealtimeScheduling(p).priority == p
    assert RealtimeScheduling(p).enabled == (p > 0)


@given(st.one_of(st.integers(max_value=-1), st.integers(min_value=MAX_PRIORITY + 1)))
def test_a_priority_outside_0_to_99_is_refused_naming_the_bound(p: int) -> None:
    with pytest.raises(ValueError, match=r"\[0, 99\]"):
        RealtimeScheduling(p)


@pytest.mark.parametrize("p", [True, 1.5, "50", None])
def test_a_priority_that_is_not_an_integer_is_refused(p: Any) -> None:
    with pytest.raises(ValueError, match=r"\[0, 99\]"):
        RealtimeScheduling(p)


@given(st.lists(st.integers(0, MAX_CPU), max_size=20))
def test_cpu_numbers_within_0_to_1023_are_kept_sorted_once(cpus: list[int]) -> None:
    assert RealtimeScheduling(0, tuple(cpus)).cpu_affinity == tuple(sorted(set(cpus)))
    assert RealtimeScheduling.parse_cpus(",".join(map(str, cpus))) == tuple(cpus)


@pytest.mark.parametrize("cpus", [(-1,), (MAX_CPU + 1,), (True,), (0.0,)])
def test_a_cpu_number_outside_0_to_1023_is_refused(cpus: tuple[Any, ...]) -> None:
    with pytest.raises(ValueError, match=r"\[0, 1023\]"):
        RealtimeScheduling(0, cpus)


@pytest.mark.parametrize("text", ["0,a", "1;2", "-1", "0x1", "1.0", "9" * 5, "0," * 5000])
def test_cpu_lists_that_are_not_numbers_by_commas_are_refused(text: str) -> None:
    with pytest.raises(ValueError, match="cpu_affinity"):
        RealtimeScheduling.parse_cpus(text)


# -- applied to the loop thread (a fake scheduler in this process) ---------------------------------------------
class FakeSched:
    """os.sched_* of one thread: records each change; `refuse` makes the setters raise PermissionError."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, refuse: bool = False) -> None:
        self.policy, self.priority, self.cpus = os.SCHED_OTHER, 0, frozenset({0, 1})
        self.calls: list[tuple[str, Any]] = []
        self.refuse = refuse
        for name in ("sched_getscheduler", "sched_getparam", "sched_setscheduler", "sched_getaffinity",
                     "sched_setaffinity"):  # fmt: skip
            monkeypatch.setattr(os, name, getattr(self, name), raising=False)

    def sched_getscheduler(self, pid: int) -> int:
        return self.policy

    def sched_getparam(self, pid: int) -> os.sched_param:
        return os.sched_param(self.priority)

    def sched_setscheduler(self, pid: int, policy: int, param: os.sched_param) -> None:
        self.calls.append(("scheduler", (policy, param.sched_priority)))
        if self.refuse:
            raise PermissionError(1, "Operation not permitted")
        self.policy, self.priority = policy, param.sched_priority

    def sched_getaffinity(self, pid: int) -> set[int]:
        return set(self.cpus)

    def sched_setaffinity(self, pid: int, cpus: Any) -> None:
        self.calls.append(("affinity", frozenset(cpus)))
        if self.refuse or not set(cpus) <= {0, 1}:
            raise OSError(22, "Invalid argument")
        self.cpus = frozenset(cpus)


class Counter(DataFlowComponent):
    """Counts its cycles and the scheduling its thread had during them."""

    def on_initialize(self) -> None:
        self.n = 0
        self.seen: set[tuple[int, int]] = set()

    def on_execute(self, ec_id: int) -> None:
        self.n += 1
        self.seen.add((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))


async def _run(ec: PeriodicExecutionContext, cycles: int) -> Counter:
    """Run `ec` with a Counter until it counted `cycles` (counted, not timed)."""
    c = Counter("C0")
    return await run_until(ec, c, lambda: c.n >= cycles)  # type: ignore[no-any-return]


@pytest.fixture(autouse=True)
def _no_holds_left() -> Any:
    yield
    assert waker_mod._HELD == {}  # every hold released


def test_the_loop_thread_runs_under_sched_fifo_while_the_context_runs_and_gets_its_own_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeSched(monkeypatch)
    ec = PeriodicExecutionContext("rt", 1000.0, realtime=RealtimeScheduling(50, (1,)))
    c = asyncio.run(_run(ec, 5))
    assert c.seen == {(FIFO, 50)}
    assert (fake.policy, fake.priority, fake.cpus) == (os.SCHED_OTHER, 0, frozenset({0, 1}))  # given back
    assert fake.calls == [("scheduler", (FIFO, 50)), ("affinity", frozenset({1})),
                          ("scheduler", (os.SCHED_OTHER, 0)), ("affinity", frozenset({0, 1}))]  # fmt: skip
    assert ec.realtime_warnings == []
    assert ec.describe()["realtime"] == {"priority": 50, "cpu_affinity": [1], "refused": []}


def test_by_default_the_scheduler_is_not_touched(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeSched(monkeypatch)
    ec = PeriodicExecutionContext("plain", 1000.0)
    asyncio.run(_run(ec, 3))
    assert fake.calls == []
    assert "realtime" not in ec.describe()


def test_not_permitted_is_a_warning_and_the_context_runs_at_normal_priority(
    monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    fake = FakeSched(monkeypatch, refuse=True)
    ec = PeriodicExecutionContext("rt", 1000.0, realtime=RealtimeScheduling(50, (1,)))
    with caplog.at_level(logging.WARNING, logger="rtcpy.context"):
        c = asyncio.run(_run(ec, 5))
    assert c.n >= 5 and c.seen == {(os.SCHED_OTHER, 0)}
    assert (fake.policy, fake.priority) == (os.SCHED_OTHER, 0)
    text = " ".join(ec.realtime_warnings)
    assert "exec_cxt.periodic.priority 50 refused" in text and "CAP_SYS_NICE" in text
    assert "cpu_affinity 1 refused" in text and "running at normal priority" in text
    assert any("exec_cxt.periodic.priority 50 refused" in r.getMessage() for r in caplog.records)
    assert ec.describe()["realtime"]["refused"] == ec.realtime_warnings


def test_two_contexts_share_the_thread_at_the_highest_priority_held(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeSched(monkeypatch)
    a, b = RealtimeScheduling(20), RealtimeScheduling(60)
    assert a.hold("a") == [] and fake.priority == 20
    assert b.hold("b") == [] and fake.priority == 60
    a.release("a")
    assert (fake.policy, fake.priority) == (FIFO, 60)  # b still holds it
    b.release("b")
    assert (fake.policy, fake.priority) == (os.SCHED_OTHER, 0)
    assert b.release("b") == []  # a second release is nothing


def test_the_virtual_clock_applies_no_scheduling_and_keeps_exact_deadlines(
    monkeypatch: pytest.MonkeyPatch, vrun: Any
) -> None:
    fake = FakeSched(monkeypatch)

    async def main() -> tuple[int, float]:
        ec = PeriodicExecutionContext("v", 40.0, realtime=RealtimeScheduling(99, (0,)))
        # virtual: 400 deadlines in no real time
        await run_until(ec, Counter("C0"), lambda: True, lambda: asyncio.sleep(10.0))
        return ec.stats.cycles, ec.stats.jitter_max

    cycles, jitter = vrun(main())
    assert fake.calls == []
    assert cycles == 400 and jitter == 0.0  # t = 0, 25 ms, …, 9.975 s exactly


# -- the real scheduler, in child processes ---------------------------------------------------------------
CHILD = textwrap.dedent(
    """
    import asyncio, json, os, resource, sys, threading
    from rtcpy import DataFlowComponent, PeriodicExecutionContext
    from rtcpy._core.waker import RealtimeScheduling

    if sys.argv[1] == "drop":  # no CAP_SYS_NICE: an ordinary user, no real-time rlimit
        resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
        if os.geteuid() == 0:
            os.setgroups([]); os.setgid(65534); os.setuid(65534)
    seen, started = set(), []

    def scheduling():
        return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority

    class C(DataFlowComponent):
        n = 0
        def on_execute(self, ec_id):
            C.n += 1
            seen.add(scheduling())
            if C.n == 1:  # a thread started from the loop thread while it is real-time
                t = threading.Thread(target=lambda: started.append(scheduling())); t.start(); t.join()

    async def main():
        ec = PeriodicExecutionContext("rt", 1000.0, realtime=RealtimeScheduling(int(sys.argv[2])))
        c = C("C0"); ec.add_component(c); await c._initialize(); await ec.activate_component(c)
        await ec.start()
        while C.n < 20:
            await asyncio.sleep(0.001)
        await ec.stop()
        return ec.realtime_warnings

    warnings = asyncio.run(main())
    after = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
    print(json.dumps({"cycles": C.n, "seen": sorted(seen), "after": after, "warnings": warnings,
                      "thread": started}))
    """
)


def _child(mode: str, priority: int) -> dict[str, Any]:
    r = subprocess.run([sys.executable, "-c", CHILD, mode, str(priority)], capture_output=True, text=True,
                       timeout=60, cwd=Path(__file__).parent.parent)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def _may_use_fifo() -> bool:
    try:
        return os.geteuid() == 0 or (os.sched_get_priority_max(os.SCHED_FIFO) > 0 and _rtprio() >= 10)
    except (AttributeError, OSError):
        return False


def _rtprio() -> int:
    import resource

    return resource.getrlimit(resource.RLIMIT_RTPRIO)[0]


@linux_sched
def test_a_child_without_cap_sys_nice_is_refused_with_a_warning_and_runs_at_normal_priority() -> None:
    out = _child("drop", 50)
    assert out["cycles"] >= 20
    assert out["seen"] == [[os.SCHED_OTHER, 0]] and out["after"] == [os.SCHED_OTHER, 0]
    assert len(out["warnings"]) == 1 and "priority 50 refused" in out["warnings"][0]
    assert "Operation not permitted" in out["warnings"][0]


@linux_sched
def test_a_permitted_child_runs_its_cycles_under_sched_fifo_its_threads_do_not() -> None:
    if not _may_use_fifo():
        pytest.skip("this process may not use SCHED_FIFO (not root, RLIMIT_RTPRIO below 10)")
    out = _child("keep", 10)
    if out["warnings"]:  # root in a container without a real-time budget: refused as any other
        pytest.skip(f"SCHED_FIFO refused here: {out['warnings'][0]}")
    assert out["seen"] == [[FIFO, 10]]
    assert out["after"] == [os.SCHED_OTHER, 0]
    assert out["thread"] == [[os.SCHED_OTHER, 0]]  # SCHED_RESET_ON_FORK: only the loop thread is real-time


# -- the configuration keys ---------------------------------------------------------------------------------
def test_the_system_file_sets_priority_and_cpu_affinity(tmp_path: Path) -> None:
    entry = "main: {type: periodic, rate: 100, priority: 50, cpu_affinity: [1, 0]}"
    s = load_system(system_file(tmp_path, f"contexts:\n  {entry}\n"))
    assert _ec(s).realtime == RealtimeScheduling(50, (0, 1))


@pytest.mark.parametrize(
    ("entry", "bound"),
    [("priority: 100", "99"), ("priority: -1", "0"), ("priority: 1.5", "integer"), ("priority: '5'", "integer"),
     ("cpu_affinity: [1024]", "1023"), ("cpu_affinity: [-1]", "0"), ("cpu_affinity: 1", "list")],
)  # fmt: skip
def test_the_system_file_refuses_a_bad_value_naming_the_bound(tmp_path: Path, entry: str, bound: str) -> None:
    with pytest.raises((SpecErrors, SourceError)) as e:
        load_system(system_file(tmp_path, f"contexts:\n  main: {{type: periodic, {entry}}}\n"))
    assert bound in str(e.value) and ":3" in str(e.value)  # the line of the context


def test_rtc_conf_sets_them_for_every_periodic_context_and_the_system_file_wins(tmp_path: Path) -> None:
    conf = "exec_cxt.periodic.rate: 100\nexec_cxt.periodic.priority: 40\nexec_cxt.periodic.cpu_affinity: 0, 1\n"
    s = load_system(system_file(tmp_path, "contexts:\n  main: {type: periodic}\n  other: {priority: 70}\n", conf))
    assert _ec(s).realtime == RealtimeScheduling(40, (0, 1))
    assert _ec(s, "other").realtime == RealtimeScheduling(70, (0, 1))


def test_rtc_conf_takes_openrtms_short_names_too_the_periodic_ones_win(tmp_path: Path) -> None:
    f = tmp_path / "rtc.conf"
    f.write_text("exec_cxt.priority: 30\nexec_cxt.cpu_affinity: 1\n", encoding="utf-8")
    assert (read_rtc_conf(f).periodic_priority, read_rtc_conf(f).periodic_cpu_affinity) == (30, (1,))
    f.write_text("exec_cxt.priority: 30\nexec_cxt.periodic.priority: 60\n", encoding="utf-8")
    assert (read_rtc_conf(f).periodic_priority, read_rtc_conf(f).periodic_cpu_affinity) == (60, None)
    f.write_text("logger.enable: NO\n", encoding="utf-8")
    assert (read_rtc_conf(f).periodic_priority, read_rtc_conf(f).periodic_cpu_affinity) == (None, None)


@pytest.mark.parametrize(
    ("line", "bound"),
    [("exec_cxt.periodic.priority: 100", "[0, 99]"), ("exec_cxt.periodic.priority: high", "[0, 99]"),
     ("exec_cxt.priority: -3", "[0, 99]"), ("exec_cxt.periodic.cpu_affinity: 0,2048", "[0, 1023]"),
     ("exec_cxt.cpu_affinity: one", "separated by commas")],
)  # fmt: skip
def test_rtc_conf_refuses_a_bad_value_at_its_line(tmp_path: Path, line: str, bound: str) -> None:
    f = tmp_path / "rtc.conf"
    f.write_text(f"# rtc.conf\n{line}\n", encoding="utf-8")
    with pytest.raises(SourceError) as e:
        read_rtc_conf(f)
    assert bound in str(e.value) and f"{f}:2" in str(e.value)


def test_a_system_file_priority_reaches_the_running_loop_thread(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """End to end in-process: the system file's priority, through build and start, is what on_execute runs at;
    after stop the thread has its own scheduling back (the fake scheduler records it)."""
    fake = FakeSched(monkeypatch)
    s = load_system(system_file(tmp_path, "contexts:\n  main: {type: periodic, rate: 1000, priority: 45}\n"))
    comp = s.components["A0"]
    seen: list[tuple[int, int]] = []
    monkeypatch.setattr(comp, "on_execute", lambda ec_id: seen.append((fake.policy, fake.priority)))

    async def main() -> None:
        await s.start()
        while len(seen) < 3:
            await asyncio.sleep(0.001)
        await s.stop()

    asyncio.run(main())
    assert set(seen) == {(FIFO, 45)}
    assert (fake.policy, fake.priority) == (os.SCHED_OTHER, 0)


# -- giving the scheduling back without CAP_SYS_NICE, and the CPUs of threads started meanwhile ------------------
RELEASE_CHILD = textwrap.dedent(
    """
    import json, os, resource, threading
    from rtcpy._core import waker
    from rtcpy._core.waker import RealtimeScheduling

    hard = resource.getrlimit(resource.RLIMIT_RTPRIO)[1]
    limit = 10 if hard == resource.RLIM_INFINITY else min(10, hard)
    resource.setrlimit(resource.RLIMIT_RTPRIO, (limit, limit))  # the hold stays legal once root is dropped
    cpus0 = sorted(os.sched_getaffinity(0))
    rt = RealtimeScheduling(10, (cpus0[-1],))
    hold = rt.hold("t")
    held = os.sched_getscheduler(0)
    go = threading.Event()
    t = threading.Thread(target=go.wait); t.start()  # started while the loop thread is pinned
    os.setgroups([]); os.setresgid(65534, 65534, 65534); os.setresuid(65534, 65534, 65534)  # no CAP_SYS_NICE
    release = rt.release("t")
    out = {"hold": hold, "held": held, "release": release, "after": os.sched_getscheduler(0),
           "prio": os.sched_getparam(0).sched_priority, "left": len(waker._HELD), "cpus0": cpus0,
           "thread_cpus": sorted(os.sched_getaffinity(t.native_id)), "own_cpus": sorted(os.sched_getaffinity(0))}
    go.set(); t.join()
    print(json.dumps(out))
    """
)


@linux_sched
def test_a_hold_taken_with_rlimit_rtprio_is_given_back_without_cap_sys_nice() -> None:
    """Linux lets only CAP_SYS_NICE clear SCHED_RESET_ON_FORK: the release keeps the flag and still leaves
    SCHED_FIFO; and a thread started while the loop thread was pinned gets the process's own CPUs back."""
    if os.geteuid() != 0 or len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs root (to hold, then drop to an ordinary user) and two CPUs")
    r = subprocess.run([sys.executable, "-c", RELEASE_CHILD], capture_output=True, text=True, timeout=60,
                       cwd=Path(__file__).parent.parent)  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    if out["hold"]:
        pytest.skip(f"SCHED_FIFO refused here: {out['hold'][0]}")
    assert out["held"] == FIFO
    assert out["after"] & ~os.SCHED_RESET_ON_FORK == os.SCHED_OTHER and out["prio"] == 0
    assert out["release"] == [] and out["left"] == 0
    assert out["own_cpus"] == out["cpus0"] and out["thread_cpus"] == out["cpus0"]


def test_a_release_the_system_refuses_says_what_the_thread_still_runs_at_and_is_tried_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    fake = FakeSched(monkeypatch)
    rt = RealtimeScheduling(50)
    assert rt.hold("a") == []
    fake.refuse = True
    warnings = rt.release("a")
    assert len(warnings) == 1 and "could not be given back" in warnings[0]
    assert "still runs SCHED_FIFO at priority 50" in warnings[0] and "normal priority" not in warnings[0]
    assert waker_mod._HELD[threading.get_ident()].own[:2] == (os.SCHED_OTHER, 0)  # kept: the next release retries
    fake.refuse = False
    assert rt.hold("a") == [] and rt.release("a") == []
    assert (fake.policy, fake.priority) == (os.SCHED_OTHER, 0)


@pytest.mark.parametrize("entry", ["priority: 50", "cpu_affinity: [0]", "priority: 0"])
def test_a_stepped_context_refuses_priority_and_cpu_affinity(tmp_path: Path, entry: str) -> None:
    with pytest.raises((SpecErrors, SourceError)) as e:
        load_system(system_file(tmp_path, f"contexts:\n  main: {{type: stepped, {entry}}}\n"))
    assert "applies to periodic contexts only" in str(e.value) and ":3" in str(e.value)


# -- the bench's SCHED_FIFO rows where SCHED_FIFO is refused ------------------------------------------------------
def test_the_bench_reports_a_refused_fifo_run_as_not_measured(capsys: pytest.CaptureFixture[str]) -> None:
    """A run the system refused SCHED_FIFO ran at normal priority: its figures are not stored under the FIFO
    name, and the summary row says "not measured: refused (why)", neither met nor NOT met."""
    import numpy as np

    from bench import framework, targets

    late = np.full(40, 1e-4)
    refused = framework.Deadlines(late, 40, 40, 0.01, 1.0, refused=["priority 50 refused"])
    assert framework.fifo_figures("ec_40Hz_fifo", refused) == {}
    measured = framework.fifo_figures("ec_40Hz_fifo", framework.Deadlines(late, 40, 40, 0.01, 1.0))
    assert measured["ec_40Hz_fifo_mean_ms"] == pytest.approx(0.1)
    base = framework.Deadlines(late, 40, 40, 0.01, 1.0)
    figures = {"fifo_refused_errno": 1.0}
    for prefix in ("ec_40Hz", "bare_40Hz", "floor_40Hz", "loop_timerfd_40Hz", "load_ec_40Hz"):
        figures.update(framework._figures(prefix, base))
    targets.summary(figures)
    out = capsys.readouterr().out
    fifo_row = out[out.index("(SCHED_FIFO)") :]
    assert "not measured: refused (Operation not permitted" in fifo_row and "[not measured]" in fifo_row
    assert "NOT met" not in fifo_row.splitlines()[1] and "[met]" not in fifo_row.splitlines()[1]
    figures.update(measured)
    figures.update(framework._figures("load_ec_40Hz_fifo", base))
    targets.summary(figures)
    assert "[met]" in capsys.readouterr().out.split("(SCHED_FIFO)")[1].splitlines()[1]


@linux_sched
def test_the_benchs_fifo_probe_names_the_refusal_of_an_ordinary_user() -> None:
    code = (
        "import os, resource\nfrom bench.framework import fifo_refusal\n"
        "resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))\n"
        "if os.geteuid() == 0: os.setgroups([]); os.setgid(65534); os.setuid(65534)\n"
        "print(fifo_refusal(50))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                       cwd=Path(__file__).parent.parent)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert int(r.stdout.split()[-1]) == 1  # EPERM
