"""The pruned search of rtcpy_components.geometry against every (arc, obstacle) pair, on the scenes that make pruning
hard: scans of walls close ahead and on both sides, of a corridor narrower than three body widths, a dense field of
1,081 points within 2 m; windows of a moving robot and of one starting from standstill (tight turning circles);
with and without a horizon. And the work it does there, counted in pairs."""

from __future__ import annotations

import math
from typing import Any
from unittest import mock

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import rtcpy_components.geometry as geometry
import rtcpy_components.obstacle_avoidance as oa
from rtcpy_components.geometry import free_arc_lengths
from rtcpy_components.obstacle_avoidance import dynamic_window

BEAMS = (np.arange(1081) - 540) * (2 * np.pi / 1440)  # a UTM-30LX scan, 0.25° steps over 270°


def reference_lengths(vx: np.ndarray, va: np.ndarray, obs: np.ndarray, body: float) -> np.ndarray:
    """Every pair, by the turning circle's geometry (angles about its centre, independent of the module's
    tangent-half-angle form): contact for |φ − φ_O| < β, β from the law of cosines, s = ρ(φ_O − β)."""
    out = np.full(vx.shape, np.inf)
    big_r = body + obs[:, 2]
    q = obs[:, 0] ** 2 + obs[:, 1] ** 2
    if (q <= big_r**2).any():
        return np.zeros(vx.shape)
    for k, (v, w) in enumerate(zip(vx, va, strict=True)):
        if abs(v) < 1e-9 or abs(w) / 1e6 > abs(v):
            continue  # pure rotation
        sign = -1.0 if v < 0 else 1.0
        kappa = w * sign / abs(v)
        x, y = obs[:, 0] * sign, obs[:, 1]
        if abs(kappa) < 1e-12:
            half = np.sqrt(np.maximum(big_r**2 - y**2, 0))
            s = np.where((big_r**2 > y**2) & (x + half >= 0), np.maximum(x - half, 0), np.inf)
        else:
            kap, ys = abs(kappa), y * np.sign(kappa)
            dk = np.sqrt((x * kap) ** 2 + (1 - ys * kap) ** 2)  # |O − C|·κ, C = (0, 1/κ)
            g = (q * kap - 2 * ys) / (dk + 1)  # |O − C| − ρ, written to keep precision
            one_minus_c = (big_r**2 - g * g) * kap * kap / (2 * dk)  # 1 − cos β
            with np.errstate(invalid="ignore"):
                beta = 2 * np.arcsin(np.sqrt(np.minimum(one_minus_c / 2, 1.0)))
            phi = np.mod(np.arctan2(x * kap, 1 - ys * kap), 2 * np.pi)
            s = np.where(one_minus_c > 0, np.mod(phi - beta, 2 * np.pi) / kap, np.inf)
        out[k] = s.min()
    return out


def scan_of(walls: list[tuple[float, float, float, float]], radius: float = 0.05) -> np.ndarray:
    """The points a scan from the origin sees on the segments (x1, y1, x2, y2), as obstacle circles."""
    d = np.full(BEAMS.size, 60.0)
    bx, by = np.cos(BEAMS), np.sin(BEAMS)
    for x1, y1, x2, y2 in walls:
        ex, ey = x2 - x1, y2 - y1
        den = bx * ey - by * ex
        with np.errstate(divide="ignore", invalid="ignore"):
            s, u = (x1 * ey - y1 * ex) / den, (x1 * by - y1 * bx) / den
        d = np.where((np.abs(den) > 1e-12) & (s > 0) & (u >= 0) & (u <= 1), np.minimum(d, s), d)
    return np.column_stack((d * bx, d * by, np.full(BEAMS.size, radius)))


@st.composite
def cluttered_scenes(draw: st.DrawFn) -> tuple[np.ndarray, float]:
    body = draw(st.floats(0.15, 0.4))
    kind = draw(st.sampled_from(["three walls", "narrow corridor", "dense field"]))
    if kind == "three walls":
        ahead, side = draw(st.floats(body + 0.3, 2.5)), draw(st.floats(body + 0.06, 1.5))
        obs = scan_of([(ahead, -5, ahead, 5), (-5, side, ahead, side), (-5, -side, ahead, -side)])
    elif kind == "narrow corridor":
        half = draw(st.floats(body + 0.06, 3 * body))  # narrower than 3 body widths
        box = draw(st.floats(0.8, 3.0))
        walls = [(-3, half, 30, half), (-3, -half, 30, -half), (box, -0.2, box, half), (box, -0.2, box + 0.4, -0.2)]
        obs = scan_of(walls)
    else:
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        r, a = 2 * np.sqrt(rng.uniform(size=1081)), rng.uniform(-np.pi, np.pi, 1081)
        obs = np.column_stack((r * np.cos(a), r * np.sin(a), np.full(1081, 0.05)))
    return obs[np.hypot(obs[:, 0], obs[:, 1]) - obs[:, 2] > body + 1e-3], body


@st.composite
def windows(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray]:
    """The 20 × 20 grid ObstacleAvoidance searches (a moving robot or one starting from standstill), or arcs of
    any direction and curvature."""
    if draw(st.booleans()):
        last = (draw(st.sampled_from([0.0, 0.01, 0.35])), draw(st.floats(-1, 1)))
        lo_v, hi_v, lo_w, hi_w = dynamic_window(
            last, 0.025, acceleration=0.5, turn_acceleration=3.0, max_speed=0.4, max_turn_rate=1.0
        )
        v, w = (a.ravel() for a in np.meshgrid(np.linspace(lo_v, hi_v, 20), np.linspace(lo_w, hi_w, 20), indexing="ij"))
        return np.where(v < 1e-9, 0.2, v), w
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    v = rng.uniform(-0.5, 0.5, 300) * rng.choice([1.0, 1e-2], 300)
    return v, rng.uniform(-1.5, 1.5, 300) * rng.choice([1.0, 0.0, 1e-7], 300)


@settings(max_examples=40, deadline=None)
@given(scene=cluttered_scenes(), window=windows(), horizon=st.one_of(st.just(math.inf), st.floats(0.05, 4.0)))
def test_the_pruned_search_finds_the_first_contact_of_every_pair(scene, window, horizon) -> None:
    obs, body = scene
    v, w = window
    every = reference_lengths(v, w, obs, body)
    got = free_arc_lengths(v, w, obs, body, horizon)
    np.testing.assert_allclose(got, np.where(every <= horizon, every, np.inf), rtol=1e-9, atol=1e-12)


def count_work(v: np.ndarray, w: np.ndarray, obs: np.ndarray, body: float, horizon: float) -> tuple[int, int]:
    """The (arc, obstacle) pairs whose g is computed (by gathers or, for the seeds, on slices), the unit of work
    of the search; and the pieces built (the per-block bounds, which cost more than the pairs they save when
    the seeds have left nothing to prune)."""
    pairs, pieces = [0], [0]
    real_g, real_range, real_pieces = geometry._Obstacles.g, geometry._Obstacles.lower_range, geometry._Pieces.__init__

    def counted(self: geometry._Obstacles, cols: np.ndarray, *rest: object) -> np.ndarray:
        pairs[0] += cols.size
        return real_g(self, cols, *rest)  # type: ignore[arg-type]

    def counted_range(self: geometry._Obstacles, least: np.ndarray, ks: np.ndarray, back: np.ndarray, j: int,
                      lo: int, hi: int) -> None:  # fmt: skip
        pairs[0] += hi - lo
        real_range(self, least, ks, back, j, lo, hi)

    def counted_pieces(self: geometry._Pieces, *args: Any) -> None:
        real_pieces(self, *args)
        pieces[0] += self.bound.size

    with (
        mock.patch.object(geometry._Obstacles, "g", counted),
        mock.patch.object(geometry._Obstacles, "lower_range", counted_range),
        mock.patch.object(geometry._Pieces, "__init__", counted_pieces),
    ):
        free_arc_lengths(v, w, obs, body, horizon)
    return pairs[0], pieces[0]


def count_pairs(v: np.ndarray, w: np.ndarray, obs: np.ndarray, body: float, horizon: float) -> int:
    """The pairs of `count_work`."""
    return count_work(v, w, obs, body, horizon)[0]


def test_blocked_scenes_cost_a_few_percent_of_the_pairs() -> None:
    """The scenes on which the nearest-first search of before computed the exact contact of 33,000 pairs
    (walls close on three sides: 5.3 ms) now cost under 3 % of the 401 × 1081."""
    lo_v, hi_v, lo_w, hi_w = dynamic_window(
        (0.35, 0.0), 0.025, acceleration=0.5, turn_acceleration=3.0, max_speed=0.4, max_turn_rate=1.0
    )
    v, w = (a.ravel() for a in np.meshgrid(np.linspace(lo_v, hi_v, 20), np.linspace(lo_w, hi_w, 20), indexing="ij"))
    rng = np.random.default_rng(5)
    r, a = 2 * np.sqrt(rng.uniform(size=1081)), rng.uniform(-np.pi, np.pi, 1081)
    dense = np.column_stack((r * np.cos(a), r * np.sin(a), np.full(1081, 0.05)))
    scenes = {
        "three walls": scan_of([(1.2, -5, 1.2, 5), (-5, 0.5, 1.2, 0.5), (-5, -0.5, 1.2, -0.5)]),
        "narrow corridor": scan_of([(-3, 0.7, 30, 0.7), (-3, -0.7, 30, -0.7), (1.2, -0.2, 1.2, 0.7)]),
        "dense field": dense[np.hypot(dense[:, 0], dense[:, 1]) > 0.37],
    }
    for name, obs in scenes.items():
        pairs = count_pairs(v, w, obs, 0.3, 1.2)
        assert pairs <= 0.03 * v.size * len(obs), (name, pairs)


@settings(max_examples=60, deadline=None)
@given(scene=cluttered_scenes(), window=windows(), horizon=st.one_of(st.just(math.inf), st.floats(0.05, 4.0)))
def test_the_pruned_search_is_the_least_over_all_pairs_bit_for_bit(scene, window, horizon) -> None:
    """Seeding, culling by whole obstacles and by pieces choose which pairs to compute, never what a pair gives:
    the result is, to the last bit, that of computing every (arc, obstacle) pair with the same formula (the
    dense path, forced for any size). Also on a few scattered obstacles (the pieces then do the work)."""
    obs, body = scene
    v, w = window
    for o in (obs, obs[:: max(1, len(obs) // 40)]):
        got = free_arc_lengths(v, w, o, body, horizon)
        with mock.patch.object(geometry, "_DENSE", 10**12):
            every = free_arc_lengths(v, w, o, body, horizon)
        np.testing.assert_array_equal(got, every)


def bench_window(last: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """The 20 × 20 window (and the command) of bench/dwa.py's ObstacleAvoidance from `last` (a moving robot:
    every probe its own arc)."""
    from bench import dwa

    window = oa._Window(0.4, 0.0, np.zeros((0, 3)), dwa.P, last, dwa.DT)
    return window.probe, window.w


def test_on_the_bench_scenes_one_obstacle_seeds_the_search_and_no_piece_is_built() -> None:
    """issue 13: on every scene class of the bench (scans of walls close on three sides, a corridor narrower
    than three body widths, the default corridor, a dense field of 1,081 points; merged as the planner merges
    them) the window's 401 probes with room are settled by at most four seed obstacles of least bound, each on
    all of its arcs, and every other obstacle is left out by its bound: no piece is built (before: 795 to 4,323
    pieces per call, each bound computed, for a few hundred pairs)."""
    from bench import dwa

    v, w = bench_window(dwa.LAST)
    for name, obstacles in dwa.scenes().items():
        reach = oa.call_reach(0.4, dwa.P)
        obs = oa.bounded_obstacles(obstacles, body_radius=dwa.P.body_radius, speed_samples=20, turn_samples=20,
                                   reach=reach)  # fmt: skip
        assert obs is not None
        relaxed = geometry.relax_overlaps(obs, dwa.P.margin)  # (as _Window._roomy_lengths: never closer than now)
        pairs, pieces = count_work(v, w, relaxed, dwa.P.margin, math.inf)
        assert pieces == 0, name
        assert 0 < pairs <= 4 * v.size, (name, pairs)
