"""The README walkthrough: while `rtcpy run systems/avoid.yaml` runs in real time over a real pty, switch the
LRF's configuration set and the avoidance style with the control verbs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from .conftest import ROOT


def rtcpy(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rtcpy", *args], capture_output=True, text=True, env=env, timeout=30)


def test_runtime_switching_over_a_real_pty(tmp_path) -> None:
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    link = tmp_path / "urg0"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "rtcpy",
            "run",
            str(ROOT / "systems" / "avoid.yaml"),
            "--headless",
            "--set",
            f"Simulator0.urg_device={link}",
            "--set",
            f"LRFCapture_URG0.device_port={link}",
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        sock = tmp_path / "ctl" / "avoid.sock"
        deadline = time.monotonic() + 30
        while not sock.exists():
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.stderr else ""
            time.sleep(0.1)
        for _ in range(100):  # the socket opens before activation: wait for the sensor's first PP
            points = rtcpy("call", "LRFCapture_URG0.LRF", "getTotalScanPoints", env=env).stdout.strip()
            if points:
                break
            time.sleep(0.1)
        assert link.is_symlink()
        assert points == "1081"
        assert "active set mode1" in rtcpy("conf", "LRFCapture_URG0", "act", "mode1", env=env).stdout
        for _ in range(50):  # the sensor is re-programmed within a scan or two; poll, timing is not the point
            points = rtcpy("call", "LRFCapture_URG0.LRF", "getTotalScanPoints", env=env).stdout.strip()
            if points == "721":
                break
            time.sleep(0.1)
        assert points == "721"
        assert float(rtcpy("call", "LRFCapture_URG0.LRF", "getOffsetFOV", env=env).stdout) == 0.0
        scan = json.loads(rtcpy("print", "LRFCapture_URG0.RangeData", "-n", "1", "--json", env=env).stdout)
        assert len(scan["data"]) == 721
        assert "speed_weight = 0.9" in rtcpy("conf", "ObstacleAvoidance0", "set", "speed_weight", "0.9", env=env).stdout
        ls = {r["instance"]: r["state"] for r in json.loads(rtcpy("ls", "--json", env=env).stdout)}
        assert set(ls.values()) == {"ACTIVE"}, ls
        cat = json.loads(rtcpy("cat", "LRFCapture_URG0", "--json", env=env).stdout)
        assert cat["extra"]["scans"] > 10 and cat["extra"]["checksum_errors"] == 0
        obstacles = json.loads(rtcpy("print", "Urg_to_Obstacles0.obstacle", "-n", "1", "--json", env=env).stdout)
        assert obstacles["obstacles"], "the walls are still seen after the switch"
    finally:
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    assert not link.exists()
