"""rtcpy.corba.nameserver: omniNames started on loopback with a fresh data directory, answering, stopped cleanly
(SIGTERM, then SIGKILL), its directory removed; ``rtcpy nameserver``'s main; the one line without the extra."""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from ..conftest import free_port, require_corba

MAIN = (
    "import argparse, sys; from rtcpy.corba import nameserver; p = argparse.ArgumentParser(); "
    "nameserver.add_arguments(p); sys.exit(nameserver.main(p.parse_args(sys.argv[1:])))"
)


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def _listening(port: int) -> list[str]:
    """The local addresses listening on `port` (from /proc/net/tcp: state 0A is LISTEN)."""
    found = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if int(p, 16) == port and state == "0A":
            found.append(".".join(str(int(addr[i : i + 2], 16)) for i in (6, 4, 2, 0)))
    return found


def test_starts_on_loopback_answers_and_cleans_up(corba: Any) -> None:
    from rtcpy.corba.nameserver import NameServer

    port = free_port()
    with NameServer(port) as ns:
        assert ns.answers()
        assert _listening(port) == ["127.0.0.1"]  # nothing beyond this host
        data_dir = ns.data_dir
        assert data_dir is not None and any(data_dir.glob("omninames-*.dat"))
        pid = ns.process.pid if ns.process else 0
    assert not data_dir.exists()
    assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text().lower()
    assert not ns.answers() and ns.stop() is None  # a second stop is harmless


def test_a_port_in_use_is_refused_with_a_clear_error(name_server: Any) -> None:
    from rtcpy.corba.nameserver import NameServer, NameServerError

    with pytest.raises(NameServerError, match=rf"port {name_server.port} on 127.0.0.1 is in use"):
        NameServer(name_server.port).start()


def test_sigkill_after_the_bound_when_sigterm_is_not_enough(corba: Any) -> None:
    from rtcpy.corba.nameserver import NameServer

    ns = NameServer(free_port(), stop_timeout=0.3)
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGTERM})  # omniNames inherits the mask
    try:
        ns.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)
    data_dir = ns.data_dir
    assert ns.stop() == -signal.SIGKILL
    assert data_dir is not None and not data_dir.exists()


def test_bounds_are_refused() -> None:
    from rtcpy.corba.nameserver import NameServer, add_arguments

    with pytest.raises(ValueError, match="port must be within 1..65535"):
        NameServer(70000)
    with pytest.raises(ValueError, match="does not appear to be an IPv4 or IPv6 address"):
        NameServer(2809, "localhost")
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert parser.parse_args([]).port == 2809 and parser.parse_args([]).address == "127.0.0.1"
    with pytest.raises(SystemExit):
        parser.parse_args(["--port", "0"])


def test_main_runs_until_sigterm_and_removes_its_data(corba: Any) -> None:
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-c", MAIN, "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert f"omniNames answers at corbaloc:iiop:127.0.0.1:{port}/NameService" in line, line + proc.stderr.read()
    match = re.search(r"\(pid (\d+), data in (\S+)\)", line)
    assert match, line
    omninames_pid, data_dir = int(match[1]), Path(match[2])
    assert data_dir.is_dir() and _listening(port) == ["127.0.0.1"]
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(15) == 0
    assert not data_dir.exists()
    assert not Path(f"/proc/{omninames_pid}").exists()  # gone and reaped by main
    assert _listening(port) == []


def test_main_reports_an_omninames_that_dies(corba: Any) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-c", MAIN, "--port", str(free_port())], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stderr is not None
    line = proc.stdout.readline()
    os.kill(int(re.search(r"\(pid (\d+)", line)[1]), signal.SIGKILL)  # type: ignore[index]
    assert proc.wait(15) == 1
    assert "omniNames exited by itself" in proc.stderr.read()


def test_without_the_extra_one_line_names_it(tmp_path: Path) -> None:
    """An interpreter where omniORB cannot be imported (a None entry in sys.modules blocks an import)."""
    script = (
        "import sys; sys.modules['omniORB'] = None; sys.modules['jeteve_omniorb'] = None\n"
        "import argparse; from rtcpy.corba import nameserver, CorbaUnavailable, require\n"
        "try:\n    require()\nexcept CorbaUnavailable as e:\n    print('REQUIRE', e)\n"
        "import rtcpy.corba._omniorb as o; o.tool = lambda name: require()\n"
        "p = argparse.ArgumentParser(); nameserver.add_arguments(p); sys.exit(nameserver.main(p.parse_args([])))\n"
    )
    started = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert time.monotonic() - started < 60
    assert proc.returncode == 1
    assert "REQUIRE CORBA support needs omniORB, which comes with the 'corba' extra: pip install 'rtcpy[corba]'" in (
        proc.stdout
    )
    assert proc.stderr.strip().count("\n") == 0 and "pip install 'rtcpy[corba]'" in proc.stderr  # one line


def test_the_put_timing_reference_runs() -> None:
    """The bench's reference hop (tests/corba/put_timing.py) still works; counts only, no timing asserted."""
    proc = subprocess.run(
        [sys.executable, "-m", "tests.corba.put_timing", "-n", "20"], capture_output=True, text=True, timeout=60,
        cwd=Path(__file__).resolve().parents[2],
    )
    assert proc.returncode == 0, proc.stderr
    assert "20 calls" in proc.stdout and re.search(r"put: +median [\d.]+ ms, p99 [\d.]+ ms", proc.stdout)


def test_the_cli_verb_runs_omninames_until_sigterm(corba: Any) -> None:
    """`rtcpy nameserver --port N`: one line with the corbaloc, then until SIGTERM; exit 0; bad ports refused."""
    import subprocess
    import sys

    port = free_port()
    p = subprocess.Popen([sys.executable, "-m", "rtcpy", "nameserver", "--port", str(port)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout is not None
        line = p.stdout.readline()
        assert f"omniNames answers at corbaloc:iiop:127.0.0.1:{port}/NameService" in line, line
    finally:
        p.terminate()
        assert p.wait(20) == 0
    bad = subprocess.run([sys.executable, "-m", "rtcpy", "nameserver", "--port", "70000"], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and "port must be within 1..65535" in bad.stderr
