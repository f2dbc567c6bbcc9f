"""The README's component example is what the project promises a newcomer: it must pass the project's own mypy
and run."""

from __future__ import annotations

import re
import subprocess
import sys

from .conftest import ROOT


def _example() -> str:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    (example,) = [b for b in blocks if "class Scaler(DataFlowComponent)" in b]
    return example


def test_the_readme_component_passes_mypy_and_runs(tmp_path) -> None:
    f = tmp_path / "readme_scaler.py"
    f.write_text(_example())
    r = subprocess.run([sys.executable, "-m", "mypy", str(f)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    ns: dict[str, object] = {}
    exec(compile(_example(), str(f), "exec"), ns)
    from rtcpy import describe_parameters

    (gain,) = describe_parameters(ns["Scaler"].Config)  # type: ignore[attr-defined]
    assert gain.constraint == "-1000<=x<=1000" and gain.description
