"""SCIP 2.0, the host side: Hokuyo's protocol for URG laser range finders, as pure functions.

No runtime, no I/O: bytes in, typed values out (and the reverse, used by the simulated sensor).

Framing. The host sends ``CMD params\\n``. The sensor answers with the echo of the command line, a status
line of two characters and a checksum character, data lines each ending in a checksum character, and an
empty line (so every answer ends in ``\\n\\n``)::

    MD0000108001000\\n  99b\\n  <timestamp 4 chars><sum>\\n  <64 data chars><sum>\\n ... <rest><sum>\\n  \\n

Checksum: ``(sum of the line's bytes & 0x3F) + 0x30``. For ``KEY:value;`` information lines (VV, PP, II)
the sum covers the bytes before the ``;`` (checked on the real sensors' bytes in shared/fixtures/urg).

Encoding. Values are written in 2, 3 or 4 characters of 6 bits each (``char − 0x30``), most significant
first: 2 characters (MS/GS, 12 bits), 3 (MD/GD/ME, 18 bits), 4 (time stamps, 24 bits, wrapping every
4.66 hours). Data longer than 64 characters is cut into 64-character lines, so one value may be split
across two lines: the lines are joined before decoding. Decoding is vectorised with numpy.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ChecksumError",
    "FrameError",
    "FrameReader",
    "Response",
    "Scan",
    "ScipError",
    "SensorParams",
    "StatusError",
    "TimestampUnwrapper",
    "checksum",
    "decode",
    "encode",
    "encode_response",
    "parse_info",
    "parse_params",
    "parse_response",
    "parse_scan",
    "scan_command",
    "status_meaning",
]

BLOCK = 64  # data characters per line
TIMESTAMP_WRAP = 1 << 24  # [ms]


class ScipError(Exception):
    """Any SCIP protocol error."""


class ChecksumError(ScipError):
    def __init__(self, line: bytes, expected: int) -> None:
        self.line = line
        super().__init__(f"checksum error in line {line[:24]!r}: expected {chr(expected)!r}, got {line[-1:]!r}")


class FrameError(ScipError):
    """Bytes that are not a well-formed SCIP answer (garbage, truncated or cut frames)."""


_COMMON = {
    "0A": "unable to create transmission data or reply command internally",
    "0B": "buffer shortage or command repeated that is already processed",
    "0C": "command with insufficient parameters 1",
    "0D": "undefined command 1",
    "0E": "undefined command 2",
    "0F": "command with insufficient parameters 2",
    "10": "string character in command exceeds 16 letters",
    "11": "string character has invalid letters",
    "12": "sensor is now in firmware update mode",
}
_SCAN = {
    "00": "command received without any error",
    "01": "starting step has non-numeric value",
    "02": "end step has non-numeric value",
    "03": "cluster count has non-numeric value",
    "04": "end step is out of range",
    "05": "end step is smaller than starting step",
    "06": "scan interval has non-numeric value",
    "07": "number of scans has non-numeric value",
    "98": "resumption of process after confirming normal laser operation",
    "99": "scan data follow",
}
_SPECIFIC = {
    "BM": {"00": "laser switched on", "01": "unable to control due to laser malfunction", "02": "laser was already on"},
    "QT": {"00": "laser switched off"},
    "RS": {"00": "reset"},
    "TM": {
        "00": "ok",
        "01": "invalid control code",
        "02": "adjust mode already on",
        "03": "adjust mode already off",
        "04": "adjust mode is off",
    },
}
_OK = {"00", "99"}
_OK_BY_COMMAND = {"BM": {"00", "02"}, "TM": {"00", "02", "03"}}


def status_meaning(command: str, code: str) -> str:
    """What a status code means for a command (SCIP 2.0 specification)."""
    cmd = command[:2]
    if cmd in ("MD", "MS", "GD", "GS", "ME") and code in _SCAN:
        return _SCAN[code]
    if code in _SPECIFIC.get(cmd, {}):
        return _SPECIFIC[cmd][code]
    if code in _COMMON:
        return _COMMON[code]
    if code == "00":
        return "ok"
    if code.isdigit() and 21 <= int(code) <= 49:
        return "processing stopped to verify the error"
    if code.isdigit() and 50 <= int(code) <= 97:
        return "hardware trouble (laser, motor malfunction)"
    return "unknown status"


class StatusError(ScipError):
    def __init__(self, command: str, code: str) -> None:
        self.command, self.code, self.meaning = command, code, status_meaning(command, code)
        super().__init__(f"{command[:2]}: status {code}: {self.meaning}")


def checksum(data: bytes) -> int:
    return (sum(data) & 0x3F) + 0x30


# -- value encoding --------------------------------------------------------------------------------------
def decode(data: bytes, width: int) -> np.ndarray:
    """Decode `width`-character values (vectorised); raises FrameError on a length or character error."""
    if len(data) % width:
        raise FrameError(f"{len(data)} data characters is not a multiple of {width}")
    if len(data) <= 8:  # a time stamp: numpy's per-call cost would dominate
        out = []
        for i in range(0, len(data), width):
            v = 0
            for ch in data[i : i + width]:
                if not 0x30 <= ch <= 0x6F:
                    raise FrameError("data character outside 0x30..0x6F")
                v = (v << 6) | (ch - 0x30)
            out.append(v)
        return np.array(out, dtype=np.int32)
    six = np.frombuffer(data, dtype=np.uint8) - np.uint8(0x30)  # below 0x30 wraps to ≥ 0xD0
    if (six & 0xC0).any():
        raise FrameError("data character outside 0x30..0x6F")
    six = six.reshape(-1, width).astype(np.int32)  # 4 characters are 24 bits: int32 holds every value
    value = six[:, 0] << 6 * (width - 1)
    for i in range(1, width):
        value |= six[:, i] << 6 * (width - 1 - i)
    return value


def encode(values: np.ndarray | list[int], width: int) -> bytes:
    """Encode non-negative integers in `width` characters each."""
    v = np.asarray(values, dtype=np.int64)
    if v.size and (v.min() < 0 or v.max() >= 1 << (6 * width)):
        raise ValueError(f"values must lie in 0..{(1 << (6 * width)) - 1} for {width}-character encoding")
    shifts = 6 * np.arange(width - 1, -1, -1)
    chars = ((v[:, None] >> shifts) & 0x3F) + 0x30
    return chars.astype(np.uint8).tobytes()


def blocks(data: bytes) -> bytes:
    """Cut data into ≤ 64-character lines, each with its checksum and LF."""
    out = bytearray()
    for i in range(0, len(data), BLOCK):
        chunk = data[i : i + BLOCK]
        out += chunk
        out.append(checksum(chunk))
        out += b"\n"
    return bytes(out)


# -- commands ------------------------------------------------------------------------------------------
def scan_command(kind: str, start: int, end: int, cluster: int = 1, interval: int = 0, scans: int = 0) -> bytes:
    """MD/MS/ME (continuous: interval, number of scans, 0 = for ever) or GD/GS (one scan)."""
    if kind in ("GD", "GS"):
        return f"{kind}{start:04d}{end:04d}{cluster:02d}\n".encode()
    if kind not in ("MD", "MS", "ME"):
        raise ValueError(f"not a scan command: {kind}")
    return f"{kind}{start:04d}{end:04d}{cluster:02d}{interval:01d}{scans:02d}\n".encode()


# -- answers --------------------------------------------------------------------------------------------
class Response:
    """One answer: the echoed command, the status code and the data lines (checksums checked and removed).

    For data answers `payload` is the data lines after the first (the time stamp, for scans) joined; `lines`
    is then built from it only when asked for."""

    __slots__ = ("_lines", "echo", "first", "payload", "status")

    def __init__(
        self,
        echo: str,
        status: str,
        lines: list[bytes] | None = None,
        payload: bytes | None = None,
        first: bytes | None = None,
    ):
        self.echo, self.status, self._lines, self.payload, self.first = echo, status, lines, payload, first

    @property
    def lines(self) -> list[bytes]:
        if self._lines is None:
            p = self.payload or b""
            self._lines = [self.first or b"", *(p[i : i + BLOCK] for i in range(0, len(p), BLOCK))]
        return self._lines

    @property
    def command(self) -> str:
        return self.echo[:2]

    def ok(self) -> bool:
        return self.status in _OK_BY_COMMAND.get(self.command, _OK)

    def raise_for_status(self) -> Response:
        if not self.ok():
            raise StatusError(self.echo, self.status)
        return self

    def __repr__(self) -> str:
        return f"Response({self.echo!r}, {self.status!r}, {len(self.lines)} lines)"


def _check_line(line: bytes, info: bool) -> bytes:
    """Strip and verify the checksum character of one line."""
    if len(line) < 2:
        raise FrameError(f"line too short for a checksum: {line!r}")
    body, got = line[:-1], line[-1]
    covered = body[:-1] if info and body.endswith(b";") else body
    expected = checksum(covered)
    if got != expected:
        raise ChecksumError(line, expected)
    return body


def parse_response(frame: bytes) -> Response:
    """Parse one answer (the bytes up to and including the closing empty line). Every line's checksum is
    verified; ChecksumError or FrameError otherwise."""
    if not frame.endswith(b"\n\n"):
        raise FrameError("an answer ends with an empty line")
    parts = frame[:-1].split(b"\n", 3)  # echo, status, first data line, the rest (each line ends in LF)
    if len(parts) < 3:
        raise FrameError(f"an answer has an echo and a status line: {frame[:40]!r}")
    echo, status = parts[0], parts[1]
    if len(status) == 3:
        _check_line(status, info=False)
    elif len(status) != 2:  # SCIP 1.1-style status without checksum is accepted
        raise FrameError(f"bad status line {status!r}")
    try:
        echo_text = echo.decode("ascii")
    except UnicodeDecodeError:
        raise FrameError(f"echo is not ASCII: {echo[:20]!r}") from None
    status_text = status[:2].decode("ascii", "replace")
    if len(parts) == 3:  # no data lines
        return Response(echo_text, status_text, [])
    first, rest = parts[2], parts[3]
    if echo_text[:2] in ("VV", "PP", "II"):
        lines = [first, *rest.split(b"\n")[:-1]]
        return Response(echo_text, status_text, [_check_line(line, info=True) for line in lines])
    return Response(echo_text, status_text, None, _check_blocks(rest), _check_line(first, info=False))


def _check_blocks(rest: bytes) -> bytes:
    """The data lines after the first, `rest` (each ending in LF): verified and joined without checksums.
    Scan data are 64-character blocks (66 bytes with checksum and LF) and a shorter last one: the blocks are
    checked as one numpy array."""
    full = len(rest) // (BLOCK + 2)
    if full:
        block = np.frombuffer(rest, dtype=np.uint8, count=full * (BLOCK + 2)).reshape(full, BLOCK + 2)
        if (block[:, -1] == 0x0A).all():
            expected = (block[:, :BLOCK].sum(axis=1, dtype=np.uint32) & 0x3F) + 0x30
            bad = np.flatnonzero(expected != block[:, BLOCK])
            if bad.size:
                i = int(bad[0]) * (BLOCK + 2)
                raise ChecksumError(rest[i : i + BLOCK + 1], int(expected[bad[0]]))
            tail = rest[full * (BLOCK + 2) :]
            last = _check_line(tail[:-1], info=False) if tail else b""
            if tail and (not tail.endswith(b"\n") or b"\n" in tail[:-1]):
                raise FrameError("malformed last data line")
            return block[:, :BLOCK].tobytes() + last
    return b"".join(_check_line(line, info=False) for line in rest.split(b"\n")[:-1])


def encode_response(echo: bytes, status: str, lines: list[bytes] = (), *, info: bool = False) -> bytes:  # type: ignore[assignment]
    """The sensor side (for the simulator): echo, status with checksum, lines with checksums, empty line."""
    out = bytearray(echo.rstrip(b"\n") + b"\n")
    st = status.encode()
    out += st + bytes([checksum(st)]) + b"\n"
    for line in lines:
        covered = line[:-1] if info and line.endswith(b";") else line
        out += line + bytes([checksum(covered)]) + b"\n"
    out += b"\n"
    return bytes(out)


def parse_info(resp: Response) -> dict[str, str]:
    """VV / PP / II answers: ``KEY:value;`` lines → {KEY: value}."""
    out: dict[str, str] = {}
    for line in resp.lines:
        text = line.decode("ascii", "replace").rstrip(";")
        key, sep, value = text.partition(":")
        if sep:
            out[key] = value
    return out


@dataclass(frozen=True)
class SensorParams:
    """PP: distances [mm], angular resolution ARES [steps per 360°], step range and front step, SCAN [rpm]."""

    model: str
    dmin: int
    dmax: int
    ares: int
    amin: int
    amax: int
    afrt: int
    scan_rpm: int

    @property
    def scan_period(self) -> float:
        """[s] between two scans."""
        return 60.0 / self.scan_rpm

    @property
    def resolution(self) -> float:
        """[rad/step]"""
        return 2 * np.pi / self.ares


def parse_params(resp: Response) -> SensorParams:
    info = parse_info(resp.raise_for_status())
    try:
        return SensorParams(
            info.get("MODL", "?"),
            int(info["DMIN"]),
            int(info["DMAX"]),
            int(info["ARES"]),
            int(info["AMIN"]),
            int(info["AMAX"]),
            int(info["AFRT"]),
            int(info["SCAN"]),
        )
    except (KeyError, ValueError) as e:
        raise FrameError(f"PP answer lacks or garbles {e}") from None


@dataclass
class Scan:
    """One scan: ranges [mm] (and intensities for ME) for steps start..end (clustered), sensor time [ms]."""

    command: str
    start: int
    end: int
    cluster: int
    timestamp_ms: int
    ranges: np.ndarray
    intensities: np.ndarray | None = None
    remaining: int | None = None  # MD/ME: scans still to come (0 = endless)


_SCAN_ECHO = re.compile(r"^(MD|MS|ME|GD|GS)(\d{4})(\d{4})(\d{2})(?:(\d)(\d{2}))?")


def parse_scan(resp: Response) -> Scan:
    """A GD/GS/MD/MS/ME answer with data. The first line is the 4-character time stamp; the rest, joined,
    is the data: 3 characters a step (2 for MS/GS; range then intensity, 6, for ME)."""
    resp.raise_for_status()
    m = _SCAN_ECHO.match(resp.echo)
    if not m:
        raise FrameError(f"not a scan echo: {resp.echo!r}")
    if resp.first is None and not resp.lines:
        raise FrameError(f"{resp.command} answer without time stamp")
    kind, start, end, cluster = m.group(1), int(m.group(2)), int(m.group(3)), max(1, int(m.group(4)))
    ts = resp.first if resp.first is not None else resp.lines[0]
    if len(ts) != 4:
        raise FrameError(f"bad time stamp line {ts!r}")
    timestamp = int(decode(ts, 4)[0])
    data = resp.payload if resp.payload is not None else b"".join(resp.lines[1:])
    width = 2 if kind in ("MS", "GS") else 3
    count = (end - start) // cluster + 1
    per_step = width * (2 if kind == "ME" else 1)
    if len(data) != count * per_step:
        raise FrameError(f"{kind}: {len(data)} data characters for {count} steps (expected {count * per_step})")
    values = decode(data, width)
    remaining = int(m.group(6)) if m.group(6) is not None else None
    if kind == "ME":
        return Scan(kind, start, end, cluster, timestamp, values[0::2].copy(), values[1::2].copy(), remaining)
    return Scan(kind, start, end, cluster, timestamp, values, None, remaining)


class TimestampUnwrapper:
    """Extends the 24-bit millisecond counter past its wrap (every 16 777.216 s)."""

    def __init__(self) -> None:
        self._last: int | None = None
        self._offset = 0

    def __call__(self, raw_ms: int) -> int:
        if self._last is not None and raw_ms < self._last - TIMESTAMP_WRAP // 2:
            self._offset += TIMESTAMP_WRAP
        self._last = raw_ms
        return raw_ms + self._offset


# An echo line (any command: unknown ones are echoed too) followed by a status line (2 characters and a
# checksum), anywhere: garbage may precede it without a line break. A lookahead, so that overlapping
# candidates are all found.
_ECHO_START = re.compile(rb"(?=([A-Z]{2}[0-9A-Za-z;]*\n[0-9A-Za-z]{2}[\x30-\x6f]?\n))")


class FrameReader:
    """Splits a byte stream into answers, resynchronising after garbage.

    `feed(data)` then iterate `frames()`: each item is a `Response` or a `ScipError` (checksum, garbled frame),
    so the caller counts errors and goes on. Bytes before a recognisable echo are skipped and counted in
    `garbage_bytes` / `resyncs`.
    """

    def __init__(self, max_buffer: int = 1 << 20) -> None:
        self._buf = bytearray()
        self.max_buffer = max_buffer
        self.garbage_bytes = 0
        self.resyncs = 0

    def feed(self, data: bytes) -> None:
        self._buf += data
        if len(self._buf) > self.max_buffer:  # no frame end for 1 MiB: drop all but the tail
            drop = len(self._buf) - BLOCK * 4
            del self._buf[:drop]
            self.garbage_bytes += drop
            self.resyncs += 1

    def clear(self) -> None:
        """Forget buffered bytes (a new connection); the counters stay."""
        self._buf.clear()

    def pending(self) -> int:
        return len(self._buf)

    def frames(self) -> Iterator[Response | ScipError]:
        while True:
            end = self._buf.find(b"\n\n")
            if end < 0:
                return
            frame = bytes(self._buf[: end + 2])
            del self._buf[: end + 2]
            starts = [m.start() for m in _ECHO_START.finditer(frame)]
            if not starts:
                self.garbage_bytes += len(frame)
                self.resyncs += 1
                yield FrameError(f"{len(frame)} bytes without a SCIP echo skipped")
                continue
            # A truncated answer followed by a whole one: try each echo in turn, keep the first that parses.
            first_error: ScipError | None = None
            for start in starts:
                try:
                    response = parse_response(frame[start:])
                except ScipError as e:
                    first_error = first_error or e
                    continue
                if start > 0:
                    self.garbage_bytes += start
                    self.resyncs += 1
                if first_error is not None:
                    yield first_error
                yield response
                break
            else:
                assert first_error is not None
                yield first_error
