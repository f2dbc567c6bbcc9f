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
"""

from __future__ import annotations

import json
import os
import statistics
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


class HopSender(DataFlowComponent):
    """Writes a TimedLong stamped with CLOCK_MONOTONIC every cycle."""

    out = OutPort(RTC.TimedLong)

    def on_activated(self, ec_id: int) -> None:
        self.n = 0

    def on_execute(self, ec_id: int) -> None:
        self.out.write(RTC.TimedLong(_stamp(), self.n))
        self.n += 1


class HopReceiver(DataFlowComponent):
    """Records arrival − stamp [ms] of each datum at its InPort; writes them and emits ``done``."""

    events: ClassVar[dict[str, str]] = {"done": "the samples are taken"}
    inp = InPort(RTC.TimedLong)
    Config = _Out

    def on_initialize(self) -> None:
        self.samples: list[float] = []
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
                Path(self.config.out_file).write_text(json.dumps(self.samples))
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
        hop = "bench.corba:HopSender"
        rcv = f"{{type: 'bench.corba:HopReceiver', config: {{out_file: '{d}/{{}}.json'}}}}"
        # 1. across processes, push/flush
        snd = d / "snd.yaml"
        snd.write_text(_system("hopsnd", 400, {"Snd0": f"{{type: '{hop}'}}"}, [], ns))
        rcv_file = d / "rcv.yaml"
        rcv_file.write_text(
            _system(
                "hoprcv",
                400,
                {"Rcv0": rcv.replace("{}", "across")},
                ["{from: hopsnd/Snd0.out, to: Rcv0.inp, properties: {subscription: flush}}"],
                ns,
            )
        )
        _run([snd, rcv_file], "done", env)
        across = json.loads((d / "across.json").read_text())
        # 2. in one process
        one = d / "one.yaml"
        one.write_text(
            _system(
                "hopone",
                400,
                {"Snd0": f"{{type: '{hop}'}}", "Rcv0": rcv.replace("{}", "inproc")},
                ["{from: Snd0.out, to: Rcv0.inp, properties: {subscription: flush}}"],
                "",
            )
        )
        _run([one], "done", env)
        inproc = json.loads((d / "inproc.json").read_text())
        bare = put_timing.measure(N)
        paced = put_timing.measure(N, rate=400.0)
        for label, xs in (("rtcpy hop, 2 processes, corba_cdr push/flush", across), ("rtcpy hop, in process", inproc)):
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
