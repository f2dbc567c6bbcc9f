"""The four obstacle components through the runtime: ports in, ports out, on the virtual clock."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np

from idl_types import IIS, RTC
from idl_types.iis import State
from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, load_system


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
    out = OutPort(IIS.TimedVelocity2D)

    class Config(ConfigModel):
        vx: float = 0.5
        va: float = 0.0

    def on_execute(self, ec_id: int) -> None:
        self.out.write(
            IIS.TimedVelocity2D(
                tm=RTC.Time.from_seconds(self.now()), data=RTC.Velocity2D(self.config.vx, 0.0, self.config.va)
            )
        )


class Probe(DataFlowComponent):
    vel = InPort(IIS.TimedVelocity2D)
    state = InPort(IIS.TimedState)
    obs = InPort(RTC.TimedObstacles)

    def on_initialize(self) -> None:
        self.vels: list[tuple[float, float, RTC.Time]] = []
        self.states: list[int] = []
        self.obstacle_counts: list[int] = []

    def on_execute(self, ec_id: int) -> None:
        while self.vel.is_new():
            v = self.vel.read()
            self.vels.append((v.data.vx, v.data.va, v.tm))
        while self.state.is_new():
            self.states.append(self.state.read().id)
        while self.obs.is_new():
            self.obstacle_counts.append(len(self.obs.read().obstacles))


SYSTEM = """
name: obstacles-test
contexts: {{main: {{type: periodic, rate: 40}}}}
components:
  Scan0: {{type: 'tests.test_obstacle_components:FakeScan', config: {{wall: {wall}}}}}
  Cmd0: {{type: 'tests.test_obstacle_components:Command'}}
  Urg_to_Obstacles0: {{type: Urg_to_Obstacles}}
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
        robot = s.components["Robot0"]
        await s.stop()
        return robot, s.components["Side0"]

    robot, side = vrun(main())
    assert robot.vels and all(v[:2] == (0.5, 0.0) for v in robot.vels[5:])
    assert State.NO_OBSTACLE in robot.states
    assert side.obstacle_counts == []  # the unselected side gets nothing
    stamps = [v[2].to_seconds() for v in robot.vels]
    assert stamps == sorted(stamps)  # every output carries its command's stamp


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
    # stop side: CollisionDetection slows the blocked command to what stops `space` before the wall:
    # s_free ≈ 0.9 − 0.25 − r, D = s_free − 0.5, v = √(2·0.5·D) ≈ 0.32 (a moving robot would creep to 0)
    assert 0.2 < mid[-1][0] < 0.4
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
