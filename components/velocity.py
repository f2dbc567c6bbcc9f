"""What the three velocity-command components share: the output message, the hygiene of their inputs, and
the skeleton of the two velocity filters (CollisionDetection, ObstacleAvoidance). ObstacleMonitor uses the
message and the hygiene.

Input hygiene (defence in depth: whatever arrives, nothing non-finite leaves, and no bad value blinds a check)
- A command (vx, va) with a non-finite value is a stop: (0, 0) is sent (counted `nonfinite_commands`).
- An obstacle circle with a non-finite value, or a value beyond ±FAR metres, says nothing about where an
  obstacle is: it is dropped before any check, as nav2's collision_monitor drops non-finite points; a negative
  radius is taken as a point (r = 0). Both are counted `invalid_obstacles`.
- An obstacle list longer than MAX_OBSTACLES is refused whole (counted `oversized_obstacle_lists`): the work of
  checking it would not fit a cycle, so nothing is known and the filters stop until a list that fits arrives.
  A Hokuyo scan has at most 10 000 steps (SCIP's step fields have four digits), and Urg_to_Obstacles makes at
  most one circle per step, so an honest list always fits.
- A velocity that comes out non-finite anyway (a bug) is replaced by a stop (counted `nonfinite_outputs`).

The filter skeleton (`VelocityFilter`): ports in_vel, obstacles → out_vel (seed 3.4.3 and 3.5.3 are the
same); every cycle, the newest obstacle list is kept, and if a new command arrived, `velocity_for(vx, va,
obstacles)` (the subclass calls its pure function with explicit keywords) gives the velocity written with the
command's time stamp, id and error. Before the first usable obstacle list the output is zero velocity.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from rtcpy import DataFlowComponent, InPort, OutPort
from rtcpy_idl import IIS, RTC

__all__ = ["FAR", "MAX_OBSTACLES", "InputGuard", "VelocityFilter", "usable_circles", "velocity_message"]

MAX_OBSTACLES = 10_000  # circles in one obstacle list; a longer list is refused (module docstring)
FAR = 1.0e4  # [m] a coordinate or radius beyond 10 km is not a measurement (Hokuyo's longest range is 60 m)


def velocity_message(
    tm: RTC.Time, vx: float, va: float, like: IIS.TimedVelocity2D | None = None
) -> IIS.TimedVelocity2D:
    """An IIS::TimedVelocity2D (vx [m/s], vy = 0, va [rad/s]) stamped `tm`, keeping id and error of `like`."""
    out = IIS.TimedVelocity2D(tm=tm, data=RTC.Velocity2D(vx, 0.0, va))
    if like is not None:
        out.id, out.error = like.id, like.error
    return out


@dataclass
class InputGuard:
    """The hygiene of one component's inputs and outputs (module docstring), with its counters."""

    nonfinite_commands: int = 0
    invalid_obstacles: int = 0
    oversized_obstacle_lists: int = 0
    nonfinite_outputs: int = 0

    def command(self, vel: IIS.TimedVelocity2D) -> tuple[float, float] | None:
        """(vx, va) of a command, or None (counted) when a value is not finite."""
        vx, va = vel.data.vx, vel.data.va
        if math.isfinite(vx) and math.isfinite(va):
            return vx, va
        self.nonfinite_commands += 1
        return None

    def obstacles(self, message: RTC.TimedObstacles) -> np.ndarray | None:
        """The usable circles (N, 3) of x, y, r [m] (read-only: the same array for every consumer of this
        datum, `usable_circles`), or None when the list is refused whole."""
        if len(message.obstacles) > MAX_OBSTACLES:
            self.oversized_obstacle_lists += 1
            return None
        xyr, bad = usable_circles(message)
        self.invalid_obstacles += bad
        return xyr

    def output(self, vx: float, va: float) -> tuple[float, float]:
        """The velocity to send: (vx, va), or a stop (counted) if either is not finite."""
        if math.isfinite(vx) and math.isfinite(va):
            return vx, va
        self.nonfinite_outputs += 1
        return 0.0, 0.0

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


#: the last datum cleaned: (message, its obstacles array, the usable circles, how many were invalid)
_last_cleaned: tuple[RTC.TimedObstacles, np.ndarray, np.ndarray, int] | None = None


def usable_circles(message: RTC.TimedObstacles) -> tuple[np.ndarray, int]:
    """(circles (N, 3), invalid): the circles of `message` that say where an obstacle is (module docstring),
    read-only, and how many were dropped or had their radius raised to 0. ObstacleMonitor, then CollisionDetection
    or ObstacleAvoidance, receive the same datum each cycle (an in-process connector hands on the object, which
    must not be mutated once written: `OutPort.write`), so the last datum's answer is kept and given again while
    the very same message and obstacles array come (identity, with a reference held: no id is reused); any other
    datum is converted afresh."""
    global _last_cleaned
    last = _last_cleaned
    if last is not None and last[0] is message and last[1] is message.obstacles:
        return last[2], last[3]
    obstacles = message.obstacles
    xyr = message.xyr
    valid = (np.abs(xyr) <= FAR).all(axis=1)  # NaN compares false: dropped with the infinities
    negative = xyr[:, 2] < 0
    bad = int(np.count_nonzero(~valid) + np.count_nonzero(negative & valid))
    if bad:
        xyr = xyr[valid]
        xyr[:, 2] = np.maximum(xyr[:, 2], 0.0)
    xyr.flags.writeable = False
    _last_cleaned = (message, obstacles, xyr, bad)
    return xyr, bad


class VelocityFilter(DataFlowComponent):
    """Base of CollisionDetection and ObstacleAvoidance: newest obstacles + newest command → `velocity_for` →
    out_vel (module docstring). A subclass declares its `Config` and implements `velocity_for`."""

    in_vel = InPort(IIS.TimedVelocity2D)
    obstacles = InPort(RTC.TimedObstacles)
    out_vel = OutPort(IIS.TimedVelocity2D)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.start_afresh()

    def start_afresh(self) -> None:
        """Every per-activation attribute with its initial value, in one place: called at construction (so
        status_text and extra_status answer before activation) and at each activation. Subclasses that keep
        more state extend it (calling super() first)."""
        self.guard = InputGuard()
        self.known_obstacles: np.ndarray | None = None  # None: nothing usable received yet
        self.last_output: tuple[float, float] = (0.0, 0.0)  # [m/s], [rad/s]

    def velocity_for(self, vx: float, va: float, obstacles: np.ndarray) -> tuple[float, float]:
        """The velocity to send for the finite command (vx, va) among the finite `obstacles` (N, 3)."""
        raise NotImplementedError

    def on_activated(self, ec_id: int) -> None:
        self.start_afresh()

    def on_execute(self, ec_id: int) -> None:
        latest = self.obstacles.read_newest()
        if latest is not None:
            self.known_obstacles = self.guard.obstacles(latest)
        cmd = self.in_vel.read_newest()
        if cmd is None:
            return
        command = self.guard.command(cmd)
        if command is None or self.known_obstacles is None:
            vx, va = 0.0, 0.0
        else:
            vx, va = self.guard.output(*self.velocity_for(*command, self.known_obstacles))
        self.last_output = (vx, va)
        self.out_vel.write(velocity_message(cmd.tm, vx, va, cmd))

    def status_text(self) -> str:
        vx, va = self.last_output
        return f"out vx={vx:.2f} va={va:.2f}"

    def extra_status(self) -> dict[str, Any]:
        return self.guard.as_dict()
