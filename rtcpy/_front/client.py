"""The client side of the control channel, and the checks both ends share. Standard library only.

A control verb (`rtcpy ls`, `conf`, `call`, `cat`, ...) needs a socket and JSON, nothing else: this module
imports neither numpy, pydantic nor the framework, so a verb answers in tens of milliseconds.

Where: `<control dir>/<system name>.sock`, the control dir being `$RTCPY_CONTROL_DIR`, else
`$XDG_RUNTIME_DIR/rtcpy`, else `/tmp/rtcpy-<uid>`. Trust (as tmux does with its socket directory): the
directory must be a real directory (not a symbolic link), owned by this user and mode 0700; the socket must be
a socket owned by this user, and the process answering on it must run as this user (SO_PEERCRED). Anything
else is refused with a message, never repaired: a directory another user prepared could serve a fake system
(an emergency `rtcpy deact` that answers INACTIVE while the component runs on).

Protocol: one request per connection, one JSON object on one line (at most `MAX_REQUEST` bytes):
`{"verb": "...", ...}`. The answer is one line (at most `MAX_REPLY` bytes): `{"ok": true, "result": ...}` or
`{"ok": false, "error": "..."}`. A stream (`observe`, which `rtcpy print` uses) first answers
`{"stream": {...}}`, then sends `{"seq": N, "data": ...}` lines (`seq` counts the data the port wrote since the
stream began, so a gap shows data dropped for a slow client), and ends with an `ok` line.
"""

from __future__ import annotations

import json
import os
import socket
import stat
import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .._core.paths import control_dir  # standard library only, like this module

__all__ = [
    "MAX_NAME",
    "MAX_REPLY",
    "MAX_REQUEST",
    "ControlError",
    "check_private_dir",
    "control_dir",
    "find_socket",
    "request",
    "socket_path",
    "stream",
]

MAX_REQUEST = 64 * 1024  # [bytes] one request line, newline included
MAX_REPLY = 16 * 1024 * 1024  # [bytes] one answer line: `cat` of a port with thousands of connectors fits
MAX_NAME = 64  # [characters] of a system name (the spec's pattern): keeps the socket path within AF_UNIX's
SUN_PATH_MAX = 107  # [bytes] of a socket path on Linux (108 with the terminating NUL)
ANSWER_TIMEOUT = 30.0  # [s] the longest a verb waits for its answer (the system's own timeouts are shorter)


class ControlError(Exception):
    """The running system refused a request, or none could be reached or trusted."""


def check_private_dir(d: Path, *, create: bool = False) -> bool:
    """Refuse `d` unless it is a directory (not a symbolic link), owned by this user, with mode 0700.

    With `create`, a missing `d` is made (mode 0700; its parents with the usual mode) and True is returned,
    so the caller knows it may remove it later. Never changes an existing path: a loose or foreign directory
    is the user's to fix, and the message says how."""
    created = False
    try:
        st = os.lstat(d)
    except FileNotFoundError:
        if not create:
            raise
        d.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.mkdir(d, 0o700)
            created = True
        except FileExistsError:
            pass  # made by someone else meanwhile: judged below like any other
        st = os.lstat(d)
    uid = os.geteuid()
    if stat.S_ISLNK(st.st_mode):
        raise ControlError(f"refusing control directory {d}: it is a symbolic link; remove it (rtcpy makes its own)")
    if not stat.S_ISDIR(st.st_mode):
        raise ControlError(f"refusing control directory {d}: it is not a directory")
    if st.st_uid != uid:
        raise ControlError(
            f"refusing control directory {d}: it belongs to uid {st.st_uid}, not to you (uid {uid}); another user "
            "could serve a fake system there. Remove it, or set RTCPY_CONTROL_DIR to a directory of yours"
        )
    mode = stat.S_IMODE(st.st_mode)
    if mode & 0o077:
        raise ControlError(
            f"refusing control directory {d}: its mode is {mode:04o}, it must be 0700 (only you); "
            f"`chmod 700 {d}` if it is yours, or set RTCPY_CONTROL_DIR elsewhere"
        )
    return created


def socket_path(system: str, directory: Path | None = None) -> Path:
    """`<directory>/<system>.sock`; ControlError when the path is longer than AF_UNIX allows."""
    p = (directory or control_dir()) / f"{system}.sock"
    n = len(os.fsencode(p))
    if n > SUN_PATH_MAX:
        raise ControlError(
            f"the control socket path {p} is {n} bytes, longer than a Unix socket allows ({SUN_PATH_MAX}); "
            "set RTCPY_CONTROL_DIR to a shorter directory or give the system a shorter name"
        )
    return p


def find_socket(system: str | None = None) -> Path:
    """The socket of the running system named `system`, or of the only one running."""
    d = control_dir()
    try:
        check_private_dir(d)
    except FileNotFoundError:
        what = f"no running system {system!r}" if system else "no running rtcpy system"
        raise ControlError(f"{what} (no control directory {d}); start one with `rtcpy run FILE`") from None
    if system:
        p = socket_path(system, d)
        if not os.path.lexists(p):
            running = sorted(s.stem for s in d.glob("*.sock"))
            raise ControlError(f"no running system {system!r} in {d}; running: {', '.join(running) or 'none'}")
        return p
    socks = sorted(d.glob("*.sock"))
    if not socks:
        raise ControlError(f"no running rtcpy system (no socket in {d}); start one with `rtcpy run FILE`")
    if len(socks) > 1:
        raise ControlError(f"several systems are running ({', '.join(s.stem for s in socks)}); use --system NAME")
    return socks[0]


def _connect(path: Path, timeout: float) -> socket.socket:
    """A connection to `path`, after checking that the socket and the process behind it are this user's."""
    uid = os.geteuid()
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        raise ControlError(f"the system at {path} does not answer (not running?)") from None
    if not stat.S_ISSOCK(st.st_mode):
        raise ControlError(f"refusing {path}: it is not a socket")
    if st.st_uid != uid:
        raise ControlError(f"refusing {path}: the socket belongs to uid {st.st_uid}, not to you (uid {uid})")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    s.settimeout(timeout)
    try:
        s.connect(str(path))
    except (ConnectionRefusedError, FileNotFoundError):
        s.close()
        raise ControlError(f"the system at {path} does not answer (not running?)") from None
    except OSError as e:
        s.close()
        raise ControlError(f"cannot connect to {path}: {e.strerror or e}") from None
    peer_uid = _peer_uid(s)
    if peer_uid is not None and peer_uid != uid:
        s.close()
        raise ControlError(f"refusing {path}: the process answering runs as uid {peer_uid}, not as you (uid {uid})")
    return s


def _peer_uid(s: socket.socket) -> int | None:
    opt = getattr(socket, "SO_PEERCRED", None)
    if opt is None:  # not Linux: the socket's owner, checked above, is what we have
        return None
    _pid, peer_uid, _gid = struct.unpack("3i", s.getsockopt(socket.SOL_SOCKET, opt, struct.calcsize("3i")))
    return int(peer_uid)


class _Lines:
    """Reads newline-terminated JSON objects from a blocking socket, each at most `limit` bytes."""

    def __init__(self, s: socket.socket, limit: int = MAX_REPLY) -> None:
        self.s, self.limit = s, limit
        self.buf = bytearray()
        self.scanned = 0  # bytes of buf already known to hold no newline: each byte is looked at once

    def next(self, timeout: float | None) -> dict[str, Any] | None:
        """The next line as a JSON object; None at end of stream; TimeoutError after `timeout` seconds."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            i = self.buf.find(b"\n", self.scanned)
            if i >= 0:
                line = bytes(self.buf[:i])
                del self.buf[: i + 1]
                self.scanned = 0
                return _decode(line)
            self.scanned = len(self.buf)
            if len(self.buf) > self.limit:
                raise ControlError(f"the system's answer is over {self.limit} bytes; refused")
            self.s.settimeout(None if deadline is None else max(0.001, deadline - time.monotonic()))
            try:
                chunk = self.s.recv(1 << 16)
            except TimeoutError:
                raise TimeoutError from None
            except OSError as e:
                raise ControlError(f"the connection to the system failed: {e.strerror or e}") from None
            if not chunk:
                return None
            self.buf += chunk


def _decode(line: bytes) -> dict[str, Any]:
    try:
        msg = json.loads(line)
    except ValueError:
        raise ControlError(f"the system answered something that is not JSON: {line[:80]!r}") from None
    if not isinstance(msg, dict):
        raise ControlError(f"the system answered {type(msg).__name__}, not an object")
    return msg


def _send(path: Path, message: dict[str, Any], timeout: float) -> tuple[socket.socket, _Lines]:
    data = (json.dumps(message, separators=(",", ":")) + "\n").encode()
    if len(data) > MAX_REQUEST:
        raise ControlError(f"the request is {len(data)} bytes, over the limit of {MAX_REQUEST}")
    s = _connect(path, timeout)
    try:
        s.sendall(data)
    except OSError as e:
        s.close()
        raise ControlError(f"the system at {path} closed the connection: {e.strerror or e}") from None
    return s, _Lines(s)


def _result(answer: dict[str, Any]) -> Any:
    if not answer.get("ok"):
        raise ControlError(str(answer.get("error", "refused")))
    return answer.get("result")


def request(path: Path, message: dict[str, Any], timeout: float = ANSWER_TIMEOUT) -> Any:
    """Send one request and return its result; ControlError with the system's message when refused."""
    s, lines = _send(path, message, timeout)
    try:
        try:
            answer = lines.next(timeout)
        except TimeoutError:
            raise ControlError(f"the system did not answer within {timeout:g} s") from None
        if answer is None:
            raise ControlError("the system closed the connection without answering")
        return _result(answer)
    finally:
        s.close()


def stream(
    path: Path,
    message: dict[str, Any],
    on_data: Callable[[int, Any], None],
    *,
    timeout: float | None = None,
    on_waiting: Callable[[dict[str, Any]], None] | None = None,
    waiting_after: float = 1.0,
) -> Any:
    """Run a streaming request: `on_data(seq, value)` for every datum; return the closing result.

    `timeout` [s]: the longest wait for a datum (None: for ever) before a ControlError. `on_waiting(stream)`
    is called once when nothing arrived within `waiting_after` seconds, so the user learns that it waits."""
    s, lines = _send(path, message, ANSWER_TIMEOUT)
    try:
        try:
            head = lines.next(ANSWER_TIMEOUT)
        except TimeoutError:
            raise ControlError(f"the system did not answer within {ANSWER_TIMEOUT:g} s") from None
        if head is None:
            raise ControlError("the system closed the connection without answering")
        if "stream" not in head:
            return _result(head)
        info = head["stream"] if isinstance(head["stream"], dict) else {}
        waited = 0.0  # [s] since the last datum
        told = on_waiting is None
        while True:
            step = timeout - waited if timeout is not None else None
            if not told:
                step = min(step, waiting_after - waited) if step is not None else waiting_after - waited
            t0 = time.monotonic()
            try:
                msg = lines.next(max(step, 0.0) if step is not None else None)
            except TimeoutError:
                waited += time.monotonic() - t0
                if not told and waited >= waiting_after - 1e-3:
                    told = True
                    assert on_waiting is not None
                    on_waiting(info)
                if timeout is not None and waited >= timeout - 1e-3:
                    raise ControlError(f"no data on {info.get('port', 'the port')} within {timeout:g} s") from None
                continue
            if msg is None:
                raise ControlError("the system closed the connection (stopped?)")
            if "data" in msg:
                waited, told = 0.0, True
                on_data(int(msg.get("seq", 0)), msg["data"])
                continue
            return _result(msg)
    finally:
        s.close()
