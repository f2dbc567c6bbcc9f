"""`rtcpy run`: build the system, serve the control channel, run until asked to stop, stop cleanly.

Stops on Ctrl-C / SIGTERM, at the end of `--duration` (seconds of the chosen clock), or with `--until EVENT`
when a component emits EVENT or any event marked `fatal` (such as a collision). The exit code is 0 when the
run ended as asked, 1 when a fatal event happened or the system could not start.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import logging
import signal
import sys
import time
from pathlib import Path
from typing import Any

from .._core.clock import VirtualClockEventLoop
from .._core.component import LifeCycleState, StateError
from .._front.control import ControlError, ControlServer
from .._jsonable import jsonable
from .._system.build import System, load_system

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
    system = load_system(args.file, overrides=args.overrides, config_sets=dict(args.config_sets))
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

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, request_stop, sig.name.lower())

    def on_event(source: str, name: str, data: dict[str, Any]) -> None:
        if data.get("fatal"):
            outcome["fatal"] = True
            if args.until:
                request_stop(f"{source}: {name}", 1)
        elif args.until and name == args.until:
            request_stop(f"{source}: {name}")

    system.event_listeners.append(on_event)
    control = ControlServer(system)
    try:
        await control.start()
    except ControlError as e:
        log.error("%s", e)
        return 1
    log.info("system %s: control socket %s", system.name, control.path)
    t_wall, t_sim = time.perf_counter(), loop.time()
    status_task = None
    try:
        try:
            await system.start()
        except StateError as e:  # a component could not initialize: nothing sensible can run
            log.error("the system could not start: %s", e)
            outcome.update(reason="start failed", exit_code=1)
            stop.set()
        if args.duration is not None:
            loop.call_later(args.duration, request_stop, "duration")
        if console is not None:
            status_task = loop.create_task(_live_status(system, console, stop, t_sim))
        await stop.wait()
    finally:
        if status_task is not None:
            status_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await status_task
        sim_time, wall_time = loop.time() - t_sim, time.perf_counter() - t_wall
        await system.stop()
        await control.stop()
    log.info(
        "stopped (%s) after %.2f s of %s time, %.2f s wall",
        outcome["reason"],
        sim_time,
        args.clock,
        wall_time,
    )
    if args.report:
        write_report(system, args.report, sim_time=sim_time, wall_time=wall_time, outcome=outcome)
    if outcome.get("fatal"):
        return 1
    return int(outcome["exit_code"])


def write_report(
    system: System, directory: Path, *, sim_time: float, wall_time: float, outcome: dict[str, Any]
) -> Path:
    """report.json: the framework's view (contexts, connectors, states, events) and what each component
    adds through its `report(directory)` hook (which may also write files there)."""
    directory.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {
        "system": system.name,
        "stopped_by": outcome["reason"],
        "sim_time_s": sim_time,
        "wall_time_s": wall_time,
        "components": {n: c.lifecycle_state.value for n, c in system.components.items()},
        "events": system.events,
        "contexts": {n: ec.stats.as_dict() for n, ec in system.contexts.items()},
        "connectors": {c.name: c.stats.as_dict() for c in system.connectors},
    }
    for c in system.components.values():
        hook = getattr(c, "report", None)
        if callable(hook):
            try:
                data.update(hook(directory) or {})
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
