"""The recorder: OutPorts of a running system → one MCAP file, through the system service.

    loop (off every cycle)                         writer thread
    port's tap ─▶ offer(datum): encode CDR ─▶ queue (bounded: items and bytes) ─▶ mcap.Writer ─▶ file

`offer` runs in the service's pump task, never in a writer's cycle; it encodes one datum (linear in its size)
and puts it in the queue without waiting. When the disk cannot keep up the queue fills and a datum is dropped,
counted per channel (`stats()`, the closing metadata record ``rtcpy.recording`` and a warning). The writer
thread flushes a finished chunk at least every `flush_interval` seconds, so a recorder killed with SIGKILL
leaves a file that MCAP readers read up to the last chunk written (the footer and summary are missing).

Channels: one per recorded OutPort, topic ``INSTANCE.PORT``, message encoding ``cdr``, schema ``omgidl``
(`rtcpy.record.schema`); log time = the loop's clock (the virtual clock under ``--clock virtual``) in ns,
publish time = the datum's ``tm`` in ns. A channel ``/rtcpy/changes`` (``json``) gets every runtime change
as it is seen: lifecycle states and active configuration sets (polled through the service's `ls` every
`poll_interval` = 0.1 s of the loop's clock), configuration values (its `conf`, every `full_every` = 10 polls)
and connectors (its `profile`, every `CONNECTORS_EVERY` = 5 full polls: a `profile` of every instance of the
avoid system costs ~4 ms, 0.4 % of a core once a second).
Metadata records: ``rtcpy`` (version, system, file, clock, world), ``system_file`` (its text),
``configuration`` (each instance's active set and values at the start), ``rtcpy.recording`` at the end. The
start-up records, the snapshot and the changes are made by `rtcpy.record.changes`, as `rtcpy record`'s are.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import itertools
import json
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from rtcpy_idl import LRFInfo, registry

from .._core.clock import is_virtual
from .._jsonable import jsonable
from .._ports.ports import OutPort
from .._ports.services import ServiceProvider
from .._system.service import Datum, Subscription, SystemService, SystemServiceError
from . import foxglove, schema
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
    queued: int = 0  # data handed to the writer thread
    written: int = 0  # data in a chunk the file took (flushed to the kernel)
    dropped_queue: int = 0  # the queue was full: the disk could not keep up
    dropped_encode: int = 0  # the datum could not be encoded (named once in the log)
    dropped_write: int = 0  # queued but never in the file: writing failed (queued = written + dropped_write)
    failed: str | None = None  # the channel got no stream, or its stream broke: why (`rtcpy record` exits 1)
    subscription: Subscription | None = field(default=None, repr=False)

    def as_dict(self) -> dict[str, Any]:
        s = self.subscription.stats() if self.subscription is not None else {}
        return {
            "type": self.type_name,
            "queued": self.queued,
            "written": self.written,
            "dropped_queue": self.dropped_queue,
            "dropped_encode": self.dropped_encode,
            "dropped_write": self.dropped_write,
            "dropped_upstream": s.get("dropped_upstream", 0),
            "failed": self.failed,
        }


POLL = 0.2  # [s] the writer thread's look at an empty queue (fewer wake-ups: less GIL traffic)
CLOSE_TIMEOUT = 10.0  # [s] `close` waits this long for the writer thread to write what is queued
CLOSE_LOOK = 2.0  # [s] the closing look at the instances' values (`Recorder.stop`): beyond, their states only


class McapSink:
    """The file side of a recording: schemas and channels, a bounded queue, the writer thread (module
    docstring). `put` never blocks; `close` writes the footer and the summary. `poll` [s] is how long the
    thread sleeps on an empty queue (`POLL`; a test that hands over one message at a time makes it short)."""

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
        if not 0 < poll <= 1:  # (0 or less would make the writer thread spin)
            raise ValueError(f"poll {poll!r} s: must be in (0, 1]")
        self.poll = poll  # [s] the writer thread's look at an empty queue
        self.channels: dict[str, ChannelStats] = {}
        self.changes = 0
        # A deque, not a queue.Queue: append and popleft are atomic under the GIL, so the loop takes no lock
        # and never waits for the thread; the thread polls it every `poll` seconds when it is empty.
        self._queue: deque[tuple[int, int, int, bytes]] = deque()
        self.max_queue = max_queue
        self._stopping = threading.Event()
        self.bytes_in = 0  # [bytes] queued so far: only `put` (the loop) adds to it
        self.bytes_out = 0  # [bytes] taken by the writer thread: only the thread adds to it
        self._by_id: dict[int, ChannelStats] = {}
        self._pending: dict[int, int] = {}  # channel id → messages in the chunk not yet in the file
        self.changes_dropped = 0  # changes queued but never written
        self._failed = False  # the file failed: nothing more is queued (counted as dropped_write)
        self._abandon = threading.Event()  # `close` gave up waiting: the thread stops at its next message
        self.forced = False  # `abandon` was called: what was still queued at close is counted as lost
        self.closing_info: dict[str, Any] = {}  # what the recorder adds to the closing record's stats
        self._thread: threading.Thread | None = None
        self._thread_error: BaseException | None = None
        self._schemas: dict[type, int] = {}
        self._json_schemas: dict[str, int] = {}
        self._json_channels: dict[str, int] = {}
        self._derivations: dict[int, list[tuple[type, Any]]] = {}
        self.derive_errors = 0
        try:
            # "x": a recording never replaces a file (`--record systems/x.yaml` would destroy it); rosbag2 refuses too
            self._file: IO[bytes] | None = open(self.path, "xb")  # noqa: SIM115 (closed by close())
        except FileExistsError:
            raise RecorderError(f"{self.path} exists: a recording never overwrites a file (remove it first)") from None
        except OSError as e:
            raise RecorderError(f"cannot write {self.path}: {e.strerror}") from None
        self._writer: Writer | None = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        with self._failing("start"):
            self._writer.start(profile="", library="rtcpy")
            sid = self._writer.register_schema(name="rtcpy.Change", encoding="jsonschema", data=_CHANGES_SCHEMA)
            self._changes_id = self._writer.register_channel(
                topic=CHANGES_TOPIC, message_encoding="json", schema_id=sid
            )

    @contextlib.contextmanager
    def _failing(self, what: str) -> Any:
        """An OSError while starting the file (`what`) becomes one RecorderError line; the file is closed."""
        try:
            yield
        except OSError as e:
            self._writer, f, self._file = None, self._file, None
            if f is not None:
                with contextlib.suppress(OSError):
                    f.close()  # its buffer cannot be written either
            raise RecorderError(f"writing {self.path} failed at {what}: {e.strerror or e}") from None

    def channel(self, topic: str, cls: type) -> ChannelStats:
        """The channel of `topic` (an OutPort ``INST.PORT``) carrying IDL type `cls`, registered before `begin`."""
        w = self._writer
        assert w is not None and self._thread is None, "channels are registered before begin()"
        if cls not in self._schemas:
            name, text = schema.omgidl(cls)
            self._schemas[cls] = w.register_schema(name=name, encoding="omgidl", data=text.encode())
        cid = w.register_channel(topic=topic, message_encoding="cdr", schema_id=self._schemas[cls])
        ch = self.channels[topic] = self._by_id[cid] = ChannelStats(topic, schema.registry.by_class(cls).idl_name, cid)
        return ch

    def derive(self, ch: ChannelStats, cls: type, fn: Any, outputs: dict[str, str]) -> None:
        """Messages of `ch` (IDL type `cls`) also give `fn(value) -> [(topic, JSON object)]` on the JSON
        channels `outputs` ({topic: Foxglove schema name}); computed in the writer thread (rtcpy.record.foxglove)."""
        w = self._writer
        assert w is not None and self._thread is None, "derived channels are registered before begin()"
        for topic, schema_name in outputs.items():
            if topic not in self._json_channels:
                if schema_name not in self._json_schemas:
                    self._json_schemas[schema_name] = w.register_schema(
                        name=schema_name, encoding="jsonschema", data=foxglove.SCHEMAS[schema_name]
                    )
                self._json_channels[topic] = w.register_channel(
                    topic=topic, message_encoding="json", schema_id=self._json_schemas[schema_name]
                )
        self._derivations.setdefault(ch.channel_id, []).append((cls, fn))

    def begin(self, metadata: dict[str, dict[str, str]]) -> None:
        """Write the start-up metadata, put it on disk, start the writer thread."""
        w = self._writer
        assert w is not None
        with self._failing("the start-up metadata"):
            for name, data in metadata.items():
                w.add_metadata(name, data)
            w.flush()
        self._thread = threading.Thread(target=self._write_loop, name=f"record {self.path.name}", daemon=True)
        self._thread.start()

    def put(self, ch: ChannelStats | None, log_ns: int, pub_ns: int, data: bytes) -> bool:
        """Queue one message for the writer thread without waiting; False (counted) when the queue is full.
        After the file failed, every message is counted as `dropped_write` (True: taken, not a slow consumer).

        Bytes queued = `bytes_in` − `bytes_out`: each counter has one writer (this method on the loop, the
        thread), so neither update is lost; read here, `bytes_out` may lag by the messages in flight, which
        only makes the bound stricter."""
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

    def _write_loop(self) -> None:
        """Take from the queue and write, flushing a chunk at least every `flush_interval` [s]. A message
        counts as `written` once the chunk holding it is in the file (the file object's position moved and
        its buffer was flushed); if writing fails, the messages of the chunk in progress, and all that come
        after, count as `dropped_write` (`close`)."""
        w, f = self._writer, self._file
        assert w is not None and f is not None
        q = self._queue
        last_flush = time.monotonic()
        pos = f.tell()
        try:
            while not self._abandon.is_set():
                stopping = self._stopping.is_set()  # read before draining: what came before stop is written
                while q and not self._abandon.is_set():
                    cid, log_ns, pub_ns, data = q.popleft()
                    self.bytes_out += len(data)
                    self._pending[cid] = self._pending.get(cid, 0) + 1
                    w.add_message(channel_id=cid, log_time=log_ns, data=data, publish_time=pub_ns)
                    if cid in self._derivations:
                        self._write_derived(w, cid, log_ns, pub_ns, data)
                    if f.tell() != pos:  # the writer finished a chunk: in the file once the buffer is flushed
                        f.flush()
                        pos = f.tell()
                        self._confirm()
                if stopping:
                    break
                if time.monotonic() - last_flush >= self.flush_interval:
                    w.flush()  # a finished chunk on disk: what a killed recorder leaves is readable to here
                    pos = f.tell()
                    self._confirm()
                    last_flush = time.monotonic()
                self._stopping.wait(self.poll)
        except BaseException as e:  # the disk failed: counted and said at close; the system runs on
            self._thread_error = e
            self._failed = True
            log.error("record %s: writing failed: %s; the data from now on are counted as lost", self.path, e)

    def _confirm(self) -> None:
        """The messages of the chunks just written are in the file."""
        for cid, n in self._pending.items():
            ch = self._by_id.get(cid)
            if ch is not None:
                ch.written += n
        self._pending.clear()

    def _count_unwritten(self) -> None:
        """After a failure: the chunk in progress and what is left in the queue never reach the file."""
        self._failed = True
        left = dict(self._pending)
        self._pending.clear()
        while self._queue:
            cid = self._queue.popleft()[0]
            left[cid] = left.get(cid, 0) + 1
        for cid, n in left.items():
            ch = self._by_id.get(cid)
            if ch is not None:
                ch.dropped_write += n
            else:
                self.changes_dropped += n

    def _write_derived(self, w: Writer, cid: int, log_ns: int, pub_ns: int, data: bytes) -> None:
        for cls, fn in self._derivations[cid]:
            try:
                for topic, msg in fn(schema.decode(cls, data)):
                    payload = json.dumps(msg, allow_nan=False).encode()
                    w.add_message(
                        channel_id=self._json_channels[topic], log_time=log_ns, data=payload, publish_time=pub_ns
                    )
            except OSError:
                raise  # the file failed: the write loop says so
            except Exception as e:  # a derivation's fault costs its derived message, never the recording
                if not self.derive_errors:
                    log.warning("record %s: a derived message failed: %s: %s (counted)", self.path, type(e).__name__, e)
                self.derive_errors += 1

    def stats(self) -> dict[str, Any]:
        return {
            "derive_errors": self.derive_errors,
            "channels": {t: ch.as_dict() for t, ch in self.channels.items()},
            "changes": self.changes,
            "changes_dropped": self.changes_dropped,
            "dropped": sum(
                ch.dropped_queue + ch.dropped_encode + ch.dropped_write + ch.as_dict()["dropped_upstream"]
                for ch in self.channels.values()
            ),
            "failed": str(self._thread_error) if self._thread_error is not None else None,
            "failed_channels": sum(ch.failed is not None for ch in self.channels.values()),
            "forced": self.forced,
            **self.closing_info,
        }

    def abandon(self) -> None:
        """A forced stop (a second Ctrl-C), callable from any thread: the writer thread stops at its next
        message; `close` counts what is left in the queue as `dropped_write` and finishes the file with the
        rest (chunk in progress, closing record, footer, summary)."""
        self.forced = True
        self._abandon.set()
        self._stopping.set()

    def _drop_queue(self) -> None:
        """The queue's messages count as `dropped_write` (a forced stop): they were taken, never written."""
        while self._queue:
            cid, _, _, data = self._queue.popleft()
            self.bytes_out += len(data)
            ch = self._by_id.get(cid)
            if ch is not None:
                ch.dropped_write += 1
            else:
                self.changes_dropped += 1

    def close(self) -> dict[str, Any]:
        """Blocking (call it in a thread from the loop): let the thread write what is queued (waiting at most
        `CLOSE_TIMEOUT` s: then the rest counts as lost), write the closing metadata record ``rtcpy.recording``
        (the counters), the footer and the summary. RecorderError (one line, with what was lost) when the file
        failed; the file is closed in every case."""
        if self._thread is not None:
            self._stopping.set()
            self._thread.join(CLOSE_TIMEOUT)
            if self._thread.is_alive() and not self.forced:  # a disk that hangs: give up, the thread stops
                self._abandon.set()
                self._thread.join(CLOSE_TIMEOUT)
            if self._thread.is_alive() and self._thread_error is None:
                self._thread_error = TimeoutError(f"the writer thread did not finish within {CLOSE_TIMEOUT:g} s")
            self._thread = None
        if self.forced and self._thread_error is None:
            self._drop_queue()
        w, f = self._writer, self._file
        self._writer = self._file = None
        if w is not None and f is not None and self._thread_error is None:
            try:
                self._confirm_at_close(w, f)
            except OSError as e:
                self._thread_error = e
        if self._thread_error is not None:
            self._count_unwritten()
        if f is not None:
            try:
                f.close()
            except OSError as e:  # the rest of its buffer
                self._thread_error = self._thread_error or e
        stats = self.stats()
        if stats["dropped"]:
            log.warning("record %s: %d data dropped: %s", self.path, stats["dropped"], json.dumps(stats["channels"]))
        if self._thread_error is not None:
            lost = sum(ch.dropped_write for ch in self.channels.values())
            queued = sum(ch.queued for ch in self.channels.values())
            why = getattr(self._thread_error, "strerror", None) or self._thread_error
            raise RecorderError(f"writing {self.path} failed: {why}; {lost} of {queued} data not written")
        return stats

    def _confirm_at_close(self, w: Writer, f: IO[bytes]) -> None:
        """The last chunk, the closing metadata, footer and summary; the last messages count as written."""
        stats = self.stats()
        pending = dict(self._pending)
        for cid, n in pending.items():  # what the closing record says: everything queued is written
            ch = self._by_id.get(cid)
            if ch is not None:
                stats["channels"][ch.topic]["written"] += n
        w.add_metadata("rtcpy.recording", {"stats": json.dumps(stats)})
        w.finish()
        f.flush()
        self._confirm()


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
            sink.begin(await self._start_metadata())
        except BaseException:
            self.sink = None
            with contextlib.suppress(RecorderError):
                await off_the_loop(sink.close)  # the file closed, whatever failed
            raise
        self._snapshot = await self._take_snapshot()
        try:
            for ref in refs:
                ch = sink.channels[ref]
                ch.subscription = await self.service.subscribe({"port": ref}, self._offer_for(ch))
        except SystemServiceError as e:
            await self.stop()
            raise RecorderError(str(e)) from None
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

        def offer(datum: Datum) -> bool:
            log_ns = max(0, round(loop.time() * 1e9))
            try:
                data = schema.encode(datum.value)
            except (ValueError, TypeError) as e:
                if not ch.dropped_encode:
                    log.warning("record %s: a datum cannot be encoded (%s); such data are dropped", ch.topic, e)
                ch.dropped_encode += 1
                return True  # taken (and counted here), not a slow consumer
            return sink.put(ch, log_ns, schema.publish_time_ns(datum.value, log_ns), data)

        return offer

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
            if end is not None and time.monotonic() >= end:
                self.unlooked += 1
                snap[name] = snapshot_entry(row)
                continue
            values = (await self.service.handle("conf", {"instance": name})).get("values") if full else None
            prof = await self.service.handle("profile", {"instance": name}) if full and connectors else None
            snap[name] = snapshot_entry(row, values, prof)
        return snap

    async def _poll_changes(self) -> None:
        for n in itertools.count(1):
            await asyncio.sleep(self.poll_interval)
            full = n % self.full_every == 0
            try:
                snap = await self._take_snapshot(full, n % (self.full_every * CONNECTORS_EVERY) == 0)
                if full or n <= 3:
                    await self._ask_geometry()
            except SystemServiceError:
                return  # the system stops
            self._record_changes(snap)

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
        for ch in sink.channels.values():
            if ch.subscription is not None:
                ch.subscription.close()
        sink.closing_info = {"unlooked": self.unlooked}
        watcher = None
        if force is not None:
            watcher = asyncio.ensure_future(force.wait())
            watcher.add_done_callback(lambda w: None if w.cancelled() else sink.abandon())
        try:
            return await off_the_loop(sink.close)  # no cycle runs meanwhile: the recording ends with the run
        finally:
            if watcher is not None:
                watcher.cancel()
