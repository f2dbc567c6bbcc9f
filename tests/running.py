"""One way for a test to have a system running in its own process (`rtcpy run FILE --headless ...`): the
recorder's, the view's and the browser's tests all start one, and stop it the same way (SIGINT, as Ctrl-C).

`running_system` waits until the system's control socket says it runs (and, with ``--view``, for the page's
address), keeps reading the child's stderr in a thread (a full pipe would stall the child) and gives the
environment that reaches it (its own control directory) for the `rtcpy` commands a test runs against it."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from rtcpy._front.client import ControlError, request, socket_path

from . import zygote

ROOT = Path(__file__).resolve().parents[1]
START = 60.0  # [s] of real time for the system to answer (a loaded CI machine)


@dataclass
class Running:
    process: subprocess.Popen[str]
    env: dict[str, str]
    socket: Path
    url: str | None = None  # the page's address, with --view
    stderr: list[str] = field(default_factory=list)  # what the child said so far


def child_env(ctl: Path) -> dict[str, str]:
    """The environment of a child `rtcpy`: this tree, and the control directory `ctl` (created, 0700)."""
    ctl.mkdir(mode=0o700, parents=True, exist_ok=True)
    return {**os.environ, "PYTHONPATH": str(ROOT), "RTCPY_CONTROL_DIR": str(ctl)}


def slow_crossing(directory: Path) -> list[str]:
    """`--set` arguments giving the avoid system configs/worlds/default.yaml with its person crossing from the
    start at 0.02 m/s (2.6 m in 130 s) instead of at 4-9.2 s: a test that sees the person walk passes whenever
    it runs within the fixture's life, not only in those 5 s (under load, tests ran later and failed)."""
    import yaml

    world = yaml.safe_load((ROOT / "configs" / "worlds" / "default.yaml").read_text())
    for m in world["movers"]:
        m.update(speed=0.02, start_time=0.0)
    path = directory / "slow_crossing.yaml"
    path.write_text(yaml.safe_dump(world))
    return ["--set", f"Simulator0.world={path}", "--set", f"PathFollower0.world={path}"]


def _system_name(system: Path) -> str:
    for line in system.read_text().splitlines():
        m = re.match(r"name:\s*(\S+)", line)
        if m:
            return m.group(1)
    raise AssertionError(f"{system} has no name: line")


@contextlib.contextmanager
def running_system(system: Path, ctl: Path, *args: str) -> Iterator[Running]:
    """`rtcpy run SYSTEM --headless ARGS` with control directory `ctl`, until the block ends (module docstring)."""
    env = child_env(ctl)
    p = subprocess.Popen(
        zygote.command("run", str(system), "--headless", *args),
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stderr is not None
    run = Running(p, env, socket_path(_system_name(system), ctl))
    try:
        threading.Thread(target=lambda: run.stderr.extend(p.stderr or ()), daemon=True).start()
        deadline = time.monotonic() + START
        while "--view" in args and run.url is None:  # read by the thread: a child that stalls cannot hang this
            m = re.search(r"rtcpy view: (http://127\.0\.0\.1:\d+/)", "".join(run.stderr))
            run.url = m.group(1) if m else None
            ended = "rtcpy run ended before printing the view's address:\n"
            assert run.url is not None or p.poll() is None, ended + "".join(run.stderr)
            assert run.url is not None or time.monotonic() < deadline, f"no view address within {START:g} s"
            time.sleep(0.05)
        while True:
            try:
                if request(run.socket, {"verb": "ping"}, timeout=5)["phase"] == "running":
                    break
            except (ControlError, OSError):
                pass
            assert p.poll() is None, "rtcpy run ended:\n" + "".join(run.stderr)
            assert time.monotonic() < deadline, f"the system did not answer within {START:g} s"
            time.sleep(0.1)
        yield run
    finally:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
