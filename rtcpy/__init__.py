"""rtcpy: RT-Components on asyncio, with OpenRTM-aist's semantics and Python's manners.

The public API is this list; the modules behind it are private (`_component`, `_ports`, ...).

OpenRTM name → rtcpy name: `DataFlowComponentBase` → `DataFlowComponent`, `onExecute` → `on_execute`,
`InPort`/`OutPort` → `InPort`/`OutPort`, `isNew` → `is_new`, `CorbaPort` + provider/consumer →
`ServiceProvider` / `ServiceConsumer`, `PeriodicExecutionContext` → `PeriodicExecutionContext`,
`ExtTrigExecutionContext` → `SteppedExecutionContext`, `ConfigAdmin` → `ConfigurationSets`.
"""

from . import cdr
from ._clock import VirtualClockEventLoop, is_virtual, run, timestamp
from ._component import DataFlowComponent, LifeCycleState, ReturnCode, StateError
from ._config import ConfigModel, ConfigurationError, ConfigurationSets, Constraint
from ._connector import Connector, ConnectorProfile, ConnectorStats, InProcessConnector, Listener
from ._context import ContextStats, ExecutionContext, PeriodicExecutionContext, SteppedExecutionContext
from ._ports import InPort, OutPort, PortError, connect, disconnect
from ._properties import RtcConf, read_properties, read_rtc_conf
from ._services import (
    ServiceConsumer,
    ServiceError,
    ServiceNotConnectedError,
    ServiceProvider,
    connect_service,
)
from ._system import System, component_types, load_system
from ._yaml import SourceError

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
    "disconnect",
    "is_virtual",
    "load_system",
    "read_properties",
    "read_rtc_conf",
    "run",
    "timestamp",
]
