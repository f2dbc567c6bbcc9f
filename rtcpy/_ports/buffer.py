"""The buffer of one connector end: OpenRTM's ring buffer with its full and empty policies.

A `Buffer` holds `(arrival, value)` pairs, oldest first; `arrival` is a process-wide counter, so an InPort
with several connectors (fan-in) reads them in the order they arrived. When full, `put` follows
`full_policy`: `overwrite` drops the oldest, `do_nothing` drops the new one, `block` keeps the new one
waiting, in order, for up to `write_timeout`: a datum put while others wait queues behind them, so `block`
never reorders (a waiting datum enters the buffer as soon as a read makes room, before any later one).
Timeouts are timers on the event loop (no task): the write never blocks its caller.

Every datum's fate is counted in the shared `ConnectorStats` (`stats.py`).
"""

from __future__ import annotations

import asyncio
import itertools
from collections import deque
from collections.abc import Callable
from typing import Any

from .listeners import Listener, Listeners
from .profile import BufferPolicy
from .stats import ConnectorStats

__all__ = ["Buffer", "next_arrival"]

next_arrival = itertools.count().__next__  # process-wide arrival order (fan-in reads stay in time order)

Fire = Callable[[Listener, Any], None]


class Buffer:
    __slots__ = (
        "_blocked",
        "_fire",
        "_items",
        "_length",
        "_listeners",
        "_policy",
        "_timer",
        "closed",
        "received",
        "stats",
    )

    def __init__(
        self,
        policy: BufferPolicy,
        stats: ConnectorStats,
        fire: Fire,
        received: Callable[[Any], None],
        listeners: tuple[Listeners, Listeners],
    ) -> None:
        self._listeners = listeners  # checked before building events: the common case has none
        self._policy = policy
        self._length = policy.length
        self.stats = stats
        self._fire = fire
        self.received = received  # tells the reader that a datum arrived
        self._items: deque[tuple[int, Any]] = deque()
        self._blocked: deque[tuple[float, Any]] = deque()  # (deadline, value), full_policy block
        self._timer: asyncio.TimerHandle | None = None
        self.closed = False

    def __len__(self) -> int:
        return len(self._items)

    @property
    def blocked(self) -> int:
        return len(self._blocked)

    # -- writing ------------------------------------------------------------------------------------------
    def put(self, value: Any) -> bool:
        """Store `value` by the full policy; False when it was not stored (dropped, or waiting under block)."""
        if self.closed:
            self.stats.closed_lost += 1
            return False
        items = self._items
        if len(items) >= self._length or self._blocked:
            return self._full(value)
        items.append((next_arrival(), value))
        self.stats.delivered += 1
        if self._listeners[0].active or self._listeners[1].active:
            self._fire(Listener.ON_BUFFER_WRITE, value)
            self._fire(Listener.ON_RECEIVED, value)
        self.received(value)
        return True

    def _full(self, value: Any) -> bool:
        self._fire(Listener.ON_BUFFER_FULL, value)
        policy = self._policy.full_policy
        if policy == "overwrite":
            self._items.popleft()
            self.stats.overwritten += 1
            self._fire(Listener.ON_BUFFER_OVERWRITE, value)
            self._items.append((next_arrival(), value))
            self.stats.delivered += 1
            self._fire(Listener.ON_BUFFER_WRITE, value)
            self._fire(Listener.ON_RECEIVED, value)
            self.received(value)
            return True
        if policy == "do_nothing":
            self.stats.dropped += 1
            return False
        loop = asyncio.get_running_loop()
        self._blocked.append((loop.time() + self._policy.write_timeout, value))
        if self._timer is None:
            self._arm(loop)
        return False

    def _arm(self, loop: asyncio.AbstractEventLoop) -> None:
        self._timer = loop.call_at(self._blocked[0][0], self._expire) if self._blocked else None

    def _expire(self) -> None:
        loop = asyncio.get_running_loop()
        now = loop.time()
        while self._blocked and self._blocked[0][0] <= now:
            _, value = self._blocked.popleft()
            self.stats.timeouts += 1
            self._fire(Listener.ON_BUFFER_WRITE_TIMEOUT, value)
        self._arm(loop)

    def _admit_blocked(self) -> None:
        """Room was made: the oldest waiting data enter, in order."""
        while self._blocked and len(self._items) < self._length:
            _, value = self._blocked.popleft()
            self._items.append((next_arrival(), value))
            self.stats.delivered += 1
            self._fire(Listener.ON_BUFFER_WRITE, value)
            self._fire(Listener.ON_RECEIVED, value)
            self.received(value)
        if self._timer is not None and not self._blocked:
            self._timer.cancel()
            self._timer = None

    # -- reading ------------------------------------------------------------------------------------------
    def peek(self) -> int | None:
        """Arrival number of the oldest datum, or None when empty."""
        items = self._items
        return items[0][0] if items else None

    def newest(self) -> int | None:
        items = self._items
        return items[-1][0] if items else None

    def pop(self) -> Any:
        """Remove and return the oldest datum (after `peek` said there is one)."""
        value = self._items.popleft()[1]
        self.stats.read += 1
        if self._blocked:
            self._admit_blocked()
        return value

    def pop_superseded(self) -> Any:
        """Remove the oldest datum as passed over by a read of a newer one (counted `superseded`)."""
        value = self._items.popleft()[1]
        self.stats.superseded += 1
        if self._blocked:
            self._admit_blocked()
        return value

    # -- end ----------------------------------------------------------------------------------------------
    def close(self) -> None:
        """Stop storing; what is buffered or waiting is counted `closed_lost`."""
        if self.closed:
            return
        self.closed = True
        self.stats.closed_lost += len(self._items) + len(self._blocked)
        self._items.clear()
        self._blocked.clear()
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
