"""omniidl for rtcpy: the include path (rtcpy_idl' IDL beside OpenRTM's) and Python stub generation.

OpenRTM's IDL (``RTC.idl``, ``BasicDataType.idl``, ...) is rtctree-aist's copy, the very files its stubs were
generated from, so our stubs and rtctree's agree on every repository id. Our IDL includes OpenRTM's files and
declares only what OpenRTM does not (``idl_types/idl/``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import rtcpy_idl

from ._omniorb import openrtm_idl_dir, tool, tool_env

#: rtcpy_idl' own IDL files.
IDL_DIR = Path(rtcpy_idl.__file__).resolve().parent / "idl"

#: OpenRTM's files whose Python stubs rtctree-aist ships, in the package ``rtctree.rtc``.
OPENRTM_STUB_FILES = (
    "BasicDataType",
    "ExtendedDataTypes",
    "InterfaceDataTypes",
    "SDOPackage",
    "RTC",
    "OpenRTM",
    "DataPort",
    "Manager",
    "Logger",
    "ComponentObserver",
    "ExtendedFsmService",
)

_OMNIIDL_MAIN = "import sys; from omniidl.main import main; sys.exit(main())"
_OUTPUT_LIMIT = 4000  # characters of omniidl's complaints kept in an error message


def include_dirs() -> list[Path]:
    """``-I`` directories for omniidl: ours first, then OpenRTM's."""
    return [IDL_DIR, openrtm_idl_dir()]


def our_idl_files() -> list[Path]:
    """rtcpy_idl' IDL files, sorted by name."""
    return sorted(IDL_DIR.glob("*.idl"))


def run_omniidl(args: Sequence[str], cwd: Path, timeout: float = 60.0) -> str:
    """Run omniidl with `args` (plus the include path) in `cwd`; its standard output, or RuntimeError with what
    it said. omniidl finds its preprocessor (omnicpp) on PATH, so omnicpp's directory is put first there."""
    env = tool_env(tool("omnicpp"))
    env["PATH"] = os.pathsep.join([str(tool("omnicpp").parent), env.get("PATH", "")])
    includes = [f"-I{d}" for d in include_dirs()]
    proc = subprocess.run(
        [sys.executable, "-c", _OMNIIDL_MAIN, *includes, *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    if proc.returncode != 0:
        said = (proc.stderr + proc.stdout).strip()[-_OUTPUT_LIMIT:]
        raise RuntimeError(f"omniidl {' '.join(args)} failed (exit {proc.returncode}):\n{said}")
    return proc.stdout


def generate_python(files: Sequence[Path], out_dir: Path, package: str) -> None:
    """Generate omniORBpy stubs of `files` into `out_dir` as the Python package `package`. The stubs of
    OpenRTM's files are not generated again: an ``#include`` of one of them imports rtctree-aist's."""
    externs = [f"-Wbextern={stem}:rtctree.rtc" for stem in OPENRTM_STUB_FILES]
    run_omniidl(["-bpython", f"-C{out_dir}", f"-Wbpackage={package}", *externs, *map(str, files)], cwd=out_dir)
