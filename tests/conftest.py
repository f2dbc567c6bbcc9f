from __future__ import annotations

import contextlib
import gc
import json
import os
import resource
import signal
import subprocess
import time
from collections.abc import Callable, Coroutine, Generator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

import rtcpy

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT.parent / "shared" / "fixtures"

# CI runs the property tests on hypothesis' fixed examples, so a run of main is the same run every time (a
# counterexample found on a developer's machine, where the search is random, becomes an @example); locally
# the search stays random to find new ones.
# Timing stays out of pass/fail: no per-example deadline and no "too slow" health check (both fail on a loaded
# two-core machine, which says nothing about the property).
settings.register_profile("rtcpy", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", parent=settings.get_profile("rtcpy"), derandomize=True, database=None, print_blob=True)
settings.load_profile("ci" if os.environ.get("CI") else "rtcpy")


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


# --- the test processes of `make test` (pytest -n 4 --dist loadgroup --no-loadscope-reorder) -------------------
# xdist's loadgroup hands out one test at a time, except the tests of a group, which go to one process together.
# A test that uses a fixture computed once per module (or class, or package) is put in its module's group, so
# that fixture is computed once, not once per process. The work is handed out longest first (LPT, list
# scheduling: the last test to start is a short one, so the processes finish within about one short test
# of each other): a test's expected cost is its setup + call + teardown time [s] in the last run on this
# machine (pytest's cache), else in tests/durations.json (for a fresh clone: the tests of 1 s or more of one
# loaded run; only their order matters; refresh it from .pytest_cache/v/rtcpy/durations), else UNKNOWN_DURATION.
# Real-time tests (real pty, real processes, CORBA peers) run beside the others, not in a serial pass after them:
# they mostly wait, and a serial pass would leave a core idle for their whole time.

SHARED_SCOPES = ("class", "module", "package")
DURATIONS_KEY = "rtcpy/durations"
DURATIONS_SEED = Path(__file__).with_name("durations.json")
DURATIONS_MAX_BYTES = 1 << 20
UNKNOWN_DURATION = 0.2  # [s] a test never measured: about the suite's mean
_measured: dict[str, float] = {}


def _shared_group(item: pytest.Item) -> str | None:
    """The group of a test that uses a fixture shared by several tests: its file (its folder for a package
    fixture); None if every fixture it uses is per test or per session."""
    info = getattr(item, "_fixtureinfo", None)
    scopes = {d.scope for defs in (info.name2fixturedefs.values() if info else ()) for d in defs}
    if not scopes & set(SHARED_SCOPES):
        return None
    path = item.nodeid.split("::")[0]
    return path.rsplit("/", 1)[0] if "package" in scopes else path


def _group_key(item: pytest.Item) -> str:
    """What xdist's loadgroup schedules as one unit: the test alone, or its xdist_group names."""
    names = sorted({str(m.args[0] if m.args else m.kwargs.get("name", "default"))
                    for m in item.iter_markers("xdist_group")})  # fmt: skip
    return "@" + "_".join(names) if names else item.nodeid


def _durations(raw: Any) -> dict[str, float]:
    """The entries of a {test id: seconds} mapping that are finite durations under an hour (a hand-edited or
    stale file orders nothing wrongly: the rest is ignored)."""
    if not isinstance(raw, dict):
        return {}
    return {k: float(v) for k, v in raw.items() if isinstance(v, int | float) and 0 <= v < 3600}


def _known_durations(config: pytest.Config) -> dict[str, float]:
    """[s] per test id: the checked-in seed (at most DURATIONS_MAX_BYTES), overridden by the last runs here."""
    known: dict[str, float] = {}
    with contextlib.suppress(OSError, ValueError), DURATIONS_SEED.open("rb") as f:
        known.update(_durations(json.loads(f.read(DURATIONS_MAX_BYTES))))
    cache = getattr(config, "cache", None)
    if cache is not None:
        known.update(_durations(cache.get(DURATIONS_KEY, {})))
    return known


def pytest_collection_finish(session: pytest.Session) -> None:
    """What collection built (the modules, the items, their parameters: alive for the whole run) is frozen out of
    the cyclic collector's reach, so its full collections look only at what the tests make: in one process,
    test_component_params, test_obstacle_components, test_geometry, test_scip and test_world spent 5.0 s in the
    collector (4.2 s in full collections), 2.1 s with it frozen."""
    gc.freeze()


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the tests of shared fixtures, then order the units longest first (every process sorts the same
    collection with the same numbers, so the processes agree on the order, as xdist requires)."""
    units: dict[str, list[pytest.Item]] = {}
    for item in items:
        group = _shared_group(item)
        if group is not None:
            item.add_marker(pytest.mark.xdist_group(group))
        units.setdefault(_group_key(item), []).append(item)
    known = _known_durations(config)
    cost = {key: sum(known.get(i.nodeid, UNKNOWN_DURATION) for i in unit) for key, unit in units.items()}
    items[:] = [item for key in sorted(units, key=lambda k: -cost[k]) for item in units[key]]
    config.stash[UNIT_COSTS] = cost


UNIT_COSTS = pytest.StashKey[dict[str, float]]()
"""The expected cost [s] of each unit of the collection, as ordered (tests/test_suite_order.py reads it)."""


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Add up each test's setup, call and teardown time (in the controller, from the workers' reports)."""
    _measured[report.nodeid] = _measured.get(report.nodeid, 0.0) + report.duration


def _save_durations(config: pytest.Config) -> None:
    """Keep this run's durations in pytest's cache for the next run's order (tests of files gone are dropped)."""
    cache = getattr(config, "cache", None)
    if cache is None or hasattr(config, "workerinput") or not _measured:
        return
    known = {k: v for k, v in _durations(cache.get(DURATIONS_KEY, {})).items() if (ROOT / k.split("::")[0]).exists()}
    known.update({k: round(v, 3) for k, v in _measured.items()})
    cache.set(DURATIONS_KEY, known)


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
    _save_durations(session.config)
    before = session.config.stash.get(_UNTRACKED, None)
    if before is None:
        return
    left = _untracked() - before
    if left:
        print(f"\ntests left files in the repository: {sorted(left)}")
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


_UNTRACKED = pytest.StashKey[set[str]]()


# --- where the suite's CPU and wall time go (RTCPY_PROFILE=DIR pytest ...) --------------------------------------
# Each process appends one JSON line per test to DIR/<run>-<worker>.jsonl: wall [s] from setup to teardown, the CPU
# [s] (user + sys) of the test process (every thread) and of the children it reaped in that time (the `rtcpy
# run`, omniNames and peer processes it started: counted when waited for, so a module fixture's child lands
# on the test whose teardown stops it; an `rtcpy run` forked from the test zygote, tests/zygote.py, is counted
# when the zygote reaps it), and idle = wall - CPU (real-time waits, or the other cores' work).
# The controller prints the totals per module at the end; `python -m tests.profile DIR` prints them again.

PROFILE_ENV = "RTCPY_PROFILE"
PROFILE_RUN_ENV = "RTCPY_PROFILE_RUN"  # (set by the controller: the files of one run)


def _cpu(who: int) -> float:
    """[s] user + sys CPU of this process (RUSAGE_SELF) or of its reaped children (RUSAGE_CHILDREN)."""
    r = resource.getrusage(who)
    return r.ru_utime + r.ru_stime


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Generator[None, None, None]:
    """Measure one test's setup + call + teardown (only under RTCPY_PROFILE: see above)."""
    directory = os.environ.get(PROFILE_ENV)
    if not directory:
        yield
        return
    from . import zygote

    t0, s0, c0 = time.monotonic(), _cpu(resource.RUSAGE_SELF), _cpu(resource.RUSAGE_CHILDREN) + zygote.forked_cpu()
    yield
    wall = time.monotonic() - t0
    own = _cpu(resource.RUSAGE_SELF) - s0
    children = _cpu(resource.RUSAGE_CHILDREN) + zygote.forked_cpu() - c0
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    line = {"id": item.nodeid, "wall": round(wall, 4), "self": round(own, 4), "children": round(children, 4)}
    Path(directory).mkdir(parents=True, exist_ok=True)
    with Path(directory, f"{os.environ.get(PROFILE_RUN_ENV, 'run')}-{worker}.jsonl").open("a") as f:
        f.write(json.dumps(line) + "\n")


def pytest_configure(config: pytest.Config) -> None:
    """SIGINT and SIGQUIT at their defaults in every test process: a shell's background job (`make test &` in a
    script) starts with both ignored, every child inherits that, and the tests stop their children with SIGINT
    (BW9: test_view's `rtcpy view` then never ended, left under init). Under RTCPY_PROFILE the controller names
    this run (inherited by the workers it starts), so a directory used again holds each run's files apart and
    the summary adds up this run only."""
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if signal.getsignal(signal.SIGQUIT) == signal.SIG_IGN:
        signal.signal(signal.SIGQUIT, signal.SIG_DFL)
    if os.environ.get(PROFILE_ENV) and not hasattr(config, "workerinput"):
        os.environ.setdefault(PROFILE_RUN_ENV, time.strftime("%Y%m%dT%H%M%S") + f"-{os.getpid()}")


def pytest_terminal_summary(terminalreporter: Any, config: pytest.Config) -> None:
    """Under RTCPY_PROFILE, the per-module table of tests/profile.py (controller only)."""
    directory = os.environ.get(PROFILE_ENV)
    if directory and not hasattr(config, "workerinput"):
        from .profile import load, per_module, table

        terminalreporter.write_line(table(per_module(load(Path(directory), os.environ.get(PROFILE_RUN_ENV)))))
