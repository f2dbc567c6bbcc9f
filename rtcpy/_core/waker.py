"""Sub-millisecond wake-ups for periodic contexts on the real clock.

asyncio's selector takes its timeout in milliseconds (epoll), and rounds it, so a bare `asyncio.sleep` to a
deadline wakes ~1 ms late on average. A `Waker` sleeps instead in a thread of its own on a condition variable
with the absolute monotonic deadline (`pthread_cond_timedwait` / `sem_clockwait`: the kernel's high-resolution
timers), then wakes the event loop through its self-pipe (`call_soon_threadsafe`). The loop thread itself
blocks in epoll as before, so this costs one thread wake-up per cycle and no spinning.

`loop.time()` of asyncio's default loops is `time.monotonic()`; the virtual clock has its own time and does not
use a Waker (it jumps to deadlines exactly).
"""

from __future__ import annotations

import asyncio
import threading
import time

__all__ = ["Waker"]


class Waker:
    """One thread that wakes one loop at absolute `time.monotonic()` deadlines (one pending at a time)."""

    def __init__(self, loop: asyncio.AbstractEventLoop, name: str = "waker") -> None:
        self._loop = loop
        self._cond = threading.Condition()
        self._deadline: float | None = None
        self._future: asyncio.Future[None] | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    async def sleep_until(self, deadline: float) -> None:
        """Return at `deadline` (monotonic seconds), or at once if it has passed (after yielding once)."""
        if deadline <= time.monotonic():
            await asyncio.sleep(0)
            return
        fut = self._loop.create_future()
        with self._cond:
            self._deadline, self._future = deadline, fut
            self._cond.notify()
        try:
            await fut
        finally:
            with self._cond:
                if self._future is fut:  # cancelled: withdraw it
                    self._deadline = self._future = None
                    self._cond.notify()

    def _run(self) -> None:
        cond = self._cond
        while True:
            with cond:
                while not self._closed and (self._deadline is None or self._deadline > time.monotonic()):
                    timeout = None if self._deadline is None else self._deadline - time.monotonic()
                    cond.wait(timeout)
                if self._closed:
                    return
                fut, self._deadline, self._future = self._future, None, None
            if fut is not None:
                try:
                    self._loop.call_soon_threadsafe(_wake, fut)
                except RuntimeError:  # the loop closed
                    return

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify()
        self._thread.join(timeout=1.0)


def _wake(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
