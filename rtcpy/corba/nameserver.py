"""A private CORBA naming service: omniNames on one address and port, with a fresh data directory.

``rtcpy nameserver [--port 2809]`` runs one in the foreground until Ctrl-C or SIGTERM; tests and tools use
`NameServer` as a context manager. It listens on 127.0.0.1 unless told otherwise: **CORBA has no
authentication**, and anyone who reaches the naming service can bind, unbind and call every registered object.

Lifetime: the data directory is made with `tempfile.mkdtemp` and removed at `stop` (it holds only what omniNames
wrote there: its data file, its checkpoints and its log). `stop` sends SIGTERM, waits `stop_timeout`, then
SIGKILL. omniNames is started as its real executable, not through a wrapper script, so the signals reach it.
"""

from __future__ import annotations

import argparse
import contextlib
import ipaddress
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from types import FrameType, TracebackType
from typing import IO, Any

from ._omniorb import CorbaUnavailable, omniorb, tool, tool_env

DEFAULT_PORT = 2809  # the port a CORBA naming service is looked for on (corbaloc::host/NameService)
NAMING_CONTEXT = "IDL:omg.org/CosNaming/NamingContext:1.0"
_POLL = 0.05  # [s] between two readiness probes
_PROBE_TIMEOUT_MS = 500  # [ms] a probe call waits at most this long for omniNames' answer
_LOG_TAIL = 2000  # characters of omniNames' log quoted in an error


class NameServerError(RuntimeError):
    """omniNames could not be started, or stopped answering."""


def _port_free(address: str, port: int) -> bool:
    family = socket.AF_INET6 if ipaddress.ip_address(address).version == 6 else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((address, port))
        except OSError:
            return False
    return True


class NameServer:
    """omniNames on `address`:`port` [TCP], started by `start` (or ``with``), stopped and cleaned by `stop`.

    `start_timeout` [s] bounds the wait for its first answer; `stop_timeout` [s] the wait after SIGTERM before
    SIGKILL.
    """

    def __init__(
        self,
        port: int = DEFAULT_PORT,
        address: str = "127.0.0.1",
        *,
        start_timeout: float = 10.0,
        stop_timeout: float = 5.0,
    ) -> None:
        if not 1 <= port <= 65535:
            raise ValueError(f"port must be within 1..65535, got {port}")
        ipaddress.ip_address(address)  # ValueError for anything but an IP address
        for name, t in (("start_timeout", start_timeout), ("stop_timeout", stop_timeout)):
            if not 0 < t <= 600:
                raise ValueError(f"{name} must be within (0, 600] s, got {t}")
        self.port = port
        self.address = address
        self.start_timeout = start_timeout
        self.stop_timeout = stop_timeout
        self.process: subprocess.Popen[bytes] | None = None
        self.data_dir: Path | None = None
        self._log: IO[bytes] | None = None

    @property
    def endpoint(self) -> str:
        """``host:port`` as rtctree, rtshell and ``corba.nameservers`` write it."""
        host = f"[{self.address}]" if ":" in self.address else self.address
        return f"{host}:{self.port}"

    @property
    def corbaloc(self) -> str:
        """The naming service's URL: ``corbaloc:iiop:127.0.0.1:2809/NameService``."""
        return f"corbaloc:iiop:{self.endpoint}/NameService"

    def start(self) -> None:
        """Start omniNames and wait until it answers as a naming context; NameServerError if it does not."""
        if self.process is not None:
            raise NameServerError("this name server is already started")
        program = tool("omniNames")
        if not _port_free(self.address, self.port):
            raise NameServerError(f"port {self.port} on {self.address} is in use (another name server?)")
        self.data_dir = Path(tempfile.mkdtemp(prefix="rtcpy-omninames-"))
        self._log = open(self.data_dir / "omniNames.log", "wb")  # noqa: SIM115 (closed in stop)
        command = [str(program), "-start", str(self.port), "-datadir", str(self.data_dir)]
        command += ["-ORBendPoint", f"giop:tcp:{self.endpoint}"]
        self.process = subprocess.Popen(
            command, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT, env=tool_env(program)
        )
        try:
            self._wait_ready()
        except BaseException:
            self.stop()
            raise

    def _wait_ready(self) -> None:
        assert self.process is not None
        deadline = time.monotonic() + self.start_timeout
        while True:
            if self.process.poll() is not None:
                raise NameServerError(f"omniNames exited with code {self.process.returncode}:\n{self.log_tail()}")
            if self.answers():
                return
            if time.monotonic() > deadline:
                raise NameServerError(
                    f"omniNames did not answer on {self.corbaloc} within {self.start_timeout} s:\n{self.log_tail()}"
                )
            time.sleep(_POLL)

    def answers(self) -> bool:
        """True when a naming context answers at `corbaloc` (one call, at most 0.5 s)."""
        from .orb import orb

        omni = omniorb()
        try:
            ref = orb().string_to_object(self.corbaloc)
            omni.setClientCallTimeout(ref, _PROBE_TIMEOUT_MS)
            return bool(ref._is_a(NAMING_CONTEXT))
        except omni.CORBA.SystemException:
            return False

    def log_tail(self) -> str:
        """The end of what omniNames wrote (its log), for error messages."""
        if self.data_dir is None:
            return ""
        try:
            text = (self.data_dir / "omniNames.log").read_bytes().decode("utf-8", "replace")
        except OSError:
            return ""
        return text[-_LOG_TAIL:].strip()

    def stop(self) -> int | None:
        """Stop omniNames (SIGTERM, then SIGKILL after `stop_timeout`) and remove its data directory.

        Returns its exit code (None if it was never started). Safe to call twice."""
        code = None
        if self.process is not None:
            if self.process.poll() is None:
                self.process.terminate()
                try:
                    self.process.wait(self.stop_timeout)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait()
            code = self.process.returncode
            self.process = None
        if self._log is not None:
            self._log.close()
            self._log = None
        if self.data_dir is not None:
            shutil.rmtree(self.data_dir, ignore_errors=True)
            self.data_dir = None
        return code

    def __enter__(self) -> NameServer:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()


# --- rtcpy nameserver ---------------------------------------------------------------------------------------


def _port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer within 1..65535, got {text!r}") from None
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"port must be within 1..65535, got {port}")
    return port


def _address(text: str) -> str:
    try:
        return str(ipaddress.ip_address(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"address must be an IP address, got {text!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``rtcpy nameserver``."""
    parser.add_argument("--port", type=_port, default=DEFAULT_PORT, help=f"TCP port, 1..65535 (default {DEFAULT_PORT})")
    parser.add_argument(
        "--address",
        type=_address,
        default="127.0.0.1",
        help="IP address to listen on (default 127.0.0.1, this host only: CORBA has no authentication)",
    )


def main(args: argparse.Namespace) -> int:
    """Run omniNames until Ctrl-C or SIGTERM; 0 when stopped so, 1 if it could not start or died."""
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    old: dict[int, Any] = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    server = NameServer(args.port, args.address)
    try:
        try:
            server.start()
        except (CorbaUnavailable, NameServerError) as e:
            print(f"rtcpy nameserver: {e}", file=sys.stderr)
            return 1
        assert server.process is not None
        print(
            f"omniNames answers at {server.corbaloc} (pid {server.process.pid}, data in {server.data_dir}); "
            "Ctrl-C stops it",
            flush=True,
        )
        while not stop.is_set():
            with contextlib.suppress(subprocess.TimeoutExpired):
                server.process.wait(0.2)
                print(f"rtcpy nameserver: omniNames exited by itself:\n{server.log_tail()}", file=sys.stderr)
                return 1
        return 0
    finally:
        server.stop()
        for s, handler in old.items():
            signal.signal(s, handler)
