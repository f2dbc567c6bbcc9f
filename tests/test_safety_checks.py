"""Issue 9, item 1 and 3 of the S2 findings, and the reviewer's five holes (split systems, Urg_to_Obstacles'
own geometry, blind_sector, unknown velocity sources, duck-typed consumers): settings in range on their own that
blind the stack or slow its loop are refused, at `rtcpy check`, at start and at run time (rtcpy._system.checks,
rtcpy_components.safety)."""

from __future__ import annotations

import asyncio
import logging
import math
import re
import subprocess
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any, ClassVar

import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from rtcpy import DataFlowComponent, InPort, OutPort, SourceError, load_system
from rtcpy._system.checks import InstanceView, SystemView, run_checks, system_checks, view_of
from rtcpy._system.service import SystemService, SystemServiceError
from rtcpy_components.hokuyo.simulated import MODELS
from rtcpy_components.lrf_capture_urg import steps_for_angles
from rtcpy_components.obstacle_avoidance import ObstacleAvoidance
from rtcpy_components.safety import (
    Corridor,
    _geometry_miss,
    covers,
    directions,
    scan_covers_path,
    scan_window,
    speed_bound,
)
from rtcpy_components.urg_to_obstacles import Urg_to_Obstacles
from rtcpy_idl import IIS, RTC

from . import zygote
from .conftest import ROOT

AVOID = ROOT / "systems" / "avoid.yaml"
SENSOR = ROOT / "systems" / "avoid_split" / "sensor.yaml"
MEM = [("Simulator0", "urg_device", "mem:safety"), ("LRFCapture_URG0", "device_port", "mem:safety")]


def refusal(overrides: list[tuple[str, str, str]], file: Path = AVOID) -> str:
    with pytest.raises(SourceError) as e:
        load_system(file, overrides=overrides)
    return str(e.value)


# -- at check and start ------------------------------------------------------------------------------------


def test_the_shipped_systems_and_every_lrf_mode_pass() -> None:
    for mode in ("mode0", "mode1", "mode2"):
        load_system(AVOID, config_sets={"LRFCapture_URG0": mode})
    load_system(ROOT / "systems" / "avoid_real.yaml")


def test_the_check_is_registered_through_the_entry_point_group() -> None:
    names = [n for n, _ in system_checks()]
    assert names[0] == "min_rate" and "scan_covers_path" in names


@pytest.mark.parametrize(
    ("overrides", "blamed"),
    [
        ([("Urg_to_Obstacles0", "max_dist", "0.02")], r"Urg_to_Obstacles0\.max_dist: max_dist 0\.02 m is shorter"),
        ([("Urg_to_Obstacles0", "urg_pos_theta", "3.14")], r"Urg_to_Obstacles0\.urg_pos_theta: the scan faces"),
        (
            [("LRFCapture_URG0", "start_deg", "180"), ("LRFCapture_URG0", "end_deg", "360")],
            r"LRFCapture_URG0\.start_deg: the scan faces",
        ),
    ],
)
def test_a_setting_that_blinds_the_stack_is_refused_at_start(overrides: list, blamed: str) -> None:
    text = refusal(overrides)
    assert f"{AVOID}:" in text
    assert re.search(blamed, text), text
    assert "ObstacleMonitor0 (ObstacleMonitor) must see 1.82 m ahead" in text  # the one that needs the most


def test_too_short_a_range_for_the_stopping_distance_names_the_formula_terms() -> None:
    # CollisionDetection0: 0.3 + 0.4²/(2·0.5) + 0.3 = 0.76 m; the monitor needs 1.82 m ahead, plus 0.4 m/s ×
    # 0.075 s (a 25 ms scan and two 25 ms periods) = 0.03 m driven before the stack acts (BS4 F3): its far corner
    # (1.85, 0.3) 1.87 m away: 1.5 m is refused, 2 m passes (the side envelope, 2.45 m, is a warning only)
    text = refusal([("Urg_to_Obstacles0", "max_dist", "1.5")])
    assert "max_dist 1.5 m is shorter than 1.87 m" in text and "plus the 0.03 m driven in the 0.075 s" in text
    load_system(AVOID, overrides=[("Urg_to_Obstacles0", "max_dist", "2")])
    # a faster robot needs more: cruise 1 m/s → the monitor needs 0.3 + 0.3 + 2·(1 + 0.3) + 0.3 = 3.5 m
    text = refusal([("PathFollower0", "cruise_speed", "1.0"), ("ObstacleAvoidance0", "max_speed", "1.0")])
    assert "max_dist 3 m" in text and "must see 3.5 m ahead" in text and "to stop from 1 m/s" in text


def test_instances_are_found_by_type_and_connection_not_by_name(tmp_path: Path) -> None:
    text = AVOID.read_text().replace("../configs", str(ROOT / "configs"))
    for old, new in (("Urg_to_Obstacles0", "Scan2Obs"), ("LRFCapture_URG0", "Front"), ("ObstacleMonitor0", "Mon")):
        text = text.replace(old, new)
    f = tmp_path / "renamed.yaml"
    f.write_text(text)
    load_system(f)
    assert "Scan2Obs.max_dist" in refusal([("Scan2Obs", "max_dist", "0.02")], f)
    # not connected to the stack: nobody stops on these obstacles, so nothing to see for
    f.write_text(text.replace("- {from: Scan2Obs.obstacle, to: Mon.obstacles, properties: {buffer_length: 1}}", ""))
    load_system(f, overrides=[("Scan2Obs", "max_dist", "0.02")])


def test_the_command_line_check_refuses_with_file_and_line(tmp_path: Path) -> None:
    f = tmp_path / "avoid.yaml"
    text = AVOID.read_text().replace("../configs", str(ROOT / "configs"))
    f.write_text(
        text.replace("{obstacle_max_radius: 0.05, max_dist: 3.0}", "{obstacle_max_radius: 0.05, max_dist: 0.02}")
    )
    p = subprocess.run(zygote.command("check", str(f)), capture_output=True, text=True, timeout=60)
    line = 1 + text.splitlines().index("  Urg_to_Obstacles0:") + 2
    assert p.returncode == 2 and f"{f}:{line}: Urg_to_Obstacles0.max_dist: max_dist 0.02 m" in p.stderr, p.stderr


def test_a_context_slower_than_a_participants_min_rate_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "slow.yaml"
    f.write_text(AVOID.read_text().replace("../configs", str(ROOT / "configs")).replace("rate: 40", "rate: 5"))
    text = refusal([], f)
    assert f"{f}:8: " in text
    assert "context main: rate 5 Hz is below 10 Hz" in text and "ObstacleMonitor0 (ObstacleMonitor)" in text


# -- at run time -------------------------------------------------------------------------------------------


async def _running() -> tuple[Any, SystemService]:
    system = load_system(AVOID, overrides=MEM)
    service = SystemService(system)
    await system.start()
    service.started()
    await asyncio.sleep(0.3)
    return system, service


def test_a_runtime_change_that_blinds_the_stack_is_refused_and_the_old_value_kept(vrun) -> None:
    async def main() -> None:
        system, service = await _running()
        u, lrf = system.component("Urg_to_Obstacles0"), system.component("LRFCapture_URG0")
        for inst, param, value, blamed in (
            ("Urg_to_Obstacles0", "max_dist", "0.02", "Urg_to_Obstacles0.max_dist"),
            ("Urg_to_Obstacles0", "urg_pos_theta", "3.14", "Urg_to_Obstacles0.urg_pos_theta"),
            ("LRFCapture_URG0", "start_deg", "150", "LRFCapture_URG0.start_deg"),
        ):
            with pytest.raises(SystemServiceError, match=rf"conf set {param} refused, the old value kept: {blamed}"):
                await service.handle("conf", {"instance": inst, "action": "set", "param": param, "value": value})
        assert (u.config.max_dist, u.config.urg_pos_theta, lrf.config.start_deg) == (3.0, 0.0, -90.0)
        listed = await service.handle("conf", {"instance": "Urg_to_Obstacles0"})
        assert listed["values"]["max_dist"] == 3.0
        # a safe change goes through, and a set that would blind the stack is refused when activated
        await service.handle(
            "conf", {"instance": "Urg_to_Obstacles0", "action": "set", "param": "max_dist", "value": "2.5"}
        )
        assert u.config.max_dist == 2.5
        lrf.configuration.add_set("behind", {"start_deg": 180, "end_deg": 360})
        with pytest.raises(SystemServiceError, match="conf act behind refused.*LRFCapture_URG0.start_deg"):
            await service.handle("conf", {"instance": "LRFCapture_URG0", "action": "act", "set": "behind"})
        assert lrf.active_set == "mode0" and lrf.config.start_deg == -90.0
        await service.handle("conf", {"instance": "LRFCapture_URG0", "action": "act", "set": "mode1"})
        assert lrf.active_set == "mode1"
        # the other side of the rule: a softer deceleration needs a longer view than the scan's 3 m
        cd = system.component("CollisionDetection0")
        with pytest.raises(SystemServiceError, match=r"Urg_to_Obstacles0\.max_dist: .*CollisionDetection0"):
            await service.handle(
                "conf", {"instance": "CollisionDetection0", "action": "set", "param": "acceleration", "value": "0.02"}
            )
        assert cd.config.acceleration == 0.5
        # a change of a parameter no check reads is not held up
        await service.handle(
            "conf", {"instance": "ObstacleMonitor0", "action": "set", "param": "waittime", "value": "4"}
        )
        await service.close()
        await system.stop()

    vrun(main())


def test_a_runtime_rate_below_min_rate_is_refused(vrun) -> None:
    async def main() -> None:
        system, service = await _running()
        with pytest.raises(SystemServiceError, match=r"set_rate main 0.001 refused.*below 10 Hz.*ObstacleMonitor0"):
            await service.handle("set_rate", {"context": "main", "rate": 0.001})
        assert system.contexts["main"].rate == 40
        assert (await service.handle("set_rate", {"context": "main", "rate": 20}))["rate"] == 20
        await service.close()
        await system.stop()

    vrun(main())


def test_a_check_that_raises_refuses() -> None:
    system = load_system(AVOID)

    def broken(view: SystemView) -> list:
        raise RuntimeError("bug")

    (problem,) = run_checks(view_of(system), [("broken", broken)])
    assert "the system check broken failed: RuntimeError: bug" in str(problem)


# -- the geometry, on random inputs --------------------------------------------------------------------------

angles = st.floats(-720, 720, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    lo=angles,
    width=st.floats(0, 400, allow_nan=False),
    sx=st.floats(-0.5, 0.2, allow_nan=False),
    sy=st.floats(-0.5, 0.5, allow_nan=False),
    body=st.floats(0.21, 1, allow_nan=False),
    far=st.floats(0, 5, allow_nan=False),
)
@example(lo=0.0, width=358.0, sx=0.0, sy=0.0, body=0.5, far=0.0)
def test_covers_is_exactly_every_direction_to_the_corridor_in_the_window(lo, width, sx, sy, body, far) -> None:
    """A sensor behind the corridor's near edge (sx < body): `covers` says yes exactly when every sampled point of
    the corridor's boundary lies in the window."""
    corridor = Corridor(body, body + far, body)
    arc_lo, arc_width = directions((sx, sy), corridor)
    verdict = covers(lo, width, arc_lo, arc_width)
    t = [i / 40 for i in range(41)]
    edge = [(corridor.near + (corridor.far - corridor.near) * a, s * body) for a in t for s in (-1, 1)]
    edge += [(x, body * (2 * a - 1)) for a in t for x in (corridor.near, corridor.far)]
    inside = [width >= 360 or (math.degrees(math.atan2(y - sy, x - sx)) - lo) % 360 <= width + 1e-6 for x, y in edge]
    if verdict:
        assert all(inside)
    else:  # some point is out, up to the sampling: 41 points an edge are at most ~2.9° apart seen from the
        # sensor, so a window missing less than that between two samples is no counter-example (found by a
        # random run: lo=0, width=358, a 2° gap between samples)
        near_miss = covers(lo - 3.0, width + 6.0, arc_lo, arc_width)
        assert not all(inside) or near_miss


@pytest.mark.parametrize(
    ("model", "start", "end", "first", "width"),
    [
        ("UTM-30LX", -90, 270, -135, 270),
        ("UTM-30LX", 0, 180, -90, 180),
        ("URG-04LX", -90, 270, -119.53, 239.41),
    ],
)
def test_the_window_is_the_one_the_sensor_publishes(model, start, end, first, width) -> None:
    class L:
        config = type("C", (), {"start_deg": start, "end_deg": end})

    got = scan_window(L, model)  # type: ignore[arg-type]
    assert got[0] == pytest.approx(first, abs=0.2) and got[1] == pytest.approx(width, abs=0.2)


def test_describe_shows_min_rate(capsys) -> None:
    from rtcpy.cli import main

    assert main(["describe", "CollisionDetection"]) == 0
    assert "safe at context rates of at least 10 Hz (min_rate)" in capsys.readouterr().out
    assert main(["describe", "Scaler"]) == 0
    assert "min_rate" not in capsys.readouterr().out


def test_a_check_that_cannot_be_loaded_refuses() -> None:
    from rtcpy._system.checks import _unloadable

    (problem,) = run_checks(view_of(load_system(AVOID)), [("x", _unloadable("pkg:gone", ImportError("no pkg")))])
    assert "the system check pkg:gone cannot be loaded: ImportError: no pkg" in str(problem)


def test_unplugging_turning_and_plugging_back_the_scan_is_refused_at_the_plug(vrun) -> None:
    """Issue 9's reviewer: `dis` the LRF from Urg_to_Obstacles, turn its window behind the robot (no check
    sees an unconnected LRF), `con` it back: every step was taken and the scan faced backwards, published as
    open. Connections made or removed at run time are judged as configuration changes are."""

    async def main() -> None:
        system, service = await _running()
        scan = {"source": "LRFCapture_URG0.RangeData", "target": "Urg_to_Obstacles0.urg"}
        await service.handle("dis", scan)
        for param, value in (("start_deg", "180"), ("end_deg", "360")):
            await service.handle("conf", {"instance": "LRFCapture_URG0", "action": "set", "param": param,
                                          "value": value})  # fmt: skip
        with pytest.raises(SystemServiceError, match=r"con LRFCapture_URG0.RangeData .* refused.*LRFCapture_URG0"):
            await service.handle("con", scan)
        assert not any(c.target == scan["target"] and not c.closed for c in system.connectors)
        await service.close()
        await system.stop()

    vrun(main())


def test_a_check_that_raises_refuses_every_change() -> None:
    """A check that cannot judge cannot say a change is safe: its failure is never an existing problem."""
    from rtcpy._system import checks

    def broken(view: checks.SystemView) -> list[checks.Problem]:
        raise RuntimeError("broken")

    view = checks.SystemView("s", {}, (), (), {})
    original = checks.system_checks
    checks.system_checks = lambda: (("broken", broken),)  # type: ignore[assignment]
    try:
        assert [p.message for p in checks.new_problems(view, view)] == ["the system check broken failed: "
                                                                        "RuntimeError: broken"]  # fmt: skip
    finally:
        checks.system_checks = original  # type: ignore[assignment]


# -- the reviewer's holes (issue 9) ----------------------------------------------------------------------------


def _plus(view: SystemView, name: str, cls: type, config: Any, *connections: tuple[str, str]) -> SystemView:
    """`view` with one more instance and its connections."""
    added = InstanceView(name, cls, config, "main")
    return replace(view, instances={**view.instances, name: added}, connections=(*view.connections, *connections))


def test_a_split_sensor_side_is_judged_against_the_consumer_in_the_other_process() -> None:
    """Hole 1: sensor.yaml's obstacles have no local consumer (the control side connects to them), so nothing was
    judged and a 2 cm range or a backwards sensor was accepted."""
    load_system(SENSOR)
    load_system(ROOT / "systems" / "avoid_split" / "control.yaml")
    assumed = "the consumer in another process (judged as CollisionDetection as systems/avoid.yaml ships it)"
    for param, value, blamed in (
        ("max_dist", "0.02", "max_dist 0.02 m is shorter"),
        ("urg_pos_theta", "3.14", "the scan faces"),
    ):
        text = refusal([("Urg_to_Obstacles0", param, value)], SENSOR)
        assert f"Urg_to_Obstacles0.{param}: {blamed}" in text and assumed in text, text
        # the drive's 1 m/s, as no velocity source is in this process: 0.3 + 1²/(2·0.5) + 0.3
        assert "must see 1.6 m ahead" in text and "to stop from 1 m/s" in text
    # a connection named to another process counts as well, in a system that is not itself exported
    view = view_of(load_system(SENSOR))
    u = view.instances["Urg_to_Obstacles0"]
    short = view.with_config(u.name, u.config.model_copy(update={"max_dist": 0.02}))
    assert list(scan_covers_path(replace(short, exported=False))) == []  # goes nowhere: nobody stops on it
    far = (("Urg_to_Obstacles0.obstacle", "control/ObstacleMonitor0.obstacles"),)
    (problem,) = scan_covers_path(replace(short, exported=False, remote=far))
    assert problem.parameter == "max_dist" and assumed in problem.message


def _no_service(tmp_path: Path) -> Path:
    """avoid.yaml without the LRF service: Urg_to_Obstacles places the points by its configuration (the seed)."""
    text = AVOID.read_text().replace("../configs", str(ROOT / "configs"))
    service = "services:\n  - {provider: LRFCapture_URG0.LRF, consumer: Urg_to_Obstacles0.LRF}\n"
    assert service in text
    f = tmp_path / "seed.yaml"
    f.write_text(text.replace(service, ""))
    return f


@pytest.mark.parametrize(
    ("param", "value", "by"),
    [("urg_anglefront", "0", "135°"), ("urg_res", "10", "5265°"), ("urg_anglemin", "5", "1.25°")],
)
def test_urg_to_obstacles_geometry_that_misplaces_the_scan_is_refused_without_the_service(
    tmp_path: Path, param: str, value: str, by: str
) -> None:
    """Hole 2: without `services:` the configured steps place every point; a wrong front rotates them all."""
    f = _no_service(tmp_path)
    load_system(f)
    text = refusal([("Urg_to_Obstacles0", param, value)], f)
    assert f"Urg_to_Obstacles0.{param}: " in text and f"by up to {by}, more than half a step" in text, text
    assert "on a UTM-30LX" in text  # the simulated URG's model, not every model
    load_system(AVOID, overrides=[("Urg_to_Obstacles0", param, value)])  # the service gives the steps instead


def test_the_geometry_follows_the_lrf_window_and_the_model(tmp_path: Path) -> None:
    f = _no_service(tmp_path)
    # mode1 starts at step 180: the seed's anglemin 0 puts the scan 45° off; 180 is right
    with pytest.raises(SourceError, match="Urg_to_Obstacles0.urg_anglemin: .*by up to 45°"):
        load_system(f, config_sets={"LRFCapture_URG0": "mode1"})
    load_system(f, config_sets={"LRFCapture_URG0": "mode1"}, overrides=[("Urg_to_Obstacles0", "urg_anglemin", "180")])
    # a URG-04LX has other steps: the UTM-30LX's defaults are refused, its own accepted
    urg04 = [("Simulator0", "urg_model", "URG-04LX")]
    assert "on a URG-04LX" in refusal(urg04, f)
    own = [("Urg_to_Obstacles0", "urg_res", "0.3515625"), ("Urg_to_Obstacles0", "urg_anglefront", "384"),
           ("Urg_to_Obstacles0", "urg_anglemin", "44")]  # fmt: skip
    load_system(f, overrides=urg04 + own)


@settings(max_examples=200, deadline=None)
@given(
    model=st.sampled_from(sorted(MODELS)),
    start=st.floats(-360, 360, allow_nan=False),
    end=st.floats(-360, 360, allow_nan=False),
    shift=st.integers(-3, 3),
)
def test_the_sensors_own_steps_are_accepted_and_a_step_off_is_refused(model, start, end, shift) -> None:
    """For any window on any model, the geometry the sensor publishes (res 360/ares, front afrt, data[0] its first
    step) is accepted, and data[0] moved by whole steps is refused."""
    p = MODELS[model].params
    steps = steps_for_angles(p, start, end)
    assume(steps.start + shift >= 0)
    lrf = SimpleNamespace(name="L", config=SimpleNamespace(start_deg=start, end_deg=end))
    config = Urg_to_Obstacles.Config(urg_res=360 / p.ares, urg_anglefront=p.afrt, urg_anglemin=steps.start + shift)
    u = SimpleNamespace(name="U", config=config)
    miss = _geometry_miss(u, lrf, model)  # type: ignore[arg-type]
    assert (miss is None) == (shift == 0)
    if miss is not None:
        assert miss[0] == "urg_anglemin"


def test_blind_sector_must_hold_the_path_ahead(caplog) -> None:
    """Hole 3: the blind rule watches ±blind_sector; the path's corners at (0.3, ±0.3) need ±45° from the centre."""
    text = refusal([("Urg_to_Obstacles0", "blind_sector", "0.01")])
    assert "Urg_to_Obstacles0.blind_sector: blind_sector 0.01° is narrower than the path ahead" in text
    assert "±45° needed" in text
    load_system(AVOID, overrides=[("Urg_to_Obstacles0", "blind_sector", "45")])
    # a sensor 10 cm to the left sees the right near corner at atan2(−0.4, 0.3) = −53.13°
    assert "±53.13° needed" in refusal([("Urg_to_Obstacles0", "urg_pos_y", "0.1")])
    # (a URG of a real robot, not the Simulator's: its mount is the user's to declare, so only the sector counts)
    real = [("LRFCapture_URG0", "device_port", "/dev/ttyACM0"), ("Urg_to_Obstacles0", "urg_pos_y", "0.1")]
    load_system(AVOID, overrides=[*real, ("Urg_to_Obstacles0", "blind_sector", "54")])
    # blind_fraction 1 turns the rule off (the seed's behaviour): accepted, with a warning, and the sector unjudged
    with caplog.at_level(logging.WARNING, logger="rtcpy_components.safety"):
        off = [("Urg_to_Obstacles0", "blind_fraction", "1"), ("Urg_to_Obstacles0", "blind_sector", "0.01")]
        load_system(AVOID, overrides=off)
    assert "Urg_to_Obstacles0: blind_fraction 1 turns the blind-scan rule off" in caplog.text


class Teleop(DataFlowComponent):
    """A velocity source that declares no bound (a joystick): any speed the drive takes."""

    out = OutPort(IIS.TimedVelocity2D)


def test_an_unknown_velocity_source_is_judged_at_the_drives_speed() -> None:
    """Hole 4: a teleop driving ObstacleMonitor.in_vel at 1 m/s was judged at PathFollower's 0.4 m/s."""
    view = view_of(load_system(AVOID))
    assert speed_bound(view) == 0.4
    assert speed_bound(_plus(view, "Pad", Teleop, None)) == 0.4  # unconnected: drives nothing
    driven = _plus(view, "Pad", Teleop, None, ("Pad.out", "ObstacleMonitor0.in_vel"))
    assert speed_bound(driven) == 1.0  # Simulator0's max_speed
    slow_drive = view.instances["Simulator0"].config.model_copy(update={"max_speed": 0.7})
    assert speed_bound(driven.with_config("Simulator0", slow_drive)) == 0.7
    # at 1 m/s the monitor needs 0.3 + 0.3 + 2·(1 + 0.3) + 0.3 = 3.5 m: the shipped 3 m range is refused
    (problem,) = scan_covers_path(driven)
    assert problem.parameter == "max_dist" and "must see 3.5 m ahead" in problem.message
    # a velocity from another process is as unknown; with no drive here either, the simulated drive's 1 m/s
    control = view_of(load_system(ROOT / "systems" / "avoid_split" / "control.yaml"))
    assert speed_bound(control) == 0.4
    far = replace(control, remote=(*control.remote, ("sensor/Teleop0.out", "ObstacleMonitor0.in_vel")))
    assert speed_bound(far) == 1.0


class Odd(DataFlowComponent):
    """Declares a need but no body_radius: the width of its path is unknown."""

    obstacles = InPort(RTC.TimedObstacles)
    seen: ClassVar[list[float]] = []

    @classmethod
    def lookahead_needed(cls, config: Any, speed: float) -> float:
        return 2.0


class Duck(DataFlowComponent):
    """Has body_radius, acceleration and space but says nothing of a need: not a consumer."""

    obstacles = InPort(RTC.TimedObstacles)


def test_consumers_are_the_types_that_declare_a_need() -> None:
    """Hole 5: any type with body_radius/acceleration/space became a consumer, and one with lookahead_needed but no
    body_radius raised AttributeError, refusing the system with "the check failed"."""
    view = view_of(load_system(AVOID))
    link = ("Urg_to_Obstacles0.obstacle", "X.obstacles")
    duck = SimpleNamespace(body_radius=0.3, acceleration=0.01, space=0.3)  # would need 0.3 + 8 + 0.3 m
    assert list(scan_covers_path(_plus(view, "X", Duck, duck, link))) == []
    (problem,) = run_checks(_plus(view, "X", Odd, SimpleNamespace(), link), [("scan", scan_covers_path)])
    assert not problem.check_failed
    assert "the path ahead cannot be judged: X (Odd) needs 2 m ahead but has no body_radius" in problem.message
    oa = view.instances["ObstacleAvoidance0"].config
    assert ObstacleAvoidance.lookahead_needed(oa, 0.4) == pytest.approx(0.3 + 0.4**2 / (2 * 0.5) + 0.15)
