"""ObstacleAvoidance (回避行動コンポーネント, seed 3.5; the seed spells the class ObstacleAvidance):
a velocity that avoids the obstacles, close to the commanded one, reachable and always stoppable.

Ports (seed 3.5.3)
    in_vel     InPort   IIS::TimedVelocity2D  target velocity
    obstacles  InPort   RTC::TimedObstacles   obstacle circles in the robot frame
    out_vel    OutPort  IIS::TimedVelocity2D  avoidance velocity (with in_vel's time stamp)

Configuration (seed 3.5.4): body_radius 0.1 [m], speed_weight 0.3, turn_weight 0.3, length_weight 0.3,
interval_length 0.3 [m], space 0.5 [m], acceleration 0.1 [m/s²]; extensions: max_speed 0.5 [m/s],
max_turn_rate 1.0 [rad/s], turn_acceleration 1.0 [rad/s²], predict_time 3.0 [s] (the seed's 数秒間),
speed_samples 20, turn_samples 20.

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
   heading = 1 − |va − va_cmd| / (2·max_turn_rate)             (減速優先: keep the direction, slow down)
   length  = min(s_free, L) / L,  L = max_speed·predict_time   (安全優先: long free paths; for a pure
             rotation, s_free of the arc it turns into, probed at max_speed/2)
   and output the pair maximising speed_weight·speed + turn_weight·heading + length_weight·length
   (ties: the first in grid order, so the result is deterministic).
5. If no pair in the window is admissible (the robot is already too fast to stop in time), output the
   strongest braking the window allows, keeping the last curvature.

Decisions where the seed is silent: no reverse driving while avoiding (vx ≥ 0); the dynamic window is
around the last output, and a new avoidance (no input for RESUME_AFTER = 0.25 s, as after ObstacleMonitor's
WAITING) starts from standstill (0, 0), since the component has no odometry input; interval_length is accepted
(the exact arc model needs no sampling step); before the first obstacle list the output is zero velocity.
"""

from __future__ import annotations

import numpy as np

from idl_types import IIS, RTC
from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort

from .collision_detection import velocity_message
from .geometry import free_arc_length, free_arc_lengths

__all__ = ["ObstacleAvoidance", "choose_velocity", "dynamic_window"]

RESUME_AFTER = 0.25  # [s] without input: the next input starts a new avoidance from standstill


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
    horizon = abs(vx_cmd) * predict_time
    if free_arc_length(vx_cmd, va_cmd, obstacles, body_radius + space) > horizon:
        return vx_cmd, va_cmd
    v_lo, v_hi, w_lo, w_hi = dynamic_window(
        last,
        dt,
        acceleration=acceleration,
        turn_acceleration=turn_acceleration,
        max_speed=max_speed,
        max_turn_rate=max_turn_rate,
    )
    vs = np.linspace(v_lo, v_hi, max(1, speed_samples))
    ws = np.linspace(w_lo, w_hi, max(1, turn_samples))
    v, w = (a.ravel() for a in np.meshgrid(vs, ws, indexing="ij"))
    v = np.append(v, np.clip(vx_cmd, v_lo, v_hi))
    w = np.append(w, np.clip(va_cmd, w_lo, w_hi))
    reach = max_speed * predict_time
    # Only obstacles within the longest length that matters (scoring or stopping) can change the answer.
    limit = max(reach, v_hi * v_hi / (2 * acceleration) + space)
    near = obstacles[np.hypot(obstacles[:, 0], obstacles[:, 1]) - obstacles[:, 2] <= limit + body_radius]
    s_free = free_arc_lengths(v, w, near, body_radius)
    admissible = (v * v / (2 * acceleration) <= s_free - space) | (v == 0)
    # A pure rotation goes nowhere, so its free length is that of the arc it turns into: probed at half speed.
    still = v < 1e-9
    if still.any():
        s_free = s_free.copy()
        s_free[still] = free_arc_lengths(np.full(still.sum(), max_speed / 2), w[still], near, body_radius)
    if not admissible.any():
        k = last[1] / last[0] if last[0] > 0 else 0.0
        return v_lo, float(np.clip(k * v_lo, w_lo, w_hi))
    score = (
        speed_weight * (v / max_speed if max_speed > 0 else 0.0)
        + turn_weight * (1 - np.abs(w - va_cmd) / (2 * max_turn_rate))
        + length_weight * np.minimum(s_free, reach) / reach
    )
    score = np.where(admissible, score, -np.inf)
    best = int(np.argmax(score))
    return float(v[best]), float(w[best])


class ObstacleAvoidance(DataFlowComponent):
    """Dynamic-window avoidance when the commanded path is blocked (module docstring)."""

    in_vel = InPort(IIS.TimedVelocity2D)
    obstacles = InPort(RTC.TimedObstacles)
    out_vel = OutPort(IIS.TimedVelocity2D)

    class Config(ConfigModel):
        body_radius: float = 0.1
        speed_weight: float = 0.3
        turn_weight: float = 0.3
        length_weight: float = 0.3
        interval_length: float = 0.3
        space: float = 0.5
        acceleration: float = 0.1
        max_speed: float = 0.5  # extension [m/s]
        max_turn_rate: float = 1.0  # extension [rad/s]
        turn_acceleration: float = 1.0  # extension [rad/s²]
        predict_time: float = 3.0  # extension [s]
        speed_samples: int = 20  # extension
        turn_samples: int = 20  # extension

    def on_activated(self, ec_id: int) -> None:
        self._obstacles: np.ndarray | None = None
        self._last = (0.0, 0.0)
        self._last_time: float | None = None

    def on_execute(self, ec_id: int) -> None:
        latest = self.obstacles.read_newest()
        if latest is not None:
            self._obstacles = latest.xyr
        cmd = self.in_vel.read_newest()
        if cmd is None:
            return
        now = self.now()
        rate = getattr(self.ec, "rate", 40.0)
        if self._last_time is None or now - self._last_time > RESUME_AFTER:
            # (re)entering avoidance: the robot was driven by the stop side and stopped (STOP, WAITING)
            self._last, dt = (0.0, 0.0), 1.0 / rate
        else:
            dt = max(now - self._last_time, 1.0 / rate)
        self._last_time = now
        if self._obstacles is None:
            vx, va = 0.0, 0.0
        else:
            vx, va = choose_velocity(
                cmd.data.vx, cmd.data.va, self._obstacles, last=self._last, dt=dt, **self.config.model_dump()
            )
        self._last = (vx, va)
        self.out_vel.write(velocity_message(cmd.tm, vx, va, cmd))

    def status_text(self) -> str:
        vx, va = getattr(self, "_last", (0.0, 0.0))
        return f"out vx={vx:.2f} va={va:.2f}"
