from __future__ import annotations

import time
from collections.abc import Callable


def best_of(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """The best mean CPU time [s] of this thread over `number` calls, over `repeat` rounds (the least disturbed
    round). CPU time, not wall time: on a shared machine the wall clock also counts the other processes' turns."""
    best = float("inf")
    for _ in range(repeat):
        t = time.thread_time()
        for _ in range(number):
            fn()
        best = min(best, (time.thread_time() - t) / number)
    return best


def row(name: str, ours: float, ref: float, unit: str = "µs", scale: float = 1e6) -> None:
    print(
        f"  {name:<46} ours {ours * scale:10.2f} {unit}   reference {ref * scale:10.2f} {unit}   "
        f"ratio ours/ref {ours / ref:6.2f}  (ref/ours {ref / ours:7.1f}×)"
    )
