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
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

__all__ = [
    "DMIN_MAX_MM",
    "BadParameters",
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
    """Bytes that are not a well-formed SCIP answer (garbage, truncated or cut frames). `echo` is the echo of
    the answer it concerns when one was read (a caller can tell "not the answer I asked for" from "a broken
    answer to my request": a frame whose data disagree with its own echo is refused here first)."""

    def __init__(self, message: str, echo: str = "") -> None:
        super().__init__(message)
        self.echo = echo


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
    if six.max() > 0x3F:
        raise FrameError("data character outside 0x30..0x6F")
    digits = six.reshape(-1, width)
    if width <= 5:
        # 30 bits at most: int32, by Horner's rule in place, v = (v << 6) | digit_i. The same integers as
        # Σ digit_i · 64^(width − 1 − i) by a matrix product, which numpy runs as a plain loop for integers:
        # 1.4× the time of these 2·(width − 1) passes on a 1081-step scan.
        value = digits[:, 0].astype(np.int32)
        for i in range(1, width):
            value <<= 6
            value |= digits[:, i]
        return value
    value = digits[:, 0].astype(np.int64) << 6 * (width - 1)  # wider than SCIP's 4 characters: int64
    for i in range(1, width):
        value |= digits[:, i].astype(np.int64) << 6 * (width - 1 - i)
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
    """Cut data into ≤ 64-character lines, each with its checksum and LF. Vectorised: the full lines are the
    rows of one (n, 66) array (64 characters, the row's checksum, LF); the shorter last line is added alone."""
    full = len(data) // BLOCK
    if full == 0:
        return data + bytes((checksum(data), 0x0A)) if data else b""
    rest = data[full * BLOCK :]
    out = np.empty(full * (BLOCK + 2) + (len(rest) + 2 if rest else 0), dtype=np.uint8)
    rows = np.frombuffer(data, dtype=np.uint8, count=full * BLOCK).reshape(full, BLOCK)
    grid = out[: full * (BLOCK + 2)].reshape(full, BLOCK + 2)
    grid[:, :BLOCK] = rows
    grid[:, BLOCK] = (rows.sum(axis=1, dtype=np.uint32) & 0x3F) + 0x30
    grid[:, BLOCK + 1] = 0x0A
    if rest:
        out[full * (BLOCK + 2) : -2] = np.frombuffer(rest, dtype=np.uint8)
        out[-2], out[-1] = checksum(rest), 0x0A
    return out.tobytes()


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


class BadParameters(ScipError):
    """A PP answer that passed its checksums but describes no sensor that can exist (a missing key, SCAN 0,
    AMIN > AMAX, ...): the message names the key and the value."""


# What a PP answer may say (SCIP 2.0): distances are sent in 3 characters of 6 bits (at most 262143 mm); step
# numbers in 4 decimal digits (0..9999); a scan covers at most one turn (AMAX − AMIN < ARES); the motor turns
# between 60 and 6000 rpm (1 to 100 scans a second; real URGs: 600 to 2400). DMIN is narrower than its encoding:
# every value under it is read as an error code, not a range, so a DMIN of 5000 mm hides everything within 5 m
# (with blind_fraction 1, no obstacle at all) and a DMIN of 0 turns the error codes 1..19 into obstacles 1 cm
# away. It lies in 1..DMIN_MAX_MM.
DMIN_MAX_MM = 200  # [mm] twice the largest DMIN of a model known here (UXM-30LX-E: 100; UTM-30LX 23, URG-04LX 20)
_PP_BOUNDS = {
    "DMIN": (1, DMIN_MAX_MM, "mm"),
    "DMAX": (1, (1 << 18) - 1, "mm"),
    "ARES": (1, 1 << 16, "steps per turn"),
    "AMIN": (0, 9999, "step"),
    "AMAX": (0, 9999, "step"),
    "AFRT": (0, 9999, "step"),
    "SCAN": (60, 6000, "rpm"),
}


def _pp_value(info: dict[str, str], key: str) -> int:
    """One PP value: present, a plain decimal number (no sign, space or '_': `int()` would take those), in
    its bound."""
    lo, hi, unit = _PP_BOUNDS[key]
    if key not in info:
        raise BadParameters(f"PP answer lacks {key}")
    text = info[key]
    if not (text.isascii() and text.isdigit() and len(text) <= 9):
        raise BadParameters(f"PP: {key}={text[:20]!r} is not a non-negative integer")
    value = int(text)
    if not lo <= value <= hi:
        raise BadParameters(f"PP: {key}={value} is outside {lo}..{hi} [{unit}]")
    return value


def parse_params(resp: Response) -> SensorParams:
    """A PP answer → SensorParams, every value validated (`BadParameters` names the key and the value):
    each in its bound (`_PP_BOUNDS`), DMIN < DMAX, AMIN ≤ AFRT ≤ AMAX, AMAX − AMIN < ARES."""
    info = parse_info(resp.raise_for_status())
    v = {key: _pp_value(info, key) for key in _PP_BOUNDS}
    if v["DMIN"] >= v["DMAX"]:
        raise BadParameters(f"PP: DMIN={v['DMIN']} is not below DMAX={v['DMAX']}")
    if v["AMIN"] > v["AMAX"]:
        raise BadParameters(f"PP: AMIN={v['AMIN']} is above AMAX={v['AMAX']}")
    if not v["AMIN"] <= v["AFRT"] <= v["AMAX"]:
        raise BadParameters(f"PP: AFRT={v['AFRT']} is outside AMIN..AMAX = {v['AMIN']}..{v['AMAX']}")
    if v["AMAX"] - v["AMIN"] >= v["ARES"]:
        raise BadParameters(
            f"PP: AMIN..AMAX = {v['AMIN']}..{v['AMAX']} is more than one turn of ARES={v['ARES']} steps"
        )
    model = info.get("MODL", "?")
    return SensorParams(model, v["DMIN"], v["DMAX"], v["ARES"], v["AMIN"], v["AMAX"], v["AFRT"], v["SCAN"])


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


# -- framing -------------------------------------------------------------------------------------------
MAX_LINE = 72
"""[bytes] the longest line kept, without its LF: Hokuyo's own library (urg_c) reads every SCIP line into
``BUFFER_SIZE = 64 + 2 + 6`` bytes. A data line is 64 characters and a checksum, an echo at most 15 (MD with
its 13 digits), a VV/PP/II line about 40. The front of a longer line is garbage; its last MAX_LINE bytes are
kept, because an echo may follow garbage without a line break."""

MAX_ANSWER = 1 << 16
"""[bytes] the longest answer: SCIP step numbers have 4 digits, so ME (6 characters a step) over steps
0..9999 is 60 000 characters in 938 lines, 61 938 bytes with echo, status and time stamp."""

_DIGITS = b"0123456789"
_ECHO_LINE = re.compile(rb"[A-Z]{2}[0-9]{0,%d}\n" % (MAX_LINE - 2))
_STATUS_SECOND = frozenset(b"0123456789ABCDEF")
_SCAN_SHAPE = {b"MD": (13, 3), b"MS": (13, 2), b"ME": (13, 6), b"GD": (10, 3), b"GS": (10, 2)}  # digits, chars/step
_INFO_COMMANDS = frozenset((b"VV", b"PP", b"II"))
_K_NONE, _K_SCAN, _K_INFO, _K_TIME = range(4)  # what the data lines of an answer may be


def _echo_start(line: bytes) -> int:
    """Where an echo starts in `line`, or −1. The host (LRFCapture_URG) sends commands of two capitals and
    decimal parameters, so an echo is ``[A-Z]{2}[0-9]*`` at the end of its line (SCIP's optional ``;string``
    tag is never sent). Only one suffix of a line can have that shape (the digits are the line's whole digit
    tail, the two characters before them the command), so an echo after any garbage is found exactly."""
    k = len(line.rstrip(_DIGITS))
    if k >= 2 and 0x41 <= line[k - 2] <= 0x5A and 0x41 <= line[k - 1] <= 0x5A:
        return k - 2
    return -1


def _is_status(line: bytes) -> bool:
    """A status line: a SCIP 2.0 code (00..99, 0A..0F: a digit, then a digit or A..F) and its checksum, or
    the two characters alone (SCIP 1.1 style)."""
    if len(line) not in (2, 3) or not 0x30 <= line[0] <= 0x39 or line[1] not in _STATUS_SECOND:
        return False
    return len(line) == 2 or line[2] == checksum(line[:2])


def _shape(echo: bytes) -> tuple[int, int]:
    """What data lines the answer to `echo` carries: (kind, data characters expected, for scans)."""
    command = echo[:2]
    if command in _SCAN_SHAPE:
        digits, per_step = _SCAN_SHAPE[command]
        params = echo[2:]
        if len(params) != digits:
            return _K_NONE, 0  # not a scan the sensor can answer with data
        start, end, cluster = int(params[0:4]), int(params[4:8]), max(1, int(params[8:10]))
        if end < start:
            return _K_NONE, 0
        return _K_SCAN, ((end - start) // cluster + 1) * per_step
    if command in _INFO_COMMANDS:
        return _K_INFO, 0
    if command == b"TM":
        return _K_TIME, 0  # TM1 answers one time stamp line
    return _K_NONE, 0  # BM, QT, RS, CR, ... and unknown commands (status 0E): echo and status only


class _Answer:
    """An answer being read: its bytes so far and what its next data line may be.

    `candidate` is the echo at the end of the previous line (if it had one); `restart` the (echo, status) of
    the last two data lines when they read as an answer of their own (a scan's last data line can look like a
    status line), kept until the answer proves whole."""

    __slots__ = (
        "bulk",
        "candidate",
        "echo",
        "expected",
        "kind",
        "lines",
        "payload",
        "problem",
        "restart",
        "short",
        "text",
    )

    def __init__(self, echo: bytes, status: bytes) -> None:
        self.echo = echo
        self.text = bytearray(echo)
        self.text += b"\n"
        self.text += status
        self.text += b"\n"
        self.kind, self.expected = _shape(echo)
        self.bulk = self.kind == _K_SCAN  # whole data lines may be taken at once (FrameReader._bulk_lines)
        self.lines = 0  # data lines so far
        self.payload = 0  # data characters so far (scans, after the time stamp)
        self.short = False  # a scan's last data line (shorter than 64 characters) has been read
        self.problem: ScipError | None = None
        self.candidate: bytes | None = None
        self.restart: tuple[bytes, bytes] | None = None

    def check(self, line: bytes) -> ScipError | None:
        """Why `line` cannot be this answer's next data line, or None. Checksums are left to
        `parse_response` (vectorised), except where the caller needs them early."""
        if len(self.text) + len(line) + 2 > MAX_ANSWER:
            return self.error(f"answer longer than {MAX_ANSWER} bytes")
        if self.kind == _K_SCAN:
            if self.lines == 0:
                return None if len(line) == 5 else self.error(f"bad time stamp line {line[:8]!r}")
            if self.short:
                return self.error("a data line after the last one")
            if not 2 <= len(line) <= BLOCK + 1:
                return self.error(f"data line of {len(line)} bytes")
            if self.payload + len(line) - 1 > self.expected:
                return self.error(f"more than the {self.expected} data characters its echo asks for")
            return None
        if self.kind == _K_INFO:
            return None if len(line) >= 3 and b":" in line else self.error("not a KEY:value line")
        if self.kind == _K_TIME:
            return None if self.lines == 0 and len(line) == 5 else self.error("unexpected data line")
        return self.error("this answer carries no data lines")

    def error(self, what: str) -> FrameError:
        return FrameError(f"{self.echo.decode()}: {what}", self.echo.decode())

    def add(self, line: bytes) -> None:
        if self.kind == _K_SCAN and self.lines:
            self.payload += len(line) - 1
            self.short = len(line) < BLOCK + 1
        self.lines += 1
        self.text += line
        self.text += b"\n"

    def final_problem(self) -> ScipError | None:
        """At the closing empty line: a scan with data must carry exactly the characters its echo asks for."""
        if self.kind == _K_SCAN and self.lines and self.payload != self.expected:
            return self.error(f"{self.payload} data characters, its echo asks for {self.expected}")
        return None


class FrameReader:
    """Splits a byte stream into answers, in linear time and bounded memory, resynchronising after garbage.

    `feed(data)`, then iterate `frames()`: each item is a `Response` or a `ScipError` (checksum, garbled or cut
    answer), so the caller counts errors and goes on. Bytes outside any answer are counted in
    `garbage_bytes`, and each recovery (an answer found after garbage, or after a cut answer) in `resyncs`.

    The lines of an answer: an echo ``[A-Z]{2}[0-9]*`` (garbage may precede it on its line), a status line,
    data lines whose shape the echo fixes (a scan: a time stamp line, 65-byte lines, a shorter last one, as
    many characters as its steps need; VV/PP/II: ``KEY:value;`` lines; TM: one time stamp; any other command:
    none), and an empty line. A line that does not fit ends the answer as an error; an echo line followed by a
    status line then starts the next answer at once (a cut answer followed by a whole one is the usual case).

    Linear time, as Hokuyo's urg_c (line by line, with a length limit) and asyncio's `StreamReader.readuntil`
    (the search resumes where it stopped): between answers, one regular-expression search for the next echo
    line, ``[A-Z]{2}[0-9]{0,70}\\n``, which looks at each byte a bounded number of times (an attempt goes past
    two bytes only from two capitals, and the digit runs after two different starts do not overlap); inside an
    answer, each byte is searched for LF once and each line, at most `MAX_LINE` bytes (the front of a longer
    one is garbage), is looked at a fixed number of times; an answer, at most `MAX_ANSWER` bytes, is parsed
    once. `examined` adds up the bytes each of these steps looks at, so tests can bound the work per byte fed.
    Memory: at most `MAX_LINE` bytes of an unfinished line, one answer, and the items not yet taken.
    """

    def __init__(self) -> None:
        self._buf = bytearray()  # bytes not yet consumed: the front of an unfinished line
        self._searched = 0  # bytes of _buf known to hold no LF (inside an answer)
        self._overlong = False  # the unfinished line lost its front
        self._echo: bytes | None = None  # an echo waiting for its status line
        self._answer: _Answer | None = None
        self._junk = 0  # garbage bytes since the last answer began
        self._ready: deque[Response | ScipError] = deque()
        self.garbage_bytes = 0
        self.resyncs = 0
        self.examined = 0  # bytes looked at (searched, scanned, copied, parsed): linear in the bytes fed

    def feed(self, data: bytes, max_ready: int | None = None) -> int:
        """Take `data`; the answers it completes wait in `frames()`. With `max_ready`, reading stops as soon as
        that many items wait: the rest of `data`, and the answer in progress, are dropped unread (`drop_partial`:
        what comes next is read as after garbage) and their size returned, so a caller bounding the answers it
        takes does not pay for framing those it would drop (a flood of tiny answers: ~10 µs each). Returns 0
        when everything was read."""
        buf = self._buf
        buf += data
        pos = 0
        while pos >= 0:
            if max_ready is not None and len(self._ready) >= max_ready:
                del buf[:pos]
                return self.drop_partial()
            idle = self._answer is None and self._echo is None
            pos = self._seek_echo(pos) if idle else self._take_line(pos)
        del buf[: -pos - 1]  # cheap: CPython moves a bytearray's start
        self._searched = len(buf)  # the steps stop only at an unfinished line: no LF in what is left
        return 0

    def frames(self) -> Iterator[Response | ScipError]:
        """The answers and errors read so far, oldest first (an abandoned iteration keeps the rest)."""
        while self._ready:
            yield self._ready.popleft()

    def clear(self) -> None:
        """Forget buffered bytes and answers in progress (a new connection); the counters stay."""
        self._buf.clear()
        self._searched = 0
        self._overlong = False
        self._echo = None
        self._answer = None
        self._junk = 0
        self._ready.clear()

    def ready(self) -> int:
        """Answers and errors waiting in `frames()`."""
        return len(self._ready)

    def drop_partial(self) -> int:
        """Forget the bytes held and the answer in progress (the caller drops part of the stream), keeping the
        finished answers; returns how many bytes were held. What comes next is read as after garbage."""
        held = self.pending()
        ready = self._ready
        self._ready = deque()
        self.clear()
        self._ready = ready
        return held

    def pending(self) -> int:
        """Bytes held that belong to no finished answer yet."""
        held = len(self._buf) + (len(self._echo) + 1 if self._echo is not None else 0)
        return held + (len(self._answer.text) if self._answer is not None else 0)

    # -- the stream -------------------------------------------------------------------------------------------
    # Both steps return the position of the next unconsumed byte, or −(that position) − 1 when they need more.
    def _seek_echo(self, pos: int) -> int:
        """Between answers: skip to the next echo line. The echo search runs only once an LF has arrived
        (searched for from where the last search stopped), over what is buffered: each byte is searched for
        LF once and by the echo search at most twice (again only as part of an unfinished line)."""
        buf = self._buf
        searched = max(pos, self._searched)
        if buf.find(b"\n", searched) < 0:
            self.examined += len(buf) - searched
            self._searched = len(buf)
            return -self._trim(pos) - 1
        m = _ECHO_LINE.search(buf, pos)
        if m is None:
            line = buf.rfind(b"\n") + 1  # after the last LF: an unfinished line
            self.examined += len(buf) - pos
            self._skip(line - pos)
            self._searched = len(buf)
            self._overlong = False
            return -self._trim(line) - 1
        self.examined += m.end() - pos
        self._skip(m.start() - pos)
        whole = self._whole_scan(m.start(), m.end())
        if whole:
            return whole
        self._echo = bytes(buf[m.start() : m.end() - 1])
        self._searched = 0
        self._overlong = False  # the front of the echo's line was garbage, the echo is whole
        return m.end()

    def _whole_scan(self, start: int, echo_end: int) -> int:
        """The fast path for the usual case, a whole scan answer already buffered after its echo: the layout
        its echo fixes (status line, time stamp line, 66-byte lines, the shorter last one, the empty line) is
        checked at the positions it must have (the LF count over it, the rows' last bytes with numpy), then the
        answer is parsed once. Returns the position after it, or 0 when it is not that (cut, garbled, not yet
        whole, not a scan): the line-by-line path then reads it, and finds what is wrong. A scan that passes
        here reads the same there: this only skips the steps. The echo is matched on its own line only."""
        buf = self._buf
        kind, expected = _shape(bytes(buf[start : echo_end - 1]))
        if kind != _K_SCAN:
            return 0
        full, rest = divmod(expected, BLOCK)
        body = echo_end + 4 + 6  # after the status line (2 characters, sum, LF) and the time stamp line (4, sum, LF)
        end = body + full * (BLOCK + 2) + (rest + 2 if rest else 0) + 1
        if end > len(buf) or end - start > MAX_ANSWER:
            return 0
        lf = 0x0A
        if not (buf[echo_end + 3] == lf and buf[body - 1] == lf and buf[end - 1] == lf and buf[end - 2] == lf):
            return 0
        if not _is_status(bytes(buf[echo_end : echo_end + 3])) or (full and not _line_ends(buf, body, full)):
            return 0
        if buf.count(b"\n", echo_end, end) != 3 + full + (1 if rest else 0):
            return 0
        last = body + full * (BLOCK + 2)  # where the shorter last data line begins
        previous = buf[last - (BLOCK + 2) : last - 1] if full else buf[body - 6 : body - 1]
        if rest in (1, 2) and _echo_start(bytes(previous)) >= 0:
            return 0  # its last two lines read as an echo and a status: the line path decides what they are
        self.examined += 2 * (end - echo_end)
        answer: Response | ScipError
        try:
            answer = parse_response(bytes(buf[start:end]))
        except ScipError as e:  # a checksum error (the layout is right): one error, as the line path gives
            answer = e
        if self._junk:
            self.resyncs += 1
            self._junk = 0
        self._ready.append(answer)
        self._searched = 0
        self._overlong = False
        return end

    def _trim(self, pos: int) -> int:
        """An unfinished line from `pos` keeps only its last MAX_LINE bytes; returns where it now starts."""
        if len(self._buf) - pos <= MAX_LINE:
            return pos
        self._skip(len(self._buf) - MAX_LINE - pos)
        self._overlong = True
        return len(self._buf) - MAX_LINE

    def _take_line(self, pos: int) -> int:
        """After an echo, or inside an answer: the next line."""
        buf = self._buf
        a = self._answer
        if a is not None and a.bulk and a.lines and a.problem is None and not a.short:
            pos = self._bulk_lines(a, pos)
        end = buf.find(b"\n", max(pos, self._searched))
        if end < 0:
            self.examined += len(buf) - max(pos, self._searched)
            self._searched = len(buf)
            if self._answer is None and len(buf) - pos > 3:  # no status line: the echo was garbage
                self._drop_echo()
                return pos
            return -self._trim(pos) - 1
        self.examined += end + 1 - max(pos, self._searched)
        self._searched = 0
        overlong, self._overlong = self._overlong, False
        start = max(pos, end - MAX_LINE)
        if start > pos:
            self._skip(start - pos)
            overlong = True
        line = bytes(buf[start:end])
        if self._answer is not None:
            self._answer_line(self._answer, line, overlong)
        elif not overlong and _is_status(line):
            assert self._echo is not None
            self._begin(self._echo, line)
            self._echo = None
        else:  # no status line: the echo was garbage; this line may hold the next echo
            self._drop_echo()
            return start
        return end + 1

    def _bulk_lines(self, a: _Answer, pos: int) -> int:
        """Inside a scan: take the whole 64-character data lines already buffered at once, when every LF among
        them ends a 65-byte line (one count and one numpy check instead of a Python step per line); otherwise
        leave them to the line-by-line path. Their checksums are checked by `parse_response` at the end."""
        buf = self._buf
        size = BLOCK + 2
        n = min((a.expected - a.payload) // BLOCK, (len(buf) - pos) // size, (MAX_ANSWER - len(a.text)) // size)
        if n < 2:
            return pos
        end = pos + n * size
        self.examined += 2 * (end - pos)
        if buf.count(b"\n", pos, end) != n or not _line_ends(buf, pos, n):
            a.bulk = False  # misshapen: line by line from here (trying again would rescan)
            return pos
        a.text += buf[pos:end]
        a.payload += n * BLOCK
        a.lines += n
        last = bytes(buf[end - size : end - 1])
        start = _echo_start(last)
        a.candidate = last[start:] if start >= 0 else None
        a.restart = None
        self.examined += 2 * (end - pos)
        return end

    def _drop_echo(self) -> None:
        assert self._echo is not None
        self._skip(len(self._echo) + 1)
        self._echo = None

    def _answer_line(self, a: _Answer, line: bytes, overlong: bool) -> None:
        if not line and not overlong:
            self._finish(a)
            return
        self.examined += len(line)
        start = _echo_start(line)
        candidate = line[start:] if start >= 0 else None
        if a.problem is None:
            problem = FrameError(f"line longer than {MAX_LINE} bytes") if overlong else a.check(line)
            if problem is None and candidate is not None:
                # a line that ends like an echo is checked now: if it is no data line, it may begin the next answer
                problem = _checksum_problem(line, a.kind == _K_INFO)
                self.examined += len(line)
            if problem is None:
                a.add(line)
                self.examined += len(line)
                a.restart = (a.candidate, line) if a.candidate is not None and _is_status(line) else None
                a.candidate = candidate
                return
            a.problem = problem
            if a.restart is not None:  # the last two lines were the echo and status of the next answer
                echo, status = a.restart
                self._restart(echo, status, a.error("cut short by another answer"))
                assert self._answer is not None
                self._answer_line(self._answer, line, overlong)
                return
        if a.candidate is not None and not overlong and _is_status(line):  # the next answer begins
            self._restart(a.candidate, line, a.problem)
            return
        a.candidate = candidate  # a broken answer: skip to its empty line, or to the next echo and status

    def _finish(self, a: _Answer) -> None:
        """The empty line that closes `a`: parse it once."""
        self._answer = None
        if a.problem is None:
            a.problem = a.final_problem()
            if a.problem is None:
                self.examined += len(a.text)
                try:
                    self._ready.append(parse_response(bytes(a.text) + b"\n"))
                    return
                except ScipError as e:
                    a.problem = e
            if a.restart is not None:  # its last two lines were an answer of their own: it was cut short
                self._ready.append(a.problem)
                echo, status = a.restart
                self.resyncs += 1
                self._finish(_Answer(echo, status))
                return
        self._ready.append(a.problem)

    def _begin(self, echo: bytes, status: bytes) -> None:
        if self._junk:
            self.resyncs += 1
            self._junk = 0
        self._answer = _Answer(echo, status)

    def _restart(self, echo: bytes, status: bytes, error: ScipError) -> None:
        """A new answer begins inside a broken one: report the broken one."""
        self._ready.append(error)
        self.resyncs += 1
        self._junk = 0
        self._answer = _Answer(echo, status)

    def _skip(self, n: int) -> None:
        self.garbage_bytes += n
        self._junk += n


def _line_ends(buf: bytearray, pos: int, n: int) -> bool:
    """Whether the n 66-byte rows from `pos` all end in LF (the array is freed on return, so `buf` may grow)."""
    rows = np.frombuffer(buf, dtype=np.uint8, count=n * (BLOCK + 2), offset=pos).reshape(n, BLOCK + 2)
    return bool((rows[:, BLOCK + 1] == 0x0A).all())


def _checksum_problem(line: bytes, info: bool) -> ChecksumError | None:
    try:
        _check_line(line, info)
    except ChecksumError as e:
        return e
    except FrameError:
        return ChecksumError(line, 0x30)
    return None
