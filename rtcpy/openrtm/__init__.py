"""Migrating legacy OpenRTM-aist systems to rtcpy.

- `rtcpy import` (`importer.import_system`): RTSProfile + rtc.conf + component .conf → a system file;
- `type: openrtm:path/File.py` (`loader.load_component_file`): OpenRTM-aist-Python component files run
  unchanged on a facade of `OpenRTM_aist` / `RTC` backed by rtcpy (`facade.py`, `modules.py`, `idl.py`),
  each on a worker thread of its own (`worker.py`, `host.py`);
- `rtcpy export` (`exporter.export_profile`) and `cryo` (`exporter.system_to_spec`): back to RTSProfile.

Reading and writing RTSProfile needs `rtsprofile-aist` (the `openrtm` extra); running legacy component files
needs nothing beyond rtcpy. The walk-through is docs/migrating.md.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .exporter import export_profile, system_to_spec
    from .importer import ImportResult, import_system
    from .loader import LegacyLoadError, load_component_file

__all__ = [
    "ImportResult",
    "LegacyLoadError",
    "export_profile",
    "import_system",
    "load_component_file",
    "system_to_spec",
]

_LAZY = {
    "ImportResult": ".importer",
    "import_system": ".importer",
    "export_profile": ".exporter",
    "system_to_spec": ".exporter",
    "LegacyLoadError": ".loader",
    "load_component_file": ".loader",
}


def __getattr__(name: str) -> Any:
    import importlib

    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'rtcpy.openrtm' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value
