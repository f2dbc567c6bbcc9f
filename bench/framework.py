"""Framework: one OutPort→InPort hop (flush) against a bare asyncio.Queue put/get; the periodic context's
jitter at 40 Hz and 1 kHz against a bare asyncio sleep loop on absolute deadlines, in the same run."""

from __future__ import annotations

import asyncio

import numpy as np

from idl_types import RTC
from rtcpy import DataFlowComponent, InPort, OutPort, PeriodicExecutionContext, connect

from ._util import row

N = 200_000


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


async def ec_jitter(rate: float, seconds: float) -> np.ndarray:
    class Idle(DataFlowComponent):
        def on_execute(self, ec_id: int) -> None:
            pass

    ec = PeriodicExecutionContext("bench", rate)
    c = Idle("Idle0")
    ec.add_component(c)
    await c._initialize()
    await ec.activate_component(c)
    await ec.start()
    await asyncio.sleep(seconds)
    await ec.stop()
    return np.fromiter(ec.stats._jitter, dtype=float)


async def bare_jitter(rate: float, seconds: float) -> np.ndarray:
    loop = asyncio.get_running_loop()
    period, t0, late = 1 / rate, loop.time(), []
    for k in range(1, int(seconds * rate)):
        await asyncio.sleep(max(0.0, t0 + k * period - loop.time()))
        late.append(loop.time() - (t0 + k * period))
    return np.array(late)


def summary(a: np.ndarray) -> str:
    return f"mean {a.mean() * 1e3:6.3f}  p99 {np.percentile(a, 99) * 1e3:7.3f}  max {a.max() * 1e3:7.3f} ms"


async def main() -> None:
    print("framework: one hop OutPort.write → InPort.read (flush), vs asyncio.Queue await put/get")
    ours = min([await hop() for _ in range(3)])
    ref = min([await queue() for _ in range(3)])
    row("hop (flush, in-process)", ours, ref)
    for rate, seconds in ((40.0, 10.0), (1000.0, 5.0)):
        print(f"framework: periodic context jitter at {rate:g} Hz over {seconds:g} s (lateness after the deadline)")
        ec = await ec_jitter(rate, seconds)
        bare = await bare_jitter(rate, seconds)
        print(f"  PeriodicExecutionContext  {summary(ec)}   ({len(ec)} cycles)")
        print(f"  bare asyncio sleep loop   {summary(bare)}   (the machine's own noise)")


def run() -> None:
    asyncio.run(main())
