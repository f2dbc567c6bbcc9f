"""Issue 12, BR6 (F10): how `rtcpy record` ends. A system killed under it (its connections lost without its stop
message) is said, exit 1; a writer process that dies stops the recording at once, exit 1; a system that stops
as it should still ends the recording normally (exit 0); an empty output path is refused (argparse: usage,
then the error)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from rtcpy.record.info import info

from .running import child_env, running_system

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "systems" / "examples" / "pipeline.yaml"


def _record(env: dict[str, str], path: Path, *args: str) -> subprocess.Popen[str]:
    cmd = [sys.executable, "-m", "rtcpy", "record", "-o", str(path), *args, "Scaler0.out"]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _writer_of(pid: int) -> int:
    """The recording writer process, child of `pid` (once it is there)."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                text = stat.read_text()
                cmdline = (stat.parent / "cmdline").read_bytes()
            except OSError:
                continue
            if int(text.rsplit(")", 1)[1].split()[1]) == pid and b"_writer.py" in cmdline:
                return int(stat.parent.name)
        time.sleep(0.05)
    raise AssertionError("no writer process")


def _wait_for_data(path: Path, rec: subprocess.Popen[str]) -> None:
    """Until the recording's file has grown past its start (its first chunk: data flowed)."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and (not path.exists() or path.stat().st_size < 2000):
        assert rec.poll() is None, rec.communicate()
        time.sleep(0.1)


def test_a_system_killed_under_rtcpy_record_is_said_and_exit_1(tmp_path: Path) -> None:
    """Before: exit 0 and a normal "recorded … (0 dropped)", as if the system had stopped."""
    path = tmp_path / "killed.mcap"
    with running_system(PIPELINE, tmp_path / "ctl", "--duration", "120") as run:
        rec = _record(run.env, path)
        _wait_for_data(path, rec)
        run.process.send_signal(signal.SIGKILL)
        out, err = rec.communicate(timeout=60)
    assert rec.returncode == 1, (out, err)
    assert "the system vanished" in err and "without its stop message" in err, err
    assert "holds the" in err
    assert info(path)["messages"] > 0


def test_a_system_that_stops_ends_rtcpy_record_normally(tmp_path: Path) -> None:
    """The system's own stop (SIGINT: its stop message on the streams) is the normal end: exit 0."""
    path = tmp_path / "stopped.mcap"
    with running_system(PIPELINE, tmp_path / "ctl", "--duration", "120") as run:
        rec = _record(run.env, path)
        _wait_for_data(path, rec)
    out, err = rec.communicate(timeout=60)
    assert rec.returncode == 0, (out, err)
    assert "recorded" in out and "vanished" not in err


def test_rtcpy_record_stops_at_once_when_its_writer_dies(tmp_path: Path) -> None:
    """Before: it went on for the whole run (its --duration here), then said it."""
    path = tmp_path / "writer.mcap"
    with running_system(PIPELINE, tmp_path / "ctl", "--duration", "300") as run:
        rec = _record(run.env, path, "--duration", "200")
        _wait_for_data(path, rec)
        subprocess.run(["kill", "-KILL", str(_writer_of(rec.pid))], check=True)
        try:
            out, err = rec.communicate(timeout=60)  # far below its 200 s
        except subprocess.TimeoutExpired:
            rec.kill()
            rec.communicate()
            raise AssertionError("rtcpy record went on after its writer died") from None
    assert rec.returncode == 1, (out, err)
    assert "writer process was killed by signal 9" in err, err
    assert "data not written" in err.strip().splitlines()[-1]


def test_an_empty_output_path_is_refused_and_named(tmp_path: Path) -> None:
    """Before: `--record ""` said ". exists" (the empty path is the current directory). Refused as every bad
    argument is: argparse's usage line, then the error naming it."""
    env = child_env(tmp_path / "ctl")
    for cmd in (["run", str(PIPELINE), "--headless", "--duration", "1", "--record", ""], ["record", "-o", ""]):
        r = subprocess.run([sys.executable, "-m", "rtcpy", *cmd], env=env, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r
        last = r.stderr.strip().splitlines()[-1]
        assert "got an empty path" in last and ". exists" not in r.stderr, r.stderr
