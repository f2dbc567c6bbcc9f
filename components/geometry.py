"""The arc model shared by ObstacleMonitor, CollisionDetection and ObstacleAvoidance.

A differential-drive robot commanded (vx, va) follows an arc of curvature κ = va / vx (a straight line as
κ → 0) in the robot frame (x forward, y left). A circular body of radius `body_radius` touches an obstacle
circle (x, y, r) when its centre comes closer than R = body_radius + r to the obstacle's centre.

`free_arc_lengths` gives, for K commands at once against N obstacles, the arc length s_free travelled
before the first contact, computed exactly (not by sampling):

- straight: the centre passes (s, 0); contact for s in [x − √(R² − y²), x + √(R² − y²)];
- arc of radius ρ = 1/|κ| about C = (0, ρ) (mirrored for right turns): the centre at angle φ is at
  distance √(ρ² + d² − 2ρd·cos(φ − φ_O)) from an obstacle seen from C at distance d and angle φ_O, so contact
  happens for |φ − φ_O| < acos((ρ² + d² − R²) / (2ρd)); s = ρ·φ of the first such φ ≥ 0;
- backward motion (vx < 0) is the forward case mirrored in x (obstacle x → −x, va → −va);
- pure rotation (|vx| < 1e-9 m/s, or a turning circle under 1 µm: |κ| > 10⁶ /m) sweeps nothing: s_free = ∞
  unless an obstacle already overlaps the body (0).

This is the limit of the seed's check "every interval_length" as the interval goes to 0: a thin obstacle
between two samples can never be missed. s_free is ∞ when nothing is hit.

The work of `free_arc_lengths` is bounded by K × N (commands × obstacles): every pass is over at most the
candidate pairs. `nearest_obstacles` bounds N for a caller that checks many commands (ObstacleAvoidance),
conservatively: any arc reaches obstacle j no sooner than its lower bound ℓ_j = |O_j| − R_j (the centre moves
at most s from the origin after arc length s), so with only the `count` obstacles of smallest ℓ kept, the true
s_free is at least min(s_free of the kept ones, ℓ of the first one left out).
"""

from __future__ import annotations

import itertools

import numpy as np

__all__ = ["free_arc_length", "free_arc_lengths", "nearest_obstacles", "stopping_distance"]

_TWO_PI = 2 * np.pi
_STRAIGHT = 1e-12  # |κ| below this [1/m] is a straight line (the arc form is precise down to here)
_STILL = 1e-9  # |vx| below this [m/s] is pure rotation
_TIGHT = 1e6  # |κ| above this [1/m] (a turning circle under 1 µm) is pure rotation too; also keeps κ finite


def stopping_distance(vx: float | np.ndarray, acceleration: float) -> float | np.ndarray:
    """Path length [m] to stop from speed vx [m/s] at constant deceleration [m/s²]: vx² / (2a) (∞ beyond the
    float range)."""
    if isinstance(vx, float | int):  # numpy's float64 too: float() makes it a Python float, which overflows
        v = float(vx)  # to ∞ silently
        return v * v / (2 * float(acceleration))
    with np.errstate(over="ignore"):
        return np.asarray(vx) ** 2 / (2 * acceleration)


def nearest_obstacles(obstacles: np.ndarray, body_radius: float, count: int) -> tuple[np.ndarray, float]:
    """The `count` obstacles (N, 3) nearest to a contact (smallest ℓ = |O| − body_radius − r), and the horizon
    [m] up to which they stand for all of them: the ℓ of the nearest one left out, ∞ if none was (module
    docstring). Free arc lengths computed against the subset, capped at the horizon, never exceed the true
    ones."""
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if len(obs) <= count:
        return obs, np.inf
    lower = np.hypot(obs[:, 0], obs[:, 1]) - body_radius - obs[:, 2]
    order = np.argpartition(lower, count)
    return obs[order[:count]], max(0.0, float(lower[order[count]]))


def free_arc_lengths(vx: np.ndarray, va: np.ndarray, obstacles: np.ndarray, body_radius: float) -> np.ndarray:
    """Arc length [m] to the first contact for each of K commands (vx[k], va[k]); obstacles is (N, 3).

    Vectorised over K × N. The trigonometry runs only on the pairs whose obstacle can touch the arc at all
    (|d − ρ| < R), which is what makes 400 arcs against 1081 obstacles take about a millisecond."""
    vx = np.atleast_1d(np.asarray(vx, dtype=float))
    va = np.atleast_1d(np.asarray(va, dtype=float))
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    out = np.full(vx.shape, np.inf)
    if obs.shape[0] == 0:
        return out
    ox, oy = obs[:, 0], obs[:, 1]
    big_r = body_radius + obs[:, 2]
    r2 = big_r * big_r
    speed = np.abs(vx)
    sign = np.where(vx < 0, -1.0, 1.0)
    rot = (speed < _STILL) | (np.abs(va) / _TIGHT > speed)
    kappa = np.divide(va * sign, speed, out=np.zeros_like(speed), where=~rot)

    if ((ox * ox + oy * oy) < r2).any():  # already touching: no arc is free, and rotation sweeps nothing new
        out[:] = 0.0
        return out

    # straight lines (backward = forward mirrored in x)
    line = (~rot) & (np.abs(kappa) < _STRAIGHT)
    if line.any():
        disc = r2 - oy * oy
        sq = np.sqrt(np.maximum(disc, 0.0))
        for k in np.flatnonzero(line):
            x = ox * sign[k]
            s = np.where((disc > 0) & (x + sq >= 0), np.maximum(x - sq, 0.0), np.inf)
            out[k] = s.min()

    # arcs, as left turns about C = (0, ρ), ρ = 1/κ (right turns mirrored in y). Written in κ rather than ρ so
    # that nearly straight arcs keep their precision (ρ = 10⁹ m would cancel catastrophically):
    #   g = d − ρ = (qκ − 2y) / (dκ + 1),  dκ = √((xκ)² + (1 − yκ)²),  q = x² + y²
    #   1 − cos β = (R² − g²) κ² / (2 dκ),  φ_O = atan2(xκ, 1 − yκ),  s = (φ_O − β) / κ
    arc = np.flatnonzero((~rot) & ~line)
    if arc.size:
        kap = np.abs(kappa[arc])
        turn = np.sign(kappa[arc])
        q = ox * ox + oy * oy
        # Candidate pairs first: |g| < R needs f(κ) = |qκ − 2y| − R (2 + κ√q) < 0 (a superset). f is convex
        # in κ, so one pass over the obstacles finds those that some arc of the batch can touch at all (ends of
        # the κ range, and the kink where qκ = 2y), before the K × N pass in float32.
        keep = np.zeros(len(ox), dtype=bool)
        sq = np.sqrt(q)
        margin = big_r + 1e-3
        for t in (-1.0, 1.0):
            ks = kap[turn == t]
            if ks.size == 0:
                continue
            yt = oy * t
            lo, hi = ks.min(), ks.max()
            kink = np.clip(np.divide(2 * yt, q, out=np.zeros_like(q), where=q > 0), lo, hi)
            for kk in (lo, hi, kink):
                keep |= np.abs(q * kk - 2 * yt) < margin * (2 + kk * sq)
        cand = np.flatnonzero(keep)
        # Nearest obstacles first: s ≥ |O| − R for any arc, so once every arc has a contact at s, obstacles
        # farther than that need no trigonometry at all.
        lower = sq - big_r
        cand = cand[np.argsort(lower[cand], kind="stable")]
        best = np.full(arc.size, np.inf)
        edges = [0]
        while edges[-1] < cand.size:  # chunks of 8, 24, 96, ... obstacles
            edges.append(min(cand.size, max(_FIRST, 4 * edges[-1])))
        for lo_i, hi_i in itertools.pairwise(edges):
            chunk = cand[lo_i:hi_i]
            chunk = chunk[lower[chunk] < best.max()]
            rows, cols = _candidate_pairs(kap, turn, chunk, q, sq, oy, margin)
            keep_pairs = lower[cols] < best[rows]
            rows, cols = rows[keep_pairs], cols[keep_pairs]
            if rows.size:
                s_pair = _arc_contacts(kap[rows], turn[rows], sign[arc][rows], ox[cols], oy[cols], q[cols], r2[cols])
                starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])  # rows come sorted
                np.minimum.at(best, rows[starts], np.minimum.reduceat(s_pair, starts))
        out[arc] = best
    return out


_FIRST = 8  # obstacles in the first, nearest chunk; each next chunk is 4 times the obstacles before it


def _candidate_pairs(
    kap: np.ndarray,
    turn: np.ndarray,
    cols: np.ndarray,
    q: np.ndarray,
    sq: np.ndarray,
    oy: np.ndarray,
    margin: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """(row, obstacle) pairs that may touch: |qκ − 2y| < R (2 + κ√q), in float32 with a 1 mm margin."""
    k32 = kap.astype(np.float32)[:, None]
    y32 = (oy[None, cols] * turn[:, None]).astype(np.float32)
    lhs = np.abs(q[cols].astype(np.float32)[None, :] * k32 - 2 * y32)
    rhs = margin[cols].astype(np.float32)[None, :] * (2 + k32 * sq[cols].astype(np.float32)[None, :])
    rows, idx = np.nonzero(lhs < rhs)
    return rows, cols[idx]


def _arc_contacts(
    k: np.ndarray, turn: np.ndarray, sign: np.ndarray, ox: np.ndarray, oy: np.ndarray, q: np.ndarray, r2: np.ndarray
) -> np.ndarray:
    """Exact first-contact arc length of each (arc, obstacle) pair (formulas above; inf where they never meet)."""
    xs = ox * sign
    ys = oy * turn
    dk = np.sqrt((xs * k) ** 2 + (1 - ys * k) ** 2)
    g = (q * k - 2 * ys) / (dk + 1)
    one_minus_c = (r2 - g * g) * k * k / (2 * np.maximum(dk, 1e-300))
    s = np.full(k.shape, np.inf)
    touch = np.flatnonzero(one_minus_c > 0)  # the trigonometry only where the circles meet at all
    k, xs, ys, one_minus_c = k[touch], xs[touch], ys[touch], one_minus_c[touch]
    beta = 2 * np.arcsin(np.sqrt(np.minimum(one_minus_c / 2, 1.0)))
    phi_o = np.arctan2(xs * k, 1 - ys * k)
    np.add(phi_o, _TWO_PI, out=phi_o, where=phi_o < 0)  # [0, 2π) (np.mod is far slower)
    now = (one_minus_c >= 2) | (phi_o <= beta) | (phi_o >= _TWO_PI - beta)
    ahead = phi_o - beta
    np.add(ahead, _TWO_PI, out=ahead, where=ahead < 0)
    hit = ahead / k
    hit[now] = 0.0
    s[touch] = hit
    return s


def free_arc_length(vx: float, va: float, obstacles: np.ndarray, body_radius: float) -> float:
    """s_free [m] of one command (see the module docstring)."""
    return float(free_arc_lengths(np.array([vx]), np.array([va]), obstacles, body_radius)[0])
