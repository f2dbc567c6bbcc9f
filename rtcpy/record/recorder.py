"""The recorder: OutPorts of a running system → one MCAP file, through the system service.

    loop (off every cycle)                     feeder thread                 writer process (`_writer`)
    port's tap ─▶ offer(datum): encode CDR ─▶ queue ─▶ frames ─▶ os.write ─▶ pipe ─▶ mcap.Writer ─▶ file
                  (bounded: `EncodeBudget`)   (bounded: items, bytes)                  ◀─ acks (written)

`offer` runs in the service's pump task, never in a writer's cycle; it encodes one datum (linear in its size;
one `struct.pack` for a flat struct) and puts it in the queue without waiting. On the real clock the encoding
takes at most `ENCODE_SHARE` of the loop's CPU in each `ENCODE_WINDOW`; a datum past it is dropped, counted per
channel (`dropped_budget`). The MCAP records are built and compressed in a child process (900 instances and 600
OutPorts at 20 Hz: ~8 % of a core there, which a writer thread took from the contexts' GIL), fed by a thread
whose `os.write` releases the GIL. When the disk cannot keep up the pipe fills, then the queue, and a datum is
dropped, counted per channel (`dropped_queue`; `stats()`, the closing metadata record ``rtcpy.recording``,
`rtcpy info` and a warning); a runtime change, in `changes_dropped`. On the virtual clock nothing is dropped
for that: a queue past `HIGH_WATER` of a bound holds virtual time until it is below `LOW_WATER`
(`Recorder._hold_back`), so the run goes at the writer's pace and its replay finds every datum.
The writer flushes a finished chunk at least every `flush_interval` seconds, so a
recording killed with SIGKILL (the system and its writer) leaves a file that MCAP readers read up to the last
chunk written (the footer and summary are missing); the system killed alone, its writer finishes the file and
exits. The writer's death is said at once (an error), is the recording's `failed`, and fails the run (exit 1).

Channels: one per recorded OutPort, topic ``INSTANCE.PORT``, message encoding ``cdr``, schema ``omgidl``
(`rtcpy.record.schema`); log time = the loop's clock (the virtual clock under ``--clock virtual``) in ns,
publish time = the datum's ``tm`` in ns. A channel ``/rtcpy/changes`` (``json``) gets every runtime change
as it is seen: lifecycle states and active configuration sets (polled through the service's `ls` every
`poll_interval` = 0.1 s of the loop's clock), configuration values (its `conf`, every `full_every` = 10 polls)
and connectors (its `profile`, every `CONNECTORS_EVERY` = 5 full polls: a `profile` of every instance of the
avoid system costs ~4 ms, 0.4 % of a core once a second). On the real clock the look yields to the loop every
`SLICE` and takes at most `POLL_SHARE` of it (`Pacer`: in a system of 900 instances the polls come further apart).
Metadata records: ``rtcpy`` (version, system, file, clock, world), ``system_file`` (its text),
``configuration`` (each instance's active set and values at the start), ``rtcpy.recording`` at the end. The
start-up records, the snapshot and the changes are made by `rtcpy.record.changes`, as `rtcpy record`'s are.
"""

from __future__ import annotations

import asyncio
import contextlib
import fcntl
import functools
import io
import itertools
import json
import logging
import math
import os
import select
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from rtcpy_idl import LRFInfo, registry

from .._core.clock import is_virtual
from .._jsonable import jsonable
from .._ports.ports import OutPort
from .._ports.services import ServiceProvider
from .._system.service import Datum, InstanceRequest, Subscription, SystemService, SystemServiceError
from . import _writer, foxglove, schema
from .changes import changes_between, snapshot_entry, start_metadata

__all__ = ["ChannelStats", "Recorder", "RecorderError"]

log = logging.getLogger("rtcpy.record")

CHANGES_TOPIC = "/rtcpy/changes"
CONNECTORS_EVERY = 5  # full polls between two looks at the connectors (a `profile` of every instance)
_CHANGES_SCHEMA = json.dumps(
    {
        "title": "rtcpy runtime change",
        "type": "object",
        "properties": {
            "kind": {"enum": ["state", "active_set", "config", "connectors"]},
            "instance": {"type": "string"},
        },
    }
).encode()


class RecorderError(Exception):
    """A recording that cannot start (a port that is not an OutPort, a file that exists or cannot be written),
    or whose file failed (the disk is full, the file size limit): one line that says why and what was lost."""


@dataclass
class ChannelStats:
    topic: str
    type_name: str
    channel_id: int = 0
    queued: int = 0  # data taken into the queue (for the feeder thread, then the writer process)
    written: int = 0  # data in a chunk the file took (flushed to the kernel)
    dropped_queue: int = 0  # the queue was full: the disk could not keep up
    dropped_encode: int = 0  # the datum could not be encoded (named once in the log)
    dropped_budget: int = 0  # the loop's encoding budget was spent (`EncodeBudget`): not encoded
    dropped_write: int = 0  # queued but never in the file: writing failed (queued = written + dropped_write)
    failed: str | None = None  # the channel got no stream, or its stream broke: why (`rtcpy record` exits 1)
    subscription: Subscription | None = field(default=None, repr=False)

    def upstream(self) -> int:
        """Data the port passed that this channel's pump was never offered (the service's tap fell behind)."""
        return int(self.subscription.stats().get("dropped_upstream", 0)) if self.subscription is not None else 0

    def as_dict(self) -> dict[str, Any]:
        s = self.subscription.stats() if self.subscription is not None else {}
        return {
            "type": self.type_name,
            "queued": self.queued,
            "written": self.written,
            "dropped_queue": self.dropped_queue,
            "dropped_encode": self.dropped_encode,
            "dropped_budget": self.dropped_budget,
            "dropped_write": self.dropped_write,
            "dropped_upstream": s.get("dropped_upstream", 0),
            "failed": self.failed,
        }


POLL = 0.2  # [s] the feeder thread's look at an empty queue (fewer wake-ups: less GIL traffic)
CLOSE_TIMEOUT = 10.0  # [s] the whole `close`, every wait in it (the writer's kill and reaping included)
FORCE_GRACE = 0.5  # [s] after `abandon` (a second Ctrl-C), what is left of the close: then the writer is killed
SEND_POLL = 0.05  # [s] a write to a full pipe looks again this often (at an abandon, at the close's deadline)
GONE_WAIT = 0.5  # [s] a broken pipe waits this long for the ack thread (the writer's last words), then as long
# for the writer's exit status: either names why it ended
START_TIMEOUT = 10.0  # [s] `begin` waits this long for the writer process to have the start-up metadata on disk
PIPE_SIZE = 1 << 20  # [bytes] the writer's pipe (Linux's default pipe-max-size); 64 KiB where it cannot be set
BATCH = 2048  # messages handed to the pipe in one write at most
BATCH_BYTES = 1 << 20  # [bytes] and at most this many data bytes
WRITE = 1 << 16  # [bytes] written to the pipe in one call at most (an abandon is seen between two)
MIN_FLUSH, MAX_FLUSH = 0.01, 60.0  # [s] bounds of `flush_interval` (what a SIGKILL can cost at most)
MAX_QUEUE = 1 << 20  # messages the queue may be asked to hold at most
MIN_CHUNK, MAX_CHUNK = 1024, 64 << 20  # [bytes] bounds of an MCAP chunk (before compression)
KILL_WAIT = 2.0  # [s] of `CLOSE_TIMEOUT`, kept for killing and reaping a writer that did not end by itself
ACK_LINE = 1 << 20  # [bytes] the longest answer line of the writer process read (its closing counts)
ACK_BUFFER = 64 * 1024  # [bytes] read from the writer's answers at once
POLL_SHARE = 0.05  # the look at runtime changes takes at most this share of the loop (real clock; `Pacer`)
SLICE = 0.002  # [s] the longest the look runs before it lets the loop run a cycle (real clock)
ENCODE_SHARE = 0.25  # the encoding of data on the loop takes at most this share of it (real clock; `EncodeBudget`)
ENCODE_WINDOW = 0.1  # [s] the window over which that share is counted
CLOSE_LOOK = 2.0  # [s] the closing look at the instances' values (`Recorder.stop`): beyond, their states only
HIGH_WATER = 0.5  # virtual clock: a queue filled past this share of a bound holds virtual time (`Recorder`)…
LOW_WATER = 0.25  # …until the feeder has taken it below this share
BACKPRESSURE_TIMEOUT = 30.0  # [s] the longest one hold waits for the writer: then data are dropped (counted)


def _ended(code: int) -> str:
    """The writer's exit status in words: killed by a signal (negative) or ended with a status."""
    if code < 0:
        return f"the writer process was killed by signal {-code}"
    return f"the writer process ended with status {code}"


class McapSink:
    """The file side of a recording: schemas and channels, a bounded queue, a feeder thread and the writer
    process (`rtcpy.record._writer`). `put` never blocks; `close` has the footer and the summary written.
    `poll` [s] is how long the feeder thread sleeps on an empty queue and the writer process on an empty
    pipe (`POLL`; a test that hands over one message at a time makes it short).

    The feeder thread takes the queue in batches and writes them to the writer process's pipe (`os.write`
    releases the GIL; when the pipe is full it waits there, the queue fills and `put` drops, counted as
    `dropped_queue`, unless the producer waits first: `above_high_water`, `wait_drained`).
    An ack thread reads the writer's answers: `written` counts once the chunk holding a
    message is in the file. The writer process's death (killed, or its file failed) is said at once (an
    error in the log), is the recording's `failed` status, and `close` raises it with what was lost."""

    def __init__(
        self,
        path: Path,
        *,
        max_queue: int = 4096,
        max_queue_bytes: int = 64 * 1024 * 1024,
        chunk_size: int = 256 * 1024,
        flush_interval: float = 1.0,
        poll: float = POLL,
    ) -> None:
        self.path = Path(path)
        self.max_queue_bytes, self.flush_interval = max_queue_bytes, flush_interval
        if not 0 < poll <= 1:  # (0 or less would make the feeder thread and the writer spin)
            raise ValueError(f"poll {poll!r} s: must be in (0, 1]")
        if not 0 < max_queue_bytes <= _writer.MAX_FRAME - _writer.MESSAGE.size:  # a datum fits in a frame
            raise ValueError(
                f"max_queue_bytes {max_queue_bytes!r}: must be in (0, {_writer.MAX_FRAME - _writer.MESSAGE.size}]"
            )
        if not MIN_FLUSH <= flush_interval <= MAX_FLUSH:  # (0 made the writer process poll its pipe without rest)
            raise ValueError(f"flush_interval {flush_interval!r} s: must be in [{MIN_FLUSH:g}, {MAX_FLUSH:g}]")
        if not 1 <= max_queue <= MAX_QUEUE:
            raise ValueError(f"max_queue {max_queue!r}: must be in [1, {MAX_QUEUE}]")
        if not MIN_CHUNK <= chunk_size <= MAX_CHUNK:
            raise ValueError(f"chunk_size {chunk_size!r} bytes: must be in [{MIN_CHUNK}, {MAX_CHUNK}]")
        self.poll = poll
        self.channels: dict[str, ChannelStats] = {}
        self.changes = 0
        # A deque, not a queue.Queue: append and popleft are atomic under the GIL, so the loop takes no lock
        # and never waits for the thread; the thread polls it every `poll` seconds when it is empty.
        self._queue: deque[tuple[int, int, int, bytes]] = deque()
        self.max_queue = max_queue
        self._stopping = threading.Event()
        self._wake = threading.Event()  # the feeder looks at the queue now (stop, a held producer), not at its poll
        self.bytes_in = 0  # [bytes] queued so far: only `put` adds to it
        self.bytes_out = 0  # [bytes] taken by the feeder thread: only the thread (or close) adds to it
        self._by_id: dict[int, ChannelStats] = {}
        self._sent: dict[int, int] = {}  # channel id → messages handed to the writer process (in its pipe)
        self._ids = itertools.count(1)
        self.changes_dropped = 0  # changes not written: the queue was full, or queued but never written
        self._changes_written = 0
        self._failed = False  # the file or the writer failed: nothing more is queued (counted as dropped_write)
        self.failure = threading.Event()  # set with `_failed`: a front end waiting on it stops at once
        self._abandon = threading.Event()  # `close` gave up waiting: the thread stops at its next message
        self._torn = False  # the feeder stopped inside a frame: the writer gets no `close`, only the pipe's end
        self._progress = threading.Event()  # the feeder handed a batch to the pipe (`wait_drained` looks again)
        self._no_wait = threading.Event()  # closing: `wait_drained` returns at once
        self.holds = 0  # times `wait_drained` was asked to hold the producer back (virtual clock)
        self.forced = False  # `abandon` was called: what was still queued at close is counted as lost
        self.closing_info: dict[str, Any] = {}  # what the recorder adds to the closing record's stats
        self._thread: threading.Thread | None = None
        self._thread_error: BaseException | None = None
        self._error_at: str | None = None
        self._json_schemas: dict[str, int] = {}
        self._json_channels: dict[str, int] = {}
        self._schemas: dict[type, int] = {}
        self._derivations: dict[int, list[tuple[type, Any]]] = {}
        self.derive_errors = 0
        self._begun = threading.Event()  # the writer said so, or it ended (`_said_begun`: it said so)
        self._said_begun = False
        self._until = math.inf  # [s, CLOCK_MONOTONIC] the close's waits end by then (`abandon` brings it near)
        self._hurry = threading.Event()  # `abandon`: the close's waits look at `_until` again now
        self._closed = threading.Event()
        self._final: dict[str, int] | None = None  # the writer's written counts at close
        self.cpu = {"feeder_s": 0.0}  # [s] CPU of the feeder thread (time.thread_time), for the bench
        try:
            # "x": a recording never replaces a file (`--record systems/x.yaml` would destroy it); rosbag2 refuses too
            f = open(self.path, "xb")  # noqa: SIM115 (handed to the writer process, closed here at once)
        except FileExistsError:
            raise RecorderError(f"{self.path} exists: a recording never overwrites a file (remove it first)") from None
        except OSError as e:
            raise RecorderError(f"cannot write {self.path}: {e.strerror}") from None
        with f:
            st = os.fstat(f.fileno())
            # the file this sink created (`_remove_unbegun`), held open until the start is over: its inode
            # cannot be reused meanwhile by a file another made at the same path
            self._identity: tuple[int, int] | None = (st.st_dev, st.st_ino)
            self._held = os.dup(f.fileno())
            self._proc = self._spawn(f.fileno(), chunk_size)
        self._pipe = self._proc.stdin
        self._acks = threading.Thread(target=self._read_acks, name=f"record {self.path.name} acks", daemon=True)
        self._acks.start()
        sid = self._schema("rtcpy.Change", "jsonschema", _CHANGES_SCHEMA)
        self._changes_id = self._channel(CHANGES_TOPIC, "json", sid)

    def _spawn(self, fd: int, chunk_size: int) -> subprocess.Popen[bytes]:
        """The writer process, owned: its stdin is this process's pipe (it ends when this process does), it
        writes `fd` (the file opened here, exclusively), it starts in a new session (a Ctrl-C at the terminal
        reaches the system, whose recorder closes the file, not the writer in the middle of a chunk)."""
        timing = [repr(self.flush_interval), repr(self.poll)]
        cmd = [sys.executable, "-P", _writer.__file__, str(fd), str(chunk_size), *timing]
        proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, pass_fds=(fd,), start_new_session=True, bufsize=0
        )
        assert proc.stdin is not None
        os.set_blocking(proc.stdin.fileno(), False)  # a write to a full pipe never blocks without bound (`_send`)
        with contextlib.suppress(OSError, AttributeError):  # a larger pipe: fewer wake-ups (Linux, ≤ pipe-max-size)
            fcntl.fcntl(proc.stdin.fileno(), fcntl.F_SETPIPE_SZ, PIPE_SIZE)  # type: ignore[attr-defined]
        return proc

    # -- the writer process's side -------------------------------------------------------------------------
    def _send(self, frames: list[bytes], abandonable: bool = False, until: float | None = None) -> bool:
        """Write `frames` to the writer's pipe, at most `WRITE` bytes a call. The pipe is non-blocking: a full
        pipe is waited on in `select` (the GIL released) for `SEND_POLL` s at a time, so the wait looks again
        at what the close asked. `abandonable` (the feeder): stop once `abandon` or a stuck close asked it;
        a stream left inside a frame is `_torn`: no operation may follow it. `until` [s, CLOCK_MONOTONIC]:
        TimeoutError when the pipe is still full past it (a writer that takes nothing; torn when begun). Whether
        every frame is in the pipe (not when abandoned)."""
        data = memoryview(b"".join(frames))
        fd = self._pipe.fileno() if self._pipe is not None else -1
        started = False
        while data:
            if abandonable and self._abandon.is_set():
                self._torn = self._torn or started
                return False
            try:
                n = os.write(fd, data[:WRITE])
            except BlockingIOError:
                if until is not None and time.monotonic() >= until:
                    self._torn = self._torn or started
                    raise TimeoutError("the writer process takes nothing") from None
                select.select([], [fd], [], SEND_POLL)
                continue
            started = True
            data = data[n:]
        return True

    def _op(self, until: float | None = None, **op: Any) -> None:
        """One operation to the writer, handed over by `until` [s, CLOCK_MONOTONIC] (default: `START_TIMEOUT`
        from now) or the writer fails: a stopped writer never holds the caller without bound."""
        body = json.dumps(op).encode()
        end = time.monotonic() + START_TIMEOUT if until is None else until
        try:
            self._send([_writer.HEADER.pack(_writer.OP, len(body)), body], until=end)
        except TimeoutError:
            self._fail("the writer process took nothing", "the close" if op.get("op") == "close" else "start")
        except OSError as e:
            self._fail(self._writer_gone(e), "the close" if op.get("op") == "close" else "start")

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = next(self._ids)
        self._op(op="schema", id=sid, name=name, encoding=encoding, data=data.decode("latin-1"))
        return sid

    def _channel(self, topic: str, encoding: str, schema_id: int) -> int:
        cid = next(self._ids)
        self._op(op="channel", id=cid, topic=topic, encoding=encoding, schema=schema_id)
        return cid

    def _read_acks(self) -> None:
        """The writer's answers (JSON lines, bounded): written counts, begun, closed, or why it failed; its
        end before `closed` is a failure (killed: by which signal). Read through a buffer: the pipe is
        unbuffered (`bufsize=0`, for its writing end), and its `readline` made one read(2) per byte (78,084
        for 60,000 messages on 600 channels)."""
        assert self._proc.stdout is not None
        out = io.BufferedReader(self._proc.stdout, ACK_BUFFER)  # type: ignore[type-var]
        for line in iter(lambda: out.readline(ACK_LINE), b""):
            try:
                msg = json.loads(line)
            except ValueError:
                self._fail(f"the writer process said {line[:80]!r}", "a chunk")
                break
            for cid, n in (msg.get("written") or {}).items():
                if "closed" in msg:
                    self._final = msg["written"]
                    break
                self._count_written(int(cid), int(n))
            if "begun" in msg:
                self._said_begun = True
                self._begun.set()
            if "closed" in msg:
                self._closed.set()
            if "error" in msg:
                self._fail(str(msg["error"]), str(msg.get("at", "a chunk")))
        code = self._proc.wait()
        if not self._closed.is_set():
            self._fail(_ended(code), "a chunk" if self._begun.is_set() else "start")
        self._begun.set()
        self._closed.set()

    def _count_written(self, cid: int, n: int) -> None:
        ch = self._by_id.get(cid)
        if ch is not None:
            ch.written += n
        elif cid == self._changes_id:
            self._changes_written += n

    def _writer_gone(self, e: OSError) -> str:
        """Why a write to the writer failed. A broken pipe: the writer ended, and its last words or its exit
        status say how. The pipe breaks as the process dies and the rest comes a moment later, so it is waited
        for (GONE_WAIT at most each): without it the feeder, first to fail, said "gone" where the ack thread would
        have named the signal, or the file's error."""
        if not isinstance(e, BrokenPipeError):
            return e.strerror or str(e)
        # A writer that failed says why on its way out (an `error` line: "File too large") and the ack thread,
        # which reads to the pipe's end, names it: waited for too, since the first failure said is the one kept
        # (BW9: under load the feeder's "ended with status 1" came first and the cause was lost).
        self._acks.join(GONE_WAIT)
        if self._thread_error is not None:
            return str(self._thread_error)
        try:
            return _ended(self._proc.wait(timeout=GONE_WAIT))
        except subprocess.TimeoutExpired:
            return "the writer process is gone"

    def _fail(self, why: str, at: str) -> None:
        """The file or the writer failed: said once, at once; from now on every datum counts as lost."""
        if self._thread_error is None:
            self._thread_error = OSError(why)
            self._thread_error.strerror = why
            self._error_at = at
            log.error("record %s: writing failed: %s; the data from now on are counted as lost", self.path, why)
        self._failed = True
        self.failure.set()

    # -- registering ---------------------------------------------------------------------------------------
    def channel(self, topic: str, cls: type) -> ChannelStats:
        """The channel of `topic` (an OutPort ``INST.PORT``) carrying IDL type `cls`, registered before `begin`."""
        assert self._thread is None, "channels are registered before begin()"
        if cls not in self._schemas:
            name, text = schema.omgidl(cls)
            self._schemas[cls] = self._schema(name, "omgidl", text.encode())
        cid = self._channel(topic, "cdr", self._schemas[cls])
        ch = self.channels[topic] = self._by_id[cid] = ChannelStats(topic, schema.registry.by_class(cls).idl_name, cid)
        return ch

    def derive(self, ch: ChannelStats, cls: type, fn: Any, outputs: dict[str, str]) -> None:
        """Messages of `ch` (IDL type `cls`) also give `fn(value) -> [(topic, JSON object)]` on the JSON
        channels `outputs` ({topic: Foxglove schema name}); computed in the feeder thread (rtcpy.record.foxglove)."""
        assert self._thread is None, "derived channels are registered before begin()"
        for topic, schema_name in outputs.items():
            if topic not in self._json_channels:
                if schema_name not in self._json_schemas:
                    data = foxglove.SCHEMAS[schema_name]
                    self._json_schemas[schema_name] = self._schema(schema_name, "jsonschema", data)
                self._json_channels[topic] = self._channel(topic, "json", self._json_schemas[schema_name])
        self._derivations.setdefault(ch.channel_id, []).append((cls, fn))

    def begin(self, metadata: dict[str, dict[str, str]]) -> None:
        """Have the start-up metadata written and on disk (waiting for the writer to say so), start the feeder."""
        for name, data in metadata.items():
            self._op(op="metadata", name=name, data=data)
        self._op(op="begin")
        if not self._begun.wait(START_TIMEOUT) and self._thread_error is None:
            self._fail(f"the writer process did not start within {START_TIMEOUT:g} s", "start")
        if self._thread_error is not None:
            why = getattr(self._thread_error, "strerror", None) or self._thread_error
            self._kill_writer(time.monotonic() + KILL_WAIT)  # nothing to finish: it never began
            self._stop_writer(time.monotonic() + KILL_WAIT)
            removed = self._remove_unbegun()
            raise RecorderError(f"writing {self.path} failed at {self._error_at}: {why}" + removed)
        self._release_file()
        self._thread = threading.Thread(target=self._feed, name=f"record {self.path.name}", daemon=True)
        self._thread.start()

    # -- on the loop ---------------------------------------------------------------------------------------
    def put(self, ch: ChannelStats | None, log_ns: int, pub_ns: int, data: bytes) -> bool:
        """Queue one message for the feeder thread without waiting; False (counted) when the queue is full.
        After the file failed, every message is counted as `dropped_write` (True: taken, not a slow consumer).

        Bytes queued = `bytes_in` − `bytes_out`: each counter has one writer (this method, the thread), so
        neither update is lost; read here, `bytes_out` may lag by the messages in flight, which only makes the
        bound stricter."""
        if self._failed:
            if ch is not None:
                ch.queued += 1
                ch.dropped_write += 1
            else:
                self.changes_dropped += 1
            return True
        size = len(data)
        if len(self._queue) >= self.max_queue or self.bytes_in - self.bytes_out + size > self.max_queue_bytes:
            if ch is not None:
                if not ch.dropped_queue:
                    log.warning("record %s: the disk does not keep up; data are dropped (counted)", ch.topic)
                ch.dropped_queue += 1
            else:
                if not self.changes_dropped:
                    log.warning("record %s: the disk does not keep up; changes are dropped (counted)", CHANGES_TOPIC)
                self.changes_dropped += 1
            return False
        self.bytes_in += size
        self._queue.append((ch.channel_id if ch is not None else self._changes_id, log_ns, pub_ns, data))
        if ch is not None:
            ch.queued += 1
        return True

    def change(self, t_ns: int, change: dict[str, Any]) -> None:
        """One runtime change on the ``/rtcpy/changes`` channel."""
        self.changes += 1
        self.put(None, t_ns, t_ns, json.dumps(jsonable(change)).encode())

    def above_high_water(self) -> bool:
        """The queue holds more than `HIGH_WATER` of its item or byte bound (`Recorder`'s backpressure)."""
        queued = self.bytes_in - self.bytes_out
        return len(self._queue) > HIGH_WATER * self.max_queue or queued > HIGH_WATER * self.max_queue_bytes

    def wait_drained(self, timeout: float = BACKPRESSURE_TIMEOUT) -> bool:
        """Blocking (a thread, never the loop): wait until the feeder has taken the queue below `LOW_WATER`
        of both bounds; True then, or once the file failed or the sink closes (nothing more to wait for);
        False after `timeout` [s] (a writer that takes nothing: the producer goes on, the queue drops, counted)."""
        self.holds += 1
        self._wake.set()  # the feeder may be asleep on an empty queue for up to `poll`
        end = time.monotonic() + timeout
        while not (self._failed or self._no_wait.is_set() or self._abandon.is_set()):
            self._progress.clear()  # before the look: a batch handed over after it wakes the wait below
            if self._below_low_water():
                return True
            left = end - time.monotonic()
            if left <= 0:
                return False
            self._progress.wait(min(left, self.poll))
        return True

    def stop_waiting(self) -> None:
        """`wait_drained` returns at once, now and from now on (the sink closes)."""
        self._no_wait.set()

    def _below_low_water(self) -> bool:
        queued = self.bytes_in - self.bytes_out
        return len(self._queue) <= LOW_WATER * self.max_queue and queued <= LOW_WATER * self.max_queue_bytes

    # -- the feeder thread ---------------------------------------------------------------------------------
    def _feed(self) -> None:
        """Take the queue in batches (at most `BATCH` messages or `BATCH_BYTES`) and write each to the pipe."""
        q = self._queue
        t0 = time.thread_time()
        try:
            while not self._abandon.is_set() and not self._failed:
                stopping = self._stopping.is_set()  # read before draining: what came before stop is written
                if q:
                    frames, counts = self._batch(q)
                    if self._send(frames, abandonable=True):  # counted as handed over once in the pipe (BW9: a
                        for cid, n in counts.items():  # count taken before the write said so of a batch a kill lost)
                            self._sent[cid] = self._sent.get(cid, 0) + n
                    elif not self._torn:  # abandoned before its first byte: taken from the queue, never written
                        self._count_dropped(counts)  # (RW10: counted nowhere, queued != written + dropped_write)
                    self._progress.set()
                    continue
                if stopping:
                    break
                self._wake.wait(self.poll)
                self._wake.clear()
        except OSError as e:  # the writer's pipe broke: the writer died (the ack thread says why)
            self._fail(self._writer_gone(e), "a chunk")
        except BaseException as e:  # a fault of this thread: said, counted as lost
            self._fail(f"{type(e).__name__}: {e}", "a chunk")
        finally:
            self.cpu["feeder_s"] += time.thread_time() - t0

    def _batch(self, q: deque[tuple[int, int, int, bytes]]) -> tuple[list[bytes], dict[int, int]]:
        """The next batch's frames, and its messages per channel id."""
        frames: list[bytes] = []
        counts: dict[int, int] = {}
        size = 0
        header, message, msg = _writer.HEADER.pack, _writer.MESSAGE.pack, _writer.MSG
        while q and len(frames) < 2 * BATCH and size < BATCH_BYTES and not self._abandon.is_set():
            cid, log_ns, pub_ns, data = q.popleft()
            self.bytes_out += len(data)
            size += len(data)
            frames += (header(msg, _writer.MESSAGE.size + len(data)) + message(cid, log_ns, pub_ns), data)
            counts[cid] = counts.get(cid, 0) + 1
            if cid in self._derivations:
                self._derived(frames, cid, log_ns, pub_ns, data)
        return frames, counts

    def _derived(self, frames: list[bytes], cid: int, log_ns: int, pub_ns: int, data: bytes) -> None:
        for cls, fn in self._derivations[cid]:
            try:
                for topic, msg in fn(schema.decode(cls, data)):
                    payload = json.dumps(msg, allow_nan=False).encode()
                    if len(payload) > _writer.MAX_FRAME - _writer.MESSAGE.size:  # the writer would end on it
                        self._derive_error(f"{topic}: {len(payload)} bytes of JSON, more than a frame holds")
                        continue
                    jid = self._json_channels[topic]
                    head = _writer.HEADER.pack(_writer.MSG, _writer.MESSAGE.size + len(payload))
                    frames += (head + _writer.MESSAGE.pack(jid, log_ns, pub_ns), payload)
            except Exception as e:  # a derivation's fault costs its derived message, never the recording
                self._derive_error(f"{type(e).__name__}: {e}")

    def _derive_error(self, why: str) -> None:
        if not self.derive_errors:
            log.warning("record %s: a derived message failed: %s (counted)", self.path, why)
        self.derive_errors += 1

    # -- the end -------------------------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        return {
            "derive_errors": self.derive_errors,
            "channels": {t: ch.as_dict() for t, ch in self.channels.items()},
            "changes": self.changes,
            "changes_dropped": self.changes_dropped,
            "dropped": self.changes_dropped
            + sum(
                ch.dropped_queue + ch.dropped_encode + ch.dropped_budget + ch.dropped_write + ch.upstream()
                for ch in self.channels.values()
            ),
            "failed": str(self._thread_error) if self._thread_error is not None else None,
            "failed_channels": sum(ch.failed is not None for ch in self.channels.values()),
            "forced": self.forced,
            **self.closing_info,
        }

    def abandon(self) -> None:
        """A forced stop (a second Ctrl-C), callable from any thread: the feeder thread stops at its next
        message; `close` counts what is left in the queue as `dropped_write` and finishes the file with the
        rest (closing record, footer, summary)."""
        self.forced = True
        self._until = min(self._until, time.monotonic() + FORCE_GRACE)
        self._no_wait.set()
        self._abandon.set()
        self._stopping.set()
        self._wake.set()
        self._hurry.set()

    def _drop_queue(self) -> None:
        """The queue's messages count as `dropped_write` (a forced stop): they were taken, never written."""
        while self._queue:
            cid, _, _, data = self._queue.popleft()
            self.bytes_out += len(data)
            self._count_dropped({cid: 1})

    def _count_dropped(self, counts: dict[int, int]) -> None:
        """Messages (per channel id) taken from the queue and never written: `dropped_write`, or a change's."""
        for cid, n in counts.items():
            ch = self._by_id.get(cid)
            if ch is not None:
                ch.dropped_write += n
            else:
                self.changes_dropped += n

    def _count_unwritten(self) -> None:
        """After a failure: what was queued and is not in the file is lost (queued = written + dropped_write)."""
        self._failed = True
        self._drop_queue()
        for ch in self.channels.values():
            ch.dropped_write = ch.queued - ch.written
        self.changes_dropped = max(self.changes_dropped, self.changes - self._changes_written)

    def _wait(self, done: Callable[[], bool], end: float, hurried: bool = True) -> bool:
        """Until `done()` or `end` [s, CLOCK_MONOTONIC], whichever is first, or (`hurried`) `_until` once
        `abandon` brought it nearer; looks every `SEND_POLL` s (and at once on an abandon). `done()` at the end."""
        while not done():
            left = (min(end, self._until) if hurried else end) - time.monotonic()
            if left <= 0:
                return done()
            if self._hurry.is_set():  # (set for good: a short sleep, not a spin)
                time.sleep(min(left, 0.01))
            else:
                self._hurry.wait(min(left, SEND_POLL))
        return True

    def _stop_writer(self, end: float) -> None:
        """The writer process ends by `end` [s, CLOCK_MONOTONIC] (its pipe closed; killed if it has not ended by
        `end` − KILL_WAIT) and is reaped. The pipe is closed only once no thread can be writing to it (a closed
        fd may be reused at once: the feeder's `os.write` would then write into another file): a feeder still
        alive gets the writer killed first (its write fails with EPIPE), and if it is still alive after that
        the pipe is left open."""
        thread = self._thread
        if thread is not None and thread.is_alive():
            self._kill_writer(end)
            self._wait(lambda: not thread.is_alive(), end)
        pipe, self._pipe = self._pipe, None
        if thread is not None and thread.is_alive():
            log.error("record %s: the feeder thread does not end; its pipe is left open", self.path)
        elif pipe is not None:
            with contextlib.suppress(OSError):
                pipe.close()
        if not self._wait(self._reaped, end - KILL_WAIT / 2):  # a torn stream: the writer finishes the file itself
            self._kill_writer(end)
        self._acks.join(max(0.0, end - time.monotonic()))

    def _reaped(self) -> bool:
        """The writer process ended and was reaped (by the ack thread: `Popen.poll` from another thread says
        None while that thread waits for it)."""
        return self._proc.returncode is not None

    def _kill_writer(self, end: float) -> None:
        """SIGKILL the writer process and reap it, waiting until `end` [s, CLOCK_MONOTONIC] and at most
        `KILL_WAIT` (at least 2 · `SEND_POLL`, an abandon's grace spent or not: the reaping takes milliseconds;
        a process stuck in the kernel, on a hung disk, may not die at once: said, never waited for without
        bound)."""
        with contextlib.suppress(ProcessLookupError):
            self._proc.kill()
        now = time.monotonic()
        if not self._wait(self._reaped, max(min(end, now + KILL_WAIT), now + 2 * SEND_POLL), hurried=False):
            self._fail("the writer process did not end after SIGKILL", "the close")

    def _remove_unbegun(self) -> str:
        """After a failed start: the file this sink created holds no datum (the feeder never ran), at most a
        header; it is removed, so that a retry may use the path and no reader meets a non-MCAP file. Only the
        file created here (the same device and inode): a path replaced meanwhile is not touched. What was done,
        as the end of the error's line."""
        identity = self._identity
        self._release_file()
        if self._said_begun or identity is None:  # the start-up metadata are in it: a valid recording of nothing
            return f"; {self.path} holds the start-up metadata only"
        try:
            st = os.stat(self.path)
            if (st.st_dev, st.st_ino) != identity:
                return ""
            os.unlink(self.path)
        except OSError:
            return ""
        return f"; {self.path} was removed (nothing was recorded)"

    def _release_file(self) -> None:
        """The start is over: the descriptor held on the created file is closed (once)."""
        held, self._held, self._identity = self._held, -1, None
        if held >= 0:
            with contextlib.suppress(OSError):
                os.close(held)

    def close(self) -> dict[str, Any]:
        """Blocking (call it in a thread from the loop): let the feeder hand over what is queued, have the
        closing metadata record ``rtcpy.recording`` (the counters), the footer and the summary written, and the
        writer process end. RecorderError (one line, with what was lost) when the file failed; the file is
        closed in every case. One bound for the whole close: `CLOSE_TIMEOUT` s, of which the feeder and the
        writer get all but `KILL_WAIT` (then the rest counts as lost and the writer is killed); an `abandon`
        (a second Ctrl-C) leaves it `FORCE_GRACE` s from then."""
        self._release_file()  # (a close without a begin)
        end = time.monotonic() + CLOSE_TIMEOUT
        work = end - KILL_WAIT  # the feeder and the writer's own finishing end by then
        if self.forced:  # abandoned before the close began: its grace counts from now
            self._until = time.monotonic() + FORCE_GRACE
        self._no_wait.set()
        thread = self._thread
        if thread is not None:
            self._stopping.set()
            self._wake.set()
            if not self._wait(lambda: not thread.is_alive(), work):  # a writer that takes nothing: the feeder stops
                self._abandon.set()
                self._wait(lambda: not thread.is_alive(), time.monotonic() + 2 * SEND_POLL)
                if self._thread_error is None:
                    self._fail(f"the writer did not take the data within {CLOSE_TIMEOUT - KILL_WAIT:g} s", "the close")
        if self.forced and self._thread_error is None:
            self._drop_queue()
        if self._thread_error is None and self._pipe is not None and not self._torn:
            self._op(until=min(work, self._until), op="close", stats=json.dumps(self._closing_stats()))
            if not self._wait(self._closed.is_set, work) and self._thread_error is None:
                self._fail(f"the writer did not finish the file within {CLOSE_TIMEOUT - KILL_WAIT:g} s", "the close")
        self._stop_writer(end)  # torn: the pipe's end has the writer finish the file with what it got
        self._thread = None
        if self._final is not None and self._thread_error is None:
            for cid, n in self._final.items():  # the writer's own count: every message handed over
                ch = self._by_id.get(int(cid))
                if ch is not None:
                    ch.written = n
        if self._torn:  # what the feeder had taken but not handed over whole is lost
            for ch in self.channels.values():
                ch.dropped_write = max(ch.dropped_write, ch.queued - ch.written)
        if self._thread_error is not None:
            self._count_unwritten()
        stats = self.stats()
        if stats["dropped"]:
            log.warning("record %s: %d data dropped: %s", self.path, stats["dropped"], json.dumps(stats["channels"]))
        if self._thread_error is not None:
            lost = sum(ch.dropped_write for ch in self.channels.values())
            queued = sum(ch.queued for ch in self.channels.values())
            why = getattr(self._thread_error, "strerror", None) or self._thread_error
            raise RecorderError(f"writing {self.path} failed: {why}; {lost} of {queued} data not written")
        return stats

    def _closing_stats(self) -> dict[str, Any]:
        """What the closing record says: everything handed to the writer is written once it finishes."""
        stats = self.stats()
        for cid, n in self._sent.items():
            ch = self._by_id.get(cid)
            if ch is not None:
                stats["channels"][ch.topic]["written"] = n
        return stats


async def off_the_loop(fn: Callable[[], Any]) -> Any:
    """`fn()` in a thread, virtual time held meanwhile (`VirtualClockEventLoop.hold`): on the virtual clock the
    loop would otherwise jump from timer to timer while the thread works, and the system would run on, its
    cycles unrecorded (closing the file let 181 cycles of the pipeline, 9 virtual seconds, pass)."""
    loop = asyncio.get_running_loop()
    held = is_virtual(loop)
    if held:
        loop.hold()  # type: ignore[attr-defined]
    try:
        return await asyncio.to_thread(fn)
    finally:
        if held:
            loop.release()  # type: ignore[attr-defined]


class Pacer:
    """Keeps the look at runtime changes (`ls`, `conf`, `profile` of every instance) from stalling a context.

    On the real clock, `tick()` yields to the loop once the look has run `slice_s` [s] since its last yield (900
    instances' `profile` once took 2.6 s of the loop in one go: every context overran for it), and `pause(base)`
    is the wait before the next look: `base`, stretched so that the look takes at most `share` of the loop,
    wait = max(base, spent · (1 − share) / share) for a look that took `spent` [s of CLOCK_MONOTONIC]. On the
    virtual clock (no deadline to miss; replays are deterministic) it neither yields nor stretches."""

    def __init__(self, real: bool, share: float = POLL_SHARE, slice_s: float = SLICE) -> None:
        if not 0 < share <= 1 or not slice_s > 0:
            raise ValueError(f"share {share!r} must be in (0, 1], slice {slice_s!r} s above 0")
        self.real, self.share, self.slice_s = real, share, slice_s
        self.yields = 0  # how often a look let the loop run
        self.spent = 0.0  # [s] of the look since `start`
        self._t0 = self._since = 0.0

    def start(self) -> None:
        self.spent = 0.0
        self._t0 = self._since = time.monotonic()

    async def tick(self) -> None:
        if self.real and time.monotonic() - self._since >= self.slice_s:
            self.spent += time.monotonic() - self._since
            self.yields += 1
            await asyncio.sleep(0)
            self._since = time.monotonic()

    def pause(self, base: float) -> float:
        if not self.real:
            return base
        spent = self.spent + time.monotonic() - self._since
        return max(base, spent * (1 - self.share) / self.share)


class EncodeBudget:
    """The encoding on the loop is bounded: at most `share` of each `window` [s of CLOCK_MONOTONIC] is spent
    encoding (CPU time of the loop's thread, `time.thread_time`: a preemption by another process is not charged;
    0.24 µs a reading). Real clock only: under the virtual clock every datum is encoded, so replays are
    deterministic. A datum offered once the window's budget is spent is not encoded: dropped and counted per
    channel (`dropped_budget`)."""

    def __init__(self, share: float = ENCODE_SHARE, window: float = ENCODE_WINDOW) -> None:
        if not 0 < share <= 1 or not window > 0:
            raise ValueError(f"share {share!r} must be in (0, 1], window {window!r} s above 0")
        self.limit, self.window = share * window, window  # [s] of encoding per window
        self.used = 0.0  # [s] spent in the current window
        self._start = time.monotonic()

    def allows(self, now: float) -> bool:
        if now - self._start >= self.window:
            self._start, self.used = now, 0.0
        return self.used < self.limit

    def charge(self, seconds: float) -> None:
        self.used += seconds


class Recorder:
    """Record `ports` (``INSTANCE.PORT``; None: every OutPort) of the service's system into `path` (an
    in-process front end: `rtcpy run --record`). `sink_options` go to `McapSink`; `poll_interval` [s, loop
    clock] is how often runtime changes are looked for."""

    def __init__(
        self,
        service: SystemService,
        path: Path,
        ports: list[str] | None = None,
        *,
        clock: str = "real",
        poll_interval: float = 0.1,
        full_every: int = 10,
        derived: bool = False,
        close_look: float = CLOSE_LOOK,
        encode_share: float | None = ENCODE_SHARE,
        poll_share: float = POLL_SHARE,
        **sink_options: Any,
    ) -> None:
        self.service, self.path, self.clock = service, Path(path), clock
        self.ports = ports
        self.poll_interval, self.full_every = poll_interval, max(1, full_every)
        self.sink_options = sink_options
        self.derived = derived
        self.sink: McapSink | None = None
        self._lrf: dict[str, str] = {}  # owner of a scan port → its LRFInfo provider port
        self._geometry: dict[str, tuple[int, float, float]] = {}  # owner → (points, angle of data[0], step [rad])
        self._poll: asyncio.Task[None] | None = None
        self._snapshot: dict[str, Any] = {}
        self.close_look = close_look  # [s] the closing look's budget (`stop`)
        self.unlooked = 0  # instances the closing look gave their `ls` row only (its budget ran out)
        real = clock != "virtual"
        # the loop's budgets apply to real-time runs only (`EncodeBudget`, `Pacer`); None: no encoding budget
        self.budget = EncodeBudget(encode_share) if real and encode_share is not None else None
        self.pacer = Pacer(real, poll_share)
        # virtual clock: a writer that falls behind holds virtual time instead of losing data (`_hold_back`)
        self.backpressure = not real
        self._drain: asyncio.Future[bool] | None = None
        self.held = 0  # times virtual time was held for the writer to catch up

    # -- start ---------------------------------------------------------------------------------------------
    def _outports(self) -> list[str]:
        system = self.service.system
        if self.ports is None:
            return [p.full_name for c in system.components.values() for p in c.ports.values() if isinstance(p, OutPort)]
        refs = []
        for ref in self.ports:
            try:
                port = system.port(ref)
            except KeyError as e:
                raise RecorderError(str(e.args[0])) from None
            if not isinstance(port, OutPort):
                raise RecorderError(f"{ref} is not an OutPort: a recording has one channel per OutPort")
            refs.append(port.full_name)
        return refs

    async def start(self) -> None:
        """Open the file, write the header, schemas, channels and start-up metadata, subscribe to the ports."""
        refs = self._outports()
        system = self.service.system
        sink = self.sink = McapSink(self.path, **self.sink_options)
        try:
            for ref in refs:
                sink.channel(ref, system.port(ref).data_type)
            if self.derived:
                self._derive(sink)
            metadata = await self._start_metadata()
            await off_the_loop(functools.partial(sink.begin, metadata))  # it waits for the writer process
        except BaseException:
            self.sink = None
            with contextlib.suppress(RecorderError):
                await off_the_loop(sink.close)  # the file closed, whatever failed
            raise
        try:
            self._snapshot = await self._take_snapshot()
        except BaseException:  # the file is open and begun: closed (its closing record), whatever failed
            with contextlib.suppress(RecorderError):
                await self.stop()
            raise
        try:
            for ref in refs:
                ch = sink.channels[ref]
                ch.subscription = await self.service.subscribe({"port": ref}, self._offer_for(ch))
        except SystemServiceError as e:
            await self.stop()
            raise RecorderError(str(e)) from None
        for c in system.components.values():  # states and active sets as they happen; the rest at the polls
            c.change_listeners.append(self._on_change)
        self._poll = asyncio.get_running_loop().create_task(self._poll_changes(), name=f"record {self.path} changes")
        self._poll.add_done_callback(self._poll_ended)
        log.info("recording %d ports to %s", len(refs), self.path)

    def _derive(self, sink: McapSink) -> None:
        """The Foxglove channels (rtcpy.record.foxglove) of the recorded ports, by IDL type."""
        system = self.service.system
        radius = next(
            (
                float(c.config.model_dump()["body_radius"])
                for c in system.components.values()
                if "body_radius" in c.config.model_dump()
            ),
            0.25,
        )
        posed = False
        for ref, ch in sink.channels.items():
            port = system.port(ref)
            cls, owner = port.data_type, port.owner
            name = registry.by_class(cls).idl_name
            if name == "RTC::TimedLongSeq":
                lrf = next(
                    (
                        p.full_name
                        for p in owner.ports.values()
                        if isinstance(p, ServiceProvider) and p.interface is LRFInfo
                    ),
                    None,
                )
                if lrf is not None:
                    self._lrf[owner.instance_name] = lrf
                    scan = f"/foxglove/scan/{ref}"
                    geometry = functools.partial(self._geometry.get, owner.instance_name)
                    sink.derive(ch, cls, foxglove.laser_scan(scan, geometry), {scan: "foxglove.LaserScan"})
            elif name == "RTC::TimedObstacles":
                topic = f"/foxglove/obstacles/{ref}"
                sink.derive(ch, cls, foxglove.obstacles_scene(topic, ref), {topic: "foxglove.SceneUpdate"})
            elif name in ("IIS::TimedPose2D", "RTC::TimedPose2D") and not posed:
                posed = True
                sink.derive(ch, cls, foxglove.pose_transform("/tf"), {"/tf": "foxglove.FrameTransform"})
                sink.derive(
                    ch,
                    cls,
                    foxglove.footprint("/foxglove/footprint", radius),
                    {"/foxglove/footprint": "foxglove.SceneUpdate"},
                )
            elif name == "IIS::TimedState":
                sink.derive(ch, cls, foxglove.state_log("/foxglove/log", ref), {"/foxglove/log": "foxglove.Log"})

    async def _ask_geometry(self) -> None:
        """The scan geometry of each LRF, through the service (`call`), at every full poll: the sensor's set
        may change at runtime (mode0 → mode1); a sensor that is not ready (no PP yet) is asked again later."""
        for owner, port in self._lrf.items():
            try:
                total = await self.service.handle("call", {"port": port, "method": "getTotalScanPoints"})
                offset = await self.service.handle("call", {"port": port, "method": "getOffsetFOV"})
                step = await self.service.handle("call", {"port": port, "method": "getResolution"})
            except SystemServiceError:
                continue
            numbers = all(isinstance(v, int | float) and math.isfinite(v) for v in (total, offset, step))
            if numbers and 0 < step < 1 and isinstance(total, int):
                # the service gives the angle of data[0] from the robot's right (urg_to_obstacles: `first`); a
                # LaserScan counts from the front (x), counterclockwise as the steps go
                self._geometry[owner] = (total, float(offset) - math.pi / 2, float(step))

    async def _start_metadata(self) -> dict[str, dict[str, str]]:
        system = self.service.system
        worlds = [
            str(c.config.model_dump()["world"]) for c in system.components.values() if "world" in c.config.model_dump()
        ]
        configuration = {}
        for item in await self.service.handle("ls", {}):
            conf = await self.service.handle("conf", {"instance": item["instance"]})
            configuration[item["instance"]] = {"active_set": conf["active_set"], "values": conf["values"]}
        source = await self.service.handle("source", {})
        return start_metadata(
            system=system.name,
            file=source["file"] or "",
            text=source["text"],
            text_error=source["error"],
            clock=self.clock,
            worlds=worlds,
            configuration=configuration,
            log_time="ns of the system's loop clock",
        )

    # -- on the loop ---------------------------------------------------------------------------------------
    def _now_ns(self) -> int:
        return max(0, round(asyncio.get_running_loop().time() * 1e9))

    def _offer_for(self, ch: ChannelStats) -> Callable[[Datum], bool]:
        loop = asyncio.get_running_loop()
        sink = self.sink
        assert sink is not None

        budget = self.budget

        def offer(datum: Datum) -> bool:
            log_ns = max(0, round(loop.time() * 1e9))
            if budget is not None:
                t0 = time.thread_time()
                if not budget.allows(time.monotonic()):
                    if not ch.dropped_budget:
                        log.warning(
                            "record %s: the loop's encoding budget is spent; data are dropped (counted)", ch.topic
                        )
                    ch.dropped_budget += 1
                    return True  # taken (and counted here): the loop, not the consumer, is short
            try:
                data = schema.encode(datum.value)
                if budget is not None:
                    budget.charge(time.thread_time() - t0)
            except (ValueError, TypeError) as e:
                if not ch.dropped_encode:
                    log.warning("record %s: a datum cannot be encoded (%s); such data are dropped", ch.topic, e)
                ch.dropped_encode += 1
                return True  # taken (and counted here), not a slow consumer
            taken = sink.put(ch, log_ns, schema.publish_time_ns(datum.value, log_ns), data)
            if self.backpressure and self._drain is None and sink.above_high_water():
                self._hold_back(sink)
            return taken

        return offer

    def _hold_back(self, sink: McapSink) -> None:
        """Virtual clock, the queue past its high-water mark: virtual time is held (at once, in the offer)
        while a thread waits for the feeder to take it below the low-water mark (`McapSink.wait_drained`).
        What is due at this instant still runs, the next cycles wait: the run goes at the writer's pace and
        loses nothing (a replay is then the same as its run). A writer that takes nothing for
        `BACKPRESSURE_TIMEOUT` s lets time go on (the queue then drops, counted, and it is said)."""
        loop = asyncio.get_running_loop()
        loop.hold()  # type: ignore[attr-defined]
        self.held += 1
        drain = self._drain = asyncio.ensure_future(asyncio.to_thread(sink.wait_drained))

        def released(f: asyncio.Future[bool]) -> None:
            loop.release()  # type: ignore[attr-defined]  # always: a done callback runs even when cancelled
            self._drain = None
            if not f.cancelled() and f.exception() is None and not f.result():
                log.warning(
                    "record %s: the writer took nothing for %g s; virtual time goes on and data may be dropped",
                    self.path,
                    BACKPRESSURE_TIMEOUT,
                )

        drain.add_done_callback(released)

    def _poll_ended(self, task: asyncio.Task[None]) -> None:
        """A failed look for changes is said at once (the data go on being recorded; the changes do not)."""
        if not task.cancelled() and task.exception() is not None:
            e = task.exception()
            log.error("record %s: runtime changes are no longer recorded: %s: %s", self.path, type(e).__name__, e)

    async def _take_snapshot(
        self, full: bool = True, connectors: bool = True, budget: float | None = None
    ) -> dict[str, Any]:
        """{instance: {state, active_set[, config][, connectors]}} (`changes.snapshot_entry`): `ls` alone is cheap
        (every poll, ~0.07 ms for the avoid system); the values come from `conf` (~0.12 ms an instance, every
        `full_every` polls), the connectors from `profile` (~0.6 ms an instance: it describes every port; every
        `CONNECTORS_EVERY` full polls). `bench/record.py` measures what the poll costs. With `budget` [s of
        CLOCK_MONOTONIC], the instances reached after it has run out get their `ls` row only (state and active
        set; counted in `self.unlooked`): the closing look of 900 instances on a saturated loop took minutes."""
        snap: dict[str, Any] = {}
        end = time.monotonic() + budget if budget is not None else None
        for row in await self.service.handle("ls", {}):
            name = row["instance"]
            await self.pacer.tick()
            if end is not None and time.monotonic() >= end:
                self.unlooked += 1
                snap[name] = snapshot_entry(row)
                continue
            values = (await self.service.handle("conf", {"instance": name})).get("values") if full else None
            prof = await self._profile(name) if full and connectors else None
            snap[name] = snapshot_entry(row, values, prof)
        return snap

    async def _profile(self, name: str) -> dict[str, Any]:
        """The instance's profile from the service's operation itself, without `handle`'s JSON conversion: a
        profile names every instance of its context, so converting 900 of them (810,000 names) took seconds
        of the loop; only its connectors are read (`changes.connectors_of`, plain strings)."""
        try:
            return await self.service.profile(InstanceRequest(instance=name))
        except ValidationError as e:
            raise SystemServiceError(f"profile {name!r}: {e.errors()[0]['msg']}") from None

    async def _poll_changes(self) -> None:
        wait = self.poll_interval
        for n in itertools.count(1):
            await asyncio.sleep(wait)
            full = n % self.full_every == 0
            self.pacer.start()
            try:
                snap = await self._take_snapshot(full, n % (self.full_every * CONNECTORS_EVERY) == 0)
                if full or n <= 3:
                    await self._ask_geometry()
            except SystemServiceError:
                return  # the system stops
            self._record_changes(snap)
            wait = self.pacer.pause(self.poll_interval)  # the look's share of the loop stays below `poll_share`

    def _on_change(self, c: Any) -> None:
        """A component's lifecycle state or active set was just set (`DataFlowComponent.change_listeners`): in
        the file at once, with its time, so a state shorter than a poll (ERROR then reset) is not lost."""
        self._record_changes({c.instance_name: {"state": c.lifecycle_state.value, "active_set": c.active_set}})

    def _unlisten(self) -> None:
        for c in self.service.system.components.values():
            with contextlib.suppress(ValueError):
                c.change_listeners.remove(self._on_change)

    def _record_changes(self, snap: dict[str, Any]) -> None:
        """Each value of `snap` that differs from the last one seen goes to ``/rtcpy/changes``."""
        for change in changes_between(self._snapshot, snap):
            if self.sink is not None:
                self.sink.change(self._now_ns(), change)

    async def stop(self, force: asyncio.Event | None = None) -> dict[str, Any]:
        """Unsubscribe, let the thread write what is queued, write the closing metadata, footer and summary.

        The closing look (the changes since the last poll: the last state changes) is bounded by `close_look`
        [s]: instances beyond it get their lifecycle state and active set only (`ls`), counted as ``unlooked``
        in the closing record. `force` set (a second Ctrl-C, before or while closing): no closing look, and what
        is still queued is abandoned (counted as ``dropped_write``), the file finished with what was written."""
        self._unlisten()
        if self._poll is not None:
            self._poll.cancel()
            await asyncio.wait([self._poll])  # its failure, if any, was logged by _poll_ended
            self._poll = None
            if force is None or not force.is_set():
                with contextlib.suppress(SystemServiceError):
                    self._record_changes(await self._take_snapshot(budget=self.close_look))
        sink, self.sink = self.sink, None
        if sink is None:
            return {}
        if self._drain is not None:  # the writer's pace no longer matters: the close is what waits now
            sink.stop_waiting()
            await asyncio.wait([self._drain])
        for ch in sink.channels.values():
            if ch.subscription is not None:
                ch.subscription.close()
        sink.closing_info = {"unlooked": self.unlooked, "held": self.held}
        watcher = None
        if force is not None:
            watcher = asyncio.ensure_future(force.wait())
            watcher.add_done_callback(lambda w: None if w.cancelled() else sink.abandon())
        try:
            return await off_the_loop(sink.close)  # no cycle runs meanwhile: the recording ends with the run
        finally:
            if watcher is not None:
                watcher.cancel()
