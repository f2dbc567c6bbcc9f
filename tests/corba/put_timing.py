"""The reference hops for the bench: bare omniORB ``InPortCdr::put`` calls between two processes, no rtcpy
(``python -m tests.corba.put_timing [-n 2000] [--rate HZ]``).

The receiver is a child process with one ``OpenRTM::InPortCdr`` servant answering PORT_OK and nothing else; the
sender marshals one ``RTC::TimedLong`` with ``omniORB.cdrMarshal`` (the bytes OpenRTM sends) and puts it `n`
times after a warm-up, on loopback. Printed: median and p99 [ms] of the put alone (and its mean: a few
scheduling stalls of milliseconds on a loaded machine weigh there), and of marshal + put.

- `measure(n)`: back to back (the receiver's ORB thread never sleeps between calls: the fastest a put gets);
- `measure(n, rate=400)`: paced as the bench's rtcpy hop is (each side sleeps between calls and is woken by
  the kernel, as rtcpy's threads are);
- `cpu(body, rate, n)`: the CPU [% of a core] of each process for `n` puts of `body` at `rate` Hz: what CORBA
  in Python costs per side before any rtcpy runs;
- `handoff(n)` (``--handoff``): the loop → far put segment alone, one way, by the way an asyncio loop hands
  the body on (rtcpy's sender thread, the same letting go of the GIL, omniORB AMI ``sendc_put``, a
  synchronous put), with the loop's cost per write;
- `ami_stall(n)` (``--ami-stall``): ``sendc_put`` calls to a stopped peer: the caller's cost, the threads
  omniORB holds for them, how they end. The AMI stubs are omniidl's (``-Wbami``) of OpenRTM's DataPort.idl,
  generated into a temporary directory (`ami_stubs`).

Each takes `watch_us`: omniORB's connectionWatchPeriod [µs] in both processes (None: omniORB's default, as an
OpenRTM-aist process has it; rtcpy runs with `rtcpy.corba.orb.CONNECTION_WATCH_US`).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import queue
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

ONEWAY_KEPT = 1_000_000  # one-way samples the recording sink keeps, at most
HANDOFF_WARMUP = 100  # puts of each hand-off mode not counted
CALL_TIMEOUT_MS = 2000  # [ms] omniORB's bound on each put of the sender (the CORBA front end's, CALL_TIMEOUT_MS)


def serve(record: bool = False) -> int:
    """The receiver process. `record`: each put's body starts with a CLOCK_MONOTONIC stamp (sec, nsec,
    little-endian), and "oneway" prints the median and p99 [µs] of arrival − stamp since the last one."""
    from omniORB import CORBA
    from rtctree.rtc import OpenRTM, OpenRTM__POA

    oneway: list[float] = []  # [µs] arrival − the body's stamp (`handoff`), at most ONEWAY_KEPT

    class Sink(OpenRTM__POA.InPortCdr):
        def put(self, data: bytes) -> object:
            if record:
                sec, nsec = struct.unpack_from("<II", data)
                if len(oneway) < ONEWAY_KEPT:
                    oneway.append((time.monotonic_ns() - sec * 1_000_000_000 - nsec) / 1e3)
            return OpenRTM.PORT_OK

    orb = CORBA.ORB_init(["sink", "-ORBendPoint", "giop:tcp:127.0.0.1:"], CORBA.ORB_ID)
    poa = orb.resolve_initial_references("RootPOA")
    ref = poa.id_to_reference(poa.activate_object(Sink()))
    poa._get_the_POAManager().activate()
    print(orb.object_to_string(ref), flush=True)
    for line in sys.stdin:  # "cpu" starts a CPU window, "report" prints it; until the sender closes our stdin
        if line.strip() == "cpu":
            c0, w0 = time.process_time(), time.monotonic()
        elif line.strip() == "report":
            print(100 * (time.process_time() - c0) / (time.monotonic() - w0), flush=True)
        elif line.strip() == "oneway":
            xs, oneway[:] = oneway[HANDOFF_WARMUP:], []
            print(json.dumps([statistics.median(xs), p99(xs), len(xs)] if xs else [0.0, 0.0, 0]), flush=True)
    orb.shutdown(True)
    orb.destroy()
    return 0


def p99(samples: list[float]) -> float:
    ordered = sorted(samples)
    return ordered[min(len(ordered) - 1, round(0.99 * (len(ordered) - 1)))]


class _Pacer:
    """Sleeps to the next tick of `rate` [Hz] (no sleep when `rate` is None: back to back)."""

    def __init__(self, rate: float | None) -> None:
        self.period = 1.0 / rate if rate else 0.0
        self.next = time.monotonic()

    def wait(self) -> None:
        if self.period:
            self.next += self.period
            time.sleep(max(0.0, self.next - time.monotonic()))


@contextlib.contextmanager
def _sink(watch_us: int | None = None, record: bool = False) -> Iterator[tuple[Any, subprocess.Popen[str]]]:
    """The receiver process and the narrowed InPortCdr of its servant. `watch_us`: omniORB's
    connectionWatchPeriod [µs] in both processes (None: omniORB's default, 50,000; rtcpy's is
    `rtcpy.corba.orb.CONNECTION_WATCH_US`)."""
    env = dict(os.environ)
    if watch_us is not None:
        env["ORBconnectionWatchPeriod"] = str(watch_us)  # omniORB reads its options from ORB* variables too
    from omniORB import CORBA
    from rtctree.rtc import OpenRTM

    child = subprocess.Popen(
        [sys.executable, "-m", "tests.corba.put_timing", "--serve-oneway" if record else "--serve"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        cwd=Path(__file__).resolve().parents[2],
        env=env,
    )
    try:
        assert child.stdout is not None and child.stdin is not None
        ior = child.stdout.readline().strip()
        # every put bounded, as rtcpy's sender thread is: a receiver that hangs ends the measurement (TIMEOUT)
        args = ["-ORBendPoint", "giop:tcp:127.0.0.1:", "-ORBclientCallTimeOutPeriod", str(CALL_TIMEOUT_MS)]
        if watch_us is not None:
            args += ["-ORBconnectionWatchPeriod", str(watch_us)]
        orb = CORBA.ORB_init(["sender", *args], CORBA.ORB_ID)
        yield orb.string_to_object(ior)._narrow(OpenRTM.InPortCdr), child
    finally:
        if child.stdin is not None:
            child.stdin.close()
        child.wait(10)


def measure(n: int, warmup: int = 200, rate: float | None = None, watch_us: int | None = None) -> dict[str, float]:
    """Median and p99 [ms] of `n` puts (and of `n` marshal + put) to a receiver in another process, back to
    back or at `rate` [Hz]."""
    import omniORB
    from rtctree.rtc import RTC, OpenRTM

    with _sink(watch_us) as (sink, _):
        tc = omniORB.findTypeCode(RTC.TimedLong._NP_RepositoryId)
        value = RTC.TimedLong(RTC.Time(1, 2), 439)
        body = omniORB.cdrMarshal(tc, value, True)
        assert len(body) == 12
        for _ in range(warmup):
            sink.put(body)
        put, marshal_put = [], []
        clock = time.perf_counter_ns
        pace = _Pacer(rate)
        for _ in range(n):
            pace.wait()
            t0 = clock()
            status = sink.put(body)
            put.append((clock() - t0) / 1e6)
            assert status == OpenRTM.PORT_OK
        for _ in range(n):
            pace.wait()
            t0 = clock()
            sink.put(omniORB.cdrMarshal(tc, value, True))
            marshal_put.append((clock() - t0) / 1e6)
        return {
            "n": n,
            "put_median_ms": statistics.median(put),
            "put_p99_ms": p99(put),
            "put_mean_ms": statistics.fmean(put),
            "marshal_put_median_ms": statistics.median(marshal_put),
            "marshal_put_p99_ms": p99(marshal_put),
        }


def cpu(body: bytes, rate: float, n: int, warmup: int = 40, watch_us: int | None = None) -> dict[str, float]:
    """CPU [% of one core] of the sender and of the receiver process over `n` puts of `body` at `rate` [Hz]."""
    with _sink(watch_us) as (sink, child):
        assert child.stdin is not None and child.stdout is not None
        pace = _Pacer(rate)
        for _ in range(warmup):
            pace.wait()
            sink.put(body)
        child.stdin.write("cpu\n")
        child.stdin.flush()
        c0, w0 = time.process_time(), time.monotonic()
        for _ in range(n):
            pace.wait()
            sink.put(body)
        sender = 100 * (time.process_time() - c0) / (time.monotonic() - w0)
        child.stdin.write("report\n")
        child.stdin.flush()
        return {"sender_percent": sender, "receiver_percent": float(child.stdout.readline())}


# -- the loop -> far put hand-offs (issue 10: what the loop's one hand-off costs, and what AMI would) ------------
HANDOFFS = (
    "sender thread",  # rtcpy's: the loop queues the body (SimpleQueue), a thread makes the synchronous put
    "sender thread + sched_yield",  # the loop lets go of the GIL right after the hand-off (os.sched_yield)
    "sender thread + sleep(0)",  # the same with time.sleep(0)
    "AMI sendc_put from the loop",  # omniORB's asynchronous method invocation, called on the loop
    "synchronous put on the loop",  # the floor: no hand-off, the loop waits for the reply (refused by design)
)


def ami_stubs(out_dir: Path) -> Any:
    """omniidl's AMI stubs of OpenRTM's ``DataPort.idl`` (``-Wbami``: ``sendc_put``, ``AMI_InPortCdrHandler``)
    generated into `out_dir`, imported as the top-level modules ``OpenRTM``, ``OpenRTM__POA`` (the stub files
    in the package ``put_timing_ami``; every other OpenRTM file is rtctree's). They register OpenRTM's
    repository ids again: only for a measuring process, never rtcpy's. The (OpenRTM, OpenRTM__POA) modules."""
    import importlib

    from rtcpy.corba._omniorb import openrtm_idl_dir
    from rtcpy.corba.idl import OPENRTM_STUB_FILES, run_omniidl

    externs = [f"-Wbextern={stem}:rtctree.rtc" for stem in OPENRTM_STUB_FILES if stem != "DataPort"]
    idl = openrtm_idl_dir() / "DataPort.idl"
    run_omniidl(["-bpython", "-Wbami", f"-C{out_dir}", "-Wbstubs=put_timing_ami", *externs, str(idl)], out_dir)
    sys.path.insert(0, str(out_dir))
    try:
        return importlib.import_module("OpenRTM"), importlib.import_module("OpenRTM__POA")
    finally:
        sys.path.remove(str(out_dir))


def handoff(n: int, rate: float = 400.0, watch_us: int | None = None) -> dict[str, dict[str, float]]:
    """Per mode of `HANDOFFS`: `n` writes at `rate` [Hz] from an asyncio loop, each a 12-byte TimedLong body
    stamped with CLOCK_MONOTONIC, to a sink in another process that records arrival − stamp. The one way
    (median, p99 [µs], as `bench/corba.py`'s "the far put has it") and the loop's cost per write (median,
    max [µs]: what the write keeps the loop from other work), plus the calling process's CPU [% of a core]."""
    from omniORB import CORBA

    with tempfile.TemporaryDirectory(prefix="put-timing-ami-") as tmp, _sink(watch_us, record=True) as (plain, child):
        ami, ami_poa = ami_stubs(Path(tmp))
        assert child.stdin is not None and child.stdout is not None
        orb = CORBA.ORB_init(["sender"], CORBA.ORB_ID)  # the ORB `_sink` made
        poa = orb.resolve_initial_references("RootPOA")
        poa._get_the_POAManager().activate()
        sink = orb.string_to_object(orb.object_to_string(plain))._narrow(ami.InPortCdr)  # with sendc_put
        replies = {"ok": 0, "faults": 0}

        class Handler(ami_poa.AMI_InPortCdrHandler):  # type: ignore[misc, name-defined]
            def put(self, ami_return_val: Any) -> None:
                replies["ok"] += 1

            def put_excep(self, excep_holder: Any) -> None:
                replies["faults"] += 1

        handler = Handler()._this()
        bodies: queue.SimpleQueue[bytes | None] = queue.SimpleQueue()

        def sender() -> None:
            while (body := bodies.get()) is not None:
                sink.put(body)

        thread = threading.Thread(target=sender, name="sender", daemon=True)
        thread.start()
        out = {}
        try:
            for mode in HANDOFFS:
                send = _handoff_send(mode, sink, handler, bodies)
                cost, cpu = asyncio.run(_paced_writes(send, n + HANDOFF_WARMUP, rate))
                time.sleep(0.2)  # the last replies come in
                child.stdin.write("oneway\n")
                child.stdin.flush()
                median, tail, k = json.loads(child.stdout.readline())
                cost.sort()
                out[mode] = {"oneway_median_us": median, "oneway_p99_us": tail, "n": k,
                             "loop_cost_median_us": cost[len(cost) // 2], "loop_cost_max_us": cost[-1],
                             "cpu_percent": cpu}  # fmt: skip
        finally:
            bodies.put(None)
            thread.join(5)
        out["AMI sendc_put from the loop"]["replies"] = replies["ok"]
        out["AMI sendc_put from the loop"]["faults"] = replies["faults"]
        return out


def ami_stall(n: int = 400, rate: float = 400.0, timeout_ms: int = CALL_TIMEOUT_MS) -> dict[str, Any]:
    """AMI to a peer that stalls: `n` ``sendc_put`` calls at `rate` [Hz] from this thread to a sink stopped
    with SIGSTOP (it neither reads nor replies; each call bounded by `timeout_ms`). The caller's cost per
    call (max, median [µs]), this process's threads while the calls are outstanding, the replies and faults
    by name after the sink was stopped beyond the call time-out, and once it runs again and every call has
    ended (a process ending with AMI calls outstanding can be aborted by omniORB)."""
    from omniORB import CORBA

    with tempfile.TemporaryDirectory(prefix="put-timing-ami-") as tmp, _sink() as (plain, child):
        ami, ami_poa = ami_stubs(Path(tmp))
        orb = CORBA.ORB_init(["sender"], CORBA.ORB_ID)
        poa = orb.resolve_initial_references("RootPOA")
        poa._get_the_POAManager().activate()
        sink = orb.string_to_object(orb.object_to_string(plain))._narrow(ami.InPortCdr)
        import omniORB

        omniORB.setClientCallTimeout(sink, timeout_ms)
        ended: dict[str, int] = {}
        lock = threading.Lock()

        class Handler(ami_poa.AMI_InPortCdrHandler):  # type: ignore[misc, name-defined]
            def put(self, ami_return_val: Any) -> None:
                with lock:
                    ended["PORT_OK"] = ended.get("PORT_OK", 0) + 1

            def put_excep(self, excep_holder: Any) -> None:
                try:
                    excep_holder.raise_exception()
                except Exception as e:  # the fault as the caller would see it
                    with lock:
                        ended[type(e).__name__] = ended.get(type(e).__name__, 0) + 1

        handler = Handler()._this()
        body = struct.pack("<IIi", 0, 0, 0)
        costs = []
        timed_out: dict[str, int] = {}
        os.kill(child.pid, signal.SIGSTOP)
        try:
            pace = _Pacer(rate)
            for _ in range(n):
                pace.wait()
                t0 = time.perf_counter_ns()
                sink.sendc_put(handler, body)
                costs.append((time.perf_counter_ns() - t0) / 1e3)
            threads = len(os.listdir(f"/proc/{os.getpid()}/task"))
            time.sleep(timeout_ms / 1000 + 0.5)  # stopped beyond the call time-out: the first calls end in it
            timed_out = dict(ended)
        finally:
            os.kill(child.pid, signal.SIGCONT)
        deadline = time.monotonic() + 10 + n * timeout_ms / 1000
        while sum(ended.values()) < n and time.monotonic() < deadline:
            time.sleep(0.05)
        costs.sort()
        return {"caller_max_us": costs[-1], "caller_median_us": costs[len(costs) // 2],
                "threads_while_stalled": threads, "ended_while_stalled": timed_out, "ended": dict(ended)}  # fmt: skip


def _handoff_send(mode: str, sink: Any, handler: Any, bodies: queue.SimpleQueue[bytes | None]) -> Any:
    """The write of one body in `mode` (`HANDOFFS`)."""
    let_go = {"sender thread + sched_yield": os.sched_yield, "sender thread + sleep(0)": lambda: time.sleep(0)}

    def queued(body: bytes) -> None:
        bodies.put_nowait(body)
        if mode in let_go:
            let_go[mode]()

    if mode.startswith("sender thread"):
        return queued
    if mode == "AMI sendc_put from the loop":
        return lambda body: sink.sendc_put(handler, body)
    return sink.put


async def _paced_writes(send: Any, n: int, rate: float) -> tuple[list[float], float]:
    """`n` stamped bodies handed to `send` on this loop at `rate` [Hz]: the loop's cost of each [µs], and the
    process's CPU over the run [% of a core]."""
    cost: list[float] = []
    c0, w0 = time.process_time(), time.monotonic()
    for i in range(n):
        await asyncio.sleep(1.0 / rate)
        t0 = time.perf_counter_ns()
        ns = time.monotonic_ns()
        send(struct.pack("<IIi", ns // 1_000_000_000, ns % 1_000_000_000, i))
        cost.append((time.perf_counter_ns() - t0) / 1e3)
    return cost, 100 * (time.process_time() - c0) / (time.monotonic() - w0)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("-n", type=int, default=2000, help="timed puts (1..1000000)")
    parser.add_argument("--rate", type=float, default=None, help="puts per second (default: back to back)")
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--serve-oneway", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--handoff", action="store_true", help="the loop -> far put hand-offs (`handoff`)")
    parser.add_argument("--ami-stall", action="store_true", help="AMI calls to a stopped peer (`ami_stall`)")
    args = parser.parse_args()
    if args.serve or args.serve_oneway:
        return serve(record=args.serve_oneway)
    if args.ami_stall:
        print(ami_stall(args.n))
        return 0
    if args.handoff:
        for mode, r in handoff(args.n).items():
            print(f"{mode:<24} {r}")
        return 0
    if not 1 <= args.n <= 1_000_000:
        parser.error(f"-n must be within 1..1000000, got {args.n}")
    if args.rate is not None and not 0.1 <= args.rate <= 100_000:
        parser.error(f"--rate must be within 0.1..100000 Hz, got {args.rate}")
    r = measure(args.n, rate=args.rate)
    print(f"bare omniORB put of a 12-byte TimedLong body, 2 processes, {r['n']} calls:")
    print(
        f"  put:           median {r['put_median_ms']:.3f} ms, p99 {r['put_p99_ms']:.3f} ms, "
        f"mean {r['put_mean_ms']:.3f} ms"
    )
    print(f"  marshal + put: median {r['marshal_put_median_ms']:.3f} ms, p99 {r['marshal_put_p99_ms']:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
