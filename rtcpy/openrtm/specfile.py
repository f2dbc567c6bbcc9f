"""A `SystemSpec` as the YAML of a system file, readable, with comments (what `rtcpy import` and `cryo` write).

`parse_system` reads the text back to the same spec (a test holds it to that)."""

from __future__ import annotations

from typing import Any

import yaml

from .._system.spec import SystemSpec

__all__ = ["spec_yaml"]


def _flow(value: Any) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 20, sort_keys=False, allow_unicode=True)
    return str(text).strip().removesuffix("...").strip()


def _comment(lines: list[str]) -> list[str]:
    return [f"# {line}".rstrip() for line in lines]


def spec_yaml(
    spec: SystemSpec, *, header: list[str] = (), footer: list[str] = (), commented: list[str] = ()  # type: ignore[assignment]
) -> str:
    """The system file text: header comments, the spec, entries left out (as comments), footer comments."""
    out = _comment(list(header))
    out.append(f"name: {_flow(spec.name)}")
    if spec.rtc_conf:
        out.append(f"rtc_conf: {_flow(spec.rtc_conf)}")
    if spec.contexts:
        out.append("contexts:")
        for name, ctx in spec.contexts.items():
            out.append(f"  {_flow(name)}: {_flow(ctx.model_dump(exclude_none=True))}")
    out.append("components:" if spec.components else "components: {}")
    for inst, comp in spec.components.items():
        out.append(f"  {_flow(inst)}:")
        for key, value in comp.model_dump(exclude_none=True).items():
            if key == "config" and not value:
                continue
            out.append(f"    {key}: {_flow(value)}")
    if spec.connections:
        out.append("connections:")
        for cn in spec.connections:
            d = cn.model_dump(by_alias=True, exclude_none=True)
            if not d.get("properties"):
                d.pop("properties", None)
            out.append(f"  - {_flow(d)}")
    if spec.services:
        out.append("services:")
        for sv in spec.services:
            out.append(f"  - {_flow(sv.model_dump())}")
    if spec.activation_order:
        out.append(f"activation_order: {_flow(spec.activation_order)}")
    if spec.corba is not None:  # the name servers and names of a system that reaches other processes
        out.append(f"corba: {_flow(spec.corba.model_dump())}")
    if commented:
        out.append("")
        out += _comment(["left out (see below why):", *(f"  {line}" for line in commented)])
    if footer:
        out.append("")
        out += _comment(list(footer))
    return "\n".join(out) + "\n"
