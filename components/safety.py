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

The side envelope (S4 item 2): a warning, not a refusal. A scan that sees the corridor but nothing beside it
sees a person crossing only once they are in the way. The window and the range are therefore also judged on the
corridor's *envelope* (Corridor.envelope): widened on each side by CROSSING_SPEED · T [m], T = reaction +
v/acceleration [s] the time to see (reaction_time: one scan period and two context periods) and to brake to a
stop, tapering to the corridor's own width at the robot's front (a convex hexagon bounding the points a person
can come from and still reach the path before the robot's front passes). CROSSING_SPEED = 1.5 m/s, a brisk walk
(ISO 13855 takes 1.6 m/s for a walking approach); nav2's collision_monitor polygons are the model. But no
consumer here acts on what it sees beside the path (ObstacleMonitor and CollisionDetection stop for obstacles on
the arc, nothing predicts a crosser), so seeing the sides changes nothing: with the checks bypassed, the full
270° and ±46°/±50° windows at the true mount met 26 crossers (1.0 and 1.5 m/s, starting 1-7 s) with the same
collisions and the same clearances. A scan short of the envelope is therefore logged as a warning at check and
run (as blind_fraction 1 is), and refused only where it misses the corridor itself. Only the blind sector is
judged on the corridor alone.

What the robot is (S4 item 1, `robot_problems`): each setting of the stack may be in range and still assume
another robot than the one driven. When the system holds the Simulator, its truth is known: its world's
robot.radius, its drive's max_acceleration and max_turn_acceleration, and its URG at the robot's centre facing
ahead on its urg_device. Each consumer's body_radius must be at least the radius, its acceleration (and
ObstacleAvoidance's turn_acceleration) at most the drive's, and an Urg_to_Obstacles that reads that URG must
declare its mount within the margin the stack keeps: |Δp| + 2·max_dist·sin(|Δθ|/2) ≤ min(body_radius) −
radius. Every robot comes from one hook, a classmethod ``declared_robot(config, base_dir) -> Robot | None`` of the
drive's type: the Simulator's (simulator.py) gives that truth; a real robot's is the user's to measure, and a
drive component declares it the same way. Robot refuses a non-finite or non-positive value (a NaN radius made
every rule pass), and the drive is then reported itself. The URG is matched by resolved path (`same_device`).

v [m/s] is the fastest speed the stack may be commanded or choose: the largest of the velocity sources' own
bounds (PathFollower.cruise_speed, ObstacleAvoidance.max_speed), no more than the drive's max_speed when the
drive (Simulator) is part of the system, the drive's max_speed when no source declares one, and 1.0 m/s (the
simulated drive's default) when nothing in the system says. The velocity connections are followed: a source
feeding a velocity input of the stack or the drive (ObstacleMonitor, CollisionDetection, ObstacleAvoidance,
Simulator) that declares no bound (a teleop, another process) may go as fast as the drive: its bound is the
drive's max_speed, or, with no drive here, the largest of 1.0 m/s and the known bounds. ObstacleMonitor and
CollisionDetection only pass on or slow what they are given, so they are no sources.

A consumer is a type that declares what it needs, with a classmethod ``lookahead_needed(config, speed) ->
float`` [m] (CollisionDetection, ObstacleMonitor, ObstacleAvoidance), and the half-width of its path in its
configuration's body_radius; a type without the classmethod does not stop on obstacles (no duck typing on
parameter names), and one that declares a need without a body_radius is refused, named ("cannot be judged").

An obstacle list that leaves the process (a connection to ``PATH/INSTANCE.PORT``, or no connection at all in a
system with a ``corba:`` section, whose ports another process may connect: systems/avoid_split/sensor.yaml) is
judged as if REMOTE_CONSUMER took it, CollisionDetection as systems/avoid.yaml ships it (body 0.3 m,
deceleration 0.5 m/s², space 0.3 m: the shipped split's control side), and the problem says so.

Two more rules for each Urg_to_Obstacles U:
- its own geometry, when no LRF service tells it the scan's steps (the seed's case, no ``services:``):
  urg_res, urg_anglefront and urg_anglemin must place every point of the connected LRFCapture_URG's scan within
  half a step of where the sensor measured it, on the simulated URG's model, or on at least one known model
  (`geometry_problems`); a wrong front rotates every obstacle, a wrong resolution spreads them;
- its blind rule's sector, ±blind_sector around ahead (robot frame), must hold every direction from the sensor
  to the corridor (±45° for the shipped 0.3 m body from the centre), or a cover over the path's edges passes as
  sight. blind_fraction 1 turns the blind rule off, a documented choice (the seed's behaviour): it is logged
  as a warning, not refused, and the sector is then not judged.

What the stack must budget beyond the scan (BS4, issues 9 and 14; each in range on its own, each a collision or a
robot standing for ever):
- the forward need counts what is driven before the stack acts: v·reaction, reaction = a scan period, one context
  period for the scan to be read, and one per connection on the way to the drive whose reader runs before its
  writer in the context's order (`reaction_time`, `order_latency`); each consumer must keep that distance
  beyond the robot: (body_radius − radius) + space + v²/(2·acceleration) − v²/(2·a_drive) ≥ v·reaction, or
  space ≥ v·reaction where no robot is known (`reaction_problems`);
- in a system with the stack, a drive's velocity input is fed only by the stack's stages (`drive_problems`);
- a drive's command_timeout at most the smallest ObstacleMonitor obstacle_timeout (`watchdog_problems`);
- an ObstacleMonitor feeding CollisionDetection sees the path blocked where CollisionDetection stops the robot:
  body_radius + keep_clear ≥ CD's body_radius and body_radius + keep_clear + space ≥ CD's body_radius + space
  (`monitor_problems`);
- without the LRF service, urg_dmin at most the simulated URG's DMIN (`dmin_problems`).

Instances are found by type and by connection, never by name. Where no LRFCapture_URG feeds U (a recorded scan)
the window is unknown and only the range is checked. The window is the one the sensor would publish: start_deg
and end_deg clamped to the URG's field of view (lrf_capture_urg.steps_for_angles), for the simulated URG's model
when a Simulator is in the system, else for every URG model known (UTM-30LX ±135°, URG-04LX ±120°), so that
mode0's −90..270 (a whole turn asked, ±135° given) turned by π is seen to face backwards.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass

from rtcpy import InPort, expand
from rtcpy._system.checks import InstanceView, Problem, SystemView
from rtcpy_idl import IIS, RTC

from .collision_detection import CollisionDetection
from .hokuyo.simulated import MODELS
from .lrf_capture_urg import LRFCapture_URG, steps_for_angles
from .obstacle_avoidance import ObstacleAvoidance
from .obstacle_monitor import ObstacleMonitor
from .path_follower import PathFollower
from .simulator import Simulator
from .urg_to_obstacles import Urg_to_Obstacles

__all__ = [
    "CROSSING_SPEED",
    "REMOTE_CONSUMER",
    "Corridor",
    "Robot",
    "covers",
    "directions",
    "dmin_problems",
    "drive_problems",
    "geometry_problems",
    "monitor_problems",
    "order_latency",
    "reaction_problems",
    "reaction_time",
    "robot_problems",
    "robots",
    "same_device",
    "scan_covers_path",
    "scan_window",
    "speed_bound",
    "watchdog_problems",
]

log = logging.getLogger("rtcpy_components.safety")

DEFAULT_SPEED = 1.0  # [m/s] when no component of the system bounds the speed (the simulated drive's default)
SPEED_BOUNDS = ((PathFollower, "cruise_speed"), (ObstacleAvoidance, "max_speed"))  # velocity sources
PASS_THROUGH = (ObstacleMonitor, CollisionDetection)  # forward or slow the velocity they are given, never raise it
VELOCITY_SINKS = (ObstacleMonitor, CollisionDetection, ObstacleAvoidance, Simulator)  # whose velocity inputs count
# the consumer assumed behind an obstacle list that leaves the process: CollisionDetection as systems/avoid.yaml
# ships it (the shipped split, systems/avoid_split, runs exactly this on its control side)
REMOTE_CONSUMER = CollisionDetection.Config(body_radius=0.3, acceleration=0.5, space=0.3, interval_length=0.3)
FULL_TURN = 360.0
# [m/s] how fast something may enter the path from the side: a person walking briskly (the top of the 1.0-1.5 m/s
# of ordinary walking; ISO 13855 takes 1.6 m/s for a walking approach)
CROSSING_SPEED = 1.5
STEPPED_PERIOD = 0.1  # [s] the period assumed of a stepped context (it has no rate) when the reaction time is judged


@dataclass(frozen=True)
class Corridor:
    """The path ahead a consumer must see: x ∈ [near, far], |y| ≤ half_width [m], robot frame. `side` [m] is
    how far beside it something can be that enters it before the robot has stopped, and `stop_front` [m] where
    the robot's front is when it has stopped (module docstring: the side envelope)."""

    near: float
    far: float
    half_width: float
    side: float = 0.0
    stop_front: float = 0.0

    def corners(self) -> list[tuple[float, float]]:
        w = self.half_width
        return [(self.near, -w), (self.near, w), (self.far, -w), (self.far, w)]

    def contains(self, x: float, y: float) -> bool:
        return self.near < x < self.far and abs(y) < self.half_width

    def envelope(self) -> Envelope:
        """The corridor and what can cross into it while the robot stops (nav2 collision_monitor's polygons are
        the model): a person at lateral distance L enters the path in L / CROSSING_SPEED, and is a danger only
        if the robot's front has not yet passed that x; the time the front takes to reach x grows from 0 at
        `near` to the whole reaction and braking time at `stop_front` and is convex in x (constant speed, then
        braking), so the chord from (near, ±half_width) to (stop_front, ±(half_width + side)), then the full
        width to `far`, bounds that region: a convex hexagon (a rectangle when stop_front ≤ near)."""
        w, wide = self.half_width, self.half_width + self.side
        bend = min(max(self.stop_front, self.near), self.far)
        if self.side <= 0:
            return Envelope(tuple(self.corners()))
        points = [(self.near, -w), (bend, -wide), (self.far, -wide), (self.far, wide), (bend, wide), (self.near, w)]
        return Envelope(tuple(points))


@dataclass(frozen=True)
class Envelope:
    """A convex polygon [m, robot frame]; its corners in order (CCW)."""

    points: tuple[tuple[float, float], ...]

    def corners(self) -> list[tuple[float, float]]:
        return list(self.points)

    def contains(self, x: float, y: float) -> bool:
        """Strictly inside (every edge's cross product positive, CCW order; on an edge counts as outside)."""
        pts = self.points
        signs = [
            (bx - ax) * (y - ay) - (by - ay) * (x - ax)
            for (ax, ay), (bx, by) in zip(pts, pts[1:] + pts[:1], strict=True)
        ]
        return all(v > 0 for v in signs) or all(v < 0 for v in signs)


def speed_bound(view: SystemView) -> float:
    """v [m/s] of the module docstring: the largest bound of the velocity sources, at most the drive's."""
    drives = [float(v.config.max_speed) for v in view.of_type(Simulator)]
    known = [float(getattr(v.config, name)) for cls, name in SPEED_BOUNDS for v in view.of_type(cls)]
    unknown = _unknown_sources(view)
    if unknown:  # a source that says nothing of its speed may go as fast as the drive
        known.append(max(drives) if drives else max([DEFAULT_SPEED, *known]))
    if known and drives:
        return min(max(known), max(drives))
    if known:
        return max(known)
    return max(drives) if drives else DEFAULT_SPEED


def _unknown_sources(view: SystemView) -> list[str]:
    """The out ports (INST.PORT, or another process's) feeding a velocity input of the stack or the drive whose
    instance declares no speed bound (not in SPEED_BOUNDS) and is no pass-through (ObstacleMonitor,
    CollisionDetection only forward or slow down what they are given): a teleop, a constant, a remote process."""
    found = []
    for sink in (v for v in view.instances.values() if issubclass(v.cls, VELOCITY_SINKS)):
        for port in sink.cls.declared_ports():
            if sink.port_type(port) is not IIS.TimedVelocity2D:
                continue
            ref = f"{sink.name}.{port}"
            found += [a for a, b in view.remote if b == ref]
            for source in view.into(ref):
                inst = view.instance(source)
                bounded = inst is not None and issubclass(inst.cls, (*(cls for cls, _ in SPEED_BOUNDS), *PASS_THROUGH))
                if not bounded:
                    found.append(source)
    return found


def covers(window_lo: float, window_width: float, arc_lo: float, arc_width: float) -> bool:
    """Whether the angular window [window_lo, window_lo + window_width] [deg] holds the arc [arc_lo,
    arc_lo + arc_width], angles taken modulo 360: (arc_lo − window_lo) mod 360 + arc_width ≤ window_width."""
    if window_width >= FULL_TURN:
        return True
    return (arc_lo - window_lo) % FULL_TURN + arc_width <= window_width + 1e-9


def directions(sensor: tuple[float, float], corridor: Corridor | Envelope) -> tuple[float, float]:
    """(arc_lo, arc_width) [deg, robot frame] of the directions from `sensor` to the corridor (or envelope): the
    arc spanned by its corners (it is convex, so seen from outside its directions form one arc under 180°,
    bounded by corners); a sensor inside it needs every direction (arc_width 360)."""
    sx, sy = sensor
    if corridor.contains(sx, sy):
        return 0.0, FULL_TURN
    xs = [x for x, _ in corridor.corners()]
    centre = math.degrees(math.atan2(-sy, (min(xs) + max(xs)) / 2 - sx))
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
    """[m] how far ahead `inst` must see obstacles: its type's ``lookahead_needed`` (module docstring); None
    for a type that declares none (it does not stop on obstacles)."""
    hook = getattr(inst.cls, "lookahead_needed", None)
    return None if hook is None else float(hook(inst.config, speed))


def _needs(view: SystemView, u: InstanceView, speed: float, reaction: float) -> list[tuple[Corridor, str]]:
    """(corridor, why) for every consumer of `u`'s obstacles; for a list that leaves the process, the
    REMOTE_CONSUMER's, said so (a connection to another process, or none at all in a system whose ports other
    processes may connect to: systems/avoid_split/sensor.yaml, where the control side makes it); a consumer
    whose configuration has no body_radius is named in the why and given no width (NaN), so that the check
    refuses the system with that reason instead of raising. `reaction` [s]: `reaction_time`."""
    needs = []
    for consumer in _consumers(view, f"{u.name}.obstacle"):
        need = _need(consumer, speed)
        if need is not None:
            who = f"{consumer.name} ({consumer.cls.__name__})"
            needs.append(_corridor(who, consumer.config, need, speed, reaction))
    port = f"{u.name}.obstacle"
    if any(a == port for a, _ in view.remote) or (view.exported and not needs and not view.out_of(port)):
        need = CollisionDetection.lookahead_needed(REMOTE_CONSUMER, speed)
        who = "the consumer in another process (judged as CollisionDetection as systems/avoid.yaml ships it)"
        needs.append(_corridor(who, REMOTE_CONSUMER, need, speed, reaction))
    return needs


def reaction_time(view: SystemView, models: list[str]) -> float:
    """[s] from something entering the scan to the drive acting on it: one scan period of the URG (the slowest
    of `models`), one period of the slowest context for the scan to be read, and one more for each connection
    on the way from the sensor to the drive whose reader runs before its writer (`order_latency`, at least 1:
    the drive's own period; a stepped context counts STEPPED_PERIOD). systems/avoid.yaml, the Simulator first:
    scan + 2 periods; its stages declared downstream-first (BS4 F3): scan + 4 periods."""
    scan = max(MODELS[m].params.scan_period for m in models)
    periods = [1.0 / r if r else STEPPED_PERIOD for r in view.rates.values()] or [STEPPED_PERIOD]
    return scan + (1 + max(1, order_latency(view))) * max(periods)


def order_latency(view: SystemView) -> int:
    """The most periods a scan waits between stages on its way from a sensor (LRFCapture_URG, else
    Urg_to_Obstacles) to a drive (a type with ``declared_robot``) or to the end of the stack: a context runs
    its components in the system file's order, so a connection whose reader runs before its writer (or in
    another context) delivers one period late; the largest count of such connections on a path. Relaxed once per
    instance (Bellman-Ford on the longest path, polynomial whatever the system), each count capped at the number
    of instances: a cycle of connections (which no shipped system has past the drive) counts as that cap."""
    order = {name: i for i, name in enumerate(view.instances)}
    cap = len(order)
    late: dict[str, int] = {v.name: 0 for v in view.of_type(LRFCapture_URG)} or {
        v.name: 0 for v in view.of_type(Urg_to_Obstacles)
    }
    edges = []
    for a, b in view.connections:
        src, dst = view.instance(a), view.instance(b)
        if src is None or dst is None or src.name == dst.name:
            continue
        if getattr(src.cls, "declared_robot", None) is not None:
            continue  # the drive ends a path: what it sends on (its pose, its URG) starts the next cycle
        edges.append((src.name, dst.name, int(src.context != dst.context or order[dst.name] <= order[src.name])))
    for _ in range(cap):
        changed = False
        for a, b, cost in edges:
            if a in late and late.get(b, -1) < min(cap, late[a] + cost):
                late[b] = min(cap, late[a] + cost)
                changed = True
        if not changed:
            break
    return max(late.values(), default=0)


def _corridor(who: str, config: object, need: float, speed: float, reaction: float) -> tuple[Corridor, str]:
    """The consumer's corridor and why. Its side margin: CROSSING_SPEED × (reaction + speed / acceleration), how
    far a walking person comes in the time the stack takes to see, react and brake to a stop at the
    consumer's deceleration (reaction alone for a consumer that declares none)."""
    body = getattr(config, "body_radius", None)
    if not isinstance(body, int | float):
        return Corridor(0.0, 0.0, math.nan), f"{who} needs {need:.3g} m ahead but has no body_radius"
    body = float(body)
    accel = getattr(config, "acceleration", None)
    stopping = speed / float(accel) if isinstance(accel, int | float) and accel > 0 else 0.0
    t = reaction + stopping
    side = CROSSING_SPEED * t
    stop_front = body + speed * reaction + (speed * stopping / 2)  # the front after reaction, then v²/(2a)
    ahead = need + speed * reaction  # the stopping need and what is driven before the stack acts (BS4 F3)
    why = (
        f"{who} must see {need:.3g} m ahead of the robot's centre, {2 * body:.3g} m wide, to stop from {speed:g} m/s, "
        f"plus the {speed * reaction:.3g} m driven in the {reaction:.3g} s the stack takes to act"
    )
    return Corridor(body, max(ahead, body), body, side, stop_front), why


def _beside(corridor: Corridor) -> str:
    """The side envelope's reason, appended to a consumer's why."""
    t = corridor.side / CROSSING_SPEED
    return (
        f", and {corridor.side:.3g} m to each side of it (a person crossing at {CROSSING_SPEED:g} m/s in the "
        f"{t:.3g} s of reaction and braking)"
    )


def scan_covers_path(view: SystemView) -> Iterator[Problem]:
    """The avoid stack's check (module docstring): what the robot is known to be (`robot_problems`), then for
    each Urg_to_Obstacles instance the problems of its geometry, then at most one problem of range, one of
    direction and one of blind sector, for the consumer that needs the most."""
    yield from robot_problems(view)
    speed = speed_bound(view)
    models = _models(view)
    reaction = reaction_time(view, models)
    yield from reaction_problems(view, speed, reaction)
    yield from drive_problems(view)
    yield from watchdog_problems(view)
    yield from monitor_problems(view)
    for u in view.of_type(Urg_to_Obstacles):
        sensor = (u.config.urg_pos_x, u.config.urg_pos_y)
        lrf = _lrf_of(view, u)
        yield from geometry_problems(view, u, lrf)
        yield from dmin_problems(view, u)
        needs = _needs(view, u, speed, reaction)
        widthless = [why for c, why in needs if math.isnan(c.half_width)]
        if widthless:
            yield Problem(u.name, f"the path ahead cannot be judged: {widthless[0]}")
        needs = [(c, why) for c, why in needs if not math.isnan(c.half_width)]
        yield from _worst(p for c, why in needs if (p := _range_problem(u, sensor, c, why)) is not None)
        if lrf is not None:
            yield from _worst(p for c, why in needs if (p := _window_problem(u, lrf, view, sensor, c, why)) is not None)
        _warn_side_envelope(view, u, lrf, sensor, needs)
        yield from _blind_problems(u, sensor, needs)


def _warn_side_envelope(
    view: SystemView,
    u: InstanceView,
    lrf: InstanceView | None,
    sensor: tuple[float, float],
    needs: list[tuple[Corridor, str]],
) -> None:
    """The side envelope (module docstring) is a warning, never a refusal: no consumer acts on what it sees beside
    the path (ObstacleMonitor and CollisionDetection react to obstacles on the arc, none predicts a crosser), so
    a scan that sees the path but not its sides behaves as one that sees both (±46° and ±50° windows at the true
    mount kept the same 0.18 m from a crosser as the full 270°). Logged where the corridor itself is covered."""
    wide = [(c.envelope(), why + _beside(c)) for c, why in needs]
    found = [p for c, why in wide if (p := _range_problem(u, sensor, c, why, "the path ahead and its sides"))]
    if lrf is not None:
        found += [
            p
            for c, why in wide
            if (p := _window_problem(u, lrf, view, sensor, c, why, "the path ahead and its sides lie"))
        ]
    for problem in _worst(iter(found)):
        log.warning(
            "%s (a warning: nothing in the stack acts on obstacles beside the path, so a crosser is met as soon as "
            "they are in it whatever the scan sees beside it)",
            problem,
        )


def _models(view: SystemView) -> list[str]:
    """The URG models to judge: the simulated URG's when a Simulator is in the system, else every known one."""
    return sorted({v.config.urg_model for v in view.of_type(Simulator)}) or sorted(MODELS)


def _lrf_of(view: SystemView, u: InstanceView) -> InstanceView | None:
    """The LRFCapture_URG feeding `u`'s scans, if any."""
    return next((i for ref in view.into(f"{u.name}.urg") if (i := view.instance(ref)) and i.is_a(LRFCapture_URG)), None)


def _blind_problems(
    u: InstanceView, sensor: tuple[float, float], needs: list[tuple[Corridor, str]]
) -> Iterator[Problem]:
    """blind_sector (robot frame, ±blind_sector around ahead) must hold every direction from the sensor to the
    corridor, or a cover over the path's corners passes as sight. blind_fraction 1 turns the blind rule off: a
    documented choice (the seed's behaviour), so it is logged as a warning, never refused, and the sector is then
    not judged."""
    c = u.config
    if c.blind_fraction >= 1.0:
        if needs:
            log.warning(
                "%s: blind_fraction 1 turns the blind-scan rule off: a covered sensor looks like an open field", u.name
            )
        return
    problems = []
    for corridor, why in needs:
        arc_lo, arc_width = directions(sensor, corridor)
        if covers(-c.blind_sector, 2 * c.blind_sector, arc_lo, arc_width):
            continue
        half = max(abs(arc_lo), abs(arc_lo + arc_width)) if arc_width < FULL_TURN else 180.0
        text = (
            f"blind_sector {c.blind_sector:g}° is narrower than the path ahead, at {arc_lo:.4g}°.."
            f"{arc_lo + arc_width:.4g}° (robot frame, 0° ahead, CCW; ±{half:.4g}° needed): a cover over its "
            f"edges would not be seen: {why}"
        )
        problems.append((half - c.blind_sector, Problem(u.name, text, "blind_sector")))
    yield from _worst(iter(problems))


def geometry_problems(view: SystemView, u: InstanceView, lrf: InstanceView | None) -> Iterator[Problem]:
    """Where no LRF service tells Urg_to_Obstacles the scan's steps (the seed's case), its urg_res,
    urg_anglefront and urg_anglemin must say where the connected LRFCapture_URG's points are: for some URG model
    (the simulated one's when a Simulator is in the system, else any known), every point's angle
    (urg_anglemin + i − urg_anglefront)·urg_res [deg] within half a step of the angle the sensor measured it at,
    (first + i − afrt)·360/ares, for i in 0..N−1 (the error is linear in i: its ends bound it)."""
    if lrf is None or view.provider_of(f"{u.name}.LRF") is not None:
        return
    models = _models(view)
    misses = [m for model in models if (m := _geometry_miss(u, lrf, model)) is not None]
    if len(misses) < len(models):
        return
    parameter, text = misses[0]
    others = "".join(f"; {t}" for _, t in misses[1:])
    yield Problem(u.name, f"{text}{others} (no LRF service connected: the configuration places every point)", parameter)


def _geometry_miss(u: InstanceView, lrf: InstanceView, model: str) -> tuple[str, str] | None:
    """(parameter to blame, why) when u's step geometry disagrees with `lrf`'s scan on `model`, else None."""
    c = u.config
    steps = steps_for_angles(MODELS[model].params, float(lrf.config.start_deg), float(lrf.config.end_deg))
    true_res = 360.0 / steps.ares
    errors = [
        (c.urg_anglemin + i - c.urg_anglefront) * c.urg_res - (steps.start + i - steps.afrt) * true_res
        for i in (0, steps.total - 1)
    ]
    if max(abs(e) for e in errors) <= true_res / 2:
        return None
    if abs(c.urg_res - true_res) * (steps.total - 1) > true_res / 2:
        parameter = "urg_res"
    elif c.urg_anglefront != steps.afrt:
        parameter = "urg_anglefront"
    else:
        parameter = "urg_anglemin"
    text = (
        f"urg_res {c.urg_res:g}°, urg_anglefront {c.urg_anglefront}, urg_anglemin {c.urg_anglemin} misplace the "
        f"points of {lrf.name}'s scan on a {model} (start_deg {lrf.config.start_deg:g}, end_deg "
        f"{lrf.config.end_deg:g}: {true_res:.6g}°, front step {steps.afrt}, first step {steps.start}) by up to "
        f"{max(abs(e) for e in errors):.4g}°, more than half a step"
    )
    return parameter, text


def _worst(problems: Iterator[tuple[float, Problem]]) -> Iterator[Problem]:
    """The problem of largest shortfall, if any."""
    found = max(problems, key=lambda p: p[0], default=None)
    if found is not None:
        yield found[1]


def _range_problem(
    u: InstanceView, sensor: tuple[float, float], corridor: Corridor | Envelope, why: str, what: str = "the path ahead"
) -> tuple[float, Problem] | None:
    """max_dist must reach the corridor's farthest corner from the sensor; (shortfall [m], problem) if not."""
    reach = max(math.hypot(x - sensor[0], y - sensor[1]) for x, y in corridor.corners())
    if u.config.max_dist >= reach:
        return None
    text = (
        f"max_dist {u.config.max_dist:g} m is shorter than {reach:.3g} m, the distance from the sensor to the far "
        f"corners of {what}: {why}"
    )
    return reach - u.config.max_dist, Problem(u.name, text, "max_dist")


def scan_window(lrf: InstanceView, model: str) -> tuple[float, float]:
    """(first, width) [deg, from the sensor's front, CCW] of the scan LRFCapture_URG would publish with its
    start_deg/end_deg on a URG `model`: the window as the sensor clamps it (lrf_capture_urg.steps_for_angles)."""
    steps = steps_for_angles(MODELS[model].params, float(lrf.config.start_deg), float(lrf.config.end_deg))
    first = math.degrees(steps.offset) - 90.0
    return first, (steps.total - 1) * math.degrees(steps.resolution)


def _window_problem(
    u: InstanceView,
    lrf: InstanceView,
    view: SystemView,
    sensor: tuple[float, float],
    corridor: Corridor | Envelope,
    why: str,
    what: str = "the path ahead lies",
) -> tuple[float, Problem] | None:
    """The LRF's window, turned by urg_pos_theta, must face the whole corridor (module docstring), on the
    simulated URG's model, or on every model known when no Simulator is in the system; (missing [deg], problem)
    if not."""
    models = _models(view)
    heading = math.degrees(u.config.urg_pos_theta)
    arc_lo, arc_width = directions(sensor, corridor)
    for model in models:
        first, width = scan_window(lrf, model)
        if covers(first + heading, width, arc_lo, arc_width):
            continue
        text = (
            f"the scan faces {first + heading:.4g}°..{first + heading + width:.4g}° (robot frame, 0° ahead, CCW: "
            f"{lrf.name} start_deg {lrf.config.start_deg:g}, end_deg {lrf.config.end_deg:g} on a {model}, turned "
            f"by {u.name} urg_pos_theta {u.config.urg_pos_theta:g} rad) but {what} at "
            f"{arc_lo:.4g}°..{arc_lo + arc_width:.4g}°: {why}"
        )
        if heading and covers(first, width, arc_lo, arc_width):  # facing the path unturned: the heading is to blame
            return arc_width, Problem(u.name, text, "urg_pos_theta")
        return arc_width, Problem(lrf.name, text, "start_deg")
    return None


# -- what the robot is ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Robot:
    """What is true of a robot, each value with where it comes from (for a problem's text).

    radius [m] of its body; max_acceleration [m/s²] and max_turn_acceleration [rad/s²] the drive's (the
    fastest it can brake); sensor the URG's mount (x [m], y [m], θ [rad], robot frame) and sensor_device
    where that URG appears (the device_port LRFCapture_URG opens), when known."""

    source: str
    radius: float
    radius_from: str
    max_acceleration: float
    max_turn_acceleration: float
    drive_from: str
    sensor: tuple[float, float, float] | None = None
    sensor_device: str | None = None
    sensor_from: str = ""

    def __post_init__(self) -> None:
        """Refuse what no robot is (ValueError naming the value): every comparison with NaN is false, so a NaN
        radius or braking made the rules below pass silently (7 problems became 2)."""
        for name, value, where in (
            ("radius", self.radius, self.radius_from),
            ("max_acceleration", self.max_acceleration, self.drive_from),
            ("max_turn_acceleration", self.max_turn_acceleration, self.drive_from),
        ):
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} {value!r} ({where}) is not a finite value above 0")
        if self.sensor is not None and not all(isinstance(v, int | float) and math.isfinite(v) for v in self.sensor):
            raise ValueError(f"sensor mount {self.sensor!r} ({self.sensor_from}) is not finite")


def robots(view: SystemView) -> list[Robot]:
    """The robots the system knows the truth of: each instance whose type declares its robot with a classmethod
    ``declared_robot(config, base_dir) -> Robot | None`` (the Simulator: its world's robot.radius, its drive
    limits, its URG at the robot's centre facing ahead on its urg_device; a real drive whose parameters are the
    robot's measured radius, braking and sensor mount). A robot that cannot be declared (a world that cannot be
    read, a non-finite or non-positive value: Robot refuses it) is left out here and reported by
    robot_problems."""
    return [r for _, r in _declared(view) if isinstance(r, Robot)]


def _declared(view: SystemView) -> Iterator[tuple[InstanceView, Robot | ValueError]]:
    """(instance, its declared robot or why it could not be declared) for every type with ``declared_robot``."""
    for v in view.instances.values():
        hook = getattr(v.cls, "declared_robot", None)
        if hook is None:
            continue
        try:
            robot = hook(v.config, v.base_dir)
        except ValueError as e:
            yield v, e
            continue
        if robot is not None:
            yield v, robot


def robot_problems(view: SystemView) -> Iterator[Problem]:
    """The stack's assumptions against each robot of `robots` (issue 9: each in range, each one a collision):
    - body_radius of every consumer (CollisionDetection, ObstacleMonitor, ObstacleAvoidance) at least the
      robot's radius (a smaller one lets obstacles reach the body);
    - acceleration of every consumer at most the drive's max_acceleration (and ObstacleAvoidance's
      turn_acceleration at most max_turn_acceleration): the stack stops in v²/(2a), the drive in v²/(2·a_drive);
    - the mount of every Urg_to_Obstacles reading the robot's URG (its LRFCapture_URG's device_port is the
      sensor's device): an obstacle at max_dist is placed |Δp| + 2·max_dist·sin(|Δθ|/2) [m] from where it is;
      that must stay within the margin the stack keeps beyond the robot, min(body_radius) − radius."""
    consumers = [v for v in view.instances.values() if getattr(v.cls, "lookahead_needed", None) is not None]
    found = []
    for v, robot in _declared(view):
        if isinstance(robot, ValueError):
            yield Problem(v.name, f"its declared robot cannot be judged against: {robot}")
        else:
            found.append(robot)
    for robot in found:
        for c in consumers:
            yield from _assumption_problems(c, robot)
        bodies = [float(b) for c in consumers if isinstance(b := getattr(c.config, "body_radius", None), int | float)]
        margin = max(0.0, min(bodies, default=robot.radius) - robot.radius)
        for u in view.of_type(Urg_to_Obstacles):
            problem = _mount_problem(view, u, robot, margin)
            if problem is not None:
                yield problem


def _assumption_problems(c: InstanceView, robot: Robot) -> Iterator[Problem]:
    """A consumer's body and braking against the robot's (robot_problems)."""
    body = getattr(c.config, "body_radius", None)
    if isinstance(body, int | float) and body < robot.radius:
        yield Problem(
            c.name,
            f"body_radius {body:g} m is below the robot's radius {robot.radius:g} m ({robot.radius_from}): "
            f"obstacles would be let within the robot's own body",
            "body_radius",
        )
    accel = getattr(c.config, "acceleration", None)
    if isinstance(accel, int | float) and accel > robot.max_acceleration:
        yield Problem(
            c.name,
            f"acceleration {accel:g} m/s² is more than the drive brakes: max_acceleration "
            f"{robot.max_acceleration:g} m/s² ({robot.drive_from}); the stack would stop in v²/(2·{accel:g}), "
            f"the robot needs v²/(2·{robot.max_acceleration:g})",
            "acceleration",
        )
    turn = getattr(c.config, "turn_acceleration", None)
    if isinstance(turn, int | float) and turn > robot.max_turn_acceleration:
        yield Problem(
            c.name,
            f"turn_acceleration {turn:g} rad/s² is more than the drive turns: max_turn_acceleration "
            f"{robot.max_turn_acceleration:g} rad/s² ({robot.drive_from})",
            "turn_acceleration",
        )


def same_device(a: str, b: str) -> bool:
    """Whether two device names are one device: compared as resolved paths (`expand`, then `os.path.realpath`,
    relative to the working directory both are opened from), so a relative path, `..`, `./` or a link to it is
    the same device and does not skip the mount rule. In-process names (`mem:…`) resolve alike on both sides."""
    return os.path.realpath(expand(a)) == os.path.realpath(expand(b))


def _mount_problem(view: SystemView, u: InstanceView, robot: Robot, margin: float) -> Problem | None:
    """Urg_to_Obstacles' declared mount against the robot's sensor, when `u` reads that sensor."""
    lrf = _lrf_of(view, u)
    if robot.sensor is None or robot.sensor_device is None or lrf is None:
        return None
    if not same_device(str(lrf.config.device_port), robot.sensor_device):
        return None
    c = u.config
    x, y, th = robot.sensor
    turn = abs(math.remainder(c.urg_pos_theta - th, 2 * math.pi))
    off = math.hypot(c.urg_pos_x - x, c.urg_pos_y - y) + 2 * c.max_dist * math.sin(turn / 2)
    if off <= margin + 1e-9:
        return None
    blamed = (
        "urg_pos_theta"
        if 2 * c.max_dist * math.sin(turn / 2) >= math.hypot(c.urg_pos_x - x, c.urg_pos_y - y)
        else ("urg_pos_x" if abs(c.urg_pos_x - x) >= abs(c.urg_pos_y - y) else "urg_pos_y")
    )
    return Problem(
        u.name,
        f"the mount urg_pos_x {c.urg_pos_x:g} m, urg_pos_y {c.urg_pos_y:g} m, urg_pos_theta {c.urg_pos_theta:g} rad "
        f"is not the sensor's: {robot.sensor_from} ({x:g} m, {y:g} m, {th:g} rad); an obstacle at max_dist "
        f"{c.max_dist:g} m is placed up to {off:.3g} m from where it is, more than the {margin:.3g} m the stack "
        f"keeps beyond the robot (the smallest body_radius less the robot's radius {robot.radius:g} m)",
        blamed,
    )


# -- what the stack must budget beyond the scan (BS4 F1, F3, F4, F5, F7) ---------------------------------------
STACK = (ObstacleMonitor, CollisionDetection, ObstacleAvoidance)  # the stages; their velocity outputs may drive


def dmin_problems(view: SystemView, u: InstanceView) -> Iterator[Problem]:
    """urg_dmin against the simulated URG's DMIN, where no LRF service tells Urg_to_Obstacles the device's own
    (the seed's wiring): every range under urg_dmin is taken for an error code, so a urg_dmin above the sensor's
    DMIN drops the real ranges between them (BS4 F1: 1000 mm, a 2 cm pole on the path vanished and was hit; its
    bound is now scip.DMIN_MAX_MM). Below the DMIN it only lets the device's codes DMIN−1.. through as near
    obstacles, which stop the robot (the seed's 20 mm on a UTM-30LX, 23 mm): not refused."""
    sims = view.of_type(Simulator)
    if not sims or view.provider_of(f"{u.name}.LRF") is not None:
        return
    model = min(sorted({s.config.urg_model for s in sims}), key=lambda m: MODELS[m].params.dmin)
    dmin = MODELS[model].params.dmin
    if u.config.urg_dmin > dmin:
        yield Problem(
            u.name,
            f"urg_dmin {u.config.urg_dmin} mm is above the simulated {model}'s DMIN {dmin} mm: its ranges from "
            f"{dmin} to {u.config.urg_dmin - 1} mm would be taken for error codes and the obstacles there dropped "
            f"(no LRF service connected to give the device's DMIN)",
            "urg_dmin",
        )


def reaction_problems(view: SystemView, speed: float, reaction: float) -> Iterator[Problem]:
    """What is driven before the stack acts, v·reaction [m] (`reaction_time`, with the order's latency), must lie
    within what each consumer keeps beyond each known robot (`robots`): a consumer stops the robot `space` short
    of contact at its body_radius, braking at its acceleration, while the robot brakes at the drive's a_drive
    from its radius:

        (body_radius − radius) + space + v²/(2·acceleration) − v²/(2·a_drive) ≥ v·reaction

    (BS4 F3: body_radius = radius, acceleration = a_drive, space 0 were each at their bound and 1.2 m/s hit a
    pole ahead: 9 cm driven in the 0.075 s before the stack could act). Without a known robot the radius and
    a_drive are the user's measurements (README), as for the other robot rules: not judged."""
    found = robots(view)
    for c in (v for v in view.instances.values() if getattr(v.cls, "lookahead_needed", None) is not None):
        values = [getattr(c.config, n, None) for n in ("body_radius", "space", "acceleration")]
        if not all(isinstance(x, int | float) for x in values):
            continue
        body, space, accel = (float(x) for x in values)  # type: ignore[arg-type]
        driven = speed * reaction
        for robot in found:
            slack = speed**2 / (2 * accel) - speed**2 / (2 * robot.max_acceleration)
            kept = body - robot.radius + space + slack
            if kept + 1e-9 >= driven:
                continue
            yield Problem(
                c.name,
                f"body_radius {body:g} m less the robot's radius {robot.radius:g} m ({robot.radius_from}), plus space "
                f"{space:g} m, plus the braking slack {slack:.3g} m (acceleration {accel:g} against the drive's "
                f"{robot.max_acceleration:g} m/s²): {kept:.3g} m is less than the {driven:.3g} m driven at "
                f"{speed:g} m/s in the {reaction:.3g} s the stack takes to act (a scan period and "
                f"{round((reaction - _scan_of(view)) / _period_of(view))} context periods, with the execution "
                f"order): the robot would reach the obstacle before it stops",
                "space",
            )
            break


def _scan_of(view: SystemView) -> float:
    return max(MODELS[m].params.scan_period for m in _models(view))


def _period_of(view: SystemView) -> float:
    return max([1.0 / r if r else STEPPED_PERIOD for r in view.rates.values()] or [STEPPED_PERIOD])


def _drives(view: SystemView) -> list[InstanceView]:
    """The drives: instances of a type that declares its robot (``declared_robot``: the Simulator, a real drive)."""
    return [v for v in view.instances.values() if getattr(v.cls, "declared_robot", None) is not None]


def drive_problems(view: SystemView) -> Iterator[Problem]:
    """In a system that holds the stack, the drive is commanded only through it: every source of a drive's
    velocity input (a TimedVelocity2D in port of a type with ``declared_robot``) must be a stage of the stack
    (ObstacleMonitor, CollisionDetection, ObstacleAvoidance: nav2's collision_monitor is likewise the last stage
    before cmd_vel) or a filter whose every velocity input is fed only so (`_through_stack`). A type that declares
    no ports (a legacy OpenRTM component, examples/legacy_avoid: its ports appear when it runs) cannot be judged:
    it is taken as a stage, with a warning. A second driver beside them (BS4 F4: PathFollower0.vel →
    Simulator0.vel, in the file or by `rtcpy con`) reaches the same buffer as the STOP zero, and the robot drove
    into the person. A source in another process cannot be told apart and is refused too. A system without the
    stack (a bare simulator, a teleop test) is not judged: nothing stands between its source and the drive."""
    if not any(issubclass(v.cls, STACK) for v in view.instances.values()):
        return
    for drive in _drives(view):
        for port in _velocity_inputs(drive):
            ref = f"{drive.name}.{port}"
            for source in [*view.into(ref), *(a for a, b in view.remote if b == ref)]:
                if _through_stack(view, source, frozenset()):
                    continue
                yield Problem(
                    drive.name,
                    f"{source} drives {ref} past the stack: in a system with ObstacleMonitor, CollisionDetection "
                    f"or ObstacleAvoidance the drive takes velocities only through them, else a command reaches "
                    f"the robot that nothing has judged against the obstacles",
                    port,
                )


def _velocity_inputs(inst: InstanceView) -> list[str]:
    """The TimedVelocity2D in ports `inst`'s type declares."""
    return [
        p
        for p, decl in inst.cls.declared_ports().items()
        if isinstance(decl, InPort) and inst.port_type(p) is IIS.TimedVelocity2D
    ]


def _through_stack(view: SystemView, source: str, seen: frozenset[str]) -> bool:
    """Whether every command from the out port `source` has passed a stage of the stack: `source` is a stage's,
    or its instance has velocity inputs, each fed only by such ports (a cycle or a remote end: no)."""
    inst = view.instance(source)
    if inst is None or "/" in source or inst.name in seen:
        return False
    if issubclass(inst.cls, STACK):
        return True
    if not inst.cls.declared_ports():  # a legacy OpenRTM component: its ports appear only when it runs
        log.warning("%s drives a drive through ports it does not declare: whether it judges obstacles is not known "
                    "to the check", inst.name)  # fmt: skip
        return True
    inputs = [f"{inst.name}.{p}" for p in _velocity_inputs(inst)]
    feeds = [(ref, view.into(ref)) for ref in inputs]
    if not feeds or any(not into or any(b == ref for _, b in view.remote) for ref, into in feeds):
        return False
    return all(_through_stack(view, a, seen | {inst.name}) for _, into in feeds for a in into)


def watchdog_problems(view: SystemView) -> Iterator[Problem]:
    """A drive's command_timeout [s] (how long it follows its last command, the watchdog) at most the smallest
    ObstacleMonitor obstacle_timeout [s] (how long the stack itself goes on without fresh obstacles before it
    stops): the stack declares there how long a command may stay unjudged; a drive that keeps following one
    longer outlives the stack's own bound when a stage stops commanding (deactivated, in ERROR, its process
    gone). BS4 F5: 10 s, CollisionDetection0 deactivated, the robot drove 4 m into the person; at the shipped
    0.5 s against 0.5 s it stops 0.2 m later. A time, not a distance: it holds whatever the speed, and the
    monitor's own fail-safe is judged by the same number."""
    monitors = view.of_type(ObstacleMonitor)
    if not monitors:
        return
    bound = min(float(m.config.obstacle_timeout) for m in monitors)
    owner = min(monitors, key=lambda m: float(m.config.obstacle_timeout)).name
    for drive in _drives(view):
        timeout = getattr(drive.config, "command_timeout", None)
        if isinstance(timeout, int | float) and timeout > bound + 1e-9:
            yield Problem(
                drive.name,
                f"command_timeout {timeout:g} s is longer than {owner}'s obstacle_timeout {bound:g} s: when a stage "
                f"of the stack stops commanding, the drive would follow its last command longer than the stack "
                f"goes without fresh obstacles before it stops",
                "command_timeout",
            )


def monitor_problems(view: SystemView) -> Iterator[Problem]:
    """The monitor must see the path blocked where the stop side stops the robot (BS4 F7): CollisionDetection
    brakes to a standstill `space` short of contact at its body_radius; the monitor calls the path blocked (STOP,
    WAITING, then AVOID) when, at the standstill's command, contact at R_m = body_radius + keep_clear lies within
    its space. The free arc length is 1-Lipschitz in the contact radius, so that holds for every obstacle when

        R_m ≥ CD.body_radius   and   R_m + space ≥ CD.body_radius + CD.space

    for each ObstacleMonitor whose out_vel_stp feeds a CollisionDetection. Otherwise the robot stands before the
    obstacle in WARNING or RUNNING for ever, silently (ObstacleMonitor space 0.1, keep_clear 0 against 0.3). A
    commanded speed above zero widens the monitor's zone (v²/(2a)) and often hides the gap, but a path follower
    slowing to a waypoint does not, so the rule is at a standstill's command."""
    for m in view.of_type(ObstacleMonitor):
        mc = m.config
        reach = float(mc.body_radius) + float(mc.keep_clear)
        for target in view.out_of(f"{m.name}.out_vel_stp"):
            cd = view.instance(target)
            if cd is None or not cd.is_a(CollisionDetection):
                continue
            cc = cd.config
            if reach + 1e-9 < cc.body_radius:
                text = (
                    f"body_radius {mc.body_radius:g} m + keep_clear {mc.keep_clear:g} m is less than {cd.name}'s "
                    f"body_radius {cc.body_radius:g} m: an obstacle beside the path that {cd.name} stops for is not on "
                    f"the monitor's, and the robot stands before it without STOP, WAITING or AVOID"
                )
                yield Problem(m.name, text, "body_radius")
            elif reach + mc.space + 1e-9 < cc.body_radius + cc.space:
                text = (
                    f"body_radius {mc.body_radius:g} m + keep_clear {mc.keep_clear:g} m + space {mc.space:g} m is less "
                    f"than {cd.name}'s body_radius {cc.body_radius:g} m + space {cc.space:g} m: {cd.name} stops the "
                    f"robot where the monitor does not see the path blocked, and it stands there in WARNING without "
                    f"STOP, WAITING or AVOID"
                )
                yield Problem(m.name, text, "space")
