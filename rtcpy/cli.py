"""`rtcpy`: run a system from its YAML file, check, draw or describe it, and control a running one (rtshell's
verbs).

    rtcpy run FILE [--clock real|virtual] [--duration S] [--set INST.PARAM=VALUE]... [--config-set INST=SET]...
                   [--until EVENT] [--report DIR] [--headless] [--log-level LEVEL]
    rtcpy check FILE | graph FILE | describe TYPE | types
    rtcpy ls | cat INST | conf INST [list | act SET | set PARAM VALUE | describe] | act|deact|reset INST
    rtcpy con A.OUT B.IN [--property k=v]... [--id ID] | dis A.OUT B.IN | dis ID
    rtcpy print INST.PORT [-n N] [--timeout S] [--json] | call INST.PORT METHOD [ARGS...]
    rtcpy rate CONTEXT HZ | exit

Exit codes: 0 done as asked; 1 the run or the request failed (a collision, a refused request, an instance
in ERROR at the end of the run); 2 a bad file or bad arguments; 130 interrupted (Ctrl-C); 141 the reader of
the output went away (`rtcpy ls | head -1`).

The control verbs need a socket and JSON only: this module imports the standard library alone at start, and
the framework (numpy, pydantic, ...) only for the verbs that build or describe something (`run`, `check`,
`graph`, `describe`, `types`).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ._front.client import ControlError, find_socket, request, stream

__all__ = ["main"]

LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")

REPORT_HELP = """\
report.json (--report DIR), keys and units:
  system             the system's name
  stopped_by         why the run ended: sigint, sigterm, duration, rtcpy exit, "INSTANCE: EVENT", start failed
  sim_time_s         [s] of the chosen clock, from start to stop
  wall_time_s        [s] of wall-clock time over the same span
  components         {instance: lifecycle state at the end (ACTIVE, INACTIVE, ERROR)}
  events             [{source, event, ...}] every event emitted, in order (t in s of the chosen clock)
  contexts           {context: {cycles, overruns (cycles that ended after the next deadline), missed_deadlines
                     (deadlines skipped after overruns), exec_time_s and jitter_s {mean, p99, max} [s]}}
  connectors         {connector id: {name, from, to, open, stats: counters [data]}}, closed ones too;
                     see `rtcpy cat --help`
  ...                and the keys each component adds (its `report` docstring says which, with units), e.g.
                     the simulator's collisions, min_clearance_m [m], stops; ObstacleMonitor's states [[t s,
                     state]]; PathFollower's reached_goal; the directory also gets their files (trajectory.csv,
                     trajectory.png)
"""

FOXGLOVE_HELP = (
    "with --record: add channels in Foxglove's schemas (LaserScan, SceneUpdate, FrameTransform, Log; JSON, "
    "about 10 %% of a core more for the avoid system)"
)

CAT_HELP = """\
connector counters [data]:
  written = delivered + skipped + dropped + timeouts + pending;  delivered = read + overwritten + buffered
  written      data the OutPort wrote into this connector      delivered   data that reached the InPort's buffer
  read         data the InPort read                             overwritten lost to a full buffer (overwrite)
  dropped      lost to a full buffer (do_nothing) or at close   timeouts    lost after write_timeout (block)
  skipped      passed over by the publisher (new, skip, periodic) read_empty reads that found the buffer empty
context: cycles; overruns (cycles that ended after the next deadline); missed deadlines; exec (the execution
time of one cycle) and jitter (how late a cycle started after its deadline), mean / p99 / max in ms.
"""


# -- argument types: each refuses a bad value with what it expected ---------------------------------------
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


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {n}")
    return n


def _recording(text: str) -> Path:
    """An argparse type: the path of a recording to write; an empty one (Path("") is ".", which "exists") refused."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"expected the path of the MCAP file to write, got an empty path {text!r}")
    return Path(text)


def _positive(what: str) -> Callable[[str], float]:
    """An argparse type: a finite number > 0 (`what` names it in the message)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (value > 0 and math.isfinite(value)):
            raise argparse.ArgumentTypeError(f"expected {what} (a finite number > 0), got {text!r}")
        return value

    return parse


_seconds = _positive("seconds")
_hertz = _positive("a rate in Hz")
_speed = _positive("a speed factor (N times the recorded speed)")


def _tcp_port(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a TCP port 0..65535, got {text!r}") from None
    if not 0 <= n <= 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port 0..65535, got {n}")
    return n


def _level(text: str) -> str:
    if text.upper() not in LEVELS:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a log level; choose {', '.join(LEVELS)} (OpenRTM's TRACE, VERBOSE and PARANOID "
            "are DEBUG here; rtc.conf's logger.log_level takes OpenRTM's names)"
        )
    return text.upper()


class _Version(argparse.Action):
    """--version, looked up only when asked (importlib.metadata is not free)."""

    def __init__(self, option_strings: list[str], dest: str = argparse.SUPPRESS, **kw: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, help="print rtcpy's version and exit", **kw)

    def __call__(self, parser: argparse.ArgumentParser, *_: Any) -> None:
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("rtcpy")
        except PackageNotFoundError:
            v = "unknown (not installed)"
        print(f"rtcpy {v} (Python {sys.version.split()[0]})")
        parser.exit()


# -- the parser ------------------------------------------------------------------------------------------
# Options of the verbs whose values may start with "-" (`conf X set start_deg -1e9`, `call X.P op -1`):
# every other token after the verb is a value (see `_values_positional`).
_VALUE_VERBS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    # verb: (options taking an argument, flags)
    "conf": (frozenset({"--system", "--set-name"}), frozenset({"--json", "-h", "--help"})),
    "call": (frozenset({"--system"}), frozenset({"--json", "-h", "--help"})),
}


def _columns() -> int:
    """The terminal's width as `shutil.get_terminal_size` finds it ($COLUMNS when a whole number > 0, else the
    terminal of stdout when it says > 0, else 80), without importing shutil, which brings bz2, lzma and more
    (argparse makes a help formatter for every argument it adds, and the default one imports shutil for its
    width). `COLUMNS=0` or a negative one is no width: taken, it made the help 21 lines for `rtcpy ls`."""
    try:
        columns = int(os.environ.get("COLUMNS", ""))
    except ValueError:
        columns = 0
    if columns <= 0:
        try:
            columns = os.get_terminal_size(sys.__stdout__.fileno()).columns if sys.__stdout__ else 0
        except (AttributeError, ValueError, OSError):
            columns = 0
    return columns if columns > 0 else 80


class _Help(argparse.HelpFormatter):
    def __init__(self, prog: str, indent_increment: int = 2, max_help_position: int = 24, width: int | None = None):
        super().__init__(prog, indent_increment, max_help_position, _columns() - 2 if width is None else width)


class _RawHelp(_Help, argparse.RawDescriptionHelpFormatter):
    pass


def _parser(verb_given: str | None = None) -> argparse.ArgumentParser:
    """The command line's parser. Given one of the verbs declared here (`_verb_given`), the verbs whose
    arguments another module declares (nameserver: corba.nameserver; import, export, cryo: openrtm.cli; they
    import asyncio and with it ssl) are left out: a control verb imports the standard library's argparse, json
    and socket and nothing else (tests/test_lazy_imports.py counts them). Given none (`rtcpy --help`, `rtcpy -h
    ls`, a typo) or one of those, every verb is there."""
    p = argparse.ArgumentParser(
        prog="rtcpy",
        formatter_class=_Help,
        description="RT-Components on asyncio (OpenRTM-aist semantics).",
        epilog="Exit codes: 0 done; 1 the run or the request failed; 2 bad file or arguments; 130 interrupted.",
    )
    p.add_argument("--version", action=_Version)
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")

    def verb(name: str, help_: str, epilog: str | None = None) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help_, description=help_, epilog=epilog, formatter_class=_RawHelp)

    r = verb("run", "build, connect and activate a system; Ctrl-C, SIGTERM or `rtcpy exit` stops it", REPORT_HELP)
    r.add_argument("file", type=Path)
    r.add_argument(
        "--clock",
        choices=("real", "virtual"),
        default="real",
        help="virtual: simulated time that jumps ahead when every component waits",
    )
    r.add_argument("--duration", type=_seconds, metavar="S", help="stop after S seconds (of the chosen clock)")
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
        help="stop when a component emits EVENT (e.g. goal) or a fatal event (e.g. collision); the events the "
        "components declare are listed at start",
    )
    r.add_argument("--report", type=Path, metavar="DIR", help="write report.json (keys below) and components' files")
    r.add_argument("--headless", action="store_true", help="no live status panel")
    r.add_argument("--record", type=_recording, metavar="FILE.mcap", help="record the OutPorts into an MCAP file")
    r.add_argument("--ports", nargs="+", metavar="INST.PORT", help="with --record: only these OutPorts")
    r.add_argument("--foxglove-channels", action="store_true", help=FOXGLOVE_HELP)
    r.add_argument("--view", action="store_true", help="serve the live page on 127.0.0.1 (its address is printed)")
    r.add_argument(
        "--view-port", type=_tcp_port, default=0, metavar="PORT", help="with --view: this port (default: a free one)"
    )
    r.add_argument("--log-level", type=_level, default=None, help=f"{', '.join(LEVELS)} (default: rtc.conf or INFO)")

    for name, help_ in (
        ("check", "validate a system file without starting anything"),
        ("graph", "print a system file as a Mermaid flowchart"),
    ):
        verb(name, help_).add_argument("file", type=Path)
    sub.choices["check"].add_argument(
        "--clock", choices=("real", "virtual"), default="real", help="the clock the system is meant to run on"
    )
    d = verb(
        "describe",
        "a component type: ports with IDL types; parameters with type, default, bounds, unit and description",
    )
    d.add_argument("type", metavar="TYPE", help="a name from `rtcpy types`, or module:Class")
    d.add_argument("--json", action="store_true")
    t = verb("types", "list the component types found (entry points of the group rtcpy.components)")
    t.add_argument("--json", action="store_true")

    def control(name: str, help_: str, epilog: str | None = None) -> argparse.ArgumentParser:
        c = verb(name, help_, epilog)
        c.add_argument("--system", metavar="NAME", help="which running system (when several run)")
        return c

    c = control("ls", "list the instances of the running system and their states")
    c.add_argument("--json", action="store_true")
    c = control("cat", "an instance: ports, connectors and their counters, configuration, context stats", CAT_HELP)
    c.add_argument("instance")
    c.add_argument("--json", action="store_true")
    c = control(
        "conf",
        "list, switch (act SET), set (set PARAM VALUE) or describe (describe) an instance's configuration",
    )
    c.add_argument("instance")
    c.add_argument("action", choices=("list", "act", "set", "describe"), nargs="?", default="list")
    c.add_argument("args", nargs="*", help="SET for act; PARAM VALUE for set (VALUE may start with -)")
    c.add_argument("--set-name", dest="set_name", help="with set: the set to change (default: the active one)")
    c.add_argument("--json", action="store_true")
    for name, help_ in (
        ("act", "activate an instance"),
        ("deact", "deactivate an instance"),
        ("reset", "reset an instance in ERROR to INACTIVE"),
    ):
        control(name, help_).add_argument("instance")
    c = control(
        "con",
        "connect an OutPort to an InPort (a second connector of the same pair needs "
        "--property dataport.allow_dup_connection=YES)",
    )
    c.add_argument("source", metavar="INST.OUTPORT")
    c.add_argument("target", metavar="INST.INPORT")
    c.add_argument("--property", type=_kv, action="append", default=[], metavar="KEY=VALUE")
    c.add_argument("--id", dest="connector_id", metavar="ID", help="the new connector's id (default: chosen)")
    c = control("dis", "disconnect two ports (every connector between them), or one connector by its id")
    c.add_argument("ports", nargs="+", metavar="INST.OUTPORT INST.INPORT | ID")
    c = control("print", "print the data passing a port (rtprint); data a slow terminal cannot take are dropped")
    c.add_argument("port", metavar="INST.PORT")
    c.add_argument("-n", type=_positive_int, default=None, metavar="N", help="stop after N values")
    c.add_argument("--timeout", type=_seconds, metavar="S", help="give up when no datum comes for S seconds")
    c.add_argument("--json", action="store_true", help="one JSON object per line")
    c.add_argument("--from", dest="recording", type=Path, metavar="FILE.mcap", help="read a recording, not the system")
    c = control("call", "call an operation of a provided service port")
    c.add_argument("port", metavar="INST.PORT", help="or /HOST:PORT/PATH/INST.rtc:PORT on a naming service (CORBA)")
    c.add_argument("method", nargs="?", help="the operation (without it: the operations offered)")
    c.add_argument("args", nargs="*", help="JSON values (or plain strings); may start with -")
    c = control("rate", "change a periodic context's rate")
    c.add_argument("context")
    c.add_argument("hz", type=_hertz, metavar="HZ")
    control("exit", "stop the running system cleanly (as Ctrl-C in its terminal)")
    c = control("record", "record OutPorts of the running system into an MCAP file until Ctrl-C (the record extra)")
    c.add_argument("ports", nargs="*", metavar="INST.PORT", help="the OutPorts (default: all)")
    c.add_argument("-o", "--output", type=_recording, required=True, metavar="FILE.mcap")
    c.add_argument("--duration", type=_seconds, metavar="S", help="stop after S seconds")
    pl = verb(
        "play",
        "replay a recording into a system: recorded OutPorts feed it in place of their writers (the record extra)",
    )
    pl.add_argument("play", type=Path, metavar="FILE.mcap")
    pl.add_argument("--into", dest="file", type=Path, required=True, metavar="SYSTEM.yaml")
    pl.add_argument("--ports", dest="play_ports", nargs="+", metavar="INST.PORT", help="replay only these OutPorts")
    pl.add_argument("--rate", type=_speed, default=1.0, metavar="N", help="N times the recorded speed (default 1)")
    pl.add_argument("--clock", choices=("real", "virtual"), default="real", help="virtual: deterministic replay")
    pl.add_argument("--duration", type=_seconds, metavar="S", help="stop after S seconds (of the chosen clock)")
    pl.add_argument("--record", type=_recording, metavar="FILE.mcap", help="record the replayed run's OutPorts too")
    pl.add_argument("--foxglove-channels", action="store_true", help=FOXGLOVE_HELP)
    pl.add_argument("--report", type=Path, metavar="DIR", help="write report.json and components' files")
    pl.add_argument("--log-level", type=_level, default=None)
    pl.set_defaults(overrides=[], config_sets=[], until=None, headless=True, ports=None)
    c = control("view", "serve the live page for the running system on 127.0.0.1 until Ctrl-C")
    c.add_argument("--port", type=_tcp_port, default=0, help="this TCP port (default: a free one)")
    i = verb("info", "what an MCAP recording holds: duration, channels with types, counts and rates, metadata")
    i.add_argument("file", type=Path)
    i.add_argument("--json", action="store_true")
    rp = verb("report", "report.json of a recorded run: counts, rates, state history, last values (the record extra)")
    rp.add_argument("file", type=Path, metavar="FILE.mcap")
    rp.add_argument("-o", "--output", type=Path, required=True, metavar="DIR", help="where report.json goes")
    if verb_given not in sub.choices:  # (None included; the module verbs are not among them yet)
        from .corba.nameserver import add_arguments as nameserver_arguments  # no omniORB import
        from .openrtm.cli import add_arguments as migration_arguments

        nameserver_arguments(verb("nameserver", "run a private CORBA naming service (omniNames) until Ctrl-C"))
        migration_arguments(sub)
    return p


def _verb_given(argv: Sequence[str]) -> str | None:
    """The verb when it is the first argument, else None (nothing given, or an option first: `-h`, `--he`,
    `--version`, a typo). The top level's options take no value, so one before the verb is the top level's, and
    its help lists every verb (`rtcpy -h ls` is `rtcpy --help`)."""
    return argv[0] if argv and not argv[0].startswith("-") else None


def _values_positional(argv: list[str]) -> list[str]:
    """For `conf` and `call`, every token after the verb that is not one of its options is a value, even
    `-1e9` or `-x` (argparse would take those for options): they go after a `--`."""
    i = next((j for j, tok in enumerate(argv) if not tok.startswith("-")), None)  # the verb
    if i is None or argv[i] not in _VALUE_VERBS:
        return argv
    with_arg, flags = _VALUE_VERBS[argv[i]]
    options: list[str] = []
    values: list[str] = []
    rest = iter(argv[i + 1 :])
    for t in rest:
        if t == "--":
            values.extend(rest)
        elif t in flags or any(t.startswith(o + "=") for o in with_arg):
            options.append(t)
        elif t in with_arg:
            options += [t, next(rest, "")]
        else:
            values.append(t)
    if not any(v.startswith("-") for v in values):
        return argv
    return [*argv[: i + 1], *options, "--", *values]


# -- main --------------------------------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    tokens = _values_positional(list(sys.argv[1:] if argv is None else argv))
    args = _parser(_verb_given(tokens)).parse_args(tokens)
    try:
        try:
            if args.verb in ("run", "play", "check", "graph", "describe", "types"):
                return _framework_verb(args)
            if args.verb in ("import", "export", "cryo"):
                from .openrtm.cli import run as migration_verb

                return migration_verb(args)
            if args.verb == "nameserver":
                from .corba.nameserver import main as nameserver_main

                return nameserver_main(args)
            if args.verb in ("record", "info", "report") or (args.verb == "print" and args.recording is not None):
                return _record_verb(args)
            return _control_verb(args)
        finally:
            sys.stdout.flush()
    except ControlError as e:
        print(f"rtcpy {args.verb}: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader went away (`rtcpy ls | head -1`): not an error of ours
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # so that the interpreter's last flush does not fail again
        return 141


def _framework_verb(args: argparse.Namespace) -> int:
    from ._config.yaml import SourceError

    try:
        if args.verb in ("run", "play"):
            from ._front.runner import run_file

            return run_file(args)
        if args.verb in ("check", "graph"):
            return _check_or_graph(args)
        if args.verb == "describe":
            return _describe(args)
        return _types(args)
    except SourceError as e:
        print(f"rtcpy {args.verb}: error: {e}", file=sys.stderr)
        return 2


def _check_or_graph(args: argparse.Namespace) -> int:
    from ._front.client import socket_path
    from ._system.build import build_system
    from ._system.spec import parse_system

    spec, source = parse_system(args.file)
    _refuse_virtual_clock(args, spec, source)  # before building: the clock is the first thing that cannot work
    system = build_system(spec, source, base_dir=args.file.parent)
    if args.verb == "graph":
        from ._system.graph import mermaid

        print(mermaid(system))
        return 0
    try:
        sock = socket_path(system.name)
    except ControlError as e:
        print(f"rtcpy check: error: {args.file}: {e}", file=sys.stderr)
        return 2
    print(
        f"{args.file}: ok: system {system.name!r}, {len(system.components)} components, "
        f"{len(system.spec.connections)} connections, {len(system.spec.services)} service connections, "
        f"contexts {', '.join(system.contexts)}; control socket {sock}"
    )
    return 0


def _refuse_virtual_clock(args: argparse.Namespace, spec: Any, source: Any) -> None:
    """SourceError when the system needs the real clock (CORBA) and --clock virtual was asked for."""
    from ._config.yaml import SourceError
    from ._system.spec import virtual_clock_refusal

    why = virtual_clock_refusal(spec) if getattr(args, "clock", "real") == "virtual" else None
    if why is not None:
        raise SourceError(args.file, source.line(("corba",)) if spec.corba else None, why)


def _describe(args: argparse.Namespace) -> int:
    from ._system.build import resolve_type
    from ._system.service import describe_type

    try:
        cls = resolve_type(args.type)
    except (KeyError, ImportError, AttributeError, TypeError) as e:
        print(f"rtcpy describe: error: {e.args[0] if isinstance(e, KeyError) else e}", file=sys.stderr)
        return 2
    d = describe_type(cls)
    print(json.dumps(d, indent=2) if args.json else format_description(d))
    return 0


def _types(args: argparse.Namespace) -> int:
    from importlib.metadata import entry_points

    rows = []
    for ep in sorted(entry_points(group="rtcpy.components"), key=lambda e: e.name):
        try:
            cls = ep.load()
            doc = (cls.__doc__ or "").strip().split("\n")[0]
        except Exception as e:  # a broken plug-in is shown, not fatal
            doc = f"cannot load: {type(e).__name__}: {e}"
        rows.append({"type": ep.name, "class": ep.value, "summary": doc})
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        for r in rows:
            print(f"{r['type']:<20} {r['class']:<45} {r['summary']}")
    return 0


# -- recordings ---------------------------------------------------------------------------------------------
def _record_verb(args: argparse.Namespace) -> int:
    """`record`, `info` and `print --from` (rtcpy.record, which needs the `record` extra: the mcap library)."""
    try:
        if args.verb == "print":
            from .record.info import print_recorded

            return print_recorded(args.recording, args.port, args.n, args.json, _short)
        if args.verb == "report":
            from .record.report import write_recorded_report

            return _report_recorded(args, write_recorded_report)
        if args.verb == "info":
            from .record.info import RecordingError, format_info, info
        else:
            from .record.recorder import RecorderError
            from .record.remote import record_remote
    except ImportError as e:
        print(f"rtcpy {args.verb}: needs the record extra (pip install 'rtcpy[record]'): {e}", file=sys.stderr)
        return 2
    if args.verb == "info":
        try:
            d = info(args.file)
        except OSError as e:
            print(f"rtcpy info: error: {args.file}: {e.strerror}", file=sys.stderr)
            return 2
        except RecordingError as e:
            print(f"rtcpy info: error: {e}", file=sys.stderr)
            return 2
        print(json.dumps(d, indent=2) if args.json else format_info(d))
        return 0
    sock = find_socket(args.system)
    try:
        stats = record_remote(sock, args.output, args.ports or None, duration=args.duration)
    except RecorderError as e:
        print(f"rtcpy record: {e}", file=sys.stderr)
        return 1
    n = sum(ch["queued"] for ch in stats["channels"].values())
    print(f"recorded {n} data on {len(stats['channels'])} channels to {args.output} ({stats['dropped']} dropped)")
    return 0


def _report_recorded(args: argparse.Namespace, write: Callable[[Path, Path], Path]) -> int:
    from .record.info import RecordingError

    try:
        print(f"report written to {write(args.file, args.output)}")
    except OSError as e:
        print(f"rtcpy report: error: {e.filename or args.file}: {e.strerror}", file=sys.stderr)
        return 2
    except RecordingError as e:
        print(f"rtcpy report: error: {e}", file=sys.stderr)
        return 2
    return 0


# -- control verbs -----------------------------------------------------------------------------------------
def _control_verb(args: argparse.Namespace) -> int:
    if args.verb == "call":
        from ._front.targets import is_corba_path  # (standard library; rtcpy.corba.call's rule too)

        if is_corba_path(args.port):  # an rtshell path: over CORBA (rtcpy.corba.call)
            return _call_corba(args)
    sock = find_socket(args.system)
    handler = _CONTROL[args.verb]
    return handler(sock, args)


def _ls(sock: Path, args: argparse.Namespace) -> int:
    rows = request(sock, {"verb": "ls"})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        print(f"{r['instance']:<22} {r['state']:<9} {r['type']:<20} set={r['active_set']:<8} ec={r['context']}")
    return 0


def _cat(sock: Path, args: argparse.Namespace) -> int:
    d = request(sock, {"verb": "cat", "instance": args.instance})
    print(json.dumps(d, indent=2) if args.json else format_cat(d))
    return 0


def _conf(sock: Path, args: argparse.Namespace) -> int:
    msg: dict[str, Any] = {"verb": "conf", "instance": args.instance, "action": args.action}
    if args.action == "act":
        if len(args.args) != 1:
            raise ControlError("usage: rtcpy conf INST act SET")
        msg["set"] = args.args[0]
    elif args.action == "set":
        if len(args.args) != 2:
            raise ControlError("usage: rtcpy conf INST set PARAM VALUE (a VALUE may start with -)")
        msg["param"], msg["value"] = args.args
        if args.set_name:
            msg["set"] = args.set_name
    elif args.args:
        raise ControlError(f"conf {args.action} takes no more arguments, got {' '.join(args.args)}")
    d = request(sock, msg)
    if args.json:
        print(json.dumps(d, indent=2))
    elif args.action == "describe":
        print(format_description(d["describe"], values=d["values"], active_set=d["active_set"]))
    else:
        print(f"{args.instance}: active set {d['active_set']}")
        for k, val in d["values"].items():
            print(f"  {k} = {val}")
        others = [s for s in d["sets"] if s != d["active_set"]]
        print(f"  sets: {', '.join(d['sets'])}" + (f" (inactive: {', '.join(others)})" if others else ""))
    return 0


def _transition(sock: Path, args: argparse.Namespace) -> int:
    d = request(sock, {"verb": args.verb, "instance": args.instance})
    print(f"{d['instance']}: {d['state']}")
    return 0


def _con(sock: Path, args: argparse.Namespace) -> int:
    msg: dict[str, Any] = {
        "verb": "con",
        "source": args.source,
        "target": args.target,
        "properties": dict(args.property),
    }
    if args.connector_id:
        msg["connector_id"] = args.connector_id
    d = request(sock, msg)
    print(f"connected {d['from']} → {d['to']} (connector {d['id']})")
    return 0


def _dis(sock: Path, args: argparse.Namespace) -> int:
    if len(args.ports) == 1:
        d = request(sock, {"verb": "dis", "connector_id": args.ports[0]})
    elif len(args.ports) == 2:
        d = request(sock, {"verb": "dis", "source": args.ports[0], "target": args.ports[1]})
    else:
        raise ControlError("usage: rtcpy dis INST.OUTPORT INST.INPORT, or rtcpy dis CONNECTOR_ID")
    what = f"{args.ports[0]} → {args.ports[1]}" if len(args.ports) == 2 else args.ports[0]
    print(f"disconnected {what} (connector {', '.join(d['removed'])})")
    return 0


def _print(sock: Path, args: argparse.Namespace) -> int:
    last = [0]
    missed = [0]

    def show(seq: int, data: Any) -> None:
        if last[0] and seq > last[0] + 1:
            missed[0] += seq - last[0] - 1
        last[0] = seq
        print(json.dumps(data) if args.json else _short(data), flush=True)

    def waiting(info: dict[str, Any]) -> None:
        print(
            f"rtcpy print: waiting for data on {info.get('port', args.port)} ({info.get('type', '?')}): nothing "
            "written yet; Ctrl-C to stop" + ("" if args.timeout else ", --timeout S to give up"),
            file=sys.stderr,
            flush=True,
        )

    try:
        stream(
            sock,
            {"verb": "observe", "port": args.port, "count": args.n},
            show,
            timeout=args.timeout,
            on_waiting=waiting,
        )
    finally:
        if missed[0]:
            print(f"rtcpy print: {missed[0]} data dropped (this terminal was slower than the port)", file=sys.stderr)
    return 0


def _call(sock: Path, args: argparse.Namespace) -> int:
    msg: dict[str, Any] = {"verb": "call", "port": args.port, "args": [_parse_value(a) for a in args.args]}
    if args.method is not None:
        msg["method"] = args.method
    print(json.dumps(request(sock, msg)))
    return 0


def _call_corba(args: argparse.Namespace) -> int:
    from .corba import CorbaUnavailable
    from .corba.call import CallError, call

    if args.system is not None:
        print(f"rtcpy call: --system names a running system of this machine, and {args.port} is a naming-service "
              "path reached over CORBA: give one or the other", file=sys.stderr)  # fmt: skip
        return 2
    try:
        print(json.dumps(call(args.port, args.method, [_parse_value(a) for a in args.args])))
    except (CallError, CorbaUnavailable) as e:
        raise ControlError(str(e)) from None
    return 0


def _parse_value(text: str) -> Any:
    """Arguments of `rtcpy call` are JSON where they parse as JSON, else strings."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def _rate(sock: Path, args: argparse.Namespace) -> int:
    d = request(sock, {"verb": "set_rate", "context": args.context, "rate": args.hz})
    print(f"{d['context']}: {d['rate']:g} Hz")
    return 0


def _view(sock: Path, args: argparse.Namespace) -> int:
    import asyncio

    from ._front.view.remote import RemoteService
    from ._front.view.server import ViewServer

    async def serve() -> None:
        view = ViewServer(RemoteService(sock), args.port)
        try:
            await view.start()
        except OSError as e:  # the port is taken
            why = os.strerror(e.errno) if e.errno else str(e)
            raise SystemExit(f"rtcpy view: cannot serve on 127.0.0.1:{args.port}: {why}") from None
        print(f"rtcpy view: {view.url}", file=sys.stderr, flush=True)
        try:
            await asyncio.Event().wait()  # until Ctrl-C
        finally:
            await view.stop()

    asyncio.run(serve())
    return 0


def _exit(sock: Path, args: argparse.Namespace) -> int:
    request(sock, {"verb": "exit"})
    print(f"{sock.stem}: stopping")
    return 0


_CONTROL: dict[str, Callable[[Path, argparse.Namespace], int]] = {
    "ls": _ls,
    "cat": _cat,
    "conf": _conf,
    "act": _transition,
    "deact": _transition,
    "reset": _transition,
    "con": _con,
    "dis": _dis,
    "print": _print,
    "call": _call,
    "rate": _rate,
    "exit": _exit,
    "view": _view,
}


# -- formatting --------------------------------------------------------------------------------------------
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


def format_description(d: dict[str, Any], values: dict[str, Any] | None = None, active_set: str = "") -> str:
    """`rtcpy describe TYPE` / `rtcpy conf INST describe`, as `ros2 param describe` and rtcprof show it."""
    out = [f"{d['type']}  ({d['class']})"]
    if d.get("summary"):
        out.append(f"  {d['summary']}")
    if d.get("min_rate") is not None:
        out.append(f"  safe at context rates of at least {d['min_rate']:g} Hz (min_rate)")
    out.append("ports:")
    for p in d["ports"]:
        out.append(f"  {p['direction']:<9} {p['name']:<16} {p['type']}")
        for op in p.get("operations", []):
            out.append(f"  {'':<9} {'':<16}   {op}")
    out.append("parameters:" + (f" (active set {active_set})" if active_set else ""))
    for prm in d["parameters"]:
        facts = [prm["type"], f"default {prm['default']}"]
        if values is not None and prm["name"] in values:
            facts.append(f"value {values[prm['name']]}")
        if prm.get("unit"):
            facts.append(f"unit {prm['unit']}")
        if prm.get("constraint"):
            facts.append(f"bounds {prm['constraint']}")
        if prm.get("max_length") is not None:
            facts.append(f"at most {prm['max_length']} long")
        out.append(f"  {prm['name']}: " + ", ".join(facts))
        if prm.get("description"):
            out.append(f"      {prm['description']}")
    if d.get("events"):
        out.append("events:")
        for name, what in d["events"].items():
            out.append(f"  {name}: {what}")
    return "\n".join(out)


def format_cat(d: dict[str, Any]) -> str:
    out = [f"{d['instance']} ({d['type']})  {d['state']}  context={d['context']}  set={d['active_set']}"]
    if d.get("last_error"):
        out.append(f"  last error: {d['last_error']}")
    out.append("  ports:")
    for p in d["ports"]:
        watched = f"  ({p['observers']} observing)" if p.get("observers") else ""
        out.append(f"    {p['direction']:<8} {p['name']:<16} {p['type']}{watched}")
        for op in p.get("operations", []):
            out.append(f"        {op}")
        for c in p["connectors"]:
            if isinstance(c, str):
                out.append(f"        → {c}")
                continue
            props = c["properties"]
            out.append(
                f"        [{c.get('id', '?')}] {c['from']} → {c['to']}  [{props.get('dataport.subscription_type')}, "
                f"buffer {props.get('dataport.buffer.length')}]  " + " ".join(f"{k}={v}" for k, v in c["stats"].items())
            )
    out.append("  configuration:")
    for k, v in d["config"].items():
        out.append(f"    {k} = {v}")
    out.append(f"  sets: {', '.join(d['configuration']['sets'])}")
    if d.get("extra"):
        out.append("  status:")
        for k, v in d["extra"].items():
            out.append(f"    {k}: {v}")
    ec = d.get("execution_context") or {}
    st = ec.get("stats")
    if st:
        ex, ji = st["exec_time_s"], st["jitter_s"]
        rate = f" {ec['rate']:g} Hz" if ec.get("rate") else ""
        out.append(
            f"  context {ec['name']} ({ec['kind']}{rate}): cycles={st['cycles']} overruns={st['overruns']} "
            f"missed={st.get('missed_deadlines', 0)}  exec mean={ex['mean'] * 1e3:.3f} p99={ex['p99'] * 1e3:.3f} "
            f"max={ex['max'] * 1e3:.3f} ms  jitter mean={ji['mean'] * 1e3:.3f} p99={ji['p99'] * 1e3:.3f} "
            f"max={ji['max'] * 1e3:.3f} ms"
        )
    return "\n".join(out)
