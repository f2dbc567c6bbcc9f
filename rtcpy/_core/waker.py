"""Sub-millisecond wake-ups for periodic contexts on the real clock.

asyncio's selector takes its timeout in milliseconds (epoll), and rounds it, so a bare `asyncio.sleep` to a
deadline wakes ~1 ms late on average. Two ways round it, both on absolute `CLOCK_MONOTONIC` deadlines (the
kernel's high-resolution timers, so nothing accumulates):

- `TimerfdWaker` (Linux): a `timerfd` armed with `timerfd_settime(TFD_TIMER_ABSTIME)` at the deadline, which
  the loop watches with `add_reader`. The loop thread blocks in epoll as before and the timer's expiry makes
  the fd readable, so a cycle costs one epoll wake-up and one 8-byte read: no thread, no self-pipe. The
  sleeping task resumes inside the readable callback (`_Wakeup`), not one loop round later.
  `os.timerfd_create` only comes with Python 3.13, so libc is called through `ctypes`. A periodic context
  says its period (`sleep_until(deadline, period)`): the timer is armed once as a periodic one (`it_interval`)
  and a deadline it fires at anyway (within 1 µs after) is not armed again, where `timerfd_settime` at every
  cycle cost up to ~20 µs of CPU on this machine kind (a virtual machine reprograms its timer device).
- `ThreadWaker` (the fallback where timerfd or `add_reader` is missing): a thread sleeps on a condition
  variable to the deadline (`pthread_cond_timedwait`), then wakes the loop through its self-pipe
  (`call_soon_threadsafe`): two thread wake-ups per cycle.

`make_waker(loop)` picks the first that works.

`RealtimeScheduling` is the opt-in real-time priority of a periodic context (OpenRTM-aist's
`exec_cxt.periodic.priority` and `exec_cxt.periodic.cpu_affinity`): SCHED_FIFO at a priority 1–99 and a CPU set
for the thread that runs the loop, so a wake-up preempts every normal (SCHED_OTHER) thread of the machine and
its timers get no slack. It never busy-waits: the thread still sleeps in epoll between deadlines. Where it is not
permitted (not root, no CAP_SYS_NICE, RLIMIT_RTPRIO 0, a container without real-time budget) it is refused
with a warning naming why, and the loop keeps its normal priority.

`WakePrecision` holds the two opt-in ways a periodic context gets closer to its deadlines on a machine whose idle
CPUs are slow to come back (a virtual machine whose idle vCPU halts: its wake-up is a VM exit):

- `cpu_dma_latency` [µs] (the name of Linux's PM QoS file, and cyclictest's default of 0): while the context runs,
  a descriptor of `/dev/cpu_dma_latency` with that value written (a native int32) is held open, and no CPU of the
  machine enters an idle state whose exit latency is above it: with 0 an idle CPU polls (cpuidle's POLL state)
  instead of halting. It changes the whole machine while held (every CPU; on a VM the host sees the vCPUs busy),
  not only this process; the kernel drops the request when the descriptor is closed, by the context's release
  (`_release_latency`, at stop or when its task ends) or when the process ends however it ends.
- `spin_us` [µs]: the timer is armed `spin_us` before each deadline and the cycle then waits the rest in a busy
  loop on `time.monotonic()` (CLOCK_MONOTONIC), which ends at the deadline: at most `spin_us` of CPU a cycle
  (capped at half the period). The busy wait holds the GIL (time.monotonic does not release it), so another
  Python thread of the process waits up to that long for it (measured, a thread napping 0.2 ms in a loop: its
  p99 stall 0.17 → 0.46 ms at 40 Hz and 0.39 → 3.3 ms at 1 kHz with spin_us 500). Releasing it (a ctypes
  clock_gettime per turn) would let that thread keep it for up to the switch interval (5 ms) past the deadline.
  Alone, on a shared machine, it helps little: the wait there is first for a CPU (the fair scheduler), which
  only SCHED_FIFO (`RealtimeScheduling`) removes; the two together are what the bench finds fastest.

Timer slack (prctl(PR_SET_TIMERSLACK), 50 µs for a SCHED_OTHER thread): a timerfd's expiry is not
slack-affected, and the loop's `epoll_wait` timeout, which is (select_estimate_accuracy: the larger of 0.1 % of
the timeout and the thread's slack; none for a real-time thread), only bounds the loop's other timers, not a
context's deadline: the loop thread's slack is left alone. The fallback's `Condition.wait` timeout is a futex
timer, slack-affected: `ThreadWaker` sets its own thread's slack to 1 ns.

`loop.time()` of asyncio's default loops is `time.monotonic()`, which is `CLOCK_MONOTONIC` on Linux; the virtual
clock has its own time and uses no waker (it jumps to deadlines exactly) and no real-time scheduling.
"""

from __future__ import annotations

import asyncio
import contextlib
import contextvars
import ctypes
import ctypes.util
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Generator
from dataclasses import dataclass, field
from typing import Any, Protocol

__all__ = [
    "CPU_DMA_LATENCY",
    "MAX_CPU",
    "MAX_DMA_LATENCY_US",
    "MAX_PRIORITY",
    "MAX_SPIN_US",
    "RealtimeScheduling",
    "ThreadWaker",
    "TimerfdWaker",
    "WakePrecision",
    "Waker",
    "make_waker",
    "spin_until",
]

CLOCK_MONOTONIC = 1  # <linux/time.h>
TFD_TIMER_ABSTIME = 1  # <sys/timerfd.h>
TFD_NONBLOCK = os.O_NONBLOCK
TFD_CLOEXEC = getattr(os, "O_CLOEXEC", 0o2000000)


MAX_PRIORITY = 99  # SCHED_FIFO's highest priority on Linux (sched_get_priority_max)
MAX_CPU = 1023  # CPU_SETSIZE − 1: the highest CPU number a cpu_set_t holds
MAX_DMA_LATENCY_US = 2_000_000  # [µs] 2 s, far above any idle state's exit latency (the kernel's no-request value
# reads 2,000,000,000 µs here): a larger request would ask for nothing
MAX_SPIN_US = 1000  # [µs] the longest busy wait before a deadline (a 1 kHz period)
CPU_DMA_LATENCY = "/dev/cpu_dma_latency"  # Linux's PM QoS request file for every CPU's wake-up latency


class Waker(Protocol):
    """Wakes one loop at absolute `time.monotonic()` deadlines, one pending at a time."""

    async def sleep_until(self, deadline: float, period: float = 0.0) -> None: ...

    def close(self) -> None: ...


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


class _Itimerspec(ctypes.Structure):
    _fields_ = [("it_interval", _Timespec), ("it_value", _Timespec)]


def _libc_timerfd() -> tuple[object, object] | None:
    """libc's (timerfd_create, timerfd_settime), or None where there are none (not Linux, no libc)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        create, settime = libc.timerfd_create, libc.timerfd_settime
    except (OSError, AttributeError):
        return None
    create.argtypes, create.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    settime.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Itimerspec), ctypes.POINTER(_Itimerspec)]
    settime.restype = ctypes.c_int
    return create, settime


_TIMERFD: tuple[object, object] | bool | None = False  # False: not looked up yet


def _timerfd() -> tuple[object, object] | None:
    global _TIMERFD
    if _TIMERFD is False:
        _TIMERFD = _libc_timerfd()
    return _TIMERFD  # type: ignore[return-value]


class _Wakeup:
    """The awaitable a `TimerfdWaker` sleep waits on: an asyncio future (by asyncio's duck typing:
    `_asyncio_future_blocking`, `add_done_callback`, `result`, `cancel`) that the timer's readable callback
    completes *in place*: the waiting task's step runs inside that callback, where `Future.set_result` would
    schedule it with `call_soon` for the loop's next round (one more `epoll_wait(0)` and a pass over the timers
    and ready handles). Everything else keeps Future's semantics: a callback added once done, and every
    callback of a cancelled wake-up, go through `call_soon`; `cancel` (a task's cancellation reaches it through
    the task's `_fut_waiter`) makes `result` raise CancelledError."""

    _asyncio_future_blocking = False

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._callbacks: list[tuple[Callable[[Any], object], contextvars.Context | None]] = []
        self._state = 0  # 0 pending, 1 done, 2 cancelled
        self._cancel_message: str | None = None

    def get_loop(self) -> asyncio.AbstractEventLoop:
        return self._loop

    def done(self) -> bool:
        return self._state != 0

    def cancelled(self) -> bool:
        return self._state == 2

    def result(self) -> None:
        if self._state == 2:
            raise asyncio.CancelledError(*(() if self._cancel_message is None else (self._cancel_message,)))
        if self._state == 0:
            raise asyncio.InvalidStateError("the wake-up is not done")

    def exception(self) -> BaseException | None:
        self.result()
        return None

    def add_done_callback(self, fn: Callable[[Any], object], *, context: contextvars.Context | None = None) -> None:
        if self._state:
            self._loop.call_soon(fn, self, context=context)
        else:
            self._callbacks.append((fn, context))

    def remove_done_callback(self, fn: Callable[[Any], object]) -> int:
        kept = [(f, c) for f, c in self._callbacks if f != fn]
        removed, self._callbacks = len(self._callbacks) - len(kept), kept
        return removed

    def cancel(self, msg: Any = None) -> bool:
        if self._state:
            return False
        self._state, self._cancel_message = 2, msg
        callbacks, self._callbacks = self._callbacks, []
        for fn, context in callbacks:
            self._loop.call_soon(fn, self, context=context)
        return True

    def fire(self) -> None:
        """Done now: run the callbacks here (the waiting task's step among them), each in its own context and
        each guarded as the loop guards a handle (`Handle._run`): one that raises is reported to the loop's
        exception handler and the others still run, as they would if scheduled one by one by Future."""
        self._state = 1
        callbacks, self._callbacks = self._callbacks, []
        for fn, context in callbacks:
            try:
                if context is None:
                    fn(self)
                else:
                    context.run(fn, self)
            except (SystemExit, KeyboardInterrupt):
                raise
            except BaseException as e:  # reported, as asyncio reports a failed callback
                self._loop.call_exception_handler(
                    {"message": f"Exception in callback {fn!r} of a timerfd wake-up", "exception": e, "future": self}
                )

    def __await__(self) -> Generator[Any, None, None]:
        if not self._state:
            self._asyncio_future_blocking = True
            yield self
        return self.result()


class TimerfdWaker:
    """A timerfd on CLOCK_MONOTONIC read by the loop (`add_reader`). Given a period, it is armed once as a
    periodic timer (absolute first expiry, `it_interval` the period) and armed again only when a deadline is off
    its grid by over 1 µs; without one, at each deadline (one-shot). While the context waits on its lock (a cycle
    or a request holds it past a deadline), each period's expiry still wakes the loop for one 8-byte read that
    ends no sleep, counted in `stray`: at most one per period of the wait (the kernel counts expiries between
    reads in one readiness), so bounded by the wait's length / period.

    Raises OSError at construction where the kernel or the loop cannot do it (`make_waker` falls back)."""

    def __init__(self, loop: asyncio.AbstractEventLoop, name: str = "waker") -> None:
        calls = _timerfd()
        if calls is None:
            raise OSError("timerfd_create is not in this system's libc")
        create, self._settime = calls
        fd = create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC)  # type: ignore[operator]
        if fd < 0:
            err = ctypes.get_errno()
            raise OSError(err, f"timerfd_create: {os.strerror(err)}")
        self._fd = fd
        self._loop = loop
        self._spec = _Itimerspec()  # reused: arming allocates nothing
        self._spec_ref = ctypes.byref(self._spec)
        self._future: _Wakeup | None = None
        self._deadline = 0.0  # of the pending sleep
        self.woke = 0.0  # time.monotonic() when the last expiry was read [s] (the bench's stage stamps)
        self._base_ns = 0  # the armed timer's first expiry [ns, CLOCK_MONOTONIC] (0: disarmed)
        self._interval_ns = 0  # and its period (0: one-shot)
        self.expirations = 0  # timer expiries that ended a sleep (one per sleep that waited)
        self.arms = 0  # timerfd_settime calls that armed the timer
        self.stray = 0  # expiries read while no sleep was due (a periodic timer during an overrun)
        try:
            loop.add_reader(fd, self._on_readable)
        except (NotImplementedError, AttributeError) as e:  # a loop without add_reader (Windows' proactor)
            os.close(fd)
            raise OSError(f"the loop cannot watch a file descriptor: {e}") from None
        self._closed = False

    def _arm(self, ns: int, interval_ns: int = 0) -> None:
        """Arm the timer at `ns` [ns, CLOCK_MONOTONIC], then every `interval_ns` if not 0; 0 disarms
        (timerfd_settime's convention)."""
        spec = self._spec
        spec.it_value.tv_sec, spec.it_value.tv_nsec = divmod(ns, 1_000_000_000)
        spec.it_interval.tv_sec, spec.it_interval.tv_nsec = divmod(interval_ns, 1_000_000_000)
        if self._settime(self._fd, TFD_TIMER_ABSTIME, self._spec_ref, None) != 0:  # type: ignore[operator]
            err = ctypes.get_errno()
            raise OSError(err, f"timerfd_settime: {os.strerror(err)}")
        self._base_ns, self._interval_ns = ns, interval_ns if ns else 0
        self.arms += bool(ns)

    def _arm_for(self, ns: int, period: float) -> None:
        """Make the timer fire at `ns` or at most 1 µs after it (never before). With a `period` [s] (the
        deadlines that follow are on its grid: a periodic context's t0 + k·period), the timer is armed periodic,
        every ⌈period⌉ ns, and a deadline a periodic timer fires at anyway (from 2 ns before, the deadlines' own
        rounding, to 1 µs after) is not armed again (an overrun's skipped deadlines included); rounded up, it
        drifts later by under 1 ns a period, until a deadline finds it over 1 µs late and arms it again."""
        interval = math.ceil(period * 1e9) if 0 < period < 10 else 0
        if interval and interval == self._interval_ns:
            j = -(-(ns - 2 - self._base_ns) // interval)  # the first expiry from 2 ns before ns on
            if self._base_ns + j * interval - ns <= 1000:  # 2 ns early: the deadlines' own rounding to ns
                return
        self._arm(ns, interval)

    async def sleep_until(self, deadline: float, period: float = 0.0) -> None:
        """Return at `deadline` (monotonic seconds), or at once if it has passed (after yielding once); `period`
        [s]: the deadlines to come lie on the grid deadline + k·period (0: no such promise)."""
        if self._closed:
            raise RuntimeError("the waker is closed")
        if deadline <= time.monotonic():
            await asyncio.sleep(0)
            return
        fut = _Wakeup(self._loop)
        self._future, self._deadline = fut, deadline
        self._arm_for(math.ceil(deadline * 1e9), period)  # rounded up: never before the deadline
        try:
            await fut
        finally:
            if self._future is fut:  # cancelled: withdraw it
                self._future = None
                if not self._closed:
                    self._arm(0)

    def _on_readable(self) -> None:
        try:
            os.read(self._fd, 8)  # the expiry count; reading clears the readiness
        except BlockingIOError:  # disarmed or re-armed after it fired: nothing to read
            return
        fut = self._future
        self.woke = now = time.monotonic()
        # a periodic timer's expiry from before the pending deadline (it fired during an overrun) ends no sleep
        if fut is None or fut.done() or now < self._deadline - 1e-6:
            self.stray += 1
            return
        while now < self._deadline:  # a grid expiry up to 2 ns early: never before the deadline
            now = time.monotonic()
        self._future = None
        self.expirations += 1
        fut.fire()  # the sleeping task resumes here, not at the loop's next round

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(RuntimeError):  # the loop closed already
            self._loop.remove_reader(self._fd)
        os.close(self._fd)


PR_SET_TIMERSLACK = 29  # <linux/prctl.h>


def _set_timer_slack(ns: int) -> bool:
    """The calling thread's timer slack [ns] (prctl(PR_SET_TIMERSLACK)); False where there is no prctl."""
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return False
    return bool(prctl(PR_SET_TIMERSLACK, ctypes.c_ulong(ns), 0, 0, 0) == 0)


class ThreadWaker:
    """One thread that wakes one loop at absolute `time.monotonic()` deadlines (one pending at a time).

    Its wait (`Condition.wait` with a timeout: a futex with a timeout) is slack-affected, unlike a timerfd: a
    SCHED_OTHER thread's timers may expire up to its timer slack late (50 µs by default), so the thread sets its
    own slack to `timer_slack_ns` (1 ns, the least Linux takes) when it starts; None leaves it. Only this thread's
    slack changes (prctl's slack is per thread): the loop thread's waits keep theirs."""

    timer_slack_ns: int | None = 1

    def __init__(self, loop: asyncio.AbstractEventLoop, name: str = "waker") -> None:
        self._loop = loop
        self._cond = threading.Condition()
        self._deadline: float | None = None
        self._future: asyncio.Future[None] | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    async def sleep_until(self, deadline: float, period: float = 0.0) -> None:
        """Return at `deadline` (monotonic seconds), or at once if it has passed (after yielding once); the
        `period` hint is not needed here (the thread sleeps to each deadline anyway)."""
        if deadline <= time.monotonic():
            await asyncio.sleep(0)
            return
        fut = self._loop.create_future()
        with self._cond:
            self._deadline, self._future = deadline, fut
            self._cond.notify()
        try:
            await fut
        finally:
            with self._cond:
                if self._future is fut:  # cancelled: withdraw it
                    self._deadline = self._future = None
                    self._cond.notify()

    def _run(self) -> None:
        if self.timer_slack_ns is not None:
            _set_timer_slack(self.timer_slack_ns)
        cond = self._cond
        while True:
            with cond:
                while not self._closed and (self._deadline is None or self._deadline > time.monotonic()):
                    timeout = None if self._deadline is None else self._deadline - time.monotonic()
                    cond.wait(timeout)
                if self._closed:
                    return
                fut, self._deadline, self._future = self._future, None, None
            if fut is not None:
                try:
                    self._loop.call_soon_threadsafe(_wake, fut)
                except RuntimeError:  # the loop closed
                    return

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)


def _wake(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)


@dataclass(frozen=True)
class RealtimeScheduling:
    """A periodic context's opt-in real-time scheduling of the loop thread (OpenRTM-aist's
    `exec_cxt.periodic.priority` and `exec_cxt.periodic.cpu_affinity`).

    `priority` 1–99 runs the thread under SCHED_FIFO at that priority (sched_setscheduler(2)); 0, the default,
    leaves it as it is (SCHED_OTHER). `cpu_affinity` the CPU numbers (0–1023) it may run on (sched_setaffinity);
    empty, the default, leaves them as inherited. Bounds are checked here (ValueError naming the bound); whether
    the system permits it is only known when applied (`hold`), and a refusal is a warning, not an error.

    Every context of a process runs on the one loop thread, so the thread's scheduling is shared: `hold` and
    `release` keep, per thread, what it had before the first hold and the holds in force; the thread runs at
    the highest priority held and on the CPUs of the latest hold that names some, and gets its own scheduling
    back when the last hold is released. The policy carries SCHED_RESET_ON_FORK: a thread or process started
    from the loop thread meanwhile runs at normal priority. Without CAP_SYS_NICE (a hold RLIMIT_RTPRIO permits)
    Linux does not let the flag be cleared: the release keeps it and still leaves SCHED_FIFO. The flag resets
    the policy, not the CPUs: a thread started while the loop thread is pinned (a `to_thread` worker, a
    ThreadWaker) runs on the pinned CPUs during the hold (there is no hook at thread creation), and the last
    release gives the process's own CPUs back to every such thread still on a pinned set (`_unpin_new_threads`);
    a process started meanwhile keeps the pinned CPUs for its life. A SCHED_FIFO thread that never sleeps would starve
    the machine's normal threads; the loop sleeps in epoll between cycles, and Linux's real-time throttling
    (`/proc/sys/kernel/sched_rt_runtime_us`, 95 % by default) bounds a runaway cycle."""

    priority: int = 0
    cpu_affinity: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        p = self.priority
        if isinstance(p, bool) or not isinstance(p, int) or not 0 <= p <= MAX_PRIORITY:
            raise ValueError(
                f"exec_cxt.periodic.priority must be an integer in [0, {MAX_PRIORITY}] (0: normal scheduling, "
                f"1–{MAX_PRIORITY}: SCHED_FIFO), not {p!r}"
            )
        cpus = self.cpu_affinity
        if not isinstance(cpus, tuple) or len(cpus) > MAX_CPU + 1:
            raise ValueError(f"exec_cxt.periodic.cpu_affinity must list at most {MAX_CPU + 1} CPUs, not {cpus!r}")
        for c in cpus:
            if isinstance(c, bool) or not isinstance(c, int) or not 0 <= c <= MAX_CPU:
                raise ValueError(
                    f"exec_cxt.periodic.cpu_affinity: a CPU number is an integer in [0, {MAX_CPU}], not {c!r}"
                )
        object.__setattr__(self, "cpu_affinity", tuple(sorted(set(cpus))))

    @staticmethod
    def parse_cpus(text: str) -> tuple[int, ...]:
        """OpenRTM's form, CPU numbers separated by commas ("0,1"; empty: none); ValueError otherwise."""
        if len(text) > 8 * (MAX_CPU + 1):
            raise ValueError(f"exec_cxt.periodic.cpu_affinity is over {8 * (MAX_CPU + 1)} characters")
        items = [t.strip() for t in text.split(",") if t.strip()]
        if not all(t.isdecimal() and len(t) <= 4 for t in items):
            raise ValueError(f"exec_cxt.periodic.cpu_affinity {text!r} is not CPU numbers separated by commas")
        return tuple(int(t) for t in items)

    @property
    def enabled(self) -> bool:
        return bool(self.priority or self.cpu_affinity)

    def describe(self) -> dict[str, Any]:
        return {"priority": self.priority, "cpu_affinity": list(self.cpu_affinity)}

    def hold(self, who: str) -> list[str]:
        """Apply to the calling thread (with the holds already in force); the warnings of what the system
        refused (the thread then keeps what it had). Release with `release` from the same thread."""
        if not self.enabled:
            return []
        tid = threading.get_ident()
        if tid not in _HELD:
            try:
                _HELD[tid] = _Held(_current(), [], _thread_ids())
            except (AttributeError, OSError) as e:  # no sched_getscheduler on this system
                return [f"{who}: real-time scheduling is not available here ({e}); running at normal priority"]
        _HELD[tid].holds.append(self)
        return _apply(_HELD[tid], who)[0]

    def release(self, who: str) -> list[str]:
        """Withdraw one `hold` of the calling thread; the last one gives the thread its own scheduling back.
        Where the system refuses that, the warning says what the thread still runs at, and the thread's own
        scheduling stays recorded: the next hold keeps it and its last release tries again."""
        tid = threading.get_ident()
        held = _HELD.get(tid)
        if held is None or self not in held.holds:
            return []
        held.holds.remove(self)
        warnings, restored = _apply(held, who)
        if not held.holds and restored:
            del _HELD[tid]
        return warnings


RESET_ON_FORK = getattr(os, "SCHED_RESET_ON_FORK", 0)  # Linux: 0x40000000, ORed into a policy
MAX_THREADS = 65536  # the threads of this process looked at when CPUs are given back (/proc/self/task)


@dataclass
class _Held:
    """One thread's holds: its scheduling before the first (policy, priority, CPUs), the holds in force, the
    ids of the process's threads when the first was taken, and the CPU sets it was pinned to since."""

    own: tuple[int, int, frozenset[int]]
    holds: list[RealtimeScheduling]
    threads_before: frozenset[int]
    pinned: set[frozenset[int]] = field(default_factory=set)


# threading.get_ident() of a thread → its holds
_HELD: dict[int, _Held] = {}


def _current() -> tuple[int, int, frozenset[int]]:
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority, frozenset(os.sched_getaffinity(0))


def _thread_ids() -> frozenset[int]:
    """The kernel ids (TIDs) of this process's threads, from /proc/self/task (empty where there is none)."""
    try:
        with os.scandir("/proc/self/task") as it:
            return frozenset(int(e.name) for _, e in zip(range(MAX_THREADS), it, strict=False) if e.name.isdecimal())
    except OSError:
        return frozenset()


def _policy_name(policy: int) -> str:
    names = {getattr(os, n, -1): n for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")}
    return names.get(policy & ~RESET_ON_FORK, f"policy {policy & ~RESET_ON_FORK}")


def _set_policy(policy: int, priority: int) -> None:
    """Make the calling thread run under `policy` at `priority`; policies compare without SCHED_RESET_ON_FORK.
    Linux lets only CAP_SYS_NICE clear that flag once set, so giving a hold back without it (RLIMIT_RTPRIO made the
    hold legal) is refused with EPERM for the plain policy: it is then given back with the flag kept (permitted
    without privilege; the only trace: threads and processes started later get normal scheduling, which they
    have anyway)."""
    current = os.sched_getscheduler(0)
    if (current & ~RESET_ON_FORK, os.sched_getparam(0).sched_priority) == (policy & ~RESET_ON_FORK, priority):
        return
    try:
        os.sched_setscheduler(0, policy, os.sched_param(priority))
    except PermissionError:
        if not current & RESET_ON_FORK or policy & RESET_ON_FORK:
            raise
        os.sched_setscheduler(0, policy | RESET_ON_FORK, os.sched_param(priority))


def _apply(held: _Held, who: str) -> tuple[list[str], bool]:
    """Set the calling thread to what its holds ask (its own scheduling when none); the refusals, worded, and
    whether the thread's own scheduling is back (True while holds are in force)."""
    (policy0, prio0, cpus0), holds = held.own, held.holds
    prio = max((h.priority for h in holds), default=0)
    cpus = next((h.cpu_affinity for h in reversed(holds) if h.cpu_affinity), ())
    warnings, restored = [], True
    # SCHED_RESET_ON_FORK: threads and processes started from the loop thread (executor workers, a recorder's
    # writer, subprocesses) start at normal priority, so only the loop runs real-time
    policy, param = (os.SCHED_FIFO | RESET_ON_FORK, prio) if prio else (policy0, prio0)
    try:
        _set_policy(policy, param)
    except OSError as e:
        if prio:
            warnings.append(
                f"{who}: exec_cxt.periodic.priority {prio} refused by the system (SCHED_FIFO needs root, "
                f"CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {prio}, and a real-time budget in containers): "
                f"{e}; running at normal priority"
            )
        else:
            restored = False
            warnings.append(
                f"{who}: the loop thread's own scheduling ({_policy_name(policy0)} at priority {prio0}) could not "
                f"be given back: {e}; it still runs {_running()}"
            )
    want = frozenset(cpus) if cpus else cpus0
    try:
        before = frozenset(os.sched_getaffinity(0))
        if before != want:
            os.sched_setaffinity(0, want)
            if cpus:
                held.pinned.add(want)
            elif held.pinned:
                _unpin_new_threads(held)
    except OSError as e:
        allowed = sorted(os.sched_getaffinity(0))
        warnings.append(
            f"{who}: exec_cxt.periodic.cpu_affinity {','.join(map(str, cpus))} refused by the system (this "
            f"process may run on CPUs {','.join(map(str, allowed))}): {e}; running on those"
        )
    return warnings, restored or bool(holds)


def _running() -> str:
    try:
        return f"{_policy_name(os.sched_getscheduler(0))} at priority {os.sched_getparam(0).sched_priority}"
    except OSError:
        return "as the system left it"


def _unpin_new_threads(held: _Held) -> int:
    """Give the original CPUs back to the threads started while the loop thread was pinned: a new thread
    inherits its creator's CPU set (SCHED_RESET_ON_FORK resets the policy, not the CPUs), so a `to_thread`
    worker or a ThreadWaker started during the hold would stay on the real-time CPU. Only threads that were
    not there at the first hold and still run on a set a hold pinned are moved (one pinned on purpose elsewhere
    is left alone); threads of this process only, and only where /proc/self/task lists them (Linux). Returns
    how many were moved. Processes started during the hold keep the pinned set: they are not ours to move."""
    cpus0, moved = held.own[2], 0
    for tid in _thread_ids() - held.threads_before - {threading.get_native_id()}:
        try:
            if frozenset(os.sched_getaffinity(tid)) in held.pinned:
                os.sched_setaffinity(tid, cpus0)
                moved += 1
        except OSError:  # ended meanwhile, or not ours to change
            continue
    return moved


@dataclass(frozen=True)
class WakePrecision:
    """A periodic context's opt-in ways to its deadlines on the real clock (see the module's docstring).

    `cpu_dma_latency` [µs] 0–2,000,000, None (the default): no request; `spin_us` [µs] 0–1000, 0 (the default):
    no busy wait. Bounds are checked here (ValueError naming the bound); whether the system permits the PM QoS
    request is only known when it is held (`hold_latency`), and a refusal is a warning, not an error."""

    cpu_dma_latency: int | None = None
    spin_us: int = 0

    def __post_init__(self) -> None:
        v = self.cpu_dma_latency
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= MAX_DMA_LATENCY_US):
            raise ValueError(
                f"cpu_dma_latency must be an integer in [0, {MAX_DMA_LATENCY_US}] µs (0: no CPU halts while the "
                f"context runs), or absent (no request), not {v!r}"
            )
        s = self.spin_us
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= MAX_SPIN_US:
            raise ValueError(
                f"spin_us must be an integer in [0, {MAX_SPIN_US}] µs (0: no busy wait before a deadline), not {s!r}"
            )

    @staticmethod
    def parse_int(key: str, text: str, bound: int) -> int:
        """A decimal integer in [0, bound] from a properties file (ValueError naming the bound)."""
        t = text.strip()
        if not (t.isascii() and t.isdecimal() and len(t) <= len(str(bound))) or int(t) > bound:
            raise ValueError(f"{key} {text!r} is not an integer in [0, {bound}] [µs]")
        return int(t)

    @property
    def enabled(self) -> bool:
        return self.cpu_dma_latency is not None or self.spin_us > 0

    def spin_s(self, period: float) -> float:
        """The busy wait before each deadline [s]: spin_us, at most half the period (a cycle still sleeps)."""
        return min(self.spin_us * 1e-6, period / 2)

    def describe(self) -> dict[str, Any]:
        return {"cpu_dma_latency": self.cpu_dma_latency, "spin_us": self.spin_us}

    def hold_latency(self, who: str, path: str | None = None) -> tuple[int | None, list[str]]:
        """Open `path` (default `CPU_DMA_LATENCY`) and write the request (a native int32 [µs]); the descriptor
        to keep open while it should hold (None: no request, or refused) and the refusal's warning. Closing the
        descriptor withdraws it."""
        if self.cpu_dma_latency is None:
            return None, []
        path = path or CPU_DMA_LATENCY
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CLOEXEC)
        except OSError as e:
            if isinstance(e, FileNotFoundError):
                why = "absent (not Linux, or no PM QoS)"
            elif isinstance(e, PermissionError):
                why = "not permitted (root)"
            else:
                why = f"not usable ({e.strerror or e})"
            return None, [
                f"{who}: cpu_dma_latency {self.cpu_dma_latency} µs refused: {path} is {why}: {e}; the CPUs idle "
                f"as the system sets them"
            ]
        try:
            os.write(fd, self.cpu_dma_latency.to_bytes(4, sys.byteorder, signed=True))
        except OSError as e:
            os.close(fd)
            return None, [f"{who}: cpu_dma_latency {self.cpu_dma_latency} µs refused writing {path}: {e}"]
        return fd, []


def spin_until(deadline: float) -> None:
    """Busy-wait to `deadline` [s, time.monotonic()], from just before it (a `WakePrecision.spin_us` wake-up):
    bounded by the spin, as it ends at the deadline; at once if it has passed."""
    while time.monotonic() < deadline:
        pass


def make_waker(loop: asyncio.AbstractEventLoop, name: str = "waker") -> Waker:
    """A `TimerfdWaker` where the system and the loop allow it, else a `ThreadWaker`."""
    try:
        return TimerfdWaker(loop, name)
    except OSError:
        return ThreadWaker(loop, name)
