"""The real clock's wakers (rtcpy/_core/waker.py): a sleep never ends before its deadline, a cancelled one
withdraws its timer (so it cannot end a later sleep early), the timerfd waker needs no thread, and the thread
is the fallback where timerfd is missing. No timing in pass/fail: only "not before the deadline" and counts."""

from __future__ import annotations

import asyncio
import math
import os
import sys
import threading
import time

import pytest

from rtcpy import DataFlowComponent, PeriodicExecutionContext
from rtcpy._core import context as context_mod
from rtcpy._core import waker as waker_mod
from rtcpy._core.waker import ThreadWaker, TimerfdWaker, make_waker

needs_timerfd = pytest.mark.skipif(waker_mod._timerfd() is None, reason="no timerfd in this libc")


def _kinds() -> list[type]:
    return [TimerfdWaker, ThreadWaker] if waker_mod._timerfd() is not None else [ThreadWaker]


@pytest.mark.parametrize("kind", _kinds())
def test_sleep_never_ends_before_its_deadline(kind: type) -> None:
    async def main() -> list[float]:
        w = kind(asyncio.get_running_loop())
        early = []
        try:
            for k in range(20):
                deadline = time.monotonic() + 0.0005 * (k % 4)  # some already due (k % 4 == 0)
                await w.sleep_until(deadline)
                early.append(deadline - time.monotonic())
        finally:
            w.close()
        return early

    assert max(asyncio.run(main())) <= 0.0


@pytest.mark.parametrize("kind", _kinds())
def test_a_cancelled_sleep_withdraws_its_timer(kind: type) -> None:
    """Sleep to a near deadline, cancel it; the next sleep (to a later deadline) ends at its own deadline, not at
    the withdrawn one."""

    async def main() -> float:
        w = kind(asyncio.get_running_loop())
        try:
            first = asyncio.ensure_future(w.sleep_until(time.monotonic() + 0.002))
            await asyncio.sleep(0)
            first.cancel()
            with pytest.raises(asyncio.CancelledError):
                await first
            later = time.monotonic() + 0.02
            await w.sleep_until(later)
            return later - time.monotonic()
        finally:
            w.close()

    assert asyncio.run(main()) <= 0.0


@needs_timerfd
def test_timerfd_waker_reads_one_expiry_per_sleep_and_starts_no_thread() -> None:
    async def main() -> tuple[int, int, int]:
        threads = threading.active_count()
        w = TimerfdWaker(asyncio.get_running_loop())
        for _ in range(10):
            await w.sleep_until(time.monotonic() + 0.001)
        during = threading.active_count()
        await w.sleep_until(time.monotonic() - 1.0)  # already due: no timer armed, nothing read
        fd, n = w._fd, w.expirations
        w.close()
        with pytest.raises(OSError):
            os.fstat(fd)  # closed
        return threads, during, n

    threads, during, expirations = asyncio.run(main())
    assert during == threads
    assert expirations == 10


def test_thread_is_the_fallback_without_timerfd(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(waker_mod, "_TIMERFD", None)

    async def main() -> str:
        w = make_waker(asyncio.get_running_loop())
        try:
            deadline = time.monotonic() + 0.001
            await w.sleep_until(deadline)
            assert time.monotonic() >= deadline
            return type(w).__name__
        finally:
            w.close()

    assert asyncio.run(main()) == "ThreadWaker"


@needs_timerfd
def test_periodic_context_on_the_real_clock_uses_the_timerfd(monkeypatch: pytest.MonkeyPatch) -> None:
    """The context's cycles are driven by the timerfd: no thread while it runs, one expiry per waited cycle."""

    class Count(DataFlowComponent):
        n = 0

        def on_execute(self, ec_id: int) -> None:
            Count.n += 1

    made: list[TimerfdWaker] = []
    real = waker_mod.make_waker

    def spy(loop: asyncio.AbstractEventLoop, name: str = "waker") -> waker_mod.Waker:
        w = real(loop, name)
        assert isinstance(w, TimerfdWaker)
        made.append(w)
        return w

    async def main() -> tuple[int, int]:
        threads = threading.active_count()
        ec = PeriodicExecutionContext("t", rate=500)
        c = Count("C0")
        ec.add_component(c)
        await c._initialize()
        await ec.activate_component(c)
        await ec.start()
        while Count.n < 20:
            await asyncio.sleep(0.005)
        during = threading.active_count()
        await ec.stop()
        return threads, during

    monkeypatch.setattr(context_mod, "make_waker", spy)
    threads, during = asyncio.run(main())
    assert during == threads
    assert len(made) == 1 and made[0]._closed
    assert 0 < made[0].expirations <= Count.n + 1


@needs_timerfd
def test_the_timerfd_is_open_once_start_returns_and_closed_once_stop_returns() -> None:
    """The descriptor is made in start() (a count taken right after start sees it, as the control socket's
    descriptor check does) and closed when stop() returns, also when the task is cancelled before its first
    step."""

    def fds() -> int:
        return len(os.listdir("/proc/self/fd"))

    async def main() -> list[int]:
        counts = [fds()]
        ec = PeriodicExecutionContext("t", rate=100)
        await ec.start()
        counts.append(fds())  # no await in between: the task has not run yet
        await ec.stop()
        counts.append(fds())
        return counts

    before, started, stopped = asyncio.run(main())
    assert started == before + 1
    assert stopped == before


@needs_timerfd
def test_deadlines_on_a_grid_arm_the_timer_once_and_an_overrun_ends_no_sleep_early() -> None:
    """A periodic context's deadlines (t0 + k·period, the period said) arm a periodic timerfd once, not once a
    cycle (each timerfd_settime costs CPU), also when a loaded machine skips deadlines; after an overrun (the
    loop blocked over three deadlines) the expiries that fired meanwhile do not end the next sleep before its
    deadline; an off-grid deadline is armed anew."""

    async def main() -> tuple[int, int, list[float], int]:
        w = TimerfdWaker(asyncio.get_running_loop())
        period, t0, early = 0.001, time.monotonic() + 0.005, []
        try:
            k = 0
            while k < 60:
                deadline = t0 + k * period
                await w.sleep_until(deadline, period)
                early.append(deadline - time.monotonic())
                if k in (20, 40):
                    time.sleep(3.5 * period)  # an overrun: the periodic timer fires meanwhile
                k = max(k + 1, math.floor((time.monotonic() - t0) / period) + 1)  # the context's skip
            arms_on_grid = w.arms
            off = time.monotonic() + 0.0023
            await w.sleep_until(off)
            early.append(off - time.monotonic())
            return arms_on_grid, w.arms, early, w.stray
        finally:
            w.close()

    arms_on_grid, arms, early, stray = asyncio.run(main())
    assert max(early) <= 0.0
    assert arms_on_grid == 1  # 1 kHz: ⌈period⌉ is exact, nothing drifts
    assert arms == arms_on_grid + 1
    assert stray >= 1  # the overruns' expiries were read and ended nothing


@needs_timerfd
def test_the_sleeping_task_resumes_inside_the_timers_readable_callback() -> None:
    """No call_soon round between the timer's expiry and the task: the task's code after the sleep runs with
    the waker's readable callback on the stack (regression: `Future.set_result` resumed it one loop round
    later, after another epoll_wait and a pass over the ready handles)."""

    async def main() -> list[bool]:
        w = TimerfdWaker(asyncio.get_running_loop())
        inside = []
        try:
            for _ in range(5):
                await w.sleep_until(time.monotonic() + 0.001)
                frames, f = [], sys._getframe()
                while f is not None:
                    frames.append(f.f_code.co_name)
                    f = f.f_back
                inside.append("_on_readable" in frames)
        finally:
            w.close()
        return inside

    assert asyncio.run(main()) == [True] * 5


@needs_timerfd
def test_a_timeout_around_a_timerfd_sleep_cancels_it_and_withdraws_the_timer() -> None:
    async def main() -> tuple[int, int, float]:
        w = TimerfdWaker(asyncio.get_running_loop())
        try:
            with pytest.raises(TimeoutError):
                async with asyncio.timeout(0.002):
                    await w.sleep_until(time.monotonic() + 10.0)
            assert w._future is None and w._base_ns == 0  # withdrawn, disarmed
            later = time.monotonic() + 0.003
            await w.sleep_until(later)
            return w.expirations, w.stray, later - time.monotonic()
        finally:
            w.close()

    expirations, stray, early = asyncio.run(main())
    assert (expirations, stray) == (1, 0) and early <= 0.0


def test_a_wakeup_keeps_futures_semantics_when_cancelled_or_added_to_once_done() -> None:
    async def main() -> list[str]:
        loop = asyncio.get_running_loop()
        seen: list[str] = []
        cancelled = waker_mod._Wakeup(loop)
        cancelled.add_done_callback(lambda f: seen.append("cancelled callback"))
        assert cancelled.cancel("why") and not cancelled.cancel()
        seen.append("after cancel")  # its callbacks go through call_soon, not in place
        with pytest.raises(asyncio.CancelledError, match="why"):
            cancelled.result()
        fired = waker_mod._Wakeup(loop)
        fired.add_done_callback(lambda f: seen.append("fired in place"))
        fired.fire()
        fired.add_done_callback(lambda f: seen.append("added once done"))
        seen.append("after fire")
        await asyncio.sleep(0)
        return seen

    assert asyncio.run(main()) == ["after cancel", "fired in place", "after fire", "cancelled callback",
                                   "added once done"]  # fmt: skip


def test_a_wakeup_callback_that_raises_is_reported_and_the_others_still_run() -> None:
    """As with an asyncio.Future (each callback its own handle): a raising callback reaches the loop's exception
    handler and skips none of the others, the waiting task's step among them."""

    async def main() -> tuple[list[str], list[dict[str, object]]]:
        loop = asyncio.get_running_loop()
        reported: list[dict[str, object]] = []
        loop.set_exception_handler(lambda loop, ctx: reported.append(ctx))
        seen: list[str] = []
        fut = waker_mod._Wakeup(loop)

        async def sleeper() -> None:
            await fut
            seen.append("task resumed")

        task = asyncio.create_task(sleeper())
        await asyncio.sleep(0)  # the task now waits on fut: its step is the first callback
        fut.add_done_callback(lambda f: 1 / 0)
        fut.add_done_callback(lambda f: seen.append("third"))
        loop.call_soon(fut.fire)  # from a plain callback, as the timer's readable callback does
        await asyncio.sleep(0)
        await asyncio.sleep(0)
        assert task.done()
        return seen, reported

    seen, reported = asyncio.run(main())
    assert seen == ["task resumed", "third"]
    assert len(reported) == 1 and isinstance(reported[0]["exception"], ZeroDivisionError)
