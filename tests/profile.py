"""Totals per test module of a profiled run (`RTCPY_PROFILE=DIR pytest ...`, tests/conftest.py): the CPU [s] of
the test processes and of the processes they started, wall and idle (wall - CPU) [s], sorted by CPU.

    python -m tests.profile DIR [N]     # the N modules of most CPU (all by default)
"""

from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from pathlib import Path

MAX_LINE = 4096  # [bytes] a line of the profile (one test); longer lines are not ours and are skipped


def load(directory: Path, run: str | None = None) -> list[dict[str, object]]:
    """Every test line of every worker's file below `directory` (of the run named `run`, else of every run).
    A line that is too long, not JSON or without finite figures (a killed worker's last) is skipped."""
    rows = []
    for path in sorted(directory.glob(f"{run}-*.jsonl" if run else "*.jsonl")):
        with path.open(errors="replace") as f:
            for line in f:
                if len(line) > MAX_LINE:
                    continue
                try:
                    row = json.loads(line)
                    figures = ("wall", "self", "children")
                    ok = isinstance(row, dict) and all(math.isfinite(float(row[k])) for k in figures)
                except (ValueError, TypeError, KeyError):
                    continue
                if ok and "id" in row:
                    rows.append(row)
    return rows


def per_module(rows: list[dict[str, object]]) -> dict[str, dict[str, float]]:
    """{module: {tests, wall, self, children, cpu, idle}} summed over its tests."""
    out: dict[str, dict[str, float]] = defaultdict(lambda: dict.fromkeys(("tests", "wall", "self", "children"), 0.0))
    for row in rows:
        m = out[str(row["id"]).split("::")[0]]
        m["tests"] += 1
        for k in ("wall", "self", "children"):
            m[k] += float(row[k])  # type: ignore[arg-type]
    for m in out.values():
        m["cpu"] = m["self"] + m["children"]
        m["idle"] = max(0.0, m["wall"] - m["cpu"])
    return dict(out)


def table(modules: dict[str, dict[str, float]], limit: int | None = None) -> str:
    """The modules by CPU, most first, with a total line."""
    lines = [f"{'module':<46} {'tests':>5} {'cpu':>7} {'self':>7} {'child':>7} {'wall':>7} {'idle':>7}"]
    ranked = sorted(modules.items(), key=lambda kv: -kv[1]["cpu"])
    for name, m in ranked[:limit]:
        lines.append(f"{name:<46} {int(m['tests']):>5} {m['cpu']:7.1f} {m['self']:7.1f} {m['children']:7.1f}"
                     f" {m['wall']:7.1f} {m['idle']:7.1f}")  # fmt: skip
    total = {k: sum(m[k] for m in modules.values()) for k in ("tests", "cpu", "self", "children", "wall", "idle")}
    lines.append(f"{'total':<46} {int(total['tests']):>5} {total['cpu']:7.1f} {total['self']:7.1f}"
                 f" {total['children']:7.1f} {total['wall']:7.1f} {total['idle']:7.1f}")  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    print(table(per_module(load(Path(sys.argv[1]))), int(sys.argv[2]) if len(sys.argv) > 2 else None))
