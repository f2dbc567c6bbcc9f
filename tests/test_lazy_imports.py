"""`rtcpy run` imports matplotlib only when it writes a plot and rich only when the live panel shows (issue 13:
start-up counts in the CPU of a run): read from `python -X importtime` of real runs."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def imported(tmp_path: Path, *args: str) -> set[str]:
    """The top-level packages a headless virtual-clock run of the demo imports."""
    command = [sys.executable, "-X", "importtime", "-m", "rtcpy", "run", str(ROOT / "systems" / "avoid.yaml")]
    command += ["--clock", "virtual", "--headless", "--set", f"Simulator0.urg_device={tmp_path}/urg"]
    command += ["--set", f"LRFCapture_URG0.device_port={tmp_path}/urg", *args]
    run = subprocess.run(
        command,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    lines = [line.split("|")[-1].strip() for line in run.stderr.splitlines() if line.startswith("import time:")]
    return {name.split(".")[0] for name in lines}


def test_a_headless_run_imports_neither_matplotlib_nor_rich(tmp_path: Path) -> None:
    packages = imported(tmp_path, "--duration", "1")
    assert "numpy" in packages  # the import log is read at all
    assert "matplotlib" not in packages and "rich" not in packages


def test_matplotlib_comes_with_the_plot(tmp_path: Path) -> None:
    packages = imported(tmp_path, "--duration", "1", "--report", str(tmp_path / "out"))
    assert "matplotlib" in packages and (tmp_path / "out" / "trajectory.png").is_file()
    assert "rich" not in packages


# -- the control verbs' client: a socket and JSON ------------------------------------------------------------
#: what a control verb must not import: the framework and its dependencies, and the standard library's
#: heavier parts that only other verbs need (asyncio brings ssl; tempfile and shutil bring bz2, lzma, random)
CLIENT_NEVER = ("numpy", "pydantic", "yaml", "asyncio", "ssl", "tempfile", "shutil", "bz2", "lzma", "random")
#: modules a control verb may import beyond those of a bare interpreter (`python -c pass`): argparse, json,
#: socket, pathlib and their dependencies, and the six rtcpy modules of the client (seven for `call`, which
#: routes a target by rtcpy._front.targets), about 65 on Python 3.11 (150 when the parser imported the migration
#: verbs' module, and with it asyncio and ssl)
CLIENT_MODULES = 75


def _imports(*args: str, env: dict[str, str] | None = None) -> list[str]:
    """Every module `python -X importtime ARGS` imports, in order."""
    r = subprocess.run([sys.executable, "-X", "importtime", *args], capture_output=True, text=True, env=env)
    return [line.split("|")[-1].strip() for line in r.stderr.splitlines() if line.startswith("import time:")]


@pytest.mark.parametrize("verb", [["ls"], ["cat", "X0"], ["conf", "X0", "list"], ["call", "X0.P", "op", "-1"]])
def test_a_control_verb_imports_a_socket_and_json_and_little_else(verb: list[str], tmp_path: Path) -> None:
    """Issue 13: a verb ≤ 150 ms wall, most of it was imports. Counted, not timed: the verb runs against no
    system (it says so and exits 1), having imported all it would have for one."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp_path))
    loaded = _imports("-m", "rtcpy", *verb, env=env)
    bare = set(_imports("-c", "pass"))
    assert "rtcpy._front.client" in loaded  # the log is read at all
    client = ["rtcpy", "rtcpy._core", "rtcpy._core.paths", "rtcpy._front", "rtcpy._front.client", "rtcpy.cli"]
    routes = ["rtcpy._front.targets"] if verb[0] == "call" else []
    assert sorted(m for m in loaded if m.startswith("rtcpy")) == sorted(client + routes)
    assert not [m for m in loaded if m.split(".")[0] in CLIENT_NEVER]
    extra = set(loaded) - bare
    assert len(extra) <= CLIENT_MODULES, sorted(extra)


def test_the_migration_verbs_still_parse(tmp_path: Path) -> None:
    """Their arguments are declared by openrtm.cli and corba.nameserver, which the parser imports only for them."""
    for verb in ("import", "export", "cryo", "nameserver"):
        r = subprocess.run([sys.executable, "-m", "rtcpy", verb, "--help"], capture_output=True, text=True)
        assert r.returncode == 0 and f"usage: rtcpy {verb}" in r.stdout, r.stderr
    r = subprocess.run([sys.executable, "-m", "rtcpy", "--help"], capture_output=True, text=True)
    assert all(v in r.stdout for v in ("nameserver", "import", "export", "cryo", "ls"))
