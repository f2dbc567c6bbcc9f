"""ObstacleAvoidance: `choose_velocity` on a blocked scene with 1081 obstacles (predict_time 3 s, 400 velocity
samples) against a straightforward loop implementation of the same dynamic-window search in the shape of
PythonRobotics' `dwa_control` (Python loops over the samples and the trajectory steps, numpy for the obstacle
distances of one trajectory); and one whole cycle of the stack on a 1081-step scan."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from components.collision_detection import limit_velocity
from components.obstacle_avoidance import choose_velocity, dynamic_window
from components.obstacle_monitor import MonitorStateMachine
from components.urg_to_obstacles import scan_to_obstacles
from components.world import load_world

from ._util import best_of, row

ROOT = Path(__file__).resolve().parent.parent
P = dict(
    body_radius=0.3,
    speed_weight=0.3,
    turn_weight=0.3,
    length_weight=0.3,
    interval_length=0.3,
    space=0.15,
    acceleration=0.5,
    max_speed=0.4,
    max_turn_rate=1.0,
    turn_acceleration=3.0,
    predict_time=3.0,
    speed_samples=20,
    turn_samples=20,
)
LAST, DT = (0.35, 0.0), 0.025


def scene() -> tuple[np.ndarray, np.ndarray]:
    """A UTM-30LX scan in the default world's corridor, 0.9 m before the box: ranges [mm] and one obstacle per
    beam (1081 obstacles, r = 0.05 m) in the robot frame."""
    world = load_world(ROOT / "configs" / "worlds" / "default.yaml")
    x, y, th = 7.1, 0.3, 0.0
    angles = th + (np.arange(1081) - 540) * (2 * np.pi / 1440)
    dist = world.ray_cast((x, y), angles, 100.0, 60.0)
    dist = np.where(np.isfinite(dist), dist, 60.0)
    rel = angles - th
    obstacles = np.column_stack((dist * np.cos(rel), dist * np.sin(rel), np.full(1081, 0.05)))
    return (dist * 1000).astype(np.int64), obstacles


def reference_dwa(
    vx_cmd: float,
    va_cmd: float,
    obstacles: np.ndarray,
    *,
    last: tuple[float, float],
    dt: float,
    body_radius: float,
    speed_weight: float,
    turn_weight: float,
    length_weight: float,
    space: float,
    acceleration: float,
    max_speed: float,
    max_turn_rate: float,
    turn_acceleration: float,
    predict_time: float,
    speed_samples: int,
    turn_samples: int,
    **_: object,
) -> tuple[float, float]:
    """The same search, written as PythonRobotics writes dwa_control (trajectory step 0.1 s)."""
    v_lo, v_hi, w_lo, w_hi = dynamic_window(
        last,
        dt,
        acceleration=acceleration,
        turn_acceleration=turn_acceleration,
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


def run() -> None:
    ranges, obstacles = scene()
    ours = choose_velocity(0.4, 0.0, obstacles, last=LAST, dt=DT, **P)
    ref = reference_dwa(0.4, 0.0, obstacles, last=LAST, dt=DT, **P)
    print(
        f"dwa: blocked scene, {len(obstacles)} obstacles, 400 samples; chosen ours {np.round(ours, 3)} "
        f"reference {np.round(ref, 3)}"
    )
    t_ours = best_of(lambda: choose_velocity(0.4, 0.0, obstacles, last=LAST, dt=DT, **P), repeat=5, number=20)
    t_ref = best_of(lambda: reference_dwa(0.4, 0.0, obstacles, last=LAST, dt=DT, **P), repeat=3, number=1)
    row("choose_velocity vs loop DWA", t_ours, t_ref, "ms", 1e3)

    kw = dict(
        obstacle_max_radius=0.05,
        max_dist=3.0,
        urg_res=0.25,
        urg_anglefront=540,
        urg_anglemin=0,
        urg_pos_x=0.0,
        urg_pos_y=0.0,
        urg_pos_theta=0.0,
    )
    circles = scan_to_obstacles(ranges, **kw)
    monitor = MonitorStateMachine(
        body_radius=0.3, acceleration=0.5, space=0.3, interval_length=0.3, waittime=5.0, obstacle_timeout=0.5
    )
    cd = dict(body_radius=0.3, acceleration=0.5, space=0.3, interval_length=0.3)
    parts = {
        "scan_to_obstacles (1081 steps)": lambda: scan_to_obstacles(ranges, **kw),
        "monitor step": lambda: monitor.step(1.0, (0.4, 0.0), circles, 1.0, 1.0),
        "limit_velocity": lambda: limit_velocity(0.4, 0.0, circles, **cd),
        f"choose_velocity ({len(circles)} circles)": lambda: choose_velocity(0.4, 0.0, circles, last=LAST, dt=DT, **P),
    }
    print(f"dwa: one cycle of the stack on a 1081-step scan ({len(circles)} obstacle circles)")
    total = 0.0
    for name, fn in parts.items():
        t = best_of(fn, repeat=5, number=50)
        total += t
        print(f"  {name:<46} {t * 1e3:8.3f} ms")
    print(f"  {'whole cycle (both branches, worst case)':<46} {total * 1e3:8.3f} ms   (target < 5 ms)")
