from __future__ import annotations

import os
import subprocess
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

import rtcpy

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT.parent / "shared" / "fixtures"

# CI runs the property tests on hypothesis' fixed examples, so a run of main is the same run every time (a
# counterexample found on a developer's machine, where the search is random, becomes an @example); locally
# the search stays random to find new ones.
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


@pytest.fixture
def vrun() -> Callable[[Coroutine[Any, Any, Any]], Any]:
    """Run a coroutine on a fresh virtual clock."""
    return lambda coro: rtcpy.run(coro, clock="virtual")


@pytest.fixture(autouse=True)
def _control_dir(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RTCPY_CONTROL_DIR", str(tmp_path_factory.mktemp("ctl")))


def fixture_path(*parts: str) -> Path:
    p = FIXTURES.joinpath(*parts)
    if not p.exists():
        if os.environ.get("CI"):  # CI lays shared/ beside the clone: a missing fixture is a failure there
            pytest.fail(f"shared fixture {p} is missing")
        pytest.skip(f"shared fixture {p} is not laid out here")
    return p


# --- CORBA (the `corba` extra) --------------------------------------------------------------------------------
# Tests that need omniORB ask for the `corba` fixture (or `name_server`). Without the extra they are skipped with
# the line below; under CI a missing extra is a failure, since `make test` installs it.

CORBA_EXTRA_MISSING = "CORBA tests need the corba extra: pip install -e '.[test,corba]'"


def require_corba() -> None:
    """Skip (fail under CI) unless omniORB, omniidl and the RTC stubs are installed."""
    from rtcpy.corba import CorbaUnavailable, require

    try:
        require()
    except CorbaUnavailable as e:
        if os.environ.get("CI"):
            pytest.fail(f"{CORBA_EXTRA_MISSING} ({e})")
        pytest.skip(CORBA_EXTRA_MISSING)


@pytest.fixture(scope="session")
def corba() -> Any:
    """The process's ORB (omniORB's cdrMarshal and every call need one), on loopback."""
    require_corba()
    from rtcpy.corba import orb

    return orb.orb()


def free_port() -> int:
    """A TCP port free on 127.0.0.1 just now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def name_server(corba: Any) -> Any:
    """A private omniNames on a free loopback port for the whole session, stopped (and its data removed) at
    the end."""
    from rtcpy.corba.nameserver import NameServer, NameServerError

    for attempt in range(3):  # a port taken between free_port() and omniNames' bind: try another
        server = NameServer(free_port())
        try:
            server.start()
            break
        except NameServerError:
            if attempt == 2:
                raise
    yield server
    server.stop()


def _untracked() -> set[str]:
    """Files in the repository that git does not know and does not ignore (empty outside a git checkout)."""
    done = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=all"],
                          capture_output=True, text=True, check=False)  # fmt: skip
    return {line[3:] for line in done.stdout.splitlines() if line.startswith("?? ")} if done.returncode == 0 else set()


def pytest_sessionstart(session: pytest.Session) -> None:
    """Note the repository's untracked files (in the controller process only under xdist)."""
    if not hasattr(session.config, "workerinput"):
        session.config.stash[_UNTRACKED] = _untracked()


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    """A test writes only below its tmp_path: a pty link named `mem:...` once appeared in the repository's root
    (a real-clock Simulator given a memory device name makes a link at that relative path). The run fails if
    the repository gained untracked files (judged once, by the controller, after every worker is done)."""
    before = session.config.stash.get(_UNTRACKED, None)
    if before is None:
        return
    left = _untracked() - before
    if left:
        print(f"\ntests left files in the repository: {sorted(left)}")
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


_UNTRACKED = pytest.StashKey[set[str]]()
