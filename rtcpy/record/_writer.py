"""The recording's writer process: frames on its stdin → one MCAP file (the fd it was handed), acks on stdout.

Why a process: building MCAP records (pure Python in the `mcap` library) and compressing chunks took a core's
tenth for 600 OutPorts at 20 Hz in a thread of the system's process, holding the GIL the contexts need. Here
it costs the system's process one `os.write` per batch (which releases the GIL); the file work runs on
another core.

    parent (rtcpy.record.recorder.McapSink)              this process
    feeder thread ─ frames ─▶ pipe (stdin) ─▶ read, parse (bounded) ─▶ mcap.Writer ─▶ file
    ack thread    ◀─ JSON lines ─ stdout ◀─ {"written": {id: n}} once a chunk is in the file

A frame is ``kind:u8 length:u32`` then `length` bytes (little-endian): kind 0 is a message (``channel:u32
log_time:i64 publish_time:i64`` then the data), kind 1 an operation as JSON (`_OPS`). A frame longer than
`MAX_FRAME` is refused, and so is one that does not parse (a message shorter than its header, an operation
that is not a JSON object with its fields): the process says so and ends. A read may end inside a frame or
hold none whole (a datum larger than the pipe or `READ`): the rest comes with the next reads.
A message counts as written once the chunk holding it
is flushed to the kernel; a finished chunk is flushed at least every `flush_interval` seconds, so a killed
writer leaves a file readable up to the last chunk written. When its stdin ends without a ``close``
operation (the system's process died, SIGKILL included), it finishes the file (a closing record that says
so, footer, summary) and exits: it never outlives its parent. Only the standard library and `mcap` are
imported: the process starts in ~0.1 s.
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import struct
import sys
import time
from typing import IO, Any

from mcap.writer import CompressionType, Writer

HEADER = struct.Struct("<BI")  # kind, body length [bytes]
MESSAGE = struct.Struct("<Iqq")  # channel id, log time [ns], publish time [ns]
MSG, OP = 0, 1
MAX_FRAME = 64 * 1024 * 1024 + MESSAGE.size  # [bytes] a datum is at most the queue's byte budget (64 MiB)
READ = 1 << 20  # [bytes] read at once from the pipe


class _Failed(Exception):
    """The file failed (`at` what) or the stream broke: said on stdout, then the process ends."""

    def __init__(self, at: str, why: str) -> None:
        super().__init__(f"{at}: {why}")
        self.at, self.why = at, why


class _File:
    """The MCAP writer and what the parent must hear about it: ids (the parent's → the writer's) and the
    messages not yet in the file, per parent channel id."""

    def __init__(self, f: IO[bytes], out: IO[str], chunk_size: int) -> None:
        self.f, self.out = f, out
        self.w = Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}
        self.pending: dict[int, int] = {}
        self.written: dict[int, int] = {}
        self.topics: dict[int, str] = {}  # parent channel id → topic (the orphaned closing record's keys)
        self.pos = 0
        self.closed = False
        self.orphan = False  # stdout broke (EPIPE): the parent is gone; no more acks, the file is finished
        self.at = "start"
        self.w.start(profile="", library="rtcpy")

    def say(self, **msg: Any) -> None:
        """One answer line to the parent; a broken stdout (EPIPE: the parent is gone) makes this writer an
        orphan: it says nothing more and finishes the file with what it still reads (`run`)."""
        if self.orphan:
            return
        try:
            self.out.write(json.dumps(msg) + "\n")
            self.out.flush()
        except BrokenPipeError:
            self.orphan = True
            _silence_stdout()

    def message(self, body: memoryview) -> None:
        cid, log_ns, pub_ns = MESSAGE.unpack_from(body)
        wid = self.channels.get(cid)
        if wid is None:
            raise _Failed("a message", f"channel {cid} was never registered")
        self.pending[cid] = self.pending.get(cid, 0) + 1
        self.w.add_message(channel_id=wid, log_time=log_ns, data=bytes(body[MESSAGE.size :]), publish_time=pub_ns)
        if self.f.tell() != self.pos:  # the writer finished a chunk: in the file once the buffer is flushed
            self.f.flush()
            self.confirm()

    def confirm(self) -> None:
        """The messages of the chunks just flushed are in the file: the parent hears it."""
        self.pos = self.f.tell()
        if self.pending:
            for cid, n in self.pending.items():
                self.written[cid] = self.written.get(cid, 0) + n
            self.say(written=self.pending)
            self.pending = {}

    def flush(self) -> None:
        self.w.flush()
        self.f.flush()
        self.confirm()

    def op(self, op: dict[str, Any]) -> None:
        kind = op.get("op")
        if kind == "schema":
            data = str(op["data"]).encode("latin-1")
            self.schemas[int(op["id"])] = self.w.register_schema(
                name=str(op["name"]), encoding=str(op["encoding"]), data=data
            )
        elif kind == "channel":
            self.topics[int(op["id"])] = str(op["topic"])
            self.channels[int(op["id"])] = self.w.register_channel(
                topic=str(op["topic"]), message_encoding=str(op["encoding"]), schema_id=self.schemas[int(op["schema"])]
            )
        elif kind == "metadata":
            self.w.add_metadata(str(op["name"]), {str(k): str(v) for k, v in dict(op["data"]).items()})
        elif kind == "begin":
            self.at = "the start-up metadata"
            self.flush()
            self.at = "a chunk"
            self.say(begun=True)
        elif kind == "close":
            self.finish(str(op["stats"]))
        else:
            raise _Failed("an operation", f"unknown operation {kind!r}")

    def finish(self, stats: str) -> None:
        """The closing record, the last chunk, footer and summary; then every message is in the file."""
        self.at = "the closing record"
        self.w.add_metadata("rtcpy.recording", {"stats": stats})
        self.w.finish()
        self.f.flush()
        self.confirm()
        self.closed = True
        self.say(closed=True, written=self.written)


def _frames(buf: bytearray) -> tuple[list[tuple[int, memoryview]], int]:
    """The complete frames at the start of `buf` and the bytes they take."""
    frames, at, view = [], 0, memoryview(buf)
    while len(buf) - at >= HEADER.size:
        kind, n = HEADER.unpack_from(buf, at)
        if n > MAX_FRAME or kind not in (MSG, OP):
            raise _Failed("the stream", f"a frame of kind {kind} and {n} bytes (at most {MAX_FRAME})")
        if len(buf) - at - HEADER.size < n:
            break
        frames.append((kind, view[at + HEADER.size : at + HEADER.size + n]))
        at += HEADER.size + n
    return frames, at


def _serve(out: _File, buf: bytearray) -> None:
    """Handle the complete frames at the start of `buf` and remove them from it; a partial frame stays for the
    next read (a read may end inside a frame, or hold none complete: a datum larger than `READ` or the pipe).
    A frame that does not parse (short message header, an operation that is not a JSON object with its
    fields) is `_Failed`: said, then the process ends."""
    frames, used = _frames(buf)
    try:
        for kind, body in frames:
            if kind == MSG:
                out.message(body)
            else:
                op = json.loads(bytes(body))
                if not isinstance(op, dict):
                    raise _Failed("an operation", f"not a JSON object: {bytes(body[:80])!r}")
                out.op(op)
            if out.closed:
                break
    except (struct.error, KeyError, TypeError, ValueError) as e:  # json's errors are ValueErrors
        raise _Failed("a frame", f"{type(e).__name__}: {e}") from None
    finally:
        for _kind, body in frames:  # the views on `buf` go before it is resized
            body.release()
        del frames
    del buf[:used]


def _silence_stdout() -> None:
    """fd 1 onto /dev/null: the interpreter's flush of a broken stdout at exit would print a BrokenPipeError."""
    with contextlib.suppress(OSError):
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, sys.stdout.fileno())
        os.close(null)


def _orphaned(out: _File) -> None:
    """The parent is gone without closing: finish the file with what came (said in its closing record).
    ``written`` is keyed by topic, as the parent's closing record is: every message handed over (the acked
    and the pending, which `finish` puts in the file)."""
    stats: dict[str, Any] = {"failed": "the recording process ended without closing the file", "orphaned": True}
    counts = {cid: out.written.get(cid, 0) + out.pending.get(cid, 0) for cid in {*out.written, *out.pending}}
    stats["written"] = {out.topics.get(cid, str(cid)): n for cid, n in sorted(counts.items())}
    out.finish(json.dumps(stats))


def run(fd: int, chunk_size: int, flush_interval: float, poll: float) -> int:
    """Serve the parent until it closes the file (exit 0) or the file fails (said on stdout, exit 1)."""
    stdin = sys.stdin.buffer.fileno()
    parent = os.getppid()
    f = open(fd, "wb", buffering=1 << 20)  # noqa: SIM115 (closed below)
    out: _File | None = None
    try:
        out = _File(f, sys.stdout, chunk_size)
        buf = bytearray()
        last_flush = time.monotonic()
        while not out.closed:
            wait = max(0.0, min(poll, flush_interval - (time.monotonic() - last_flush)))
            if select.select([stdin], [], [], wait)[0]:
                chunk = os.read(stdin, READ)
                if not chunk:  # the parent died (or closed the pipe without a close): finish and go
                    _orphaned(out)
                    break
                buf += chunk
                _serve(out, buf)
            elif os.getppid() != parent:  # adopted: the parent is gone (its pipe may live on in a grandchild)
                _orphaned(out)
                break
            if time.monotonic() - last_flush >= flush_interval:
                out.flush()
                last_flush = time.monotonic()
        return 0
    except _Failed as e:
        if out is not None:
            out.say(error=e.why, at=e.at)
        return 1
    except OSError as e:
        if out is not None:
            out.say(error=e.strerror or str(e), at=out.at)  # (nothing, to an orphan)
        else:
            with contextlib.suppress(OSError):
                sys.stdout.write(json.dumps({"error": e.strerror or str(e), "at": "start"}) + "\n")
                sys.stdout.flush()
        return 1
    finally:
        with contextlib.suppress(OSError):  # the rest of its buffer could not be written either: the acked is in
            f.close()


if __name__ == "__main__":
    sys.exit(run(int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])))
