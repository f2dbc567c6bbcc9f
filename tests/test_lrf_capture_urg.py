"""LRFCapture_URG against the simulated URG: over a real pty, TCP and the in-process stream.

No test sleeps for a fixed real time: on the real clock (pty, TCP) they poll with a bound (`until`), on the
virtual clock (the in-process stream) virtual seconds pass as fast as the work allows.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import rtcpy_components.lrf_capture_urg as lrf_module
from rtcpy import (
    ConfigurationError,
    DataFlowComponent,
    InPort,
    LifeCycleState,
    PeriodicExecutionContext,
    connect,
    describe_parameters,
    load_system,
    run,
    runtime_dir,
)
from rtcpy_components.hokuyo import scip
from rtcpy_components.hokuyo.simulated import URG_04LX, UTM_30LX, SimulatedURG
from rtcpy_components.hokuyo.transport import memory_pipe, open_stream, register_memory_device, unregister_memory_device
from rtcpy_components.lrf_capture_urg import LRFCapture_URG, steps_for_angles
from rtcpy_idl import RTC

from .conftest import ROOT

CONF = ROOT / "configs" / "config_lrf.conf"


class Sink(DataFlowComponent):
    inp = InPort(RTC.TimedLongSeq)

    def on_initialize(self) -> None:
        self.cycles = 0

    def on_execute(self, ec_id: int) -> None:
        self.cycles += 1


def world(t: float) -> np.ndarray:
    """Ranges that change with time, so a published scan can be matched to the simulator's."""
    return (np.arange(1081) * 3 + 100 + int(t * 40) % 7).astype(np.int64)


async def until(cond: Callable[[], Any], what: str, timeout: float = 10.0) -> Any:
    """Poll `cond` until it is true (returned) or `timeout` seconds pass (of the loop's clock: virtual or real;
    the bound only keeps a broken test from hanging)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while (got := cond()) in (None, False):
        if loop.time() > deadline:
            raise AssertionError(f"not within {timeout} s: {what}")
        await asyncio.sleep(0.01)
    return got


async def start(
    device: str, active_set: str = "mode0", *, wait: bool = True
) -> tuple[LRFCapture_URG, Sink, PeriodicExecutionContext]:
    """LRFCapture_URG0 → Sink0 in one 40 Hz context, activated; with `wait`, until the device is open."""
    lrf, sink = LRFCapture_URG("LRFCapture_URG0"), Sink("Sink0")
    lrf.configuration.load(CONF)
    lrf.configuration.set_override("device_port", device)
    lrf.active_set = active_set
    ec = PeriodicExecutionContext("main", 40)
    for c in (lrf, sink):
        ec.add_component(c)
        await c._initialize()
    connect(lrf.RangeData, sink.inp)
    await ec.startup()
    await ec.activate_component(lrf)
    await ec.activate_component(sink)
    await ec.start()
    if wait:
        await until(lambda: lrf.counters.device or lrf.lifecycle_state is LifeCycleState.ERROR, "device opened")
    return lrf, sink, ec


async def scan_of_length(sink: Sink, n: int, timeout: float = 10.0) -> RTC.TimedLongSeq:
    """The first published scan of n points."""

    def got() -> RTC.TimedLongSeq | None:
        scan = sink.inp.read_newest()
        return scan if scan is not None and scan.data.shape == (n,) else None

    return await until(got, f"a scan of {n} points", timeout)


async def stop(lrf: LRFCapture_URG, ec: PeriodicExecutionContext, sim: SimulatedURG | None = None) -> None:
    await ec.stop()
    await lrf._finalize()
    if sim is not None:
        await sim.close()


@pytest.mark.parametrize(
    ("set_name", "start_step", "end_step", "offset"),
    [("mode0", 0, 1080, -math.pi / 4), ("mode1", 180, 900, 0.0), ("mode2", 0, 1080, -math.pi / 4)],
)
def test_angle_mapping_seed_sets(set_name: str, start_step: int, end_step: int, offset: float) -> None:
    angles = {"mode0": (-90, 270), "mode1": (0, 180), "mode2": (-45, 225)}[set_name]
    r = steps_for_angles(UTM_30LX.params, *angles)
    assert (r.start, r.end, r.total) == (start_step, end_step, end_step - start_step + 1)
    assert r.offset == pytest.approx(offset)
    assert r.resolution == pytest.approx(2 * math.pi / 1440)


def test_angle_mapping_clamps_and_orders() -> None:
    r = steps_for_angles(URG_04LX.params, 300, -200)
    assert (r.start, r.end) == (44, 725)
    r = steps_for_angles(UTM_30LX.params, 90, 90)
    assert (r.start, r.end) == (540, 540) and r.offset == pytest.approx(math.pi / 2)


def test_over_a_real_pty_ranges_equal_simulator_and_set_switch_and_replug(tmp_path: Path) -> None:
    link = tmp_path / "urg0"

    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        slave = await sim.open_pty(link)
        assert link.is_symlink() and link.resolve() == slave.resolve()
        lrf, sink, ec = await start(str(link))
        assert lrf.lifecycle_state is LifeCycleState.ACTIVE, lrf.last_error
        got = await scan_of_length(sink, 1081)
        # the published scan is one the simulator produced at some instant
        base = np.arange(1081) * 3 + 100
        assert 0 <= int(got.data[0]) - 100 < 7 and np.array_equal(got.data - got.data[0] + 100, base)
        assert await lrf.LRF.call("getTotalScanPoints") == 1081
        assert await lrf.LRF.call("getOffsetFOV") == pytest.approx(-math.pi / 4)

        await lrf.activate_config_set("mode1")
        got = await scan_of_length(sink, 721)
        assert int(got.data[0]) - (180 * 3 + 100) in range(7)
        assert await lrf.LRF.call("getTotalScanPoints") == 721
        assert await lrf.LRF.call("getOffsetFOV") == pytest.approx(0.0)

        sim.unplug()
        assert not link.exists()
        await until(lambda: lrf._stream is None, "the loss noticed")
        published, cycles = lrf.counters.published, sink.cycles
        sink.inp.read_newest()
        await until(lambda: sink.cycles >= cycles + 10, "10 cycles")
        assert sink.inp.read_newest() is None and lrf.counters.published == published  # nothing while unplugged
        assert lrf.lifecycle_state is LifeCycleState.ACTIVE
        await sim.replug()
        got = await scan_of_length(sink, 721)
        assert lrf.counters.reconnects == 1 and lrf.lifecycle_state is LifeCycleState.ACTIVE
        await stop(lrf, ec, sim)

    run(main())


def test_tcp_ethernet_urg() -> None:
    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        port = await sim.open_tcp(port=0)
        lrf, sink, ec = await start(f"tcp://127.0.0.1:{port}")
        await scan_of_length(sink, 1081)
        await stop(lrf, ec, sim)

    run(main())


def test_faults_counted_never_crash_on_virtual_clock(vrun) -> None:
    async def main() -> None:
        sim = SimulatedURG(ranges=world, seed=3)
        register_memory_device("mem:urg-faults", sim.memory_stream)
        lrf, sink, ec = await start("mem:urg-faults")
        await asyncio.sleep(1.0)
        scans_before = lrf.counters.scans
        sim.inject("bad_checksum", 0.5)
        await asyncio.sleep(0.6)
        assert lrf.counters.checksum_errors >= 15
        sim.inject("garbage", 0.5)
        await asyncio.sleep(0.6)
        assert lrf.counters.garbage_bytes > 0 and lrf.counters.resyncs > 0
        sim.inject("silence", 1.5)
        await asyncio.sleep(2.0)
        assert lrf.counters.stalls >= 1 and lrf.counters.host_stalls == 0
        await asyncio.sleep(0.5)
        assert lrf.counters.scans > scans_before + 10 and lrf.lifecycle_state is LifeCycleState.ACTIVE
        got = sink.inp.read_newest()
        assert got is not None and got.data.shape == (1081,)
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:urg-faults")

    vrun(main())


def test_missing_device_goes_to_error_with_ports_tried_in_one_log_line(
    vrun, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    async def main() -> None:
        lrf, _, ec = await start(str(tmp_path / "nothing"), wait=False)
        with pytest.raises(RuntimeError, match="no sensor parameters yet"):
            lrf.LRF.implementation.getTotalScanPoints()
        await until(lambda: lrf.lifecycle_state is LifeCycleState.ERROR, "ERROR")
        assert "no URG found; ports tried" in (lrf.last_error or "") and "nothing" in (lrf.last_error or "")
        assert "rtcpy reset LRFCapture_URG0, then rtcpy act LRFCapture_URG0" in (lrf.last_error or "")
        await stop(lrf, ec)

    with caplog.at_level(logging.INFO, logger="rtcpy"):
        vrun(main())
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "\n" not in errors[0].getMessage() and errors[0].exc_info is None


def test_simulator_answers_with_valid_checksums_as_urg04(vrun) -> None:
    async def main() -> None:
        sim = SimulatedURG(URG_04LX)
        register_memory_device("mem:urg04", sim.memory_stream)
        reader, writer = await open_stream("mem:urg04")
        frames = scip.FrameReader()

        async def ask(cmd: bytes) -> scip.Response:
            writer.write(cmd + b"\n")
            while True:
                for f in frames.frames():
                    assert isinstance(f, scip.Response), f
                    if f.echo.encode() == cmd:
                        return f
                frames.feed(await reader.read(4096))

        assert scip.parse_params(await ask(b"PP")) == URG_04LX.params
        assert "URG-04LX" in scip.parse_info(await ask(b"VV"))["PROD"]
        assert (await ask(b"GD0044072501")).status == "02"  # laser off
        assert (await ask(b"BM")).status == "00"
        scan = scip.parse_scan(await ask(b"GD0044072501"))
        assert scan.ranges.shape == (682,)
        assert (await ask(b"MD0000100001000")).status == "04"  # beyond AMAX
        assert (await ask(b"XX")).status == "0E"
        writer.close()
        await sim.close()
        unregister_memory_device("mem:urg04")

    vrun(main())


def test_auto_probes_ports_and_keeps_the_first_urg(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """device_port auto: a silent serial device is tried and skipped, the simulated URG is kept."""
    import os
    import tty

    master, slave = os.openpty()  # a serial device that never answers
    tty.setraw(slave)
    silent = os.ttyname(slave)
    link = tmp_path / "ttyACM0"

    def fake_glob(pattern: str) -> list[str]:
        return {"/dev/ttyACM*": [silent, str(link)]}.get(pattern, [])

    monkeypatch.setattr(lrf_module.glob, "glob", fake_glob)

    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        await sim.open_pty(link)
        lrf, sink, ec = await start("auto")
        assert lrf.lifecycle_state is LifeCycleState.ACTIVE, lrf.last_error
        assert lrf.counters.ports_tried == [silent, str(link)] and lrf.counters.device == str(link)
        await scan_of_length(sink, 1081)
        await stop(lrf, ec, sim)

    try:
        run(main())
    finally:
        os.close(master)
        os.close(slave)


class NoStreamURG(SimulatedURG):
    """A sensor that refuses MD (as some older firmware): the component must poll with GD."""

    def handle_line(self, line: bytes) -> None:
        if line.startswith(b"MD"):
            self.commands.append(line.decode())
            self._send(scip.encode_response(line, "0E"))
            return
        super().handle_line(line)


def test_polls_with_gd_when_md_is_refused(vrun) -> None:
    async def main() -> None:
        sim = NoStreamURG(ranges=world)
        register_memory_device("mem:urg-gd", sim.memory_stream)
        lrf, sink, ec = await start("mem:urg-gd")
        await asyncio.sleep(1.0)  # virtual
        got = sink.inp.read_newest()
        assert got is not None and got.data.shape == (1081,)
        gd = [c for c in sim.commands if c.startswith("GD")]
        assert len(gd) >= 30  # about one per scan period (25 ms)
        assert lrf.counters.scans >= 30
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:urg-gd")

    vrun(main())


# -- regressions: issue 8 defects 11, 14, 15 and issue 9 (bad values, hostile answers, stalls) ----------------
class HostileURG(SimulatedURG):
    """A simulated URG that, on demand, answers PP with values no sensor has (`hostile`: key → value), or
    floods the host after MD (`flood`: bytes sent after the MD answer)."""

    hostile: dict[str, object]
    flood = b""
    flooded: asyncio.Event

    def handle_line(self, line: bytes) -> None:
        if line.startswith(b"PP") and getattr(self, "hostile", None):
            self.commands.append("PP")
            p = self.model.params
            fields: dict[str, object] = {
                "MODL": p.model,
                "DMIN": p.dmin,
                "DMAX": p.dmax,
                "ARES": p.ares,
                "AMIN": p.amin,
                "AMAX": p.amax,
                "AFRT": p.afrt,
                "SCAN": p.scan_rpm,
            }
            self._send_info(line, **{**fields, **self.hostile})
            return
        super().handle_line(line)
        if line.startswith(b"MD") and self.flood:
            self._send(self.flood)
            self.flooded.set()


class SilentDevice:
    """An in-process device that takes every command and never answers."""

    def stream(self) -> tuple[asyncio.StreamReader, Any]:
        (host_r, host_w), self.device_end = memory_pipe()
        return host_r, host_w


def test_activation_does_no_device_io_and_the_context_runs_on(vrun) -> None:
    """Defect 14: opening, probing and PP run in the device task, not in on_activated (which runs while the
    context waits between two cycles): with a device that never answers, activation takes no time at all and
    the other component of the context cycles on until the component gives up (ERROR, ports tried)."""

    async def main() -> None:
        silent = SilentDevice()
        register_memory_device("mem:silent", silent.stream)
        lrf, sink = LRFCapture_URG("LRFCapture_URG0"), Sink("Sink0")
        lrf.configuration.set_override("device_port", "mem:silent")
        ec = PeriodicExecutionContext("main", 40)
        for c in (lrf, sink):
            ec.add_component(c)
            await c._initialize()
        await ec.activate_component(sink)
        await ec.start()
        await asyncio.sleep(0.1)
        loop = asyncio.get_running_loop()
        t, cycles = loop.time(), sink.cycles
        await ec.activate_component(lrf)
        assert loop.time() == t  # no virtual time passed inside activation: it waited for nothing
        await until(lambda: lrf.lifecycle_state is LifeCycleState.ERROR, "ERROR")
        assert sink.cycles - cycles >= 30  # QT waited 1 s for its answer: 40 cycles ran meanwhile
        assert "ports tried: mem:silent: the URG sent nothing for 1.0 s" in (lrf.last_error or "")
        await stop(lrf, ec)
        unregister_memory_device("mem:silent")

    vrun(main())


@pytest.mark.parametrize(
    ("hostile", "named"),
    [
        ({"SCAN": 0}, "SCAN=0"),  # ZeroDivisionError before: the task died, the component stayed ACTIVE
        ({"ARES": 0}, "ARES=0"),
        ({"AMIN": 900, "AMAX": 100}, "AMIN=900"),
        ({"AFRT": 5000}, "AFRT=5000"),
        ({"DMIN": 70000}, "DMIN=70000"),
        ({"SCAN": "-2400"}, "SCAN='-2400'"),
    ],
)
def test_hostile_pp_puts_the_component_in_error_and_reset_act_recovers(
    vrun, hostile: dict[str, object], named: str, caplog: pytest.LogCaptureFixture
) -> None:
    """Defect 11: a hostile PP answer (at activation, or at a re-program later) puts the component in ERROR
    with the key and value in last_error, in one log line; with good answers again, reset + act works."""

    async def main() -> None:
        sim = HostileURG(ranges=world)
        sim.hostile = hostile
        register_memory_device("mem:hostile", sim.memory_stream)
        lrf, sink, ec = await start("mem:hostile")
        await until(lambda: lrf.lifecycle_state is LifeCycleState.ERROR, "ERROR")
        assert named in (lrf.last_error or "") and "mem:hostile" in (lrf.last_error or "")
        with pytest.raises(RuntimeError, match="no sensor parameters yet"):
            lrf.LRF.implementation.getTotalScanPoints()

        sim.hostile = {}
        assert await ec.reset_component(lrf) is LifeCycleState.INACTIVE
        assert await ec.activate_component(lrf) is LifeCycleState.ACTIVE
        await scan_of_length(sink, 1081)
        assert await lrf.LRF.call("getTotalScanPoints") == 1081

        sim.hostile = hostile  # hostile again when the set switch re-programs the sensor
        await lrf.activate_config_set("mode1")
        await until(lambda: lrf.lifecycle_state is LifeCycleState.ERROR, "ERROR after the re-program")
        assert named in (lrf.last_error or "")
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:hostile")

    with caplog.at_level(logging.ERROR, logger="rtcpy"):
        vrun(main())
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 2 and all("\n" not in r.getMessage() for r in errors)


def test_the_device_task_is_owned_an_unexpected_error_is_error_not_silence(
    vrun, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Defect 11: whatever kills the device task (here the angle mapping raising at a re-program, as NaN
    angles did with `round(nan)`) puts the component in ERROR with last_error, not ACTIVE with frozen
    frames; reset + act with good values works again."""
    real = lrf_module.steps_for_angles

    def failing(params: scip.SensorParams, start_deg: float, end_deg: float) -> lrf_module.StepRange:
        if start_deg == 12.5:
            raise ValueError("cannot convert float NaN to integer")
        return real(params, start_deg, end_deg)

    monkeypatch.setattr(lrf_module, "steps_for_angles", failing)

    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        register_memory_device("mem:owned", sim.memory_stream)
        lrf, sink, ec = await start("mem:owned")
        await scan_of_length(sink, 1081)
        await lrf.set_config("start_deg", 12.5)
        await until(lambda: lrf.lifecycle_state is LifeCycleState.ERROR, "ERROR")
        assert lrf.last_error == "task device: ValueError: cannot convert float NaN to integer"
        await lrf.set_config("start_deg", 0.0)
        await ec.reset_component(lrf)
        await ec.activate_component(lrf)
        got = await scan_of_length(sink, 901)  # steps 180..1080
        assert got is not None and lrf.lifecycle_state is LifeCycleState.ACTIVE
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:owned")

    vrun(main())


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e308, 360.5, -361.0, "nan", "1e308"])
def test_angles_not_finite_or_beyond_a_turn_are_refused_naming_the_bound(vrun, value: object) -> None:
    """Issue 9: `start_deg nan/inf/1e308` killed the device task; now refused, the old value kept."""

    async def main() -> None:
        lrf = LRFCapture_URG("LRFCapture_URG0")
        lrf.configuration.load(CONF)
        await lrf._initialize()
        for name in ("start_deg", "end_deg"):
            before = getattr(lrf.config, name)
            with pytest.raises(ConfigurationError, match=name) as e:
                await lrf.set_config(name, value)
            text = str(e.value)
            assert "360" in text or "finite" in text or "nan" in text.lower(), text
            assert getattr(lrf.config, name) == before

    vrun(main())


def test_angle_bound_refused_at_start_too() -> None:
    lrf = LRFCapture_URG("LRFCapture_URG0")
    lrf.configuration.load(CONF)
    lrf.configuration.set_override("start_deg", "1e308")
    with pytest.raises(ConfigurationError, match="start_deg"):
        lrf.configuration.resolve("mode0")


def test_parameters_are_described_with_bounds_and_units() -> None:
    info = {p.name: p for p in describe_parameters(LRFCapture_URG.Config)}
    assert info["start_deg"].unit == "deg" and info["start_deg"].constraint == "-360<=x<=360"
    assert info["end_deg"].unit == "deg" and info["end_deg"].constraint == "-360<=x<=360"
    assert info["device_port"].max_length == 4096 and all(p.description for p in info.values())
    assert (info["device_port"].default, info["start_deg"].default, info["end_deg"].default) == ("auto", -90.0, 270.0)
    with pytest.raises(ValueError, match="4096"):
        LRFCapture_URG.Config(device_port="x" * 4097)


def test_device_path_expands_the_runtime_dir(vrun) -> None:
    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        path = str(runtime_dir() / "urg0")
        register_memory_device(path, sim.memory_stream)
        lrf, sink, ec = await start("${RTCPY_RUNTIME_DIR}/urg0")
        assert lrf.counters.device == path, lrf.last_error
        await scan_of_length(sink, 1081)
        await stop(lrf, ec, sim)
        unregister_memory_device(path)

    vrun(main())


def test_a_stalled_host_is_not_a_stalled_urg(vrun, caplog: pytest.LogCaptureFixture) -> None:
    """Issue 9 §2: after `kill -STOP` for 2 s and `kill -CONT`, the read's timeout is long overdue and the
    scans sent meanwhile are waiting. That is the host's stall, logged as such; the URG is not restarted (it
    was, with 'no data for 1.0 s: restarting the scan'). A URG that really is silent still is (the faults
    test)."""

    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        register_memory_device("mem:stall", sim.memory_stream)
        lrf, sink, ec = await start("mem:stall")
        await scan_of_length(sink, 1081)
        scans = lrf.counters.scans
        await until(lambda: lrf.counters.scans > scans, "a scan")
        await asyncio.sleep(0.01)  # between two scans (every 25 ms): the device task waits in its read
        commands, scans = len(sim.commands), lrf.counters.scans
        asyncio.get_running_loop().advance(2.0)  # time passes and nothing runs: what SIGSTOP does to a loop
        await asyncio.sleep(1.0)
        assert lrf.counters.stalls == 0 and lrf.counters.host_stalls == 1
        assert list(sim.commands)[commands:] == []  # no QT, PP, MD: the scan was not restarted
        assert lrf.counters.scans > scans + 30 and lrf.lifecycle_state is LifeCycleState.ACTIVE
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:stall")

    with caplog.at_level(logging.INFO, logger="rtcpy.LRFCapture_URG0"):
        vrun(main())
    text = caplog.text
    assert "this process did not run for at least 1." in text and "restarting" not in text


def test_a_flooding_device_neither_starves_the_loop_nor_stops_the_scans(vrun) -> None:
    """Issue 9 §3: a fake URG sending 256 KiB of capitals and an empty line froze the runtime (super-linear
    framing, and a read loop that never yields while bytes are buffered). Now the reader costs a few
    operations a byte and the device task yields after every READ_SIZE bytes: a ticker task runs between."""

    async def main() -> None:
        flood = 256 * 1024
        sim = HostileURG(ranges=world)
        sim.flood, sim.flooded = b"A" * flood + b"\n\n", asyncio.Event()
        register_memory_device("mem:flood", sim.memory_stream)
        lrf, sink, ec = await start("mem:flood", wait=False)  # the device task has not run yet
        ticks = 0

        async def ticker() -> None:  # runs while the flood is read (always ready: virtual time stands still)
            nonlocal ticks
            await sim.flooded.wait()
            while lrf.counters.garbage_bytes + lrf.counters.dropped_bytes < flood and ticks < 100_000:
                ticks += 1
                await asyncio.sleep(0)

        tick = asyncio.get_running_loop().create_task(ticker())
        await until(lambda: lrf.counters.garbage_bytes + lrf.counters.dropped_bytes >= flood, "the flood read")
        parsed = lrf.counters.garbage_bytes  # the intake parses INTAKE_BYTES a window and drops the rest unparsed
        assert lrf_module.INTAKE_BYTES // 2 <= parsed <= flood - lrf_module.INTAKE_BYTES
        assert tick.done() and parsed // lrf_module.READ_SIZE // 2 <= ticks <= 100_000
        await scan_of_length(sink, 1081)
        assert lrf.lifecycle_state is LifeCycleState.ACTIVE
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:flood")

    vrun(main())


def test_no_wait_for_in_the_lrf_code() -> None:
    """Defect 15: asyncio.wait_for can swallow a cancellation (3.11); asyncio.timeout instead."""
    import rtcpy_components.hokuyo.transport as transport

    for module in (lrf_module, scip, transport):
        assert "wait_for(" not in Path(str(module.__file__)).read_text(), module.__name__


def test_avoid_real_without_a_urg_is_one_error_line_and_reset_act_finds_it_later(
    vrun, caplog: pytest.LogCaptureFixture
) -> None:
    """Issue 9 §5: `avoid_real.yaml` with no hardware printed a traceback and never retried. Now
    LRFCapture_URG0 is in ERROR with one log line saying how to search again; once the URG is there,
    reset + act (what `rtcpy reset`, `rtcpy act` do) brings the scans back."""

    async def main() -> None:
        system = load_system(ROOT / "systems" / "avoid_real.yaml")
        lrf = system.component("LRFCapture_URG0")
        path = str(runtime_dir() / "urg-real")
        lrf.configuration.set_override("device_port", path)
        await system.start()
        await until(lambda: lrf.lifecycle_state is LifeCycleState.ERROR, "ERROR")
        assert "rtcpy reset LRFCapture_URG0, then rtcpy act LRFCapture_URG0" in (lrf.last_error or "")
        assert all(c.lifecycle_state is LifeCycleState.ACTIVE for c in system.components.values() if c is not lrf)

        sim = SimulatedURG(ranges=world)
        register_memory_device(path, sim.memory_stream)  # plugged in
        assert lrf.ec is not None
        await lrf.ec.reset_component(lrf)
        assert await lrf.ec.activate_component(lrf) is LifeCycleState.ACTIVE
        await until(lambda: lrf.counters.published > 0, "a scan published")
        assert await lrf.LRF.call("getTotalScanPoints") == 1081
        await system.stop()
        await sim.close()
        unregister_memory_device(path)

    with caplog.at_level(logging.INFO, logger="rtcpy"):
        vrun(main())
    errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "\n" not in errors[0].getMessage() and "ports tried" in errors[0].getMessage()


def test_deactivation_stops_the_scan_and_leaves_no_task(vrun) -> None:
    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        register_memory_device("mem:deact", sim.memory_stream)
        lrf, sink, ec = await start("mem:deact")
        await scan_of_length(sink, 1081)
        await ec.deactivate_component(lrf)
        assert len(lrf._tasks) == 0 and lrf._stream is None
        await asyncio.sleep(0.1)
        assert sim.commands[-1] == "QT" and not sim.laser_on
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:deact")

    vrun(main())


class EchoLiarURG(SimulatedURG):
    """A URG that answers MD as asked, then streams with other settings (`rewrite`: MD command → the one it
    runs), echoing those in its frames: every frame is consistent with its own echo, not with the request."""

    rewrite: Callable[[bytes], bytes] = staticmethod(lambda line: line)

    def handle_line(self, line: bytes) -> None:
        if not line.startswith(b"MD"):
            super().handle_line(line)
            return
        self.commands.append(line.decode())
        self._scan_command(self.rewrite(line).decode(), line)


@pytest.mark.parametrize(
    "rewrite",
    [
        lambda line: line[:10] + b"02" + line[12:],  # cluster 2: 541 values for the 1081 steps asked
        lambda line: line[:2] + b"0000" + b"1000" + line[10:],  # steps 0..1000 for 0..1080
        lambda line: b"MS" + line[2:],  # 2-character values
    ],
    ids=["cluster", "steps", "kind"],
)
def test_frames_that_disagree_with_the_request_are_refused_and_counted(vrun, rewrite) -> None:
    """A frame whose echo (and data length) disagrees with the MD the host sent is never published: each is
    counted in `echo_mismatches`, named in last_error (a cluster-2 echo was published as a 541-point scan)."""

    async def main() -> None:
        sim = EchoLiarURG(ranges=world)
        sim.rewrite = rewrite
        register_memory_device("mem:liar", sim.memory_stream)
        try:
            lrf, sink, ec = await start("mem:liar")
            await asyncio.sleep(1.0)
            assert sim.scans_sent >= 30
            assert sink.inp.read_newest() is None and lrf.counters.published == 0 and lrf.counters.scans == 0
            assert lrf.counters.echo_mismatches >= 30 and "asked for MD0000108001000" in lrf.counters.last_error
            assert lrf.lifecycle_state is LifeCycleState.ACTIVE
            await stop(lrf, ec, sim)
        finally:
            unregister_memory_device("mem:liar")

    vrun(main())


def test_a_runtime_device_port_that_answers_nothing_is_error_with_the_cause(vrun, tmp_path: Path) -> None:
    """Issue 9 breaker: `conf set device_port /no/such/path` at run time was taken, the component stayed ACTIVE
    and blind, retrying for ever. Whether a path is a URG is known only by trying it, so the switch is tried
    once: nothing answering there is ERROR naming the port and the cause; setting a good port back, then reset
    and act, recovers. A URG that vanishes by itself (unplug) is still searched for while ACTIVE."""
    missing = str(tmp_path / "no-such-urg")

    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        register_memory_device("mem:switch", sim.memory_stream)
        try:
            lrf, sink, ec = await start("mem:switch")
            await scan_of_length(sink, 1081)
            await lrf.set_config("device_port", missing)
            await until(lambda: lrf.lifecycle_state is LifeCycleState.ERROR, "ERROR", timeout=5.0)
            text = lrf.last_error or ""
            assert missing in text and "device_port" in text, text
            await lrf.set_config("device_port", "mem:switch")
            await ec.reset_component(lrf)
            assert await ec.activate_component(lrf) is LifeCycleState.ACTIVE
            await scan_of_length(sink, 1081)
            await stop(lrf, ec, sim)
        finally:
            unregister_memory_device("mem:switch")

    vrun(main())


class FloodingURG(SimulatedURG):
    """After MD, besides its scans, sends `burst` every `every` seconds (virtual) for ever."""

    burst = b""
    every = 0.005

    def handle_line(self, line: bytes) -> None:
        super().handle_line(line)
        if line.startswith(b"MD") and self.burst:
            asyncio.get_running_loop().create_task(self._flood())

    async def _flood(self) -> None:
        while self.plugged and not self._closed:
            self._send(self.burst)
            await asyncio.sleep(self.every)


def _count_fed(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """Counts what every FrameReader is fed (bytes) and yields (answers and errors)."""
    fed = {"bytes": 0, "items": 0}
    feed, frames = scip.FrameReader.feed, scip.FrameReader.frames

    def counting_feed(self: scip.FrameReader, data: bytes, max_ready: int | None = None) -> int:
        fed["bytes"] += len(data)
        return feed(self, data) if max_ready is None else feed(self, data, max_ready)

    def counting_frames(self: scip.FrameReader) -> Any:
        for item in frames(self):
            fed["items"] += 1
            yield item

    monkeypatch.setattr(scip.FrameReader, "feed", counting_feed)
    monkeypatch.setattr(scip.FrameReader, "frames", counting_frames)
    return fed


@pytest.mark.parametrize(
    ("burst", "what"),
    [(b"AA\n00P\n\n" * 2000, "tiny answers"), (b"MD0000108001000\n99b\n" + b"0" * 60000, "bytes")],
    ids=["answers", "bytes"],
)
def test_a_flood_is_bounded_per_window_and_the_drops_are_counted(
    vrun, monkeypatch: pytest.MonkeyPatch, burst: bytes, what: str
) -> None:
    """Issue 9 breaker: a URG flooding frames costs the context its deadlines (each tiny answer is ~10 µs of
    framing). The device task takes at most INTAKE_BYTES bytes and INTAKE_ANSWERS answers (plus one read) per
    INTAKE_WINDOW of time and drops the rest unparsed, counted; the good scans between still come."""
    fed = _count_fed(monkeypatch)

    async def main() -> None:
        sim = FloodingURG(ranges=world)
        sim.burst = burst  # 3.2 MB/s of tiny answers, or 12 MB/s of a bogus scan line
        register_memory_device("mem:flood2", sim.memory_stream)
        try:
            lrf, _, ec = await start("mem:flood2")
            await asyncio.sleep(0.2)
            before, published = dict(fed), lrf.counters.published
            await asyncio.sleep(2.0)  # virtual: 20 windows
            windows = 2.0 / lrf_module.INTAKE_WINDOW + 1
            assert fed["bytes"] - before["bytes"] <= windows * (lrf_module.INTAKE_BYTES + lrf_module.READ_SIZE)
            # the reader stops at the window's answers (it framed a whole 4 KiB read of tiny answers before:
            # 585 of them, ~6 % of a core at 3.2 MB/s); then only the scans asked for are read, one at a time
            scans = 2.0 * 40 + 2
            assert fed["items"] - before["items"] <= windows * (lrf_module.INTAKE_ANSWERS + 1) + scans
            assert lrf.counters.dropped_bytes > 2.0 * len(burst) / sim.every / 2 and lrf.counters.throttled >= 20
            # the good scans among the flood still come: long lines are dropped after the window's bytes, and the
            # scans before them get through; among tiny answers each scan is found by its echo (it was none of
            # them before: the window's bound was spent on its first piece of tiny answers)
            got = lrf.counters.published - published
            assert got > 0 if what == "bytes" else got >= 0.8 * 2.0 * 40, got
            assert lrf.lifecycle_state is LifeCycleState.ACTIVE
            await stop(lrf, ec, sim)
        finally:
            unregister_memory_device("mem:flood2")

    vrun(main())


def test_pp_at_its_bounds_is_taken_and_its_stream_bounded(vrun, monkeypatch: pytest.MonkeyPatch) -> None:
    """PP answers SCAN, ARES, AMIN, AMAX at their bounds (6000 rpm, 65536 steps a turn, steps 0..9999): a valid
    sensor whose MD stream is 10,000 steps 100 times a second (3 MB/s). It is taken, and its stream costs no
    more than the intake bound; some 10,000-point scans are published, the rest dropped and counted."""
    fed = _count_fed(monkeypatch)

    async def main() -> None:
        bounds = scip.SensorParams("UTM-30LX(at the bounds)", 23, 60000, 1 << 16, 0, 9999, 5000, 6000)
        sim = SimulatedURG(dataclasses.replace(UTM_30LX, params=bounds), lambda t: np.full(10_000, 4000))
        register_memory_device("mem:ppbounds", sim.memory_stream)
        try:
            lrf, sink, ec = await start("mem:ppbounds")
            assert lrf.lifecycle_state is LifeCycleState.ACTIVE, lrf.last_error
            await scan_of_length(sink, 10_000)
            before = dict(fed)
            await asyncio.sleep(2.0)
            windows = 2.0 / lrf_module.INTAKE_WINDOW + 1
            assert fed["bytes"] - before["bytes"] <= windows * (lrf_module.INTAKE_BYTES + lrf_module.READ_SIZE)
            assert lrf.counters.dropped_bytes > 0 and lrf.counters.scans >= 10
            await stop(lrf, ec, sim)
        finally:
            unregister_memory_device("mem:ppbounds")

    vrun(main())


def test_a_device_that_talks_but_sends_no_scan_it_takes_is_a_stall(vrun, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 9's breaker: a URG whose scan answers echo another command (start step + 1) kept LRFCapture_URG
    ACTIVE with frames counted, no scan, nothing said, for good (frames arriving defeat the silence timeout).
    A stream with no scan taken for STALL_TIMEOUT restarts the scan, counted and logged like a silence."""
    original = SimulatedURG._scan_frame

    def other_echo(self: SimulatedURG, echo: bytes, *args: Any) -> bytes:
        e = bytearray(echo)
        if len(e) >= 6 and e[2:6].isdigit():
            e[2:6] = b"%04d" % ((int(e[2:6]) + 1) % 10000)
        return original(self, bytes(e), *args)

    async def main() -> tuple[int, int]:
        sim = SimulatedURG(ranges=world)
        register_memory_device("mem:other-echo", sim.memory_stream)
        try:
            monkeypatch.setattr(SimulatedURG, "_scan_frame", other_echo)
            lrf, _, ec = await start("mem:other-echo")
            await asyncio.sleep(3.5)  # virtual
            stalls, published = lrf.counters.stalls, lrf.counters.published
            await stop(lrf, ec, sim)
        finally:
            unregister_memory_device("mem:other-echo")
        return stalls, published

    stalls, published = vrun(main())
    assert stalls >= 2 and published == 0


def test_stream_frames_echoing_another_start_step_are_echo_mismatches(vrun, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 9 (S4 item 4): a URG whose stream frames echo start step + 1 over the requested steps' data counted
    0 echo_mismatches: the frame reader refuses a frame whose data disagree with its own echo (1081 steps of
    data, an echo asking for 1080) as a FrameError before the echo is compared with the request, so every such
    frame was a frame error. The reader's error now carries the echo, and a scan echo that is not the request
    is counted as what it is. Real bytes: the simulated URG's frames with their echo rewritten."""
    original = SimulatedURG._scan_frame

    def other_echo(self: SimulatedURG, echo: bytes, status: str, *args: Any) -> bytes:
        e = bytearray(echo)
        if status == "99" and len(e) >= 6 and e[2:6].isdigit():
            e[2:6] = b"%04d" % ((int(e[2:6]) + 1) % 10000)
        return original(self, bytes(e), status, *args)

    async def main() -> Any:
        sim = SimulatedURG(ranges=world)
        register_memory_device("mem:other-echo2", sim.memory_stream)
        try:
            monkeypatch.setattr(SimulatedURG, "_scan_frame", other_echo)
            lrf, _, ec = await start("mem:other-echo2")
            await asyncio.sleep(0.5)  # virtual: about 20 frames
            counters = dataclasses.replace(lrf.counters)
            await stop(lrf, ec, sim)
        finally:
            unregister_memory_device("mem:other-echo2")
        return counters

    c = vrun(main())
    assert c.frames >= 10 and c.echo_mismatches == c.frames and c.frame_errors == 0 and c.published == 0
    assert "echo 'MD0001108001000', asked for MD0000108001000" in c.last_error


def test_a_cut_frame_of_the_requested_scan_stays_a_frame_error() -> None:
    """The other side of the rule above: a malformed answer whose echo is the request is a frame error."""
    lrf = LRFCapture_URG("LRFCapture_URG0")
    lrf._scan_request = b"MD0000108001000"
    lrf.counters = lrf_module.Counters()
    lrf._count_error(scip.FrameError("MD0000108001000: 12 data characters, its echo asks for 3243", "MD0000108001000"))
    lrf._count_error(scip.FrameError("MD0000108001007: cut", "MD0000108001007"))  # only the scans to come differ
    lrf._count_error(scip.FrameError("GD0000108001: cut", "GD000010800101"))
    assert (lrf.counters.frame_errors, lrf.counters.echo_mismatches) == (2, 1)


def test_a_host_stall_over_a_real_pty_is_not_a_stall_of_the_scan(tmp_path: Path) -> None:
    """BS4 F6: the process stopped 1.2 s (here the event loop blocked in a callback, as SIGSTOP leaves it: the
    simulated URG in this process stops too) and let run again: the rule "frames arrive but none was a scan
    taken for STALL_TIMEOUT" timed the gap with loop.time() and restarted the scan ("stall 1"). The gap is
    the host's: counted in host_stalls, no restart (no QT/MD sent), the scans go on."""
    link = tmp_path / "urg0"

    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        await sim.open_pty(link)
        lrf, sink, ec = await start(str(link))
        assert lrf.lifecycle_state is LifeCycleState.ACTIVE, lrf.last_error
        await scan_of_length(sink, 1081)
        commands = len(sim.commands)
        loop = asyncio.get_running_loop()
        for _ in range(3):
            scans = lrf.counters.scans
            await until(lambda s=scans: lrf.counters.scans > s + 5, "scans")  # type: ignore[misc]
            loop.call_soon(time.sleep, 1.2)  # the loop does not run for 1.2 s: a host stall
            await asyncio.sleep(0.01)
        scans = lrf.counters.scans
        await until(lambda: lrf.counters.scans > scans + 10, "scans after the stalls")
        assert lrf.counters.stalls == 0, lrf.counters
        assert lrf.counters.host_stalls >= 1
        assert [c for c in list(sim.commands)[commands:] if c.startswith(("QT", "MD", "PP"))] == []
        await stop(lrf, ec, sim)

    run(main())
