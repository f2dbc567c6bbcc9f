"""The whole system: a real-time run of the default world (process CPU time per simulated second, context
statistics) and the virtual-clock speed-up, both from real `rtcpy run` processes; and the simulator's ray
casting (one UTM-30LX scan, 1081 beams) in forests of 1, 100 and 10,000 posts, against all pairs."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from components.world import World

from ._util import best_of, row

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


def _all_pairs(w: World, origin: tuple[float, float], angles: np.ndarray, max_range: float) -> np.ndarray:
    """The reference: every beam against every segment and circle at once (the simulator before the index)."""
    ox, oy = origin
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    best = np.full(len(angles), np.inf)
    c = w.circles_at(0.0)
    fx, fy = (ox - c[:, 0])[None], (oy - c[:, 1])[None]
    b = fx * dx + fy * dy
    disc = b * b - (fx * fx + fy * fy - c[:, 2][None] ** 2)
    sq = np.sqrt(np.maximum(disc, 0))
    dist = np.where(-b - sq > 1e-9, -b - sq, -b + sq)
    best = np.minimum(best, np.where((disc >= 0) & (dist > 1e-9), dist, np.inf).min(axis=1))
    return np.where(best <= max_range, best, np.inf)


def ray_casting() -> None:
    print("system: one UTM-30LX scan (1081 beams, 60 m) in a 100 m × 100 m forest of 0.15 m posts")
    angles = (np.arange(1081) - 540) * (2 * np.pi / 1440)
    rng = np.random.default_rng(1)
    for n in (1, 100, 10_000):
        pts = rng.uniform(-50, 50, (4 * n, 2))
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > 1.0][:n]
        w = World(waypoints=[(1.0, 0.0)], circles=[{"center": tuple(p), "radius": 0.15} for p in pts])
        ours = best_of(lambda w=w: w.ray_cast((0.0, 0.0), angles, 0.0, 60.0), repeat=5)
        ref = best_of(lambda w=w: _all_pairs(w, (0.0, 0.0), angles, 60.0), repeat=3 if n > 1000 else 5)
        tests = w.scan_cost((0.0, 0.0), angles, 0.0, 60.0)
        row(f"ray_cast, {n} posts ({tests} beam tests)", ours, ref, "ms", 1e3)


def run() -> None:
    ray_casting()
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
