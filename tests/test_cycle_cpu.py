"""Issue 13 (helper V7): the cycle's hot paths do less work for the same answers. Each cheaper path is compared
with the path it replaces on random inputs, bit for bit, and its work is counted (numpy passes, loop rounds),
never timed."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rtcpy_components.obstacle_monitor as om
from rtcpy_components.geometry import free_arc_length, free_arc_length_radii
from rtcpy_idl.iis import State

circles = st.integers(0, 60).flatmap(
    lambda n: st.tuples(
        st.lists(st.floats(-4, 4), min_size=n, max_size=n),
        st.lists(st.floats(-4, 4), min_size=n, max_size=n),
        st.lists(st.floats(0.0, 0.4), min_size=n, max_size=n),
    )
)
speeds = st.one_of(st.floats(-1.5, 1.5), st.sampled_from([0.0, 1e-10, -1e-10, 1e-7]))
turns = st.one_of(st.floats(-3, 3), st.sampled_from([0.0, 5.0, -5.0]))
radii = st.lists(st.floats(0.0, 0.8), min_size=1, max_size=4)


def same(a: float, b: float) -> bool:
    return a == b or (math.isnan(a) and math.isnan(b))


@settings(max_examples=400, deadline=None)
@given(obs=circles, vx=speeds, va=turns, bodies=radii, horizon=st.sampled_from([math.inf, 0.5, 3.0, 30.0]))
def test_radii_in_one_pass_are_one_call_per_radius_bit_for_bit(obs, vx, va, bodies, horizon) -> None:
    obstacles = np.array(obs, dtype=float).T.reshape(-1, 3) if obs[0] else np.zeros((0, 3))
    batch = free_arc_length_radii(vx, va, obstacles, tuple(bodies), horizon)
    single = [free_arc_length(vx, va, obstacles, b, horizon) for b in bodies]
    assert len(batch) == len(single)
    assert all(same(a, b) for a, b in zip(batch, single, strict=True)), (batch, single)


P = dict(body_radius=0.25, acceleration=0.5, space=0.5, interval_length=0.3, waittime=0.2, obstacle_timeout=0.5)


class Seed(om.MonitorStateMachine):
    """The machine as it was: one `free_arc_length` call per radius, each where its rule asks for it."""

    def _free_lengths(self, vx: float, va: float, obstacles: np.ndarray, avoiding: bool) -> Any:
        inf = float("inf")
        return (free_arc_length(vx, va, obstacles, self.body_radius) if len(obstacles) else inf), None, None


@settings(max_examples=150, deadline=None)
@given(
    scenes=st.lists(st.tuples(circles, st.floats(-0.6, 0.6), st.floats(-1.5, 1.5)), min_size=1, max_size=12),
    keep=st.sampled_from([0.0, 0.15, 0.6]),
)
def test_the_monitor_decides_as_with_one_call_per_radius(scenes, keep) -> None:
    """Random sequences of scenes and commands (AVOID reached through waittime 0.2 s): the same decisions and
    s_free, step by step."""
    fast, seed = om.MonitorStateMachine(**P, keep_clear=keep), Seed(**P, keep_clear=keep)
    for i, (obs, vx, va) in enumerate(scenes):
        obstacles = np.array(obs, dtype=float).T.reshape(-1, 3) if obs[0] else np.zeros((0, 3))
        t = 0.15 * i
        a, b = fast.step(t, (vx, va), obstacles, t, t), seed.step(t, (vx, va), obstacles, t, t)
        assert a == b and same(fast.s_free, seed.s_free)


def test_a_step_makes_one_pass_over_the_obstacles(monkeypatch: pytest.MonkeyPatch) -> None:
    """Running with keep_clear, and in AVOID with a forward command: one batched pass, no single-radius call
    (before: two, then three `free_arc_length` calls a cycle)."""
    calls = {"batch": 0, "single": 0}
    real_batch, real_single = om.free_arc_length_radii, om.free_arc_length

    def batch(*a: Any, **k: Any) -> Any:
        calls["batch"] += 1
        return real_batch(*a, **k)

    def single(*a: Any, **k: Any) -> Any:
        calls["single"] += 1
        return real_single(*a, **k)

    monkeypatch.setattr(om, "free_arc_length_radii", batch)
    monkeypatch.setattr(om, "free_arc_length", single)
    m = om.MonitorStateMachine(**P, keep_clear=0.15)
    box = {t: np.array([[0.8 + t * 1e-6, 0.0, 0.05]]) for t in (0.0, 0.1, 0.3, 0.4)}  # moved: no step reuses one
    states = [m.step(t, (0.5, 0.0), box[t], t, t).state for t in (0.0, 0.1, 0.3)]
    assert states == [State.STOP, State.WAITING, State.AVOID]
    assert m.step(0.4, (0.5, 0.0), box[0.4], 0.4, 0.4).state is State.AVOID
    assert calls == {"batch": 4, "single": 0}


def test_the_virtual_loop_polls_the_selector_once_per_jump_not_per_round(tmp_path, monkeypatch) -> None:
    """The default system for 5 virtual seconds (200 cycles) through `rtcpy run`: the loop's rounds and its real
    polls (epoll_wait) counted. Before: 7 rounds a cycle, each polling the selector; the URG reader yielded once
    more after every scan (sleep(0)) though its reader was drained. Now at most 6 rounds and 3 polls a cycle
    (the jumps, and every 16th round with callbacks ready)."""
    import asyncio.base_events as base_events
    import os
    import selectors

    from rtcpy.cli import main

    counts = {"rounds": 0, "polls": 0}
    run_once, select = base_events.BaseEventLoop._run_once, selectors.DefaultSelector.select  # type: ignore[attr-defined]

    def counted_round(self: Any) -> Any:
        counts["rounds"] += 1
        return run_once(self)

    def counted_poll(self: Any, timeout: Any = None) -> Any:
        counts["polls"] += 1
        return select(self, timeout)

    monkeypatch.setattr(base_events.BaseEventLoop, "_run_once", counted_round)
    monkeypatch.setattr(selectors.DefaultSelector, "select", counted_poll)
    monkeypatch.setenv("RTCPY_CONTROL_DIR", str(tmp_path / "ctl"))
    device = f"mem:{tmp_path.name}"
    root = os.path.join(os.path.dirname(__file__), "..")
    args = ["run", os.path.join(root, "systems", "avoid.yaml"), "--headless", "--clock", "virtual", "--duration", "5",
            "--set", f"Simulator0.urg_device={device}", "--set", f"LRFCapture_URG0.device_port={device}"]  # fmt: skip
    assert main(args) == 0
    cycles = 200
    assert counts["rounds"] <= 6.1 * cycles, counts
    assert counts["polls"] <= 3 * cycles, counts
