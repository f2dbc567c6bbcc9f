"""The summary table of `python -m bench`: each figure of issue 13, its reference (measured in the same run, or
quoted from the issue where it cannot run here), the figure now and the target, and whether it is met."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

Figures = dict[str, float]


@dataclass(frozen=True)
class Row:
    figure: str
    needs: tuple[str, ...]  # the figures the row reads
    now: Callable[[Figures], str]
    reference: Callable[[Figures], str]
    target: str
    met: Callable[[Figures], bool]
    measured: Callable[[Figures], bool] = lambda f: True  # False: `now` says why not, and it is neither met nor not


_KINDS = ("mean_ms", "p99_ms", "cpu_pct")


def _needs(rate: str, *prefixes: str) -> tuple[str, ...]:
    """The figures a deadline row reads: the context's, the bare loop's, the floors', and `prefixes`'."""
    base = tuple(f"{p}_{rate}" for p in ("ec", "bare", "floor", "loop_timerfd"))
    return tuple(f"{p}_{k}" for p in base + prefixes for k in _KINDS)


def _ms(f: Figures, prefix: str) -> str:
    return f"mean {f[f'{prefix}_mean_ms']:.3f}, p99 {f[f'{prefix}_p99_ms']:.3f} ms"


def _cpu_cost(f: Figures, prefix: str) -> float:
    """What a run costs in CPU [% of a core]: its process's, plus the machine's idle polling where measured. A
    PM QoS request (cpu_dma_latency 0) makes every idle CPU poll: CPU the machine spends for the run although
    /proc/stat counts it idle (RW8). poll_pct is a share of every CPU's time, hence × the CPU count."""
    return f[f"{prefix}_cpu_pct"] + f.get(f"{prefix}_machine_poll_pct", 0.0) * (os.cpu_count() or 1)


def _cpu_met(f: Figures, prefix: str, rate: str) -> bool:
    return _cpu_cost(f, prefix) <= _cpu_cost(f, f"bare_{rate}")


def _deadline_met(f: Figures, prefix: str, rate: str) -> bool:
    """The target: p99 ≤ 0.3 ms, mean ≤ 0.1 ms, at no more CPU per second than the bare loop."""
    return f[f"{prefix}_p99_ms"] <= 0.3 and f[f"{prefix}_mean_ms"] <= 0.1 and _cpu_met(f, prefix, rate)


def _floor(f: Figures, rate: str) -> str:
    """What limits the row: the kernel's own wake-up on this machine, and a bare loop on the same timerfd."""
    return (
        f"kernel floor, a thread woken at the deadline (the better of clock_nanosleep ABSTIME and a timerfd read): "
        f"{_ms(f, f'floor_{rate}')}; a bare loop reading a timerfd: {_ms(f, f'loop_timerfd_{rate}')}"
    )


def _deadlines(rate: str) -> Row:
    return Row(
        f"{rate} periodic context, lateness after the deadline (default scheduling)",
        _needs(rate),
        lambda f: (
            f"{_ms(f, f'ec_{rate}')}; CPU {f[f'ec_{rate}_cpu_pct']:.1f} % of a core"
            + (f"; rtcpy's own part, timer read → on_execute: mean {f[f'ec_{rate}_own_mean_ms']:.3f}, p99 "
               f"{f[f'ec_{rate}_own_p99_ms']:.3f} ms" if f"ec_{rate}_own_mean_ms" in f else "")
        ),
        lambda f: (
            f"bare asyncio loop: {_ms(f, f'bare_{rate}')}; CPU {f[f'bare_{rate}_cpu_pct']:.1f} % of a core; "
            + _floor(f, rate)
            + ("; OpenRTM-aist-Python (issue): mean 120–150 ms after 30 s, +8–10 ms/s" if rate == "40Hz" else "")
        ),
        "p99 ≤ 0.3 ms, mean ≤ 0.1 ms, CPU ≤ the bare loop's",
        lambda f: _deadline_met(f, f"ec_{rate}", rate),
    )


def _refused(f: Figures) -> str:
    """Why the SCHED_FIFO runs were not measured: the system refused SCHED_FIFO (they ran at normal priority)."""
    why = os.strerror(int(f["fifo_refused_errno"])) if "fifo_refused_errno" in f else "by the system"
    return (
        f"not measured: refused ({why}; SCHED_FIFO at priority 50 needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO of "
        f"at least 50, and a real-time budget in containers)"
    )


def _fifo_measured(rate: str) -> Callable[[Figures], bool]:
    return lambda f: all(f"{p}_{k}" in f for p in (f"ec_{rate}_fifo", f"load_ec_{rate}_fifo") for k in _KINDS)


def _deadlines_fifo(rate: str) -> Row:
    measured = _fifo_measured(rate)
    return Row(
        f"{rate} periodic context with the opt-in exec_cxt.periodic.priority 50 (SCHED_FIFO)",
        _needs(rate, f"load_ec_{rate}"),
        lambda f: (
            f"{_ms(f, f'ec_{rate}_fifo')}, CPU {f[f'ec_{rate}_fifo_cpu_pct']:.1f} % of a core; under the bench's "
            f"load (a busy process per core): {_ms(f, f'load_ec_{rate}_fifo')} (default scheduling: "
            f"{_ms(f, f'load_ec_{rate}')})"
            if measured(f)
            else _refused(f)
        ),
        lambda f: (
            (f"kernel floor for a real-time thread, a timerfd read at priority 50: {_ms(f, f'floor_{rate}_fifo')}; "
             if f"floor_{rate}_fifo_mean_ms" in f else "")
            + _floor(f, rate)
        ),
        "p99 ≤ 0.3 ms, mean ≤ 0.1 ms, CPU ≤ the bare loop's (without the bench's load)",
        lambda f: measured(f) and _deadline_met(f, f"ec_{rate}_fifo", rate),
        measured,
    )


def _machine(f: Figures, prefix: str) -> str:
    """The machine's CPU over the run: /proc/stat's busy share and cpuidle's idle polling share of every CPU."""
    if f"{prefix}_machine_busy_pct" not in f:
        return ""
    return (f"; machine: busy {f[f'{prefix}_machine_busy_pct']:.1f} %, idle polling "
            f"{f[f'{prefix}_machine_poll_pct']:.1f} % of its CPUs' time")  # fmt: skip


#: the opt-in wake-up options of the bench (bench/framework.py): figure prefix → what it is
OPTIONS = {
    "dma": "cpu_dma_latency 0 (PM QoS: no CPU halts)",
    "spin100": "spin_us 100 (the last 100 µs busy)",
    "spin500": "spin_us 500 (the last 500 µs busy)",
    "fifo": "priority 50 (SCHED_FIFO)",
    "fifo_spin100": "priority 50 + spin_us 100 (SCHED_FIFO and the last 100 µs busy)",
}


def _option_measured(rate: str, option: str) -> Callable[[Figures], bool]:
    return lambda f: all(f"ec_{rate}_{option}_{k}" in f for k in _KINDS)


def _deadlines_option(rate: str, option: str) -> Row:
    """A wake-up option's row: its lateness, the process's CPU and the machine's, and under the load if run."""
    measured, p = _option_measured(rate, option), f"ec_{rate}_{option}"

    def now(f: Figures) -> str:
        if not measured(f):
            return "not measured: refused (see the bench's lines: /dev/cpu_dma_latency or SCHED_FIFO not permitted)"
        loaded = f"load_ec_{rate}_{option}"
        return (
            f"{_ms(f, p)}; CPU {f[f'{p}_cpu_pct']:.1f} % of a core" + _machine(f, p)
            + (f"; under the bench's load: {_ms(f, loaded)}" if f"{loaded}_mean_ms" in f else "")
        )  # fmt: skip

    return Row(
        f"{rate} periodic context with the opt-in {OPTIONS[option]}",
        _needs(rate),
        now,
        lambda f: (
            f"default context: {_ms(f, f'ec_{rate}')}, CPU {f[f'ec_{rate}_cpu_pct']:.1f} %" + _machine(f, f"ec_{rate}")
            + (f"; kernel floor with the request held: {_ms(f, f'floor_{rate}_dma')}" + _machine(f, f"floor_{rate}_dma")
               if option == "dma" and f"floor_{rate}_dma_mean_ms" in f else "")
        ),
        "p99 ≤ 0.3 ms, mean ≤ 0.1 ms, CPU ≤ the bare loop's",
        lambda f: measured(f) and _deadline_met(f, p, rate),
        measured,
    )


def _which(f: Figures, rate: str) -> str:
    """Which run meets which figure of the deadline target (mean, p99, CPU), each option in turn."""
    parts = []
    for option, label in {"": "default", **OPTIONS}.items():
        p = f"ec_{rate}_{option}".rstrip("_")
        if f"{p}_mean_ms" not in f:
            continue
        ok = [name for name, good in (("mean", f[f"{p}_mean_ms"] <= 0.1), ("p99", f[f"{p}_p99_ms"] <= 0.3),
              ("CPU", _cpu_met(f, p, rate))) if good]  # fmt: skip
        parts.append(f"{label.split(' (')[0]}: {'+'.join(ok) or 'none'}")
    return "; ".join(parts)


def _deadlines_which(rate: str) -> Row:
    """The one row that says which option meets which figure, or that none meets all, and what limits it."""
    options = tuple(f"ec_{rate}_{o}" for o in ("dma", "spin100", "spin500", "fifo", "fifo_spin100"))

    def met(f: Figures) -> bool:
        return any(_deadline_met(f, p, rate) for p in (f"ec_{rate}", *options) if f"{p}_mean_ms" in f)

    return Row(
        f"{rate} periodic context: which run meets which figure of the deadline target",
        _needs(rate),
        lambda f: _which(f, rate),
        lambda f: (
            _floor(f, rate) + (f"; with cpu_dma_latency 0 held: {_ms(f, f'floor_{rate}_dma')}"
                               if f"floor_{rate}_dma_mean_ms" in f else "")
            + " (what limits the default: a CPU to run on when the machine is busy, which only SCHED_FIFO gets at "
            "once, and a halted vCPU's return when it idles, which the busy wait hides and the PM QoS request "
            "prevents; both buy lateness with CPU, the process's or the machine's)"
        ),
        "one run meeting p99 ≤ 0.3 ms, mean ≤ 0.1 ms and CPU ≤ the bare loop's",
        met,
    )


ROWS = [
    _deadlines("40Hz"),
    _deadlines_fifo("40Hz"),
    _deadlines_option("40Hz", "dma"),
    _deadlines_option("40Hz", "spin100"),
    _deadlines_option("40Hz", "spin500"),
    _deadlines_option("40Hz", "fifo_spin100"),
    _deadlines_which("40Hz"),
    _deadlines("1000Hz"),
    _deadlines_fifo("1000Hz"),
    _deadlines_option("1000Hz", "dma"),
    _deadlines_option("1000Hz", "spin100"),
    _deadlines_option("1000Hz", "spin500"),
    _deadlines_option("1000Hz", "fifo_spin100"),
    _deadlines_which("1000Hz"),
    Row(
        "choose_velocity, 400 samples, 3 s, every scene class",
        ("dwa_worst_ms", "dwa_least_ratio"),
        lambda f: f"worst {f['dwa_worst_ms']:.3f} ms; at least {f['dwa_least_ratio']:.0f}× the loop DWA",
        lambda f: "the loop DWA (same run); 0.87 ms / 5.3 ms on three walls before (issue)",
        "≤ 1 ms on every class, ≥ 300× the loop DWA",
        lambda f: f["dwa_worst_ms"] <= 1.0 and f["dwa_least_ratio"] >= 300,
    ),
    Row(
        "default world to the goal, --clock virtual",
        ("virtual_speedup", "virtual_cycle_cpu_ms"),
        lambda f: f"{f['virtual_speedup']:.1f}× real time; {f['virtual_cycle_cpu_ms']:.3f} ms CPU a cycle",
        lambda f: "12.2× before (issue)",
        "≥ 50×, ≤ 0.5 ms CPU per 25 ms cycle",
        lambda f: f["virtual_speedup"] >= 50 and f["virtual_cycle_cpu_ms"] <= 0.5,
    ),
    Row(
        "make run in real time (headless), start-up included",
        ("rt_core_percent", "ready_s"),
        lambda f: f"{f['rt_core_percent']:.1f} % of a core; control socket answering after {f['ready_s']:.2f} s",
        lambda f: "19.3 % before (issue)",
        "≤ 10 % of a core, ready in ≤ 1 s",
        lambda f: f["rt_core_percent"] <= 10 and f["ready_s"] <= 1.0,
    ),
    Row(
        "a control verb (rtcpy ls), wall",
        ("verb_ms",),
        lambda f: f"{f['verb_ms']:.0f} ms",
        lambda f: "0.64 s before (issue)",
        "≤ 150 ms",
        lambda f: f["verb_ms"] <= 150,
    ),
]


def summary(figures: Figures) -> None:
    """Print the rows whose figures were measured in this run."""
    rows = [r for r in ROWS if all(k in figures for k in r.needs)]
    if not rows:
        return
    print("summary (issue 13): now, reference and target of each figure measured in this run")
    for r in rows:
        print(f"  {r.figure}")
        verdict = "not measured" if not r.measured(figures) else "met" if r.met(figures) else "NOT met"
        print(f"      now        {r.now(figures)}   [{verdict}]")
        print(f"      reference  {r.reference(figures)}")
        print(f"      target     {r.target}")
