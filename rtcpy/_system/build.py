"""The running system built from a `SystemSpec` (spec.py), and `load_system` = parse + build.

    name: example
    rtc_conf: rtc.conf                      # optional: exec_cxt.periodic.rate/priority/cpu_affinity/
                                            #   cpu_dma_latency/spin_us, <cat>.<type|instance>.config_file
    contexts:
      main: {type: periodic, rate: 40}      # or {type: stepped}; opt-in {priority: 50, cpu_affinity: [1]},
                                            #   {cpu_dma_latency: 0, spin_us: 200} [µs]
    components:
      Source0: {type: ConstantSource, context: main, config: {value: 2.0}}
      Scaler0:
        type: Scaler
        config_file: ../configs/scaler.conf
        active_set: mode1
        config: {gain: 3}                   # overrides, above every set
    connections:
      - {from: Source0.out, to: Scaler0.inp, properties: {subscription: new, buffer_length: 1}, id: main-feed}
    services:
      - {provider: A0.Svc, consumer: B0.Svc}
    activation_order: [Source0, Scaler0]

`build_system` validates everything it can before anything runs (types, configuration values, ports declared
by the component classes, type mismatches, connector properties) and reports *every* problem, each at its
line (`SpecErrors`). It creates the components and contexts; `System.start` then initializes the components
and only then makes the connections, so a component may add ports in `on_initialize` (as OpenRTM components
declare theirs in onInitialize): a connection to a port that exists only after initialization is checked
then, with the same file:line message.
"""

from __future__ import annotations

import functools
import logging
import os
import sys
import time
import uuid
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from .._config.properties import RtcConf, read_rtc_conf
from .._config.sets import ConfigurationError
from .._config.yaml import SourceError
from .._core.component import DataFlowComponent, LifeCycleState
from .._core.context import ExecutionContext, PeriodicExecutionContext, SteppedExecutionContext
from .._core.waker import RealtimeScheduling, WakePrecision
from .._ports.connector import Connector
from .._ports.ports import InPort, OutPort, PortError, check_connectable, connect
from .._ports.profile import ConnectorProfile, PropertyError
from .._ports.services import ServiceConsumer, ServiceError, ServiceProvider, connect_service
from .checks import Problem, run_checks, view_of
from .resolve import import_object, search_path
from .spec import ConnectionSpec, ContextSpec, Problems, SourceMap, SystemSpec, parse_system

__all__ = ["System", "build_system", "component_types", "connection_ids", "load_system", "resolve_type", "service_ids"]

log = logging.getLogger("rtcpy.system")

MAX_CLOSED_KEPT = 1000  # closed connectors whose counters the report keeps


def component_types() -> dict[str, Any]:
    """Component types by name, from the `rtcpy.components` entry-point group (ours and users'). Read again
    only when `sys.path` or the modification time of one of its directories changed (a distribution installed
    there adds an entry: importlib.metadata's own cache is keyed the same way): the scan reads every installed
    distribution's metadata (1.4 ms here), and a system resolves one type per instance (7 scans were 10 of
    the 17 ms of loading systems/avoid.yaml)."""
    return dict(_component_entry_points(tuple((entry, _mtime(entry)) for entry in sys.path)))


def _mtime(path: str) -> int | None:
    try:
        return os.stat(path or ".").st_mtime_ns
    except OSError:
        return None


@functools.lru_cache(maxsize=8)
def _component_entry_points(path: tuple[tuple[str, int | None], ...]) -> tuple[tuple[str, Any], ...]:
    return tuple((ep.name, ep) for ep in entry_points(group="rtcpy.components"))


def resolve_type(name: str, base_dir: Path | None = None) -> type[DataFlowComponent]:
    """A type name from the entry points, `package.module:Class` (next to `base_dir`, the system file's
    directory, then the working directory, then installed: `rtcpy._system.resolve`), or `openrtm:path/File.py`
    (an OpenRTM-aist-Python component file, run unchanged through `rtcpy.openrtm`; relative to `base_dir`)."""
    if name.startswith("openrtm:"):
        from ..openrtm.loader import load_component_file  # the compatibility layer, loaded only when asked

        return load_component_file(name.removeprefix("openrtm:"), base_dir or Path.cwd())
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
    source: SourceMap
    base_dir: Path
    components: dict[str, DataFlowComponent]
    contexts: dict[str, ExecutionContext]
    activation_order: list[str]
    connectors: list[Connector] = field(default_factory=list)
    rtc_conf: RtcConf | None = None
    started_at: float = 0.0
    events: list[dict[str, Any]] = field(default_factory=list)
    event_listeners: list[Any] = field(default_factory=list)
    started: bool = False
    closed_connectors: list[Connector] = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def file(self) -> Path | None:
        return self.source.file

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

    # -- connectors ---------------------------------------------------------------------------------------
    def connect(
        self,
        src: str,
        dst: str,
        properties: dict[str, Any] | None = None,
        *,
        connector_id: str | None = None,
        name: str = "",
    ) -> Connector:
        """Connect INST.PORT to INST.PORT; PortError / PropertyError say why not (duplicates need
        `dataport.allow_dup_connection: YES`)."""
        out, inp = self.port(src), self.port(dst)
        self._refuse_used_id(connector_id)
        c = connect(out, inp, ConnectorProfile.from_properties(properties or {}), connector_id=connector_id, name=name)
        self.connectors.append(c)
        c.on_close(self._forget)
        return c

    def _refuse_used_id(self, connector_id: str | None) -> None:
        """PortError when `connector_id` already names a connector of the system, on any port (one to another
        process too): ``dis ID`` and ``cat`` would not know which is meant. The ports' own check covers only
        their connectors."""
        for c in self.connectors:
            if connector_id is not None and c.id == connector_id:
                raise PortError(
                    f"connector id {connector_id!r} is already used by {c.source} -> {c.target}"
                )

    def _forget(self, c: Connector) -> None:
        if c in self.connectors:
            self.connectors.remove(c)
        if len(self.closed_connectors) < MAX_CLOSED_KEPT:  # their counters stay in the report
            self.closed_connectors.append(c)

    def connector_report(self) -> dict[str, dict[str, Any]]:
        """Every connector of the run by id (closed ones too): name, ends, counters, and whether it is open."""
        return {
            c.id: {"name": c.name, "from": c.source, "to": c.target, "open": not c.closed, "stats": c.counters()}
            for c in (*self.closed_connectors, *self.connectors)
        }

    def connector(self, connector_id: str) -> Connector:
        for c in self.connectors:
            if c.id == connector_id:
                return c
        raise KeyError(f"no connector {connector_id!r}; connectors: {', '.join(c.id for c in self.connectors)}")

    def disconnect(self, connector_id: str) -> None:
        self.connector(connector_id).close()

    def disconnect_ports(self, src: str, dst: str) -> list[str]:
        """Remove every connector from `src` to `dst`; the ids removed."""
        out, inp = self.port(src), self.port(dst)
        gone = [c for c in self.connectors if c.outport is out and c.inport is inp]
        if not gone:
            raise KeyError(f"{src} and {dst} are not connected")
        for c in gone:
            c.close()
        return [c.id for c in gone]

    # -- lifecycle ----------------------------------------------------------------------------------------
    async def start(self) -> None:
        """Initialize every component (file order), make the connections, on_startup, activate in activation
        order, then start the contexts' cycles."""
        self.started_at = time.perf_counter()
        for c in self.components.values():
            await c._initialize()
        self._connect_all()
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
        self.started = True

    def _connect_all(self) -> None:
        problems = Problems()
        ids = connection_ids(self.spec)
        for i, cn in enumerate(self.spec.connections):
            at = ("connections", i)
            if is_remote(cn.from_) or is_remote(cn.to):
                continue  # made by the CORBA front end when the far end is there
            try:
                out = _find_port(self, cn.from_, (*at, "from"), OutPort, "an OutPort")
                inp = _find_port(self, cn.to, (*at, "to"), InPort, "an InPort")
                profile = ConnectorProfile.from_properties(cn.properties)
                c = connect(out, inp, profile, connector_id=ids[i], name=cn.name or "")
            except SourceError as e:
                problems.add(e)
                continue
            except PropertyError as e:
                problems.add(self.source.error((*at, "properties"), str(e)))
                continue
            except PortError as e:
                problems.add(self.source.error((*at, "to"), str(e)))
                continue
            self.connectors.append(c)
            c.on_close(self._forget)
        for i, sv in enumerate(self.spec.services):
            at = ("services", i)
            if is_remote(sv.provider) or is_remote(sv.consumer):
                continue  # made by the CORBA front end when the far end is there
            try:
                prov = _find_port(self, sv.provider, (*at, "provider"), ServiceProvider, "a provided service port")
                cons = _find_port(self, sv.consumer, (*at, "consumer"), ServiceConsumer, "a required service port")
                connect_service(prov, cons)
            except SourceError as e:
                problems.add(e)
            except ServiceError as e:
                problems.add(self.source.error(at, str(e)))
        problems.raise_if_any()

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
            if c.lifecycle_state is LifeCycleState.CREATED:
                continue
            try:
                await c._finalize()
            except Exception:
                log.exception("finalizing %s failed", c.instance_name)
        self.started = False

    def event(self, source: str, name: str, **data: Any) -> None:
        self.events.append({"source": source, "event": name, **data})
        for listener in self.event_listeners:
            listener(source, name, data)


def load_system(
    file: str | Path,
    *,
    overrides: list[tuple[str, str, str]] | tuple[()] = (),
    config_sets: dict[str, str] | None = None,
) -> System:
    """Read, validate and build (without starting) the system described by `file`."""
    spec, source = parse_system(file)
    return build_system(spec, source, base_dir=Path(file).parent, overrides=overrides, config_sets=config_sets)


def _realtime(ctx: ContextSpec | None, rtc_conf: RtcConf | None) -> RealtimeScheduling:
    """A periodic context's real-time scheduling: the system file's `priority` / `cpu_affinity`, else rtc.conf's
    `exec_cxt.periodic.priority` / `cpu_affinity`, else none (both bounded where they were parsed)."""
    priority = ctx.priority if ctx is not None else None
    cpus = ctx.cpu_affinity if ctx is not None else None
    if priority is None and rtc_conf is not None:
        priority = rtc_conf.periodic_priority
    if cpus is None and rtc_conf is not None:
        cpus = list(rtc_conf.periodic_cpu_affinity or ())
    return RealtimeScheduling(priority or 0, tuple(cpus or ()))


def _precision(ctx: ContextSpec | None, rtc_conf: RtcConf | None) -> WakePrecision:
    """A periodic context's PM QoS request and busy wait: the system file's `cpu_dma_latency` / `spin_us`, else
    rtc.conf's `exec_cxt.periodic.cpu_dma_latency` / `spin_us`, else none (both bounded where they were parsed)."""
    latency = ctx.cpu_dma_latency if ctx is not None else None
    spin = ctx.spin_us if ctx is not None else None
    if latency is None and rtc_conf is not None:
        latency = rtc_conf.periodic_cpu_dma_latency
    if spin is None and rtc_conf is not None:
        spin = rtc_conf.periodic_spin_us
    return WakePrecision(latency, spin or 0)


def build_system(
    spec: SystemSpec,
    source: SourceMap | None = None,
    *,
    base_dir: Path | None = None,
    overrides: list[tuple[str, str, str]] | tuple[()] = (),
    config_sets: dict[str, str] | None = None,
) -> System:
    """Build (without starting) the system `spec` describes; SpecErrors lists every problem."""
    source = source or SourceMap()
    base = base_dir or (source.file.parent if source.file else Path.cwd())
    problems = Problems()
    rtc_conf: RtcConf | None = None
    if spec.rtc_conf:
        try:
            rtc_conf = read_rtc_conf(base / spec.rtc_conf)
        except SourceError as e:
            problems.add(e)
        except (OSError, ValueError) as e:
            problems.add(source.error(("rtc_conf",), f"cannot read rtc.conf {spec.rtc_conf}: {e}"))

    contexts: dict[str, ExecutionContext] = {}
    default_rate = (rtc_conf.periodic_rate if rtc_conf else None) or 40.0
    for name, ctx in spec.contexts.items():
        if ctx.type == "stepped":
            contexts[name] = SteppedExecutionContext(name)
            # a stepped context has no loop of its own to schedule, nor deadlines of its own to wait for
            for key in ("priority", "cpu_affinity", "cpu_dma_latency", "spin_us"):
                if getattr(ctx, key) is not None:
                    problems.add(source.error(
                        ("contexts", name, key),
                        f"{key} applies to periodic contexts only (this context is stepped: "
                        + ("it runs in the caller's thread, at the caller's scheduling)" if key in ("priority",
                           "cpu_affinity") else "it has no deadlines of its own to wake up for)"),
                    ))  # fmt: skip
        else:
            try:
                contexts[name] = PeriodicExecutionContext(
                    name,
                    ctx.rate or default_rate,
                    realtime=_realtime(ctx, rtc_conf),
                    precision=_precision(ctx, rtc_conf),
                )
            except ValueError as e:
                problems.add(source.error(("contexts", name, "rate"), str(e)))
    if not spec.contexts:
        try:
            contexts["default"] = PeriodicExecutionContext(
            "default", default_rate, realtime=_realtime(None, rtc_conf), precision=_precision(None, rtc_conf)
        )
        except ValueError as e:  # exec_cxt.periodic.rate of rtc.conf
            problems.add(source.error(("rtc_conf",), str(e)))
            contexts["default"] = PeriodicExecutionContext("default")

    components: dict[str, DataFlowComponent] = {}
    for inst, cs in spec.components.items():
        comp = _make_component(inst, cs, spec, source, base, rtc_conf, contexts, config_sets, problems)
        if comp is not None:
            components[inst] = comp

    _apply_overrides(components, overrides, config_sets, problems)
    for inst, comp in components.items():
        try:
            comp.check()
        except SourceError as e:
            problems.add(e)
        except (ValueError, OSError) as e:
            problems.add(source.error(("components", inst, "config"), f"{inst}: {e}"))

    system = System(spec, source, base, components, contexts, [], rtc_conf=rtc_conf)
    for comp in components.values():
        comp._event_sink = system.event
    planned: dict[int, list[_Planned]] = {}
    ids = connection_ids(spec)  # the ids start will give: a declared one may meet a derived one
    for i, cn in enumerate(spec.connections):
        _check_connection(system, i, cn, problems, planned, ids[i])
    _check_declared_ids(spec, source, problems)
    for i, sv in enumerate(spec.services):
        at = ("services", i)
        if is_remote(sv.provider) or is_remote(sv.consumer):  # made by the CORBA front end
            ends = (
                (sv.provider, "provider", ServiceProvider, "a provided port"),
                (sv.consumer, "consumer", ServiceConsumer, "a required port"),
            )
            _check_remote_ends(system, at, ends, problems)
            continue
        for ref, kind, what, key in (
            (sv.provider, ServiceProvider, "a provided service port", "provider"),
            (sv.consumer, ServiceConsumer, "a required service port", "consumer"),
        ):
            try:
                _find_port(system, ref, (*at, key), kind, what, declared=True)
            except SourceError as e:
                problems.add(e)
    order = list(spec.activation_order or [])
    for j, name in enumerate(order):
        if name not in spec.components:
            problems.add(
                source.error(("activation_order", j), f"unknown instance {name!r}; instances: {', '.join(components)}")
            )
    if not problems:  # the cross-component rules judge values that are all valid (rtcpy._system.checks)
        for p in run_checks(view_of(system)):
            problems.add(_problem_at(system, p))
    problems.raise_if_any()
    system.activation_order = order + [n for n in components if n not in order]
    return system


def _problem_at(system: System, p: Problem) -> SourceError:
    """A system check's problem at the line it concerns: the context's rate, else the instance's parameter
    (naming the file:line the value came from when it is not the system file's), else the instance."""
    if p.context is not None:
        return system.source.error(("contexts", p.context, "rate"), str(p))
    comp = system.components.get(p.instance)
    if comp is None:
        return system.source.error((), str(p))
    origin = comp.configuration.origin(comp.active_set, p.parameter) if p.parameter else ""
    here = str(system.source.file) if system.source.file else None
    shown = origin and "--set" not in origin and not (here and origin.startswith(f"{here}:"))
    found = f" (value from {origin})" if shown else ""
    path: tuple[str, ...] = ("components", p.instance, "config", p.parameter or "")
    return system.source.error(path if p.parameter else path[:2], f"{p}{found}")


def _make_component(
    inst: str,
    cs: Any,
    spec: SystemSpec,
    source: SourceMap,
    base: Path,
    rtc_conf: RtcConf | None,
    contexts: dict[str, ExecutionContext],
    config_sets: dict[str, str] | None,
    problems: Problems,
) -> DataFlowComponent | None:
    at = ("components", inst)
    try:
        cls = resolve_type(cs.type, base)
    except (KeyError, ImportError, AttributeError, TypeError) as e:
        problems.add(source.error((*at, "type"), str(e).strip('"')))
        return None
    comp = cls(inst, base_dir=base)
    conf_path: Path | None = None
    conf_at: tuple[str, ...] = (*at, "config_file")
    if cs.config_file:
        conf_path = base / cs.config_file
    elif rtc_conf is not None:  # OpenRTM: <category>.<instance>.config_file wins over <category>.<type>.config_file
        conf_path = rtc_conf.config_files.get(inst) or rtc_conf.config_files.get(cs.type)
        conf_at = ("rtc_conf",)
    ok = True
    if conf_path is not None:
        try:
            comp.configuration.load(conf_path)
        except SourceError as e:
            problems.add(e)
            ok = False
        except ConfigurationError as e:
            problems.add(source.error(conf_at, str(e)))
            ok = False
    for key, value in cs.config.items():
        key_at = (*at, "config", key)
        try:
            comp.configuration.set_override(key, value, _where(source, key_at))
        except ConfigurationError as e:
            problems.add(source.error(key_at, _strip_where(str(e), source, key_at)))
            ok = False
    active = (config_sets or {}).get(inst) or cs.active_set or comp.configuration.file_active_set or "default"
    comp.active_set = active
    if ok:
        try:
            comp.config = comp.configuration.resolve(active)
        except ConfigurationError as e:
            given = [n for n in e.names if n in cs.config]
            path = (*at, "config", given[0]) if given else (*at, "active_set" if cs.active_set else "config")
            problems.add(source.error(path, str(e)))
        _check_inactive_sets(comp, active, source, conf_at, problems)
    if cs.context is None:
        if len(contexts) != 1:
            problems.add(source.error(at, f"{inst} needs `context:`, one of {', '.join(contexts)}"))
            return comp
        ec = next(iter(contexts.values()))
    elif cs.context not in contexts:
        problems.add(
            source.error((*at, "context"), f"unknown context {cs.context!r}; contexts: {', '.join(contexts)}")
        )
        return comp
    else:
        ec = contexts[cs.context]
    ec.add_component(comp)
    return comp


def _check_inactive_sets(
    comp: DataFlowComponent, active: str, source: SourceMap, conf_at: tuple[str, ...], problems: Problems
) -> None:
    """Every other set is validated too, as it would be resolved when activated (with the overrides above
    it): a bad value in a set that `conf act` could switch to is refused now, at the file:line of the value,
    not at the switch."""
    for set_name in comp.configuration.sets:
        if set_name == active:
            continue
        try:
            comp.configuration.resolve(set_name)
        except ConfigurationError as e:
            origin = comp.configuration.origin(set_name, e.names[0]) if e.names else ""
            file, _, line = origin.rpartition(":")
            if file and line.isdigit():  # said once, where the value is
                problems.add(SourceError(file, int(line), str(e).replace(f" (from {origin})", "")))
            else:
                problems.add(source.error(conf_at, str(e)))


def _where(source: SourceMap, path: tuple[Any, ...]) -> str:
    return f"{source.file}:{source.line(path)}" if source.file else ".".join(map(str, path))


def _strip_where(message: str, source: SourceMap, path: tuple[Any, ...]) -> str:
    """ConfigurationSets prefixes its messages with where the value came from; the SourceError says it too."""
    return message.removeprefix(f"{_where(source, path)}: ")


def _apply_overrides(
    components: dict[str, DataFlowComponent],
    overrides: list[tuple[str, str, str]] | tuple[()],
    config_sets: dict[str, str] | None,
    problems: Problems,
) -> None:
    for inst, param, value in overrides:
        if inst not in components:
            problems.add(SourceError("--set", None, f"no instance {inst!r}; instances: {', '.join(components)}"))
            continue
        comp = components[inst]
        try:
            comp.configuration.set_override(param, value, "--set")
            comp.config = comp.configuration.resolve(comp.active_set)
        except ConfigurationError as e:
            problems.add(SourceError("--set", None, str(e).removeprefix("--set: ")))
    for inst in config_sets or {}:
        if inst not in components:
            problems.add(
                SourceError("--config-set", None, f"no instance {inst!r}; instances: {', '.join(components)}")
            )


def _check_declared_ids(spec: SystemSpec, source: SourceMap, problems: Problems) -> None:
    """Two connections of the file that declare one ``id:`` (whatever their ports, local or in another process):
    refused at the second, naming the first's file:line. A connector id names one connector of the system:
    ``rtcpy dis ID`` removed the first of them alone, and two cross-process halves of one id shared one
    InPortCdr servant (one remake killed the other)."""
    first: dict[str, int] = {}
    for i, cn in enumerate(spec.connections):
        if not cn.id:
            continue
        if cn.id in first:
            j = first[cn.id]
            other = spec.connections[j]
            where = _where(source, ("connections", j, "id"))
            problems.add(
                source.error(
                    ("connections", i, "id"),
                    f"connector id {cn.id!r} is already the id of connection {j + 1} ({other.from_} -> {other.to}, "
                    f"{where}): an id names one connector of the system",
                )
            )
        else:
            first[cn.id] = i


@dataclass
class _Planned:
    """A connection of the file as `check_connectable` sees the ones already checked."""

    outport: Any
    inport: Any
    id: str
    profile: ConnectorProfile


def _check_connection(
    system: System, i: int, cn: ConnectionSpec, problems: Problems, planned: dict[int, list[_Planned]], cid: str
) -> None:
    """Validate one connection, against the ports the component classes declare and the connections of the file
    checked before it (duplicates, ids, an InPort's empty side, the transport), before anything is built.
    `cid` is the id start gives it (`connection_ids`: declared or derived), so a clash is seen here."""
    at = ("connections", i)
    try:
        profile = ConnectorProfile.from_properties(cn.properties)
    except PropertyError as e:
        problems.add(system.source.error((*at, "properties"), str(e)))
        return
    if is_remote(cn.from_) or is_remote(cn.to):  # corba: one end in another process (rtcpy.corba.front)
        _check_remote_ends(
            system, at, ((cn.from_, "from", OutPort, "an OutPort"), (cn.to, "to", InPort, "an InPort")), problems
        )
        return
    try:
        out = _find_port(system, cn.from_, (*at, "from"), OutPort, "an OutPort", declared=True)
        inp = _find_port(system, cn.to, (*at, "to"), InPort, "an InPort", declared=True)
    except SourceError as e:
        problems.add(e)
        return
    if out is None or inp is None:  # a port made in on_initialize: checked at start
        return
    outs, ins = planned.setdefault(id(out), []), planned.setdefault(id(inp), [])
    try:
        check_connectable(out, inp, profile, connector_id=cid, out_connectors=outs, in_connectors=ins)
    except PropertyError as e:
        problems.add(system.source.error((*at, "properties"), str(e)))
        return
    except PortError as e:
        problems.add(system.source.error((*at, "to"), str(e)))
        return
    p = _Planned(out, inp, cid, profile)
    outs.append(p)
    ins.append(p)


_DECLARED_IDS = uuid.UUID("7d3c1f52-0b8e-4a1e-9a57-3f6b1e2c9d40")  # the uuid5 namespace of declared connections


def connection_ids(spec: SystemSpec) -> list[str]:
    """The connector id of each of `spec`'s connections: its ``id:``, else a uuid5 of the system's name, both
    ends and how many connections between the same two ports come before it (a derived id that a connection
    of the file declares is derived again from itself until free). The running system and ``rtcpy export`` of
    the same file give a connection the same id, so rtshell's rtresurrect of the exported profile finds the
    connectors that exist and makes only the missing ones (with fresh uuids it failed).

    Stable as long as the file's connections between the same two ports keep their order: swapping two of
    them swaps their ids, inserting one before others shifts theirs (give ``id:`` where that matters). A
    connection with an end in another process gets a fresh uuid1 each run unless it declares ``id:``."""
    declared = {cn.id for cn in spec.connections if cn.id}
    derived = _derived_ids(spec.name, [(cn.from_, cn.to) for cn in spec.connections], declared)
    return [cn.id or d for cn, d in zip(spec.connections, derived, strict=True)]


def service_ids(spec: SystemSpec) -> list[str]:
    """The connector id of each ``services:`` entry as `rtcpy export` writes it and the CORBA servants show
    it (the same for every export of the file, as `connection_ids`)."""
    return _derived_ids(spec.name, [(f"service {sv.consumer}", sv.provider) for sv in spec.services], set())


def _derived_ids(system: str, ends: list[tuple[str, str]], taken: set[str]) -> list[str]:
    seen: dict[tuple[str, str], int] = {}
    ids = []
    for a, b in ends:
        nth = seen[(a, b)] = seen.get((a, b), -1) + 1
        cid = str(uuid.uuid5(_DECLARED_IDS, f"{system}\n{a}\n{b}\n{nth}"))
        for _ in range(len(taken)):  # a declared id took it: derived again (at most once per declared id;
            if cid not in taken:  # a clash left would be refused by the check, which sees these ids)
                break
            cid = str(uuid.uuid5(_DECLARED_IDS, cid))
        ids.append(cid)
    return ids


def is_remote(ref: str) -> bool:
    """``PATH/INSTANCE.PORT`` names a port of another process: INSTANCE bound at PATH on the naming service
    (``sensor/Urg_to_Obstacles0.obstacle`` → ``sensor/Urg_to_Obstacles0.rtc``; ``/ConsoleIn0.out`` at the
    root). The CORBA front end connects it once the far end is registered."""
    return "/" in ref


def _check_remote_ends(
    system: System,
    at: tuple[Any, ...],
    ends: tuple[tuple[str, str, type, str], tuple[str, str, type, str]],
    problems: Problems,
) -> None:
    """A data or service connection with one end in another process (`PATH/INSTANCE.PORT`): exactly one end
    remote, a `corba:` section, and the local end a port of the right kind. `ends` are (ref, key, kind, what)."""
    (a, _, _, _), (b, _, _, _) = ends
    if is_remote(a) and is_remote(b):
        problems.add(system.source.error(at, f"{a} -> {b}: one end must be a port of this system"))
        return
    if system.spec.corba is None:
        problems.add(system.source.error(at, f"{a} -> {b} reaches another process: add a corba: section"))
        return
    ref, key, kind, what = ends[1] if is_remote(a) else ends[0]
    try:
        _find_port(system, ref, (*at, key), kind, what, declared=True)
    except SourceError as e:
        problems.add(e)


def _find_port(
    system: System, ref: str, at: tuple[Any, ...], kind: type, what: str, *, declared: bool = False
) -> Any:
    """The port `INST.PORT` of kind `kind`, or a SourceError at `at`. With `declared`, a port the component
    does not declare is accepted as None when the component's type adds ports in on_initialize."""
    inst, sep, port = ref.partition(".")
    if not sep:
        raise system.source.error(at, f"{ref!r} is not INSTANCE.PORT")
    if inst not in system.components:
        if declared and inst in system.spec.components:
            return None  # its type could not be built: already reported
        raise system.source.error(at, f"unknown instance {inst!r}; instances: {', '.join(system.spec.components)}")
    comp = system.components[inst]
    p = comp.ports.get(port)
    if p is None and declared and comp.dynamic_ports:
        return None
    if p is None or not isinstance(p, kind):
        fitting = [n for n, q in comp.ports.items() if isinstance(q, kind)]
        found = "no such port" if p is None else f"{port} is {type(p).__name__}"
        raise system.source.error(
            at, f"{ref}: {found}; {inst} ({comp.type_name}) has as {what}: {', '.join(fitting) or '(none)'}"
        )
    return p
