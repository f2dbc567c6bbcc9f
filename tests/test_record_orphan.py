"""Issue 12, BR6 (F10): a recording whose parent dies. The orphaned writer stops acking once its stdout is broken
(EPIPE: the parent is gone) and finishes the file with everything still in its pipe; its closing record keys
``written`` by topic, as the parent's does; and it prints no traceback."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from rtcpy.record.info import info, read_messages

from .running import child_env
from .test_record_writer import _gone

_PARENT = """
import os, signal, sys, time
import numpy as np
from rtcpy.record import schema
from rtcpy.record.recorder import McapSink
from rtcpy_idl import RTC
n, stop = int(sys.argv[2]), sys.argv[3] == "stop"
sink = McapSink(sys.argv[1], poll=0.01)
ch = sink.channel("LRF0.RangeData", RTC.TimedLongSeq)
sink.begin({})
if stop:
    os.kill(sink._proc.pid, signal.SIGSTOP)
scan = schema.encode(RTC.TimedLongSeq(RTC.Time(0, 0), np.arange(1081, dtype=np.int32)))
for i in range(n):
    sink.put(ch, i, i, scan)
while sink._queue:
    time.sleep(0.01)
time.sleep(0.3)
print(sink._proc.pid, flush=True)
time.sleep(600)
"""




def _orphan(tmp_path: Path, n: int, stop: bool) -> tuple[Path, str]:
    """Run a parent that queues `n` scans (its writer SIGSTOPped first when `stop`: the scans wait in the pipe),
    SIGKILL it, continue the writer; the file and what the writer printed on its (inherited) stderr."""
    path = tmp_path / "orphan.mcap"
    cmd = [sys.executable, "-c", _PARENT, str(path), str(n), "stop" if stop else "go"]
    p = subprocess.Popen(
        cmd, env=child_env(tmp_path / "ctl"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert p.stdout is not None and p.stderr is not None
    writer = int(p.stdout.readline())
    p.kill()
    p.wait()
    os.kill(writer, signal.SIGCONT)
    deadline = time.monotonic() + 30
    while not _gone(writer) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _gone(writer), "the writer process outlived its parent"
    err = p.stderr.read()  # EOF once the writer (which inherited it) has ended
    return path, err


def test_an_orphaned_writer_finishes_the_file_with_its_whole_backlog(tmp_path: Path) -> None:
    """650 kB (2.5 chunks) in the pipe when the parent dies: before, the first chunk's ack raised BrokenPipeError,
    the error handler wrote to the same stdout and the writer died: 60 of 150 messages, no footer."""
    path, err = _orphan(tmp_path, 150, stop=True)
    d = info(path)
    assert not d["truncated"]
    assert sum(1 for _ in read_messages(path)) == 150
    closing = json.loads(d["metadata"]["rtcpy.recording"]["stats"])
    assert closing["orphaned"] is True
    assert closing["written"] == {"LRF0.RangeData": 150}  # by topic, as the parent's closing record
    assert "Traceback" not in err and "BrokenPipe" not in err, err


def test_an_orphaned_writer_without_backlog_prints_no_traceback(tmp_path: Path) -> None:
    """Everything acked before the parent died: the writer's last answer meets a broken stdout, said nowhere."""
    path, err = _orphan(tmp_path, 20, stop=False)
    d = info(path)
    assert not d["truncated"] and d["messages"] == 20
    assert json.loads(d["metadata"]["rtcpy.recording"]["stats"])["written"] == {"LRF0.RangeData": 20}
    assert "Traceback" not in err and "BrokenPipe" not in err, err
