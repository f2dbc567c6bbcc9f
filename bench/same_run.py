"""Whether this tree runs the default world as another tree does: `python -m bench.same_run REF` runs
systems/avoid.yaml to the goal on the virtual clock with this tree and with the source tree REF (a checkout or
`git archive` of main, say), and compares the stop line's virtual time, report.json's collisions, stops and
counters, and trajectory.csv byte for byte. Exit status 0 when all are the same.

REF's packages are put first on PYTHONPATH (`rtcpy`, and `components/` and `idl_types/` under their installed
names `rtcpy_components`, `rtcpy_idl`, as symlinks in a temporary directory), so the same interpreter and
installed dependencies run both trees; the entry points resolve to REF's modules by name."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
STOPPED = re.compile(r"stopped \((?P<why>[^)]*)\) after (?P<sim>[\d.]+) s of virtual time")
KEYS = (
    "sim_time_s",
    "collisions",
    "min_clearance_m",
    "stops",
    "stops_total",
    "stale_commands",
    "halted",
    "urg_scans_sent",
    "urg_blind",
    "states",
    "avoidance",
    "reached_goal",
    "events",
)


def overlay(tree: Path, pkgs: Path) -> str:
    """A directory `pkgs` (made here) whose `rtcpy`, `rtcpy_components` and `rtcpy_idl` are the source tree
    `tree`'s, for PYTHONPATH: the installed interpreter then imports that tree's packages by their names."""
    pkgs.mkdir()
    for name, sub in (("rtcpy", "rtcpy"), ("rtcpy_components", "components"), ("rtcpy_idl", "idl_types")):
        (pkgs / name).symlink_to(Path(tree).resolve() / sub)
    return str(pkgs)


def run(tree: Path | None, out: Path) -> dict[str, Any]:
    """One run to the goal (this tree when `tree` is None); what it said and wrote."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(out / "ctl"))
    if tree is not None:
        env["PYTHONPATH"] = overlay(tree, out / "pkgs")
    command = [sys.executable, "-m", "rtcpy", "run", str(ROOT / "systems" / "avoid.yaml"), "--clock", "virtual",
               "--until", "goal", "--duration", "300", "--headless", "--report", str(out / "report")]  # fmt: skip
    done = subprocess.run(command, env=env, capture_output=True, text=True, cwd=out)
    m = STOPPED.search(done.stderr)
    if m is None:
        raise SystemExit(f"no stop line from {tree or ROOT}:\n{done.stderr[-2000:]}")
    report = json.loads((out / "report" / "report.json").read_text())
    return {
        "why": m["why"],
        "sim_s": m["sim"],
        "report": {k: report.get(k) for k in KEYS},
        "trajectory": (out / "report" / "trajectory.csv").read_bytes(),
    }


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print(__doc__)
        return 2
    ref = Path(argv[0]).resolve()
    with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b:
        ours, theirs = run(None, Path(a)), run(ref, Path(b))
    same = True
    for key in ("why", "sim_s", "report"):
        ok = ours[key] == theirs[key]
        same &= ok
        print(f"{key:<10} {'same' if ok else 'DIFFERENT'}: {ours[key]}" + ("" if ok else f" vs {theirs[key]}"))
    ok = ours["trajectory"] == theirs["trajectory"]
    same &= ok
    rows = ours["trajectory"].count(b"\n") - 1
    print(f"trajectory {'byte-identical' if ok else 'DIFFERENT'} ({rows} rows, {len(ours['trajectory'])} bytes)")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
