"""Legacy components: a native component's lateness at 40 Hz beside an OpenRTM-aist-Python file whose onExecute
sleeps 100 ms, against the same without it, and against that sleep done on the event loop (what a shim that
ran legacy callbacks on the loop would give), in the same run, on the real clock.

Lateness of a cycle: how long after its deadline the native component's on_execute started. A marker component
first in the context notes when each cycle starts; the deadlines are the grid t_0 + j/rate (absolute, as the
context's) those starts lie on, and the native component comes last in the context, after the legacy (or
sleeping) one. Deadlines that passed without a cycle (the context skips to the next one ahead after an
overrun) are counted as missed.
"""

from __future__ import annotations

import asyncio
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from rtcpy import DataFlowComponent, load_system

RATE = 40.0
SECONDS = 5.0

SLEEPER = '''
import time
import RTC
import OpenRTM_aist

sleeper_spec = ["implementation_id", "Sleeper", "type_name", "Sleeper", "description", "sleeps",
                "version", "1.0.0", "vendor", "bench", "category", "bench", "activity_type", "STATIC",
                "max_instance", "1", "language", "Python", "lang_type", "SCRIPT", ""]


class Sleeper(OpenRTM_aist.DataFlowComponentBase):
    def __init__(self, manager):
        OpenRTM_aist.DataFlowComponentBase.__init__(self, manager)

    def onExecute(self, ec_id):
        time.sleep(0.1)
        return RTC.RTC_OK


def SleeperInit(manager):
    manager.registerFactory(OpenRTM_aist.Properties(defaults_str=sleeper_spec), Sleeper, OpenRTM_aist.Delete)
'''


class Probe(DataFlowComponent):
    """Notes when each of its cycles starts (perf_counter): the marker (first) and the native component (last)."""

    def on_initialize(self) -> None:
        self.starts: list[float] = []

    def on_execute(self, ec_id: int) -> None:
        self.starts.append(time.perf_counter())


class LoopSleeper(DataFlowComponent):
    """The reference: the same 100 ms sleep, on the event loop."""

    def on_execute(self, ec_id: int) -> None:
        time.sleep(0.1)


def _system(directory: Path, first: str | None) -> Path:
    components = "  Marker0: {type: 'bench.legacy:Probe'}\n"
    components += f"  First0: {{type: '{first}'}}\n" if first else ""
    f = directory / f"bench_{'none' if first is None else first.split(':')[0]}.yaml"
    f.write_text(
        f"name: bench_legacy\ncontexts:\n  main: {{type: periodic, rate: {RATE}}}\ncomponents:\n{components}"
        "  Probe0: {type: 'bench.legacy:Probe'}\n"
    )
    return f


async def _measure(system_file: Path) -> tuple[np.ndarray, Any]:
    system = load_system(system_file)
    await system.start()
    await asyncio.sleep(SECONDS)
    await system.stop()
    marks = np.array(system.components["Marker0"].starts)
    starts = np.array(system.components["Probe0"].starts)[: len(marks)]
    marks = marks[: len(starts)]
    period = 1.0 / RATE
    phase = np.mod(marks - marks[0] + period / 2, period) - period / 2  # cycle starts: close to grid points
    t0 = marks[0] + phase.min()
    j = np.round((marks - t0) / period - 0.25)  # the grid point each cycle started after
    late = starts - (t0 + j * period)
    missed = int(j[-1] + 1 - len(j))
    return late, (missed, system.components.get("First0"))


def _row(name: str, late: np.ndarray, missed: int, extra: str = "") -> None:
    print(
        f"  {name:<44} p99 {np.percentile(late, 99) * 1e3:7.3f} ms  max {late.max() * 1e3:7.3f} ms  "
        f"{len(late)} cycles, {missed} deadlines missed{extra}"
    )


async def main() -> None:
    print(f"legacy: a native component's lateness at {RATE:g} Hz over {SECONDS:g} s, same context, real clock")
    with tempfile.TemporaryDirectory() as d:
        directory = Path(d)
        (directory / "Sleeper.py").write_text(SLEEPER)
        alone, (m0, _) = await _measure(_system(directory, None))
        beside, (m1, sleeper) = await _measure(_system(directory, f"openrtm:{directory / 'Sleeper.py'}"))
        on_loop, (m2, _) = await _measure(_system(directory, "bench.legacy:LoopSleeper"))
    _row("native alone", alone, m0)
    _row("beside a legacy onExecute sleeping 100 ms", beside, m1,
         f"; the legacy one ran {sleeper.legacy_cycles} cycles, skipped {sleeper.skipped_cycles}")  # fmt: skip
    _row("reference: the same sleep on the event loop", on_loop, m2)


def run() -> None:
    asyncio.run(main())
