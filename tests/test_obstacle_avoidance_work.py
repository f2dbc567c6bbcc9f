"""ObstacleAvoidance's work per call (issue 13): counted in geometry calls, never timed; and the shortcuts that
cut it give the answers of the plain way, on random cluttered scenes."""

from __future__ import annotations

import math
from typing import Any
from unittest import mock

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import rtcpy_components.geometry as geometry
import rtcpy_components.obstacle_avoidance as oa


def geometry_calls(obstacles: np.ndarray, p: oa.AvoidanceParams, last: tuple[float, float]) -> dict[str, int]:
    """How many batches of arcs and of rays one plan_velocity call hands the geometry."""
    calls = {"arcs": 0, "rays": 0}
    real_arcs, real_rays = oa.free_arc_lengths, oa.free_ray_lengths

    def arcs(*args: Any) -> np.ndarray:
        calls["arcs"] += 1
        return real_arcs(*args)

    def rays(*args: Any) -> np.ndarray:
        calls["rays"] += 1
        return real_rays(*args)

    with mock.patch.object(oa, "free_arc_lengths", arcs), mock.patch.object(oa, "free_ray_lengths", rays):
        oa.plan_velocity(0.4, 0.0, obstacles, p, last=last, dt=0.025)
    return calls


def test_each_bench_scene_costs_few_batches_of_arcs() -> None:
    """Every call of the geometry costs its fixed part (a few dozen array operations) whatever its size, so the
    planner hands it few batches: on each scene class of bench/dwa.py from standstill at most two batches of
    arcs (the probes with room, then every probe with the body at once, all floored at half speed, with the
    own arcs of the first candidates) and one of rays; moving, at most three (the probes with room, the body's
    best candidate alone, the others). Before: three batches from standstill on the walls and the dense field
    (the body's probes and own arcs apart, then the probes again)."""
    from bench import dwa

    for name, obstacles in dwa.scenes().items():
        for last, most in ((dwa.LAST, 3), ((0.0, 0.0), 2)):
            calls = geometry_calls(obstacles, dwa.P, last)
            assert calls["arcs"] <= most and calls["rays"] <= 1, (name, last, calls)


def test_moving_the_body_judges_the_best_candidate_alone_first() -> None:
    """Moving (every probe its own arc) among the bench's three walls, where no pair is open with room and the
    best one is with the body, the body's first batch is one arc, the best candidate, and it is open: the plan
    takes no other batch at that radius (issue 13: one arc takes the geometry's one-arc path; before, the first
    batch held 16 arcs). (The other scenes' plans are "arc" or "room": no body tier.)"""
    from bench import dwa

    sizes: list[int] = []
    real = oa.free_arc_lengths

    def arcs(vx: np.ndarray, *args: Any) -> np.ndarray:
        sizes.append(np.size(vx))
        return real(vx, *args)

    with mock.patch.object(oa, "free_arc_lengths", arcs):
        plan = oa.plan_velocity(0.4, 0.0, dwa.scenes()["three walls"], dwa.P, last=dwa.LAST, dt=dwa.DT)
    assert plan.kind == "tight" and sizes == [dwa.P.speed_samples * dwa.P.turn_samples + 1, 1], (plan, sizes)


@st.composite
def cluttered(draw: st.DrawFn) -> tuple[np.ndarray, oa.AvoidanceParams, tuple[float, float], float, float]:
    """A scene of walls, a corridor or a random field (up to 1,500 circles, some overlapping the room or the
    body), parameters within the Config's bounds, a window's origin and a command."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(1, 1500))
    kind = draw(st.sampled_from(["field", "walls", "corridor"]))
    a = rng.uniform(-2.3, 2.3, n)
    if kind == "field":
        r = rng.uniform(0.05, 3.0, n)
    elif kind == "walls":  # close ahead and on both sides
        r = draw(st.floats(0.3, 1.5)) / np.maximum(np.abs(np.cos(a)), 0.3)
    else:  # a corridor: walls along x at ±half
        r = draw(st.floats(0.2, 1.0)) / np.maximum(np.abs(np.sin(a)), 0.1)
    obstacles = np.column_stack((r * np.cos(a), r * np.sin(a), rng.uniform(0.001, 0.1, n)))
    max_speed = draw(st.floats(0.1, 1.0))
    p = oa.AvoidanceParams(
        body_radius=draw(st.floats(0.05, 0.4)),
        speed_weight=draw(st.floats(0, 1)),
        turn_weight=draw(st.floats(0, 1)),
        length_weight=draw(st.floats(0, 1)),
        interval_length=draw(st.floats(0.05, 0.5)),
        space=draw(st.floats(0, 0.5)),
        acceleration=draw(st.floats(0.05, 1.0)),
        max_speed=max_speed,
        max_turn_rate=draw(st.floats(0.2, 2.0)),
        turn_acceleration=draw(st.floats(0.5, 5.0)),
        predict_time=draw(st.floats(0.5, 5.0)),
        speed_samples=draw(st.integers(2, oa.MAX_SAMPLES)),
        turn_samples=draw(st.integers(2, oa.MAX_SAMPLES)),
    )
    last = (draw(st.sampled_from([0.0, max_speed / 4, max_speed * 0.7])), draw(st.floats(-1, 1)))
    return obstacles, p, last, draw(st.floats(-0.1, 1.0)), draw(st.floats(-2, 2))


@settings(max_examples=60, deadline=None)
@given(case=cluttered(), escaping=st.booleans(), keep_room=st.booleans())
def test_the_plan_is_that_of_every_pair_computed(case, escaping, keep_room) -> None:
    """The planner's shortcuts (the pruned geometry, probes and own arcs judged in one batch, repeats judged
    once, what depends on the parameters alone computed once) change no plan: with the geometry computing
    every (arc, obstacle) pair of every batch the plan is the same, to the last bit."""
    obstacles, p, last, vx, va = case
    kw: dict[str, Any] = {"last": last, "dt": 0.025, "escaping": escaping, "keep_room": keep_room}
    fast = oa.plan_velocity(vx, va, obstacles, p, **kw)
    with (
        mock.patch.object(geometry, "_DENSE", 10**12),  # every (arc, obstacle) pair
        mock.patch.object(  # every arc of every batch, repeats and all
            oa, "_distinct_free", lambda v, w, o, r, floor_v=None: geometry.free_arc_lengths(v, w, o, r)
        ),
        mock.patch.object(oa, "FEW_ARCS", 0),  # probes and own arcs in separate calls
        mock.patch.object(oa, "_window_reach", oa._window_reach.__wrapped__),  # nothing cached
    ):
        plain = oa.plan_velocity(vx, va, obstacles, p, **kw)
    assert fast == plain


@settings(max_examples=60, deadline=None)
@given(case=cluttered(), batches=st.sampled_from([(), (16,), (1, 15), (3, 5, 7)]))
def test_the_batches_change_no_plan(case, batches) -> None:
    """`_best_open` stops at the first batch that holds an open pair, so how the candidates are cut into batches
    (BATCHES) is a matter of cost alone: every cut gives the plan of the shipped one, to the last bit."""
    obstacles, p, last, vx, va = case
    shipped = oa.plan_velocity(vx, va, obstacles, p, last=last, dt=0.025)
    with mock.patch.object(oa, "BATCHES", batches):
        assert oa.plan_velocity(vx, va, obstacles, p, last=last, dt=0.025) == shipped


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 1500),
    rho_max=st.floats(1e-3, 12.0),
    beta=st.floats(1e-4, 2 * math.pi + 12.0),
    wide=st.booleans(),
)
def test_the_merge_counts_the_cells_it_keys(seed, n, rho_max, beta, wide) -> None:
    """A merge pass counts the occupied cells without sorting (a table of flags over the keys' bound), and the
    bound `_cell_keys` gives without a reduction holds every key, φ = 2π and ρ = ρmax among them: the count is
    that of the distinct keys, by the table and by the sort (COUNT_TABLE 0) alike."""
    rng = np.random.default_rng(seed)
    polar = np.vstack((rng.uniform(0.0, rho_max, n), rng.uniform(0.0, 2 * math.pi, n)))
    polar[:, 0] = rho_max, 2 * math.pi  # the largest ρ and φ there are
    key, span = oa._cell_keys(polar, rho_max, beta)
    assert key.min() >= 0 and key.max() < span
    with mock.patch.object(oa, "COUNT_TABLE", 0 if wide else oa.COUNT_TABLE):
        assert oa._occupied_cells(key, span) == np.unique(key).size


@settings(max_examples=80, deadline=None)
@given(case=cluttered(), tight=st.booleans())
def test_probes_and_own_arcs_in_one_batch_answer_as_two(case, tight) -> None:
    """`_probes_and_own_arcs` judges a batch's probes and, below half speed, their own arcs in one call of the
    geometry (with every probe of the window when they are all floored at half speed): each pair is open
    exactly when its probe is admissible in a call of the probes alone and its own arc in a call of its own
    (the batches of before), and the probes' free lengths it returns say the same of every pair."""
    obstacles, p, last, vx, va = case
    obstacles = oa.bounded_obstacles(obstacles, body_radius=p.body_radius, speed_samples=p.speed_samples,
                                     turn_samples=p.turn_samples, reach=oa.call_reach(max(vx, 0.0), p))  # fmt: skip
    if obstacles is None or len(obstacles) > oa.MAX_NEAREST:
        return
    window = oa._Window(max(vx, 0.0), va, obstacles, p, last, 0.025)
    radius = p.body_radius if tight else p.margin
    forward = np.flatnonzero(window.v > 0)
    idx = forward[np.argsort(-window.score[forward], kind="stable")][:16]
    if idx.size == 0:
        return
    floored = bool(window.probe.max() == p.max_speed / 2)
    ok, s_probe = oa._probes_and_own_arcs(window, idx, radius, floored)
    probe_need, own_need = window.probe_need, window.own_need
    alone = probe_need[idx] <= oa._body_free(window, window.probe[idx], window.w[idx], radius, probe_need[idx])
    for k, i in enumerate(idx):
        expected = bool(alone[k])
        if window.probe[i] != window.v[i]:
            own = oa._body_free(window, window.v[i : i + 1], window.w[i : i + 1], radius, own_need[i : i + 1])
            expected &= bool(own_need[i] <= own[0])
        assert bool(ok[k]) == expected, (k, i)
    if floored:
        assert s_probe is not None
        every = probe_need <= oa._body_free(window, window.probe, window.w, radius, probe_need)
        np.testing.assert_array_equal(probe_need <= s_probe, every)
    else:
        assert s_probe is None
    assert math.isfinite(float(window.score.max()))
