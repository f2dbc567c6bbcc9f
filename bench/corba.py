"""CORBA hops (``python -m bench corba``): real ``rtcpy run`` processes joined by a corba_cdr connector.

1. One TimedLong hop between two rtcpy processes over corba_cdr push/flush: from ``OutPort.write`` in the
   sender to the datum's arrival at the receiver's InPort (its observer, on the receiver's loop), one way,
   stamped with CLOCK_MONOTONIC (shared by the processes of one machine). 2,000 writes at 400 Hz after 100
   warm-up ones; median and p99. Beside it: a bare omniORB ``put`` of the same 12 bytes (the call, reply
   included: ``tests/corba/put_timing.py``) and the in-process hop (both components in one process).
   The bare put is given twice: back to back (both processes stay awake: the fastest a put gets) and paced
   at the hop's 400 Hz (each side sleeps between calls and is woken by the kernel, as rtcpy's threads are:
   the fair reference for a paced hop).
2. A 1,081-element TimedLongSeq at 40 Hz across processes: CPU of each process (``time.process_time``)
   over 400 samples (10 s), as % of one core. That is the whole process: its execution context, the ORB's
   threads, the naming check. Beside it, what bounds it from below: the same rtcpy sender with no connector
   (the execution context's own cost at 40 Hz), and bare omniORB puts of the same 4,336 bytes at 40 Hz
   between two plain processes (CORBA's cost per side in Python).

What limits each figure (measured with this bench on the 2-core machine, load average 9-11 from other work):

- **The hop** (0.23-0.35 ms median; 3.2-3.6x the paced bare put, ~30x the back-to-back one). The bench splits
  it with `cdr_transport.PROBE` (medians from the write): the sender thread takes the body at 0.064-0.088 ms,
  the far servant's put has it at 0.13-0.22 ms, the far loop at 0.23-0.35 ms. So three segments of about one
  sleeping thread's wake-up each: loop → sender thread (the loop must never wait for the network), the put one
  way (0.07 ms: as long as a whole paced bare round trip), ORB thread → far loop (the data are observed on the
  loop). A bare put has two wake-ups (the far ORB thread, the caller on the reply), and back to back it has
  none (both threads stay on their cores: 8 µs). Each wake-up costs more in rtcpy than in the bare sender
  because the woken thread also needs the GIL, which the loop (sender) or the ORB thread (receiver) still
  holds: a second sleep on the GIL's condition variable. 1.5x the paced put would need one hand-off fewer,
  i.e. a loop that waits for the network, which the design refuses. Tried, side by side with the old path:
  ``sys.setswitchinterval(1e-4)`` on both sides (printed below: no gain, often worse: more forced switches);
  handing the body to the sender thread at the loop's next turn instead of at once (batching the wake-up
  with the cycle's end: the sender thread took it later, 0.083-0.127 vs 0.068 ms; dropped); the servant
  letting go of the GIL once after waking the loop (put → far loop 0.159 → 0.140 ms over 9 paired runs, within
  the noise; removed after a review: the ORB thread then waits for the GIL until the woken loop blocks or 5 ms
  pass, so put's reply waited for the receiving loop's whole turn: a simulated 20 µs put took 564 µs median at
  0.5 ms of loop work per turn, 5.2 ms at 3 ms). A spinning sender thread was not tried: at 400 Hz (2.5 ms
  apart) spinning until the next write is a core burnt, and a brief spin never meets it.
- **CPU per side** (TimedLongSeq[1081] at 40 Hz: sender 2.0-2.2 %, receiver 2.8-2.9 %). The floor under
  rtcpy's own code is the execution context alone at 40 Hz (0.95-1.09 %, the "no connector" line) plus
  omniORB's cost of a put in Python (0.73 % sender, 0.71-0.80 % receiver, bare processes): 1.7-1.8 % per side
  before any transport code, so a 2 % target leaves 0.2-0.3 %. The sender's own path is at that (0.33-0.40
  %); the receiver's is 1.05-1.08 %: each datum wakes its loop once more than the cycle does (the drain, for
  observers and listeners that OpenRTM fires on arrival) and hands the GIL between the ORB thread and the
  loop. Draining at the next cycle when a port has no observer would remove that wake-up: not done (it
  changes when ON_BUFFER_WRITE listeners fire, and lives in the ports, not in the transport).
"""

from __future__ import annotations

import json
import os
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, cdr, param
from rtcpy_idl import RTC

ROOT = Path(__file__).resolve().parents[1]
N = 2000
WARMUP = 100
SEQ_LEN = 1081
CPU_SAMPLES = 400  # at 40 Hz: 10 s


def _stamp() -> RTC.Time:
    ns = time.monotonic_ns()
    return RTC.Time(ns // 1_000_000_000, ns % 1_000_000_000)


def _ns(tm: Any) -> int:
    return int(tm.sec) * 1_000_000_000 + int(tm.nsec)


class _Out(ConfigModel):
    out_file: str = param("", max_length=4096, description="where the result JSON goes ('' : nowhere)")
    count: int = param(N, ge=1, le=1_000_000, description="samples to take after the warm-up")
    warmup: int = param(WARMUP, ge=0, le=1_000_000, description="samples ignored first")
    switch_interval: float = param(
        0.0, ge=0.0, le=0.1, unit="s", description="sys.setswitchinterval of the process (0: Python's 5 ms)"
    )


def _probe(stage: str, into: list[float]) -> Any:
    """A `cdr_transport.PROBE` that appends, for each body at `stage`, now − the TimedLong's stamp [ms] (its
    first 8 bytes: sec, nsec, little-endian)."""

    def probe(at: str, body: bytes) -> None:
        if at == stage and len(body) >= 8:
            sec, nsec = struct.unpack_from("<II", body)
            into.append((time.monotonic_ns() - sec * 1_000_000_000 - nsec) / 1e6)

    return probe


def _tune(cfg: Any) -> None:
    if cfg.switch_interval > 0:
        sys.setswitchinterval(cfg.switch_interval)


class HopSender(DataFlowComponent):
    """Writes a TimedLong stamped with CLOCK_MONOTONIC every cycle; records when its corba_cdr sender thread
    takes each body off its queue (stamp → taken [ms]) and writes that list at finalize."""

    out = OutPort(RTC.TimedLong)
    Config = _Out

    def on_initialize(self) -> None:
        from rtcpy.corba import cdr_transport

        _tune(self.config)
        self.taken: list[float] = []
        cdr_transport.PROBE = _probe("taken", self.taken)

    def on_activated(self, ec_id: int) -> None:
        self.n = 0

    def on_execute(self, ec_id: int) -> None:
        self.out.write(RTC.TimedLong(_stamp(), self.n))
        self.n += 1

    def on_finalize(self) -> None:
        if self.config.out_file:
            Path(self.config.out_file).write_text(json.dumps(self.taken))


class HopReceiver(DataFlowComponent):
    """Records arrival − stamp [ms] of each datum at its InPort (and at its InPortCdr servant's put, when the
    hop is across processes); writes them and emits ``done``."""

    events: ClassVar[dict[str, str]] = {"done": "the samples are taken"}
    inp = InPort(RTC.TimedLong)
    Config = _Out

    def on_initialize(self) -> None:
        from rtcpy.corba import cdr_transport

        _tune(self.config)
        self.samples: list[float] = []
        self.at_put: list[float] = []
        cdr_transport.PROBE = _probe("arrived", self.at_put)
        self.seen = 0
        self.inp.observe(self._arrived)

    def _arrived(self, v: Any) -> None:
        now = time.monotonic_ns()
        self.seen += 1
        if self.seen <= self.config.warmup or len(self.samples) >= self.config.count:
            return
        self.samples.append((now - _ns(v.tm)) / 1e6)
        if len(self.samples) == self.config.count:
            if self.config.out_file:
                Path(self.config.out_file).write_text(json.dumps({"hop": self.samples, "put": self.at_put}))
            self.emit("done")

    def on_execute(self, ec_id: int) -> None:
        while self.inp.is_new():
            self.inp.read()


class SeqSender(DataFlowComponent):
    """Writes a 1,081-element TimedLongSeq every cycle; records its process's CPU over `count` writes."""

    events: ClassVar[dict[str, str]] = {"done": "the CPU window is closed"}
    out = OutPort(RTC.TimedLongSeq)
    Config = _Out

    def on_activated(self, ec_id: int) -> None:
        self.n = 0
        self.data = np.arange(SEQ_LEN, dtype="i4")

    def on_execute(self, ec_id: int) -> None:
        self.out.write(RTC.TimedLongSeq(_stamp(), self.data))
        self.n += 1
        if _cpu_window(self, self.n):
            self.emit("done")


class SeqReceiver(DataFlowComponent):
    """Reads the TimedLongSeq; records its process's CPU over `count` arrivals; emits ``done``."""

    events: ClassVar[dict[str, str]] = {"done": "the samples are taken"}
    inp = InPort(RTC.TimedLongSeq)
    Config = _Out

    def on_activated(self, ec_id: int) -> None:
        self.n = 0

    def on_execute(self, ec_id: int) -> None:
        while self.inp.is_new():
            v = self.inp.read()
            assert v is not None and len(v.data) == SEQ_LEN
            self.n += 1
            if _cpu_window(self, self.n):
                self.emit("done")


def _cpu_window(c: Any, n: int) -> bool:
    """At sample `warmup`, note the CPU and wall clocks; at `warmup + count`, write the CPU share [% of a core]."""
    cfg = c.config
    if n == cfg.warmup:
        c.cpu0, c.wall0 = time.process_time(), time.monotonic()
    elif n == cfg.warmup + cfg.count:
        share = 100 * (time.process_time() - c.cpu0) / (time.monotonic() - c.wall0)
        if cfg.out_file:
            Path(cfg.out_file).write_text(json.dumps({"cpu_percent": share}))
        return True
    return False


# -- the processes ----------------------------------------------------------------------------------------------
def _system(name: str, rate: float, components: dict[str, str], connections: list[str], ns: str) -> str:
    comps = "\n".join(f"  {k}: {v}" for k, v in components.items())
    conns = "\n".join(f"  - {c}" for c in connections)
    return (
        f"name: {name}\ncontexts: {{main: {{type: periodic, rate: {rate}}}}}\ncomponents:\n{comps}\n"
        f"connections:\n{conns or '  []'}\n"
        + (f"corba: {{nameservers: ['{ns}'], naming_format: '{name}/%n.rtc'}}\n" if ns else "")
    ).replace("connections:\n  []", "connections: []")


def _run(files: list[Path], until: str, env: dict[str, str], timeout: float = 120.0) -> None:
    """Start every file; the last one runs until `until`, then the others get SIGTERM."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "rtcpy", "run", "--headless", "--log-level", "WARNING", str(f)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=ROOT,
        )
        for f in files[:-1]
    ]
    try:
        last = subprocess.run(
            [
                sys.executable,
                "-m",
                "rtcpy",
                "run",
                "--headless",
                "--log-level",
                "WARNING",
                "--until",
                until,
                "--duration",
                str(timeout),
                str(files[-1]),
            ],
            capture_output=True,
            text=True,
            env=env,
            cwd=ROOT,
            timeout=timeout + 30,
        )
        if last.returncode != 0:
            raise RuntimeError(f"{files[-1].name} exited {last.returncode}: {last.stderr[-2000:]}")
    finally:
        for p in procs:
            p.terminate()
            p.wait(30)


def _hop_across(d: Path, ns: str, env: dict[str, str], label: str, switch: float) -> dict[str, list[float]]:
    """One hop run between two processes: the receiver's arrivals at its loop (``hop``) and at its servant's
    put (``put``), the sender thread's taking of each body (``taken``), stamp → [ms], warm-up dropped."""
    cfg = f"switch_interval: {switch}"
    sender = f"{{type: 'bench.corba:HopSender', config: {{out_file: '{d}/taken_{label}.json', {cfg}}}}}"
    receiver = f"{{type: 'bench.corba:HopReceiver', config: {{out_file: '{d}/hop_{label}.json', {cfg}}}}}"
    link = f"{{from: hopsnd{label}/Snd0.out, to: Rcv0.inp, properties: {{subscription: flush}}}}"
    snd = d / f"snd_{label}.yaml"
    snd.write_text(_system(f"hopsnd{label}", 400, {"Snd0": sender}, [], ns))
    rcv = d / f"rcv_{label}.yaml"
    rcv.write_text(_system(f"hoprcv{label}", 400, {"Rcv0": receiver}, [link], ns))
    _run([snd, rcv], "done", env)
    got = json.loads((d / f"hop_{label}.json").read_text())
    for _ in range(100):  # the sender writes its file when it is finalized, after the receiver is done
        if (d / f"taken_{label}.json").exists():
            break
        time.sleep(0.1)
    taken = json.loads((d / f"taken_{label}.json").read_text())
    return {"hop": got["hop"], "put": got["put"][WARMUP:], "taken": taken[WARMUP:]}


def _p99(xs: list[float]) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, round(0.99 * (len(s) - 1)))]


def run() -> None:
    from rtcpy.corba.nameserver import NameServer
    from tests.conftest import free_port
    from tests.corba import put_timing

    print("corba: one hop between rtcpy processes over corba_cdr (real processes, loopback)")
    with tempfile.TemporaryDirectory(prefix="rtcpy-bench-corba-") as tmp, NameServer(free_port()) as names:
        d = Path(tmp)
        env = dict(os.environ, RTCPY_CONTROL_DIR=str(d / "ctl"), PYTHONPATH=str(ROOT))
        ns = names.endpoint
        # 1. across processes, push/flush: Python's switch interval, then 0.1 ms (a GIL hand-over sooner)
        runs = {label: _hop_across(d, ns, env, label, switch) for label, switch in (("default", 0.0), ("si", 1e-4))}
        across = runs["default"]["hop"]
        # 2. in one process
        one = d / "one.yaml"
        rcv = f"{{type: 'bench.corba:HopReceiver', config: {{out_file: '{d}/inproc.json'}}}}"
        one.write_text(
            _system(
                "hopone",
                400,
                {"Snd0": "{type: 'bench.corba:HopSender'}", "Rcv0": rcv},
                ["{from: Snd0.out, to: Rcv0.inp, properties: {subscription: flush}}"],
                "",
            )
        )
        _run([one], "done", env)
        inproc = json.loads((d / "inproc.json").read_text())["hop"]
        bare = put_timing.measure(N)
        paced = put_timing.measure(N, rate=400.0)
        rows = (
            ("rtcpy hop, 2 processes, corba_cdr push/flush", across),
            ("  the same, sys.setswitchinterval(0.1 ms) both sides", runs["si"]["hop"]),
            ("rtcpy hop, in process", inproc),
        )
        for label, xs in rows:
            print(f"  {label:<52} median {statistics.median(xs):7.3f} ms   p99 {_p99(xs):7.3f} ms   (n={len(xs)})")
        refs = (("bare omniORB put, same 12 bytes, back to back", bare), ("bare omniORB put, paced at 400 Hz", paced))
        for label, b in refs:
            print(
                f"  {label + ' (call+reply)':<52} median {b['put_median_ms']:7.3f} ms   p99 {b['put_p99_ms']:7.3f} ms"
                f"   (n={b['n']})"
            )
        hop = statistics.median(across)
        print(
            f"  rtcpy hop / bare put: {hop / bare['put_median_ms']:.1f}x back to back, "
            f"{hop / paced['put_median_ms']:.2f}x paced; OpenRTM-aist-Python 2.1.0 measured 0.31-0.34 ms (2 processes)"
        )
        for label, r in (("default switch interval", runs["default"]), ("switch interval 0.1 ms", runs["si"])):
            taken, put, at = (statistics.median(r[k]) for k in ("taken", "put", "hop"))
            print(
                f"  where the hop goes ({label}; medians from the write): the sender thread takes the body "
                f"{taken:.3f} ms, the far InPortCdr's put has it {put:.3f} ms, the far loop {at:.3f} ms "
                f"(hand-offs {taken:.3f} + {at - put:.3f} ms, the put one way {put - taken:.3f} ms)"
            )
        # 3. CPU per side, TimedLongSeq of 1081 at 40 Hz
        cfg = f"count: {CPU_SAMPLES}, warmup: 40"
        seq_snd = d / "seqsnd.yaml"
        seq_snd.write_text(
            _system(
                "seqsnd",
                40,
                {"Snd0": f"{{type: 'bench.corba:SeqSender', config: {{out_file: '{d}/cpu_snd.json', {cfg}}}}}"},
                [],
                ns,
            )
        )
        seq_rcv = d / "seqrcv.yaml"
        seq_rcv.write_text(
            _system(
                "seqrcv",
                40,
                {"Rcv0": f"{{type: 'bench.corba:SeqReceiver', config: {{out_file: '{d}/cpu_rcv.json', {cfg}}}}}"},
                ["{from: seqsnd/Snd0.out, to: Rcv0.inp, properties: {subscription: flush}}"],
                ns,
            )
        )
        _run([seq_snd, seq_rcv], "done", env)
        time.sleep(0.5)
        cpu_snd = json.loads((d / "cpu_snd.json").read_text())["cpu_percent"]
        cpu_rcv = json.loads((d / "cpu_rcv.json").read_text())["cpu_percent"]
        alone = d / "seqalone.yaml"
        alone.write_text(
            _system(
                "seqalone",
                40,
                {"Snd0": f"{{type: 'bench.corba:SeqSender', config: {{out_file: '{d}/cpu_alone.json', {cfg}}}}}"},
                [],
                "",
            )
        )
        _run([alone], "done", env)
        cpu_alone = json.loads((d / "cpu_alone.json").read_text())["cpu_percent"]
        body = cdr.encode(RTC.TimedLongSeq(_stamp(), np.arange(SEQ_LEN, dtype="i4")), "little")
        bare_cpu = put_timing.cpu(body, 40.0, CPU_SAMPLES)
        print(
            f"  TimedLongSeq[{SEQ_LEN}] at 40 Hz across processes: CPU sender {cpu_snd:.2f} %, receiver "
            f"{cpu_rcv:.2f} % of a core (whole processes, {CPU_SAMPLES} samples)"
        )
        print(f"    the same rtcpy sender with no connector (its execution context at 40 Hz): {cpu_alone:.2f} %")
        print(
            f"    bare omniORB puts of the same {len(body)} bytes at 40 Hz, plain processes: sender "
            f"{bare_cpu['sender_percent']:.2f} %, receiver {bare_cpu['receiver_percent']:.2f} %"
        )
        print(
            f"    rtcpy's own CORBA path (whole - no connector - bare put): sender "
            f"{cpu_snd - cpu_alone - bare_cpu['sender_percent']:.2f} %, receiver "
            f"{cpu_rcv - cpu_alone - bare_cpu['receiver_percent']:.2f} %"
        )
