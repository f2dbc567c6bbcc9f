"""CollisionDetection (衝突判定コンポーネント, seed 3.4): slow down so the robot can always stop in time.

Ports (seed 3.4.3)
    in_vel     InPort   IIS::TimedVelocity2D  target velocity
    obstacles  InPort   RTC::TimedObstacles   obstacle circles in the robot frame
    out_vel    OutPort  IIS::TimedVelocity2D  a velocity from which the robot can stop (with in_vel's time stamp)

Configuration (seed 3.4.1): body_radius 0.5 [m], acceleration 0.1 [m/s²] (deceleration), space 0.5 [m]
(車間距離, the distance to keep), interval_length 0.3 [m].

Algorithm (`limit_velocity`), spec 3.4
- the predicted path of (vx, va) is the arc of curvature κ = va/vx (components.geometry);
- s_free = arc length to the first contact of the body (body_radius + r) with an obstacle, computed exactly
  (every point of the arc is checked, so the seed's sampling every interval_length cannot miss a thin
  obstacle between two samples);
- allowed stopping distance D = max(0, s_free − space);
- if vx²/(2·acceleration) > D: vx' = sign(vx)·√(2·acceleration·D), va' = va·vx'/vx (same curvature, so the
  path does not change: 経路が変更されないよう角速度も同時に変更); otherwise the input is unchanged;
- pure rotation (vx = 0) of the circular body is always allowed; backward motion is checked on the backward arc.

Decisions where the seed is silent
- interval_length is accepted and kept for the system file's consistency with ObstacleMonitor; the exact
  contact computation makes a sampling step unnecessary here.
- Before the first obstacle list arrives, the output is zero velocity (nothing is known about the path).
- The newest obstacle list is used with each velocity; an output is written only when a new in_vel arrived.
"""

from __future__ import annotations

import math

import numpy as np

from idl_types import IIS, RTC
from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort

from .geometry import free_arc_length, stopping_distance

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
    `space` before the first contact (module docstring)."""
    del interval_length  # see the module docstring
    if vx == 0 or not math.isfinite(vx):
        return (0.0 if not math.isfinite(vx) else vx), va
    s_free = free_arc_length(vx, va, obstacles, body_radius)
    allowed = max(0.0, s_free - space)
    if stopping_distance(vx, acceleration) <= allowed:
        return vx, va
    v_new = math.copysign(math.sqrt(2 * acceleration * allowed), vx)
    return v_new, va * v_new / vx


def velocity_message(
    tm: RTC.Time, vx: float, va: float, like: IIS.TimedVelocity2D | None = None
) -> IIS.TimedVelocity2D:
    """An IIS::TimedVelocity2D with time stamp `tm` (keeping id and error of `like`)."""
    out = IIS.TimedVelocity2D(tm=tm, data=RTC.Velocity2D(vx, 0.0, va))
    if like is not None:
        out.id, out.error = like.id, like.error
    return out


class CollisionDetection(DataFlowComponent):
    """Limits in_vel so the robot can stop before any obstacle (module docstring)."""

    in_vel = InPort(IIS.TimedVelocity2D)
    obstacles = InPort(RTC.TimedObstacles)
    out_vel = OutPort(IIS.TimedVelocity2D)

    class Config(ConfigModel):
        body_radius: float = 0.5
        acceleration: float = 0.1
        space: float = 0.5
        interval_length: float = 0.3

    def on_activated(self, ec_id: int) -> None:
        self._obstacles: np.ndarray | None = None
        self._last = (0.0, 0.0)

    def on_execute(self, ec_id: int) -> None:
        latest = self.obstacles.read_newest()
        if latest is not None:
            self._obstacles = latest.xyr
        cmd = self.in_vel.read_newest()
        if cmd is None:
            return
        if self._obstacles is None:
            vx, va = 0.0, 0.0
        else:
            vx, va = limit_velocity(cmd.data.vx, cmd.data.va, self._obstacles, **self.config.model_dump())
        self._last = (vx, va)
        self.out_vel.write(velocity_message(cmd.tm, vx, va, cmd))

    def status_text(self) -> str:
        vx, va = getattr(self, "_last", (0.0, 0.0))
        return f"out vx={vx:.2f} va={va:.2f}"
