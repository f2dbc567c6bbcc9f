"""Fixtures for the CORBA tests: real rtshell verbs, and OpenRTM-style peers (`peer.py`) in their own processes.

The session's private omniNames is the `name_server` fixture of ``tests/conftest.py``.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import os
import queue
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from .. import zygote

ROOT = Path(__file__).resolve().parents[2]

# rtshell-aist 4.2.10 calls inspect.getargspec, gone in Python 3.11: the one-line alias, for the tests only.
# Its rtexit also does a bare `import RTC` (OpenRTM-aist-Python's stubs, absent here) and uses nothing of it:
# rtctree's RTC module stands in.
RTSHELL = (
    "import importlib, inspect, sys; "
    "inspect.getargspec = lambda f: inspect.getfullargspec(f)[:4]; "
    "import rtctree.rtc.RTC; sys.modules.setdefault('RTC', rtctree.rtc.RTC); "
    "verb = sys.argv.pop(1); sys.argv[0] = verb; "
    "sys.exit(importlib.import_module('rtshell.' + verb).main())"
)
RTSHELL_TIMEOUT = 60.0  # [s] one verb; they take about 0.15 s here
PEER_START_TIMEOUT = 30.0  # [s] until a peer prints READY


@pytest.fixture
def rtshell(name_server: Any) -> Callable[..., subprocess.CompletedProcess[str]]:
    """Run one rtshell verb (``rtshell("rtls", "-l", path)``) against the session's name server."""

    def run(verb: str, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        env = dict(os.environ, RTCTREE_NAMESERVERS=name_server.endpoint)
        proc = subprocess.run(
            [sys.executable, "-c", RTSHELL, verb, *args],
            capture_output=True,
            text=True,
            timeout=RTSHELL_TIMEOUT,
            env=env,
            cwd=ROOT,
        )
        if check and proc.returncode != 0:
            raise AssertionError(f"{verb} {' '.join(args)} exited {proc.returncode}:\n{proc.stdout}\n{proc.stderr}")
        return proc

    return run


class PeerProcess:
    """One `peer.py` process; its JSON events gathered by a reader thread."""

    def __init__(self, name: str, name_server: Any, *extra: str) -> None:
        self.name = name
        self.name_server = name_server
        self.path = f"/{name_server.endpoint}/{name}.rtc"
        self.events: list[dict[str, Any]] = []
        self._lines: queue.Queue[str] = queue.Queue()
        self._changed = threading.Condition()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.corba.peer", "--name", name, "--nameserver", name_server.endpoint, *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        self._stderr: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=lambda: self._stderr.extend(self.proc.stderr or ()), daemon=True).start()
        try:
            first = self._lines.get(timeout=PEER_START_TIMEOUT)
        except queue.Empty:
            self.kill()
            raise AssertionError(f"peer {name} did not start: {''.join(self._stderr)}") from None
        assert first.startswith(f"READY {name} IOR:"), first + "".join(self._stderr)
        self.ior = first.split()[2]

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.startswith("READY"):
                self._lines.put(line)
                continue
            with self._changed:
                self.events.append(json.loads(line))
                self._changed.notify_all()

    def of(self, event: str, **match: Any) -> list[dict[str, Any]]:
        with self._changed:
            return [e for e in self.events if e["event"] == event and all(e.get(k) == v for k, v in match.items())]

    def wait_for(self, event: str, count: int = 1, timeout: float = 10.0, **match: Any) -> list[dict[str, Any]]:
        """The first `count` events of a kind (with the given fields), waiting up to `timeout` [s] for them."""
        deadline = time.monotonic() + timeout
        with self._changed:
            while len(found := self.of(event, **match)) < count:
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None:
                    raise AssertionError(
                        f"{self.name}: {len(found)} of {count} {event!r} events {match} in {timeout} s; "
                        f"last events {self.events[-5:]}; stderr {''.join(self._stderr)[-2000:]}"
                    )
                self._changed.wait(min(left, 0.2))
            return found[:count]

    def ref(self) -> Any:
        """The component's object reference, in the test process."""
        from rtcpy.corba import orb, stubs

        stubs.openrtm()
        return orb.orb().string_to_object(self.ior)._narrow(stubs.openrtm().RTC.RTObject)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()

    def stop(self) -> None:
        """exit() if it still answers, else kill; then make sure its binding is gone."""
        if self.proc.poll() is None:
            try:
                self.ref().exit()
                self.proc.wait(10)
            except Exception:
                self.kill()
        self.unbind()

    def unbind(self) -> None:
        import CosNaming
        from omniORB import CORBA

        from rtcpy.corba import orb

        root = orb.orb().string_to_object(self.name_server.corbaloc)._narrow(CosNaming.NamingContext)
        with contextlib.suppress(CosNaming.NamingContext.NotFound, CORBA.Exception):
            root.unbind([CosNaming.NameComponent(self.name, "rtc")])


_serial = itertools.count()


@pytest.fixture
def peers(name_server: Any) -> Iterator[Callable[..., PeerProcess]]:
    """``peers("A", "--activate")`` starts a peer named uniquely (``A<n>``); all are stopped at the end."""
    started: list[PeerProcess] = []

    def start(prefix: str, *extra: str) -> PeerProcess:
        p = PeerProcess(f"{prefix}{next(_serial)}", name_server, *extra)
        started.append(p)
        return p

    def named(name: str, *extra: str) -> PeerProcess:
        """A peer bound under exactly this name (a system file names it)."""
        p = PeerProcess(name, name_server, *extra)
        started.append(p)
        return p

    start.named = named  # type: ignore[attr-defined]
    yield start
    for p in started:
        p.stop()


# --- rtcpy run with a corba: section -------------------------------------------------------------------------
RUN_START_TIMEOUT = 60.0  # [s] until every instance is bound (the first run compiles the IDL stubs)


class RunProcess:
    """One ``rtcpy run --headless FILE``; its log lines gathered by a reader thread."""

    def __init__(self, file: Path) -> None:
        self.lines: list[str] = []
        self._new: queue.Queue[str] = queue.Queue()
        self.proc = subprocess.Popen(
            zygote.command("run", "--headless", str(file)),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
            env=dict(os.environ),
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append(line)
            self._new.put(line)

    def wait_for(self, pattern: str, count: int = 1, timeout: float = RUN_START_TIMEOUT) -> None:
        deadline = time.monotonic() + timeout
        rx = re.compile(pattern)
        while sum(bool(rx.search(x)) for x in self.lines) < count:
            left = deadline - time.monotonic()
            if left <= 0 or (self.proc.poll() is not None and self._new.empty()):
                raise AssertionError(f"{pattern!r} x{count} not logged; log:\n{''.join(self.lines)[-4000:]}")
            with contextlib.suppress(queue.Empty):
                self._new.get(timeout=min(left, 0.5))

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            return self.proc.wait(20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()


def pipeline_file(
    tmp_path: Path, name: str, nameserver: str, extra: str = "", suffix: str = "0", ids: bool = False
) -> Path:
    """systems/examples/pipeline.yaml (Source0 → Scaler0 → Recorder0) with a corba: section; `suffix`
    renames the instances (Source<suffix>, ...) so that two processes do not take each other's names."""
    src = ROOT / "systems" / "examples"
    (tmp_path / "scaler.conf").write_text((src / "scaler.conf").read_text())
    text = (src / "pipeline.yaml").read_text().replace("name: pipeline", f"name: {name}")
    for inst in ("Source", "Scaler", "Recorder"):
        text = text.replace(f"{inst}0", f"{inst}{suffix}")
    if ids:
        text = text.replace("to: Scaler0.inp}", "to: Scaler0.inp, id: source-scaler}")
        text = text.replace("buffer_length: 1}}", "buffer_length: 1}, id: scaler-recorder}")
    text += f"corba: {{nameservers: ['{nameserver}']{extra}}}\n"
    f = tmp_path / f"{name}.yaml"
    f.write_text(text)
    return f


@pytest.fixture
def running(tmp_path: Path, name_server: Any) -> Iterator[Callable[..., RunProcess]]:
    started: list[RunProcess] = []

    def start(
        name: str, nameserver: str | None = None, extra: str = "", suffix: str = "0", ids: bool = False
    ) -> RunProcess:
        r = RunProcess(pipeline_file(tmp_path, name, nameserver or name_server.endpoint, extra, suffix, ids))
        started.append(r)
        r.wait_for(r"CORBA: bound \w+\.rtc", count=3)
        return r

    yield start
    for r in started:
        r.stop()
