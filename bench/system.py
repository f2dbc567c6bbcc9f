"""The whole system: a real-time run of the default world (process CPU time per simulated second, context
statistics) and the virtual-clock speed-up, both from real `rtcpy run` processes."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SECONDS = float(os.environ.get("BENCH_SYSTEM_SECONDS", "20"))


def _run(*args: str) -> tuple[dict, float]:
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, RTCPY_CONTROL_DIR=str(Path(d) / "ctl"))
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(
            [
                sys.executable,
                "-m",
                "rtcpy",
                "run",
                str(ROOT / "systems" / "avoid.yaml"),
                "--headless",
                "--report",
                str(Path(d) / "out"),
                "--set",
                f"Simulator0.urg_device={d}/urg",
                "--set",
                f"LRFCapture_URG0.device_port={d}/urg",
                *args,
            ],
            check=True,
            env=env,
            capture_output=True,
        )
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        return json.loads((Path(d) / "out" / "report.json").read_text()), cpu


def run() -> None:
    print(f"system: real-time run of systems/avoid.yaml for {SECONDS:g} s (UTM-30LX over a pty, 40 Hz)")
    report, cpu = _run("--duration", str(SECONDS))
    sim = report["sim_time_s"]
    st = report["contexts"]["main"]
    print(
        f"  process CPU {cpu:.2f} s for {sim:.1f} s simulated = {100 * cpu / sim:.1f} % of one core "
        f"(including start-up imports; target < 20 %)"
    )
    ex, ji = st["exec_time_s"], st["jitter_s"]
    print(
        f"  context: {st['cycles']} cycles, {st['overruns']} overruns; exec mean {ex['mean'] * 1e3:.3f} "
        f"p99 {ex['p99'] * 1e3:.3f} max {ex['max'] * 1e3:.3f} ms; jitter mean {ji['mean'] * 1e3:.3f} "
        f"p99 {ji['p99'] * 1e3:.3f} max {ji['max'] * 1e3:.3f} ms"
    )
    print("system: the default world to the goal on the virtual clock")
    report, cpu = _run("--clock", "virtual", "--until", "goal", "--duration", "300")
    speed = report["sim_time_s"] / report["wall_time_s"]
    print(
        f"  {report['sim_time_s']:.1f} s simulated in {report['wall_time_s']:.2f} s wall: {speed:.1f}× real time "
        f"(target ≥ 10×); reached_goal={report['reached_goal']} collisions={report['collisions']}"
    )
