"""rtcpy: RT-Components on asyncio, with OpenRTM-aist's semantics and Python's manners.

The public API is this list; the modules behind it are private (`_component`, `_ports`, ...).

OpenRTM name → rtcpy name: `DataFlowComponentBase` → `DataFlowComponent`, `onExecute` → `on_execute`,
`InPort`/`OutPort` → `InPort`/`OutPort`, `isNew` → `is_new`, `CorbaPort` + provider/consumer →
`ServiceProvider` / `ServiceConsumer`, `PeriodicExecutionContext` → `PeriodicExecutionContext`,
`ExtTrigExecutionContext` → `SteppedExecutionContext`, `ConfigAdmin` → `ConfigurationSets`.

Imports are lazy (PEP 562): `import rtcpy` loads nothing until a name is used, so the command line's control
verbs, which need only a socket and JSON, start in milliseconds. `_WHERE` says which module holds each name.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from . import cdr
    from ._config.params import ConfigModel, ParameterInfo, describe_parameters, param
    from ._config.properties import RtcConf, read_properties, read_rtc_conf
    from ._config.sets import ConfigurationError, ConfigurationSets, Constraint
    from ._core.clock import VirtualClockEventLoop, is_virtual, run, timestamp
    from ._core.component import DataFlowComponent, LifeCycleState, ReturnCode, StateError
    from ._core.context import ContextStats, ExecutionContext, PeriodicExecutionContext, SteppedExecutionContext
    from ._core.paths import control_dir, expand, runtime_dir
    from ._ports.connector import Connector, ConnectorProfile, ConnectorStats, InProcessConnector, Listener
    from ._ports.ports import InPort, OutPort, PortError, connect, disconnect
    from ._ports.services import (
        ServiceConsumer,
        ServiceError,
        ServiceNotConnectedError,
        ServiceProvider,
        connect_service,
    )
    from ._system.build import System, component_types, load_system
    from ._system.yaml import SourceError

_WHERE: dict[str, str] = {
    **dict.fromkeys(("ConfigModel", "ParameterInfo", "describe_parameters", "param"), "._config.params"),
    **dict.fromkeys(("RtcConf", "read_properties", "read_rtc_conf"), "._config.properties"),
    **dict.fromkeys(("ConfigurationError", "ConfigurationSets", "Constraint"), "._config.sets"),
    **dict.fromkeys(("VirtualClockEventLoop", "is_virtual", "run", "timestamp"), "._core.clock"),
    **dict.fromkeys(("DataFlowComponent", "LifeCycleState", "ReturnCode", "StateError"), "._core.component"),
    **dict.fromkeys(
        ("ContextStats", "ExecutionContext", "PeriodicExecutionContext", "SteppedExecutionContext"), "._core.context"
    ),
    **dict.fromkeys(("control_dir", "expand", "runtime_dir"), "._core.paths"),
    **dict.fromkeys(
        ("Connector", "ConnectorProfile", "ConnectorStats", "InProcessConnector", "Listener"), "._ports.connector"
    ),
    **dict.fromkeys(("InPort", "OutPort", "PortError", "connect", "disconnect"), "._ports.ports"),
    **dict.fromkeys(
        ("ServiceConsumer", "ServiceError", "ServiceNotConnectedError", "ServiceProvider", "connect_service"),
        "._ports.services",
    ),
    **dict.fromkeys(("System", "component_types", "load_system"), "._system.build"),
    **dict.fromkeys(("SourceError",), "._system.yaml"),
}


def __getattr__(name: str) -> Any:
    if name == "cdr":
        value: Any = importlib.import_module(".cdr", __name__)
    elif name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name], __name__), name)
    else:
        raise AttributeError(f"module 'rtcpy' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "ConfigModel",
    "ConfigurationError",
    "ConfigurationSets",
    "Connector",
    "ConnectorProfile",
    "ConnectorStats",
    "Constraint",
    "ContextStats",
    "DataFlowComponent",
    "ExecutionContext",
    "InPort",
    "InProcessConnector",
    "LifeCycleState",
    "Listener",
    "OutPort",
    "ParameterInfo",
    "PeriodicExecutionContext",
    "PortError",
    "ReturnCode",
    "RtcConf",
    "ServiceConsumer",
    "ServiceError",
    "ServiceNotConnectedError",
    "ServiceProvider",
    "SourceError",
    "StateError",
    "SteppedExecutionContext",
    "System",
    "VirtualClockEventLoop",
    "cdr",
    "component_types",
    "connect",
    "connect_service",
    "control_dir",
    "describe_parameters",
    "disconnect",
    "expand",
    "is_virtual",
    "load_system",
    "param",
    "read_properties",
    "read_rtc_conf",
    "run",
    "runtime_dir",
    "timestamp",
]
