"""Execution contexts: what calls `on_execute`.

`PeriodicExecutionContext` runs its components in order every `1/rate` seconds on *absolute* deadlines
(`t0 + k·period`), so error does not accumulate (OpenRTM-aist-Python sleeps `period − exectime`, which
drifts). A cycle that ends after the next deadline is an overrun: it is counted, and the context resumes at
the next deadline still ahead, with no burst of catch-up cycles. The rate may change at runtime
(`on_rate_changed`). On the real clock it may run its loop thread under SCHED_FIFO (`realtime`, OpenRTM's
`exec_cxt.periodic.priority` / `cpu_affinity`; off by default, refused with a warning where not permitted), hold
a PM QoS request that keeps the machine's CPUs from halting (`cpu_dma_latency`) and finish each wait with a short
busy wait (`spin_us`): `precision`, see `WakePrecision`; off by default.

`SteppedExecutionContext` (OpenRTM's ExtTrigExecutionContext) runs one cycle per `await tick()`.

Both run on whatever clock the event loop has; under `rtcpy._core.clock.VirtualClockEventLoop` a simulated
minute of a 40 Hz system runs as fast as its work allows.

Lifecycle transitions (activate, deactivate, reset) and configuration changes happen *between* cycles:
they wait for the running cycle to end, are awaitable, and fail with a clear TimeoutError after
`transition_timeout` instead of OpenRTM's spurious "invalid state transition".
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import math
import os
import time
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._core.component import DataFlowComponent, LifeCycleState
from .._tasks import cancel_and_wait
from .clock import is_virtual
from .waker import RealtimeScheduling, WakePrecision, Waker, make_waker, spin_until

__all__ = ["ContextStats", "ExecutionContext", "PeriodicExecutionContext", "SteppedExecutionContext"]

log = logging.getLogger("rtcpy.context")

MAX_RATE = 10_000.0  # [Hz] the bounds of every context rate (system file, rtc.conf, set_rate)
MIN_RATE = 0.001  # [Hz] a period of 1000 s at most (BW8: 1e-300 Hz overflowed the deadline arithmetic)

_ids = itertools.count()


@dataclass
class ContextStats:
    """Per-context statistics. Execution time is real CPU-side time (perf_counter) of one cycle; jitter is
    how late a cycle started after its deadline, on the context's clock."""

    cycles: int = 0
    overruns: int = 0
    missed_deadlines: int = 0
    window: int = 4096

    def __post_init__(self) -> None:
        self._exec: deque[float] = deque(maxlen=self.window)
        self._jitter: deque[float] = deque(maxlen=self.window)
        self.exec_max = 0.0
        self.jitter_max = 0.0

    def record(self, exec_s: float, jitter_s: float | None) -> None:
        self.cycles += 1
        self._exec.append(exec_s)
        self.exec_max = max(self.exec_max, exec_s)
        if jitter_s is not None:
            self._jitter.append(jitter_s)
            self.jitter_max = max(self.jitter_max, jitter_s)

    @staticmethod
    def _summary(samples: deque[float], peak: float) -> dict[str, float]:
        if not samples:
            return {"mean": 0.0, "p99": 0.0, "max": 0.0}
        a = np.fromiter(samples, dtype=float)
        return {"mean": float(a.mean()), "p99": float(np.percentile(a, 99)), "max": float(peak)}

    def as_dict(self) -> dict[str, Any]:
        return {
            "cycles": self.cycles,
            "overruns": self.overruns,
            "missed_deadlines": self.missed_deadlines,
            "exec_time_s": self._summary(self._exec, self.exec_max),
            "jitter_s": self._summary(self._jitter, self.jitter_max),
        }


class ExecutionContext:
    kind = "base"

    def __init__(self, name: str = "", *, transition_timeout: float = 5.0) -> None:
        self.id = next(_ids)
        self.name = name or f"{self.kind}{self.id}"
        self.components: list[DataFlowComponent] = []
        self.stats = ContextStats()
        self.transition_timeout = transition_timeout
        self.running = False
        self._started_up = False
        self._lock = asyncio.Lock()

    # -- membership -----------------------------------------------------------------------------------
    def add_component(self, component: DataFlowComponent) -> None:
        if component.ec is not None and component.ec is not self:
            raise ValueError(f"{component.instance_name} already belongs to context {component.ec.name}")
        component.ec = self
        if component not in self.components:
            self.components.append(component)

    def remove_component(self, component: DataFlowComponent) -> None:
        if component in self.components:
            self.components.remove(component)
            component.ec = None

    # -- between cycles -------------------------------------------------------------------------------
    async def run_between_cycles(self, action: Callable[[], Awaitable[Any]]) -> Any:
        """Run `action` when no cycle is running; TimeoutError if that takes over `transition_timeout`."""
        try:
            async with asyncio.timeout(self.transition_timeout):
                await self._lock.acquire()
        except TimeoutError:
            raise TimeoutError(
                f"context {self.name}: the running cycle did not end within {self.transition_timeout} s"
            ) from None
        try:
            return await action()
        finally:
            self._lock.release()

    async def activate_component(self, c: DataFlowComponent) -> LifeCycleState:
        await self.run_between_cycles(lambda: c._activate(self.id))
        return c.lifecycle_state

    async def deactivate_component(self, c: DataFlowComponent) -> LifeCycleState:
        await self.run_between_cycles(lambda: c._deactivate(self.id))
        return c.lifecycle_state

    async def reset_component(self, c: DataFlowComponent) -> LifeCycleState:
        await self.run_between_cycles(lambda: c._reset(self.id))
        return c.lifecycle_state

    # -- running --------------------------------------------------------------------------------------
    async def _run_cycle(self) -> None:
        for c in self.components:
            await c._cycle(self.id)

    async def startup(self) -> None:
        """on_startup of every component (once), before any of them is activated."""
        if self._started_up:
            return
        self._started_up = True
        for c in self.components:
            await c._call("on_startup", self.id)

    async def start(self) -> None:
        await self.startup()
        self.running = True

    async def stop(self) -> None:
        self.running = False
        if self._started_up:
            self._started_up = False
            for c in self.components:
                await c._call("on_shutdown", self.id)

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "components": [c.instance_name for c in self.components],
            "stats": self.stats.as_dict(),
            **self.extra_describe(),
        }

    def extra_describe(self) -> dict[str, Any]:
        return {}


class SteppedExecutionContext(ExecutionContext):
    """One cycle per `await tick()` (OpenRTM ExtTrigExecutionContext)."""

    kind = "stepped"

    async def tick(self, n: int = 1) -> None:
        for _ in range(n):
            async with self._lock:
                t = time.perf_counter()
                await self._run_cycle()
                self.stats.record(time.perf_counter() - t, None)


class PeriodicExecutionContext(ExecutionContext):
    kind = "periodic"

    def __init__(
        self,
        name: str = "",
        rate: float = 40.0,
        *,
        realtime: RealtimeScheduling | None = None,
        precision: WakePrecision | None = None,
        **kw: Any,
    ) -> None:
        """`realtime`: the opt-in SCHED_FIFO priority and CPU affinity of the loop thread while the context runs
        on the real clock (OpenRTM's `exec_cxt.periodic.priority` / `cpu_affinity`; see `RealtimeScheduling`);
        none by default. `precision`: the opt-in PM QoS request (`cpu_dma_latency` [µs]) held while the context
        runs on the real clock and the busy wait before each deadline (`spin_us` [µs]); see `WakePrecision`;
        none by default. Neither is applied on the virtual clock (its time is not the machine's)."""
        super().__init__(name, **kw)
        self._check_rate(rate)
        self.rate = rate
        self.realtime = realtime or RealtimeScheduling()
        self.realtime_warnings: list[str] = []  # what the system refused of `realtime` at the last start
        self.precision = precision or WakePrecision()
        self.precision_warnings: list[str] = []  # what the system refused of `precision` at the last start
        self._latency_fd: int | None = None  # the held /dev/cpu_dma_latency descriptor (None: none held)
        self.deadline = 0.0  # of the running (or last) cycle, on the loop's clock [s]
        self.started = 0.0  # when that cycle started (its lock held), on the loop's clock [s]
        self._task: asyncio.Task[None] | None = None
        self._rebase = False
        self._asleep_until: float | None = None  # the deadline the task sleeps toward (None: not asleep)
        self._last_deadline = 0.0  # of the last cycle that ran [s]
        self._wake_early = False  # set_rate cancelled the sleep: a sooner deadline on the new grid

    @staticmethod
    def _check_rate(rate: float) -> None:
        if isinstance(rate, bool) or not (isinstance(rate, int | float) and MIN_RATE <= rate <= MAX_RATE):
            raise ValueError(f"execution context rate must be in [{MIN_RATE:g}, {MAX_RATE:g}] Hz, not {rate!r}")

    async def set_rate(self, rate: float) -> None:
        """Change the rate (within [MIN_RATE, MAX_RATE] Hz); the new period starts from the current cycle's
        deadline: a faster rate ends a sleep toward the old grid at once (its first deadline not yet past), a
        slower one waits for the pending deadline, then takes the new period. A rate below a
        participant's `min_rate` is refused here too (ValueError), whatever asks for it: the system service
        judges it first with the system checks, and this covers the paths that reach the context directly (a
        legacy component's `getExecutionContext(0).set_rate`)."""
        self._check_rate(rate)
        slowest = [(c.min_rate, c) for c in self.components if c.min_rate is not None and rate < c.min_rate]
        if slowest:
            need, who = max(slowest, key=lambda b: b[0])
            raise ValueError(f"context {self.name}: rate {rate:g} Hz is below {need:g} Hz, the slowest rate "
                             f"{who.instance_name} ({type(who).__name__}) is safe at (its min_rate)")  # fmt: skip
        self.rate = rate
        self._rebase = True
        pending = self._asleep_until
        if (not self._wake_early and self._task is not None and pending is not None
                and self._last_deadline + 1.0 / rate < pending):  # fmt: skip
            # faster: the sleep toward the old grid ends now, the new period counts from the last cycle's deadline
            # (BW8: 0.01 Hz then 40 Hz ran no cycle for up to 100 s, until the old deadline came). One cancel at
            # most: the woken task takes the newest rate (RL8: two calls in a row read as a stop and ended it)
            self._wake_early = True
            self._task.cancel()
        for c in self.components:
            await c._call("on_rate_changed", self.id)

    async def start(self) -> None:
        await super().start()
        loop = asyncio.get_running_loop()
        # On the real clock a waker (a timerfd the loop reads, or a thread) wakes the loop at each deadline with
        # sub-millisecond precision (the selector's timeout is in milliseconds); the virtual clock jumps to
        # deadlines exactly. Made here, not in the task, so its descriptor exists once start() returns; closed
        # when the task ends however it ends (even cancelled before its first step).
        waker = None if is_virtual(loop) else make_waker(loop, f"ec:{self.name}")
        realtime = waker is not None and self.realtime.enabled
        if realtime:  # the loop thread's SCHED_FIFO / CPUs, given back when the task ends however it ends
            self.realtime_warnings = self.realtime.hold(f"context {self.name}")
            for w in self.realtime_warnings:
                log.warning("%s", w)
        if waker is not None:
            self._hold_latency()
        elif self.precision.enabled:  # said in `describe` (rtcpy cat), not silently ignored (BW8)
            self.precision_warnings = ["not applied on the virtual clock (its time is not the machine's)"]
        self._task = loop.create_task(self._cycles(loop, waker), name=f"ec:{self.name}")
        self._task.add_done_callback(lambda task: self._ended(task, waker, realtime))

    def _hold_latency(self) -> None:
        """Take the PM QoS request (`precision.cpu_dma_latency`) for the time the context runs on the real clock;
        a refusal is logged and kept in `precision_warnings`, and the context runs on without it."""
        self._release_latency()
        self._latency_fd, self.precision_warnings = self.precision.hold_latency(f"context {self.name}")
        for w in self.precision_warnings:
            log.warning("%s", w)

    def _release_latency(self) -> None:
        """Withdraw the PM QoS request: the kernel drops it when its descriptor is closed."""
        fd, self._latency_fd = self._latency_fd, None
        if fd is not None:
            os.close(fd)

    def _ended(self, task: asyncio.Task[None], waker: Waker | None, realtime: bool = False) -> None:
        if waker is not None:
            waker.close()
            self._release_latency()
        if realtime:
            for w in self.realtime.release(f"context {self.name}"):
                log.warning("%s", w)
        if not task.cancelled() and task.exception() is not None:  # a framework bug: loud, never silent
            log.error("execution context %s stopped: %r", self.name, task.exception(), exc_info=task.exception())

    def extra_describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        if self.realtime.enabled:
            out["realtime"] = {**self.realtime.describe(), "refused": list(self.realtime_warnings)}
        if self.precision.enabled:
            held = self._latency_fd is not None
            out["precision"] = {**self.precision.describe(), "held": held, "refused": list(self.precision_warnings)}
        return out

    async def stop(self) -> None:
        if self._task is not None:
            await cancel_and_wait(self._task)
            self._task = None
        self._release_latency()  # done by the task's end already; here too, so stop() returns with it released
        await super().stop()

    async def _cycles(self, loop: asyncio.AbstractEventLoop, waker: Waker | None) -> None:
        period = 1.0 / self.rate
        t0 = loop.time()
        k = 0
        lock, ec_id = self._lock, self.id
        spin = self.precision.spin_s(period)
        self._last_deadline, self._wake_early = t0, False
        while self.running:
            self.deadline = deadline = t0 + k * period
            self._asleep_until = deadline
            try:
                if waker is not None:  # the real clock
                    # woken spin_us early, the rest busy (WakePrecision); only after a real sleep: a cycle that
                    # ended past deadline - spin sleeps to the deadline instead (BW8: a busy cycle with the spin
                    # left a SCHED_FIFO loop thread that never slept, 95-100 % of its CPU)
                    if spin and deadline - spin > time.monotonic():
                        await waker.sleep_until(deadline - spin, period)
                        spin_until(deadline)
                    else:
                        await waker.sleep_until(deadline, period)
                else:
                    delay = deadline - loop.time()
                    await asyncio.sleep(delay if delay > 0 else 0)  # always yield, so other tasks run
            except asyncio.CancelledError:
                me = asyncio.current_task()
                if not self._wake_early or me is None or me.cancelling() > 1:
                    raise  # a stop (also when it came with a rate change)
                me.uncancel()  # set_rate's: the new grid from the last cycle's deadline
                self._wake_early = self._rebase = False
                period, t0 = 1.0 / self.rate, self._last_deadline
                k = max(1, math.ceil((loop.time() - t0) / period))  # its first deadline not yet past: no lateness
                spin = self.precision.spin_s(period)
                continue
            finally:
                self._asleep_until = None
            self._last_deadline = deadline
            await lock.acquire()  # uncontended, it returns at once (no loop round)
            try:
                self.started = woke = loop.time()
                t = time.perf_counter()
                for c in self.components:  # _run_cycle inlined: one coroutine less between the wake and on_execute
                    await c._cycle(ec_id)
                exec_s = time.perf_counter() - t
                self.stats.record(exec_s, max(0.0, woke - deadline))
            finally:
                lock.release()
            if self._rebase:  # rate changed: the new period counts from this cycle's deadline
                self._rebase = False
                period, t0, k = 1.0 / self.rate, deadline, 0
                spin = self.precision.spin_s(period)
            k += 1
            now = loop.time()
            if now > t0 + k * period:  # overrun: skip to the next deadline still ahead, no burst
                self.stats.overruns += 1
                ahead = math.floor((now - t0) / period) + 1
                self.stats.missed_deadlines += ahead - k
                k = ahead
            elif exec_s > period:  # on the virtual clock time stands still while a cycle runs: count it too
                self.stats.overruns += 1
