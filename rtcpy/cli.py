"""`rtcpy`: run a system from its YAML file, check or draw it, and control a running one (rtshell's verbs).

    rtcpy run FILE [--clock real|virtual] [--duration S] [--set INST.PARAM=VALUE]... [--config-set INST=SET]...
                   [--until EVENT] [--report DIR] [--headless]
    rtcpy check FILE            rtcpy graph FILE
    rtcpy ls | cat INST | conf INST list|act SET|set PARAM VALUE | act|deact|reset INST
    rtcpy con A.PORT B.PORT [--property k=v]... | dis A.PORT B.PORT
    rtcpy print INST.PORT [-n N] [--json] | call INST.PORT METHOD [ARGS...]

Exit codes: 0 done as asked; 1 the run or the request failed (a collision, a refused request, an instance
in ERROR at the end of `--until`); 2 a bad file or bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._front.control import ControlError, find_socket, request
from ._system.yaml import SourceError

__all__ = ["main"]


def _kv(text: str, sep: str = "=") -> tuple[str, str]:
    key, found, value = text.partition(sep)
    if not found or not key:
        raise argparse.ArgumentTypeError(f"expected KEY{sep}VALUE, got {text!r}")
    return key, value


def _override(text: str) -> tuple[str, str, str]:
    key, value = _kv(text)
    inst, dot, param = key.partition(".")
    if not dot or not param:
        raise argparse.ArgumentTypeError(f"expected INSTANCE.PARAM=VALUE, got {text!r}")
    return inst, param, value


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rtcpy", description="RT-Components on asyncio (OpenRTM-aist semantics).")
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")

    def verb(name: str, help_: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help_, description=help_)

    r = verb("run", "build, connect and activate a system; Ctrl-C or SIGTERM stops it cleanly")
    r.add_argument("file", type=Path)
    r.add_argument(
        "--clock",
        choices=("real", "virtual"),
        default="real",
        help="virtual: simulated time that jumps ahead when every component waits",
    )
    r.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (of the chosen clock)")
    r.add_argument(
        "--set",
        dest="overrides",
        type=_override,
        action="append",
        default=[],
        metavar="INST.PARAM=VALUE",
        help="override a configuration value (in every set)",
    )
    r.add_argument(
        "--config-set",
        dest="config_sets",
        type=_kv,
        action="append",
        default=[],
        metavar="INST=SET",
        help="start INST with configuration set SET",
    )
    r.add_argument(
        "--until",
        metavar="EVENT",
        help="stop when a component emits EVENT (e.g. goal) or a fatal event (e.g. collision)",
    )
    r.add_argument("--report", type=Path, metavar="DIR", help="write report.json and components' files to DIR")
    r.add_argument("--headless", action="store_true", help="no live status panel")
    r.add_argument("--log-level", default=None, help="DEBUG, INFO, WARNING (default: rtc.conf or INFO)")

    for name, help_ in (
        ("check", "validate a system file without starting anything"),
        ("graph", "print a system file as a Mermaid flowchart"),
    ):
        c = verb(name, help_)
        c.add_argument("file", type=Path)

    def control(name: str, help_: str) -> argparse.ArgumentParser:
        c = verb(name, help_)
        c.add_argument("--system", metavar="NAME", help="which running system (when several run)")
        return c

    c = control("ls", "list the instances of the running system and their states")
    c.add_argument("--json", action="store_true")
    c = control("cat", "show an instance: ports, connectors and their counters, configuration, context stats")
    c.add_argument("instance")
    c.add_argument("--json", action="store_true")
    c = control("conf", "list, switch (act SET) or set (set PARAM VALUE) configuration")
    c.add_argument("instance")
    c.add_argument("action", choices=("list", "act", "set"), nargs="?", default="list")
    c.add_argument("args", nargs="*")
    c.add_argument("--set-name", dest="set_name", help="with set: the set to change (default: the active one)")
    c.add_argument("--json", action="store_true")
    for name, help_ in (
        ("act", "activate an instance"),
        ("deact", "deactivate an instance"),
        ("reset", "reset an instance in ERROR to INACTIVE"),
    ):
        c = control(name, help_)
        c.add_argument("instance")
    c = control("con", "connect an OutPort to an InPort")
    c.add_argument("source", metavar="INST.OUTPORT")
    c.add_argument("target", metavar="INST.INPORT")
    c.add_argument("--property", type=_kv, action="append", default=[], metavar="KEY=VALUE")
    c = control("dis", "disconnect two ports")
    c.add_argument("source", metavar="INST.OUTPORT")
    c.add_argument("target", metavar="INST.INPORT")
    c = control("print", "print the data passing a port (rtprint)")
    c.add_argument("port", metavar="INST.PORT")
    c.add_argument("-n", type=int, default=None, help="stop after N values")
    c.add_argument("--json", action="store_true", help="one JSON object per line")
    c = control("call", "call an operation of a provided service port")
    c.add_argument("port", metavar="INST.PORT")
    c.add_argument("method")
    c.add_argument("args", nargs="*", help="JSON values (or plain strings)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.verb == "run":
            from ._system.runner import run_file

            return run_file(args)
        if args.verb in ("check", "graph"):
            return _check_or_graph(args)
        return asyncio.run(_control_verb(args))
    except SourceError as e:
        print(f"rtcpy: error: {e}", file=sys.stderr)
        return 2
    except ControlError as e:
        print(f"rtcpy {args.verb}: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


def _check_or_graph(args: argparse.Namespace) -> int:
    from ._system.build import load_system

    system = load_system(args.file)
    if args.verb == "check":
        print(
            f"{args.file}: ok: system {system.name!r}, {len(system.components)} components, "
            f"{len(system.connectors)} connections, {len(system.spec.services)} service connections, "
            f"contexts {', '.join(system.contexts)}"
        )
        return 0
    from ._system.graph import mermaid

    print(mermaid(system))
    return 0


async def _control_verb(args: argparse.Namespace) -> int:
    sock = find_socket(args.system)
    v = args.verb
    if v == "ls":
        rows = await request(sock, {"verb": "ls"})
        if args.json:
            print(json.dumps(rows, indent=2))
        else:
            for r in rows:
                print(f"{r['instance']:<22} {r['state']:<9} {r['type']:<20} set={r['active_set']:<8} ec={r['context']}")
        return 0
    if v == "cat":
        d = await request(sock, {"verb": "cat", "instance": args.instance})
        print(json.dumps(d, indent=2) if args.json else _format_cat(d))
        return 0
    if v == "conf":
        msg: dict[str, Any] = {"verb": "conf", "instance": args.instance, "action": args.action}
        if args.action == "act":
            if len(args.args) != 1:
                raise ControlError("usage: rtcpy conf INST act SET")
            msg["set"] = args.args[0]
        elif args.action == "set":
            if len(args.args) != 2:
                raise ControlError("usage: rtcpy conf INST set PARAM VALUE")
            msg["param"], msg["value"] = args.args
            msg["set"] = args.set_name
        d = await request(sock, msg)
        if args.json:
            print(json.dumps(d, indent=2))
        else:
            print(f"{args.instance}: active set {d['active_set']}")
            for k, val in d["values"].items():
                print(f"  {k} = {val}")
            others = [s for s in d["sets"] if s != d["active_set"]]
            print(f"  sets: {', '.join(d['sets'])}" + (f" (inactive: {', '.join(others)})" if others else ""))
        return 0
    if v in ("act", "deact", "reset"):
        d = await request(sock, {"verb": v, "instance": args.instance})
        print(f"{d['instance']}: {d['state']}")
        return 0
    if v == "con":
        d = await request(
            sock,
            {"verb": "con", "source": args.source, "target": args.target, "properties": dict(args.property)},
        )
        print(f"connected {d['from']} → {d['to']}")
        return 0
    if v == "dis":
        await request(sock, {"verb": "dis", "source": args.source, "target": args.target})
        print(f"disconnected {args.source} → {args.target}")
        return 0
    if v == "print":

        def show(data: Any) -> None:
            print(json.dumps(data) if args.json else _short(data), flush=True)

        await request(sock, {"verb": "print", "port": args.port, "count": args.n}, on_data=show)
        return 0
    if v == "call":
        result = await request(sock, {"verb": "call", "port": args.port, "method": args.method, "args": args.args})
        print(json.dumps(result))
        return 0
    raise ControlError(f"unknown verb {v}")


def _short(data: Any, limit: int = 8) -> str:
    """A one-line rendering of a datum; long sequences are cut."""
    if isinstance(data, dict):
        return "{" + ", ".join(f"{k}: {_short(v, limit)}" for k, v in data.items()) + "}"
    if isinstance(data, list):
        head = ", ".join(_short(x, limit) for x in data[:limit])
        return f"[{head}{f', … ({len(data)} items)' if len(data) > limit else ''}]"
    if isinstance(data, float):
        return f"{data:.6g}"
    return str(data)


def _format_cat(d: dict[str, Any]) -> str:
    out = [f"{d['instance']} ({d['type']})  {d['state']}  context={d['context']}  set={d['active_set']}"]
    if d.get("last_error"):
        out.append(f"  last error: {d['last_error']}")
    out.append("  ports:")
    for p in d["ports"]:
        out.append(f"    {p['direction']:<8} {p['name']:<16} {p['type']}")
        for c in p["connectors"]:
            if isinstance(c, str):
                out.append(f"        → {c}")
                continue
            s = c["stats"]
            out.append(
                f"        {c['from']} → {c['to']}  [{c['properties']['dataport.subscription_type']}, "
                f"buffer {c['properties']['dataport.buffer.length']}]  " + " ".join(f"{k}={v}" for k, v in s.items())
            )
    out.append("  configuration:")
    for k, v in d["config"].items():
        out.append(f"    {k} = {v}")
    out.append(f"  sets: {', '.join(d['configuration']['sets'])}")
    if d.get("extra"):
        out.append("  status:")
        for k, v in d["extra"].items():
            out.append(f"    {k}: {v}")
    st = (d.get("context_stats") or {}).get("stats")
    if st:
        ex, ji = st["exec_time_s"], st["jitter_s"]
        out.append(
            f"  context {d['context']}: cycles={st['cycles']} overruns={st['overruns']} "
            f"exec mean={ex['mean'] * 1e3:.3f} p99={ex['p99'] * 1e3:.3f} max={ex['max'] * 1e3:.3f} ms  "
            f"jitter mean={ji['mean'] * 1e3:.3f} p99={ji['p99'] * 1e3:.3f} max={ji['max'] * 1e3:.3f} ms"
        )
    return "\n".join(out)
