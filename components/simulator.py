"""Simulator: a differential-drive robot in a 2-D world, with a simulated Hokuyo URG that speaks SCIP 2.0.

Ports
    vel    InPort   IIS::TimedVelocity2D  the velocity to drive (fan-in: CollisionDetection and ObstacleAvoidance)
    state  InPort   IIS::TimedState       ObstacleMonitor's state, only to record it in the trajectory
    pose   OutPort  IIS::TimedPose2D      the robot's pose in the world frame, every cycle

Configuration (bounds and units in `Config`; `rtcpy describe Simulator`)
    world                  configs/worlds/default.yaml (relative to the system file)
    urg_device             ${RTCPY_RUNTIME_DIR}/urg0: the pty symlink (real clock) or the in-process device name
                           (virtual clock) that LRFCapture_URG0's device_port names; per user and per system
    urg_model              UTM-30LX (1081 beams, 0.25°, 270°, 40 Hz, 23 mm–60 m) or URG-04LX
    max_acceleration       1.0 [m/s²], max_turn_acceleration 3.0 [rad/s²]: the drive's limits
    max_speed              1.0 [m/s], max_turn_rate 2.0 [rad/s]
    command_timeout        0.5 [s]: a command older than that (by its time stamp) is not followed: the drive
                           brakes to a stop, as a motor driver's watchdog

The drive, as a real one:
- it follows the newest command, accelerating towards it within the limits, along the exact arc of (v, ω);
- its watchdog times a command from the command's *stamp* (`tm`), so a command that waited in a buffer while
  the process was stalled is as old as it really is;
- a command that is not finite (NaN, ±inf in vx, vy or va) is refused as a stop: the target becomes zero,
  the refusal is counted (`nonfinite_commands`) and logged once; it is never clamped into a speed;
- a long gap between two cycles (a stall: `kill -STOP`, a suspended laptop) is integrated in sub-steps short
  enough that the body moves at most half its radius between two collision checks (`move`), so the robot cannot
  tunnel through a wall or a box; the command holds until its stamp + command_timeout, then the drive brakes;
  a gap needing more than `MAX_SUBSTEPS` sub-steps is not simulated further: the robot is stopped where it is
  and the log says so.

The URG ray-casts the world (walls, boxes, circles and movers at the scan's time) from the robot's pose; a beam
that hits nothing within DMAX returns the error code 1, as "no echo". Faults of the world file are injected into
the URG at their times by a task the component owns (unplug for `duration`, then replug; garbage, silence,
bad_checksum), so nothing of a fault outlives the activation. A contact of the body with the world is a
`collision` event (fatal for `rtcpy run --until`).

What a run keeps is bounded, whatever its length: the trajectory (`Thinned`, `TRAJECTORY_ROWS` rows at an even
step, state changes kept), what the URG saw (`SEEN_POINTS` points) and the first `MAX_STOPS` stops. The report's
numbers are counted on every cycle, so thinning never changes them. Report keys:
    collisions            number of times the body came into contact with the world
    min_clearance_m       [m] the smallest distance from the body's edge to the world over the run (inf: none)
    stops                 [[t [s], why], ...] each STOP of ObstacleMonitor (the first MAX_STOPS) and its cause
    stops_total           every STOP, also those beyond MAX_STOPS
    nonfinite_commands    velocity commands refused as a stop because a value was NaN or infinite
    stale_commands        commands already older than command_timeout (by their stamp) when read
    long_gaps             cycles that came more than LONG_GAP_S after the previous one (stalls)
    max_cycle_gap_s       [s] the longest time between two cycles
    halted                gaps too long to simulate (the robot was stopped where it was)
    urg_scans_sent        scans the simulated URG sent
and the files trajectory.csv (t [s], x [m], y [m], theta [rad], vx [m/s], va [rad/s], state) and trajectory.png.
"""

from __future__ import annotations

import asyncio
import csv
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Literal, TypeVar

import numpy as np

from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, SourceError, expand, is_virtual, param
from rtcpy_idl import IIS, RTC
from rtcpy_idl.iis import State

from .hokuyo.simulated import MODELS, SimulatedURG
from .hokuyo.transport import register_memory_device, unregister_memory_device
from .world import World, load_world

if TYPE_CHECKING:
    from .safety import Robot

__all__ = ["Drive", "Motion", "Simulator", "Thinned", "integrate", "move"]

NO_ECHO = 1  # URG error code written where a beam hits nothing
_BEAM_OFFSETS: dict[Any, np.ndarray] = {}  # per sensor model's parameters: step angles from the front [rad]
MAX_SUBSTEP_S = 0.05  # [s] the longest sub-step of the drive's integration
MAX_SUBSTEPS = 1000  # sub-steps of one cycle at most; a longer gap halts the robot
LONG_GAP_S = 0.5  # [s] a gap between cycles longer than this is logged and counted as a stall
MAX_STOPS = 1000  # STOPs kept for the report (all are counted)
MAX_SCAN_TESTS = 300_000  # beam-object tests of one scan from the start (~45 ns each): beyond, `check` refuses

Row = tuple[float, float, float, float, float, float, str]  # t, x, y, theta, vx, va, state


def _scan_key(model: Any, x: float, y: float, th: float, movers: list[tuple[float, float, float]]) -> tuple[Any, bytes]:
    """What a scan of the world depends on, exactly: the sensor model and the bits of the pose and of every
    mover's (x, y, r) (bytes, so −0.0 and 0.0 differ, and a NaN equals itself)."""
    values = [x, y, th, *(v for row in movers for v in row)]
    return model, struct.pack(f"{len(values)}d", *values)


def integrate(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact pose after dt along the arc of (v, ω): θ' = θ + ω dt, x' = x + (v/ω)(sin θ' − sin θ),
    y' = y − (v/ω)(cos θ' − cos θ); a straight line when ω ≈ 0."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    th2 = th + w * dt
    r = v / w
    return x + r * (math.sin(th2) - math.sin(th)), y - r * (math.cos(th2) - math.cos(th)), th2


def _approach(current: float, target: float, step: float) -> float:
    return current + max(-step, min(step, target - current))


def _clip(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


@dataclass(frozen=True)
class Drive:
    """The drive's limits: |v| ≤ max_speed [m/s], |ω| ≤ max_turn_rate [rad/s], |dv/dt| ≤ max_acceleration
    [m/s²], |dω/dt| ≤ max_turn_acceleration [rad/s²]."""

    max_speed: float = 1.0
    max_turn_rate: float = 2.0
    max_acceleration: float = 1.0
    max_turn_acceleration: float = 3.0


@dataclass
class Motion:
    """What `move` did: the final pose and velocity, and what happened on the way."""

    pose: tuple[float, float, float]
    velocity: tuple[float, float]
    substeps: int = 0
    contacts: list[tuple[float, float, float]] = field(default_factory=list)  # (t, x, y) entering contact
    in_contact: bool = False
    min_clearance: float = math.inf
    halted: bool = False  # the gap needed more than MAX_SUBSTEPS sub-steps: the robot was stopped


def substep_length(radius: float, drive: Drive) -> float:
    """h = min(MAX_SUBSTEP_S, r / (2 v_max)) [s]: between two collision checks the body moves at most half its
    radius, so the disks at two successive checks overlap and no wall or post fits between them."""
    return min(MAX_SUBSTEP_S, 0.5 * radius / drive.max_speed)


def move(
    world: World,
    pose: tuple[float, float, float],
    velocity: tuple[float, float],
    target: tuple[float, float],
    *,
    t: float,
    dt: float,
    hold: float,
    drive: Drive,
    radius: float,
    in_contact: bool = False,
) -> Motion:
    """The robot over the world times [t, t + dt] [s].

    Each sub-step (at most `substep_length`, and split where the command expires) moves (v, ω) towards the
    target, clipped to the drive's limits, by at most a·h and α·h, while the command holds (`hold` seconds from
    t: its stamp + command_timeout − t), and towards zero after (the watchdog); then integrates the arc and
    checks the clearance at its end (movers where they are then). Once the robot stands still with the command
    expired, the rest of the gap needs no sub-step. After MAX_SUBSTEPS sub-steps the robot is stopped where
    it is (`halted`)."""
    x, y, th = pose
    v, w = velocity
    tv, tw = _clip(target[0], drive.max_speed), _clip(target[1], drive.max_turn_rate)
    h = substep_length(radius, drive)
    m = Motion(pose, velocity, in_contact=in_contact)
    elapsed = 0.0
    checked_end = False
    while elapsed < dt:
        holding = elapsed < hold
        if not holding and v == 0.0 and w == 0.0:
            break  # standing still with no command: nothing moves but the movers
        if m.substeps >= MAX_SUBSTEPS:
            v = w = 0.0
            m.halted = True
            break
        step = min(h, dt - elapsed, hold - elapsed if holding else math.inf)
        goal_v, goal_w = (tv, tw) if holding else (0.0, 0.0)
        v = _approach(v, goal_v, drive.max_acceleration * step)
        w = _approach(w, goal_w, drive.max_turn_acceleration * step)
        x, y, th = integrate(x, y, th, v, w, step)
        elapsed += step
        m.substeps += 1
        checked_end = elapsed >= dt
        _check_contact(world, m, x, y, radius, t + min(elapsed, dt))
    if not checked_end:
        _check_contact(world, m, x, y, radius, t + dt)
    m.pose, m.velocity = (x, y, th), (v, w)
    return m


def _check_contact(world: World, m: Motion, x: float, y: float, radius: float, t: float) -> None:
    clearance = world.clearance(x, y, radius, t)
    m.min_clearance = min(m.min_clearance, clearance)
    touching = clearance < 0
    if touching and not m.in_contact:
        m.contacts.append((t, x, y))
    m.in_contact = touching


T = TypeVar("T")


class Thinned(Generic[T]):
    """At most `capacity` (by weight) of a stream of items, evenly spread over all of it: every `every`-th item
    is kept; when the store is full, every other kept item is dropped and `every` doubles (an oscilloscope's
    roll mode: a run of any length keeps its whole span, at a coarser step). Items offered with `keep=True` (a
    change of state) survive the thinning while they weigh at most half the capacity."""

    def __init__(self, capacity: int, every: int = 1) -> None:
        self.capacity = capacity
        self.every = every
        self.offered = 0
        self._items: list[tuple[int, T, int, bool]] = []  # (index offered, item, weight, keep)
        self._weight = 0

    def add(self, item: T, weight: int = 1, keep: bool = False) -> None:
        n = self.offered
        self.offered += 1
        if n % self.every and not keep:
            return
        self._items.append((n, item, weight, keep))
        self._weight += weight
        while self._weight >= self.capacity and len(self._items) > 1:
            self._thin()

    def offer(self, make: Callable[[], tuple[T, int]]) -> None:
        """`add(*make())`, calling `make` only when the item would be kept (building it can cost more than
        the thinning saves)."""
        if self.offered % self.every:
            self.offered += 1
            return
        self.add(*make())

    def _thin(self) -> None:
        every = 2 * self.every
        marked = sum(w for _, _, w, k in self._items if k)
        protect = marked <= self.capacity // 2
        self._items = [it for it in self._items if it[0] % every == 0 or (it[3] and protect)]
        self._weight = sum(w for _, _, w, _ in self._items)
        self.every = every

    @property
    def items(self) -> list[T]:
        return [item for _, item, _, _ in self._items]

    def __len__(self) -> int:
        return len(self._items)


@dataclass
class _Run:
    """Everything of one activation."""

    world: World
    t0: float  # loop time of world time 0
    last: float  # loop time of the previous cycle
    x: float
    y: float
    th: float
    trajectory: Thinned[Row]
    seen: Thinned[np.ndarray]
    urg: SimulatedURG
    device: str
    v: float = 0.0
    w: float = 0.0
    target: tuple[float, float] = (0.0, 0.0)
    command_until: float = -math.inf  # loop time until which the newest command holds
    monitor_state: str = ""
    stops: list[tuple[float, float, float, str]] = field(default_factory=list)  # t, x, y, why
    stops_total: int = 0
    fault_until: dict[str, float] = field(default_factory=dict)
    collisions: int = 0
    in_contact: bool = False
    min_clearance: float = math.inf
    nonfinite_commands: int = 0
    stale_commands: int = 0
    long_gaps: int = 0
    max_gap: float = 0.0
    halted: int = 0
    active: bool = True
    memory_factory: Callable[[], Any] | None = None
    shapes: dict[str, list[Any]] | None = None  # the static world as `extra_status()["world"]` gives it
    scan: tuple[tuple[Any, bytes], np.ndarray, np.ndarray, np.ndarray] | None = None  # key, angles, dist, mm
    scans_reused: int = 0  # scans at the previous scan's pose and movers: not cast again (`_ranges`)


class Simulator(DataFlowComponent):
    """The world, the robot and its URG (module docstring)."""

    events: ClassVar[dict[str, str] | None] = {
        "collision": "the body touched the world (fatal)",
        "fault": "a URG fault was injected",
    }

    vel = InPort(IIS.TimedVelocity2D)
    state = InPort(IIS.TimedState)
    pose = OutPort(IIS.TimedPose2D)

    TRAJECTORY_ROWS = 20_000  # rows of trajectory.csv at most (8 min at 40 Hz before thinning starts)
    SEEN_POINTS = 100_000  # points seen by the URG kept for trajectory.png (1.6 MB)

    class Config(ConfigModel):
        world: str = param(
            "configs/worlds/default.yaml", max_length=4096, description="world file (YAML), relative to the system file"
        )
        urg_device: str = param(
            "${RTCPY_RUNTIME_DIR}/urg0",
            max_length=1024,
            description="where the simulated URG appears: a pty symlink (real clock) or an in-process device name "
            "(virtual clock); ${RTCPY_RUNTIME_DIR} is the system's own directory",
        )
        urg_model: Literal["UTM-30LX", "URG-04LX"] = param(
            "UTM-30LX", description="the simulated URG model (a change applies at the next activation)"
        )
        max_acceleration: float = param(
            1.0, gt=0, le=20.0, unit="m/s²", description="the drive's largest linear acceleration"
        )
        max_turn_acceleration: float = param(
            3.0, gt=0, le=50.0, unit="rad/s²", description="the drive's largest angular acceleration"
        )
        max_speed: float = param(1.0, gt=0, le=10.0, unit="m/s", description="the drive's largest linear speed")
        max_turn_rate: float = param(2.0, gt=0, le=20.0, unit="rad/s", description="the drive's largest turn rate")
        command_timeout: float = param(
            0.5,
            gt=0,
            le=10.0,
            unit="s",
            description="a command older than this (by its time stamp) is not followed: the drive brakes to a stop "
            "(the system check keeps it at most ObstacleMonitor's obstacle_timeout where the stack drives it)",
        )

    _run: _Run | None = None

    @classmethod
    def declared_robot(cls, config: Config, base_dir: Path | None) -> Robot | None:
        """The simulated robot, for the avoid stack's check (rtcpy_components.safety.robots): its world's
        robot.radius, this drive's max_acceleration and max_turn_acceleration, and its URG at the robot's centre
        facing ahead on urg_device. None when the world cannot be read (the Simulator's own check refuses the
        system then)."""
        from .safety import Robot  # safety imports this module

        path = Path(config.world)
        if not path.is_absolute():
            path = (base_dir or Path.cwd()) / path
        try:
            world = load_world(path)
        except (SourceError, OSError, ValueError):
            return None
        return Robot(
            source="Simulator",
            radius=float(world.robot.radius),
            radius_from=f"the Simulator's world {path.name}: robot.radius",
            max_acceleration=float(config.max_acceleration),
            max_turn_acceleration=float(config.max_turn_acceleration),
            drive_from="the Simulator",
            sensor=(0.0, 0.0, 0.0),
            sensor_device=expand(config.urg_device),
            sensor_from="the Simulator's simulated URG, at the robot's centre facing ahead",
        )

    def _world_path(self) -> Path:
        path = Path(self.config.world)
        return path if path.is_absolute() else self.base_dir / path

    def check(self) -> None:
        """The world is valid (file:line) and can be ray-cast at the URG's rate from the robot's start."""
        world = load_world(self._world_path())
        p = MODELS[self.config.urg_model].params
        x, y, th = world.robot.start
        cost = world.scan_cost((x, y), self._beam_angles(th), 0.0, p.dmax / 1000.0)
        if cost > MAX_SCAN_TESTS:
            raise ValueError(
                f"world {self.config.world}: one scan from the robot's start needs {cost} beam-obstacle tests "
                f"(at most {MAX_SCAN_TESTS}): ray casting cannot keep the {self.config.urg_model}'s "
                f"{1 / p.scan_period:g} Hz; use fewer or smaller obstacles"
            )
        if not self.config.urg_device.strip():
            raise ValueError("urg_device is empty")

    def _beam_angles(self, th: float, p: Any = None) -> np.ndarray:
        """The world angle [rad] of every step of the URG `p` (default: the configured model's):
        th + (step − AFRT)·2π/ARES (the offsets made once per model)."""
        p = p or MODELS[self.config.urg_model].params
        offsets = _BEAM_OFFSETS.get(p)
        if offsets is None:
            offsets = _BEAM_OFFSETS[p] = (np.arange(p.amax + 1) - p.afrt) * (2 * np.pi / p.ares)
            offsets.flags.writeable = False
        return th + offsets

    async def on_activated(self, ec_id: int) -> None:
        world = load_world(self._world_path())
        loop = asyncio.get_running_loop()
        now = loop.time()
        x, y, th = world.robot.start
        urg = SimulatedURG(MODELS[self.config.urg_model], ranges=self._ranges)
        run = _Run(
            world=world,
            t0=now,
            last=now,
            x=x,
            y=y,
            th=th,
            trajectory=Thinned(self.TRAJECTORY_ROWS),
            seen=Thinned(self.SEEN_POINTS, every=10),
            urg=urg,
            device=expand(self.config.urg_device),
        )
        if is_virtual():
            run.memory_factory = urg.memory_stream
            register_memory_device(run.device, urg.memory_stream)
        else:
            await urg.open_pty(run.device)  # refuses a path that is not its own link
        self._run = run
        if world.faults:
            self.spawn(self._inject_faults(run), "faults")

    async def on_deactivated(self, ec_id: int) -> None:
        run = self._run
        if run is None:
            return
        run.active = False  # a replug still pending must not bring the device back
        if run.memory_factory is not None:
            unregister_memory_device(run.device, run.memory_factory)
        await run.urg.close()

    # -- URG faults ---------------------------------------------------------------------------------------
    async def _inject_faults(self, run: _Run) -> None:
        """The world's faults at their times (an owned task: cancelled with the activation)."""
        loop = asyncio.get_running_loop()
        for f in sorted(run.world.faults, key=lambda f: f.t):
            await asyncio.sleep(max(0.0, run.t0 + f.t - loop.time()))
            self.log.warning("injecting URG fault %s for %.1f s", f.type, f.duration)
            t = loop.time() - run.t0
            run.fault_until[f.type] = t + f.duration
            self.emit("fault", type=f.type, t=t, duration=f.duration)
            if f.type == "unplug":
                run.urg.unplug()
                self.spawn(self._replug_after(run, f.duration), "replug")
            else:
                run.urg.inject(f.type, f.duration)

    async def _replug_after(self, run: _Run, duration: float) -> None:
        await asyncio.sleep(duration)
        if not run.active:
            return
        if is_virtual():
            run.urg.plugged = True
        else:
            await run.urg.replug()

    @property
    def sim_time(self) -> float:
        """World time [s] since activation (0 before)."""
        if self._run is None:
            return 0.0
        return asyncio.get_running_loop().time() - self._run.t0

    def _why_stopped(self, run: _Run, t: float) -> str:
        """What made ObstacleMonitor stop: an active URG fault, or the nearest thing ahead."""
        faults = [k for k, until in run.fault_until.items() if t <= until + 1.0]
        if faults:
            return f"URG {faults[0]}"
        kind, _ = run.world.nearest(run.x + 0.5 * math.cos(run.th), run.y + 0.5 * math.sin(run.th), t)
        return f"{kind} ahead"

    # -- the URG's view ---------------------------------------------------------------------------------
    def _ranges(self, t: float) -> np.ndarray:
        """The URG's ranges [mm] at loop time t: the world ray-cast from the robot's pose (module docstring).
        A scan at the very same pose (x, y, θ bit for bit) among movers at the very same places, by the same
        sensor model, is the same array (the cast is a function of these alone: the walls, boxes and posts do
        not move), so it is cast once and reused while the robot stands (189 of the default run's 1607 scans);
        read-only, as it is shared."""
        run = self._run
        if run is None:
            return np.full(MODELS[self.config.urg_model].params.amax + 1, NO_ECHO, dtype=np.int64)
        # the model the device was made with at activation: `urg_model` changed at run time applies at the next
        # activation (BV8: the cast took the new model's 726 steps while the device still spoke as a UTM-30LX,
        # every frame an error until reactivation)
        p = run.urg.model.params
        key = _scan_key(p, run.x, run.y, run.th, run.world._mover_rows(t - run.t0))
        cached = run.scan
        if cached is not None and cached[0] == key:
            run.scans_reused += 1
            _, angles, dist, mm = cached
        else:
            angles = self._beam_angles(run.th, p)
            dist = run.world.ray_cast((run.x, run.y), angles, t - run.t0, p.dmax / 1000.0)
            mm = np.rint(dist * 1000.0)  # np.round's own rounding, without its wrapper; inf (no echo) fails below
            mm = np.where((mm >= p.dmin) & (mm <= p.dmax), mm, NO_ECHO).astype(np.int64)
            mm.flags.writeable = False  # shared with the next scans at this pose: nobody may change it
            run.scan = (key, angles, dist, mm)

        def seen() -> tuple[np.ndarray, int]:  # what the sensor saw near by, for the report's plot
            ok = np.isfinite(dist) & (dist < 5.0)
            pts = np.column_stack((run.x + dist[ok] * np.cos(angles[ok]), run.y + dist[ok] * np.sin(angles[ok])))
            return pts, max(1, len(pts))

        run.seen.offer(seen)
        return mm

    # -- the robot --------------------------------------------------------------------------------------
    def on_execute(self, ec_id: int) -> None:
        run = self._run
        assert run is not None
        now = asyncio.get_running_loop().time()
        start, dt = run.last, now - run.last
        run.last = now
        phases = self._phases(run, start, now)
        state_changed = self._take_states(run, now)
        c = self.config
        drive = Drive(c.max_speed, c.max_turn_rate, c.max_acceleration, c.max_turn_acceleration)
        substeps, halted = 0, False
        for a, b, target, until in phases:
            m = move(
                run.world,
                (run.x, run.y, run.th),
                (run.v, run.w),
                target,
                t=a - run.t0,
                dt=b - a,
                hold=until - a,
                drive=drive,
                radius=run.world.robot.radius,
                in_contact=run.in_contact,
            )
            (run.x, run.y, run.th), (run.v, run.w) = m.pose, m.velocity
            self._account(run, m)
            substeps, halted = substeps + m.substeps, halted or m.halted
        self._account_gap(run, dt, substeps, halted)
        t = now - run.t0
        run.trajectory.add((t, run.x, run.y, run.th, run.v, run.w, run.monitor_state), keep=state_changed)
        pose = IIS.TimedPose2D(tm=RTC.Time.from_seconds(self.now()), data=RTC.Pose2D(RTC.Point2D(run.x, run.y), run.th))
        self.pose.write(pose)

    def _phases(self, run: _Run, start: float, now: float) -> list[tuple[float, float, tuple[float, float], float]]:
        """The commands the drive followed over [start, now] (loop times): (from, to, target, holds until).

        A new command applies from its stamp (never before the cycle began: its past is already integrated),
        until its stamp + command_timeout; before it, the previous command, under its own watchdog. In the
        demo the stamp is a cycle old, so the new command covers the whole cycle; after a stall, the command that
        waited in the buffer is as old as its stamp says. A non-finite command is refused as a stop, at once."""
        cmd = self.vel.read_newest()
        if cmd is None:
            return [(start, now, run.target, run.command_until)]
        d = cmd.data
        timeout = self.config.command_timeout
        if not (math.isfinite(d.vx) and math.isfinite(d.vy) and math.isfinite(d.va)):
            run.nonfinite_commands += 1
            if run.nonfinite_commands == 1:
                self.log.warning(
                    "refused a non-finite velocity command (vx=%r, vy=%r, va=%r) as a stop; further ones are "
                    "counted (nonfinite_commands in rtcpy cat)",
                    d.vx,
                    d.vy,
                    d.va,
                )
            run.target, run.command_until = (0.0, 0.0), now + timeout
            return [(start, now, run.target, run.command_until)]
        age = max(0.0, self.now() - cmd.tm.to_seconds())
        if age > timeout:
            run.stale_commands += 1
            if run.stale_commands == 1:
                self.log.warning(
                    "a command stamped %.3f s ago arrived, older than command_timeout (%.3f s): not followed "
                    "(the drive's watchdog times a command from its stamp); further ones are counted",
                    age,
                    timeout,
                )
        begins = min(max(now - age, start), now)
        phases = [(start, begins, run.target, run.command_until)] if begins > start else []
        run.target, run.command_until = (d.vx, d.va), now - age + timeout
        return [*phases, (begins, now, run.target, run.command_until)]

    def _take_states(self, run: _Run, now: float) -> bool:
        """Record ObstacleMonitor's state; True when it changed."""
        changed = False
        while self.state.is_new():
            st = self.state.read()
            if st is None:
                break
            try:
                name = State(st.id).name
            except ValueError:
                name = f"state {st.id}"
            if name == "STOP" and run.monitor_state != "STOP":
                run.stops_total += 1
                if len(run.stops) < MAX_STOPS:
                    t = now - run.t0
                    run.stops.append((t, run.x, run.y, self._why_stopped(run, t)))
            changed = changed or name != run.monitor_state
            run.monitor_state = name
        return changed

    def _account(self, run: _Run, m: Motion) -> None:
        """Collisions and clearance of one motion."""
        run.min_clearance = min(run.min_clearance, m.min_clearance)
        run.in_contact = m.in_contact
        for t, x, y in m.contacts:
            run.collisions += 1
            self.emit("collision", fatal=True, t=round(t, 3), x=round(x, 3), y=round(y, 3))

    def _account_gap(self, run: _Run, dt: float, substeps: int, halted: bool) -> None:
        """Stalls: a long time between two cycles is counted and said."""
        run.max_gap = max(run.max_gap, dt)
        if dt > LONG_GAP_S:
            run.long_gaps += 1
            self.log.warning(
                "no cycle for %.2f s (a stall?): the robot was moved over the gap in %d sub-steps with a collision "
                "check after each, each command from its stamp until its stamp + command_timeout",
                dt,
                substeps,
            )
        if halted:
            run.halted += 1
            self.log.error(
                "a gap of %.2f s needs more than %d sub-steps: the robot was stopped where it was", dt, MAX_SUBSTEPS
            )

    # -- what a user sees -------------------------------------------------------------------------------
    def status_text(self) -> str:
        run = self._run
        if run is None:
            return ""
        return (
            f"t={self.sim_time:6.1f}s pose=({run.x:5.2f},{run.y:5.2f},{math.degrees(run.th):4.0f}°) "
            f"v={run.v:4.2f} ω={run.w:5.2f} {run.monitor_state}"
        )

    def extra_status(self) -> dict[str, Any]:
        run = self._run
        if run is None:
            return {}
        return {
            "pose": [run.x, run.y, run.th],
            "v": run.v,
            "w": run.w,
            "collisions": run.collisions,
            "min_clearance_m": run.min_clearance,
            "urg_scans_sent": run.urg.scans_sent,
            "urg_scans_reused": run.scans_reused,
            "urg_device": run.device,
            "nonfinite_commands": run.nonfinite_commands,
            "stale_commands": run.stale_commands,
            "long_gaps": run.long_gaps,
            "max_cycle_gap_s": run.max_gap,
            "halted": run.halted,
            "trajectory_rows": len(run.trajectory),
            "world": self._world_shapes(run),
        }

    def _world_shapes(self, run: _Run) -> dict[str, Any]:
        """The world for a viewer (the live page), in m of the world frame, rounded to the mm: `walls`
        [[x1, y1, x2, y2]], `boxes` [[[x, y] × 4 corners]], `circles` [[x, y, r]] (posts), `movers`
        [[x, y, r]] where they are now, at world time `t` [s]. The static part is built once per activation."""
        w = run.world
        if run.shapes is None:
            sides = w.segments[len(w.walls) :].reshape(-1, 4, 4)[:, :, :2]
            run.shapes = {
                "walls": np.round(w.segments[: len(w.walls)], 3).tolist(),
                "boxes": np.round(sides, 3).tolist(),
                "circles": np.round(w.static_circles, 3).tolist(),
            }
        t = self.sim_time
        return {**run.shapes, "movers": np.round(w.mover_circles(t), 3).tolist(), "t": round(t, 3)}

    # -- the report ---------------------------------------------------------------------------------------
    def report(self, directory: Path) -> dict[str, Any]:
        run = self._run
        if run is None:
            return {}
        rows = run.trajectory.items
        with open(directory / "trajectory.csv", "w", newline="") as f:
            out = csv.writer(f)
            out.writerow(["t", "x", "y", "theta", "vx", "va", "state"])
            for row in rows:
                out.writerow([f"{row[0]:.3f}", *(f"{v:.4f}" for v in row[1:6]), row[6]])
        from .plot import plot_run

        plot_run(run.world, rows, run.seen.items, run.stops, directory / "trajectory.png")
        return {
            "collisions": run.collisions,
            "min_clearance_m": run.min_clearance,
            "stops": [[round(t, 3), why] for t, _, _, why in run.stops],
            "stops_total": run.stops_total,
            "nonfinite_commands": run.nonfinite_commands,
            "stale_commands": run.stale_commands,
            "long_gaps": run.long_gaps,
            "max_cycle_gap_s": run.max_gap,
            "halted": run.halted,
            "urg_scans_sent": run.urg.scans_sent,
        }
