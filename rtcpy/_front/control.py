"""The control socket: the system service (`rtcpy._system.service`) on a local Unix socket, for `rtcpy`'s
verbs. A thin front end: parse a request, call the service, answer; the protocol and the trust rules are in
`rtcpy._front.client`.

Where and who: `<control dir>/<system>.sock`. The directory is checked as tmux does (a directory, not a
symbolic link, owned by this user, mode 0700: refused otherwise, never changed) and created 0700 if missing;
the socket is bound inside it and made 0600 before it listens (no process-wide umask change, which would hold
across every task while the server starts). A socket left by a process that died is removed; one that
answers means the system already runs.

Limits, so that no client can hold or slow the runtime:
- `max_connections` at once (beyond: an error answer and close at once, no descriptor kept);
- a request line of at most `MAX_REQUEST` bytes, arriving within `idle_timeout` seconds of wall time (the
  virtual clock's jumps do not count); an answer of at most `MAX_REPLY` bytes;
- every malformed request (not JSON, not an object, wrong field types, too long) gets an error answer;
- streams (`observe`) take at most three quarters of the connections, so `ls`, `act` and an emergency
  `deact` always find a slot; each client's queue is its socket's send buffer, bounded by `stream_buffer` bytes;
  a datum that would exceed it is dropped for that client and counted; a datum is encoded once for all clients;
  a client that goes away is noticed at once (EOF), not at the next datum.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import os
import socket
import stat
import time
from pathlib import Path
from typing import Any

from .._jsonable import jsonable
from .._system.service import Datum, Subscription, SystemService, SystemServiceError
from .client import MAX_REPLY, MAX_REQUEST, ControlError, check_private_dir, control_dir, socket_path

__all__ = ["ControlError", "ControlServer"]

log = logging.getLogger("rtcpy.control")


def _dumps(value: Any) -> str:
    """Strict JSON (no NaN tokens): a non-finite float anywhere becomes its string, as `jsonable` does."""
    try:
        return json.dumps(value, separators=(",", ":"), allow_nan=False)
    except ValueError:
        return json.dumps(_finite(value), separators=(",", ":"), allow_nan=False)


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_finite(x) for x in v]
    return v


def _line(message: dict[str, Any]) -> bytes:
    return (_dumps(message) + "\n").encode()


def _encode_datum(d: Datum) -> bytes:
    """A datum's line, made once for every client of the port."""
    return b'{"seq":%d,"data":%s}\n' % (d.seq, _dumps(jsonable(d.value)).encode())


class _Session:
    """One connection, and the wall-clock time by which it must have made progress (None: a stream, which
    may last; a lagging stream client loses data instead)."""

    __slots__ = ("deadline", "task", "writer")

    def __init__(self, writer: asyncio.StreamWriter, deadline: float | None) -> None:
        self.writer = writer
        self.deadline = deadline
        self.task = asyncio.current_task()


class ControlServer:
    """Serves `service` on `<directory>/<system>.sock` (module docstring for the limits)."""

    def __init__(
        self,
        service: SystemService,
        *,
        directory: Path | None = None,
        max_connections: int = 256,
        idle_timeout: float = 10.0,
        stream_buffer: int = 256 * 1024,
        max_reply: int = MAX_REPLY,
    ) -> None:
        self.service = service
        self.directory = directory or control_dir()
        self.path = socket_path(service.system.name, self.directory)
        self.max_connections = max_connections
        self.max_streams = max(1, max_connections * 3 // 4)  # `print` clients may not take every slot
        self.idle_timeout = idle_timeout  # [s] of wall time to send a complete request
        self.stream_buffer = stream_buffer  # [bytes] a stream client may lag behind before data are dropped
        self.max_reply = max_reply
        self.refused = 0  # connections over max_connections
        self.timed_out = 0  # connections that sent no complete request within idle_timeout
        self._server: asyncio.AbstractServer | None = None
        self._sessions: set[_Session] = set()
        self._sweeper: asyncio.Task[None] | None = None
        self._bound = False

    # -- start / stop -------------------------------------------------------------------------------------
    async def start(self) -> None:
        check_private_dir(self.directory, create=True)
        self._remove_stale()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.bind(str(self.path))
            self._bound = True
            os.chmod(self.path, 0o600)  # before listen: nobody can connect in between (the directory is 0700)
            sock.listen(128)
            sock.setblocking(False)
            self._server = await asyncio.start_unix_server(self._client, sock=sock, limit=MAX_REQUEST + 1)
        except OSError as e:
            sock.close()
            raise ControlError(f"cannot serve the control socket {self.path}: {e.strerror or e}") from None
        self._sweeper = asyncio.get_running_loop().create_task(self._sweep(), name="control idle sweeper")

    def _remove_stale(self) -> None:
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            return
        if not stat.S_ISSOCK(st.st_mode) or st.st_uid != os.geteuid():
            raise ControlError(f"{self.path} exists and is not a socket of yours; remove it or choose another name")
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(str(self.path))
        except (ConnectionRefusedError, FileNotFoundError):
            os.unlink(self.path)  # ours (checked above), left by a process that died
            return
        finally:
            probe.close()
        raise ControlError(f"a system named {self.service.system.name!r} is already running ({self.path})")

    async def stop(self) -> None:
        """Stop accepting, end every session (streams get their closing line first), remove the socket."""
        if self._server is not None:
            self._server.close()
        if self._sweeper is not None:
            self._sweeper.cancel()
            await asyncio.wait([self._sweeper])
        tasks = [s.task for s in self._sessions if s.task is not None and s.task is not asyncio.current_task()]
        if tasks:
            _, pending = await asyncio.wait(tasks, timeout=1.0)
            for t in pending:
                t.cancel()
            if pending:
                await asyncio.wait(pending, timeout=1.0)
        if self._bound:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.path)
            self._bound = False

    async def _sweep(self) -> None:
        """Close connections past their deadline: no complete request, or an answer not read, within
        `idle_timeout` seconds of wall time (a virtual clock's jumps do not count)."""
        while True:
            await asyncio.sleep(min(0.5, self.idle_timeout / 4))
            now = time.monotonic()
            for s in list(self._sessions):
                if s.deadline is not None and now > s.deadline:
                    s.deadline = None
                    self.timed_out += 1
                    with contextlib.suppress(Exception):
                        s.writer.write(_line({"ok": False, "error": f"nothing within {self.idle_timeout:g} s"}))
                    s.writer.transport.abort()

    # -- one connection -------------------------------------------------------------------------------------
    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if len(self._sessions) >= self.max_connections:
            self.refused += 1
            with contextlib.suppress(Exception):
                writer.write(_line({"ok": False, "error": f"too many connections ({self.max_connections}); retry"}))
            _close(writer)
            return
        session = _Session(writer, time.monotonic() + self.idle_timeout)
        self._sessions.add(session)
        try:
            await self._serve(session, reader, writer)
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        except asyncio.CancelledError:  # stop() ends sessions that did not finish: they are ours to end
            pass
        except Exception:
            log.exception("control connection failed")
        finally:
            self._sessions.discard(session)
            _close(writer)

    async def _serve(self, session: _Session, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            line = await reader.readuntil(b"\n")
        except asyncio.LimitOverrunError:
            await self._answer(session, {"ok": False, "error": f"request line over {MAX_REQUEST} bytes"})
            await _discard_input(reader)
            return
        except asyncio.IncompleteReadError as e:
            if e.partial.strip():
                await self._answer(session, {"ok": False, "error": "request line not terminated by a newline"})
            return
        try:
            msg = json.loads(line)
        except ValueError:
            await self._answer(session, {"ok": False, "error": "a request is one JSON object on one line"})
            return
        if not isinstance(msg, dict):
            await self._answer(session, {"ok": False, "error": f"a request is a JSON object, not {type(msg).__name__}"})
            return
        verb = msg.pop("verb", None)
        if not isinstance(verb, str):
            await self._answer(session, {"ok": False, "error": 'a request names its verb: {"verb": "ls", ...}'})
            return
        if verb in ("observe", "print"):
            await self._stream(session, msg, reader)
            return
        session.deadline = None  # the service bounds its own time
        try:
            result = await self.service.handle(verb, msg)
            answer: dict[str, Any] = {"ok": True, "result": result}
        except SystemServiceError as e:
            answer = {"ok": False, "error": str(e)}
        await self._answer(session, answer)

    async def _answer(self, session: _Session, answer: dict[str, Any]) -> None:
        """Write one answer line; the client has `idle_timeout` seconds of wall time to read it."""
        try:
            data = _line(answer)
        except (TypeError, ValueError) as e:
            data = _line({"ok": False, "error": f"the answer cannot be encoded as JSON: {e}"})
        if len(data) > self.max_reply:
            data = _line({"ok": False, "error": f"the answer is {len(data)} bytes, over the limit of {self.max_reply}"})
        session.deadline = time.monotonic() + self.idle_timeout
        session.writer.write(data)
        await session.writer.drain()

    async def _stream(self, session: _Session, msg: dict[str, Any], reader: asyncio.StreamReader) -> None:
        """`observe`: the head line, a line per datum (dropped when the client lags), the closing line."""
        writer = session.writer
        transport = writer.transport
        streams = sum(1 for x in self._sessions if x.deadline is None)
        if streams >= self.max_streams:  # the last slots stay free for ls, act, deact: an emergency deact works
            self.refused += 1
            await self._answer(session, {"ok": False, "error": f"too many streams ({self.max_streams}); retry"})
            return
        session.deadline = None
        limit = self.stream_buffer
        early: list[bytes] | None = []  # data offered before the head line is written (None once it is)

        def offer(d: Datum) -> bool:
            if transport.is_closing() or transport.get_write_buffer_size() > limit:
                return False
            line = d.encoded("json", _encode_datum)
            if early is not None:  # the subscription took data while it opened its tap: they follow the head
                if len(early) >= EARLY_DATA:
                    return False
                early.append(line)
                return True
            transport.write(line)
            return True

        try:
            sub: Subscription = await self.service.subscribe(msg, offer)
        except SystemServiceError as e:
            await self._answer(session, {"ok": False, "error": str(e)})
            return
        try:
            writer.write(_line({"stream": {"port": sub.port, "type": sub.type_name, "count": sub.count}}))
            for line in early or ():  # (a datum written before the head made the client read it as the answer:
                writer.write(line)  # "refused", seen under load by rtcpy record and rtcpy print)
            early = None
            gone: asyncio.Future[Any] = asyncio.ensure_future(_until_eof(reader))
            try:
                await asyncio.wait([sub.done, gone], return_when=asyncio.FIRST_COMPLETED)
            finally:
                gone.cancel()
            if not sub.done.done():
                return  # the client went away: the finally below lets the port's observer go
            reason = sub.done.result()
            stats = sub.stats()
            if reason == "stopped":
                end = {"ok": False, "error": f"system {self.service.system.name} stopped", "result": stats}
            else:
                end = {"ok": True, "result": {**stats, "ended": reason}}
            await self._answer(session, end)
        finally:
            sub.close()


EARLY_DATA = 64  # data a stream keeps while its subscription opens (before its head line); more are dropped
CLOSE_GRACE = 10.0  # [s] a closed connection may take to read what is still buffered; then it is aborted


def _close(writer: asyncio.StreamWriter) -> None:
    """Close after what is buffered is sent; at once if nothing is (or the peer is gone)."""
    if writer.transport.is_closing():
        return
    if writer.transport.get_write_buffer_size():
        writer.close()  # flushes, then closes; a peer that never reads is aborted after the idle timeout
        asyncio.get_running_loop().call_later(CLOSE_GRACE, writer.transport.abort)
    else:
        writer.transport.close()


async def _discard_input(reader: asyncio.StreamReader, limit: int = 4 * MAX_REQUEST) -> None:
    """Read and drop what an oversized request still sends (up to `limit` bytes), so that closing does not
    reset the connection before the client has read its answer."""
    seen = 0
    while seen < limit:
        chunk = await reader.read(65536)
        if not chunk:
            return
        seen += len(chunk)


async def _until_eof(reader: asyncio.StreamReader) -> None:
    """Return when the client closes its end (anything it sends meanwhile is read and ignored)."""
    while await reader.read(4096):
        pass
