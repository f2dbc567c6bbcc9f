"""System files with one context and one instance, for the tests of a context's keys (system file and rtc.conf)."""

from __future__ import annotations

import asyncio
import inspect
from pathlib import Path
from typing import Any

from rtcpy import PeriodicExecutionContext


def system_file(tmp_path: Path, contexts: str, rtc_conf: str | None = None, name: str = "ctx") -> Path:
    """`contexts` (the YAML of the `contexts:` section, its header included) beside an rtc.conf of `rtc_conf`'s
    text where given, and one ConstantSource A0 in context `main`."""
    if rtc_conf is not None:
        (tmp_path / "rtc.conf").write_text(rtc_conf, encoding="utf-8")
    f = tmp_path / "s.yaml"
    f.write_text(
        f"name: {name}\n" + ("rtc_conf: rtc.conf\n" if rtc_conf is not None else "") + contexts
        + "components:\n  A0: {type: ConstantSource, context: main}\n",
        encoding="utf-8",
    )  # fmt: skip
    return f


def periodic(system: Any, name: str = "main") -> PeriodicExecutionContext:
    """The system's context `name`, which must be periodic."""
    ec = system.contexts[name]
    assert isinstance(ec, PeriodicExecutionContext)
    return ec


async def run_until(ec: Any, component: Any, done: Any, during: Any = None, then: Any = None) -> Any:
    """Run `ec` with `component` until `done()` (counted, not timed); then `during()` once (awaited if it gives
    an awaitable) and on until `then()`; stopped, and `component` returned."""
    ec.add_component(component)
    await component._initialize()
    await ec.activate_component(component)
    await ec.start()
    while not done():
        await asyncio.sleep(0.001)
    if during is not None:
        if inspect.isawaitable(got := during()):
            await got
        while then is not None and not then():
            await asyncio.sleep(0.001)
    await ec.stop()
    return component
