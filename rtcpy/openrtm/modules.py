"""The modules a legacy file imports, built once per process and never put in `sys.modules`: `OpenRTM_aist`,
the IDL modules (`RTC`, `IIS`, `_GlobalIDL` and their `__POA` servant modules) and the part of `omniORB`
component files touch (`from omniORB import CORBA`). The loader hands them to the file's own `import`
statements only (`loader.py`), so a real OpenRTM-aist installation elsewhere in the process is untouched.

A name a module lacks raises `FacadeError` naming the file:line that asked for it.
"""

from __future__ import annotations

import types
from functools import cache
from typing import Any

from rtcpy_idl import LRFInfo

from . import facade
from .facade import RETURN_CODES, unsupported
from .idl import legacy_types

__all__ = ["INTERFACES", "facade_modules", "interface_of"]

# IDL interfaces rtcpy knows, by the module omniidl puts them in (global-scope interfaces go to _GlobalIDL).
INTERFACES: dict[str, dict[str, Any]] = {"_GlobalIDL": {"LRFInfo": LRFInfo}}

_OPENRTM_AIST = (
    "ConnectorDataListener", "ConnectorDataListenerT", "ConnectorDataListenerType", "ConnectorInfo",
    "ConnectorListener", "ConnectorListenerStatus", "ConnectorListenerType", "CorbaConsumer", "CorbaPort",
    "DataFlowComponentBase", "Delete", "InPort", "Manager", "OutPort", "PortType", "Properties", "RingBuffer",
    "RTObject_impl", "normalize", "setTimestamp", "split", "stringTo", "toBool",
)  # fmt: skip


def _module(name: str, doc: str, attrs: dict[str, Any]) -> types.ModuleType:
    mod = types.ModuleType(name, doc)
    mod.__dict__.update(attrs)
    mod.__rtcpy_facade__ = True  # type: ignore[attr-defined]

    def missing(attr: str) -> Any:
        if attr.startswith("__"):
            raise AttributeError(attr)
        raise unsupported(f"{name}.{attr}")

    mod.__getattr__ = missing  # type: ignore[method-assign]
    return mod


def _stub(name: str, interface: Any, servant: bool) -> type:
    repo = f"IDL:{name}:1.0"
    kind = "servant base" if servant else "object reference"
    return type(name, (), {"__rtcpy_interface__": interface, "_NP_RepositoryId": repo, "__doc__": f"{name} {kind}"})


def interface_of(obj: Any) -> Any:
    """The rtcpy interface of a servant, a stub class or a consumer's interfaceType (None if unknown)."""
    return getattr(obj, "__rtcpy_interface__", None)


class _CorbaException(Exception):
    pass


@cache
def facade_modules() -> dict[str, types.ModuleType]:
    """Every module name a legacy file may import from the facade → its module object."""
    rtc: dict[str, Any] = dict(legacy_types("RTC"))
    rtc.update(RETURN_CODES)
    rtc["ReturnCode_t"] = facade.ReturnCode
    rtc.update(CREATED_STATE=0, INACTIVE_STATE=1, ACTIVE_STATE=2, ERROR_STATE=3, PERIODIC=0, EVENT_DRIVEN=1, OTHER=2)
    mods = {
        "OpenRTM_aist": _module(
            "OpenRTM_aist",
            "rtcpy's facade of OpenRTM-aist-Python (rtcpy.openrtm)",
            {n: getattr(facade, n) for n in _OPENRTM_AIST},
        ),
        "RTC": _module("RTC", "RTC IDL module: BasicDataType, ExtendedDataTypes, obstacles", rtc),
        "RTC__POA": _module("RTC__POA", "RTC servant module (no servants here)", {}),
        "IIS": _module("IIS", "IIS IDL module (mobility SWG common interface)", dict(legacy_types("IIS"))),
        "IIS__POA": _module("IIS__POA", "IIS servant module (no servants here)", {}),
    }
    for module, interfaces in INTERFACES.items():
        mods[module] = _module(module, f"{module} IDL module", {n: _stub(n, i, False) for n, i in interfaces.items()})
        mods[f"{module}__POA"] = _module(
            f"{module}__POA", f"{module} servant module", {n: _stub(n, i, True) for n, i in interfaces.items()}
        )
    exceptions = {
        n: type(n, (_CorbaException,), {})
        for n in ("SystemException", "UserException", "TRANSIENT", "COMM_FAILURE", "OBJECT_NOT_EXIST",
                  "BAD_PARAM", "BAD_OPERATION", "NO_IMPLEMENT", "TIMEOUT")
    }  # fmt: skip
    exceptions["Exception"] = _CorbaException
    corba = _module("CORBA", "omniORB's CORBA, the part component files use", exceptions)
    mods["omniORB"] = _module("omniORB", "the part of omniORB component files use", {"CORBA": corba})
    return mods
