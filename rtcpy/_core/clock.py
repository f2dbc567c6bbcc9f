"""Clocks: the real one, and a virtual one that jumps to the next deadline when every task waits.

The virtual clock follows trio's `MockClock` with `autojump_threshold` (trio/_core/_mock_clock.py): when the
event loop has nothing ready to run and would block until a timer, it does not sleep; it moves its time to
that timer at once. Code that sleeps (execution contexts, timeouts, publishers) therefore runs as fast as
the CPU allows and in a deterministic order, while still seeing consistent time. Real I/O still works: the
selector is polled for `autojump_threshold` real seconds (0 by default) before each jump.

The jump is exact: time becomes the earliest timer's own deadline (`loop._scheduled[0].when()`), not
`now + timeout` (a sum that rounds), and a callback runs only once time has reached its own deadline. asyncio
runs every timer due before `time() + _clock_resolution`, a resolution of 1 ns meant for a real clock: here it
is kept at one unit in the last place of the current time (`math.ulp(now)`), so `now + resolution` is the
next float above `now` and "due" means `when <= now`. A task that sleeps to `t0 + k·period` therefore reads
exactly `t0 + k·period`, as a context's cycle and a recording's time stamps expect; two timers 0.04 ns apart
run at their own times, in order. Time never goes backward (a deadline already behind is not jumped to).

Work done outside the loop (OpenRTM-aist-Python component files run their callbacks on worker threads,
`rtcpy.openrtm`) takes no virtual time either: while `hold()` is in force, the loop waits for real events (the
worker's wake-up) instead of jumping, so virtual time stands still until every `hold()` is `release()`d.

Timestamps (`timestamp()`) follow the same clock: wall-clock seconds on the real clock, as OpenRTM's
`coil::gettimeofday`, and virtual seconds on the virtual one, so staleness checks compare like with like.
"""

from __future__ import annotations

import asyncio
import logging
import math
import selectors
import time
from collections.abc import Coroutine
from typing import Any, TypeVar

T = TypeVar("T")

_POLL_EVERY = 16  # rounds with callbacks ready between two real polls of the selector (`_AutojumpSelector`)
_HOLD_POLL = 0.05  # [s] of real time between two looks while held (a worker's wake-up ends the wait at once)

__all__ = ["VirtualClockEventLoop", "run", "timestamp"]


class _AutojumpSelector(selectors.BaseSelector):
    """Wraps a real selector; a select that would wait for a timer advances the virtual clock instead."""

    def __init__(self, loop: VirtualClockEventLoop) -> None:
        self._inner = selectors.DefaultSelector()
        self._loop = loop
        self._ready_rounds = 0  # rounds with callbacks ready since the last real poll (`select`)

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._inner.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._inner.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._inner.modify(fileobj, events, data)

    def get_map(self) -> Any:
        return self._inner.get_map()

    def close(self) -> None:
        self._inner.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        # timeout 0: callbacks are ready, the loop only polls. Virtual time moves only at a jump, and every jump
        # polls first (below): skipping the poll of a round with callbacks ready delays no I/O by any virtual
        # time, only by a few rounds at the same instant. Every _POLL_EVERY-th such round still polls, so a loop
        # that is always ready (a task yielding with sleep(0) for ever) still serves its sockets.
        if timeout is not None and timeout <= 0 and self._ready_rounds < _POLL_EVERY:
            self._ready_rounds += 1
            return []
        self._ready_rounds = 0
        if timeout is None or timeout <= 0:
            return self._inner.select(timeout)
        if self._loop._holds:  # work outside the loop is running: wait for it, time stands still
            return self._inner.select(min(timeout, _HOLD_POLL))
        threshold = self._loop.autojump_threshold
        events = self._inner.select(min(timeout, threshold) if threshold > 0 else 0)
        if not events:
            self._loop._jump_to_next_timer(timeout)
        return events


class VirtualClockEventLoop(asyncio.SelectorEventLoop):
    """An asyncio loop whose `time()` is virtual and autojumps (see the module docstring)."""

    def __init__(self, start: float = 0.0, autojump_threshold: float = 0.0) -> None:
        self._virtual_now = start
        self.autojump_threshold = autojump_threshold
        self._holds = 0
        super().__init__(selector=_AutojumpSelector(self))
        self._set_now(start)

    def time(self) -> float:
        return self._virtual_now

    def hold(self) -> None:
        """Keep virtual time still (work off the loop is running); call from the loop's thread."""
        self._holds += 1

    def release(self) -> None:
        """End one `hold()`; virtual time moves again when none is left (a release without a hold is a bug of
        the caller: logged, and ignored)."""
        if self._holds <= 0:
            logging.getLogger("rtcpy").error("VirtualClockEventLoop.release() without a hold", stack_info=True)
            return
        self._holds -= 1

    def advance(self, seconds: float) -> None:
        """Move virtual time forward (never backward)."""
        if seconds > 0:
            self._set_now(self._virtual_now + seconds)

    def _jump_to_next_timer(self, timeout: float) -> None:
        """Jump to the earliest scheduled timer's deadline exactly (`now + timeout` when none is known).

        `_run_once` has just dropped the cancelled timers at the head of `_scheduled` and computed `timeout`
        from the head, so the head is the timer that the wait was for."""
        scheduled = self._scheduled  # type: ignore[attr-defined]
        target = scheduled[0].when() if scheduled else self._virtual_now + timeout
        self._set_now(max(self._virtual_now, target))

    def _set_now(self, now: float) -> None:
        """Set the time, and asyncio's "due" margin to one ulp of it (see the module docstring)."""
        self._virtual_now = now
        self._clock_resolution = math.ulp(now)


def is_virtual(loop: asyncio.AbstractEventLoop | None = None) -> bool:
    if loop is None:
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:
            return False
    return isinstance(loop, VirtualClockEventLoop)


def timestamp() -> float:
    """Seconds for data time stamps: `time.time()` on the real clock, virtual seconds on the virtual clock."""
    try:
        loop = asyncio.get_running_loop()
    except RuntimeError:
        return time.time()
    return loop.time() if isinstance(loop, VirtualClockEventLoop) else time.time()


def run(main: Coroutine[Any, Any, T], *, clock: str = "real") -> T:
    """Run `main` to completion on the real clock or on a fresh virtual clock ("virtual")."""
    if clock == "real":
        return asyncio.run(main)
    if clock != "virtual":
        raise ValueError(f"clock must be 'real' or 'virtual', not {clock!r}")
    with asyncio.Runner(loop_factory=VirtualClockEventLoop) as runner:
        return runner.run(main)
