"""The breaker's findings on the avoid stack's safety checks (issue 9 and 14, BS4 F1, F3, F4, F5, F7): each
refused at check and at run time, and where the finding was a collision, the setting the check still accepts
at its bound driven end to end on the virtual clock (a real `rtcpy run` process, judged from its report)."""

from __future__ import annotations

import asyncio
import itertools
import json
import os
import re
import subprocess
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import DataFlowComponent, InPort, OutPort, SourceError, load_system
from rtcpy._system.checks import view_of
from rtcpy._system.service import SystemService, SystemServiceError
from rtcpy_components.hokuyo.scip import DMIN_MAX_MM
from rtcpy_components.safety import order_latency, reaction_time
from rtcpy_components.urg_to_obstacles import MAX_DMIN_MM
from rtcpy_idl import IIS

from . import zygote
from .conftest import ROOT

AVOID = ROOT / "systems" / "avoid.yaml"
MEM = [("Simulator0", "urg_device", "mem:s6"), ("LRFCapture_URG0", "device_port", "mem:s6")]
SERVICE = "services:\n  - {provider: LRFCapture_URG0.LRF, consumer: Urg_to_Obstacles0.LRF}\n"
# a 2 cm pole on the path at x = 4 m in a corridor (the breaker's worlds/thin_post.yaml)
THIN_POST = """
robot: {start: [0.0, 0.0, 0.0], radius: 0.25}
waypoints: [[8.0, 0.0]]
walls:
  - [-1.0, -1.6, 10.0, -1.6]
  - [-1.0, 1.6, 10.0, 1.6]
  - [-1.0, -1.6, -1.0, 1.6]
  - [10.0, -1.6, 10.0, 1.6]
circles:
  - {center: [4.0, 0.0], radius: 0.02}
"""
STAGES = ("ObstacleMonitor0", "CollisionDetection0", "ObstacleAvoidance0")


def refusal(overrides: list[tuple[str, str, str]], file: Path = AVOID) -> str:
    with pytest.raises(SourceError) as e:
        load_system(file, overrides=overrides)
    return str(e.value)


def system_file(tmp_path: Path, *, service: bool = True, reversed_order: bool = False) -> Path:
    """systems/avoid.yaml with absolute paths, without the LRF service (the seed's wiring) or with its
    components declared downstream-first (each stage before the one that feeds it: the context runs them so)."""
    text = AVOID.read_text().replace("../configs", str(ROOT / "configs"))
    assert SERVICE in text
    if not service:
        text = text.replace(SERVICE, "")
    if reversed_order:
        spec = yaml.safe_load(text)
        spec["components"] = dict(reversed(list(spec["components"].items())))
        text = yaml.safe_dump(spec, sort_keys=False)
    f = tmp_path / ("reversed.yaml" if reversed_order else "avoid.yaml" if service else "seed.yaml")
    f.write_text(text)
    return f


def at_the_robots_limits(space: float, speed: float) -> list[tuple[str, str, str]]:
    """The breaker's F3 settings: every stage at the robot checks' own bounds (body_radius = the robot's 0.25 m,
    acceleration = the drive's, set to 1.0 m/s²), `space` beyond it, a long range, `speed` commanded."""
    o = [
        (i, k, v) for i in STAGES for k, v in (("body_radius", "0.25"), ("acceleration", "1.0"), ("space", f"{space}"))
    ]
    return [
        *o,
        ("ObstacleMonitor0", "keep_clear", "0"),
        ("Urg_to_Obstacles0", "max_dist", "30"),
        ("Simulator0", "max_speed", "3"),
        ("Simulator0", "max_acceleration", "1.0"),
        ("PathFollower0", "cruise_speed", f"{speed}"),
        ("ObstacleAvoidance0", "max_speed", f"{speed}"),
    ]


def run(tmp_path: Path, system: Path, overrides: list[tuple[str, str, str]]) -> dict[str, Any]:
    """`rtcpy run` on the virtual clock in the thin-post world until the goal; its report."""
    world = tmp_path / "thin_post.yaml"
    world.write_text(THIN_POST)
    out = tmp_path / "report"
    sets = [
        *overrides,
        ("Simulator0", "world", str(world)),
        ("PathFollower0", "world", str(world)),
        ("Simulator0", "urg_device", f"mem:{tmp_path.name}"),
        ("LRFCapture_URG0", "device_port", f"mem:{tmp_path.name}"),
    ]
    args = zygote.command("run", str(system), "--clock", "virtual", "--until", "goal")
    args += ["--duration", "60", "--headless", "--report", str(out)]
    for inst, key, value in sets:
        args += ["--set", f"{inst}.{key}={value}"]
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    p = subprocess.run(args, capture_output=True, text=True, env=env, timeout=300)
    assert (out / "report.json").exists(), p.stderr[-3000:]
    report: dict[str, Any] = json.loads((out / "report.json").read_text())
    report["returncode"] = p.returncode
    return report


async def _running(file: Path = AVOID, overrides: list[tuple[str, str, str]] | None = None) -> tuple[Any, Any]:
    system = load_system(file, overrides=[*MEM, *(overrides or [])])
    service = SystemService(system)
    await system.start()
    service.started()
    await asyncio.sleep(0.3)
    return system, service


async def _conf_set(service: Any, inst: str, param: str, value: str) -> None:
    await service.handle("conf", {"instance": inst, "action": "set", "param": param, "value": value})


# -- F1: urg_dmin ----------------------------------------------------------------------------------------------
def test_urg_dmin_has_the_pp_checks_bound() -> None:
    """One bound: urg_dmin's is the PP's DMIN bound (it was 1000 mm, five times it)."""
    assert MAX_DMIN_MM == DMIN_MAX_MM == 200
    text = refusal([("Urg_to_Obstacles0", "urg_dmin", "1000")])
    assert "urg_dmin" in text and "less than or equal to 200" in text


def test_urg_dmin_above_the_simulated_urgs_dmin_is_refused_without_the_service(tmp_path: Path) -> None:
    seed = system_file(tmp_path, service=False)
    text = refusal([("Urg_to_Obstacles0", "urg_dmin", "24")], seed)
    assert re.search(r"Urg_to_Obstacles0\.urg_dmin: urg_dmin 24 mm is above the simulated UTM-30LX's DMIN 23 mm", text)
    load_system(seed, overrides=[("Urg_to_Obstacles0", "urg_dmin", "23")])  # at the bound
    load_system(seed, overrides=[("Urg_to_Obstacles0", "urg_dmin", "20")])  # the seed's
    # with the LRF service the device's own DMIN replaces urg_dmin: not judged
    load_system(AVOID, overrides=[("Urg_to_Obstacles0", "urg_dmin", "100")])


def test_urg_dmin_at_run_time_is_judged_and_the_old_value_kept(vrun, tmp_path: Path) -> None:
    seed = system_file(tmp_path, service=False)

    async def main() -> None:
        system, service = await _running(seed)
        u = system.component("Urg_to_Obstacles0")
        with pytest.raises(SystemServiceError, match=r"refused, the old value kept: Urg_to_Obstacles0\.urg_dmin"):
            await _conf_set(service, "Urg_to_Obstacles0", "urg_dmin", "100")
        with pytest.raises(SystemServiceError, match="200"):
            await _conf_set(service, "Urg_to_Obstacles0", "urg_dmin", "1000")
        assert u.config.urg_dmin == 20
        await _conf_set(service, "Urg_to_Obstacles0", "urg_dmin", "23")
        assert u.config.urg_dmin == 23
        await service.close()
        await system.stop()

    vrun(main())


def test_the_thin_post_is_kept_clear_at_the_largest_urg_dmin_accepted(tmp_path: Path) -> None:
    """BS4 F1 end to end: no service, urg_dmin 1000 hit the 2 cm pole; 23 (the bound) reaches the goal."""
    seed = system_file(tmp_path, service=False)
    report = run(tmp_path, seed, [("Urg_to_Obstacles0", "urg_dmin", "23")])
    assert report["returncode"] == 0 and report["reached_goal"] and report["collisions"] == 0


# -- F3: the reaction distance ahead ----------------------------------------------------------------------------
@pytest.mark.parametrize(("reversed_order", "bound"), [(False, 0.09), (True, 0.15)])
def test_the_distance_driven_before_the_stack_acts_is_budgeted(
    tmp_path: Path, reversed_order: bool, bound: float
) -> None:
    """At 1.2 m/s with every stage at the robot's limits, space must hold v × reaction: a 25 ms scan and two 25 ms
    periods = 0.075 s → 0.09 m in file order; declared downstream-first, each of three connections delivers a
    period late: 0.125 s → 0.15 m. Space 0 (the breaker's) and just under the bound are refused, the bound passes."""
    system = system_file(tmp_path, reversed_order=reversed_order)
    text = refusal(at_the_robots_limits(0.0, 1.2), system)
    assert re.search(rf"CollisionDetection0\.space: .* less than the {bound:g} m driven at 1\.2 m/s", text), text
    assert "with the execution order" in text
    refusal(at_the_robots_limits(bound - 0.005, 1.2), system)
    load_system(system, overrides=at_the_robots_limits(bound, 1.2))


@pytest.mark.parametrize(("reversed_order", "bound"), [(False, 0.09), (True, 0.15)])
def test_at_the_reaction_bound_the_thin_post_is_not_hit(tmp_path: Path, reversed_order: bool, bound: float) -> None:
    """BS4 F3 end to end: space 0 at 1.2 m/s hit the pole (file order); space 0.05 hit it with the stages
    declared downstream-first. At the bound the check now asks for, both reach the goal."""
    system = system_file(tmp_path, reversed_order=reversed_order)
    report = run(tmp_path, system, at_the_robots_limits(bound, 1.2))
    assert report["returncode"] == 0 and report["reached_goal"] and report["collisions"] == 0


# -- F4: the drive commanded only through the stack ------------------------------------------------------------
def test_a_second_driver_past_the_stack_is_refused_in_the_file(tmp_path: Path) -> None:
    text = AVOID.read_text().replace("../configs", str(ROOT / "configs"))
    text = text.replace(
        "  - {from: ObstacleMonitor0.state, to: Simulator0.state}\n",
        "  - {from: ObstacleMonitor0.state, to: Simulator0.state}\n  - {from: PathFollower0.vel, to: Simulator0.vel}\n",
    )
    f = tmp_path / "bypass.yaml"
    f.write_text(text)
    assert "PathFollower0.vel, to: Simulator0.vel" in text
    assert re.search(r"Simulator0\.vel: PathFollower0\.vel drives Simulator0\.vel past the stack", refusal([], f))


class Smoother(DataFlowComponent):
    """A velocity filter that judges no obstacles (a smoother, a rate limiter)."""

    inp = InPort(IIS.TimedVelocity2D)
    out = OutPort(IIS.TimedVelocity2D)


def _with_smoother(tmp_path: Path, feed: str) -> Path:
    """avoid.yaml with Smoother0 between `feed` and Simulator0.vel, in place of CollisionDetection0's line."""
    text = AVOID.read_text().replace("../configs", str(ROOT / "configs"))
    line = "  - {from: CollisionDetection0.out_vel, to: Simulator0.vel, properties: {buffer_length: 1}}\n"
    assert line in text
    text = text.replace(
        line, f"  - {{from: {feed}, to: Smoother0.inp}}\n  - {{from: Smoother0.out, to: Simulator0.vel}}\n"
    )
    text = text.replace("components:\n", "components:\n  Smoother0: {type: 'tests.test_safety_s6_breaker:Smoother'}\n")
    f = tmp_path / "smoother.yaml"
    f.write_text(text)
    return f


def test_a_filter_after_the_stack_may_drive_one_before_it_may_not(tmp_path: Path) -> None:
    longer = [("Urg_to_Obstacles0", "max_dist", "4")]  # a source of no declared bound counts at the drive's 1 m/s
    load_system(_with_smoother(tmp_path, "CollisionDetection0.out_vel"), overrides=longer)
    text = refusal(longer, _with_smoother(tmp_path, "PathFollower0.vel"))
    assert "Simulator0.vel: Smoother0.out drives Simulator0.vel past the stack" in text


def test_a_system_without_the_stack_drives_as_it_likes(tmp_path: Path) -> None:
    f = tmp_path / "bare.yaml"
    world = ROOT / "configs" / "worlds" / "default.yaml"
    f.write_text(
        "name: bare\ncontexts: {main: {type: periodic, rate: 40}}\ncomponents:\n"
        f"  Simulator0: {{type: Simulator, config: {{world: {world}}}}}\n"
        f"  PathFollower0: {{type: PathFollower, config: {{cruise_speed: 0.4, world: {world}}}}}\nconnections:\n"
        "  - {from: Simulator0.pose, to: PathFollower0.pose}\n  - {from: PathFollower0.vel, to: Simulator0.vel}\n"
    )
    load_system(f)


def test_a_second_driver_connected_at_run_time_is_refused(vrun) -> None:
    async def main() -> None:
        system, service = await _running()
        before = len(system.connectors)
        with pytest.raises(SystemServiceError, match="PathFollower0.vel drives Simulator0.vel past the stack"):
            await service.handle("con", {"source": "PathFollower0.vel", "target": "Simulator0.vel"})
        assert len(system.connectors) == before
        await service.close()
        await system.stop()

    vrun(main())


# -- F5: the drive's watchdog -----------------------------------------------------------------------------------
def test_a_drive_watchdog_longer_than_the_monitors_timeout_is_refused() -> None:
    text = refusal([("Simulator0", "command_timeout", "10")])
    assert re.search(r"Simulator0\.command_timeout: command_timeout 10 s is longer than ObstacleMonitor0's", text)
    refusal([("Simulator0", "command_timeout", "0.51")])
    load_system(AVOID, overrides=[("Simulator0", "command_timeout", "0.5")])  # the shipped pair, at the bound
    load_system(
        AVOID, overrides=[("Simulator0", "command_timeout", "1"), ("ObstacleMonitor0", "obstacle_timeout", "1")]
    )


def test_the_watchdog_is_judged_at_run_time_from_either_side(vrun) -> None:
    async def main() -> None:
        system, service = await _running()
        sim, om = system.component("Simulator0"), system.component("ObstacleMonitor0")
        with pytest.raises(SystemServiceError, match=r"old value kept: Simulator0\.command_timeout"):
            await _conf_set(service, "Simulator0", "command_timeout", "10")
        with pytest.raises(SystemServiceError, match=r"old value kept: Simulator0\.command_timeout"):
            await _conf_set(service, "ObstacleMonitor0", "obstacle_timeout", "0.2")
        assert (sim.config.command_timeout, om.config.obstacle_timeout) == (0.5, 0.5)
        await _conf_set(service, "Simulator0", "command_timeout", "0.3")
        assert sim.config.command_timeout == 0.3
        await service.close()
        await system.stop()

    vrun(main())


def test_a_stage_stopped_at_run_time_stops_the_robot_within_the_watchdog(vrun) -> None:
    """BS4 F5 end to end (virtual clock): CollisionDetection0 deactivated at 3 s while the robot drives towards
    the person; the drive follows its last command for command_timeout only (0.5 s, the most the check accepts
    here), so it stops within 0.4 m/s × 0.5 s + braking and never reaches the person (10 s drove 4 m into them)."""

    async def main() -> tuple[dict[str, Any], dict[str, Any]]:
        system, service = await _running(overrides=[("Simulator0", "command_timeout", "0.5")])
        sim = system.component("Simulator0")
        await asyncio.sleep(2.7)  # 3 s from the start
        before = dict(sim.extra_status())
        await service.handle("deact", {"instance": "CollisionDetection0"})
        await asyncio.sleep(10.0)
        after = dict(sim.extra_status())
        await service.close()
        await system.stop()
        return before, after

    before, after = vrun(main())
    assert before["v"] > 0.3 and after["collisions"] == 0
    assert after["v"] == 0.0 and after["pose"][0] - before["pose"][0] <= 0.4 * 0.5 + 0.4**2 / (2 * 1.0) + 0.4 * 0.1


# -- F7: the monitor sees blocked where the stop side stops -------------------------------------------------------
@pytest.mark.parametrize(
    ("overrides", "blamed"),
    [
        ([("ObstacleMonitor0", "space", "0.1"), ("ObstacleMonitor0", "keep_clear", "0")], "space"),
        ([("ObstacleMonitor0", "space", "0.0"), ("ObstacleMonitor0", "keep_clear", "0")], "space"),
        ([("CollisionDetection0", "space", "0.5")], "space"),  # 0.3 + 0.15 + 0.3 < 0.3 + 0.5
        ([("CollisionDetection0", "body_radius", "0.5")], "body_radius"),  # beside the monitor's 0.3 + 0.15
    ],
)
def test_a_monitor_that_never_sees_blocked_where_the_robot_stops_is_refused(overrides: list, blamed: str) -> None:
    text = refusal(overrides)
    assert re.search(rf"ObstacleMonitor0\.{blamed}: .*CollisionDetection0 .*without STOP, WAITING or AVOID", text), text


def test_the_monitors_zone_reaching_the_stop_sides_is_accepted_at_the_bound() -> None:
    load_system(AVOID, overrides=[("ObstacleMonitor0", "space", "0.15")])  # 0.3 + 0.15 + 0.15 = 0.3 + 0.3
    load_system(AVOID, overrides=[("ObstacleMonitor0", "space", "0.3"), ("ObstacleMonitor0", "keep_clear", "0")])


# -- the order's latency, on every order of the shipped system ----------------------------------------------------
CHAINS = (
    ("LRFCapture_URG0", "Urg_to_Obstacles0", "ObstacleMonitor0", "CollisionDetection0", "Simulator0"),
    ("LRFCapture_URG0", "Urg_to_Obstacles0", "ObstacleMonitor0", "ObstacleAvoidance0", "Simulator0"),
    ("LRFCapture_URG0", "Urg_to_Obstacles0", "ObstacleMonitor0", "Simulator0"),  # its state
)


@settings(max_examples=60)
@given(st.permutations(list(yaml.safe_load(AVOID.read_text())["components"])))
def test_order_latency_counts_the_connections_whose_reader_runs_first(order: list[str]) -> None:
    """For any file order of systems/avoid.yaml, the periods lost are the most connections, on a path from the
    sensor to the drive, whose reader comes before its writer (the context runs them in file order)."""
    view = view_of(load_system(AVOID))
    view = replace(view, instances={n: view.instances[n] for n in order})
    index = {n: i for i, n in enumerate(order)}
    expected = max(sum(index[b] <= index[a] for a, b in itertools.pairwise(c)) for c in CHAINS)
    assert order_latency(view) == expected
    assert reaction_time(view, ["UTM-30LX"]) == pytest.approx(0.025 + (1 + max(1, expected)) * 0.025)
