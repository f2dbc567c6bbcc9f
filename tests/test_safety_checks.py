"""Issue 9, item 1 and 3 of the S2 findings: settings in range on their own that blind the stack or slow its loop
are refused, at `rtcpy check`, at start and at run time (rtcpy._system.checks, rtcpy_components.safety)."""

from __future__ import annotations

import asyncio
import math
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import SourceError, load_system
from rtcpy._system.checks import SystemView, run_checks, system_checks, view_of
from rtcpy._system.service import SystemService, SystemServiceError
from rtcpy_components.safety import Corridor, covers, directions, scan_window

from .conftest import ROOT

AVOID = ROOT / "systems" / "avoid.yaml"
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
    # CollisionDetection0: 0.3 + 0.4²/(2·0.5) + 0.3 = 0.76 m; the monitor needs 1.82 m: 1.5 m is refused, 2 m passes
    assert "max_dist 1.5 m" in refusal([("Urg_to_Obstacles0", "max_dist", "1.5")])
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
    p = subprocess.run([sys.executable, "-m", "rtcpy", "check", str(f)], capture_output=True, text=True, timeout=60)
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
    else:  # some point is out (up to the sampling: a miss within 1e-6° of an edge is no counter-example)
        near_miss = covers(lo - 1e-3, width + 2e-3, arc_lo, arc_width)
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
