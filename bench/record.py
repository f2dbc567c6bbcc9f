"""What `--record` costs the avoid system, and where: CPU per simulated second on the virtual clock.

On the virtual clock the loop never sleeps, so the process's CPU over a span of simulated time is the work
that span holds (the same data as a real-time run, without the idle wake-ups). Each variant runs the avoid
system in a child process, in process (no control socket), and measures the process's CPU (every thread,
the recorder's feeder thread included, and its writer process's, read from /proc) from 5 s to 35 s of
simulated time. Variants:

    base          no recorder
    record        every OutPort recorded (as `rtcpy run --record`)
    record-before every `profile` each second, as before (CONNECTORS_EVERY = 1; it asks `conf` too)
    record-nopoll the same with the runtime-changes poll slowed to once per 1000 s
    subscribe     the service's subscriptions with an offer that drops the datum (the pump alone)

The extra CPU per simulated second is the share of a core `--record` costs a real-time run (40 Hz, the same
data per second). Rounds alternate the variants; the least disturbed (smallest) round of each is kept.

`python -m bench.record big`: a generated system (`generated_system`: N pipelines ConstantSource → Scaler →
Recorder, 3 instances and 2 OutPorts each, one 20 Hz context) at 300 and 900 instances on the real clock, with
and without recording every OutPort: cycles and overruns over BIG_SPAN s after a warm-up, the CPU of the loop's
thread, of the recorder's feeder thread and of its writer process, and the loop's worst lateness (a 5 ms
heartbeat task). The breaker's case: 900 instances, 600 OutPorts gave 50 overruns in 134 cycles recorded.

`python -m bench.record view [--before REV]`: what an open live page costs (`rtcpy run --view`, real clock).
The avoid system runs in a child (`rtcpy run --headless`), its CPU read from /proc between 8 s and 8 + VIEW_SPAN
s; this process plays the page: GET /api/live, then 100 ms later the next, and /api/system every second, each
request sent once the previous answer came (as view.js does). Variants: no view, the view with no page, the view
with one page and with three. `--before REV` runs the same with the rtcpy package of git revision REV (exported
to a temporary directory, first on PYTHONPATH), so the change is measured against what it replaced.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
AVOID = ROOT / "systems" / "avoid.yaml"
SPAN = (5.0, 35.0)  # [s] of simulated time measured

CHILD = r"""
import asyncio, json, os, sys, tempfile, time
from pathlib import Path

def ticks(pid):
    # [s] utime + stime of process pid (/proc/PID/stat fields 14 and 15); 0 without one
    if pid is None:
        return 0.0
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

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
    writer = rec.sink._proc.pid if rec is not None and rec.sink is not None else None
    c0, w0 = time.process_time(), ticks(writer)
    await asyncio.sleep(float(sys.argv[4]) - float(sys.argv[3]))
    cpu = time.process_time() - c0 + ticks(writer) - w0  # the writer process's CPU counts too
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


BIG_SPAN = 10.0  # [s] of a real-time run measured, after BIG_WARMUP
BIG_WARMUP = 3.0  # [s]
BIG_SIZES = (100, 300)  # pipelines: 300 and 900 instances

BIG_CHILD = r"""
import asyncio, json, os, sys, tempfile, time
from pathlib import Path

def ticks(pid):
    # [s] utime + stime of process pid (/proc/PID/stat fields 14 and 15); 0 without one
    if pid is None:
        return 0.0
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

import gc
from rtcpy import load_system, run
from rtcpy._system.service import SystemService
from bench.record import generated_system

async def main(pipelines, record, warmup, span):
    d = Path(tempfile.mkdtemp())
    system = load_system(generated_system(pipelines, 20.0, d))
    service = SystemService(system)
    rec = None
    if record:
        from rtcpy.record.recorder import Recorder
        rec = Recorder(service, d / "big.mcap", None, clock="real")
        await rec.start()
    await system.start()
    service.started()
    gc.freeze()  # as `rtcpy run` does once the system has started
    loop = asyncio.get_running_loop()
    late = []
    async def beat():
        while True:
            t = loop.time()
            await asyncio.sleep(0.005)
            late.append(loop.time() - t - 0.005)
    await asyncio.sleep(warmup)
    hb = loop.create_task(beat())
    ec = system.contexts["main"]
    c0, o0, t0 = ec.stats.cycles, ec.stats.overruns, time.thread_time()
    feed0 = rec.sink.cpu["feeder_s"] if rec is not None else 0.0
    writer = rec.sink._proc.pid if rec is not None else None
    w0 = ticks(writer)
    await asyncio.sleep(span)
    out = {"cycles": ec.stats.cycles - c0, "overruns": ec.stats.overruns - o0}
    out["loop_cpu"] = (time.thread_time() - t0) / span
    hb.cancel()
    out["late_max_ms"] = 1e3 * max(late, default=0.0)
    if rec is not None:
        out["writer_cpu"] = (ticks(writer) - w0) / span
        sink = rec.sink
        stats = await rec.stop()
        out["feeder_cpu"] = (sink.cpu["feeder_s"] - feed0) / span
        out["dropped"] = stats["dropped"]
        out["mb_per_min"] = (d / "big.mcap").stat().st_size / 1e6 / (warmup + span) * 60
    await service.close()
    await system.stop()
    print(json.dumps(out))

run(main(int(sys.argv[1]), sys.argv[2] == "1", float(sys.argv[3]), float(sys.argv[4])))
"""


def generated_system(pipelines: int, rate: float, directory: Path) -> Path:
    """A system file in `directory` of `pipelines` ConstantSource → Scaler → Recorder chains on one context of
    `rate` [Hz]: 3 · pipelines instances, 2 · pipelines OutPorts (the breaker's large system)."""
    components: dict[str, Any] = {}
    connections = []
    for i in range(pipelines):
        components[f"Source{i}"] = {"type": "ConstantSource", "config": {"value": 1.0, "step": 1.0}}
        components[f"Scaler{i}"] = {"type": "Scaler"}
        components[f"Recorder{i}"] = {"type": "Recorder"}
        connections += [
            {"from": f"Source{i}.out", "to": f"Scaler{i}.inp"},
            {"from": f"Scaler{i}.out", "to": f"Recorder{i}.inp"},
        ]
    system = {
        "name": f"generated{pipelines}",
        "contexts": {"main": {"type": "periodic", "rate": rate}},
        "components": components,
        "connections": connections,
    }
    path = Path(directory) / f"generated{pipelines}.yaml"
    path.write_text(yaml.safe_dump(system, sort_keys=False))
    return path


def big(rounds: int = 2) -> dict[str, float]:
    """Overruns with and without recording in the generated system (module docstring); the rounds alternate."""
    print(f"record, a generated system on the real clock (20 Hz, {BIG_SPAN:g} s after {BIG_WARMUP:g} s):")
    result: dict[str, float] = {}
    for _ in range(rounds):
        for n in BIG_SIZES:
            for record in (False, True):
                r = subprocess.run(
                    [sys.executable, "-c", BIG_CHILD, str(n), "1" if record else "0", str(BIG_WARMUP), str(BIG_SPAN)],
                    capture_output=True,
                    text=True,
                    check=True,
                    cwd=ROOT,
                )
                d = json.loads(r.stdout.strip().splitlines()[-1])
                row = (
                    f"  {3 * n:4d} instances {2 * n:4d} OutPorts {'record' if record else 'base  '}  "
                    f"{d['overruns']:3d} overruns in {d['cycles']:3d} cycles   loop {100 * d['loop_cpu']:5.1f} %   "
                    f"late max {d['late_max_ms']:6.1f} ms"
                )
                if record:
                    row += (
                        f"   feeder {100 * d['feeder_cpu']:4.1f} %   writer process {100 * d['writer_cpu']:4.1f} %   "
                        f"{d['dropped']} dropped   {d['mb_per_min']:.1f} MB/min"
                    )
                print(row, flush=True)
                key = f"overruns_{3 * n}_{'record' if record else 'base'}"
                result[key] = max(result.get(key, 0), d["overruns"])
    return result


VIEW_SPAN = 15.0  # [s] of a real-time run measured, from 8 s
VIEW_VARIANTS = {"no view": None, "view, no page": 0, "view, 1 page": 1, "view, 3 pages": 3}


def _page(url: str, stop: threading.Event, served: list[int]) -> None:
    """One page's requests: /api/live every 100 ms after each answer, /api/system every 1 s (view.js);
    `served` counts the answers ([live, system])."""
    next_system = 0.0
    while not stop.is_set():
        with contextlib.suppress(OSError):
            if time.monotonic() >= next_system:
                urllib.request.urlopen(url + "api/system", timeout=10).read()
                served[1] += 1
                next_system = time.monotonic() + 1.0
            urllib.request.urlopen(url + "api/live", timeout=10).read()
            served[0] += 1
        stop.wait(0.1)


def _ticks(pid: int) -> int:
    """utime + stime [clock ticks] of process `pid` (/proc/PID/stat fields 14 and 15)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def _view_one(pages: int | None, pythonpath: str) -> tuple[float, int]:
    """CPU [% of a core] of the avoid system with `pages` pages open (None: no --view), and the number of
    /api/live answers in the span (a loaded machine answers fewer: compare the CPU per answer)."""
    env = {**os.environ, "PYTHONPATH": pythonpath, "RTCPY_CONTROL_DIR": tempfile.mkdtemp()}
    cmd = [sys.executable, "-m", "rtcpy", "run", str(AVOID), "--headless", "--duration", str(VIEW_SPAN + 12)]
    if pages is not None:
        cmd.append("--view")
    child = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    assert child.stderr is not None
    url = None
    if pages is not None:
        while url is None:
            line = child.stderr.readline()
            if not line:
                raise RuntimeError("the system ended before printing its view address")
            m = re.search(r"rtcpy view: (http://127\.0\.0\.1:\d+/)", line)
            url = m.group(1) if m else None
    threading.Thread(target=lambda: child.stderr.read() if child.stderr else None, daemon=True).start()
    stop = threading.Event()
    served = [[0, 0] for _ in range(pages or 0)]
    for counts in served:
        assert url is not None
        threading.Thread(target=_page, args=(url, stop, counts), daemon=True).start()
    time.sleep(8.0)
    c0, n0, t0 = _ticks(child.pid), sum(c[0] for c in served), time.monotonic()
    time.sleep(VIEW_SPAN)
    cpu = (_ticks(child.pid) - c0) / os.sysconf("SC_CLK_TCK")
    n, elapsed = sum(c[0] for c in served) - n0, time.monotonic() - t0
    stop.set()
    child.send_signal(signal.SIGINT)
    child.wait(timeout=60)
    return 100 * cpu / elapsed, n


def view(before: str | None = None, rounds: int = 1) -> dict[str, float]:
    trees = {"now": str(ROOT)}
    if before is not None:
        old = tempfile.mkdtemp()
        archive = subprocess.run(["git", "archive", before, "rtcpy"], cwd=ROOT, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", old], input=archive.stdout, check=True)
        trees = {f"at {before}": old, **trees}
    print(f"view: CPU [% of a core] of the avoid system (real clock, {VIEW_SPAN:g} s from 8 s), best of {rounds}")
    best: dict[tuple[str, str], tuple[float, int]] = {}
    for _ in range(rounds):
        for tree, path in trees.items():
            for name, pages in VIEW_VARIANTS.items():
                got = _view_one(pages, path)
                best[tree, name] = min(best.get((tree, name), got), got)
    per_answer = {}
    for tree in trees:
        base = best[tree, "no view"][0]
        for name in VIEW_VARIANTS:
            pct, n = best[tree, name]
            # [ms of CPU] the page costs per /api/live answer (its /api/system share included)
            ms = 10 * (pct - best[tree, "view, no page"][0]) * VIEW_SPAN / n if n else float("nan")
            per_answer[tree, name] = ms
            row = f"  {tree:<14} {name:<15} {pct:6.2f} %   extra {pct - base:+6.2f} %"
            print(f"{row}   {n:4d} live answers   {ms:5.2f} ms each")
    return {f"view_ms_per_answer_{t}": per_answer[t, "view, 1 page"] for t in trees}


if __name__ == "__main__":
    if sys.argv[1:2] == ["view"]:
        view(sys.argv[3] if sys.argv[2:3] == ["--before"] else None)
    elif sys.argv[1:2] == ["big"]:
        big()
    elif sys.argv[1:2] == ["all"]:  # the measurements in one run: the avoid system's CPU, the big systems
        run()
        big()
    else:
        run()
