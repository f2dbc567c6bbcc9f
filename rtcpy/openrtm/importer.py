"""`rtcpy import`: a legacy OpenRTM system (RTSProfile + rtc.conf + component .conf files) → a system file.

    result = import_system("avoid.xml", rtc_confs=["rtc.conf"], output="systems/legacy_avoid.yaml")
    result.write()      # the system YAML, a .conf per component (its sets), an rtc.conf of the logger keys
    print(result.report())

What maps to what (OpenRTM → rtcpy), and the choices where OpenRTM and rtcpy differ:

- **component** → a component of the same instance name. Its type (from the id `RTC:vendor:category:type:version`)
  resolves, first match wins: `--map TYPE=target` (or `--map INSTANCE=target`), the component property
  `rtcpy.type` (written by `rtcpy export`), `<dir>/<Type>.py` or `<dir>/<Type>/<Type>.py` in a `--legacy-dir`
  (→ `openrtm:path`, the legacy file run unchanged), an rtcpy type of the same name. A type that does not
  resolve leaves its component out (written as a comment, exit code 1: use `--map`).
- **configuration**, in OpenRTM's precedence: the type's conf file (`<category>.<type>.config_file`) <
  rtc.conf's `<category>.<type>.*` keys < the instance's conf file < rtc.conf's `<category>.<instance>.*` <
  the RTSProfile's configuration sets (what the running system had). The result is written as one OpenRTM
  `.conf` per component next to the output (`<output>_conf/<instance>.conf`, every value under a comment
  naming the file and line it came from). The active set is the RTSProfile's, else the conf file's.
- **execution contexts** → contexts: one per OpenRTM context (its owner and its participants), named
  `<owner>_ec<id>`; `--merge-contexts` joins the periodic ones of equal rate (in activation order: the
  rtcpy way, one ordered cycle). The rate is the RTSProfile's, else the component's `exec_cxt.periodic.rate`,
  else rtc.conf's, else OpenRTM's 1000 Hz. ExtTrig/OpenHRP/Simulator contexts → `stepped`. An EC property
  `rtcpy.context` (written by export) names the context.
- **data-port connectors** → connections with their id, name and every property (OpenRTM's long names);
  `corba_cdr`/`CORBA_Any` become in-process (both ends are in this process). Runtime keys (IORs,
  `dataport.data_type`) are not kept. A connector to a port the component's type does not have is left out.
- **service-port connectors** → services; which end provides is read from the component types.
- **StartUp / Activation** order → activation_order; rtc.conf's `manager.components.precreate`,
  `preconnect` and `preactivation` add components, connections and order the profile lacks.
- rtc.conf's `logger.enable`, `logger.log_level`, `logger.file_name` and `exec_cxt.periodic.rate` → an rtc.conf
  next to the output (`rtc_conf:`).

Everything else is listed as not mapped, with its file and line (or element), in the report and as comments
in the output: nothing is dropped silently.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._config.properties import PropertyFile, read_properties
from .._core.context import MAX_RATE, MIN_RATE
from .._ports.profile import ConnectorProfile, PropertyError
from .._system.build import resolve_type
from .._system.spec import ComponentSpec, ConnectionSpec, ContextSpec, ServiceSpec, SystemSpec
from .profile import ProfileDoc, read_profile
from .scan import declared_ports

__all__ = ["ImportResult", "Note", "import_system"]

# the rtc.conf keys rtcpy reads, kept in the rtc.conf written beside the system
_RTC_CONF_KEPT = ("logger.enable", "logger.log_level", "logger.file_name", "exec_cxt.periodic.rate",
                  "exec_cxt.periodic.priority", "exec_cxt.priority", "exec_cxt.periodic.cpu_affinity",
                  "exec_cxt.cpu_affinity", "exec_cxt.periodic.cpu_dma_latency",
                  "exec_cxt.periodic.spin_us")  # fmt: skip
DEFAULT_RATE = 1000.0  # [Hz] OpenRTM's exec_cxt.periodic.rate when nothing sets one
STEPPED_KINDS = {"ExtTrigExecutionContext", "OpenHRPExecutionContext", "SimulatorExecutionContext"}
PERIODIC_KINDS = {"PeriodicExecutionContext", "RTPreemptEC", "ArtExecutionContext", ""}
_GENERIC_NAMESPACES = {"corba", "logger", "manager", "naming", "timer", "exec_cxt", "sdo", "ec", "port", "config",
                       "module", "os", "main", "lang", "corba_cdr"}  # fmt: skip
_MANAGER_KEYS = {f"manager.components.{k}" for k in ("precreate", "preconnect", "preactivation")}
_RUNTIME_KEYS = ("dataport.corba_cdr.", "dataport.data_type", "dataport.interface_type", "port.")


@dataclass(frozen=True)
class Note:
    """One thing the import could not carry over (or changed): where it is, and what happened to it."""

    where: str
    what: str
    left_out: bool = False  # a component or connection that is not in the output (exit code 1)

    def __str__(self) -> str:
        return f"{self.where}: {self.what}"


@dataclass
class _Comp:
    instance: str
    type_name: str
    category: str
    vendor: str
    version: str
    target: str | None = None  # the rtcpy type
    how: str = ""
    ports: dict[str, tuple[str, str]] | None = None  # name → (kind, type); None: unknown
    sets: dict[str, dict[str, tuple[str, str]]] = field(default_factory=dict)  # set → name → (value, where)
    meta: dict[str, dict[str, tuple[str, str]]] = field(default_factory=dict)  # __widget__ / __constraints__
    active: str | None = None
    active_where: str = ""
    rate: tuple[float, str] | None = None  # the component's own exec_cxt.periodic.rate, and where
    files: list[Path] = field(default_factory=list)  # conf files read for it


@dataclass
class ImportResult:
    spec: SystemSpec
    output: Path
    conf_files: dict[str, str]  # path relative to the output's directory → text
    rtc_conf: str | None  # text of the generated rtc.conf
    notes: list[Note]
    sources: list[Path]
    left_out: list[str]  # YAML lines written as comments
    header: list[str]

    @property
    def complete(self) -> bool:
        return not any(n.left_out for n in self.notes)

    def yaml_text(self) -> str:
        from .specfile import spec_yaml

        footer = ["not imported (file:line: what)"] + [f"  {n}" for n in self.sorted_notes()] if self.notes else []
        return spec_yaml(self.spec, header=self.header, footer=footer, commented=self.left_out)

    def write(self) -> list[Path]:
        """Write the system file and its conf files; returns the paths written."""
        out = self.output
        out.parent.mkdir(parents=True, exist_ok=True)
        written = []
        for rel, text in self.conf_files.items():
            p = out.parent / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text, encoding="utf-8")
            written.append(p)
        if self.rtc_conf is not None and self.spec.rtc_conf:
            p = out.parent / self.spec.rtc_conf
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(self.rtc_conf, encoding="utf-8")
            written.append(p)
        out.write_text(self.yaml_text(), encoding="utf-8")
        written.append(out)
        return written

    def report(self) -> str:
        lines = [f"imported {', '.join(str(s) for s in self.sources)} → {self.output}"]
        lines.append(
            f"  {len(self.spec.components)} components, {len(self.spec.connections)} connections, "
            f"{len(self.spec.services)} service connections, contexts {', '.join(self.spec.contexts) or '-'}"
        )
        if self.notes:
            notes = self.sorted_notes()
            lines.append(f"  not mapped or changed ({len(notes)}):")
            lines += [f"    {n}" for n in notes]
        return "\n".join(lines)

    def sorted_notes(self) -> list[Note]:
        """By file, then line; the same message at several places of one file is one note (`f:3, 7, 12`)."""

        def key(n: Note) -> tuple[str, int]:
            file, _, line = n.where.rpartition(":")
            return (file, int(line)) if line.isdigit() else (n.where, 0)

        merged: dict[tuple[str, str, bool], list[str]] = {}
        for n in sorted(self.notes, key=key):
            file, _, line = n.where.rpartition(":")
            if not line.isdigit():
                file, line = n.where, ""
            places = merged.setdefault((file, n.what, n.left_out), [])
            if line and line not in places:
                places.append(line)
        out = [Note(f"{f}:{', '.join(ls)}" if ls else f, what, lo) for (f, what, lo), ls in merged.items()]
        return sorted(out, key=key)


def import_system(
    profile_path: str | Path,
    *,
    output: str | Path,
    rtc_confs: Sequence[str | Path] = (),
    maps: Mapping[str, str] | None = None,
    legacy_dirs: Sequence[str | Path] = (),
    merge_contexts: bool = False,
    name: str | None = None,
) -> ImportResult:
    """Read a legacy system and map it (module docstring); nothing is written until `result.write()`."""
    return _Importer(Path(profile_path), Path(output), rtc_confs, maps or {}, legacy_dirs, merge_contexts, name).run()


class _Importer:
    def __init__(
        self,
        profile_path: Path,
        output: Path,
        rtc_confs: Sequence[str | Path],
        maps: Mapping[str, str],
        legacy_dirs: Sequence[str | Path],
        merge_contexts: bool,
        name: str | None,
    ) -> None:
        self.profile_path = profile_path
        self.output = output
        self.out_dir = output.parent
        self.rtc_paths = [Path(p) for p in rtc_confs]
        self.maps = dict(maps)
        self.legacy_dirs = [Path(d) for d in legacy_dirs]
        self.merge = merge_contexts
        self.name = name
        self.notes: list[Note] = []
        self.left_out: list[str] = []
        self.doc: ProfileDoc
        self.rtc: list[PropertyFile] = []
        self.comps: dict[str, _Comp] = {}

    def note(self, where: str, what: str, left_out: bool = False) -> None:
        self.notes.append(Note(where, what, left_out))

    # -- the whole import -----------------------------------------------------------------------------------
    def run(self) -> ImportResult:
        self.doc = read_profile(self.profile_path)
        prof = self.doc.profile
        carried = prof.properties.get("rtcpy.rtc_conf")  # written by rtcpy export
        if carried and not self.rtc_paths:
            path = self.profile_path.parent / str(carried)
            if path.is_file():
                self.rtc_paths.append(path)
            else:
                self.note(self.doc.path.name, f"rtcpy.rtc_conf {carried}: no such file (logger settings not kept)")
        self.rtc = [read_properties(p) for p in self.rtc_paths]
        self._system_notes(prof)
        for c in prof.components:
            self._component(c)
        self._precreated()
        for comp in self.comps.values():
            self._configuration(comp)
        contexts, members = self._contexts(prof)
        order = self._activation_order(prof)
        components = self._component_specs(members, order)
        connections = self._connections(prof) + self._preconnections()
        services = self._services(prof)
        rtc_text = self._rtc_conf()
        spec = SystemSpec(
            name=self._system_name(prof),
            rtc_conf=self._rtc_conf_name() if rtc_text is not None else None,
            contexts=contexts,
            components=components,
            connections=connections,
            services=services,
            activation_order=[n for n in order if n in components] or None,
        )
        return ImportResult(
            spec=spec,
            output=self.output,
            conf_files=self._conf_texts(),
            rtc_conf=rtc_text,
            notes=self.notes,
            sources=[self.profile_path, *self.rtc_paths, *sorted({f for c in self.comps.values() for f in c.files})],
            left_out=self.left_out,
            header=self._header(prof),
        )

    def _system_name(self, prof: Any) -> str:
        if self.name:
            return self.name
        parts = str(prof.id).split(":")
        base = parts[2] if len(parts) >= 4 and parts[2] else self.output.stem
        return re.sub(r"[^A-Za-z0-9_.-]", "_", base)[:64] or "imported"

    def _header(self, prof: Any) -> list[str]:
        lines = [
            f"Imported by `rtcpy import` from {os.path.relpath(self.profile_path, self.out_dir)}"
            + "".join(f", {os.path.relpath(p, self.out_dir)}" for p in self.rtc_paths),
            f"RTSProfile {prof.id} version {prof.version}, saved {prof.update_date}",
        ]
        if prof.abstract:
            lines.append(f"abstract: {prof.abstract}")
        if prof.comment:
            lines.append(f"comment: {prof.comment}")
        files = sorted({os.path.relpath(f, self.out_dir) for c in self.comps.values() for f in c.files})
        if files:
            lines.append("component conf files read: " + ", ".join(files))
        lines.append("What did not map is listed at the end of this file.")
        return lines

    def _system_notes(self, prof: Any) -> None:
        if prof.groups:
            self.note(self.doc.path.name, f"{len(prof.groups)} component groups: rtcpy has no groups")
        for tag, seq in (("Deactivation", prof.deactivation), ("Resetting", prof.resetting),
                         ("Initializing", prof.initializing), ("Finalizing", prof.finalizing)):  # fmt: skip
            if seq is not None and getattr(seq, "targets", None):
                self.note(self.doc.where(tag), f"{tag} order: rtcpy follows the reverse activation order")
        for k, v in prof.properties.items():
            if k != "rtcpy.rtc_conf":
                self.note(self.doc.path.name, f"system property {k}={v}: not mapped")

    # -- components -----------------------------------------------------------------------------------------
    def _component(self, c: Any) -> None:
        inst = str(c.instance_name)
        where = self.doc.where("component", inst)
        parts = str(c.id).split(":")
        if len(parts) == 5:
            _, vendor, category, type_name, version = parts
        else:
            vendor, category, version = "", "", ""
            type_name = parts[-2] if len(parts) >= 2 else str(c.id)
            self.note(where, f"component id {c.id!r} is not RTC:vendor:category:type:version; type {type_name}")
        comp = _Comp(inst, type_name, category, vendor, version)
        comp.target, comp.how = self._resolve(inst, type_name, c.properties.get("rtcpy.type"))
        if comp.target is None:
            self.note(where, f"{inst}: type {type_name} does not resolve to an rtcpy type: use --map {type_name}=TYPE "
                      "or --legacy-dir (component left out)", left_out=True)  # fmt: skip
        comp.ports = self._ports_of(comp.target)
        self.comps[inst] = comp
        self._component_notes(c, comp, where)
        for cs in c.configuration_sets:
            sid = str(cs.id)
            target = comp.meta if sid in ("__widget__", "__constraints__") else comp.sets
            values = target.setdefault(sid, {})
            for d in cs.configuration_data:
                values[str(d.name)] = (str(d.data), self.doc.where("component", inst, "set", sid, str(d.name)))
        if c.active_configuration_set:
            comp.active = str(c.active_configuration_set)
            comp.active_where = self.doc.where("component", inst)

    def _component_notes(self, c: Any, comp: _Comp, where: str) -> None:
        lost = []
        if c.path_uri:
            lost.append(f"pathUri {c.path_uri} (naming path; rtcpy keeps the instance name)")
        if c.composite_type not in (None, 0) and str(c.composite_type) not in ("None", "0"):
            lost.append(f"compositeType {c.composite_type}")
        if not c.is_required:
            lost.append("isRequired false (rtcpy starts every component)")
        if c.location is not None:
            lost.append("rtsExt:Location (editor layout)")
        if comp.vendor or comp.version:
            lost.append(f"vendor {comp.vendor}, category {comp.category}, version {comp.version}")
        if c.comment:
            lost.append(f"comment {c.comment!r}")
        for p in c.participants:
            lost.append(f"composite member {getattr(p.target_component, 'instance_name', p)}")
        for k, v in c.properties.items():
            if not str(k).startswith("rtcpy."):
                lost.append(f"property {k}={v}")
        if lost:
            self.note(where, f"{comp.instance}: not mapped: " + "; ".join(lost))
        for p in list(c.data_ports) + list(c.service_ports):
            pname = _port_name(comp.instance, str(p.name))
            at = self.doc.where("component", comp.instance, "DataPorts", str(p.name))
            if comp.ports is not None and pname not in comp.ports:
                self.note(at, f"{comp.instance}: the profile lists port {pname}, which {comp.target} does not have")
                continue
            declared = str(p.properties.get("dataport.data_type", ""))
            have = comp.ports.get(pname, ("", ""))[1] if comp.ports is not None else ""
            if declared and have and _short_type(declared) != _short_type(have):
                self.note(at, f"{comp.instance}.{pname}: the profile says {declared}, {comp.target} has {have}")

    def _resolve(self, inst: str, type_name: str, prop_type: Any) -> tuple[str | None, str]:
        if inst in self.maps:
            return self._mapped(self.maps[inst]), f"--map {inst}"
        if type_name in self.maps:
            return self._mapped(self.maps[type_name]), f"--map {type_name}"
        if prop_type:
            return self._mapped(str(prop_type), self.profile_path.parent), "rtcpy.type property"
        for d in self.legacy_dirs:
            for cand in (d / f"{type_name}.py", d / type_name / f"{type_name}.py"):
                if cand.is_file():
                    return f"openrtm:{_rel(cand, self.out_dir)}", f"legacy file in {d}"
        try:
            resolve_type(type_name)
        except (KeyError, ImportError, AttributeError, TypeError):
            return None, ""
        return type_name, "rtcpy type of the same name"

    def _mapped(self, target: str, relative_to: Path | None = None) -> str:
        """A --map target: `openrtm:path` paths are taken relative to the current directory (or `relative_to`)
        and rewritten relative to the output."""
        if target.startswith("openrtm:"):
            path = Path(target.removeprefix("openrtm:"))
            base = relative_to or Path.cwd()
            return f"openrtm:{_rel(base / path if not path.is_absolute() else path, self.out_dir)}"
        return target

    def _ports_of(self, target: str | None) -> dict[str, tuple[str, str]] | None:
        """The ports of a type (name → (kind, type)); legacy files are read statically; None: unknown."""
        if target is None:
            return None
        if target.startswith("openrtm:"):
            path = (self.out_dir / target.removeprefix("openrtm:").split(":")[0]).resolve()
            try:
                ports = declared_ports(path.read_text(encoding="utf-8", errors="replace"))
            except OSError:
                return None
            return ports or None
        try:
            cls = resolve_type(target)
        except (KeyError, ImportError, AttributeError, TypeError):
            return None
        if cls.dynamic_ports:
            return None
        out: dict[str, tuple[str, str]] = {}
        for n, p in cls.declared_ports().items():
            kind = {"in": "in", "out": "out", "provided": "provider", "required": "consumer"}[p.direction]
            out[n] = (kind, p.type_name)
        return out

    def _precreated(self) -> None:
        for pf in self.rtc:
            text = pf.values.get("manager.components.precreate", "")
            for item in [t.strip() for t in text.split(",") if t.strip()]:
                type_name, _, query = item.partition("?")  # Type or Type?instance_name=Name
                options = dict(kv.split("=", 1) for kv in query.split("&") if "=" in kv)
                inst = options.get("instance_name", f"{type_name}0")
                where = pf.where("manager.components.precreate")
                if inst in self.comps or (not query and any(c.type_name == type_name for c in self.comps.values())):
                    continue  # the profile has it (a precreated component under another name, when the type is there)
                comp = _Comp(inst, type_name, "", "", "")
                comp.target, comp.how = self._resolve(inst, type_name, None)
                comp.ports = self._ports_of(comp.target)
                self.comps[inst] = comp
                self.note(where, f"{inst} added: precreated by rtc.conf, absent from the RTSProfile",
                          left_out=comp.target is None)  # fmt: skip

    # -- configuration --------------------------------------------------------------------------------------
    def _configuration(self, comp: _Comp) -> None:
        """Layers in OpenRTM's precedence (module docstring); the RTSProfile's sets (already in comp.sets) win."""
        profile_sets, comp.sets = comp.sets, {}
        profile_meta, comp.meta = comp.meta, {}
        profile_active = (comp.active, comp.active_where)
        for key in (comp.type_name, comp.instance):
            conf = self._config_file(comp, key)
            if conf is not None:
                self._merge_props(comp, conf, "")
            for pf, prefix in self._inline_props(comp, key):
                self._merge_props(comp, pf, prefix)
        for group, layer in ((comp.sets, profile_sets), (comp.meta, profile_meta)):
            for s, vals in layer.items():
                group.setdefault(s, {}).update(vals)
        if profile_active[0]:
            comp.active, comp.active_where = profile_active
        self._check_names(comp)
        for group in (comp.sets, comp.meta):
            for set_name in [s for s, values in group.items() if not values]:
                del group[set_name]  # an OpenRTM set without values cannot be written (nor activated in rtcpy)
        if comp.active is not None and comp.active not in comp.sets and comp.active != "default":
            self.note(comp.active_where, f"{comp.instance}: active set {comp.active} is not among its sets with "
                      f"values ({', '.join(comp.sets) or 'none'}): the default set is used")  # fmt: skip
            comp.active = None

    def _config_file(self, comp: _Comp, key: str) -> PropertyFile | None:
        for pf in self.rtc:
            for k, v in pf.values.items():
                parts = k.split(".")
                if len(parts) == 3 and parts[1] == key and parts[2] == "config_file" and v:
                    if comp.category and parts[0] != comp.category:
                        self.note(pf.where(k), f"{k}: category {parts[0]} is not {comp.instance}'s ({comp.category}); "
                                  "used anyway")  # fmt: skip
                    path = pf.path.parent / v
                    try:
                        conf = read_properties(path)
                    except OSError as e:
                        self.note(pf.where(k), f"{k}: cannot read {path}: {e.strerror}")
                        return None
                    comp.files.append(path)
                    return conf
        return None

    def _inline_props(self, comp: _Comp, key: str) -> list[tuple[PropertyFile, str]]:
        """rtc.conf files with `<category>.<key>.<something>` keys other than config_file."""
        out = []
        for pf in self.rtc:
            categories = sorted({k.split(".")[0] for k in pf.values if _inline_key(k, key)})
            out += [(pf, f"{cat}.{key}.") for cat in categories]
        return out

    def _merge_props(self, comp: _Comp, pf: PropertyFile, prefix: str) -> None:
        for k, v in pf.values.items():
            if prefix and not k.startswith(prefix):
                continue
            key = k[len(prefix) :] if prefix else k
            where = pf.where(k)
            if key == "config_file":
                continue
            if key == "configuration.active_config":
                comp.active, comp.active_where = v, where
            elif key.startswith("conf."):
                parts = key.split(".", 2)
                if len(parts) != 3:
                    self.note(where, f"{k}: not conf.<set>.<name>")
                    continue
                target = comp.meta if parts[1] in ("__widget__", "__constraints__") else comp.sets
                if parts[1] in ("__type__", "__description__"):
                    self.note(where, f"{k}: {parts[1]} is not kept (rtcpy types parameters in code)")
                    continue
                target.setdefault(parts[1], {})[parts[2]] = (v, where)
            elif key == "exec_cxt.periodic.rate":
                try:
                    comp.rate = (float(v), where)
                except ValueError:
                    self.note(where, f"{k}: {v!r} is not a number")
            elif prefix or pf.path not in self.rtc_paths:
                self.note(where, f"{comp.instance}: {key}={v}: not mapped")

    def _check_names(self, comp: _Comp) -> None:
        """Names a native type does not have are not written (rtcpy refuses unknown names); listed."""
        if comp.target is None or comp.target.startswith("openrtm:"):
            return
        try:
            cls = resolve_type(comp.target)
        except (KeyError, ImportError, AttributeError, TypeError):
            return
        if cls.dynamic_ports:
            return
        known = set(cls.Config.model_fields)
        for group in (comp.sets, comp.meta):
            for set_name, values in group.items():
                for n in [n for n in values if n not in known]:
                    self.note(values[n][1], f"{comp.instance}: {comp.target} has no parameter {n} (conf.{set_name}.{n} "
                              f"not written; parameters: {', '.join(sorted(known)) or 'none'})")  # fmt: skip
                    del values[n]

    def _conf_name(self, inst: str) -> str:
        return f"{self.output.stem}_conf/{inst}.conf"

    def _conf_texts(self) -> dict[str, str]:
        out = {}
        for comp in self.comps.values():
            if comp.target is None or not (comp.sets or comp.meta):
                continue
            out[self._conf_name(comp.instance)] = _conf_text(comp)
        return out

    # -- contexts -------------------------------------------------------------------------------------------
    def _contexts(self, prof: Any) -> tuple[dict[str, ContextSpec], dict[str, str]]:
        """Context specs, and instance → context name."""
        groups: dict[str, tuple[str, float | None, list[str]]] = {}  # name → (type, rate, members)
        member: dict[str, str] = {}
        global_rate = self._global_rate()
        ec_ids = [str(ec.id) for c in prof.components for ec in list(c.execution_contexts)[:1]]
        for c in prof.components:
            inst = str(c.instance_name)
            comp = self.comps[inst]
            if comp.target is None:
                continue
            ecs = list(c.execution_contexts)
            for extra in ecs[1:]:
                where = self.doc.where("component", inst, "ec", str(extra.id))
                self.note(where, f"{inst}: execution context {extra.id}: a component runs in one context (the first)")
            if not ecs:
                continue
            ec = ecs[0]
            ec_where = self.doc.where("component", inst, "ec", str(ec.id))
            kind = str(ec.kind)
            if kind in STEPPED_KINDS:
                ctype = "stepped"
            else:
                ctype = "periodic"
                if kind not in PERIODIC_KINDS:
                    self.note(ec_where, f"{inst}: {kind} → periodic (rtcpy has periodic and stepped contexts)")
                elif kind in ("RTPreemptEC", "ArtExecutionContext"):
                    self.note(ec_where, f"{inst}: {kind} → periodic (no real-time scheduling in rtcpy)")
            rate = self._rate(comp, float(ec.rate or 0.0), ec_where, global_rate) if ctype == "periodic" else None
            for k, v in ec.properties.items():
                if k != "rtcpy.context":
                    self.note(ec_where, f"{inst}: execution context property {k}={v}: not mapped")
            name = str(ec.properties.get("rtcpy.context") or _context_name(inst, str(ec.id), ec_ids))
            if name in groups and (groups[name][0], groups[name][1]) != (ctype, rate):
                name = f"{inst}_ec{ec.id}"
            groups.setdefault(name, (ctype, rate, []))[2].append(inst)
            member[inst] = name
            for p in self.doc.participants.get((inst, str(ec.id)), []):
                if p in self.comps and self.comps[p].target is not None:
                    member[p] = name
                    groups[name][2].append(p)
        for inst, comp in self.comps.items():  # precreated, or without an EC in the profile
            if comp.target is not None and inst not in member:
                rate = self._rate(comp, 0.0, self.doc.where("component", inst), global_rate)
                name = f"{inst}_ec0"
                groups[name] = ("periodic", rate, [inst])
                member[inst] = name
        if self.merge:
            groups, member = _merged(groups, member)
        specs = {
            n: ContextSpec(type="periodic", rate=r) if t == "periodic" else ContextSpec(type="stepped")
            for n, (t, r, _) in groups.items()
        }
        return specs, member

    def _global_rate(self) -> tuple[float, str] | None:
        for pf in self.rtc:
            if "exec_cxt.periodic.rate" in pf.values:
                try:
                    return float(pf.values["exec_cxt.periodic.rate"]), pf.where("exec_cxt.periodic.rate")
                except ValueError:
                    self.note(pf.where("exec_cxt.periodic.rate"), "exec_cxt.periodic.rate is not a number")
        return None

    def _rate(self, comp: _Comp, profile_rate: float, where: str, global_rate: tuple[float, str] | None) -> float:
        """RTSProfile > the component's exec_cxt.periodic.rate > rtc.conf's > OpenRTM's default; disagreements noted."""
        candidates = []
        given = [(profile_rate, where)] if profile_rate != 0.0 else []  # (0: the profile gives no rate)
        for rate, at in given + [r for r in (comp.rate, global_rate) if r is not None]:
            if math.isfinite(rate) and MIN_RATE <= rate <= MAX_RATE:
                candidates.append((rate, at))
            else:  # refused and said: the output is not what the file says (exit code 1)
                self.note(at, f"{comp.instance}: rate {rate:g} Hz is not a rate ({MIN_RATE:g} <= rate <= "
                          f"{MAX_RATE:g}); not used", left_out=True)  # fmt: skip
        if not candidates:
            self.note(where, f"{comp.instance}: no rate anywhere: OpenRTM's default {DEFAULT_RATE:g} Hz")
            return DEFAULT_RATE
        rate, src = candidates[0]
        for other, other_where in candidates[1:]:
            if other != rate:
                self.note(other_where, f"{comp.instance}: rate {other:g} Hz here; {rate:g} Hz of {src} is used")
        return rate

    # -- order ----------------------------------------------------------------------------------------------
    def _activation_order(self, prof: Any) -> list[str]:
        order: list[str] = []
        chosen = None
        for tag, seq in (("Activation", prof.activation), ("StartUp", prof.startup)):
            if seq is not None and seq.targets:
                chosen = tag
                for t in sorted(seq.targets, key=lambda t: int(t.sequence)):
                    inst = str(t.target_component.instance_name)
                    if inst not in order:
                        order.append(inst)
                    cond, at = type(t).__name__, self.doc.where(tag, str(t.sequence))
                    if cond == "WaitTime" and t.wait_time:
                        self.note(at, f"{tag} {inst}: wait {t.wait_time} ms: not mapped (each activation is awaited)")
                    elif cond == "Preceding":
                        self.note(at, f"{tag} {inst}: preceding condition: not mapped")
                break
        if chosen is None:
            for pf in self.rtc:
                text = pf.values.get("manager.components.preactivation", "")
                order += [n.strip() for n in text.split(",") if n.strip() and n.strip() not in order]
        if prof.shutdown is not None and prof.shutdown.targets:
            targets = sorted(prof.shutdown.targets, key=lambda t: int(t.sequence))
            down = [str(t.target_component.instance_name) for t in targets]
            if down != list(reversed(order))[: len(down)]:
                self.note(self.doc.where("ShutDown"), f"ShutDown order {', '.join(down)}: rtcpy deactivates in reverse "
                          f"activation order ({', '.join(reversed(order))})")  # fmt: skip
            for t in prof.shutdown.targets:
                if type(t).__name__ == "Preceding" or (type(t).__name__ == "WaitTime" and t.wait_time):
                    what = f"ShutDown {t.target_component.instance_name}: {type(t).__name__} condition: not mapped"
                    self.note(self.doc.where("ShutDown", str(t.sequence)), what)
        for pf in self.rtc:
            text = pf.values.get("manager.components.preactivation", "")
            for n in [n.strip() for n in text.split(",") if n.strip()]:
                if n not in self.comps:
                    self.note(pf.where("manager.components.preactivation"), f"preactivation of {n}: no such component")
        unknown = [n for n in order if n not in self.comps]
        for n in unknown:
            self.note(self.doc.where(chosen or "StartUp"), f"activation order names {n}, which is not a component")
        return [n for n in order if n in self.comps and self.comps[n].target is not None]

    def _component_specs(self, member: dict[str, str], order: list[str]) -> dict[str, ComponentSpec]:
        names = order + [n for n in self.comps if n not in order]
        out: dict[str, ComponentSpec] = {}
        for inst in names:
            comp = self.comps[inst]
            if comp.target is None:
                self.left_out.append(f"components.{inst}: {{type: {comp.type_name}}}  # no rtcpy type: --map")
                continue
            config_file = self._conf_name(inst) if comp.sets or comp.meta else None
            active = comp.active if comp.active and comp.active != "default" else None
            out[inst] = ComponentSpec(
                type=comp.target, context=member.get(inst), config_file=config_file, active_set=active
            )
        return out

    # -- connections ----------------------------------------------------------------------------------------
    def _connections(self, prof: Any) -> list[ConnectionSpec]:
        out = []
        for c in prof.data_port_connectors:
            where = self.doc.where("connector", str(c.connector_id) or str(c.name))
            src, dst = c.source_data_port, c.target_data_port
            a, b = str(src.instance_name), str(dst.instance_name)
            ap, bp = _port_name(a, str(src.port_name)), _port_name(b, str(dst.port_name))
            props = self._connector_properties(c, where)
            for t in (src, dst):
                for k in t.properties:
                    what = "a naming path" if k == "COMPONENT_PATH_ID" else "not mapped"
                    self.note(where, f"connector end property {k}: not kept ({what})")
            ok = self._endpoint(a, ap, "out", where, c) & self._endpoint(b, bp, "in", where, c)
            fields = {"from": f"{a}.{ap}", "to": f"{b}.{bp}", "properties": props, "name": c.name or None}
            spec = ConnectionSpec.model_validate(fields | {"id": _id(c.connector_id, where, self)})
            if ok:
                out.append(spec)
            else:
                self.left_out.append(f"connections: {{from: {a}.{ap}, to: {b}.{bp}}}  # {c.name}")
        return out

    def _endpoint(self, inst: str, port: str, kind: str, where: str, c: Any) -> bool:
        comp = self.comps.get(inst)
        label = f"connector {c.name or c.connector_id}"
        if comp is None or comp.target is None:
            self.note(where, f"{label}: {inst} is not imported (connection left out)", left_out=comp is None)
            return False
        if comp.ports is None:
            return True
        found = comp.ports.get(port)
        if found is None or found[0] != kind:
            have = [n for n, (k, _) in comp.ports.items() if k == kind]
            self.note(where, f"{label}: {inst} ({comp.target}) has no {'OutPort' if kind == 'out' else 'InPort'} "
                      f"{port}; it has {', '.join(have) or 'none'} (connection left out)", left_out=True)  # fmt: skip
            return False
        data_type = str(c.data_type or "")
        if data_type and found[1] and _short_type(data_type) != _short_type(found[1]):
            self.note(where, f"{label}: the profile says {data_type}, {inst}.{port} is {found[1]}")
        return True

    def _connector_properties(self, c: Any, where: str) -> dict[str, Any]:
        props: dict[str, Any] = {}
        if c.data_flow_type:
            props["dataport.dataflow_type"] = str(c.data_flow_type).lower()
        if c.subscription_type:
            props["dataport.subscription_type"] = str(c.subscription_type).lower()
        if c.push_interval and float(c.push_interval) > 0:
            props["dataport.publisher.push_rate"] = float(c.push_interval)
        itype = str(c.interface_type or "")
        if itype and itype.lower() not in ("in_process",):
            self.note(where, f"interface {itype} → in-process (both ends are in this process)")
        for k, v in sorted(c.properties.items()):
            key = str(k)
            if key.startswith(_RUNTIME_KEYS) or key in ("dataport.dataflow_type", "dataport.subscription_type"):
                if key not in ("dataport.dataflow_type", "dataport.subscription_type", "dataport.interface_type"):
                    at = self.doc.where("connector", str(c.name), key)
                    self.note(at, f"connector {c.name}: {key} not kept (a runtime value)")
                continue
            props[key] = v
        try:
            profile = ConnectorProfile.from_properties(props)
        except PropertyError as e:
            bad = [k for k in props if k in str(e)]
            for k in bad:
                self.note(where, f"connector {c.name}: {k}={props.pop(k)!r} refused ({e}); the default is used")
        else:  # OpenRTM's connect-time offer `little,big` is the byte order its first token names, as shown
            if "dataport.serializer.cdr.endian" in props:
                props["dataport.serializer.cdr.endian"] = profile.endian
        return props

    def _preconnections(self) -> list[ConnectionSpec]:
        out = []
        for pf in self.rtc:
            text = pf.values.get("manager.components.preconnect", "")
            for item in [s.strip() for s in text.split(",") if s.strip()]:
                where = pf.where("manager.components.preconnect")
                m = re.fullmatch(r"([^?]+)\?(.*)", item)
                if not m:
                    self.note(where, f"preconnect {item!r}: not <comp>.<port>?port=<comp>.<port>&...")
                    continue
                src, query = m.group(1), dict(kv.split("=", 1) for kv in m.group(2).split("&") if "=" in kv)
                dst = query.pop("port", "")
                if "." not in src or "." not in dst:
                    self.note(where, f"preconnect {item!r}: ports must be <instance>.<port>")
                    continue
                props = {f"dataport.{k}" if not k.startswith("dataport.") else k: v for k, v in query.items()}
                props.pop("dataport.interface_type", None)
                a, ap = src.split(".", 1)
                b, bp = dst.split(".", 1)
                out.append(ConnectionSpec.model_validate({"from": f"{a}.{ap}", "to": f"{b}.{bp}", "properties": props}))
                self.note(where, f"connection {src} → {dst} from rtc.conf's preconnect")
        return out

    def _services(self, prof: Any) -> list[ServiceSpec]:
        out = []
        for c in prof.service_port_connectors:
            where = self.doc.where("connector", str(c.connector_id) or str(c.name))
            ends = []
            for t in (c.source_service_port, c.target_service_port):
                inst = str(t.instance_name)
                ends.append((inst, _port_name(inst, str(t.port_name))))
            roles = []
            for inst, port in ends:
                comp = self.comps.get(inst)
                role = None
                if comp is not None and comp.ports is not None and port in comp.ports:
                    role = comp.ports[port][0]
                roles.append(role)
            if roles == ["consumer", "provider"] or roles in (["consumer", None], [None, "provider"]):
                ends.reverse()
            elif roles not in (["provider", "consumer"], ["provider", None], [None, "consumer"]):
                self.note(where, f"service connector {c.name}: cannot tell which of {ends[0][0]}.{ends[0][1]} and "
                          f"{ends[1][0]}.{ends[1][1]} provides (connection left out)", left_out=True)  # fmt: skip
                self.left_out.append(f"services: {{provider: ?, consumer: ?}}  # {c.name}")
                continue
            provider, consumer = f"{ends[0][0]}.{ends[0][1]}", f"{ends[1][0]}.{ends[1][1]}"
            if any(self.comps.get(i) is None or self.comps[i].target is None for i, _ in ends):
                self.left_out.append(f"services: {{provider: {provider}, consumer: {consumer}}}")
                continue
            if c.trans_method:
                self.note(where, f"service connector {c.name}: transMethod {c.trans_method}: not mapped")
            out.append(ServiceSpec(provider=provider, consumer=consumer))
        return out

    # -- rtc.conf ------------------------------------------------------------------------------------------
    def _rtc_conf_name(self) -> str:
        return f"{self.output.stem}_conf/rtc.conf"

    def _rtc_conf(self) -> str | None:
        """The rtc.conf keys rtcpy reads (logger.*, exec_cxt.periodic.rate), first file first; the rest listed."""
        kept: dict[str, tuple[str, str]] = {}
        types = {c.type_name for c in self.comps.values()} | set(self.comps)
        for pf in self.rtc:
            for k, v in pf.values.items():
                where = pf.where(k)
                if k in _RTC_CONF_KEPT:
                    if k in kept and kept[k][0] != v:
                        self.note(where, f"{k}={v}: {kept[k][1]} says {kept[k][0]}, which is kept")
                    kept.setdefault(k, (v, where))
                elif k in _MANAGER_KEYS:
                    continue
                elif _component_key(k, types):
                    continue  # config_file and inline component keys: read per component
                elif k == "naming.formats":
                    self.note(where, f"naming.formats {v}: not mapped (no naming service; the instance names are kept)")
                else:
                    self.note(where, f"{k}={v}: not mapped")
        if not kept:
            return None
        lines = [f"# rtc.conf keys rtcpy reads, from {', '.join(_rel(p, self.out_dir) for p in self.rtc_paths)}"]
        for k, (v, where) in kept.items():
            value = v
            if k == "logger.file_name":
                conf_dir = Path(where.rsplit(":", 1)[0]).parent
                new_conf = self.out_dir / self._rtc_conf_name()
                value = ", ".join(_rebase_log(n.strip(), conf_dir, new_conf) for n in v.split(","))
            lines += [f"# {where}", f"{k}: {value}"]
        return "\n".join(lines) + "\n"


# -- helpers -------------------------------------------------------------------------------------------------
def _context_name(inst: str, ec_id: str, all_ids: list[str]) -> str:
    """The EC's own id when it names one context of the profile (`Comp1Ec1`), else `<owner>_ec<id>`."""
    if all_ids.count(ec_id) == 1 and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", ec_id):
        return ec_id
    return f"{inst}_ec{ec_id}"


def _port_name(inst: str, port: str) -> str:
    """OpenRTM ≥ 1.0 names ports `<instance>.<port>`; older profiles do not."""
    return port[len(inst) + 1 :] if port.startswith(inst + ".") else port


def _short_type(name: str) -> str:
    """`IDL:RTC/TimedLong:1.0`, `RTC::TimedLong`, `TimedLong` → `TimedLong`."""
    n = name.strip()
    if n.startswith("IDL:"):
        n = n[4:].rsplit(":", 1)[0]
    return n.replace("::", "/").rsplit("/", 1)[-1]


def _rel(path: Path, start: Path) -> str:
    return os.path.relpath(Path(path).resolve(), Path(start).resolve())


def _id(connector_id: Any, where: str, imp: _Importer) -> str | None:
    cid = str(connector_id or "")
    if not cid:
        return None
    if len(cid) > 128:
        imp.note(where, f"connector id of {len(cid)} characters: a new one is made")
        return None
    return cid


def _inline_key(k: str, name: str) -> bool:
    parts = k.split(".")
    return len(parts) >= 3 and parts[1] == name and parts[0] not in _GENERIC_NAMESPACES and parts[2] != "config_file"


def _component_key(k: str, names: Iterable[str]) -> bool:
    parts = k.split(".")
    return len(parts) >= 3 and parts[1] in set(names) and parts[0] not in _GENERIC_NAMESPACES


def _rebase_log(name: str, conf_dir: Path, new_conf: Path) -> str:
    if not name or name in ("stdout", "stderr") or Path(name).is_absolute():
        return name
    return _rel(conf_dir / name, new_conf.parent)


def _merged(
    groups: dict[str, tuple[str, float | None, list[str]]], member: dict[str, str]
) -> tuple[dict[str, tuple[str, float | None, list[str]]], dict[str, str]]:
    """--merge-contexts: periodic contexts of equal rate become one (`periodic_<rate>hz`)."""
    out: dict[str, tuple[str, float | None, list[str]]] = {}
    rename: dict[str, str] = {}
    for name, (t, r, members) in groups.items():
        new = f"periodic_{r:g}hz".replace(".", "_") if t == "periodic" and r is not None else name
        rename[name] = new
        out.setdefault(new, (t, r, []))[2].extend(members)
    return out, {inst: rename[ctx] for inst, ctx in member.items()}


def _conf_text(comp: _Comp) -> str:
    """One OpenRTM `.conf` with every value, each under a comment naming where it came from."""
    lines = [f"# Configuration sets of {comp.instance} ({comp.type_name}), written by `rtcpy import`", ""]
    if comp.active:
        lines += [f"# {comp.active_where}", f"configuration.active_config: {comp.active}", ""]
    for group in (comp.sets, comp.meta):
        for set_name, values in group.items():
            for name, (value, where) in values.items():
                lines += [f"# {where}", f"conf.{set_name}.{name}: {value}"]
            lines.append("")
    return "\n".join(lines)
