"""rtcpy: RT-Components on asyncio, with OpenRTM-aist's semantics and Python's manners.

The public API is this list; the modules behind it are private (`_component`, `_ports`, ...).

OpenRTM name → rtcpy name: `DataFlowComponentBase` → `DataFlowComponent`, `onExecute` → `on_execute`,
`InPort`/`OutPort` → `InPort`/`OutPort`, `isNew` → `is_new`, `CorbaPort` + provider/consumer →
`ServiceProvider` / `ServiceConsumer`, `PeriodicExecutionContext` → `PeriodicExecutionContext`,
`ExtTrigExecutionContext` → `SteppedExecutionContext`, `ConfigAdmin` → `ConfigurationSets`.

The names are imported on first use (PEP 562), so `rtcpy ls` and the other control verbs start without
loading numpy, pydantic or the framework: the client needs a socket and JSON.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from . import cdr
    from ._config.params import ConfigModel, ParameterInfo, describe_parameters, param
    from ._config.properties import RtcConf, read_properties, read_rtc_conf
    from ._config.sets import ConfigurationError, ConfigurationSets, Constraint
    from ._config.yaml import SourceError
    from ._core.clock import VirtualClockEventLoop, is_virtual, run, timestamp
    from ._core.component import DataFlowComponent, LifeCycleState, ReturnCode, StateError
    from ._core.context import ContextStats, ExecutionContext, PeriodicExecutionContext, SteppedExecutionContext
    from ._core.paths import control_dir, expand, runtime_dir
    from ._ports.connector import Connector, InHalf, OutHalf
    from ._ports.listeners import Listener, Observer
    from ._ports.ports import InPort, OutPort, PortError, connect, disconnect
    from ._ports.profile import BufferPolicy, ConnectorProfile, PropertyError
    from ._ports.services import (
        ServiceConsumer,
        ServiceError,
        ServiceNotConnectedError,
        ServiceProvider,
        connect_service,
    )
    from ._ports.stats import ConnectorStats
    from ._ports.transports import Transport, register_transport
    from ._system.build import System, component_types, load_system

__all__ = [
    "BufferPolicy",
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
    "InHalf",
    "InPort",
    "LifeCycleState",
    "Listener",
    "Observer",
    "OutHalf",
    "OutPort",
    "ParameterInfo",
    "PeriodicExecutionContext",
    "PortError",
    "PropertyError",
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
    "Transport",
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
    "register_transport",
    "run",
    "runtime_dir",
    "timestamp",
]

_LAZY: dict[str, str] = {
    "BufferPolicy": "._ports.profile",
    "ConfigModel": "._config.params",
    "ConfigurationError": "._config.sets",
    "ConfigurationSets": "._config.sets",
    "Connector": "._ports.connector",
    "ConnectorProfile": "._ports.profile",
    "ConnectorStats": "._ports.stats",
    "Constraint": "._config.sets",
    "ContextStats": "._core.context",
    "DataFlowComponent": "._core.component",
    "ExecutionContext": "._core.context",
    "InHalf": "._ports.connector",
    "InPort": "._ports.ports",
    "LifeCycleState": "._core.component",
    "Listener": "._ports.listeners",
    "Observer": "._ports.listeners",
    "OutHalf": "._ports.connector",
    "OutPort": "._ports.ports",
    "ParameterInfo": "._config.params",
    "PeriodicExecutionContext": "._core.context",
    "PortError": "._ports.ports",
    "PropertyError": "._ports.profile",
    "ReturnCode": "._core.component",
    "RtcConf": "._config.properties",
    "ServiceConsumer": "._ports.services",
    "ServiceError": "._ports.services",
    "ServiceNotConnectedError": "._ports.services",
    "ServiceProvider": "._ports.services",
    "SourceError": "._config.yaml",
    "StateError": "._core.component",
    "SteppedExecutionContext": "._core.context",
    "System": "._system.build",
    "Transport": "._ports.transports",
    "VirtualClockEventLoop": "._core.clock",
    "cdr": ".cdr",
    "component_types": "._system.build",
    "connect": "._ports.ports",
    "connect_service": "._ports.services",
    "control_dir": "._core.paths",
    "describe_parameters": "._config.params",
    "disconnect": "._ports.ports",
    "expand": "._core.paths",
    "is_virtual": "._core.clock",
    "load_system": "._system.build",
    "param": "._config.params",
    "read_properties": "._config.properties",
    "read_rtc_conf": "._config.properties",
    "register_transport": "._ports.transports",
    "run": "._core.clock",
    "runtime_dir": "._core.paths",
    "timestamp": "._core.clock",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'rtcpy' has no attribute {name!r}")
    if module == "." + name:
        value: Any = importlib.import_module(module, __name__)
    else:
        value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
