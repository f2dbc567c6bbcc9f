"""LRFCapture_URG (LRF キャプチャコンポーネント, seed 3.1): range data from a Hokuyo URG over SCIP 2.0.

Ports (seed 3.1.4)
    RangeData  OutPort  RTC::TimedLongSeq  the newest complete scan, one value per step from start to end [mm]
    LRF        provider LRFInfo            getTotalScanPoints / getResolution / getOffsetFOV

Configuration (seed 3.1.5; sets mode0/mode1/mode2 in configs/config_lrf.conf)
    device_port  "auto"  auto probes /dev/ttyACM*, /dev/ttyUSB*, /dev/serial/by-id/*Hokuyo* with VV; or a path,
                         or tcp://host:10940 for Ethernet models
    start_deg    -90     first angle [deg], 0 = the sensor's 3 o'clock, CCW (the front is 90)
    end_deg      270     last angle [deg], same convention

Angles to steps (PP gives ARES, AMIN, AMAX, AFRT)::

    step(θ) = AFRT + round((θ − 90°) · ARES / 360°),  clamped to [AMIN, AMAX], start ≤ end

A value the sensor cannot do is adjusted, never rejected. LRFInfo then answers
``total = end − start + 1``, ``resolution = 2π / ARES`` and
``offset = π/2 + (start − AFRT) · resolution`` (the angle of the first published step); the last step's angle is
``offset + (total − 1) · resolution``.

Decisions where the seed is silent
- RangeData is TimedLongSeq [mm], not the seed table's TimedOctetSeq (ranges up to 60000 mm do not fit an
  octet; its consumer Urg_to_Obstacles takes TimedLongSeq). Values below DMIN are the sensor's error codes,
  passed on unchanged.
- The time stamp is the host's clock when the scan arrived (the clock the rest of the system compares with),
  not the sensor's 24-bit counter; the sensor's time is kept, unwrapped, in the status counters.
- A URG that cannot stream (MD refused) is polled with GD once per scan period.
- One task owns the device: it opens it, runs PP, starts MD, reads frames, re-programs it after a
  configuration change (QT, new MD: within one or two scans), and after a lost device (unplug,
  SerialException, EOF) or 1 s without a frame reconnects with back-off (0.1 s doubling to 2 s) while the
  component stays ACTIVE, publishing nothing meanwhile. Every lost frame is counted.
"""

from __future__ import annotations

import asyncio
import contextlib
import glob
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from idl_types import RTC, LRFInfo, LRFNotReadyError
from rtcpy import ConfigModel, DataFlowComponent, OutPort, ServiceProvider

from .hokuyo import scip
from .hokuyo.transport import open_stream

__all__ = ["LRFCapture_URG", "StepRange", "steps_for_angles"]

STALL_TIMEOUT = 1.0  # [s] without a frame before the device is restarted
ANSWER_TIMEOUT = 1.0  # [s] to wait for the answer to a command
PROBE_TIMEOUT = 0.5  # [s] for a probed port to answer VV
BACKOFF_MIN, BACKOFF_MAX = 0.1, 2.0  # [s]


@dataclass(frozen=True)
class StepRange:
    start: int
    end: int
    ares: int
    afrt: int

    @property
    def total(self) -> int:
        return self.end - self.start + 1

    @property
    def resolution(self) -> float:
        return 2 * math.pi / self.ares

    @property
    def offset(self) -> float:
        return math.pi / 2 + (self.start - self.afrt) * self.resolution


def steps_for_angles(params: scip.SensorParams, start_deg: float, end_deg: float) -> StepRange:
    """Seed 3.1.5: angles in the 3-o'clock-CCW convention → clamped sensor steps."""

    def step(theta: float) -> int:
        s = params.afrt + round((theta - 90.0) * params.ares / 360.0)
        return min(max(s, params.amin), params.amax)

    a, b = step(start_deg), step(end_deg)
    if a > b:
        a, b = b, a
    return StepRange(a, b, params.ares, params.afrt)


@dataclass
class Counters:
    frames: int = 0
    scans: int = 0
    published: int = 0
    checksum_errors: int = 0
    frame_errors: int = 0
    status_errors: int = 0
    resyncs: int = 0
    garbage_bytes: int = 0
    reconnects: int = 0
    stalls: int = 0
    reprograms: int = 0
    sensor_time_ms: int = 0
    last_error: str = ""
    device: str = ""
    ports_tried: list[str] = field(default_factory=list)


class DeviceNotFound(OSError):
    pass


class LRFCapture_URG(DataFlowComponent):
    """Publishes URG scans on RangeData and what they cover through LRFInfo (module docstring)."""

    RangeData = OutPort(RTC.TimedLongSeq)
    LRF: ServiceProvider[LRFInfo] = ServiceProvider(LRFInfo)

    class Config(ConfigModel):
        device_port: str = "auto"
        start_deg: float = -90.0
        end_deg: float = 270.0

    # -- lifecycle ------------------------------------------------------------------------------------------
    def on_initialize(self) -> None:
        self.LRF.register(_Info(self))
        self.counters = Counters()
        self.params: scip.SensorParams | None = None
        self.steps: StepRange | None = None
        self._latest: tuple[float, np.ndarray] | None = None
        self._published_seq = 0
        self._seq = 0
        self._task: asyncio.Task[None] | None = None
        self._reprogram = asyncio.Event()
        self._stream: tuple[asyncio.StreamReader, Any] | None = None

    async def on_activated(self, ec_id: int) -> None:
        self.counters = Counters()
        self._reader = scip.FrameReader()
        self._latest = None
        stream = await self._open()  # a missing device fails activation: ERROR, with the ports tried
        self._task = asyncio.get_running_loop().create_task(self._run(stream), name=f"{self.instance_name}.device")

    def on_execute(self, ec_id: int) -> None:
        latest = self._latest
        if latest is None or self._seq == self._published_seq:
            return
        self._published_seq = self._seq
        t, ranges = latest
        self.RangeData.write(RTC.TimedLongSeq(RTC.Time.from_seconds(t), ranges))
        self.counters.published += 1

    async def on_deactivated(self, ec_id: int) -> None:
        await self._stop_task()

    async def on_finalize(self) -> None:
        await self._stop_task()

    async def on_aborting(self, ec_id: int) -> None:
        await self._stop_task()

    def on_config_changed(self, changed: frozenset[str]) -> None:
        self._reprogram.set()  # the device task re-programs (or reopens, for device_port) the sensor

    # -- the device task ------------------------------------------------------------------------------------
    async def _stop_task(self) -> None:
        task, self._task = self._task, None
        while task is not None and not task.done():
            task.cancel()
            await asyncio.wait([task], timeout=1.0)  # does not swallow our own cancellation
        await self._close_stream(send_qt=True)

    async def _close_stream(self, send_qt: bool = False) -> None:
        if self._stream is None:
            return
        _, writer = self._stream
        self._stream = None
        with contextlib.suppress(Exception):
            if send_qt:
                writer.write(b"QT\n")
                await asyncio.wait_for(writer.drain(), 0.2)
            writer.close()

    def _candidates(self) -> list[str]:
        port = self.config.device_port
        if port != "auto":
            return [port]
        found: list[str] = []
        for pattern in ("/dev/ttyACM*", "/dev/ttyUSB*", "/dev/serial/by-id/*Hokuyo*"):
            found += sorted(glob.glob(pattern))
        return found

    async def _open(self) -> tuple[asyncio.StreamReader, Any]:
        """Open the configured device (probing when auto), run PP and start scanning."""
        tried: list[str] = []
        errors: list[str] = []
        for port in self._candidates():
            tried.append(port)
            try:
                async with asyncio.timeout(2.0):
                    stream = await open_stream(port)
            except (OSError, TimeoutError) as e:
                errors.append(f"{port}: {e}")
                continue
            self._stream = stream
            self._reader.clear()
            try:
                if self.config.device_port == "auto":
                    info = scip.parse_info(await self._command(b"VV", PROBE_TIMEOUT))
                    if "Hokuyo" not in info.get("VEND", "") and "URG" not in info.get("PROD", ""):
                        raise OSError(f"not a URG: {info.get('PROD', '?')}")
                await self._start_scanning()
            except (OSError, TimeoutError, scip.ScipError) as e:
                errors.append(f"{port}: {e or type(e).__name__}")
                await self._close_stream()
                continue
            self.counters.device = port
            self.counters.ports_tried = tried
            return stream
        self.counters.ports_tried = tried
        if not tried:
            raise DeviceNotFound(
                "no URG found: no port to try (auto probes /dev/ttyACM*, /dev/ttyUSB*, /dev/serial/by-id/*Hokuyo*)"
            )
        raise DeviceNotFound(f"no URG found; ports tried: {'; '.join(errors)}")

    async def _command(self, command: bytes, timeout: float = ANSWER_TIMEOUT) -> scip.Response:
        """Send a command and return its answer; scans arriving meanwhile are skipped (and counted)."""
        assert self._stream is not None
        reader, writer = self._stream
        writer.write(command + b"\n")
        await writer.drain()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            for item in self._reader.frames():
                if isinstance(item, scip.ScipError):
                    self._count_error(item)
                elif item.echo.encode() == command:
                    return item
            left = deadline - loop.time()
            if left <= 0:
                raise TimeoutError(f"no answer to {command.decode()} within {timeout} s")
            async with asyncio.timeout(left):  # not wait_for: it can swallow a cancellation (3.11)
                data = await reader.read(65536)
            if not data:
                raise ConnectionResetError("device closed the connection")
            self._reader.feed(data)

    async def _start_scanning(self) -> None:
        self._reprogram.clear()
        await self._command(b"QT")
        self.params = scip.parse_params(await self._command(b"PP"))
        self.steps = steps_for_angles(self.params, self.config.start_deg, self.config.end_deg)
        md = scip.scan_command("MD", self.steps.start, self.steps.end).rstrip(b"\n")
        answer = await self._command(md)
        self._polling = not answer.ok()
        if self._polling:
            self.log.info("MD refused (%s): polling with GD", scip.status_meaning("MD", answer.status))
            await self._command(b"BM")

    def _count_error(self, e: scip.ScipError) -> None:
        if isinstance(e, scip.ChecksumError):
            self.counters.checksum_errors += 1
        elif isinstance(e, scip.StatusError):
            self.counters.status_errors += 1
        else:
            self.counters.frame_errors += 1
        self.counters.last_error = str(e)

    def _take_scan(self, resp: scip.Response, unwrap: scip.TimestampUnwrapper) -> None:
        steps = self.steps
        try:
            scan = scip.parse_scan(resp)
        except scip.ScipError as e:
            self._count_error(e)
            return
        if steps is None or scan.start != steps.start or scan.end != steps.end:
            return  # a scan of the previous settings, still in flight after a re-program
        self.counters.scans += 1
        self.counters.sensor_time_ms = unwrap(scan.timestamp_ms)
        self._latest = (self.now(), scan.ranges)
        self._seq += 1

    async def _run(self, stream: tuple[asyncio.StreamReader, Any]) -> None:
        """Read scans for ever; reconnect after losing the device."""
        backoff = BACKOFF_MIN
        logged = False
        while True:
            try:
                await self._read_scans(stream)
            except asyncio.CancelledError:
                raise
            except (OSError, EOFError, TimeoutError, scip.ScipError) as e:
                self.counters.last_error = f"{type(e).__name__}: {e}"
                if not logged:
                    self.log.warning("lost the URG (%s); reconnecting while ACTIVE", self.counters.last_error)
                    logged = True
            await self._close_stream()
            self._latest = None
            while True:
                await asyncio.sleep(backoff)
                backoff = min(backoff * 2, BACKOFF_MAX)
                try:
                    stream = await self._open()
                except (OSError, TimeoutError, scip.ScipError):
                    continue
                self.counters.reconnects += 1
                self.log.info("URG back on %s", self.counters.device)
                backoff, logged = BACKOFF_MIN, False
                break

    async def _read_scans(self, stream: tuple[asyncio.StreamReader, Any]) -> None:
        reader = stream[0]
        unwrap = scip.TimestampUnwrapper()
        assert self.params is not None
        period = self.params.scan_period
        loop = asyncio.get_running_loop()
        while True:
            if self._reprogram.is_set():
                if self.config.device_port != self.counters.device and self.config.device_port != "auto":
                    raise ConnectionResetError(f"device_port changed to {self.config.device_port}")
                self.counters.reprograms += 1
                await self._start_scanning()
            if self._polling:
                assert self.steps is not None
                t = loop.time()
                gd = scip.scan_command("GD", self.steps.start, self.steps.end).rstrip(b"\n")
                self._take_scan(await self._command(gd), unwrap)
                await asyncio.sleep(max(0.0, t + period - loop.time()))
                continue
            try:
                async with asyncio.timeout(STALL_TIMEOUT):
                    data = await reader.read(65536)
            except TimeoutError:
                self.counters.stalls += 1
                self.log.warning("no data for %.1f s: restarting the scan", STALL_TIMEOUT)
                await self._start_scanning()
                continue
            if not data:
                raise ConnectionResetError("device closed the connection")
            self._reader.feed(data)
            for item in self._reader.frames():
                self.counters.frames += 1
                if isinstance(item, scip.ScipError):
                    self._count_error(item)
                elif item.command in ("MD", "MS", "ME") and item.status == "99":
                    self._take_scan(item, unwrap)
                elif not item.ok():
                    self._count_error(scip.StatusError(item.echo, item.status))
            self.counters.resyncs = self._reader.resyncs
            self.counters.garbage_bytes = self._reader.garbage_bytes

    # -- status ---------------------------------------------------------------------------------------------
    def extra_status(self) -> dict[str, Any]:
        c = getattr(self, "counters", None)
        if c is None:
            return {}
        d = {k: v for k, v in c.__dict__.items()}
        if self.steps is not None:
            d["steps"] = f"{self.steps.start}..{self.steps.end} ({self.steps.total} points)"
        return d

    def status_text(self) -> str:
        c = getattr(self, "counters", None)
        if c is None or self.steps is None:
            return ""
        return (
            f"{self.steps.total} pts scans={c.scans} cksum={c.checksum_errors} resync={c.resyncs} reconn={c.reconnects}"
        )


class _Info:
    """LRFInfo for one LRFCapture_URG; raises until the first successful PP."""

    def __init__(self, owner: LRFCapture_URG) -> None:
        self._owner = owner

    def _steps(self) -> StepRange:
        steps = getattr(self._owner, "steps", None)
        if steps is None:
            raise LRFNotReadyError(f"{self._owner.instance_name}: no sensor parameters yet (PP has not succeeded)")
        return steps

    def getTotalScanPoints(self) -> int:
        return self._steps().total

    def getResolution(self) -> float:
        return self._steps().resolution

    def getOffsetFOV(self) -> float:
        return self._steps().offset
