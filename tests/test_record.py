"""Recording (rtcpy.record): the file's bytes as MCAP's spec and readers see them, in process on the virtual
clock, through the control socket, and after a recorder was killed."""

from __future__ import annotations

import asyncio
import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from mcap.reader import make_reader

from rtcpy import cdr, load_system
from rtcpy._jsonable import jsonable
from rtcpy._system.service import SystemService
from rtcpy.record import schema
from rtcpy.record.info import RecordingError, format_info, info, read_messages
from rtcpy.record.recorder import McapSink, Recorder, RecorderError
from rtcpy_idl import IIS, RTC

from . import zygote
from .running import child_env, running_system

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "systems" / "examples" / "pipeline.yaml"

int32 = st.integers(-(2**31), 2**31 - 1)
time_st = st.builds(RTC.Time, st.integers(0, 2**32 - 1), st.integers(0, 999_999_999))


# -- the message encoding ----------------------------------------------------------------------------------
@given(time_st, st.lists(int32, max_size=300))
def test_cdr_message_is_the_encapsulation_header_then_openrtms_body(tm: Any, ranges: list[int]) -> None:
    """MCAP's `cdr`: 00 01 00 00 (CDR_LE), then the XCDR1 body aligned from after the header; OpenRTM's raw
    body is aligned from its own start, so the message is exactly header + body, and decodes back."""
    v = RTC.TimedLongSeq(tm, np.asarray(ranges, dtype="i4"))
    data = schema.encode(v)
    assert data[:4] == b"\x00\x01\x00\x00"
    assert data[4:] == cdr.encode(v, "little")
    back = schema.decode(RTC.TimedLongSeq, data)
    assert back.tm == tm and back.data.tolist() == ranges
    big = b"\x00\x00\x00\x00" + cdr.encode(v, "big")
    assert schema.decode(RTC.TimedLongSeq, big).data.tolist() == ranges


def test_a_message_without_the_plain_cdr_header_is_refused() -> None:
    body = cdr.encode(RTC.TimedLong(RTC.Time(1, 2), 3), "little")
    with pytest.raises(cdr.CdrError, match="encapsulation header 00070000"):
        schema.decode(RTC.TimedLong, b"\x00\x07\x00\x00" + body)  # XCDR2 is not what we write


def test_omgidl_schema_declares_every_struct_used_dependencies_first() -> None:
    name, text = schema.omgidl(IIS.TimedPose2D)
    assert name == "IIS::TimedPose2D"
    lines = text.splitlines()
    assert lines[-1].startswith("module IIS { struct TimedPose2D {")
    order = [ln.split("struct ")[1].split(" ")[0] for ln in lines]
    assert order.index("Time") < order.index("TimedPose2D")
    assert order.index("Point2D") < order.index("Pose2D") < order.index("TimedPose2D")


# JSON keeps every double but a NaN's payload bits: the socket's NaN is the canonical one
finite = st.floats(allow_nan=True, allow_infinity=True).map(lambda x: math.nan if math.isnan(x) else x)


@given(time_st, st.lists(finite, max_size=50), st.lists(st.tuples(finite, finite, finite), max_size=20))
@settings(max_examples=60)
def test_json_of_the_control_socket_rebuilds_the_same_cdr(tm: Any, xs: list[float], circles: list[Any]) -> None:
    """`rtcpy record` through the socket gets JSON; rebuilt as the IDL type, it encodes to the same bytes."""
    for v in (
        RTC.TimedDoubleSeq(tm, np.asarray(xs, dtype="f8")),
        RTC.TimedObstacles.from_xyr(np.asarray(circles, dtype=float).reshape(-1, 3), tm),
    ):
        again = schema.from_jsonable(type(v), json.loads(json.dumps(jsonable(v))))
        assert schema.encode(again) == schema.encode(v)


def test_publish_time_is_the_datums_tm() -> None:
    assert schema.publish_time_ns(RTC.TimedLong(RTC.Time(3, 250), 0), 7) == 3_000_000_250
    assert schema.publish_time_ns(object(), 7) == 7


# -- the recorder in process ---------------------------------------------------------------------------------
async def _record_pipeline(path: Path, ports: list[str] | None, seconds: float, **kw: Any) -> dict[str, Any]:
    system = load_system(PIPELINE)
    service = SystemService(system)
    await system.start()
    service.started()
    rec = Recorder(service, path, ports, clock="virtual", **kw)
    await rec.start()
    await asyncio.sleep(seconds / 2)
    await service.handle("conf", {"instance": "Scaler0", "action": "set", "param": "gain", "value": 3.0})
    await service.handle("deact", {"instance": "Recorder0"})
    # past the next full poll of changes (every 1 s, exactly on the virtual clock: one that falls at the very
    # instant of `stop` may or may not run first)
    await asyncio.sleep(seconds / 2 + 0.05)
    stats = await rec.stop()
    await service.close()
    await system.stop()
    return stats


def test_recording_in_process_every_datum_with_clock_and_tm(vrun: Any, tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    stats = vrun(_record_pipeline(path, None, 2.0))
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {"Source0.out", "Scaler0.out", "/rtcpy/changes"}
        for t in ("Source0.out", "Scaler0.out"):
            sch = summary.schemas[topics[t].schema_id]
            assert (sch.name, sch.encoding, topics[t].message_encoding) == ("RTC::TimedDouble", "omgidl", "cdr")
            assert b"struct TimedDouble { RTC::Time tm; double data; };" in sch.data
        source, scaled, changes = [], [], []
        for _, ch, msg in reader.iter_messages(log_time_order=True):
            if ch.topic == "/rtcpy/changes":
                changes.append(json.loads(msg.data))
                continue
            v = schema.decode(RTC.TimedDouble, msg.data)
            assert msg.publish_time == v.tm.sec * 1_000_000_000 + v.tm.nsec
            (source if ch.topic == "Source0.out" else scaled).append((msg.log_time, v.data))
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    # 20 Hz for 2 s of the virtual clock: ~40 data, consecutive (step 1) from the first seen: none lost
    first = source[0][1]
    assert [v for _, v in source] == [first + i for i in range(len(source))]
    assert 38 <= len(source) <= 41 and stats["channels"]["Source0.out"]["queued"] == len(source)
    times = [t for t, _ in source]
    assert times == sorted(times) and all(abs((b - a) - 50_000_000) < 1_000 for a, b in itertools.pairwise(times))
    assert stats["dropped"] == 0
    kinds = {(c["kind"], c["instance"]) for c in changes}
    assert ("config", "Scaler0") in kinds and ("state", "Recorder0") in kinds
    state = next(c for c in changes if c["kind"] == "state")
    assert (state["was"], state["value"]) == ("ACTIVE", "INACTIVE")
    assert meta["rtcpy"]["clock"] == "virtual" and meta["rtcpy"]["system"] == "pipeline"
    assert meta["system_file"]["text"] == PIPELINE.read_text()
    assert json.loads(meta["configuration"]["Scaler0"])["active_set"] == "default"
    assert json.loads(meta["rtcpy.recording"]["stats"])["dropped"] == 0


async def _recording_changes(path: Path, during: Any) -> Any:
    """The pipeline system recorded (Scaler0.out) on the virtual clock while `during(service, recorder)` runs;
    the system, stopped."""
    system = load_system(PIPELINE)
    service = SystemService(system)
    await system.start()
    service.started()
    rec = Recorder(service, path, ["Scaler0.out"], clock="virtual")
    await rec.start()
    await during(service, rec)
    await rec.stop()
    await service.close()
    await system.stop()
    return system


def test_the_last_changes_before_stop_are_recorded(vrun: Any, tmp_path: Path) -> None:
    """A state change and a value set just before `stop` (before the next poll) are in the file: `stop`
    looks once more."""
    path = tmp_path / "run.mcap"

    async def changes(service: SystemService, rec: Recorder) -> None:
        await asyncio.sleep(0.33)  # three polls: nothing changed
        await service.handle("deact", {"instance": "Recorder0"})
        await service.handle("conf", {"instance": "Scaler0", "action": "set", "param": "gain", "value": 3.0})

    vrun(_recording_changes(path, changes))
    changes = [json.loads(m.data) for _, c, m in read_messages(path) if c.topic == "/rtcpy/changes"]
    assert {(c["kind"], c["instance"]) for c in changes} == {("state", "Recorder0"), ("config", "Scaler0")}


def test_a_state_shorter_than_a_poll_is_recorded_as_it_happens(vrun: Any, tmp_path: Path) -> None:
    """deact then act at one instant, between two polls: the polls (every 0.1 s) saw ACTIVE before and after,
    and the file held no change. States are recorded as they are set, in order, at their time."""
    path = tmp_path / "run.mcap"

    async def changes(service: SystemService, rec: Recorder) -> None:
        await asyncio.sleep(0.33)
        await service.handle("deact", {"instance": "Recorder0"})
        await service.handle("act", {"instance": "Recorder0"})
        await asyncio.sleep(0.33)

    system = vrun(_recording_changes(path, changes))
    assert all(not c.change_listeners for c in system.components.values())  # the recorder stopped listening
    changes = [(m.log_time, json.loads(m.data)) for _, c, m in read_messages(path) if c.topic == "/rtcpy/changes"]
    states = [(c["instance"], c["was"], c["value"]) for _, c in changes if c["kind"] == "state"]
    assert states == [("Recorder0", "ACTIVE", "INACTIVE"), ("Recorder0", "INACTIVE", "ACTIVE")]
    assert len({t for t, c in changes if c["kind"] == "state"}) == 1


def test_closing_the_file_takes_no_virtual_time(vrun: Any, tmp_path: Path) -> None:
    """The writer thread closes the file off the loop; on the virtual clock no cycle may run meanwhile, or the
    system goes on after its recording ended: a state change there was in the live report and not in the
    file (`states` of the two reports differed in 1 of 4 runs of test_record_play under load)."""
    path = tmp_path / "run.mcap"

    async def run() -> tuple[float, float, int, int]:
        system = load_system(PIPELINE)
        service = SystemService(system)
        await system.start()
        service.started()
        rec = Recorder(service, path, ["Source0.out"], clock="virtual")
        await rec.start()
        # between two cycles (20 Hz): at 1.0 s exactly, the cycle due then and this task are due together, and
        # which runs first is the timer heap's accident (it changed when the recorder's start scheduled fewer)
        await asyncio.sleep(1.01)
        loop = asyncio.get_running_loop()
        source = system.components["Source0"]
        t0, n0 = loop.time(), source.ports["out"].connectors[0].stats.written
        await rec.stop()
        t1, n1 = loop.time(), source.ports["out"].connectors[0].stats.written
        await service.close()
        await system.stop()
        return t0, t1, n0, n1

    t0, t1, n0, n1 = vrun(run())
    assert n0 == 21
    assert (t1, n1) == (t0, n0), f"{n1 - n0} cycles ran in {t1 - t0:.3f} s of virtual time while the file closed"


def test_a_failing_derivation_costs_its_message_only(tmp_path: Path) -> None:
    """Any exception of a Foxglove derivation (here a ZeroDivisionError and an AttributeError) is counted and
    the recording goes on: every datum written, the derived channel has the messages that worked."""
    sink = McapSink(tmp_path / "d.mcap")
    ch = sink.channel("A0.out", RTC.TimedLong)

    def derive(v: Any) -> list[tuple[str, Any]]:
        if v.data % 3 == 1:
            return [("/d", {"x": 1 / 0})]
        if v.data % 3 == 2:
            return [("/d", {"x": v.nothing})]
        return [("/d", {"x": v.data})]

    sink.derive(ch, RTC.TimedLong, derive, {"/d": "foxglove.Log"})
    sink.begin({})
    for i in range(30):
        assert sink.put(ch, i, i, schema.encode(RTC.TimedLong(RTC.Time(0, 0), i)))
    stats = sink.close()
    assert stats["derive_errors"] == 20 and stats["channels"]["A0.out"]["written"] == 30
    got = [json.loads(m.data)["x"] for _, c, m in read_messages(tmp_path / "d.mcap") if c.topic == "/d"]
    assert got == list(range(0, 30, 3))


def test_only_the_ports_asked_for_and_never_an_inport(vrun: Any, tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    vrun(_record_pipeline(path, ["Scaler0.out"], 0.5))
    assert [c["topic"] for c in info(path)["channels"]] == ["/rtcpy/changes", "Scaler0.out"]

    async def inport() -> None:
        system = load_system(PIPELINE)
        with pytest.raises(RecorderError, match="Recorder0.inp is not an OutPort"):
            await Recorder(SystemService(system), tmp_path / "x.mcap", ["Recorder0.inp"]).start()

    vrun(inport())
    assert not (tmp_path / "x.mcap").exists()


def test_a_full_queue_drops_and_counts_never_blocks(tmp_path: Path) -> None:
    """The disk cannot keep up (the writer thread has not taken anything): `put` returns at once, False."""
    sink = McapSink(tmp_path / "slow.mcap", max_queue=3)
    ch = sink.channel("A0.out", RTC.TimedLong)
    data = schema.encode(RTC.TimedLong(RTC.Time(0, 0), 1))
    taken = [sink.put(ch, i, i, data) for i in range(10)]  # with no thread to take them: it cannot wait
    assert taken == [True] * 3 + [False] * 7 and len(sink._queue) == 3
    sink.begin({})
    stats = sink.close()
    assert stats["channels"]["A0.out"]["dropped_queue"] == 7 and stats["dropped"] == 7
    assert info(tmp_path / "slow.mcap")["messages"] == 3


def test_a_byte_budget_bounds_the_queue_too(tmp_path: Path) -> None:
    sink = McapSink(tmp_path / "big.mcap", max_queue_bytes=10_000)
    ch = sink.channel("A0.out", RTC.TimedLongSeq)
    data = schema.encode(RTC.TimedLongSeq(RTC.Time(0, 0), np.zeros(1081, dtype="i4")))  # 4332 bytes
    assert [sink.put(ch, i, i, data) for i in range(4)] == [True, True, False, False]
    sink.begin({})
    assert sink.close()["dropped"] == 2


@given(st.lists(st.integers(0, 3000), min_size=1, max_size=400), st.integers(1, 200_000))
@settings(max_examples=15, deadline=None)
def test_the_byte_budget_is_an_exact_account(
    tmp_path_factory: pytest.TempPathFactory, sizes: list[int], budget: int
) -> None:
    """Producer-only `bytes_in`, thread-only `bytes_out`: while the thread writes, what is queued never passes
    the budget, and at the end in = out = the bytes of the messages taken (no drift from racing updates)."""
    sink = McapSink(tmp_path_factory.mktemp("b") / "b.mcap", max_queue_bytes=budget, flush_interval=0.01)
    ch = sink.channel("A0.out", RTC.TimedOctetSeq)
    sink.begin({})
    taken = 0
    for i, n in enumerate(sizes):
        data = schema.encode(RTC.TimedOctetSeq(RTC.Time(0, 0), np.zeros(n, dtype="u1")))
        if sink.put(ch, i, i, data):
            taken += len(data)
        assert sink.bytes_in - sink.bytes_out <= budget
    stats = sink.close()
    assert sink.bytes_in == sink.bytes_out == taken
    assert stats["channels"]["A0.out"]["written"] == stats["channels"]["A0.out"]["queued"]


def test_an_unwritable_file_is_one_error(tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match="cannot write"):
        McapSink(tmp_path / "no" / "such" / "dir.mcap")


def test_an_existing_file_is_never_overwritten(vrun: Any, tmp_path: Path) -> None:
    """`--record systems/x.yaml` once destroyed the system file: the recorder opens exclusively."""
    victim = tmp_path / "x.yaml"
    victim.write_text(PIPELINE.read_text())
    with pytest.raises(RecorderError, match="exists: a recording never overwrites"):
        McapSink(victim)

    async def record() -> None:
        system = load_system(PIPELINE)
        with pytest.raises(RecorderError, match="exists"):
            await Recorder(SystemService(system), victim).start()

    vrun(record())
    assert victim.read_text() == PIPELINE.read_text()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rtcpy",
            "run",
            str(PIPELINE),
            "--headless",
            "--clock",
            "virtual",
            "--duration",
            "1",
            "--record",
            str(victim),
        ],
        env=_env(tmp_path),
        capture_output=True,
        text=True,
    )
    assert r.returncode == 1 and "exists: a recording never overwrites" in r.stderr and "Traceback" not in r.stderr
    assert victim.read_text() == PIPELINE.read_text()


def _limited(size: int) -> Any:
    """A preexec_fn: the child may write files of at most `size` bytes (RLIMIT_FSIZE: writes fail with EFBIG;
    Python ignores SIGXFSZ)."""
    import resource

    return lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (size, size))


_DYING_WRITER = """
import json, sys, time
from rtcpy.record import schema
from rtcpy.record.recorder import McapSink, RecorderError
from rtcpy_idl import RTC
import numpy as np
if len(sys.argv) > 2:  # the ack thread slow to read the writer's last words, as a descheduled thread is (BW9)
    import rtcpy.record.recorder as recorder

    class SlowJson:
        def __getattr__(self, name):
            return getattr(json, name)

        @staticmethod
        def loads(line, *a, **k):
            if b'"error"' in line:
                time.sleep(float(sys.argv[2]))
            return json.loads(line, *a, **k)

    recorder.json = SlowJson()
sink = McapSink(sys.argv[1], chunk_size=2048, flush_interval=0.01, poll=0.0002)  # the thread looks at once
ch = sink.channel("A0.out", RTC.TimedLongSeq)
sink.begin({})
n = 0
while not sink._failed and n < 100000:  # until the file is full: every message waits until it is taken
    sink.put(ch, n, n, schema.encode(RTC.TimedLongSeq(RTC.Time(0, n), np.arange(n % 50 + 1, dtype="i4") * n)))
    n += 1
    while sink._queue and not sink._failed:
        time.sleep(0.0002)
for i in range(5):  # after the writer died: counted, not queued for nobody
    sink.put(ch, n + i, n + i, bytes(4))
try:
    sink.close()
    print(json.dumps({"error": None}))
except RecorderError as e:
    print(json.dumps({"error": str(e), "stats": sink.stats()}))
"""


@pytest.mark.parametrize("ack_delay", [(), ("0.3",)], ids=["", "slow_acks"])
def test_when_the_writer_thread_dies_every_datum_is_counted(tmp_path: Path, ack_delay: tuple[str, ...]) -> None:
    """The file reaches its size limit while the thread writes: the data of the chunk in progress, the rest of
    the queue and every datum after are `dropped_write`, queued = written + dropped_write, and `written` is
    what a reader gets from the file; close raises one line, naming the file's error, and closes the file. Also
    when the ack thread reads the writer's error line late (0.3 s: before the fix, the feeder's broken pipe
    said "the writer process ended with status 1" first, and that was kept)."""
    path = tmp_path / "full.mcap"
    r = subprocess.run(
        [sys.executable, "-c", _DYING_WRITER, str(path), *ack_delay],
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        preexec_fn=_limited(20_000),
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["error"] is not None and "File too large" in out["error"] and "not written" in out["error"]
    ch = out["stats"]["channels"]["A0.out"]
    assert ch["dropped_write"] >= 5 and ch["written"] > 0
    assert ch["queued"] == ch["written"] + ch["dropped_write"]
    readable = [m for _, c, m in read_messages(path) if c.topic == "A0.out"]
    # a chunk whose message index did not fit may still be read: written ≤ readable ≤ written + its messages
    assert ch["written"] <= len(readable) <= ch["queued"]  # (its data are counted as not written)
    assert f"{ch['dropped_write']} of {ch['queued']} data not written" in out["error"]


@pytest.mark.parametrize("limit", [300, 6000])
def test_a_recording_that_fails_makes_the_run_exit_1(tmp_path: Path, limit: int) -> None:
    """300 bytes: the start-up metadata do not fit (one line, the system never starts); 6000: the file fills
    during the run. Either way `rtcpy run` exits 1 with one line and no traceback."""
    path = tmp_path / "run.mcap"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "rtcpy",
            "run",
            str(PIPELINE),
            "--headless",
            "--clock",
            "virtual",
            "--duration",
            "50",
            "--record",
            str(path),
        ],
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        preexec_fn=_limited(limit),
        timeout=120,
    )
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert "--record: writing" in r.stderr and "File too large" in r.stderr
    if limit > 300:
        assert "data not written" in r.stderr and "the recording failed" in r.stderr


# -- info --------------------------------------------------------------------------------------------------
def test_info_as_ros2_bag_info(vrun: Any, tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    vrun(_record_pipeline(path, None, 2.0))
    d = info(path)
    assert not d["truncated"] and 1.8 < d["duration_s"] <= 2.0
    src = next(c for c in d["channels"] if c["topic"] == "Source0.out")
    assert src["type"] == "RTC::TimedDouble" and 19 < src["rate_hz"] < 21
    text = format_info(d)
    assert "Source0.out" in text and "RTC::TimedDouble" in text and "system_file:" in text


def test_rtcpy_print_reads_a_recording(vrun: Any, tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    vrun(_record_pipeline(path, None, 1.0))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    base = [sys.executable, "-m", "rtcpy", "print"]
    r = subprocess.run(
        [*base, "Source0.out", "--from", str(path), "--json", "-n", "3"], env=env, capture_output=True, text=True
    )
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    first = next(schema.decode(RTC.TimedDouble, m.data) for _, _, m in read_messages(path, ["Source0.out"]))
    assert r.returncode == 0 and [x["data"] for x in lines] == [first.data, first.data + 1, first.data + 2]
    assert lines[0]["tm"] == {"sec": first.tm.sec, "nsec": first.tm.nsec}
    r = subprocess.run([*base, "Nobody0.out", "--from", str(path)], env=env, capture_output=True, text=True)
    assert r.returncode == 1 and "has no channel Nobody0.out" in r.stderr


# -- out of process ----------------------------------------------------------------------------------------
def _env(tmp_path: Path) -> dict[str, str]:
    """The children's environment: this tree, and a control directory of the test's own."""
    return child_env(tmp_path / "ctl")


def _messages_so_far(path: Path) -> int:
    """The messages a recording being written holds so far; 0 before its magic bytes are out (the file exists
    as soon as it is opened: under load, info() read it empty and the test failed on "not an MCAP file")."""
    try:
        return int(info(path)["messages"]) if path.exists() else 0
    except RecordingError:
        return 0


def _children(pid: int) -> list[int]:
    """The pids of the children of `pid` (Linux: /proc/PID/task/PID/children)."""
    return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


def test_a_killed_recorder_leaves_a_file_readers_open(tmp_path: Path) -> None:
    """SIGKILL mid-run of the system and its writer process: no footer, no summary; info and the reader get
    every message up to the last flushed chunk (the writer flushes at least every second)."""
    path = tmp_path / "killed.mcap"
    cmd = zygote.command("run", str(PIPELINE), "--headless", "--record", str(path))
    p = subprocess.Popen(cmd, env=_env(tmp_path), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and _messages_so_far(path) < 10:
            time.sleep(0.3)
    finally:
        writers = _children(zygote.pid_of(p)) if p.poll() is None else []
        for pid in writers:  # the writer first: the system's death alone lets it finish the file
            os.kill(pid, signal.SIGKILL)
        p.send_signal(signal.SIGKILL)
        p.wait()
    assert writers, "the recording has a writer process"
    d = info(path)
    assert d["truncated"] and d["messages"] >= 10
    values = [
        schema.decode(RTC.TimedDouble, m.data).data for _, c, m in read_messages(path) if c.topic == "Source0.out"
    ]
    assert len(values) >= 5 and values == [values[0] + i for i in range(len(values))]
    out = subprocess.run(
        zygote.command("info", str(path)),
        env=_env(tmp_path),
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "truncated" in out and "Source0.out" in out


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The pipeline running in its own process (real clock), for `rtcpy record` through its socket."""
    with running_system(PIPELINE, tmp_path_factory.mktemp("ctl"), "--duration", "120") as run:
        yield run


def test_rtcpy_record_against_a_running_system(pipeline: Any, tmp_path: Path) -> None:
    path = tmp_path / "remote.mcap"
    rec = [sys.executable, "-m", "rtcpy", "record", "-o", str(path), "--duration", "1.5", "Scaler0.out"]
    r = subprocess.run(rec, env=pipeline.env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "recorded" in r.stdout and "(0 dropped)" in r.stdout
    meta = info(path)["metadata"]
    # the metadata of `rtcpy run --record` (rtcpy.record.changes.start_metadata): the same records and keys
    assert set(meta) >= {"rtcpy", "system_file", "configuration", "rtcpy.recording"}
    assert set(meta["rtcpy"]) == {"version", "system", "system_file", "clock", "world", "log_time", "publish_time"}
    assert meta["rtcpy"]["system"] == "pipeline" and meta["rtcpy"]["world"] == ""
    assert Path(meta["rtcpy"]["system_file"]).resolve() == PIPELINE.resolve()
    assert meta["system_file"]["text"] == PIPELINE.read_text()
    assert "gain" in json.loads(meta["configuration"]["Scaler0"])["values"]
    values = [schema.decode(RTC.TimedDouble, m.data) for _, c, m in read_messages(path) if c.topic == "Scaler0.out"]
    assert len(values) >= 10
    assert all(math.isfinite(v.data) for v in values)
    data = [v.data for v in values]
    steps = {round(b - a, 9) for a, b in itertools.pairwise(data)}
    assert len(steps) == 1  # consecutive: none lost on the way (the scaler's gain times the source's step)


def test_rtcpy_record_refuses_an_inport(pipeline: Any, tmp_path: Path) -> None:
    rec = [sys.executable, "-m", "rtcpy", "record", "-o", str(tmp_path / "x.mcap"), "Recorder0.inp"]
    r = subprocess.run(rec, env=pipeline.env, capture_output=True, text=True)
    assert r.returncode == 1 and "Recorder0.inp is not an OutPort" in r.stderr
    kept = tmp_path / "kept.yaml"
    kept.write_text("name: mine\n")
    r = subprocess.run([*rec[:4], "-o", str(kept)], env=pipeline.env, capture_output=True, text=True)
    assert r.returncode == 1 and "exists: a recording never overwrites" in r.stderr
    assert kept.read_text() == "name: mine\n"


# -- bad files: one line each, never a traceback -----------------------------------------------------------
def _bad_recording(path: Path) -> None:
    """An MCAP file with a channel of a schema rtcpy does not know, and an IIS::TimedState message cut short."""
    from mcap.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        nope = w.register_schema(
            name="Nope::Type", encoding="omgidl", data=b"module Nope { struct Type { long x; }; };"
        )
        state = w.register_schema(
            name="IIS::TimedState", encoding="omgidl", data=schema.omgidl(IIS.TimedState)[1].encode()
        )
        a = w.register_channel(topic="A0.out", message_encoding="cdr", schema_id=nope)
        b = w.register_channel(topic="M0.state", message_encoding="cdr", schema_id=state)
        w.add_message(channel_id=a, log_time=1, publish_time=1, data=b"\x00\x01\x00\x00\x01\x00\x00\x00")
        w.add_message(channel_id=b, log_time=2, publish_time=2, data=b"\x00\x01\x00\x00\x01")
        w.finish()


def _rtcpy(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rtcpy", *args], env=_env(tmp_path), capture_output=True, text=True)


def _one_line(r: subprocess.CompletedProcess[str], code: int, words: str) -> None:
    assert r.returncode == code, r.stderr
    assert "Traceback" not in r.stderr and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_a_file_that_is_not_mcap_is_refused_not_truncated(tmp_path: Path) -> None:
    from rtcpy.record.info import RecordingError

    for bad in (PIPELINE, tmp_path / "empty.mcap"):
        if not bad.exists():
            bad.write_bytes(b"")
        with pytest.raises(RecordingError, match="is not an MCAP file"):
            info(bad)
        _one_line(_rtcpy(tmp_path, "info", str(bad)), 2, "is not an MCAP file")
    _one_line(_rtcpy(tmp_path, "print", "A0.out", "--from", str(PIPELINE)), 1, "is not an MCAP file")
    _one_line(_rtcpy(tmp_path, "report", str(PIPELINE), "-o", str(tmp_path / "r")), 2, "is not an MCAP file")


def test_an_unknown_schema_or_a_bad_message_is_one_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.mcap"
    _bad_recording(path)
    _one_line(_rtcpy(tmp_path, "print", "A0.out", "--from", str(path)), 1, "schema 'Nope::Type' is not an rtcpy type")
    _one_line(
        _rtcpy(tmp_path, "print", "M0.state", "--from", str(path)), 1, "M0.state at log time 2 ns does not decode"
    )
    _one_line(
        _rtcpy(tmp_path, "report", str(path), "-o", str(tmp_path / "r")), 2, "M0.state at 0.000 s does not decode"
    )
    assert "Nope::Type" in _rtcpy(tmp_path, "info", str(path)).stdout  # info shows it all the same
