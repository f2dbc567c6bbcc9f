"""rtcpy: RT-Components on asyncio, with OpenRTM-aist's semantics and Python's manners.

The public API is this list; the modules behind it are private (`_component`, `_ports`, ...).

OpenRTM name → rtcpy name: `DataFlowComponentBase` → `DataFlowComponent`, `onExecute` → `on_execute`,
`InPort`/`OutPort` → `InPort`/`OutPort`, `isNew` → `is_new`, `CorbaPort` + provider/consumer →
`ServiceProvider` / `ServiceConsumer`, `PeriodicExecutionContext` → `PeriodicExecutionContext`,
`ExtTrigExecutionContext` → `SteppedExecutionContext`, `ConfigAdmin` → `ConfigurationSets`.
"""

from . import cdr
from ._config.params import ConfigModel, ParameterInfo, describe_parameters, param
from ._config.properties import RtcConf, read_properties, read_rtc_conf
from ._config.sets import ConfigurationError, ConfigurationSets, Constraint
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
from ._system.yaml import SourceError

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
