"""Same inputs, same outputs? Run each legacy component beside its native counterpart and compare every datum.

    python examples/legacy_avoid/compare.py systems/avoid.yaml examples/legacy_avoid [--skip LRFCapture_URG]

The native system runs on the virtual clock; every native instance whose type has a legacy file
(`<legacy dir>/<Type>.py`) gets a shadow `<instance>_legacy` running that file unchanged, in the same context
right after it, with the same configuration and the same inputs (connectors from the same OutPorts, with
the same properties; the same service providers). The shadows' outputs go nowhere; each datum written on
a native port and on its shadow's port is encoded (CDR, the wire form) and the two sequences are compared.
The run ends at the native system's goal; the exit code is 0 when every port matched.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import sys
from pathlib import Path
from typing import Any

from rtcpy import cdr, run
from rtcpy._system.build import build_system, resolve_type
from rtcpy._system.spec import ComponentSpec, ConnectionSpec, ServiceSpec, SystemSpec, parse_system

SUFFIX = "_legacy"


def shadow_spec(system_file: Path, legacy_dir: Path, skip: tuple[str, ...] = ()) -> tuple[SystemSpec, list[str]]:
    """The native system plus a legacy shadow of every instance with a legacy file; the shadowed instances."""
    spec, _ = parse_system(system_file)
    base = system_file.parent
    components: dict[str, ComponentSpec] = {}
    shadowed = []
    for inst, cs in spec.components.items():
        components[inst] = cs
        type_name = resolve_type(cs.type, base).type_name
        legacy = legacy_dir / f"{type_name}.py"
        if type_name in skip or not legacy.is_file():
            continue
        rel = os.path.relpath(legacy.resolve(), base.resolve())
        components[inst + SUFFIX] = cs.model_copy(update={"type": f"openrtm:{rel}"})
        shadowed.append(inst)
    connections = list(spec.connections)
    for cn in spec.connections:
        inst, port = cn.to.split(".", 1)
        if inst in shadowed:
            connections.append(ConnectionSpec.model_validate({"from": cn.from_, "to": f"{inst}{SUFFIX}.{port}",
                                                              "properties": cn.properties}))  # fmt: skip
    services = list(spec.services)
    for sv in spec.services:
        inst, port = sv.consumer.split(".", 1)
        if inst in shadowed:
            services.append(ServiceSpec(provider=sv.provider, consumer=f"{inst}{SUFFIX}.{port}"))
    order = list(spec.activation_order or spec.components)
    order += [i + SUFFIX for i in shadowed]
    changes = {"name": f"{spec.name}_shadow", "components": components, "connections": connections,
               "services": services, "activation_order": order}  # fmt: skip
    new = spec.model_copy(update=changes)
    return new, shadowed


async def _run(spec: SystemSpec, base: Path, shadowed: list[str], until: str) -> dict[str, tuple[int, int, bool]]:
    system = build_system(spec, base_dir=base)
    await system.start()
    recorded: dict[tuple[str, str], list[bytes]] = {}
    for inst in shadowed:
        native, legacy = system.components[inst], system.components[inst + SUFFIX]
        for name, port in native.ports.items():
            if getattr(port, "direction", "") != "out":
                continue
            for comp in (native, legacy):
                seen = recorded.setdefault((comp.instance_name, name), [])
                comp.port(name).observe(lambda v, seen=seen: seen.append(cdr.encode(v)))
    done = asyncio.Event()
    system.event_listeners.append(lambda src, name, data: done.set() if name == until or data.get("fatal") else None)
    try:
        await done.wait()
    finally:
        await system.stop()
    failed = {n: c.last_error for n, c in system.components.items() if c.last_error}
    if failed:
        raise RuntimeError(f"components failed: {failed}")
    out = {}
    for (inst, port), native_data in recorded.items():
        if inst.endswith(SUFFIX):
            continue
        legacy_data = recorded[(inst + SUFFIX, port)]
        out[f"{inst}.{port}"] = (len(native_data), len(legacy_data), native_data == legacy_data)
    return out


def compare(system_file: Path, legacy_dir: Path, skip: tuple[str, ...] = (), until: str = "goal") -> dict[str, Any]:
    """{"Inst.port": (data written by the native, by the legacy shadow, identical)} for every output port."""
    spec, shadowed = shadow_spec(system_file, legacy_dir, skip)
    return run(_run(spec, system_file.parent, shadowed, until), clock="virtual")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("system", type=Path)
    p.add_argument("legacy_dir", type=Path)
    p.add_argument("--skip", action="append", default=[], metavar="TYPE", help="a type not to shadow")
    p.add_argument("--until", default="goal", metavar="EVENT")
    args = p.parse_args()
    result = compare(args.system, args.legacy_dir, tuple(args.skip), args.until)
    for port, (n, m, same) in result.items():
        verdict = "identical" if same and n else "nothing written" if not n else "DIFFERENT"
        print(f"{port:<36} native {n:5d}  legacy {m:5d}  {verdict}")
    return 0 if result and all(same and n for n, _, same in result.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
