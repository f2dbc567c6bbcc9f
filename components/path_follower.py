"""PathFollower: the simplest form of the seed's path planning / tracking module (経路計画・軌道追従).

Ports
    pose  InPort   IIS::TimedPose2D      the robot's pose (world frame)
    vel   OutPort  IIS::TimedVelocity2D  the target velocity, with the pose's time stamp

Configuration (bounds and units in `Config`; `rtcpy describe PathFollower`)
    world          configs/worlds/default.yaml: its `waypoints` are followed in order; the last is the goal
    cruise_speed   0.4 [m/s]
    lookahead      0.6 [m]: a waypoint closer than this is passed (the next one becomes the target)
    goal_tolerance 0.25 [m]
    max_turn_rate  1.0 [rad/s]
    turn_in_place  1.2 [rad]: a heading error beyond this turns on the spot first

Pure pursuit towards the current waypoint: heading error α = atan2(Δy, Δx) − θ, curvature κ = 2 sin α / d,
vx = min(cruise_speed, d) slowing down for the goal, va = clip(vx κ). At the goal it sends zero and emits the
`goal` event once (`rtcpy run --until goal` stops there). A pose that is not finite gives a zero velocity
(counted as `nonfinite_poses`, logged once): NaN never reaches `vel`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar

from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, param
from rtcpy_idl import IIS, RTC

from .world import load_world

__all__ = ["PathFollower", "pursue"]


def pursue(
    x: float,
    y: float,
    th: float,
    tx: float,
    ty: float,
    *,
    cruise_speed: float,
    max_turn_rate: float,
    turn_in_place: float,
) -> tuple[float, float]:
    """(vx, va) towards the point (tx, ty) by pure pursuit."""
    dx, dy = tx - x, ty - y
    d = math.hypot(dx, dy)
    alpha = math.atan2(dy, dx) - th
    alpha = math.atan2(math.sin(alpha), math.cos(alpha))
    if abs(alpha) > turn_in_place:
        return 0.0, math.copysign(max_turn_rate, alpha)
    vx = min(cruise_speed, max(0.1, d))
    va = vx * 2 * math.sin(alpha) / max(d, 1e-6)
    return vx, max(-max_turn_rate, min(max_turn_rate, va))


class PathFollower(DataFlowComponent):
    """Follows the world's waypoints (module docstring)."""

    events: ClassVar[dict[str, str] | None] = {"goal": "the last waypoint was reached"}

    pose = InPort(IIS.TimedPose2D)
    vel = OutPort(IIS.TimedVelocity2D)

    class Config(ConfigModel):
        world: str = param(
            "configs/worlds/default.yaml",
            max_length=4096,
            description="world file (YAML) whose waypoints are followed, relative to the system file",
        )
        cruise_speed: float = param(0.4, gt=0, le=10.0, unit="m/s", description="forward speed between waypoints")
        lookahead: float = param(
            0.6, gt=0, le=100.0, unit="m", description="a waypoint closer than this is passed (the next is aimed at)"
        )
        goal_tolerance: float = param(
            0.25, gt=0, le=100.0, unit="m", description="the goal is reached within this distance"
        )
        max_turn_rate: float = param(1.0, gt=0, le=20.0, unit="rad/s", description="largest commanded turn rate")
        turn_in_place: float = param(
            1.2, ge=0, le=math.pi, unit="rad", description="a heading error beyond this turns on the spot first"
        )

    nonfinite_poses = 0

    def _waypoints(self) -> list[tuple[float, float]]:
        p = Path(self.config.world)
        return load_world(p if p.is_absolute() else self.base_dir / p).waypoints

    def check(self) -> None:
        self._waypoints()

    def on_activated(self, ec_id: int) -> None:
        self.waypoints = self._waypoints()
        self.index = 0
        self.reached = False

    def on_execute(self, ec_id: int) -> None:
        pose = self.pose.read_newest()
        if pose is None:
            return
        x, y, th = pose.data.position.x, pose.data.position.y, pose.data.heading
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            self.nonfinite_poses += 1
            if self.nonfinite_poses == 1:
                self.log.warning("a pose that is not finite (%r, %r, %r): sending zero velocity", x, y, th)
            self.vel.write(IIS.TimedVelocity2D(tm=pose.tm, data=RTC.Velocity2D(0.0, 0.0, 0.0)))
            return
        c = self.config
        while self.index < len(self.waypoints) - 1 and math.dist((x, y), self.waypoints[self.index]) < c.lookahead:
            self.index += 1
        tx, ty = self.waypoints[self.index]
        if self.index == len(self.waypoints) - 1 and math.dist((x, y), (tx, ty)) < c.goal_tolerance:
            vx = va = 0.0
            if not self.reached:
                self.reached = True
                self.emit("goal", x=round(x, 3), y=round(y, 3))
        else:
            vx, va = pursue(
                x,
                y,
                th,
                tx,
                ty,
                cruise_speed=c.cruise_speed,
                max_turn_rate=c.max_turn_rate,
                turn_in_place=c.turn_in_place,
            )
        self.vel.write(IIS.TimedVelocity2D(tm=pose.tm, data=RTC.Velocity2D(vx, 0.0, va)))

    def status_text(self) -> str:
        if not hasattr(self, "index"):
            return ""
        return "goal reached" if self.reached else f"waypoint {self.index + 1}/{len(self.waypoints)}"

    def extra_status(self) -> dict[str, Any]:
        return {"nonfinite_poses": self.nonfinite_poses}

    def report(self, directory: Path) -> dict[str, Any]:
        return {"reached_goal": bool(getattr(self, "reached", False))}
