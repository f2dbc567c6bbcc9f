"""The avoid stack's system check: the scan must see what the stack must stop for (registered in the
``rtcpy.system_checks`` entry-point group; the framework runs it at `rtcpy check`, at `rtcpy run` start and
before a runtime configuration change, with the proposed values: rtcpy._system.checks).

Each setting below is in range on its own, and each one blinds the stack (issue 9): LRFCapture_URG's window
turned behind the robot (start_deg 180, end_deg 360), Urg_to_Obstacles' sensor heading urg_pos_theta = 3.14 (the
sensor's front is the robot's back), Urg_to_Obstacles' max_dist = 0.02 m (every obstacle farther than 2 cm is
dropped). The robot then drives into what it cannot see. The rule, for every Urg_to_Obstacles instance U:

    for every consumer C of U's obstacles (followed through the connections of obstacle lists, so through
    ObstacleMonitor to CollisionDetection and ObstacleAvoidance) that stops on them:
        D = C.lookahead_needed(config, v)     [m] ahead of the robot's centre; for CollisionDetection
                                               body_radius + v²/(2·acceleration) + space
        r = C's body_radius                    [m] half the width of the path
        the corridor ahead, x ∈ [r, D], |y| ≤ r (robot frame: x forward, y left), must lie
        - within U's max_dist of the sensor at (urg_pos_x, urg_pos_y): the farthest corner is at most max_dist;
        - inside the scan window seen from the sensor: the LRF window feeding U, [start_deg, end_deg] in the
          3-o'clock-CCW convention (the sensor's front is 90°), turned by urg_pos_theta into the robot frame,
          must hold every direction from the sensor to the corridor (the arc spanned by its corners).

v [m/s] is the fastest speed the stack may be commanded or choose: the largest of the velocity sources' own
bounds (PathFollower.cruise_speed, ObstacleAvoidance.max_speed), no more than the drive's max_speed when the
drive (Simulator) is part of the system, the drive's max_speed when no source declares one, and 1.0 m/s (the
simulated drive's default) when nothing in the system says.

A consumer declares what it needs with a classmethod ``lookahead_needed(config, speed) -> float`` [m]
(CollisionDetection, ObstacleMonitor); one without it but with body_radius, acceleration and space (such as
ObstacleAvoidance) needs its stopping distance, body_radius + v²/(2·acceleration) + space.

Instances are found by type and by connection, never by name. Where no LRFCapture_URG feeds U (a recorded scan)
the window is unknown and only the range is checked. The window is the one the sensor would publish: start_deg
and end_deg clamped to the URG's field of view (lrf_capture_urg.steps_for_angles), for the simulated URG's model
when a Simulator is in the system, else for every URG model known (UTM-30LX ±135°, URG-04LX ±120°), so that
mode0's −90..270 (a whole turn asked, ±135° given) turned by π is seen to face backwards.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from rtcpy._system.checks import InstanceView, Problem, SystemView
from rtcpy_idl import RTC

from .geometry import stopping_distance
from .hokuyo.simulated import MODELS
from .lrf_capture_urg import LRFCapture_URG, steps_for_angles
from .obstacle_avoidance import ObstacleAvoidance
from .path_follower import PathFollower
from .simulator import Simulator
from .urg_to_obstacles import Urg_to_Obstacles

__all__ = ["Corridor", "covers", "directions", "scan_covers_path", "scan_window", "speed_bound"]

DEFAULT_SPEED = 1.0  # [m/s] when no component of the system bounds the speed (the simulated drive's default)
SPEED_BOUNDS = ((PathFollower, "cruise_speed"), (ObstacleAvoidance, "max_speed"))  # velocity sources
FULL_TURN = 360.0


@dataclass(frozen=True)
class Corridor:
    """The path ahead a consumer must see: x ∈ [near, far], |y| ≤ half_width [m], robot frame."""

    near: float
    far: float
    half_width: float

    def corners(self) -> list[tuple[float, float]]:
        w = self.half_width
        return [(self.near, -w), (self.near, w), (self.far, -w), (self.far, w)]


def speed_bound(view: SystemView) -> float:
    """v [m/s] of the module docstring."""
    sources = [float(getattr(v.config, name)) for cls, name in SPEED_BOUNDS for v in view.of_type(cls)]
    drives = [float(v.config.max_speed) for v in view.of_type(Simulator)]
    if sources and drives:
        return min(max(sources), max(drives))
    if sources:
        return max(sources)
    return max(drives) if drives else DEFAULT_SPEED


def covers(window_lo: float, window_width: float, arc_lo: float, arc_width: float) -> bool:
    """Whether the angular window [window_lo, window_lo + window_width] [deg] holds the arc [arc_lo,
    arc_lo + arc_width], angles taken modulo 360: (arc_lo − window_lo) mod 360 + arc_width ≤ window_width."""
    if window_width >= FULL_TURN:
        return True
    return (arc_lo - window_lo) % FULL_TURN + arc_width <= window_width + 1e-9


def directions(sensor: tuple[float, float], corridor: Corridor) -> tuple[float, float]:
    """(arc_lo, arc_width) [deg, robot frame] of the directions from `sensor` to the corridor: the arc spanned by
    its corners (the corridor is convex, so seen from outside its directions form one arc under 180°, bounded by
    corners); a sensor inside it needs every direction (arc_width 360)."""
    sx, sy = sensor
    if corridor.near < sx < corridor.far and abs(sy) < corridor.half_width:
        return 0.0, FULL_TURN
    centre = math.degrees(math.atan2(-sy, (corridor.near + corridor.far) / 2 - sx))
    rel = [
        (math.degrees(math.atan2(cy - sy, cx - sx)) - centre + 180.0) % FULL_TURN - 180.0
        for cx, cy in corridor.corners()
    ]
    return centre + min(rel), max(rel) - min(rel)


def _consumers(view: SystemView, start: str) -> list[InstanceView]:
    """The instances reached from the out port `start` through connections carrying obstacle lists."""
    seen: dict[str, InstanceView] = {}
    frontier = [start]
    while frontier:
        ref = frontier.pop()
        for target in view.out_of(ref):
            inst = view.instance(target)
            if inst is None or inst.name in seen:
                continue
            seen[inst.name] = inst
            frontier += [
                f"{inst.name}.{p}"
                for p in inst.cls.declared_ports()
                if inst.port_type(p) is RTC.TimedObstacles and view.out_of(f"{inst.name}.{p}")
            ]
    return list(seen.values())


def _need(inst: InstanceView, speed: float) -> float | None:
    """[m] how far ahead `inst` must see obstacles (module docstring), None if it does not stop on them."""
    hook = getattr(inst.cls, "lookahead_needed", None)
    if hook is not None:
        return float(hook(inst.config, speed))
    c = inst.config
    if all(hasattr(c, n) for n in ("body_radius", "acceleration", "space")):
        return float(c.body_radius + stopping_distance(speed, c.acceleration) + c.space)
    return None


def scan_covers_path(view: SystemView) -> Iterator[Problem]:
    """The avoid stack's check (module docstring): for each Urg_to_Obstacles instance, at most one problem of
    range and one of direction, for the consumer that needs the most."""
    speed = speed_bound(view)
    for u in view.of_type(Urg_to_Obstacles):
        sensor = (u.config.urg_pos_x, u.config.urg_pos_y)
        lrf = next(
            (i for ref in view.into(f"{u.name}.urg") if (i := view.instance(ref)) and i.is_a(LRFCapture_URG)), None
        )
        needs = []
        for consumer in _consumers(view, f"{u.name}.obstacle"):
            need = _need(consumer, speed)
            if need is not None:
                body = consumer.config.body_radius
                why = (
                    f"{consumer.name} ({consumer.cls.__name__}) must see {need:.3g} m ahead of the robot's centre, "
                    f"{2 * body:.3g} m wide, to stop from {speed:g} m/s"
                )
                needs.append((Corridor(body, max(need, body), body), why))
        range_problems = (p for c, why in needs if (p := _range_problem(u, sensor, c, why)) is not None)
        yield from _worst(range_problems)
        if lrf is not None:
            yield from _worst(p for c, why in needs if (p := _window_problem(u, lrf, view, sensor, c, why)) is not None)


def _worst(problems: Iterator[tuple[float, Problem]]) -> Iterator[Problem]:
    """The problem of largest shortfall, if any."""
    found = max(problems, key=lambda p: p[0], default=None)
    if found is not None:
        yield found[1]


def _range_problem(
    u: InstanceView, sensor: tuple[float, float], corridor: Corridor, why: str
) -> tuple[float, Problem] | None:
    """max_dist must reach the corridor's farthest corner from the sensor; (shortfall [m], problem) if not."""
    reach = max(math.hypot(x - sensor[0], y - sensor[1]) for x, y in corridor.corners())
    if u.config.max_dist >= reach:
        return None
    text = (
        f"max_dist {u.config.max_dist:g} m is shorter than {reach:.3g} m, the distance from the sensor to the far "
        f"corners of the path ahead: {why}"
    )
    return reach - u.config.max_dist, Problem(u.name, text, "max_dist")


def scan_window(lrf: InstanceView, model: str) -> tuple[float, float]:
    """(first, width) [deg, from the sensor's front, CCW] of the scan LRFCapture_URG would publish with its
    start_deg/end_deg on a URG `model`: the window as the sensor clamps it (lrf_capture_urg.steps_for_angles)."""
    steps = steps_for_angles(MODELS[model].params, float(lrf.config.start_deg), float(lrf.config.end_deg))
    first = math.degrees(steps.offset) - 90.0
    return first, (steps.total - 1) * math.degrees(steps.resolution)


def _window_problem(
    u: InstanceView, lrf: InstanceView, view: SystemView, sensor: tuple[float, float], corridor: Corridor, why: str
) -> tuple[float, Problem] | None:
    """The LRF's window, turned by urg_pos_theta, must face the whole corridor (module docstring), on the
    simulated URG's model, or on every model known when no Simulator is in the system; (missing [deg], problem)
    if not."""
    models = sorted({v.config.urg_model for v in view.of_type(Simulator)}) or sorted(MODELS)
    heading = math.degrees(u.config.urg_pos_theta)
    arc_lo, arc_width = directions(sensor, corridor)
    for model in models:
        first, width = scan_window(lrf, model)
        if covers(first + heading, width, arc_lo, arc_width):
            continue
        text = (
            f"the scan faces {first + heading:.4g}°..{first + heading + width:.4g}° (robot frame, 0° ahead, CCW: "
            f"{lrf.name} start_deg {lrf.config.start_deg:g}, end_deg {lrf.config.end_deg:g} on a {model}, turned "
            f"by {u.name} urg_pos_theta {u.config.urg_pos_theta:g} rad) but the path ahead lies at "
            f"{arc_lo:.4g}°..{arc_lo + arc_width:.4g}°: {why}"
        )
        if heading and covers(first, width, arc_lo, arc_width):  # facing the path unturned: the heading is to blame
            return arc_width, Problem(u.name, text, "urg_pos_theta")
        return arc_width, Problem(lrf.name, text, "start_deg")
    return None
