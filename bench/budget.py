"""Issue 9: the worst cycle of ObstacleAvoidance with in-range parameters, bounded (WORK_BUDGET, obstacles merged
into conservative circles) against unbounded (the same code with the budget lifted), measured side by side in
the same run.

1. `plan_velocity` at the issue's settings (24 × 24 samples, predict_time 30 s, circles of 1 mm: one per scan
   point) on scenes where every stage of the search runs (a wall all round the view close enough that no pair
   is open, random fields of up to 10,000 circles): the pairs handed to the geometry (counted, as the test does)
   and the CPU time; the worst of each, and the ratio.
2. The whole system on the virtual clock, to the goal, with the issue's settings (Urg_to_Obstacles
   obstacle_max_radius 0.001, max_dist 100; ObstacleAvoidance 24 × 24, predict_time 30): each cycle's wall
   execution time from the run's report (p99 and max of the context, 25 ms period). On this shared machine the
   system's max is mostly other processes' turns; the planner's figures in 1 are the ones to compare.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

import rtcpy_components.obstacle_avoidance as oa
from rtcpy import load_system

from ._util import best_of

ROOT = Path(__file__).resolve().parent.parent
# the shipped system's ObstacleAvoidance0 at the issue's settings
P = dataclasses.replace(
    oa.AvoidanceParams.of(load_system(ROOT / "systems" / "avoid.yaml").components["ObstacleAvoidance0"].config),
    predict_time=30.0,
    speed_samples=24,
    turn_samples=24,
)
UNBOUNDED = 10**15
ISSUE_SETTINGS = (
    "Urg_to_Obstacles0.obstacle_max_radius=0.001",
    "Urg_to_Obstacles0.max_dist=100",
    "ObstacleAvoidance0.speed_samples=24",
    "ObstacleAvoidance0.turn_samples=24",
    "ObstacleAvoidance0.predict_time=30",
)


def _ring(n: int, radius: float) -> np.ndarray:
    a = np.linspace(-0.75 * math.pi, 0.75 * math.pi, n)
    return np.column_stack((radius * np.cos(a), radius * np.sin(a), np.full(n, 0.001)))


def _field(seed: int, n: int, near: float, far: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a, d = rng.uniform(-math.pi, math.pi, n), rng.uniform(near, far, n)
    return np.column_stack((d * np.cos(a), d * np.sin(a), np.full(n, 0.001)))


SCENES = {
    "wall all round at 0.45 m (1081)": _ring(1081, 0.45),
    "wall all round at 0.6 m (1081)": _ring(1081, 0.6),
    "field 0.46-1.5 m (1081)": _field(1, 1081, 0.46, 1.5),
    "field 0.46-1.5 m (10000)": _field(1, 10_000, 0.46, 1.5),
    "field 0.5-12 m (10000)": _field(2, 10_000, 0.5, 12),
}


def _pairs(obstacles: np.ndarray, last: tuple[float, float]) -> int:
    """The (arc or heading, obstacle) pairs one call hands the geometry."""
    count = [0]
    real = oa.free_arc_length, oa.free_arc_lengths, oa.free_ray_lengths

    def arc(vx, va, obs, *a, **k):  # type: ignore[no-untyped-def]
        count[0] += len(obs)
        return real[0](vx, va, obs, *a, **k)

    def arcs(vx, va, obs, *a, **k):  # type: ignore[no-untyped-def]
        count[0] += np.atleast_1d(vx).size * len(obs)
        return real[1](vx, va, obs, *a, **k)

    def rays(h, obs, *a, **k):  # type: ignore[no-untyped-def]
        count[0] += np.atleast_1d(h).size * len(obs)
        return real[2](h, obs, *a, **k)

    oa.free_arc_length, oa.free_arc_lengths, oa.free_ray_lengths = arc, arcs, rays  # type: ignore[assignment]
    try:
        oa.plan_velocity(0.4, 0.0, obstacles, P, last=last, dt=0.025)
    finally:
        oa.free_arc_length, oa.free_arc_lengths, oa.free_ray_lengths = real  # type: ignore[assignment]
    return count[0]


def _planner(budget: int) -> tuple[int, float]:
    """(most pairs, worst CPU time [s]) over the scenes and two window origins, with WORK_BUDGET = budget."""
    kept = oa.WORK_BUDGET
    oa.WORK_BUDGET = budget
    try:
        most, worst = 0, 0.0
        for obstacles in SCENES.values():
            for last in ((0.35, 0.0), (0.0, 0.0)):
                most = max(most, _pairs(obstacles, last))
                call = lambda o=obstacles, la=last: oa.plan_velocity(0.4, 0.0, o, P, last=la, dt=0.025)
                worst = max(worst, best_of(call, 5, 3))
        return most, worst
    finally:
        oa.WORK_BUDGET = kept


def _system(budget: int) -> dict[str, float]:
    """The context's exec_time_s of one virtual-clock run of systems/avoid.yaml with the issue's settings."""
    with tempfile.TemporaryDirectory() as d:
        args = [
            "run",
            str(ROOT / "systems" / "avoid.yaml"),
            "--clock",
            "virtual",
            "--until",
            "goal",
            "--duration",
            "60",
            "--headless",
            "--report",
            f"{d}/r",
            "--set",
            f"Simulator0.urg_device=mem:b{budget}",
            "--set",
            f"LRFCapture_URG0.device_port=mem:b{budget}",
        ]
        for s in ISSUE_SETTINGS:
            args += ["--set", s]
        code = (
            "import sys, rtcpy_components.obstacle_avoidance as oa; "
            f"oa.WORK_BUDGET = {budget}; from rtcpy.cli import main; sys.exit(main({args!r}))"
        )
        env = dict(os.environ, RTCPY_CONTROL_DIR=f"{d}/ctl")
        subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, timeout=600, check=False)
        report = json.loads(Path(f"{d}/r/report.json").read_text())
        stats = report["contexts"]["main"]
        return {**stats["exec_time_s"], "overruns": stats["overruns"], "collisions": report["collisions"]}


def run() -> dict[str, float]:
    print("budget: ObstacleAvoidance's worst call at 24 x 24 samples, predict_time 30 s, 1 mm circles")
    b_pairs, b_time = _planner(oa.WORK_BUDGET)
    u_pairs, u_time = _planner(UNBOUNDED)
    print(
        f"  most pairs per call     bounded {b_pairs:>12,d}   unbounded {u_pairs:>12,d}   ratio {b_pairs / u_pairs:.2f}"
    )
    print(
        f"  worst call CPU          bounded {b_time * 1e3:9.2f} ms   unbounded {u_time * 1e3:9.2f} ms   "
        f"ratio {b_time / u_time:.2f}"
    )
    b, u = _system(oa.WORK_BUDGET), _system(UNBOUNDED)
    for key in ("p99", "max"):
        print(
            f"  system cycle {key:<4} [ms]   bounded {b[key] * 1e3:9.2f}      unbounded {u[key] * 1e3:9.2f}      "
            f"ratio {b[key] / u[key]:.2f}   (period 25 ms)"
        )
    print(
        f"  overruns                bounded {b['overruns']:>9.0f}      unbounded {u['overruns']:>9.0f}; "
        f"collisions {b['collisions']:.0f} / {u['collisions']:.0f}"
    )
    return {
        "budget_pairs": float(b_pairs),
        "budget_worst_call_ms": b_time * 1e3,
        "budget_system_max_ms": b["max"] * 1e3,
    }


if __name__ == "__main__":
    run()
