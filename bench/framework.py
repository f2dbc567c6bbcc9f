"""Framework: one OutPort→InPort hop (flush) against a bare asyncio.Queue put/get; the periodic context's
deadlines at 40 Hz and 1 kHz against a bare asyncio sleep loop on the same absolute deadlines, in the same run:
lateness after each deadline (mean, p99, max), drift (calls made against calls due, and the trend of the
lateness over the run) and the process CPU time each used. OpenRTM-aist-Python's PeriodicExecutionContext cannot
run here: its figures on this machine kind are quoted from issue 13.

Beside them, what the kernel gives this machine, the floor no Python loop can beat: (a) a thread sleeping to
each absolute deadline with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` (what `time.sleep` does; a
SCHED_OTHER thread's timers get the default 50 µs of timer slack) and a thread blocked in `read` on a periodic
timerfd (no slack); (b) a bare asyncio loop watching that timerfd (`add_reader`), the path the context uses;
(c) the context's own stages, stamped at each cycle: the timerfd's expiry read by the loop, the cycle holding
its lock, and on_execute entered. The context with the opt-in SCHED_FIFO priority
(`exec_cxt.periodic.priority`) runs beside the default one, quiet and under a load of one busy process per core
that the bench starts and ends itself.

The context runs with the waker it picks (a timerfd the loop reads, on Linux) and with the thread waker
(the fallback elsewhere). BENCH_EC_SECONDS sets the length of the 40 Hz runs of the context and the bare loop
(30 s by default: the drift over 30 s of issue 13); the 1 kHz runs take a third of it (30,000 deadlines is
plenty for a p99), the SCHED_FIFO context a third, the floors, the thread fallback and each loaded run a
sixth, so the deadlines take about 3 minutes of the bench."""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import errno
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np

from rtcpy import DataFlowComponent, InPort, OutPort, PeriodicExecutionContext, connect
from rtcpy._core import context
from rtcpy._core import waker as waker_mod
from rtcpy._core.context import ContextStats
from rtcpy._core.waker import RealtimeScheduling, ThreadWaker, TimerfdWaker
from rtcpy_idl import RTC

from ._util import row

N = 200_000
SECONDS = float(os.environ.get("BENCH_EC_SECONDS", "30"))
#: OpenRTM-aist-Python 1.2 PeriodicExecutionContext at 40 Hz over 30 s on this machine kind (issue 13): it sleeps
#: relative periods, so it drifts
OPENRTM_40HZ = "mean lateness 120–150 ms after 30 s, drifting +8 to +10 ms/s, 1189–1191 calls instead of 1200"
PRIORITY = 50  # the SCHED_FIFO priority of the option's runs (OpenRTM's RTPreemptEC example uses 50)


class _Out(DataFlowComponent):
    out = OutPort(RTC.TimedLong)


class _In(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


async def hop() -> float:
    a, b = _Out("A"), _In("B")
    connect(a.out, b.inp)
    value = RTC.TimedLong()
    write, read = a.out.write, b.inp.read
    loop = asyncio.get_running_loop()
    t = loop.time()
    for _ in range(N):
        write(value)
        read()
    return (loop.time() - t) / N


async def queue() -> float:
    q: asyncio.Queue[object] = asyncio.Queue(maxsize=8)
    value = RTC.TimedLong()
    loop = asyncio.get_running_loop()
    t = loop.time()
    for _ in range(N):
        await q.put(value)
        await q.get()
    return (loop.time() - t) / N


@dataclass
class Deadlines:
    """Lateness [s] of each cycle after its deadline, the calls made and due, and the process CPU [s] used."""

    lateness: np.ndarray
    calls: int
    due: int
    cpu_s: float
    seconds: float
    stages: dict[str, np.ndarray] = field(default_factory=dict)  # the context's stamps [s after the deadline]
    refused: list[str] = field(default_factory=list)  # the real-time scheduling the system refused (warnings)

    @property
    def drift_ms_per_s(self) -> float:
        """The trend of the lateness over the run (least squares) [ms/s]: 0 for absolute deadlines."""
        if len(self.lateness) < 2:
            return 0.0
        t = np.arange(len(self.lateness)) * (self.seconds / len(self.lateness))
        return float(np.polyfit(t, self.lateness, 1)[0] * 1e3)

    def summary(self) -> str:
        a = self.lateness * 1e3
        return (
            f"mean {a.mean():6.3f}  p99 {np.percentile(a, 99):6.3f}  max {a.max():7.3f} ms;  drift "
            f"{self.drift_ms_per_s:+.4f} ms/s, {self.calls} calls of {self.due};  CPU {self.cpu_s:5.2f} s "
            f"({100 * self.cpu_s / self.seconds:4.1f} % of a core)"
        )


async def ec_deadlines(
    rate: float, seconds: float, thread: bool = False, realtime: RealtimeScheduling | None = None
) -> Deadlines:
    """The context's deadlines with the waker it picks (timerfd on Linux), or with the thread fallback, and
    with the opt-in real-time scheduling if given. With the timerfd, each cycle's stages are stamped (`stages`):
    `read` when the loop read the expiry, `locked` when the cycle held its lock (the lateness the context
    records), `execute` when on_execute was entered."""
    read: list[float] = []
    locked: list[float] = []
    execute: list[float] = []
    made: list[object] = []

    class Idle(DataFlowComponent):
        def on_execute(self, ec_id: int) -> None:
            now = time.monotonic()
            w = made[0] if made else None
            if isinstance(w, TimerfdWaker) and w.woke >= ec.deadline:  # this cycle's expiry (not an overrun's)
                read.append(w.woke - ec.deadline)
                locked.append(ec.started - ec.deadline)
                execute.append(now - ec.deadline)

    ec = PeriodicExecutionContext("bench", rate, realtime=realtime)
    ec.stats = ContextStats(window=int(seconds * rate) + 16)  # keep every sample of the run
    c = Idle("Idle0")
    ec.add_component(c)
    await c._initialize()
    await ec.activate_component(c)
    chosen = context.make_waker

    def spy(loop: asyncio.AbstractEventLoop, name: str = "waker") -> waker_mod.Waker:
        made.append(w := (ThreadWaker(loop, name) if thread else chosen(loop, name)))
        return w

    context.make_waker = spy
    try:
        cpu = time.process_time()
        await ec.start()
        await asyncio.sleep(seconds)
        await ec.stop()
        cpu = time.process_time() - cpu
    finally:
        context.make_waker = chosen
    for w in ec.realtime_warnings:
        print(f"    ({w})")
    late = np.fromiter(ec.stats._jitter, dtype=float)
    stages = {"read": np.array(read), "locked": np.array(locked), "execute": np.array(execute)} if read else {}
    return Deadlines(late, ec.stats.cycles, int(seconds * rate), cpu, seconds, stages, list(ec.realtime_warnings))


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def _in_thread(run: Callable[[list[float]], None], rate: float, seconds: float) -> Deadlines:
    """Run `run(late)` in a thread of its own (the loop's thread stays out of it); its lateness and CPU."""
    late: list[float] = []
    cpu = time.process_time()
    t = threading.Thread(target=run, args=(late,), name="bench-floor")
    t.start()
    t.join()
    cpu = time.process_time() - cpu
    return Deadlines(np.array(late), len(late), int(seconds * rate), cpu, seconds)


def floor_nanosleep(rate: float, seconds: float) -> Deadlines:
    """(a) A thread sleeping to each absolute deadline: clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)."""
    libc = ctypes.CDLL(None, use_errno=True)
    sleep = libc.clock_nanosleep
    sleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec), ctypes.c_void_p]
    period, n = 1 / rate, int(seconds * rate)

    def run(late: list[float]) -> None:
        ts, t0 = _Timespec(), time.monotonic() + period
        for k in range(n):
            deadline = t0 + k * period
            ts.tv_sec, ts.tv_nsec = divmod(math.ceil(deadline * 1e9), 1_000_000_000)
            while sleep(waker_mod.CLOCK_MONOTONIC, waker_mod.TFD_TIMER_ABSTIME, ctypes.byref(ts), None):
                pass  # EINTR: sleep on to the same deadline
            late.append(time.monotonic() - deadline)

    return _in_thread(run, rate, seconds)


@contextlib.contextmanager
def _periodic_timerfd(rate: float, nonblocking: bool) -> Iterator[tuple[int, int, int]]:
    """A timerfd firing every period from one period from now: (fd, first expiry [ns], period [ns])."""
    calls = waker_mod._timerfd()
    if calls is None:
        raise OSError("no timerfd in this libc")
    create, settime = calls
    fd = create(  # type: ignore[operator]
        waker_mod.CLOCK_MONOTONIC, waker_mod.TFD_CLOEXEC | (waker_mod.TFD_NONBLOCK if nonblocking else 0)
    )
    if fd < 0:
        raise OSError(ctypes.get_errno(), "timerfd_create")
    try:
        interval = math.ceil(1e9 / rate)
        base = math.ceil(time.monotonic() * 1e9) + interval
        spec = waker_mod._Itimerspec()
        spec.it_value.tv_sec, spec.it_value.tv_nsec = divmod(base, 1_000_000_000)
        spec.it_interval.tv_sec, spec.it_interval.tv_nsec = divmod(interval, 1_000_000_000)
        settime(fd, waker_mod.TFD_TIMER_ABSTIME, ctypes.byref(spec), None)  # type: ignore[operator]
        yield fd, base, interval
    finally:
        os.close(fd)


def floor_timerfd(rate: float, seconds: float, realtime: RealtimeScheduling | None = None) -> Deadlines:
    """(a) A thread blocked in read(2) on a periodic timerfd; an expiry read late counts all it covers. With
    `realtime`, the thread runs under it (the floor of the option's runs); where refused, None is returned."""
    n = int(seconds * rate)
    refused: list[str] = []

    def run(late: list[float]) -> None:
        if realtime is not None:
            refused.extend(realtime.hold("bench floor"))
            if refused:  # measured at normal priority it would be the other floor again
                realtime.release("bench floor")
                return
        try:
            with _periodic_timerfd(rate, nonblocking=False) as (fd, base, interval):
                k = 0
                while k < n:
                    k += int.from_bytes(os.read(fd, 8), sys.byteorder)
                    late.append(time.monotonic() - (base + (k - 1) * interval) * 1e-9)
        finally:
            if realtime is not None:
                realtime.release("bench floor")

    d = _in_thread(run, rate, seconds)
    if refused:
        print(f"    ({refused[0]})")
    d.refused = refused
    return d


def fifo_refusal(priority: int) -> int:
    """The errno with which the system refuses SCHED_FIFO at `priority` (0: permitted), tried in a thread of its
    own that then ends (its scheduling ends with it)."""
    got: list[int] = []

    def run() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO | waker_mod.RESET_ON_FORK, os.sched_param(priority))
            got.append(0)
        except OSError as e:
            got.append(e.errno or -1)
        except AttributeError:  # no sched_setscheduler on this system
            got.append(errno.ENOSYS)

    t = threading.Thread(target=run, name="bench-fifo-probe")
    t.start()
    t.join()
    return got[0]


def fifo_figures(prefix: str, d: Deadlines) -> dict[str, float]:
    """A run of the option's figures, none where the system refused SCHED_FIFO: it ran at normal priority, and
    its figures would be the default run's again under the SCHED_FIFO name."""
    return {} if d.refused or not len(d.lateness) else _figures(prefix, d)


def _fifo_line(d: Deadlines, note: str) -> str:
    return f"not measured: refused ({d.refused[0]})" if d.refused else f"{d.summary()}  ({note})"


async def loop_timerfd(rate: float, seconds: float) -> Deadlines:
    """(b) A bare asyncio loop watching a periodic timerfd (add_reader): the lateness when its callback runs."""
    loop, n, late = asyncio.get_running_loop(), int(seconds * rate), []
    done = loop.create_future()
    with _periodic_timerfd(rate, nonblocking=True) as (fd, base, interval):
        k = 0

        def readable() -> None:
            nonlocal k
            with contextlib.suppress(BlockingIOError):
                k += int.from_bytes(os.read(fd, 8), sys.byteorder)
                late.append(time.monotonic() - (base + (k - 1) * interval) * 1e-9)
                if k >= n and not done.done():
                    done.set_result(None)

        cpu = time.process_time()
        loop.add_reader(fd, readable)
        try:
            await done
        finally:
            loop.remove_reader(fd)
        cpu = time.process_time() - cpu
    return Deadlines(np.array(late), len(late), n, cpu, seconds)


@contextlib.contextmanager
def busy_load(processes: int) -> Iterator[None]:
    """`processes` CPU-bound child processes (a pure Python spin each) for the time of the block, ended by their
    pid: a repeatable load of the machine for the loaded runs."""
    children = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(processes)]
    try:
        time.sleep(0.2)  # let them start spinning
        yield
    finally:
        for p in children:
            p.kill()
        for p in children:
            p.wait()


async def bare_deadlines(rate: float, seconds: float) -> Deadlines:
    loop = asyncio.get_running_loop()
    period, t0, late = 1 / rate, loop.time(), []
    cpu = time.process_time()
    for k in range(int(seconds * rate)):
        await asyncio.sleep(max(0.0, t0 + k * period - loop.time()))
        late.append(loop.time() - (t0 + k * period))
    cpu = time.process_time() - cpu
    return Deadlines(np.array(late), len(late), int(seconds * rate), cpu, seconds)


async def main() -> dict[str, float]:
    print("framework: one hop OutPort.write → InPort.read (flush), vs asyncio.Queue await put/get")
    ours = min([await hop() for _ in range(3)])
    ref = min([await queue() for _ in range(3)])
    row("hop (flush, in-process)", ours, ref)
    figures: dict[str, float] = {}
    fifo = RealtimeScheduling(PRIORITY)
    if refusal := fifo_refusal(PRIORITY):  # the SCHED_FIFO rows then say "not measured: refused (why)"
        figures["fifo_refused_errno"] = float(refusal)
    short = SECONDS / 6
    for rate in (40.0, 1000.0):
        seconds = SECONDS if rate < 100 else SECONDS / 3
        key = f"{rate:g}Hz"
        print(f"framework: periodic context at {rate:g} Hz for {seconds:g} s, lateness after each deadline")
        ec = await ec_deadlines(rate, seconds)
        rt = await ec_deadlines(rate, SECONDS / 3, realtime=fifo)
        threaded = await ec_deadlines(rate, short, thread=True)
        bare = await bare_deadlines(rate, seconds)
        floors = {"nanosleep": floor_nanosleep(rate, short), "timerfd": floor_timerfd(rate, short)}
        rt_floor = floor_timerfd(rate, short, realtime=fifo)
        looped = await loop_timerfd(rate, short)
        print(f"  PeriodicExecutionContext  {ec.summary()}  (timerfd waker)")
        print(f"    with priority {PRIORITY}        {_fifo_line(rt, f'SCHED_FIFO, {SECONDS / 3:g} s')}")
        print(f"    thread waker fallback   {threaded.summary()}  ({short:g} s)")
        print(f"  bare asyncio sleep loop   {bare.summary()}")
        if rate == 40.0:
            print(f"  OpenRTM-aist-Python PeriodicExecutionContext (issue 13, not run here): {OPENRTM_40HZ}")
        print(f"  what the kernel gives this machine, {short:g} s each (a thread of its own, normal priority):")
        print(f"    (a) clock_nanosleep ABS {floors['nanosleep'].summary()}")
        print(f"    (a) timerfd read        {floors['timerfd'].summary()}")
        print(f"    (a) timerfd read, FIFO  {_fifo_line(rt_floor, f'the thread at priority {PRIORITY}')}")
        print(f"    (b) loop add_reader     {looped.summary()}  (a bare loop watching a periodic timerfd)")
        for name, d in (("default", ec), (f"priority {PRIORITY}", rt)):
            if d.stages and not d.refused:
                print(f"    (c) the context's stages, {name}: " + ";  ".join(
                    f"{stage} mean {a.mean() * 1e3:.3f} p99 {np.percentile(a, 99) * 1e3:.3f} ms"
                    for stage, a in d.stages.items()))  # fmt: skip
        figures.update(_figures(f"ec_{key}", ec))
        figures.update(fifo_figures(f"ec_{key}_fifo", rt))
        figures.update(_figures(f"bare_{key}", bare))
        figures.update(_figures(f"floor_{key}", min(floors.values(), key=lambda d: float(d.lateness.mean()))))
        figures.update(_figures(f"loop_timerfd_{key}", looped))
        figures.update(fifo_figures(f"floor_{key}_fifo", rt_floor))
        if ec.stages:
            own = ec.stages["execute"] - ec.stages["read"]
            figures[f"ec_{key}_own_mean_ms"] = float(own.mean() * 1e3)
            figures[f"ec_{key}_own_p99_ms"] = float(np.percentile(own, 99) * 1e3)
    cores = os.cpu_count() or 1
    for rate in (40.0, 1000.0):
        key = f"{rate:g}Hz"
        print(f"framework: periodic context at {rate:g} Hz for {short:g} s under load ({cores} busy processes)")
        with busy_load(cores):
            loaded = await ec_deadlines(rate, short)
            loaded_rt = await ec_deadlines(rate, short, realtime=fifo)
        print(f"  PeriodicExecutionContext  {loaded.summary()}")
        print(f"    with priority {PRIORITY}        {_fifo_line(loaded_rt, 'SCHED_FIFO')}")
        if f"ec_{key}_fifo_mean_ms" in figures and not loaded_rt.refused and (
            loaded_rt.lateness.mean() < figures[f"ec_{key}_fifo_mean_ms"] * 1e-3
        ):
            print("  (earlier under the load than without it: with every CPU busy none idles, so no wake-up waits for")
            print("   an idle CPU to come back: that return from idle is the floor of the runs without the load)")
        figures.update(_figures(f"load_ec_{key}", loaded))
        figures.update(fifo_figures(f"load_ec_{key}_fifo", loaded_rt))
    return figures


def _figures(prefix: str, d: Deadlines) -> dict[str, float]:
    """mean and p99 lateness [ms], CPU [s] and CPU per second of the run [% of a core] (runs differ in length)."""
    return {
        f"{prefix}_mean_ms": float(d.lateness.mean() * 1e3),
        f"{prefix}_p99_ms": float(np.percentile(d.lateness, 99) * 1e3),
        f"{prefix}_cpu_s": d.cpu_s,
        f"{prefix}_cpu_pct": 100 * d.cpu_s / d.seconds,
    }


def run() -> dict[str, float]:
    return asyncio.run(main())
