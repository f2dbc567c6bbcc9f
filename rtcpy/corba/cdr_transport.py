"""The ``corba_cdr`` transport: one half of a connector in this process, the other in another process.

Push and pull. Per connector (openrtm-wire.md §5.3, §6):

- at an **InPort**: an ``InPortCdr`` servant, published in the handshake as ``dataport.corba_cdr.inport_ior`` /
  ``inport_ref``. Its ``put`` (an ORB thread) decodes the raw CDR body off the loop, appends the value, with
  the arrival number its put takes (fan-in reads stay in arrival order), to the servant's backlog and answers
  PORT_OK. As OpenRTM's InPortCorbaCdrProvider writes the connector's buffer in ``put``, the datum then waits
  in the backlog for the reader: the loop is not woken; the reader takes the backlog in at its look
  (``is_new``, ``read``, ``read_newest``, a count of buffered data: `_LazyBuffer`). The put wakes the loop
  (``call_soon_threadsafe``, once per batch: a drain pending is not asked again) only when something waits
  for the arrival: an awaited ``next()``, an observer, a listener of the port (fired on the loop on arrival,
  once per datum, as OpenRTM fires its listeners in ``put``); or when the buffer is full with what the
  backlog holds (its full policy, listeners and counters act at once), or the backlog is half its bound.
  The backlog is bounded (`RECEIVE_BACKLOG` data and `RECEIVE_BACKLOG_BYTES`), the buffer behind it by its
  length and `RECEIVE_BUFFER_BYTES` of bodies. A put follows the connector's
  ``dataport.buffer.write.full_policy`` as an OpenRTM InPort's buffer (openrtm-wire.md §6.4): ``overwrite``
  (the default) answers PORT_OK, the oldest dropped (from the buffer at the drain: `overwritten`; from a full
  backlog, the loop stalled: `backlog_overwritten`); ``do_nothing`` answers BUFFER_FULL when the buffer with
  what is on its way to it is full (`dropped`); ``block`` waits on its ORB thread up to ``write.timeout`` for
  a read to make room, then BUFFER_TIMEOUT (`timeouts`), at most `RECEIVE_WAITING` puts and
  `RECEIVE_WAITING_BYTES` waiting per connector (beyond, BUFFER_TIMEOUT at once). So one remote connector
  holds at most RECEIVE_BACKLOG_BYTES + RECEIVE_BUFFER_BYTES + RECEIVE_WAITING_BYTES of bodies (64 MiB). The
  counts are folded into the connector's stats on the loop at the next drain (a refusal asks for one).
  What the backlog holds when the connector closes is counted ``closed_lost``, and later puts answer
  PORT_ERROR. A body that does not decode (or one beyond `RECEIVE_BACKLOG_BYTES`) answers PORT_ERROR,
  never raises, and is counted in the connector's stats (`refused`; decode errors also in `decode_errors`);
  so is a datum with an `RTC::Time` whose nsec is not below 1e9 (`time_fault`: OpenRTM takes it as it comes,
  rtcpy refuses it as a bad datum); the log says the first of each reason with its detail, then at most one
  summary per `REFUSAL_SUMMARY_S` (a writer putting garbage as fast as it can must not flood the log).
  A put once the event loop has closed answers PORT_ERROR too;
- at an **OutPort**: a publisher (flush/new/periodic and every push policy, as in process) whose ``send``
  encodes on the loop (microseconds; the value may change after the cycle) and queues the bytes for a sender
  thread that calls ``put`` on the narrowed ``InPortCdr`` with omniORB's call timeout: the loop never waits
  for the network. The queue is bounded (`SEND_QUEUE`); a datum that finds it full is dropped and counted.
  (omniORB's AMI, ``sendc_put`` from the loop, was measured as the alternative and not taken: its own
  worker thread makes the call, so it is the same hand-off, slower on the loop and one thread per
  outstanding call to a peer that stalls: bench/corba.py.)
  Any exception from ``put`` is CONNECTION_LOST, as in OpenRTM: the connector is closed (on the loop) and
  counted in `CdrTransport.lost`; the component keeps running. A put the far end answers with another status
  (BUFFER_FULL, PORT_ERROR, ...) loses that datum: counted in the connector's `send_failed`, logged as refused
  puts are at an InPort (`RefusalLog`).

Each connector half's parts (its servant, the far end's narrowed object) are kept per (port, connector id),
`key`: two connections with one id on two ports never share one, and a servant is deactivated when its
connector closes (`CdrTransport.release`).

Byte order: the first token of ``dataport.serializer.cdr.endian`` (``little,big`` → little). Strings: the
connector's ``dataport.serializer.cdr.codeset`` (ISO-8859-1 by default, as omniORB and OpenRTM-aist-Python;
UTF-8 on request; any other name refuses the connection, the known ones named); a string that does not
decode is a decode error, not a crash.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import cdr
from .._ports.buffer import Buffer, next_arrival
from .._ports.connector import Connector, InHalf, OutHalf
from .._ports.listeners import Listener, Listeners
from .._ports.ports import InPort, OutPort
from .._ports.profile import BufferPolicy
from .._ports.publisher import Publisher, make_publisher
from .._ports.transports import Transport, register_transport
from . import stubs
from ._omniorb import omniorb

log = logging.getLogger("rtcpy.corba.cdr")

SEND_QUEUE = 1024  # data waiting for the sender thread of one connector, at most
RECEIVE_BACKLOG = 1024  # data decoded by ORB threads and not yet in the connector's buffer, at most
RECEIVE_BACKLOG_BYTES = 16 << 20  # [B] of CDR bodies in that backlog, at most (16 MiB)
RECEIVE_BUFFER_BYTES = 32 << 20  # [B] of CDR bodies one remote connector's buffer (+ in flight to it) holds (32 MiB)
RECEIVE_WAITING = 16  # puts of one connector waiting on their ORB threads for room (full_policy block), at most
RECEIVE_WAITING_BYTES = 16 << 20  # [B] of CDR bodies those waiting puts hold, at most (16 MiB)
CODESET_KEY = cdr.CODE_SET_KEY
REFUSAL_SUMMARY_S = 10.0  # [s] between two log lines summing up the refused puts of one connector, at least


@dataclass
class CdrTransport:
    """The process's counters of CORBA connectors, and what the build of each needs from the handshake."""

    loop: asyncio.AbstractEventLoop | None = None
    lost: int = 0  # connectors closed on CONNECTION_LOST
    decode_errors: int = 0
    pull_failures: int = 0
    # keyed by (this process's port, connector id): two connections of one id on two ports never share a part
    pending_consumers: dict[tuple[str, str], Any] = field(default_factory=dict)  # → narrowed far InPortCdr
    servants: dict[tuple[str, str], Any] = field(default_factory=dict)  # → InPortCdr/OutPortCdr servant here

    def count(self, name: str) -> int:
        """Add one to the counter `name` (`lost`, `decode_errors`, `pull_failures`) from any thread; the new
        value. (A bare ``+=`` from several ORB / sender threads may lose counts.)"""
        with _COUNT_LOCK:
            n = getattr(self, name) + 1
            setattr(self, name, n)
        return n

    def release(self, key: tuple[str, str]) -> None:
        """Forget the parts of one connector half (`key`: port, connector id); its servant is deactivated
        (``servant.release``, set by the front end when it activated it), so a put to it finds no object
        instead of a servant that stays active for ever. Idempotent; never touches another key's parts."""
        self.pending_consumers.pop(key, None)
        servant = self.servants.pop(key, None)
        release = getattr(servant, "release", None)
        if release is not None:
            try:
                release()
            except Exception as e:  # the ORB shut down meanwhile: nothing is served any more
                log.debug("releasing the servant of %s: %s", key, e)


def key(port: str, connector_id: str) -> tuple[str, str]:
    """The key of one connector half's parts: the port of this process (``INSTANCE.PORT``) and the id."""
    return (port, connector_id)


TRANSPORT = CdrTransport()
_COUNT_LOCK = threading.Lock()  # `CdrTransport.count`

#: A measurement's probe (bench/corba.py): when set, called with a stage and the CDR body, on that thread: at
#: the sender thread's taking the body off its queue (``"taken"``), at the start of the InPortCdr servant's put
#: (``"arrived"``, before the decode) and when that put has made the datum readable (``"stored"``: in the
#: backlog, which the reader's next look takes in; before the loop is woken, if it is). "stored" is OpenRTM's
#: delivery point: its InPortCorbaCdrProvider has the datum in the connector's buffer when put returns. None
#: outside a measurement: one comparison per datum.
PROBE: Callable[[str, bytes], None] | None = None


def _probe(stage: str, body: bytes) -> None:
    """Call `PROBE`: a probe that raises is a measurement's fault, logged; it neither ends the sender thread
    (which would leave the connector up and silent) nor fails a put."""
    probe = PROBE
    if probe is None:
        return
    try:
        probe(stage, body)
    except Exception:
        log.exception("cdr_transport.PROBE raised at %r", stage)


NSEC_PER_SEC = 1_000_000_000  # an RTC::Time's nsec is below this: [0, 1e9) ns


@functools.cache
def _time_paths(cls: type) -> tuple[tuple[tuple[str, ...], tuple[str, ...]], ...]:
    """Where the `RTC::Time` values of a type lie: (attribute path, path inside a structured array's rows) per
    Time, through nested structs and sequences of flat structs (numpy structured arrays, e.g.
    ``TimedObstacles.obstacles[i].tm``). A Time inside a list of non-flat structs is not reached."""
    out: list[tuple[tuple[str, ...], tuple[str, ...]]] = []
    for name, m in cdr.fields_of(cls):
        if getattr(m, "__repo_id__", "") == "IDL:RTC/Time:1.0":
            out.append(((name,), ()))
        elif cdr.is_struct(m):
            out += [((name, *attrs), rows) for attrs, rows in _time_paths(m)]
        elif isinstance(m, cdr.Seq) and cdr.is_struct(m.element) and cdr.is_flat(m.element):
            out += [((name,), (*attrs, *rows)) for attrs, rows in _time_paths(m.element)]
    return tuple(out)


def time_fault(value: Any) -> str | None:
    """Why a decoded datum is not a datum, or None: an `RTC::Time` whose nsec is not below 1e9.

    OpenRTM takes such a time as it comes (an unsigned long is any 32-bit value), and a reader's
    ``sec + nsec * 1e-9`` is then up to 4.29 s off; no OpenRTM sender makes one (OpenRTM_aist.setTimestamp and
    coil's TimeValue keep nsec below 1e9). rtcpy refuses the datum rather than normalise it (carrying the
    excess into sec would pass a broken sender's stamps on as good ones)."""
    for attrs, rows in _time_paths(value.__class__):
        v = value
        for a in attrs:
            v = getattr(v, a)
        if rows:
            for r in (*rows, "nsec"):
                v = v[r]
            nsec = np.asarray(v)
            if nsec.size and int(nsec.max()) >= NSEC_PER_SEC:
                at = f"{'.'.join(attrs)}[{int(nsec.argmax())}].{'.'.join(rows)}"
                return f"{at}.nsec = {int(nsec.max())} ns, not below 1e9"
        elif v.nsec >= NSEC_PER_SEC:
            return f"{'.'.join(attrs)}.nsec = {v.nsec} ns, not below 1e9"
    return None


codeset_named = cdr.code_set_named  # (the one check, in rtcpy.cdr: connector profiles use it too)


def codeset_of(connector: Connector) -> cdr.CodeSet:
    """The connector's code set (ISO-8859-1 unless it says otherwise); ValueError for an unknown one."""
    return codeset_named(connector.profile.extra.get(CODESET_KEY, "ISO-8859-1"))


def _build(connector: Connector, outport: OutPort[Any] | None, inport: InPort[Any] | None) -> None:
    codeset_of(connector)  # an unknown code set is refused before anything is made
    if outport is not None and inport is None:
        _build_out(connector, outport)
    elif inport is not None and outport is None:
        _build_in(connector, inport)
    else:
        raise ValueError("corba_cdr joins a port of this process to a port of another one")


def _build_out(connector: Connector, outport: OutPort[Any]) -> None:
    if connector.profile.dataflow_type == "pull":
        _build_out_pull(connector, outport)
        return
    consumer = TRANSPORT.pending_consumers.pop(key(outport.full_name, connector.id), None)
    if consumer is None:
        raise ValueError(f"connector {connector.id}: no InPortCdr of the far end (dataport.corba_cdr.inport_ior)")
    sender = _Sender(connector, consumer, connector.profile.endian == "little", codeset_of(connector))
    publisher = make_publisher(connector.profile, connector.stats, sender.send)
    connector.out_half = OutHalf(connector, publisher)
    connector.on_close(lambda _: sender.stop())


def _build_out_pull(connector: Connector, outport: OutPort[Any]) -> None:
    """Pull at an OutPort: the writes are encoded on the loop into the OutPortCdr servant's queue (the
    OutPort side's buffer length, oldest dropped), from which the far end's ``get`` takes them."""
    k = key(outport.full_name, connector.id)
    servant = TRANSPORT.servants.get(k)
    if servant is None:
        raise ValueError(f"connector {connector.id}: no OutPortCdr servant was made for it")
    endian: cdr.Endian = connector.profile.endian
    codeset = codeset_of(connector)
    servant.queue = deque(maxlen=connector.profile.outport.length)

    def send(value: Any) -> bool:
        if len(servant.queue) == servant.queue.maxlen:
            connector.stats.overwritten += 1
        servant.queue.append(cdr.encode(value, endian, codeset=codeset))
        return True

    connector.out_half = OutHalf(connector, Publisher(connector.profile, connector.stats, send))
    connector.on_close(lambda _: TRANSPORT.release(k))


def _build_in(connector: Connector, inport: InPort[Any]) -> None:
    if connector.profile.dataflow_type == "pull":
        _build_in_pull(connector, inport)
        return
    k = key(inport.full_name, connector.id)
    servant = TRANSPORT.servants.get(k)
    if servant is None:
        raise ValueError(f"connector {connector.id}: no InPortCdr servant was made for it")
    buffer = _LazyBuffer(
        connector.profile.inport, connector.stats, connector.fire, inport._received, (Listeners(), inport.listeners)
    )
    buffer.servant = servant
    connector.in_half = InHalf(connector, buffer)
    servant.attach(connector, inport, buffer)
    connector.on_close(lambda _: TRANSPORT.release(k))


def _build_in_pull(connector: Connector, inport: InPort[Any]) -> None:
    """Pull at an InPort: a thread asks the far OutPortCdr ``get`` at ``dataport.publisher.push_rate`` [Hz]
    (rtcpy's read never waits for the network, so the pull is done ahead of it) and hands what it gets to
    the buffer on the loop. BUFFER_EMPTY, and OpenRTM-aist-Python's BAD_PARAM for "nothing new", are no data.
    A body that does not decode (or has a bad time) is refused as a pushed one is: counted in the connector's
    `refused` and logged through its `RefusalLog`. Any other exception of ``get`` is CONNECTION_LOST, as
    OpenRTM's OutPortCorbaCdrConsumer answers it: the connector is closed on the loop, counted in
    `CdrTransport.lost` and logged once (the far end died: a pull that failed for ever was invisible)."""
    consumer = TRANSPORT.pending_consumers.pop(key(inport.full_name, connector.id), None)
    if consumer is None:
        raise ValueError(f"connector {connector.id}: no OutPortCdr of the far end (dataport.corba_cdr.outport_ior)")
    buffer = Buffer(
        connector.profile.inport, connector.stats, connector.fire, inport._received, (Listeners(), inport.listeners)
    )
    connector.in_half = InHalf(connector, buffer)
    puller = _Puller(connector, inport, consumer, buffer, asyncio.get_running_loop())
    threading.Thread(target=puller.run, name=f"corba get {connector.id[:8]}", daemon=True).start()
    connector.on_close(lambda _: puller.stop.set())


class _Puller:
    """The pull thread of one InPort-side connector (`_build_in_pull`)."""

    def __init__(
        self, connector: Connector, inport: InPort[Any], consumer: Any, buffer: Buffer, loop: asyncio.AbstractEventLoop
    ) -> None:
        self.connector, self.inport, self.consumer, self.buffer, self.loop = connector, inport, consumer, buffer, loop
        self.stop = threading.Event()
        self.period = 1.0 / connector.profile.push_rate  # [s]
        self.codeset = codeset_of(connector)
        self.refusals = RefusalLog(connector.name)

    def run(self) -> None:
        CORBA = omniorb().CORBA
        OK = stubs.openrtm().OpenRTM.PORT_OK
        while not self.stop.wait(self.period):
            try:
                status, data = self.consumer.get()
            except CORBA.BAD_PARAM:
                continue  # OpenRTM-aist-Python 2.1.0's answer when it has nothing new
            except CORBA.Exception as e:
                self._lost(e)
                return
            if status != OK:
                continue
            value = self._decoded(bytes(data))
            if value is None:
                continue
            try:
                self.loop.call_soon_threadsafe(self.buffer.put, value)
            except RuntimeError:
                return

    def _decoded(self, data: bytes) -> Any:
        """The datum of one body got, or None when refused (counted in the connector's `refused`, logged)."""
        inport, c = self.inport, self.connector
        try:
            value = cdr.decode(inport.data_type, data, c.profile.endian, codeset=self.codeset)
        except (cdr.CdrError, ValueError, UnicodeDecodeError) as e:
            TRANSPORT.count("decode_errors")
            self._refuse("does not decode", f"of {len(data)} bytes as {inport.type_name}: {e}")
            return None
        if (fault := time_fault(value)) is not None:
            self._refuse("has a bad time", f"of a {inport.type_name}: {fault}")
            return None
        return value

    def _refuse(self, reason: str, detail: str) -> None:
        # one int stored (as a push's refusal), which the loop only reads
        self.connector.stats.refused = self.refusals.note(reason, f"{detail} (a body got by pull)")

    def _lost(self, e: BaseException) -> None:
        TRANSPORT.count("pull_failures")
        lost = TRANSPORT.count("lost")
        log.warning(
            "%s: CONNECTION_LOST (the far OutPortCdr's get raised %s): the connector is dropped; "
            "%d corba_cdr connectors of this process lost so far", self.connector.name, type(e).__name__, lost,
        )  # fmt: skip
        with contextlib.suppress(RuntimeError):  # the loop closed: the connector ends with it
            self.loop.call_soon_threadsafe(self.connector.close, "connection lost")


class _LazyBuffer(Buffer):
    """The buffer of a push corba_cdr InPort half: a `Buffer` that first takes in what ORB threads have put
    into its servant's backlog (on the loop, at the reader's look: ``is_new``, ``read``, ``read_newest``,
    a connector's count of buffered data). The ORB thread wakes the loop only when something waits for the
    datum on arrival (module docstring); otherwise the datum waits in the backlog until the reader looks,
    as an OpenRTM InPort's datum waits in its buffer. A closed buffer counts what the backlog still held
    as `closed_lost`.

    Bounded in bytes as well as in data: `held` [B] sums the CDR body sizes of what it holds, at most
    `RECEIVE_BUFFER_BYTES` (with what is on its way); beyond, the connector's full policy applies as for a
    full buffer (`store`). A read wakes the puts waiting for room (block)."""

    __slots__ = ("_sizes", "held", "servant")

    servant: Any  # the InPortCdr servant whose backlog feeds this buffer (set right after construction)

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self._sizes: deque[int] = deque()  # [B] the body size of each of `_items`, in step with it
        self.held = 0  # [B] sum(_sizes)

    def store(self, value: Any, size: int, arrival: int) -> None:
        """On the loop (a drain): one datum of a `size`-byte body, which its put numbered `arrival`, into the
        buffer by the full policy. Full means `length` data or `RECEIVE_BUFFER_BYTES` [B] (one datum alone
        always fits). overwrite drops the oldest until it fits (`overwritten`); do_nothing drops this one
        (`dropped`); under block the put waited for room on its ORB thread, so a full buffer here is a race
        lost to it, counted `timeouts` as its wait would have been (nothing waits on the loop: `_blocked`
        stays empty, every waiting byte is bounded by the servant's `RECEIVE_WAITING_BYTES`)."""
        if self.closed:
            self.stats.closed_lost += 1
            return
        items, sizes = self._items, self._sizes
        while items and (len(items) >= self._length or self.held + size > RECEIVE_BUFFER_BYTES):
            self._fire(Listener.ON_BUFFER_FULL, value)
            policy = self._policy.full_policy
            if policy != "overwrite":
                if policy == "do_nothing":
                    self.stats.dropped += 1
                else:
                    self.stats.timeouts += 1
                    self._fire(Listener.ON_BUFFER_WRITE_TIMEOUT, value)
                return
            items.popleft()
            self.held -= sizes.popleft()
            self.stats.overwritten += 1
            self._fire(Listener.ON_BUFFER_OVERWRITE, value)
        # a put's number keeps the buffer in order (the backlog is taken in oldest first)
        items.append((arrival if not items or items[-1][0] < arrival else next_arrival(), value))
        sizes.append(size)
        self.held += size
        self.stats.delivered += 1
        if self._listeners[0].active or self._listeners[1].active:
            self._fire(Listener.ON_BUFFER_WRITE, value)
            self._fire(Listener.ON_RECEIVED, value)
        self.received(value)

    def pop(self) -> Any:
        self.held -= self._sizes.popleft()
        value = super().pop()
        self.servant.room_made()
        return value

    def pop_superseded(self) -> Any:
        self.held -= self._sizes.popleft()
        value = super().pop_superseded()
        self.servant.room_made()
        return value

    def _take_in(self) -> None:
        """A look takes the backlog in, unless it comes from inside a drain (a listener or an observer of the
        port, fired as the drain puts its batch): a second drain would store data newer than the rest of the
        batch ahead of it. Such a look sees what the batch has put so far, as an OpenRTM listener fired in
        put sees its buffer; what arrived meanwhile is taken in by the drain the put asked for, or the next
        look."""
        servant = self.servant
        if servant.backlog and not servant.draining:  # read without the lock: a racing put is taken next time
            servant.drain(scheduled=False)

    def __len__(self) -> int:
        self._take_in()
        return len(self._items)

    def peek(self) -> int | None:
        self._take_in()
        return super().peek()

    def newest(self) -> int | None:
        self._take_in()
        return super().newest()

    def close(self) -> None:
        if not self.closed:
            self.servant.close_backlog(self.stats)
        super().close()
        self._sizes.clear()
        self.held = 0


def make_outport_servant() -> Any:
    """An OutPortCdr servant (pull): ``get`` gives the oldest queued body, or (BUFFER_EMPTY, b"")."""
    base = stubs.openrtm().OpenRTM__POA.OutPortCdr

    class OutPortCdr(base):  # type: ignore[misc, valid-type]
        def __init__(self) -> None:
            self.queue: deque[bytes] = deque(maxlen=1)

        def get(self) -> Any:
            P = stubs.openrtm().OpenRTM
            try:
                return P.PORT_OK, self.queue.popleft()
            except IndexError:
                return P.BUFFER_EMPTY, b""

    return OutPortCdr()


class _Sender:
    """The sender thread of one OutPort-side connector (module docstring)."""

    def __init__(self, connector: Connector, consumer: Any, little: bool, codeset: cdr.CodeSet) -> None:
        self.connector = connector
        self.consumer = consumer
        self.endian: cdr.Endian = "little" if little else "big"
        self.codeset = codeset
        self.queue: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()  # C-level wake-up: cheaper than Queue
        self.loop = asyncio.get_running_loop()
        self.sent = 0
        self.refused = 0  # BUFFER_FULL, BUFFER_TIMEOUT, PORT_ERROR, UNKNOWN_ERROR from the far end
        self.refusals = RefusalLog(connector.name)
        self._lock = threading.Lock()
        self._unfolded = 0  # refused puts not yet in the connector's send_failed (folded in on the loop)
        self.thread = threading.Thread(target=self._run, name=f"corba put {connector.id[:8]}", daemon=True)
        self.thread.start()

    def send(self, value: Any) -> bool:
        try:
            body = cdr.encode(value, self.endian, codeset=self.codeset)
        except (cdr.CdrError, ValueError, TypeError) as e:
            log.warning("%s: cannot encode %r: %s", self.connector.name, type(value).__name__, e)
            return True  # not retried: it will never encode
        if self.queue.qsize() >= SEND_QUEUE:
            self.connector.stats.send_failed += 1  # the sender thread is that far behind
        else:
            self.queue.put_nowait(body)
        return True

    def stop(self) -> None:
        self.queue.put_nowait(None)

    def _run(self) -> None:
        CORBA = omniorb().CORBA
        OK = stubs.openrtm().OpenRTM.PORT_OK
        while True:
            body = self.queue.get()
            if body is None or self.connector.closed:
                return
            if PROBE is not None:
                _probe("taken", body)
            try:
                status = self.consumer.put(body)
            except CORBA.Exception as e:
                log.warning("%s: CONNECTION_LOST (%s): the connector is dropped", self.connector.name, type(e).__name__)
                log.warning("%d corba_cdr connectors of this process lost so far", TRANSPORT.count("lost"))
                self.loop.call_soon_threadsafe(self.connector.close, "connection lost")
                return
            if status == OK:
                self.sent += 1
            elif not self._refused(status):
                return

    def _refused(self, status: Any) -> bool:
        """On the sender thread: one put the far end answered with another status than PORT_OK (the datum is
        lost: `send_failed` of the connector's stats, as a send the peer refused). Logged through a
        `RefusalLog` (the first of each status, then summaries); the count crosses to the loop, which alone
        writes the stats, with one wake-up per batch. False once the loop has closed."""
        self.refused += 1
        self.refusals.note(f"was answered {status}", "by the far end's InPortCdr")
        with self._lock:
            wake = self._unfolded == 0
            self._unfolded += 1
        if wake:
            try:
                self.loop.call_soon_threadsafe(self._fold)
            except RuntimeError:
                return False
        return True

    def _fold(self) -> None:
        with self._lock:
            n, self._unfolded = self._unfolded, 0
        self.connector.stats.send_failed += n


class RefusalLog:
    """The refused puts of one connector, logged without flooding. The first of each reason is logged at
    WARNING with its detail; later ones are only counted, and the first refusal at least `interval` [s] after
    the last line logs one summary of what was counted since ("N puts refused in the last T s: reason × n").
    `total` counts every refusal. Thread-safe: ORB threads call `note` concurrently."""

    def __init__(self, name: str, interval: float = REFUSAL_SUMMARY_S, clock: Any = time.monotonic) -> None:
        self.name = name
        self.interval = interval
        self.clock = clock
        self.total = 0
        self._lock = threading.Lock()
        self._seen: set[str] = set()  # reasons already logged in full (a fixed set of short strings)
        self._since: dict[str, int] = {}  # reason → refusals counted and not yet in a summary
        self._last = clock()  # when the last line was logged [s, `clock`]

    def note(self, reason: str, detail: str) -> int:
        """Count one refusal; log it, or a summary, when due. The running total."""
        with self._lock:
            self.total += 1
            now = self.clock()
            if reason not in self._seen:
                self._seen.add(reason)
                self._last = now
                line: tuple[Any, ...] | None = ("%s: a put %s: %s (refused; more are counted)", reason, detail[:300])
                # reasons complete "a put ...": "does not decode", "is too large", "has a bad time", ...
            else:
                self._since[reason] = self._since.get(reason, 0) + 1
                line = self._summary(now) if now - self._last >= self.interval else None
            total = self.total
        if line is not None:
            log.warning(line[0], self.name, *line[1:])
        return total

    def _summary(self, now: float) -> tuple[Any, ...]:
        n, span = sum(self._since.values()), now - self._last
        parts = ", ".join(f"{reason} x{k}" for reason, k in sorted(self._since.items()))
        self._since.clear()
        self._last = now
        return ("%s: %d more puts refused in the last %.0f s (%s); %d in all", n, span, parts, self.total)


def make_inport_servant() -> Any:
    """An InPortCdr servant not yet attached to a connector (made in the handshake's publish step)."""
    base = stubs.openrtm().OpenRTM__POA.InPortCdr

    class InPortCdr(base):  # type: ignore[misc, valid-type]
        def __init__(self) -> None:
            self.connector: Connector | None = None
            self.inport: InPort[Any] | None = None
            self.buffer: _LazyBuffer | None = None
            # (decoded value, body size [B], arrival number) on its way to the buffer, oldest first
            self.backlog: deque[tuple[Any, int, int]] = deque()
            self.backlog_bytes = 0  # [B] the bodies' sizes in the backlog, summed
            self.lock = threading.Condition()  # the backlog, its size and `woken` together; a drain notifies
            self.woken = False  # a drain is scheduled on the loop and has not started yet
            self.in_flight = 0  # data a drain took from the backlog and has not yet put into the buffer
            self.in_flight_bytes = 0  # [B] their bodies' sizes, summed
            self.waiting = 0  # puts waiting for room under full_policy block (each on its ORB thread)
            self.waiting_bytes = 0  # [B] their bodies' sizes, summed
            self.draining = False  # on the loop only: a drain is putting its batch (a look then takes nothing in)
            self.closed = False  # the buffer closed: a put is refused rather than left in the backlog
            # counted here, into the stats at a drain
            self.fates = {"backlog_overwritten": 0, "dropped": 0, "timeouts": 0}
            self.refusals: RefusalLog | None = None  # made at attach, named after the connector
            self.codeset: cdr.CodeSet = "ISO-8859-1"  # the connector's, taken at attach

        def attach(self, connector: Connector, inport: InPort[Any], buffer: _LazyBuffer) -> None:
            self.connector, self.inport, self.buffer = connector, inport, buffer
            self.codeset = codeset_of(connector)
            self.refusals = RefusalLog(connector.name)

        def drain(self, scheduled: bool = True) -> None:
            """On the loop: everything the ORB threads have put so far, in order, into the buffer, each with
            the arrival number its put took (fan-in reads stay in arrival order however late the drain).
            `scheduled`: run by the wake-up an ORB thread asked for (it ends `woken`), not by a reader's look.
            `draining` is set while the batch goes in: a listener or observer looking at the port (`_take_in`)
            then starts no second drain, and `in_flight` counts down one per datum stored (buffer + in flight
            + backlog stays every datum not yet read, which `_wanted` compares with the buffer's length)."""
            with self.lock:
                if scheduled:
                    self.woken = False
                taken = list(self.backlog)
                self.backlog.clear()
                self.backlog_bytes = 0
                self.in_flight = len(taken)
                self.in_flight_bytes = sum(size for _, size, _ in taken)
                fates, self.fates = self.fates, dict.fromkeys(self.fates, 0)
                self.lock.notify_all()  # puts waiting under full_policy block
            buffer, connector = self.buffer, self.connector
            self.draining = True
            try:
                if buffer is not None and connector is not None:
                    self._fold(fates, connector)
                    for value, size, arrival in taken:
                        self.in_flight -= 1  # before the put: its listeners see this datum in the buffer
                        self.in_flight_bytes -= size
                        buffer.store(value, size, arrival)
            finally:
                self.in_flight = 0
                self.in_flight_bytes = 0
                self.draining = False

        @staticmethod
        def _fold(fates: dict[str, int], connector: Connector) -> None:
            for name, n in fates.items():
                if n:
                    setattr(connector.stats, name, getattr(connector.stats, name) + n)

        def close_backlog(self, stats: Any) -> None:
            """On the loop, as the buffer closes: what the backlog holds is `closed_lost`, its fates folded
            in; later puts are refused (PORT_ERROR), so none is left in a backlog nobody drains."""
            with self.lock:
                self.closed = True
                lost = len(self.backlog)
                self.backlog.clear()
                self.backlog_bytes = 0
                fates, self.fates = self.fates, dict.fromkeys(self.fates, 0)
                self.lock.notify_all()
            for name, n in fates.items():
                setattr(stats, name, getattr(stats, name) + n)
            stats.closed_lost += lost

        def _full(self, size: int) -> bool:
            """Under the lock: the backlog cannot take a body of `size` [B] (`RECEIVE_BACKLOG`, `_BYTES`)."""
            return len(self.backlog) >= RECEIVE_BACKLOG or self.backlog_bytes + size > RECEIVE_BACKLOG_BYTES

        def _buffer_full(self, size: int, buffer: _LazyBuffer) -> bool:
            """Under the lock: the buffer, with what is on its way to it (backlog, a drain's batch), cannot take
            one more datum of `size` [B] without its full policy: its length, or `RECEIVE_BUFFER_BYTES` (a
            datum alone is always taken in: no body is beyond it, `RECEIVE_BACKLOG_BYTES` is smaller)."""
            n = len(self.backlog) + self.in_flight + len(buffer._items)
            held = self.backlog_bytes + self.in_flight_bytes + buffer.held
            return n >= buffer._length or (n > 0 and held + size > RECEIVE_BUFFER_BYTES)

        def _wanted(self, inport: InPort[Any], buffer: _LazyBuffer) -> bool:
            """Under the lock, the datum appended: whether the loop must run now rather than at the reader's
            next look. Yes when something waits for the arrival (an awaited ``next()``, an observer, a
            listener: they are told on arrival, as OpenRTM tells its listeners in put), when the buffer is
            full with what waits for it (its full policy, listeners and counters act at once, as OpenRTM's
            put does), or when the backlog is half its bound (room left for the puts while the loop comes)."""
            n = len(self.backlog)
            return bool(
                inport._waiters
                or inport._observers
                or inport.listeners.active
                or self._buffer_full(0, buffer)
                or 2 * n >= RECEIVE_BACKLOG
                or 2 * self.backlog_bytes >= RECEIVE_BACKLOG_BYTES
            )

        def _make_room(self, size: int, policy: BufferPolicy, buffer: _LazyBuffer) -> str | None:
            """Under the lock, before a datum of `size` [B] enters the backlog: room by the connector's full
            policy (openrtm-wire.md §6.4), or the PortStatus name of the refusal.

            - overwrite: PORT_OK, as OpenRTM's default. Only a full backlog (the loop stalled) drops here, its
              oldest, counted `backlog_overwritten` (never delivered); a full buffer drops its oldest at the
              drain (`_LazyBuffer.store`, counted `overwritten`).
            - do_nothing: BUFFER_FULL, counted `dropped`, when the buffer with what is on its way is full
              (as OpenRTM's put answers, it knows here under the lock), or the backlog is.
            - block: the put waits on its ORB thread, up to write_timeout [s], until a read or a drain makes
              room (each notifies), then BUFFER_TIMEOUT, counted `timeouts`, as OpenRTM's put. What waits is
              bounded: beyond `RECEIVE_WAITING` puts or `RECEIVE_WAITING_BYTES` the put answers BUFFER_TIMEOUT
              at once (counted too), so a writer that never stops costs at most that much memory and that many
              ORB threads. The connector closing wakes every wait: `_append` then answers PORT_ERROR."""
            policy_name = policy.full_policy
            if policy_name == "overwrite":
                while self.backlog and self._full(size):
                    dropped = self.backlog.popleft()[1]
                    self.backlog_bytes -= dropped
                    self.fates["backlog_overwritten"] += 1
                return None
            if not (self._full(size) or self._buffer_full(size, buffer)):
                return None
            if policy_name == "do_nothing":
                self.fates["dropped"] += 1
                return "BUFFER_FULL"
            if self.waiting >= RECEIVE_WAITING or self.waiting_bytes + size > RECEIVE_WAITING_BYTES:
                self.fates["timeouts"] += 1
                return "BUFFER_TIMEOUT"
            return self._wait_for_room(size, policy.write_timeout, buffer)

        def _wait_for_room(self, size: int, timeout: float, buffer: _LazyBuffer) -> str | None:
            """Under the lock (released while waiting): block's wait of one put, counted in `waiting`."""
            deadline = time.monotonic() + timeout
            self.waiting += 1
            self.waiting_bytes += size
            try:
                while not self.closed and (self._full(size) or self._buffer_full(size, buffer)):
                    left = deadline - time.monotonic()
                    if left <= 0:
                        self.fates["timeouts"] += 1
                        return "BUFFER_TIMEOUT"
                    self.lock.wait(left)
            finally:
                self.waiting -= 1
                self.waiting_bytes -= size
            return None

        def _fold_soon(self, loop: asyncio.AbstractEventLoop) -> bool:
            """Under the lock, a refusal counted in `fates`: a drain on the loop folds it into the stats soon
            (one wake-up per batch, as for data), so the counters show a refusal though no datum follows it.
            Whether this woke the loop."""
            if self.woken:
                return False
            try:
                loop.call_soon_threadsafe(self.drain)
            except RuntimeError:  # the loop closed: nothing reads the counters any more
                return False
            self.woken = True
            return True

        def room_made(self) -> None:
            """On the loop, after a read took a datum out of the buffer: wake the puts waiting for room (block).
            `waiting` is read without the lock: a put that starts waiting meanwhile checks for room under the
            lock first, and finds this one."""
            if self.waiting:
                with self.lock:
                    self.lock.notify_all()

        def _hand_over(
            self, value: Any, size: int, loop: asyncio.AbstractEventLoop, policy: BufferPolicy, body: bytes = b""
        ) -> str:
            """Append to the backlog, waking the loop if it is wanted now and no drain is pending; the
            PortStatus name to answer. PORT_ERROR when the loop has closed (nothing would ever drain it) or
            the buffer has: the value is taken back.

            The GIL is not let go here after a wake-up (a ``time.sleep(0)`` was, until a review measured it):
            the thread then waits for the GIL until the woken loop blocks again or the switch interval (5 ms)
            ends, so put's reply waited for the receiving loop's whole turn (a simulated 20 µs put: 564 µs
            median at 0.5 ms of loop work per turn, 5.2 ms at 3 ms), for a gain of ~0.02 ms one way when the
            loop is idle, within the run-to-run noise. `body`: the CDR body, for the probe's "stored" stage."""
            status, _ = self._append(value, size, loop, policy, body)
            return status

        def _append(
            self, value: Any, size: int, loop: asyncio.AbstractEventLoop, policy: BufferPolicy, body: bytes = b""
        ) -> tuple[str, bool]:
            """Under the lock: the PortStatus name, and whether this put woke the loop. The probe's "stored"
            stage is taken as the datum enters the backlog, before the loop is woken: the wake-up's write to
            the loop's self-pipe lets go of the GIL, and a woken loop takes it for its whole turn (a put that
            wakes the loop took 47 µs median on its thread, 17 µs without, put_timing-like 400 Hz puts)."""
            inport, buffer = self.inport, self.buffer
            assert inport is not None and buffer is not None
            with self.lock:
                if not self.closed and (refused := self._make_room(size, policy, buffer)) is not None:
                    return refused, self._fold_soon(loop)
                if loop.is_closed() or self.closed:
                    return "PORT_ERROR", False
                self.backlog.append((value, size, next_arrival()))
                self.backlog_bytes += size
                if PROBE is not None and body:
                    _probe("stored", body)
                wake = not self.woken and self._wanted(inport, buffer)
                if wake:
                    self.woken = True
                    try:
                        loop.call_soon_threadsafe(self.drain)
                    except RuntimeError:  # the loop closed meanwhile: no drain will come for this value
                        self.backlog.pop()
                        self.backlog_bytes -= size
                        self.woken = False
                        return "PORT_ERROR", False
            return "PORT_OK", wake

        def put(self, data: bytes) -> Any:
            if PROBE is not None:
                _probe("arrived", data)
            P = stubs.openrtm().OpenRTM
            c, inport, buffer, loop = self.connector, self.inport, self.buffer, TRANSPORT.loop
            if c is None or inport is None or buffer is None or c.closed or loop is None or loop.is_closed():
                return P.PORT_ERROR
            if len(data) > RECEIVE_BACKLOG_BYTES:
                self._refuse(c, "is too large", f"of {len(data)} bytes, beyond {RECEIVE_BACKLOG_BYTES}")
                return P.PORT_ERROR
            try:
                value = cdr.decode(inport.data_type, data, c.profile.endian, codeset=self.codeset)
            except (cdr.CdrError, ValueError, UnicodeDecodeError) as e:
                TRANSPORT.count("decode_errors")
                self._refuse(c, "does not decode", f"of {len(data)} bytes as {inport.type_name}: {e}")
                return P.PORT_ERROR
            if (fault := time_fault(value)) is not None:
                self._refuse(c, "has a bad time", f"of a {inport.type_name}: {fault}")
                return P.PORT_ERROR
            return getattr(P, self._hand_over(value, len(data), loop, c.profile.inport, data))

        def _refuse(self, c: Connector, reason: str, detail: str) -> None:
            """Count a refused put in the connector's stats (one int stored, which the loop only reads) and
            log it through the connector's `RefusalLog`."""
            if self.refusals is not None:
                c.stats.refused = self.refusals.note(reason, detail)

    return InPortCdr()


def register(loop: asyncio.AbstractEventLoop) -> None:
    """Make ``corba_cdr`` a transport of this process (called by the CORBA front end at start)."""
    TRANSPORT.loop = loop
    register_transport(
        Transport("corba_cdr", _build, local=False, description="raw CDR over CORBA (OpenRTM's InPortCdr), push")
    )
