"""The four obstacle components through the runtime: ports in, ports out, on the virtual clock."""

from __future__ import annotations

import asyncio
import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import rtcpy
from rtcpy import (
    ConfigModel,
    DataFlowComponent,
    InPort,
    LifeCycleState,
    OutPort,
    ServiceProvider,
    StateError,
    load_system,
    param,
)
from rtcpy_components.collision_detection import CollisionDetection
from rtcpy_components.geometry import free_arc_length, free_ray_lengths, relax_overlaps
from rtcpy_components.obstacle_avoidance import (
    HEADING_STEP,
    MARK_EVERY,
    MARKS,
    SENSOR_HALF_FOV,
    AvoidanceParams,
    ObstacleAvoidance,
    Plan,
    Progress,
    plan_velocity,
)
from rtcpy_components.velocity import MAX_OBSTACLES
from rtcpy_idl import IIS, RTC, LRFInfo, LRFNotReadyError
from rtcpy_idl.iis import State

from .worldgen import avoid_params


class FakeScan(DataFlowComponent):
    """Publishes a UTM-30LX scan of a wall `wall` metres ahead (0 = nothing), stamped now."""

    out = OutPort(RTC.TimedLongSeq)

    class Config(ConfigModel):
        wall: float = 0.0
        silent: bool = False

    def on_execute(self, ec_id: int) -> None:
        if self.config.silent:
            return
        theta = np.deg2rad((np.arange(1081) - 540) * 0.25)
        d = np.zeros(1081, dtype=np.int32)
        if self.config.wall > 0:
            hit = (np.cos(theta) > 0.3) & (np.abs(np.tan(theta) * self.config.wall) < 0.6)
            d[hit] = (self.config.wall / np.cos(theta[hit]) * 1000).astype(np.int32)
        self.out.write(RTC.TimedLongSeq(RTC.Time.from_seconds(self.now()), d))


class Command(DataFlowComponent):
    """Writes (vx, va) every cycle, stamped now, each stamp one cycle later than the one before."""

    out = OutPort(IIS.TimedVelocity2D)

    class Config(ConfigModel):
        vx: float = 0.5
        va: float = 0.0

    def on_initialize(self) -> None:
        self.sent: list[RTC.Time] = []

    def on_execute(self, ec_id: int) -> None:
        tm = RTC.Time.from_seconds(self.now())
        self.sent.append(tm)
        self.out.write(IIS.TimedVelocity2D(tm=tm, data=RTC.Velocity2D(self.config.vx, 0.0, self.config.va)))


class Probe(DataFlowComponent):
    vel = InPort(IIS.TimedVelocity2D)
    state = InPort(IIS.TimedState)
    obs = InPort(RTC.TimedObstacles)

    def on_initialize(self) -> None:
        self.vels: list[tuple[float, float, RTC.Time]] = []
        self.states: list[int] = []
        self.obstacle_counts: list[int] = []
        self.last_obstacles = np.zeros((0, 3))

    def on_execute(self, ec_id: int) -> None:
        while self.vel.is_new():
            v = self.vel.read()
            self.vels.append((v.data.vx, v.data.va, v.tm))
        while self.state.is_new():
            self.states.append(self.state.read().id)
        while self.obs.is_new():
            o = self.obs.read()
            self.obstacle_counts.append(len(o.obstacles))
            self.last_obstacles = o.xyr


SYSTEM = """
name: obstacles-test
contexts: {{main: {{type: periodic, rate: 40}}}}
components:
  Scan0: {{type: 'tests.test_obstacle_components:FakeScan', config: {{wall: {wall}}}}}
  Cmd0: {{type: 'tests.test_obstacle_components:Command'}}
  # Cmd0 declares no speed bound and no drive is here: judged at 1 m/s, the monitor needs 4.05 m (safety.py)
  Urg_to_Obstacles0: {{type: Urg_to_Obstacles, config: {{max_dist: 4.5}}}}
  ObstacleMonitor0:
    type: ObstacleMonitor
    config: {{body_radius: 0.25, acceleration: 0.5, space: 0.5, waittime: 2.0}}
  CollisionDetection0:
    type: CollisionDetection
    config: {{body_radius: 0.25, acceleration: 0.5, space: 0.5}}
  ObstacleAvoidance0:
    type: ObstacleAvoidance
    config: {{body_radius: 0.25, acceleration: 0.5, space: 0.3}}
  Robot0: {{type: 'tests.test_obstacle_components:Probe'}}
  Side0: {{type: 'tests.test_obstacle_components:Probe'}}
connections:
  - {{from: Scan0.out, to: Urg_to_Obstacles0.urg}}
  - {{from: Urg_to_Obstacles0.obstacle, to: ObstacleMonitor0.obstacles}}
  - {{from: Cmd0.out, to: ObstacleMonitor0.in_vel}}
  - {{from: ObstacleMonitor0.out_vel_stp, to: CollisionDetection0.in_vel}}
  - {{from: ObstacleMonitor0.obstacles_stp, to: CollisionDetection0.obstacles}}
  - {{from: ObstacleMonitor0.out_vel_avd, to: ObstacleAvoidance0.in_vel}}
  - {{from: ObstacleMonitor0.obstacles_avd, to: ObstacleAvoidance0.obstacles}}
  - {{from: CollisionDetection0.out_vel, to: Robot0.vel}}
  - {{from: ObstacleAvoidance0.out_vel, to: Robot0.vel}}
  - {{from: ObstacleMonitor0.state, to: Robot0.state}}
  - {{from: ObstacleMonitor0.obstacles_avd, to: Side0.obs}}
"""


def build(tmp_path: Path, wall: float):
    f = tmp_path / "sys.yaml"
    f.write_text(SYSTEM.format(wall=wall))
    return load_system(f)


def test_free_path_passes_through_with_input_time_stamps(tmp_path, vrun) -> None:
    async def main():
        s = build(tmp_path, 0.0)
        await s.start()
        await asyncio.sleep(1.0)
        await s.stop()
        return s.components["Robot0"], s.components["Side0"], s.components["Cmd0"]

    robot, side, cmd = vrun(main())
    assert robot.vels and all(v[:2] == (0.5, 0.0) for v in robot.vels[5:])
    assert State.NO_OBSTACLE in robot.states
    assert side.obstacle_counts == []  # the unselected side gets nothing
    # Every command of the run reaches the robot once, in the order written, with its own stamp: the outputs
    # are the inputs' stamps exactly (no reordering, no duplicate, no loss), not merely increasing ones.
    stamps = [v[2] for v in robot.vels]
    assert len(set(stamps)) == len(stamps) == len(cmd.sent)
    assert stamps == cmd.sent


def test_wall_stops_then_avoids_after_waittime(tmp_path, vrun) -> None:
    async def main():
        s = build(tmp_path, 0.9)
        await s.start()
        await asyncio.sleep(1.0)
        robot = s.components["Robot0"]
        mid = list(robot.vels)
        await asyncio.sleep(2.0)  # waittime 2 s
        await s.stop()
        return robot, s.components["Side0"], mid, s.components["ObstacleMonitor0"]

    robot, side, mid, monitor = vrun(main())
    # STOP, then WAITING: the monitor itself sends zero (defence in depth), so the robot stands still
    assert mid[-1][:2] == (0.0, 0.0)
    assert [h[1] for h in monitor.history][:3] == ["STOP", "WAITING", "AVOID"]
    assert State.AVOID in robot.states and side.obstacle_counts  # the avoid side now gets the obstacles
    assert all(np.isfinite(v[0]) and np.isfinite(v[1]) for v in robot.vels)


def test_silent_sensor_fails_safe(tmp_path, vrun) -> None:
    async def main():
        s = build(tmp_path, 0.0)
        await s.start()
        await asyncio.sleep(0.5)
        await s.components["Scan0"].set_config("silent", "true")
        await asyncio.sleep(1.0)
        robot = s.components["Robot0"]
        await s.stop()
        return robot

    robot = vrun(main())
    assert robot.vels[-1][:2] == (0.0, 0.0)
    assert robot.states[-1] == State.STOP


# -- one component at a time, on a stepped context, fed by the test ---------------------------------------
class Feed(DataFlowComponent):
    """Output ports the test writes to between two ticks."""

    vel = OutPort(IIS.TimedVelocity2D)
    obs = OutPort(RTC.TimedObstacles)
    scan = OutPort(RTC.TimedLongSeq)


class FakeLRF(DataFlowComponent):
    """An LRFInfo provider whose answers (or error) the test sets."""

    LRF: ServiceProvider[LRFInfo] = ServiceProvider(LRFInfo)

    def on_initialize(self) -> None:
        self.total, self.offset, self.resolution = 721, 0.0, math.radians(0.25)
        self.error: Exception | None = None
        self.asked = 0
        self.LRF.register(self)

    def _answer(self, value: Any) -> Any:
        self.asked += 1
        if self.error is not None:
            raise self.error
        return value

    def getTotalScanPoints(self) -> int:
        return self._answer(self.total)

    def getResolution(self) -> float:
        return self._answer(self.resolution)

    def getOffsetFOV(self) -> float:
        return self._answer(self.offset)


HARNESS = """
name: harness
contexts: {{main: {{type: stepped}}}}
components:
  Feed0: {{type: 'tests.test_obstacle_components:Feed'}}
  LRF0: {{type: 'tests.test_obstacle_components:FakeLRF'}}
  X0: {{type: '{type}', config: {config}}}
  Out0: {{type: 'tests.test_obstacle_components:Probe'}}
connections:
{connections}
services:
{services}
"""
FILTER_PORTS = """  - {from: Feed0.vel, to: X0.in_vel}
  - {from: Feed0.obs, to: X0.obstacles}
  - {from: X0.out_vel, to: Out0.vel}"""
MONITOR_PORTS = """  - {from: Feed0.vel, to: X0.in_vel}
  - {from: Feed0.obs, to: X0.obstacles}
  - {from: X0.out_vel_stp, to: Out0.vel}
  - {from: X0.state, to: Out0.state}"""
URG_PORTS = """  - {from: Feed0.scan, to: X0.urg}
  - {from: X0.obstacle, to: Out0.obs}"""


class Harness:
    """A started stepped system of Feed0 → X0 → Out0; `step()` writes what is given and runs one cycle."""

    def __init__(self, system) -> None:
        self.system = system
        self.feed, self.x, self.out = (system.components[n] for n in ("Feed0", "X0", "Out0"))
        self.lrf = system.components["LRF0"]
        self.t = 100.0

    async def step(self, vel: tuple[float, float] | None = None, obs=None, scan=None) -> None:
        self.t += 0.025
        tm = RTC.Time.from_seconds(self.t)
        if obs is not None:
            self.feed.obs.write(RTC.TimedObstacles.from_xyr(np.asarray(obs, dtype=float), tm))
        if scan is not None:
            self.feed.scan.write(RTC.TimedLongSeq(tm, np.asarray(scan, dtype=np.int32)))
        if vel is not None:
            self.feed.vel.write(IIS.TimedVelocity2D(tm=tm, data=RTC.Velocity2D(vel[0], 0.0, vel[1])))
        await self.system.contexts["main"].tick()

    @property
    def last(self) -> tuple[float, float]:
        return self.out.vels[-1][:2]


def harness(tmp_path: Path, type_: str, config: str = "{}", lrf: bool = False) -> Harness:
    ports = {"Urg_to_Obstacles": URG_PORTS, "ObstacleMonitor": MONITOR_PORTS}.get(type_.split(":")[-1], FILTER_PORTS)
    services = "  - {provider: LRF0.LRF, consumer: X0.LRF}" if lrf else "  []"
    f = tmp_path / "harness.yaml"
    text = HARNESS.format(type=type_, config=config, connections=ports, services=services)
    f.write_text(text.replace("\n  []", " []"))
    return Harness(load_system(f))


def run_harness(tmp_path: Path, type_: str, script, config: str = "{}", lrf: bool = False):
    async def main():
        h = harness(tmp_path, type_, config, lrf)
        await h.system.start()
        try:
            return await script(h)
        finally:
            await h.system.stop()

    return rtcpy.run(main(), clock="virtual")


AHEAD = [[0.9, 0.0, 0.05]]  # 0.9 m ahead: blocks a 0.5 m/s command of both filters' defaults
FILTERS = ["CollisionDetection", "ObstacleAvoidance"]


@pytest.mark.parametrize("type_", FILTERS)
def test_non_finite_commands_are_a_counted_stop(tmp_path, type_) -> None:
    async def script(h: Harness):
        await h.step((0.2, 0.0), obs=[[5.0, 3.0, 0.05]])
        free = h.last
        outs = []
        for bad in [(math.nan, 0.0), (0.5, math.nan), (math.inf, 0.0), (0.2, -math.inf)]:
            await h.step(bad)
            outs.append(h.last)
        return free, outs, h.x.extra_status()

    free, outs, status = run_harness(tmp_path, type_, script)
    assert free == (0.2, 0.0)
    assert outs == [(0.0, 0.0)] * 4
    assert status["nonfinite_commands"] == 4 and status["nonfinite_outputs"] == 0


BAD_CIRCLES = [[math.nan, 0, 0.05], [0.5, math.inf, 0.05], [1.0, 0, math.nan], [2e4, 0, 0.05], [0.3, 0, -math.inf]]


@pytest.mark.parametrize("type_", FILTERS)
def test_non_finite_circles_are_dropped_and_counted_never_blinding(tmp_path, type_) -> None:
    def second_output(obstacles):
        async def script(h: Harness):
            await h.step((0.5, 0.0), obs=AHEAD)
            await h.step((0.5, 0.0), obs=obstacles)
            return h.last, h.x.extra_status()

        return run_harness(tmp_path, type_, script)

    clean, _ = second_output(AHEAD)
    dirty, status = second_output(BAD_CIRCLES + AHEAD)
    assert clean != (0.5, 0.0)  # the obstacle ahead is seen
    assert dirty == clean  # and still seen, the same way, among the bad circles
    assert status["invalid_obstacles"] == len(BAD_CIRCLES) and status["nonfinite_outputs"] == 0


def test_a_negative_radius_is_a_point(tmp_path) -> None:
    async def script(h: Harness):
        await h.step((0.5, 0.0), obs=[[0.9, 0.0, -0.3]])
        return h.last, h.x.extra_status()

    (vx, va), status = run_harness(tmp_path, "CollisionDetection", script)
    # a point 0.9 m ahead, body 0.5, space 0.5: no room at all → stop; with r = −0.3 taken as is, 0.2 m would remain
    assert (vx, va) == (0.0, 0.0) and status["invalid_obstacles"] == 1


@pytest.mark.parametrize("type_", FILTERS)
def test_an_oversized_obstacle_list_is_refused_whole_and_stops(tmp_path, type_) -> None:
    huge = np.tile([50.0, 0.0, 0.05], (MAX_OBSTACLES + 1, 1))

    async def script(h: Harness):
        await h.step((0.2, 0.0), obs=[[50.0, 0.0, 0.05]])
        before = h.last
        await h.step((0.2, 0.0), obs=huge)
        refused = h.last
        await h.step((0.2, 0.0), obs=huge[:MAX_OBSTACLES])
        return before, refused, h.last, h.x.extra_status()

    before, refused, fits, status = run_harness(tmp_path, type_, script)
    assert before == fits == (0.2, 0.0)
    assert refused == (0.0, 0.0) and status["oversized_obstacle_lists"] == 1


def test_zero_velocity_before_the_first_obstacle_list(tmp_path) -> None:
    async def script(h: Harness):
        await h.step((0.5, 0.1))
        return h.last

    assert run_harness(tmp_path, "CollisionDetection", script) == (0.0, 0.0)


class WiderCollisionDetection(CollisionDetection):
    """A user's subclass with one more parameter."""

    class Config(CollisionDetection.Config):
        log_every: int = param(10, ge=1, le=1000, description="a parameter the pure function knows nothing of")


class WiderObstacleAvoidance(ObstacleAvoidance):
    class Config(ObstacleAvoidance.Config):
        log_every: int = param(10, ge=1, le=1000, description="a parameter the pure function knows nothing of")


@pytest.mark.parametrize("type_", ["WiderCollisionDetection", "WiderObstacleAvoidance"])
def test_a_new_config_field_does_not_break_the_pure_function_call(tmp_path, type_) -> None:
    async def script(h: Harness):
        await h.step((0.5, 0.0), obs=AHEAD)
        await h.step((0.5, 0.0), obs=AHEAD)
        return h.x.lifecycle_state, h.x.last_error, h.last

    state, error, last = run_harness(tmp_path, f"tests.test_obstacle_components:{type_}", script)
    assert state is LifeCycleState.ACTIVE, error
    assert 0 <= last[0] < 0.5  # blocked: slowed (CollisionDetection) or avoiding (ObstacleAvoidance)


# -- ObstacleMonitor: defence in depth ---------------------------------------------------------------------
def test_monitor_sends_zero_itself_in_stop_and_waiting(tmp_path) -> None:
    """With nothing behind it (a broken CollisionDetection), the monitor's own stop side is zero while isStop."""
    config = "{body_radius: 0.25, acceleration: 0.5, space: 0.5, waittime: 1.0}"

    async def script(h: Harness):
        seen = []
        await h.step((0.5, 0.1), obs=[[5.0, 3.0, 0.05]])  # free: the command passes
        seen.append((h.x.machine.state, h.last))
        for _ in range(10):  # 0.8 m ahead: blocked
            await h.step((0.5, 0.1), obs=[[0.8, 0.05, 0.05]])
            seen.append((h.x.machine.state, h.last))
        await h.step((0.5, 0.1), obs=[[5.0, 3.0, 0.05]])  # the person walked away
        seen.append((h.x.machine.state, h.last))
        return seen, [s for s in h.out.states]

    seen, states = run_harness(tmp_path, "ObstacleMonitor", script, config)
    assert seen[0] == (State.NO_OBSTACLE, (0.5, 0.1)) or seen[0] == (State.RUNNING, (0.5, 0.1))
    assert [s for s, _ in seen[1:3]] == [State.STOP, State.WAITING]
    assert all(v == (0.0, 0.0) for s, v in seen[1:-1]) and {s for s, _ in seen[1:-1]} == {State.STOP, State.WAITING}
    assert seen[-1] == (State.RUNNING, (0.5, 0.1))
    assert State.STOP in states and State.WAITING in states


def test_monitor_stops_on_a_non_finite_command_and_drops_bad_circles(tmp_path) -> None:
    config = "{body_radius: 0.25, acceleration: 0.5, space: 0.5}"

    async def script(h: Harness):
        await h.step((0.5, 0.0), obs=[[math.nan, 0.0, 0.05], [5.0, 3.0, 0.05]])
        first = (h.x.machine.state, h.last)
        await h.step((math.nan, 0.0))
        second = (h.x.machine.state, h.last)
        await h.step((0.5, 0.0), obs=[[math.inf, math.nan, 0.05], [0.8, 0.0, 0.05]])  # blinding must not work
        third = h.x.machine.state
        return first, second, third, h.x.extra_status()

    first, second, third, status = run_harness(tmp_path, "ObstacleMonitor", script, config)
    assert first == (State.RUNNING, (0.5, 0.0))
    assert second == (State.STOP, (0.0, 0.0))
    assert third is State.STOP
    assert status["nonfinite_commands"] == 1 and status["invalid_obstacles"] == 2


# -- Urg_to_Obstacles and the LRF service (defect 20) -----------------------------------------------------
def one_point(index: int, n: int = 721, mm: int = 1000) -> np.ndarray:
    d = np.zeros(n, dtype=np.int32)
    d[index] = mm
    return d


def test_scan_geometry_follows_a_window_that_moves_at_the_same_count(tmp_path) -> None:
    async def script(h: Harness):
        await h.step(scan=one_point(360))  # 721 points from 3 o'clock: index 360 is the front
        front = h.out.last_obstacles
        h.lrf.offset = math.radians(10.0)  # the window turns 10° CCW, still 721 points
        await h.step(scan=one_point(360))
        return front, h.out.last_obstacles, h.x.extra_status()

    front, turned, status = run_harness(tmp_path, "Urg_to_Obstacles", script, lrf=True)
    assert front[0, :2] == pytest.approx([1.0, 0.0], abs=1e-9)
    assert turned[0, :2] == pytest.approx([math.cos(math.radians(10)), math.sin(math.radians(10))], abs=1e-9)
    assert status["geometry"] == "from LRF"


def test_a_scan_of_another_length_than_the_service_says_is_dropped(tmp_path) -> None:
    async def script(h: Harness):
        await h.step(scan=one_point(360))
        h.lrf.total = 1081  # the LRF switched sets; this scan was taken before
        await h.step(scan=one_point(360))
        return len(h.out.obstacle_counts), h.x.extra_status()

    written, status = run_harness(tmp_path, "Urg_to_Obstacles", script, lrf=True)
    assert written == 1 and status["mismatched_scans"] == 1


def test_before_the_first_pp_the_configuration_stands(tmp_path) -> None:
    async def script(h: Harness):
        h.lrf.error = LRFNotReadyError("no PP yet")
        await h.step(scan=one_point(540, 1081))  # the seed's configuration: step 540 is the front
        return h.x.lifecycle_state, h.out.last_obstacles, h.x.extra_status()

    state, obstacles, status = run_harness(tmp_path, "Urg_to_Obstacles", script, lrf=True)
    assert state is LifeCycleState.ACTIVE and status["geometry"] == "configured"
    assert obstacles[0, :2] == pytest.approx([1.0, 0.0], abs=1e-9)


@pytest.mark.parametrize("error", [StateError("LRF0 is ERROR"), RuntimeError("boom"), ValueError("bad")])
def test_other_service_errors_are_faults_not_swallowed(tmp_path, error) -> None:
    async def script(h: Harness):
        h.lrf.error = error
        await h.step(scan=one_point(360))
        await h.x._settle()
        return h.x.lifecycle_state, h.x.last_error, h.out.obstacle_counts

    state, last_error, written = run_harness(tmp_path, "Urg_to_Obstacles", script, lrf=True)
    assert state is LifeCycleState.ERROR and str(error) in last_error
    assert written == []


def test_a_service_answer_that_is_not_a_geometry_is_a_fault(tmp_path) -> None:
    async def script(h: Harness):
        h.lrf.resolution = 0.0
        await h.step(scan=one_point(360))
        await h.x._settle()
        return h.x.lifecycle_state, h.x.last_error

    state, last_error = run_harness(tmp_path, "Urg_to_Obstacles", script, lrf=True)
    assert state is LifeCycleState.ERROR and "resolution 0.0" in last_error


def test_an_oversized_scan_is_dropped_and_counted(tmp_path) -> None:
    async def script(h: Harness):
        await h.step(scan=one_point(540, 10_001))
        await h.step(scan=one_point(540, 10_000))
        return h.out.obstacle_counts, h.x.extra_status()

    written, status = run_harness(tmp_path, "Urg_to_Obstacles", script)
    assert written == [1] and status["oversized_scans"] == 1


# -- ObstacleAvoidance: the way out, the margin, stuck (issue 14) ---------------------------------------------
# systems/avoid.yaml's ObstacleAvoidance0 with a larger body, 0.42 m (a 0.25 m robot, 0.15 m kept, 2 cm), and
# 12 × 12 samples (fast)
OA = dataclasses.asdict(avoid_params(body_radius=0.42, speed_samples=12, turn_samples=12))
STAND = (0.0, 0.0)
DT = 0.025


def centre_path(vx: float, va: float, s: np.ndarray) -> np.ndarray:
    """The robot's centre after arc length s on (vx > 0, va), independently of rtcpy_components.geometry."""
    k = va / vx
    if abs(k) < 1e-12:
        return np.column_stack((s, 0 * s))
    return np.column_stack((np.sin(k * s) / k, (1 - np.cos(k * s)) / k))


def gaps(points: np.ndarray, obstacles: np.ndarray, radius: float) -> np.ndarray:
    """(P, N) distance from each centre point to each obstacle's contact circle (radius + r)."""
    d = np.hypot(points[:, None, 0] - obstacles[None, :, 0], points[:, None, 1] - obstacles[None, :, 1])
    return d - radius - obstacles[None, :, 2]


def ray_free(psi: float, obstacles: np.ndarray, radius: float, step: float = 0.002, upto: float = 1.0) -> float:
    """Free straight length in direction psi by sampling (never closer than now to the circles already within
    contact), an independent check of free_ray_lengths."""
    s = np.arange(0, upto + step, step)
    pts = np.column_stack((s * np.cos(psi), s * np.sin(psi)))
    g = gaps(pts, obstacles, radius)
    floor = np.minimum(g[0], 0) - 1e-3  # inside: no closer than now (less the 1 mm slack)
    bad = (g < floor[None, :] - 1e-9) | ((g < 0) & (g[0][None, :] >= 0))
    hit = np.flatnonzero(bad.any(axis=1))
    return float(s[hit[0]]) if hit.size else np.inf


posts = st.lists(
    st.tuples(st.floats(0.3, 2.0), st.floats(-np.pi, np.pi), st.floats(0.01, 0.15)), min_size=1, max_size=10
).map(lambda ps: np.array([[d * np.cos(a), d * np.sin(a), r] for d, a, r in ps]))


@settings(max_examples=150, deadline=None)
@given(obstacles=posts, body=st.floats(0.1, 0.5), psi=st.floats(-3.0, 3.0))
@example(obstacles=np.array([[-0.2496881, 0.54557846, 0.1]]), body=0.5, psi=0.0)  # touching, moving away
def test_free_ray_lengths_is_the_first_contact_never_closer_than_now(obstacles, body, psi) -> None:
    relaxed = relax_overlaps(obstacles, body)
    got = float(free_ray_lengths(np.array([psi]), relaxed, body)[0])
    want = ray_free(psi, obstacles, body)
    if want == np.inf:
        assert got > 1.0 - 0.003 or got == np.inf
    else:
        assert got == pytest.approx(want, abs=0.003)


@settings(max_examples=150, deadline=None)
@given(obstacles=posts, body=st.floats(0.1, 0.5), vx=st.floats(0.05, 0.5), va=st.floats(-1.0, 1.0))
def test_relaxed_arcs_never_come_closer_than_now(obstacles, body, vx, va) -> None:
    """Against relax_overlaps' circles, an arc is free only as long as it comes no closer (less 1 mm) to what the
    inflated body already overlaps, and does not touch anything else."""
    relaxed = relax_overlaps(obstacles, body)
    s_free = min(free_arc_length(vx, va, relaxed, body), 3.0)
    g = gaps(centre_path(vx, va, np.linspace(0, s_free, 600)), obstacles, body)
    inside = g[0] < 0
    assert (g[:, inside] >= g[0, inside] - 1e-3 - 1e-6).all()
    assert (g[:, ~inside] >= -1e-6).all()


def clear_posts(gap: float) -> st.SearchStrategy[np.ndarray]:
    """1–10 posts none of which is within OA's body_radius + `gap` [m] of the centre (generated so, not
    filtered): distance from the centre = body_radius + r + gap + u, u ∈ [0, 1.6] m."""
    post = st.tuples(st.floats(0, 1.6), st.floats(-np.pi, np.pi), st.floats(0.01, 0.15))
    body = OA["body_radius"] + gap
    return st.lists(post, min_size=1, max_size=10).map(
        lambda ps: np.array([[(body + r + u) * np.cos(a), (body + r + u) * np.sin(a), r] for u, a, r in ps])
    )


def plan(vx_cmd: float, va_cmd: float, obstacles, last=STAND, escaping=False, keep_room=True, **kw) -> Plan:
    params = AvoidanceParams(**{**OA, **kw})
    obstacles = np.asarray(obstacles, dtype=float)
    return plan_velocity(vx_cmd, va_cmd, obstacles, params, last=last, dt=DT, escaping=escaping, keep_room=keep_room)


def wall_of_posts(d: float, a_from: float, a_to: float, r: float = 0.05) -> np.ndarray:
    """Posts every 2° at distance d [m] between the bearings a_from and a_to [rad]: a closed sector ahead."""
    a = np.arange(a_from, a_to + 1e-9, np.radians(2))
    return np.column_stack((d * np.cos(a), d * np.sin(a), np.full(a.size, r)))


HALF_NEED = 0.2**2 / (2 * OA["acceleration"]) + OA["space"]  # stopping from half speed, + space
NEEDS = (HALF_NEED + OA["interval_length"], HALF_NEED)


RAY_STEP = 0.002  # [m] ray_free's sampling step in expected_turns


def expected_turns(obstacles: np.ndarray, prefer: float) -> set[float]:
    """The signs the least turn to a heading whose straight path is free for a need (longest first) may have, by
    the independent sampling of `ray_free`, judged at its resolution: a sampled free length L is the first
    sample in contact, so the true one lies in (L − RAY_STEP, L]; a heading is surely free for a need n when
    L − RAY_STEP ≥ n, possibly free when L ≥ n. The answer is every side of a possibly free heading turned to no
    farther than the nearest surely free one (on a tie of both sides, possible at this resolution, `prefer`'s
    too), and at a need no
    heading surely meets, the sides of the next need too; empty when no heading in view is free."""
    psis = HEADING_STEP * np.arange(-27, 28)
    psis = psis[np.abs(psis) > HEADING_STEP / 2]
    free = np.array([ray_free(p, obstacles, OA["body_radius"], step=RAY_STEP, upto=0.6) for p in psis])
    signs: set[float] = set()
    for need in NEEDS:
        possible, sure = psis[free >= need], psis[free - RAY_STEP >= need]
        if sure.size == 0:
            signs |= set(np.sign(possible).tolist())
            continue
        least = np.abs(sure).min()
        signs |= set(np.sign(possible[np.abs(possible) < least - 1e-9]).tolist())
        tie = 1.0 if prefer >= 0 else -1.0
        surely = set(np.sign(sure[np.isclose(np.abs(sure), least)]).tolist())
        maybe = set(np.sign(possible[np.isclose(np.abs(possible), least)]).tolist())
        # both sides surely free: a tie; one surely, the other possibly: that one, or a tie if it is free too
        signs |= {tie} if len(surely) == 2 else surely | ({tie} if len(maybe) == 2 else set())
        return signs
    return signs


@settings(max_examples=60, deadline=None)
@given(
    d=st.floats(0.49, 0.60),
    sides=st.tuples(st.floats(0.3, 1.0), st.floats(0.3, 2.3), st.booleans()),
    extra=clear_posts(0.5),  # beyond every need (0.49 m): the sector decides
    va_cmd=st.floats(-1.0, 1.0),
)
@example(  # a random run's: both sides' nearest way out are 2.27 rad off, the left 1.5 mm short of the need
    d=0.5826269123981567,
    sides=(0.828125, 1.5, False),
    extra=np.array([[-0.31211013, -0.68197307, 0.125], [0.24253679, -0.50752552, 0.09375]]),
    va_cmd=0.0,
)
def test_when_no_forward_arc_is_open_it_turns_in_place_toward_the_nearest_way_out(d, sides, extra, va_cmd):
    """A sector ahead closed by posts within reach: from standstill the output is a pure rotation, its sign that of
    the least turn to a free heading (checked by sampling), whatever side the command turns to. One side of the
    sector ends within 1 rad of ahead, so some heading in view is free (a view closed all round: a spin, below)."""
    short, long, flip = sides
    left, right = (short, long) if flip else (long, short)
    obstacles = np.vstack((wall_of_posts(d, -right, left), extra))
    p = plan(0.4, va_cmd, obstacles)
    assert p.kind == "rotate", p  # the sector closes every forward arc from standstill, and the robot is in its room
    assert p.vx == 0.0 and math.isfinite(p.va) and abs(p.va) <= 3.0 * DT + 1e-12  # within the window
    want = expected_turns(obstacles, va_cmd)
    assert want  # the sector leaves some heading in view free (a closed view: a spin, tested below)
    assert np.sign(p.va) in want, (p, want)


def test_the_way_out_found_by_hypothesis_was_the_nearer_side_by_exact_lengths() -> None:
    """The counter-example a random run found (the @example above) was the check's, not the way out's: both
    sides' nearest candidate is ±2.269 rad (the sector's left edge, two extra posts on the right); the exact
    free length is 0.1908 m to the right and 0.1885 m to the left for a need of 0.19 m, which the 2 mm samples
    of the old check read as 0.192 and 0.190 and took for a tie won by the left. The way out turns right, to
    the only one of the two that is free; the sampled check now judges within its resolution."""
    obstacles = np.vstack(
        (
            wall_of_posts(0.5826269123981567, -0.828125, 1.5),
            [[-0.31211013, -0.68197307, 0.125], [0.24253679, -0.50752552, 0.09375]],
        )
    )
    p = plan(0.4, 0.0, obstacles)
    assert p.kind == "rotate" and p.va < 0 and p.heading == pytest.approx(-26 * HEADING_STEP)
    right, left = (ray_free(s * 26 * HEADING_STEP, obstacles, OA["body_radius"], 1e-5, 0.3) for s in (-1, 1))
    assert right >= NEEDS[1] > left  # exactly: the right is free for the need, the left is not
    assert ray_free(26 * HEADING_STEP, obstacles, OA["body_radius"], 0.002, 0.6) >= NEEDS[1]  # 2 mm steps: "free"
    assert expected_turns(obstacles, 0.0) == {-1.0, 1.0}  # at its resolution the check accepts either side


def turn_scene(obstacles: np.ndarray, angle: float) -> np.ndarray:
    """The obstacles seen from the robot after it turned in place by `angle` [rad] (CCW)."""
    c, s_ = math.cos(-angle), math.sin(-angle)
    x, y = obstacles[:, 0], obstacles[:, 1]
    return np.column_stack((c * x - s_ * y, s_ * x + c * y, obstacles[:, 2]))


def test_turns_away_from_a_post_on_the_commanded_side() -> None:
    """Issue 14: the post is on the goal's side; the old code turned toward it, slowly, for ever."""
    for side in (1.0, -1.0):
        scene = np.array([[0.50, side * 0.30, 0.10]])  # front-left (side 1) within reach: every forward arc blocked
        p = plan(0.4, side * 0.3, scene)  # the command turns toward the post
        assert p.kind == "rotate" and np.sign(p.va) == -side, p
        seen = [p]
        for _ in range(120):  # turning in place, the scene turns the other way, until a forward arc opens
            scene = turn_scene(scene, p.va * DT)
            p = plan(0.4, side * 0.3, scene, last=(p.vx, p.va))
            seen.append(p)
            if p.kind != "rotate":
                break
        assert p.kind in ("arc", "tight") and p.vx > 0, seen[-3:]
        turns = [q.va for q in seen if q.kind == "rotate"]
        assert all(np.sign(t) == -side for t in turns) and max(abs(t) for t in turns) > 0.5  # decisively


def test_nothing_in_view_free_is_a_spin_at_the_turn_limit() -> None:
    ring = wall_of_posts(0.47, -SENSOR_HALF_FOV, SENSOR_HALF_FOV)
    p = plan(0.4, 0.2, ring)
    assert p.kind == "rotate" and p.vx == 0 and p.va == pytest.approx(3.0 * DT)  # the window's limit, to the left
    assert plan(0.4, -0.2, ring, last=(0.0, 0.9)).va == pytest.approx(0.9 + 3.0 * DT)  # keeps spinning its way
    assert plan(0.4, -0.2, ring, last=(0.0, 1.0)).va == pytest.approx(1.0)  # at max_turn_rate


@settings(max_examples=150, deadline=None)
@given(
    obstacles=clear_posts(1e-3),
    cmd=st.tuples(st.floats(0.05, 0.4), st.floats(-1, 1)),
    last_w=st.floats(-1, 1),
    escaping=st.booleans(),
)
def test_from_standstill_a_moving_command_never_gets_a_standstill(obstacles, cmd, last_w, escaping) -> None:
    """AVOID always has a way out: wherever the robot stands (not in contact), the answer moves it (forward or
    turning), so it never sits silently; and whatever it is, it is finite and in the window."""
    p = plan(*cmd, obstacles, last=(0.0, last_w), escaping=escaping)
    assert math.isfinite(p.vx) and math.isfinite(p.va)
    assert (p.vx, p.va) != (0.0, 0.0), p
    if p.kind != "command":
        assert 0 <= p.vx <= 0.5 * DT + 1e-12 and abs(p.va - last_w) <= 3.0 * DT + 1e-12


@settings(max_examples=150, deadline=None)
@given(
    obstacles=clear_posts(1e-3),
    cmd=st.tuples(st.floats(0.05, 0.4), st.floats(-1, 1)),
    last=st.tuples(st.floats(0, 0.4), st.floats(-1, 1)),
)
def test_a_chosen_arc_keeps_the_margin_it_can_and_never_comes_closer_to_what_is_inside_it(obstacles, cmd, last):
    """An "arc" (with room) never enters body_radius + space of an obstacle it is not already within, and comes
    no nearer (less 1 mm) to those it is within; a "tight" one stays clear of the body itself (never closer than
    now); a "room" one (nothing open with room, the robot outside it) brakes as hard as the window allows."""
    p = plan(*cmd, obstacles, last=last)
    if p.kind == "room" and p.vx > 0:
        assert p.vx == pytest.approx(max(last[0] - OA["acceleration"] * DT, 0.0))
    if p.kind not in ("arc", "tight") or p.vx == 0:
        return
    stop = p.vx**2 / (2 * OA["acceleration"]) + OA["space"]
    g = gaps(centre_path(p.vx, p.va, np.linspace(0, stop, 400)), obstacles, OA["body_radius"])
    assert (g >= -1e-6).all()  # stops before touching the body's contact circle
    if p.kind == "arc":
        room = g - OA["space"]  # to the margin's circle
        inside = room[0] < 0
        assert (room[:, ~inside] >= -1e-6).all()
        assert (room[:, inside] >= room[0, inside] - 1e-3 - 1e-6).all()


def test_inside_the_room_an_arc_comes_no_closer_cycle_after_cycle() -> None:
    """Reviewer's defect 1: within body_radius + space of a post, the "with room" tier let each call's arc come
    space/3 (5 cm) closer, so cycle after cycle the robot crept in on "arc" plans (2.5 mm a cycle here) until the
    room was spent (0.09 m clearance with the shipped 0.3 m body). Driven 2 s past a post it is within, the
    command turning toward it: on every "arc" cycle the centre now gets no closer (less 1 mm) than it was."""
    shipped = dict(body_radius=0.3, space=0.15, speed_samples=12, turn_samples=12)
    post = np.array([0.25, 0.47, 0.1])  # front-left, 0.53 m from the centre: inside 0.3 + 0.15 + 0.1 = 0.55
    x = y = th = 0.0
    last = (0.3, 0.0)
    distance, kinds, worst = math.hypot(post[0], post[1]), set(), 0.0
    for _ in range(80):
        c, s_ = math.cos(-th), math.sin(-th)
        dx, dy = post[0] - x, post[1] - y
        p = plan(0.3, 0.6, np.array([[c * dx - s_ * dy, s_ * dx + c * dy, post[2]]]), last=last, **shipped)
        for _ in range(10):  # drive one cycle along the arc
            x, y, th = x + p.vx * DT / 10 * math.cos(th), y + p.vx * DT / 10 * math.sin(th), th + p.va * DT / 10
        before, distance = distance, math.hypot(post[0] - x, post[1] - y)
        kinds.add(p.kind)
        if p.kind == "arc" and before < 0.55:
            worst = max(worst, before - distance)
        last = (p.vx, p.va)
    assert "arc" in kinds and worst <= 1e-3, (kinds, worst)


def test_escaping_does_not_follow_a_turn_back_into_what_it_turned_from() -> None:
    wall = wall_of_posts(0.63, np.radians(-30), np.radians(100))  # ahead and left: the way out is to the right
    turned = plan(0.0, 1.0, wall, last=(0.0, -0.5), escaping=True)  # the path follower turns in place to the left
    assert turned.kind in ("rotate", "room") and turned.vx == 0 and turned.va < 0  # (room: with room to spare)
    followed = plan(0.0, 1.0, wall, last=(0.0, -0.5), escaping=False)  # not escaping: the seed's pass-through
    assert followed.kind == "command" and (followed.vx, followed.va) == (0.0, 1.0)


def test_no_progress_in_avoid_is_reported_as_stuck_and_cleared_when_moving_again(tmp_path) -> None:
    """Enclosed all round within reach: the way out can only spin. After stuck_timeout without driving
    interval_length: a `stuck` event, STUCK in the status, the episode in the report; driving again ends it."""
    config = "{body_radius: 0.42, space: 0.15, acceleration: 0.5, max_speed: 0.4, turn_acceleration: 3.0, "
    config += "stuck_timeout: 2.0}"
    ring = wall_of_posts(0.47, -np.pi, np.pi - 0.01)
    far = [[30.0, 0.0, 0.05]]

    async def script(h: Harness):
        seen = []
        for i in range(200):  # 5 s, enclosed
            await h.step((0.4, 0.0), obs=ring)
            await asyncio.sleep(0.025)
            seen.append((i, h.x.progress.stuck))
        stuck_at = next(i for i, s in seen if s)
        status, extra = h.x.status_text(), h.x.extra_status()
        for _ in range(60):  # 1.5 s, free: the command passes and the robot drives 0.6 m
            await h.step((0.4, 0.0), obs=far)
            await asyncio.sleep(0.025)
        return stuck_at, status, extra, h.x.extra_status(), h.x.report(tmp_path), list(h.system.events), h.last

    stuck_at, status, extra, after, report, events, last = run_harness(
        tmp_path, "ObstacleAvoidance", script, config
    )
    assert 2.0 / 0.025 - 2 <= stuck_at <= 2.0 / 0.025 + 2  # after stuck_timeout, not before
    assert status.startswith("STUCK") and extra["stuck"] and extra["plans"]["rotate"] > 0
    stuck_events = [e for e in events if e["event"] == "stuck"]
    assert len(stuck_events) == 1 and stuck_events[0]["source"] == "X0" and stuck_events[0]["after_s"] == 2.0
    assert not after["stuck"] and last == (0.4, 0.0)
    (episode,) = report["avoidance"]["stuck"]
    # stuck until interval_length (0.3 m) has been driven at 0.4 m/s once free
    assert episode[1] - episode[0] == pytest.approx((200 - stuck_at) * 0.025 + 0.3 / 0.4, abs=0.06)


@pytest.mark.parametrize(
    ("name", "velocity", "stuck"),
    [
        ("turning in place", lambda t: (0.0, 1.0), True),
        ("round in a small circle", lambda t: (0.1, 1.0), True),
        ("to and fro", lambda t: (0.3 if int(t) % 2 == 0 else 0.0, 3.0 if int(t) % 2 else 0.0), True),
        ("crawling", lambda t: (0.02, 0.0), True),
        ("driving on", lambda t: (0.2, 0.05), False),
        ("slow but going somewhere", lambda t: (0.05, 0.0), False),
    ],
)
def test_progress_is_where_the_outputs_take_the_robot(name, velocity, stuck) -> None:
    """Stuck = in stuck_timeout (10 s), never interval_length (0.3 m) away from where the dead-reckoned outputs
    had the robot at its start, whatever the path length driven in between."""
    p = Progress()
    seen = []
    for i in range(int(20 / 0.025)):
        t = i * 0.025
        p.add(t, *velocity(t), fresh=i == 0)
        seen.append(p.judge(10.0, 0.3))
    assert any(seen) is stuck, name
    assert not any(seen[: int(10 / 0.025) - 1])  # never before stuck_timeout


def test_stuck_ends_with_the_avoidance_and_the_next_one_starts_afresh(tmp_path, caplog) -> None:
    """Reviewer's defect 2: Progress.add(fresh=True) reset the pose but not `stuck`, so STUCK stayed in the status
    through RUNNING, the report's episode stayed open and the next avoidance started stuck. Now the episode ends
    at the last avoidance output once no command came for RESUME_AFTER, with "no longer stuck" in the log."""
    config = "{body_radius: 0.42, space: 0.15, acceleration: 0.5, max_speed: 0.4, turn_acceleration: 3.0, "
    config += "stuck_timeout: 2.0}"
    ring = wall_of_posts(0.47, -np.pi, np.pi - 0.01)

    async def script(h: Harness):
        for _ in range(120):  # 3 s enclosed: stuck after 2 s
            await h.step((0.4, 0.0), obs=ring)
            await asyncio.sleep(0.025)
        stuck, last_output = h.x.progress.stuck, h.x.progress.t
        for _ in range(20):  # 0.5 s without a command: the monitor handed back (RUNNING)
            await h.step(None, obs=ring)
            await asyncio.sleep(0.025)
        between = h.x.status_text(), h.x.extra_status()["stuck"], h.x.report(tmp_path)
        for _ in range(10):  # a new avoidance, enclosed again: not stuck before another stuck_timeout
            await h.step((0.4, 0.0), obs=ring)
            await asyncio.sleep(0.025)
        return stuck, last_output, between, h.x.extra_status()["stuck"]

    with caplog.at_level("INFO"):
        stuck, last_output, (status, flag, report), again = run_harness(tmp_path, "ObstacleAvoidance", script, config)
    assert stuck and not flag and not status.startswith("STUCK") and not again
    (episode,) = report["avoidance"]["stuck"]
    assert episode[1] == pytest.approx(last_output, abs=1e-3)
    assert any("no longer stuck: the avoidance ended" in r.getMessage() for r in caplog.records)


def test_progress_work_per_cycle_is_bounded_whatever_stuck_timeout_is() -> None:
    """Reviewer's defect 5: judge scanned every mark each cycle (36,000 at stuck_timeout 3600 s). Now at most
    MARKS + 1 marks are kept and they are visited only when the oldest is dropped: over an hour at 40 Hz the
    marks visited stay within a few per cycle, and the answer is still right (turning in place is stuck)."""
    for timeout in (10.0, 3600.0):
        p = Progress()
        cycles = int(2 * timeout * 40) if timeout < 100 else int(1.2 * timeout * 40)
        stuck = False
        for i in range(cycles):
            p.add(i * 0.025, 0.0, 1.0, fresh=i == 0)
            stuck = p.judge(timeout, 0.3) or stuck
            assert len(p.marks) <= MARKS + 2
        assert stuck
        # a drop every max(MARK_EVERY, timeout/MARKS) s, MARKS + 1 marks visited each time: ≤ 16.25 a cycle at
        # 40 Hz whatever the timeout (before: every mark of the window every cycle, 36,000 at 3600 s)
        assert p.scanned <= (MARKS + 1) * 0.025 / MARK_EVERY * cycles + MARKS + 1, (timeout, p.scanned / cycles)
    assert p.scanned / cycles < 1  # at 3600 s


@settings(max_examples=100, deadline=None)
@given(
    obstacles=posts, vx=st.floats(-1.0, -1e-6), va=st.floats(-1, 1), last=st.tuples(st.floats(0, 0.4), st.floats(-1, 1))
)
def test_never_reverses(obstacles, vx, va, last) -> None:
    """Reviewer's defect 3: plan_velocity(-0.3, 0, []) returned the reverse command. The URG sees nothing behind,
    so a backward command is never driven: whatever the scene, vx ≥ 0; with nothing about, it is the command's
    turn in place."""
    assert plan(vx, va, obstacles, last=last).vx >= 0
    assert (plan(-0.3, 0.0, np.zeros((0, 3))).vx, plan(-0.3, 0.5, np.zeros((0, 3))).va) == (0.0, 0.5)
