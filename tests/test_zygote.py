"""tests/zygote.py: a child forked from the zygote ends, signals and inherits as a cold `python -m rtcpy` does
(the tests that start their `rtcpy run` through it rely on that), and a client killed outright leaves no child."""

from __future__ import annotations

import os
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from . import zygote
from .conftest import ROOT

PIPELINE = ROOT / "systems" / "examples" / "pipeline.yaml"


@pytest.fixture(scope="module")
def forked() -> Iterator[zygote.Zygote]:
    z = zygote.Zygote()
    yield z
    z.stop()


def _wait_for_socket(sock: Path, p: subprocess.Popen[str] | subprocess.Popen[bytes]) -> None:
    """Until the run's control socket exists (60 s at most), the run still going."""
    deadline = time.monotonic() + 60
    while not sock.exists():
        assert p.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)


def test_exit_status_output_environment_and_directory_are_the_childs(forked: zygote.Zygote, tmp_path: Path) -> None:
    """A 1 s virtual run: the same exit status and stderr as cold, its report in the directory it was given,
    and an unknown file refused with the same message and status."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    args = ("run", str(PIPELINE), "--headless", "--clock", "virtual", "--duration", "1", "--report", "rep")
    results = []
    for i, cmd in enumerate((forked.command(*args), zygote.cold(*args))):
        (tmp_path / str(i)).mkdir()
        r = subprocess.run(cmd, cwd=tmp_path / str(i), env=env, capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
        assert (tmp_path / str(i) / "rep" / "report.json").is_file()  # the child's working directory
        results.append(r)
    assert results[0].stderr.count("stopped (duration)") == results[1].stderr.count("stopped (duration)") == 1
    bad = ("run", str(tmp_path / "none.yaml"), "--headless")
    codes = [subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=60) for cmd in
             (forked.command(*bad), zygote.cold(*bad))]  # fmt: skip
    assert codes[0].returncode == codes[1].returncode != 0
    assert codes[0].stderr == codes[1].stderr


def test_the_environment_reaches_the_child(forked: zygote.Zygote, tmp_path: Path) -> None:
    """The client's environment is the child's (not the zygote's): a control directory only the client has."""
    ctl = tmp_path / "only-here"
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(ctl))
    p = subprocess.Popen(forked.command("run", str(PIPELINE), "--headless"), env=env, stderr=subprocess.PIPE,
                         text=True)  # fmt: skip
    try:
        _wait_for_socket(ctl / "pipeline.sock", p)
    finally:
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
    assert p.returncode == 0 and "stopped (sigint)" in err, err  # SIGINT forwarded: the run's own clean stop


def test_a_killed_client_takes_its_child_with_it(forked: zygote.Zygote, tmp_path: Path) -> None:
    """SIGKILL of the client (what Popen.kill does) ends the forked run too: nothing keeps running."""
    ctl = tmp_path / "ctl"
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(ctl))
    p = subprocess.Popen(forked.command("run", str(PIPELINE), "--headless"), env=env, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not (ctl / "pipeline.sock").exists():
        assert p.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    child = int(subprocess.check_output(["pgrep", "-P", str(forked.process.pid)], text=True).split()[0])
    p.kill()
    assert p.wait(10) == -signal.SIGKILL
    deadline = time.monotonic() + 10
    while _alive(child):
        assert time.monotonic() < deadline, f"the forked run {child} outlived its client"
        time.sleep(0.02)


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_a_child_killed_by_a_signal_ends_its_client_by_that_signal(forked: zygote.Zygote, tmp_path: Path) -> None:
    """The wait status comes back whole: a run that dies of SIGTERM's default (no handler yet) or is sent
    SIGUSR1 ends its client with -SIGUSR1, as a cold child's returncode would be."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    p = subprocess.Popen(forked.command("run", str(PIPELINE), "--headless"), env=env, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not (tmp_path / "ctl" / "pipeline.sock").exists():
        assert p.poll() is None and time.monotonic() < deadline
        time.sleep(0.02)
    p.send_signal(signal.SIGUSR1)
    assert p.wait(30) == -signal.SIGUSR1


@pytest.mark.parametrize("body", [b"not json", b'{"kind": "sh", "argv": [], "env": {}, "cwd": "/"}',
                                  b'{"kind": "rtcpy", "argv": "run", "env": {}, "cwd": "/"}'])  # fmt: skip
def test_a_malformed_request_is_refused_and_the_zygote_serves_on(forked: zygote.Zygote, body: bytes) -> None:
    """A request that is not JSON, names another kind, or has the wrong types forks nothing."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.connect(str(forked.socket))
        socket.send_fds(s, [struct.pack(">I", len(body)) + body], [0, 1, 2])
        s.settimeout(10)
        assert s.recv(64) == b""  # closed without a `pid` line
    r = subprocess.run(forked.command("run", "--help"), capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "usage: rtcpy run" in r.stdout


def test_an_oversized_request_is_refused(forked: zygote.Zygote) -> None:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.connect(str(forked.socket))
        socket.send_fds(s, [struct.pack(">I", zygote.MAX_REQUEST + 1)], [0, 1, 2])
        s.settimeout(10)
        assert s.recv(64) == b""


def test_only_the_heavy_verbs_are_forked_and_the_switch_turns_it_off(monkeypatch: pytest.MonkeyPatch) -> None:
    """run, play, check, export, import, report and info import the framework and the components: forked; a
    client verb (ls, cat, conf, ...) imports the standard library only: cold."""
    assert zygote.command("ls") == [sys.executable, "-m", "rtcpy", "ls"]
    assert zygote.command("cat", "x") == [sys.executable, "-m", "rtcpy", "cat", "x"]
    assert all("-S" in zygote.command(verb, "x.yaml") for verb in ("run", "play", "check", "export", "report"))
    monkeypatch.setenv(zygote.ENV_SWITCH, "0")
    assert zygote.command("run", "x.yaml") == [sys.executable, "-m", "rtcpy", "run", "x.yaml"]



def _ignored_in_child(forked: zygote.Zygote, tmp_path: Path, ignore: bool) -> int:
    """The SigIgn mask of a forked `rtcpy run` whose client started with SIGQUIT ignored or at its default."""

    def pre() -> None:
        signal.signal(signal.SIGQUIT, signal.SIG_IGN if ignore else signal.SIG_DFL)

    ctl = tmp_path / str(ignore)
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(ctl))
    p = subprocess.Popen(forked.command("run", str(PIPELINE), "--headless"), env=env, stderr=subprocess.DEVNULL,
                         preexec_fn=pre)  # fmt: skip
    try:
        _wait_for_socket(ctl / "pipeline.sock", p)
        child = int(subprocess.check_output(["pgrep", "-P", str(forked.process.pid)], text=True).split()[0])
        status = Path(f"/proc/{child}/status").read_text()
        return int(next(line.split()[1] for line in status.splitlines() if line.startswith("SigIgn:")), 16)
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(30)


def test_signals_the_client_inherited_ignored_are_ignored_in_the_child(forked: zygote.Zygote, tmp_path: Path) -> None:
    """A shell's background job starts with SIGINT and SIGQUIT ignored, and a cold interpreter keeps that (it
    installs its KeyboardInterrupt handler only over the default): the forked child gets the same."""
    bit = 1 << (signal.SIGQUIT - 1)
    assert _ignored_in_child(forked, tmp_path, ignore=True) & bit
    assert not _ignored_in_child(forked, tmp_path, ignore=False) & bit


@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGKILL])
def test_a_zygote_that_dies_takes_its_children_with_it(tmp_path: Path, how: signal.Signals) -> None:
    """RT8: a zygote ended by SIGTERM or SIGKILL left its forked run under init, holding the test's pipes. Now
    SIGTERM kills the children on the way out, and a child dies with its zygote however it dies (PDEATHSIG)."""
    z = zygote.Zygote()
    try:
        ctl = tmp_path / "ctl"
        env = dict(os.environ, RTCPY_CONTROL_DIR=str(ctl))
        p = subprocess.Popen(z.command("run", str(PIPELINE), "--headless"), env=env, stderr=subprocess.DEVNULL)
        _wait_for_socket(ctl / "pipeline.sock", p)
        child = int(subprocess.check_output(["pgrep", "-P", str(z.process.pid)], text=True).split()[0])
        z.process.send_signal(how)
        z.process.wait(10)
        deadline = time.monotonic() + 10
        while _alive(child):
            assert time.monotonic() < deadline, f"the forked run {child} outlived its zygote ({how.name})"
            time.sleep(0.02)
        p.wait(10)
    finally:
        z.stop()


def test_a_signal_sent_right_after_the_request_reaches_the_run(forked: zygote.Zygote, tmp_path: Path) -> None:
    """RT8: the request was read with one large recv, which could swallow a `signal N` line sent right after it
    (the request then read as malformed). Only the request's bytes are read as the request."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path / "ctl"))
    body = zygote.json.dumps(
        {"kind": "rtcpy", "argv": ["run", str(PIPELINE), "--headless"], "env": env, "cwd": str(tmp_path)}
    ).encode()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.connect(str(forked.socket))
        devnull = os.open(os.devnull, os.O_RDWR)
        try:
            socket.send_fds(s, [struct.pack(">I", len(body)) + body + f"signal {signal.SIGUSR1}\n".encode()],
                            [devnull, devnull, devnull])  # fmt: skip
        finally:
            os.close(devnull)
        s.settimeout(60)
        got = b""
        while b"exit" not in got:
            chunk = s.recv(64)
            assert chunk, got
            got += chunk
    assert got.startswith(b"pid ")
    status = int(got.split(b"exit ")[1].split()[0])
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGUSR1  # SIGUSR1's default: killed by it


def test_a_request_that_sets_what_a_fork_cannot_take_is_run_cold(forked: zygote.Zygote, tmp_path: Path) -> None:
    """RT8: a fork shares the zygote's hash seed and start-up settings. A request whose PYTHON* or locale
    variables differ from the zygote's is answered `cold`, and the client runs `python -m rtcpy` itself."""
    env = dict(os.environ, PYTHONHASHSEED="12345")
    body = zygote.json.dumps({"kind": "rtcpy", "argv": ["run", "--help"], "env": env, "cwd": str(tmp_path)}).encode()
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.connect(str(forked.socket))
        socket.send_fds(s, [struct.pack(">I", len(body)) + body], [0, 1, 2])
        s.settimeout(10)
        assert s.recv(64) == b"cold\n"
    r = subprocess.run(forked.command("run", "--help"), env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "usage: rtcpy run" in r.stdout  # through the client's own interpreter
