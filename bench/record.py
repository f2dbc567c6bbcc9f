"""What `--record` costs the avoid system, and where: CPU per simulated second on the virtual clock.

On the virtual clock the loop never sleeps, so the process's CPU over a span of simulated time is the work
that span holds (the same data as a real-time run, without the idle wake-ups). Each variant runs the avoid
system in a child process, in process (no control socket), and measures the process's CPU (every thread,
the recorder's writer included) from 5 s to 35 s of simulated time. Variants:

    base          no recorder
    record        every OutPort recorded (as `rtcpy run --record`)
    record-before every `profile` each second, as before (CONNECTORS_EVERY = 1; it asks `conf` too)
    record-nopoll the same with the runtime-changes poll slowed to once per 1000 s
    subscribe     the service's subscriptions with an offer that drops the datum (the pump alone)

The extra CPU per simulated second is the share of a core `--record` costs a real-time run (40 Hz, the same
data per second). Rounds alternate the variants; the least disturbed (smallest) round of each is kept.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
AVOID = ROOT / "systems" / "avoid.yaml"
SPAN = (5.0, 35.0)  # [s] of simulated time measured

CHILD = r"""
import asyncio, json, sys, tempfile, time
from pathlib import Path
from rtcpy import load_system, run
from rtcpy._system.service import SystemService

async def main(variant):
    system = load_system(Path(sys.argv[1]))
    service = SystemService(system)
    await system.start()
    service.started()
    rec, subs = None, []
    out = Path(tempfile.mkdtemp()) / "b.mcap"
    if variant.startswith("record"):
        from rtcpy.record import recorder
        from rtcpy.record.recorder import Recorder
        if variant == "record-before":
            recorder.CONNECTORS_EVERY = 1
        poll = 1000.0 if variant == "record-nopoll" else 0.1
        rec = Recorder(service, out, None, clock="virtual", poll_interval=poll)
        await rec.start()
    elif variant == "subscribe":
        from rtcpy._ports.ports import OutPort
        for c in system.components.values():
            for p in c.ports.values():
                if isinstance(p, OutPort):
                    subs.append(await service.subscribe({"port": p.full_name}, lambda d: True))
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    await asyncio.sleep(float(sys.argv[3]) - (loop.time() - t0))
    c0 = time.process_time()
    await asyncio.sleep(float(sys.argv[4]) - float(sys.argv[3]))
    cpu = time.process_time() - c0
    if rec is not None:
        await rec.stop()
    for s in subs:
        s.close()
    await service.close()
    await system.stop()
    print(json.dumps({"cpu": cpu, "bytes": out.stat().st_size if out.exists() else 0}))

run(main(sys.argv[2]), clock=sys.argv[5])
"""

VARIANTS = ("base", "record", "record-before", "record-nopoll", "subscribe")


def _one(variant: str, clock: str = "virtual", span: tuple[float, float] = SPAN) -> dict[str, float]:
    r = subprocess.run(
        [sys.executable, "-c", CHILD, str(AVOID), variant, str(span[0]), str(span[1]), clock],
        capture_output=True,
        text=True,
        check=True,
        cwd=ROOT,
    )
    return json.loads(r.stdout.strip().splitlines()[-1])  # type: ignore[no-any-return]


def run(rounds: int = 3) -> dict[str, float]:
    print("record: CPU [% of a core] per simulated second of the avoid system (virtual clock, 5-35 s)")
    best: dict[str, dict[str, float]] = {}
    for _ in range(rounds):
        for v in VARIANTS:
            r = _one(v)
            if v not in best or r["cpu"] < best[v]["cpu"]:
                best[v] = r
    span = SPAN[1] - SPAN[0]
    pct = {v: 100 * best[v]["cpu"] / span for v in VARIANTS}
    base = pct["base"]
    for v in VARIANTS:
        extra = pct[v] - base
        print(f"  {v:<16} {pct[v]:6.2f} %   extra {extra:+6.2f} %   ratio to base {pct[v] / base:5.3f}")
    mb_min = best["record"]["bytes"] / 1e6 / (SPAN[1]) * 60  # the file holds 0-35 s
    print(f"  file: {mb_min:.2f} MB per minute")
    before, after = pct["record-before"] - base, pct["record"] - base
    print(f"  extra CPU after / before: {after / before:.2f}" if before > 0 else "  (before: no extra measured)")
    real = _real_clock(rounds=2)
    return {"record_extra_pct": after, "record_extra_real_pct": real}


REAL_SPAN = (6.0, 26.0)  # [s] of a real-time run measured
REAL_VARIANTS = ("base", "record", "record-before")


def _real_clock(rounds: int) -> float:
    """The same on the real clock (40 Hz, wake-ups included): slower (20 s a variant), noisier."""
    span = REAL_SPAN[1] - REAL_SPAN[0]
    print(f"record on the real clock: CPU [% of a core], {REAL_SPAN[0]:g}-{REAL_SPAN[1]:g} s, best of {rounds}")
    best: dict[str, float] = {}
    for _ in range(rounds):
        for v in REAL_VARIANTS:
            cpu = _one(v, "real", REAL_SPAN)["cpu"]
            best[v] = min(best.get(v, cpu), cpu)
    pct = {v: 100 * best[v] / span for v in REAL_VARIANTS}
    for v in REAL_VARIANTS:
        extra, ratio = pct[v] - pct["base"], pct[v] / pct["base"]
        print(f"  {v:<16} {pct[v]:6.2f} %   extra {extra:+6.2f} %   ratio to base {ratio:5.3f}")
    before, after = pct["record-before"] - pct["base"], pct["record"] - pct["base"]
    if before > 0:
        print(f"  extra CPU after / before: {after / before:.2f}")
    return after


if __name__ == "__main__":
    run()
