"""Issue 12, breaker BR4: the stop of a recorded run (the system first, the recorder after, a bounded closing
look, a forced stop), `rtcpy record`'s refused streams (never silent) and the system file a recording stores
(the text the system loaded, served by the system, with an absolute path)."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from rtcpy import load_system
from rtcpy._core.component import LifeCycleState
from rtcpy._front import runner
from rtcpy._system.service import SystemService
from rtcpy.record.info import read_messages
from rtcpy.record.recorder import McapSink, Recorder, RecorderError
from rtcpy.record.remote import record_remote
from rtcpy_idl import RTC

from . import zygote
from .running import child_env
from .test_control_security import Served

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "systems" / "examples" / "pipeline.yaml"


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}


def _changes(path: Path) -> list[dict[str, Any]]:
    return [json.loads(m.data) for _, c, m in read_messages(path) if c.topic == "/rtcpy/changes"]


# -- 1. the stop order -------------------------------------------------------------------------------------
def test_a_recorded_run_is_deactivated_before_its_recording_closes(tmp_path: Path) -> None:
    """The recording ends with every instance INACTIVE (the recorder closed after the deactivation: before,
    it closed first and the system ran on while it did), and report.json's figures are of one instant: the
    cycles are rate · sim_time (20 Hz · 5 s), whatever the stop cost."""
    path, report = tmp_path / "run.mcap", tmp_path / "rep"
    r = subprocess.run(
        zygote.command(
            "run",
            str(PIPELINE),
            "--headless",
            "--clock",
            "virtual",
            "--duration",
            "5",
            "--record",
            str(path),
            "--report",
            str(report),
        ),
        env=child_env(tmp_path / "ctl"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    last: dict[str, str] = {}
    for ch in _changes(path):
        if ch["kind"] == "state":
            last[ch["instance"]] = ch["value"]
    assert last == {"Source0": "INACTIVE", "Scaler0": "INACTIVE", "Recorder0": "INACTIVE"}
    data = json.loads((report / "report.json").read_text())
    assert data["sim_time_s"] == pytest.approx(5.0, abs=0.06)
    assert abs(data["contexts"]["main"]["cycles"] - 20 * data["sim_time_s"]) <= 1
    assert data["stop_time_s"] >= 0
    assert "the stop took" in r.stderr


def test_deactivation_takes_one_context_lock_per_run_in_reverse_activation_order(vrun: Any) -> None:
    """900 instances one lock each took minutes on a saturated loop: the stop takes the context's cycle lock
    once for all the consecutive instances of that context."""

    async def main() -> tuple[int, list[str], int]:
        system = load_system(PIPELINE)
        await system.start()
        ec = system.contexts["main"]
        taken = 0
        original = ec.run_between_cycles

        async def counting(action: Any) -> Any:
            nonlocal taken
            taken += 1
            return await original(action)

        ec.run_between_cycles = counting  # type: ignore[method-assign]
        order: list[str] = []
        for c in system.components.values():
            c.on_deactivated = (lambda name: lambda ec_id: order.append(name))(c.instance_name)  # type: ignore[method-assign]
        n = await runner.deactivate_all(system)
        states = {c.lifecycle_state for c in system.components.values()}
        assert states == {LifeCycleState.INACTIVE}
        ec.run_between_cycles = original  # type: ignore[method-assign]
        await system.stop()
        return taken, order, n

    taken, order, n = vrun(main())
    assert (taken, n) == (1, 3)
    assert order == ["Source0", "Scaler0", "Recorder0"]  # activation_order reversed


def test_the_closing_look_is_bounded(vrun: Any, tmp_path: Path) -> None:
    """A closing look without budget gives every instance its `ls` row only (state, active set), counted as
    `unlooked` in the closing record; the last state changes are in the file all the same."""
    path = tmp_path / "run.mcap"

    async def main() -> dict[str, Any]:
        system = load_system(PIPELINE)
        service = SystemService(system)
        rec = Recorder(service, path, clock="virtual", close_look=0.0)
        await rec.start()
        await system.start()
        service.started()
        await asyncio.sleep(0.5)
        await runner.deactivate_all(system)
        stats = await rec.stop()
        await service.close()
        await system.stop()
        return stats

    stats = vrun(main())
    assert stats["unlooked"] == 3
    closing = json.loads(_metadata(path)["rtcpy.recording"]["stats"])
    assert closing["unlooked"] == 3 and closing["forced"] is False
    inactive = {c["instance"] for c in _changes(path) if c["kind"] == "state" and c["value"] == "INACTIVE"}
    assert inactive == {"Source0", "Scaler0", "Recorder0"}


def test_a_forced_stop_abandons_the_queue_counted_and_finishes_the_file(tmp_path: Path) -> None:
    """A second Ctrl-C: what is still queued is counted as `dropped_write`, the file is finished with what was
    written (closing record, footer), nothing is lost silently."""
    path = tmp_path / "run.mcap"
    sink = McapSink(path, poll=0.01)
    ch = sink.channel("A0.out", RTC.TimedDouble)
    sink.begin({})
    sink.abandon()  # the writer thread stops at once: the messages below stay queued
    sink._thread.join(5)  # type: ignore[union-attr]
    from rtcpy.record import schema

    for i in range(100):
        sink.put(ch, i, i, schema.encode(RTC.TimedDouble(RTC.Time(0, 0), float(i))))
    stats = sink.close()
    assert stats["forced"] is True
    assert stats["channels"]["A0.out"]["queued"] == 100
    assert stats["channels"]["A0.out"]["dropped_write"] == 100 and stats["channels"]["A0.out"]["written"] == 0
    assert stats["dropped"] == 100
    closing = json.loads(_metadata(path)["rtcpy.recording"]["stats"])  # the file has its summary
    assert closing["forced"] is True


# -- 2. refused streams are loud ---------------------------------------------------------------------------
def test_rtcpy_record_with_a_refused_stream_fails_loudly(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """A socket with one stream slot and two OutPorts: one channel gets no stream. Said at once (a warning),
    counted in the closing record (`failed` per channel, `failed_channels`), and a RecorderError (exit 1)."""
    path = tmp_path / "run.mcap"
    with Served(tmp_path / "ctl", PIPELINE, max_connections=2) as served:
        assert served.server.max_streams == 1
        with pytest.raises(RecorderError, match=r"1 of 2 channels got no data stream"):
            record_remote(served.path, path, None, duration=1.0, poll_interval=0.2)
    assert any("no data stream" in r.getMessage() and r.levelname == "WARNING" for r in caplog.records)
    closing = json.loads(_metadata(path)["rtcpy.recording"]["stats"])
    assert closing["failed_channels"] == 1
    failed = [t for t, c in closing["channels"].items() if c["failed"]]
    assert len(failed) == 1 and "too many streams" in closing["channels"][failed[0]]["failed"]


# -- 3. the system file the system loaded --------------------------------------------------------------------
def test_rtcpy_record_stores_the_text_the_system_loaded(tmp_path: Path) -> None:
    """The file at the path is changed after the system loaded it, and the recorder runs in another
    directory: the metadata hold the loaded text and the absolute path (before: the text now at the path,
    relative to the recorder's cwd, or "")."""
    system_file = tmp_path / "sys" / "pipe.yaml"
    system_file.parent.mkdir()
    text = PIPELINE.read_text().replace("scaler.conf", str(PIPELINE.parent / "scaler.conf"))
    system_file.write_text(text)
    path = tmp_path / "run.mcap"
    cwd = os.getcwd()
    os.chdir(system_file.parent)
    try:
        with Served(tmp_path / "ctl", Path("pipe.yaml")) as served:
            system_file.write_text("name: something_else\n")  # what is at the path now
            os.chdir(tmp_path)
            record_remote(served.path, path, ["Source0.out"], duration=0.5, poll_interval=0.2)
    finally:
        os.chdir(cwd)
    meta = _metadata(path)
    assert meta["system_file"]["text"] == text
    assert meta["system_file"]["name"] == str(system_file)
    assert meta["rtcpy"]["system_file"] == str(system_file)
    assert "error" not in meta["system_file"]


def test_a_system_built_in_code_says_why_it_has_no_text(vrun: Any, tmp_path: Path) -> None:
    from rtcpy._system.build import build_system
    from rtcpy._system.spec import SystemSpec

    spec = SystemSpec.model_validate(
        {
            "name": "coded",
            "contexts": {"main": {"type": "periodic", "rate": 10}},
            "components": {"S0": {"type": "ConstantSource"}},
        }
    )
    path = tmp_path / "run.mcap"

    async def main() -> None:
        system = build_system(spec)
        service = SystemService(system)
        rec = Recorder(service, path, clock="virtual")
        await rec.start()
        await rec.stop()

    vrun(main())
    meta = _metadata(path)["system_file"]
    assert meta["text"] == "" and meta["error"] == "built in code, from no file"


def test_rtcpy_record_queues_nothing_once_the_close_began(tmp_path: Path) -> None:
    """The stream threads kept putting while the sink closed: those data were counted `queued` (printed as
    recorded) and never written nor dropped (879 printed against 866 in the file). Every datum counted is now
    written or counted dropped, and the file holds what the counters say."""
    path = tmp_path / "run.mcap"
    with Served(tmp_path / "ctl", PIPELINE) as served:
        stats = record_remote(served.path, path, None, duration=1.0, poll_interval=0.2)
    from mcap.reader import make_reader

    in_file: dict[str, int] = {}
    with path.open("rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            in_file[channel.topic] = in_file.get(channel.topic, 0) + 1
    closing = json.loads(_metadata(path)["rtcpy.recording"]["stats"])["channels"]
    for topic, c in stats["channels"].items():
        assert c["queued"] > 0 and c["queued"] == c["written"] + c["dropped_write"], (topic, c)
        assert in_file.get(topic, 0) == c["written"] == closing[topic]["written"], (topic, c, in_file)
        assert c["queued"] == closing[topic]["queued"], (topic, c, closing[topic])  # what `rtcpy record` says
