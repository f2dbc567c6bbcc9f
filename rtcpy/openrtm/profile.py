"""Reading an RTSProfile (what RTSystemEditor and rtcryo save, XML or YAML) with rtsprofile-aist, bounded,
and knowing the line of each part for the import report.

    doc = read_profile(path)
    doc.profile            # rtsprofile.rts_profile.RtsProfile
    doc.where(...)         # "rtsystem.xml:42" for a component, connector, set, condition, ...
    doc.participants       # {(instance, ec id): [instance, ...]}

rtsprofile-aist 4.1.6 cannot read execution-context participants (exec_context.py names `TargetComponent`
without importing it, and the XML component parser takes them for composite members): they are taken out
of the document before the library sees it, read here, and handed back as `participants`.
"""

from __future__ import annotations

import xml.dom.minidom
import xml.parsers.expat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

__all__ = ["MAX_PROFILE", "ProfileDoc", "ProfileError", "read_profile"]

MAX_PROFILE = 8 * 1024 * 1024  # [bytes] an RTSProfile larger than this is refused unread

RTS_NS = "http://www.openrtp.org/namespaces/rts"


class ProfileError(ValueError):
    """The file is not an RTSProfile rtsprofile-aist can read; the message names the file."""


@dataclass
class ProfileDoc:
    path: Path
    profile: Any
    kind: str  # "xml" | "yaml"
    lines: dict[tuple[str, ...], int] = field(default_factory=dict)
    participants: dict[tuple[str, str], list[str]] = field(default_factory=dict)

    def where(self, *key: str) -> str:
        """`file:line` of the most specific known part of `key` (e.g. ("component", "A0", "set", "mode1"))."""
        k = tuple(key)
        while k:
            if k in self.lines:
                return f"{self.path.name}:{self.lines[k]}"
            k = k[:-1]
        return self.path.name


def read_profile(path: str | Path) -> ProfileDoc:
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as e:
        raise ProfileError(f"{path}: cannot read: {e.strerror}") from None
    if size > MAX_PROFILE:
        raise ProfileError(f"{path}: {size} bytes; an RTSProfile is at most {MAX_PROFILE}")
    text = path.read_text(encoding="utf-8", errors="replace")
    kind = "xml" if text.lstrip().startswith("<") else "yaml"
    try:
        from rtsprofile.rts_profile import RtsProfile
    except ImportError:
        raise ProfileError(
            "reading RTSProfile needs rtsprofile-aist: pip install 'rtcpy[openrtm]' (or rtsprofile-aist)"
        ) from None
    doc = ProfileDoc(path, None, kind)
    try:
        if kind == "xml":
            doc.lines = _xml_lines(text)
            cleaned = _strip_xml_participants(text, doc.participants)
            doc.profile = RtsProfile(xml_spec=cleaned)
        else:
            data = yaml.safe_load(text)
            doc.lines = _yaml_lines(text)
            _strip_yaml_participants(data, doc.participants)
            doc.profile = RtsProfile(yaml_spec=yaml.safe_dump(data))
    except ProfileError:
        raise
    except Exception as e:  # rtsprofile raises many kinds (its own, KeyError, ExpatError, ...)
        raise ProfileError(f"{path}: not an RTSProfile rtsprofile-aist can read: {type(e).__name__}: {e}") from None
    return doc


# -- participants (worked around) ------------------------------------------------------------------------------
def _strip_xml_participants(text: str, out: dict[tuple[str, str], list[str]]) -> str:
    dom = xml.dom.minidom.parseString(text.encode("utf-8"))
    for comp in dom.getElementsByTagNameNS(RTS_NS, "Components"):
        inst = comp.getAttributeNS(RTS_NS, "instanceName")
        for ec in comp.getElementsByTagNameNS(RTS_NS, "ExecutionContexts"):
            ec_id = ec.getAttributeNS(RTS_NS, "id")
            for p in list(ec.getElementsByTagNameNS(RTS_NS, "Participants")):
                target = p.getElementsByTagNameNS(RTS_NS, "Participant")
                node = target[0] if target.length else p
                out.setdefault((inst, ec_id), []).append(node.getAttributeNS(RTS_NS, "instanceName"))
                ec.removeChild(p)
    cleaned = dom.toxml()
    dom.unlink()
    return cleaned


def _strip_yaml_participants(data: Any, out: dict[tuple[str, str], list[str]]) -> None:
    root = data.get("rtsProfile", {}) if isinstance(data, dict) else {}
    for comp in root.get("components", []) or []:
        for ec in comp.get("executionContexts", []) or []:
            for p in ec.pop("participants", []) or []:
                target = p.get("participant", p) if isinstance(p, dict) else {}
                out.setdefault((str(comp.get("instanceName", "")), str(ec.get("id", ""))), []).append(
                    str(target.get("instanceName", ""))
                )


# -- lines ----------------------------------------------------------------------------------------------------
def _xml_lines(text: str) -> dict[tuple[str, ...], int]:
    """Lines of the parts the report names, from one pass of expat (minidom keeps none)."""
    lines: dict[tuple[str, ...], int] = {}
    stack: list[tuple[str, dict[str, str]]] = []
    parser = xml.parsers.expat.ParserCreate(namespace_separator=" ")

    def local(name: str) -> str:
        return name.rsplit(" ", 1)[-1]

    def start(name: str, attrs: dict[str, str]) -> None:
        a = {local(k): v for k, v in attrs.items()}
        tag = local(name)
        line = parser.CurrentLineNumber
        comp = next((s[1].get("instanceName", "") for s in reversed(stack) if s[0] == "Components"), "")
        if tag == "Components":
            comp = a.get("instanceName", "")
            lines.setdefault(("component", comp), line)
        elif tag in ("Location", "DataPorts", "ServicePorts", "Properties") and comp and len(stack) >= 1:
            if stack[-1][0] == "Components":
                lines.setdefault(("component", comp, tag, a.get("name", "")), line)
        elif tag == "ConfigurationSets":
            lines.setdefault(("component", comp, "set", a.get("id", "")), line)
        elif tag == "ConfigurationData":
            cs = next((s[1].get("id", "") for s in reversed(stack) if s[0] == "ConfigurationSets"), "")
            lines.setdefault(("component", comp, "set", cs, a.get("name", "")), line)
        elif tag == "ExecutionContexts":
            lines.setdefault(("component", comp, "ec", a.get("id", "")), line)
        elif tag in ("DataPortConnectors", "ServicePortConnectors"):
            for k in (a.get("connectorId", ""), a.get("name", "")):
                if k:
                    lines.setdefault(("connector", k), line)
        elif tag == "Properties" and stack and stack[-1][0] in ("DataPortConnectors", "ServicePortConnectors"):
            parent = stack[-1][1].get("name", "") or stack[-1][1].get("connectorId", "")
            lines.setdefault(("connector", parent, a.get("name", "")), line)
        elif tag == "targets":
            group = next((s[0] for s in reversed(stack) if s[0] != "targets"), "")
            lines.setdefault((group, a.get("sequence", "")), line)
        elif tag in ("StartUp", "ShutDown", "Activation", "Deactivation", "Resetting", "Initializing", "Finalizing"):
            lines.setdefault((tag,), line)
        stack.append((tag, a))

    def end(name: str) -> None:
        stack.pop()

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    try:
        parser.Parse(text, True)
    except xml.parsers.expat.ExpatError as e:
        raise ProfileError(f"not well-formed XML: {e}") from None
    return lines


def _yaml_lines(text: str) -> dict[tuple[str, ...], int]:
    """The same keys for the YAML form, from the node tree (lines of list items and mappings)."""
    lines: dict[tuple[str, ...], int] = {}
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as e:
        raise ProfileError(f"not valid YAML: {e}") from None
    root = _get(node, "rtsProfile")
    if root is None:
        return lines

    def scalar(n: Any, key: str) -> str:
        v = _get(n, key)
        return str(v.value) if isinstance(v, yaml.ScalarNode) else ""

    for comp in _items(_get(root, "components")):
        inst = scalar(comp, "instanceName")
        lines.setdefault(("component", inst), comp.start_mark.line + 1)
        for key in ("rtsExt::location",):
            loc = _get(comp, key)
            if loc is not None:
                lines.setdefault(("component", inst, "Location", ""), loc.start_mark.line + 1)
        for cs in _items(_get(comp, "configurationSets")):
            sid = scalar(cs, "id")
            lines.setdefault(("component", inst, "set", sid), cs.start_mark.line + 1)
            for d in _items(_get(cs, "configurationData")):
                lines.setdefault(("component", inst, "set", sid, scalar(d, "name")), d.start_mark.line + 1)
        for ec in _items(_get(comp, "executionContexts")):
            lines.setdefault(("component", inst, "ec", scalar(ec, "id")), ec.start_mark.line + 1)
    for group in ("dataPortConnectors", "servicePortConnectors"):
        for c in _items(_get(root, group)):
            for k in (scalar(c, "connectorId"), scalar(c, "name")):
                if k:
                    lines.setdefault(("connector", k), c.start_mark.line + 1)
    for yaml_key, tag in (("startUp", "StartUp"), ("shutDown", "ShutDown"), ("activation", "Activation")):
        sect = _get(root, yaml_key)
        if sect is None:
            continue
        lines.setdefault((tag,), sect.start_mark.line + 1)
        for t in _items(_get(sect, "targets")):
            lines.setdefault((tag, scalar(t, "sequence")), t.start_mark.line + 1)
    return lines


def _get(node: Any, key: str) -> Any:
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            if isinstance(k, yaml.ScalarNode) and k.value == key:
                return v
    return None


def _items(node: Any) -> list[Any]:
    return list(node.value) if isinstance(node, yaml.SequenceNode) else []
