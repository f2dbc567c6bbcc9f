"""`rtcpy play`: a recording of the avoid run feeds the system in place of the sensor, on the virtual clock."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from rtcpy._jsonable import jsonable
from rtcpy.record import schema
from rtcpy.record.info import info, read_messages
from rtcpy_idl import IIS, RTC

from . import zygote

ROOT = Path(__file__).resolve().parents[1]
AVOID = ROOT / "systems" / "avoid.yaml"
PIPELINE = ROOT / "systems" / "examples" / "pipeline.yaml"
INPUTS = ["LRFCapture_URG0.RangeData", "PathFollower0.vel"]  # every input of Urg_to_Obstacles0, ObstacleMonitor0


def rtcpy(*args: str, tmp: Path, cold: bool = False) -> subprocess.CompletedProcess[str]:
    """`rtcpy ARGS`, forked from the zygote unless `cold` (a fresh interpreter: its own hash seed)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RTCPY_CONTROL_DIR": str(tmp)}
    argv = zygote.cold(*args) if cold else zygote.command(*args)
    r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return r


def data(path: Path, topic: str) -> list[tuple[int, bytes]]:
    """(publish time = the datum's tm [ns], CDR message) of every datum of `topic`."""
    return [(m.publish_time, bytes(m.data)) for _, _, m in read_messages(path, [topic])]


def timed(path: Path, topic: str) -> list[tuple[int, int, bytes]]:
    """(log time [ns], publish time [ns], CDR message) of every datum of `topic`."""
    return [(m.log_time, m.publish_time, bytes(m.data)) for _, _, m in read_messages(path, [topic])]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The avoid run recorded (with its live report), replayed from it, and replayed from the replay."""
    tmp = tmp_path_factory.mktemp("play")
    rec, a, b = tmp / "avoid.mcap", tmp / "replay_a.mcap", tmp / "replay_b.mcap"
    rtcpy(
        "run",
        str(AVOID),
        "--clock",
        "virtual",
        "--duration",
        "8",
        "--headless",
        "--record",
        str(rec),
        "--foxglove-channels",
        "--report",
        str(tmp / "live"),
        tmp=tmp,
    )
    for src, dst in ((rec, a), (a, b)):
        r = rtcpy(
            "play",
            str(src),
            "--into",
            str(AVOID),
            "--ports",
            *INPUTS,
            "--clock",
            "virtual",
            "--record",
            str(dst),
            tmp=tmp,
            cold=dst == b,  # the replay of the replay in another interpreter (RT8: forks of one zygote share its
            # string-hash seed, and an order that varies between processes would not show between them)
        )
        assert "end of the recording" in r.stderr
    return {"recorded": rec, "a": a, "b": b, "live_report": tmp / "live" / "report.json"}


def test_replayed_scans_give_the_recorded_obstacles_and_states_datum_by_datum(runs: dict[str, Path]) -> None:
    """No sensor: LRFCapture_URG0 is replaced by the recording; Urg_to_Obstacles0 computes the same circles and
    ObstacleMonitor0 the same states, with the same time stamps and log times, for every datum.

    The monitor rewrites an unchanged state once a second: that datum matched only because the virtual clock
    jumps to each timer's own deadline (before, it added timeouts and read 1.999999999 s for 2.0 s, and the
    rewrite fell one cycle apart from the recording's)."""
    for topic, least in (("Urg_to_Obstacles0.obstacle", 300), ("ObstacleMonitor0.state", 8)):
        recorded = timed(runs["recorded"], topic)
        replayed = timed(runs["a"], topic)
        assert len(recorded) > least, topic
        assert len(replayed) == len(recorded), topic
        assert replayed == recorded, topic
    assert data(runs["a"], "LRFCapture_URG0.RangeData") == data(runs["recorded"], "LRFCapture_URG0.RangeData")


def test_the_monitor_takes_the_recorded_decisions(runs: dict[str, Path]) -> None:
    """ObstacleMonitor0's state changes (state id and the time stamp it carries) are the recorded ones, and the
    run has decisions to compare (STOP, WAITING, RUNNING at least)."""

    def changes(path: Path) -> list[tuple[int, int]]:
        out: list[tuple[int, int]] = []
        for t, msg in data(path, "ObstacleMonitor0.state"):
            state = schema.decode(IIS.TimedState, msg).id
            if not out or out[-1][1] != state:
                out.append((t, state))
        return out

    recorded = changes(runs["recorded"])
    assert len(recorded) >= 3
    assert changes(runs["a"]) == recorded


def test_replay_is_deterministic_datum_by_datum(runs: dict[str, Path]) -> None:
    """Replaying the replay: every port of the system is identical."""
    for topic in (
        "Urg_to_Obstacles0.obstacle",
        "ObstacleMonitor0.state",
        "Simulator0.pose",
        "CollisionDetection0.out_vel",
    ):
        assert timed(runs["b"], topic) == timed(runs["a"], topic), topic


def test_the_replaced_instance_is_not_active_and_the_stand_in_is(runs: dict[str, Path], tmp_path: Path) -> None:
    d = info(runs["a"])
    changes = [c for c in d["channels"] if c["topic"] == "/rtcpy/changes"]
    assert changes and changes[0]["count"] > 0
    states: dict[str, list[str]] = {}  # every state each instance was seen in (the run ends deactivated)
    for _, _, m in read_messages(runs["a"], ["/rtcpy/changes"]):
        c = json.loads(m.data)
        if c["kind"] == "state":
            states.setdefault(c["instance"], []).append(c["value"])
    assert "ACTIVE" in states["LRFCapture_URG0_replay"] and "ACTIVE" in states["PathFollower0_replay"]
    assert states["LRFCapture_URG0_replay"][-1] == "INACTIVE"  # the recording closed after the deactivation
    assert "ACTIVE" not in states.get("LRFCapture_URG0", [])


def test_play_refuses_what_cannot_feed_the_system(runs: dict[str, Path], tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RTCPY_CONTROL_DIR": str(tmp_path)}
    base = [sys.executable, "-m", "rtcpy", "play", str(runs["recorded"]), "--clock", "virtual"]
    r = subprocess.run([*base, "--into", str(PIPELINE)], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "nothing of" in r.stderr
    r = subprocess.run(
        [*base, "--into", str(AVOID), "--ports", "Nobody0.out"], env=env, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and "has no channel Nobody0.out" in r.stderr


def test_foxglove_channels_say_what_the_ports_said(runs: dict[str, Path]) -> None:
    """LaserScan = RangeData in m at the LRF service's angles; /tf = the simulator's pose; one Log line per
    state change; a SceneUpdate cylinder per obstacle circle."""
    rec = runs["recorded"]
    scans = {t: schema.decode(RTC.TimedLongSeq, m) for t, m in data(rec, "LRFCapture_URG0.RangeData")}
    laser = [json.loads(m) for _, m in data(rec, "/foxglove/scan/LRFCapture_URG0.RangeData")]
    assert len(laser) >= len(scans) - 5  # the first scans may come before the LRF service answers
    for msg in laser[::50]:
        t = msg["timestamp"]["sec"] * 1_000_000_000 + msg["timestamp"]["nsec"]
        mm = scans[t].data
        assert msg["ranges"] == [x / 1000 if x >= 20 else None for x in mm.tolist()]
        assert msg["end_angle"] - msg["start_angle"] == pytest.approx(math.radians(0.25) * (len(mm) - 1))
    poses = [schema.decode(IIS.TimedPose2D, m).data for _, m in data(rec, "Simulator0.pose")]
    tf = [json.loads(m) for _, m in data(rec, "/tf")]
    assert len(tf) == len(poses)
    for p, f in zip(poses[::40], tf[::40], strict=True):
        assert (f["translation"]["x"], f["translation"]["y"]) == (p.position.x, p.position.y)
        assert 2 * math.atan2(f["rotation"]["z"], f["rotation"]["w"]) == pytest.approx(p.heading)
    states = [schema.decode(IIS.TimedState, m).id for _, m in data(rec, "ObstacleMonitor0.state")]
    changes = [s for i, s in enumerate(states) if i == 0 or states[i - 1] != s]
    logs = [json.loads(m)["message"] for _, m in data(rec, "/foxglove/log")]
    assert logs == [
        f"ObstacleMonitor0.state: {IIS.State(s).name}" + ("" if s not in (2, 3) else " (isStop)") for s in changes
    ]
    obstacles = [schema.decode(RTC.TimedObstacles, m) for _, m in data(rec, "Urg_to_Obstacles0.obstacle")]
    scenes = [json.loads(m) for _, m in data(rec, "/foxglove/obstacles/Urg_to_Obstacles0.obstacle")]
    assert [len(s["entities"][0]["cylinders"]) for s in scenes] == [len(o.obstacles) for o in obstacles]


def test_the_report_of_a_recording_says_what_the_live_report_said(runs: dict[str, Path], tmp_path: Path) -> None:
    """`rtcpy report run.mcap -o DIR`: the keys a recording can answer, equal to the live run's report."""
    live = json.loads(runs["live_report"].read_text())
    r = rtcpy("report", str(runs["recorded"]), "-o", str(tmp_path / "rec"), tmp=tmp_path)
    assert "report.json" in r.stdout
    rec = json.loads((tmp_path / "rec" / "report.json").read_text())
    assert rec["system"] == live["system"]
    assert rec["sim_time_s"] == pytest.approx(live["sim_time_s"], abs=0.05)
    assert [[round(t, 3), s] for t, s in rec["states"]] == live["states"]
    assert len(live["states"]) >= 3
    assert set(rec["components"]) == set(live["components"])
    assert rec["from_recording"]["clock"] == "virtual" and not rec["from_recording"]["truncated"]
    # counts, rates and last values are those of the file, channel by channel
    for topic in ("Urg_to_Obstacles0.obstacle", "ObstacleMonitor0.state", "Simulator0.pose"):
        msgs = data(runs["recorded"], topic)
        port = rec["ports"][topic]
        assert port["count"] == len(msgs)
        assert port["rate_hz"] == pytest.approx(len(msgs) / rec["sim_time_s"])
        cls = {"Urg_to_Obstacles0.obstacle": RTC.TimedObstacles, "ObstacleMonitor0.state": IIS.TimedState}.get(
            topic, IIS.TimedPose2D
        )
        assert port["last"] == json.loads(json.dumps(jsonable(schema.decode(cls, msgs[-1][1]))))
    assert rec["recording"]["dropped"] == 0
    changes = [c for c in rec["changes"] if c["kind"] == "state"]
    assert {c["instance"] for c in changes} == set(live["components"])


def test_the_report_of_a_truncated_recording(runs: dict[str, Path], tmp_path: Path) -> None:
    """A file cut short (a killed recorder) gives the report of what it holds, and says it is truncated."""
    whole = runs["recorded"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[: len(whole) // 2])
    rtcpy("report", str(cut), "-o", str(tmp_path / "rep"), tmp=tmp_path)
    rec = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert rec["from_recording"]["truncated"]
    full = len(data(runs["recorded"], "Simulator0.pose"))
    assert 0 < rec["ports"]["Simulator0.pose"]["count"] < full
    assert rec["ports"]["Simulator0.pose"]["count"] == len(data(cut, "Simulator0.pose"))


def test_report_refuses_a_missing_file(tmp_path: Path) -> None:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RTCPY_CONTROL_DIR": str(tmp_path)}
    r = subprocess.run(
        zygote.command("report", str(tmp_path / "none.mcap"), "-o", str(tmp_path / "o")),
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "none.mcap" in r.stderr
