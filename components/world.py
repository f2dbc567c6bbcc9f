"""The simulated world: a YAML file of walls, boxes, circles and moving people, and the geometry on it.

    robot: {start: [x, y, theta], radius: 0.25}
    waypoints: [[x, y], ...]                # the last one is the goal
    walls:   [[x1, y1, x2, y2], ...]        # segments
    boxes:   [{center: [x, y], size: [w, h], yaw: 0.0}]
    circles: [{center: [x, y], radius: r}]
    movers:  [{radius: r, path: [[x, y], ...], speed: v, start_time: t}]   # a person; stays at its last point
    faults:  [{t: 12.0, duration: 2.0, type: unplug | garbage | silence | bad_checksum}]

World frame: metres, radians, x right, y up. Everything is vectorised with numpy: `ray_cast` intersects B beams
with every segment and circle at once.
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from rtcpy._system.yaml import load_yaml

__all__ = ["World", "load_world"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class RobotSpec(_Strict):
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius: float = Field(0.25, gt=0)


class Box(_Strict):
    center: tuple[float, float]
    size: tuple[float, float]
    yaw: float = 0.0


class Circle(_Strict):
    center: tuple[float, float]
    radius: float = Field(gt=0)


class Mover(_Strict):
    radius: float = Field(0.25, gt=0)
    path: list[tuple[float, float]] = Field(min_length=1)
    speed: float = Field(0.5, ge=0)
    start_time: float = 0.0


class Fault(_Strict):
    t: float = Field(ge=0)
    duration: float = Field(1.0, ge=0)
    type: Literal["unplug", "garbage", "silence", "bad_checksum"]


class World(_Strict):
    robot: RobotSpec = RobotSpec(start=(0.0, 0.0, 0.0), radius=0.25)
    waypoints: list[tuple[float, float]] = Field(min_length=1)
    walls: list[tuple[float, float, float, float]] = Field(default_factory=list)
    boxes: list[Box] = Field(default_factory=list)
    circles: list[Circle] = Field(default_factory=list)
    movers: list[Mover] = Field(default_factory=list)
    faults: list[Fault] = Field(default_factory=list)

    @cached_property
    def segments(self) -> np.ndarray:
        """(S, 4) static segments: walls and the four sides of every box."""
        segs = [list(w) for w in self.walls]
        for b in self.boxes:
            c, s = np.cos(b.yaw), np.sin(b.yaw)
            hw, hh = b.size[0] / 2, b.size[1] / 2
            corners = [(-hw, -hh), (hw, -hh), (hw, hh), (-hw, hh)]
            pts = [(b.center[0] + c * x - s * y, b.center[1] + s * x + c * y) for x, y in corners]
            for i in range(4):
                segs.append([*pts[i], *pts[(i + 1) % 4]])
        return np.array(segs, dtype=float).reshape(-1, 4)

    @cached_property
    def static_circles(self) -> np.ndarray:
        return np.array([[*c.center, c.radius] for c in self.circles], dtype=float).reshape(-1, 3)

    def mover_circles(self, t: float) -> np.ndarray:
        """(M, 3) movers at time t [s since start]: along their path at `speed`, then standing at the end."""
        out = []
        for m in self.movers:
            path = np.asarray(m.path, dtype=float)
            travelled = max(0.0, t - m.start_time) * m.speed
            seg = np.diff(path, axis=0)
            lengths = np.hypot(seg[:, 0], seg[:, 1]) if len(path) > 1 else np.zeros(0)
            pos = path[-1]
            for i, length in enumerate(lengths):
                if travelled <= length:
                    pos = path[i] + seg[i] * (travelled / length if length else 0.0)
                    break
                travelled -= length
            out.append([pos[0], pos[1], m.radius])
        return np.array(out, dtype=float).reshape(-1, 3)

    def circles_at(self, t: float) -> np.ndarray:
        return np.vstack((self.static_circles, self.mover_circles(t)))

    def ray_cast(self, origin: tuple[float, float], angles: np.ndarray, t: float, max_range: float) -> np.ndarray:
        """Distance [m] along each beam (world angle) to the first surface; inf where nothing within max_range."""
        ox, oy = origin
        dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
        best = np.full(len(angles), np.inf)
        segs = self.segments
        if len(segs):
            x1, y1, x2, y2 = (segs[:, i][None, :] for i in range(4))
            ex, ey = x2 - x1, y2 - y1
            denom = dx * ey - dy * ex
            with np.errstate(divide="ignore", invalid="ignore"):
                tx = ((x1 - ox) * ey - (y1 - oy) * ex) / denom  # distance along the beam
                u = ((x1 - ox) * dy - (y1 - oy) * dx) / denom  # position along the segment
            hit = (np.abs(denom) > 1e-12) & (tx > 1e-9) & (u >= 0) & (u <= 1)
            best = np.minimum(best, np.where(hit, tx, np.inf).min(axis=1))
        circles = self.circles_at(t)
        if len(circles):
            cx, cy, r = (circles[:, i][None, :] for i in range(3))
            fx, fy = ox - cx, oy - cy
            b = fx * dx + fy * dy
            c = fx * fx + fy * fy - r * r
            disc = b * b - c
            sq = np.sqrt(np.maximum(disc, 0.0))
            near = -b - sq
            far = -b + sq
            dist = np.where(near > 1e-9, near, far)
            ok = (disc >= 0) & (dist > 1e-9)
            best = np.minimum(best, np.where(ok, dist, np.inf).min(axis=1))
        return np.where(best <= max_range, best, np.inf)

    def nearest(self, x: float, y: float, t: float) -> tuple[str, float]:
        """The kind of the nearest thing ("wall", "box", "post", "person") and its distance [m] from (x, y)."""
        best = ("nothing", np.inf)
        p = np.array([x, y])
        n_walls = len(self.walls)
        segs = self.segments
        if len(segs):
            a, b = segs[:, :2], segs[:, 2:]
            ab = b - a
            tt = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
            d = np.hypot(*(a + ab * tt[:, None] - p).T)
            i = int(np.argmin(d))
            best = ("wall" if i < n_walls else "box", float(d[i]))
        for kind, circles in (("post", self.static_circles), ("person", self.mover_circles(t))):
            if len(circles):
                d = np.hypot(circles[:, 0] - x, circles[:, 1] - y) - circles[:, 2]
                if d.min() < best[1]:
                    best = (kind, float(d.min()))
        return best

    def clearance(self, x: float, y: float, radius: float, t: float) -> float:
        """Distance [m] from the body's edge to the nearest surface (negative: overlapping)."""
        d = np.inf
        segs = self.segments
        if len(segs):
            p = np.array([x, y])
            a, b = segs[:, :2], segs[:, 2:]
            ab = b - a
            tt = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
            closest = a + ab * tt[:, None]
            d = min(d, float(np.hypot(*(closest - p).T).min()))
        circles = self.circles_at(t)
        if len(circles):
            d = min(d, float((np.hypot(circles[:, 0] - x, circles[:, 1] - y) - circles[:, 2]).min()))
        return d - radius


def load_world(path: str | Path) -> World:
    """Read and validate a world file; a bad one raises rtcpy.SourceError with file and line."""
    doc = load_yaml(path)
    return doc.validate(World)
