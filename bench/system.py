"""The whole system, from real `rtcpy run` processes of systems/avoid.yaml (the default world, UTM-30LX over a
pty, 40 Hz, --headless): a real-time run (process CPU over the run, start-up included; how soon the control
socket answers; the context's statistics; a control verb's wall time while it runs) and the virtual-clock run to
the goal (speed-up, and CPU per cycle: the run's CPU less that of a run that stops at once, over the cycles);
and the simulator's ray casting (one UTM-30LX scan, 1081 beams) in forests of 1, 100 and 10,000 posts, against
all pairs. BENCH_SYSTEM_SECONDS sets the real-time run's length (20 s).

BENCH_SYSTEM_REFERENCE=DIR (a source tree: a checkout or `git archive` of main) runs the virtual-clock rows of
that tree too, interleaved with this tree's (BENCH_SYSTEM_ROUNDS rounds, 3; the order alternates), and prints
each tree's best and median: the machine is shared, so the two are compared in one run, never across runs.

The processes run with their bytecode cached (PYTHONPYCACHEPREFIX, a directory of the bench's, filled by a
first run that is not measured), as an installed rtcpy's is: where PYTHONDONTWRITEBYTECODE is set, every start
would otherwise compile some 60 modules from source, about 0.5 s of CPU that a user's run does not spend."""

from __future__ import annotations

import json
import os
import re
import resource
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from rtcpy_components.world import World

from ._util import best_of, row

ROOT = Path(__file__).resolve().parent.parent
SYSTEM = ROOT / "systems" / "avoid.yaml"
SECONDS = float(os.environ.get("BENCH_SYSTEM_SECONDS", "20"))
RATE = 40.0  # [Hz] the system's context
_STOPPED = re.compile(r"stopped \((?P<why>[^)]*)\) after (?P<sim>[\d.]+) s of \w+ time, (?P<wall>[\d.]+) s wall")


_PYCACHE: str | None = None  # the bench's bytecode cache (`_env`)


REFERENCE = os.environ.get("BENCH_SYSTEM_REFERENCE")
ROUNDS = int(os.environ.get("BENCH_SYSTEM_ROUNDS", "3"))


def _env(d: str, tree: str | None = None) -> dict[str, str]:
    """The environment of a measured process: its own control directory, bytecode cached as installed, and
    the packages of the source tree `tree` first on the path (None: this tree's, as installed)."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=f"{d}/ctl")
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    if _PYCACHE is not None:
        env["PYTHONPYCACHEPREFIX"] = _PYCACHE
    if tree is not None:
        from .same_run import overlay

        env["PYTHONPATH"] = overlay(Path(tree), Path(d) / "pkgs")
    return env


def _warm_up() -> None:
    """Fill the bytecode cache: one virtual run that stops at once, and a control verb."""
    with tempfile.TemporaryDirectory() as d:
        subprocess.run(_command(d, "--clock", "virtual", "--duration", "0.001"), env=_env(d), capture_output=True)
        subprocess.run([sys.executable, "-m", "rtcpy", "ls"], env=_env(d), capture_output=True)


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _command(d: str, *args: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "rtcpy",
        "run",
        str(SYSTEM),
        "--headless",
        "--set",
        f"Simulator0.urg_device={d}/urg",
        "--set",
        f"LRFCapture_URG0.device_port={d}/urg",
        *args,
    ]


def _ask(sock: Path, message: dict[str, Any]) -> Any:
    """One request on the control socket (a bare client: a socket and JSON)."""
    with socket.socket(socket.AF_UNIX) as s:
        s.settimeout(2.0)
        s.connect(str(sock))
        s.sendall((json.dumps(message) + "\n").encode())
        answer = json.loads(s.makefile().readline())
    if not answer.get("ok"):
        raise RuntimeError(answer.get("error"))
    return answer.get("result")


def _stopped(log: str) -> dict[str, Any]:
    m = _STOPPED.search(log)
    if m is None:
        raise RuntimeError(f"rtcpy run did not say how it stopped:\n{log[-2000:]}")
    return {"why": m["why"], "sim_s": float(m["sim"]), "wall_s": float(m["wall"])}


def real_time(seconds: float) -> dict[str, Any]:
    """A real-time run: CPU [s] of the process, the time [s] until its control socket answers, the context's
    statistics near the end and the best wall time [s] of `rtcpy ls` against it."""
    with tempfile.TemporaryDirectory() as d:
        env = _env(d)
        sock = Path(d) / "ctl" / "avoid.sock"
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            _command(d, "--duration", str(seconds)), env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        ready = None
        while proc.poll() is None and time.perf_counter() - t0 < 30:
            try:
                _ask(sock, {"verb": "ls"})
                ready = time.perf_counter() - t0
                break
            except (OSError, ValueError, RuntimeError):
                time.sleep(0.002)
        verbs = []
        for _ in range(3):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "rtcpy", "ls"], env=env, capture_output=True, check=True)
            verbs.append(time.perf_counter() - t)
        time.sleep(max(0.0, t0 + seconds - 1.0 - time.perf_counter()))
        stats = _ask(sock, {"verb": "cat", "instance": "Simulator0"})["execution_context"]["stats"]
        before = _children_cpu()
        _, err = proc.communicate()
        cpu = _children_cpu() - before
    return {"cpu_s": cpu, "ready_s": ready, "verb_s": min(verbs), "stats": stats, **_stopped(err.decode())}


def virtual(tree: str | None = None) -> dict[str, Any]:
    """The default world to the goal on the virtual clock, and a run that stops at once (start-up, stop), of
    this tree (or of the source tree `tree`)."""
    out = {}
    for name, args in (("base", ("--duration", "0.001")), ("goal", ("--until", "goal", "--duration", "300"))):
        with tempfile.TemporaryDirectory() as d:
            env = _env(d, tree)
            before = _children_cpu()
            done = subprocess.run(_command(d, "--clock", "virtual", *args), env=env, capture_output=True, check=True)
            out[name] = {"cpu_s": _children_cpu() - before, **_stopped(done.stderr.decode())}
    goal, base = out["goal"], out["base"]
    cycles = goal["sim_s"] * RATE
    return {**goal, "cycle_cpu_ms": 1e3 * (goal["cpu_s"] - base["cpu_s"]) / cycles, "startup_cpu_s": base["cpu_s"]}


def _side_by_side(reference: str) -> dict[str, Any]:
    """`virtual()` of this tree and of `reference`, ROUNDS times each, interleaved (ABBA...); both trees' best
    and median CPU per cycle and speed-up printed; this tree's best run returned."""
    virtual(reference)  # not measured: fills the bytecode cache with the reference's modules, as `_warm_up`
    runs: dict[str, list[dict[str, Any]]] = {"this tree": [], "reference": []}
    for i in range(ROUNDS):
        order = ("this tree", "reference") if i % 2 == 0 else ("reference", "this tree")
        for name in order:
            runs[name].append(virtual(None if name == "this tree" else reference))
    for name, rs in runs.items():
        cpu = sorted(r["cycle_cpu_ms"] for r in rs)
        speed = sorted(r["sim_s"] / r["wall_s"] for r in rs)
        print(
            f"  {name:<9}: {cpu[0]:.3f} ms of CPU per cycle at best, {cpu[len(cpu) // 2]:.3f} median; "
            f"{speed[-1]:.1f}× real time at best, {speed[len(speed) // 2]:.1f}× median ({len(rs)} runs, "
            f"{rs[0]['sim_s']:.2f} s simulated)"
        )
    return min(runs["this tree"], key=lambda r: r["cycle_cpu_ms"])


def _all_pairs(w: World, origin: tuple[float, float], angles: np.ndarray, max_range: float) -> np.ndarray:
    """The reference: every beam against every segment and circle at once (the simulator before the index)."""
    ox, oy = origin
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    best = np.full(len(angles), np.inf)
    c = w.circles_at(0.0)
    fx, fy = (ox - c[:, 0])[None], (oy - c[:, 1])[None]
    b = fx * dx + fy * dy
    disc = b * b - (fx * fx + fy * fy - c[:, 2][None] ** 2)
    sq = np.sqrt(np.maximum(disc, 0))
    dist = np.where(-b - sq > 1e-9, -b - sq, -b + sq)
    best = np.minimum(best, np.where((disc >= 0) & (dist > 1e-9), dist, np.inf).min(axis=1))
    return np.where(best <= max_range, best, np.inf)


def ray_casting() -> None:
    print("system: one UTM-30LX scan (1081 beams, 60 m) in a 100 m × 100 m forest of 0.15 m posts")
    angles = (np.arange(1081) - 540) * (2 * np.pi / 1440)
    rng = np.random.default_rng(1)
    for n in (1, 100, 10_000):
        pts = rng.uniform(-50, 50, (4 * n, 2))
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > 1.0][:n]
        w = World(waypoints=[(1.0, 0.0)], circles=[{"center": tuple(p), "radius": 0.15} for p in pts])
        ours = best_of(lambda w=w: w.ray_cast((0.0, 0.0), angles, 0.0, 60.0), repeat=5)
        ref = best_of(lambda w=w: _all_pairs(w, (0.0, 0.0), angles, 60.0), repeat=3 if n > 1000 else 5)
        tests = w.scan_cost((0.0, 0.0), angles, 0.0, 60.0)
        row(f"ray_cast, {n} posts ({tests} beam tests)", ours, ref, "ms", 1e3)


def run() -> dict[str, float]:
    global _PYCACHE
    with tempfile.TemporaryDirectory(prefix="rtcpy-bench-pycache-") as cache:
        _PYCACHE = cache
        try:
            _warm_up()
            return _run()
        finally:
            _PYCACHE = None


def _run() -> dict[str, float]:
    ray_casting()
    print(f"system: real-time run of systems/avoid.yaml for {SECONDS:g} s (UTM-30LX over a pty, 40 Hz, headless)")
    rt = real_time(SECONDS)
    st = rt["stats"]
    ex, ji = st["exec_time_s"], st["jitter_s"]
    print(
        f"  process CPU {rt['cpu_s']:.2f} s over {SECONDS:g} s = {100 * rt['cpu_s'] / SECONDS:.1f} % of one core "
        f"(start-up included, bytecode cached); control socket answering after {rt['ready_s']:.2f} s; `rtcpy ls` "
        f"{rt['verb_s'] * 1e3:.0f} ms wall (bytecode cached)"
    )
    print("  (issue 13's 19.3 % and 0.64 s were measured without the cache: each start compiled its modules)")
    print(
        f"  context: {st['cycles']} cycles, {st['overruns']} overruns; exec mean {ex['mean'] * 1e3:.3f} "
        f"p99 {ex['p99'] * 1e3:.3f} max {ex['max'] * 1e3:.3f} ms; lateness mean {ji['mean'] * 1e3:.3f} "
        f"p99 {ji['p99'] * 1e3:.3f} max {ji['max'] * 1e3:.3f} ms"
    )
    print("system: the default world to the goal on the virtual clock")
    v = virtual() if REFERENCE is None else _side_by_side(REFERENCE)
    print(
        f"  {v['sim_s']:.1f} s simulated in {v['wall_s']:.2f} s wall: {v['sim_s'] / v['wall_s']:.1f}× real time "
        f"(stopped by {v['why']}); process CPU {v['cpu_s']:.2f} s, of which {v['startup_cpu_s']:.2f} s start-up "
        f"and stop: {v['cycle_cpu_ms']:.3f} ms of CPU per 25 ms cycle"
    )
    return {
        "rt_core_percent": 100 * rt["cpu_s"] / SECONDS,
        "ready_s": rt["ready_s"],
        "verb_ms": rt["verb_s"] * 1e3,
        "virtual_speedup": v["sim_s"] / v["wall_s"],
        "virtual_cycle_cpu_ms": v["cycle_cpu_ms"],
        "virtual_goal": float(v["why"].endswith("goal")),
    }
