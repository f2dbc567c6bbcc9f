"""Where a component type named `module:Class` comes from: next to the system file, then the working
directory, then the installed packages.

`rtcpy run systems/my.yaml` with `type: mymod:Scaler` finds `systems/mymod.py` (or the package
`systems/mymod/`) as `python systems/my.py` would find a module beside the script: the directory that holds
it is put at the front of `sys.path`, so its own sibling imports work too. A type not found says where it
looked. Type names without a colon come from the `rtcpy.components` entry points (`component_types`).
"""

from __future__ import annotations

import importlib
import importlib.machinery
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["import_object", "search_path"]


def search_path(base_dir: Path | None) -> list[Path]:
    """The directories searched before the installed packages: the system file's, then the working one."""
    dirs = [base_dir.resolve()] if base_dir is not None else []
    cwd = Path.cwd().resolve()
    return dirs + ([cwd] if cwd not in dirs else [])


def import_object(ref: str, search: Sequence[Path] = ()) -> Any:
    """The object `module.sub:attr.inner`, its top-level package taken from the first of `search` that holds
    it (that directory then goes to the front of `sys.path`), else from the installed packages.

    Raises ImportError naming the directories looked in, or AttributeError naming the module's file."""
    module_name, colon, attr = ref.partition(":")
    if not colon or not module_name or not attr:
        raise ImportError(f"{ref!r} is not module:Class (e.g. mypkg.scaler:Scaler)")
    top = module_name.split(".")[0]
    if top not in sys.modules:
        for d in search:
            if importlib.machinery.PathFinder.find_spec(top, [str(d)]) is not None:
                if str(d) not in sys.path:
                    sys.path.insert(0, str(d))
                importlib.invalidate_caches()
                break
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as e:
        if e.name is None or not (module_name == e.name or module_name.startswith(e.name + ".")):
            raise ImportError(f"importing {module_name} for {ref!r} failed: {e}") from None
        where = ", ".join(str(d) for d in search)
        raise ImportError(
            f"No module named {e.name!r} for type {ref!r}: looked in {where + ', ' if where else ''}"
            "and the installed packages (sys.path)"
        ) from None
    obj: Any = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise AttributeError(
                f"{module_name} ({getattr(module, '__file__', '?')}) has no {attr!r} for type {ref!r}"
            ) from None
    return obj
