"""The arc model shared by ObstacleMonitor, CollisionDetection and ObstacleAvoidance.

A differential-drive robot commanded (vx, va) follows an arc of curvature κ = va / vx (a straight line as
κ → 0) in the robot frame (x forward, y left). A circular body of radius `body_radius` touches an obstacle
circle (x, y, r) when its centre comes closer than R = body_radius + r to the obstacle's centre.

`free_arc_lengths` gives, for K commands at once against N obstacles, the arc length s_free travelled
before the first contact, computed exactly (not by sampling):

- after arc length s the centre is at P = (sin θ, 1 − cos θ)/κ, θ = κs; |P − O|² = R² reads, with
  t = tan(θ/2), (2A + D)t² − 2Bt + D = 0, where A = 1 − yκ, B = xκ, D = (q − R²)κ²/2, q = x² + y²;
- its first root is t = D/(B + √Δ), Δ = B² − D(2A + D); in terms that stay exact as κ → 0,
  g = −(x + √(R² − w²))/D', w = D'κ − y, D' = (q − R²)/2, and the first contact is at
  s = 2·atan(−|κ|/g)/|κ| (θ < π, g < 0; s = 2/(−g) on a straight line: x − √(R² − y²)), or
  s = (π + 2·atan(g/|κ|))/|κ| past the half turn (g ≥ 0; never on a straight line);
- they meet at all only where R² − w² > 0, i.e. on the curvature band |κ − κ*| < R/D' around κ* = y/D' (the
  band where the circle of the arc passes within R of the obstacle's centre);
- right turns and backward motion (vx < 0: the forward case mirrored in x) are the same formulas with signed κ
  and x → −x;
- pure rotation (|vx| < 1e-9 m/s, or a turning circle under 1 µm: |κ| > 10⁶ /m) sweeps nothing: s_free = ∞
  unless an obstacle already touches or overlaps the body (0).

This is the limit of the seed's check "every interval_length" as the interval goes to 0: a thin obstacle
between two samples can never be missed. s_free is ∞ when nothing is hit.

The work. On each arc s grows with g, so s_free is the arc length of the least g over the obstacles, and only
g is computed per (arc, obstacle) pair (no trigonometry: one square root). `horizon` H bounds the search: a pair
is met before arc length T exactly when g < G(T, |κ|) = −|κ|/tan(T|κ|/2) (−2/T straight; ∞ for T|κ| ≥ 2π), and
G grows with |κ|. So, with the arcs sorted by κ,
1. only obstacles with |O| − R ≤ H (s ≥ |O| − R on any arc) whose band meets the arcs' curvatures are kept, and
   each only for the arcs of its band on which g < G(H, κmax) is possible (√(R² − (D'(κ − κ*))²) > −G·D' − x);
2. each obstacle's bound over its whole range of arcs is the least g it can have there (at the range's κ nearest
   to κ*, where the root is largest, with the largest x); the obstacle of least bound is computed on all its
   arcs (a seed; then three more), and every obstacle whose bound is not below the largest least g over its
   range is left out (least g only decreases): on the scenes of issue 13 one seed leaves none;
3. what is left is cut into pieces at blocks of 16 arcs, each with the bound of step 2 over its arcs; the piece
   of least bound in each block gives every arc a first least g; then the pieces whose bound is below the
   largest least g of their block are computed, the others cannot lower any.
Few pairs (K·N ≤ 4096) are all computed at once instead. Every step keeps all pairs that can be first and
computes each pair by the same formula, so the result is, to the last bit, that of all K × N pairs
(tests/test_arc_pruning.py compares them), while a blocked scene of 401 arcs and 1081 scan points costs a few
hundred pairs and a few dozen array operations instead of 430,000 pairs.

`nearest_obstacles` bounds N for a caller that checks many commands (ObstacleAvoidance), conservatively: any arc
reaches obstacle j no sooner than its lower bound ℓ_j = |O_j| − R_j (the centre moves at most s from the origin
after arc length s), so with only the `count` obstacles of smallest ℓ kept, the true s_free is at least
min(s_free of the kept ones, ℓ of the first one left out).

Two helpers serve ObstacleAvoidance's way out (issue 14): `relax_overlaps` turns "already in contact" (where
every arc has s_free = 0) into "never closer than now", so that a robot whose inflated body overlaps an obstacle
can still move away from it; `free_ray_lengths` is the straight case for many headings at once (which way to
turn to).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "free_arc_length",
    "free_arc_length_radii",
    "free_arc_lengths",
    "free_ray_lengths",
    "nearest_obstacles",
    "relax_overlaps",
    "stopping_distance",
]

_STILL = 1e-9  # |vx| below this [m/s] is pure rotation
_TIGHT = 1e6  # |κ| above this [1/m] (a turning circle under 1 µm) is pure rotation too; also keeps κ finite
_DENSE = 4096  # pairs (arcs × obstacles) up to which all are computed at once
_BLOCK = 16  # arcs (of the sorted curvatures) per block (`_Pieces`)
_FLAT = 1e-150  # [1/m] |κ| below this is a straight line in the formulas (they are exact to 1e-290 there)

EXIT_TOLERANCE = 1e-9  # [m] free_ray_lengths: a contact interval ending closer than this ahead is behind


def stopping_distance(vx: float | np.ndarray, acceleration: float) -> float | np.ndarray:
    """Path length [m] to stop from speed vx [m/s] at constant deceleration [m/s²]: vx² / (2a) (∞ beyond the
    float range)."""
    if isinstance(vx, float | int):  # numpy's float64 too: float() makes it a Python float, which overflows
        v = float(vx)  # to ∞ silently
        return v * v / (2 * float(acceleration))
    with np.errstate(over="ignore"):
        return np.asarray(vx) ** 2 / (2 * acceleration)


def relax_overlaps(
    obstacles: np.ndarray,
    body_radius: float,
    slack: float = 1e-3,
    floor: float | None = None,
    *,
    dist: np.ndarray | None = None,
) -> np.ndarray:
    """The obstacles (N, 3) with the radius of those whose contact circle already holds the robot's centre
    (|O| < body_radius + r) reduced so that contact is at the centre's present distance less `slack` [m]:
    contact radius R' = max(|O| − slack, 0), r' = R' − body_radius (r' may be negative; R' ≥ 0).

    Against the relaxed circles an arc that moves sideways or away is free and one that comes closer (by more
    than the slack) is not: the escape rule "never closer than now" for a robot whose inflated body
    (body_radius > the real one) has come to overlap an obstacle, where the exact model gives s_free = 0 for
    every arc. With `floor` (a smaller body radius), R' is never below floor + r unless the centre is already
    within that too (then 1 mm below its distance): a clearance margin that may be given up down to the floor
    by `slack` at a time, never below. The others are kept. `dist`: the centres' |O| [m], hypot(x, y) of each
    row, when the caller has them (issue 13: a hypot less)."""
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if dist is None:
        dist = np.hypot(obs[:, 0], obs[:, 1])
    inside = dist < body_radius + obs[:, 2]
    if not inside.any():
        return obs
    obs = obs.copy()
    d, r = dist[inside], obs[inside, 2]
    contact = np.maximum(d - slack, 0.0)
    if floor is not None:
        hard = floor + r
        contact = np.maximum(contact, np.where(d > hard, hard, np.maximum(d - 1e-3, 0.0)))
    obs[inside, 2] = contact - body_radius
    return obs


def free_ray_lengths(headings: np.ndarray, obstacles: np.ndarray, body_radius: float) -> np.ndarray:
    """Free length [m] of the straight path in each direction ψ [rad] (robot frame, CCW from x) from where the
    robot stands, against obstacles (N, 3): the straight case of the module docstring with the obstacle turned
    by −ψ (x' = x cos ψ + y sin ψ, y' = −x sin ψ + y cos ψ): s = max(x' − √(R² − y'²), 0) where R > |y'| and
    x' + √(R² − y'²) ≥ 0, ∞ where nothing is hit. Vectorised over headings × obstacles."""
    psi = np.atleast_1d(np.asarray(headings, dtype=float))[:, None]
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if obs.shape[0] == 0:
        return np.full(psi.shape[0], np.inf)
    c, s = np.cos(psi), np.sin(psi)
    x = obs[None, :, 0] * c + obs[None, :, 1] * s
    y = -obs[None, :, 0] * s + obs[None, :, 1] * c
    big_r = body_radius + obs[None, :, 2]
    disc = big_r * big_r - y * y
    sq = np.sqrt(np.maximum(disc, 0.0))
    # (the contact interval must end ahead of the robot: one ending where it stands, to rounding, is a robot
    # touching the circle and moving away from it, which never comes closer)
    hit = (disc > 0) & (x + sq > EXIT_TOLERANCE)
    return np.where(hit, np.maximum(x - sq, 0.0), np.inf).min(axis=1)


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


def free_arc_lengths(
    vx: np.ndarray, va: np.ndarray, obstacles: np.ndarray, body_radius: float, horizon: float = math.inf
) -> np.ndarray:
    """Arc length [m] to the first contact for each of K commands (vx[k], va[k]); obstacles is (N, 3).

    `horizon` [m]: contacts farther along than this are not searched for; such arcs report ∞ (a caller that
    only needs to know whether an arc is free up to some length gives that length). The result is exact
    wherever it is at most `horizon` (module docstring: the work)."""
    vx, va = _floats(vx), _floats(va)
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if vx.size == 1:
        return np.array([free_arc_length(float(vx[0]), float(va[0]), obs, body_radius, horizon)])
    if obs.shape[0] == 0:
        return np.full(vx.shape, np.inf)
    # one error state for everything below (each numpy error state costs a context switch): NaN is "never met"
    # (an obstacle off an arc's band), ∞ an unbounded arc length; neither reaches the result as NaN
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        return _batch(vx, va, obs, body_radius, float(horizon))


def _floats(values: np.ndarray) -> np.ndarray:
    """`values` as a float array of at least one dimension (as they are when they already are one)."""
    if type(values) is np.ndarray and values.dtype == np.float64 and values.ndim:
        return values
    return np.atleast_1d(np.asarray(values, dtype=float))


def _batch(vx: np.ndarray, va: np.ndarray, obs: np.ndarray, body_radius: float, horizon: float) -> np.ndarray:
    """free_arc_lengths of K > 1 commands against N > 0 obstacles."""
    ox, oy, rad = np.ascontiguousarray(obs.T)  # (contiguous columns: every operation below reads them)
    big_r = body_radius + rad
    r2 = big_r * big_r
    q = ox * ox + oy * oy
    if (q <= r2).any():  # already touching: no arc is free, and rotation sweeps nothing new
        return np.zeros(vx.shape)
    if vx.ndim == 1 and vx.min() >= _STILL and not (np.abs(va) / _TIGHT > vx).any():
        # the usual case: every command an arc forward (sign 1: κ = va/vx, as va·1/|vx|), no gathers
        return _contacts(va / vx, None, ox, oy, big_r, r2, q, horizon)
    speed = np.abs(vx)
    sign = np.where(vx < 0, -1.0, 1.0)
    rot = (speed < _STILL) | (np.abs(va) / _TIGHT > speed)
    if vx.ndim == 1 and not rot.any():  # every command an arc, some backward: no gathers
        return _contacts(va * sign / speed, sign, ox, oy, big_r, r2, q, horizon)
    out = np.full(vx.shape, np.inf)
    arc = np.flatnonzero(~rot)
    if arc.size == 1:
        k = int(arc[0])
        out.flat[k] = _one_arc(
            float(va.flat[k] * sign.flat[k] / speed.flat[k]), float(sign.flat[k]), ox, oy, r2, q, horizon
        )
    elif arc.size > 1:
        va, sign, speed = va.ravel()[arc], sign.ravel()[arc], speed.ravel()[arc]
        out.flat[arc] = _contacts(va * sign / speed, sign, ox, oy, big_r, r2, q, horizon)
    return out


def _contacts(
    kappa: np.ndarray,
    sign: np.ndarray | None,
    ox: np.ndarray,
    oy: np.ndarray,
    big_r: np.ndarray,
    r2: np.ndarray,
    q: np.ndarray,
    horizon: float,
) -> np.ndarray:
    """s_free of K > 1 arcs: every pair at once when they are few, else the pruned search. `sign`: each arc's
    direction (±1), None when all go forward."""
    if kappa.size * ox.size <= _DENSE:
        return _dense_contacts(kappa, sign, ox, oy, r2, q, horizon)
    return _first_contacts(kappa, sign, ox, oy, big_r, r2, q, horizon)


def _one_arc(
    kappa: float, sign: float, ox: np.ndarray, oy: np.ndarray, r2: np.ndarray, q: np.ndarray, horizon: float
) -> float:
    """s_free of one arc: the least g over all obstacles (NaN, never met, ignored), then its arc length."""
    half_q = (q - r2) / 2
    w = half_q * kappa - oy
    with np.errstate(invalid="ignore"):
        minus_g = (ox * sign + np.sqrt(r2 - w * w)) / half_q
    least = -float(np.fmax.reduce(minus_g, initial=-math.inf))
    if not least < _g_limit_one(horizon, abs(kappa)):
        return math.inf
    s = _arc_length_one(least, abs(kappa))
    return s if s <= horizon else math.inf


def _dense_contacts(
    kappa: np.ndarray,
    sign: np.ndarray | None,
    ox: np.ndarray,
    oy: np.ndarray,
    r2: np.ndarray,
    q: np.ndarray,
    horizon: float,
) -> np.ndarray:
    """s_free of a few arcs against a few obstacles: every pair at once, cheaper than choosing among them."""
    ka = np.abs(kappa)
    half_q = (q - r2) / 2
    w = half_q * kappa[:, None] - oy
    x = ox if sign is None else ox * sign[:, None]  # (x·1 = x)
    least = -np.fmax.reduce((x + np.sqrt(r2 - w * w)) / half_q, axis=1, initial=-np.inf)  # (−g)
    cap = _g_limit(np.full(ka.shape, horizon), ka) if math.isfinite(horizon) else _g_unbounded(ka)
    return _lengths(least, cap, ka, horizon, None)


_SEEDS = (1, 3)  # obstacles computed on all their arcs in each round of `_seeded`


def _first_contacts(
    kappa: np.ndarray,
    sign: np.ndarray | None,
    ox: np.ndarray,
    oy: np.ndarray,
    big_r: np.ndarray,
    r2: np.ndarray,
    q: np.ndarray,
    horizon: float,
) -> np.ndarray:
    """s_free of K arcs of signed curvature `kappa` (direction `sign`) against N obstacles none of which touches
    the body, choosing the pairs worth computing (module docstring: the work)."""
    order = np.argsort(kappa)
    ks = kappa[order]
    ka = np.abs(ks)
    back = np.zeros(ks.shape, dtype=bool) if sign is None else sign[order] < 0
    if math.isfinite(horizon):  # s ≥ |O| − R on any arc: the obstacles farther than the horizon are left out
        near = np.flatnonzero(np.sqrt(q) - big_r <= horizon)
        ox, oy, big_r, r2, q = ox[near], oy[near], big_r[near], r2[near], q[near]
    ob = _Obstacles(ox, oy, big_r, r2, q, back, max(ka[0], ka[-1]))
    j, a, b = ob.arcs(ks, horizon)
    cap = _g_limit(np.full(ks.shape, horizon), ka) if math.isfinite(horizon) else _g_unbounded(ka)
    least = cap.copy()
    if j.size:
        j, a, b = _seeded(least, ob, ks, back, j, a, b)
    if j.size:
        pieces = _Pieces(ob, ks, j, a, b)
        for step in (pieces.most_promising, pieces.still_useful):  # a first least g for every arc, then the rest
            p = step(least)
            ob.lower(least, ks, back, pieces.obstacle[p], pieces.lo[p], pieces.hi[p])
    return _lengths(least, cap, ka, horizon, order)


def _seeded(
    least: np.ndarray, ob: _Obstacles, ks: np.ndarray, back: np.ndarray, j: np.ndarray, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 2 of the work, by whole obstacles: in rounds of _SEEDS, the obstacles of least bound over their whole
    range [a, b) (`_Obstacles.bound`) lower `least` on every arc of their range, and then every obstacle whose
    bound is not below the largest least g of its range is left out (it can lower no arc: least g only
    decreases). Returns the obstacles left (j, a, b), for the pieces. On the bench's scenes one seed (the
    obstacle most in the way) leaves none: a few dozen array operations instead of a few thousand pieces."""
    bound = ob.bound(j, ks[a], ks[b - 1])
    for count in _SEEDS:
        if j.size <= count:
            ob.lower(least, ks, back, j, a, b)
            return j[:0], a[:0], b[:0]
        seeds = np.argpartition(bound, count - 1)[:count] if count > 1 else [int(np.argmin(bound))]
        for i in seeds:  # (a few: each a slice of contiguous arcs, no scatter)
            ob.lower_range(least, ks, back, int(j[i]), int(a[i]), int(b[i]))
        bound[seeds] = np.inf  # (done)
        # the largest least g over each range [a, b): reduceat on (a, b) pairs, least padded for b = K
        ends = np.empty(2 * a.size, dtype=a.dtype)
        ends[0::2], ends[1::2] = a, b
        top = np.maximum.reduceat(np.concatenate((least, [-np.inf])), ends)[::2]
        keep = (bound < top).nonzero()[0]
        j, a, b, bound = j[keep], a[keep], b[keep], bound[keep]
        if j.size == 0:
            break
    return j, a, b


def _lengths(
    least: np.ndarray, cap: np.ndarray, ka: np.ndarray, horizon: float, order: np.ndarray | None
) -> np.ndarray:
    """The arc lengths of the least g of each arc, in the callers' order (`order`: where each goes; None: as
    they are); ∞ beyond the horizon."""
    met = least < cap
    # (an arc that meets nothing gets g = −∞, s = 0, replaced below: so that `_arc_length` does its second
    # branch, g ≥ 0, only for arcs met past the half turn, not for every free arc, issue 13)
    s = _arc_length(np.where(met, least, -np.inf), ka)
    s = np.where(met & (s <= horizon) if math.isfinite(horizon) else met, s, np.inf)
    if order is None:
        return s
    out = np.empty_like(s)
    out[order] = s
    return out


def _pairs(j: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, j) for every row in [lo, hi) of each j (hi ≥ lo)."""
    n = hi - lo
    first = np.cumsum(n)
    rows = np.arange(int(first[-1]) if n.size else 0) - np.repeat(first - n - lo, n)
    return rows, np.repeat(j, n)


class _Obstacles:
    """The obstacles within reach of the horizon, with what the formulas need of each (module docstring):
    D' = (q − R²)/2, the centre κ* = y/D' and half-width R/D' of the curvature band where an arc meets it."""

    def __init__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        rr: np.ndarray,
        r2: np.ndarray,
        q: np.ndarray,
        back: np.ndarray,
        k_top: float,
    ) -> None:
        self.y, self.rr, self.r2, self.k_top = y, rr, r2, k_top
        self.half_q = (q - r2) / 2
        self.centre = y / self.half_q
        self.width = rr / self.half_q
        self.mixed = bool(back.any() and not back.all())
        # the x an arc sees (a backward arc sees the obstacle mirrored); |x| bounds both when directions mix
        self.x_bound = np.abs(x) if self.mixed else (-x if back[0] else x)
        self.x = x if self.mixed else self.x_bound

    def arcs(self, ks: np.ndarray, horizon: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The obstacles j that some arc of the sorted curvatures `ks` can meet before arc length `horizon`, and
        the range [a, b) of those arcs: in the band |κ − κ*| < R/D', where g < G(horizon, κmax) (κmax the
        largest |κ| of the band), i.e. √(R² − (D'(κ − κ*))²) > −G·D' − x. Widened by a relative 1e-9: a range
        may hold an arc too many, never one too few. Without a horizon the bands alone (a band that misses the
        curvatures gets an empty range: a = b = 0 or K)."""
        centre, half = self.centre, self.width
        if not math.isfinite(horizon):
            pad = 1e-12 + 1e-9 * (np.abs(centre) + half)
            a = np.searchsorted(ks, centre - half - pad, "left")
            b = np.searchsorted(ks, centre + half + pad, "right")
            some = (b > a).nonzero()[0]
            return some, a[some], b[some]
        j = np.flatnonzero((centre + half * (1 + 1e-9) >= ks[0]) & (centre - half * (1 + 1e-9) <= ks[-1]))
        centre, half = centre[j], half[j]
        kmax = np.minimum(np.abs(centre) + half, self.k_top)
        half_q, bound = self.half_q[j], _g_limit(np.full(j.shape, horizon), kmax)
        m = np.where(np.isfinite(bound), -bound * half_q - self.x_bound[j], -np.inf)
        half = np.where(m > 0, np.sqrt(np.maximum(self.r2[j] - m * m, 0.0)) / half_q, half)
        half = np.where(m < self.rr[j], half, np.nan)  # m ≥ R: met on no arc before the horizon
        pad = 1e-12 + 1e-9 * (np.abs(centre) + half)
        a = np.searchsorted(ks, centre - half - pad, "left")
        b = np.searchsorted(ks, centre + half + pad, "right")  # NaN sorts last: a = b = K, no arc
        some = (b > a).nonzero()[0]
        return j[some], a[some], b[some]

    def bound(self, j: np.ndarray, k_lo: np.ndarray, k_hi: np.ndarray) -> np.ndarray:
        """The least g obstacle j can have on arcs of curvature within [k_lo, k_hi]: at the κ there nearest to
        the band's centre κ*, where the root √(R² − (D'κ − y)²) is largest, with the largest x any arc sees."""
        centre, half_q, y, x, r2 = self.centre[j], self.half_q[j], self.y[j], self.x_bound[j], self.r2[j]
        k = np.minimum(np.maximum(centre, k_lo), k_hi)
        w = half_q * k - y
        return -(x + np.sqrt(np.maximum(r2 - w * w, 0.0))) / half_q

    def g(self, cols: np.ndarray, k: np.ndarray, back: np.ndarray | None) -> np.ndarray:
        """g = −(x + √(R² − (D'κ − y)²))/D' of each (obstacle, curvature) pair; NaN where they never meet."""
        half_q = self.half_q[cols]
        w = half_q * k - self.y[cols]
        x = self.x[cols]
        if back is not None:
            x = np.where(back, -x, x)
        return -(x + np.sqrt(self.r2[cols] - w * w)) / half_q

    def lower_range(self, least: np.ndarray, ks: np.ndarray, back: np.ndarray, j: int, lo: int, hi: int) -> None:
        """`lower` for one obstacle j and its arcs [lo, hi), on slices (the same formula, element by element)."""
        half_q = self.half_q[j]
        w = half_q * ks[lo:hi] - self.y[j]
        x = self.x[j]
        if self.mixed:
            x = np.where(back[lo:hi], -x, x)
        g = -(x + np.sqrt(self.r2[j] - w * w)) / half_q
        np.fmin(least[lo:hi], g, out=least[lo:hi])

    def lower(
        self, least: np.ndarray, ks: np.ndarray, back: np.ndarray, j: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> None:
        """least[k] = min(least[k], g of obstacle j on arc k) for every arc k in [lo, hi) of each j (NaN: never
        met, ignored)."""
        rows, cols = _pairs(j, lo, hi)
        if rows.size:
            np.fmin.at(least, rows, self.g(cols, ks[rows], back[rows] if self.mixed else None))


class _Pieces:
    """Each obstacle's range of arcs [a, b), cut into pieces at the edges of blocks of `_BLOCK` arcs (of the sorted
    curvatures). A piece's bound is the least g its obstacle can have on its arcs (`_Obstacles.bound`). A
    piece is worth its pairs only if its bound is below the largest current least g among its arcs."""

    def __init__(self, ob: _Obstacles, ks: np.ndarray, j: np.ndarray, a: np.ndarray, b: np.ndarray) -> None:
        self.block, which = _pairs(np.arange(j.size), a // _BLOCK, (b - 1) // _BLOCK + 1)
        self.obstacle = j[which]
        start = self.block * _BLOCK
        self.lo = np.maximum(a[which], start)
        self.hi = np.minimum(b[which], start + _BLOCK)
        self.bound = ob.bound(self.obstacle, ks[self.lo], ks[self.hi - 1])
        self.starts = np.arange(0, ks.size, _BLOCK)

    def most_promising(self, least: np.ndarray) -> np.ndarray:
        """The piece of least bound in each block: their contacts make a good first least g for every arc."""
        del least
        least = np.full(self.starts.size, np.inf)
        np.minimum.at(least, self.block, self.bound)
        return np.flatnonzero(self.bound <= least[self.block])

    def still_useful(self, least: np.ndarray) -> np.ndarray:
        """The pieces that may still lower the least g of one of the arcs of their block."""
        latest = np.maximum.reduceat(least, self.starts)
        return np.flatnonzero(self.bound < latest[self.block])


def _g_limit(limit: np.ndarray, ka: np.ndarray) -> np.ndarray:
    """G(T, |κ|) = −|κ|/tan(T|κ|/2) (−2/T on a straight line), +∞ where T|κ| ≥ 2π, raised by a relative 1e-9:
    a pair is met before arc length T exactly when g < G (s grows with g), and G grows with |κ|."""
    curved = ka > _FLAT  # below: −|κ|/tan(T|κ|/2) = −2/T to far better than 1e-9
    half_angle = np.where(curved, limit * ka / 2, 0.0)
    bound = np.where(curved, -ka / np.tan(np.minimum(half_angle, 3.0)), -2 / limit)
    bound = np.where(half_angle < 3.0, bound, np.inf)  # 3 < π: the last 0.14 rad of the turn unbounded
    return bound + 1e-9 * np.abs(bound) + 1e-300


def _g_unbounded(ka: np.ndarray) -> np.ndarray:
    """`_g_limit` of an infinite arc length, without its trigonometry: +∞ on a curved arc (T|κ| ≥ 2π), and on a
    straight line G = −2/T = 0, raised to 1e-300 (a straight line meets what lies ahead, g < 0, however far)."""
    return np.where(ka > _FLAT, np.inf, 1e-300)


def _arc_length(g: np.ndarray, ka: np.ndarray) -> np.ndarray:
    """s = θ/|κ| with θ/2 = atan(−|κ|/g) where g < 0 (met within the first half turn; 2/(−g) on a straight
    line), (π + 2·atan(g/|κ|))/|κ| where g ≥ 0 (past the half turn; ∞ on a straight line)."""
    safe = np.maximum(ka, _FLAT)  # atan(c|κ|)/|κ| = c to far better than float precision below it
    s = 2 * np.arctan(-safe / g) / safe
    past = g >= 0
    if past.any():
        s[past] = (np.pi + 2 * np.arctan(g[past] / safe[past])) / ka[past]
    return s


def _g_limit_one(limit: float, ka: float) -> float:
    """`_g_limit` of one arc."""
    if ka <= _FLAT:
        bound = -2 / limit if limit > 0 else -math.inf
    else:
        half_angle = limit * ka / 2
        if not half_angle < 3.0:
            return math.inf
        bound = -ka / math.tan(half_angle)
    return bound + 1e-9 * abs(bound) + 1e-300


def _arc_length_one(g: float, ka: float) -> float:
    """`_arc_length` of one arc."""
    safe = max(ka, _FLAT)
    if g < 0:
        return 2 * math.atan(-safe / g) / safe
    return (math.pi + 2 * math.atan(g / safe)) / ka if ka > 0 else math.inf


def free_arc_length(
    vx: float, va: float, obstacles: np.ndarray, body_radius: float, horizon: float = math.inf
) -> float:
    """s_free [m] of one command (see the module docstring; `horizon` as in `free_arc_lengths`)."""
    vx, va = float(vx), float(va)
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    if obs.shape[0] == 0:
        return math.inf
    ox, oy = obs[:, 0], obs[:, 1]
    big_r = body_radius + obs[:, 2]
    r2 = big_r * big_r
    q = ox * ox + oy * oy
    if (q <= r2).any():  # already touching (see free_arc_lengths)
        return 0.0
    speed = abs(vx)
    if speed < _STILL or abs(va) / _TIGHT > speed:  # pure rotation
        return math.inf
    sign = -1.0 if vx < 0 else 1.0
    return _one_arc(va * sign / speed, sign, ox, oy, r2, q, float(horizon))


def free_arc_length_radii(
    vx: float, va: float, obstacles: np.ndarray, body_radii: tuple[float, ...], horizon: float = math.inf
) -> tuple[float, ...]:
    """`free_arc_length` of one command for each of a few body radii, in one pass: the same values bit for bit
    as one call per radius (the same elementwise operations, on a (k, N) array; a max does not depend on the
    order), at about the numpy calls of one call (ObstacleMonitor asks for two or three radii each cycle)."""
    vx, va = float(vx), float(va)
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    k = len(body_radii)
    if obs.shape[0] == 0:
        return (math.inf,) * k
    ox, oy = obs[:, 0], obs[:, 1]
    big_r = np.add.outer(np.asarray(body_radii, dtype=float), obs[:, 2])
    r2 = big_r * big_r
    q = ox * ox + oy * oy
    touching = (q <= r2).any(axis=1)  # already touching at that radius: 0 (see free_arc_lengths)
    speed = abs(vx)
    if speed < _STILL or abs(va) / _TIGHT > speed:  # pure rotation
        return tuple(0.0 if t else math.inf for t in touching.tolist())
    sign = -1.0 if vx < 0 else 1.0
    kappa = va * sign / speed
    half_q = (q - r2) / 2
    w = half_q * kappa - oy
    with np.errstate(invalid="ignore", divide="ignore"):
        minus_g = (ox * sign + np.sqrt(r2 - w * w)) / half_q
    least = np.fmax.reduce(minus_g, axis=1, initial=-math.inf).tolist()
    limit = _g_limit_one(float(horizon), abs(kappa))
    return tuple(
        0.0 if t else _length_one(-m, limit, abs(kappa), float(horizon))
        for t, m in zip(touching.tolist(), least, strict=True)
    )


def _length_one(least: float, limit: float, ka: float, horizon: float) -> float:
    """The tail of `_one_arc`: s_free from the least g of the obstacles and the arc's g limit."""
    if not least < limit:
        return math.inf
    s = _arc_length_one(least, ka)
    return s if s <= horizon else math.inf
