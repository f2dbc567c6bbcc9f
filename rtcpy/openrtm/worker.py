"""The thread of one legacy component, and the bridge between it and the event loop.

OpenRTM-aist-Python runs each component's callbacks on its execution context's thread, and component files
rely on that: they block in `input()`, `time.sleep`, a serial `read()`. rtcpy runs every legacy component's
callbacks on a `Worker` of its own, one job after the other in submission order (a FIFO queue), so a
blocking callback stalls only its own component, never the event loop or the other components' deadlines.

Crossing between the two sides:
- loop → worker: `submit(fn, *args)` returns an asyncio future settled on the loop when the job has run
  (its exception, if any, is the future's); `post` is the same without anyone awaiting (errors logged once).
- worker → loop: `on_loop(fn, *args)` runs `fn` on the loop's thread and waits for its result (ports are
  read there: rtcpy's ports belong to the loop); `to_loop(fn, *args)` queues it without waiting (writes):
  queued requests travel with the next `on_loop` request or with the job's result, in order, so a write is
  on the connector before a later read looks, and a cycle that writes costs no extra wake-up of the loop.
- Every worker → loop request goes through one inbox (a FIFO queue) and a wake-up of the loop that drains it,
  except while the loop's thread pumps the worker (below): the pump reads the inbox itself.
- On the virtual clock a job holds virtual time (`VirtualClockEventLoop.hold`) from its submission until its
  result is back on the loop: a legacy callback takes no virtual time, like a callback on the loop. And a job
  submitted to an idle worker is *pumped*: `submit` keeps the loop's thread, runs the worker's requests from
  the inbox as they come and nothing else, and returns when the job is done, so the job is one step of the
  loop as a native callback is, and a simulated run is the same run whatever the thread scheduling. A job
  that waits for the loop (a service call: `await_on_loop`) ends its pump, and virtual time may pass while
  that call runs (the callee may sleep); a job that waits for something
  else the loop serves (a pseudo-terminal a simulated device answers) would wait forever: after `PUMP_WAIT`
  real seconds with no request, or `PUMP_BUDGET` real seconds in all, the pump gives the loop back and the
  worker is not pumped again (a warning; `pumped` is in the component's status). A job that must not be pumped
  (onInitialize: it may import for a long time, and nothing runs beside it yet) is submitted with `pump=False`.
- A job that never returns (a callback blocked in `input()`, spinning) must not freeze a virtual run for ever:
  after `HOLD_LIMIT` real seconds it is given up (its future fails with `JobAbandoned`, a warning), its hold
  is dropped and virtual time moves on without it, so time-outs fire and the run can end; `abandon()` drops
  every hold at once (a component that gives up waiting for its thread); `wait(job, seconds)` waits in real
  time on either clock.

`current()` is the worker of the calling thread (None on the loop or elsewhere): what `setTimestamp` and the
legacy file's `time.time()` use to find their clock.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import queue
import threading
import time
from collections.abc import Callable
from typing import Any

from .._core.clock import VirtualClockEventLoop

__all__ = ["HOLD_LIMIT", "LOOP_CALL_TIMEOUT", "PUMP_BUDGET", "PUMP_WAIT", "Worker", "current"]

log = logging.getLogger("rtcpy.openrtm")

LOOP_CALL_TIMEOUT = 30.0  # [s] a worker waits this long at most for the loop to run one of its requests
PUMP_WAIT = 1.0  # [s] of real time a pumped job may go without a request before the loop is given back
PUMP_BUDGET = 2.0  # [s] of real time a pumped job may keep the loop's thread in all
HOLD_LIMIT = 10.0  # [s] of real time a job may hold virtual time; then virtual time moves on without it

_Request = tuple[Callable[..., Any], tuple[Any, ...], bool]  # fn, args, whether it ends a pump

_local = threading.local()


def current() -> Worker | None:
    """The Worker whose thread calls this, or None."""
    return getattr(_local, "worker", None)


class JobAbandoned(RuntimeError):
    """A job held virtual time for HOLD_LIMIT real seconds without returning: given up (module docstring)."""


class WorkerExit(RuntimeError):
    """A legacy callback raised SystemExit / KeyboardInterrupt (never let out of its thread)."""


class Worker:
    """One thread running one legacy component's jobs in order (module docstring)."""

    def __init__(self, name: str, loop: asyncio.AbstractEventLoop, owner: Any = None) -> None:
        self.name = name
        self.loop = loop
        self.owner = owner
        self.virtual = isinstance(loop, VirtualClockEventLoop)
        self.pending = 0  # jobs submitted and not settled (loop thread only)
        self._loop_thread = threading.get_ident()
        self._queue: queue.SimpleQueue[tuple[Callable[..., Any], tuple[Any, ...], asyncio.Future[Any]] | None] = (
            queue.SimpleQueue()
        )
        self._logged: set[str] = set()
        self._outbox: list[tuple[Callable[..., Any], tuple[Any, ...]]] = []  # the worker thread's writes
        self._outbox_lock = threading.Lock()  # appended by the worker, taken by any thread's next request
        self._inbox: queue.SimpleQueue[_Request] = queue.SimpleQueue()  # worker → loop, in order
        self.pumped = self.virtual  # whether jobs to an idle worker are pumped (see the module docstring)
        self._pumping = False  # the loop's thread is in `_pump`, reading the inbox: a request needs no wake-up
        self._pump_end = threading.Lock()  # a request's put + flag read, against a pump's flag clear + last look
        self._stopped = False
        # loop thread only: jobs holding virtual time → (real time when they took it, how long they may keep it)
        self._held: dict[asyncio.Future[Any], tuple[float, float]] = {}
        self._job: asyncio.Future[Any] | None = None  # the job running on the worker (set on the worker)
        self._lost_on: asyncio.Future[Any] | None = None  # the job given up while running: the worker is lost
        self._watchdog: threading.Thread | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    # -- loop side -------------------------------------------------------------------------------------------
    def submit(
        self, fn: Callable[..., Any], *args: Any, pump: bool = True, limit: float | None = None
    ) -> asyncio.Future[Any]:
        """Run `fn(*args)` on the worker; the future settles on the loop (call on the loop's thread). `limit`:
        the real seconds the job may hold virtual time (HOLD_LIMIT by default)."""
        fut: asyncio.Future[Any] = self.loop.create_future()
        if self._stopped:
            fut.set_exception(RuntimeError(f"{self.name}: the worker is stopped"))
            return fut
        if self._lost_on is not None:  # its thread is still in a job given up: nothing more would run
            fut.set_exception(JobAbandoned(f"{self.name}: its thread is still in a job that was given up"))
            return fut
        self.pending += 1
        if self.virtual:
            self._hold(fut, HOLD_LIMIT if limit is None else limit)
        self._queue.put((fn, args, fut))
        if pump and self.pumped and self.pending == 1:
            self._pump(fut)
        return fut

    def _pump(self, fut: asyncio.Future[Any]) -> None:
        """Run the worker's requests on this (the loop's) thread, nothing else, until `fut`'s job is done.
        While it pumps, a request put in the inbox wakes nobody else (`_send`): the loop's selector would only
        be woken to find the inbox drained already (a self-pipe write and read, and a loop round per request)."""
        self._pumping = True
        try:
            self._pump_inbox(fut)
        finally:
            with self._pump_end:  # a request sent while the flag was up, and not taken (the pump gave up, or it
                self._pumping = False  # came after the job's result), is in the inbox now: drained next round
                left = not self._inbox.empty()
            if left:
                self.loop.call_soon(self._drain)

    def _pump_inbox(self, fut: asyncio.Future[Any]) -> None:
        """The pump proper: each request as it comes, until the job is done, a request ends the pump, or the
        pump gives up (PUMP_WAIT without a request, PUMP_BUDGET in all: the module docstring)."""
        deadline = time.monotonic() + PUMP_BUDGET
        while not fut.done():
            wait = min(PUMP_WAIT, deadline - time.monotonic())
            try:
                if wait <= 0:
                    raise queue.Empty
                fn, args, ends = self._inbox.get(timeout=wait)
            except queue.Empty:
                self.pumped = False
                log.warning("%s: a job kept the loop waiting (%.1f s without a request or %.1f s in all: it waits "
                            "for something the loop serves, a device, a pipe); its runs on the virtual clock are no "
                            "longer pumped, so they may differ from run to run", self.name, PUMP_WAIT,
                            PUMP_BUDGET)  # fmt: skip
                return
            fn(*args)
            if ends:
                return

    def _hold(self, fut: asyncio.Future[Any], limit: float) -> None:
        if fut in self._held:
            return
        self.loop.hold()  # type: ignore[attr-defined]
        self._held[fut] = (time.monotonic(), limit)
        if self._watchdog is None:
            self._watchdog = threading.Thread(target=self._watch, name=f"{self.name}:holds", daemon=True)
            self._watchdog.start()

    def _unhold(self, fut: asyncio.Future[Any]) -> None:
        if self._held.pop(fut, None) is not None:
            self.loop.release()  # type: ignore[attr-defined]

    def _watch(self) -> None:
        """Once a second, have the loop drop the holds older than HOLD_LIMIT (module docstring)."""
        while not self._stopped:
            time.sleep(1.0)
            if self._held:
                try:
                    self.loop.call_soon_threadsafe(self._expire)
                except RuntimeError:  # the loop is closed
                    return

    def _expire(self) -> None:
        """Give up a job that has held virtual time longer than its limit (module docstring)."""
        now = time.monotonic()
        for since, limit in list(self._held.values()):
            if now - since >= limit:
                self.abandon(f"{self.name}: a job ran {now - since:.0f} s of real time without returning (it "
                             "blocks: input(), a device, a loop); virtual time moves on and its thread is "
                             "abandoned to it")  # fmt: skip
                return

    def abandon(self, problem: str | None = None) -> None:
        """Give up every job of this worker (its owner stops waiting; the thread may still end them): their
        futures fail with JobAbandoned, their holds are dropped, and until the job running now returns the
        worker is lost (a new job fails at once, holding nothing)."""
        problem = problem or f"{self.name}: its jobs were given up (the thread is abandoned to them)"
        if self._held or self.pending:
            log.warning("%s", problem)
        if self.pending:
            self._lost_on = self._job
        for fut in list(self._held):
            self._unhold(fut)
            if not fut.done():
                fut.set_exception(JobAbandoned(problem))

    async def wait(self, job: asyncio.Future[Any], seconds: float) -> bool:
        """Wait for `job` at most `seconds` of real time, on either clock; whether it is done."""
        if job.done():
            return True
        loop = asyncio.get_running_loop()
        expired = loop.create_future()

        def expire() -> None:
            if not expired.done():
                expired.set_result(None)

        timer = threading.Timer(seconds, lambda: loop.call_soon_threadsafe(expire))
        timer.daemon = True
        timer.start()
        try:
            await asyncio.wait([job, expired], return_when=asyncio.FIRST_COMPLETED)
        finally:
            timer.cancel()
        return job.done()

    def _drain(self) -> None:
        """On the loop: the requests that came while nothing pumped, or that a pump left (a pump may have run
        them already)."""
        while True:
            try:
                fn, args, _ = self._inbox.get_nowait()
            except queue.Empty:
                return
            fn(*args)

    def _send(self, fn: Callable[..., Any], *args: Any, ends_pump: bool = False) -> None:
        """From the worker: a request to the loop (RuntimeError when the loop is closed). The put and the flag
        read are one step against a pump's end (`_pump_end`): either the pump is still up and will see the
        request (it reads it, or finds it left at its end), or the flag is down and the loop is woken for it.
        (The GIL alone would order them on CPython 3.11, not a free-threaded build.)"""
        with self._pump_end:
            self._inbox.put((fn, args, ends_pump))
            pumping = self._pumping
        if not pumping:
            self.loop.call_soon_threadsafe(self._drain)

    def post(self, fn: Callable[..., Any], *args: Any, what: str = "") -> None:
        """`submit` with nobody waiting: an exception is logged (once per `what`)."""
        fut = self.submit(fn, *args)
        fut.add_done_callback(lambda f: self._log_failure(f, what or getattr(fn, "__name__", "job")))

    def _log_failure(self, fut: asyncio.Future[Any], what: str) -> None:
        if fut.cancelled() or fut.exception() is None:
            return
        if what not in self._logged:
            self._logged.add(what)
            log.error("%s: %s failed (further failures not logged)", self.name, what, exc_info=fut.exception())

    def _settle(
        self,
        fut: asyncio.Future[Any],
        result: Any,
        exc: BaseException | None,
        outbox: list[tuple[Callable[..., Any], tuple[Any, ...]]],
    ) -> None:
        _run_all(outbox)
        self.pending -= 1
        self._unhold(fut)
        if fut is self._lost_on:  # the thread is back from the job given up
            self._lost_on = None
        if fut.done():  # cancelled, or given up (abandon)
            return
        if exc is not None:
            fut.set_exception(exc)
        else:
            fut.set_result(result)

    @property
    def busy(self) -> bool:
        return self.pending > 0

    def stop(self) -> None:
        """End the thread after the jobs already queued (a job that never returns keeps it: daemon); a job
        submitted later fails at once."""
        self._stopped = True
        self._queue.put(None)

    def join(self, timeout: float) -> bool:
        self._thread.join(timeout)
        return not self._thread.is_alive()

    # -- worker side -----------------------------------------------------------------------------------------
    def _run(self) -> None:
        _local.worker = self
        while True:
            item = self._queue.get()
            if item is None:
                return
            fn, args, fut = item
            self._job = fut
            result: Any = None
            exc: BaseException | None = None
            try:
                result = fn(*args)
            except Exception as e:
                exc = e
            except BaseException as e:  # SystemExit, KeyboardInterrupt: a failure of this component only
                exc = WorkerExit(f"{self.name}: a callback raised {type(e).__name__}: {e}")
            outbox = self._take_outbox()
            self._job = None
            try:
                self._send(self._settle, fut, result, exc, outbox)
            except RuntimeError:  # the loop is closed: nobody waits any more
                return

    def on_loop(self, fn: Callable[..., Any], *args: Any) -> Any:
        """Run `fn(*args)` on the loop's thread and return its result (from the worker; direct on the loop)."""
        if threading.get_ident() == self._loop_thread:
            return fn(*args)
        done: concurrent.futures.Future[Any] = concurrent.futures.Future()
        outbox = self._take_outbox()  # (from any thread: a thread the worker started sees the worker's writes)

        def run() -> None:
            _run_all(outbox)
            try:
                done.set_result(fn(*args))
            except BaseException as e:
                done.set_exception(e)

        self._send(run)
        return done.result(timeout=LOOP_CALL_TIMEOUT)

    def _take_outbox(self) -> list[tuple[Callable[..., Any], tuple[Any, ...]]]:
        """The worker's queued writes, taken (under the lock: BW9 saw another thread's request swap the list
        while the worker appended to it)."""
        with self._outbox_lock:
            outbox, self._outbox = self._outbox, []
        return outbox

    def to_loop(self, fn: Callable[..., Any], *args: Any) -> None:
        """Queue `fn(*args)` on the loop without waiting (in order with every other request)."""
        if threading.get_ident() == self._loop_thread:
            fn(*args)
        elif current() is self:
            with self._outbox_lock:
                self._outbox.append((fn, args))
        else:  # another thread (one the legacy file started): through the inbox too, so its write comes before
            self._send(fn, *args)  # its later read (BW9: outside the inbox, a pump ran the read first)

    def await_on_loop(self, make: Callable[[], Any], timeout: float = LOOP_CALL_TIMEOUT) -> Any:
        """Run the coroutine `make()` on the loop and wait for its result (service calls, from the worker)."""
        if threading.get_ident() == self._loop_thread:
            raise RuntimeError("a blocking service call cannot be made on the event loop's thread")
        done: concurrent.futures.Future[Any] = concurrent.futures.Future()
        outbox = self._take_outbox()  # what the worker queued before goes first
        # The job's hold is given up while the coroutine runs (virtual time may pass: the callee may sleep) and
        # taken back exactly once: when it ends, or when the job stops waiting for it (time-out), whichever is
        # first. `call` is touched on the loop's thread only.
        call: dict[str, Any] = {"task": None, "waiting": True}
        job = self._job if current() is self else None  # the job making this call (on the worker's thread)

        def start() -> None:
            _run_all(outbox)
            try:
                call["task"] = task = asyncio.ensure_future(make(), loop=self.loop)
            except BaseException as e:
                call["waiting"] = False
                done.set_exception(e)
                return
            if job is not None:
                self._unhold(job)
            task.add_done_callback(finish)

        def rehold() -> None:
            if self.virtual and job is not None and not job.done():
                self._hold(job, HOLD_LIMIT)

        def finish(task: asyncio.Future[Any]) -> None:
            if call["waiting"]:
                call["waiting"] = False
                rehold()
                copy_outcome(task, done)

        def abandon() -> None:
            if call["waiting"]:
                call["waiting"] = False
                rehold()
                if call["task"] is not None:
                    call["task"].cancel()

        # the coroutine needs the loop: the pump of the job making this call ends here; a call from another
        # thread ends no pump (BW9: it ended the job's, which then ran as no step of the loop, silently): its
        # coroutine runs once the job's pump ends (a job waiting for it is given up by PUMP_WAIT, said)
        self._send(start, ends_pump=job is not None)
        try:
            return done.result(timeout)
        except concurrent.futures.TimeoutError:
            self._send(abandon)
            raise


def copy_outcome(source: asyncio.Future[Any], dest: asyncio.Future[Any] | concurrent.futures.Future[Any]) -> None:
    """`dest` takes `source`'s outcome (result, exception or cancellation), unless it is settled already."""
    if dest.done():
        return
    if source.cancelled():
        dest.cancel()
    elif source.exception() is not None:
        dest.set_exception(source.exception())  # type: ignore[arg-type]
    else:
        dest.set_result(source.result())


def _run_all(requests: list[tuple[Callable[..., Any], tuple[Any, ...]]]) -> None:
    """Queued worker → loop requests, in order; one that fails is logged and the others still run."""
    for fn, args in requests:
        try:
            fn(*args)
        except Exception:
            log.exception("a request from a legacy component's thread failed: %r", fn)
