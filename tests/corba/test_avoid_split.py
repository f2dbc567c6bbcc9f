"""systems/avoid_split/: the avoid demo as two ``rtcpy run`` processes joined through the naming service, on the
real clock (CORBA peers live in real time: about 21 s to the goal of the open-field world). Once on loopback,
once across two network namespaces joined by a veth pair (two "hosts" on a private test subnet that the test
creates and removes; root only)."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ..conftest import free_port, require_corba
from .conftest import ROOT

SPLIT = ROOT / "systems" / "avoid_split"
WORLD = ROOT / "tests" / "worlds" / "open_field.yaml"
RUN_TIMEOUT = 180.0  # [s] the control side's whole run (its --duration is 90 s of real time)


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def split_files(tmp_path: Path, nameserver: str, sensor_at: str, control_at: str) -> tuple[Path, Path]:
    """Copies of the two files with the name server and each side's endpoint replaced, paths made absolute."""
    out = []
    for side, at in (("sensor", sensor_at), ("control", control_at)):
        text = (SPLIT / f"{side}.yaml").read_text()
        text = text.replace(
            "nameservers: ['127.0.0.1:2809'], endpoint: 127.0.0.1", f"nameservers: ['{nameserver}'], endpoint: {at}"
        )
        text = text.replace("../../configs", str(ROOT / "configs"))
        assert nameserver in text
        f = tmp_path / f"{side}.yaml"
        f.write_text(text)
        out.append(f)
    return out[0], out[1]


def run_split(tmp_path: Path, sensor: Path, control: Path, prefix: tuple[list[str], list[str]] = ([], [])) -> None:
    """Sensor side in the background, control side until the goal; then the sensor side stopped (SIGTERM) so
    that it writes its report. Asserts the goal and no collision."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    common = [sys.executable, "-m", "rtcpy", "run", "--headless"]
    sensor_proc = subprocess.Popen(
        [
            *prefix[0],
            *common,
            str(sensor),
            "--report",
            str(tmp_path / "rs"),
            "--set",
            f"Simulator0.world={WORLD}",
            "--set",
            f"Simulator0.urg_device=mem:{tmp_path.name}",
            "--set",
            f"LRFCapture_URG0.device_port=mem:{tmp_path.name}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    try:
        control_proc = subprocess.run(
            [
                *prefix[1],
                *common,
                str(control),
                "--until",
                "goal",
                "--duration",
                "90",
                "--report",
                str(tmp_path / "rc"),
                "--set",
                f"PathFollower0.world={WORLD}",
            ],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=RUN_TIMEOUT,
        )
    finally:
        sensor_proc.terminate()
        try:
            _, sensor_err = sensor_proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            sensor_proc.kill()
            _, sensor_err = sensor_proc.communicate()
    log = f"control:\n{control_proc.stderr[-3000:]}\nsensor:\n{sensor_err[-3000:]}"
    assert control_proc.returncode == 0, log
    control_report = json.loads((tmp_path / "rc" / "report.json").read_text())
    sensor_report = json.loads((tmp_path / "rs" / "report.json").read_text())
    assert control_report["stopped_by"] == "PathFollower0: goal" and control_report["reached_goal"], log
    assert sensor_report["collisions"] == 0, log
    assert control_proc.stderr.count("CORBA: connected ") == 5, log  # the five cross-process connections


def test_avoid_split_over_two_processes_reaches_the_goal(tmp_path: Path) -> None:
    from rtcpy.corba.nameserver import NameServer

    port = free_port()
    with NameServer(port):
        sensor, control = split_files(tmp_path, f"127.0.0.1:{port}", "127.0.0.1", "127.0.0.1")
        run_split(tmp_path, sensor, control)


# --- two "hosts": network namespaces joined by a veth pair ----------------------------------------------------

SUBNET = "10.231.57"  # a private /24 for this test only, inside the namespaces


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=30)


@pytest.fixture
def two_hosts() -> Iterator[tuple[str, str]]:
    """Namespaces A (10.231.57.1) and B (.2) joined by a veth pair; removed at the end (with the pair)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2")
    tag = uuid.uuid4().hex[:6]
    a, b = f"rtcpyA{tag}", f"rtcpyB{tag}"
    made: list[str] = []
    try:
        for ns in (a, b):
            _ip("netns", "add", ns)
            made.append(ns)
        _ip("link", "add", f"va{tag}", "netns", a, "type", "veth", "peer", "name", f"vb{tag}", "netns", b)
        for ns, dev, addr in ((a, f"va{tag}", "1"), (b, f"vb{tag}", "2")):
            _ip("-n", ns, "addr", "add", f"{SUBNET}.{addr}/24", "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
        yield a, b
    finally:
        for ns in made:  # deleting a namespace deletes its end of the pair, and so the pair
            with contextlib.suppress(subprocess.CalledProcessError):
                _ip("netns", "delete", ns)


def test_avoid_split_over_two_network_namespaces(tmp_path: Path, two_hosts: Any) -> None:
    a, b = two_hosts
    ns_addr = f"{SUBNET}.1"
    names = subprocess.Popen(
        ["ip", "netns", "exec", a, sys.executable, "-m", "rtcpy", "nameserver", "--address", ns_addr, "--port", "2809"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    try:
        assert names.stdout is not None
        first = names.stdout.readline()
        assert "omniNames answers at" in first, first + (names.stderr.read() if names.poll() is not None else "")
        sensor, control = split_files(tmp_path, f"{ns_addr}:2809", f"{SUBNET}.1", f"{SUBNET}.2")
        run_split(tmp_path, sensor, control, (["ip", "netns", "exec", a], ["ip", "netns", "exec", b]))
    finally:
        names.terminate()
        try:
            names.wait(20)
        except subprocess.TimeoutExpired:
            names.kill()
            names.wait()
