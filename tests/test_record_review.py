"""Issue 12, review RR6 of the recording's writer process: frames that span reads, backpressure on the
virtual clock, counted changes, buffered acks, a bounded close, and the smaller bounds."""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from rtcpy import load_system
from rtcpy._system.service import SystemService
from rtcpy.record import _writer, schema
from rtcpy.record.info import info, read_messages
from rtcpy.record.recorder import McapSink, Recorder
from rtcpy_idl import RTC

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "systems" / "examples" / "pipeline.yaml"
AVOID = ROOT / "systems" / "avoid.yaml"


def _op(**op: Any) -> bytes:
    body = json.dumps(op).encode()
    return _writer.HEADER.pack(_writer.OP, len(body)) + body


def _writer_proc(path: Path) -> subprocess.Popen[bytes]:
    f = open(path, "xb")  # noqa: SIM115 (handed to the writer, closed at once)
    with f:
        return subprocess.Popen(
            [sys.executable, "-P", _writer.__file__, str(f.fileno()), "262144", "1.0", "0.01"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            pass_fds=(f.fileno(),),
            bufsize=0,
        )


def _ended(p: subprocess.Popen[bytes]) -> bytes:
    """The writer's stdin closed: all it said, once it has ended."""
    assert p.stdin is not None and p.stdout is not None
    p.stdin.close()
    out = p.stdout.read()
    p.wait(30)
    return out


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


# -- 1. a frame spanning reads -----------------------------------------------------------------------------
@pytest.mark.parametrize("first", [True, False])
def test_a_frame_split_across_two_writes_is_read_whole(tmp_path: Path, first: bool) -> None:
    """Half a frame, a pause, the rest: a read that holds no complete frame (the very first read, or one
    after a complete frame) waits for the rest; the writer used to exit 1 (UnboundLocalError) with no footer."""
    path = tmp_path / "split.mcap"
    p = _writer_proc(path)
    assert p.stdin is not None
    frame = _op(op="metadata", name="x", data={"a": "b"})
    if not first:
        p.stdin.write(frame)
        time.sleep(0.2)
    p.stdin.write(frame[:3])
    time.sleep(0.2)  # the writer reads the piece alone (its poll is 0.01 s)
    p.stdin.write(frame[3:])
    time.sleep(0.2)
    p.stdin.write(_op(op="close", stats="{}"))
    out = _ended(p)
    assert p.returncode == 0, out
    assert json.loads(out.splitlines()[-1])["closed"] is True
    assert _metadata(path)["x"] == {"a": "b"} and not info(path)["truncated"]


def test_a_datum_larger_than_the_pipe_is_recorded(tmp_path: Path) -> None:
    """A 2 MiB TimedOctetSeq through McapSink: larger than the pipe (1 MiB) and than the writer's read, so
    several reads hold no complete frame; it is in the file, whole."""
    path = tmp_path / "big.mcap"
    sink = McapSink(path, poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedOctetSeq)
    sink.begin({})
    payload = bytes(range(256)) * (2 * 4096)
    assert sink.put(ch, 1, 1, schema.encode(RTC.TimedOctetSeq(RTC.Time(0, 0), payload)))
    stats = sink.close()
    assert stats["dropped"] == 0 and stats["channels"]["A0.out"]["written"] == 1
    [(_, channel, message)] = list(read_messages(path))
    assert channel.topic == "A0.out" and bytes(schema.decode(RTC.TimedOctetSeq, message.data).data) == payload


@pytest.mark.parametrize(
    "frame, why",
    [
        (_writer.HEADER.pack(_writer.MSG, 4) + b"\x01\x00\x00\x00", "unpack_from requires"),
        (_op(op="channel", id=9, topic="t", encoding="cdr", schema=77), "KeyError"),
        (_writer.HEADER.pack(_writer.OP, 3) + b"{no", "JSONDecodeError"),
        (_op(op="metadata", name="m", data=[1, 2]), "TypeError"),
        (_writer.HEADER.pack(_writer.OP, 2) + b"[]", "not a JSON object"),
    ],
)
def test_a_frame_that_does_not_parse_is_said_and_ends_the_writer(tmp_path: Path, frame: bytes, why: str) -> None:
    """A short message header, an unknown schema, broken JSON, a wrong field: said on stdout (no traceback on
    stderr), exit 1."""
    p = _writer_proc(tmp_path / "bad.mcap")
    p.stdin.write(frame)  # type: ignore[union-attr]
    out = _ended(p)
    assert p.returncode == 1
    said = json.loads(out.splitlines()[-1])
    assert said["at"] in ("a frame", "an operation") and why in said["error"]


# -- 2. backpressure on the virtual clock ------------------------------------------------------------------
async def _record(
    system_file: Path, path: Path, seconds: float, *, stall: float = 0.0, backpressure: bool = True, **options: Any
) -> tuple[dict[str, Any], Recorder]:
    """A virtual-clock run of `seconds` recorded in process; the writer SIGSTOPped until virtual time has been
    held for it (the queue filled while it could not read), or `stall` s of wall time at most: a fixed stall
    was too short on a loaded machine, where the run made too few data in it to fill the pipe and the queue."""
    system = load_system(system_file)
    service = SystemService(system)
    rec = Recorder(service, path, clock="virtual", **options)
    rec.backpressure = backpressure
    await rec.start()
    await system.start()
    service.started()
    if stall:
        assert rec.sink is not None
        pid = rec.sink._proc.pid
        os.kill(pid, signal.SIGSTOP)
        resumed = threading.Event()

        def resume_when_held() -> None:
            deadline = time.monotonic() + stall
            while rec.held == 0 and time.monotonic() < deadline and not resumed.wait(0.01):
                pass
            os.kill(pid, signal.SIGCONT)

        timer = threading.Thread(target=resume_when_held, daemon=True)
        timer.start()
    try:
        await asyncio.sleep(seconds)
        stats = await rec.stop()
    finally:
        if stall:
            resumed.set()
            timer.join()
            with contextlib.suppress(ProcessLookupError):  # it ended with the recording
                os.kill(pid, signal.SIGCONT)
        await service.close()
        await system.stop()
    return stats, rec


def _lossless(stats: dict[str, Any], path: Path) -> None:
    assert stats["dropped"] == 0 and stats["changes_dropped"] == 0, stats
    chans = stats["channels"].values()
    assert all(c["queued"] == c["written"] for c in chans), stats
    recorded = sum(c["written"] for c in chans)
    assert recorded > 0
    assert sum(1 for _, c, _m in read_messages(path) if not c.topic.startswith(("/foxglove", "/tf", "/rtcpy"))) == (
        recorded
    )


def test_a_long_virtual_recording_with_foxglove_channels_loses_nothing(vrun: Any, tmp_path: Path) -> None:
    """The avoid system on the virtual clock with the Foxglove channels (the feeder's derivations are its
    slowest part) and a small queue (64): the writer falls behind, virtual time is held until it catches up,
    and not a datum is dropped (before: 1901 of a 60 s run with the default queue, obstacle and state included)."""
    path = tmp_path / "fg.mcap"
    stats, rec = vrun(_record(AVOID, path, 20.0, derived=True, max_queue=64))
    _lossless(stats, path)
    assert rec.held > 0 and json.loads(_metadata(path)["rtcpy.recording"]["stats"])["held"] == rec.held
    assert any(c.topic.startswith("/foxglove/scan") for _, c, _m in read_messages(path))


def test_without_backpressure_the_same_run_drops(vrun: Any, tmp_path: Path) -> None:
    """The control of the test above: the same run and queue with the hold switched off drops (counted)."""
    stats, rec = vrun(_record(AVOID, tmp_path / "drop.mcap", 20.0, derived=True, max_queue=64, backpressure=False))
    assert stats["dropped"] > 0 and rec.held == 0


def test_a_stopped_writer_on_the_virtual_clock_loses_nothing(vrun: Any, tmp_path: Path) -> None:
    """The avoid system's writer process SIGSTOPped until more data than the pipe and the default queue hold
    have come (30 s of wall time at most): virtual time waits for it (before: 8480 data dropped for a 3 s stop)."""
    path = tmp_path / "stopped.mcap"
    stats, rec = vrun(_record(AVOID, path, 20.0, stall=30.0))
    _lossless(stats, path)
    assert rec.held > 0


# -- 3. changes offered to a full queue --------------------------------------------------------------------
def test_a_change_offered_to_a_full_queue_is_counted_and_shown(tmp_path: Path) -> None:
    """A runtime change the full queue cannot take is `changes_dropped`, in `stats()["dropped"]`, in the
    closing record and in `rtcpy info`'s Dropped line (it was lost uncounted)."""
    from rtcpy.record.info import format_info

    path = tmp_path / "changes.mcap"
    sink = McapSink(path, max_queue=1)
    ch = sink.channel("A0.out", RTC.TimedDouble)
    assert sink.put(ch, 1, 1, schema.encode(RTC.TimedDouble(RTC.Time(0, 0), 1.0)))  # before begin: full
    sink.change(2, {"kind": "state", "instance": "A0", "state": "ERROR"})
    sink.begin({})
    stats = sink.close()
    assert not any(c.topic == "/rtcpy/changes" for _, c, _m in read_messages(path))
    assert stats["changes"] == 1 and stats["changes_dropped"] == 1 and stats["dropped"] == 1
    assert json.loads(_metadata(path)["rtcpy.recording"]["stats"])["changes_dropped"] == 1
    assert "Dropped:           1 (changes 1)" in format_info(info(path))


# -- 4. the acks are read through a buffer -----------------------------------------------------------------
def _reads() -> int:
    """read(2) calls of this process so far, every thread's (`/proc/self/io` syscr)."""
    for line in Path("/proc/self/io").read_text().splitlines():
        if line.startswith("syscr:"):
            return int(line.split()[1])
    raise AssertionError("no syscr in /proc/self/io")


@pytest.mark.skipif(not Path("/proc/self/io").exists(), reason="counting reads needs /proc/self/io (Linux)")
def test_the_acks_are_read_a_buffer_at_a_time(tmp_path: Path) -> None:
    """60,000 messages on 600 channels: the writer's acks (a line per chunk naming each channel, ~10 kB) were
    read one byte per read(2), 78,366 reads; now a buffer at a time (307 in all when measured)."""
    sink = McapSink(tmp_path / "acks.mcap", poll=0.05, max_queue=60_000)
    chs = [sink.channel(f"S{i}.out", RTC.TimedDouble) for i in range(600)]
    sink.begin({})
    data = schema.encode(RTC.TimedDouble(RTC.Time(0, 0), 1.0))
    before = _reads()
    for k in range(100):
        for ch in chs:
            assert sink.put(ch, k, k, data)
        time.sleep(0.005)
    stats = sink.close()
    reads = _reads() - before
    acked = sum(c["written"] for c in stats["channels"].values())
    assert acked == 60_000 and stats["dropped"] == 0
    assert reads < 2_000, f"{reads} read(2) calls for the acks of 60,000 messages"


# -- 6. a bounded close that never closes a pipe being written ---------------------------------------------
class _PipeSpy:
    """The writer's pipe, noting whether the feeder thread was alive when it was closed."""

    def __init__(self, pipe: Any, sink: McapSink) -> None:
        self.pipe, self.feeder = pipe, sink._thread
        self.feeder_alive_at_close: bool | None = None

    def fileno(self) -> int:
        return int(self.pipe.fileno())

    def close(self) -> None:
        self.feeder_alive_at_close = self.feeder is not None and self.feeder.is_alive()
        self.pipe.close()


def _blocked(sink: McapSink, ch: Any, n: int, size: int) -> None:
    """`n` data of `size` bytes queued with the writer SIGSTOPped, once the feeder is stuck on the pipe."""
    os.kill(sink._proc.pid, signal.SIGSTOP)
    data = schema.encode(RTC.TimedOctetSeq(RTC.Time(0, 0), bytes(size)))
    for i in range(n):
        assert sink.put(ch, i, i, data)
    deadline = time.monotonic() + 30
    while sink.bytes_out == 0 and time.monotonic() < deadline:  # the feeder took its first batch
        time.sleep(0.01)
    time.sleep(0.2)  # and is in os.write on the full pipe


def test_a_stuck_feeder_gets_its_writer_killed_before_the_pipe_is_closed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The writer takes nothing (SIGSTOP) and the feeder is in os.write at close: the writer is killed and
    reaped, the feeder's write fails and it ends, and only then is the pipe closed (its fd, closed under a
    writing thread, could be reused by another file); the close ends, raising what was lost."""
    from rtcpy.record import recorder

    monkeypatch.setattr(recorder, "CLOSE_TIMEOUT", 0.3)
    sink = McapSink(tmp_path / "stuck.mcap", poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedOctetSeq)
    sink.begin({})
    spy = sink._pipe = _PipeSpy(sink._pipe, sink)  # type: ignore[assignment]
    _blocked(sink, ch, 64, 64 * 1024)
    with pytest.raises(recorder.RecorderError, match="did not take the data"):
        sink.close()
    assert spy.feeder_alive_at_close is False
    assert sink._proc.returncode == -signal.SIGKILL
    c = sink.stats()["channels"]["A0.out"]
    assert c["queued"] == 64 and c["queued"] == c["written"] + c["dropped_write"]


def test_an_abandon_stops_the_feeder_between_two_writes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A forced stop while the feeder hands a 1 MiB batch to a 64 KiB pipe: it stops after the write it is
    in (at most `WRITE` bytes more), not after the whole batch; the writer, whose stream ends inside a frame,
    finishes the file with the frames it got whole, and every datum is written or counted lost."""
    from rtcpy.record import recorder

    monkeypatch.setattr(recorder, "PIPE_SIZE", 1 << 16)
    path = tmp_path / "torn.mcap"
    sink = McapSink(path, poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedOctetSeq)
    sink.begin({})
    _blocked(sink, ch, 1024, 4096)
    sink.abandon()
    os.kill(sink._proc.pid, signal.SIGCONT)
    stats = sink.close()
    c = stats["channels"]["A0.out"]
    assert stats["forced"] and sink._torn
    assert c["queued"] == 1024 and c["queued"] == c["written"] + c["dropped_write"]
    assert c["written"] <= (recorder.PIPE_SIZE + 2 * recorder.WRITE) // 4096  # the pipe, the last write: no batch
    d = info(path)
    assert not d["truncated"] and d["messages"] == c["written"]


# -- 7. the smaller bounds ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "option, value, bound",
    [
        ("flush_interval", 0.0, r"flush_interval 0.0 s: must be in \[0.01, 60\]"),
        ("flush_interval", 61.0, r"must be in \[0.01, 60\]"),
        ("max_queue", 0, r"max_queue 0: must be in \[1, 1048576\]"),
        ("chunk_size", 10, r"chunk_size 10 bytes: must be in \[1024, 67108864\]"),
        ("max_queue_bytes", _writer.MAX_FRAME, rf"must be in \(0, {_writer.MAX_FRAME - _writer.MESSAGE.size}\]"),
    ],
)
def test_the_sinks_options_are_bounded_and_the_bound_named(tmp_path: Path, option: str, value: Any, bound: str) -> None:
    """flush_interval 0 had the writer process poll its pipe without rest (a core); the byte budget's message
    named MAX_FRAME where the bound is MAX_FRAME − the message header. Refused before the file is made."""
    with pytest.raises(ValueError, match=bound):
        McapSink(tmp_path / "x.mcap", **{option: value})
    assert not (tmp_path / "x.mcap").exists()


def test_an_oversized_derived_message_costs_that_message_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A derived JSON message longer than the writer's frame bound would have ended the writer (the whole
    recording); it is dropped and counted in `derive_errors`, the others of the same datum are written.
    (The bound is lowered for the test: the writer's real one is 64 MiB.)"""
    path = tmp_path / "derived.mcap"
    sink = McapSink(path, poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedDouble)

    def fn(value: Any) -> list[tuple[str, dict[str, Any]]]:
        return [("/big", {"message": "x" * 4096}), ("/small", {"message": str(value.data)})]

    sink.derive(ch, RTC.TimedDouble, fn, {"/big": "foxglove.Log", "/small": "foxglove.Log"})
    sink.begin({})
    monkeypatch.setattr(_writer, "MAX_FRAME", 1024 + _writer.MESSAGE.size)
    for i in range(3):
        assert sink.put(ch, i, i, schema.encode(RTC.TimedDouble(RTC.Time(0, 0), float(i))))
    stats = sink.close()
    topics = [c.topic for _, c, _m in read_messages(path)]
    assert stats["derive_errors"] == 3 and stats["failed"] is None
    assert topics.count("/small") == 3 and "/big" not in topics and topics.count("A0.out") == 3


def test_a_snapshot_that_fails_after_begin_closes_the_file(
    vrun: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """`Recorder.start`'s first look at the instances fails after the file was begun: the file is closed
    (closing record, footer) and the writer process ends, instead of an open file and a live writer."""
    path = tmp_path / "snap.mcap"

    async def main() -> McapSink:
        system = load_system(PIPELINE)
        service = SystemService(system)
        rec = Recorder(service, path, clock="virtual")

        async def broken(*args: Any, **kwargs: Any) -> dict[str, Any]:
            raise RuntimeError("the look failed")

        rec._take_snapshot = broken  # type: ignore[method-assign]
        sinks: list[McapSink] = []
        real = McapSink.begin

        def begin(self: McapSink, metadata: dict[str, dict[str, str]]) -> None:
            sinks.append(self)
            real(self, metadata)

        monkeypatch.setattr(McapSink, "begin", begin)
        with pytest.raises(RuntimeError, match="the look failed"):
            await rec.start()
        await service.close()
        return sinks[0]

    sink = vrun(main())
    assert sink._proc.returncode == 0 and sink._pipe is None
    assert not info(path)["truncated"] and "rtcpy.recording" in _metadata(path)
