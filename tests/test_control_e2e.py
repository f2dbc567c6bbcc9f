"""The control verbs against a real `rtcpy run` process of the example system."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rtcpy import DataFlowComponent

from .conftest import ROOT

EXAMPLE = ROOT / "systems" / "examples" / "pipeline.yaml"


def rtcpy(*args: str, env: dict[str, str], check: bool = True) -> subprocess.CompletedProcess[str]:
    r = subprocess.run([sys.executable, "-m", "rtcpy", *args], capture_output=True, text=True, env=env, timeout=30)
    if check and r.returncode != 0:
        raise AssertionError(f"rtcpy {' '.join(args)} failed ({r.returncode}): {r.stderr}")
    return r


@pytest.fixture
def running_system(tmp_path: Path):
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "rtcpy", "run", str(EXAMPLE), "--headless"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sock = tmp_path / "ctl" / "pipeline.sock"
    deadline = time.monotonic() + 20
    while not sock.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise AssertionError(f"rtcpy run did not start: {proc.communicate()[1]}")
        time.sleep(0.05)
    for _ in range(100):  # the socket opens before activation: wait until every instance is ACTIVE
        r = rtcpy("ls", "--json", env=env, check=False)
        if r.returncode == 0 and all(row["state"] == "ACTIVE" for row in json.loads(r.stdout)):
            break
        time.sleep(0.1)
    time.sleep(0.3)  # a few cycles, so the counters have something to show
    yield env, sock, proc
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_control_verbs(running_system) -> None:
    env, sock, proc = running_system
    assert stat.S_IMODE(sock.stat().st_mode) == 0o600
    assert stat.S_IMODE(sock.parent.stat().st_mode) == 0o700

    ls = json.loads(rtcpy("ls", "--json", env=env).stdout)
    assert {r["instance"]: r["state"] for r in ls} == {
        "Source0": "ACTIVE",
        "Scaler0": "ACTIVE",
        "Recorder0": "ACTIVE",
    }

    cat = rtcpy("cat", "Recorder0", env=env).stdout
    assert "Scaler0.out → Recorder0.inp" in cat and "written=" in cat and "jitter" in cat

    out = rtcpy("conf", "Scaler0", "act", "double", env=env).stdout
    assert "active set double" in out and "gain = 4.0" in out
    bad = rtcpy("conf", "Scaler0", "set", "gain", "99", env=env, check=False)
    assert bad.returncode == 1 and "outside -10<=x<=10" in bad.stderr
    assert "gain = 4.0" in rtcpy("conf", "Scaler0", env=env).stdout  # old value kept

    printed = rtcpy("print", "Scaler0.out", "-n", "3", "--json", env=env).stdout.splitlines()
    values = [json.loads(line) for line in printed]
    assert len(values) == 3 and values[1]["data"] - values[0]["data"] == pytest.approx(4.0)

    assert "INACTIVE" in rtcpy("deact", "Source0", env=env).stdout
    assert rtcpy("act", "Recorder0", env=env, check=False).returncode == 1  # already ACTIVE
    assert "ACTIVE" in rtcpy("act", "Source0", env=env).stdout

    assert "disconnected" in rtcpy("dis", "Scaler0.out", "Recorder0.inp", env=env).stdout
    assert "connected" in rtcpy("con", "Scaler0.out", "Recorder0.inp", "--property", "buffer_length=2", env=env).stdout
    cat = json.loads(rtcpy("cat", "Recorder0", "--json", env=env).stdout)
    props = cat["ports"][0]["connectors"][0]["properties"]
    assert props["dataport.buffer.length"] == 2

    for args, message in [
        (("cat", "Nobody0"), "no instance 'Nobody0'"),
        (("print", "Scaler0.nope"), "no port 'nope'"),
        (("conf", "Scaler0", "act", "missing"), "no configuration set 'missing'"),
        (("call", "Scaler0.inp", "x"), "not a provided service port"),
        (("ls", "--system", "other"), "no running system 'other'"),
    ]:
        r = rtcpy(*args, env=env, check=False)
        assert r.returncode == 1 and message in r.stderr, (args, r.stderr)

    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    assert not sock.exists()


def test_every_verb_has_help() -> None:
    for verb in (
        "run",
        "check",
        "graph",
        "ls",
        "cat",
        "conf",
        "act",
        "deact",
        "reset",
        "con",
        "dis",
        "print",
        "call",
    ):
        r = subprocess.run([sys.executable, "-m", "rtcpy", verb, "--help"], capture_output=True, text=True)
        assert r.returncode == 0 and "usage: rtcpy" in r.stdout


def test_no_system_running_is_a_clear_error(tmp_path) -> None:
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "none"))
    r = rtcpy("ls", env=env, check=False)
    assert r.returncode == 1 and "no running rtcpy system" in r.stderr


def test_run_duration_exits_zero(tmp_path) -> None:
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    r = rtcpy(
        "run",
        str(EXAMPLE),
        "--clock",
        "virtual",
        "--duration",
        "30",
        "--headless",
        "--report",
        str(tmp_path / "rep"),
        env=env,
    )
    report = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert report["stopped_by"] == "duration" and report["sim_time_s"] == pytest.approx(30, abs=0.1)
    assert report["contexts"]["main"]["cycles"] >= 600
    assert r.returncode == 0


def test_several_systems_need_system_name(running_system, tmp_path) -> None:
    env, _, _ = running_system
    other = tmp_path / "pipeline2.yaml"
    other.write_text(EXAMPLE.read_text().replace("name: pipeline", "name: pipeline2"))
    (tmp_path / "scaler.conf").write_text((EXAMPLE.parent / "scaler.conf").read_text())
    proc = subprocess.Popen(
        [sys.executable, "-m", "rtcpy", "run", str(other), "--headless"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        sock = Path(env["RTCPY_CONTROL_DIR"]) / "pipeline2.sock"
        for _ in range(200):
            if sock.exists():
                break
            time.sleep(0.05)
        r = rtcpy("ls", env=env, check=False)
        assert r.returncode == 1 and "several systems are running" in r.stderr and "--system" in r.stderr
        assert "Source0" in rtcpy("ls", "--system", "pipeline2", env=env).stdout
        assert "Source0" in rtcpy("ls", "--system", "pipeline", env=env).stdout
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)


def test_a_component_that_cannot_initialize_stops_the_run_with_exit_code_1(tmp_path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("name: bad\ncomponents:\n  Bad0: {type: 'tests.test_control_e2e:FailsToInitialize'}\n")
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    r = rtcpy("run", str(f), "--headless", env=env, check=False)
    assert r.returncode == 1 and "could not start" in r.stderr and "no hardware here" in r.stderr
    assert "Traceback (most recent call last)" not in r.stderr.split("could not start")[-1]


class FailsToInitialize(DataFlowComponent):
    def on_initialize(self) -> None:
        raise RuntimeError("no hardware here")
