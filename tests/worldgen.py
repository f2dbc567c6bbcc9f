"""Seeded generators of cluttered and corridor worlds for the end-to-end avoidance tests (issue 14).

Every world is a plain `rtcpy_components.world.load_world` YAML document (robot, waypoints, walls, boxes, circles), a
pure function of its seed: the same seed gives the same world on every machine (numpy's PCG64 generator).

Post fields (`post_field`)
    25–30 posts (circles) of radius 0.06–0.15 m scattered in a rectangle between the start and the goal, every
    gap (surface to surface, ‖c_i − c_j‖ − r_i − r_j) at least `min_gap`; open room around (no walls), a clear
    disc of `keep_clear` around the start and the goal; the only waypoint is the goal, straight ahead, so the
    path follower drives into the field and the avoidance has to find its way through it.
    Placement: random sequential addition (a candidate is kept when it respects every gap to the posts kept
    before), with a fresh sub-seed when the rectangle jams before the count is reached.

Corridor worlds (`corridor`)
    A corridor of width `width` along a polyline of 2–3 legs with right-angle turns (an L, or a Z of two L's),
    walls on both sides and across both ends; optionally a box right after each corner (against one wall,
    leaving at least `min_gap` of free width beside it) and a doorway (a cross wall with an opening
    `door_width` wide, off-centre) in one leg. Waypoints: the centre line's corners and its end.

`GeneratedWorld.min_gap` is the narrowest free width the robot may have to pass: the posts' smallest gap, or
the smallest of the corridor width, the free width beside a box and the doorway.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = [
    "AVOID",
    "GeneratedWorld",
    "Outcome",
    "avoid_params",
    "corridor",
    "drive",
    "drive_job",
    "post_field",
    "standstills",
    "suite",
    "table",
]

ROBOT_RADIUS = 0.25  # [m] the simulated robot of systems/avoid.yaml


@dataclass(frozen=True)
class GeneratedWorld:
    name: str
    kind: str  # "posts" or "corridor"
    seed: int
    min_gap: float  # [m] the narrowest free width on the way (module docstring)
    data: dict[str, Any] = field(repr=False)

    @property
    def goal(self) -> tuple[float, float]:
        x, y = self.data["waypoints"][-1]
        return float(x), float(y)

    def yaml(self) -> str:
        head = f"# {self.name}: tests/worldgen.py, {self.kind}, seed {self.seed}, gaps ≥ {self.min_gap:.2f} m\n"
        return head + yaml.safe_dump(self.data, default_flow_style=None, sort_keys=False, width=120)

    def write(self, directory: Path) -> Path:
        path = Path(directory) / f"{self.name}.yaml"
        path.write_text(self.yaml())
        return path


def _r(v: float) -> float:
    return round(float(v), 3)


def post_field(
    seed: int,
    *,
    posts: tuple[int, int] = (25, 30),
    radius: tuple[float, float] = (0.06, 0.15),
    min_gap: float = 0.9,
    length: float = 8.0,
    width: float = 7.0,
    keep_clear: float = 1.2,
) -> GeneratedWorld:
    """A field of posts between the start (0, 0) facing +x and the goal (length, 0) (module docstring)."""
    rng = np.random.default_rng([seed, 1])
    count = int(rng.integers(posts[0], posts[1] + 1))
    ends = np.array([[0.0, 0.0], [length, 0.0]])
    for _ in range(100):
        kept = _scatter(rng, count, radius, min_gap, length, width, ends, keep_clear)
        if len(kept) == count:
            break
        rng = np.random.default_rng([seed, 1, int(rng.integers(1 << 30))])  # jammed: start again
    else:
        raise ValueError(f"cannot place {count} posts with gaps ≥ {min_gap} m in {length} × {width} m")
    gaps = np.hypot(kept[:, None, 0] - kept[None, :, 0], kept[:, None, 1] - kept[None, :, 1])
    gaps = gaps - kept[:, None, 2] - kept[None, :, 2]
    np.fill_diagonal(gaps, np.inf)
    data = {
        "robot": {"start": [0.0, 0.0, 0.0], "radius": ROBOT_RADIUS},
        "waypoints": [[_r(length), 0.0]],
        "circles": [{"center": [_r(x), _r(y)], "radius": _r(r)} for x, y, r in kept],
    }
    name = f"posts_g{round(min_gap * 100)}_s{seed}"
    return GeneratedWorld(name, "posts", seed, math.floor(float(gaps.min()) * 1000) / 1000, data)


def _scatter(
    rng: np.random.Generator,
    count: int,
    radius: tuple[float, float],
    min_gap: float,
    length: float,
    width: float,
    ends: np.ndarray,
    keep_clear: float,
) -> np.ndarray:
    """Random sequential addition of up to `count` posts (x, y, r): candidates drawn 256 at a time, each kept
    when its gap to every post kept before is at least min_gap (module docstring); at most 20 000 candidates."""
    kept = np.zeros((0, 3))
    for _ in range(80):
        c = np.column_stack(
            (
                rng.uniform(1.0, length - 1.0, 256),
                rng.uniform(-width / 2, width / 2, 256),
                rng.uniform(*radius, 256),
            )
        )
        c = c[
            (np.hypot(c[:, None, 0] - ends[None, :, 0], c[:, None, 1] - ends[None, :, 1]) - c[:, None, 2]).min(axis=1)
            >= keep_clear
        ]
        for x, y, r in c:
            if len(kept) == 0 or (np.hypot(kept[:, 0] - x, kept[:, 1] - y) - kept[:, 2] - r >= min_gap).all():
                kept = np.vstack((kept, [x, y, r]))
                if len(kept) == count:
                    return kept
    return kept


def corridor(
    seed: int,
    *,
    width: float | None = None,
    legs: int | None = None,
    boxes_after_corners: bool = True,
    doorway: bool = True,
    door_width: float = 1.5,
    min_gap: float = 1.2,
) -> GeneratedWorld:
    """An L- or Z-shaped corridor with boxes after the corners and a doorway (module docstring)."""
    rng = np.random.default_rng([seed, 2])
    w = float(width if width is not None else rng.choice([2.0, 2.2, 2.4]))
    n_legs = int(legs if legs is not None else rng.choice([2, 2, 3]))
    half = w / 2
    heading = 0
    points = [np.array([0.0, 0.0])]
    for _ in range(n_legs):
        length = float(rng.uniform(4.0, 5.5))
        d = np.array([math.cos(heading * math.pi / 2), math.sin(heading * math.pi / 2)])
        points.append(np.round(points[-1] + d * length, 3))
        heading += int(rng.choice([-1, 1]))
    pts = np.array(points)
    # the walls: the centre line extended 1 m behind the start and past the goal, offset by ±half (mitred at
    # the corners), and a wall across each end
    start_dir = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
    end_dir = (pts[-1] - pts[-2]) / np.linalg.norm(pts[-1] - pts[-2])
    outline = np.vstack((pts[0] - start_dir, pts[1:-1], pts[-1] + end_dir))
    walls = _offset_polyline(outline, +half) + _offset_polyline(outline, -half)
    for p, d in ((outline[0], start_dir), (outline[-1], end_dir)):
        n = np.array([-d[1], d[0]])
        walls.append([*(p + n * half), *(p - n * half)])
    walls = [[_r(v) for v in wall] for wall in walls]
    boxes = []
    gaps = [w]
    if boxes_after_corners:
        for k in range(1, n_legs):
            d = (pts[k + 1] - pts[k]) / np.linalg.norm(pts[k + 1] - pts[k])
            n = np.array([-d[1], d[0]])
            side = float(rng.choice([-1.0, 1.0]))
            depth = float(rng.uniform(min(0.5, w - min_gap), w - min_gap))  # across the corridor
            along = float(rng.uniform(0.4, 0.8))
            centre = pts[k] + d * (half + 0.6 + along / 2) + n * side * (half - depth / 2)
            size = [along, depth] if abs(d[0]) > 0.5 else [depth, along]
            boxes.append({"center": [_r(centre[0]), _r(centre[1])], "size": [_r(size[0]), _r(size[1])], "yaw": 0.0})
            gaps.append(w - depth)
    if doorway:
        # in the first leg, or in the last one if it leaves 1.5 m after its box (which ends by half + 1.4)
        last_fits = float(np.linalg.norm(pts[-1] - pts[-2])) - 0.8 > half + 2.9
        k = int(rng.choice([0, n_legs - 1])) if last_fits else 0
        a, b = pts[k], pts[k + 1]
        leg = float(np.linalg.norm(b - a))
        d = (b - a) / leg
        n = np.array([-d[1], d[0]])
        lo, hi = (2.0, leg - half - 1.0) if k == 0 else (half + 2.9, leg - 0.8)
        at = a + d * float(rng.uniform(lo, hi))
        offset = float(rng.uniform(-(half - door_width / 2), half - door_width / 2))
        lo, hi = offset - door_width / 2, offset + door_width / 2
        if hi < half - 1e-6:
            walls.append([_r(v) for v in (*(at + n * hi), *(at + n * half))])
        if lo > -half + 1e-6:
            walls.append([_r(v) for v in (*(at - n * half), *(at + n * lo))])
        gaps.append(door_width)
    data: dict[str, Any] = {
        "robot": {"start": [0.0, 0.0, 0.0], "radius": ROBOT_RADIUS},
        "waypoints": [[_r(x), _r(y)] for x, y in pts[1:]],
        "walls": walls,
    }
    if boxes:
        data["boxes"] = boxes
    name = f"corridor_w{round(w * 10)}_s{seed}"
    return GeneratedWorld(name, "corridor", seed, round(min(gaps), 3), data)


def _offset_polyline(pts: np.ndarray, offset: float) -> list[list[float]]:
    """Segments of the polyline `pts` offset by `offset` to its left (right when negative), corners mitred."""
    dirs = np.diff(pts, axis=0)
    dirs = dirs / np.linalg.norm(dirs, axis=1)[:, None]
    normals = np.column_stack((-dirs[:, 1], dirs[:, 0]))
    verts = [pts[0] + normals[0] * offset]
    for k in range(1, len(pts) - 1):
        n1, n2 = normals[k - 1], normals[k]
        bis = n1 + n2  # right angles: the mitre point is at offset·(n1 + n2)
        verts.append(pts[k] + bis * offset)
    verts.append(pts[-1] + normals[-1] * offset)
    return [[*verts[i], *verts[i + 1]] for i in range(len(verts) - 1)]


def suite() -> list[GeneratedWorld]:
    """The worlds of `make test`: post fields with gaps ≥ 0.9 m and ≥ 1.2 m, and corridors."""
    worlds = [post_field(s) for s in range(1, 7)]
    worlds += [post_field(s, min_gap=1.2, posts=(25, 26), length=10.0, width=7.5) for s in range(1, 7)]
    worlds += [corridor(s) for s in range(1, 11)]
    return worlds


# -- driving the whole system through a world, in-process on the virtual clock ---------------------------
AVOID = Path(__file__).resolve().parent.parent / "systems" / "avoid.yaml"


@functools.cache
def _shipped_avoidance() -> Any:
    import rtcpy
    from rtcpy_components.obstacle_avoidance import AvoidanceParams

    return AvoidanceParams.of(rtcpy.load_system(AVOID).components["ObstacleAvoidance0"].config)


def avoid_params(**changes: Any) -> Any:
    """The `AvoidanceParams` of systems/avoid.yaml's ObstacleAvoidance0 as shipped (read from the system file,
    once per process), with `changes` (field=value) replaced: the one source of that parameter dict for the
    tests and benches, so that a change to the system file reaches them all."""
    return dataclasses.replace(_shipped_avoidance(), **changes)


STILL_SPEED = 0.01  # [m/s] below this the robot stands still (whatever it turns: it makes no way)


@dataclass(frozen=True)
class Outcome:
    """What one run through a world gave (all times [s] of the virtual clock since activation)."""

    world: str
    reached_goal: bool
    time: float  # to the goal, or the run's length when it was not reached
    collisions: int
    min_clearance: float  # [m] from the robot's edge, the least over the trajectory's rows
    min_clearance_at: tuple[float, str]  # when (t [s]) and in which monitor state it was reached (the same row)
    stopped: float  # total time standing still (|v| < STILL_SPEED, whatever it turns) before the goal
    waiting: float  # time in WAITING
    longest_still_outside_waiting: float  # the longest standstill, its WAITING time taken out
    still_from: float  # when that standstill began
    states: tuple[tuple[float, str], ...]  # ObstacleMonitor's state changes
    events: tuple[str, ...]  # the names of the events emitted (goal, collision, stuck, ...)


def standstills(rows: list[tuple[float, ...]]) -> tuple[float, float, float, float]:
    """(total still time, time in WAITING, the longest still stretch less its WAITING time, when that stretch
    began) [s] from the simulator's trajectory rows (t, x, y, θ, v, ω, monitor state, ...); each row stands for
    the time from the row before it."""
    total = waiting = longest = since = 0.0
    start = run = run_waiting = 0.0
    previous = rows[0][0] if rows else 0.0
    for row in rows:
        t, v, state = float(row[0]), float(row[4]), row[6]
        dt, previous = t - previous, t
        waiting += dt if state == "WAITING" else 0.0
        if abs(v) >= STILL_SPEED:
            run = 0.0
            continue
        if run == 0.0:
            start, run_waiting = t, 0.0
        run += dt
        total += dt
        run_waiting += dt if state == "WAITING" else 0.0
        if run - run_waiting > longest:
            longest, since = run - run_waiting, start
    return total, waiting, longest, since


def table(outcomes: list[Outcome], gaps: dict[str, float]) -> str:
    """The per-world numbers the issue asks for, as a Markdown table: time to goal, time stopped (|v| < 1 cm/s),
    of it in WAITING, the longest standstill outside WAITING, the minimum clearance beyond the robot's radius
    and when and in which state it was reached."""
    columns = ("world", "gaps ≥ [m]", "goal", "time [s]", "stopped [s]", "waiting [s]", "longest still [s]")
    lines = ["| " + " | ".join((*columns, "min clearance [m]")) + " |", "|" + "---|" * 8]
    for o in outcomes:
        gap = gaps.get(o.world)
        lines.append(
            f"| {o.world} | {'' if gap is None else f'{gap:.2f}'} | {'yes' if o.reached_goal else 'NO'} | {o.time:.1f} "
            f"| {o.stopped:.1f} | {o.waiting:.1f} | {o.longest_still_outside_waiting:.1f} "
            f"| {o.min_clearance:.3f} at {o.min_clearance_at[0]:.1f} s {o.min_clearance_at[1]} |"
        )
    return "\n".join(lines) + "\n"


def drive_job(job: tuple[str, tuple[tuple[str, str, str], ...]]) -> Outcome:
    """`drive` for a process pool: (world file, overrides)."""
    path, overrides = job
    return drive(Path(path), overrides=overrides)


def drive(world: Path, *, duration: float = 180.0, overrides: tuple[tuple[str, str, str], ...] = ()) -> Outcome:
    """Run systems/avoid.yaml through `world` on a fresh virtual clock until the goal, a collision or
    `duration` [s], and judge the run from the simulator's trajectory and the monitor's history."""
    import asyncio

    import rtcpy
    from rtcpy_components.world import load_world

    device = f"mem:worldgen-{world.stem}"
    sets = [
        ("Simulator0", "world", str(world)),
        ("PathFollower0", "world", str(world)),
        ("Simulator0", "urg_device", device),
        ("LRFCapture_URG0", "device_port", device),
        *overrides,
    ]

    async def main() -> Outcome:
        system = rtcpy.load_system(AVOID, overrides=sets)
        done = asyncio.Event()
        system.event_listeners.append(
            lambda source, name, data: done.set() if name == "goal" or data.get("fatal") else None
        )
        await system.start()
        try:
            async with asyncio.timeout(duration):
                await done.wait()
        except TimeoutError:
            pass
        finally:
            await system.stop()
        sim, monitor = system.components["Simulator0"], system.components["ObstacleMonitor0"]
        status, rows = sim.extra_status(), list(sim._run.trajectory.items)  # (t, x, y, th, v, w, state)
        total, waiting, longest, since = standstills(rows)
        world_map = load_world(world)
        radius = world_map.robot.radius
        clearances = [world_map.clearance(r[1], r[2], radius, r[0]) for r in rows] or [math.inf]
        worst = int(np.argmin(clearances))  # one computation for how close and when
        names = tuple(e["event"] for e in system.events)
        return Outcome(
            world=world.stem,
            reached_goal="goal" in names,
            time=round(rows[-1][0], 2) if rows else 0.0,
            collisions=int(status["collisions"]),
            min_clearance=round(float(clearances[worst]), 4),
            min_clearance_at=(round(rows[worst][0], 2), rows[worst][6]) if rows else (0.0, ""),
            stopped=round(total, 2),
            waiting=round(waiting, 2),
            longest_still_outside_waiting=round(longest, 2),
            still_from=round(since, 2),
            states=tuple((round(t, 2), s) for t, s in monitor.history),
            events=names,
        )

    return rtcpy.run(main(), clock="virtual")
