"""Framework: one OutPort→InPort hop (flush) against a bare asyncio.Queue put/get; the periodic context's
deadlines at 40 Hz and 1 kHz against a bare asyncio sleep loop on the same absolute deadlines, in the same run:
lateness after each deadline (mean, p99, max), drift (calls made against calls due, and the trend of the
lateness over the run) and the process CPU time each used. OpenRTM-aist-Python's PeriodicExecutionContext cannot
run here: its figures on this machine kind are quoted from issue 13.

The context runs twice: with the waker it picks (a timerfd the loop reads, on Linux) and with the thread waker
(the fallback elsewhere). BENCH_EC_SECONDS sets the length of the 40 Hz runs of the context and the bare loop
(30 s by default: the drift over 30 s of issue 13); the 1 kHz runs take a third of it (30,000 deadlines is
plenty for a p99) and the thread fallback a sixth, so the deadlines take 90 s of the bench."""

from __future__ import annotations

import asyncio
import os
import time
from dataclasses import dataclass

import numpy as np

from rtcpy import DataFlowComponent, InPort, OutPort, PeriodicExecutionContext, connect
from rtcpy._core import context
from rtcpy._core.context import ContextStats
from rtcpy._core.waker import ThreadWaker
from rtcpy_idl import RTC

from ._util import row

N = 200_000
SECONDS = float(os.environ.get("BENCH_EC_SECONDS", "30"))
#: OpenRTM-aist-Python 1.2 PeriodicExecutionContext at 40 Hz over 30 s on this machine kind (issue 13): it sleeps
#: relative periods, so it drifts
OPENRTM_40HZ = "mean lateness 120–150 ms after 30 s, drifting +8 to +10 ms/s, 1189–1191 calls instead of 1200"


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


async def ec_deadlines(rate: float, seconds: float, thread: bool = False) -> Deadlines:
    """The context's deadlines with the waker it picks (timerfd on Linux), or with the thread fallback."""

    class Idle(DataFlowComponent):
        def on_execute(self, ec_id: int) -> None:
            pass

    ec = PeriodicExecutionContext("bench", rate)
    ec.stats = ContextStats(window=int(seconds * rate) + 16)  # keep every sample of the run
    c = Idle("Idle0")
    ec.add_component(c)
    await c._initialize()
    await ec.activate_component(c)
    chosen = context.make_waker
    if thread:
        context.make_waker = ThreadWaker
    try:
        cpu = time.process_time()
        await ec.start()
        await asyncio.sleep(seconds)
        await ec.stop()
        cpu = time.process_time() - cpu
    finally:
        context.make_waker = chosen
    late = np.fromiter(ec.stats._jitter, dtype=float)
    return Deadlines(late, ec.stats.cycles, int(seconds * rate), cpu, seconds)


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
    for rate in (40.0, 1000.0):
        seconds = SECONDS if rate < 100 else SECONDS / 3
        print(f"framework: periodic context at {rate:g} Hz for {seconds:g} s, lateness after each deadline")
        ec = await ec_deadlines(rate, seconds)
        threaded = await ec_deadlines(rate, SECONDS / 6, thread=True)
        bare = await bare_deadlines(rate, seconds)
        print(f"  PeriodicExecutionContext  {ec.summary()}  (timerfd waker)")
        print(f"    thread waker fallback   {threaded.summary()}  ({SECONDS / 6:g} s)")
        print(f"  bare asyncio sleep loop   {bare.summary()}")
        if rate == 40.0:
            print(f"  OpenRTM-aist-Python PeriodicExecutionContext (issue 13, not run here): {OPENRTM_40HZ}")
        key = f"{rate:g}Hz"
        figures[f"ec_{key}_mean_ms"] = float(ec.lateness.mean() * 1e3)
        figures[f"ec_{key}_p99_ms"] = float(np.percentile(ec.lateness, 99) * 1e3)
        figures[f"ec_{key}_cpu_s"] = ec.cpu_s
        figures[f"bare_{key}_mean_ms"] = float(bare.lateness.mean() * 1e3)
        figures[f"bare_{key}_p99_ms"] = float(np.percentile(bare.lateness, 99) * 1e3)
        figures[f"bare_{key}_cpu_s"] = bare.cpu_s
    return figures


def run() -> dict[str, float]:
    return asyncio.run(main())
