"""The Simulator tells the truth: a drive that refuses non-finite commands and times a command from its stamp,
stalls integrated in sub-steps with collision checks along the path, the URG's device path owned and per
system, bounded memory, faults that end with the activation. On the virtual clock, through the runtime."""

from __future__ import annotations

import asyncio
import csv
import logging
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

import rtcpy_components.simulator as simulator_module
from rtcpy import (
    ConfigModel,
    DataFlowComponent,
    InPort,
    LifeCycleState,
    OutPort,
    SourceError,
    describe_parameters,
    load_system,
)
from rtcpy_components.hokuyo import scip
from rtcpy_components.hokuyo.simulated import SimulatedURG, _data_lines, _encode_small
from rtcpy_components.hokuyo.transport import open_stream, register_memory_device, unregister_memory_device
from rtcpy_components.path_follower import PathFollower
from rtcpy_components.simulator import MAX_SUBSTEPS, Drive, Simulator, Thinned, move
from rtcpy_components.world import World
from rtcpy_idl import IIS, RTC

from .conftest import ROOT

DT = 0.025


class Command(DataFlowComponent):
    """Writes (vx, va) every cycle, stamped `age` seconds in the past; `override` (set in code) bypasses the
    configuration, so a test can send what a broken component would (NaN)."""

    out = OutPort(IIS.TimedVelocity2D)
    override: tuple[float, float] | None = None

    class Config(ConfigModel):
        vx: float = 0.4
        va: float = 0.0
        age: float = 0.0

    def on_execute(self, ec_id: int) -> None:
        vx, va = self.override or (self.config.vx, self.config.va)
        stamp = RTC.Time.from_seconds(max(0.0, self.now() - self.config.age))
        self.out.write(IIS.TimedVelocity2D(tm=stamp, data=RTC.Velocity2D(vx, 0.0, va)))


class PoseSource(DataFlowComponent):
    out = OutPort(IIS.TimedPose2D)
    value = (math.nan, 0.0, 0.0)

    def on_execute(self, ec_id: int) -> None:
        x, y, th = self.value
        self.out.write(IIS.TimedPose2D(tm=RTC.Time.from_seconds(self.now()), data=RTC.Pose2D(RTC.Point2D(x, y), th)))


class VelocityProbe(DataFlowComponent):
    inp = InPort(IIS.TimedVelocity2D)

    def on_initialize(self) -> None:
        self.got: list[tuple[float, float]] = []

    def on_execute(self, ec_id: int) -> None:
        while self.inp.is_new():
            v = self.inp.read()
            self.got.append((v.data.vx, v.data.va))


def world_file(tmp_path: Path, **parts: Any) -> Path:
    data: dict[str, Any] = {"robot": {"start": [0.0, 0.0, 0.0], "radius": 0.25}, "waypoints": [[20.0, 0.0]]}
    data.update(parts)
    f = tmp_path / "world.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


def build(
    tmp_path: Path,
    world: Path,
    sim: dict[str, Any] | None = None,
    cmd: dict[str, Any] | None = None,
    simulator_first: bool = True,
):
    """The Simulator and a Command source; the first listed runs first in a cycle (avoid.yaml: the Simulator)."""
    config = {"world": str(world), "urg_device": f"mem:{tmp_path.name}", **(sim or {})}
    parts = [
        ("Simulator0", {"type": "Simulator", "config": config}),
        ("Cmd0", {"type": "tests.test_simulator:Command", "config": cmd or {}}),
    ]
    system = {
        "name": "sim-test",
        "contexts": {"main": {"type": "stepped"}},
        "components": dict(parts if simulator_first else parts[::-1]),
        "connections": [{"from": "Cmd0.out", "to": "Simulator0.vel", "properties": {"buffer_length": 1}}],
        "activation_order": ["Simulator0", "Cmd0"],
    }
    f = tmp_path / "system.yaml"
    f.write_text(yaml.safe_dump(system, sort_keys=False))
    return load_system(f)


async def cycles(system: Any, n: int) -> None:
    ec = system.contexts["main"]
    for _ in range(n):
        await ec.tick()
        await asyncio.sleep(DT)


def stall(seconds: float) -> None:
    """As `kill -STOP`: the process does nothing while the clock goes on."""
    asyncio.get_running_loop().advance(seconds)  # type: ignore[attr-defined]


def x_of(sim: Simulator) -> float:
    return float(sim.extra_status()["pose"][0])


# -- a stall is integrated in sub-steps, on a command timed from its stamp ------------------------------------
@pytest.mark.parametrize("simulator_first", [True, False])
def test_a_stall_does_not_jump_on_an_old_command(tmp_path: Path, vrun, simulator_first: bool) -> None:
    """2 s stall at 0.4 m/s: the command written before the stall holds until its stamp + 0.5 s, then the drive
    brakes at 1 m/s²: 0.4·0.5 + 0.4²/2 = 0.28 m (the whole gap on the old command was 0.81 m). Whether the
    Simulator reads that old command after the stall, or a new one written just now (the source runs first),
    the new one applies from its stamp only."""

    async def main():
        s = build(tmp_path, world_file(tmp_path), simulator_first=simulator_first)
        await s.start()
        await cycles(s, 80)
        sim = s.components["Simulator0"]
        x0, v0 = x_of(sim), sim.extra_status()["v"]
        stall(2.0)
        await s.contexts["main"].tick()
        after = sim.extra_status()
        await s.stop()
        return x0, v0, after

    x0, v0, after = vrun(main())
    assert v0 == pytest.approx(0.4)
    assert after["pose"][0] - x0 == pytest.approx(0.4 * 0.5 + 0.4**2 / 2, abs=0.03)
    assert after["long_gaps"] == 1 and after["stale_commands"] == int(simulator_first)
    assert after["v"] == pytest.approx(0.0, abs=1e-6)  # a new command applies from its stamp: now
    assert after["max_cycle_gap_s"] == pytest.approx(2.0 + DT)


def test_a_stall_cannot_tunnel_through_a_box(tmp_path: Path, vrun) -> None:
    """With a command that holds through the gap (command_timeout 10 s), 2 s at 1 m/s carries the robot past a
    0.5 m box; checked only at the end (x = 2.5 m), that was no collision. Checked along the path, it is one."""
    world = world_file(tmp_path, boxes=[{"center": [1.45, 0.0], "size": [0.5, 2.0]}])

    async def main():
        s = build(tmp_path, world, sim={"command_timeout": 10.0}, cmd={"vx": 1.0})
        await s.start()
        await cycles(s, 40)
        sim = s.components["Simulator0"]
        before = sim.extra_status()
        stall(2.0)
        await s.contexts["main"].tick()
        after = sim.extra_status()
        await s.stop()
        return before, after, s.events

    before, after, events = vrun(main())
    assert before["collisions"] == 0 and before["pose"][0] + 0.25 < 1.2
    assert after["pose"][0] - 0.25 > 1.7  # it went through: the simulator tells, it does not stop the robot
    assert after["collisions"] == 1 and after["min_clearance_m"] < 0
    hit = next(e for e in events if e["event"] == "collision")
    assert 1.2 - 0.25 <= hit["x"] <= 1.2 - 0.25 + 0.05 + 1e-9  # where it first touched (a sub-step is 5 cm)


def test_a_command_older_than_the_timeout_is_not_followed(tmp_path: Path, vrun) -> None:
    async def main():
        await asyncio.sleep(5.0)  # so that a stamp 1 s old is still a time
        s = build(tmp_path, world_file(tmp_path), cmd={"age": 1.0})
        await s.start()
        await cycles(s, 40)
        status = s.components["Simulator0"].extra_status()
        await s.stop()
        return status

    status = vrun(main())
    assert status["pose"] == [0.0, 0.0, 0.0] and status["v"] == 0.0
    assert status["stale_commands"] == 39  # every command of 40 cycles but the first cycle's (none yet)


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.3, math.nan), (math.inf, 0.0), (-math.inf, math.inf)])
def test_a_non_finite_command_is_a_stop_never_a_clamp(tmp_path: Path, vrun, caplog, bad) -> None:
    """max(-1, min(1, nan)) is 1.0: clamped, NaN drove the robot at full speed. Refused, it is a stop."""
    caplog.set_level(logging.WARNING, "rtcpy.Simulator0")

    async def main():
        s = build(tmp_path, world_file(tmp_path))
        s.components["Cmd0"].override = bad
        await s.start()
        await cycles(s, 20)
        sim = s.components["Simulator0"]
        moving = sim.extra_status()
        s.components["Cmd0"].override = (0.4, 0.0)  # a good command after bad ones: followed again
        await cycles(s, 20)
        status = sim.extra_status()
        await s.stop()
        return moving, status

    stopped, status = vrun(main())
    assert stopped["pose"] == [0.0, 0.0, 0.0] and stopped["v"] == 0.0 and stopped["nonfinite_commands"] == 19
    assert status["v"] > 0 and all(math.isfinite(v) for v in status["pose"])
    assert len([r for r in caplog.records if "non-finite" in r.getMessage()]) == 1  # logged once, then counted


# -- move(): the integration itself -----------------------------------------------------------------------
OPEN = World(waypoints=[(1.0, 0.0)])
BOX = World(waypoints=[(1.0, 0.0)], boxes=[{"center": (1.25, 0.0), "size": (0.5, 2.0)}])
FAST = Drive(max_speed=1.0)


def test_move_checks_collisions_along_a_long_gap() -> None:
    m = move(BOX, (0.0, 0.0, 0.0), (1.0, 0.0), (1.0, 0.0), t=0.0, dt=2.0, hold=5.0, drive=FAST, radius=0.25)
    assert m.pose[0] == pytest.approx(2.0) and m.substeps == 40
    assert len(m.contacts) == 1 and m.contacts[0][1] <= 0.75 + 1e-9 and m.min_clearance < -0.4 and not m.in_contact


def test_move_holds_the_command_until_it_expires_then_brakes() -> None:
    m = move(OPEN, (0.0, 0.0, 0.0), (0.4, 0.0), (0.4, 0.0), t=0.0, dt=2.0, hold=0.3, drive=FAST, radius=0.25)
    assert m.pose[0] == pytest.approx(0.4 * 0.3 + 0.4**2 / 2, abs=0.02) and m.velocity == (0.0, 0.0)
    assert m.substeps <= 0.3 / 0.05 + 0.4 / 0.05 + 2  # standing still with no command needs no more sub-steps


def test_an_absurd_gap_stops_the_robot_and_says_so() -> None:
    m = move(OPEN, (0.0, 0.0, 0.0), (1.0, 0.0), (1.0, 0.0), t=0.0, dt=1e5, hold=1e5, drive=FAST, radius=0.25)
    assert m.halted and m.substeps == MAX_SUBSTEPS and m.velocity == (0.0, 0.0)
    assert m.pose[0] == pytest.approx(MAX_SUBSTEPS * 0.05)


@settings(max_examples=200, deadline=None)
@given(
    v=st.floats(-2, 2),
    w=st.floats(-3, 3),
    tv=st.floats(-1e3, 1e3),
    tw=st.floats(-1e3, 1e3),
    dt=st.floats(0, 100),
    hold=st.floats(-10, 100),
    max_speed=st.floats(0.01, 10),
)
def test_move_is_finite_and_bounded(v, w, tv, tw, dt, hold, max_speed) -> None:
    drive = Drive(max_speed=max_speed, max_turn_rate=2.0, max_acceleration=1.0, max_turn_acceleration=3.0)
    m = move(BOX, (0.0, 0.0, 0.0), (v, w), (tv, tw), t=0.0, dt=dt, hold=hold, drive=drive, radius=0.25)
    assert all(math.isfinite(c) for c in (*m.pose, *m.velocity)) and m.substeps <= MAX_SUBSTEPS
    if m.substeps:
        assert abs(m.velocity[0]) <= max(abs(v), max_speed) + 1e-9


# -- what a run keeps is bounded ----------------------------------------------------------------------------
@settings(max_examples=100, deadline=None)
@given(n=st.integers(0, 5000), capacity=st.integers(8, 200), marks=st.sets(st.integers(0, 4999), max_size=30))
def test_thinned_keeps_at_most_capacity_spread_over_the_whole_run(n, capacity, marks) -> None:
    store: Thinned[int] = Thinned(capacity)
    for i in range(n):
        store.add(i, keep=i in marks)
    kept = store.items
    assert len(kept) < capacity and kept == sorted(kept)
    if n:
        assert kept[0] == 0 and n - 1 - kept[-1] < store.every  # the whole span, at the current step
    if len(marks) <= capacity // 4:
        assert {m for m in marks if m < n} <= set(kept)


def test_the_trajectory_and_what_the_urg_saw_stay_bounded(tmp_path: Path, vrun, monkeypatch) -> None:
    monkeypatch.setattr(Simulator, "TRAJECTORY_ROWS", 64)
    monkeypatch.setattr(Simulator, "SEEN_POINTS", 5000)
    world = world_file(tmp_path, walls=[[-1.0, -1.0, 200.0, -1.0], [-1.0, 1.0, 200.0, 1.0]])

    async def main():
        s = build(tmp_path, world, cmd={"vx": 0.1})
        await s.start()
        await cycles(s, 3000)
        sim = s.components["Simulator0"]
        for _ in range(300):
            sim._ranges(asyncio.get_running_loop().time())  # as the URG's scans do
        out = tmp_path / "report"
        out.mkdir()
        report = sim.report(out)
        seen = sum(len(a) for a in sim._run.seen.items)
        await s.stop()
        return report, out, seen

    report, out, seen = vrun(main())
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) < 64 and float(rows[0]["t"]) <= 2 * DT and float(rows[-1]["t"]) > 3000 * DT - 64 * DT
    assert seen <= 5000 and report["collisions"] == 0


# -- faults end with the activation (defect 12) ---------------------------------------------------------
def test_a_pending_replug_does_not_outlive_deactivation(tmp_path: Path, vrun, monkeypatch) -> None:
    """Unplugged at 0.5 s for 1 s, deactivated at 0.75 s: at 1.5 s nothing may recreate the pty or its link."""
    monkeypatch.setattr(simulator_module, "is_virtual", lambda: False)  # the pty, on the virtual clock
    link = tmp_path / "urg0"
    world = world_file(tmp_path, faults=[{"t": 0.5, "duration": 1.0, "type": "unplug"}])

    async def main():
        s = build(tmp_path, world, sim={"urg_device": str(link)})
        await s.start()
        assert link.is_symlink()
        await cycles(s, 30)
        unplugged = not link.is_symlink()
        await s.stop()
        await asyncio.sleep(3.0)
        left = [t.get_name() for t in asyncio.all_tasks() if "Simulator0" in t.get_name()]
        return unplugged, left

    unplugged, left = vrun(main())
    assert unplugged and not os.path.lexists(link) and left == []


# -- the device path: owned, and per system --------------------------------------------------------------
def test_a_file_at_urg_device_is_refused_not_deleted(tmp_path: Path, vrun, monkeypatch) -> None:
    monkeypatch.setattr(simulator_module, "is_virtual", lambda: False)
    f = tmp_path / "f"
    f.write_text("hello\n")

    async def main():
        s = build(tmp_path, world_file(tmp_path), sim={"urg_device": str(f)})
        await s.start()
        sim = s.components["Simulator0"]
        state, error = sim.lifecycle_state, sim.last_error
        await s.stop()
        return state, error

    state, error = vrun(main())
    assert state is LifeCycleState.ERROR and "refusing to replace it" in (error or "")
    assert f.read_text() == "hello\n" and not f.is_symlink()


def test_the_urg_removes_only_the_link_it_made(tmp_path: Path, vrun) -> None:
    link = tmp_path / "urg0"

    async def main():
        urg = SimulatedURG()
        await urg.open_pty(link)
        assert link.is_symlink()
        link.unlink()
        link.symlink_to(tmp_path / "someone-elses")  # replaced meanwhile: not ours any more
        urg.unplug()
        await urg.replug()  # refused: the path is taken
        await urg.close()

    with pytest.raises(FileExistsError):
        vrun(main())
    assert os.readlink(link) == str(tmp_path / "someone-elses")

    async def again():
        urg = SimulatedURG()
        link.unlink()
        await urg.open_pty(link)
        await urg.close()
        await urg.replug()  # after close: nothing comes back
        return urg

    vrun(again())
    assert not os.path.lexists(link)


def test_the_default_device_is_per_user_and_per_system(tmp_path: Path, monkeypatch) -> None:
    assert Simulator.Config().urg_device == "${RTCPY_RUNTIME_DIR}/urg0"
    s = load_system(ROOT / "systems" / "avoid.yaml")
    assert s.components["Simulator0"].config.urg_device == "${RTCPY_RUNTIME_DIR}/urg0"
    assert s.components["LRFCapture_URG0"].config.device_port == "${RTCPY_RUNTIME_DIR}/urg0"


def test_two_systems_meet_their_own_urg(tmp_path: Path, vrun, monkeypatch) -> None:
    """The simulator and the LRF name the device the same way and meet; another system's is another device."""

    async def main():
        urgs = {}
        for name in ("a", "b"):
            monkeypatch.setenv("RTCPY_RUNTIME_DIR", str(tmp_path / name))
            urgs[name] = SimulatedURG()
            register_memory_device("${RTCPY_RUNTIME_DIR}/urg0", urgs[name].memory_stream)
        with pytest.raises(ValueError, match="already served"):
            register_memory_device(str(tmp_path / "a" / "urg0"), SimulatedURG().memory_stream)
        monkeypatch.setenv("RTCPY_RUNTIME_DIR", str(tmp_path / "a"))
        reader, writer = await open_stream("${RTCPY_RUNTIME_DIR}/urg0")
        writer.write(b"VV\n")
        answer = await reader.readuntil(b"\n\n")
        unregister_memory_device(str(tmp_path / "b" / "urg0"), urgs["a"].memory_stream)  # not a's: kept
        await open_stream(str(tmp_path / "b" / "urg0"))
        for name, urg in urgs.items():
            unregister_memory_device(str(tmp_path / name / "urg0"), urg.memory_stream)
        return answer, urgs

    answer, urgs = vrun(main())
    assert answer.startswith(b"VV\n00") and urgs["a"].commands[-1] == "VV" and "VV" not in urgs["b"].commands


def test_check_refuses_a_world_that_cannot_be_ray_cast_at_rate(tmp_path: Path) -> None:
    """1,500 posts of 20 m radius around the start: every scan would test ~0.39 M beam-post pairs."""
    rng = np.random.default_rng(0)
    bearing, d = rng.uniform(0, 2 * np.pi, 1500), rng.uniform(25, 35, 1500)
    posts = [
        {"center": [float(r * np.cos(a)), float(r * np.sin(a))], "radius": 20.0}
        for a, r in zip(bearing, d, strict=True)
    ]
    with pytest.raises(SourceError, match=r"beam-obstacle tests \(at most 300000\).*cannot keep the UTM-30LX's 40 Hz"):
        build(tmp_path, world_file(tmp_path, circles=posts))
    build(tmp_path, world_file(tmp_path, circles=posts[:50]))  # a few of them are fine


# -- parameters: bounds, units, descriptions ---------------------------------------------------------------
@pytest.mark.parametrize("cls", [Simulator, PathFollower])
def test_every_parameter_is_described_and_bounded(cls) -> None:
    for p in describe_parameters(cls.Config):
        assert p.description, p.name
        if p.type == "double":
            assert p.unit and p.constraint, p.name


@settings(max_examples=100, deadline=None)
@given(
    cls=st.sampled_from([Simulator, PathFollower]),
    data=st.data(),
    bad=st.sampled_from([math.nan, math.inf, -math.inf, -1.0, 0.0, 1e9]),
)
def test_non_finite_and_out_of_range_parameters_are_refused(cls, data, bad) -> None:
    floats = [p for p in describe_parameters(cls.Config) if p.type == "double"]
    p = data.draw(st.sampled_from(floats))
    lower = p.ge if p.ge is not None else p.gt
    if math.isfinite(bad) and (p.ge is not None and p.ge <= bad <= (p.le or math.inf)):
        return  # in range for this one (0 where ≥ 0 is allowed)
    assert lower is not None or not math.isfinite(bad)
    with pytest.raises(ValidationError):
        cls.Config(**{p.name: bad})


def test_a_non_finite_pose_gives_a_zero_velocity(tmp_path: Path, vrun) -> None:
    system = {
        "name": "follower-test",
        "contexts": {"main": {"type": "stepped"}},
        "components": {
            "Pose0": {"type": "tests.test_simulator:PoseSource"},
            "PathFollower0": {"type": "PathFollower", "config": {"world": str(world_file(tmp_path))}},
            "Probe0": {"type": "tests.test_simulator:VelocityProbe"},
        },
        "connections": [
            {"from": "Pose0.out", "to": "PathFollower0.pose"},
            {"from": "PathFollower0.vel", "to": "Probe0.inp"},
        ],
    }
    f = tmp_path / "system.yaml"
    f.write_text(yaml.safe_dump(system))

    async def main():
        s = load_system(f)
        await s.start()
        await cycles(s, 10)
        got = s.components["Probe0"].got
        await s.stop()
        return got

    got = vrun(main())
    assert got and all(v == (0.0, 0.0) for v in got) and np.isfinite(got).all()


def test_a_link_left_by_a_killed_simulator_is_replaced_only_in_its_runtime_dir(tmp_path: Path, monkeypatch, vrun):
    """`kill -9` of a run leaves `${RTCPY_RUNTIME_DIR}/urg0` → a pseudo-terminal that no longer exists: the next
    run replaces that dangling link; the same link elsewhere, or one to a path that exists, is refused."""
    runtime = tmp_path / "rt"
    runtime.mkdir(mode=0o700)
    monkeypatch.setenv("RTCPY_RUNTIME_DIR", str(runtime))
    stale = runtime / "urg0"
    stale.symlink_to("/dev/pts/987654")  # gone with the killed process
    elsewhere = tmp_path / "urg0"
    elsewhere.symlink_to("/dev/pts/987654")
    alive = runtime / "urg1"
    alive.symlink_to(tmp_path)  # points at something that exists: not a leftover

    async def main(link: Path) -> object:
        urg = SimulatedURG()
        try:
            return await urg.open_pty(link)
        finally:
            await urg.close()

    assert str(vrun(main(stale))).startswith("/dev/pts/")
    for link in (elsewhere, alive):
        with pytest.raises(FileExistsError):
            vrun(main(link))
    assert os.readlink(elsewhere) == "/dev/pts/987654" and os.readlink(alive) == str(tmp_path)


def test_a_left_link_whose_terminal_number_went_to_another_process_is_replaced(tmp_path: Path, monkeypatch, vrun):
    """Issue 12's breaker: after `kill -9` the link's /dev/pts/N was soon given to another process, the link no
    longer dangled, and the next run's Simulator went to ERROR. A terminal made (here: changed, as a new one
    is) after the link is not the killed simulator's: the link is replaced; a live one made before is kept."""
    runtime = tmp_path / "rt"
    runtime.mkdir(mode=0o700)
    monkeypatch.setenv("RTCPY_RUNTIME_DIR", str(runtime))
    master, slave = os.openpty()
    try:
        other = os.ttyname(slave)  # another process's terminal now
        left, live = runtime / "urg0", runtime / "urg1"
        live.symlink_to(other)  # made after the terminal: a live simulator's
        left.symlink_to(other)
        os.utime(left, ns=(0, 0), follow_symlinks=False)  # the left link dates from before that terminal

        async def main(link: Path) -> object:
            urg = SimulatedURG()
            try:
                return await urg.open_pty(link)
            finally:
                await urg.close()

        assert str(vrun(main(left))) != other
        with pytest.raises(FileExistsError):
            vrun(main(live))
        assert os.readlink(live) == other
    finally:
        os.close(master)
        os.close(slave)


# -- the simulated URG's frames: built in one numpy pass, the bytes of scip.encode and scip.blocks ---------------
@settings(max_examples=200, deadline=None)
@given(width=st.sampled_from([2, 3]), data=st.data(), stamp=st.integers(0, (1 << 24) - 1))
def test_a_frames_data_lines_are_scips_encoding_cut_into_blocks(width, data, stamp) -> None:
    top = (1 << (6 * width)) - 1
    values = np.array(data.draw(st.lists(st.integers(0, top), max_size=2200)), dtype=np.int64)
    assert _data_lines(values, width) == scip.blocks(scip.encode(values, width))
    assert _encode_small(stamp, 4) == scip.encode([stamp], 4)
    assert scip.decode(_encode_small(stamp, 4), 4).tolist() == [stamp]


def test_a_urg_model_changed_at_run_time_applies_at_the_next_activation(tmp_path: Path, vrun) -> None:
    """BV8: `conf set Simulator0 urg_model URG-04LX` while active cast the new model's 726 steps while the device
    still spoke as the UTM-30LX it was made as: every frame an error until reactivation. The scan keeps the
    device's model until the next activation, which makes the device anew."""
    world = world_file(tmp_path, walls=[[-1.0, -1.0, 5.0, -1.0], [-1.0, 1.0, 5.0, 1.0]])

    async def main() -> tuple[int, int, str, str]:
        s = build(tmp_path, world)
        await s.start()
        await cycles(s, 2)
        sim = s.components["Simulator0"]
        now = asyncio.get_running_loop().time
        await sim.set_config("urg_model", "URG-04LX")
        during = len(sim._ranges(now()))
        model_during = sim._run.urg.model.name
        ec = s.contexts["main"]
        await ec.deactivate_component(sim)
        await ec.activate_component(sim)
        after = len(sim._ranges(now()))
        model_after = sim._run.urg.model.name
        await s.stop()
        return during, after, model_during, model_after

    during, after, model_during, model_after = vrun(main())
    assert (during, model_during) == (1081, "UTM-30LX")
    assert (after, model_after) == (726, "URG-04LX")
