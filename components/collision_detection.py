"""CollisionDetection (衝突判定コンポーネント, seed 3.4): slow down so the robot can always stop in time.

Ports (seed 3.4.3; the skeleton is rtcpy_components.velocity.VelocityFilter)
    in_vel     InPort   IIS::TimedVelocity2D  target velocity
    obstacles  InPort   RTC::TimedObstacles   obstacle circles in the robot frame
    out_vel    OutPort  IIS::TimedVelocity2D  a velocity from which the robot can stop (with in_vel's time stamp)

Configuration (seed 3.4.1): body_radius 0.5 [m], acceleration 0.1 [m/s²] (deceleration), space 0.5 [m]
(車間距離, the distance to keep), interval_length 0.3 [m]. Bounds, units and descriptions: `Config`.

Algorithm (`limit_velocity`), spec 3.4
- the predicted path of (vx, va) is the arc of curvature κ = va/vx (rtcpy_components.geometry);
- s_free = arc length to the first contact of the body (body_radius + r) with an obstacle, computed exactly
  (every point of the arc is checked, so the seed's sampling every interval_length cannot miss a thin
  obstacle between two samples);
- allowed stopping distance D = max(0, s_free − space);
- if vx²/(2·acceleration) > D: vx' = sign(vx)·√(2·acceleration·D), va' = va·(vx'/vx) (same curvature, so the
  path does not change: 経路が変更されないよう角速度も同時に変更); otherwise the input is unchanged;
- pure rotation (vx = 0) of the circular body is always allowed; backward motion is checked on the backward arc.
- a non-finite command or obstacle value is a stop, (0, 0) (the component drops such circles and counts them
  before they get here: rtcpy_components.velocity).

Decisions where the seed is silent
- interval_length is accepted and kept for the system file's consistency with ObstacleMonitor; the exact
  contact computation makes a sampling step unnecessary here.
- Before the first obstacle list arrives, the output is zero velocity (nothing is known about the path).
- The newest obstacle list is used with each velocity; an output is written only when a new in_vel arrived.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from rtcpy import ConfigModel, param

from .geometry import free_arc_length, stopping_distance
from .velocity import VelocityFilter

__all__ = ["CollisionDetection", "limit_velocity"]


def limit_velocity(
    vx: float,
    va: float,
    obstacles: np.ndarray,
    *,
    body_radius: float,
    acceleration: float,
    space: float,
    interval_length: float,
) -> tuple[float, float]:
    """The fastest velocity along the commanded arc from which braking at `acceleration` stops the robot
    `space` before the first contact (module docstring). Finite for any input."""
    del interval_length  # see the module docstring
    if not (math.isfinite(vx) and math.isfinite(va) and np.isfinite(obstacles).all()):
        return 0.0, 0.0
    if vx == 0:
        return vx, va
    s_free = free_arc_length(vx, va, obstacles, body_radius)
    allowed = max(0.0, s_free - space)
    if stopping_distance(vx, acceleration) <= allowed:
        return vx, va
    v_new = math.copysign(math.sqrt(2 * acceleration * allowed), vx)
    return v_new, va * (v_new / vx)  # |v_new/vx| < 1: no overflow, whatever va is


class CollisionDetection(VelocityFilter):
    """Limits in_vel so the robot can stop before any obstacle (module docstring)."""

    events: ClassVar[dict[str, str] | None] = {}  # emits none
    #: [Hz] a cycle is the reaction time of the stop: below 10 Hz (the URG-04LX's scan rate, a quarter of the
    #: seed's 40 Hz) the robot drives more than a scan period unchecked (5 cm at 0.5 m/s, a sixth of `space`).
    min_rate: ClassVar[float | None] = 10.0

    class Config(ConfigModel):
        """Physical quantities have physical minimums (1 cm, 0.01 m/s², ...), not 0: below them the formulas
        divide by almost nothing."""

        body_radius: float = param(0.5, ge=0.01, le=5, unit="m", description="robot radius (ロボットの半径)")
        acceleration: float = param(0.1, ge=0.01, le=10, unit="m/s²", description="deceleration used to stop (減速度)")
        space: float = param(0.5, ge=0, le=10, unit="m", description="distance kept to an obstacle (車間距離)")
        interval_length: float = param(
            0.3, ge=0.01, le=10, unit="m", description="the seed's check interval (衝突判定の間隔); unused: exact check"
        )

    @classmethod
    def lookahead_needed(cls, config: Config, speed: float) -> float:
        """[m] ahead of the robot's centre within which obstacles must be seen to stop from `speed` [m/s]:
        body_radius + speed²/(2·acceleration) + space (rtcpy_components.safety)."""
        return float(config.body_radius + stopping_distance(speed, config.acceleration) + config.space)

    def velocity_for(self, vx: float, va: float, obstacles: np.ndarray) -> tuple[float, float]:
        c = self.config
        return limit_velocity(
            vx,
            va,
            obstacles,
            body_radius=c.body_radius,
            acceleration=c.acceleration,
            space=c.space,
            interval_length=c.interval_length,
        )
