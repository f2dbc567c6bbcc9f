from __future__ import annotations

import time
from collections.abc import Callable


def best_of(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """The best mean time [s] of `number` calls, over `repeat` rounds (the least disturbed round)."""
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best


def row(name: str, ours: float, ref: float, unit: str = "µs", scale: float = 1e6) -> None:
    print(
        f"  {name:<46} ours {ours * scale:10.2f} {unit}   reference {ref * scale:10.2f} {unit}   "
        f"ratio ours/ref {ours / ref:6.2f}  (ref/ours {ref / ours:7.1f}×)"
    )
