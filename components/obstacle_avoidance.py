"""ObstacleAvoidance (回避行動コンポーネント, seed 3.5; the seed spells the class ObstacleAvidance):
a velocity that avoids the obstacles, close to the commanded one, reachable and always stoppable.

Ports (seed 3.5.3; the skeleton is rtcpy_components.velocity.VelocityFilter)
    in_vel     InPort   IIS::TimedVelocity2D  target velocity
    obstacles  InPort   RTC::TimedObstacles   obstacle circles in the robot frame
    out_vel    OutPort  IIS::TimedVelocity2D  avoidance velocity (with in_vel's time stamp)

Configuration (seed 3.5.4): body_radius 0.1 [m], speed_weight 0.3, turn_weight 0.3, length_weight 0.3,
interval_length 0.3 [m], space 0.5 [m], acceleration 0.1 [m/s²]; extensions: max_speed 0.5 [m/s],
max_turn_rate 1.0 [rad/s], turn_acceleration 1.0 [rad/s²], predict_time 3.0 [s] (the seed's 数秒間),
speed_samples 20, turn_samples 20, stuck_timeout 10.0 [s]. Bounds, units and descriptions: `Config`; the pure
functions take them as one `AvoidanceParams` (`AvoidanceParams.of(config)`).

Algorithm (`plan_velocity(vx_cmd, va_cmd, obstacles, AvoidanceParams, last=, dt=)`; `choose_velocity` gives
its velocity), spec 3.5
0. A backward command (vx < 0) is never driven: its vx is taken as 0 (the URG sees nothing behind; below).
   More obstacles than a cycle can check are first merged into conservative circles (bounded work, below).
1. If the command goes forward and its arc is free over max(vx·predict_time, vx²/(2a) + space) with
   clearance body_radius + space, output it (the stopping need too: a short predict_time must not pass a
   command the robot cannot stop from). So is a command to turn in place (it sweeps nothing), unless the
   robot is escaping (below).
2. Otherwise search the dynamic window around the last output: vx ∈ [last_vx − a·dt, last_vx + a·dt] ∩
   [0, max_speed], va ∈ [last_va − α·dt, last_va + α·dt] ∩ [−max_turn_rate, max_turn_rate]
   (a = acceleration, α = turn_acceleration, dt the cycle time), on a speed_samples × turn_samples grid
   plus the command clipped to the window.
3. Judge each forward pair (vx > 0) with the exact arc model (rtcpy_components.geometry):
   admissible: the robot can stop before contact on the pair's arc, vx²/(2a) + space ≤ s_free (the seed's
   rule); open: admissible, and so is its probe (max(vx, max_speed/2), va), the arc it turns into at half
   speed or more. A crawl on a tight circle never meets anything, which says nothing about the way ahead:
   only open pairs lead somewhere. In this order:
   a. "arc": the best pair open with room, contact at body_radius + space + r (obstacles already that close:
      never closer than now, less 1 mm; geometry.relax_overlaps);
   b. "room": nothing is open with room but the robot has room (no obstacle within body_radius + space + r):
      keep it. Moving, brake as hard as the window allows on the arc with the longest free length with room;
      standing, turn in place toward the nearest heading free with room (5 at body_radius + space). At most
      ROOM_TURNS = 2 such turns without new ground (Progress.ground: the count starts afresh when the avoidance
      has got interval_length farther from where it began; a turn is a new one after interval_length driven
      since the last one counted, so one broken by a crawl or a cycle of braking counts once and crawls between
      turns add up), none while stuck (Progress.stuck), and none once (c) has been chosen until an arc
      is open with room again: in front of a gap narrower than the room, keeping it would go round for ever
      (turn away, the path follower turns back, brake, ...), and the body-only tier threads the gap; turns that
      lead on are what keeping the room is for (a count per avoidance gave it up in posts_g120_s3 and s4,
      0.097 m, where the path follower turned the robot back toward the goal between two of them);
   c. "tight": the best pair open with the body itself, contact at body_radius + r (obstacles already within
      it: never closer than now). The relaxation is what lets a robot whose inflated body overlaps an obstacle
      move away from it: the exact model alone blocks every arc from there, which was issue 14's deadlock.
   Issue 14's margin: (a) once let each call come space/3 closer inside the room, so the room was spent a few
   millimetres a cycle, and without (b) the robot drove on a pair admissible with room until, the sensor a
   cycle late, none was, then on body-only arcs past the post (0.09 m of clearance with the shipped 0.3 m body).
4. Score each open pair with terms normalised to [0, 1]:
   speed   = vx / max_speed                                   (回避優先: keep speed, turn away)
   heading = 1 − |va − va_cmd| / (2·max_turn_rate)             (減速優先: keep the direction, slow down;
             va_cmd clipped to ±max_turn_rate, which changes no choice and keeps the term in [0, 1])
   length  = min(s_room, L) / L,  L = max_speed·predict_time   (安全優先: long free paths; s_room the free
             length of the probe with room, so that arcs grazing an obstacle score low)
   and output the pair maximising speed_weight·speed + turn_weight·heading + length_weight·length
   (ties: the first in grid order, so the result is deterministic). Turning in place scores as its probe; when
   it scores best, the way out (5) says which way.
5. The way out. No forward pair is open and the robot can stand this cycle (the window reaches vx = 0): turn
   in place, which a circular body can always do without touching anything, toward the heading ψ* of
   `freest_heading`: the least turning to a heading whose straight path is free (with the body itself) for
   the half-speed stopping need plus interval_length, or at least the stopping need; at
   |va| = min(max_turn_rate, √(2·α·|ψ*|)) within the window (as fast as allowed, stopping at ψ*). A turn under
   way keeps its side while that side has such a heading (no dithering). No heading in view is free: spin at
   max_turn_rate (nav2's Spin), so what the sensor cannot see comes into view. The turn is toward the way out,
   not toward the command: the command's side is only the tie-break.
6. No forward pair is open and the robot is too fast to stand this cycle: brake as hard as the window allows
   (vx = v_lo), steering on the best admissible arc at that speed; if none is admissible (too fast to stop in
   time), keep the last curvature.
7. A non-finite command or obstacle value is a stop, (0, 0) (the component drops such circles and counts them
   before they get here: rtcpy_components.velocity).

The component (`ObstacleAvoidance`) adds what needs memory:
- escaping: after a way-out turn (5), until the robot has driven interval_length, a command to turn in place is
  not passed through (1): the path follower would turn the robot straight back into what it turned away from
  (pure pursuit turns in place beyond its turn_in_place angle); the window search, whose heading term still
  pulls toward the command, decides;
- stuck: avoiding for stuck_timeout without ever getting interval_length away from where the robot was then, or
  for twice that without getting interval_length farther from where the avoidance began (no new ground; its
  outputs dead-reckoned: turning in place, crawling, to and fro or round in small circles; the record starts
  afresh with each avoidance, and an episode ends with its avoidance: no command for RESUME_AFTER; O(1) work
  per cycle whatever stuck_timeout, `Progress`) is reported, never silent: a `stuck` event (in `rtcpy run`'s
  report and log), a warning in the log, STUCK in the status line, `stuck` in extra_status, and the episodes
  [start, end] in the report (`avoidance.stuck`), with how many outputs each branch gave (`avoidance.plans`).
  The default 10 s is waittime + 5 s of the seed's defaults: the seed's behaviour, made visible.

No reversing, ever: the seed's URG covers 270° in front (±135°) and nothing behind, so a path backward would be
driven blind, and the way out (5) never needs one: turning in place always exists. A command with vx < 0 is
refused that way too (0): the seed's path generator never sends one, and one that did would get its turn rate
in place, never the reverse. (nav2's BackUp recovery
checks its path against a costmap that remembers what was seen; these components remember no obstacle.)

Bounded work: each arc is checked against at most MAX_NEAREST = 1024 obstacles, the nearest ones, with the
free length capped conservatively where the others begin (geometry.nearest_obstacles). A call checks at most
4·(S·T + 1) + 2·(T + 1) arcs (each pair's probe and own arc, with room and with the body, the later checks
only against obstacles within the stopping need and only until the best-scoring open pair is found; the braking
row, with room and with the body), plus one pass over the list for the command's own arc and, in the way out
(with room, then with the body), at most 2 × 55 headings × the list
(S, T the sample counts, at most MAX_SAMPLES = 24 each). Past obstacle_budget(S, T) circles (WORK_BUDGET // the
arcs and headings a call may check, with the way out's), the obstacles beyond the farthest any check of the call
looks (`call_reach`) are left out, and the rest, if still too many, merged into that many conservative
circles (`merge_obstacles`: each one inside a merged circle, none dropped, none that the body overlaps; when that
cannot be done, brake), so a call hands the geometry at most WORK_BUDGET = 800,000 (arc, obstacle) pairs.
Measured on this project's shared 2-core machine (`python -m bench dwa`, 1081 obstacles, 20 × 20, moving): about
0.26 ms on the corridor scene, 0.37 ms with walls close on three sides, 0.6 ms in a dense field, 0.8 ms at worst
from standstill (issue 13: each geometry call costs a few dozen array operations whatever its size, so a call
hands the geometry few batches: a small batch's probes and own arcs together, the best candidate alone first,
every probe at once when all are floored at half speed; and every array operation counts). Before the
bound, speed_samples = 100 000 took 3.5 s and 2.7 GB per call.

Decisions where the seed is silent: no reverse driving (above); the dynamic window is around the last output,
and a new avoidance (no input for RESUME_AFTER = 0.25 s, as after ObstacleMonitor's WAITING) starts from
standstill (0, 0), since the component has no odometry input; interval_length is the unit of progress (the
way out's extra free length, escaping, stuck); before the first obstacle list the output is zero velocity.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from rtcpy import ConfigModel, PeriodicExecutionContext, param

from .geometry import (
    free_arc_length,
    free_arc_lengths,
    free_ray_lengths,
    nearest_obstacles,
    relax_overlaps,
    stopping_distance,
)
from .velocity import VelocityFilter

__all__ = [
    "AvoidanceParams",
    "ObstacleAvoidance",
    "Plan",
    "choose_velocity",
    "dynamic_window",
    "freest_heading",
    "plan_velocity",
]

RESUME_AFTER = 0.25  # [s] without input: the next input starts a new avoidance from standstill
DEFAULT_RATE = 40.0  # [Hz] the cycle assumed when the context has no rate (a stepped context)
MAX_SAMPLES = 24  # per axis of the velocity grid (module docstring: bounded work)
MAX_NEAREST = 1024  # obstacles each velocity pair is checked against (module docstring: bounded work)
BATCHES: tuple[int, ...] = (1,)  # `_best_open` judges the best candidate alone, then all the others
FEW_ARCS = 32  # arcs up to which a batch is computed as it is, repeats and all (`_distinct_free`)
SENSOR_HALF_FOV = math.radians(135.0)  # the seed's URG sees ±135°: no heading beyond is known to be free
HEADING_STEP = math.radians(5.0)  # the headings compared by `freest_heading`
MARK_EVERY = 0.1  # [s] how often Progress keeps the dead-reckoned position, at least
MARKS = 64  # positions Progress keeps per stuck_timeout, at most (its work per cycle is O(1))
ROAM_TIMEOUTS = 2  # Progress: no new ground for this many stuck_timeouts is stuck (roaming)
ROOM_TURNS = 2  # turns in place to keep the room without new ground, at most (then the body-only tier threads)
KINDS = ("command", "arc", "room", "tight", "brake", "rotate")


@dataclass(frozen=True)
class Plan:
    """A chosen velocity and how it was chosen (module docstring, steps 1–6): "command" (the free command,
    unchanged), "arc" (the best pair open with room), "room" (braking, or turning in place toward a heading
    free with room, to keep the room), "tight" (the best pair open with the body's own clearance,
    or, too fast to stand and nothing open, braking on an admissible arc), "brake" (nothing admissible: the
    strongest braking on the last curvature) or "rotate" (the way out: turning in place toward `heading` [rad],
    ±π for a spin)."""

    vx: float
    va: float
    kind: str
    heading: float = 0.0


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


def freest_heading(
    obstacles: np.ndarray,
    body_radius: float,
    needs: tuple[float, ...],
    prefer: float = 0.0,
    ahead: bool = True,
) -> tuple[float, bool, np.ndarray, np.ndarray]:
    """The heading to turn to when no forward arc is open: (ψ* [rad], whether it meets a need, headings, L).

    Headings ψ every HEADING_STEP within the sensor's ±SENSOR_HALF_FOV (nothing is known beyond; without
    `ahead`, ψ = 0 is left out); L(ψ) = free length of the straight path from where the robot stands
    (geometry.free_ray_lengths, contact at body_radius + r, overlaps relaxed: never closer than now), capped at
    the longest need. A heading is open at a need n when L(ψ) ≥ n; for the first of `needs` (longest first)
    that some heading meets, ψ* is the open heading that needs the least turning, on a tie (±ψ) the side of
    `prefer` (left when 0); when none meets any need, the freest one (largest L). So the robot turns away from
    what is near, to the nearest way out."""
    headings, order = _headings(1.0 if prefer >= 0 else -1.0, ahead)
    obs = relax_overlaps(obstacles, body_radius)
    cap = max(needs)  # beyond the longest need no length matters: farther obstacles are left out, L capped
    obs = np.compress(np.hypot(obs[:, 0], obs[:, 1]) - obs[:, 2] - body_radius <= cap, obs, axis=0)
    free = np.minimum(free_ray_lengths(headings, obs, body_radius), cap)
    for need in needs:
        ok = np.flatnonzero(free[order] >= need)
        if ok.size:
            return float(headings[order[ok[0]]]), True, headings, free
    return float(headings[int(np.argmax(free))]), False, headings, free


@functools.cache
def _headings(side: float, ahead: bool) -> tuple[np.ndarray, np.ndarray]:
    """`freest_heading`'s headings and their order (least turning, then `side`, ±1), which depend on nothing
    else: built once per (side, ahead), read-only."""
    steps = round(SENSOR_HALF_FOV / HEADING_STEP)
    headings = HEADING_STEP * np.arange(-steps, steps + 1)  # (ψ = 0 exactly)
    if not ahead:
        headings = headings[np.abs(headings) > HEADING_STEP / 2]
    order = np.lexsort((-side * headings, np.round(np.abs(headings), 9)))  # least turning, then the side
    headings.setflags(write=False)
    order.setflags(write=False)
    return headings, order


@dataclass(frozen=True)
class AvoidanceParams:
    """ObstacleAvoidance's configuration as the pure functions take it: the one list of the values
    `plan_velocity` needs (units and meaning: `ObstacleAvoidance.Config`), built from a Config by `of`."""

    body_radius: float  # [m]
    speed_weight: float
    turn_weight: float
    length_weight: float
    interval_length: float  # [m]
    space: float  # [m]
    acceleration: float  # [m/s²]
    max_speed: float  # [m/s]
    max_turn_rate: float  # [rad/s]
    turn_acceleration: float  # [rad/s²]
    predict_time: float  # [s]
    speed_samples: int
    turn_samples: int

    @classmethod
    def of(cls, config: Any) -> AvoidanceParams:
        """The parameters of a Config (or anything with these attributes)."""
        return cls(**{f.name: getattr(config, f.name) for f in fields(cls)})

    @property
    def margin(self) -> float:
        """[m] the clearance "with room": body_radius + space."""
        return self.body_radius + self.space

    @property
    def reach(self) -> float:
        """[m] the longest free length the length term counts: max_speed · predict_time."""
        return self.max_speed * self.predict_time

    def need(self, v: np.ndarray | float) -> Any:
        """[m] the seed's stopping need of speed v [m/s]: v²/(2·acceleration) + space."""
        return v * v / (2 * self.acceleration) + self.space

    @property
    def needs(self) -> tuple[float, float]:
        """[m] what makes a heading a way out (step 5): the half-speed stopping need + interval_length, or it."""
        half = float(self.need(self.max_speed / 2))
        return half + self.interval_length, half


def plan_velocity(
    vx_cmd: float,
    va_cmd: float,
    obstacles: np.ndarray,
    params: AvoidanceParams,
    *,
    last: tuple[float, float],
    dt: float,
    escaping: bool = False,
    keep_room: bool = True,
) -> Plan:
    """The avoidance velocity and how it was chosen (module docstring, steps 0–7). `escaping`: a way-out turn
    was made and the robot has not yet driven away from it, so a command to turn in place is not followed
    blindly. `keep_room`: keep the room the robot has (_Window.keep_room); the component gives it up after
    ROOM_TURNS turns for it in one avoidance."""
    obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if not (math.isfinite(vx_cmd) and math.isfinite(va_cmd) and np.isfinite(obstacles).all()):
        return Plan(0.0, 0.0, "brake")  # 7
    bounded = bounded_obstacles(
        obstacles, body_radius=params.body_radius, speed_samples=params.speed_samples,
        turn_samples=params.turn_samples, reach=call_reach(vx_cmd, params),
    )  # fmt: skip
    if bounded is None:  # more obstacles hug the body than a cycle can check
        return crowded_brake(last, dt, params)
    obstacles = bounded
    dist = np.hypot(obstacles[:, 0], obstacles[:, 1])  # |O| [m], which steps 1–4 filter by (computed once)
    vx_cmd = max(vx_cmd, 0.0)  # 0. never reverse: the sensor sees nothing behind
    if _command_is_free(vx_cmd, va_cmd, obstacles, params, escaping, dist):
        return Plan(vx_cmd, va_cmd, "command")  # 1
    window = _Window(vx_cmd, va_cmd, obstacles, params, last, dt, dist)  # 2, 4
    return (
        window.open_pair(params.margin, "arc")  # 3, with room
        or (window.keep_room() if keep_room else None)  # 3, keeping the room the robot has
        or window.open_pair(params.body_radius, "tight")  # 3, with the body
        or window.last_resort()  # 5, 6
    )


def _command_is_free(
    vx: float, va: float, obstacles: np.ndarray, p: AvoidanceParams, escaping: bool, dist: np.ndarray | None = None
) -> bool:
    """Step 1: a forward command whose arc is free over max(vx·predict_time, vx²/(2a) + space) with contact at
    body_radius + space + r (a short predict_time must not pass a command the robot cannot stop from), or one
    to turn in place unless escaping. Only obstacles within the horizon can shorten it. `dist`: the
    obstacles' |O| [m] when known."""
    if vx == 0 and escaping:
        return False
    horizon = max(vx * p.predict_time, vx * vx / (2 * p.acceleration) + p.space)
    if dist is None:
        dist = np.hypot(obstacles[:, 0], obstacles[:, 1])
    reach = dist - obstacles[:, 2]  # ≤ any arc's way to each obstacle
    return free_arc_length(vx, va, obstacles.compress(reach <= horizon + p.margin, axis=0), p.margin) > horizon


class _Window:
    """The dynamic window of one call (step 2) with its pairs (v, w), their probes, stopping needs and scores
    (step 4), and the ways of choosing among them (steps 3, 5, 6), tried in plan_velocity's order."""

    def __init__(
        self,
        vx_cmd: float,
        va_cmd: float,
        obstacles: np.ndarray,
        p: AvoidanceParams,
        last: tuple[float, float],
        dt: float,
        dist: np.ndarray | None = None,
    ) -> None:
        """`dist`: the obstacles' |O| [m] when the caller has them."""
        self.p, self.obstacles, self.last, self.va_cmd = p, obstacles, last, va_cmd
        self.v_lo, v_hi, self.w_lo, self.w_hi = dynamic_window(
            last,
            dt,
            acceleration=p.acceleration,
            turn_acceleration=p.turn_acceleration,
            max_speed=p.max_speed,
            max_turn_rate=p.max_turn_rate,
        )
        vs = np.linspace(self.v_lo, v_hi, max(1, p.speed_samples))
        ws = np.linspace(self.w_lo, self.w_hi, max(1, p.turn_samples))
        # the grid in row-major order (speed by speed), then the command clipped to the window (filled in place:
        # np.tile and np.concatenate cost more than the values)
        grid = vs.size * ws.size
        self.v = v = np.empty(grid + 1)
        self.w = w = np.empty(grid + 1)
        v[:grid].reshape(vs.size, ws.size)[...] = vs[:, None]
        w[:grid].reshape(vs.size, ws.size)[...] = ws
        v[grid], w[grid] = min(max(vx_cmd, self.v_lo), v_hi), min(max(va_cmd, self.w_lo), self.w_hi)
        # Only obstacles within the longest length that matters (scoring or stopping) can change the answer.
        if dist is None:
            dist = np.hypot(obstacles[:, 0], obstacles[:, 1])
        reach_of = dist - obstacles[:, 2]
        seen = reach_of <= max(p.reach, float(p.need(v_hi))) + p.margin
        self.near = obstacles.compress(seen, axis=0)  # (rows by compress: a boolean index is slower)
        # |O| and |O| − r of the near ones, which every check of the call filters by (computed once)
        self.near_dist, self.near_reach = dist.compress(seen), reach_of.compress(seen)
        # A pure rotation goes nowhere, so its free length is that of the arc it turns into: probed at half
        # speed; so is a slow one (a tight circle at a crawl never meets anything, which says nothing of the way).
        self.probe = np.maximum(v, p.max_speed / 2)
        self.own_need, self.probe_need = p.need(v), p.need(self.probe)
        self.has_room = not bool((self.near_dist < p.margin + self.near[:, 2]).any())  # (room entered: no)
        self.s_roomy = self._roomy_lengths()
        self.body_blocked = False  # open_pair found no forward pair open with the body: every probe was judged
        va_target = min(max(va_cmd, -p.max_turn_rate), p.max_turn_rate)  # the heading term stays in [0, 1]
        self.score = (
            p.speed_weight * v / p.max_speed
            + p.turn_weight * (1 - np.abs(w - va_target) / (2 * p.max_turn_rate))
            + p.length_weight * np.minimum(self.s_roomy, p.reach) / p.reach
        )

    def _roomy_lengths(self) -> np.ndarray:
        """The probes' free lengths with room (contact at body_radius + space + r; obstacles already that close:
        never closer than now), which the length term scores, so that arcs grazing an obstacle score low."""
        p = self.p
        relaxed = relax_overlaps(self.near, p.margin, dist=self.near_dist)
        roomy, known = nearest_obstacles(relaxed, p.margin, MAX_NEAREST)
        return np.minimum(_distinct_free(self.probe, self.w, roomy, p.margin, p.max_speed / 2), known)

    def open_pair(self, radius: float, kind: str) -> Plan | None:
        """Step 3: the best open pair with contact at `radius` + r, unless turning in place scores at least as
        well (it comes first in grid order) and the way out does turn (it may find the robot facing it)."""
        s_probe = self.s_roomy if radius == self.p.margin else None
        best = _best_open(self, s_probe, radius)
        if best is None:
            self.body_blocked |= radius == self.p.body_radius
            return None
        if self.v_lo == 0 and self.score[self.v <= 0].max(initial=-np.inf) >= self.score[best]:  # (v_lo > 0: none)
            turn = self.way_out(self.p.body_radius, ahead_is_open=True)
            if turn is not None and abs(turn.heading) > HEADING_STEP / 2:
                return turn
        return Plan(float(self.v[best]), float(self.w[best]), kind)

    def keep_room(self) -> Plan | None:
        """Nothing is open with room, and the robot has room (no obstacle within body_radius + space + r):
        keep it rather than give it up to the body-only tier. Moving, brake as hard as the window allows, on the
        arc at that speed with the longest free length with room (ties: the best score), so the robot slows
        turning away from what it would enter; standing, turn in place toward the nearest heading free with room
        (step 5 at body_radius + space). None when standing and no heading in view is (a gap narrower than the
        room: the body-only tier threads it)."""
        if not self.has_room:
            return None
        if self.v_lo == 0:
            turn = self.way_out(self.p.margin, ahead_is_open=False, met_only=True)
            return None if turn is None else Plan(turn.vx, turn.va, "room", turn.heading)
        row = np.flatnonzero(self.v == self.v_lo)
        cap = np.full(row.shape, self.p.reach)
        if self.v_lo >= self.p.max_speed / 2:  # the row's arcs are their own probes: s_roomy has them (issue 13)
            free = np.minimum(self.s_roomy[row], cap)
        else:
            free = np.minimum(_body_free(self, self.v[row], self.w[row], self.p.margin, cap), cap)
        best = int(row[np.lexsort((-self.score[row], -free))[0]])
        return Plan(float(self.v[best]), float(self.w[best]), "room")

    def last_resort(self) -> Plan:
        """Steps 5 and 6: standing, the way out with the body's own clearance; moving, brake as hard as the window
        allows (v = v_lo) on the best admissible arc at that speed, or on the last curvature."""
        p = self.p
        if self.v_lo == 0:
            plan = self.way_out(p.body_radius, ahead_is_open=False)
            assert plan is not None  # (a spin when nothing in view meets a need)
            return plan
        row = np.flatnonzero(self.v == self.v_lo)
        need = self.own_need[row]
        if self.body_blocked and self.v_lo >= p.max_speed / 2:  # the row's arcs are their own probes, all judged
            ok = np.zeros(row.shape, dtype=bool)  # inadmissible with the body already (issue 13: a call less)
        else:
            ok = need <= _body_free(self, self.v[row], self.w[row], p.body_radius, need)
        if ok.any():
            best = int(row[ok][np.argmax(self.score[row][ok])])
            return Plan(float(self.v[best]), float(self.w[best]), "tight")
        return curvature_brake(self.last, self.v_lo, self.w_lo, self.w_hi)  # too fast to stop in time on any arc

    def way_out(self, radius: float, *, ahead_is_open: bool, met_only: bool = False) -> Plan | None:
        """Step 5 with contact at `radius` + r (`_way_out`); with `met_only`, None instead of a spin."""
        p = self.p
        return _way_out(
            self.obstacles,
            self.last,
            self.va_cmd,
            radius,
            p.needs,
            (self.w_lo, self.w_hi),
            p.turn_acceleration,
            p.max_turn_rate,
            ahead_is_open,
            met_only,
        )


def _best_open(window: _Window, s_probe: np.ndarray | None, radius: float) -> int | None:
    """The best-scoring forward pair that is open with contact at `radius` + r (plan_velocity, 3), or None. The
    candidates are judged in descending score (ties in grid order), in batches of BATCHES, then all the others
    at once (a call costs its fixed part whatever its size, issue 13), so the work stops with the first batch
    that holds an open pair. The best candidate alone first: it is open on every scene of the bench that has an
    open pair, and one arc takes geometry's one-arc path (a third of a 16-arc call); where it is not, the call
    for all the others costs what one for the others after 16 did (the sort waits for that call: the best
    candidate is argmax's). In a batch the probes first (`s_probe` when their
    free length at this radius is known, else computed once per distinct probe: below half speed a turn rate's
    probes are one arc), then the own arcs of the pairs whose probe is admissible and is not the pair itself
    (v below half speed), only up to their stopping need."""
    v, w, probe, score, obstacles = window.v, window.w, window.probe, window.score, window.near
    own_need, probe_need = window.own_need, window.probe_need
    candidates = v > 0
    if s_probe is not None:  # the probes are known: only the pairs whose probe is admissible need a look
        candidates &= probe_need <= s_probe
    elif not (window.near_reach <= probe_need.max() + radius).any():
        order = candidates.nonzero()[0]  # nothing within any stopping need: every pair is open
        return int(order[np.argmax(score[order])]) if order.size else None
    order = candidates.nonzero()[0]  # (the method: np.flatnonzero's wrappers cost as much)
    if order.size == 0:
        return None
    if s_probe is not None and not ((probe != v) & candidates).any():
        return int(order[np.argmax(score[order])])  # nothing left to check: the best candidate (first on ties)
    ranked: np.ndarray | None = None  # the candidates in descending score, sorted only past a first batch of one
    start, sizes = 0, BATCHES  # (sizes: the batches still to come)
    together = len(obstacles) <= MAX_NEAREST  # (then no check of the batch leaves an obstacle out: below)
    half = window.p.max_speed / 2
    floored = bool(probe.max() == half)  # every probe at half speed: T + 1 distinct arcs
    repeats = half if probe.min() == half else None  # only floored probes repeat (`_distinct_free`)
    while start < order.size:
        size = sizes[0] if sizes else order.size
        sizes = sizes[1:]
        if start == 0 and size == 1:  # the best candidate: the sort's first (first on ties)
            first = int(np.argmax(score[order]))
            idx = order[first : first + 1]
        else:
            if ranked is None:
                ranked = order[np.argsort(-score[order], kind="stable")]
            idx = ranked[start : start + size]
        if s_probe is None and together and idx.size <= FEW_ARCS // 2:  # (a big batch: own arcs only if needed)
            ok, s_probe = _probes_and_own_arcs(window, idx, radius, floored)
        else:
            if s_probe is None:
                need = probe_need[idx]
                ok = need <= _body_free(window, probe[idx], w[idx], radius, need, repeats)
            else:
                ok = probe_need[idx] <= s_probe[idx]
            slow = (ok & (probe[idx] != v[idx])).nonzero()[0]
            if slow.size:
                j = idx[slow]
                ok[slow] = own_need[j] <= _body_free(window, v[j], w[j], radius, own_need[j])
        if ok.any():
            return int(idx[int(np.argmax(ok))])
        start += size
    return None


def _probes_and_own_arcs(
    window: _Window, idx: np.ndarray, radius: float, every_probe: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """Whether each pair idx is open with contact at `radius` + r (`_best_open`): its probe admissible and, below
    half speed, its own arc too, all in one call of the geometry (each costs its fixed part, issue 13). The
    call sees the obstacles within the longest need of both kinds: each arc's free length is exact up to its
    own need all the same, so the answers are those of two calls, as long as neither would have left an
    obstacle out (at most MAX_NEAREST obstacles: the caller's `together`). With `every_probe` (every probe
    floored at half speed, so at most turn_samples + 1 distinct arcs) the call judges every pair's probe, and
    their free lengths come back for the later batches; else None."""
    v, w, probe = window.v, window.w, window.probe
    slow = (probe[idx] != v[idx]).nonzero()[0]
    j = idx[slow]
    probes = slice(None) if every_probe else idx
    need, arcs_v, arcs_w = window.probe_need[probes], probe[probes], w[probes]
    if j.size:  # (none, e.g. moving at half speed or more: no concatenation)
        need = np.concatenate((need, window.own_need[j]))
        arcs_v, arcs_w = np.concatenate((arcs_v, v[j])), np.concatenate((arcs_w, w[j]))
    s = _body_free(window, arcs_v, arcs_w, radius, need, float(probe.min()))
    count = need.size - j.size
    ok = (need[:count] <= s[:count])[idx] if every_probe else need[:count] <= s[:count]
    ok[slow] &= need[count:] <= s[count:]
    return ok, (s[:count] if every_probe else None)


def _body_free(
    window: _Window,
    v: np.ndarray,
    w: np.ndarray,
    radius: float,
    need: np.ndarray,
    floor_v: float | None = None,
) -> np.ndarray:
    """s_free [m] of the arcs (v, w) with contact at radius + r against the window's near obstacles (those
    already within it: never closer than now, geometry.relax_overlaps), exact up to max(need): only the
    obstacles that close can make a free length shorter than that (ℓ = |O| − R ≤ s_free)."""
    # (relaxing only shrinks radii, so what is out of reach before it is after it too)
    seen = window.near_reach <= float(need.max()) + radius
    obs = window.near.compress(seen, axis=0)
    if len(obs) == 0:
        return np.full(v.shape, np.inf)
    obs = relax_overlaps(obs, radius, dist=window.near_dist.compress(seen))
    obs, known = nearest_obstacles(obs, radius, MAX_NEAREST)
    return np.minimum(_distinct_free(v, w, obs, radius, floor_v), known)


def _distinct_free(
    v: np.ndarray, w: np.ndarray, obstacles: np.ndarray, radius: float, floor_v: float | None = None
) -> np.ndarray:
    """free_arc_lengths, computed once per distinct arc when v is a probe floored at `floor_v` (half speed):
    below it all probes of a turn rate are the same arc (plan_velocity, 3), so a window from standstill has
    turn_samples + 1 probes, not S·T + 1. A batch of a few arcs is computed as it is (finding the repeats
    would cost more than they do); each arc's free length does not depend on the others of its batch."""
    at = v == floor_v if floor_v is not None and v.size > FEW_ARCS else None
    if at is None or np.count_nonzero(at) < 2:
        return free_arc_lengths(v, w, obstacles, radius)
    turns, index = np.unique(w[at], return_inverse=True)  # the floored probes differ only in turn rate
    rest = np.flatnonzero(~at)
    s = free_arc_lengths(
        np.concatenate((np.full(turns.size, floor_v), v[rest])), np.concatenate((turns, w[rest])), obstacles, radius
    )
    out = np.empty(v.shape)
    out[at] = s[index]
    out[rest] = s[turns.size :]
    return out


def _way_out(
    obstacles: np.ndarray,
    last: tuple[float, float],
    va_cmd: float,
    radius: float,
    needs: tuple[float, ...],
    turn_window: tuple[float, float],
    turn_acceleration: float,
    max_turn_rate: float,
    ahead_is_open: bool,
    met_only: bool = False,
) -> Plan | None:
    """No forward arc is open (`ahead_is_open` False: the heading straight ahead is then no way out, whatever
    its free length) and the robot can stand: turn in place (a circular body turning sweeps nothing)
    toward the heading ψ* of `freest_heading` (contact at `radius` + r), as fast as the turn limits allow and no
    faster than stopping at ψ* allows: |va| = min(max_turn_rate, √(2·turn_acceleration·|ψ*|)), within the
    window `turn_window` (w_lo, w_hi). A turn under way keeps its side while that side has a heading as open as
    ψ* (no dithering). When no heading in view meets a need, spin at max_turn_rate (the way already turning,
    else toward the freer half of the view): what the sensor cannot see (behind) comes into view; with
    `met_only`, None instead."""
    w_lo, w_hi = turn_window
    turning = last[1] if last[0] == 0 and last[1] != 0 else 0.0
    heading, met, headings, free = freest_heading(obstacles, radius, needs, turning or va_cmd, ahead_is_open)
    if not met:  # nothing in view leads anywhere: spin to look at what the sensor cannot see (nav2's Spin)
        if met_only:
            return None
        side = turning or float(free[headings > 0].max(initial=0) - free[headings < 0].max(initial=0)) or va_cmd
        w = max_turn_rate if side >= 0 else -max_turn_rate
        return Plan(0.0, float(np.clip(w, w_lo, w_hi)), "rotate", math.copysign(math.pi, w))
    if turning and heading * turning < 0:
        reached = float(free[np.argmin(np.abs(headings - heading))])
        same = np.flatnonzero((free >= min(reached, max(needs))) & (headings * turning > 0))
        if same.size:
            heading = float(headings[same[np.argmin(np.abs(headings[same]))]])
    rate = min(max_turn_rate, math.sqrt(2 * turn_acceleration * abs(heading)))
    return Plan(0.0, float(np.clip(math.copysign(rate, heading), w_lo, w_hi)), "rotate", heading)


def choose_velocity(
    vx_cmd: float, va_cmd: float, obstacles: np.ndarray, *, last: tuple[float, float], dt: float, **params: Any
) -> tuple[float, float]:
    """The avoidance velocity (vx [m/s], va [rad/s]) of `plan_velocity`; `params` are AvoidanceParams' fields by
    name (body_radius=…, space=…, …)."""
    p = plan_velocity(vx_cmd, va_cmd, obstacles, AvoidanceParams(**params), last=last, dt=dt)
    return p.vx, p.va


def last_gap(previous: float | None, now: float) -> float:
    """Seconds since `previous` (∞ when there was none)."""
    return math.inf if previous is None else now - previous


@dataclass
class Progress:
    """Where the avoidance has taken the robot, to tell "no progress" (module docstring, stuck).

    The component has no odometry, so it dead-reckons its own outputs: each output (vx, va) is driven until the
    next one, along its exact arc, from the pose (0, 0, 0) where the avoidance began (a new avoidance starts a
    new record, and is not stuck: the robot may have driven in between under the stop side). `driven` is the
    path length. Stuck, either of:
    - held: the record spans stuck_timeout T and in all that time the robot never got interval_length away from
      where it was at its start: turning in place, crawling, going to and fro or round in small circles go
      nowhere, however long the path driven. No longer held once it is interval_length from where it got stuck;
    - roaming: for ROAM_TIMEOUTS·T the robot has not got interval_length farther from where the avoidance began
      than it had been before (no new ground: dithering in a dead end, orbiting a post, running up and down a
      wall with no door, which move enough to escape the first rule; issue 14's breaker). Coarser than the
      first rule, so it waits longer: threading a 0.9 m post field can take a robot 10 s of probing without
      new ground, and that is progress. No longer roaming once it gets new ground.

    The work per cycle is O(1) (amortised): positions are kept every max(MARK_EVERY, T/MARKS) seconds, so the
    window holds at most MARKS + 1 of them whatever T is, and the farthest distance from the window's first
    position is updated with each new pose, recomputed over the marks only when the first one is dropped (once
    per mark interval). `scanned` counts the marks visited, for the tests."""

    t: float | None = None  # [s] of the newest output
    vx: float = 0.0  # [m/s] the newest output
    va: float = 0.0  # [rad/s]
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m, m, rad] dead-reckoned since the avoidance began
    driven: float = 0.0  # [m] path length since the avoidance began
    marks: deque[tuple[float, float, float]] = field(default_factory=deque)  # (t, x, y), the window's positions
    farthest: float = 0.0  # [m] the farthest the robot got from marks[0] since then
    stuck: bool = False  # held or roaming (class docstring)
    held: bool = False
    stuck_at: tuple[float, float] = (0.0, 0.0)  # [m] where it got held
    ground: float = 0.0  # [m] the farthest the robot has got from where the avoidance began, in interval_length steps
    ground_t: float | None = None  # [s] when it last got interval_length farther
    scanned: int = 0  # marks visited by judge (its work)

    def add(self, now: float, vx: float, va: float, *, fresh: bool) -> None:
        """The output (vx, va) given at `now` [s]; `fresh`: the first of a new avoidance (a new record)."""
        if fresh:
            self.pose, self.driven = (0.0, 0.0, 0.0), 0.0
            self.marks.clear()
            self.farthest = 0.0
            self.clear()
        elif self.t is not None:
            dt = now - self.t
            self.pose = _drive(*self.pose, self.vx, self.va, dt)
            self.driven += abs(self.vx) * dt
        self.t, self.vx, self.va = now, vx, va

    def clear(self) -> None:
        """Not stuck, with no ground covered yet (a new avoidance, or the end of one)."""
        self.stuck = self.held = False
        self.ground, self.ground_t = 0.0, None

    def judge(self, timeout: float, distance: float) -> bool:
        """Whether the robot is stuck (class docstring): `timeout` [s] = stuck_timeout, `distance` [m] =
        interval_length."""
        if self.t is None:
            return False
        now, (x, y, _) = self.t, self.pose
        marks = self.marks
        if not marks or now - marks[-1][0] >= max(MARK_EVERY, timeout / MARKS):
            marks.append((now, x, y))
        dropped = False
        while len(marks) > 1 and marks[1][0] <= now - timeout:
            marks.popleft()  # keep one mark at or before the start of the window
            dropped = True
        _, sx, sy = marks[0]
        if dropped:
            self.scanned += len(marks)
            self.farthest = max(math.hypot(mx - sx, my - sy) for _, mx, my in marks)
        self.farthest = max(self.farthest, math.hypot(x - sx, y - sy))
        if self.held:
            self.held = math.dist((x, y), self.stuck_at) < distance
        elif marks[0][0] <= now - timeout and self.farthest < distance:  # the record spans stuck_timeout
            self.held, self.stuck_at = True, (x, y)
        reach = math.hypot(x, y)
        if self.ground_t is None or reach >= self.ground + distance:
            self.ground, self.ground_t = max(self.ground, reach), now
        roaming = now - self.ground_t >= ROAM_TIMEOUTS * timeout
        self.stuck = self.held or roaming
        return self.stuck


def _drive(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """The pose after dt [s] on the exact arc of (v [m/s], w [rad/s])."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    th2 = th + w * dt
    return x + v / w * (math.sin(th2) - math.sin(th)), y - v / w * (math.cos(th2) - math.cos(th)), th2


class ObstacleAvoidance(VelocityFilter):
    """Dynamic-window avoidance when the commanded path is blocked (module docstring)."""

    min_rate = 10.0  # [Hz] as CollisionDetection's: a cycle is the reaction time, and dt of the dynamic window

    class Config(ConfigModel):
        """Physical quantities have physical minimums (1 cm, 0.01 m/s², 0.1 s, ...), not 0: below them the
        formulas divide by almost nothing. Sample counts: module docstring, bounded work."""

        body_radius: float = param(0.1, ge=0.01, le=5, unit="m", description="robot radius (ロボットの半径)")
        speed_weight: float = param(0.3, ge=0, le=100, description="weight of keeping speed (回避優先)")
        turn_weight: float = param(0.3, ge=0, le=100, description="weight of keeping the commanded turn (減速優先)")
        length_weight: float = param(0.3, ge=0, le=100, description="weight of a long free path (安全優先)")
        interval_length: float = param(
            0.3,
            ge=0.01,
            le=10,
            unit="m",
            description="the unit of progress (衝突判定の間隔; the arc check is exact): a way out's extra free length, "
            "how far the robot drives before a turn in place is followed again, and the stuck distance",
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

        stuck_timeout: float = param(
            10.0,
            ge=0.5,
            le=3600,
            unit="s",
            description="extension: avoiding this long without getting interval_length away is reported as stuck",
        )

    @classmethod
    def lookahead_needed(cls, config: Config, speed: float) -> float:
        """[m] ahead of the robot's centre within which obstacles must be seen to stop from `speed` [m/s], as
        CollisionDetection: body_radius + speed²/(2·acceleration) + space (rtcpy_components.safety)."""
        return float(config.body_radius + stopping_distance(speed, config.acceleration) + config.space)

    def start_afresh(self) -> None:
        super().start_afresh()
        self.last_command_time: float | None = None  # [s] when velocity_for last ran
        self.progress = Progress()
        self.escape_from: float | None = None  # [m] driven when the last way-out turn was made, while escaping
        self.room_turns = 0  # turns in place to keep the room since the avoidance last got new ground (ROOM_TURNS)
        self.room_ground = 0.0  # [m] Progress.ground at the last of them
        self.room_driven = 0.0  # [m] Progress.driven at the last turn counted
        self.previous_kind = ""  # the kind of the last plan
        self.gave_up_room = False  # the body-only tier was chosen, and nothing open with room since
        self.plans = dict.fromkeys(KINDS, 0)  # how many outputs each branch of plan_velocity gave
        self.stuck_episodes: list[list[float | None]] = []  # [start, end] [s], end None while stuck

    def velocity_for(self, vx: float, va: float, obstacles: np.ndarray) -> tuple[float, float]:
        now = self.now()
        last, dt = self._window_origin(now)
        fresh = last_gap(self.progress.t, now) > RESUME_AFTER  # a new avoidance
        if fresh:
            self.escape_from, self.gave_up_room = None, False
            self.room_turns, self.room_ground, self.room_driven = 0, 0.0, 0.0
            self._end_of_avoidance()
        c = self.config
        plan = plan_velocity(
            vx,
            va,
            obstacles,
            AvoidanceParams.of(c),
            last=last,
            dt=dt,
            escaping=self.escape_from is not None,
            keep_room=self._may_keep_room(),
        )
        turned = plan.kind == "rotate" or (plan.kind == "room" and plan.vx == 0)
        if plan.kind == "room" and plan.vx == 0:
            self._count_room_turn()
        if plan.kind in ("tight", "arc", "command"):  # the room given up (threading a gap) until open with it again
            self.gave_up_room = plan.kind == "tight"
        self.previous_kind = plan.kind
        self.plans[plan.kind] += 1
        self.progress.add(now, plan.vx, plan.va, fresh=fresh)
        if turned:  # escaping until interval_length is driven from the last way-out turn
            self.escape_from = self.progress.driven
        elif self.escape_from is not None and self.progress.driven - self.escape_from >= c.interval_length:
            self.escape_from = None
        self._watch_progress(now, plan, obstacles)
        return plan.vx, plan.va

    def _count_room_turn(self) -> None:
        """A turn in place to keep the room (plan "room" at vx = 0): a new one (counted towards ROOM_TURNS) when
        the robot has driven interval_length since the last one counted (a turn broken by a crawl of a few
        millimetres, or by a cycle of braking, is the same turn; room_driven moves only when a turn is counted,
        so short crawls add up: turns 0.29 m apart at interval_length 0.3 are new ones every other time, where
        measuring from the last turn of any kind kept the room through 200 of them); the count starts afresh
        when the avoidance got new ground (Progress.ground) since the last."""
        p = self.progress
        if p.ground > self.room_ground:
            self.room_turns = 0
        if self.room_turns == 0 or p.driven - self.room_driven >= self.config.interval_length:
            self.room_turns += 1
            self.room_driven = p.driven
        self.room_ground = p.ground

    def _may_keep_room(self) -> bool:
        """Whether the room may be kept (plan_velocity's keep_room): not after the body-only tier was chosen
        until an arc is open with room again, nor after ROOM_TURNS turns for it that gained no new ground
        (Progress.ground): turns that lead somewhere are what keeping the room is for, and a count that did not
        start afresh with the ground made used up the room's turns on a way that led on (issue 14's posts_g120
        worlds: the path follower turns the robot back toward the goal between two such turns), nor while the
        avoidance is stuck (Progress.stuck: whatever the count, keeping the room has led nowhere)."""
        if self.gave_up_room or self.progress.stuck:
            return False
        return self.room_turns < ROOM_TURNS or self.progress.ground > self.room_ground

    def _watch_progress(self, now: float, plan: Plan, obstacles: np.ndarray) -> None:
        """Report "no progress": avoiding for stuck_timeout without getting interval_length away, or without
        new ground (Progress)."""
        c = self.config
        was = self.progress.stuck
        stuck = self.progress.judge(c.stuck_timeout, c.interval_length)
        if stuck and not was:
            near = np.hypot(obstacles[:, 0], obstacles[:, 1]) - obstacles[:, 2] if len(obstacles) else np.zeros(1)
            nearest = float(near.min()) if len(obstacles) else math.inf
            self.stuck_episodes.append([round(now, 3), None])
            held = self.progress.held
            after = c.stuck_timeout if held else ROAM_TIMEOUTS * c.stuck_timeout
            self.log.warning(
                "stuck: avoiding for %.1f s without getting %.2f m %s (nearest obstacle %.2f m, last plan %s)",
                after,
                c.interval_length,
                "away" if held else "farther from where the avoidance began (no new ground)",
                nearest,
                plan.kind,
            )
            self.emit("stuck", after_s=after, rule="held" if held else "roaming", nearest_m=round(nearest, 3),
                      plan=plan.kind)  # fmt: skip
        elif was and not stuck:
            self._close_episode(now)
            self.log.info("no longer stuck: moving again (plan %s)", plan.kind)

    def on_execute(self, ec_id: int) -> None:
        super().on_execute(ec_id)
        if last_gap(self.progress.t, self.now()) > RESUME_AFTER:
            self._end_of_avoidance()

    def _end_of_avoidance(self) -> None:
        """No input for RESUME_AFTER: the avoidance ended (ObstacleMonitor handed back). A stuck episode ends with
        it, at the last avoidance output, so STUCK does not stay in the status through RUNNING nor carry over
        into the next avoidance."""
        if self.progress.stuck and self.progress.t is not None:
            self.progress.clear()
            self._close_episode(self.progress.t)
            self.log.info("no longer stuck: the avoidance ended")

    def _close_episode(self, at: float) -> None:
        if self.stuck_episodes and self.stuck_episodes[-1][1] is None:
            self.stuck_episodes[-1][1] = round(at, 3)

    def status_text(self) -> str:
        return ("STUCK " if self.progress.stuck else "") + super().status_text()

    def extra_status(self) -> dict[str, Any]:
        return {**super().extra_status(), "stuck": self.progress.stuck, "plans": dict(self.plans)}

    def report(self, directory: Path) -> dict[str, object]:
        """For `rtcpy run --report`: how each output was chosen and the stuck episodes ([start, end] [s])."""
        return {"avoidance": {"plans": dict(self.plans), "stuck": [list(e) for e in self.stuck_episodes]}}

    def _window_origin(self, now: float) -> tuple[tuple[float, float], float]:
        """The velocity the dynamic window is centred on and the time step dt [s] it spans."""
        ec = self.ec
        period = 1.0 / (ec.rate if isinstance(ec, PeriodicExecutionContext) else DEFAULT_RATE)
        previous, self.last_command_time = self.last_command_time, now
        if previous is None or now - previous > RESUME_AFTER:
            # (re)entering avoidance: the robot was driven by the stop side and stopped (STOP, WAITING)
            return (0.0, 0.0), period
        return self.last_output, max(now - previous, period)


# -- bounded work (issue 9): at most WORK_BUDGET (arc or heading) × obstacle pairs per call -------------------

WORK_BUDGET = 800_000  # pairs: all of them computed at ~23 ns each is ~18 ms, within the seed's 25 ms period
WAY_OUT_CHECKS = 3 * (2 * round(SENSOR_HALF_FOV / HEADING_STEP) + 1)  # headings: up to three way-out looks
MERGE_GROWTH = 1.2  # the cells of `merge_obstacles` grow by at least this factor until few enough are occupied
MERGE_CLEARANCE = 1e-3  # [m] a merged circle stays this much beyond the body (merge_obstacles)
COUNT_TABLE = 1 << 16  # cells: `_occupied_cells` counts with a table of flags up to this many (64 KiB)


def checked_arcs(speed_samples: int, turn_samples: int) -> int:
    """Arcs and headings one call of `plan_velocity` may check against its obstacle list (module docstring:
    bounded work): 4·(S·T + 1) + 2·(T + 1) for the window, 1 for the command, WAY_OUT_CHECKS for the way out."""
    return 4 * (speed_samples * turn_samples + 1) + 2 * (turn_samples + 1) + 1 + WAY_OUT_CHECKS


def obstacle_budget(speed_samples: int, turn_samples: int) -> int:
    """The most obstacles a call may consider: WORK_BUDGET // checked_arcs (316 at 24 × 24, 441 at 20 × 20)."""
    return max(1, WORK_BUDGET // checked_arcs(speed_samples, turn_samples))


def call_reach(vx_cmd: float, p: AvoidanceParams) -> float:
    """[m] how far from the robot's centre (as |O| − r) any check of one `plan_velocity` call looks: the
    command's own horizon max(vx·predict_time, need(vx)) (step 1, vx ≥ 0), the window's max(L, need(max_speed))
    (steps 2–6, L the length term's reach), the way out's longest need (step 5), each plus the clearance with
    room. Every check leaves the obstacles beyond its own distance out, so those beyond this one change no
    answer of the call (tests/test_cycle_budget.py: with a dense shell just past it, the plan of the list cut
    here is the plan of the whole list, neither cut nor merged, and each term left out or short fails that)."""
    v = max(vx_cmd, 0.0)
    command = max(v * p.predict_time, float(p.need(v)))
    return max(command, _window_reach(p)) + p.margin


@functools.lru_cache(maxsize=16)
def _window_reach(p: AvoidanceParams) -> float:
    """`call_reach` without the command's term, which depends on the parameters alone: computed once per
    parameter set (a changed parameter is another AvoidanceParams, hence another entry)."""
    return max(p.reach, float(p.need(p.max_speed)), max(p.needs))


def bounded_obstacles(
    obstacles: np.ndarray, *, body_radius: float, speed_samples: int, turn_samples: int, reach: float = math.inf
) -> np.ndarray | None:
    """The obstacle list `plan_velocity` works on: those within `reach` [m] (|O| − r ≤ reach; `call_reach`: no
    check of the call looks farther), unchanged when they are at most `obstacle_budget` circles, else
    `merge_obstacles` into that many, so that a call's work stays within WORK_BUDGET pairs whatever the
    scan (issue 9: 1081 circles of 1 mm at 24 × 24 samples and predict_time 30 s); None when no merge can
    (more than that many obstacles hug the body: the planner then brakes). Leaving the far ones out first
    keeps what the call sees exact more often, and merges fewer more finely (issue 13: the default corridor's
    scan has 566 of its 1081 points within the reach of the bench's settings)."""
    count = obstacle_budget(speed_samples, turn_samples)
    if len(obstacles) <= count:
        return obstacles
    d = np.hypot(obstacles[:, 0], obstacles[:, 1])
    if math.isfinite(reach):
        seen = d - obstacles[:, 2] <= reach
        obstacles, d = obstacles.compress(seen, axis=0), d.compress(seen)  # (compress: 4× a boolean index)
        if len(obstacles) <= count:
            return obstacles
    return _merge(obstacles, d, count, body_radius + MERGE_CLEARANCE)


def crowded_brake(last: tuple[float, float], dt: float, p: AvoidanceParams) -> Plan:
    """What `plan_velocity` does when `bounded_obstacles` cannot bound the list: as when nothing is admissible
    (step 6), the strongest braking the window allows on the last curvature."""
    v_lo, _, w_lo, w_hi = dynamic_window(
        last,
        dt,
        acceleration=p.acceleration,
        turn_acceleration=p.turn_acceleration,
        max_speed=p.max_speed,
        max_turn_rate=p.max_turn_rate,
    )
    return curvature_brake(last, v_lo, w_lo, w_hi)


def curvature_brake(last: tuple[float, float], v_lo: float, w_lo: float, w_hi: float) -> Plan:
    """Step 6: the slowest speed of the window (v_lo) on the last output's curvature, clipped to the window."""
    k = last[1] / last[0] if last[0] > 0 else 0.0
    return Plan(v_lo, float(np.clip(k * v_lo, w_lo, w_hi)), "brake")


def merge_obstacles(obstacles: np.ndarray, count: int, *, keep_out: float) -> np.ndarray | None:
    """At most `count` circles (N, 3) covering the obstacles, or None: each obstacle lies inside a circle of the
    result, so no arc is freer against the result than against the obstacles (a merge never opens a path; none
    is dropped).

    Cells in log-polar coordinates about the robot, ρ = ln(1 + d/keep_out) and φ (d, φ: the obstacle's centre
    in polar form), of side β in both: a cell is about β·(d + keep_out) across, so near obstacles are merged
    finely and far ones coarsely. The obstacles of a cell become the circle centred on the middle of their
    centres' bounding box, of radius max |c − c_i| + r_i. A merged circle must stay `keep_out` (the body's
    radius and a millimetre) from the robot's centre: a circle the body already overlaps is one the planner
    relaxes ("never closer than now", geometry.relax_overlaps), which would no longer hold the obstacles it
    was made of; such a cell's obstacles stay as they are. β starts at √(A/count)/4 (A = 2π·ρ_max, the area of
    the occupied log-polar strip) and grows by √(circles / count), at least MERGE_GROWTH and at most 4, until at
    most `count` circles remain; None when even one cell for everything leaves more than `count` (that many
    obstacles hug the body), or at once when more than `count` obstacles are each within keep_out of the
    robot's centre (no merge can take one of those: the passes would only cost time, issue 9's review)."""
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    return _merge(obs, np.hypot(obs[:, 0], obs[:, 1]), count, keep_out)


def _merge(obs: np.ndarray, d: np.ndarray, count: int, keep_out: float) -> np.ndarray | None:
    """`merge_obstacles` of obs (N, 3), whose centres are d [m] from the robot's."""
    xyr = np.ascontiguousarray(obs.T)  # (x, y, r) as contiguous rows: arctan2 on strided columns takes 2×
    if np.count_nonzero(d - xyr[2] <= keep_out) > count:
        return None
    polar = np.empty((2, len(d)))  # (ρ, φ) as two contiguous rows, divided by β at once in each pass
    rho, phi = polar
    np.log1p(d / keep_out, out=rho)
    np.add(np.arctan2(xyr[1], xyr[0]), math.pi, out=phi)
    rho_max = float(rho.max())
    widest = 2 * math.pi + rho_max  # one cell holds everything
    beta = max(math.sqrt(2 * math.pi * max(rho_max, 1e-3) / count) / 4, 1e-4)
    while True:
        key, span = _cell_keys(polar, rho_max, min(beta, widest))
        circles = _occupied_cells(key, span)  # a lower bound of the circles: cheap to count
        if circles <= count:
            merged = _merge_cells(xyr, key, keep_out)
            if len(merged) <= count:
                return merged
            circles = len(merged)
        if beta >= widest:
            return None
        # occupied cells go as 1/β² over an area (as 1/β along a wall: then more steps): aim at `count`
        beta *= min(max(math.sqrt(circles / count), MERGE_GROWTH), 4.0)


def _cell_keys(polar: np.ndarray, rho_max: float, beta: float) -> tuple[np.ndarray, int]:
    """The cell of side `beta` of each obstacle (merge_obstacles), as one integer: ring · sectors + sector, and
    a bound of the keys (all below it) without a reduction: (⌊ρmax/β⌋ + 1)·sectors, as φ ≤ 2π (arctan2 ≤ π, plus
    π) gives sector ≤ ⌊2π/β⌋ = sectors − 1 and ρ ≤ ρmax a ring ≤ ⌊ρmax/β⌋ (one division, rounded alike).
    `polar`: ρ and φ (2, N), both ≥ 0, so truncation floors."""
    sectors = int(2 * math.pi / beta) + 1
    ring, sector = (polar / beta).astype(np.int64)
    return ring * sectors + sector, (int(rho_max / beta) + 1) * sectors


def _occupied_cells(key: np.ndarray, span: int) -> int:
    """How many cells hold an obstacle (`key`: each one's cell, `_cell_keys`): the circles `_merge_cells` makes,
    except that a cell it leaves unmerged (too close to the body) gives one circle per obstacle, so never more.
    A pass that only counts marks the cells in a table of one flag per cell when the keys (0 ≤ key < `span`)
    span at most COUNT_TABLE cells (a few µs, a third of a sort's time on a thousand keys, issue 13), else
    sorts; one that merges costs a dozen reductions more."""
    if span <= COUNT_TABLE:
        seen = np.zeros(span, dtype=bool)
        seen[key] = True
        return int(np.count_nonzero(seen))
    key = np.sort(key)
    return int(np.count_nonzero(key[1:] != key[:-1])) + 1


def _merge_cells(xyr: np.ndarray, key: np.ndarray, keep_out: float) -> np.ndarray:
    """One circle per occupied cell (`key`: each obstacle's, `_cell_keys`; merge_obstacles), except cells whose
    circle would come within keep_out of the robot's centre: their obstacles as they are. `xyr`: the
    obstacles' x, y, r as three contiguous rows (3, N)."""
    order = np.argsort(key, kind="stable")
    k = key[order]
    columns = xyr.take(order, axis=1)  # (x, y, r) in cell order, one gather
    x, y, rad = columns
    starts = np.empty(k.size, dtype=bool)
    starts[0] = True
    np.not_equal(k[1:], k[:-1], out=starts[1:])
    first = starts.nonzero()[0]
    size = np.empty(first.size, dtype=first.dtype)
    size[:-1] = first[1:] - first[:-1]
    size[-1] = k.size - first[-1]
    group = np.repeat(np.arange(first.size), size)
    xy = columns[:2]  # the middle of each cell's bounding box, x and y at once
    middle = (np.minimum.reduceat(xy, first, axis=1) + np.maximum.reduceat(xy, first, axis=1)) / 2
    off = xy - middle.take(group, axis=1)  # each centre from its cell's middle, x and y in one gather
    circles = np.empty((first.size, 3))  # (cx, cy, r) rows, filled in place (column_stack costs more)
    circles[:, :2] = middle.T
    circles[:, 2] = r = np.maximum.reduceat(np.hypot(off[0], off[1]) + rad, first)
    close = (size > 1) & (np.hypot(middle[0], middle[1]) - r <= keep_out)  # the body would overlap it: not merged
    if not close.any():
        return circles
    held = close[group]
    merged = np.compress(~close, circles, axis=0)
    return np.concatenate((merged, np.column_stack((x[held], y[held], rad[held]))))
