"""A pre-imported interpreter that forks one real process per `rtcpy run` (or another verb of FORKED_VERBS:
play, check, export, import, report, info) a test starts.

Why: each such child is a fresh interpreter that imports numpy, pydantic, yaml, the framework, the components
and (with a corba: section) omniORB with the IDL stubs it compiles: 0.40 s of CPU for a 1 s virtual run of
systems/avoid.yaml, 0.12 s forked from here. The zygote does that once per test process (0.39 s); each request
is a `fork()` of it that then runs the real code (`rtcpy.cli.main()`) as `python -m rtcpy` would, in a
real process with the caller's stdio, environment and working directory, and ends through the interpreter's
normal exit (atexit handlers, non-daemon threads joined, an uncaught KeyboardInterrupt ending it by SIGINT).

What the test holds is a small client process (`python -S tests/zygote_client.py`, ~0.01 s of CPU) standing
for the child: it hands its fds 0, 1, 2 over the zygote's Unix socket (SCM_RIGHTS), forwards the signals it
gets (SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGUSR1, SIGUSR2) and ends as the child ended (its exit status, or
killed by the same signal), so `subprocess.Popen`'s send_signal/terminate/wait/returncode behave as for a cold
child; the signals the client was started with ignored are ignored in the child too (as a cold one inherits).
A client killed outright (SIGKILL) closes its connection: the zygote then kills the child.

Not in the zygote: omniORB (a CORBA run imports it after its fork: its library's wake-up pipes would be shared by
every fork), Python threads (numpy's OpenBLAS thread is native and fork-safe), an event loop. Forks share the
zygote's string-hash seed and its interpreter settings: a test that compares two runs for determinism starts one
cold (tests/test_record_play.py), as do tests that set PYTHON* or locale variables for the child (the zygote answers
`cold` to such a request and the client runs `python -m rtcpy` itself). Tests that depend on a cold start
(import costs, lazy imports, a broken environment) start their processes cold, as do preexec_fn/pass_fds
children. `RTCPY_TEST_ZYGOTE=0` starts every child cold. A child dies with the zygote (PR_SET_PDEATHSIG), and
runs in a process group of its own (a terminal's Ctrl-C reaches it once, through its client).

Protocol (one connection per child): the client sends a 4-byte big-endian length, then that many bytes of
JSON {kind, argv, env, cwd}, the three fds on the first chunk, within REQUEST_TIMEOUT; the zygote answers
``pid N\\n`` and, when the child has ended, ``exit W\\n`` (W the wait status), or ``cold\\n`` (run it yourself);
the client sends ``signal N\\n`` to forward a signal.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import gc
import json
import os
import selectors
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CLIENT = Path(__file__).with_name("zygote_client.py")
ENV_SWITCH = "RTCPY_TEST_ZYGOTE"
MAX_REQUEST = 1 << 20  # [bytes] one request (argv + environment); a longer one is refused
MAX_CONTROL_LINE = 64  # [bytes] a `signal N` line from a client
REQUEST_TIMEOUT = 5.0  # [s] for a whole request to come in
START_TIMEOUT = 60.0  # [s] for the zygote to import everything and listen (a loaded CI machine)
PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1, signal.SIGUSR2)
KINDS = ("rtcpy",)  # (an rtshell verb forked from this zygote took 0.10 s of CPU, cold 0.06 s: not offered)


def _preload() -> None:
    """Import what the children would import first (no ORB: only modules)."""
    import importlib
    from importlib.metadata import entry_points

    import rtcpy.cli  # noqa: F401
    from rtcpy._front import runner  # noqa: F401

    for entry in entry_points(group="rtcpy.components"):  # every component module, as `rtcpy run` finds them
        with contextlib.suppress(Exception):
            entry.load()
    for module in ("rtcpy.record", "yaml", "numpy"):
        with contextlib.suppress(ImportError):
            importlib.import_module(module)
    _assert_forkable()


def _assert_forkable() -> None:
    """Nothing of omniORB in the zygote: loading libomniORB4 makes wake-up pipes (its SocketCollection) that every
    fork would share with every other (RT8 saw two forked CORBA runs hold the same pipe inodes), so a CORBA run
    imports omniORB after its fork, as a cold one does. No Python thread either (a fork copies their locks but
    not them); numpy's OpenBLAS starts a native thread, which it makes fork-safe itself (pthread_atfork)."""
    if any(name == "omniORB" or name.startswith(("omniORB.", "_omnipy")) for name in sys.modules):
        raise RuntimeError("omniORB was imported while preloading: its pipes would be shared by every fork")
    if threading.active_count() != 1:
        raise RuntimeError(f"the zygote has {threading.active_count()} threads: a fork would copy their locks")


class _Child:
    """One forked child and the client connection that stands for it."""

    def __init__(self, conn: socket.socket, pid: int, directory: Path) -> None:
        self.conn, self.pid, self.pidfd = conn, pid, os.pidfd_open(pid)
        self.buffer = b""
        self.status: int | None = None
        # the client's pid (SO_PEERCRED: pid, uid, gid), so a test can find the child it stands for (`pid_of`)
        client = struct.unpack("3i", conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i")))[0]
        self.record = directory / f"{client}.child"
        self.record.write_text(str(pid))

    def signal(self, signum: int) -> None:
        if self.status is None:
            with contextlib.suppress(ProcessLookupError):
                signal.pidfd_send_signal(self.pidfd, signum)


def _read_request(conn: socket.socket) -> tuple[dict[str, Any], list[int]]:
    """A client's request and its three fds (ValueError on a malformed or oversized one): the 4-byte length with
    the fds, then exactly that many bytes (what the client sends after, its `signal N` lines, stays unread), all
    within REQUEST_TIMEOUT (RT8: a per-recv time-out let a client sending a byte every 5 s hold the zygote)."""
    end = time.monotonic() + REQUEST_TIMEOUT
    fds: list[int] = []

    def recv(n: int) -> bytes:

        left = end - time.monotonic()
        if left <= 0:
            raise ValueError("request not sent in time")
        conn.settimeout(left)
        if fds:
            return conn.recv(n)
        data, got, _, _ = socket.recv_fds(conn, n, 3)
        fds.extend(got)
        return data

    try:
        head = b""
        while len(head) < 4:
            chunk = recv(4 - len(head))
            if not chunk:
                raise ValueError("short request")
            head += chunk
        (size,) = struct.unpack(">I", head)
        if size > MAX_REQUEST:
            raise ValueError(f"request of {size} bytes > {MAX_REQUEST}")
        body = b""
        while len(body) < size:
            chunk = recv(min(65536, size - len(body)))
            if not chunk:
                raise ValueError("request cut short")
            body += chunk
        request = json.loads(body)
        fields = (("argv", list), ("env", dict), ("cwd", str))
        ok = isinstance(request, dict) and request.get("kind") in KINDS and len(fds) == 3
        ok = ok and all(isinstance(request.get(k), t) for k, t in fields)
        if not ok:
            raise ValueError("malformed request")
    except Exception:
        for fd in fds:
            os.close(fd)
        raise
    conn.settimeout(None)
    return request, fds


def _settings(env: dict[str, Any]) -> dict[str, str]:
    """The variables a fresh interpreter reads at its start, which a fork cannot take any more (PYTHONPATH
    aside: the child's sys.path is made as a fresh interpreter's would be, `_become`)."""
    return {
        str(k): str(v)
        for k, v in env.items()
        if (str(k).startswith(("PYTHON", "LC_")) or k == "LANG") and k != "PYTHONPATH"
    }


def _become(request: dict[str, Any], fds: list[int], server_pid: int) -> None:
    """In the forked child: killed if the zygote dies (PR_SET_DEATHSIG: a zygote killed outright cannot kill its
    children, RT8 saw one left running under init), in a process group of its own (a terminal's Ctrl-C reaches
    the client, which forwards it: once, as a cold child gets it), then the client's stdio, environment,
    directory and signal dispositions."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != server_pid:  # the zygote died before the line above
        os._exit(70)
    os.setpgid(0, 0)
    for target, fd in enumerate(fds):
        os.dup2(fd, target)
        os.close(fd)
    os.chdir(request["cwd"])
    # sys.path as `python -m rtcpy` in that directory has it: the directory first, then PYTHONPATH's entries (RT8:
    # the child had the zygote's directory first; modules the zygote imported stay imported, from the same files)
    sys.path[0] = request["cwd"]
    extra = [p for p in str(request["env"].get("PYTHONPATH", "")).split(os.pathsep) if p and p not in sys.path]
    sys.path[1:1] = extra
    os.environ.clear()
    os.environ.update({str(k): str(v) for k, v in request["env"].items()})
    ignored = {s for s in request.get("ignored", ()) if isinstance(s, int)}
    for signum in FORWARDED:  # as a fresh interpreter sets them up: inherited SIG_IGN kept, else the default
        if signum in ignored:
            signal.signal(signum, signal.SIG_IGN)
        else:
            signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL)


def serve(path: Path) -> dict[str, Any]:
    """Listen at `path` until stdin closes (the test process went away) or SIGTERM; returns only in a forked
    child, with its request (the child then runs it at top level: see `main`)."""
    _preload()
    # the preloaded heap out of the collector's reach (Python's advice for fork without exec): a child's
    # collections no longer write the GC headers of the zygote's objects, copying their pages (a forked
    # `rtcpy check` of systems/avoid.yaml took 0.105 s of CPU, 0.051 s with them frozen; collecting nothing
    # while preloading, the rest of that advice, changed nothing measurable here)
    gc.freeze()
    server_pid = os.getpid()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(path))
    listener.listen(64)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C of the test run reaches its clients, not the zygote
    for signum in (signal.SIGTERM, signal.SIGHUP):  # ended by them, its children are killed first (`finally`)
        signal.signal(signum, _exit_on)
    settings = _settings(dict(os.environ))
    sel = selectors.DefaultSelector()
    sel.register(listener, selectors.EVENT_READ, "accept")
    sel.register(sys.stdin, selectors.EVENT_READ, "stdin")
    children: dict[int, _Child] = {}
    print("READY", flush=True)
    try:
        while True:
            for key, _ in sel.select():
                if key.data == "stdin":
                    if not os.read(sys.stdin.fileno(), 4096):
                        return {}
                elif key.data == "accept":
                    conn, _ = listener.accept()
                    try:
                        request, fds = _read_request(conn)
                    except (OSError, ValueError):
                        conn.close()
                        continue
                    if _settings(request["env"]) != settings:  # a fork would ignore them: the client runs cold
                        for fd in fds:
                            os.close(fd)
                        with contextlib.suppress(OSError):
                            conn.sendall(b"cold\n")
                        conn.close()
                        continue
                    sys.stdout.flush()
                    sys.stderr.flush()
                    pid = os.fork()
                    if pid == 0:
                        sel.close()
                        listener.close()
                        conn.close()
                        for child in children.values():
                            child.conn.close()
                            os.close(child.pidfd)
                        _become(request, fds, server_pid)
                        return request
                    for fd in fds:
                        os.close(fd)
                    child = _Child(conn, pid, path.parent)
                    children[child.pidfd] = child
                    with contextlib.suppress(OSError):
                        conn.sendall(f"pid {pid}\n".encode())
                    sel.register(conn, selectors.EVENT_READ, ("conn", child))
                    sel.register(child.pidfd, selectors.EVENT_READ, ("exit", child))
                else:
                    what, child = key.data
                    if what == "conn":
                        _from_client(child)
                    else:
                        _reap(sel, children, child)
    finally:
        if os.getpid() == server_pid:
            for child in children.values():
                child.signal(signal.SIGKILL)
                with contextlib.suppress(ChildProcessError):
                    os.waitpid(child.pid, 0)
            with contextlib.suppress(OSError):
                path.unlink()


def _exit_on(signum: int, _frame: Any) -> None:
    raise SystemExit(128 + signum)


def _from_client(child: _Child) -> None:
    """A client's `signal N` lines, forwarded; its end (the client died) kills the child."""
    try:
        data = child.conn.recv(4096)
    except OSError:
        data = b""
    if not data:
        child.signal(signal.SIGKILL)
        return
    child.buffer += data
    while b"\n" in child.buffer:
        line, child.buffer = child.buffer.split(b"\n", 1)
        parts = line.split()
        if len(parts) == 2 and parts[0] == b"signal" and parts[1].isdigit() and 0 < int(parts[1]) < signal.NSIG:
            child.signal(int(parts[1]))
    if len(child.buffer) > MAX_CONTROL_LINE:
        child.buffer = b""


def _reap(sel: selectors.BaseSelector, children: dict[int, _Child], child: _Child) -> None:
    """The child ended: its wait status to the client, and it is forgotten."""
    _, status, usage = os.wait4(child.pid, 0)
    child.status = status
    _add_forked_cpu(child.record.parent, usage.ru_utime + usage.ru_stime)
    with contextlib.suppress(OSError):
        child.conn.sendall(f"exit {status}\n".encode())
    for f in (child.conn, child.pidfd):
        sel.unregister(f)
    child.conn.close()
    os.close(child.pidfd)
    child.record.unlink(missing_ok=True)
    del children[child.pidfd]


def _add_forked_cpu(directory: Path, seconds: float) -> None:
    """Add a reaped child's CPU [s] to the zygote's running total in DIRECTORY/forked-cpu (replaced whole), so
    the suite's profile (tests/conftest.py) counts a forked run on the test that waited for it, as it counts
    a cold child reaped by the test process itself."""
    total = directory / "forked-cpu"
    try:
        before = float(total.read_text())
    except (OSError, ValueError):
        before = 0.0
    fresh = directory / "forked-cpu.new"
    fresh.write_text(repr(before + seconds))
    fresh.replace(total)


def run_request(request: dict[str, Any]) -> None:
    """In the forked child, at top level: the verb, ended as `python -m rtcpy` ends (rtcpy/__main__.py)."""
    import rtcpy.cli

    sys.argv = [str(ROOT / "rtcpy" / "__main__.py"), *(str(a) for a in request["argv"])]
    sys.exit(rtcpy.cli.main())


# --- the test side ----------------------------------------------------------------------------------------------


class Zygote:
    """The zygote of this test process, started at first use, stopped at exit (closing its stdin)."""

    def __init__(self) -> None:
        self._dir = tempfile.TemporaryDirectory(prefix="rtcpy-zygote-")
        self.socket = Path(self._dir.name, "z.sock")
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tests.zygote", str(self.socket)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        assert self.process.stdout is not None
        ready: list[str] = []
        reader = threading.Thread(target=lambda: ready.append(self.process.stdout.readline()), daemon=True)  # type: ignore[union-attr]
        reader.start()
        reader.join(START_TIMEOUT)
        if not ready or ready[0].strip() != "READY":
            self.stop()
            raise RuntimeError(f"the test zygote did not start: {ready}")

    def command(self, *argv: str) -> list[str]:
        """The argv of a process that runs `rtcpy ARGV` forked from the zygote."""
        return [sys.executable, "-S", str(CLIENT), str(self.socket), "rtcpy", *argv]

    def stop(self) -> None:
        if self.process.poll() is None:
            assert self.process.stdin is not None
            with contextlib.suppress(OSError):
                self.process.stdin.close()
            try:
                self.process.wait(30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        self._dir.cleanup()


_zygote: Zygote | None = None


def forked_cpu() -> float:
    """[s] user + sys CPU of every child this process's zygote has forked and reaped so far (0 without one)."""
    if _zygote is None:
        return 0.0
    try:
        return float(Path(_zygote.socket.parent, "forked-cpu").read_text())
    except (OSError, ValueError):
        return 0.0


def pid_of(process: subprocess.Popen[Any]) -> int:
    """The pid of the `rtcpy` process a Popen started: the forked child if it is a zygote client (for a
    test that looks at the process itself: its descriptors, its children), else the process's own pid.
    LookupError for a client whose child is not (or no longer) there: before it is forked or after it is
    reaped (RT8: the client's own pid came back silently). Note that a client's `kill()` + `wait()` returns
    before the run itself is dead: the zygote kills it a moment later."""
    args = process.args if isinstance(process.args, list | tuple) else [process.args]
    if str(CLIENT) not in map(str, args):
        return process.pid
    try:
        assert _zygote is not None
        return int(Path(_zygote.socket.parent, f"{process.pid}.child").read_text())
    except (AssertionError, OSError, ValueError):
        why = f"no forked run stands behind zygote client {process.pid} (not yet forked, or ended)"
        raise LookupError(why) from None


_lock = threading.Lock()


def enabled() -> bool:
    return os.environ.get(ENV_SWITCH, "1") != "0"


# the verbs that import the framework and components (and the recorder's readers): `rtcpy check` of
# systems/avoid.yaml took 0.37 s of CPU cold, 0.13 s forked; the client verbs (ls, cat, conf, act, ...) import
# only the standard library and json
FORKED_VERBS = ("run", "play", "check", "export", "import", "report", "info")


def command(*argv: str) -> list[str]:
    """The argv of a child `rtcpy ARGV`: a verb of FORKED_VERBS forked from this process's zygote (started at
    first use), any other verb (or all, with RTCPY_TEST_ZYGOTE=0) a cold interpreter."""
    global _zygote
    if not enabled() or not argv or argv[0] not in FORKED_VERBS:
        return cold(*argv)
    with _lock:
        if _zygote is None:
            _zygote = Zygote()
            atexit.register(_zygote.stop)
        return _zygote.command(*argv)


def cold(*argv: str) -> list[str]:
    """The same command in a fresh interpreter."""
    return [sys.executable, "-m", "rtcpy", *argv]


def main() -> None:
    request = serve(Path(sys.argv[1]))
    if request:
        run_request(request)


if __name__ == "__main__":
    main()
