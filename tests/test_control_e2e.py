"""The control verbs against a real `rtcpy run` process of the example system."""

from __future__ import annotations

import asyncio
import glob
import json
import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rtcpy import DataFlowComponent
from rtcpy._front import client

from . import zygote
from .conftest import ROOT

EXAMPLE = ROOT / "systems" / "examples" / "pipeline.yaml"


def rtcpy(*args: str, env: dict[str, str], check: bool = True) -> subprocess.CompletedProcess[str]:
    r = subprocess.run(zygote.command(*args), capture_output=True, text=True, env=env, timeout=30)  # run: forked
    if check and r.returncode != 0:
        raise AssertionError(f"rtcpy {' '.join(args)} failed ({r.returncode}): {r.stderr}")
    return r


def all_active(sock: Path) -> bool:
    """Whether every instance of the system answering on `sock` is ACTIVE: the request `rtcpy ls` makes, from
    this process (waiting on a start costs no interpreter per poll)."""
    try:
        rows = client.request(sock, {"verb": "ls"})
    except (client.ControlError, OSError):
        return False
    return all(row["state"] == "ACTIVE" for row in rows)


def delivered(sock: Path) -> int:
    """How many data Recorder0 has read from its connector so far (the request `rtcpy cat` makes)."""
    try:
        cat = client.request(sock, {"verb": "cat", "instance": "Recorder0"})
    except (client.ControlError, OSError):
        return 0
    return int(cat["ports"][0]["connectors"][0]["stats"]["read"])


@pytest.fixture
def running_system(tmp_path: Path):
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    proc = subprocess.Popen(
        zygote.command("run", str(EXAMPLE), "--headless"),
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
        if all_active(sock):
            break
        time.sleep(0.1)
    assert poll(lambda: delivered(sock) >= 3), "no data reached Recorder0"  # a few cycles: the counters show something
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

    runtime = sock.parent / "pipeline"  # RTCPY_RUNTIME_DIR of the run: private, and gone when left empty
    assert stat.S_IMODE(runtime.stat().st_mode) == 0o700
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=10) == 0
    assert not sock.exists() and not runtime.exists()


def test_every_verb_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    """`rtcpy VERB --help` of every verb, through the command line's own entry point in this process (the
    subprocess form of the command line is run by the other tests)."""
    from rtcpy.cli import main

    for verb in (
        "run",
        "check",
        "graph",
        "describe",
        "types",
        "rate",
        "exit",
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
        capsys.readouterr()
        with pytest.raises(SystemExit) as done:
            main([verb, "--help"])
        assert done.value.code == 0 and capsys.readouterr().out.startswith(f"usage: rtcpy {verb}"), verb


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
        zygote.command("run", str(other), "--headless"),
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


# -- issue 8 §3, issue 9 §4-§5 against real processes -------------------------------------------------------
def fds(proc: subprocess.Popen[str]) -> int:
    return len(os.listdir(f"/proc/{zygote.pid_of(proc)}/fd"))  # the run itself (tests/zygote.py)


def observers(env: dict[str, str], instance: str, port: str) -> int:
    """The port's observer count, by the request `rtcpy cat` makes, from this process (a poll costs no
    interpreter, so it does not slow down the clients it waits for)."""
    cat = client.request(Path(env["RTCPY_CONTROL_DIR"]) / "pipeline.sock", {"verb": "cat", "instance": instance})
    return next(p["observers"] for p in cat["ports"] if p["name"] == port)


START_WAIT = 20.0  # [s] for client processes to start: a Python interpreter takes seconds on a loaded machine


def poll(condition, seconds: float = START_WAIT) -> bool:
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def test_a_print_client_that_goes_away_frees_its_tap_and_descriptor_at_once(running_system) -> None:
    env, _, proc = running_system
    rtcpy("deact", "Source0", env=env)  # Source0.out never writes again
    before = fds(proc)
    printer = subprocess.Popen(
        [sys.executable, "-m", "rtcpy", "print", "Source0.out"], env=env, stderr=subprocess.PIPE, text=True
    )
    try:
        assert poll(lambda: observers(env, "Source0", "out") == 1)
        assert poll(lambda: fds(proc) == before + 1, 2.0), (fds(proc), before)  # the server closes a request's
        # connection just after its answer: the count settles within moments
        printer.kill()
        printer.wait()
        assert poll(lambda: observers(env, "Source0", "out") == 0, 2.0)
        assert poll(lambda: fds(proc) == before, 2.0), (fds(proc), before)
    finally:
        printer.kill()
        printer.wait()


def test_ctrl_c_with_print_clients_connected_stops_cleanly(running_system) -> None:
    env, _, proc = running_system
    printers = [
        subprocess.Popen(
            [sys.executable, "-m", "rtcpy", "print", "Scaler0.out"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(3)
    ]
    assert poll(lambda: observers(env, "Scaler0", "out") == 3)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=10) == 0
    err = proc.stderr.read() if proc.stderr else ""
    assert "Traceback" not in err and "CancelledError" not in err, err
    for p in printers:
        assert p.wait(timeout=10) == 1
        assert "rtcpy print: system pipeline stopped" in (p.stderr.read() if p.stderr else "")


def test_cat_of_a_port_with_many_connectors(running_system) -> None:
    """Hundreds of connectors make an answer of hundreds of kB: answered whole, shown, no traceback."""
    env, sock, _ = running_system
    for _ in range(250):
        client.request(
            sock,
            {
                "verb": "con",
                "source": "Scaler0.out",
                "target": "Recorder0.inp",
                "properties": {"dataport.allow_dup_connection": "YES"},
            },
        )
    r = rtcpy("cat", "Recorder0", env=env)
    assert r.stdout.count("Scaler0.out → Recorder0.inp") == 251 and not r.stderr
    cat = json.loads(rtcpy("cat", "Recorder0", "--json", env=env).stdout)
    ids = [c["id"] for c in cat["ports"][0]["connectors"]]
    assert len(set(ids)) == 251 and len(json.dumps(cat)) > 64 * 1024
    assert rtcpy("dis", "Scaler0.out", "Recorder0.inp", env=env).stdout.count(",") == 250


def test_print_on_a_port_that_never_writes_says_it_waits_and_gives_up_after_timeout(running_system) -> None:
    env, _, _ = running_system
    rtcpy("deact", "Source0", env=env)
    r = rtcpy("print", "Source0.out", "--timeout", "1.5", env=env, check=False)
    assert r.returncode == 1 and r.stdout == ""
    assert "waiting for data on Source0.out (RTC::TimedDouble): nothing written yet" in r.stderr
    assert "no data on Source0.out within 1.5 s" in r.stderr


def test_connectors_have_ids_and_duplicates_are_refused(running_system) -> None:
    env, _, _ = running_system
    before = json.loads(rtcpy("cat", "Recorder0", "--json", env=env).stdout)
    (original,) = [c["id"] for p in before["ports"] for c in p["connectors"]]
    r = rtcpy("con", "Scaler0.out", "Recorder0.inp", env=env, check=False)
    assert r.returncode == 1 and "PRECONDITION_NOT_MET" in r.stderr and "allow_dup_connection=YES" in r.stderr
    out = rtcpy(
        "con",
        "Scaler0.out",
        "Recorder0.inp",
        "--property",
        "dataport.allow_dup_connection=YES",
        "--id",
        "extra",
        env=env,
    ).stdout
    assert "connected Scaler0.out → Recorder0.inp (connector extra)" in out
    assert "[extra] Scaler0.out → Recorder0.inp" in rtcpy("cat", "Recorder0", env=env).stdout
    assert "disconnected extra (connector extra)" in rtcpy("dis", "extra", env=env).stdout
    after = rtcpy("cat", "Recorder0", env=env).stdout
    assert f"[{original}] Scaler0.out → Recorder0.inp" in after and "[extra]" not in after


def test_conf_values_that_look_like_options_and_describe(running_system) -> None:
    env, _, _ = running_system
    assert "gain = -2.5" in rtcpy("conf", "Scaler0", "set", "gain", "-2.5", env=env).stdout
    bad = rtcpy("conf", "Scaler0", "set", "gain", "-1e9", env=env, check=False)
    assert bad.returncode == 1 and "-1000000000.0 is outside -10<=x<=10" in bad.stderr
    d = rtcpy("conf", "Scaler0", "describe", env=env).stdout
    assert re.search(r"in +inp +RTC::TimedDouble", d) and "gain: double, default 1.0, value -2.5" in d


def test_ls_imports_nothing_heavy_and_survives_a_closed_pipe(running_system) -> None:
    env, _, _ = running_system
    r = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "rtcpy", "ls"], capture_output=True, text=True, env=env
    )
    assert r.returncode == 0 and "Source0" in r.stdout
    imported = {line.split("|")[-1].strip() for line in r.stderr.splitlines() if line.startswith("import time:")}
    assert not {"numpy", "pydantic", "yaml", "rtcpy._core.component"} & imported
    read, write = os.pipe()
    os.close(read)  # `rtcpy ls | head -1` once head has gone
    r = subprocess.run([sys.executable, "-m", "rtcpy", "ls"], stdout=write, stderr=subprocess.PIPE, text=True, env=env)
    os.close(write)
    assert r.returncode == 141 and r.stderr == "", r.stderr


def test_exit_stops_the_system_cleanly(running_system) -> None:
    env, sock, proc = running_system
    assert "pipeline: stopping" in rtcpy("exit", env=env).stdout
    assert proc.wait(timeout=10) == 0
    assert "stopped (rtcpy exit)" in (proc.stderr.read() if proc.stderr else "") and not sock.exists()


SLOW_START = """name: slowstart
contexts:
  main: {type: periodic, rate: 20}
components:
  Slow0: {type: 'tests.test_control_e2e:SlowToActivate'}
  Other0: {type: Recorder}
  Info0: {type: 'tests.test_service:InfoProvider'}
activation_order: [Slow0, Other0, Info0]
"""


class SlowToActivate(DataFlowComponent):
    async def on_activated(self, ec_id: int) -> None:
        await asyncio.sleep(1.5)


def test_a_request_while_the_system_starts_waits_instead_of_ending_the_run(tmp_path) -> None:
    """The socket serves before activation ends: an early `act` used to race the start-up and end the run."""
    f = tmp_path / "slow.yaml"
    f.write_text(SLOW_START)
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "rtcpy", "run", str(f), "--headless"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        sock = tmp_path / "ctl" / "slowstart.sock"
        assert poll(sock.exists, 20)
        early = json.loads(rtcpy("ls", "--json", env=env).stdout)  # answered at once
        assert {r["instance"]: r["state"] for r in early}["Other0"] in ("CREATED", "INACTIVE")
        r = rtcpy("act", "Other0", env=env, check=False)  # waits for the start, then: already ACTIVE
        assert r.returncode == 1 and "Other0 is ACTIVE; activate needs INACTIVE" in r.stderr
        assert proc.poll() is None
        assert {r["state"] for r in json.loads(rtcpy("ls", "--json", env=env).stdout)} == {"ACTIVE"}
        # a service port: arity and a missing operation are explained
        r = rtcpy("call", "Info0.LRF", "getTotalScanPoints", "1", "2", env=env, check=False)
        assert r.returncode == 1 and "getTotalScanPoints() -> short takes no arguments; given 2 (1, 2)" in r.stderr
        r = rtcpy("call", "Info0.LRF", env=env, check=False)
        assert r.returncode == 1 and "name an operation of Info0.LRF (LRFInfo): getTotalScanPoints()" in r.stderr
        assert rtcpy("call", "Info0.LRF", "getTotalScanPoints", env=env).stdout.strip() == "1081"
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0, proc.stderr.read() if proc.stderr else ""


@pytest.mark.skipif(bool(glob.glob("/dev/ttyACM*") + glob.glob("/dev/ttyUSB*")), reason="a serial device is here")
def test_the_real_robot_system_without_hardware_says_what_failed(tmp_path) -> None:
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    r = rtcpy("run", str(ROOT / "systems" / "avoid_real.yaml"), "--headless", "--duration", "1", env=env, check=False)
    assert r.returncode == 1
    # the device is searched in the component's own task: act returns at once, ERROR follows with the cause
    assert "LRFCapture_URG0: task device failed, entering ERROR: DeviceNotFound: no URG found" in r.stderr
    assert "to search again: rtcpy reset LRFCapture_URG0, then rtcpy act LRFCapture_URG0" in r.stderr
    assert "LRFCapture_URG0 ended the run in ERROR: task device: DeviceNotFound" in r.stderr
    assert "Traceback" not in r.stderr
