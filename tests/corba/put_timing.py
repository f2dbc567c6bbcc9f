"""The reference hop for the bench: one bare omniORB ``InPortCdr::put`` of a 12-byte TimedLong body between two
processes, timed call by call (``python -m tests.corba.put_timing [-n 2000]``).

The receiver is a child process with one ``OpenRTM::InPortCdr`` servant answering PORT_OK and nothing else; the
sender marshals one ``RTC::TimedLong`` with ``omniORB.cdrMarshal`` (the bytes OpenRTM sends) and puts it `n`
times after a warm-up, on loopback. Printed: median and p99 [ms] of the put alone (and its mean: a few
scheduling stalls of milliseconds on a loaded machine weigh there), and of marshal + put.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time


def serve() -> int:
    from omniORB import CORBA
    from rtctree.rtc import OpenRTM, OpenRTM__POA

    class Sink(OpenRTM__POA.InPortCdr):
        def put(self, data: bytes) -> object:
            return OpenRTM.PORT_OK

    orb = CORBA.ORB_init(["sink", "-ORBendPoint", "giop:tcp:127.0.0.1:"], CORBA.ORB_ID)
    poa = orb.resolve_initial_references("RootPOA")
    ref = poa.id_to_reference(poa.activate_object(Sink()))
    poa._get_the_POAManager().activate()
    print(orb.object_to_string(ref), flush=True)
    sys.stdin.read()  # until the sender closes our stdin
    orb.shutdown(True)
    orb.destroy()
    return 0


def p99(samples: list[float]) -> float:
    ordered = sorted(samples)
    return ordered[min(len(ordered) - 1, round(0.99 * (len(ordered) - 1)))]


def measure(n: int, warmup: int = 200) -> dict[str, float]:
    """Median and p99 [ms] of `n` puts (and of `n` marshal + put) to a receiver in another process."""
    import omniORB
    from omniORB import CORBA
    from rtctree.rtc import RTC, OpenRTM

    child = subprocess.Popen(
        [sys.executable, "-m", "tests.corba.put_timing", "--serve"], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None and child.stdin is not None
        ior = child.stdout.readline().strip()
        orb = CORBA.ORB_init(["sender", "-ORBendPoint", "giop:tcp:127.0.0.1:"], CORBA.ORB_ID)
        sink = orb.string_to_object(ior)._narrow(OpenRTM.InPortCdr)
        tc = omniORB.findTypeCode(RTC.TimedLong._NP_RepositoryId)
        value = RTC.TimedLong(RTC.Time(1, 2), 439)
        body = omniORB.cdrMarshal(tc, value, True)
        assert len(body) == 12
        for _ in range(warmup):
            sink.put(body)
        put, marshal_put = [], []
        clock = time.perf_counter_ns
        for _ in range(n):
            t0 = clock()
            status = sink.put(body)
            put.append((clock() - t0) / 1e6)
            assert status == OpenRTM.PORT_OK
        for _ in range(n):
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
    finally:
        if child.stdin is not None:
            child.stdin.close()
        child.wait(10)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("-n", type=int, default=2000, help="timed puts (1..1000000)")
    parser.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.serve:
        return serve()
    if not 1 <= args.n <= 1_000_000:
        parser.error(f"-n must be within 1..1000000, got {args.n}")
    r = measure(args.n)
    print(f"bare omniORB put of a 12-byte TimedLong body, 2 processes, {r['n']} calls:")
    print(
        f"  put:           median {r['put_median_ms']:.3f} ms, p99 {r['put_p99_ms']:.3f} ms, "
        f"mean {r['put_mean_ms']:.3f} ms"
    )
    print(f"  marshal + put: median {r['marshal_put_median_ms']:.3f} ms, p99 {r['marshal_put_p99_ms']:.3f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
