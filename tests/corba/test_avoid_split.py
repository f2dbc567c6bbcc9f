"""systems/avoid_split/: the avoid demo as two ``rtcpy run`` processes joined through the naming service, on the
real clock (CORBA peers live in real time). The world is short but needs an avoidance (a box that stays on the
path, tests/worlds/box_ahead.yaml, with ObstacleMonitor's waittime at 1 s: about 10 s to the goal), so the
obstacles, the state and both reactions' commands all cross between the processes. Once on loopback, once
across two network namespaces joined by a veth pair (two "hosts" on a private test subnet that the test
creates and removes; root only). The two runs are real time and mostly wait, so they run at the same time (a
module fixture starts both; each test judges its own): the module takes one run's time, not two."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import uuid
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pytest

from .. import zygote
from ..conftest import free_port, require_corba
from .conftest import ROOT

SPLIT = ROOT / "systems" / "avoid_split"
WORLD = ROOT / "tests" / "worlds" / "box_ahead.yaml"
WAITTIME = 1.0  # [s] ObstacleMonitor0 waits this long before AVOID (the system file's 5 s would add 4 s a run)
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
    that it writes its report. Asserts the goal, no collision, and the avoidance: the sensor side's robot stopped
    for the box and the control side's monitor went through AVOID."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    netns = bool(prefix[0] or prefix[1])  # a forked child would live in the zygote's namespace: those start cold
    common = zygote.cold("run", "--headless") if netns else zygote.command("run", "--headless")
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
            f"Simulator0.urg_device={tmp_path / 'urg'}",
            "--set",
            f"LRFCapture_URG0.device_port={tmp_path / 'urg'}",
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
                "--set",
                f"ObstacleMonitor0.waittime={WAITTIME}",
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
    stops = [why for _, why in sensor_report["stops"]]
    assert stops and set(stops) == {"box ahead"}, log
    assert "AVOID" in [state for _, state in control_report["states"]], log
    assert control_proc.stderr.count("CORBA: connected ") == 5, log  # the five cross-process connections


def _loopback(tmp_path: Path) -> None:
    from rtcpy.corba.nameserver import NameServer

    port = free_port()
    with NameServer(port):
        sensor, control = split_files(tmp_path, f"127.0.0.1:{port}", "127.0.0.1", "127.0.0.1")
        run_split(tmp_path, sensor, control)


# --- two "hosts": network namespaces joined by a veth pair ----------------------------------------------------

SUBNET = "10.231.57"  # a private /24 for this test only, inside the namespaces


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=30)


def _can_make_hosts() -> bool:
    return os.geteuid() == 0 and shutil.which("ip") is not None


@contextlib.contextmanager
def two_hosts() -> Iterator[tuple[str, str]]:
    """Namespaces A (10.231.57.1) and B (.2) joined by a veth pair; removed at the end (with the pair)."""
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


def _namespaces(tmp_path: Path) -> None:
    with two_hosts() as (a, b):
        ns_addr = f"{SUBNET}.1"
        names = subprocess.Popen(
            ["ip", "netns", "exec", a, sys.executable, "-m", "rtcpy", "nameserver", "--address", ns_addr, "--port",
             "2809"],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )  # fmt: skip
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


RUNS: dict[str, Callable[[Path], None]] = {
    "test_avoid_split_over_two_processes_reaches_the_goal": _loopback,
    "test_avoid_split_over_two_network_namespaces": _namespaces,
}


@pytest.fixture(scope="module")
def runs(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Future[None]]]:
    """The runs of the tests selected in this session, all started at once (each in a thread; its exception,
    an assertion of `run_split` included, comes out of its test's `result()`)."""
    require_corba()
    chosen = [n for n in RUNS if any(item.name == n for item in request.session.items)]
    if not _can_make_hosts() and "test_avoid_split_over_two_network_namespaces" in chosen:
        chosen.remove("test_avoid_split_over_two_network_namespaces")
    with ThreadPoolExecutor(max(1, len(chosen))) as pool:
        yield {n: pool.submit(RUNS[n], tmp_path_factory.mktemp(n[-20:])) for n in chosen}


def test_avoid_split_over_two_processes_reaches_the_goal(runs: dict[str, Future[None]]) -> None:
    runs["test_avoid_split_over_two_processes_reaches_the_goal"].result(timeout=RUN_TIMEOUT + 60)


def test_avoid_split_over_two_network_namespaces(runs: dict[str, Future[None]]) -> None:
    name = "test_avoid_split_over_two_network_namespaces"
    if name not in runs:
        pytest.skip("network namespaces need root and iproute2")
    runs[name].result(timeout=RUN_TIMEOUT + 60)
