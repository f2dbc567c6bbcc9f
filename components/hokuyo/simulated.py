"""A simulated Hokuyo URG that speaks SCIP 2.0, for tests and the demo system.

It answers VV, PP, II, BM, QT, RS, MD/MS, GD/GS and ME with echo and correct checksums, streams MD at the
model's scan rate on the event loop's clock (so it also runs under the virtual clock), and takes its ranges
from a callback `ranges(t) -> array of (AMAX+1) distances [mm]` (the world simulator ray-casts).

Reach it three ways:
- `await urg.open_pty(link)`: a pseudo-terminal; the slave is put in raw mode before anyone opens it and
  kept open, and `link` is a stable symlink to it (`/dev/pts/N` changes on every replug);
- `await urg.open_tcp(port=10940)`: TCP on 127.0.0.1, as an Ethernet URG;
- `urg.memory_stream()`: an in-process stream, for the virtual clock.

Faults on command: `inject("garbage" | "bad_checksum" | "silence" | "cover", duration)`, `unplug()` (close the
pty, remove the symlink; TCP and memory clients are disconnected) and `replug()`. `cover` is a covered or
dazzled window: every step answers an error code (`code`, by default the model's `COVER_CODE`: UTM-30LX 2
"object too near", URG-04LX 19 "non-measurable step"), the frames themselves stay well-formed.

The symlink is the only path it ever removes, and only while it is still the link it made (same inode, same
target): `open_pty` refuses a path that already exists (a file, a device, someone else's link), because
replacing it would delete what it does not own. After `close()` nothing comes back (a pending `replug` is a
no-op). What it keeps is bounded: the command log (`MAX_COMMAND_LOG` lines), a pty command line
(`MAX_LINE` bytes without LF are dropped), the output waiting for a reader (256 KiB).
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import os
import random
import re
import stat
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rtcpy import runtime_dir

from . import scip
from .transport import memory_pipe

__all__ = ["URG_04LX", "UTM_30LX", "SensorModel", "SimulatedURG"]

log = logging.getLogger("rtcpy.sim.urg")


@dataclass(frozen=True)
class SensorModel:
    name: str
    product: str
    firmware: str
    serial: str
    params: scip.SensorParams
    interface: str  # SBPS line


UTM_30LX = SensorModel(
    "UTM-30LX",
    "SOKUIKI Sensor TOP-URG UTM-30LX",
    "P.1.05(17/Apr./2009)",
    "00000001",
    scip.SensorParams("UTM-30LX(Hokuyo Automatic Co.,Ltd.)", 23, 60000, 1440, 0, 1080, 540, 2400),
    "USB Full Speed",
)
URG_04LX = SensorModel(
    "URG-04LX",
    "SOKUIKI Sensor URG-04LX",
    "3.1.04(02/Aug./2007)",
    "H0000001",
    scip.SensorParams("URG-04LX(Hokuyo Automatic Co.,Ltd.)", 20, 5600, 1024, 44, 725, 384, 600),
    "19200[bps]<-Default setting by user",
)
MODELS = {m.name: m for m in (UTM_30LX, URG_04LX)}
COVER_CODE = {"UTM-30LX": 2, "URG-04LX": 19}  # what every step of a covered sensor answers (SCIP 2.0 error codes)
FAULTS = ("garbage", "bad_checksum", "silence", "cover")

MAX_COMMAND_LOG = 1000  # command lines remembered (`commands`)
MAX_LINE = 1024  # [bytes] a command line longer than this (SCIP's are under 30) is dropped

_SCAN_CMD = re.compile(r"^(MD|MS|ME)(\d{4})(\d{4})(\d{2})(\d)(\d{2})$|^(GD|GS)(\d{4})(\d{4})(\d{2})$")


def _encode_small(value: int, width: int) -> bytes:
    """One value in `width` SCIP characters, in plain Python (a time stamp: numpy's cost per call would be most
    of it): character i is ((value >> 6·(width − 1 − i)) & 0x3F) + 0x30, as `scip.encode`."""
    return bytes(((value >> (6 * i)) & 0x3F) + 0x30 for i in range(width - 1, -1, -1))


_CHAR_TABLES: dict[int, np.ndarray] = {}  # width → (2^(6·width), width) characters of every value (`_chars`)


def _chars(width: int) -> np.ndarray:
    """The SCIP characters of every value 0..2^(6·width) − 1, row v = (((v >> 6·(width − 1 − i)) & 0x3F) + 0x30
    for i < width), built once per width (read-only; 768 KiB for width 3): encoding a scan is then one gather
    (`take`), where the shifts and masks on a (values, width) array cost 7× more. Widths 2 and 3 only (the scan
    encodings; a time stamp's 4 characters are `_encode_small`'s)."""
    table = _CHAR_TABLES.get(width)
    if table is None:
        if width not in (2, 3):
            raise ValueError(f"no character table for width {width} (2 or 3)")
        v = np.arange(1 << (6 * width), dtype=np.int64)
        table = np.empty((len(v), width), dtype=np.uint8)
        for i in range(width):
            table[:, i] = ((v >> (6 * (width - 1 - i))) & 0x3F) + 0x30
        table.flags.writeable = False
        table = _CHAR_TABLES.setdefault(width, table)
    return table


def _data_lines(values: np.ndarray, width: int) -> bytes:
    """`scip.blocks(scip.encode(values, width))` of values already within 0..2^(6·width) − 1 (`_scan_frame`
    clips them; one above is an IndexError: the table has no row for it), in one pass into the frame's layout:
    the characters of each value (`_chars`) go straight into rows of 66 bytes (64 characters, their checksum
    (Σ & 0x3F) + 0x30, LF); a shorter last line is added alone."""
    chars = _chars(width).take(values, axis=0).ravel()
    full, rest = divmod(len(chars), scip.BLOCK)
    out = np.empty(full * (scip.BLOCK + 2), dtype=np.uint8)
    grid = out.reshape(full, scip.BLOCK + 2)
    rows = chars[: full * scip.BLOCK].reshape(full, scip.BLOCK)
    grid[:, : scip.BLOCK] = rows
    grid[:, scip.BLOCK] = (rows.sum(axis=1, dtype=np.uint32) & 0x3F) + 0x30
    grid[:, scip.BLOCK + 1] = 0x0A
    if not rest:
        return out.tobytes()
    tail = chars[full * scip.BLOCK :].tobytes()
    return out.tobytes() + tail + bytes((scip.checksum(tail), 0x0A))


class _Client:
    """One connected host: where answers go."""

    def __init__(self, write: Callable[[bytes], None], close: Callable[[], None]) -> None:
        self.write = write
        self.close = close


def _remove_stale_link(link: Path) -> None:
    """A simulator killed with -9 leaves its link behind. Remove it only when it is certainly such a leftover:
    a symlink inside rtcpy's own per-system runtime directory, pointing at a pseudo-terminal that no longer
    exists, or that was made again after the link (its inode changed later than the link was made: the kernel
    gave the number to another process, as happens soon on a busy machine; a live simulator's terminal dates
    from before its link, which is made right after `openpty`). Anything else at `link` is refused later,
    never touched."""
    try:
        target = os.readlink(link)
        made = os.lstat(link).st_mtime_ns
    except OSError:
        return
    runtime = runtime_dir().resolve()
    if link.parent.resolve() != runtime or not target.startswith("/dev/pts/"):
        return
    try:
        reused = os.stat(target).st_ctime_ns > made
    except FileNotFoundError:
        reused = True  # gone with the killed process
    except OSError:
        return
    if not reused:
        return
    log.warning("removing %s → %s, the link a killed simulator left behind", link, target)
    link.unlink()


class SimulatedURG:
    def __init__(
        self,
        model: SensorModel = UTM_30LX,
        ranges: Callable[[float], np.ndarray] | None = None,
        *,
        seed: int = 0,
    ) -> None:
        self.model = model
        p = model.params
        self.ranges = ranges or (lambda t: np.full(p.amax + 1, 5000, dtype=np.int64))
        self.laser_on = False
        self.t0: float | None = None
        self.scans_sent = 0
        self.commands: deque[str] = deque(maxlen=MAX_COMMAND_LOG)
        self._rng = random.Random(seed)
        self._stream_task: asyncio.Task[None] | None = None
        self._client: _Client | None = None
        self._faults: dict[str, float] = {}  # kind → until (loop time)
        self._cover_code = COVER_CODE.get(model.name, 2)
        self._pty: tuple[int, int] | None = None
        self._link: Path | None = None  # where the pty appears (kept while unplugged, for replug)
        self._made: tuple[Path, str, int, int] | None = None  # the link we made: path, target, st_dev, st_ino
        self._closed = False
        self._out = bytearray()
        self._last_lines: tuple[tuple[Any, ...], bytes] | None = None  # (`_lines`: the key, its lines)
        self._tcp: asyncio.AbstractServer | None = None
        self._serve_tasks: set[asyncio.Task[None]] = set()
        self.plugged = True

    # -- time ---------------------------------------------------------------------------------------------
    def _now(self) -> float:
        return asyncio.get_running_loop().time()

    def _timestamp_ms(self) -> int:
        if self.t0 is None:
            self.t0 = self._now()
        return int((self._now() - self.t0) * 1000) % scip.TIMESTAMP_WRAP

    # -- faults ---------------------------------------------------------------------------------------------
    def inject(self, kind: str, duration: float = 1.0, *, code: int | None = None) -> None:
        """Start a fault now: garbage (random bytes between frames), bad_checksum (corrupt frames), silence,
        cover (every step answers the error `code`, 0..DMIN−1; by default the model's COVER_CODE)."""
        if kind not in FAULTS:
            raise ValueError(f"unknown fault {kind!r}; faults: {', '.join(FAULTS)}, unplug")
        if code is not None:
            if not 0 <= code < self.model.params.dmin:
                raise ValueError(f"cover code {code} is not an error code (0..{self.model.params.dmin - 1})")
            self._cover_code = code
        self._faults[kind] = self._now() + duration
        log.info("fault %s for %.2f s", kind, duration)

    def _fault(self, kind: str) -> bool:
        until = self._faults.get(kind)
        return until is not None and self._now() < until

    # -- command handling -------------------------------------------------------------------------------------
    def handle_line(self, line: bytes) -> None:
        """One command line from the host (without LF)."""
        text = line.decode("ascii", "replace").strip("\r")
        if not text:
            return
        self.commands.append(text)
        cmd, echo = text[:2], line.rstrip(b"\r")
        p = self.model.params
        if cmd == "VV":
            self._send_info(
                echo,
                VEND="Hokuyo Automatic Co.,Ltd.",
                PROD=self.model.product,
                FIRM=self.model.firmware,
                PROT="SCIP 2.0",
                SERI=self.model.serial,
            )
        elif cmd == "PP":
            self._send_info(
                echo,
                MODL=p.model,
                DMIN=p.dmin,
                DMAX=p.dmax,
                ARES=p.ares,
                AMIN=p.amin,
                AMAX=p.amax,
                AFRT=p.afrt,
                SCAN=p.scan_rpm,
            )
        elif cmd == "II":
            self._send_info(
                echo,
                MODL=p.model,
                LASR="ON" if self.laser_on else "OFF",
                SCSP=f"Initial({p.scan_rpm}[rpm])",
                MESM="CLASSIC",
                SBPS=self.model.interface,
                TIME=f"{self._timestamp_ms():06X}",
                STAT="Sensor works well.",
            )
        elif cmd == "BM":
            self._send(scip.encode_response(echo, "02" if self.laser_on else "00"))
            self.laser_on = True
        elif cmd in ("QT", "RS"):
            self._stop_stream()
            self.laser_on = False
            self._send(scip.encode_response(echo, "00"))
        elif cmd in ("MD", "MS", "ME", "GD", "GS"):
            self._scan_command(text, echo)
        else:
            self._send(scip.encode_response(echo, "0E"))

    def _send_info(self, echo: bytes, **fields: object) -> None:
        """A VV / PP / II answer: one `KEY:value;` line per field, in order."""
        lines = [f"{key}:{value};".encode() for key, value in fields.items()]
        self._send(scip.encode_response(echo, "00", lines, info=True))

    def _scan_command(self, text: str, echo: bytes) -> None:
        p = self.model.params
        m = _SCAN_CMD.match(text)
        if not m:
            self._send(scip.encode_response(echo, "0C"))
            return
        g = [x for x in m.groups() if x is not None]
        kind, start, end, cluster = g[0], int(g[1]), int(g[2]), max(1, int(g[3]))
        if end > p.amax or start < p.amin:
            self._send(scip.encode_response(echo, "04"))
            return
        if end < start:
            self._send(scip.encode_response(echo, "05"))
            return
        if kind in ("GD", "GS"):
            if not self.laser_on:
                self._send(scip.encode_response(echo, "02"))  # laser off: no data
                return
            self._send(self._scan_frame(echo, "00", kind, start, end, cluster))
            return
        interval, scans = int(g[4]), int(g[5])
        self._stop_stream()
        self.laser_on = True
        self._send(scip.encode_response(echo, "00"))
        self._stream_task = asyncio.get_running_loop().create_task(
            self._stream(kind, text, start, end, cluster, interval, scans)
        )

    def _scan_frame(self, echo: bytes, status: str, kind: str, start: int, end: int, cluster: int) -> bytes:
        full = np.asarray(self.ranges(self._now()), dtype=np.int64)
        if self._fault("cover"):
            full = np.full_like(full, self._cover_code)
        ts = _encode_small(self._timestamp_ms(), 4)
        body = scip.encode_response(echo, status, [ts])[:-1]  # without the closing empty line
        return body + self._lines(full, kind, start, end, cluster) + b"\n"

    def _lines(self, full: np.ndarray, kind: str, start: int, end: int, cluster: int) -> bytes:
        """The data lines of a scan of `full` (every step's value [mm]), kept from the last scan when the values
        and the request (kind, window, cluster) are the same bit for bit: a robot standing before a still world
        gets the same scan again. Keyed by the values' bytes (~1 µs, against ~20 µs of encoding), not by the
        array: an array changed in place, even one made read-only again, is encoded afresh (BV8)."""
        key = (kind, start, end, cluster, full.dtype.str, full.shape, full.tobytes())
        last = self._last_lines
        if last is not None and last[0] == key:
            return last[1]
        lines = self._encode_lines(full, kind, start, end, cluster)
        self._last_lines = (key, lines)
        return lines

    @staticmethod
    def _encode_lines(full: np.ndarray, kind: str, start: int, end: int, cluster: int) -> bytes:
        values = full[start : end + 1]
        if cluster > 1:  # a cluster reports its nearest valid value, as the sensor does
            n = (len(values) + cluster - 1) // cluster
            padded = np.full(n * cluster, np.iinfo(np.int64).max)
            padded[: len(values)] = values
            values = padded.reshape(n, cluster).min(axis=1)
        width = 2 if kind in ("MS", "GS") else 3
        values = np.minimum(np.maximum(values, 0), (1 << (6 * width)) - 1)  # np.clip without its wrapper
        if kind == "ME":
            intensity = np.full_like(values, 1000)
            values = np.column_stack((values, intensity)).ravel()
        return _data_lines(values, width)

    async def _stream(
        self, kind: str, text: str, start: int, end: int, cluster: int, interval: int, scans: int
    ) -> None:
        loop = asyncio.get_running_loop()
        period = self.model.params.scan_period
        next_t = loop.time() + period
        remaining = scans
        skip = 0
        while True:
            await asyncio.sleep(max(0.0, next_t - loop.time()))
            next_t += period
            if skip < interval:
                skip += 1
                continue
            skip = 0
            if scans:
                remaining -= 1
            echo = f"{text[:-2]}{remaining if scans else 0:02d}".encode()
            frame = self._scan_frame(echo, "99", kind, start, end, cluster)
            self.scans_sent += 1
            if self._fault("silence"):
                continue
            if self._fault("bad_checksum"):
                i = len(frame) // 2
                frame = frame[:i] + bytes([0x30 + (frame[i] - 0x30 + 1) % 0x40]) + frame[i + 1 :]
            if self._fault("garbage"):
                self._send(bytes(self._rng.randrange(0x20, 0x7F) for _ in range(self._rng.randrange(5, 80))))
            self._send(frame)
            if scans and remaining <= 0:
                return

    def _stop_stream(self) -> None:
        if self._stream_task is not None:
            self._stream_task.cancel()
            self._stream_task = None

    def _send(self, data: bytes) -> None:
        if self._client is not None and self.plugged:
            self._client.write(data)

    # -- endpoints --------------------------------------------------------------------------------------------
    def memory_stream(self) -> tuple[asyncio.StreamReader, Any]:
        """Connect an in-process client; returns the client's (reader, writer)."""
        if not self.plugged or self._closed:
            raise ConnectionRefusedError("simulated URG is " + ("closed" if self._closed else "unplugged"))
        (host_r, host_w), (dev_r, dev_w) = memory_pipe()
        self._attach(_Client(dev_w.write, dev_w.close))
        self._serve(dev_r)
        return host_r, host_w

    def _attach(self, client: _Client) -> None:
        if self._client is not None:
            self._client.close()
        self._stop_stream()
        self._client = client

    def _serve(self, reader: asyncio.StreamReader) -> None:
        async def serve() -> None:
            # ValueError: a line over the reader's limit (64 KiB): the client is dropped, as by a real device
            with contextlib.suppress(ConnectionError, asyncio.IncompleteReadError, ValueError):
                while True:
                    line = await reader.readline()
                    if not line:
                        break
                    self.handle_line(line.rstrip(b"\n"))
            self._stop_stream()

        task = asyncio.get_running_loop().create_task(serve())
        self._serve_tasks.add(task)
        task.add_done_callback(self._serve_tasks.discard)

    async def open_tcp(self, host: str = "127.0.0.1", port: int = 10940) -> int:
        """Listen as an Ethernet URG; returns the port (pass 0 for any free one)."""

        async def on_client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            if not self.plugged:
                writer.close()
                return
            self._attach(_Client(writer.write, writer.close))
            self._serve(reader)

        self._tcp = await asyncio.start_server(on_client, host, port)
        return int(self._tcp.sockets[0].getsockname()[1])

    async def open_pty(self, link: str | Path) -> Path:
        """Create a pseudo-terminal and a symlink `link` → its slave; returns the slave's path. Refuses (raises
        FileExistsError) when `link` already exists: it is not ours to replace."""
        if self._closed:
            raise RuntimeError("the simulated URG is closed")
        self._close_pty()
        link = Path(link)
        link.parent.mkdir(parents=True, exist_ok=True)
        _remove_stale_link(link)
        master, slave = os.openpty()
        try:
            tty.setraw(slave)  # before anyone opens it: no echo, no line discipline
            os.set_blocking(master, False)
            slave_path = os.ttyname(slave)
            os.symlink(slave_path, link)
        except FileExistsError:
            os.close(master)
            os.close(slave)
            raise FileExistsError(
                errno.EEXIST,
                f"{link} exists and is not a link this simulator made; refusing to replace it "
                "(choose another urg_device, or remove it yourself if it is a stale link of an earlier run)",
            ) from None
        except BaseException:
            os.close(master)
            os.close(slave)
            raise
        st = os.lstat(link)
        self._made = (link, slave_path, st.st_dev, st.st_ino)
        self._pty, self._link = (master, slave), link
        loop = asyncio.get_running_loop()
        buf = bytearray()

        def readable() -> None:
            try:
                data = os.read(master, 4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                data = b""
            if not data:
                return
            buf.extend(data)
            while (i := buf.find(b"\n")) >= 0:
                line = bytes(buf[:i])
                del buf[: i + 1]
                if len(line) <= MAX_LINE:
                    self.handle_line(line)
            if len(buf) > MAX_LINE:
                log.warning("dropped %d bytes without a line end", len(buf))
                buf.clear()

        loop.add_reader(master, readable)
        self._attach(_Client(self._pty_write, lambda: None))
        return Path(slave_path)

    def _pty_write(self, data: bytes) -> None:
        if self._pty is None:
            return
        self._out += data
        if len(self._out) > 1 << 18:  # nobody reads: keep the newest 256 KiB, as a full USB FIFO would
            del self._out[: len(self._out) - (1 << 18)]
        self._flush_pty()

    def _flush_pty(self) -> None:
        if self._pty is None:
            return
        master = self._pty[0]
        loop = asyncio.get_running_loop()
        try:
            n = os.write(master, self._out)
            del self._out[:n]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._out.clear()
        if self._out:
            loop.add_writer(master, self._flush_pty)
        else:
            loop.remove_writer(master)

    def _close_pty(self) -> None:
        if self._pty is None:
            return
        loop = asyncio.get_running_loop()
        master, slave = self._pty
        loop.remove_reader(master)
        loop.remove_writer(master)
        for fd in (master, slave):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._pty = None
        self._out.clear()
        self._remove_link()

    def _remove_link(self) -> None:
        """Remove the symlink we made, if it is still the one we made (lstat: same inode; readlink: same
        target); anything else at that path is left alone."""
        made, self._made = self._made, None
        if made is None:
            return
        link, target, dev, ino = made
        try:
            st = os.lstat(link)
            ours = stat.S_ISLNK(st.st_mode) and (st.st_dev, st.st_ino) == (dev, ino) and os.readlink(link) == target
        except FileNotFoundError:
            return
        except OSError as e:
            log.warning("cannot check %s (%s): left alone", link, e.strerror)
            return
        if ours:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(link)
        else:
            log.warning("%s is no longer the link this simulator made: left alone", link)

    def unplug(self) -> None:
        """As pulling the USB cable: the device and its symlink vanish, clients lose the connection."""
        log.info("unplugged")
        self.plugged = False
        self._stop_stream()
        self.laser_on = False
        self._close_pty()
        if self._client is not None:
            self._client.close()
            self._client = None

    async def replug(self) -> None:
        """Plug back in (the pty and its link come back); after `close()`, nothing happens."""
        if self._closed:
            log.info("replug after close: ignored")
            return
        log.info("replugged")
        self.plugged = True
        if self._link is not None:
            await self.open_pty(self._link)

    async def close(self) -> None:
        self._closed = True
        self._stop_stream()
        self._close_pty()
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._tcp is not None:
            self._tcp.close()
            self._tcp = None
        for t in list(self._serve_tasks):
            t.cancel()
