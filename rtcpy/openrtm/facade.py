"""The `OpenRTM_aist` surface component files use, as a thin facade over rtcpy's own API.

Every object here forwards to rtcpy: `InPort(name, data)` + `addInPort` is `DataFlowComponent.add_port(name,
rtcpy.InPort(T))` (T the rtcpy type of `data`, `idl.py`), `isNew()` is `is_new()`, `read()` is `read()` with
the datum converted once into a fresh legacy object (also copied into the bound data object, as OpenRTM's C++
does), `write()` converts the bound object into a fresh rtcpy value (copy on write), `bindParameter` is
`add_parameter` with the type of the bound variable, `CorbaPort` + `registerProvider` / `registerConsumer` +
`addPort` is a `ServiceProvider` / `ServiceConsumer`, `addConnectorDataListener` is `add_listener`.

These methods are called on the component's worker thread (`worker.py`); each one that touches a port goes
through `Worker.on_loop` / `to_loop`. The host component (`host.LegacyComponent`) does what needs rtcpy's
state; the objects here keep only what the legacy file handed them.

Anything OpenRTM has and this facade does not raises `FacadeError` (an AttributeError) naming the API and the
file:line of the legacy code that reached it; `scan.py` finds the same uses before anything runs.
"""

from __future__ import annotations

import logging
import math
import sys
import time as _time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from .. import cdr
from .._ports.listeners import Listener
from .idl import LegacyStruct, from_legacy, to_legacy
from .worker import current

log = logging.getLogger("rtcpy.openrtm")

__all__ = [
    "ConnectorDataListener",
    "ConnectorDataListenerT",
    "ConnectorDataListenerType",
    "ConnectorInfo",
    "ConnectorListener",
    "ConnectorListenerStatus",
    "ConnectorListenerType",
    "CorbaConsumer",
    "CorbaPort",
    "DataFlowComponentBase",
    "FacadeError",
    "InPort",
    "Manager",
    "OutPort",
    "Properties",
    "ReturnCode",
    "RingBuffer",
    "setTimestamp",
]

_HERE = str(Path(__file__).resolve().parent)


class FacadeError(AttributeError):
    """An OpenRTM API the facade does not provide, reached at run time (the message names file:line)."""


def caller() -> str:
    """`file:line` of the first frame outside rtcpy.openrtm (the legacy code that called)."""
    frame = sys._getframe(1)
    while frame is not None and frame.f_code.co_filename.startswith(_HERE):
        frame = frame.f_back  # type: ignore[assignment]
    return f"{frame.f_code.co_filename}:{frame.f_lineno}" if frame is not None else "?"


def unsupported(api: str) -> FacadeError:
    return FacadeError(
        f"{caller()}: {api} is not provided by rtcpy's OpenRTM-aist facade (docs/migrating.md lists what is)"
    )


class _Guarded:
    """Attribute access on facade objects: a known OpenRTM name the facade lacks raises FacadeError."""

    _openrtm_api: frozenset[str] = frozenset()

    def __getattr__(self, name: str) -> Any:
        if name in type(self)._openrtm_api:
            raise unsupported(f"{type(self).__name__}.{name}")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")


# -- return codes (the RTC module re-exports them) -----------------------------------------------------------
class ReturnCode:
    """An item of `RTC::ReturnCode_t` (`RTC.RTC_OK`, ...): compares by identity, prints its name."""

    __slots__ = ("_n", "_v")

    def __init__(self, value: int, name: str) -> None:
        self._v, self._n = value, name

    def __repr__(self) -> str:
        return self._n

    __str__ = __repr__


RETURN_CODES = {
    n: ReturnCode(i, n)
    for i, n in enumerate(
        ("RTC_OK", "RTC_ERROR", "BAD_PARAMETER", "UNSUPPORTED", "OUT_OF_RESOURCES", "PRECONDITION_NOT_MET")
    )
}
RTC_OK = RETURN_CODES["RTC_OK"]


# -- Properties ------------------------------------------------------------------------------------------------
class Properties(_Guarded):
    """OpenRTM's `coil::Properties`: dotted keys with defaults; `getNode` is a view on a sub-tree."""

    _openrtm_api = frozenset({"removeNode", "load", "store", "createNode", "splitKeyValue", "getLeaf", "getRoot"})

    def __init__(
        self,
        key: str = "",
        value: str = "",
        defaults_map: dict[str, str] | None = None,
        defaults_str: list[str] | None = None,
        num: int | None = None,
        prop: Properties | None = None,
    ) -> None:
        self._values: dict[str, str] = {}
        self._defaults: dict[str, str] = {}
        self._prefix = ""
        self.name = key
        self.value = value
        if defaults_map:
            self._defaults.update({str(k): str(v) for k, v in defaults_map.items()})
        if defaults_str:
            self.setDefaults(defaults_str, num)
        if prop is not None:
            for k in prop.propertyNames():
                self.setProperty(k, prop.getProperty(k))

    def _view(self, prefix: str) -> Properties:
        p = Properties.__new__(Properties)
        p._values, p._defaults, p._prefix = self._values, self._defaults, self._prefix + prefix
        p.name, p.value = prefix.rstrip("."), ""
        return p

    def setDefaults(self, defaults: list[str], num: int | None = None) -> None:
        """OpenRTM's `<name>_spec` list: key, value, key, value, ..., "" (stops at the first empty key)."""
        n = len(defaults) if num is None else min(num, len(defaults))
        for i in range(0, n - 1, 2):
            if not defaults[i]:
                break
            self._defaults[self._prefix + str(defaults[i]).strip()] = str(defaults[i + 1]).strip()

    def getProperty(self, key: str, default: str | None = None) -> str:
        k = self._prefix + key
        if k in self._values:
            return self._values[k]
        if k in self._defaults:
            return self._defaults[k]
        return "" if default is None else default

    def getDefault(self, key: str) -> str:
        return self._defaults.get(self._prefix + key, "")

    def setProperty(self, key: str, value: Any = None) -> str:
        k = self._prefix + key
        old = self._values.get(k, "")
        self._values[k] = "" if value is None else str(value)
        return old

    def setDefault(self, key: str, value: Any) -> str:
        k = self._prefix + key
        old = self._defaults.get(k, "")
        self._defaults[k] = str(value)
        return old

    def propertyNames(self) -> list[str]:
        keys = dict.fromkeys([*self._defaults, *self._values])
        return [k[len(self._prefix) :] for k in keys if k.startswith(self._prefix)]

    def size(self) -> int:
        return len(self.propertyNames())

    def hasKey(self, key: str) -> bool:
        return bool(self.findNode(key))

    def findNode(self, key: str) -> Properties | None:
        k = key.rstrip(".")
        names = self.propertyNames()
        if k in names or any(n.startswith(k + ".") for n in names):
            return self._view(k + ".")
        return None

    def getNode(self, key: str) -> Properties:
        return self._view(key.rstrip(".") + ".")

    def __iter__(self) -> Iterator[str]:
        return iter(self.propertyNames())

    def __str__(self) -> str:
        return "\n".join(f"{k}: {self.getProperty(k)}" for k in self.propertyNames())


# -- data ports ------------------------------------------------------------------------------------------------
class ConnectorDataListenerType:
    """OpenRTM's ConnectorDataListenerType: the kinds rtcpy's connectors have (same numbers). ON_SEND and the
    ON_RECEIVER_* kinds describe a remote hop and are not provided (a file using them fails at load)."""

    ON_BUFFER_WRITE = 0
    ON_BUFFER_FULL = 1
    ON_BUFFER_WRITE_TIMEOUT = 2
    ON_BUFFER_OVERWRITE = 3
    ON_BUFFER_READ = 4
    ON_RECEIVED = 6
    CONNECTOR_DATA_LISTENER_NUM = 10


class ConnectorListenerType:
    """OpenRTM's ConnectorListenerType: the kinds rtcpy has (ON_SENDER_* are remote-hop kinds: not provided)."""

    ON_BUFFER_EMPTY = 0
    ON_BUFFER_READ_TIMEOUT = 1
    ON_CONNECT = 5
    ON_DISCONNECT = 6
    CONNECTOR_LISTENER_NUM = 7


_DATA_KINDS = {
    0: Listener.ON_BUFFER_WRITE,
    1: Listener.ON_BUFFER_FULL,
    2: Listener.ON_BUFFER_WRITE_TIMEOUT,
    3: Listener.ON_BUFFER_OVERWRITE,
    4: Listener.ON_BUFFER_READ,
    6: Listener.ON_RECEIVED,
}
_KINDS = {
    0: Listener.ON_BUFFER_EMPTY,
    1: Listener.ON_BUFFER_READ_TIMEOUT,
    5: Listener.ON_CONNECT,
    6: Listener.ON_DISCONNECT,
}


class ConnectorListenerStatus:
    NO_CHANGE = 0
    INFO_CHANGED = 1 << 0
    DATA_CHANGED = 1 << 1
    BOTH_CHANGED = INFO_CHANGED | DATA_CHANGED


class PortType:
    OutPortType = 0
    InPortType = 1


class ConnectorInfo:
    """What a listener is told about its connector: name, id, ports and properties (the `dataport.` node,
    as OpenRTM gives it: `info.properties.getProperty("buffer.length")`)."""

    def __init__(self, name: str, id: str, ports: list[str], properties: Properties) -> None:
        self.name, self.id, self.ports, self.properties = name, id, ports, properties

    @classmethod
    def of(cls, connector: Any) -> ConnectorInfo:
        props = Properties()
        for k, v in connector.profile.properties().items():
            props.setProperty(k.removeprefix("dataport."), v)
        return cls(connector.name, connector.id, [connector.source, connector.target], props)


class ConnectorDataListener:
    """Base of data listeners: `__call__(info, cdrdata)` gets the raw CDR body of the datum, as in OpenRTM."""

    def __call__(self, info: ConnectorInfo, cdrdata: Any) -> Any:
        return ConnectorListenerStatus.NO_CHANGE


class ConnectorDataListenerT(ConnectorDataListener):
    """Typed data listener: `ConnectorDataListenerT.__call__(self, info, cdrdata, RTC.TimedLong(...))` fills the
    given object with the datum and returns it (rtcpy hands the decoded datum: it is decoded once)."""

    def __call__(self, info: ConnectorInfo, cdrdata: Any, data: Any = None, porttype: int = 0) -> Any:  # type: ignore[override]
        if data is None:
            return cdrdata
        value = cdrdata
        if isinstance(cdrdata, bytes | bytearray):  # a listener that asked for bytes, re-typed
            endian = info.properties.getProperty("serializer.cdr.endian", "little").split(",")[0].strip()
            value = cdr.decode(type(data)._rtcpy, bytes(cdrdata), "big" if endian == "big" else "little")
        fresh = to_legacy(value)
        for name in fresh._fields:
            setattr(data, name, getattr(fresh, name))
        return data


class ConnectorListener:
    """Base of connector listeners: `__call__(info)`."""

    def __call__(self, info: ConnectorInfo) -> Any:
        return ConnectorListenerStatus.NO_CHANGE


def _invoke_listener(listener: Any, info: ConnectorInfo, value: Any, data_listener: bool, endian: str) -> None:
    """On the worker: call a legacy listener the way OpenRTM does."""
    if not data_listener:
        listener(info)
    elif isinstance(listener, ConnectorDataListenerT) or not isinstance(listener, ConnectorDataListener):
        listener(info, value)
    else:
        listener(info, cdr.encode(value, "big" if endian == "big" else "little"))


class RingBuffer:
    """Accepted as InPort's buffer argument and ignored, as OpenRTM ≥ 1.0 does: buffers belong to connectors
    (`dataport.buffer.*` properties)."""

    def __init__(self, length: int = 8) -> None:
        self.length = length


_PORT_API = frozenset(
    {"getPortProfile", "get_connector_profiles", "getConnectorProfiles", "getConnectorIds", "getConnectorNames",
     "getConnectorById", "getConnectorByName", "connectors", "disconnect", "disconnect_all", "notify_connect",
     "setOnRead", "setOnReadConvert", "setOnWrite", "setOnWriteConvert", "setOnReceived", "setOnReceiverFull",
     "setOnReceiverTimeout", "setOnOverflow", "setOnUnderflow", "setOnConnect", "setOnDisconnect",
     "setOnConnectionLost", "removeConnectorDataListener", "removeConnectorListener", "getProperties",
     "setConnectionLimit", "get_port_profile", "getProfile", "setPortRef", "getPortRef", "readAll", "update"}
)  # fmt: skip


class _DataPort(_Guarded):
    _openrtm_api = _PORT_API
    _direction = ""

    def __init__(self, name: str, value: Any, *args: Any, **kwargs: Any) -> None:
        if not isinstance(value, LegacyStruct):
            raise TypeError(
                f"{caller()}: {type(self).__name__}({name!r}, ...) needs an IDL data object such as "
                f"RTC.TimedLong(RTC.Time(0, 0), 0), not {value!r}"
            )
        self._name = str(name)
        self._value = value
        self._rtcpy_type = type(value)._rtcpy
        self._port: Any = None
        self._host: Any = None

    def _bind(self, host: Any, port: Any) -> None:
        self._host, self._port = host, port

    def _check(self) -> Any:
        if self._port is None:
            raise RuntimeError(f"{caller()}: port {self._name!r} is used before it was added (addInPort/addOutPort)")
        return self._host.worker

    def name(self) -> str:
        """The port's name as OpenRTM gives it: `<instance>.<port>`."""
        return self._port.full_name if self._port is not None else self._name

    getName = name

    def addConnectorDataListener(self, listener_type: int, listener: Any, autoclean: bool = True) -> None:
        self._listen(listener_type, listener, _DATA_KINDS, True, "ConnectorDataListenerType")

    def addConnectorListener(self, listener_type: int, listener: Any, autoclean: bool = True) -> None:
        self._listen(listener_type, listener, _KINDS, False, "ConnectorListenerType")

    def _listen(self, listener_type: int, listener: Any, kinds: dict[int, Listener], data: bool, what: str) -> None:
        worker = self._check()
        kind = kinds.get(listener_type)
        if kind is None:
            raise unsupported(f"{what} {listener_type!r}")

        def on_event(connector: Any, value: Any) -> None:  # on the loop, inside the writer's or reader's call
            info = ConnectorInfo.of(connector)
            # posted once the writer's or reader's call is over (the same instant, in order): a pumped job never
            # runs inside another component's port call
            args = (_invoke_listener, listener, info, value, data, connector.profile.endian)
            worker.loop.call_soon(lambda: worker.post(*args, what=repr(listener)))

        worker.on_loop(self._port.add_listener, kind, on_event)


class InPort(_DataPort):
    """`OpenRTM_aist.InPort(name, data)`: `isNew()`, `isEmpty()`, `read()` (module docstring).

    Within a cycle, `isNew()` answers from what the port held when the cycle started, updated by every
    `read()` (which tells whether more is waiting): `while port.isNew(): port.read()` costs one trip to the
    loop per datum and none for `isNew`. A datum arriving after the cycle's last read is seen next cycle.
    Outside a cycle (onActivated, a listener) `isNew()` asks the port."""

    _direction = "in"
    _new: bool | None = None  # set by the host at the start of a cycle, None outside cycles

    def _snapshot(self) -> None:
        """On the loop, at the start of a cycle."""
        self._new = self._port.is_new() if self._port is not None else None

    def _read_and_peek(self) -> tuple[Any, bool]:
        return self._port.read(), self._port.is_new()

    def isNew(self) -> bool:
        worker = self._check()
        if self._new is not None:
            return self._new
        return bool(worker.on_loop(self._port.is_new))

    def isEmpty(self) -> bool:
        return not self.isNew()

    def read(self, name: str | None = None) -> Any:
        """The next datum, as a fresh object (converted once), whose fields are also given to the bound data
        object (`self._d_in.data` is the same list as the returned `.data`). Nothing received yet (or
        `empty_policy: do_nothing` on an empty buffer): the bound object as it is."""
        worker = self._check()
        value, more = worker.on_loop(self._read_and_peek)
        if self._new is not None:
            self._new = more
        if value is None:
            return self._value
        fresh = to_legacy(value)
        for field in fresh._fields:  # the bound object shares the fresh one's field values
            setattr(self._value, field, getattr(fresh, field))
        return fresh


class OutPort(_DataPort):
    """`OpenRTM_aist.OutPort(name, data)`: `write()` sends the bound object (or the one given), copied."""

    _direction = "out"

    def write(self, value: Any = None) -> bool:
        worker = self._check()
        data = self._value if value is None else value
        converted = from_legacy(data, self._rtcpy_type, self.name())
        worker.to_loop(self._port.write, converted)
        return True


# -- service ports ---------------------------------------------------------------------------------------------
class CorbaPort(_Guarded):
    """`OpenRTM_aist.CorbaPort(name)`: one registered provider or consumer per port (rtcpy has one interface per
    service port)."""

    _openrtm_api = _PORT_API | frozenset({"registerProviderWithTypeName", "unregisterProvider"})

    def __init__(self, name: str) -> None:
        self._name = str(name)
        self._providers: list[tuple[str, str, Any, str]] = []
        self._consumers: list[tuple[str, str, Any, str]] = []
        self._port: Any = None

    def name(self) -> str:
        return self._port.full_name if self._port is not None else self._name

    getName = name

    def registerProvider(self, instance_name: str, type_name: str, provider: Any) -> bool:
        self._providers.append((instance_name, type_name, provider, caller()))
        return True

    def registerConsumer(self, instance_name: str, type_name: str, consumer: Any) -> bool:
        self._consumers.append((instance_name, type_name, consumer, caller()))
        return True


class CorbaConsumer(_Guarded):
    """`OpenRTM_aist.CorbaConsumer(interfaceType=...)`: `_ptr()` is None until a provider is connected, then an
    object whose operations block the calling callback until the provider answers."""

    _openrtm_api = frozenset({"setObject", "releaseObject", "getObject"})

    def __init__(self, interfaceType: Any = None, consumer: Any = None) -> None:
        self._interface_type = interfaceType
        self._port: Any = None
        self._host: Any = None

    def _ptr(self) -> Any:
        if self._port is None or self._port.provider is None:
            return None
        return _Remote(self)


class _Remote:
    """Operations of a connected consumer: each call runs on the loop and its answer comes back."""

    def __init__(self, consumer: CorbaConsumer) -> None:
        self._consumer = consumer

    def __getattr__(self, operation: str) -> Callable[..., Any]:
        from .._ports.services import operations

        port = self._consumer._port
        if operation.startswith("_") or operation not in operations(port.interface):
            raise AttributeError(f"{port.type_name} has no operation {operation!r}")
        worker = self._consumer._host.worker

        def call(*args: Any) -> Any:
            return worker.await_on_loop(lambda: getattr(port, operation)(*args))

        return call


# -- the component base --------------------------------------------------------------------------------------
RTOBJECT_API = frozenset(
    {"addConfigurationParamListener", "addConfigurationSetListener", "addConfigurationSetNameListener",
     "addPreComponentActionListener", "addPostComponentActionListener", "addPortActionListener",
     "addExecutionContextActionListener", "addPortConnectListener", "addPortConnectRetListener",
     "removeConfigurationParamListener", "removeConfigurationSetListener", "removePreComponentActionListener",
     "removePostComponentActionListener", "addSdoServiceProvider", "addSdoServiceConsumer",
     "removeSdoServiceProvider", "removeSdoServiceConsumer", "removeInPort", "removeOutPort", "removePort",
     "deletePort", "deletePortByName", "getObjRef", "setObjRef", "getConfigService", "updateParameters",
     "getNamingNames", "setInstanceName", "get_owned_contexts", "get_participating_contexts", "get_ports",
     "get_component_profile", "get_sdo_id", "get_configuration", "get_organizations", "get_owned_organizations",
     "attach_context", "detach_context", "initialize", "finalize", "exit", "is_alive", "readAll", "writeAll",
     "setReadAll", "setWriteAll", "finalizePorts", "finalizeContexts", "bindContext", "getPort",
     "get_context_handle", "getExecutionContextHandle", "addExecutionContext", "getOwnedExecutionContexts",
     "getParticipatingExecutionContexts", "getComponentProfile", "getInstanceNameWithPath", "get_device_profile",
     "get_service_profiles", "get_sdo_service", "get_monitoring", "get_status", "get_status_list"}
)  # fmt: skip

CALLBACKS = (
    "onInitialize",
    "onFinalize",
    "onStartup",
    "onShutdown",
    "onActivated",
    "onDeactivated",
    "onExecute",
    "onAborting",
    "onError",
    "onReset",
    "onStateUpdate",
    "onRateChanged",
)


class _ExecutionContext(_Guarded):
    """What `getExecutionContext(0)` gives a legacy file: the rate and the kind of its rtcpy context."""

    _openrtm_api = frozenset(
        {"activate_component", "deactivate_component", "reset_component", "get_component_state", "add_component",
         "remove_component", "start", "stop", "is_running", "get_profile", "tick"}
    )  # fmt: skip

    def __init__(self, host: Any) -> None:
        self._host = host

    def get_rate(self) -> float:
        ec = self._host.ec
        return float(getattr(ec, "rate", 0.0)) if ec is not None else 0.0

    def get_kind(self) -> int:
        return 0 if getattr(self._host.ec, "kind", "") == "periodic" else 2  # RTC.PERIODIC / RTC.OTHER

    def set_rate(self, rate: float) -> ReturnCode:
        ec = self._host.ec
        if ec is None or not hasattr(ec, "set_rate"):
            return RETURN_CODES["PRECONDITION_NOT_MET"]
        if not (isinstance(rate, int | float) and rate > 0 and math.isfinite(rate)):
            return RETURN_CODES["BAD_PARAMETER"]
        try:
            self._host.worker.await_on_loop(lambda: ec.set_rate(float(rate)))
        except ValueError as e:  # below a participant's min_rate (the context says which)
            log.warning("%s", e)
            return RETURN_CODES["BAD_PARAMETER"]
        return RTC_OK


class DataFlowComponentBase(_Guarded):
    """`OpenRTM_aist.DataFlowComponentBase`: what a legacy component class derives from (module docstring)."""

    _openrtm_api = RTOBJECT_API

    def __init__(self, manager: Any) -> None:
        self._manager = manager
        self._rtcpy_host = getattr(manager, "_host", None)

    def _rtcpy(self) -> Any:
        host = self.__dict__.get("_rtcpy_host")
        if host is None:  # a class whose __init__ skipped DataFlowComponentBase.__init__
            w = current()
            host = w.owner if w is not None else None
            if host is None:
                raise RuntimeError(f"{caller()}: this component was not created by rtcpy's loader")
            self._rtcpy_host = host
        return host

    # -- ports ------------------------------------------------------------------------------------------------
    def addInPort(self, name: str, inport: InPort) -> bool:
        return bool(self._rtcpy().legacy_add_data_port(name, inport, "in"))

    def addOutPort(self, name: str, outport: OutPort) -> bool:
        return bool(self._rtcpy().legacy_add_data_port(name, outport, "out"))

    def addPort(self, port: Any) -> bool:
        if isinstance(port, InPort | OutPort):
            return bool(self._rtcpy().legacy_add_data_port(port._name, port, port._direction))
        if not isinstance(port, CorbaPort):
            raise TypeError(f"{caller()}: addPort needs a CorbaPort, InPort or OutPort, not {port!r}")
        return bool(self._rtcpy().legacy_add_service_port(port))

    registerInPort = addInPort
    registerOutPort = addOutPort
    registerPort = addPort

    # -- configuration --------------------------------------------------------------------------------------
    def bindParameter(
        self, param_name: str, var: list[Any], def_val: str, trans: Callable[..., Any] | None = None
    ) -> bool:
        return bool(self._rtcpy().legacy_bind_parameter(param_name, var, def_val, trans, caller()))

    # -- profile ----------------------------------------------------------------------------------------------
    def getInstanceName(self) -> str:
        return str(self._rtcpy().instance_name)

    def getTypeName(self) -> str:
        return str(self._rtcpy().type_name)

    def getProperties(self) -> Properties:
        return self._rtcpy().legacy_properties  # type: ignore[no-any-return]

    def getCategory(self) -> str:
        return self.getProperties().getProperty("category")

    def getDescription(self) -> str:
        return self.getProperties().getProperty("description")

    def getVersion(self) -> str:
        return self.getProperties().getProperty("version")

    def getVendor(self) -> str:
        return self.getProperties().getProperty("vendor")

    def getExecutionContext(self, ec_id: int = 0) -> _ExecutionContext:
        return _ExecutionContext(self._rtcpy())

    get_context = getExecutionContext

    # -- callbacks: OpenRTM's defaults ------------------------------------------------------------------------
    def onInitialize(self) -> ReturnCode:
        return RTC_OK

    def onFinalize(self) -> ReturnCode:
        return RTC_OK

    def onStartup(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onShutdown(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onActivated(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onDeactivated(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onExecute(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onAborting(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onError(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onReset(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onStateUpdate(self, ec_id: int) -> ReturnCode:
        return RTC_OK

    def onRateChanged(self, ec_id: int) -> ReturnCode:
        return RTC_OK


RTObject_impl = DataFlowComponentBase


# -- the manager ---------------------------------------------------------------------------------------------
class Manager(_Guarded):
    """`OpenRTM_aist.Manager`: a component file's `<Name>Init(manager)` gets one whose `registerFactory` records
    the component; `init` / `instance` / `runManager` belong to the file's `main()`, which rtcpy never runs."""

    _openrtm_api = frozenset(
        {"createComponent", "load", "unload", "getComponent", "getComponents", "registerECFactory", "terminate",
         "shutdown", "getConfig", "setModuleInitProc", "activateManager", "runManager", "getORB", "getPOA"}
    )  # fmt: skip

    def __init__(self, host: Any = None) -> None:
        self._host = host
        self.factories: list[tuple[Properties, type, Any]] = []

    def registerFactory(self, profile: Any, cls: type, destructor: Any = None) -> bool:
        if not isinstance(profile, Properties):
            raise TypeError(f"{caller()}: registerFactory needs OpenRTM_aist.Properties(defaults_str=<name>_spec)")
        self.factories.append((profile, cls, destructor))
        return True

    @staticmethod
    def init(*args: Any) -> Manager:
        raise FacadeError(
            f"{caller()}: rtcpy runs OpenRTM component files from a system file (type: openrtm:File.py); the "
            "file's own manager main() is not run"
        )

    instance = init


def Delete(*args: Any) -> None:
    """`OpenRTM_aist.Delete`: rtcpy finalizes components itself."""


def _now() -> float:
    """Seconds on the clock of the calling component: virtual on the virtual clock, else wall-clock time."""
    w = current()
    if w is not None and w.virtual:
        return w.loop.time()
    return _time.time()


def setTimestamp(data: Any) -> None:
    """`OpenRTM_aist.setTimestamp(data)`: data.tm = now, on the system's clock."""
    t = _now()
    sec = math.floor(t)
    data.tm.sec = sec & 0xFFFFFFFF
    data.tm.nsec = min(round((t - sec) * 1e9), 999_999_999)


# -- small helpers of OpenRTM_aist that component files call ----------------------------------------------------
def normalize(text: str) -> str:
    return str(text).strip().lower()


def split(text: str, delim: str = ",") -> list[str]:
    return [s.strip() for s in str(text).split(delim)] if str(text).strip() else []


def toBool(text: str, yes: str = "YES", no: str = "NO", default_value: bool = True) -> bool:
    t = str(text).strip().upper()
    if t == yes.upper():
        return True
    if t == no.upper():
        return False
    return default_value


def stringTo(var: list[Any], text: str) -> bool:
    """OpenRTM's stringTo: convert `text` to the type of `var[0]` and store it there; False when it cannot."""
    from .host import convert_text

    try:
        var[0] = convert_text(var[0], text)
    except (ValueError, TypeError):
        return False
    return True


def legacy_time_module() -> Any:
    """The `time` module a legacy file imports: the real one, except that `time()`, `time_ns()`, `monotonic()`
    and `monotonic_ns()` follow the system's clock (virtual seconds on the virtual clock), so a component that
    measures time with `time.time()` behaves the same in a simulated run. `sleep` really sleeps."""
    import types

    mod = types.ModuleType("time", _time.__doc__)

    def time() -> float:
        return _now()

    def time_ns() -> int:
        return int(_now() * 1e9)

    def monotonic() -> float:
        w = current()
        return w.loop.time() if w is not None and w.virtual else _time.monotonic()

    def monotonic_ns() -> int:
        return int(monotonic() * 1e9)

    for name in dir(_time):
        if not name.startswith("__"):
            setattr(mod, name, getattr(_time, name))
    mod.time, mod.time_ns, mod.monotonic, mod.monotonic_ns = time, time_ns, monotonic, monotonic_ns  # type: ignore[attr-defined]
    return mod


def legacy_signal_module() -> Any:
    """The `signal` module a legacy file imports: the real one, except that `signal(signum, handler)` installs
    nothing: rtcpy owns the process's signals (Ctrl-C and SIGTERM stop the whole system, each component through
    its lifecycle), and the file's code runs on a thread of its own, where Python allows no handler at all.
    The call is logged once per file and returns the handler in place, as `signal.signal` does."""
    import signal as _signal
    import types

    mod = types.ModuleType("signal", _signal.__doc__)
    for name in dir(_signal):
        if not name.startswith("__"):
            setattr(mod, name, getattr(_signal, name))
    warned: set[int] = set()

    def signal(signum: int, handler: Any) -> Any:
        if signum not in warned:
            warned.add(signum)
            log.warning("a legacy file's signal.signal(%s, ...) is not installed: rtcpy owns the process's signals "
                        "(stopping the system runs every component's onDeactivated/onFinalize)", signum)  # fmt: skip
        return _signal.getsignal(signum)

    mod.signal = signal  # type: ignore[attr-defined]
    return mod
