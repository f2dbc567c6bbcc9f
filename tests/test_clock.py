"""The virtual clock jumps to the earliest timer's own deadline: exact, monotonic, still while held."""

from __future__ import annotations

import asyncio
import threading

from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy._core.clock import VirtualClockEventLoop, run


async def _periodic(period: float, n: int, wrong: list[tuple[float, float]], seen: list[float]) -> None:
    """A context's sleep: to `t0 + k·period`, computed as the delay from now (as `PeriodicContext` does)."""
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    for k in range(n):
        deadline = t0 + k * period
        delay = deadline - loop.time()
        await asyncio.sleep(delay if delay > 0 else 0)
        seen.append(loop.time())
        if loop.time() != deadline:
            wrong.append((deadline, loop.time()))


@settings(max_examples=40, deadline=None)
@given(
    periods=st.lists(st.integers(min_value=1, max_value=200).map(lambda hz: 1.0 / hz), min_size=2, max_size=4),
    n=st.integers(min_value=1, max_value=300),
)
def test_every_sleeper_wakes_at_its_own_deadline(periods: list[float], n: int) -> None:
    """Contexts at whole rates [Hz] at once: each reads its deadline exactly (their deadlines often meet
    within float rounding, as 9/30 s and 3/10 s do).

    Before: the clock advanced by `now + timeout` and ran every timer due within 1 ns, so with rates 10 and
    40 Hz a cycle due at 0.30000000000000004 read 0.3 (and `tm` was 1 ns early in a recording)."""
    wrong: list[tuple[float, float]] = []
    seen: list[float] = []

    async def main() -> None:
        await asyncio.gather(*(_periodic(p, n, wrong, seen) for p in periods))

    run(main(), clock="virtual")
    assert wrong == []
    assert seen == sorted(seen)


def test_the_known_case_ten_thirty_and_forty_hertz() -> None:
    """Deadlines 1 ulp apart: 9/30 s = 0.3 and 3·0.1 s = 0.30000000000000004; the second read 0.3."""
    wrong: list[tuple[float, float]] = []
    seen: list[float] = []

    async def main() -> None:
        await asyncio.gather(*(_periodic(1 / hz, 4 * hz, wrong, seen) for hz in (10, 30, 40)))

    run(main(), clock="virtual")
    assert wrong == []


def test_time_is_monotonic_and_timers_run_in_deadline_order() -> None:
    order: list[tuple[float, float]] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        done = asyncio.Event()
        whens = [0.3, 0.1 + 0.2, 0.7, 0.7 + 1e-16, 0.05, 2.0, 2.0 - 1e-12]
        for i, w in enumerate(sorted(whens)):
            loop.call_at(w, lambda w=w, i=i: (order.append((w, loop.time())), i == len(whens) - 1 and done.set()))
        await done.wait()

    run(main(), clock="virtual")
    assert [w for w, _ in order] == sorted(w for w, _ in order)
    assert all(w == t for w, t in order)
    times = [t for _, t in order]
    assert times == sorted(times)


def test_a_deadline_behind_does_not_move_time_back() -> None:
    async def main() -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualClockEventLoop)
        loop.advance(5.0)
        fut: asyncio.Future[float] = loop.create_future()
        loop.call_at(1.0, lambda: fut.set_result(loop.time()))
        at = await fut
        await asyncio.sleep(0.5)
        return at, loop.time()

    at, after = run(main(), clock="virtual")
    assert at == 5.0 and after == 5.5


def test_hold_keeps_time_still_until_released() -> None:
    """Work off the loop (a worker thread) takes no virtual time: a sleep waits for it, then jumps exactly."""

    async def main() -> tuple[float, float, float]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualClockEventLoop)
        loop.hold()
        finished = asyncio.Event()
        at_release: list[float] = []

        def work() -> None:
            for _ in range(3):
                threading.Event().wait(0.02)
            loop.call_soon_threadsafe(lambda: (at_release.append(loop.time()), loop.release(), finished.set()))

        threading.Thread(target=work).start()
        sleeper = asyncio.ensure_future(asyncio.sleep(0.25))
        await finished.wait()
        await sleeper
        return at_release[0], loop.time(), 0.25

    held, woke, expected = run(main(), clock="virtual")
    assert held == 0.0  # no virtual time passed while the worker ran for ~60 ms of real time
    assert woke == expected
