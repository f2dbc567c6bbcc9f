"""ObstacleAvoidance (回避行動コンポーネント, seed 3.5; the seed spells the class ObstacleAvidance):
a velocity that avoids the obstacles, close to the commanded one, reachable and always stoppable.

Ports (seed 3.5.3; the skeleton is components.velocity.VelocityFilter)
    in_vel     InPort   IIS::TimedVelocity2D  target velocity
    obstacles  InPort   RTC::TimedObstacles   obstacle circles in the robot frame
    out_vel    OutPort  IIS::TimedVelocity2D  avoidance velocity (with in_vel's time stamp)

Configuration (seed 3.5.4): body_radius 0.1 [m], speed_weight 0.3, turn_weight 0.3, length_weight 0.3,
interval_length 0.3 [m], space 0.5 [m], acceleration 0.1 [m/s²]; extensions: max_speed 0.5 [m/s],
max_turn_rate 1.0 [rad/s], turn_acceleration 1.0 [rad/s²], predict_time 3.0 [s] (the seed's 数秒間),
speed_samples 20, turn_samples 20. Bounds, units and descriptions: `Config`.

Algorithm (`choose_velocity`), spec 3.5
1. If the commanded arc is free over |vx|·predict_time with clearance body_radius + space, output it.
2. Otherwise search the dynamic window around the last output: vx ∈ [last_vx − a·dt, last_vx + a·dt] ∩
   [0, max_speed], va ∈ [last_va − α·dt, last_va + α·dt] ∩ [−max_turn_rate, max_turn_rate]
   (a = acceleration, α = turn_acceleration, dt the cycle time), on a speed_samples × turn_samples grid
   plus the command clipped to the window.
3. Admissible: the robot can stop before any obstacle along the pair's arc, vx²/(2a) ≤ s_free − space
   (components.geometry). Pure rotation (vx = 0) is always admissible.
4. Score each admissible pair with terms normalised to [0, 1]:
   speed   = vx / max_speed                                   (回避優先: keep speed, turn away)
   heading = 1 − |va − va_cmd| / (2·max_turn_rate)             (減速優先: keep the direction, slow down;
             va_cmd clipped to ±max_turn_rate, which changes no choice and keeps the term in [0, 1])
   length  = min(s_free, L) / L,  L = max_speed·predict_time   (安全優先: long free paths; for a pure
             rotation, s_free of the arc it turns into, probed at max_speed/2)
   and output the pair maximising speed_weight·speed + turn_weight·heading + length_weight·length
   (ties: the first in grid order, so the result is deterministic).
5. If no pair in the window is admissible (the robot is already too fast to stop in time), output the
   strongest braking the window allows, keeping the last curvature.
6. A non-finite command or obstacle value is a stop, (0, 0) (the component drops such circles and counts them
   before they get here: components.velocity).

Bounded work: each pair is checked against at most MAX_NEAREST = 1024 obstacles, the nearest ones, with the
free length capped conservatively where the others begin (geometry.nearest_obstacles), so a call costs at
most (S·T + 1) × 1024 pair checks plus one pass over the list for the command's own arc (S, T the sample
counts, at most MAX_SAMPLES = 24 each: about 0.6 million). Measured on this project's shared 2-core machine:
on the corridor scene of `python -m bench dwa` (1081 obstacles, 508 within reach) about 1.5–2 µs per velocity
sample, 0.8 ms at 24 × 24; on adversarial scenes (an obstacle blocking the command and 1081 to 10 000 more
scattered 3–30 m around, so that free arcs leave nothing to prune) about 6–10 µs per sample, 3.5–6 ms at
24 × 24, and 12–25 ms at 32 × 32 under load. Before the bound, speed_samples = 100 000 took 3.5 s and
2.7 GB per call. 24 × 24 keeps the worst case within a quarter of the 25 ms period.

Decisions where the seed is silent: no reverse driving while avoiding (vx ≥ 0); the dynamic window is
around the last output, and a new avoidance (no input for RESUME_AFTER = 0.25 s, as after ObstacleMonitor's
WAITING) starts from standstill (0, 0), since the component has no odometry input; interval_length is accepted
(the exact arc model needs no sampling step); before the first obstacle list the output is zero velocity.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from rtcpy import ConfigModel, PeriodicExecutionContext, param

from .geometry import free_arc_length, free_arc_lengths, nearest_obstacles
from .velocity import VelocityFilter

__all__ = ["ObstacleAvoidance", "choose_velocity", "dynamic_window"]

RESUME_AFTER = 0.25  # [s] without input: the next input starts a new avoidance from standstill
DEFAULT_RATE = 40.0  # [Hz] the cycle assumed when the context has no rate (a stepped context)
MAX_SAMPLES = 24  # per axis of the velocity grid (module docstring: bounded work)
MAX_NEAREST = 1024  # obstacles each velocity pair is checked against (module docstring: bounded work)


def dynamic_window(
    last: tuple[float, float],
    dt: float,
    *,
    acceleration: float,
    turn_acceleration: float,
    max_speed: float,
    max_turn_rate: float,
) -> tuple[float, float, float, float]:
    """(vx_min, vx_max, va_min, va_max) reachable from `last` in one cycle."""
    lv, lw = last
    v_lo = min(max(lv - acceleration * dt, 0.0), max_speed)
    v_hi = max(min(lv + acceleration * dt, max_speed), v_lo)
    w_lo = min(max(lw - turn_acceleration * dt, -max_turn_rate), max_turn_rate)
    w_hi = max(min(lw + turn_acceleration * dt, max_turn_rate), w_lo)
    return v_lo, v_hi, w_lo, w_hi


def choose_velocity(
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
    interval_length: float,
    space: float,
    acceleration: float,
    max_speed: float,
    max_turn_rate: float,
    turn_acceleration: float,
    predict_time: float,
    speed_samples: int,
    turn_samples: int,
) -> tuple[float, float]:
    """The avoidance velocity (module docstring)."""
    del interval_length
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if not (math.isfinite(vx_cmd) and math.isfinite(va_cmd) and np.isfinite(obstacles).all()):
        return 0.0, 0.0
    horizon = abs(vx_cmd) * predict_time
    x, y = obstacles[:, 0], obstacles[:, 1]
    gap = np.sqrt(x * x + y * y) - obstacles[:, 2]  # s ≥ gap − body radius on any arc: farther ones can wait
    ahead = obstacles[gap <= horizon + body_radius + space]
    if free_arc_length(vx_cmd, va_cmd, ahead, body_radius + space, horizon) > horizon:
        return vx_cmd, va_cmd
    v_lo, v_hi, w_lo, w_hi = dynamic_window(
        last,
        dt,
        acceleration=acceleration,
        turn_acceleration=turn_acceleration,
        max_speed=max_speed,
        max_turn_rate=max_turn_rate,
    )
    v, w = _grid(v_lo, v_hi, w_lo, w_hi, speed_samples, turn_samples)
    v[-1], w[-1] = min(max(vx_cmd, v_lo), v_hi), min(max(va_cmd, w_lo), w_hi)  # and the command, clipped
    reach = max_speed * predict_time
    # Only obstacles within the longest length that matters (scoring or stopping) can change the answer.
    limit = max(reach, v_hi * v_hi / (2 * acceleration) + space)
    near = obstacles[gap <= limit + body_radius]
    near, known = nearest_obstacles(near, body_radius, MAX_NEAREST)
    # A pure rotation goes nowhere, so its free length is that of the arc it turns into: probed at half speed.
    probe = np.where(v < 1e-9, max_speed / 2, v)
    # Contacts beyond `limit` change nothing either: such arcs come back as ∞.
    s_free = np.minimum(free_arc_lengths(probe, w, near, body_radius, limit), known)
    admissible = (v * v / (2 * acceleration) <= s_free - space) | (v == 0)
    if not admissible.any():
        k = last[1] / last[0] if last[0] > 0 else 0.0
        return v_lo, float(np.clip(k * v_lo, w_lo, w_hi))
    va_target = min(max(va_cmd, -max_turn_rate), max_turn_rate)  # the heading term stays in [0, 1]
    score = (
        speed_weight * v / max_speed
        + turn_weight * (1 - np.abs(w - va_target) / (2 * max_turn_rate))
        + length_weight * np.minimum(s_free, reach) / reach
    )
    score = np.where(admissible, score, -np.inf)
    best = int(np.argmax(score))
    return float(v[best]), float(w[best])


def _grid(
    v_lo: float, v_hi: float, w_lo: float, w_hi: float, speed_samples: int, turn_samples: int
) -> tuple[np.ndarray, np.ndarray]:
    """The speed_samples × turn_samples grid of the window in grid order (speed major), the values of
    np.linspace's, plus one free slot at the end each (for the clipped command)."""
    vs, ws = _linspace(v_lo, v_hi, max(1, speed_samples)), _linspace(w_lo, w_hi, max(1, turn_samples))
    v, w = np.empty(vs.size * ws.size + 1), np.empty(vs.size * ws.size + 1)
    v[:-1].reshape(vs.size, ws.size)[:] = vs[:, None]
    w[:-1].reshape(vs.size, ws.size)[:] = ws
    return v, w


def _linspace(start: float, stop: float, num: int) -> np.ndarray:
    """np.linspace(start, stop, num), computed as it does (without its overhead, which matters here)."""
    y = np.arange(num, dtype=float)
    if num > 1:
        step = (stop - start) / (num - 1)
        y = y * step if step != 0 else y / (num - 1) * (stop - start)
    y += start
    if num > 1:
        y[-1] = stop
    return y


class ObstacleAvoidance(VelocityFilter):
    """Dynamic-window avoidance when the commanded path is blocked (module docstring)."""

    events: ClassVar[dict[str, str] | None] = {}  # emits none

    class Config(ConfigModel):
        """Physical quantities have physical minimums (1 cm, 0.01 m/s², 0.1 s, ...), not 0: below them the
        formulas divide by almost nothing. Sample counts: module docstring, bounded work."""

        body_radius: float = param(0.1, ge=0.01, le=5, unit="m", description="robot radius (ロボットの半径)")
        speed_weight: float = param(0.3, ge=0, le=100, description="weight of keeping speed (回避優先)")
        turn_weight: float = param(0.3, ge=0, le=100, description="weight of keeping the commanded turn (減速優先)")
        length_weight: float = param(0.3, ge=0, le=100, description="weight of a long free path (安全優先)")
        interval_length: float = param(
            0.3, ge=0.01, le=10, unit="m", description="the seed's check interval (衝突判定の間隔); unused: exact check"
        )
        space: float = param(0.5, ge=0, le=10, unit="m", description="distance kept to an obstacle (車間距離)")
        acceleration: float = param(0.1, ge=0.01, le=10, unit="m/s²", description="deceleration used to stop (減速度)")
        max_speed: float = param(0.5, ge=0.01, le=10, unit="m/s", description="extension: fastest speed searched")
        max_turn_rate: float = param(1.0, ge=0.01, le=10, unit="rad/s", description="extension: fastest turn searched")
        turn_acceleration: float = param(
            1.0, ge=0.01, le=100, unit="rad/s²", description="extension: turn-rate change per second (dynamic window)"
        )
        predict_time: float = param(
            3.0, ge=0.1, le=30, unit="s", description="extension: how far ahead a path is judged (the seed's 数秒間)"
        )
        speed_samples: int = param(
            20, ge=2, le=MAX_SAMPLES, description="extension: speeds sampled across the dynamic window"
        )
        turn_samples: int = param(
            20, ge=2, le=MAX_SAMPLES, description="extension: turn rates sampled across the dynamic window"
        )

    def start_afresh(self) -> None:
        super().start_afresh()
        self.last_command_time: float | None = None  # [s] when velocity_for last ran

    def velocity_for(self, vx: float, va: float, obstacles: np.ndarray) -> tuple[float, float]:
        last, dt = self._window_origin(self.now())
        c = self.config
        return choose_velocity(
            vx,
            va,
            obstacles,
            last=last,
            dt=dt,
            body_radius=c.body_radius,
            speed_weight=c.speed_weight,
            turn_weight=c.turn_weight,
            length_weight=c.length_weight,
            interval_length=c.interval_length,
            space=c.space,
            acceleration=c.acceleration,
            max_speed=c.max_speed,
            max_turn_rate=c.max_turn_rate,
            turn_acceleration=c.turn_acceleration,
            predict_time=c.predict_time,
            speed_samples=c.speed_samples,
            turn_samples=c.turn_samples,
        )

    def _window_origin(self, now: float) -> tuple[tuple[float, float], float]:
        """The velocity the dynamic window is centred on and the time step dt [s] it spans."""
        ec = self.ec
        period = 1.0 / (ec.rate if isinstance(ec, PeriodicExecutionContext) else DEFAULT_RATE)
        previous, self.last_command_time = self.last_command_time, now
        if previous is None or now - previous > RESUME_AFTER:
            # (re)entering avoidance: the robot was driven by the stop side and stopped (STOP, WAITING)
            return (0.0, 0.0), period
        return self.last_output, max(now - previous, period)
