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

Beside the default context, its opt-in wake-up options (`WakePrecision`), quiet and under the load: the PM QoS
request `cpu_dma_latency: 0` (no CPU of the machine halts while it is held: this machine's floor is a halted
vCPU's return) and the busy wait `spin_us` before each deadline for a few margins; each with the process's CPU
and the machine's (/proc/stat's busy share of every CPU, and the share of their time idle in cpuidle's POLL state,
which a VM's host sees as a busy vCPU). The thread waker fallback runs with its timer slack at 1 ns (its futex
wait is slack-affected; a timerfd is not) and at the default 50 µs.

The context runs with the waker it picks (a timerfd the loop reads, on Linux) and with the thread waker
(the fallback elsewhere). BENCH_EC_SECONDS sets the length of the 40 Hz runs of the context and the bare loop
(30 s by default: the drift over 30 s of issue 13); the 1 kHz runs take a third of it (30,000 deadlines is
plenty for a p99), the SCHED_FIFO context a third, the floors, the thread fallback, the wake-up options and each
loaded run a sixth, so the deadlines take about 5 minutes of the bench. SCHED_FIFO with the shorter busy wait
runs too: on a shared machine the wake-up waits first for a CPU (the fair scheduler), which only SCHED_FIFO
removes, then for the last microseconds, which only the busy wait removes."""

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
from rtcpy._core.waker import RealtimeScheduling, ThreadWaker, TimerfdWaker, WakePrecision
from rtcpy_idl import RTC

from ._util import row

N = 200_000
SECONDS = float(os.environ.get("BENCH_EC_SECONDS", "30"))
#: OpenRTM-aist-Python 1.2 PeriodicExecutionContext at 40 Hz over 30 s on this machine kind (issue 13): it sleeps
#: relative periods, so it drifts
OPENRTM_40HZ = "mean lateness 120–150 ms after 30 s, drifting +8 to +10 ms/s, 1189–1191 calls instead of 1200"
PRIORITY = 50  # the SCHED_FIFO priority of the option's runs (OpenRTM's RTPreemptEC example uses 50)
SPINS_US = (100, 500)  # [µs] the busy-wait margins measured (500: half the 1 kHz period, the cap there)
LATENCY = WakePrecision(cpu_dma_latency=0)  # the PM QoS run: no CPU halts (cyclictest's default)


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


@dataclass(frozen=True)
class MachineCpu:
    """The machine's CPU time so far, summed over its CPUs: busy and all [jiffies] (/proc/stat), and idle in
    cpuidle's POLL state and in the others [µs] (/sys/devices/system/cpu/cpu*/cpuidle/state*/time). An idle
    CPU that polls counts as idle in /proc/stat, yet on a VM its vCPU never halts: the host sees it busy."""

    busy: int = 0
    total: int = 0
    poll_us: int = 0
    halted_us: int = 0

    @staticmethod
    def now() -> MachineCpu:
        busy = total = poll = halted = 0
        with contextlib.suppress(OSError), open("/proc/stat") as f:
            for line in f.read(1 << 20).splitlines():
                if line.startswith("cpu") and not line.startswith("cpu "):
                    v = [int(x) for x in line.split()[1:9]]
                    busy, total = busy + sum(v) - v[3] - v[4], total + sum(v)  # idle and iowait are not busy
        root = "/sys/devices/system/cpu"
        with contextlib.suppress(OSError):
            for cpu in (e for e in os.listdir(root) if e.startswith("cpu") and e[3:].isdecimal()):
                idle = f"{root}/{cpu}/cpuidle"
                for state in os.listdir(idle) if os.path.isdir(idle) else ():
                    with open(f"{idle}/{state}/name") as n, open(f"{idle}/{state}/time") as t:
                        if n.read(64).strip() == "POLL":
                            poll += int(t.read(32))
                        else:
                            halted += int(t.read(32))
        return MachineCpu(busy, total, poll, halted)

    def since(self, before: MachineCpu, seconds: float) -> dict[str, float]:
        """busy_pct: the busy share of every CPU's time (/proc/stat) [%]; poll_pct, halted_pct: the share of
        every CPU's time idle polling, idle halted [%] (cpuidle)."""
        cpus = os.cpu_count() or 1
        wall_us = max(seconds, 1e-9) * 1e6 * cpus
        return {
            "busy_pct": 100 * (self.busy - before.busy) / max(1, self.total - before.total),
            "poll_pct": 100 * (self.poll_us - before.poll_us) / wall_us,
            "halted_pct": 100 * (self.halted_us - before.halted_us) / wall_us,
        }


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
    machine: dict[str, float] = field(default_factory=dict)  # `MachineCpu.since` over the run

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
            + (f";  machine busy {self.machine['busy_pct']:4.1f} %, idle polling {self.machine['poll_pct']:4.1f} %, "
               f"halted {self.machine['halted_pct']:4.1f} % of its CPUs" if self.machine else "")
        )  # fmt: skip


class _SlackThreadWaker(ThreadWaker):
    """The thread fallback with its thread's timer slack left as inherited (50 µs): the run before the 1 ns."""

    timer_slack_ns = None


async def ec_deadlines(
    rate: float,
    seconds: float,
    thread: bool | type[ThreadWaker] = False,
    realtime: RealtimeScheduling | None = None,
    precision: WakePrecision | None = None,
) -> Deadlines:
    """The context's deadlines with the waker it picks (timerfd on Linux), or with the thread fallback (`thread`
    True, or the ThreadWaker class to use), with the opt-in real-time scheduling and wake-up options if given.
    With the timerfd, each cycle's stages are stamped (`stages`): `read` when the loop read the expiry,
    `locked` when the cycle held its lock (the lateness the context records), `execute` when on_execute was
    entered (none with `spin_us`: the expiry is read before the deadline)."""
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

    ec = PeriodicExecutionContext("bench", rate, realtime=realtime, precision=precision)
    ec.stats = ContextStats(window=int(seconds * rate) + 16)  # keep every sample of the run
    c = Idle("Idle0")
    ec.add_component(c)
    await c._initialize()
    await ec.activate_component(c)
    chosen = context.make_waker

    def spy(loop: asyncio.AbstractEventLoop, name: str = "waker") -> waker_mod.Waker:
        kind = thread if isinstance(thread, type) else ThreadWaker
        made.append(w := (kind(loop, name) if thread else chosen(loop, name)))
        return w

    context.make_waker = spy
    try:
        cpu, machine = time.process_time(), MachineCpu.now()
        await ec.start()
        await asyncio.sleep(seconds)
        await ec.stop()
        cpu, machine_use = time.process_time() - cpu, MachineCpu.now().since(machine, seconds)
    finally:
        context.make_waker = chosen
    for w in ec.realtime_warnings + ec.precision_warnings:
        print(f"    ({w})")
    late = np.fromiter(ec.stats._jitter, dtype=float)
    stages = {"read": np.array(read), "locked": np.array(locked), "execute": np.array(execute)} if read else {}
    refused = ec.realtime_warnings + ec.precision_warnings
    return Deadlines(late, ec.stats.cycles, int(seconds * rate), cpu, seconds, stages, refused, machine_use)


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


def floor_timerfd(
    rate: float, seconds: float, realtime: RealtimeScheduling | None = None, latency: bool = False
) -> Deadlines:
    """(a) A thread blocked in read(2) on a periodic timerfd; an expiry read late counts all it covers. With
    `realtime`, the thread runs under it (the floor of the option's runs); with `latency`, while the PM QoS
    request `cpu_dma_latency: 0` is held; where either is refused, `refused` says why and nothing is measured."""
    n = int(seconds * rate)
    refused: list[str] = []
    fd = None
    if latency:
        fd, refused = LATENCY.hold_latency("bench floor")
        if fd is None:
            print(f"    ({refused[0]})")
            return Deadlines(np.array([]), 0, n, 0.0, seconds, refused=refused)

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

    try:
        machine = MachineCpu.now()
        d = _in_thread(run, rate, seconds)
        d.machine = MachineCpu.now().since(machine, seconds)
    finally:
        if fd is not None:
            os.close(fd)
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
    """A run of the option's figures, none where the system refused it (SCHED_FIFO, the PM QoS request): it ran
    without, and its figures would be the default run's again under the option's name."""
    return {} if d.refused or not len(d.lateness) else _figures(prefix, d)


def _fifo_line(d: Deadlines, note: str) -> str:
    return f"not measured: refused ({d.refused[0]})" if d.refused else f"{d.summary()}  ({note})"


_option_line = _fifo_line  # the PM QoS runs: not measured where the request was refused, as SCHED_FIFO's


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
        slack50 = await ec_deadlines(rate, short, thread=_SlackThreadWaker)
        dma = await ec_deadlines(rate, short, precision=LATENCY)
        spins = {us: await ec_deadlines(rate, short, precision=WakePrecision(spin_us=us)) for us in SPINS_US}
        both = await ec_deadlines(rate, short, realtime=fifo, precision=WakePrecision(spin_us=SPINS_US[0]))
        bare = await bare_deadlines(rate, seconds)
        floors = {"nanosleep": floor_nanosleep(rate, short), "timerfd": floor_timerfd(rate, short)}
        rt_floor = floor_timerfd(rate, short, realtime=fifo)
        dma_floor = floor_timerfd(rate, short, latency=True)
        looped = await loop_timerfd(rate, short)
        print(f"  PeriodicExecutionContext  {ec.summary()}  (timerfd waker)")
        print(f"    with priority {PRIORITY}        {_fifo_line(rt, f'SCHED_FIFO, {SECONDS / 3:g} s')}")
        print(f"    cpu_dma_latency 0       {_option_line(dma, f'PM QoS held, {short:g} s')}")
        for us, d in spins.items():
            print(f"    spin_us {us:<4}            {d.summary()}  (the last {us} µs busy, {short:g} s)")
        both_note = f"SCHED_FIFO and the busy wait, {short:g} s"
        print(f"    priority {PRIORITY} + spin {SPINS_US[0]} {_fifo_line(both, both_note)}")
        print(f"    thread waker fallback   {threaded.summary()}  (its timer slack 1 ns, {short:g} s)")
        print(f"      its slack left 50 µs  {slack50.summary()}")
        print(f"  bare asyncio sleep loop   {bare.summary()}")
        if rate == 40.0:
            print(f"  OpenRTM-aist-Python PeriodicExecutionContext (issue 13, not run here): {OPENRTM_40HZ}")
        print(f"  what the kernel gives this machine, {short:g} s each (a thread of its own, normal priority):")
        print(f"    (a) clock_nanosleep ABS {floors['nanosleep'].summary()}")
        print(f"    (a) timerfd read        {floors['timerfd'].summary()}")
        print(f"    (a) timerfd read, FIFO  {_fifo_line(rt_floor, f'the thread at priority {PRIORITY}')}")
        print(f"    (a) timerfd read, QoS 0 {_option_line(dma_floor, 'cpu_dma_latency 0 held')}")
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
        figures.update(fifo_figures(f"ec_{key}_dma", dma))
        figures.update(fifo_figures(f"floor_{key}_dma", dma_floor))
        for us, d in spins.items():
            figures.update(_figures(f"ec_{key}_spin{us}", d))
        figures.update(fifo_figures(f"ec_{key}_fifo_spin{SPINS_US[0]}", both))
        figures.update(_figures(f"thread_{key}", threaded))
        figures.update(_figures(f"thread_{key}_slack50", slack50))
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
            loaded_dma = await ec_deadlines(rate, short, precision=LATENCY)
            loaded_spin = await ec_deadlines(rate, short, precision=WakePrecision(spin_us=SPINS_US[-1]))
            loaded_both = await ec_deadlines(rate, short, realtime=fifo, precision=WakePrecision(spin_us=SPINS_US[0]))
        print(f"  PeriodicExecutionContext  {loaded.summary()}")
        print(f"    with priority {PRIORITY}        {_fifo_line(loaded_rt, 'SCHED_FIFO')}")
        print(f"    cpu_dma_latency 0       {_option_line(loaded_dma, 'PM QoS held')}")
        print(f"    spin_us {SPINS_US[-1]:<4}            {loaded_spin.summary()}")
        print(f"    priority {PRIORITY} + spin {SPINS_US[0]} {_fifo_line(loaded_both, 'SCHED_FIFO and the busy wait')}")
        if f"ec_{key}_fifo_mean_ms" in figures and not loaded_rt.refused and (
            loaded_rt.lateness.mean() < figures[f"ec_{key}_fifo_mean_ms"] * 1e-3
        ):
            print("  (earlier under the load than without it: with every CPU busy none idles, so no wake-up waits for")
            print("   an idle CPU to come back: that return from idle is the floor of the runs without the load)")
        figures.update(_figures(f"load_ec_{key}", loaded))
        figures.update(fifo_figures(f"load_ec_{key}_fifo", loaded_rt))
        figures.update(fifo_figures(f"load_ec_{key}_dma", loaded_dma))
        figures.update(_figures(f"load_ec_{key}_spin{SPINS_US[-1]}", loaded_spin))
        figures.update(fifo_figures(f"load_ec_{key}_fifo_spin{SPINS_US[0]}", loaded_both))
    return figures


def _figures(prefix: str, d: Deadlines) -> dict[str, float]:
    """mean and p99 lateness [ms], CPU [s] and CPU per second of the run [% of a core] (runs differ in length),
    and the machine's busy, idle polling and idle halted shares of its CPUs' time [%] where measured."""
    return {
        f"{prefix}_mean_ms": float(d.lateness.mean() * 1e3),
        f"{prefix}_p99_ms": float(np.percentile(d.lateness, 99) * 1e3),
        f"{prefix}_cpu_s": d.cpu_s,
        f"{prefix}_cpu_pct": 100 * d.cpu_s / d.seconds,
        **{f"{prefix}_machine_{k}": v for k, v in d.machine.items()},
    }


def run() -> dict[str, float]:
    return asyncio.run(main())
