"""What `pip install rtcpy` puts on a machine: the repository's components/ and idl_types/ under names no other
distribution uses (rtcpy_components, rtcpy_idl), every package of the tree and nothing else, and entry points
that resolve (issue 8: a generic top-level `components` would overwrite another project's)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
import zipfile
from importlib.metadata import entry_points
from pathlib import Path

from .conftest import ROOT

MAPPED = {"components": "rtcpy_components", "idl_types": "rtcpy_idl"}


def tree_packages() -> set[str]:
    """Every folder with an __init__.py under rtcpy/, components/ and idl_types/, by its installed name."""
    names = set()
    for top in ("rtcpy", *MAPPED):
        for init in (ROOT / top).rglob("__init__.py"):
            parts = list(init.parent.relative_to(ROOT).parts)
            parts[0] = MAPPED.get(parts[0], parts[0])
            names.add(".".join(parts))
    return names


def test_the_package_list_is_the_tree() -> None:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert set(config["packages"]) == tree_packages()
    assert config["package-dir"] == {v: k for k, v in MAPPED.items()}


def test_entry_points_name_installed_modules() -> None:
    found = {ep.name: ep for ep in entry_points(group="rtcpy.components")}
    assert {"LRFCapture_URG", "Urg_to_Obstacles", "ObstacleMonitor", "CollisionDetection", "ObstacleAvoidance"} <= set(
        found
    )
    for ep in found.values():
        assert ep.value.split(".")[0] == "rtcpy_components", ep
        assert isinstance(ep.load(), type)


def test_the_wheel_installs_three_top_level_packages(tmp_path: Path) -> None:
    """Built from the tree: rtcpy, rtcpy_components and rtcpy_idl (with the IDL files and py.typed), no
    `components` and no `idl_types`."""
    tree = tmp_path / "tree"  # a copy: setuptools builds in the tree, where a stale build/ could add old files
    tree.mkdir()
    shutil.copy(ROOT / "pyproject.toml", tree)
    shutil.copy(ROOT / "README.md", tree)
    for folder in ("rtcpy", *MAPPED):
        shutil.copytree(ROOT / folder, tree / folder, ignore=shutil.ignore_patterns("__pycache__"))
    pip = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(tmp_path), str(tree)]
    built = subprocess.run(pip, capture_output=True, text=True, check=False)
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = tmp_path.glob("rtcpy-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert tops == {"rtcpy", "rtcpy_components", "rtcpy_idl"}
    assert {f"rtcpy_idl/idl/{p.name}" for p in (ROOT / "idl_types" / "idl").glob("*.idl")} <= set(names)
    assert {"rtcpy_idl/py.typed", "rtcpy_components/py.typed", "rtcpy_components/hokuyo/scip.py"} <= set(names)
