"""Owned tasks and the one way to call a callback.

`call(fn, *args)` calls a plain or async callable and awaits the *result* when it is awaitable, so a plain
function that returns a coroutine (any decorator does that) is awaited, never dropped.

`TaskGroup` is what a component owns its background tasks with (the device loop of a sensor, a delayed
re-plug, an async `on_aborting`): `spawn` starts one, a task that dies with an exception is reported to the
group's `on_failure` (the component goes to ERROR with the cause) and its exception is retrieved, so nothing is
left for "Task exception was never retrieved"; `close` cancels every task and waits until each has ended, even
when a task swallows one cancellation (Python 3.11's `wait_for` can), because cancellation is repeated.
"""

from __future__ import annotations

import asyncio
import inspect
import logging
from collections.abc import Callable, Coroutine
from typing import Any

__all__ = ["TaskGroup", "call", "cancel_and_wait"]

log = logging.getLogger("rtcpy.tasks")

CLOSE_LIMIT = 5.0  # [s] for a group's tasks to end once cancelled


async def call(fn: Callable[..., Any], *args: Any) -> Any:
    """Call `fn(*args)`; await the result if it is awaitable (the one way rtcpy calls user code)."""
    result = fn(*args)
    if inspect.isawaitable(result):
        result = await result
    return result


async def cancel_and_wait(task: asyncio.Future[Any], grace: float = 1.0, limit: float | None = None) -> None:
    """Cancel `task` until it is done (repeating the cancel every `grace` seconds), for at most `limit` seconds
    when given (then it returns with the task still running: the caller decides)."""
    loop = asyncio.get_running_loop()
    deadline = None if limit is None else loop.time() + limit
    while not task.done():
        task.cancel()
        timeout = grace if deadline is None else max(0.0, min(grace, deadline - loop.time()))
        await asyncio.wait([task], timeout=timeout)
        if deadline is not None and loop.time() >= deadline:
            return


class TaskGroup:
    """The tasks of one owner; see the module docstring."""

    def __init__(self, owner: str, on_failure: Callable[[str, BaseException], None]) -> None:
        self.owner = owner
        self._on_failure = on_failure
        self._tasks: set[asyncio.Task[Any]] = set()
        self._closing = False

    def __len__(self) -> int:
        return len(self._tasks)

    def spawn(self, coro: Coroutine[Any, Any, Any], name: str = "") -> asyncio.Task[Any]:
        """Start `coro` as a task of this group; its death is reported, its end awaited by `close`."""
        task = asyncio.get_running_loop().create_task(coro, name=f"{self.owner}.{name or 'task'}")
        self._tasks.add(task)
        task.add_done_callback(self._done)
        return task

    def _done(self, task: asyncio.Task[Any]) -> None:
        self._tasks.discard(task)
        if task.cancelled():
            return
        exc = task.exception()  # retrieved here, so never "never retrieved"
        if exc is None:
            return
        name = task.get_name().removeprefix(f"{self.owner}.")
        if self._closing:  # failed while being cancelled: its owner is stopping it anyway
            log.error("%s: task %s failed while stopping: %r", self.owner, name, exc, exc_info=exc)
        else:
            self._on_failure(name, exc)

    async def close(self, limit: float = CLOSE_LIMIT) -> None:
        """Cancel every task of the group and wait until all have ended, at most `limit` seconds in all: a task
        that keeps refusing to end is abandoned, logged, and reported to `on_failure` (its owner enters ERROR),
        so it cannot hold its execution context for ever."""
        current = asyncio.current_task()
        self._closing = True
        loop = asyncio.get_running_loop()
        deadline = loop.time() + limit
        try:
            while self._tasks - {current}:
                for task in list(self._tasks - {current}):
                    left = deadline - loop.time()
                    if left > 0:
                        await cancel_and_wait(task, grace=min(1.0, left), limit=left)
                    self._tasks.discard(task)
                    if not task.done():
                        name = task.get_name().removeprefix(f"{self.owner}.")
                        log.error("%s: task %s ignored its cancel for %.1f s: abandoned", self.owner, name, limit)
                        self._on_failure(name, TimeoutError(f"task {name} did not end within {limit} s of cancel"))
        finally:
            self._closing = False
