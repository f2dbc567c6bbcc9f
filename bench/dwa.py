"""ObstacleAvoidance: `plan_velocity` (predict_time 3 s, 20 × 20 velocity samples) on each scene class of issue
13, against a straightforward loop implementation of the same dynamic-window search in the shape of
PythonRobotics' `dwa_control` (Python loops over the samples and the trajectory steps, numpy for the obstacle
distances of one trajectory), measured in the same run; and one whole cycle of the stack on a 1081-step scan,
each function with the parameters its component has in systems/avoid.yaml (`configured`).

Scene classes (a UTM-30LX scan from the robot, one obstacle r = 0.05 m per beam, or points):
- corridor box: the default world's corridor 0.9 m before the box (the bench's scene before issue 13);
- three walls: walls close ahead (1.2 m) and on both sides (0.5 m), where nearest-first pruning cannot skip;
- narrow corridor: 1.4 m wide (under 3 body widths of 0.6 m), a box ahead;
- dense field: 1,081 random points within 2 m.
The robot drives at 0.35 m/s (the window's arcs are nearly straight); the same scenes from standstill (tight
turning circles: the window reaches v = 0) are timed too, ours only (the loop's cost does not change).

Before and after a change: with RTCPY_BENCH_BEFORE=<git revision> (e.g. main), the components of that revision
are loaded beside this tree's and each scene's plan_velocity is timed for both, interleaved round by round
(the least of 15 rounds of 20 calls each), their plans checked equal, and the ratio printed; the bench exits non-zero
when a plan differs. The revision must name a commit (never taken as an option).
"""

from __future__ import annotations

import importlib
import inspect
import io
import math
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from rtcpy import load_system
from rtcpy_components.collision_detection import limit_velocity
from rtcpy_components.obstacle_avoidance import AvoidanceParams, dynamic_window, plan_velocity
from rtcpy_components.obstacle_monitor import MonitorStateMachine
from rtcpy_components.urg_to_obstacles import scan_to_obstacles
from rtcpy_components.world import World, load_world

from ._util import best_of, row

ROOT = Path(__file__).resolve().parent.parent
#: the shipped system: every component's parameters come from it
SYSTEM = load_system(ROOT / "systems" / "avoid.yaml")
# ObstacleAvoidance's parameters as the shipped system sets them (predict_time 3 s, 20 × 20 samples)
P = AvoidanceParams.of(SYSTEM.components["ObstacleAvoidance0"].config)
LAST, DT = (0.35, 0.0), 0.025


ANGLES = (np.arange(1081) - 540) * (2 * np.pi / 1440)  # a UTM-30LX scan, 0.25° over 270°, 0 ahead


def scene() -> tuple[np.ndarray, np.ndarray]:
    """A UTM-30LX scan in the default world's corridor, 0.9 m before the box: ranges [mm] and one obstacle per
    beam (1081 obstacles, r = 0.05 m) in the robot frame."""
    world = load_world(ROOT / "configs" / "worlds" / "default.yaml")
    x, y, th = 7.1, 0.3, 0.0
    angles = th + ANGLES
    dist = world.ray_cast((x, y), angles, 100.0, 60.0)
    dist = np.where(np.isfinite(dist), dist, 60.0)
    rel = angles - th
    obstacles = np.column_stack((dist * np.cos(rel), dist * np.sin(rel), np.full(1081, 0.05)))
    return (dist * 1000).astype(np.int64), obstacles


def _scan(world: World) -> np.ndarray:
    """One obstacle (r = 0.05 m) per beam of a scan from the origin, heading +x."""
    dist = world.ray_cast((0.0, 0.0), ANGLES, 0.0, 60.0)
    dist = np.where(np.isfinite(dist), dist, 60.0)
    return np.column_stack((dist * np.cos(ANGLES), dist * np.sin(ANGLES), np.full(ANGLES.size, 0.05)))


def scenes() -> dict[str, np.ndarray]:
    """The scene classes of the module docstring, obstacles (N, 3) in the robot frame."""
    rng = np.random.default_rng(5)
    r, a = 2 * np.sqrt(rng.uniform(size=4000)), rng.uniform(-np.pi, np.pi, 4000)
    field = np.column_stack((r * np.cos(a), r * np.sin(a), np.full(4000, 0.05)))
    field = field[np.hypot(field[:, 0], field[:, 1]) > P.body_radius + 0.05 + 0.02][:1081]  # none touching
    return {
        "corridor box": scene()[1],
        "three walls": _scan(
            World(waypoints=[(1.0, 0.0)], walls=[(1.2, -5, 1.2, 5), (-5, 0.5, 1.2, 0.5), (-5, -0.5, 1.2, -0.5)])
        ),
        "narrow corridor": _scan(
            World(
                waypoints=[(1.0, 0.0)],
                walls=[(-3, 0.7, 30, 0.7), (-3, -0.7, 30, -0.7)],
                boxes=[{"center": (1.4, 0.4), "size": (0.4, 0.4)}],
            )
        ),
        "dense field": field,
    }


def reference_dwa(
    vx_cmd: float, va_cmd: float, obstacles: np.ndarray, p: AvoidanceParams, *, last: tuple[float, float], dt: float
) -> tuple[float, float]:
    """The same search, written as PythonRobotics writes dwa_control (trajectory step 0.1 s)."""
    body_radius, space, acceleration, predict_time = p.body_radius, p.space, p.acceleration, p.predict_time
    max_speed, max_turn_rate = p.max_speed, p.max_turn_rate
    speed_samples, turn_samples = p.speed_samples, p.turn_samples
    speed_weight, turn_weight, length_weight = p.speed_weight, p.turn_weight, p.length_weight
    v_lo, v_hi, w_lo, w_hi = dynamic_window(
        last,
        dt,
        acceleration=acceleration,
        turn_acceleration=p.turn_acceleration,
        max_speed=max_speed,
        max_turn_rate=max_turn_rate,
    )
    ox, oy, orad = obstacles[:, 0], obstacles[:, 1], obstacles[:, 2]
    step = 0.1
    reach = max_speed * predict_time
    best, best_score = (v_lo, 0.0), -math.inf
    for i in range(speed_samples):
        v = v_lo + (v_hi - v_lo) * i / max(1, speed_samples - 1)
        for j in range(turn_samples):
            w = w_lo + (w_hi - w_lo) * j / max(1, turn_samples - 1)
            x = y = yaw = s = 0.0
            traj = [(0.0, 0.0, 0.0)]
            t = 0.0
            while t <= predict_time:
                yaw += w * step
                x += v * math.cos(yaw) * step
                y += v * math.sin(yaw) * step
                s += v * step
                traj.append((x, y, s))
                t += step
            tr = np.array(traj)
            d = np.hypot(tr[:, 0][:, None] - ox[None, :], tr[:, 1][:, None] - oy[None, :]) - orad[None, :]
            hit = np.nonzero((d < body_radius).any(axis=1))[0]
            s_free = tr[hit[0], 2] if len(hit) else math.inf
            if v > 0 and v * v / (2 * acceleration) > s_free - space:
                continue
            score = (
                speed_weight * v / max_speed
                + turn_weight * (1 - abs(w - va_cmd) / (2 * max_turn_rate))
                + length_weight * min(s_free, reach) / reach
            )
            if score > best_score:
                best, best_score = (v, w), score
    return best


def configured(fn: Callable[..., Any], instance: str) -> dict[str, Any]:
    """`fn`'s keyword-only parameters, by name, from the configuration of `instance` in systems/avoid.yaml, so
    that the bench runs what the system runs (a copy by hand left out ObstacleMonitor's keep_clear 0.15 m); a
    parameter the configuration lacks keeps fn's default."""
    config = SYSTEM.components[instance].config
    names = [n for n, a in inspect.signature(fn).parameters.items() if a.kind is inspect.Parameter.KEYWORD_ONLY]
    return {n: getattr(config, n) for n in names if hasattr(config, n)}


def stack() -> tuple[dict[str, Any], MonitorStateMachine, dict[str, Any]]:
    """The parts of one cycle besides plan_velocity: scan_to_obstacles' keywords (Urg_to_Obstacles0's urg_res,
    anglefront, anglemin are a UTM-30LX's), ObstacleMonitor0's state machine, limit_velocity's keywords."""
    return (
        configured(scan_to_obstacles, "Urg_to_Obstacles0"),
        MonitorStateMachine(**configured(MonitorStateMachine, "ObstacleMonitor0")),
        configured(limit_velocity, "CollisionDetection0"),
    )


def ours_velocity(obstacles: np.ndarray, last: tuple[float, float]) -> tuple[float, float]:
    """ObstacleAvoidance's velocity for the bench's command (0.4, 0) with the parameters P."""
    p = plan_velocity(0.4, 0.0, obstacles, P, last=last, dt=DT)
    return p.vx, p.va


ARCHIVE_LIMIT = 20_000_000  # [bytes] the components/ of a revision, at most (bench_before)


def _components_of(revision: str, into: str) -> ModuleType:
    """obstacle_avoidance of `revision`'s components/, unpacked into the directory `into` as the package
    before_components (so that it imports its own geometry and velocity)."""
    commit = subprocess.run(  # a revision, never an option (a value like --output=PATH)
        ["git", "-C", str(ROOT), "rev-parse", "--verify", "--quiet", "--end-of-options", f"{revision}^{{commit}}"],
        capture_output=True, text=True, timeout=60,
    )
    if commit.returncode != 0:
        raise ValueError(f"RTCPY_BENCH_BEFORE={revision!r} names no commit of this repository")
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", commit.stdout.strip(), "components"],
        capture_output=True, check=True, timeout=60,
    ).stdout
    if len(archive) > ARCHIVE_LIMIT:
        raise ValueError(f"components/ of {revision} is {len(archive)} bytes, over {ARCHIVE_LIMIT}")
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    os.rename(os.path.join(into, "components"), os.path.join(into, "before_components"))
    sys.path.insert(0, into)
    try:
        return importlib.import_module("before_components.obstacle_avoidance")
    finally:
        sys.path.remove(into)


def _interleaved(fns: tuple[Callable[[], object], ...], rounds: int = 15, number: int = 20) -> list[float]:
    """The least CPU time [s] per call of each of `fns` over `rounds` rounds, the functions taking turns in each
    round (so that a busy spell of the machine weighs on all of them alike)."""
    best = [math.inf] * len(fns)
    for _ in range(rounds):
        for i, fn in enumerate(fns):
            t = time.thread_time()
            for _ in range(number):
                fn()
            best[i] = min(best[i], (time.thread_time() - t) / number)
    return best


def bench_before(revision: str) -> bool:
    """plan_velocity of `revision` against this tree's on each scene class, moving and from standstill: the
    same plan, and the times side by side (module docstring). False when some plan differs."""
    differ = False
    into = tempfile.mkdtemp(prefix="rtcpy-bench-before-")
    try:
        before = _components_of(revision, into)
        p_before = before.AvoidanceParams(**{f: getattr(P, f) for f in P.__dataclass_fields__})
        print(f"dwa: plan_velocity of {revision} and of this tree, interleaved, least of 15 rounds")
        for name, obstacles in scenes().items():
            for last, how in ((LAST, "moving"), ((0.0, 0.0), "standstill")):
                old = before.plan_velocity(0.4, 0.0, obstacles, p_before, last=last, dt=DT)
                new = plan_velocity(0.4, 0.0, obstacles, P, last=last, dt=DT)
                same = (old.vx, old.va, old.kind, old.heading) == (new.vx, new.va, new.kind, new.heading)
                differ |= not same
                t_old, t_new = _interleaved(
                    (
                        lambda o=obstacles, w=last: before.plan_velocity(0.4, 0.0, o, p_before, last=w, dt=DT),
                        lambda o=obstacles, w=last: plan_velocity(0.4, 0.0, o, P, last=w, dt=DT),
                    )
                )
                print(
                    f"  {name + ', ' + how:<34} before {t_old * 1e3:6.3f} ms   now {t_new * 1e3:6.3f} ms   "
                    f"×{t_old / t_new:5.2f}   {'same plan' if same else f'PLANS DIFFER: {old} / {new}'}"
                )
    finally:
        shutil.rmtree(into)  # (made above)
        for module in [m for m in sys.modules if m.split(".")[0] == "before_components"]:
            del sys.modules[module]
    return not differ


def run() -> dict[str, float]:
    if os.environ.get("RTCPY_BENCH_BEFORE"):
        if not bench_before(os.environ["RTCPY_BENCH_BEFORE"]):
            raise SystemExit("dwa: PLANS DIFFER from RTCPY_BENCH_BEFORE's (above)")
        print()
    figures: dict[str, float] = {}
    print("dwa: plan_velocity (400 samples, 3 s horizon) vs the loop DWA, CPU time, per scene class")
    ours_all, ratios = [], []
    for name, obstacles in scenes().items():
        ours = ours_velocity(obstacles, LAST)
        ref = reference_dwa(0.4, 0.0, obstacles, P, last=LAST, dt=DT)
        t_ours = best_of(lambda o=obstacles: ours_velocity(o, LAST), 7, 20)
        t_ref = best_of(lambda o=obstacles: reference_dwa(0.4, 0.0, o, P, last=LAST, dt=DT), 3, 1)
        t_still = best_of(lambda o=obstacles: ours_velocity(o, (0.0, 0.0)), 7, 20)
        row(f"{name} ({len(obstacles)} obstacles)", t_ours, t_ref, "ms", 1e3)
        print(
            f"  {'':<46} chosen ours {np.round(ours, 3)} loop {np.round(ref, 3)}; from standstill ours "
            f"{t_still * 1e3:.3f} ms"
        )
        ours_all.append(t_ours)
        ratios.append(t_ref / t_ours)
        figures[f"dwa_{name}_ms"] = t_ours * 1e3
        figures[f"dwa_{name}_standstill_ms"] = t_still * 1e3
    figures["dwa_worst_ms"] = max(ours_all) * 1e3
    figures["dwa_least_ratio"] = min(ratios)
    ranges, _ = scene()
    kw, monitor, cd = stack()
    circles = scan_to_obstacles(ranges, **kw)
    parts = {
        "scan_to_obstacles (1081 steps)": lambda: scan_to_obstacles(ranges, **kw),
        "monitor step": lambda: monitor.step(1.0, (0.4, 0.0), circles, 1.0, 1.0),
        "limit_velocity": lambda: limit_velocity(0.4, 0.0, circles, **cd),
        f"plan_velocity ({len(circles)} circles)": lambda: ours_velocity(circles, LAST),
    }
    print(f"dwa: one cycle of the stack on a 1081-step scan ({len(circles)} obstacle circles)")
    total = 0.0
    for name, fn in parts.items():
        t = best_of(fn, repeat=5, number=50)
        total += t
        print(f"  {name:<46} {t * 1e3:8.3f} ms")
    print(f"  {'whole cycle (both branches, worst case)':<46} {total * 1e3:8.3f} ms   (target < 5 ms)")
    return figures
