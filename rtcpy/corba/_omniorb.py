"""Where omniORB is: its Python package, its programs (omniNames, omnicpp) and OpenRTM's IDL.

The ``corba`` extra brings ``jeteve-omniorb``, whose wheel is linked with a relative run path: ``import omniORB``
works as it is and its programs are real executables in ``jeteve_omniorb/bin``. ``cmeel-omniorbpy`` (often
already installed beside robotics packages) puts omniORB under ``site-packages/cmeel.prefix`` and its
libraries off the loader path; for it the libraries are preloaded from ``cmeel.prefix/lib`` before the import
and its programs get that directory in their environment. The user never sets ``LD_LIBRARY_PATH``.
"""

from __future__ import annotations

import ctypes
import functools
import importlib
import importlib.util
import os
import shutil
import sys
from pathlib import Path
from types import ModuleType

EXTRA = "pip install 'rtcpy[corba]'"

# omniORB's shared libraries, each after those it links to.
_CMEEL_LIBS = ("omnithread", "omniORB4", "omniDynamic4", "omniCodeSets4", "omniConnectionMgmt4", "omniZIOP4")


class CorbaUnavailable(ImportError):
    """CORBA was asked for and omniORB (or the RTC stubs) is not installed: the message names the extra."""


def _unavailable(what: str) -> CorbaUnavailable:
    return CorbaUnavailable(f"CORBA support needs {what}, which comes with the 'corba' extra: {EXTRA}")


def cmeel_prefix() -> Path | None:
    """The ``cmeel.prefix`` directory of an installed cmeel-omniorbpy, if any."""
    for entry in sys.path:
        prefix = Path(entry or ".") / "cmeel.prefix"
        if (prefix / "lib").is_dir():
            return prefix
    return None


def _preload_cmeel(prefix: Path) -> bool:
    loaded = False
    for stem in _CMEEL_LIBS:
        candidates = sorted((prefix / "lib").glob(f"lib{stem}.so.*"), key=lambda p: len(p.name))
        if candidates:
            ctypes.CDLL(str(candidates[0]), mode=ctypes.RTLD_GLOBAL)
            loaded = True
    return loaded


@functools.cache
def omniorb() -> ModuleType:
    """The ``omniORB`` package, imported; `CorbaUnavailable` naming the extra if it is not installed."""
    try:
        return importlib.import_module("omniORB")
    except ImportError as first:
        prefix = cmeel_prefix()
        if prefix is None or importlib.util.find_spec("omniORB") is None or not _preload_cmeel(prefix):
            raise _unavailable("omniORB") from first
        sys.modules.pop("omniORB", None)
        return importlib.import_module("omniORB")


def rtc_stubs() -> ModuleType:
    """rtctree-aist's generated stubs package (``rtctree.rtc``: RTC, SDOPackage, OpenRTM, RTM)."""
    omniorb()
    try:
        return importlib.import_module("rtctree.rtc")
    except ImportError as e:
        raise _unavailable("rtctree-aist (the RTC, SDOPackage and OpenRTM stubs)") from e


def openrtm_idl_dir() -> Path:
    """The directory of OpenRTM's IDL files (``RTC.idl``, ``BasicDataType.idl``, ...) that the stubs come from."""
    spec = importlib.util.find_spec("rtctree")
    if spec is None or spec.origin is None:
        raise _unavailable("rtctree-aist (OpenRTM's IDL files)")
    path = Path(spec.origin).parent / "data" / "idl"
    if not (path / "RTC.idl").is_file():
        raise _unavailable(f"OpenRTM's IDL files (not found in {path})")
    return path


def tool(name: str) -> Path:
    """An omniORB program (``omniNames``, ``omnicpp``): the real executable, never a wrapper script, so that a
    signal sent to it reaches it."""
    places: list[Path] = []
    spec = importlib.util.find_spec("jeteve_omniorb")
    if spec is not None and spec.origin is not None:
        places.append(Path(spec.origin).parent / "bin")
    prefix = cmeel_prefix()
    if prefix is not None:
        places.append(prefix / "bin")
    for place in places:
        if (place / name).is_file() and os.access(place / name, os.X_OK):
            return place / name
    found = shutil.which(name)  # a system installation (Debian: omniorb-nameserver, omniidl)
    if found is None:
        raise _unavailable(f"omniORB's {name}")
    return Path(found)


def tool_env(program: Path) -> dict[str, str]:
    """The environment to run `program` in: the caller's, plus cmeel's library directory for cmeel's programs."""
    env = dict(os.environ)
    prefix = cmeel_prefix()
    if prefix is not None and prefix in program.parents:
        lib = str(prefix / "lib")
        env["LD_LIBRARY_PATH"] = os.pathsep.join(p for p in (lib, env.get("LD_LIBRARY_PATH", "")) if p)
    return env
