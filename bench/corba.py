"""CORBA hops (``python -m bench corba``): real ``rtcpy run`` processes joined by a corba_cdr connector.

``BENCH_CORBA_BASELINE=/path/to/another/tree`` measures that tree's rtcpy (e.g. main's, ``git archive`` into a
directory) beside this one in the same run, with the same name server and the same references.

1. One TimedLong hop between two rtcpy processes over corba_cdr push/flush: from ``OutPort.write`` in the
   sender to the datum's arrival at the receiver's InPort, one way, stamped with CLOCK_MONOTONIC (shared by
   the processes of one machine), at two end points: readable in the far buffer (the far servant's put has
   the datum in its backlog: ``cdr_transport.PROBE`` stage "stored"; OpenRTM's delivery point, its InPort has
   the datum in its buffer, its listeners told, when put returns: the figure to set beside OpenRTM's) and
   observed on the far loop (its observer: where rtcpy runs user code). 2,000 writes at 400 Hz after 100
   warm-up ones; median and p99. Beside it: a bare omniORB ``put`` of the same 12 bytes (the call, reply
   included: ``tests/corba/put_timing.py``) and the in-process hop (both components in one process).
   The bare put is given back to back (both processes stay awake: the fastest a put gets) and paced at the
   hop's 400 Hz (each side sleeps between calls and is woken by the kernel, as rtcpy's threads are: the fair
   reference for a paced hop), the latter also with rtcpy's omniORB connectionWatchPeriod. Last, the loop →
   far put segment alone between plain processes, by hand-off (``put_timing.handoff``): rtcpy's sender
   thread, the same letting go of the GIL after the hand-off, omniORB's AMI ``sendc_put`` from the loop, and
   a synchronous put on the loop (the floor, which the design refuses).
2. A 1,081-element TimedLongSeq at 40 Hz across processes: CPU of each process (``time.process_time``)
   over 400 samples (10 s), as % of one core. That is the whole process: its execution context, the ORB's
   threads, the naming check. Beside it, what bounds it from below: one rtcpy process alone at 40 Hz (its
   execution context), without CORBA and registered on the naming service with no connector, and bare
   omniORB puts of the same 4,336 bytes at 40 Hz between two plain processes (CORBA's cost per side in
   Python), with omniORB's default connectionWatchPeriod and with rtcpy's.

What limits each figure (measured on the 2-core machine shared with other work; per-thread CPU from
``/proc/PID/task/TID/schedstat`` over 10-15 s of the TimedLongSeq run):

- **CPU per side** (TimedLongSeq[1081] at 40 Hz). The receiver was 2.02-3.00 % (main's tree before this change,
  measured beside: 1.26-1.57 % now in the same runs). Per thread, before: its loop 1.6 % at 103-144 wake-ups/s
  (the execution context's 40, plus one drain per datum, plus the GIL handed between it and the ORB thread), the
  ORB thread serving the puts 1.1-1.2 % (0.45-0.49 % in a bare receiver), omniORB's connection-watching thread
  0.27-0.55 %. Three causes, three cuts: (1) the drain: the datum now waits in the servant's backlog until the
  reader looks (cdr_transport's module docstring), the loop is back to the execution context's 43-45 wake-ups/s
  and 0.8-1.0 % (the process alone at 40 Hz: 0.8-1.0 %: the floor, rtcpy's execution context, not the
  transport); (2) the decode, 0.4 % of a core in the ORB thread (the field walk, ~100 µs per datum with the
  caches cold after 25 ms of sleep; cut to a fixed-layout ``struct.unpack_from`` + ``np.frombuffer``,
  rtcpy.cdr); the ORB thread is now 0.56-0.72 %, of which a put that answers PORT_OK at once takes 0.52 %; (3)
  omniORB's connection-watching thread polls each connection that has carried a call with its
  connectionWatchPeriod as time-out, 50 ms by default: 20 wake-ups/s, 0.43-0.55 % in the bare receiver as in
  rtcpy's; rtcpy's ORB runs with 250 ms (rtcpy.corba.orb.CONNECTION_WATCH_US): 0.03-0.04 %. The bare receiver
  falls from 0.57-0.96 % to 0.28-0.35 % with the same setting, so below 1.5 % rtcpy's receiver is its execution
  context (~0.8 %) plus omniORB's own put (~0.3-0.5 %) plus rtcpy's put (~0.1-0.2 %). The sender (1.1-2.3 %
  across runs, unchanged) is the same execution context plus the encode and one hand-off to its sender thread
  (0.5-0.6 % at 137-152 wake-ups/s: the futex wake and the GIL). With the hop's probes and the hand-off
  measurement added (nothing changed on the data path): sender 0.98-1.06 %, receiver 0.93-1.17 % (main's
  tree beside: 1.06-1.13 %, 1.04-1.58 %), under the 2 % target.
- **The hop** (write → observed on the far loop 0.185-0.41 ms median across runs, main's tree the same in
  paired runs: 0.260 vs 0.257, 0.260 vs 0.185 ms; write → readable in the far buffer 0.148-0.204 ms; the
  paced bare put 0.026-0.075 ms from run to run, back to back 0.008 ms). Split by `cdr_transport.PROBE`
  (medians from the write, two paired runs): the sender thread takes the body at 0.059-0.060 ms, the far
  put has it at 0.120-0.149 ms, the datum is readable at 0.148-0.204 ms, the far loop sees it at 0.260 ms:
  loop → sender thread 0.06, the put one way 0.06-0.09, decode + backlog 0.03-0.055, ORB thread → far loop
  0.056-0.112 ms. Each wake-up costs more than in the bare sender because the woken thread also needs the
  GIL, which the loop (sender) or the ORB thread (receiver) holds: a second sleep on the GIL's condition
  variable. Evaluated to cut a segment, none kept (``put_timing.handoff``, two runs, one way to the far put
  and the loop's cost per write, medians):

  1. omniORB AMI (``sendc_put`` from the loop, stubs of OpenRTM's DataPort.idl by ``omniidl -bpython
     -Wbami``): it does not remove the hand-off. strace -f shows the Request written by an omniORB worker
     thread, not the caller; omniORB's AMI queues the call to its asynchronous invoker, whose thread makes
     the synchronous call and runs the reply handler. One way 0.053 / 0.102 ms against the sender thread's
     0.044 / 0.089, the loop's cost 0.012-0.026 ms against 0.006-0.013 (the call descriptor and the
     invoker's wake-up are made on the loop). To a stopped peer (SIGSTOP; ``python -m
     tests.corba.put_timing --ami-stall``) the caller is not blocked (at most 0.11-0.16 ms, the first call
     with its connection set-up 0.42 ms) but each outstanding call holds a thread: 104-105 threads after 400
     calls at 400 Hz, the rest queued without bound; the 100 on threads end in TIMEOUT at the call time-out,
     the 300 queued are put once the peer runs again; and a process ending with calls outstanding was
     aborted by omniORB ("FATAL: exception not rethrown"). Slower, costlier on the loop, and unbounded: not
     used; the sender thread stays (one thread per connector, its queue bounded by SEND_QUEUE,
     tests/corba/test_stalled_peer.py).
  2. The loop letting go of the GIL right after the hand-off: ``os.sched_yield()`` 0.066 / 0.073 ms one
     way (against 0.044 / 0.089: within the noise), ``time.sleep(0)`` 0.042 / 0.135; but the loop's cost per
     write rises from 0.006-0.013 to 0.040-0.092 (sched_yield) and 0.081-0.110 ms (sleep(0)): once it has let
     go, the loop waits for the GIL until the sender thread's put has run, as long as a synchronous put on
     the loop (0.078-0.079 ms), the wait the design refuses. Not kept.
  3. The far side: the datum is readable (OpenRTM's delivery point) 0.03-0.055 ms after the put starts
     (the decode, the lock, the backlog); the far loop sees it 0.056-0.112 ms later (the loop's wake-up and
     its GIL). The put's own thread: 17 µs median when nothing waits for the datum, 47 µs when it wakes the
     loop: ``call_soon_threadsafe``'s self-pipe write lets go of the GIL, and the woken loop takes it for its
     turn (the reply waits for it; the hop does not). Observers and listeners run on the loop (user code
     runs on the loop), so "observed" keeps that wake-up.

  Why the hop as built misses 1.5x the bare put: 1.5x the paced bare put is 0.039-0.11 ms (a round trip),
  and even a synchronous put on the loop, no hand-off at all, reaches the far put in 0.063 ms one way (both
  runs); with the decode and the backlog the datum would be readable at ~0.09 ms. In ``put_timing``'s plain
  loop, which sleeps right after the send, the sender thread reaches the far put in 0.044 / 0.089 ms, about
  what the synchronous put takes (RW8's reading; one run under load gave 0.104 against 0.065), so the hand-off
  as such is not the whole cost: in rtcpy the woken sender thread needs the GIL for the stub call and gets it
  when the writing loop's turn ends (its other components, the stats), and giving the GIL up right after the
  hand-off (2.) makes the loop wait as long as a synchronous put. "Observed" adds the far loop's wake-up
  (0.06-0.11 ms). Against OpenRTM-aist-Python 2.1.0's 0.31-0.34 ms: readable 0.148-0.204 ms is below it in
  every run; observed 0.185-0.41 ms across sessions, below it in this session's paired runs (0.260). Not
  tried: a non-blocking GIOP write of the request from the loop's own socket with the reply read by
  ``add_reader`` (it would remove the hand-off without waiting on the network, at the price of a second,
  hand-written GIOP client beside omniORB's); interleaved paired runs of the hand-off modes (each mode was
  measured in one block). Tried in earlier sessions and dropped:
  ``sys.setswitchinterval(1e-4)`` on both sides (no gain, often worse); handing the body to the sender
  thread at the loop's next turn (later: 0.083-0.127 vs 0.068 ms); the servant letting go of the GIL after
  waking the loop (within the noise, and put's reply then waited for the receiving loop's whole turn: 564 µs
  median at 0.5 ms of loop work per turn). A spinning sender thread was not tried: at 400 Hz (2.5 ms apart)
  spinning until the next write is a core burnt, and a brief spin never meets it. The p99 (0.45-10 ms,
  once 115 ms at a load average of 8; 1.1-3.9 ms in this session's runs at a load average of 3) is the
  machine's scheduling under load (other processes): paired runs of the hop alone with omniORB's 50 ms and
  rtcpy's 250 ms watch period gave the same tails (p99 0.45-0.66 ms both, at a load average of 2).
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
BASELINE = os.environ.get("BENCH_CORBA_BASELINE", "")  # another source tree (e.g. main's), measured beside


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


def _probe(stages: dict[str, list[float]]) -> Any:
    """A `cdr_transport.PROBE` that appends, for each body at one of `stages`, now − the TimedLong's stamp [ms]
    (its first 8 bytes: sec, nsec, little-endian) to that stage's list."""

    def probe(at: str, body: bytes) -> None:
        into = stages.get(at)
        if into is not None and len(body) >= 8:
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
        cdr_transport.PROBE = _probe({"taken": self.taken})

    def on_activated(self, ec_id: int) -> None:
        self.n = 0

    def on_execute(self, ec_id: int) -> None:
        self.out.write(RTC.TimedLong(_stamp(), self.n))
        self.n += 1

    def on_finalize(self) -> None:
        if self.config.out_file:
            Path(self.config.out_file).write_text(json.dumps(self.taken))


class HopReceiver(DataFlowComponent):
    """Records arrival − stamp [ms] of each datum at its InPort, observed on the loop (and, when the hop is
    across processes, at its InPortCdr servant's put: on arrival, ``put``, and readable in the backlog,
    ``stored``, OpenRTM's delivery point); writes them and emits ``done``."""

    events: ClassVar[dict[str, str]] = {"done": "the samples are taken"}
    inp = InPort(RTC.TimedLong)
    Config = _Out

    def on_initialize(self) -> None:
        from rtcpy.corba import cdr_transport

        _tune(self.config)
        self.samples: list[float] = []
        self.at_put: list[float] = []
        self.stored: list[float] = []
        cdr_transport.PROBE = _probe({"arrived": self.at_put, "stored": self.stored})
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
                got = {"hop": self.samples, "put": self.at_put, "stored": self.stored}
                Path(self.config.out_file).write_text(json.dumps(got))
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
            cwd=env.get("PYTHONPATH", str(ROOT)),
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
            cwd=env.get("PYTHONPATH", str(ROOT)),
            timeout=timeout + 30,
        )
        if last.returncode != 0:
            raise RuntimeError(f"{files[-1].name} exited {last.returncode}: {last.stderr[-2000:]}")
    finally:
        for p in procs:
            p.terminate()
            p.wait(30)


def _hop_across(d: Path, ns: str, env: dict[str, str], label: str) -> dict[str, list[float]]:
    """One hop run between two processes: the receiver's arrivals at its loop (``hop``), at its servant's
    put (``put``) and readable in its backlog (``stored``), the sender thread's taking of each body
    (``taken``), stamp → [ms], warm-up dropped. A baseline tree without the "stored" stage gives []."""
    sender = f"{{type: 'bench.corba:HopSender', config: {{out_file: '{d}/taken_{label}.json'}}}}"
    receiver = f"{{type: 'bench.corba:HopReceiver', config: {{out_file: '{d}/hop_{label}.json'}}}}"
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
    stored = got.get("stored", [])[WARMUP:]
    return {"hop": got["hop"], "put": got["put"][WARMUP:], "stored": stored, "taken": taken[WARMUP:]}


def _p99(xs: list[float]) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, round(0.99 * (len(s) - 1)))]


def _in_process(d: Path, env: dict[str, str], label: str) -> list[float]:
    one = d / f"one_{label}.yaml"
    rcv = f"{{type: 'bench.corba:HopReceiver', config: {{out_file: '{d}/inproc_{label}.json'}}}}"
    one.write_text(
        _system(
            f"hopone{label}",
            400,
            {"Snd0": "{type: 'bench.corba:HopSender'}", "Rcv0": rcv},
            ["{from: Snd0.out, to: Rcv0.inp, properties: {subscription: flush}}"],
            "",
        )
    )
    _run([one], "done", env)
    hop: list[float] = json.loads((d / f"inproc_{label}.json").read_text())["hop"]
    return hop


def _cpu(d: Path, ns: str, env: dict[str, str], label: str) -> dict[str, float]:
    """CPU [% of a core] of the TimedLongSeq[1081] sender and receiver at 40 Hz across processes, and of the
    sender alone (no connector) without and with CORBA (registered on the naming service, nothing connected)."""
    cfg = f"count: {CPU_SAMPLES}, warmup: 40"

    def sender(name: str, out: str, ns_: str) -> Path:
        f = d / f"{name}.yaml"
        comp = f"{{type: 'bench.corba:SeqSender', config: {{out_file: '{d}/{out}.json', {cfg}}}}}"
        f.write_text(_system(name, 40, {"Snd0": comp}, [], ns_))
        return f

    snd = sender(f"seqsnd{label}", f"cpu_snd_{label}", ns)
    rcv = d / f"seqrcv_{label}.yaml"
    comp = f"{{type: 'bench.corba:SeqReceiver', config: {{out_file: '{d}/cpu_rcv_{label}.json', {cfg}}}}}"
    link = f"{{from: seqsnd{label}/Snd0.out, to: Rcv0.inp, properties: {{subscription: flush}}}}"
    rcv.write_text(_system(f"seqrcv{label}", 40, {"Rcv0": comp}, [link], ns))
    _run([snd, rcv], "done", env)
    time.sleep(0.5)
    _run([sender(f"seqalone{label}", f"cpu_alone_{label}", "")], "done", env)
    _run([sender(f"seqidle{label}", f"cpu_idle_{label}", ns)], "done", env)
    out = {}
    for key in ("snd", "rcv", "alone", "idle"):
        out[key] = json.loads((d / f"cpu_{key}_{label}.json").read_text())["cpu_percent"]
    return out


def _tree(d: Path, ns: str, tree: Path, label: str) -> dict[str, Any]:
    """Every rtcpy figure of one source tree (its ``rtcpy`` and ``bench`` first on the path)."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(d / f"ctl_{label}"), PYTHONPATH=str(tree))
    across = _hop_across(d, ns, env, label)
    return {"across": across, "inproc": _in_process(d, env, label), "cpu": _cpu(d, ns, env, label)}


def run() -> None:
    from rtcpy.corba.nameserver import NameServer
    from rtcpy.corba.orb import CONNECTION_WATCH_US
    from tests.conftest import free_port
    from tests.corba import put_timing

    print("corba: one hop between rtcpy processes over corba_cdr (real processes, loopback)")
    trees = [("this", ROOT)]
    if BASELINE:
        trees.append(("base", Path(BASELINE).resolve()))
        print(f"  beside: the baseline tree {trees[1][1]} (BENCH_CORBA_BASELINE), measured in the same run")
    with tempfile.TemporaryDirectory(prefix="rtcpy-bench-corba-") as tmp, NameServer(free_port()) as names:
        d = Path(tmp)
        got = {label: _tree(d, names.endpoint, tree, label) for label, tree in trees}
        body = cdr.encode(RTC.TimedLongSeq(_stamp(), np.arange(SEQ_LEN, dtype="i4")), "little")
        bare = {
            "back to back": put_timing.measure(N),
            "paced at 400 Hz": put_timing.measure(N, rate=400.0),
            f"paced at 400 Hz, connectionWatchPeriod {CONNECTION_WATCH_US // 1000} ms": put_timing.measure(
                N, rate=400.0, watch_us=CONNECTION_WATCH_US
            ),
        }
        bare_cpu = {
            "omniORB's default connectionWatchPeriod (50 ms)": put_timing.cpu(body, 40.0, CPU_SAMPLES),
            f"rtcpy's connectionWatchPeriod ({CONNECTION_WATCH_US // 1000} ms)": put_timing.cpu(
                body, 40.0, CPU_SAMPLES, watch_us=CONNECTION_WATCH_US
            ),
        }
        # last: its AMI stubs register OpenRTM's repository ids again in this process
        handoffs = put_timing.handoff(N, rate=400.0, watch_us=CONNECTION_WATCH_US)
    _print(got, bare, bare_cpu, len(body))
    _print_handoffs(handoffs)


def _print_handoffs(handoffs: dict[str, dict[str, float]]) -> None:
    """The loop → far put segment alone, by hand-off (tests/corba/put_timing.py `handoff`)."""
    print(f"  the loop -> far put segment alone, plain processes, 12-byte bodies at 400 Hz (n={N}):")
    for mode, r in handoffs.items():
        print(
            f"    {mode:<30} one way median {r['oneway_median_us'] / 1e3:.3f} ms, p99 {r['oneway_p99_us'] / 1e3:.3f} "
            f"ms; the loop's cost per write median {r['loop_cost_median_us'] / 1e3:.3f} ms, max "
            f"{r['loop_cost_max_us'] / 1e3:.3f} ms; caller CPU {r['cpu_percent']:.2f} %"
        )


def _print(got: dict[str, Any], bare: dict[str, Any], bare_cpu: dict[str, Any], size: int) -> None:
    for label, r in got.items():
        name = "this build" if label == "this" else "baseline"
        for row, xs in (("2 processes, corba_cdr push/flush", r["across"]["hop"]), ("in process", r["inproc"])):
            print(
                f"  {name:<10} rtcpy hop, {row:<36} median {statistics.median(xs):7.3f} ms   "
                f"p99 {_p99(xs):7.3f} ms   (n={len(xs)})"
            )
    paced = bare["paced at 400 Hz"]["put_median_ms"]
    for label, b in bare.items():
        print(
            f"  bare omniORB put, same 12 bytes, {label} (call+reply): median {b['put_median_ms']:.3f} ms, "
            f"p99 {b['put_p99_ms']:.3f} ms (n={b['n']})"
        )
    for label, r in got.items():
        name = "this build" if label == "this" else "baseline"
        _print_split(name, r["across"], bare["back to back"]["put_median_ms"], paced)
    _print_cpu(got, bare_cpu, size)


def _print_split(name: str, across: dict[str, list[float]], back_to_back: float, paced: float) -> None:
    """The hop's two end points against the bare put, and its split by `cdr_transport.PROBE` (medians [ms]
    from the write). "Readable" (the far put has the datum in its backlog) is OpenRTM's comparable: an
    OpenRTM InPort has the datum in its buffer, its listeners told, when put returns; "observed" adds the
    far loop's wake-up, where rtcpy runs observers and listeners (user code runs on the loop)."""
    hop = statistics.median(across["hop"])
    taken, put = (statistics.median(across[k]) for k in ("taken", "put"))
    ends = [("observed on the far loop", across["hop"])]
    if across["stored"]:
        ends.insert(0, ("readable in the far buffer (OpenRTM's delivery point)", across["stored"]))
    for end, xs in ends:
        m = statistics.median(xs)
        print(
            f"  {name}: write -> {end}: median {m:.3f} ms, p99 {_p99(xs):.3f} ms; {m / back_to_back:.1f}x the bare "
            f"put back to back, {m / paced:.2f}x paced (OpenRTM-aist-Python 2.1.0 measured 0.31-0.34 ms)"
        )
    stored = statistics.median(across["stored"]) if across["stored"] else put
    print(
        f"  {name}: medians from the write: the sender thread takes the body {taken:.3f} ms, the far put has it "
        f"{put:.3f} ms, readable {stored:.3f} ms, the far loop {hop:.3f} ms (loop -> sender thread {taken:.3f}, "
        f"the put one way {put - taken:.3f}, decode + backlog {stored - put:.3f}, ORB thread -> far loop "
        f"{hop - stored:.3f} ms)"
    )


def _print_cpu(got: dict[str, Any], bare_cpu: dict[str, Any], size: int) -> None:
    print(f"  TimedLongSeq[{SEQ_LEN}] at 40 Hz across processes, CPU [% of a core, whole processes, n={CPU_SAMPLES}]:")
    for label, r in got.items():
        c = r["cpu"]
        name = "this build" if label == "this" else "baseline"
        print(
            f"    {name:<10} sender {c['snd']:.2f} %, receiver {c['rcv']:.2f} %; one process alone at 40 Hz "
            f"(its execution context): {c['alone']:.2f} % without CORBA, {c['idle']:.2f} % registered with no connector"
        )
    for label, b in bare_cpu.items():
        print(
            f"    bare omniORB puts of the same {size} bytes at 40 Hz, plain processes, {label}: "
            f"sender {b['sender_percent']:.2f} %, receiver {b['receiver_percent']:.2f} %"
        )
