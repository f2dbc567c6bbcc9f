"""Issue 12, BR6 (F10): the close has one bound (`CLOSE_TIMEOUT`, every wait in it), a second Ctrl-C (`abandon`)
ends it at once (`FORCE_GRACE`), and a failed start neither waits for a writer that never began nor leaves a
file behind. (These tests measure durations against bounds some times larger than what they allow, since a
bound in seconds is what they check; before, each took several times the bound.)"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from rtcpy.record import recorder, schema
from rtcpy.record.info import info
from rtcpy.record.recorder import McapSink, RecorderError
from rtcpy_idl import RTC


def _stuck(tmp_path: Path) -> tuple[McapSink, Path]:
    """A sink whose writer is SIGSTOPped with its pipe full and more queued (the feeder waits on the pipe)."""
    path = tmp_path / "stuck.mcap"
    sink = McapSink(path, poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedOctetSeq)
    sink.begin({})
    os.kill(sink._proc.pid, signal.SIGSTOP)
    data = schema.encode(RTC.TimedOctetSeq(RTC.Time(0, 0), bytes(64 * 1024)))
    for i in range(64):  # 4 MiB: the 1 MiB pipe is full, the rest queued
        assert sink.put(ch, i, i, data)
    deadline = time.monotonic() + 30
    while sink.bytes_out == 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.2)
    return sink, path


def test_the_whole_close_of_a_stopped_writer_keeps_its_one_bound(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: 10 s for the feeder, 10 more after asking it to stop, the kill's 5: 30.1 s from a 10 s bound."""
    monkeypatch.setattr(recorder, "CLOSE_TIMEOUT", 1.0)
    monkeypatch.setattr(recorder, "KILL_WAIT", 0.4)
    sink, _ = _stuck(tmp_path)
    t0 = time.monotonic()
    with pytest.raises(RecorderError, match="did not take the data"):
        sink.close()
    took = time.monotonic() - t0
    assert took < 1.0 * 2.5, f"the close took {took:.2f} s, its bound is 1 s (before: three bounds, one after another)"
    assert "did not end after SIGKILL" not in str(sink._thread_error)
    assert sink._proc.returncode == -signal.SIGKILL
    c = sink.stats()["channels"]["A0.out"]
    assert c["queued"] == 64 and c["queued"] == c["written"] + c["dropped_write"]


def test_a_second_ctrl_c_ends_the_close_of_a_stopped_writer_at_once(tmp_path: Path) -> None:
    """`abandon` while the close waits for a writer that takes nothing: the close ends `FORCE_GRACE` after it
    (the real 10 s bound in place; before, 20 s more)."""
    sink, _ = _stuck(tmp_path)
    done: list[float] = []
    errors: list[BaseException] = []

    def close() -> None:
        try:
            sink.close()
        except RecorderError as e:
            errors.append(e)
        done.append(time.monotonic())

    t = threading.Thread(target=close)
    t.start()
    time.sleep(0.5)
    t_abandon = time.monotonic()
    sink.abandon()
    t.join(30)
    assert done, "the close did not end"
    took = done[0] - t_abandon
    assert took < recorder.FORCE_GRACE + 4.0, f"the close ended {took:.2f} s after the abandon (before: 20 s)"
    assert sink.forced and errors  # what was lost is said: the writer was killed (and reaped), nothing more
    assert "did not end after SIGKILL" not in str(errors[0]), errors[0]
    assert sink._proc.returncode == -signal.SIGKILL
    c = sink.stats()["channels"]["A0.out"]
    assert c["queued"] == 64 and c["queued"] == c["written"] + c["dropped_write"]


def test_an_abandon_lets_a_healthy_writer_finish_the_file(tmp_path: Path) -> None:
    """The grace is for a writer that takes nothing: a working one still writes the footer and summary."""
    path = tmp_path / "forced.mcap"
    sink = McapSink(path, poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedDouble)
    sink.begin({})
    for i in range(100):
        sink.put(ch, i, i, schema.encode(RTC.TimedDouble(RTC.Time(0, i), float(i))))
    sink.abandon()
    time.sleep(recorder.FORCE_GRACE + 0.2)  # the abandon came well before the close: its grace counts from the close
    stats = sink.close()
    assert stats["forced"]
    c = stats["channels"]["A0.out"]
    assert c["queued"] == c["written"] + c["dropped_write"] == 100
    assert not info(path)["truncated"]


def test_a_writer_stopped_at_start_fails_the_start_without_the_close_waits(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Before: the start's bound, then 10 s more waiting for a writer that never began; and a 0-byte file."""
    monkeypatch.setattr(recorder, "START_TIMEOUT", 0.5)
    path = tmp_path / "start.mcap"
    sink = McapSink(path, poll=0.01)
    sink.channel("A0.out", RTC.TimedDouble)
    os.kill(sink._proc.pid, signal.SIGSTOP)
    t0 = time.monotonic()
    with pytest.raises(RecorderError, match=r"failed at start: .*did not start.*was removed"):
        sink.begin({})
    took = time.monotonic() - t0
    assert took < 0.5 + 4.0, f"the failed start took {took:.2f} s (before: 10 s more)"
    assert not path.exists()
    assert sink._proc.returncode == -signal.SIGKILL


def test_a_writer_killed_at_start_is_said_at_start_and_the_retry_may_use_the_path(tmp_path: Path) -> None:
    """Before: "failed at a chunk", and a 0-byte file that `info` called "not an MCAP file" and that refused
    the retry ("exists"). The file this sink created and that holds nothing is removed."""
    path = tmp_path / "killed.mcap"
    sink = McapSink(path, poll=0.01)
    sink.channel("A0.out", RTC.TimedDouble)
    os.kill(sink._proc.pid, signal.SIGKILL)
    sink._proc.wait()
    with pytest.raises(RecorderError, match=r"failed at start: .*was removed"):
        sink.begin({})
    assert not path.exists()
    with pytest.raises(RecorderError):  # the close after a failed start (the recorder's path) says it again
        sink.close()
    retry = McapSink(path, poll=0.01)  # the path is free again
    ch = retry.channel("A0.out", RTC.TimedDouble)
    retry.begin({})
    retry.put(ch, 1, 1, schema.encode(RTC.TimedDouble(RTC.Time(0, 1), 1.0)))
    assert retry.close()["channels"]["A0.out"]["written"] == 1
    assert info(path)["messages"] == 1


def test_a_failed_start_never_removes_a_file_it_did_not_create(tmp_path: Path) -> None:
    """The path replaced after the sink created it (another file at the same name): left alone."""
    path = tmp_path / "other.mcap"
    sink = McapSink(path, poll=0.01)
    os.kill(sink._proc.pid, signal.SIGKILL)
    sink._proc.wait()
    path.unlink()
    path.write_bytes(b"someone else's")
    with pytest.raises(RecorderError, match="failed at start"):
        sink.begin({})
    assert path.read_bytes() == b"someone else's"
