"""LRFCapture_URG against the simulated URG: over a real pty, TCP and the in-process stream."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path

import numpy as np
import pytest

from components.hokuyo import scip
from components.hokuyo.simulated import URG_04LX, UTM_30LX, SimulatedURG
from components.hokuyo.transport import open_stream, register_memory_device, unregister_memory_device
from components.lrf_capture_urg import LRFCapture_URG, steps_for_angles
from idl_types import RTC
from rtcpy import DataFlowComponent, InPort, LifeCycleState, PeriodicExecutionContext, connect, run

from .conftest import ROOT

CONF = ROOT / "configs" / "config_lrf.conf"


class Sink(DataFlowComponent):
    inp = InPort(RTC.TimedLongSeq)


def world(t: float) -> np.ndarray:
    """Ranges that change with time, so a published scan can be matched to the simulator's."""
    return (np.arange(1081) * 3 + 100 + int(t * 40) % 7).astype(np.int64)


async def start(device: str, active_set: str = "mode0") -> tuple[LRFCapture_URG, Sink, PeriodicExecutionContext]:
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
    return lrf, sink, ec


async def scan_of_length(sink: Sink, n: int, timeout: float = 10.0) -> RTC.TimedLongSeq:
    """The first published scan of n points (real time varies on a shared machine: poll, do not assume)."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    while loop.time() < deadline:
        got = sink.inp.read_newest()
        if got is not None and got.data.shape == (n,):
            return got
        await asyncio.sleep(0.02)
    raise AssertionError(f"no scan of {n} points within {timeout} s")


async def stop(lrf: LRFCapture_URG, ec: PeriodicExecutionContext, sim: SimulatedURG) -> None:
    await ec.stop()
    await lrf._finalize()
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
        await asyncio.sleep(0.4)
        sink.inp.read_newest()
        await asyncio.sleep(0.2)
        assert sink.inp.read_newest() is None  # nothing published while unplugged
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
        await asyncio.sleep(0.3)
        got = sink.inp.read_newest()
        assert got is not None and got.data.shape == (1081,)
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
        assert lrf.counters.stalls >= 1
        await asyncio.sleep(0.5)
        assert lrf.counters.scans > scans_before + 10 and lrf.lifecycle_state is LifeCycleState.ACTIVE
        got = sink.inp.read_newest()
        assert got is not None and got.data.shape == (1081,)
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:urg-faults")

    vrun(main())


def test_missing_device_goes_to_error_with_ports_tried(vrun, tmp_path: Path) -> None:
    async def main() -> None:
        lrf = LRFCapture_URG("LRFCapture_URG0")
        lrf.configuration.set_override("device_port", str(tmp_path / "nothing"))
        ec = PeriodicExecutionContext("main", 40)
        ec.add_component(lrf)
        await lrf._initialize()
        with pytest.raises(RuntimeError, match="no sensor parameters yet"):
            lrf.LRF.implementation.getTotalScanPoints()
        await ec.activate_component(lrf)
        assert lrf.lifecycle_state is LifeCycleState.ERROR
        assert "no URG found; ports tried" in (lrf.last_error or "") and "nothing" in (lrf.last_error or "")

    vrun(main())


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

    import components.lrf_capture_urg as module

    master, slave = os.openpty()  # a serial device that never answers
    tty.setraw(slave)
    silent = os.ttyname(slave)
    link = tmp_path / "ttyACM0"

    def fake_glob(pattern: str) -> list[str]:
        return {"/dev/ttyACM*": [silent, str(link)]}.get(pattern, [])

    monkeypatch.setattr(module.glob, "glob", fake_glob)

    async def main() -> None:
        sim = SimulatedURG(ranges=world)
        await sim.open_pty(link)
        lrf, sink, ec = await start("auto")
        assert lrf.lifecycle_state is LifeCycleState.ACTIVE, lrf.last_error
        assert lrf.counters.ports_tried == [silent, str(link)] and lrf.counters.device == str(link)
        await asyncio.sleep(0.3)
        assert sink.inp.read_newest() is not None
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
        await asyncio.sleep(1.0)
        got = sink.inp.read_newest()
        assert got is not None and got.data.shape == (1081,)
        gd = [c for c in sim.commands if c.startswith("GD")]
        assert len(gd) >= 30  # about one per scan period (25 ms)
        assert lrf.counters.scans >= 30
        await stop(lrf, ec, sim)
        unregister_memory_device("mem:urg-gd")

    vrun(main())
