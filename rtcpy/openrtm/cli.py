"""The command-line verbs of the migration: `rtcpy import`, `rtcpy export`, `rtcpy cryo`.

    rtcpy import PROFILE.xml|.yaml -o systems/x.yaml [--rtc-conf rtc.conf]... [--map TYPE=rtcpy_type]...
                 [--legacy-dir DIR]... [--merge-contexts] [--name NAME] [--no-check]
    rtcpy export systems/x.yaml -o x.xml|x.yaml
    rtcpy cryo -o FILE.yaml|FILE.xml [--system NAME]        (a running system, as rtcryo)

`add_arguments(subparsers)` adds them to rtcpy's parser, `run(args)` runs one. Until `rtcpy.cli` wires them,
`python -m rtcpy.openrtm VERB ...` takes these three verbs and hands every other to `rtcpy.cli.main`.

Exit codes, as rtcpy's: 0 done; 1 done with something left out (a component or connection not imported,
the imported system failing `rtcpy check`) or a request refused; 2 a bad file or bad arguments.
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["VERBS", "add_arguments", "cryo_reply", "main", "run"]

VERBS = ("import", "export", "cryo")


def _kv(text: str) -> tuple[str, str]:
    key, found, value = text.partition("=")
    if not found or not key or not value:
        raise argparse.ArgumentTypeError(f"expected TYPE=rtcpy_type, got {text!r}")
    return key, value


def add_arguments(sub: Any) -> None:
    """Add import / export / cryo to an argparse subparsers object."""
    p = sub.add_parser(
        "import",
        help="turn an OpenRTM system (RTSProfile + rtc.conf + .conf) into a system file",
        description="Read an RTSProfile (RTSystemEditor / rtcryo, XML or YAML) with its rtc.conf and component "
        ".conf files, and write a system file that `rtcpy run` runs; what does not map is listed.",
    )
    p.add_argument("profile", type=Path, metavar="PROFILE")
    p.add_argument("-o", "--output", type=Path, required=True, metavar="SYSTEM.yaml")
    p.add_argument("--rtc-conf", dest="rtc_confs", type=Path, action="append", default=[], metavar="RTC.CONF",
                   help="an rtc.conf of the system (one per manager)")  # fmt: skip
    p.add_argument("--map", dest="maps", type=_kv, action="append", default=[], metavar="TYPE=TARGET",
                   help="the rtcpy type of an OpenRTM type or instance: a type name, package.module:Class, "
                   "or openrtm:path/File.py")  # fmt: skip
    p.add_argument("--legacy-dir", dest="legacy_dirs", type=Path, action="append", default=[], metavar="DIR",
                   help="run the OpenRTM-aist-Python files here (DIR/Type.py, DIR/Type/Type.py) unchanged")  # fmt: skip
    p.add_argument("--merge-contexts", action="store_true",
                   help="one context per rate instead of one per OpenRTM execution context")  # fmt: skip
    p.add_argument("--name", help="the system's name (default: from the RTSProfile's id)")
    p.add_argument("--no-check", dest="check", action="store_false", help="do not validate the written system")
    e = sub.add_parser("export", help="write a system file as an RTSProfile (RTSystemEditor, rtresurrect)")
    e.add_argument("system", type=Path, metavar="SYSTEM.yaml")
    e.add_argument("-o", "--output", type=Path, required=True, metavar="PROFILE.xml|.yaml")
    c = sub.add_parser("cryo", help="save the running system as it is now (rtcryo): a system file or RTSProfile")
    c.add_argument("-o", "--output", type=Path, required=True, metavar="FILE.yaml|.xml")
    c.add_argument("--system", metavar="NAME", help="which running system (when several run)")


def run(args: argparse.Namespace) -> int:
    verb = args.verb
    if verb == "import":
        return _import(args)
    if verb == "export":
        return _export(args)
    if verb == "cryo":
        return asyncio.run(_cryo(args))
    raise SystemExit(f"unknown verb {verb}")


def _import(args: argparse.Namespace) -> int:
    from .._config.yaml import SourceError
    from .._system.build import load_system
    from .importer import import_system
    from .profile import ProfileError

    try:
        result = import_system(
            args.profile,
            output=args.output,
            rtc_confs=args.rtc_confs,
            maps=dict(args.maps),
            legacy_dirs=args.legacy_dirs,
            merge_contexts=args.merge_contexts,
            name=args.name,
        )
    except (ProfileError, SourceError, OSError) as e:
        print(f"rtcpy import: {e}", file=sys.stderr)
        return 2
    result.write()
    print(result.report())
    code = 0 if result.complete else 1
    if args.check:
        try:
            system = load_system(args.output)
        except SourceError as e:
            print(f"rtcpy import: {args.output} does not pass `rtcpy check`:\n{e}", file=sys.stderr)
            return 1
        print(f"{args.output}: ok: {len(system.components)} components (rtcpy check)")
    if code:
        print("rtcpy import: some parts were left out (see above; --map, --legacy-dir)", file=sys.stderr)
    return code


def _export(args: argparse.Namespace) -> int:
    from .._config.yaml import SourceError
    from .._ports.profile import PropertyError
    from .exporter import export_profile

    left_out: list[str] = []
    try:
        path = export_profile(args.system, args.output, left_out)
    except (SourceError, PropertyError, KeyError, ImportError, OSError) as e:
        print(f"rtcpy export: {e}", file=sys.stderr)
        return 2
    print(f"exported {args.system} → {path}")
    for line in left_out:
        print(f"rtcpy export: {line}", file=sys.stderr)
    return 1 if left_out else 0


# -- cryo -----------------------------------------------------------------------------------------------------
def cryo_reply(system: Any, output: str) -> dict[str, Any]:
    """For the control server (verb `cryo`): the running system as a system file's text and its conf files,
    paths relative to `output` (an absolute path on this machine)."""
    from .exporter import system_to_spec
    from .specfile import spec_yaml

    left_out: list[str] = []
    spec, conf_files = system_to_spec(system, output, left_out)
    header = [f"Saved by `rtcpy cryo` from the running system {system.name} (its state when saved)"]
    header += [f"Left out: {line} (rtshell's rtcryo saves it)" for line in left_out]
    return {"yaml": spec_yaml(spec, header=header), "conf_files": conf_files, "left_out": left_out}


async def _cryo(args: argparse.Namespace) -> int:
    from .._front.client import ControlError, find_socket, request
    from .exporter import export_profile

    out = args.output.resolve()
    system_file = out if out.suffix != ".xml" else Path(tempfile.mkdtemp()) / f"{out.stem}.yaml"
    try:
        reply = await asyncio.to_thread(request, find_socket(args.system), {"verb": "cryo", "output": str(system_file)})
    except ControlError as e:
        print(f"rtcpy cryo: {e}", file=sys.stderr)
        return 1
    _write_cryo(reply, system_file)
    left_out = [f"{line} (rtshell's rtcryo saves it)" for line in reply.get("left_out", [])]
    if out.suffix == ".xml":
        export_profile(system_file, out, left_out)
    print(f"saved the running system → {out}")
    for line in left_out:
        print(f"rtcpy cryo: left out: {line}", file=sys.stderr)
    return 1 if left_out else 0


def _write_cryo(reply: dict[str, Any], system_file: Path) -> None:
    system_file.parent.mkdir(parents=True, exist_ok=True)
    for rel, text in reply["conf_files"].items():
        p = system_file.parent / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    system_file.write_text(reply["yaml"], encoding="utf-8")


def main(argv: Sequence[str] | None = None) -> int:
    """`python -m rtcpy.openrtm VERB ...`: the three verbs here, every other one through `rtcpy.cli.main`."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in VERBS:
        from ..cli import main as rtcpy_main

        return rtcpy_main(argv)
    parser = argparse.ArgumentParser(prog="rtcpy")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    add_arguments(sub)
    return run(parser.parse_args(argv))
