"""System description (YAML, instead of RTSystemEditor) and the running system built from it.

    name: example
    rtc_conf: rtc.conf                      # optional: exec_cxt.periodic.rate, <cat>.<type>.config_file, logger.*
    contexts:
      main: {type: periodic, rate: 40}      # or {type: stepped}
    components:
      Source0: {type: ConstantSource, context: main, config: {value: 2.0}}
      Scaler0:
        type: Scaler
        config_file: ../configs/scaler.conf
        active_set: mode1
        config: {gain: 3}                   # overrides, above every set
    connections:
      - {from: Source0.out, to: Scaler0.inp, properties: {subscription: new, buffer_length: 1}}
    services:
      - {provider: A0.Svc, consumer: B0.Svc}
    activation_order: [Source0, Scaler0]

`load_system` validates all of it before anything runs (unknown keys, types, ports, type mismatches,
configuration values) and raises one `SourceError` with file, line, what was found and what was expected.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from .._config.properties import RtcConf, read_rtc_conf
from .._config.sets import ConfigurationError
from .._core.component import DataFlowComponent, LifeCycleState
from .._core.context import ExecutionContext, PeriodicExecutionContext, SteppedExecutionContext
from .._ports.connector import Connector, ConnectorProfile
from .._ports.ports import InPort, OutPort, PortError, connect, disconnect
from .._ports.services import ServiceConsumer, ServiceError, ServiceProvider, connect_service
from .._system.resolve import import_object, search_path
from .._system.yaml import SourceError, YamlDoc, load_yaml

__all__ = ["System", "component_types", "load_system"]

log = logging.getLogger("rtcpy.system")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)


class ContextSpec(_Strict):
    type: Literal["periodic", "stepped"] = "periodic"
    rate: float | None = Field(default=None, gt=0, description="[Hz]; default exec_cxt.periodic.rate or 40")


class ComponentSpec(_Strict):
    type: str
    context: str | None = None
    config_file: str | None = None
    active_set: str | None = None
    config: dict[str, Any] = Field(default_factory=dict)


class ConnectionSpec(_Strict):
    from_: str = Field(alias="from")
    to: str
    properties: dict[str, Any] = Field(default_factory=dict)


class ServiceSpec(_Strict):
    provider: str
    consumer: str


class SystemSpec(_Strict):
    # at most 64 characters (the control socket's path must fit AF_UNIX's 107 bytes); no leading dot, so a
    # name is never `.` or `..` (it names a directory under the control directory)
    name: str = Field(pattern=r"^[A-Za-z0-9_-][A-Za-z0-9_.-]*$", max_length=64)
    rtc_conf: str | None = None
    contexts: dict[str, ContextSpec] = Field(default_factory=dict)
    components: dict[str, ComponentSpec]
    connections: list[ConnectionSpec] = Field(default_factory=list)
    services: list[ServiceSpec] = Field(default_factory=list)
    activation_order: list[str] | None = None


def component_types() -> dict[str, Any]:
    """Component types by name, from the `rtcpy.components` entry-point group (ours and users')."""
    return {ep.name: ep for ep in entry_points(group="rtcpy.components")}


def resolve_type(name: str, base_dir: Path | None = None) -> type[DataFlowComponent]:
    """A type name from the entry points, or `package.module:Class` (next to `base_dir`, the system file's
    directory, then the working directory, then installed: `rtcpy._system.resolve`)."""
    if ":" in name:
        cls = import_object(name, search_path(base_dir))
    else:
        types = component_types()
        if name not in types:
            raise KeyError(f"unknown component type {name!r}; known: {', '.join(sorted(types))}")
        cls = types[name].load()
    if not (isinstance(cls, type) and issubclass(cls, DataFlowComponent)):
        raise TypeError(f"{name} is not a DataFlowComponent")
    return cls


@dataclass
class System:
    """A built system: components, contexts and connectors, not yet started (`start` / `stop`)."""

    spec: SystemSpec
    file: Path
    components: dict[str, DataFlowComponent]
    contexts: dict[str, ExecutionContext]
    activation_order: list[str]
    connectors: list[Connector] = field(default_factory=list)
    rtc_conf: RtcConf | None = None
    started_at: float = 0.0
    events: list[dict[str, Any]] = field(default_factory=list)
    event_listeners: list[Any] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.spec.name

    def component(self, name: str) -> DataFlowComponent:
        try:
            return self.components[name]
        except KeyError:
            raise KeyError(f"no instance {name!r}; instances: {', '.join(self.components)}") from None

    def port(self, ref: str) -> Any:
        inst, sep, port = ref.partition(".")
        if not sep:
            raise KeyError(f"{ref!r} is not INSTANCE.PORT")
        return self.component(inst).port(port)

    def connect(self, src: str, dst: str, properties: dict[str, Any] | None = None) -> Connector:
        out, inp = self.port(src), self.port(dst)
        c = connect(out, inp, ConnectorProfile.from_properties(properties or {}))
        self.connectors.append(c)
        return c

    def disconnect(self, src: str, dst: str) -> int:
        out, inp = self.port(src), self.port(dst)
        gone = [c for c in self.connectors if c.outport is out and c.inport is inp]
        if not gone:
            raise KeyError(f"{src} and {dst} are not connected")
        for c in gone:
            disconnect(c)
            self.connectors.remove(c)
        return len(gone)

    async def start(self) -> None:
        """Initialize every component (file order), on_startup, activate in activation order, then start
        the contexts' cycles."""
        self.started_at = time.perf_counter()
        for c in self.components.values():
            await c._initialize()
        for ec in self.contexts.values():
            await ec.startup()
        # Activate before the cycles start, so slow activations (opening devices) delay no deadline.
        for name in self.activation_order:
            c = self.components[name]
            assert c.ec is not None
            await c.ec.activate_component(c)
            if c.lifecycle_state is LifeCycleState.ERROR:
                log.error("%s did not activate: %s", name, c.last_error)
        for ec in self.contexts.values():
            await ec.start()

    async def stop(self) -> None:
        """Deactivate in reverse activation order, stop the contexts, finalize in reverse file order."""
        for name in reversed(self.activation_order):
            c = self.components[name]
            if c.lifecycle_state is LifeCycleState.ACTIVE and c.ec is not None:
                try:
                    await c.ec.deactivate_component(c)
                except Exception:
                    log.exception("deactivating %s failed", name)
        for ec in reversed(list(self.contexts.values())):
            await ec.stop()
        for c in reversed(list(self.components.values())):
            try:
                await c._finalize()
            except Exception:
                log.exception("finalizing %s failed", c.instance_name)

    def event(self, source: str, name: str, **data: Any) -> None:
        self.events.append({"source": source, "event": name, **data})
        for listener in self.event_listeners:
            listener(source, name, data)


def load_system(
    file: str | Path,
    *,
    overrides: list[tuple[str, str, str]] = (),  # type: ignore[assignment]
    config_sets: dict[str, str] | None = None,
) -> System:
    """Read, validate and build (without starting) the system described by `file`."""
    file = Path(file)
    doc = load_yaml(file)
    if not isinstance(doc.data, dict):
        raise doc.error((), "a system file is a mapping with name, contexts, components, connections")
    spec = doc.validate(SystemSpec)
    base = file.parent
    rtc_conf: RtcConf | None = None
    if spec.rtc_conf:
        try:
            rtc_conf = read_rtc_conf(base / spec.rtc_conf)
        except (OSError, ValueError) as e:
            raise doc.error(("rtc_conf",), f"cannot read rtc.conf {spec.rtc_conf}: {e}") from None

    contexts: dict[str, ExecutionContext] = {}
    for name, ctx in spec.contexts.items():
        if ctx.type == "stepped":
            contexts[name] = SteppedExecutionContext(name)
        else:
            rate = ctx.rate or (rtc_conf.periodic_rate if rtc_conf else None) or 40.0
            contexts[name] = PeriodicExecutionContext(name, rate)
    if not contexts:
        rate = (rtc_conf.periodic_rate if rtc_conf else None) or 40.0
        contexts["default"] = PeriodicExecutionContext("default", rate)

    components: dict[str, DataFlowComponent] = {}
    for inst, cs in spec.components.items():
        at = ("components", inst)
        try:
            cls = resolve_type(cs.type, base)
        except (KeyError, ImportError, AttributeError, TypeError) as e:
            raise doc.error((*at, "type"), str(e).strip('"')) from None
        comp = cls(inst, base_dir=base)
        conf_path = base / cs.config_file if cs.config_file else None
        if conf_path is None and rtc_conf and cs.type in rtc_conf.config_files:
            conf_path = rtc_conf.config_files[cs.type]
        try:
            if conf_path is not None:
                comp.configuration.load(conf_path)
            for key, value in cs.config.items():
                comp.configuration.set_override(key, value, f"{file}:{doc.line((*at, 'config', key))}")
        except ConfigurationError as e:
            raise doc.error(
                (*at, "config_file" if conf_path and "config" not in str(e) else "config"), str(e)
            ) from None
        active = (config_sets or {}).get(inst) or cs.active_set or comp.configuration.file_active_set or "default"
        comp.active_set = active
        try:
            comp.config = comp.configuration.resolve(active)
        except ConfigurationError as e:
            raise doc.error((*at, "active_set" if cs.active_set else "config"), str(e)) from None
        if cs.context is None:
            if len(contexts) != 1:
                raise doc.error(at, f"{inst} needs `context:`, one of {', '.join(contexts)}")
            ec = next(iter(contexts.values()))
        elif cs.context not in contexts:
            raise doc.error((*at, "context"), f"unknown context {cs.context!r}; contexts: {', '.join(contexts)}")
        else:
            ec = contexts[cs.context]
        ec.add_component(comp)
        components[inst] = comp

    for inst, param, value in overrides:
        if inst not in components:
            raise SourceError("--set", None, f"no instance {inst!r}; instances: {', '.join(components)}")
        comp = components[inst]
        try:
            comp.configuration.set_override(param, value, "--set")
            comp.config = comp.configuration.resolve(comp.active_set)
        except ConfigurationError as e:
            raise SourceError("--set", None, str(e)) from None
    for inst in config_sets or {}:
        if inst not in components:
            raise SourceError("--config-set", None, f"no instance {inst!r}; instances: {', '.join(components)}")

    for inst, comp in components.items():
        try:
            comp.check()
        except SourceError:
            raise
        except (ValueError, OSError) as e:
            raise doc.error(("components", inst, "config"), f"{inst}: {e}") from None
    system = System(spec, file, components, contexts, [], rtc_conf=rtc_conf)
    for comp in components.values():
        comp._event_sink = system.event
    for i, cn in enumerate(spec.connections):
        at2: tuple[Any, ...] = ("connections", i)
        out = _find_port(doc, system, cn.from_, (*at2, "from"), OutPort, "an OutPort")
        inp = _find_port(doc, system, cn.to, (*at2, "to"), InPort, "an InPort")
        try:
            profile = ConnectorProfile.from_properties(cn.properties)
            system.connectors.append(connect(out, inp, profile))
        except (ValueError, PortError) as e:
            raise doc.error((*at2, "properties" if isinstance(e, ValueError) else "to"), str(e)) from None
    for i, sv in enumerate(spec.services):
        at3: tuple[Any, ...] = ("services", i)
        prov = _find_port(doc, system, sv.provider, (*at3, "provider"), ServiceProvider, "a provided service port")
        cons = _find_port(doc, system, sv.consumer, (*at3, "consumer"), ServiceConsumer, "a required service port")
        try:
            connect_service(prov, cons)
        except ServiceError as e:
            raise doc.error(at3, str(e)) from None

    order = list(spec.activation_order or [])
    for j, name in enumerate(order):
        if name not in components:
            raise doc.error(("activation_order", j), f"unknown instance {name!r}; instances: {', '.join(components)}")
    system.activation_order = order + [n for n in components if n not in order]
    return system


def _find_port(doc: YamlDoc, system: System, ref: str, at: tuple[Any, ...], kind: type, what: str) -> Any:
    inst, sep, port = ref.partition(".")
    if not sep:
        raise doc.error(at, f"{ref!r} is not INSTANCE.PORT")
    if inst not in system.components:
        raise doc.error(at, f"unknown instance {inst!r}; instances: {', '.join(system.components)}")
    comp = system.components[inst]
    p = comp.ports.get(port)
    if p is None or not isinstance(p, kind):
        fitting = [n for n, q in comp.ports.items() if isinstance(q, kind)]
        found = "no such port" if p is None else f"{port} is {type(p).__name__}"
        raise doc.error(
            at, f"{ref}: {found}; {inst} ({comp.type_name}) has as {what}: {', '.join(fitting) or '(none)'}"
        )
    return p
