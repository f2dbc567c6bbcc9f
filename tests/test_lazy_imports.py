"""`rtcpy run` imports matplotlib only when it writes a plot and rich only when the live panel shows (issue 13:
start-up counts in the CPU of a run): read from `python -X importtime` of real runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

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
