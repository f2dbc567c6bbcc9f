"""Simulator: a differential-drive robot in a 2-D world, with a simulated Hokuyo URG that speaks SCIP 2.0.

Ports
    vel    InPort   IIS::TimedVelocity2D  the velocity to drive (fan-in: CollisionDetection and ObstacleAvoidance)
    state  InPort   IIS::TimedState       ObstacleMonitor's state, only to record it in the trajectory
    pose   OutPort  IIS::TimedPose2D      the robot's pose in the world frame, every cycle

Configuration
    world                  configs/worlds/default.yaml (relative to the system file)
    urg_device             /tmp/rtcpy-sim-urg0: the pty symlink (real clock) or the in-process device name
                           (virtual clock) that LRFCapture_URG0's device_port names
    urg_model              UTM-30LX (1081 beams, 0.25°, 270°, 40 Hz, 23 mm–60 m) or URG-04LX
    max_acceleration       1.0 [m/s²], max_turn_acceleration 3.0 [rad/s²]: the drive's limits
    max_speed              1.0 [m/s], max_turn_rate 2.0 [rad/s]
    command_timeout        0.5 [s]: no command for that long → the drive brakes to a stop (as real motor drivers)

The robot integrates the newest command it received, accelerating towards it within the limits, along the exact
arc of (v, ω) over each cycle. The URG ray-casts the world (walls, boxes, circles and movers at the scan's time)
from the robot's pose; a beam that hits nothing within DMAX returns the error code 1, as "no echo". Faults of
the world file are injected into the URG at their times: unplug (for `duration`, then replug), garbage,
silence, bad_checksum. A contact of the body with the world is a `collision` event (fatal for
`rtcpy run --until`); the report gets the trajectory (csv and png), collisions, the minimum clearance, and
each STOP of ObstacleMonitor with its cause (an active URG fault, or the nearest wall, box, post or person ahead).
"""

from __future__ import annotations

import asyncio
import csv
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np

from idl_types import IIS, RTC
from idl_types.iis import State
from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, is_virtual

from .hokuyo.simulated import MODELS, SimulatedURG
from .hokuyo.transport import register_memory_device, unregister_memory_device
from .world import World, load_world

__all__ = ["Simulator", "integrate"]

NO_ECHO = 1  # URG error code written where a beam hits nothing


def integrate(x: float, y: float, th: float, v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact pose after dt along the arc of (v, ω)."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(th), y + v * dt * math.sin(th), th
    th2 = th + w * dt
    r = v / w
    return x + r * (math.sin(th2) - math.sin(th)), y - r * (math.cos(th2) - math.cos(th)), th2


def _approach(current: float, target: float, step: float) -> float:
    return current + max(-step, min(step, target - current))


class Simulator(DataFlowComponent):
    """The world, the robot and its URG (module docstring)."""

    vel = InPort(IIS.TimedVelocity2D)
    state = InPort(IIS.TimedState)
    pose = OutPort(IIS.TimedPose2D)

    class Config(ConfigModel):
        world: str = "configs/worlds/default.yaml"
        urg_device: str = "/tmp/rtcpy-sim-urg0"
        urg_model: Literal["UTM-30LX", "URG-04LX"] = "UTM-30LX"
        max_acceleration: float = 1.0
        max_turn_acceleration: float = 3.0
        max_speed: float = 1.0
        max_turn_rate: float = 2.0
        command_timeout: float = 0.5

    def check(self) -> None:
        load_world(self._path(self.config.world))

    async def on_activated(self, ec_id: int) -> None:
        self.world: World = load_world(self._path(self.config.world))
        self.x, self.y, self.th = self.world.robot.start
        self.v = self.w = 0.0
        self.target = (0.0, 0.0)
        loop = asyncio.get_running_loop()
        self.t0 = self._last = loop.time()
        self._last_cmd = -math.inf
        self._monitor_state = ""
        self.rows: list[tuple[float, float, float, float, float, float, str]] = []
        self.seen: list[np.ndarray] = []
        self.stops: list[tuple[float, float, float, str]] = []  # t, x, y, why
        self._fault_until: dict[str, float] = {}
        self.collisions = 0
        self._in_collision = False
        self.min_clearance = math.inf
        self.urg = SimulatedURG(MODELS[self.config.urg_model], ranges=self._ranges)
        self._device = self.config.urg_device
        if is_virtual():
            register_memory_device(self._device, self.urg.memory_stream)
        else:
            await self.urg.open_pty(self._device)
        self._timers = [loop.call_later(f.t, self._fault, f.type, f.duration) for f in self.world.faults]

    async def on_deactivated(self, ec_id: int) -> None:
        for h in getattr(self, "_timers", []):
            h.cancel()
        unregister_memory_device(self._device)
        await self.urg.close()

    def _path(self, p: str) -> Path:
        path = Path(p)
        return path if path.is_absolute() else self.base_dir / path

    def _why_stopped(self, t: float) -> str:
        """What made ObstacleMonitor stop: an active URG fault, or the nearest thing ahead."""
        faults = [k for k, until in self._fault_until.items() if t <= until + 1.0]
        if faults:
            return f"URG {faults[0]}"
        ahead_x = self.x + 0.5 * math.cos(self.th)
        ahead_y = self.y + 0.5 * math.sin(self.th)
        kind, _ = self.world.nearest(ahead_x, ahead_y, t)
        return f"{kind} ahead"

    def _fault(self, kind: str, duration: float) -> None:
        self.log.warning("injecting URG fault %s for %.1f s", kind, duration)
        self._fault_until[kind] = self.sim_time + duration
        self.emit("fault", type=kind, t=self.sim_time, duration=duration)
        if kind == "unplug":
            self.urg.unplug()
            asyncio.get_running_loop().call_later(duration, lambda: asyncio.ensure_future(self._replug()))
        else:
            self.urg.inject(kind, duration)

    async def _replug(self) -> None:
        if is_virtual():
            self.urg.plugged = True
        else:
            await self.urg.replug()

    @property
    def sim_time(self) -> float:
        return asyncio.get_running_loop().time() - self.t0

    # -- the URG's view ---------------------------------------------------------------------------------------
    def _ranges(self, t: float) -> np.ndarray:
        p = self.urg.model.params
        steps = np.arange(p.amax + 1)
        angles = self.th + (steps - p.afrt) * (2 * np.pi / p.ares)
        dist = self.world.ray_cast((self.x, self.y), angles, t - self.t0, p.dmax / 1000.0)
        mm = np.where(np.isfinite(dist), np.round(dist * 1000.0), NO_ECHO)
        mm = np.where(mm < p.dmin, NO_ECHO, mm).astype(np.int64)
        if len(self.rows) % 20 == 0:  # keep some of what the sensor saw, for the report's plot
            ok = np.isfinite(dist) & (dist < 5.0)
            self.seen.append(
                np.column_stack((self.x + dist[ok] * np.cos(angles[ok]), self.y + dist[ok] * np.sin(angles[ok])))
            )
        return mm

    # -- the robot ----------------------------------------------------------------------------------------------
    def on_execute(self, ec_id: int) -> None:
        now = asyncio.get_running_loop().time()
        dt, self._last = now - self._last, now
        cmd = self.vel.read_newest()
        if cmd is not None:
            self.target = (cmd.data.vx, cmd.data.va)
            self._last_cmd = now
        while self.state.is_new():
            st = self.state.read()
            assert st is not None
            name = State(st.id).name
            if name == "STOP" and self._monitor_state != "STOP":
                self.stops.append((now - self.t0, self.x, self.y, self._why_stopped(now - self.t0)))
            self._monitor_state = name
        c = self.config
        tv, tw = self.target if now - self._last_cmd <= c.command_timeout else (0.0, 0.0)
        tv = max(-c.max_speed, min(c.max_speed, tv))
        tw = max(-c.max_turn_rate, min(c.max_turn_rate, tw))
        self.v = _approach(self.v, tv, c.max_acceleration * dt)
        self.w = _approach(self.w, tw, c.max_turn_acceleration * dt)
        self.x, self.y, self.th = integrate(self.x, self.y, self.th, self.v, self.w, dt)
        t = now - self.t0
        clearance = self.world.clearance(self.x, self.y, self.world.robot.radius, t)
        self.min_clearance = min(self.min_clearance, clearance)
        if clearance < 0 and not self._in_collision:
            self.collisions += 1
            self.emit("collision", fatal=True, t=round(t, 3), x=round(self.x, 3), y=round(self.y, 3))
        self._in_collision = clearance < 0
        self.rows.append((t, self.x, self.y, self.th, self.v, self.w, self._monitor_state))
        pose = IIS.TimedPose2D(
            tm=RTC.Time.from_seconds(self.now()), data=RTC.Pose2D(RTC.Point2D(self.x, self.y), self.th)
        )
        self.pose.write(pose)

    def status_text(self) -> str:
        if not hasattr(self, "x"):
            return ""
        return (
            f"t={self.sim_time:6.1f}s pose=({self.x:5.2f},{self.y:5.2f},{math.degrees(self.th):4.0f}°) "
            f"v={self.v:4.2f} ω={self.w:5.2f} {self._monitor_state}"
        )

    def extra_status(self) -> dict[str, Any]:
        if not hasattr(self, "x"):
            return {}
        return {
            "pose": [self.x, self.y, self.th],
            "v": self.v,
            "w": self.w,
            "collisions": self.collisions,
            "min_clearance_m": self.min_clearance,
            "urg_scans_sent": self.urg.scans_sent,
        }

    # -- the report -------------------------------------------------------------------------------------------
    def report(self, directory: Path) -> dict[str, Any]:
        if not hasattr(self, "rows"):
            return {}
        with open(directory / "trajectory.csv", "w", newline="") as f:
            out = csv.writer(f)
            out.writerow(["t", "x", "y", "theta", "vx", "va", "state"])
            for row in self.rows:
                out.writerow([f"{row[0]:.3f}", *(f"{v:.4f}" for v in row[1:6]), row[6]])
        from .plot import plot_run

        plot_run(self.world, self.rows, self.seen, self.stops, directory / "trajectory.png")
        return {
            "collisions": self.collisions,
            "min_clearance_m": self.min_clearance,
            "stops": [[round(t, 3), why] for t, _, _, why in self.stops],
        }
