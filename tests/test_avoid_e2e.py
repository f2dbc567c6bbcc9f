"""The whole obstacle-avoidance system (systems/avoid.yaml) in several worlds, on the virtual clock, judged
from its run report. Each run is `rtcpy run` through its command-line entry (`rtcpy.cli.main`, the code of the
`rtcpy` script) in this process: the tests are about the avoidance, and an interpreter per world cost its start
and imports (numpy, pydantic, matplotlib: about 0.8 s of CPU) six times. The run that must fail
(test_without_the_monitor_the_robot_hits_the_box) stays a real process, so the exit code of the interpreter
itself is judged too; the command line as a process is the subject of tests/test_control_e2e.py."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import os
import subprocess
import sys
from pathlib import Path

from rtcpy.cli import main as rtcpy_main

from .conftest import ROOT

AVOID = ROOT / "systems" / "avoid.yaml"
WORLDS = Path(__file__).parent / "worlds"


def run(
    tmp_path: Path, world: str, system: Path = AVOID, *extra: str, process: bool = False
) -> tuple[int, dict, list[dict]]:
    """`rtcpy run` of `system` in `world` to the goal (at most 120 simulated seconds) with a report; in this
    process, or as a real process when `process`. (exit code, report.json, trajectory.csv rows)."""
    out = tmp_path / "report"
    world_file = WORLDS / f"{world}.yaml"
    args = [
        "run",
        str(system),
        "--clock",
        "virtual",
        "--until",
        "goal",
        "--duration",
        "120",
        "--headless",
        "--report",
        str(out),
        "--set",
        f"Simulator0.world={world_file}",
        "--set",
        f"PathFollower0.world={world_file}",
        "--set",
        f"Simulator0.urg_device=mem:{tmp_path.name}",
        *extra,
    ]
    if system == AVOID:
        args += ["--set", f"LRFCapture_URG0.device_port=mem:{tmp_path.name}"]
    if process:
        env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
        p = subprocess.run([sys.executable, "-m", "rtcpy", *args], capture_output=True, text=True, env=env, timeout=300)
        code, stderr = p.returncode, p.stderr
    else:  # the control directory is the test's own (tests/conftest.py)
        err, root = io.StringIO(), logging.getLogger()
        handlers, level = root.handlers[:], root.level  # `rtcpy run` sets up the root logger for its process
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                code = rtcpy_main(args)
        finally:
            root.handlers[:], root.level = handlers, level
        stderr = err.getvalue()
    assert (out / "report.json").exists(), stderr[-3000:]
    report = json.loads((out / "report.json").read_text())
    with open(out / "trajectory.csv") as f:
        rows = list(csv.DictReader(f))
    assert (out / "trajectory.png").stat().st_size > 10_000
    return code, report, rows


def states(report: dict) -> list[str]:
    return [s for _, s in report["states"]]


def contains_in_order(seq: list[str], wanted: list[str]) -> bool:
    it = iter(seq)
    return all(any(s == w for s in it) for w in wanted)


def test_open_field(tmp_path) -> None:
    code, report, _ = run(tmp_path, "open_field")
    assert code == 0 and report["reached_goal"] and report["collisions"] == 0
    assert set(states(report)) <= {"NO_OBSTACLE", "RUNNING", "WARNING"}


def test_corridor_with_a_box_is_avoided(tmp_path) -> None:
    code, report, _ = run(tmp_path, "corridor_box")
    assert code == 0 and report["reached_goal"] and report["collisions"] == 0
    assert contains_in_order(states(report), ["STOP", "WAITING", "AVOID", "RUNNING"])
    waited = [t for t, s in report["states"] if s in ("STOP", "AVOID")]
    assert waited[1] - waited[0] >= 5.0 - 0.05  # AVOID only after waittime (seed default 5 s)


def test_slalom(tmp_path) -> None:
    code, report, _ = run(tmp_path, "slalom")
    assert code == 0 and report["reached_goal"] and report["collisions"] == 0
    assert report["min_clearance_m"] > 0


def test_crossing_person_waits_then_runs(tmp_path) -> None:
    code, report, _ = run(tmp_path, "crossing_person")
    s = states(report)
    assert code == 0 and report["reached_goal"] and report["collisions"] == 0
    assert contains_in_order(s, ["STOP", "WAITING", "RUNNING"]) and "AVOID" not in s


def test_urg_unplug_stops_the_robot_in_time(tmp_path) -> None:
    code, report, rows = run(tmp_path, "unplug")
    assert code == 0 and report["reached_goal"] and report["collisions"] == 0
    fault = next(e for e in report["events"] if e["event"] == "fault")
    t_fault = fault["t"]
    speed_then = next(float(r["vx"]) for r in rows if float(r["t"]) >= t_fault)
    stopped = next(float(r["t"]) for r in rows if float(r["t"]) >= t_fault and float(r["vx"]) == 0.0)
    # obstacle_timeout 0.5 s, then braking at the drive's 1.0 m/s², plus two cycles of latency
    assert speed_then > 0.3
    assert stopped - t_fault <= 0.5 + speed_then / 1.0 + 2 / 40 + 1e-6
    assert "STOP" in states(report)


BYPASS = """
name: bypass
contexts: {main: {type: periodic, rate: 40}}
components:
  Simulator0: {type: Simulator}
  PathFollower0: {type: PathFollower, config: {cruise_speed: 0.4}}
connections:
  - {from: Simulator0.pose, to: PathFollower0.pose}
  - {from: PathFollower0.vel, to: Simulator0.vel}
"""


def test_without_the_monitor_the_robot_hits_the_box(tmp_path) -> None:
    """The suite can fail: commands straight to the robot collide in the box world (exit code 1)."""
    system = tmp_path / "bypass.yaml"
    system.write_text(BYPASS)
    code, report, _ = run(tmp_path, "corridor_box", system, process=True)
    assert code == 1 and report["collisions"] >= 1 and not report["reached_goal"]
    assert any(e["event"] == "collision" for e in report["events"])
