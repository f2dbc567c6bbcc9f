"""LRFCapture_URG (LRF キャプチャコンポーネント, seed 3.1): range data from a Hokuyo URG over SCIP 2.0.

Ports (seed 3.1.4)
    RangeData  OutPort  RTC::TimedLongSeq  the newest complete scan, one value per step from start to end [mm]
    LRF        provider LRFInfo            getTotalScanPoints / getResolution / getOffsetFOV

Configuration (seed 3.1.5; sets mode0/mode1/mode2 in configs/config_lrf.conf)
    device_port  "auto"  auto probes /dev/ttyACM*, /dev/ttyUSB*, /dev/serial/by-id/*Hokuyo* with VV; or a path
                         (``${RTCPY_RUNTIME_DIR}/urg0`` is expanded), or tcp://host:10940 for Ethernet models;
                         at most 4096 characters (PATH_MAX)
    start_deg    -90     first angle [deg], 0 = the sensor's 3 o'clock, CCW (the front is 90), in −360..360
    end_deg      270     last angle [deg], same convention and bounds

Angles to steps (PP gives ARES, AMIN, AMAX, AFRT)::

    step(θ) = AFRT + round((θ − 90°) · ARES / 360°),  clamped to [AMIN, AMAX], start ≤ end

Inside −360..360 a value the sensor cannot do is adjusted, never rejected (seed 3.1.5); outside, or NaN or
±inf, the value is refused with its bound named and the old one kept (no angle beyond a whole turn either
way means anything). LRFInfo then answers ``total = end − start + 1``, ``resolution = 2π / ARES`` and
``offset = π/2 + (start − AFRT) · resolution`` (the angle of the first published step); the last step's angle is
``offset + (total − 1) · resolution``. Before the first successful PP these calls raise a clear error.

The device task. One task, owned by the component (`spawn`), does all the I/O, so `on_activated` returns at
once and no probing, opening or PP runs while the execution context waits: it opens the device (probing when
auto), runs PP (every value validated), starts MD, reads frames, re-programs the sensor after a configuration
change (QT, new MD: within one or two scans), and after a lost device (unplug, SerialException, EOF) or 1 s
without a frame reconnects with back-off (0.1 s doubling to 2 s) while the component stays ACTIVE, publishing
nothing meanwhile. Every lost frame is counted. Deactivation, finalization and ERROR cancel it; it sends QT
and closes the device on its way out.

It ends, and the component enters ERROR with `last_error` (one log line, no traceback), when
- no URG answers on any port at activation (the message lists the ports tried): ERROR means stopped, so it
  does not search on by itself; ``rtcpy reset NAME`` then ``rtcpy act NAME`` searches again (the message
  says so). A URG that vanishes *after* activation is searched for while ACTIVE (seed: reconnect);
- `device_port` is changed at run time to a device where no URG answers (tried once, as at activation;
  the message names the new value and the cause). Refusing the value up front cannot be right: whether a
  path or a host is a URG is known only by opening it and asking (a path that exists may be another device, one
  that does not may appear when plugged in), and validation does no I/O. Searching on while ACTIVE would be
  blind with no error shown; ERROR stops the robot (ObstacleMonitor's obstacle_timeout) and says why.
  Set a port that answers, then reset and act;
- the URG answers PP with values no sensor can have (SCAN 0, AMIN > AMAX, ...: `scip.BadParameters`),
  at activation or later: nothing it says can be trusted, and retrying would not change the answer;
- anything unexpected (a bug): then with its traceback.

Bounded intake: whatever the device sends (a flood, garbage, a PP at its bounds streaming 3 MB/s), the device
task parses at most INTAKE_BYTES bytes and INTAKE_ANSWERS answers per INTAKE_WINDOW (`Intake`) and drops the
rest unparsed, counted (`dropped_bytes`, `throttled`, one warning); of the scans one read completes only the
newest is decoded (`superseded_scans`), so the framing and decoding work per context cycle stays bounded.

Stalls of the host are not stalls of the sensor: a read's timeout that fires more than `HOST_LAG` late means
the event loop did not run (the process was stopped with SIGSTOP, the machine suspended or starved of CPU);
the scans sent meanwhile are waiting in the buffers, so that time is not counted as silence: it is logged and
counted in `host_stalls`, and the read goes on. Only a timeout that fires on time, with nothing arriving in a
short grace after it, is a URG stall (`stalls`, restart of the scan). The rule "frames arrive but none was a
scan taken for STALL_TIMEOUT" tells them apart the same way: an owned watch task (`HostWatch`) wakes every
WATCH_PERIOD and notes a wake-up more than HOST_LAG late; a gap since the last scan taken that holds such a
stall (noted, or the watch itself overdue, when the device task resumes first) is the host's, counted in
`host_stalls`, and the device gets the whole STALL_TIMEOUT again (BS4 F6: SIGSTOP 1 s restarted the scan).

Decisions where the seed is silent
- RangeData is TimedLongSeq [mm], not the seed table's TimedOctetSeq (ranges up to 60000 mm do not fit an
  octet; its consumer Urg_to_Obstacles takes TimedLongSeq). Values below DMIN are the sensor's error codes,
  passed on unchanged.
- The time stamp is the host's clock when the scan arrived (the clock the rest of the system compares with),
  not the sensor's 24-bit counter; the sensor's time is kept, unwrapped, in the status counters.
- A URG that cannot stream (MD refused) is polled with GD once per scan period.
- A scan is taken only when its echo repeats the command sent (MD: all but the last two digits, the scans
  still to come). A frame of other steps, cluster or kind is consistent with its own echo, so the reader's
  length checks pass it, but its values are not the steps LRFInfo describes: refused and counted
  (`echo_mismatches`), never published.
"""

from __future__ import annotations

import asyncio
import contextlib
import glob
import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from rtcpy import ConfigModel, DataFlowComponent, OutPort, ServiceProvider, expand, param
from rtcpy_idl import RTC, LRFInfo, LRFNotReadyError

from .hokuyo import scip
from .hokuyo.transport import open_stream

__all__ = ["DeviceNotFound", "LRFCapture_URG", "StepRange", "UnusableDevice", "steps_for_angles"]

STALL_TIMEOUT = 1.0  # [s] without a frame, or without a scan taken, before the scan is restarted
ANSWER_TIMEOUT = 1.0  # [s] to wait for the answer to a command
PROBE_TIMEOUT = 0.5  # [s] for a probed port to answer VV
OPEN_TIMEOUT = 2.0  # [s] to open a port (a TCP connect)
HOST_LAG = 0.25  # [s] a timeout firing this late means the event loop itself did not run
GRACE = 0.05  # [s] after an on-time timeout, for bytes that arrived with it
WATCH_PERIOD = 0.05  # [s] between two wake-ups of the host-stall watch (HostWatch)
READ_SIZE = 4096  # [bytes] per read: one feed of the frame reader stays short, whatever the device sends
DROP_READ_SIZE = 1 << 16  # [bytes] per read while the intake drops: dropping costs a copy, no parsing
INTAKE_WINDOW = 0.1  # [s] of loop time over which the intake is bounded (Intake)
INTAKE_BYTES = 64 * 1024  # [bytes] fed to the frame reader per window: 640 KiB/s, 5× a UTM-30LX's MD stream
INTAKE_ANSWERS = 20  # answers taken per window: 200/s, 5× a 40 Hz stream, 2× the fastest scan a PP may state
BACKOFF_MIN, BACKOFF_MAX = 0.1, 2.0  # [s]
SCAN_KINDS = frozenset(("MD", "MS", "ME", "GD", "GS"))  # the commands whose answers carry a scan
ANGLE_LIMIT = 360.0  # [deg] start_deg and end_deg lie in −360..360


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


class HostWatch:
    """Whether this process stopped running (module docstring, host stalls): `run` wakes every WATCH_PERIOD
    [s] of loop time and notes when a wake-up came more than HOST_LAG late (the loop did not run meanwhile)."""

    def __init__(self, now: float) -> None:
        self.beat = now  # [s, loop time] of the last wake-up
        self.stalled_at = -math.inf  # [s, loop time] of the last wake-up that came late

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            due = loop.time() + WATCH_PERIOD
            await asyncio.sleep(WATCH_PERIOD)
            self.beat = loop.time()
            if self.beat - due > HOST_LAG:
                self.stalled_at = self.beat

    def stalled_since(self, since: float, now: float) -> bool:
        """Whether the loop stopped after `since` [s]: a late wake-up noted after it, or the watch itself
        overdue by more than HOST_LAG now (the device task resumed before it)."""
        return self.stalled_at > since or now - self.beat > WATCH_PERIOD + HOST_LAG


class Intake:
    """How much of the device's bytes the device task parses: per INTAKE_WINDOW of loop time at most
    INTAKE_BYTES bytes fed to the frame reader and INTAKE_ANSWERS answers taken. Past the bytes bound the rest
    of the window is read and dropped unparsed, counted; the next window parses again (the reader resyncs at
    the next echo). Past the answers bound (`answers_spent`: a flood of tiny answers) the reader stops at the
    bound (`FrameReader.feed`'s max_ready) and, for the rest of the window, only the scan requested is looked
    for (one `bytes.find` of its echo per piece, the bytes before it dropped, counted) and read, one answer at
    a time: a flood costs a bounded amount of framing per window and the good scans among it still come. A
    hostile or broken URG, or a PP at its bounds (10,000 steps 100 times a second, 3 MB/s), costs at most that
    much framing per window, whatever it sends; the newest bytes still come first (read and dropped, never left
    to queue, so what is parsed stays fresh)."""

    def __init__(self, window: float = INTAKE_WINDOW, max_bytes: int = INTAKE_BYTES, max_answers: int = INTAKE_ANSWERS):
        self.window, self.max_bytes, self.max_answers = window, max_bytes, max_answers
        self.ends = -math.inf  # loop time at which the current window ends
        self.bytes = 0
        self.answers = 0
        self.dropping = False  # the window's bytes are spent: everything is dropped
        self.answers_spent = False  # the window's answers are spent: only the requested scan is read
        self.dropped_bytes = 0
        self.throttled = 0  # windows whose bound was reached

    def roll(self, now: float) -> None:
        """A new window begins at `now` when the current one has ended."""
        if now >= self.ends:
            self.ends, self.bytes, self.answers = now + self.window, 0, 0
            self.dropping = self.answers_spent = False

    def admit(self, now: float, size: int) -> bool:
        """Whether `size` bytes read at `now` may be fed (False: they are dropped, counted)."""
        self.roll(now)
        if not self.dropping and self.bytes + size > self.max_bytes:
            self._exhausted()
            self.dropping = True
        if self.dropping:
            self.dropped_bytes += size
            return False
        self.bytes += size
        return True

    def answers_left(self) -> int:
        """Answers the next feed may complete: up to one past the bound (which then spends the window), or
        one (the requested scan) once it is spent."""
        return 1 if self.answers_spent else max(1, self.max_answers + 1 - self.answers)

    def took(self, answers: int) -> bool:
        """Count the answers a feed gave; False when that exhausted the window's answers."""
        self.answers += answers
        if not self.answers_spent and self.answers > self.max_answers:
            self._exhausted()
            self.answers_spent = True
            return False
        return not (self.dropping or self.answers_spent)

    def read_size(self) -> int:
        return DROP_READ_SIZE if self.dropping or self.answers_spent else READ_SIZE

    def _exhausted(self) -> None:
        if not (self.dropping or self.answers_spent):
            self.throttled += 1


@dataclass
class Counters:
    """What `rtcpy cat` shows of the device (counts since activation)."""

    frames: int = 0  # answers and errors read while scanning
    scans: int = 0  # scans taken
    published: int = 0  # scans written on RangeData
    checksum_errors: int = 0
    frame_errors: int = 0  # garbled or cut answers
    status_errors: int = 0  # answers with an error status
    echo_mismatches: int = 0  # scans refused: their echo is not the scan command sent (other steps, cluster, kind)
    resyncs: int = 0  # recoveries after garbage or a cut answer
    garbage_bytes: int = 0  # bytes outside any answer
    dropped_bytes: int = 0  # bytes read but not parsed: the intake's bound per window was reached (Intake)
    throttled: int = 0  # windows in which the intake's bound was reached
    superseded_scans: int = 0  # whole scans not decoded because a newer one came in the same read
    reconnects: int = 0
    stalls: int = 0  # the URG sent nothing for STALL_TIMEOUT while this process ran: scan restarted
    host_stalls: int = 0  # this process did not run for more than HOST_LAG: not counted as URG silence
    reprograms: int = 0
    sensor_time_ms: int = 0
    last_error: str = ""
    device: str = ""
    ports_tried: list[str] = field(default_factory=list)


class DeviceNotFound(OSError):
    """No URG answered on any port tried."""

    show_traceback = False  # an operational fault explained by its message: rtcpy logs one line


class _PortChanged(Exception):
    """device_port now names another device (a runtime change): the device task switches."""


class UnusableDevice(RuntimeError):
    """The URG answered, but what it says (its PP parameters) no sensor can have."""

    show_traceback = False


class LRFCapture_URG(DataFlowComponent):
    """Publishes URG scans on RangeData and what they cover through LRFInfo (module docstring)."""

    events: ClassVar[dict[str, str] | None] = {}  # emits none

    RangeData = OutPort(RTC.TimedLongSeq)
    LRF: ServiceProvider[LRFInfo] = ServiceProvider(LRFInfo)

    class Config(ConfigModel):
        device_port: str = param(
            "auto",
            max_length=4096,
            description="auto (probe /dev/ttyACM*, /dev/ttyUSB*, /dev/serial/by-id/*Hokuyo*), a device path "
            "(${RTCPY_RUNTIME_DIR} expanded) or tcp://host:port",
        )
        start_deg: float = param(
            -90.0,
            ge=-ANGLE_LIMIT,
            le=ANGLE_LIMIT,
            unit="deg",
            description="first angle, 0 = the sensor's 3 o'clock, CCW (front 90); adjusted to the sensor's range",
        )
        end_deg: float = param(
            270.0,
            ge=-ANGLE_LIMIT,
            le=ANGLE_LIMIT,
            unit="deg",
            description="last angle, same convention; adjusted to the sensor's range",
        )

    # -- lifecycle ------------------------------------------------------------------------------------------
    def on_initialize(self) -> None:
        self.LRF.register(_Info(self))
        self.counters = Counters()
        self.params: scip.SensorParams | None = None
        self.steps: StepRange | None = None
        self._latest: tuple[float, np.ndarray] | None = None
        self._published_seq = 0
        self._seq = 0
        self._reprogram = asyncio.Event()
        self._stream: tuple[asyncio.StreamReader, Any] | None = None
        self._reader = scip.FrameReader()
        self._intake = Intake()
        self._polling = False
        self._drained = False  # the last read took all the reader held (`_receive`): no need to yield after it
        self._port = ""
        self._scan_request = b""  # the MD (or GD) line sent, without LF: what every scan's echo must repeat
        self._opened_as = ""  # device_port (expanded) when the device now open was opened
        self._watch = HostWatch(math.inf)  # replaced at each activation (a beat in the future: never overdue)

    def on_activated(self, ec_id: int) -> None:
        """Returns at once: the device task opens the device (see the module docstring)."""
        self.counters = Counters()
        self._reader = scip.FrameReader()
        self._intake = Intake()
        self._latest = None
        self._reprogram.clear()
        self._watch = HostWatch(asyncio.get_running_loop().time())
        self.spawn(self._watch.run(), "host watch")
        self.spawn(self._device(), "device")

    def on_execute(self, ec_id: int) -> None:
        latest = self._latest
        if latest is None or self._seq == self._published_seq:
            return
        self._published_seq = self._seq
        t, ranges = latest
        self.RangeData.write(RTC.TimedLongSeq(RTC.Time.from_seconds(t), ranges))
        self.counters.published += 1

    def on_config_changed(self, changed: frozenset[str]) -> None:
        self._reprogram.set()  # the device task re-programs (or reopens, for device_port) the sensor

    # -- the device task ------------------------------------------------------------------------------------
    async def _device(self) -> None:
        """Open, then read scans for ever, reconnecting after a lost device. Ends only by an exception, which
        puts the component in ERROR (module docstring)."""
        try:
            await self._open_or_fail()
            logged = False
            while True:
                try:
                    await self._read_scans()
                except _PortChanged:
                    self._switch_port()
                    await self._open_or_fail(f"device_port changed to {self.config.device_port!r}: ")
                    continue
                except (OSError, EOFError, TimeoutError, scip.ScipError) as e:
                    self.counters.last_error = f"{type(e).__name__}: {e}"
                    if not logged:
                        self.log.warning("lost the URG (%s); reconnecting while ACTIVE", self.counters.last_error)
                        logged = True
                self._close_stream()
                self._latest = None
                await self._reconnect()
                logged = False
        finally:
            self._close_stream(send_qt=True)

    async def _open_or_fail(self, why: str = "") -> None:
        """Open the configured device once; no URG there is DeviceNotFound (ERROR), saying how to search again."""
        try:
            await self._open()
        except DeviceNotFound as e:
            name = self.instance_name
            raise DeviceNotFound(f"{why}{e}; to search again: rtcpy reset {name}, then rtcpy act {name}") from None

    def _port_changed(self) -> bool:
        """Whether device_port now names another device than the one opened (a runtime change)."""
        return expand(self.config.device_port) != self._opened_as

    def _switch_port(self) -> None:
        """Leave the old device for the one device_port now names (tried once by the caller)."""
        self.log.info("device_port changed to %r: closing %s", self.config.device_port, self.counters.device)
        self._close_stream(send_qt=True)
        self._latest = None
        self._reprogram.clear()

    async def _reconnect(self) -> None:
        backoff = BACKOFF_MIN
        while True:
            await asyncio.sleep(backoff)
            backoff = min(backoff * 2, BACKOFF_MAX)
            if self._port_changed():  # changed while the old device was away: the new one is tried once
                self._switch_port()
                await self._open_or_fail(f"device_port changed to {self.config.device_port!r}: ")
                return
            try:
                await self._open()
            except (OSError, TimeoutError, scip.ScipError) as e:
                self.counters.last_error = f"{type(e).__name__}: {e}"
                continue
            self.counters.reconnects += 1
            self.log.info("URG back on %s", self.counters.device)
            return

    def _close_stream(self, send_qt: bool = False) -> None:
        """Close the device now (no await: also on the way out of a cancelled task); a QT written first
        is flushed by the transport as it closes."""
        if self._stream is None:
            return
        _, writer = self._stream
        self._stream = None
        with contextlib.suppress(Exception):
            if send_qt:
                writer.write(b"QT\n")
            writer.close()

    def _candidates(self) -> list[str]:
        port = expand(self.config.device_port)
        if port != "auto":
            return [port]
        found: list[str] = []
        for pattern in ("/dev/ttyACM*", "/dev/ttyUSB*", "/dev/serial/by-id/*Hokuyo*"):
            found += sorted(glob.glob(pattern))
        return found

    async def _open(self) -> None:
        """Open the configured device (probing when auto), run PP and start scanning."""
        tried: list[str] = []
        errors: list[str] = []
        auto = self.config.device_port == "auto"
        for port in self._candidates():
            tried.append(port)
            try:
                async with asyncio.timeout(OPEN_TIMEOUT):
                    self._stream = await open_stream(port)
            except (OSError, TimeoutError) as e:
                errors.append(f"{port}: {e or type(e).__name__}")
                continue
            self._reader.clear()
            self._port = port
            try:
                if auto:
                    info = scip.parse_info(await self._command(b"VV", PROBE_TIMEOUT))
                    if "Hokuyo" not in info.get("VEND", "") and "URG" not in info.get("PROD", ""):
                        raise OSError(f"not a URG: {info.get('PROD', '?')}")
                await self._start_scanning()
            except (OSError, TimeoutError, scip.ScipError) as e:
                errors.append(f"{port}: {e or type(e).__name__}")
                self._close_stream()
                continue
            except BaseException:
                self._close_stream()
                raise
            self.counters.device = port
            self.counters.ports_tried = tried
            self._opened_as = expand(self.config.device_port)
            return
        self.counters.ports_tried = tried
        if not tried:
            raise DeviceNotFound(
                "no URG found: no port to try (auto probes /dev/ttyACM*, /dev/ttyUSB*, /dev/serial/by-id/*Hokuyo*)"
            )
        raise DeviceNotFound(f"no URG found; ports tried: {'; '.join(errors)}")

    async def _receive(self, reader: asyncio.StreamReader, timeout: float, waiting_for: str) -> bool:
        """Read once and feed the frame reader what the intake admits, READ_SIZE bytes at a time (the answers
        of each piece counted before the next); False at the device's EOF."""
        size = self._intake.read_size()
        data = await self._read(reader, timeout, waiting_for, size)
        if not data:
            return False
        self._drained = len(data) < size  # StreamReader.read(n) returns all it holds when that is under n
        now = asyncio.get_running_loop().time()
        intake, frames = self._intake, self._reader
        for i in range(0, len(data), READ_SIZE):
            piece = data[i : i + READ_SIZE]
            intake.roll(now)
            if intake.answers_spent and not intake.dropping and not frames.pending():
                piece = self._from_scan_echo(piece)  # skipping is one find: not counted against the bytes bound
                if not piece:
                    continue
            if not intake.admit(now, len(piece)):
                continue
            ready = frames.ready()
            intake.dropped_bytes += frames.feed(piece, ready + intake.answers_left())
            intake.took(frames.ready() - ready)
        if intake.dropping:  # an answer the reader holds half-read is dropped too, never glued to later bytes
            intake.dropped_bytes += frames.drop_partial()
        if intake.throttled and not self.counters.throttled:  # once per activation
            self.log.warning(
                "the URG sends more than %d bytes or %d answers in %.1f s: the rest of each such window is "
                "dropped unparsed but for the scans asked for (dropped_bytes, throttled in rtcpy cat)",
                intake.max_bytes,
                intake.max_answers,
                intake.window,
            )
        self.counters.dropped_bytes = intake.dropped_bytes
        self.counters.throttled = intake.throttled
        return True

    def _from_scan_echo(self, piece: bytes) -> bytes:
        """Once the window's answers are spent (Intake): `piece` from the echo line of the requested scan (MD:
        all but the last two digits), the bytes before it dropped and counted; nothing when it holds none."""
        request = self._scan_request[:-2] if self._scan_request[:2] == b"MD" else self._scan_request
        if not request:
            self._intake.dropped_bytes += len(piece)
            return b""
        k = 0 if piece.startswith(request) else piece.find(b"\n" + request) + 1
        if k <= 0 and not piece.startswith(request):
            self._intake.dropped_bytes += len(piece)
            return b""
        self._intake.dropped_bytes += k
        return piece[k:]

    async def _read(
        self, reader: asyncio.StreamReader, timeout: float, waiting_for: str, size: int = READ_SIZE
    ) -> bytes:
        """`reader.read` with a timeout that counts only time this process ran (module docstring): a timeout
        firing more than HOST_LAG late gives the device the whole timeout again (what it sent meanwhile comes
        at once); one firing on time is a TimeoutError unless bytes arrive within GRACE after it."""
        loop = asyncio.get_running_loop()
        while True:
            deadline = loop.time() + max(timeout, 0.0)
            try:
                async with asyncio.timeout_at(deadline):  # not wait_for: it can swallow a cancellation (3.11)
                    return await reader.read(size)
            except TimeoutError:
                late = loop.time() - deadline
            if late > HOST_LAG:
                self.counters.host_stalls += 1
                self.log.warning(
                    "this process did not run for at least %.2f s (stopped, suspended or starved of CPU): "
                    "not counted as URG silence, reading on",
                    late,
                )
                continue
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(GRACE):
                    return await reader.read(size)
            raise TimeoutError(f"the URG sent nothing for {timeout:.1f} s while waiting for {waiting_for}")

    async def _command(self, command: bytes, timeout: float = ANSWER_TIMEOUT) -> scip.Response:
        """Send a command and return its answer; scans arriving meanwhile are skipped (and counted)."""
        assert self._stream is not None
        reader, writer = self._stream
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        writer.write(command + b"\n")
        async with asyncio.timeout_at(deadline):
            await writer.drain()
        name = command.decode()
        while True:
            for item in self._reader.frames():
                if isinstance(item, scip.ScipError):
                    self._count_error(item)
                elif item.echo.encode() == command:
                    return item
            if loop.time() >= deadline:
                raise TimeoutError(f"no answer to {name} within {timeout} s")
            if not await self._receive(reader, deadline - loop.time(), f"the answer to {name}"):
                raise ConnectionResetError("device closed the connection")

    async def _start_scanning(self) -> None:
        """QT, PP (validated: a hostile answer makes the device unusable), MD (or GD polling)."""
        self._reprogram.clear()
        await self._command(b"QT")
        try:
            params = scip.parse_params(await self._command(b"PP"))
        except scip.BadParameters as e:
            raise UnusableDevice(f"{self._port}: {e}") from None
        self.params = params
        self.steps = steps_for_angles(params, self.config.start_deg, self.config.end_deg)
        md = scip.scan_command("MD", self.steps.start, self.steps.end).rstrip(b"\n")
        self._scan_request = b""  # nothing is taken until the sensor has accepted a request
        answer = await self._command(md)
        self._polling = not answer.ok()
        if self._polling:
            self.log.info("MD refused (%s): polling with GD", scip.status_meaning("MD", answer.status))
            await self._command(b"BM")
            md = scip.scan_command("GD", self.steps.start, self.steps.end).rstrip(b"\n")
        self._scan_request = md

    def _count_error(self, e: scip.ScipError) -> None:
        """Count an error by kind; a malformed answer whose echo is a scan command other than the one sent is an
        echo mismatch (the reader refuses a frame whose data disagree with its own echo before anyone compares
        that echo with the request: a URG echoing another start step over the requested steps' data was
        counted as frame errors, never as mismatches)."""
        if isinstance(e, scip.FrameError) and e.echo[:2] in SCAN_KINDS and not self._is_request(e.echo):
            self._echo_mismatch(e.echo, f" ({e})")
            return
        if isinstance(e, scip.ChecksumError):
            self.counters.checksum_errors += 1
        elif isinstance(e, scip.StatusError):
            self.counters.status_errors += 1
        else:
            self.counters.frame_errors += 1
        self.counters.last_error = str(e)

    def _is_request(self, echo: str) -> bool:
        """Whether `echo` repeats the scan request sent, except, for MD, the last two digits (the scans still to
        come)."""
        request = self._scan_request.decode()
        return echo == request or (request[:2] == "MD" and len(echo) == len(request) and echo[:-2] == request[:-2])

    def _echo_mismatch(self, echo: str, detail: str = "") -> None:
        self.counters.echo_mismatches += 1
        request = self._scan_request.decode()
        self.counters.last_error = f"scan refused: echo {echo[:20]!r}, asked for {request or 'nothing'}{detail}"

    def _echo_matches(self, resp: scip.Response) -> bool:
        """Whether a scan answers the request sent (`_is_request`). A frame of other steps, cluster or kind is
        consistent with its own echo, so its length checks pass, but its values are not the steps LRFInfo
        describes: refused, counted."""
        same = self._is_request(resp.echo)
        if not same:
            self._echo_mismatch(resp.echo)
        return same

    def _take_scan(self, resp: scip.Response, unwrap: scip.TimestampUnwrapper) -> None:
        steps = self.steps
        if steps is None or not self._echo_matches(resp):
            return
        try:
            scan = scip.parse_scan(resp)
        except scip.ScipError as e:
            self._count_error(e)
            return
        if len(scan.ranges) != steps.total:  # cannot happen once the echo matched: checked all the same
            self.counters.echo_mismatches += 1
            return
        self.counters.scans += 1
        self.counters.sensor_time_ms = unwrap(scan.timestamp_ms)
        self._latest = (self.now(), scan.ranges)
        self._seq += 1

    async def _read_scans(self) -> None:
        assert self._stream is not None and self.params is not None
        reader = self._stream[0]
        unwrap = scip.TimestampUnwrapper()
        loop = asyncio.get_running_loop()
        last_scan = (self._seq, loop.time())  # a device that talks but sends no scan is stalled too
        while True:
            if self._seq != last_scan[0]:
                last_scan = (self._seq, loop.time())
            elif not self._polling and loop.time() - last_scan[1] > STALL_TIMEOUT:
                if self._watch.stalled_since(last_scan[1], loop.time()):
                    self._host_stall(loop.time() - last_scan[1])
                    last_scan = (self._seq, loop.time())
                    continue
                self.counters.stalls += 1
                self.log.warning("frames arrive but none was a scan taken for %.1f s (%s): restarting the scan "
                                 "(stall %d)", STALL_TIMEOUT, self.counters.last_error or "no error seen",
                                 self.counters.stalls)  # fmt: skip
                await self._start_scanning()
                last_scan = (self._seq, loop.time())
                continue
            if self._reprogram.is_set():
                if self._port_changed():
                    raise _PortChanged
                self.counters.reprograms += 1
                await self._start_scanning()
            if self._polling:
                assert self.steps is not None
                t = loop.time()
                self._take_scan(await self._command(self._scan_request), unwrap)
                await asyncio.sleep(max(0.0, t + self.params.scan_period - loop.time()))
                continue
            try:
                received = await self._receive(reader, STALL_TIMEOUT, "scans")
            except TimeoutError as e:
                self.counters.stalls += 1
                self.log.warning("%s: restarting the scan (stall %d)", e, self.counters.stalls)
                await self._start_scanning()
                continue
            if not received:
                raise ConnectionResetError("device closed the connection")
            self._take_frames(unwrap)
            if not self._drained:  # read() does not yield while bytes are buffered: a flood must not starve the
                await asyncio.sleep(0)  # loop; once the reader is drained, the next read waits (and yields) anyway

    def _host_stall(self, gap: float) -> None:
        """Count and say a gap without scans that holds a stall of this process (module docstring)."""
        self.counters.host_stalls += 1
        self.log.warning(
            "no scan taken for %.2f s, but this process did not run for part of it (stopped, suspended or starved "
            "of CPU): not counted as a URG stall, reading on",
            gap,
        )

    def _take_frames(self, unwrap: scip.TimestampUnwrapper) -> None:
        """Count what the last feed completed; decode only its newest scan (one decode per read at most: only
        the newest scan is published anyway)."""
        newest: scip.Response | None = None
        for item in self._reader.frames():
            self.counters.frames += 1
            if isinstance(item, scip.ScipError):
                self._count_error(item)
            elif item.command in ("MD", "MS", "ME") and item.status == "99":
                if newest is not None:
                    self.counters.superseded_scans += 1
                newest = item
            elif not item.ok():
                self._count_error(scip.StatusError(item.echo, item.status))
        if newest is not None:
            self._take_scan(newest, unwrap)
        self.counters.resyncs = self._reader.resyncs
        self.counters.garbage_bytes = self._reader.garbage_bytes

    # -- status ---------------------------------------------------------------------------------------------
    def extra_status(self) -> dict[str, Any]:
        c = getattr(self, "counters", None)
        if c is None:
            return {}
        d = dict(c.__dict__)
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

    def min_range_mm(self) -> int:
        """[mm] the device's DMIN from its PP (values below are error codes). An in-process extension beside
        the IDL's three operations (no IDL change: the seed's LRFInfo stays as it is); Urg_to_Obstacles asks
        for it when the service is connected in the same process."""
        self._steps()  # raises LRFNotReadyError before the first PP
        params = getattr(self._owner, "params", None)
        if params is None:
            raise LRFNotReadyError(f"{self._owner.instance_name}: no sensor parameters yet (PP has not succeeded)")
        return int(params.dmin)
