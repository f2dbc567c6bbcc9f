"""`rtcpy run`: build the system, serve the control channel, run until asked to stop, stop cleanly.

Stops on Ctrl-C / SIGTERM, `rtcpy exit`, at the end of `--duration` (seconds of the chosen clock), or with
`--until EVENT` when a component emits EVENT or any event marked `fatal` (such as a collision). The exit code
is 0 when the run ended as asked, 1 when a fatal event happened, the system could not start, or an instance
ended the run in ERROR (each is named, with its last error).

The events a system can emit are those its component classes declare (`events = {"goal": "description"}`,
a class attribute); `--until` names one of them, or, when some class declares nothing, any name (with a
warning that lists the known ones).

`RTCPY_RUNTIME_DIR` is set to `<control dir>/<system name>/` (created 0700 if missing, refused if it is not
this user's private directory, removed at the end if this run created it and left it empty).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import functools
import gc
import json
import logging
import os
import re
import signal
import sys
import time
from pathlib import Path
from typing import Any

from .._config.yaml import SourceError, load_yaml
from .._core.clock import VirtualClockEventLoop
from .._core.component import LifeCycleState, StateError
from .._core.paths import RUNTIME_ENV, control_dir
from .._jsonable import jsonable
from .._system.build import System, load_system
from .._system.service import SystemService
from .._system.spec import virtual_clock_refusal
from .client import ControlError, check_private_dir
from .control import ControlServer

log = logging.getLogger("rtcpy.run")


def setup_logging(level: str, console: Any = None, files: list[str] | None = None) -> None:
    """The one logging setup: rich's handler on a terminal (so logs scroll above the live panel), plus the
    files rtc.conf's logger.file_name names."""
    root = logging.getLogger()
    root.handlers.clear()
    for name in files or []:
        fh = logging.FileHandler(name)
        fh.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
        root.addHandler(fh)
    if console is not None:
        from rich.logging import RichHandler

        handler: logging.Handler = RichHandler(console=console, show_path=False, rich_tracebacks=False)
        handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
    else:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root.addHandler(handler)
    root.setLevel(level.upper())


def run_file(args: argparse.Namespace) -> int:
    created = _runtime_dir(args.file)
    try:
        system = load_system(args.file, overrides=args.overrides, config_sets=dict(args.config_sets))
        why = virtual_clock_refusal(system.spec) if args.clock == "virtual" else None
        if why is not None:
            raise SourceError(args.file, system.source.line(("corba",)), why)
        return _run_system(system, args)
    finally:
        if created is not None:
            with contextlib.suppress(OSError):
                created.rmdir()  # only when empty: what components left there is theirs to keep


def _runtime_dir(file: Path) -> Path | None:
    """Set RTCPY_RUNTIME_DIR before anything is built (module docstring); the directory if this run made it."""
    try:
        data = load_yaml(file).data
    except SourceError:
        return None  # load_system says what is wrong with the file
    name = data.get("name") if isinstance(data, dict) else None
    if not isinstance(name, str) or not _SAFE_NAME.match(name):
        return None  # likewise: the spec refuses the name, with its line
    top = control_dir()
    d = top / name
    try:
        check_private_dir(top, create=True)
        made = check_private_dir(d, create=True)
    except ControlError as e:
        raise SourceError(file, None, str(e)) from None
    os.environ[RUNTIME_ENV] = str(d)
    return d if made else None


_SAFE_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}$")  # the spec's rule for a system name


def known_events(system: System) -> tuple[dict[str, list[str]], list[str]]:
    """{event: [instances that declare it]}, and the instances whose class declares no events."""
    declared: dict[str, list[str]] = {}
    silent = []
    for name, c in system.components.items():
        events = type(c).events
        if isinstance(events, dict):
            for e in events:
                declared.setdefault(str(e), []).append(name)
        else:
            silent.append(name)
    return declared, silent


def _check_until(system: System, event: str) -> None:
    declared, silent = known_events(system)
    listing = ", ".join(f"{e} ({', '.join(who)})" for e, who in sorted(declared.items())) or "none declared"
    if event in declared:
        log.info("--until %s; known events: %s", event, listing)
        return
    if not silent:
        raise SourceError("--until", None, f"no component of {system.name} emits {event!r}; events: {listing}")
    log.warning(
        "--until %s: no component declares this event; known events: %s; %s declare no events (any name may come)",
        event,
        listing,
        ", ".join(silent),
    )


def _run_system(system: System, args: argparse.Namespace) -> int:
    interactive = sys.stdout.isatty() and not args.headless
    console = None
    if interactive:
        from rich.console import Console

        console = Console()
    conf = system.rtc_conf
    if args.log_level:
        level = args.log_level
    elif conf is not None:  # rtc.conf's logger.enable / logger.log_level
        level = conf.log_level if conf.logger_enable else "WARNING"
    else:
        level = "INFO"
    setup_logging(level, console, conf.logger_files if conf is not None else [])
    if args.until:
        _check_until(system, args.until)
    runner = asyncio.Runner(loop_factory=VirtualClockEventLoop if args.clock == "virtual" else None)
    with runner:
        return runner.run(_run(system, args, console))


async def _run(system: System, args: argparse.Namespace, console: Any) -> int:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    outcome: dict[str, Any] = {"reason": "signal", "exit_code": 0}

    def request_stop(reason: str, code: int = 0) -> None:
        if not stop.is_set():
            outcome.update(reason=reason, exit_code=code)
            stop.set()

    force = asyncio.Event()  # a second Ctrl-C / SIGTERM while stopping: what is still queued is abandoned

    def on_signal(name: str) -> None:
        if stop.is_set():
            if not force.is_set():
                log.warning("%s again: forcing the stop (the recording's queue is abandoned, counted as lost)", name)
            force.set()
        request_stop(name)

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, on_signal, sig.name.lower())

    def on_event(source: str, name: str, data: dict[str, Any]) -> None:
        if data.get("fatal"):
            outcome["fatal"] = True
            if args.until:
                request_stop(f"{source}: {name}", 1)
        elif args.until and name == args.until:
            request_stop(f"{source}: {name}")

    system.event_listeners.append(on_event)
    service = SystemService(system)
    service.on_exit = lambda: request_stop("rtcpy exit")
    try:
        control = ControlServer(service)
        await control.start()
    except ControlError as e:
        log.error("%s", e)
        return 1
    log.info("system %s: control socket %s", system.name, control.path)
    t_wall, t_sim = time.perf_counter(), loop.time()
    status_task = None
    corba: Any = None
    recorder: Any = None
    view: Any = None
    player = _make_player(system, args)
    if player is False:
        await control.stop()
        return 2
    play_task: asyncio.Task[Any] | None = None
    try:
        # before the first cycle, so that the recording holds every datum (replay needs them all)
        recorder = await _start_recorder(service, args)
        if recorder is False:
            outcome.update(reason="recording failed", exit_code=1)
            stop.set()
        view = await _start_view(service, args)
        if view is False:
            outcome.update(reason="the view failed", exit_code=1)
            stop.set()
        if recorder is not False and view is not False and await _start_system(system, outcome, stop):
            # the run's time counts from here, as --duration and the contexts' cycles do
            t_wall, t_sim = time.perf_counter(), loop.time()
            service.started()
            _say_started(system)
            corba = await _start_corba(system, service)
            if corba is False:
                outcome.update(reason="CORBA front end failed", exit_code=1)
                stop.set()
            # start-up's objects (components, ports, stubs, modules) are out of the cyclic collector's sight, so
            # a full collection scans only what the run makes: 900 instances recorded at 20 Hz stalled the loop
            # in gen-2 collections of 50–56 ms (1–4 overruns in 200 cycles), 25–33 ms with it (0 overruns).
            # Refcounting still frees them; only cycles among them are never collected.
            gc.freeze()
            if player is not None:
                play_task = loop.create_task(player.run(), name="play")
                play_task.add_done_callback(lambda t: _played(t, loop, request_stop))
        if args.duration is not None:
            loop.call_later(args.duration, request_stop, "duration")
        if console is not None:
            status_task = loop.create_task(_live_status(system, console, stop, t_sim))
        await stop.wait()
    finally:
        # the run's figures, all at the same instant: the stop was asked for (what follows is the stop)
        sim_time, wall_time = loop.time() - t_sim, time.perf_counter() - t_wall
        t_stop = time.perf_counter()
        contexts: dict[str, Any] = {}
        # whatever fails here (no file descriptor left, a status task that died), each step still runs and the
        # robot still stops: the play task is cancelled even when the figures failed (RL8)
        try:
            contexts = {n: ec.stats.as_dict() for n, ec in system.contexts.items()}
        except Exception as e:
            _stop_failed(outcome, e)
        for task in (status_task, play_task):  # (the play task's own end is judged by _played)
            if task is None:
                continue
            try:
                if not task.done():
                    task.cancel()
                    with contextlib.suppress(asyncio.CancelledError):
                        await task
                elif task is status_task and not task.cancelled():
                    task.result()  # (it died: said, and the instances still deactivate)
            except Exception as e:
                _stop_failed(outcome, e)
        # the robot first: every instance deactivated (on_deactivated: motors stopped) before anything else
        # closes, so a recorder or a view with a lot to say never keeps the system running
        await deactivate_all(system)
        if recorder and not await _stop_recorder(recorder, force) and outcome["exit_code"] == 0:
            outcome.update(reason=f"{outcome['reason']}; the recording failed", exit_code=1)
        if view:
            await view.stop()
        await service.close()  # streams end ("stopped"), observers go, no more changes
        if corba:
            await corba.stop()  # names unbound, servants gone
        await control.stop()
        failed = {n: c.last_error for n, c in system.components.items() if c.lifecycle_state is LifeCycleState.ERROR}
        await system.stop()
    for name, why in failed.items():
        log.error("%s ended the run in ERROR: %s", name, why)
    if failed and outcome["exit_code"] == 0:
        outcome["exit_code"] = 1
    stop_time = time.perf_counter() - t_stop
    log.info(
        "stopped (%s) after %.2f s of %s time, %.2f s wall (the stop took %.2f s)",
        outcome["reason"],
        sim_time,
        args.clock,
        wall_time,
        stop_time,
    )
    if args.report:
        write_report(
            system,
            args.report,
            sim_time=sim_time,
            wall_time=wall_time,
            outcome=outcome,
            contexts=contexts,
            stop_time=stop_time,
        )
    if outcome.get("fatal"):
        return 1
    return int(outcome["exit_code"])


async def _start_corba(system: System, service: SystemService) -> Any:
    """The CORBA front end when the file has a ``corba:`` section (None without; False if it failed)."""
    if system.spec.corba is None:
        return None
    from ..corba import CorbaUnavailable
    from ..corba.front import CorbaFront

    front = CorbaFront(service, system.spec.corba, check_interval=system.spec.corba.naming_check)
    try:
        await front.start()
    except CorbaUnavailable as e:
        log.error("%s", e)
        return False
    except Exception as e:  # an endpoint this host does not have, a bad name server address, ...
        log.error("the CORBA front end could not start: %s: %s", type(e).__name__, e)
        await front.stop()
        return False
    return front


async def _start_system(system: System, outcome: dict[str, Any], stop: asyncio.Event) -> bool:
    try:
        await system.start()
    except StateError as e:  # a component could not initialize: nothing sensible can run
        log.error("the system could not start: %s", e)
        outcome.update(reason="start failed", exit_code=1)
        stop.set()
        return False
    return True


PLAY_TAIL = 0.5  # [s of the run's clock] the run goes on after the last replayed datum, so readers see it


def _make_player(system: System, args: argparse.Namespace) -> Any:
    """`rtcpy play FILE --into SYSTEM`: the player (rtcpy.record), prepared before the system starts; None
    when not playing, False when it cannot (said in the log)."""
    path = getattr(args, "play", None)
    if path is None:
        return None
    try:
        from ..record.player import Player, PlayerError
    except ImportError as e:
        log.error("play needs the record extra (pip install 'rtcpy[record]'): %s", e)
        return False
    try:
        player = Player(system, path, args.play_ports, rate=args.rate, virtual=args.clock == "virtual")
        player.prepare()
    except PlayerError as e:
        log.error("play: %s", e)
        return False
    return player


def _stop_failed(outcome: dict[str, Any], e: BaseException) -> None:
    """A step before the stop's deactivation failed: said, the run exits 1, and the stop goes on."""
    log.error("stopping: %r; the instances are deactivated all the same", e, exc_info=e)
    outcome.update(reason=f"{outcome['reason']}; the stop failed: {e!r}", exit_code=1)


def _played(task: asyncio.Task[Any], loop: asyncio.AbstractEventLoop, request_stop: Any) -> None:
    if task.cancelled():
        return
    if task.exception() is not None:
        log.error("play failed: %s: %s", type(task.exception()).__name__, task.exception())
        request_stop("play failed", 1)
        return
    loop.call_later(PLAY_TAIL, request_stop, "end of the recording")


async def _start_view(service: SystemService, args: argparse.Namespace) -> Any:
    """`--view`: the live page on 127.0.0.1 (rtcpy._front.view); its address is printed. None without
    --view, False when it cannot listen (said in one line)."""
    if not getattr(args, "view", False):
        return None
    from .._front.view.server import ViewServer

    view = ViewServer(service, args.view_port)
    try:
        await view.start()
    except OSError as e:  # the port is taken, or not ours to bind
        why = os.strerror(e.errno) if e.errno else str(e)  # asyncio words it twice ("... bind on address ...")
        log.error("--view: cannot serve on 127.0.0.1:%d: %s", args.view_port, why)
        return False
    print(f"rtcpy view: {view.url}", file=sys.stderr, flush=True)
    return view


async def _start_recorder(service: SystemService, args: argparse.Namespace) -> Any:
    """`--record FILE [--ports ...]`: the recorder (rtcpy.record, the `record` extra); None without --record,
    False when it could not start (said in the log)."""
    path = getattr(args, "record", None)
    if path is None:
        return None
    try:
        from ..record.recorder import Recorder, RecorderError
    except ImportError as e:
        log.error("--record needs the record extra (pip install 'rtcpy[record]'): %s", e)
        return False
    derived = bool(getattr(args, "foxglove_channels", False))
    recorder = Recorder(service, path, args.ports or None, clock=args.clock, derived=derived)
    try:
        await recorder.start()
    except RecorderError as e:
        log.error("--record: %s", e)
        return False
    return recorder


async def deactivate_all(system: System) -> int:
    """Deactivate every ACTIVE instance, in reverse activation order (as `System.stop`), taking each context's
    cycle lock once per run of consecutive instances of that context rather than once per instance: on a
    saturated loop each acquisition waits up to a cycle, and 900 instances one by one took minutes. Returns
    the number of instances deactivated; one that fails is logged (and stays as it is: `System.stop` tries
    again)."""
    order = [system.components[n] for n in reversed(system.activation_order) if n in system.components]
    runs: list[tuple[Any, list[Any]]] = []
    for c in order:
        if c.lifecycle_state is not LifeCycleState.ACTIVE or c.ec is None:
            continue
        if runs and runs[-1][0] is c.ec:
            runs[-1][1].append(c)
        else:
            runs.append((c.ec, [c]))
    done = 0

    async def deactivate(ec: Any, members: list[Any]) -> None:
        nonlocal done
        for c in members:
            if c.lifecycle_state is not LifeCycleState.ACTIVE:
                continue  # it went to ERROR meanwhile
            try:
                await c._deactivate(ec.id)
                done += 1
            except Exception:
                log.exception("deactivating %s failed", c.instance_name)

    for ec, members in runs:
        try:
            await ec.run_between_cycles(functools.partial(deactivate, ec, members))
        except TimeoutError as e:  # a cycle that does not end: System.stop tries each one again
            log.error("%s", e)
    return done


async def _stop_recorder(recorder: Any, force: asyncio.Event | None = None) -> bool:
    """Close the recording; False when its file failed (said in one line: the run then exits 1). `force` set
    (a second Ctrl-C): what is still queued is abandoned (`Recorder.stop`)."""
    try:
        stats = await recorder.stop(force=force)
    except Exception as e:  # the disk failed: the run's other results stand
        log.error("--record: %s", e)
        return False
    n = sum(ch["queued"] for ch in stats["channels"].values())
    log.info(
        "recorded %d data on %d channels to %s (%d dropped)", n, len(stats["channels"]), recorder.path, stats["dropped"]
    )
    return True


def _say_started(system: System) -> None:
    """One line when the system is up: how many instances are ACTIVE, and why the others are not."""
    states = {n: c.lifecycle_state for n, c in system.components.items()}
    active = sum(s is LifeCycleState.ACTIVE for s in states.values())
    others = [n for n, s in states.items() if s is not LifeCycleState.ACTIVE]
    if not others:
        log.info("started: %d instances ACTIVE", active)
        return
    for n in others:
        c = system.components[n]
        if c.lifecycle_state is LifeCycleState.ERROR:
            log.error(
                "%s is in ERROR: %s; the others run on (`rtcpy reset %s`, then `rtcpy act %s`, to try again)",
                n,
                c.last_error,
                n,
                n,
            )
    log.info("started: %d of %d instances ACTIVE; not: %s", active, len(states), ", ".join(others))


def write_report(
    system: System,
    directory: Path,
    *,
    sim_time: float,
    wall_time: float,
    outcome: dict[str, Any],
    contexts: dict[str, Any] | None = None,
    stop_time: float | None = None,
) -> Path:
    """report.json: the framework's view (contexts, connectors, states, events) and what each component
    adds through its `report(directory)` hook (which may also write files there). `contexts` are the
    contexts' figures taken at the same instant as `sim_time` and `wall_time` (the stop request), so that
    cycles ≈ rate · sim_time whatever the stop cost; `stop_time` [s wall] is what the stop took after it."""
    directory.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {
        "system": system.name,
        "stopped_by": outcome["reason"],
        "sim_time_s": sim_time,
        "wall_time_s": wall_time,
        "stop_time_s": stop_time,
        "components": {n: c.lifecycle_state.value for n, c in system.components.items()},
        "events": system.events,
        "contexts": contexts if contexts is not None else {n: ec.stats.as_dict() for n, ec in system.contexts.items()},
        "connectors": system.connector_report(),
    }
    for c in system.components.values():
        try:
            data.update(c.report(directory) or {})
        except Exception:
            log.exception("%s: report failed", c.instance_name)
    path = directory / "report.json"
    path.write_text(json.dumps(jsonable(data), indent=2))
    log.info("report written to %s", path)
    return path


async def _live_status(system: System, console: Any, stop: asyncio.Event, t0: float) -> None:
    from rich.live import Live
    from rich.table import Table

    loop = asyncio.get_running_loop()

    def render() -> Table:
        t = Table(title=f"{system.name}  t={loop.time() - t0:7.2f} s", expand=False)
        for col in ("instance", "state", "set", "status"):
            t.add_column(col)
        for name, c in system.components.items():
            color = {LifeCycleState.ACTIVE: "green", LifeCycleState.ERROR: "red"}.get(c.lifecycle_state, "yellow")
            t.add_row(name, f"[{color}]{c.lifecycle_state.value}[/]", c.active_set, c.status_text())
        return t

    with Live(render(), console=console, refresh_per_second=4, transient=False) as live:
        while not stop.is_set():
            await asyncio.sleep(0.25)
            live.update(render())
