"""Listeners (OpenRTM's ConnectorDataListener / ConnectorListener) and observers.

A listener is user code called on a connector event: `callback(connector, value)`. It runs on the event
loop, inside the writer's or the reader's call, so it must be quick; an exception in it is logged (once per
listener) and counted, and never reaches the writer or the reader: a broken listener cannot put the writing
component in ERROR.

An observer (`OutPort.observe`, `InPort.observe`) is not a connector: it sees every datum written to (or
received by) a port exactly once, connected or not, for recorders, `rtcpy print` and live views. The same
isolation applies.
"""

from __future__ import annotations

import enum
import inspect
import logging
from collections.abc import Callable
from typing import Any

__all__ = ["Listener", "Listeners", "Observer"]

log = logging.getLogger("rtcpy.listeners")


class Listener(enum.Enum):
    """Listener kinds, named as OpenRTM's ConnectorDataListenerType / ConnectorListenerType."""

    ON_BUFFER_WRITE = "on_buffer_write"
    ON_BUFFER_FULL = "on_buffer_full"
    ON_BUFFER_OVERWRITE = "on_buffer_overwrite"
    ON_BUFFER_WRITE_TIMEOUT = "on_buffer_write_timeout"
    ON_RECEIVED = "on_received"
    ON_BUFFER_READ = "on_buffer_read"
    ON_BUFFER_EMPTY = "on_buffer_empty"
    ON_BUFFER_READ_TIMEOUT = "on_buffer_read_timeout"
    ON_CONNECT = "on_connect"
    ON_DISCONNECT = "on_disconnect"


def refuse_async(callback: Callable[..., Any], what: str) -> None:
    """Listeners and observers run inside a writer's call and cannot be awaited: refuse an async one at once
    (it would otherwise make a coroutine that nobody runs)."""
    if inspect.iscoroutinefunction(callback) or inspect.iscoroutinefunction(vars(type(callback)).get("__call__")):
        raise TypeError(f"{what} {callback!r} is async; listeners and observers are plain functions (they run "
                        "inside the writer's call): hand the work to a task of your own")  # fmt: skip


def _safe(cb: Callable[..., Any], args: tuple[Any, ...], owner: Any) -> None:
    try:
        result = cb(*args)
        if inspect.isawaitable(result):  # a plain callable that returned a coroutine: not run, and said so
            close = getattr(result, "close", None)
            if close is not None:
                close()
            raise TypeError(f"listener {cb!r} returned an awaitable; it was not run")
    except Exception:
        owner.errors += 1
        key = id(cb)
        if key not in owner._logged:
            owner._logged.add(key)
            log.exception("%s: listener %r failed (counted; further failures of it are not logged)", owner.name, cb)


class Listeners:
    """The listeners of one port, by kind."""

    __slots__ = ("_by_kind", "_logged", "active", "errors", "name")

    def __init__(self, name: str = "") -> None:
        self.name = name
        self._by_kind: dict[Listener, list[Callable[..., Any]]] = {}
        self.active = False  # a plain attribute: the hot path checks it for every datum
        self.errors = 0
        self._logged: set[int] = set()

    def add(self, kind: Listener, callback: Callable[..., Any]) -> None:
        refuse_async(callback, "listener")
        self._by_kind.setdefault(kind, []).append(callback)
        self.active = True

    def remove(self, kind: Listener, callback: Callable[..., Any]) -> None:
        cbs = self._by_kind.get(kind, [])
        if callback in cbs:
            cbs.remove(callback)
        if not cbs:
            self._by_kind.pop(kind, None)
        self.active = bool(self._by_kind)

    def fire(self, kind: Listener, connector: Any, value: Any) -> None:
        for cb in self._by_kind.get(kind, ()):
            _safe(cb, (connector, value), self)


class Observer:
    """A handle on one observer of a port; `close()` stops it."""

    __slots__ = ("_callback", "_logged", "_port", "calls", "errors", "name")

    def __init__(self, port: Any, callback: Callable[[Any], Any]) -> None:
        refuse_async(callback, "observer")
        self._port = port
        self._callback = callback
        self.name = f"observer of {port.full_name}"
        self.calls = 0
        self.errors = 0
        self._logged: set[int] = set()

    def __call__(self, value: Any) -> None:
        self.calls += 1
        _safe(self._callback, (value,), self)

    def close(self) -> None:
        if self._port is not None:
            self._port._observers = tuple(o for o in self._port._observers if o is not self)
            self._port = None

    @property
    def closed(self) -> bool:
        return self._port is None
