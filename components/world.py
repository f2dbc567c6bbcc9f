"""The simulated world: a YAML file of walls, boxes, circles and moving people, and the geometry on it.

    robot: {start: [x, y, theta], radius: 0.25}
    waypoints: [[x, y], ...]                # the last one is the goal
    walls:   [[x1, y1, x2, y2], ...]        # segments
    boxes:   [{center: [x, y], size: [w, h], yaw: 0.0}]
    circles: [{center: [x, y], radius: r}]
    movers:  [{radius: r, path: [[x, y], ...], speed: v, start_time: t}]   # a person; stays at its last point
    faults:  [{t: 12.0, duration: 2.0, type: unplug | garbage | silence | bad_checksum | cover}]
             # cover: every step of the URG answers an error code (a covered or dazzled window)

World frame: metres, radians, x right, y up.

Validated before anything runs (`load_world`, so `rtcpy check` says file:line): every number is finite and within
its bound (coordinates within ±10 km, angles within ±2π rad, radii and sizes positive, times within 10⁶ s); the
lists are bounded (`LIMITS`); the robot may not start inside or overlapping an obstacle (nor a person at t = 0).

The geometry never lets one bad element hide the others: the arrays are built from finite elements only (a
non-finite one, which validation refuses but code could construct, is dropped with a warning) and every
minimum ignores NaN, so `clearance` and `ray_cast` stay true for the rest of the world.

Ray casting scales with what a scan can see, not with beams × obstacles: obstacles beyond the range are culled,
and each remaining one is tested only against the beams inside the angular interval it subtends from the
origin (a circle of radius r at distance d covers φ ± asin(r/d); a segment the arc between its end points).
With beams sorted by angle, each interval is a range of beam indices found by binary search, so a scan costs
O(B log B + N + pairs), pairs ≈ the beams actually covered, instead of B·N; it is done in chunks of bounded
memory. `scan_cost` counts the pairs, so a world that cannot be cast at the sensor's rate is refused up front.
A scan among a few objects (a room: the default world's 8 walls and sides and one person) is cast object by
object on slices of the beams instead (`_cast_room`): there numpy's cost per call, not the pairs, is the price.
"""

from __future__ import annotations

import bisect
import itertools
import logging
import math
import os
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from rtcpy._config.yaml import load_yaml

__all__ = ["LIMITS", "World", "load_world"]

log = logging.getLogger("rtcpy.sim.world")

COORD_LIMIT = 10_000.0  # [m] |x|, |y| of anything
TIME_LIMIT = 1e6  # [s] of any time or duration in a world file
TWO_PI = 2 * math.pi

Coord = Annotated[float, Field(ge=-COORD_LIMIT, le=COORD_LIMIT, description="[m]")]
Angle = Annotated[float, Field(ge=-TWO_PI, le=TWO_PI, description="[rad]")]
Size = Annotated[float, Field(gt=0, le=1000.0, description="[m]")]
Seconds = Annotated[float, Field(ge=0, le=TIME_LIMIT, description="[s]")]
Point = tuple[Coord, Coord]

#: the longest list of each kind a world may hold (a 0.25° scan of 10,000 posts stays well within a cycle)
LIMITS: dict[str, int] = {
    "waypoints": 1_000,
    "walls": 10_000,
    "boxes": 2_500,
    "circles": 10_000,
    "movers": 100,
    "faults": 1_000,
}
MAX_MOVER_PATH = 1_000  # points of one mover's path
_ANGLE_EPS = 1e-9  # [rad] margin of an angular interval: a beam on its edge is tested, not skipped
_SMALL_WORLD = 32  # walls, boxes and posts (each) up to which distances are computed in plain Python
_DENSE_PAIRS = 2_048  # beams × objects up to which a scan tests every pair (no index: cheaper when few)
_PAIRS_PER_CHUNK = 250_000  # beam-object tests per numpy pass (about 20 MB of temporaries)
_FEW_OBJECTS = 32  # segments and circles up to which an evenly spaced scan is cast object by object (`_cast_room`)
_INNER = 1e-6  # [rad] beams this far inside an object's interval hit it (`_cast_room`); those nearer the edge
_OUTER = 1e-7  # [rad]  and up to this far outside are tested one by one


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class RobotSpec(_Strict):
    start: tuple[Coord, Coord, Angle] = (0.0, 0.0, 0.0)
    radius: float = Field(0.25, gt=0, le=10.0)


class Box(_Strict):
    center: Point
    size: tuple[Size, Size]
    yaw: Angle = 0.0


class Circle(_Strict):
    center: Point
    radius: Size


class Mover(_Strict):
    radius: Size = 0.25
    path: list[Point] = Field(min_length=1, max_length=MAX_MOVER_PATH)
    speed: float = Field(0.5, ge=0, le=10.0)
    start_time: Seconds = 0.0


class Fault(_Strict):
    t: Seconds
    duration: Seconds = 1.0
    type: Literal["unplug", "garbage", "silence", "bad_checksum", "cover"]


def _finite_rows(rows: np.ndarray, what: str) -> np.ndarray:
    """The rows of `rows` whose every value is finite; a dropped row is logged (validation refuses them, so
    only a World built in code without validation can have one)."""
    ok = np.isfinite(rows).all(axis=1)
    if not ok.all():
        log.warning("ignoring %d %s with a non-finite value", int((~ok).sum()), what)
    return rows[ok]


def _nanmin(a: np.ndarray) -> float:
    """min(a), ignoring NaN; inf when empty (np.min would give NaN for one NaN, hiding every other value)."""
    if not len(a):
        return math.inf
    m = float(a.min())
    return m if m == m else float(np.min(a, initial=np.inf, where=~np.isnan(a)))


def _segment_distances(x: float, y: float, segs: np.ndarray) -> np.ndarray:
    """Distance [m] from (x, y) to each segment (S, 4): |p − (a + clip(t) (b − a))|, t = (p − a)·(b − a)/|b − a|²."""
    ax, ay = segs[:, 0], segs[:, 1]
    ex, ey = segs[:, 2] - ax, segs[:, 3] - ay
    t = np.clip(((x - ax) * ex + (y - ay) * ey) / np.maximum(ex * ex + ey * ey, 1e-12), 0.0, 1.0)
    return np.hypot(ax + ex * t - x, ay + ey * t - y)


def _box_distances(x: float, y: float, boxes: np.ndarray) -> np.ndarray:
    """Signed distance [m] from (x, y) to each box (K, 6: cx, cy, half-width, half-height, cos yaw, sin yaw),
    negative inside: q = |Rᵀ(p − c)| − h, d = |max(q, 0)| + min(max(qx, qy), 0)."""
    px, py = x - boxes[:, 0], y - boxes[:, 1]
    c, s = boxes[:, 4], boxes[:, 5]
    qx = np.abs(c * px + s * py) - boxes[:, 2]
    qy = np.abs(-s * px + c * py) - boxes[:, 3]
    return np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) + np.minimum(np.maximum(qx, qy), 0.0)


class _Beams:
    """Beam angles ordered for interval lookup: relative to the first beam, mod 2π, ascending (`order` maps back).
    A scan's evenly spaced beams (a URG's) are found by arithmetic, k = ⌈x / step⌉; other sets by binary search.
    Rounding can move a beam across an interval's edge only by far less than the intervals' margin."""

    def __init__(self, angles: np.ndarray) -> None:
        self.ref = float(angles[0]) if len(angles) else 0.0
        rel = _mod_angles(angles - self.ref)
        self.order = np.argsort(rel, kind="stable")
        self.sorted = rel[self.order]
        self.n = len(rel)
        self.step = 0.0
        if self.n > 2 and self.sorted[0] == 0.0:
            step = float(self.sorted[-1]) / (self.n - 1)
            if step > 0 and np.abs(np.diff(self.sorted) - step).max() < 1e-12:
                self.step = step
        #: evenly spaced, ascending as given from the first beam and spanning less than 2π: beam k is at k·step
        self.in_order = (
            bool(self.step) and float(self.sorted[-1]) < TWO_PI - 1e-6 and bool((self.order == np.arange(self.n)).all())
        )

    def rebased(self, ref: float) -> _Beams:
        """The same beams turned to start at `ref` (an evenly spaced set: their order and step are unchanged)."""
        other = object.__new__(_Beams)
        other.__dict__.update(self.__dict__)
        other.ref = ref
        return other

    def count_below(self, x: np.ndarray) -> np.ndarray:
        """How many beams lie below each angle x (x relative to the first beam)."""
        if self.step:
            return np.clip(np.ceil(x / self.step), 0, self.n).astype(np.intp)
        return np.searchsorted(self.sorted, x, "left")

    def count_upto(self, x: np.ndarray) -> np.ndarray:
        """How many beams lie at or below each angle x."""
        if self.step:
            return np.clip(np.floor(x / self.step) + 1, 0, self.n).astype(np.intp)
        return np.searchsorted(self.sorted, x, "right")

    def ranges(self, start: np.ndarray, width: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For objects covering the world angles [start, start + width] (mod 2π), the ranges [lo, hi) of
        sorted beams they cover, and the object of each range. An interval that wraps past 2π gives two ranges;
        width ≥ 2π covers every beam."""
        lo_angle = np.mod(start - self.ref - _ANGLE_EPS, TWO_PI)
        hi_angle = lo_angle + width + 2 * _ANGLE_EPS
        full = width + 2 * _ANGLE_EPS >= TWO_PI
        lo1 = np.where(full, 0, self.count_below(lo_angle))
        hi1 = np.where(full, self.n, self.count_upto(np.minimum(hi_angle, TWO_PI)))
        hi2 = np.where(full, 0, self.count_upto(hi_angle - TWO_PI))  # the wrapped part, [0, hi − 2π]
        objects = np.arange(len(start))
        lo = np.concatenate((lo1, np.zeros_like(hi2)))
        hi = np.concatenate((hi1, hi2))
        obj = np.concatenate((objects, objects))
        keep = hi > lo
        return lo[keep], hi[keep], obj[keep]


def _pairs(lo: np.ndarray, hi: np.ndarray, obj: np.ndarray) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """Every (beam, object) pair of the ranges, in chunks of about `_PAIRS_PER_CHUNK` pairs."""
    counts = hi - lo
    cum = np.cumsum(counts)
    total = int(cum[-1]) if len(cum) else 0
    cuts = [0, *np.searchsorted(cum, np.arange(_PAIRS_PER_CHUNK, total, _PAIRS_PER_CHUNK), "right"), len(lo)]
    for a, b in itertools.pairwise(cuts):
        if b <= a:
            continue
        c = counts[a:b]
        n = int(c.sum())
        first = np.cumsum(c) - c  # where each range starts among the pairs
        beams = np.arange(n) - np.repeat(first - lo[a:b], c)
        yield beams, np.repeat(obj[a:b], c)


def _mod_angles(angles: np.ndarray) -> np.ndarray:
    a = np.mod(angles, TWO_PI)
    return np.where(a >= TWO_PI, a - TWO_PI, a)


class World(_Strict):
    robot: RobotSpec = RobotSpec(start=(0.0, 0.0, 0.0), radius=0.25)
    waypoints: list[Point] = Field(min_length=1, max_length=LIMITS["waypoints"])
    walls: list[tuple[Coord, Coord, Coord, Coord]] = Field(default_factory=list, max_length=LIMITS["walls"])
    boxes: list[Box] = Field(default_factory=list, max_length=LIMITS["boxes"])
    circles: list[Circle] = Field(default_factory=list, max_length=LIMITS["circles"])
    movers: list[Mover] = Field(default_factory=list, max_length=LIMITS["movers"])
    faults: list[Fault] = Field(default_factory=list, max_length=LIMITS["faults"])

    # -- the static geometry, built once ------------------------------------------------------------------
    @cached_property
    def _walls(self) -> np.ndarray:
        return _finite_rows(np.array(self.walls, dtype=float).reshape(-1, 4), "walls")

    @cached_property
    def _boxes(self) -> np.ndarray:
        """(K, 6) cx, cy, half-width, half-height, cos yaw, sin yaw."""
        rows = [[*b.center, b.size[0] / 2, b.size[1] / 2, math.cos(b.yaw), math.sin(b.yaw)] for b in self.boxes]
        return _finite_rows(np.array(rows, dtype=float).reshape(-1, 6), "boxes")

    @cached_property
    def segments(self) -> np.ndarray:
        """(S, 4) static segments: walls, then the four sides of every box."""
        b = self._boxes
        corners = np.array([(-1, -1), (1, -1), (1, 1), (-1, 1)], dtype=float)
        lx = corners[None, :, 0] * b[:, 2:3]
        ly = corners[None, :, 1] * b[:, 3:4]
        px = b[:, 0:1] + b[:, 4:5] * lx - b[:, 5:6] * ly
        py = b[:, 1:2] + b[:, 5:6] * lx + b[:, 4:5] * ly
        sides = np.stack((px, py, np.roll(px, -1, axis=1), np.roll(py, -1, axis=1)), axis=2).reshape(-1, 4)
        return np.vstack((self._walls, sides))

    @cached_property
    def static_circles(self) -> np.ndarray:
        """(N, 3) x, y, radius of the posts."""
        rows = np.array([[*c.center, c.radius] for c in self.circles], dtype=float).reshape(-1, 3)
        return _finite_rows(rows, "circles")

    @cached_property
    def _mover_paths(self) -> list[tuple[float, float, float, list[float], list[tuple[float, float]]]]:
        """Per mover: start_time, speed, radius, the running arc length at each point of its path, the points."""
        out = []
        for i, m in enumerate(self.movers):
            p = np.asarray(m.path, dtype=float).reshape(-1, 2)
            if not (np.isfinite(p).all() and math.isfinite(m.speed * m.start_time * m.radius)):
                log.warning("ignoring mover %d with a non-finite value", i)
                continue
            s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))))
            out.append((m.start_time, m.speed, m.radius, s.tolist(), [(float(x), float(y)) for x, y in p]))
        return out

    def mover_circles(self, t: float) -> np.ndarray:
        """(M, 3) movers at time t [s since start]: along their path at `speed` from `start_time`, then standing
        at its last point. The arc length s = clip((t − start_time)·speed, 0, L) is found in the path's running
        length by binary search (a plain loop: at most 100 movers, and numpy's overhead would dominate)."""
        return np.array(self._mover_rows(t), dtype=float).reshape(-1, 3)

    def _mover_rows(self, t: float) -> list[tuple[float, float, float]]:
        """`mover_circles` as a list of (x, y, r)."""
        out = []
        for start, speed, radius, arc, points in self._mover_paths:
            s = min(max(0.0, (t - start) * speed), arc[-1])
            i = min(max(bisect.bisect_right(arc, s) - 1, 0), max(len(arc) - 2, 0))
            j = min(i + 1, len(arc) - 1)
            seg = arc[j] - arc[i]
            f = (s - arc[i]) / seg if seg > 0 else 0.0
            (x0, y0), (x1, y1) = points[i], points[j]
            out.append((x0 + (x1 - x0) * f, y0 + (y1 - y0) * f, radius))
        return out

    def circles_at(self, t: float) -> np.ndarray:
        return np.vstack((self.static_circles, self.mover_circles(t)))

    # -- distances ------------------------------------------------------------------------------------------
    def _small(self) -> tuple[list[tuple[float, ...]], list[tuple[float, ...]], list[tuple[float, ...]]] | None:
        """The walls (ax, ay, ex, ey, |e|² ≥ 1e-12), boxes and posts as Python floats when there are few of each:
        then `_distances` loops in Python, which is several times cheaper than numpy's per-call cost. Built once
        for the arrays it was built from (a copy of the world with other arrays builds its own)."""
        arrays = (self._walls, self._boxes, self.static_circles)
        cached = self.__dict__.get("_small_rows")
        if cached is not None and all(a is b for a, b in zip(cached[0], arrays, strict=True)):
            return cached[1]  # type: ignore[no-any-return]
        rows = None
        if max(len(a) for a in arrays) <= _SMALL_WORLD:
            walls: list[tuple[float, ...]] = []
            for ax, ay, bx, by in self._walls.tolist():
                ex, ey = bx - ax, by - ay
                walls.append((ax, ay, ex, ey, max(ex * ex + ey * ey, 1e-12)))
            rows = walls, [tuple(b) for b in self._boxes.tolist()], [tuple(c) for c in self.static_circles.tolist()]
        self.__dict__["_small_rows"] = (arrays, rows)
        return rows

    def _distances(self, x: float, y: float, t: float) -> dict[str, float]:
        """The nearest distance [m] from (x, y) to each kind of thing (negative inside a box, post or person)."""
        small = self._small()
        if small is not None:
            return _small_distances(x, y, *small, self._mover_rows(t))
        out = dict.fromkeys(("wall", "box", "post", "person"), math.inf)
        if len(self._walls):
            out["wall"] = _nanmin(_segment_distances(x, y, self._walls))
        if len(self._boxes):
            out["box"] = _nanmin(_box_distances(x, y, self._boxes))
        for kind, c in (("post", self.static_circles), ("person", self.mover_circles(t))):
            if len(c):
                out[kind] = _nanmin(np.hypot(c[:, 0] - x, c[:, 1] - y) - c[:, 2])
        return out

    def nearest(self, x: float, y: float, t: float) -> tuple[str, float]:
        """The kind of the nearest thing ("wall", "box", "post", "person") and its distance [m] from (x, y)."""
        kind, d = min(self._distances(x, y, t).items(), key=lambda kv: kv[1])
        return (kind, d) if math.isfinite(d) else ("nothing", math.inf)

    def clearance(self, x: float, y: float, radius: float, t: float) -> float:
        """Distance [m] from the body's edge to the nearest surface (negative: overlapping, or inside a box).
        A position that is not finite is not clear: −inf, so a collision check never passes on NaN."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return -math.inf
        return min(self._distances(x, y, t).values()) - radius

    # -- ray casting ----------------------------------------------------------------------------------------
    def _visible(self, ox: float, oy: float, t: float, max_range: float) -> tuple[np.ndarray, np.ndarray]:
        """The segments and circles that a beam from (ox, oy) can reach within max_range."""
        segs = self.segments
        segs = segs[_segment_distances(ox, oy, segs) <= max_range]
        circles = self.circles_at(t)
        circles = circles[np.hypot(circles[:, 0] - ox, circles[:, 1] - oy) - circles[:, 2] <= max_range]
        return segs, circles

    @staticmethod
    def _segment_intervals(ox: float, oy: float, segs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start angle and width of the arc each segment subtends from (ox, oy): from one end point's bearing
        to the other's the short way round (< π unless the origin is on the segment's line: then all beams)."""
        a1 = np.arctan2(segs[:, 1] - oy, segs[:, 0] - ox)
        a2 = np.arctan2(segs[:, 3] - oy, segs[:, 2] - ox)
        sweep = np.mod(a2 - a1 + math.pi, TWO_PI) - math.pi
        width = np.where(np.abs(sweep) > math.pi - 1e-6, TWO_PI, np.abs(sweep))
        return np.where(sweep >= 0, a1, a2), width

    @staticmethod
    def _circle_intervals(ox: float, oy: float, circles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start angle and width of the cone φ ± asin(r/d) each circle subtends (all beams from inside)."""
        d = np.hypot(circles[:, 0] - ox, circles[:, 1] - oy)
        half = np.where(d > circles[:, 2], np.arcsin(np.minimum(circles[:, 2] / np.maximum(d, 1e-12), 1.0)), math.pi)
        return np.arctan2(circles[:, 1] - oy, circles[:, 0] - ox) - half, 2 * half

    def _beams(self, angles: np.ndarray, key: bytes | None = None) -> _Beams:
        """`_Beams(angles)`, reused from the previous scan when these are the same offsets from their first angle
        within 1e-12 rad (a URG's scan, turned with the robot: its sort and spacing need not be found again).
        Only evenly spaced sets spanning less than 2π are kept, so the offsets' rounding cannot reorder a beam
        across the 0/2π cut; 1e-12 rad is far below the intervals' margin (_ANGLE_EPS). The very same angles
        as the last call (`key`, their bytes) give the last answer at once (a held heading)."""
        key = angles.tobytes() if key is None else key
        last: tuple[bytes, _Beams] | None = self.__dict__.get("_beams_last")
        if last is not None and last[0] == key:
            return last[1]
        beams = self._new_beams(angles)
        self.__dict__["_beams_last"] = (key, beams)
        return beams

    def _new_beams(self, angles: np.ndarray) -> _Beams:
        """`_beams` of angles other than the last call's."""
        offsets = angles - angles[0] if len(angles) else angles
        cached: tuple[np.ndarray, _Beams] | None = self.__dict__.get("_beams_cache")
        if (
            cached is not None
            and len(cached[0]) == len(offsets) > 0
            and float(np.abs(offsets - cached[0]).max()) <= 1e-12
        ):
            return cached[1].rebased(float(angles[0]))
        beams = _Beams(angles)
        if beams.step and float(beams.sorted[-1]) < TWO_PI - 1e-6:
            self.__dict__["_beams_cache"] = (offsets, beams)
        return beams

    def _directions(self, angles: np.ndarray, key: bytes | None = None) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of the beams' angles (read-only), reused while the very same angles come again, bit for
        bit (their bytes compared: −0.0 is not 0.0): a robot standing or driving straight keeps its heading, and
        so its scan's angles (63 % of the default run's scans); 2 × 1081 cosines cost ~10 µs, the comparison 1.
        `key`: the angles' bytes, if known."""
        key = angles.tobytes() if key is None else key
        cached: tuple[bytes, np.ndarray, np.ndarray] | None = self.__dict__.get("_directions_cache")
        if cached is not None and cached[0] == key:
            return cached[1], cached[2]
        dx, dy = np.cos(angles), np.sin(angles)
        dx.flags.writeable = dy.flags.writeable = False
        self.__dict__["_directions_cache"] = (key, dx, dy)
        return dx, dy

    def scan_cost(self, origin: tuple[float, float], angles: np.ndarray, t: float, max_range: float) -> int:
        """How many beam-object tests `ray_cast` does for this scan (the measure of its cost)."""
        ox, oy = origin
        beams = self._beams(np.asarray(angles, dtype=float))
        segs, circles = self._visible(ox, oy, t, max_range)
        n = 0
        for start, width in (self._segment_intervals(ox, oy, segs), self._circle_intervals(ox, oy, circles)):
            lo, hi, _ = beams.ranges(start, width)
            n += int((hi - lo).sum())
        return n

    def ray_cast(self, origin: tuple[float, float], angles: np.ndarray, t: float, max_range: float) -> np.ndarray:
        """Distance [m] along each beam (world angle) to the first surface; inf where nothing within max_range.

        A beam p + s·(cos a, sin a) meets the segment a→b where s = ((a − p) × e)/(d × e), u = ((a − p) × d)/(d × e)
        with e = b − a, 0 ≤ u ≤ 1, s > 0; a circle at s = −b ± √(b² − c), b = f·d, c = |f|² − r², f = p − c."""
        ox, oy = origin
        angles = np.asarray(angles, dtype=float)
        segs, circles = self.segments, self.circles_at(t)
        objects = len(segs) + len(circles)
        if len(angles) * objects <= _DENSE_PAIRS:  # a few objects or beams: every pair, no index
            return _cast_all_pairs(ox, oy, angles, segs, circles, max_range)
        key = angles.tobytes()
        beams = self._beams(angles, key)
        if objects <= _FEW_OBJECTS and beams.in_order:  # a scan in a room: each object on its beams
            return _cast_room(ox, oy, angles, beams.step, segs, circles, max_range, self._directions(angles, key))
        segs, circles = self._visible(ox, oy, t, max_range)
        order = beams.order
        dx, dy = np.cos(angles[order]), np.sin(angles[order])  # of the angles as given, not their mod 2π
        best = np.full(len(angles), np.inf)
        lo, hi, obj = beams.ranges(*self._segment_intervals(ox, oy, segs))
        for beam, j in _pairs(lo, hi, obj):
            x1, y1 = segs[j, 0] - ox, segs[j, 1] - oy
            ex, ey = segs[j, 2] - segs[j, 0], segs[j, 3] - segs[j, 1]
            bx, by = dx[beam], dy[beam]
            denom = bx * ey - by * ex
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                s = (x1 * ey - y1 * ex) / denom
                u = (x1 * by - y1 * bx) / denom
            hit = (np.abs(denom) > 1e-12) & (s > 1e-9) & (u >= 0) & (u <= 1)
            np.minimum.at(best, beam[hit], s[hit])
        lo, hi, obj = beams.ranges(*self._circle_intervals(ox, oy, circles))
        for beam, j in _pairs(lo, hi, obj):
            fx, fy, r = ox - circles[j, 0], oy - circles[j, 1], circles[j, 2]
            b = fx * dx[beam] + fy * dy[beam]
            disc = b * b - (fx * fx + fy * fy - r * r)
            sq = np.sqrt(np.maximum(disc, 0.0))
            s = np.where(-b - sq > 1e-9, -b - sq, -b + sq)
            hit = (disc >= 0) & (s > 1e-9)
            np.minimum.at(best, beam[hit], s[hit])
        out = np.empty_like(best)
        out[order] = best
        return np.where(out <= max_range, out, np.inf)


def _small_distances(
    x: float,
    y: float,
    walls: list[tuple[float, ...]],
    boxes: list[tuple[float, ...]],
    posts: list[tuple[float, ...]],
    movers: list[tuple[float, float, float]],
) -> dict[str, float]:
    """`World._distances` of a small world in Python floats: the formulas of `_segment_distances` and
    `_box_distances`; a NaN distance is skipped (`d < best` is false), as `_nanmin` does."""
    out = dict.fromkeys(("wall", "box", "post", "person"), math.inf)
    best = math.inf
    for ax, ay, ex, ey, length2 in walls:
        u = ((x - ax) * ex + (y - ay) * ey) / length2
        u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        d = math.hypot(ax + ex * u - x, ay + ey * u - y)
        if d < best:
            best = d
    out["wall"] = best
    best = math.inf
    for cx, cy, hw, hh, c, s in boxes:
        px, py = x - cx, y - cy
        qx, qy = abs(c * px + s * py) - hw, abs(-s * px + c * py) - hh
        d = math.hypot(max(qx, 0.0), max(qy, 0.0)) + min(max(qx, qy), 0.0)
        if d < best:
            best = d
    out["box"] = best
    for kind, circles in (("post", posts), ("person", movers)):
        best = math.inf
        for cx, cy, r in circles:
            d = math.hypot(cx - x, cy - y) - r
            if d < best:
                best = d
        out[kind] = best
    return out


def _room_spans(first: float, width: float, step: float, n: int) -> list[tuple[int, int, int, int]]:
    """The beams k (at k·step from the first beam, k < n) of an object's interval [first, first + width] (first
    relative to the first beam, in [0, 2π)): per part of it (the interval, and the part past 2π wrapped to
    k ≥ 0) that holds beams, (k0, k1, i0, i1): [k0, k1) within `_OUTER` of the interval, [i0, i1) at least
    `_INNER` inside it (i1 ≤ i0: none). The inner range lies within the outer one (a narrower interval, the same
    rounding); a part past 2π exists only when first + width + _OUTER ≥ 2π, so it is computed only then."""
    out = []
    lo, hi = first - _OUTER, first + width + _OUTER
    ilo, ihi = first + _INNER, first + width - _INNER
    k0, k1 = max(0, math.ceil(lo / step)), min(n, math.floor(hi / step) + 1)
    if k1 > k0:
        out.append((k0, k1, max(0, math.ceil(ilo / step)), min(n, math.floor(ihi / step) + 1)))
    if hi - TWO_PI >= 0:
        k0, k1 = max(0, math.ceil((lo - TWO_PI) / step)), min(n, math.floor((hi - TWO_PI) / step) + 1)
        if k1 > k0:
            i0, i1 = max(0, math.ceil((ilo - TWO_PI) / step)), min(n, math.floor((ihi - TWO_PI) / step) + 1)
            out.append((k0, k1, i0, i1))
    return out


def _cast_room(
    ox: float,
    oy: float,
    angles: np.ndarray,
    step: float,
    segs: np.ndarray,
    circles: np.ndarray,
    max_range: float,
    directions: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """`World.ray_cast` of an evenly spaced scan (beam k at angles[0] + k·step) among a few objects: each object
    on the beams of its interval only, as a slice, so a room of walls costs about one test per beam and a
    handful of numpy calls per object (with few objects numpy's cost per call dominates, not the pairs').

    A beam at least `_INNER` inside a well-conditioned object's interval certainly hits it (the hit tests of
    `_cast_all_pairs` hold with room to spare), so it takes s = n / (d × e) for a segment (n = (a − p) × e) and
    s = −b − √(b² − c) for a circle, the same formulas; the few beams near an interval's edges (within `_OUTER`
    outside to `_INNER` inside), and every beam of an object seen edge-on, from very near or very far (distance
    below 1e-4 of its extent: rounding could flip a test), are tested in full. So the answer is
    `_cast_all_pairs`'s. The per-object work is plain Python on floats (a handful of operations, the ranges by
    `_room_spans`); numpy runs only on the beams' slices. `directions`: cos and sin of `angles`, if known
    (`World._directions`)."""
    dx, dy = (np.cos(angles), np.sin(angles)) if directions is None else directions
    best = np.full(len(angles), np.inf)
    ref, n = float(angles[0]), len(angles)
    atan2, hypot, pi = math.atan2, math.hypot, math.pi
    sure: list[tuple[int, int, float, float, float]] = []  # (i0, i1, cross, ey, ex) of each segment's sure beams
    for ax, ay, bx, by in segs.tolist():
        x1, y1, x2, y2 = ax - ox, ay - oy, bx - ox, by - oy
        ex, ey = bx - ax, by - ay
        a1, a2 = atan2(y1, x1), atan2(y2, x2)
        sweep = (a2 - a1 + pi) % TWO_PI - pi
        if abs(sweep) > pi - 1e-6:  # the origin on the segment's line: every beam
            _segment_exact(best, dx, dy, (0, n), x1, y1, ex, ey)
            continue
        length, cross = hypot(ex, ey), x1 * ey - y1 * ex
        far = max(hypot(x1, y1), hypot(x2, y2))
        good = length > 1e-6 and abs(cross) > max(1e-6 * length, 1e-4 * length * far)
        first = ((a1 if sweep >= 0 else a2) - ref) % TWO_PI
        for k0, k1, i0, i1 in _room_spans(first, abs(sweep), step, n):
            if good and i1 > i0:
                sure.append((i0, i1, cross, ey, ex))
            else:
                i0 = i1 = k1
            if k0 < i0:
                _segment_exact(best, dx, dy, (k0, i0), x1, y1, ex, ey)
            if i1 < k1:
                _segment_exact(best, dx, dy, (i1, k1), x1, y1, ex, ey)
    _segments_sure(best, dx, dy, sure)
    inner: list[tuple[int, int, float, float, float]] = []  # (i0, i1, fx, fy, c) of each circle's sure beams
    for cx, cy, r in circles.tolist():
        fx, fy = ox - cx, oy - cy
        d = hypot(fx, fy)
        c = fx * fx + fy * fy - r * r
        if d <= r:  # from inside: every beam
            _circle_exact(best, dx, dy, (0, n), fx, fy, c)
            continue
        half = math.asin(min(r / max(d, 1e-12), 1.0))
        good = r > 1e-6 and d - r > 1e-6 and r > 1e-3 * d
        first = (atan2(-fy, -fx) - half - ref) % TWO_PI
        for k0, k1, i0, i1 in _room_spans(first, 2 * half, step, n):
            if good and i1 > i0:
                inner.append((i0, i1, fx, fy, c))
            else:
                i0 = i1 = k1
            if k0 < i0:
                _circle_exact(best, dx, dy, (k0, i0), fx, fy, c)
            if i1 < k1:
                _circle_exact(best, dx, dy, (i1, k1), fx, fy, c)
    _circles_inner(best, dx, dy, inner)
    return np.where(best <= max_range, best, np.inf)


# sure ranges from which `_segments_sure` and `_circles_inner` cast them in one pass (measured: a post's range is
# a few beams, so batching pays from 3; a wall's is hundreds, where a slice each is as cheap up to about 10)
_BATCH_SEGMENTS = 10
_BATCH_CIRCLES = 3


def _repeat_over(i0: np.ndarray, i1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The beams of the ranges [i0, i1) one after the other, and each range's length (for np.repeat)."""
    counts = i1 - i0
    return np.arange(int(counts.sum())) + np.repeat(i0 - (np.cumsum(counts) - counts), counts), counts


def _segments_sure(
    best: np.ndarray, dx: np.ndarray, dy: np.ndarray, sure: list[tuple[int, int, float, float, float]]
) -> None:
    """The sure beams of segments (`_cast_room`): s = n / (d × e), per range [i0, i1) of (i0, i1, n, ey, ex);
    from `_BATCH_SEGMENTS` ranges on, in one pass over all their (beam, segment) pairs (as `_circles_inner`)."""
    if not sure:
        return
    if len(sure) < _BATCH_SEGMENTS:
        for i0, i1, cross, ey, ex in sure:
            s = cross / (dx[i0:i1] * ey - dy[i0:i1] * ex)
            np.minimum(best[i0:i1], s, out=best[i0:i1])
        return
    lo, hi, crosses, eys, exs = (np.array(column) for column in zip(*sure, strict=True))
    beam, counts = _repeat_over(lo, hi)
    s = np.repeat(crosses, counts) / (dx[beam] * np.repeat(eys, counts) - dy[beam] * np.repeat(exs, counts))
    np.minimum.at(best, beam, s)


def _circles_inner(
    best: np.ndarray, dx: np.ndarray, dy: np.ndarray, inner: list[tuple[int, int, float, float, float]]
) -> None:
    """The sure beams of circles (`_cast_room`): s = −(b + √(b² − c)), b = f·d, per range [i0, i1) of (i0, i1,
    fx, fy, c). A post covers a few beams, so one slice per post costs numpy's per-call price nine times for a
    handful of values: from `_BATCH_CIRCLES` ranges on they are cast in one pass over all their (beam, circle)
    pairs (the ranges' values repeated over their beams, the minimum per beam by `np.minimum.at`), the same
    formula on the same floats."""
    if not inner:
        return
    if len(inner) < _BATCH_CIRCLES:
        for i0, i1, fx, fy, c in inner:
            b = fx * dx[i0:i1] + fy * dy[i0:i1]
            s = -(b + np.sqrt(b * b - c))
            np.minimum(best[i0:i1], s, out=best[i0:i1])
        return
    lo, hi, fxs, fys, cs = (np.array(column) for column in zip(*inner, strict=True))
    beam, counts = _repeat_over(lo, hi)
    b = np.repeat(fxs, counts) * dx[beam] + np.repeat(fys, counts) * dy[beam]
    s = -(b + np.sqrt(b * b - np.repeat(cs, counts)))
    np.minimum.at(best, beam, s)


def _segment_exact(
    best: np.ndarray, dx: np.ndarray, dy: np.ndarray, span: tuple[int, int], x1: float, y1: float, ex: float, ey: float
) -> None:
    """Beams span[0] ≤ k < span[1] against one segment with every hit test of `_cast_all_pairs`."""
    k0, k1 = span
    bx, by = dx[k0:k1], dy[k0:k1]
    denom = bx * ey - by * ex
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        s = (x1 * ey - y1 * ex) / denom
        u = (x1 * by - y1 * bx) / denom
    hit = (np.abs(denom) > 1e-12) & (s > 1e-9) & (u >= 0) & (u <= 1)
    np.minimum(best[k0:k1], np.where(hit, s, np.inf), out=best[k0:k1])


def _circle_exact(
    best: np.ndarray, dx: np.ndarray, dy: np.ndarray, span: tuple[int, int], fx: float, fy: float, c: float
) -> None:
    """Beams span[0] ≤ k < span[1] against one circle (f = p − centre, c = |f|² − r²), with every hit test of
    `_cast_all_pairs`."""
    k0, k1 = span
    b = fx * dx[k0:k1] + fy * dy[k0:k1]
    disc = b * b - c
    sq = np.sqrt(np.maximum(disc, 0.0))
    s = np.where(-b - sq > 1e-9, -b - sq, -b + sq)
    np.minimum(best[k0:k1], np.where((disc >= 0) & (s > 1e-9), s, np.inf), out=best[k0:k1])


def _cast_all_pairs(
    ox: float, oy: float, angles: np.ndarray, segs: np.ndarray, circles: np.ndarray, max_range: float
) -> np.ndarray:
    """`World.ray_cast` of every beam against every segment and circle at once (the formulas there): for a
    world of a few objects, cheaper than finding the beams each one covers. Objects × beams, so that numpy's
    inner loops run along the beams."""
    dx, dy = np.cos(angles)[None], np.sin(angles)[None]
    best = np.full(len(angles), np.inf)
    if len(segs):
        x1, y1 = (segs[:, 0] - ox)[:, None], (segs[:, 1] - oy)[:, None]
        ex, ey = (segs[:, 2] - segs[:, 0])[:, None], (segs[:, 3] - segs[:, 1])[:, None]
        denom = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            s = (x1 * ey - y1 * ex) / denom
            u = (x1 * dy - y1 * dx) / denom
        hit = (np.abs(denom) > 1e-12) & (s > 1e-9) & (u >= 0) & (u <= 1)
        best = np.where(hit, s, np.inf).min(axis=0)
    if len(circles):
        fx, fy, r = (ox - circles[:, 0])[:, None], (oy - circles[:, 1])[:, None], circles[:, 2][:, None]
        b = fx * dx + fy * dy
        disc = b * b - (fx * fx + fy * fy - r * r)
        sq = np.sqrt(np.maximum(disc, 0.0))
        s = np.where(-b - sq > 1e-9, -b - sq, -b + sq)
        best = np.minimum(best, np.where((disc >= 0) & (s > 1e-9), s, np.inf).min(axis=0))
    return np.where(best <= max_range, best, np.inf)


def _check_sizes(data: Any) -> list[tuple[tuple[str | int, ...], str]]:
    """Lists longer than `LIMITS` (checked before validation, so the message does not quote the list)."""
    problems: list[tuple[tuple[str | int, ...], str]] = []
    if not isinstance(data, dict):
        return problems
    for key, limit in LIMITS.items():
        items = data.get(key)
        if isinstance(items, list) and len(items) > limit:
            problems.append(((key,), f"{key}: {len(items)} items; a world holds at most {limit}"))
    for i, m in enumerate(data.get("movers") or []):
        path = m.get("path") if isinstance(m, dict) else None
        if isinstance(path, list) and len(path) > MAX_MOVER_PATH:
            problems.append(
                (("movers", i, "path"), f"movers.{i}.path: {len(path)} points; a path has at most {MAX_MOVER_PATH}")
            )
    return problems


_LOADED: dict[tuple[str, int, int], World] = {}  # the last few worlds read, by (path, mtime, size)


def load_world(path: str | Path) -> World:
    """Read and validate a world file (module docstring); a bad one raises rtcpy.SourceError with file and line.
    A file read before and unchanged since (same mtime and size) is not parsed again: `check` and activation
    of the Simulator and the PathFollower read the same file, and a 10,000-post world takes seconds to parse."""
    try:
        st = os.stat(path)
        key = (str(Path(path).resolve()), st.st_mtime_ns, st.st_size)
    except OSError:
        key = None  # load_yaml says why
    if key is not None and key in _LOADED:
        return _LOADED[key]
    world = _load_world(path)
    if key is not None:
        while len(_LOADED) >= 4:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = world
    return world


def _load_world(path: str | Path) -> World:
    doc = load_yaml(path)
    for where, message in _check_sizes(doc.data)[:1]:
        raise doc.error(where, message)
    world = doc.validate(World)
    x, y, _ = world.robot.start
    r = world.robot.radius
    kind, d = world.nearest(x, y, 0.0)
    if d - r < 0:
        raise doc.error(
            ("robot", "start"),
            f"robot.start ({x:g}, {y:g}): the robot (radius {r:g} m) starts inside or overlapping a {kind} "
            f"({r - d:.3f} m deep); move the start or the {kind}",
        )
    return world
