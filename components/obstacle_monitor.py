"""ObstacleMonitor (障害物モニタコンポーネント, seed 3.3): watch the commanded path, choose who drives.

Ports (seed 3.3.3)
    in_vel         InPort   IIS::TimedVelocity2D  target velocity from the path follower
    obstacles      InPort   RTC::TimedObstacles   obstacle circles in the robot frame
    out_vel_stp    OutPort  IIS::TimedVelocity2D  to CollisionDetection (一般停止側, the stop side)
    obstacles_stp  OutPort  RTC::TimedObstacles   to CollisionDetection
    out_vel_avd    OutPort  IIS::TimedVelocity2D  to ObstacleAvoidance (回避側, the avoid side)
    obstacles_avd  OutPort  RTC::TimedObstacles   to ObstacleAvoidance
    state          OutPort  IIS::TimedState       the state, on every change and at least once a second

Configuration (seed 3.3.4): body_radius 0.1 [m], speed_weight 0.3, turn_weight 0.3, length_weight 0.3,
interval_length 0.3 [m], space 0.5 [m], acceleration 0.1 [m/s²], point_thread_1 400.0 and point_thread_2 550.0
(accepted and unused, as the seed says), waittime 5.0 [s]; extensions obstacle_timeout 0.5 [s], keep_clear 0.0 [m]
(the seed's rule; systems/avoid.yaml sets 0.15). Bounds, units and descriptions: `Config`.

The behaviour (spec 3.3; `MonitorStateMachine`, which can be stepped with explicit times)
- stopping distance d_stop = vx²/(2·acceleration) + space; s_free = arc length to the first contact on the
  commanded arc with body_radius + r (rtcpy_components.geometry);
- blocked: s_free ≤ d_stop, or (extension keep_clear > 0) the arc comes within body_radius + keep_clear + r of
  an obstacle within d_stop (below); near: s_free ≤ 2·d_stop + interval_length (the warning horizon);
- INITIAL: no in_vel or no obstacles yet → zero velocity on the stop side;
- NO_OBSTACLE (no obstacle at all) / RUNNING (none near the path) / WARNING (near, not blocked): in_vel and
  obstacles to the stop side (CollisionDetection still guards);
- STOP: blocked → zero velocity on the stop side, isStop = true, the wait timer starts; the next cycle WAITING;
- WAITING: zero velocity on the stop side, up to `waittime` for the path to clear (a person walks away):
  clear → RUNNING (in_vel passes again);
- AVOID: still blocked after `waittime` → in_vel and obstacles to the avoid side; back to RUNNING with margin
  (below; a command of pure rotation goes nowhere, so it does not end AVOID);
- fail-safe (extension): obstacles older than obstacle_timeout, or none for obstacle_timeout since the last →
  STOP with zero velocity on the stop side until fresh data arrive (as nav2 collision_monitor's
  source_timeout). isStop is true in STOP and WAITING.

Leaving AVOID (spec 3.3's hysteresis, "clear for at least one interval_length more than needed", made to hold
for what the robot will do once released; issue 14). The monitor sees the command (in_vel, the path follower's
target: what CollisionDetection will pass on once RUNNING) and the obstacles, not the robot's motion. It hands
back to RUNNING when, for the command, all of these hold:
- it goes forward (vx > 0);
- its arc is free beyond the warning horizon, s_room > 2·d_stop + interval_length, where s_room is the free length
  with `space` kept around the body as well as ahead (contact at body_radius + space + r): the state handed
  back to is RUNNING by its own definition (not WARNING, not STOP again), and a robot released beside a post is
  not handed a command that turns into it within that horizon (pure pursuit keeps its arc to the waypoint, so
  the commands that follow lie on the arc checked);
- that has held while the robot drives one interval_length at the commanded speed (interval_length / vx s),
  at most RELEASE_HOLD_MAX = 1 s (`release_hold`: a command of 0.01 m/s would otherwise hold AVOID 30 s).
  ObstacleAvoidance outputs a free command unchanged (its test: free over |vx|·predict_time with its
  body_radius + space); where the monitor's test covers that one (systems/avoid.yaml: contact at 0.3 + 0.3 m
  over 1.22 m against 0.3 + 0.15 m over 1.2 m), during the hold the robot is already driving the command: the
  change from the avoidance's motion to the command's, at the drive's acceleration limits, happens while still
  in AVOID, under the avoidance's watch, and the robot released is on the arc checked. The monitor cannot check
  that transition itself (it has no input of the robot's velocity); one it did not watch is covered by the
  `space` kept around the body.

keep_clear (extension, default 0: off, the seed's rule). The seed's stop side never steers: in RUNNING the robot
follows its path past whatever leaves the body itself free, a doorway's edge or a post beside it at a few
centimetres (issue 14: 0.077 m beside an off-centre doorway with the shipped 0.3 m body). With keep_clear, an arc
that would pass an obstacle within the stopping distance closer than keep_clear beyond body_radius counts as
blocked: STOP, WAITING for the way to clear (a person steps aside), then AVOID, which steers round with its own
room (ObstacleAvoidance's body_radius + space). It costs a wait of waittime where the path grazes something that
stays. The same test ends WAITING, so a robot released there is released with that clearance; leaving AVOID
keeps max(space, keep_clear) around the body, so a robot handed back is not blocked again at once.

Decisions where the seed is silent
- the warning horizon is 2·d_stop + interval_length; STOP lasts one cycle before WAITING;
- WAITING and AVOID judge the path with the *commanded* velocity (what the robot would do if released);
- defence in depth: the velocity sent in STOP and WAITING (as in INITIAL and the fail-safe STOP) is zero,
  sent by the monitor itself, so a broken or misconfigured CollisionDetection cannot drive the robot while
  isStop is true (nav2's collision_monitor publishes its zero itself too);
- input hygiene (rtcpy_components.velocity): a non-finite command is a STOP with zero velocity; obstacle circles
  with non-finite values are dropped before the check (counted), and a list too long to check does not count
  as fresh data (so obstacle_timeout stops the robot); the obstacle messages are forwarded as they came;
- outputs carry in_vel's time stamp, obstacles theirs; only the selected side gets anything.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, param
from rtcpy_idl import IIS, RTC
from rtcpy_idl.iis import State

from .geometry import free_arc_length, free_arc_length_radii, stopping_distance
from .velocity import InputGuard, velocity_message

__all__ = ["Decision", "MonitorStateMachine", "ObstacleMonitor", "release_hold"]

STATE_PERIOD = 1.0  # [s] the state is written at least this often
STOPPED = (State.STOP, State.WAITING)  # isStop is true in these
RELEASE_HOLD_MAX = 1.0  # [s] the longest hold before AVOID hands back (release_hold)


def release_hold(interval_length: float, vx: float) -> float:
    """How long [s] AVOID's release condition must hold: the time to drive interval_length [m] at the commanded
    vx [m/s], at most RELEASE_HOLD_MAX. The hold's purpose is that the arc stays free while the robot is already
    on it (a few scans, not one); the condition itself is in metres (2·d_stop + interval_length) and is checked
    every cycle during the hold. Uncapped, a slow command (pure pursuit slows near the goal) held AVOID for as
    long as 30 s (0.3 m at 0.01 m/s) while the robot crawled a free arc; one second is 40 scans at the seed's
    40 Hz, and at the shipped 0.4 m/s the hold is 0.75 s, as before."""
    return min(interval_length / vx, RELEASE_HOLD_MAX)


@dataclass(frozen=True)
class Decision:
    state: State
    side: str  # "stp" or "avd"
    zero_velocity: bool  # send (0, 0) instead of in_vel
    changed: bool

    @property
    def is_stop(self) -> bool:
        return self.state in STOPPED


class MonitorStateMachine:
    """The states of spec 3.3, stepped with explicit times (no clock of its own)."""

    def __init__(
        self,
        *,
        body_radius: float,
        acceleration: float,
        space: float,
        interval_length: float,
        waittime: float,
        obstacle_timeout: float,
        keep_clear: float = 0.0,
    ) -> None:
        self.body_radius = body_radius
        self.keep_clear = keep_clear
        self.acceleration = acceleration
        self.space = space
        self.interval_length = interval_length
        self.waittime = waittime
        self.obstacle_timeout = obstacle_timeout
        self.state = State.INITIAL
        self.stopped_at: float | None = None
        self.s_free = float("inf")
        self.clear_since: float | None = None  # [s] since when AVOID's release condition has held
        self._last_lengths: tuple[tuple[Any, ...], Any] | None = None  # the last free lengths (`_lengths_of`)

    def step(
        self,
        now: float,
        command: tuple[float, float] | None,
        obstacles: np.ndarray | None,
        obstacles_time: float | None,
        last_obstacles_arrival: float | None = None,
    ) -> Decision:
        """One decision. `obstacles_time` is the stamp of the newest obstacle list, `last_obstacles_arrival`
        when it arrived (both on the clock of `now`)."""
        previous = self.state
        if command is None or obstacles is None or obstacles_time is None:
            return self._go(State.INITIAL, "stp", True, previous)
        stale = now - obstacles_time > self.obstacle_timeout or (
            last_obstacles_arrival is not None and now - last_obstacles_arrival > self.obstacle_timeout
        )
        vx, va = command
        if stale or not (math.isfinite(vx) and math.isfinite(va) and np.isfinite(obstacles).all()):
            self.stopped_at = None  # the wait for clearance starts again with good data
            return self._go(State.STOP, "stp", True, previous)
        d_stop = float(stopping_distance(vx, self.acceleration)) + self.space
        free = self._free_lengths(vx, va, obstacles, previous is State.AVOID)
        self.s_free = free[0]
        blocked = self.s_free <= d_stop or self._grazes(vx, va, obstacles, d_stop, free[1])
        near = self.s_free <= 2 * d_stop + self.interval_length

        if previous is State.AVOID:
            if self._released(now, vx, va, obstacles, d_stop, free[2]):
                return self._go(State.RUNNING, "stp", False, previous)
            return self._go(State.AVOID, "avd", False, previous)
        if previous in STOPPED and self.stopped_at is not None:
            if not blocked:
                self.stopped_at = None
                return self._go(State.RUNNING, "stp", False, previous)
            if now - self.stopped_at >= self.waittime:
                return self._go(State.AVOID, "avd", False, previous)
            return self._go(State.WAITING, "stp", True, previous)
        if blocked:
            self.stopped_at = now
            return self._go(State.STOP, "stp", True, previous)
        if len(obstacles) == 0:
            return self._go(State.NO_OBSTACLE, "stp", False, previous)
        return self._go(State.WARNING if near else State.RUNNING, "stp", False, previous)

    def _free_lengths(
        self, vx: float, va: float, obstacles: np.ndarray, avoiding: bool
    ) -> tuple[float, float | None, float | None]:
        """s_free [m] of the command at the body radius, at body_radius + keep_clear (`_grazes`; None when
        keep_clear is 0) and at the release's roomy radius (`_released`; None unless AVOID and vx > 0), from one
        pass over the obstacles (`free_arc_length_radii`: the values of one `free_arc_length` call each)."""
        if len(obstacles) == 0:
            inf = float("inf")
            return inf, inf, inf
        radii = [self.body_radius]
        graze = self.keep_clear > 0
        if graze:
            radii.append(self.body_radius + self.keep_clear)
        roomy = avoiding and vx > 0
        if roomy:
            radii.append(self.body_radius + max(self.space, self.keep_clear))
        lengths = self._lengths_of(vx, va, obstacles, tuple(radii))
        return lengths[0], lengths[1] if graze else None, lengths[-1] if roomy else None

    def _lengths_of(self, vx: float, va: float, obstacles: np.ndarray, radii: tuple[float, ...]) -> Any:
        """`free_arc_length_radii`, given again when the command (its bits), the radii and the obstacles (their
        bytes) are those of the last call: a robot standing before a still world gets the same command and the
        same circles every cycle (196 of the default run's 1606); comparing 2–3 KiB costs ~1 µs of the ~40 µs."""
        key = (struct.pack("2d", vx, va), radii, obstacles.dtype.str, obstacles.shape, obstacles.tobytes())
        last = self._last_lengths
        if last is not None and last[0] == key:
            return last[1]
        lengths = free_arc_length_radii(vx, va, obstacles, radii)
        self._last_lengths = (key, lengths)
        return lengths

    def _grazes(self, vx: float, va: float, obstacles: np.ndarray, d_stop: float, free: float | None = None) -> bool:
        """Extension keep_clear (0: never, the seed's rule): whether the command's arc comes within body_radius +
        keep_clear + r of an obstacle within the stopping distance d_stop, so that the robot would pass it closer
        than keep_clear: such an arc counts as blocked (STOP, WAITING, then the avoid side steers round with its
        room). The seed's stop side never steers, so without it a robot follows its path past a doorway's edge
        or a post with only the body's clearance (issue 14: 0.077 m beside an off-centre doorway)."""
        if self.keep_clear <= 0 or len(obstacles) == 0:
            return False
        if free is None:  # (not computed by `_free_lengths`)
            free = free_arc_length(vx, va, obstacles, self.body_radius + self.keep_clear)
        return free <= d_stop

    def _released(
        self, now: float, vx: float, va: float, obstacles: np.ndarray, d_stop: float, free: float | None = None
    ) -> bool:
        """AVOID hands back to RUNNING (module docstring, "leaving AVOID") when the command goes forward, its arc
        is free beyond the warning horizon 2·d_stop + interval_length with `space` (or keep_clear, the larger)
        kept around the body too (contact at body_radius + max(space, keep_clear) + r), and that has held for
        `release_hold` (interval_length / vx, at most RELEASE_HOLD_MAX)."""
        roomy = self.body_radius + max(self.space, self.keep_clear)  # (so a robot released is not grazing)
        if free is None:  # (not computed by `_free_lengths`)
            free = free_arc_length(vx, va, obstacles, roomy) if vx > 0 and len(obstacles) else float("inf")
        if vx <= 0 or free <= 2 * d_stop + self.interval_length:  # a pure rotation says nothing of the path
            self.clear_since = None
            return False
        if self.clear_since is None:
            self.clear_since = now
        return now - self.clear_since >= release_hold(self.interval_length, vx)

    def _go(self, state: State, side: str, zero: bool, previous: State) -> Decision:
        if state is not State.AVOID:
            self.clear_since = None
        self.state = state
        return Decision(state, side, zero, state is not previous)


class ObstacleMonitor(DataFlowComponent):
    """Routes the target velocity to CollisionDetection or ObstacleAvoidance (module docstring)."""

    events: ClassVar[dict[str, str] | None] = {}  # emits none
    min_rate: ClassVar[float | None] = 10.0  # [Hz] as CollisionDetection's: a cycle is the reaction time of STOP

    in_vel = InPort(IIS.TimedVelocity2D)
    obstacles = InPort(RTC.TimedObstacles)
    out_vel_stp = OutPort(IIS.TimedVelocity2D)
    obstacles_stp = OutPort(RTC.TimedObstacles)
    out_vel_avd = OutPort(IIS.TimedVelocity2D)
    obstacles_avd = OutPort(RTC.TimedObstacles)
    state = OutPort(IIS.TimedState)

    class Config(ConfigModel):
        """Physical quantities have physical minimums (1 cm, 0.01 m/s², ...), not 0: below them the formulas
        divide by almost nothing."""

        body_radius: float = param(0.1, ge=0.01, le=5, unit="m", description="robot radius (ロボットの半径)")
        speed_weight: float = param(0.3, ge=0, le=100, description="unused here (ObstacleAvoidance has its own)")
        turn_weight: float = param(0.3, ge=0, le=100, description="unused here (ObstacleAvoidance has its own)")
        length_weight: float = param(0.3, ge=0, le=100, description="unused here (ObstacleAvoidance has its own)")
        interval_length: float = param(
            0.3, ge=0.01, le=10, unit="m", description="warning and hysteresis margin along the path (衝突判定の間隔)"
        )
        space: float = param(0.5, ge=0, le=10, unit="m", description="distance kept to an obstacle (車間距離)")
        acceleration: float = param(0.1, ge=0.01, le=10, unit="m/s²", description="deceleration used to stop (減速度)")
        point_thread_1: float = param(400.0, ge=0, le=1e6, description="unused, as the seed says (未使用)")
        point_thread_2: float = param(550.0, ge=0, le=1e6, description="unused, as the seed says (未使用)")
        waittime: float = param(
            5.0, ge=0, le=3600, unit="s", description="how long to wait for a blocked path to clear before AVOID"
        )
        obstacle_timeout: float = param(
            0.5, ge=0.05, le=2, unit="s", description="extension: obstacles older than this (or none) → STOP, zero"
        )
        keep_clear: float = param(
            0.0,
            ge=0,
            le=5,
            unit="m",
            description="extension: a commanded arc passing an obstacle within the stopping distance closer than "
            "this beyond body_radius counts as blocked (0: the seed's rule, contact at body_radius only)",
        )

    @classmethod
    def lookahead_needed(cls, config: Config, speed: float) -> float:
        """[m] ahead of the robot's centre that the monitor judges at `speed` [m/s] (rtcpy_components.safety):
        its warning horizon 2·d_stop + interval_length with `space` (or keep_clear, the larger) kept around the
        body (leaving AVOID), body_radius + max(space, keep_clear) + 2·(speed²/(2·acceleration) + space) +
        interval_length."""
        d_stop = speed * speed / (2 * config.acceleration) + config.space
        return float(config.body_radius + max(config.space, config.keep_clear) + 2 * d_stop + config.interval_length)

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.start_afresh()

    def start_afresh(self) -> None:
        """Every per-activation attribute with its initial value, in one place: called at construction (so
        status_text, extra_status and report answer before activation) and at each activation."""
        self.machine = self._machine()
        self.guard = InputGuard()
        self.known_obstacles: RTC.TimedObstacles | None = None  # the newest usable list, as it came
        self.known_xyr: np.ndarray | None = None  # its circles, cleaned
        self.known_arrival: float | None = None  # [s] when it arrived
        self.state_written = -math.inf  # [s] when `state` was last written
        self.started = self.now()  # [s] the time `history` counts from
        self.history: list[tuple[float, str]] = []  # [s since activation, state]

    def _machine(self) -> MonitorStateMachine:
        c = self.config
        return MonitorStateMachine(
            body_radius=c.body_radius,
            acceleration=c.acceleration,
            space=c.space,
            interval_length=c.interval_length,
            waittime=c.waittime,
            obstacle_timeout=c.obstacle_timeout,
            keep_clear=c.keep_clear,
        )

    def on_activated(self, ec_id: int) -> None:
        self.start_afresh()

    def on_config_changed(self, changed: frozenset[str]) -> None:
        state, stopped_at = self.machine.state, self.machine.stopped_at
        self.machine = self._machine()
        self.machine.state, self.machine.stopped_at = state, stopped_at

    def on_execute(self, ec_id: int) -> None:
        now = self.now()
        fresh = self.obstacles.read_newest()
        if fresh is not None:
            xyr = self.guard.obstacles(fresh)
            if xyr is not None:
                self.known_obstacles, self.known_xyr, self.known_arrival = fresh, xyr, now
        cmd = self.in_vel.read_newest()
        if cmd is None:
            self._write_state(now, force=False)
            return
        self.guard.command(cmd)  # counts a non-finite command; the machine stops on it
        known = self.known_obstacles
        decision = self.machine.step(
            now,
            (cmd.data.vx, cmd.data.va),
            self.known_xyr,
            known.tm.to_seconds() if known is not None else None,
            self.known_arrival,
        )
        vel = velocity_message(cmd.tm, 0.0, 0.0, cmd) if decision.zero_velocity else cmd
        if decision.side == "stp":
            self.out_vel_stp.write(vel)
            if fresh is not None:
                self.obstacles_stp.write(fresh)
        else:
            self.out_vel_avd.write(vel)
            if fresh is not None:
                self.obstacles_avd.write(fresh)
        if decision.changed:
            self.history.append((now - self.started, decision.state.name))
            self.log.info("state %s (s_free %.2f m)", decision.state.name, self.machine.s_free)
        self._write_state(now, force=decision.changed, tm=cmd.tm)

    def _write_state(self, now: float, force: bool, tm: RTC.Time | None = None) -> None:
        if force or now - self.state_written >= STATE_PERIOD:
            st = self.machine.state
            self.state.write(IIS.TimedState(tm or RTC.Time.from_seconds(now), int(st), st in STOPPED))
            self.state_written = now

    def status_text(self) -> str:
        return f"{self.machine.state.name} s_free={self.machine.s_free:.2f} m"

    def extra_status(self) -> dict[str, Any]:
        return {"state": self.machine.state.name, **self.guard.as_dict()}

    def report(self, directory: Path) -> dict[str, object]:
        """For `rtcpy run --report`: the list of [t, state] changes (t [s] since activation)."""
        return {"states": [[round(t, 3), s] for t, s in self.history]}
