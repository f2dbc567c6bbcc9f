"""Issue 12, R6: recording never stalls a context. The MCAP file is written by an owned child process (it ends
with its parent, its death is the recording's failure, never a silent stop), the encoding on the loop has a
budget (the rest dropped, counted per channel), and the look at runtime changes is paced."""

from __future__ import annotations

import asyncio
import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from rtcpy import load_system
from rtcpy import run as rtcpy_run
from rtcpy._system.service import SystemService
from rtcpy.record import schema
from rtcpy.record.info import info, read_messages
from rtcpy.record.recorder import EncodeBudget, McapSink, Pacer, Recorder, RecorderError
from rtcpy_idl import RTC

from . import zygote
from .running import child_env

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "systems" / "examples" / "pipeline.yaml"


def _gone(pid: int) -> bool:
    """`pid` has ended (no such process, or a zombie nobody reaped yet)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")


def _double(i: int) -> bytes:
    return schema.encode(RTC.TimedDouble(RTC.Time(0, i), float(i)))


_PARENT = """
import sys, time
from rtcpy.record import schema
from rtcpy.record.recorder import McapSink
from rtcpy_idl import RTC
sink = McapSink(sys.argv[1], poll=0.01)
ch = sink.channel("A0.out", RTC.TimedDouble)
sink.begin({"rtcpy": {"system": "t"}})
for i in range(50):
    sink.put(ch, i, i, schema.encode(RTC.TimedDouble(RTC.Time(0, i), float(i))))
deadline = time.monotonic() + 30
while sum(sink._sent.values()) < 50:  # in the writer's pipe (BW9: an empty queue is not that: the feeder takes
    if time.monotonic() > deadline:  # a batch before it writes it, and a kill between the two lost all 50)
        print(-1, flush=True)
        sys.exit(1)
    time.sleep(0.01)
print(sink._proc.pid, flush=True)
time.sleep(600)
"""


def test_the_writer_process_ends_with_its_parent_and_finishes_the_file(tmp_path: Path) -> None:
    """SIGKILL to the recording's process: its writer sees its pipe end, finishes the file with what it got (a
    closing record that says so, footer, summary) and exits: no orphan."""
    path = tmp_path / "orphan.mcap"
    p = subprocess.Popen(
        [sys.executable, "-c", _PARENT, str(path)], env=child_env(tmp_path / "ctl"), stdout=subprocess.PIPE, text=True
    )
    assert p.stdout is not None
    writer = int(p.stdout.readline())
    assert writer > 0, "the 50 messages never reached the writer's pipe"
    assert not _gone(writer)
    p.kill()
    p.wait()
    deadline = time.monotonic() + 30
    while not _gone(writer) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _gone(writer), "the writer process outlived its parent"
    d = info(path)
    assert not d["truncated"] and d["messages"] == 50
    values = [schema.decode(RTC.TimedDouble, m.data).data for _, c, m in read_messages(path) if c.topic == "A0.out"]
    assert values == [float(i) for i in range(50)]
    closing = json.loads(d["metadata"]["rtcpy.recording"]["stats"])
    assert closing["orphaned"] is True and "without closing" in closing["failed"]


def test_a_killed_writer_is_said_at_once_and_counted(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """The writer process killed mid-recording: an error at once, the recording's status `failed` names the
    signal, every datum after it counts as not written, and close raises one line (queued = written + lost)."""
    path = tmp_path / "killed.mcap"
    sink = McapSink(path, poll=0.01, flush_interval=0.01)
    ch = sink.channel("A0.out", RTC.TimedDouble)
    sink.begin({})
    for i in range(20):
        assert sink.put(ch, i, i, _double(i))
    with caplog.at_level(logging.ERROR, logger="rtcpy.record"):
        os.kill(sink._proc.pid, signal.SIGKILL)
        deadline = time.monotonic() + 30
        while not sink._failed and time.monotonic() < deadline:
            time.sleep(0.01)
        assert sink._failed
        assert "killed by signal 9" in str(sink.stats()["failed"])
        assert any("writing failed" in r.getMessage() and "signal 9" in r.getMessage() for r in caplog.records)
    for i in range(20, 25):
        assert sink.put(ch, i, i, _double(i))  # taken and counted: not queued for nobody
    with pytest.raises(RecorderError, match=r"killed by signal 9; \d+ of 25 data not written"):
        sink.close()
    c = sink.stats()["channels"]["A0.out"]
    assert c["queued"] == 25 and c["dropped_write"] >= 5 and c["queued"] == c["written"] + c["dropped_write"]
    assert c["written"] <= info(path)["messages"] <= 20  # what was acked is in the file


def test_a_broken_pipe_names_the_signal_that_ended_the_writer(tmp_path: Path) -> None:
    """The race behind a load flake: the feeder's write breaks as the writer dies, before the ack thread has its
    exit status. The feeder's words must name the signal too, not "gone" (said once: the first to fail wins)."""
    sink = McapSink(tmp_path / "race.mcap", poll=0.01)
    sink.begin({})
    os.kill(sink._proc.pid, signal.SIGKILL)
    assert "killed by signal 9" in sink._writer_gone(BrokenPipeError())
    assert sink._writer_gone(OSError(28, "No space left on device")) == "No space left on device"
    with pytest.raises(RecorderError):
        sink.close()


def test_the_writer_refuses_a_frame_beyond_its_bound(tmp_path: Path) -> None:
    """A frame header announcing more than MAX_FRAME bytes: the writer says so and ends (the sink's failure)."""
    from rtcpy.record import _writer

    sink = McapSink(tmp_path / "bad.mcap", poll=0.01)
    sink._send([_writer.HEADER.pack(_writer.MSG, _writer.MAX_FRAME + 1)])
    deadline = time.monotonic() + 30
    while not sink._failed and time.monotonic() < deadline:
        time.sleep(0.01)
    assert "a frame of kind 0" in str(sink.stats()["failed"])
    with pytest.raises(RecorderError):
        sink.close()


# -- the loop's budgets ------------------------------------------------------------------------------------
@given(st.floats(0.0, 10.0), st.floats(0.001, 1.0), st.floats(0.01, 1.0))
@settings(max_examples=50, deadline=None)
def test_the_look_takes_at_most_its_share_of_the_loop(spent: float, base: float, share: float) -> None:
    """pause(base) ≥ base, and a look of `spent` seconds followed by its pause is at most `share` of the time."""
    pacer = Pacer(True, share)
    pacer.start()
    pacer.spent, pacer._since = spent, time.monotonic()
    wait = pacer.pause(base)
    assert wait >= base
    assert spent <= share * (spent + wait) * (1 + 1e-6) + 1e-6
    assert Pacer(False, share).pause(base) == base  # the virtual clock: never stretched


@given(st.lists(st.floats(0.0, 0.01), min_size=1, max_size=200), st.floats(0.01, 1.0))
@settings(max_examples=50, deadline=None)
def test_the_encoding_budget_is_an_exact_account(costs: list[float], share: float) -> None:
    """Within one window, encodings are allowed until their charged time reaches share · window, then none."""
    budget = EncodeBudget(share, window=1e9)  # one window for the whole example
    now, used = time.monotonic(), 0.0
    for cost in costs:
        allowed = budget.allows(now)
        assert allowed == (used < share * 1e9)
        if allowed:
            budget.charge(cost)
            used += cost


def test_a_spent_encoding_budget_drops_and_counts_per_channel(tmp_path: Path) -> None:
    """A real-clock recording whose encoding budget is (nearly) nothing: the data past it are not encoded,
    counted per channel as `dropped_budget` (in the closing record too), never silently; every datum the port
    passed is either queued or counted."""
    path = tmp_path / "budget.mcap"

    async def main() -> tuple[dict[str, Any], int]:
        system = load_system(PIPELINE)
        service = SystemService(system)
        rec = Recorder(service, path, clock="real", encode_share=1e-9)
        await rec.start()
        await system.start()
        service.started()
        await asyncio.sleep(1.0)
        sub = rec.sink.channels["Source0.out"].subscription if rec.sink is not None else None
        stats = await rec.stop()
        sent = sub.sent if sub is not None else -1
        await service.close()
        await system.stop()
        return stats, sent

    stats, sent = rtcpy_run(main())
    c = stats["channels"]["Source0.out"]
    assert c["dropped_budget"] > 0 and c["queued"] + c["dropped_budget"] == sent
    assert stats["dropped"] >= c["dropped_budget"]
    closing = json.loads(info(path)["metadata"]["rtcpy.recording"]["stats"])
    assert closing["channels"]["Source0.out"]["dropped_budget"] == c["dropped_budget"]


def test_the_look_at_changes_lets_the_loop_run_between_instances(tmp_path: Path) -> None:
    """On the real clock a look with a slice of nothing yields once per instance (a context's cycle can run
    between two); on the virtual clock it never yields (deterministic)."""

    async def main(clock: str) -> int:
        system = load_system(PIPELINE)
        service = SystemService(system)
        rec = Recorder(service, tmp_path / f"{clock}.mcap", clock=clock)
        rec.pacer.slice_s = 1e-12
        await rec.start()
        await system.start()
        service.started()
        rec.pacer.yields = 0
        rec.pacer.start()
        await rec._take_snapshot()
        yields = rec.pacer.yields
        await rec.stop()
        await service.close()
        await system.stop()
        return yields

    assert rtcpy_run(main("real")) == 3
    assert rtcpy_run(main("virtual"), clock="virtual") == 0


def test_a_file_with_only_its_header_is_a_truncated_recording(tmp_path: Path) -> None:
    """A recorder killed before its first chunk leaves magic and header only, shorter than a footer: `info`
    and `read_messages` crashed on it (seek before the file's start); it is a truncated, empty recording."""
    from mcap.writer import Writer

    path = tmp_path / "header.mcap"
    with open(path, "wb") as f:
        Writer(f).start(profile="", library="rtcpy")
    d = info(path)
    assert d["truncated"] and d["messages"] == 0
    assert list(read_messages(path)) == []


def test_rtcpy_info_says_what_was_dropped_and_why(tmp_path: Path) -> None:
    """`rtcpy info` sums the closing record's drop counters by why (the queue, the loop's budget, …)."""
    from rtcpy.record.info import format_info

    path = tmp_path / "drops.mcap"
    sink = McapSink(path, max_queue=2)
    ch = sink.channel("A0.out", RTC.TimedDouble)
    taken = [sink.put(ch, i, i, _double(i)) for i in range(5)]  # before begin: nothing takes them yet
    ch.dropped_budget = 4
    sink.begin({})
    stats = sink.close()
    assert taken == [True, True, False, False, False] and stats["dropped"] == 7
    text = format_info(info(path))
    assert "Dropped:           7 (queue 3, budget 4)" in text


# -- the one-pack encoder ----------------------------------------------------------------------------------
def _leaf(m: Any) -> st.SearchStrategy[Any]:
    from rtcpy import cdr

    if m.dtype[0] in "iu":
        info = np.iinfo(m.dtype)
        edge = st.sampled_from([int(info.min), int(info.max), int(info.min) - 1, int(info.max) + 1])
        wrong = st.sampled_from([1.5, "1", None, True, np.int64(3), np.float32(2.5)])
        return st.one_of(st.integers(int(info.min), int(info.max)), edge, st.integers(-(2**70), 2**70), wrong)
    wrong = st.sampled_from(["x", None, 3, True, 1e39, -1e39, np.float64(2.5)])
    return st.one_of(st.floats(allow_nan=True, allow_infinity=True), wrong) if m is not cdr.Boolean else st.booleans()


def _value(cls: type, wrong_struct: bool) -> st.SearchStrategy[Any]:
    from rtcpy import cdr

    fields = []
    for _, m in cdr.fields_of(cls):
        fields.append(_leaf(m) if isinstance(m, cdr.Prim) else _value(m, wrong_struct))
    made = st.tuples(*fields).map(lambda args: cls(*args))
    if wrong_struct:  # a nested struct of the wrong type now and then
        return st.one_of(made, st.just(None)) if cls is RTC.Time else made
    return made


_FLAT_TYPES = [
    t.cls for t in __import__("rtcpy_idl").registry.entries() if t.kind == "struct" and schema._flat(t.cls) is not None
]


@pytest.mark.parametrize("cls", _FLAT_TYPES, ids=lambda c: c.__name__)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_the_one_pack_encoder_is_the_cdr_encoder(cls: type, data: st.DataObject) -> None:
    """For every flat IDL struct, on random leaves (in and out of range, NaN, ±inf, wrong types, a wrong
    nested struct): the same bytes as the general encoder, or the same refusal."""
    from rtcpy import cdr

    value = data.draw(_value(cls, wrong_struct=True))
    try:
        want: Any = schema.CDR_LE + cdr.encode(value, "little", codeset="UTF-8")
    except Exception as e:
        want = (type(e), str(e))
    try:
        got: Any = schema.encode(value)
    except Exception as e:
        got = (type(e), str(e))
    assert got == want


def _writer_of(pid: int) -> int | None:
    """The recording's writer process among the children of `pid`, once it runs."""
    try:
        children = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
    except FileNotFoundError:
        return None
    for c in children:
        try:
            if b"_writer.py" in Path(f"/proc/{c}/cmdline").read_bytes():
                return int(c)
        except FileNotFoundError:
            continue
    return None


def test_a_run_whose_writer_is_killed_says_so_and_exits_1(tmp_path: Path) -> None:
    """`rtcpy run --record` with its writer process killed mid-run: said at once, the run goes on, and it
    ends with one line on what was lost and exit status 1 (never a silent stop of the recording)."""
    path = tmp_path / "run.mcap"
    cmd = zygote.command("run", str(PIPELINE), "--headless", "--duration", "4", "--record", str(path))
    p = subprocess.Popen(
        cmd, env=child_env(tmp_path / "ctl"), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    assert p.stderr is not None
    try:
        head = []
        for line in p.stderr:  # the system runs and is recorded: its data flow to the writer
            head.append(line)
            if "started:" in line:
                break
        writer = _writer_of(zygote.pid_of(p))
        assert writer is not None, "the recording has a writer process"
        os.kill(writer, signal.SIGKILL)
        _, err = p.communicate(timeout=60)
        err = "".join(head) + err
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 1, err
    assert "writing failed: the writer process was killed by signal 9" in err
    assert "data not written" in err and "the recording failed" in err and "Traceback" not in err


def test_a_batch_counts_as_handed_to_the_writer_once_it_is_in_the_pipe(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """BW9: the feeder counted a batch as handed over when it took it from the queue, before its write: a
    parent killed between the two lost it while saying it was handed over (the closing record counts what was
    handed over as written). Now counted once its frames are in the writer's pipe."""
    real_send = McapSink._send
    writing, release = threading.Event(), threading.Event()

    def held_send(self: McapSink, frames: list[bytes], *args: Any, **kwargs: Any) -> bool:
        if kwargs.get("abandonable"):  # the feeder's data batches (not the operations)
            writing.set()
            assert release.wait(10)
        return real_send(self, frames, *args, **kwargs)

    monkeypatch.setattr(McapSink, "_send", held_send)
    sink = McapSink(tmp_path / "held.mcap", poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedDouble)
    sink.begin({})
    for i in range(50):
        sink.put(ch, i, i, _double(i))
    assert writing.wait(10)
    taken, handed = 50 - len(sink._queue), sum(sink._sent.values())
    release.set()
    deadline = time.monotonic() + 10
    while sum(sink._sent.values()) < 50 and time.monotonic() < deadline:
        time.sleep(0.01)
    sink.close()
    assert taken > 0 and handed == 0 and sum(sink._sent.values()) == 50


def test_a_batch_abandoned_before_its_first_byte_counts_as_dropped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """RW10: a forced stop (`abandon`, a second Ctrl-C) landing after the feeder took a batch and before its
    first byte left the batch counted nowhere: queued 50, written 0, dropped_write 0. Now queued = written +
    dropped_write, in what close returns and in the file's closing record."""
    real_batch = McapSink._batch

    def batch(self: McapSink, q: Any) -> Any:
        taken = real_batch(self, q)
        self.abandon()
        return taken

    monkeypatch.setattr(McapSink, "_batch", batch)
    path = tmp_path / "abandoned.mcap"
    sink = McapSink(path, poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedDouble)
    sink.begin({})
    for i in range(50):
        sink.put(ch, i, i, _double(i))
    deadline = time.monotonic() + 10
    while sink._queue and time.monotonic() < deadline:
        time.sleep(0.01)
    try:
        stats = sink.close()
    except RecorderError:
        stats = sink.stats()
    closing = json.loads(info(path)["metadata"]["rtcpy.recording"]["stats"])
    for c in (stats["channels"]["A0.out"], closing["channels"]["A0.out"]):
        assert c["queued"] == 50 and c["queued"] == c["written"] + c["dropped_write"] and c["dropped_write"] > 0, c
