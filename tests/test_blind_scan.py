"""A blind URG is not an open field (issue 9): error codes other than "no echo" ahead stop the robot.

On the real sensors' bytes, on random scans (hypothesis), on a component chain over the simulated URG (virtual
clock), and end to end: a covered URG in front of a box, 0 collisions; with the rule off (the seed's behaviour),
the robot drives into the box.
"""

from __future__ import annotations

import asyncio
import csv
import json
import logging
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import InPort
from rtcpy_components.hokuyo import scip
from rtcpy_components.urg_to_obstacles import MIN_VALID_MM, NO_ECHO_CODES, blind_share
from rtcpy_idl import RTC

from . import zygote
from .conftest import ROOT, fixture_path

AVOID = ROOT / "systems" / "avoid.yaml"
WORLDS = Path(__file__).parent / "worlds"
UTM = {"urg_res": 0.25, "urg_anglefront": 540, "urg_anglemin": 0, "urg_pos_theta": 0.0}


def real_scan(name: str) -> tuple[np.ndarray, dict[str, float]]:
    """The scan in a real capture, with its geometry (PP)."""
    reader = scip.FrameReader()
    reader.feed(fixture_path("urg", f"{name}.logr.bin").read_bytes())
    frames = [f for f in reader.frames() if isinstance(f, scip.Response)]
    params = scip.parse_params(next(f for f in frames if f.command == "PP"))
    scan = scip.parse_scan(next(f for f in frames if f.command in ("GD", "ME") and f.first is not None))
    geometry = {"urg_res": 360 / params.ares, "urg_anglefront": params.afrt, "urg_anglemin": scan.start}
    return scan.ranges, {**geometry, "urg_pos_theta": 0.0}


@pytest.mark.parametrize("name", ["example_urg_04lx", "example_utm_30lx"])
def test_the_real_sensors_scans_are_not_blind(name: str) -> None:
    """The URG-04LX capture has 94 zeros ("possibly at 22 m") where the corridor opens ahead and a few 7 and 10
    at edges: a seeing sensor, well under the 25 % default."""
    ranges, geometry = real_scan(name)
    share, steps = blind_share(ranges, sector_deg=45.0, **geometry)
    assert steps > 200 and share < 0.05


def test_a_covered_real_scan_is_blind() -> None:
    ranges, geometry = real_scan("example_urg_04lx")
    covered = np.full_like(ranges, 19)
    assert blind_share(covered, sector_deg=45.0, **geometry) == (1.0, 257)
    assert blind_share(np.zeros_like(ranges), sector_deg=45.0, **geometry)[0] == 0.0  # nothing in range: open


@settings(max_examples=80, deadline=None)
@given(
    n=st.integers(1, 1081),
    data=st.data(),
    sector=st.floats(1.0, 180.0),
    theta=st.floats(-6.28, 6.28),
)
def test_blind_share_counts_exactly_the_error_codes_ahead(
    n: int, data: st.DataObject, sector: float, theta: float
) -> None:
    """Against a per-step computation: an error code other than no echo, at |angle in the robot frame| ≤ sector."""
    values = data.draw(
        st.lists(st.one_of(st.integers(0, MIN_VALID_MM - 1), st.integers(MIN_VALID_MM, 60000)), min_size=n, max_size=n)
    )
    ranges = np.array(values, dtype=np.int64)
    share, steps = blind_share(ranges, sector_deg=sector, **{**UTM, "urg_pos_theta": theta})
    angles = np.deg2rad((np.arange(n) - 540) * 0.25) + theta
    wrapped = np.degrees(np.angle(np.exp(1j * angles)))
    inside = np.abs(wrapped) <= sector + 1e-6
    edge = np.abs(np.abs(wrapped) - sector) < 1e-6  # on the sector's edge: either way
    failed = (ranges < MIN_VALID_MM) & ~np.isin(ranges, NO_ECHO_CODES)
    assert int(inside.sum()) - int(edge.sum()) <= steps <= int(inside.sum()) + int(edge.sum())
    if not edge.any():
        assert steps == int(inside.sum())
        assert share == (failed[inside].sum() / steps if steps else 1.0)  # nothing ahead: blind
    if not failed.any() and steps:
        assert share == 0.0  # valid ranges and "no echo" never make a scan blind


def run_covered(tmp_path: Path, *extra: str) -> tuple[int, dict, list[dict]]:
    """systems/avoid.yaml in tests/worlds/covered.yaml on the virtual clock (a real `rtcpy run` process): the
    URG is covered at t = 6 s with the box 1.5 m ahead."""
    out, world = tmp_path / "report", WORLDS / "covered.yaml"
    args = [
        *zygote.command("run", str(AVOID), "--clock", "virtual", "--duration", "16"),
        *("--headless", "--report", str(out)),
        *("--set", f"Simulator0.world={world}", "--set", f"PathFollower0.world={world}"),
        *("--set", f"Simulator0.urg_device=mem:{tmp_path.name}"),
        *("--set", f"LRFCapture_URG0.device_port=mem:{tmp_path.name}"),
        *extra,
    ]
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    p = subprocess.run(args, capture_output=True, text=True, env=env, timeout=300)
    assert (out / "report.json").exists(), p.stderr[-3000:]
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    return p.returncode, json.loads((out / "report.json").read_text()), rows


def test_a_covered_urg_in_front_of_a_box_stops_the_robot(tmp_path: Path) -> None:
    code, report, rows = run_covered(tmp_path)
    assert report["collisions"] == 0 and code == 0, report
    blind = [e for e in report["events"] if e["event"] == "blind"]
    assert len(blind) == 1 and blind[0]["source"] == "Urg_to_Obstacles0"  # one episode, one event
    assert report["urg_blind"]["scans"] > 300 and report["urg_blind"]["episodes_total"] == 1
    ((start, end),) = report["urg_blind"]["episodes"]
    assert 6.0 <= start <= 6.1 and end is None  # blind from the cover to the end
    after = [r for r in rows if float(r["t"]) >= 6.0]
    speed_then = float(after[0]["vx"])
    stopped = next(float(r["t"]) for r in after if float(r["vx"]) == 0.0)
    assert speed_then > 0.3  # it was driving when the sensor went blind
    assert stopped - 6.0 <= 0.5 + 0.05 + speed_then / 1.0 + 2 / 40 + 1e-6  # obstacle_timeout, a scan, braking
    assert all(float(r["vx"]) == 0.0 for r in after if float(r["t"]) >= stopped)  # and stays stopped
    assert float(rows[-1]["x"]) < 4.0 - 0.25 - 0.25  # short of the box
    assert "STOP" in [s for t, s in report["states"] if t >= 6.0]


def test_with_the_rule_off_the_covered_robot_hits_the_box(tmp_path: Path) -> None:
    """The seed's behaviour (every error code dropped alike): the covered sensor looks like an open field."""
    code, report, _ = run_covered(tmp_path, "--set", "Urg_to_Obstacles0.blind_fraction=1")
    assert report["collisions"] >= 1 and code == 1
    assert report["urg_blind"]["scans"] == 0


def test_an_episode_is_logged_once_counted_shown_and_ends_when_the_sensor_sees(
    vrun, caplog: pytest.LogCaptureFixture
) -> None:
    """Simulated URG → LRFCapture_URG → Urg_to_Obstacles (with the LRF service), virtual clock: covered for
    1 s, nothing is published, one warning and one `blind` event; uncovered, obstacles again, one `sighted`."""
    from rtcpy import PeriodicExecutionContext, connect, connect_service
    from rtcpy_components.hokuyo.simulated import SimulatedURG
    from rtcpy_components.hokuyo.transport import register_memory_device, unregister_memory_device
    from rtcpy_components.lrf_capture_urg import LRFCapture_URG
    from rtcpy_components.urg_to_obstacles import Urg_to_Obstacles

    from .test_lrf_capture_urg import Sink, until

    class ObstacleSink(Sink):
        inp = InPort(RTC.TimedObstacles)

    async def main() -> None:
        sim = SimulatedURG(ranges=lambda t: np.full(1081, 1500, dtype=np.int64))  # a wall all round at 1.5 m
        register_memory_device("mem:blind", sim.memory_stream)
        lrf, u2o, sink = LRFCapture_URG("LRFCapture_URG0"), Urg_to_Obstacles("Urg_to_Obstacles0"), ObstacleSink()
        lrf.configuration.set_override("device_port", "mem:blind")
        ec = PeriodicExecutionContext("main", 40)
        for c in (lrf, u2o, sink):
            ec.add_component(c)
            await c._initialize()
        connect(lrf.RangeData, u2o.urg)
        connect(u2o.obstacle, sink.inp)
        connect_service(lrf.LRF, u2o.LRF)
        await ec.startup()
        for c in (lrf, u2o, sink):
            await ec.activate_component(c)
        await ec.start()
        try:
            await until(lambda: u2o.obstacle_count > 0, "obstacles")
            sim.inject("cover", 1.0)
            await until(lambda: u2o.blind, "blind")
            sink.inp.read_newest()
            await asyncio.sleep(0.8)
            assert sink.inp.read_newest() is None  # nothing published while blind
            assert u2o.status_text().startswith("BLIND 100%") and u2o.extra_status()["blind"] is True
            await until(lambda: not u2o.blind, "sees again")
            await until(lambda: sink.inp.read_newest() is not None, "obstacles again")
            status = u2o.extra_status()
            assert status["blind_episodes"] == 1 and 30 <= status["blind_scans"] <= 45  # 1 s at 40 scans/s
            assert u2o.report(Path("."))["urg_blind"]["episodes"][0][1] is not None
        finally:
            await ec.stop()
            await lrf._finalize()
            await sim.close()
            unregister_memory_device("mem:blind")

    with caplog.at_level(logging.INFO, logger="rtcpy.Urg_to_Obstacles0"):
        vrun(main())
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "URG blind: 100 % of the 361 steps within ±45° ahead" in warnings[0]
    assert "2: 361" in warnings[0]  # the code and how many steps answered it
    events = [r.getMessage() for r in caplog.records if r.getMessage().startswith("event ")]
    assert [e.split()[1] for e in events] == ["blind", "sighted"]


def test_a_scan_with_no_step_ahead_is_blind() -> None:
    """Issue 9's review: a window turned away from the front gave (0.0, 0), "not blind", and its obstacles
    were published as an open way."""
    ranges = np.full(361, 3000, dtype=np.int64)  # ±45° of the sensor, which faces backwards
    assert blind_share(ranges, sector_deg=45.0, **{**UTM, "urg_anglefront": 180, "urg_pos_theta": 3.14}) == (1.0, 0)


def test_a_covered_wedge_straight_ahead_is_blind_and_an_episode_ends_below_half_the_bounds() -> None:
    """Issue 9's reviewer: a 22° cover centred ahead gave a share of 0.244, under 0.25, and was published as
    open (a 0.5 m box at 1.5 m spans 19°). And one sighted scan ended an episode: a share hovering at the bound
    published every other scan, so obstacle_timeout never fired."""
    from rtcpy_components.urg_to_obstacles import longest_failed_run

    ranges = np.full(1081, 3000, dtype=np.int64)
    ranges[540 - 44 : 540 + 44] = 2  # 88 steps of 0.25°: 22° ahead, "too near" (covered)
    share, _ = blind_share(ranges, sector_deg=45.0, **UTM)
    assert share < 0.25 and longest_failed_run(ranges, sector_deg=45.0, **UTM) == 22.0
    real = np.array([7 if i % 40 == 0 else 3000 for i in range(1081)], dtype=np.int64)  # isolated codes
    assert longest_failed_run(real, sector_deg=45.0, **UTM) == 0.25


def test_an_episode_ends_only_below_half_the_bounds(vrun) -> None:
    """Hysteresis: a share hovering at blind_fraction kept the scan published every other time."""
    from rtcpy_components.urg_to_obstacles import ScanGeometry, Urg_to_Obstacles

    async def main() -> list[bool]:
        u = Urg_to_Obstacles("U0")
        u.activated_at = u.now()
        geometry = ScanGeometry(0.25, 540, 0)
        seen = []
        for share in (0.30, 0.20, 0.30, 0.20, 0.10, 0.20):  # of the ±45° sector (361 steps)
            ranges = np.full(1081, 3000, dtype=np.int64)
            failed = int(share * 361)
            ranges[540 - 180 : 540 - 180 + failed * 2 : 2] = 7  # spread out: no wedge
            seen.append(u._judge_blind(ranges, geometry))
        return seen

    assert vrun(main()) == [True, True, True, True, False, False]


@pytest.mark.parametrize(("dmin", "value"), [(23, 21), (100, 60)])
def test_values_below_the_devices_dmin_are_error_codes_not_obstacles(vrun, dmin: int, value: int) -> None:
    """S4 item 3: the error-code bound was fixed at 20 mm, while a UTM-30LX's DMIN is 23 mm and other models'
    up to 100 mm: a covered sensor answering `value` (< DMIN, ≥ 20) was taken for obstacles at 2-6 cm all round
    and was never blind. Simulated URG (real SCIP bytes, its PP saying DMIN) → LRFCapture_URG → Urg_to_Obstacles
    with the LRF service: the bound is the device's DMIN, so the scan is blind and no obstacle is published."""
    import dataclasses

    from rtcpy import PeriodicExecutionContext, connect, connect_service
    from rtcpy_components.hokuyo.simulated import UTM_30LX, SimulatedURG
    from rtcpy_components.hokuyo.transport import register_memory_device, unregister_memory_device
    from rtcpy_components.lrf_capture_urg import LRFCapture_URG
    from rtcpy_components.urg_to_obstacles import Urg_to_Obstacles

    from .test_lrf_capture_urg import until

    async def main() -> tuple[int, int, dict]:
        model = dataclasses.replace(UTM_30LX, params=dataclasses.replace(UTM_30LX.params, dmin=dmin))
        ranges = np.full(1081, value, dtype=np.int64)
        ranges[:100] = 1500  # behind, a wall: the sensor still measures there
        sim = SimulatedURG(model, lambda t: ranges)
        register_memory_device("mem:dmin", sim.memory_stream)
        lrf, u2o = LRFCapture_URG("LRFCapture_URG0"), Urg_to_Obstacles("Urg_to_Obstacles0")
        lrf.configuration.set_override("device_port", "mem:dmin")
        ec = PeriodicExecutionContext("main", 40)
        for c in (lrf, u2o):
            ec.add_component(c)
            await c._initialize()
        connect(lrf.RangeData, u2o.urg)
        connect_service(lrf.LRF, u2o.LRF)
        await ec.startup()
        for c in (lrf, u2o):
            await ec.activate_component(c)
        await ec.start()
        try:
            await until(lambda: lrf.counters.published >= 5, "scans")
            await asyncio.sleep(0.2)
            return u2o.blind_scans, u2o.obstacle_count, u2o.extra_status()
        finally:
            await ec.stop()
            await lrf._finalize()
            await sim.close()
            unregister_memory_device("mem:dmin")

    blind, obstacles, status = vrun(main())
    assert blind >= 5 and obstacles == 0 and status["error_codes_below_mm"] == dmin


def test_the_error_code_bound_is_urg_dmin_without_the_service(vrun) -> None:
    """Without the LRF service the bound is urg_dmin (default 20 mm: the seed's); a bad value is refused by the
    generic parameter tests (tests/test_component_params.py), the old one kept."""
    from rtcpy_components.urg_to_obstacles import Urg_to_Obstacles, scan_points

    async def main() -> tuple[int, int]:
        u = Urg_to_Obstacles("U")
        before = u.min_valid_mm()
        await u.set_config("urg_dmin", "23")
        return before, u.min_valid_mm()

    assert vrun(main()) == (MIN_VALID_MM, 23) and MIN_VALID_MM == 20
    scan = np.array([21, 22, 23, 1500])
    geometry = {**UTM, "urg_pos_x": 0.0, "urg_pos_y": 0.0, "max_dist": 3.0}
    assert len(scan_points(scan, **geometry)) == 4  # the seed's 20 mm
    assert len(scan_points(scan, **geometry, min_valid_mm=23)) == 2
    assert blind_share(scan, sector_deg=180, **UTM, min_valid_mm=23)[0] == 0.5
