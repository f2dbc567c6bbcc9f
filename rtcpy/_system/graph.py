"""`rtcpy graph`: a system as a Mermaid flowchart, drawn from its spec (nothing is started or connected)."""

from __future__ import annotations

from .build import System

__all__ = ["mermaid"]


def mermaid(system: System) -> str:
    """Contexts as subgraphs, instances as nodes, data connections as solid edges labelled with the ports,
    the IDL type and the subscription, service connections as dotted edges."""
    lines = ["flowchart LR"]
    for ec_name, ec in system.contexts.items():
        rate = getattr(ec, "rate", None)
        label = f"{ec_name} ({ec.kind}{f' {rate:g} Hz' if rate else ''})"
        lines.append(f'  subgraph {ec_name}["{label}"]')
        for c in ec.components:
            lines.append(f'    {c.instance_name}["{c.instance_name}<br/><i>{c.type_name}</i>"]')
        lines.append("  end")
    for cn in system.spec.connections:
        if "/" in cn.from_ or "/" in cn.to:  # an end in another process: no node of this graph
            continue
        (a, ap), (b, bp) = cn.from_.split(".", 1), cn.to.split(".", 1)
        port = system.components[a].ports.get(ap)
        type_name = port.type_name if port is not None else "?"
        sub = cn.properties.get("dataport.subscription_type", cn.properties.get("subscription", "flush"))
        lines.append(f'  {a} -->|"{ap} → {bp}<br/>{type_name}, {sub}"| {b}')
    for s in system.spec.services:
        if "/" in s.provider or "/" in s.consumer:  # an end in another process
            continue
        (prov, _), (cons, cport) = s.provider.split(".", 1), s.consumer.split(".", 1)
        lines.append(f'  {cons} -.->|"{cport} (service)"| {prov}')
    return "\n".join(lines)
