"""Issue 9, S4 item 1: a configuration that passes every other check and collides, because the stack assumes a
robot that is not the one it drives. With the Simulator in the system the truth is known (the world's robot
radius, the drive's limits, the simulated URG at the robot's centre facing ahead): the stack's body_radius,
acceleration, turn_acceleration and Urg_to_Obstacles' mount are judged against it (rtcpy_components.safety.
robot_problems), at `rtcpy check` / start and before a runtime change."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import ConfigModel, DataFlowComponent, InPort, SourceError, load_system, param
from rtcpy._system.checks import InstanceView, new_problems, view_of
from rtcpy_components.safety import Robot, robot_problems
from rtcpy_idl import IIS

from .conftest import ROOT

AVOID = ROOT / "systems" / "avoid.yaml"


def refusal(overrides: list[tuple[str, str, str]], file: Path = AVOID) -> str:
    with pytest.raises(SourceError) as e:
        load_system(file, overrides=overrides)
    return str(e.value)


@pytest.mark.parametrize(
    ("param", "value", "shown"),
    [
        ("urg_pos_theta", "0.6", "urg_pos_theta 0.6 rad"),
        ("urg_pos_theta", "0.8", "urg_pos_theta 0.8 rad"),
        ("urg_pos_theta", "-0.7", "urg_pos_theta -0.7 rad"),
        ("urg_pos_y", "0.4", "urg_pos_y 0.4 m"),
        ("urg_pos_x", "-1", "urg_pos_x -1 m"),
    ],
)
def test_a_wrong_mount_of_the_simulated_urg_is_refused_with_both_values(param: str, value: str, shown: str) -> None:
    """The breaker's 1a: urg_pos_theta 0.6-0.8 rad or urg_pos_y 0.4 m passed every check and the robot hit the
    box: every obstacle was placed where it is not. Refused, with the declared and the true mount."""
    text = refusal([("Urg_to_Obstacles0", param, value)])
    assert f"Urg_to_Obstacles0.{param}: the mount" in text, text
    assert (
        shown in text and "the Simulator's simulated URG, at the robot's centre facing ahead (0 m, 0 m, 0 rad)" in text
    )
    assert "more than the 0.05 m the stack keeps beyond the robot" in text


def test_a_drive_that_brakes_less_than_the_stack_assumes_is_refused() -> None:
    """1b: Simulator0.max_acceleration 0.1 while the stack assumes 0.5 m/s²: it stops 5× later than planned."""
    text = refusal([("Simulator0", "max_acceleration", "0.1")])
    for inst in ("ObstacleMonitor0", "CollisionDetection0", "ObstacleAvoidance0"):
        brakes = "acceleration 0.5 m/s² is more than the drive brakes: max_acceleration 0.1 m/s² (the Simulator)"
        assert f"{inst}.acceleration: {brakes}" in text
    assert "ObstacleAvoidance0.turn_acceleration" in refusal([("Simulator0", "max_turn_acceleration", "1")])
    load_system(AVOID, overrides=[("Simulator0", "max_acceleration", "0.5")])  # as much as assumed: passes


@pytest.mark.parametrize("inst", ["ObstacleMonitor0", "CollisionDetection0", "ObstacleAvoidance0"])
def test_a_body_radius_below_the_robots_is_refused(inst: str) -> None:
    """1c: body_radius below the robot's real radius (0.25 m in the world file) lets obstacles reach the body."""
    text = refusal([(inst, "body_radius", "0.2")])
    assert f"{inst}.body_radius: body_radius 0.2 m is below the robot's radius 0.25 m" in text
    assert "the Simulator's world default.yaml: robot.radius" in text


def test_a_bigger_robot_in_the_world_is_judged_by_the_world(tmp_path: Path) -> None:
    world = tmp_path / "big.yaml"
    world.write_text(
        (ROOT / "configs" / "worlds" / "default.yaml").read_text().replace("radius: 0.25}", "radius: 0.35}", 1)
    )
    text = refusal([("Simulator0", "world", str(world)), ("PathFollower0", "world", str(world))])
    assert "body_radius 0.3 m is below the robot's radius 0.35 m (the Simulator's world big.yaml" in text


def test_a_real_urg_is_not_judged_against_the_simulated_one() -> None:
    """The mount is the Simulator's only for the URG it simulates: a LRFCapture_URG on another device (a real
    robot's) declares a mount nothing can know (README: the user measures it)."""
    load_system(
        AVOID,
        overrides=[("LRFCapture_URG0", "device_port", "/dev/ttyACM0"), ("Urg_to_Obstacles0", "urg_pos_x", "-0.02")],
    )
    load_system(ROOT / "systems" / "avoid_real.yaml")


def test_runtime_changes_are_judged_against_the_robot() -> None:
    """The same rules before a runtime change (`conf set`): the proposed values are judged, the change refused."""
    view = view_of(
        load_system(
            AVOID,
            overrides=[("Simulator0", "urg_device", "mem:robot"), ("LRFCapture_URG0", "device_port", "mem:robot")],
        )
    )
    sim = view.instances["Simulator0"]
    slow = view.with_config(sim.name, sim.config.model_copy(update={"max_acceleration": 0.1}))
    assert {p.instance for p in new_problems(view, slow)} == {
        "ObstacleMonitor0",
        "CollisionDetection0",
        "ObstacleAvoidance0",
    }
    u = view.instances["Urg_to_Obstacles0"]
    turned = view.with_config(u.name, u.config.model_copy(update={"urg_pos_theta": 0.7}))
    (p,) = new_problems(view, turned)
    assert p.parameter == "urg_pos_theta"


@settings(max_examples=60, deadline=None)
@given(
    dx=st.floats(-0.2, 0.2),
    dy=st.floats(-0.2, 0.2),
    dth=st.floats(-0.1, 0.1),
)
def test_the_mount_rule_is_the_displacement_at_max_dist(dx: float, dy: float, dth: float) -> None:
    """Property: a mount is refused exactly when it places an obstacle at max_dist (3 m) more than the margin
    (0.3 − 0.25 m) from where it is: |Δp| + 2·3·sin(|Δθ|/2) > 0.05."""
    view = _VIEW
    u = view.instances["Urg_to_Obstacles0"]
    moved = view.with_config(
        u.name, u.config.model_copy(update={"urg_pos_x": dx, "urg_pos_y": dy, "urg_pos_theta": dth})
    )
    off = math.hypot(dx, dy) + 6 * math.sin(abs(dth) / 2)
    refused = [p for p in robot_problems(moved) if p.instance == u.name]
    if abs(off - 0.05) > 1e-6:
        assert bool(refused) == (off > 0.05), (off, refused)
    for p in refused:
        assert re.search(r"placed up to [0-9.]+ m", p.message)


_VIEW = view_of(
    load_system(
        AVOID, overrides=[("Simulator0", "urg_device", "mem:prop"), ("LRFCapture_URG0", "device_port", "mem:prop")]
    )
)


class RealDrive(DataFlowComponent):
    """A real robot's drive that declares what was measured of the robot (README: the rule for a real robot)."""

    vel = InPort(IIS.TimedVelocity2D)

    class Config(ConfigModel):
        robot_radius: float = param(0.32, gt=0, le=5, unit="m", description="measured: the body's radius")
        deceleration: float = param(0.4, gt=0, le=20, unit="m/s²", description="measured: braking from cruise")
        urg_x: float = param(0.1, ge=-5, le=5, unit="m", description="measured: the URG's position, forward")

    @classmethod
    def declared_robot(cls, config: Config, base_dir: Path | None) -> Robot:
        return Robot(
            source="Drive0",
            radius=config.robot_radius,
            radius_from="Drive0 robot_radius",
            max_acceleration=config.deceleration,
            max_turn_acceleration=3.0,
            drive_from="Drive0 deceleration",
            sensor=(config.urg_x, 0.0, 0.0),
            sensor_device="/dev/ttyACM0",
            sensor_from="Drive0 urg_x",
        )


def test_a_drive_that_declares_its_robot_is_judged_as_the_simulator() -> None:
    """The hook for a real robot (safety.robots): a type with ``declared_robot`` brings its measured truth, and
    the same rules apply: body 0.3 < 0.32 m, deceleration 0.5 > 0.4 m/s², a URG at x = 0.1 m declared at 0."""
    view = view_of(
        load_system(
            ROOT / "systems" / "avoid_real.yaml", overrides=[("LRFCapture_URG0", "device_port", "/dev/ttyACM0")]
        )
    )
    drive = InstanceView("Drive0", RealDrive, RealDrive.Config(), "main")
    problems = list(robot_problems(replace(view, instances={**view.instances, "Drive0": drive})))
    text = "\n".join(map(str, problems))
    assert (
        "CollisionDetection0.body_radius: body_radius 0.3 m is below the robot's radius 0.32 m (Drive0 robot_radius)"
        in text
    )
    brakes = "acceleration 0.5 m/s² is more than the drive brakes: max_acceleration 0.4 m/s² (Drive0 deceleration)"
    assert f"ObstacleMonitor0.acceleration: {brakes}" in text
    assert "Urg_to_Obstacles0.urg_pos_x: the mount" in text and "Drive0 urg_x (0.1 m, 0 m, 0 rad)" in text
    fine = RealDrive.Config(robot_radius=0.25, deceleration=0.5, urg_x=0.0)
    assert (
        list(robot_problems(replace(view, instances={**view.instances, "Drive0": replace(drive, config=fine)}))) == []
    )


# -- the reviewer's findings 4-6 (issue 9) ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value"),
    [("radius", math.nan), ("max_acceleration", math.nan), ("max_turn_acceleration", math.inf),
     ("radius", 0.0), ("max_acceleration", -0.5)],
)  # fmt: skip
def test_a_robot_with_a_non_finite_or_non_positive_value_is_a_problem_not_a_pass(field: str, value: float) -> None:
    """Before: a declared_robot with a NaN radius or braking passed silently (every comparison with NaN is false:
    7 problems became 2). Robot refuses it, naming the value, and the check reports the drive itself."""
    with pytest.raises(ValueError, match=rf"{field} {value!r} \(.*\) is not a finite value above 0"):
        Robot("Drive0", **{**GOOD_ROBOT, field: value})
    with pytest.raises(ValueError, match="sensor mount"):
        Robot("Drive0", **{**GOOD_ROBOT, "sensor": (0.0, math.nan, 0.0)})

    class BadDrive(RealDrive):
        @classmethod
        def declared_robot(cls, config: ConfigModel, base_dir: Path | None) -> Robot:
            return Robot("Drive0", **{**GOOD_ROBOT, field: value})

    view = view_of(load_system(ROOT / "systems" / "avoid_real.yaml"))
    drive = InstanceView("Drive0", BadDrive, BadDrive.Config(), "main")
    problems = [str(p) for p in robot_problems(replace(view, instances={**view.instances, "Drive0": drive}))]
    assert any(p.startswith("Drive0: its declared robot cannot be judged against:") and field in p for p in problems)


GOOD_ROBOT: dict[str, object] = {
    "radius": 0.25, "radius_from": "measured", "max_acceleration": 0.5, "max_turn_acceleration": 3.0,
    "drive_from": "stop test", "sensor": (0.0, 0.0, 0.0), "sensor_device": "/dev/ttyACM0", "sensor_from": "tape",
}  # fmt: skip


def test_the_simulator_declares_its_robot_through_the_one_hook() -> None:
    """robots() only calls ``declared_robot``: the Simulator is one such type (no special case beside it)."""
    from rtcpy_components.safety import robots
    from rtcpy_components.simulator import Simulator

    assert hasattr(Simulator, "declared_robot")
    robot = Simulator.declared_robot(Simulator.Config(), ROOT)
    assert robot is not None and robot.radius == 0.25 and robot.sensor == (0.0, 0.0, 0.0)
    assert Simulator.declared_robot(Simulator.Config(world="nowhere.yaml"), ROOT / "systems") is None
    assert [r.radius for r in robots(view_of(load_system(AVOID)))] == [0.25]


@pytest.mark.parametrize("spelling", ["relative", "dotdot", "link"])
def test_the_mount_rule_matches_the_simulated_urg_by_resolved_path(
    spelling: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: LRFCapture_URG0.device_port was compared with the Simulator's urg_device as strings, so another
    spelling of the same path (relative, with `..`, through a link) skipped the mount rule."""
    device = tmp_path / "urg0"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    (tmp_path / "alias").symlink_to(tmp_path)  # made here: another name for the same directory
    other = {
        "relative": "urg0",
        "dotdot": str(tmp_path / "sub" / ".." / "urg0"),
        "link": str(tmp_path / "alias" / "urg0"),
    }
    text = refusal(
        [
            ("Simulator0", "urg_device", str(device)),
            ("LRFCapture_URG0", "device_port", other[spelling]),
            ("Urg_to_Obstacles0", "urg_pos_theta", "0.6"),
        ]
    )
    assert "Urg_to_Obstacles0.urg_pos_theta: the mount" in text, text
