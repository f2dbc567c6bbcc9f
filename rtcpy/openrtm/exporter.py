"""`rtcpy export` (a system file → RTSProfile) and `cryo` (a running System → a system file, as rtcryo).

    export_profile("systems/avoid.yaml", "avoid.xml")     # or .yaml: the RTSProfile that RTSystemEditor,
                                                          # rtresurrect and rtsprofile-aist read
    spec, conf_files = system_to_spec(system, "saved.yaml")   # the running system after its changes

The RTSProfile carries what RTSystemEditor shows and rtresurrect restores: components (id
`RTC:<vendor>:<category>:<type>:<version>`, ports with their data types, every configuration set with the
active one), one execution context per component, data-port connectors with their id and OpenRTM property
names, service-port connectors and the StartUp/ShutDown order. What only rtcpy needs to rebuild the same
system rides in `rtsExt:Properties`, which OpenRTM tools keep and ignore: the component's rtcpy type
(`rtcpy.type`) and its context's name (`rtcpy.context`), so `rtcpy import` of an exported profile gives the
same system back (a test holds it to that).

rtsprofile-aist cannot read execution-context participants back (see `profile.py`), so a shared context is
written as one context per component with the same `rtcpy.context`.
"""

from __future__ import annotations

import datetime
import os
from pathlib import Path
from typing import Any

from .._config.properties import read_properties, read_rtc_conf
from .._ports.profile import ConnectorProfile
from .._ports.services import ServiceProvider
from .._system.build import System, connection_ids, resolve_type, service_ids
from .._system.spec import ComponentSpec, ConnectionSpec, ContextSpec, ServiceSpec, SystemSpec, parse_system
from ..corba import naming
from .scan import declared_ports

__all__ = ["SHORT_PROPERTIES", "export_profile", "long_properties", "profile_text", "system_to_spec"]

# The YAML spellings of connector properties (rtcpy._ports.profile) → OpenRTM's names.
SHORT_PROPERTIES = {
    "dataflow": "dataport.dataflow_type",
    "dataflow_type": "dataport.dataflow_type",
    "interface": "dataport.interface_type",
    "interface_type": "dataport.interface_type",
    "subscription": "dataport.subscription_type",
    "subscription_type": "dataport.subscription_type",
    "push_rate": "dataport.publisher.push_rate",
    "push_policy": "dataport.publisher.push_policy",
    "skip_count": "dataport.publisher.skip_count",
    "endian": "dataport.serializer.cdr.endian",
    "allow_dup_connection": "dataport.allow_dup_connection",
    "buffer_length": "dataport.buffer.length",
    "full_policy": "dataport.buffer.write.full_policy",
    "write_full_policy": "dataport.buffer.write.full_policy",
    "write_timeout": "dataport.buffer.write.timeout",
    "empty_policy": "dataport.buffer.read.empty_policy",
    "read_empty_policy": "dataport.buffer.read.empty_policy",
    "read_timeout": "dataport.buffer.read.timeout",
}
# Written as the connector's attributes, not among its properties. The push rate is both: rtshell's
# rtresurrect never sends pushInterval, only the properties (as rtcryo writes them), so without the property a
# connector remade from the file ran at the default rate.
_ATTRIBUTES = ("dataport.dataflow_type", "dataport.subscription_type", "dataport.interface_type")


def long_properties(props: dict[str, Any]) -> dict[str, Any]:
    """Connector properties with OpenRTM's names (validated first: PropertyError names a bad one)."""
    ConnectorProfile.from_properties(props)
    return {SHORT_PROPERTIES.get(k, k): v for k, v in props.items()}


# -- export ----------------------------------------------------------------------------------------------------
def export_profile(system_file: str | Path, output: str | Path, left_out: list[str] | None = None) -> Path:
    """Write the RTSProfile of a system file (`.xml`, else the YAML form); returns the path. What the profile
    cannot hold is appended to `left_out`, one line each (see `profile_text`)."""
    output = Path(output)
    output.write_text(profile_text(system_file, output, left_out), encoding="utf-8")
    return output


def profile_text(system_file: str | Path, output: str | Path, left_out: list[str] | None = None) -> str:
    """The RTSProfile text of a system file, with paths relative to where `output` will be.

    A connection with an end in another process (``PATH/INSTANCE.PORT``: a component of another rtcpy system
    or an OpenRTM-aist one) cannot be written: an RTSProfile connector names both components by their id
    (``RTC:vendor:category:type:version``), which only the far component knows. It is left out and said in
    `left_out`; rtshell's rtcryo of the running system, which asks every component, saves it."""
    system_file, output = Path(system_file), Path(output)
    spec, _ = parse_system(system_file)
    exporter = _Exporter(spec, system_file.parent, output)
    text = exporter.text()
    if left_out is not None:
        left_out.extend(exporter.left_out)
    return text


class _Exporter:
    def __init__(self, spec: SystemSpec, base: Path, output: Path) -> None:
        self.spec, self.base, self.output = spec, base, output
        self.rtc_conf = read_rtc_conf(base / spec.rtc_conf) if spec.rtc_conf else None
        self.ids: dict[str, str] = {}
        self.ports: dict[str, dict[str, tuple[str, str]]] = {}
        self.left_out: list[str] = []

    def _local(self, kind: str, i: int, a: str, b: str) -> bool:
        """False (and said in `left_out`) for a connection with an end in another process."""
        if "/" not in a and "/" not in b:
            return True
        self.left_out.append(
            f"{kind}[{i}] {a} -> {b}: an end in another process (its component id is known only there); "
            "left out of the profile (rtshell's rtcryo of the running system saves it)"
        )
        return False

    def text(self) -> str:
        from rtsprofile.rts_profile import RtsProfile

        p = RtsProfile()
        p.id = f"RTSystem:rtcpy:{self.spec.name}:1.0"
        p.abstract = f"exported by rtcpy from {self.spec.name}"
        p.version = "0.2"
        now = datetime.datetime.now().replace(microsecond=0).isoformat()
        p.creation_date = p.update_date = now
        for inst, cs in self.spec.components.items():
            p.components.append(self._component(inst, cs))
        for i, (cn, cid) in enumerate(zip(self.spec.connections, connection_ids(self.spec), strict=True)):
            if self._local("connections", i, cn.from_, cn.to):
                p.data_port_connectors.append(self._connector(cn, cid))
        for i, (sv, sid) in enumerate(zip(self.spec.services, service_ids(self.spec), strict=True)):
            if self._local("services", i, sv.provider, sv.consumer):
                p.service_port_connectors.append(self._service(sv, sid))
        order = list(self.spec.activation_order or [])
        order += [n for n in self.spec.components if n not in order]
        from rtsprofile.message_sending import ShutDown, StartUp

        p.startup = StartUp(targets=self._order(order))  # fresh lists: rtsprofile's default one is shared
        p.shutdown = ShutDown(targets=self._order(list(reversed(order))))
        if self.spec.rtc_conf:
            p.properties["rtcpy.rtc_conf"] = os.path.relpath(
                (self.base / self.spec.rtc_conf).resolve(), self.output.parent.resolve()
            )
        return str(p.save_to_xml() if self.output.suffix == ".xml" else p.save_to_yaml())

    # -- components -------------------------------------------------------------------------------------------
    def _component(self, inst: str, cs: ComponentSpec) -> Any:
        from rtsprofile.component import Component
        from rtsprofile.config_set import ConfigurationData, ConfigurationSet
        from rtsprofile.exec_context import ExecutionContext
        from rtsprofile.ports import DataPort, ServicePort

        cls = resolve_type(cs.type, self.base)
        ident = naming.identity(cls)
        cid = f"RTC:{ident['vendor']}:{ident['category']}:{cls.type_name}:{ident['version']}"
        self.ids[inst] = cid
        sets, active = self._sets(inst, cs)
        c = Component(id=cid, path_uri=self._path_uri(inst, cls.type_name, ident), active_configuration_set=active,
                      instance_name=inst, is_required=True)  # fmt: skip
        c.properties["rtcpy.type"] = self._type_ref(cs.type)
        ports = self._ports_of(cs.type, cls)
        self.ports[inst] = ports
        for name, (kind, type_name) in ports.items():
            if kind in ("in", "out"):
                dp = DataPort(name=f"{inst}.{name}")
                dp.properties["port.port_type"] = "DataInPort" if kind == "in" else "DataOutPort"
                if type_name:
                    dp.properties["dataport.data_type"] = _repo_id(type_name)
                c.data_ports.append(dp)
            else:
                sp = ServicePort(name=f"{inst}.{name}")
                sp.properties["port.port_type"] = "CorbaPort"
                c.service_ports.append(sp)
        for set_name, values in sets.items():
            cfg = ConfigurationSet(id=set_name)
            for k, v in values.items():
                cfg.configuration_data.append(ConfigurationData(name=k, data=str(v)))
            c.configuration_sets.append(cfg)
        ctx_name = cs.context or next(iter(self.spec.contexts), "default")
        ctx = self.spec.contexts.get(ctx_name, ContextSpec())
        kind = "ExtTrigExecutionContext" if ctx.type == "stepped" else "PeriodicExecutionContext"
        rate = ctx.rate or (self.rtc_conf.periodic_rate if self.rtc_conf else None) or 40.0
        ec = ExecutionContext(id="0", kind=kind, rate=float(rate) if ctx.type == "periodic" else 0.0)
        ec.properties["rtcpy.context"] = ctx_name
        c.execution_contexts.append(ec)
        return c

    def _path_uri(self, inst: str, type_name: str, ident: dict[str, str]) -> str:
        """Where rtresurrect and rtstart look the component up: ``<name server>/<name>``, the first name server
        and naming format of the ``corba:`` section (as rtcryo writes them for a running system); without
        one, ``localhost/<instance>.rtc``.

        A format with ``%p`` (the running process's id) or ``$(VAR)`` / ``${VAR}`` (its environment) names
        something only the running process knows: expanded here it would give the exporter's pid and
        environment. Such a component gets ``<name server>/<instance>.rtc`` and a `left_out` line. ``%h``
        (the host name) is expanded here: export on the host that runs the system."""
        corba = self.spec.corba
        if corba is None or not corba.nameservers:
            return f"localhost/{inst}.rtc"
        fmt = corba.naming_format.split(",")[0].strip()
        if "%p" in fmt.replace("%%", "") or naming.has_variables(fmt):
            fallback = f"{corba.nameservers[0]}/{inst}.rtc"
            self.left_out.append(
                f"components.{inst}: naming format {fmt!r} depends on the running process (its pid or its "
                f"environment), not expanded here; path written as {fallback} (rtshell's rtcryo of the running "
                "system writes the real one)"
            )
            return fallback
        fields = {"instance_name": inst, "type_name": type_name, **ident}
        first = naming.names(corba.naming_format, fields)[0]
        return f"{corba.nameservers[0]}/{naming.to_path(first)}"

    def _type_ref(self, type_ref: str) -> str:
        """`openrtm:` paths rewritten relative to the exported file (they are relative to the system file)."""
        if not type_ref.startswith("openrtm:"):
            return type_ref
        path = (self.base / type_ref.removeprefix("openrtm:")).resolve()
        return f"openrtm:{os.path.relpath(path, self.output.parent.resolve())}"

    def _ports_of(self, type_ref: str, cls: Any) -> dict[str, tuple[str, str]]:
        if type_ref.startswith("openrtm:"):
            return declared_ports(Path(cls.legacy_file).read_text(encoding="utf-8", errors="replace"))
        kinds = {"in": "in", "out": "out", "provided": "provider", "required": "consumer"}
        return {n: (kinds[p.direction], p.type_name) for n, p in cls.declared_ports().items()}

    def _sets(self, inst: str, cs: ComponentSpec) -> tuple[dict[str, dict[str, str]], str]:
        """Every set of the component's conf file (hidden `__widget__` / `__constraints__` included, as rtcryo
        saves them), with `config:` overrides in every set; and the active set."""
        conf: Path | None = None
        if cs.config_file:
            conf = self.base / cs.config_file
        elif self.rtc_conf is not None:
            found = self.rtc_conf.config_files.get(inst) or self.rtc_conf.config_files.get(cs.type)
            conf = Path(found) if found else None
        sets: dict[str, dict[str, str]] = {}
        active = "default"
        if conf is not None:
            props = read_properties(conf)
            for k, v in props.values.items():
                if k == "configuration.active_config":
                    active = v
                parts = k.split(".", 2)
                if parts[0] == "conf" and len(parts) == 3:
                    sets.setdefault(parts[1], {})[parts[2]] = v
        if cs.config:
            sets.setdefault("default", {})
            for values in [v for n, v in sets.items() if not n.startswith("__")]:
                values.update({k: naming.value_text(v) for k, v in cs.config.items()})
        return sets, cs.active_set or active

    # -- connectors -------------------------------------------------------------------------------------------
    def _connector(self, cn: ConnectionSpec, connector_id: str) -> Any:
        """The connector as the running system shows it (rtresurrect takes a connection whose id it finds as
        existing only when every property of the file equals the running one's text): the id the system
        gives it (`connection_ids`), its interface type as the servants show it (``corba_cdr``: see
        `naming.shown_interface`) and
        the properties that differ from the defaults or were written, under the names and in the text the
        CORBA servants show (``write_timeout: 1`` is ``1.0``; ``inport.buffer.length`` is
        ``dataport.buffer.length``)."""
        from rtsprofile.port_connectors import DataPortConnector
        from rtsprofile.targets import TargetPort

        props = long_properties(cn.properties)
        profile = ConnectorProfile.from_properties(props)
        shown, default = profile.properties(), ConnectorProfile().properties()
        a, ap = cn.from_.split(".", 1)
        b, bp = cn.to.split(".", 1)
        type_name = self.ports.get(a, {}).get(ap, ("", ""))[1]
        push_rate = float(props["dataport.publisher.push_rate"]) if "dataport.publisher.push_rate" in props else 0.0
        c = DataPortConnector(
            connector_id=connector_id,
            name=cn.name or f"{ap}_{bp}",
            data_type=_repo_id(type_name) if type_name else "",
            interface_type=naming.shown_interface(profile.interface_type),
            data_flow_type=profile.dataflow_type,
            subscription_type=profile.subscription_type,  # OpenRTM's flush when unset: rtresurrect sends it
            push_interval=push_rate,
            source_data_port=TargetPort(self.ids[a], a, f"{a}.{ap}"),
            target_data_port=TargetPort(self.ids[b], b, f"{b}.{bp}"),
        )
        for k, v in shown.items():
            if k not in _ATTRIBUTES and (k in props or default.get(k) != v):
                c.properties[k] = naming.value_text(v)
        return c

    def _service(self, sv: ServiceSpec, connector_id: str) -> Any:
        from rtsprofile.port_connectors import ServicePortConnector
        from rtsprofile.targets import TargetPort

        a, ap = sv.consumer.split(".", 1)
        b, bp = sv.provider.split(".", 1)
        return ServicePortConnector(
            connector_id=connector_id,
            name=f"{ap}_{bp}",
            source_service_port=TargetPort(self.ids[a], a, f"{a}.{ap}"),
            target_service_port=TargetPort(self.ids[b], b, f"{b}.{bp}"),
        )

    def _order(self, order: list[str]) -> list[Any]:
        from rtsprofile.message_sending import WaitTime
        from rtsprofile.targets import TargetExecutionContext

        # WaitTime 0, not a bare Condition: rtsprofile-aist cannot read a bare one back from YAML
        return [
            WaitTime(wait_time=0, sequence=i, target_component=TargetExecutionContext(self.ids[inst], inst, "0"))
            for i, inst in enumerate(order)
        ]


def _repo_id(type_name: str) -> str:
    """`RTC::TimedLong` → `IDL:RTC/TimedLong:1.0` (OpenRTM's dataport.data_type)."""
    return type_name if type_name.startswith("IDL:") else f"IDL:{type_name.replace('::', '/')}:1.0"


# -- cryo ------------------------------------------------------------------------------------------------------
def system_to_spec(
    system: System, output: str | Path, left_out: list[str] | None = None
) -> tuple[SystemSpec, dict[str, str]]:
    """A running system as it is now (rtcryo): the connectors it has (made or removed at run time, with their
    ids and properties), each component's active set and the values of every set (changed at run time
    included), the contexts' current rates. Returns the spec and the conf files it names (path relative to
    `output`'s directory → text); paths of the original spec are rewritten relative to `output`.

    Connections of the file with an end in another process (``PATH/INSTANCE.PORT``) are kept as declared: the
    CORBA front end makes them whenever both ends are up, and makes them again after a disconnection. A
    connector to another process made at run time (rtcon) names its far end by port name only, not by its
    naming-service path: it cannot be written, and is said in `left_out`."""
    output = Path(output)
    out_dir = output.parent.resolve()
    spec = system.spec

    def rebase(rel: str) -> str:
        return os.path.relpath((system.base_dir / rel).resolve(), out_dir)

    contexts = {}
    for name, ec in system.contexts.items():
        if ec.kind == "stepped":
            contexts[name] = ContextSpec(type="stepped")
        else:
            contexts[name] = ContextSpec(type="periodic", rate=float(getattr(ec, "rate", 40.0)))
    components: dict[str, ComponentSpec] = {}
    conf_files: dict[str, str] = {}
    for inst, comp in system.components.items():
        cs = spec.components[inst]
        type_ref = cs.type
        if type_ref.startswith("openrtm:"):
            type_ref = "openrtm:" + rebase(type_ref.removeprefix("openrtm:"))
        conf = comp.configuration
        rel = f"{output.stem}_conf/{inst}.conf"
        conf_files[rel] = _conf_of(inst, comp.type_name, conf, comp.active_set)
        components[inst] = ComponentSpec(
            type=type_ref,
            context=comp.ec.name if comp.ec is not None else cs.context,
            config_file=rel,
            active_set=comp.active_set if comp.active_set != "default" else None,
            config=dict(conf.overrides),
        )
    by_id = {cn.id: cn for cn in spec.connections if cn.id}
    remote = [cn for cn in spec.connections if "/" in cn.from_ or "/" in cn.to]
    declared = {cn.id for cn in remote if cn.id} | {cn.name or f"{cn.from_}->{cn.to}" for cn in remote}
    connections = list(remote)
    for c in system.connectors:
        if c.outport is None or c.inport is None:
            if c.id not in declared and c.name not in declared and left_out is not None:
                left_out.append(f"connector {c.id} ({c.source} -> {c.target}) to another process, made at run time")
            continue
        original = by_id.get(c.id)
        props = dict(original.properties) if original is not None else _explicit(c.profile)
        label: str | None = c.name if c.name != f"{c.source}→{c.target}" else None
        connections.append(
            ConnectionSpec.model_validate(
                {"from": c.outport.full_name, "to": c.inport.full_name, "properties": props, "id": c.id, "name": label}
            )
        )
    services = _services(system, left_out)
    new = SystemSpec(
        name=spec.name,
        rtc_conf=rebase(spec.rtc_conf) if spec.rtc_conf else None,
        contexts=contexts,
        components=components,
        connections=connections,
        services=services,
        activation_order=list(system.activation_order),
        corba=spec.corba,
    )
    return new, conf_files


def _services(system: System, left_out: list[str] | None) -> list[ServiceSpec]:
    """The service connections of the running system: those between two of its ports as they are now, and
    those of the file with an end in another process as declared (the CORBA front end binds them whenever
    both ends are up). A consumer bound at run time (rtcon) to a provider in another process has no
    naming-service path here: it is said in `left_out`, not written."""
    declared = [sv for sv in system.spec.services if "/" in sv.provider or "/" in sv.consumer]
    bound_by_file = {sv.consumer for sv in declared}
    services = list(declared)
    for comp in system.components.values():
        for port in comp.ports.values():
            provider = getattr(port, "provider", None)
            if port.direction != "required" or provider is None:
                continue
            if isinstance(provider, ServiceProvider):
                services.append(ServiceSpec(provider=provider.full_name, consumer=port.full_name))
            elif port.full_name not in bound_by_file and left_out is not None:
                cid = getattr(provider, "connector_id", "?")
                far = getattr(provider, "far", "") or "a provider"
                left_out.append(f"service connector {cid} ({port.full_name} -> {far}) to another process, bound "
                                "at run time")  # fmt: skip
    return services


def _explicit(profile: ConnectorProfile) -> dict[str, Any]:
    """The properties of a connector made at run time that differ from OpenRTM's defaults, long names."""
    default = ConnectorProfile().properties()
    return {k: v for k, v in profile.properties().items() if default.get(k) != v}


def _conf_of(inst: str, type_name: str, conf: Any, active: str) -> str:
    lines = [f"# Configuration sets of {inst} ({type_name}) as they were running, saved by rtcpy cryo", ""]
    lines += [f"configuration.active_config: {active}", ""]
    for set_name, values in conf.sets.items():
        for name, value in values.items():
            lines.append(f"conf.{set_name}.{name}: {naming.value_text(value)}")
        lines.append("")
    constraints = {n: c.text for n, c in conf.constraints.items()}
    for meta, values in (("__widget__", conf.widgets), ("__constraints__", constraints)):
        for name, value in values.items():
            lines.append(f"conf.{meta}.{name}: {value}")
    return "\n".join(lines) + "\n"
