"""Publishers: when the data an OutPort writes are sent to a connector's far end (OpenRTM's Publisher*).

    flush     at once, inside `write` (PublisherFlush)
    new       on the next turn of the event loop, by `push_policy` (PublisherNew)
    periodic  at `push_rate`, on the loop's clock, by `push_policy` (PublisherPeriodic)

`push_policy` decides what one push sends of the queued data: `all` (everything, in order), `fifo` (the
oldest), `skip` (every `skip_count + 1`-th) or `new` (the newest; the others are skipped). The queue is the
OutPort side's buffer (`dataport.outport.buffer.length`); when it overflows the oldest is skipped.

A publisher sends with `send(value) -> bool`: True when the far end took it (or accounted for it), False when
it should be retried at the next push (a remote peer that answered BUFFER_FULL, as OpenRTM retries under
new / periodic). No publisher runs a task: `new` uses `call_soon`, `periodic` one `call_at` timer on the grid
`t0 + k / push_rate`, armed only while data wait, so an idle connector costs nothing and virtual time always
advances.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from collections.abc import Callable
from typing import Any

from .profile import ConnectorProfile
from .stats import ConnectorStats

__all__ = ["Publisher", "make_publisher"]

log = logging.getLogger("rtcpy.publisher")

Send = Callable[[Any], bool]


class Publisher:
    """Flush: `write` sends at once. Base of the queued publishers."""

    def __init__(self, profile: ConnectorProfile, stats: ConnectorStats, send: Send) -> None:
        self.profile = profile
        self.stats = stats
        self.send = send
        self.closed = False

    @property
    def pending(self) -> int:
        return 0

    def write(self, value: Any) -> None:
        self.stats.written += 1
        if not self.send(value):
            self.stats.send_failed += 1  # flush does not retry (as OpenRTM)

    def close(self) -> None:
        self.closed = True


class _Queued(Publisher):
    def __init__(self, profile: ConnectorProfile, stats: ConnectorStats, send: Send) -> None:
        super().__init__(profile, stats, send)
        self._queue: deque[Any] = deque()
        self._limit = profile.outport.length
        self._skip_counter = 0
        self._scheduled: asyncio.Handle | None = None
        self._logged = False

    @property
    def pending(self) -> int:
        return len(self._queue)

    def write(self, value: Any) -> None:
        if self.closed:
            return
        self.stats.written += 1
        q = self._queue
        if len(q) >= self._limit:
            q.popleft()
            self.stats.skipped += 1
        q.append(value)
        if self._scheduled is None:
            self._schedule()

    def _schedule(self) -> None:
        raise NotImplementedError

    def _push(self) -> None:
        """Send by push_policy; a send refused by the far end stays queued (retried at the next push)."""
        self._scheduled = None
        if self.closed:
            return
        q = self._queue
        policy = self.profile.push_policy
        try:
            if policy == "new" and q:
                self.stats.skipped += len(q) - 1
                newest = q.pop()
                q.clear()
                if not self.send(newest):
                    q.append(newest)
            elif policy == "fifo" and q:
                if self.send(q[0]):
                    q.popleft()
            elif policy == "all":
                while q and self.send(q[0]):
                    q.popleft()
            elif policy == "skip":
                every = self.profile.skip_count + 1
                while q:
                    if self._skip_counter == 0:
                        if not self.send(q[0]):
                            break
                    else:
                        self.stats.skipped += 1
                    q.popleft()
                    self._skip_counter = (self._skip_counter + 1) % every
        except Exception:  # a transport bug must not take the writer or the loop down: drop, count, log once
            self.stats.send_failed += len(q)
            q.clear()
            if not self._logged:
                self._logged = True
                log.exception("publisher of %s failed; its queue was dropped (counted)", self.profile.interface_type)
            return
        if q and not self.closed and self.profile.push_policy != "new":
            self._schedule()

    def close(self) -> None:
        if self.closed:
            return
        super().close()
        self.stats.closed_lost += len(self._queue)
        self._queue.clear()
        if self._scheduled is not None:
            self._scheduled.cancel()
            self._scheduled = None


class NewPublisher(_Queued):
    def _schedule(self) -> None:
        self._scheduled = asyncio.get_running_loop().call_soon(self._push)


class PeriodicPublisher(_Queued):
    def __init__(self, profile: ConnectorProfile, stats: ConnectorStats, send: Send) -> None:
        super().__init__(profile, stats, send)
        self._period = 1.0 / profile.push_rate
        self._t0: float | None = None

    def _schedule(self) -> None:
        loop = asyncio.get_running_loop()
        now = loop.time()
        if self._t0 is None:
            self._t0 = now
        k = int((now - self._t0) / self._period) + 1  # the next point of the grid, strictly ahead
        self._scheduled = loop.call_at(self._t0 + k * self._period, self._push)


def make_publisher(profile: ConnectorProfile, stats: ConnectorStats, send: Send) -> Publisher:
    kind = {"flush": Publisher, "new": NewPublisher, "periodic": PeriodicPublisher}[profile.subscription_type]
    return kind(profile, stats, send)
