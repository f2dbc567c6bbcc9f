"""The simulated world: validated finite and bounded at load (file:line), NaN-proof geometry, and ray casting that
scales with what a scan can see while giving exactly the all-pairs answer."""

from __future__ import annotations

import itertools
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import SourceError, load_system
from rtcpy_components.world import LIMITS, World, load_world

from . import zygote
from .conftest import ROOT

DEFAULT = ROOT / "configs" / "worlds" / "default.yaml"
AVOID = ROOT / "systems" / "avoid.yaml"
NAN_WALL = "  - [100.0, 100.0, .nan, 101.0]\n"


def default_with_nan_wall(tmp_path: Path) -> Path:
    """The issue's world: the default world and one far wall with a NaN."""
    text = DEFAULT.read_text().replace("  - [14.0, -1.6, 14.0, 1.6]\n", "  - [14.0, -1.6, 14.0, 1.6]\n" + NAN_WALL)
    assert NAN_WALL in text
    f = tmp_path / "nan_wall.yaml"
    f.write_text(text)
    return f


def line_of(f: Path, needle: str) -> int:
    return next(i for i, line in enumerate(f.read_text().splitlines(), 1) if needle in line)


# -- validation --------------------------------------------------------------------------------------------
def test_a_nan_wall_is_refused_at_load_with_its_line(tmp_path: Path) -> None:
    f = default_with_nan_wall(tmp_path)
    with pytest.raises(SourceError) as e:
        load_world(f)
    assert e.value.line == line_of(f, ".nan") and "walls.4.2" in e.value.message and "finite" in e.value.message


def test_rtcpy_check_refuses_the_nan_wall_world(tmp_path: Path) -> None:
    f = default_with_nan_wall(tmp_path)
    with pytest.raises(SourceError) as e:
        load_system(AVOID, overrides=[("Simulator0", "world", str(f))])
    assert e.value.file == str(f)
    system = tmp_path / "avoid.yaml"
    system.write_text(AVOID.read_text().replace("../configs/worlds/default.yaml", str(f)).replace("../", f"{ROOT}/"))
    p = subprocess.run(
        zygote.command("check", str(system)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode != 0 and f"{f}:{line_of(f, '.nan')}:" in p.stderr + p.stdout


def world_text(**parts: object) -> str:
    data: dict[str, object] = {"robot": {"start": [0.0, 0.0, 0.0], "radius": 0.25}, "waypoints": [[5.0, 0.0]]}
    data.update(parts)
    return yaml.safe_dump(data)


# every number of a world, each a path into the YAML data: a bad value there must be refused, naming that path
SAMPLE = {
    "robot": {"start": [0.0, 0.0, 0.0], "radius": 0.25},
    "waypoints": [[5.0, 0.0]],
    "walls": [[-1.0, -2.0, 9.0, -2.0]],
    "boxes": [{"center": [4.0, 1.0], "size": [0.5, 0.8], "yaw": 0.0}],
    "circles": [{"center": [3.0, -1.0], "radius": 0.2}],
    "movers": [{"radius": 0.25, "path": [[6.0, -1.5], [6.0, 1.5]], "speed": 0.5, "start_time": 1.0}],
    "faults": [{"t": 2.0, "duration": 1.0, "type": "silence"}],
}
NUMBERS = [
    ("robot", "start", 0),
    ("robot", "start", 2),
    ("robot", "radius"),
    ("waypoints", 0, 1),
    ("walls", 0, 2),
    ("boxes", 0, "center", 0),
    ("boxes", 0, "size", 1),
    ("boxes", 0, "yaw"),
    ("circles", 0, "center", 1),
    ("circles", 0, "radius"),
    ("movers", 0, "radius"),
    ("movers", 0, "path", 1, 0),
    ("movers", 0, "speed"),
    ("movers", 0, "start_time"),
    ("faults", 0, "t"),
    ("faults", 0, "duration"),
]
BAD = st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e7, -1e7])


def test_the_sample_world_is_valid(tmp_path: Path) -> None:
    f = tmp_path / "w.yaml"
    f.write_text(yaml.safe_dump(SAMPLE))
    load_world(f)


@settings(max_examples=60, deadline=None)
@given(where=st.sampled_from(NUMBERS), bad=BAD)
def test_every_number_is_finite_and_bounded(tmp_path_factory: pytest.TempPathFactory, where: tuple, bad: float) -> None:
    data = yaml.safe_load(yaml.safe_dump(SAMPLE))
    node = data
    for part in where[:-1]:
        node = node[part]
    node[where[-1]] = bad
    f = tmp_path_factory.mktemp("w") / "w.yaml"
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(SourceError) as e:
        load_world(f)
    assert ".".join(map(str, where)) in e.value.message


@pytest.mark.parametrize(
    "parts",
    [
        {"boxes": [{"center": [0.0, 0.0], "size": [3.0, 3.0]}]},  # wholly inside a box: no side touches it
        {"boxes": [{"center": [0.3, 0.0], "size": [0.2, 0.2]}]},
        {"walls": [[0.1, -1.0, 0.1, 1.0]]},
        {"circles": [{"center": [0.0, 0.3], "radius": 0.1}]},
        {"movers": [{"path": [[0.2, 0.2], [5.0, 5.0]], "start_time": 3.0}]},  # a person there at t = 0
    ],
)
def test_a_robot_starting_in_an_obstacle_is_refused(tmp_path: Path, parts: dict) -> None:
    f = tmp_path / "w.yaml"
    f.write_text(world_text(**parts))
    with pytest.raises(SourceError) as e:
        load_world(f)
    assert e.value.line == line_of(f, "start:") and "overlapping" in e.value.message


def test_list_sizes_are_bounded_with_a_short_message(tmp_path: Path) -> None:
    n = LIMITS["walls"] + 1
    f = tmp_path / "w.yaml"
    f.write_text(world_text(walls=[[10.0, float(i), 11.0, float(i)] for i in range(n)]))
    with pytest.raises(SourceError) as e:
        load_world(f)
    assert f"{n} items" in e.value.message and str(LIMITS["walls"]) in e.value.message and len(str(e.value)) < 300
    f.write_text(world_text(movers=[{"path": [[5.0, float(i)] for i in range(1001)]}]))
    with pytest.raises(SourceError, match="movers.0.path: 1001 points"):
        load_world(f)


# -- NaN never hides the rest of the world ------------------------------------------------------------------
def test_a_nan_element_does_not_blind_the_collision_check() -> None:
    """If a NaN ever got in (a World built in code, unvalidated), the box is still there for clearance and rays."""
    good = load_world(DEFAULT)
    bad = good.model_copy(update={"walls": [*good.walls, (100.0, 100.0, math.nan, 101.0)]})
    x, y = 8.0 - 0.25 - 0.25 + 0.071, 0.45  # the body 7.1 cm into the box's left side, as in the issue
    assert bad.clearance(x, y, 0.25, 0.0) == pytest.approx(-0.071)
    assert bad.nearest(x, y, 0.0)[0] == "box"
    d = bad.ray_cast((6.0, 0.45), np.array([0.0]), 0.0, 30.0)
    assert d[0] == pytest.approx(8.0 - 0.25 - 6.0)
    posts = good.model_copy(update={"circles": [*good.circles]})
    posts.__dict__["static_circles"] = np.array([[7.0, 0.0, 0.3], [np.nan, 0.0, 0.1]])  # even past the builder
    assert posts.clearance(7.0, 0.5, 0.25, 0.0) == pytest.approx(-0.05)


def test_a_position_that_is_not_finite_is_not_clear() -> None:
    assert load_world(DEFAULT).clearance(math.nan, 0.0, 0.25, 0.0) == -math.inf


# -- ray casting: the all-pairs answer, at a fraction of the tests -------------------------------------------
def brute_ray_cast(w: World, origin: tuple[float, float], angles: np.ndarray, t: float, max_range: float) -> np.ndarray:
    """Every beam against every segment and circle (the reference)."""
    ox, oy = origin
    dx, dy = np.cos(angles)[:, None], np.sin(angles)[:, None]
    best = np.full(len(angles), np.inf)
    s = w.segments
    if len(s):
        ex, ey = (s[:, 2] - s[:, 0])[None], (s[:, 3] - s[:, 1])[None]
        den = dx * ey - dy * ex
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            tx = ((s[:, 0] - ox)[None] * ey - (s[:, 1] - oy)[None] * ex) / den
            u = ((s[:, 0] - ox)[None] * dy - (s[:, 1] - oy)[None] * dx) / den
        hit = (np.abs(den) > 1e-12) & (tx > 1e-9) & (u >= 0) & (u <= 1)
        best = np.minimum(best, np.where(hit, tx, np.inf).min(axis=1))
    c = w.circles_at(t)
    if len(c):
        fx, fy = (ox - c[:, 0])[None], (oy - c[:, 1])[None]
        b = fx * dx + fy * dy
        disc = b * b - (fx * fx + fy * fy - c[:, 2][None] ** 2)
        sq = np.sqrt(np.maximum(disc, 0))
        dist = np.where(-b - sq > 1e-9, -b - sq, -b + sq)
        best = np.minimum(best, np.where((disc >= 0) & (dist > 1e-9), dist, np.inf).min(axis=1))
    return np.where(best <= max_range, best, np.inf)


coord = st.floats(-10, 10)
worlds = st.builds(
    lambda walls, boxes, circles, movers: World(
        waypoints=[(1.0, 0.0)], walls=walls, boxes=boxes, circles=circles, movers=movers
    ),
    st.lists(st.tuples(coord, coord, coord, coord), max_size=8),
    st.lists(
        st.builds(
            lambda c, s, yaw: {"center": c, "size": s, "yaw": yaw},
            st.tuples(coord, coord),
            st.tuples(st.floats(0.05, 3), st.floats(0.05, 3)),
            st.floats(-3, 3),
        ),
        max_size=4,
    ),
    st.lists(
        st.builds(lambda c, r: {"center": c, "radius": r}, st.tuples(coord, coord), st.floats(0.01, 3)), max_size=20
    ),
    st.lists(
        st.builds(
            lambda p, v, t0: {"path": p, "speed": v, "start_time": t0},
            st.lists(st.tuples(coord, coord), min_size=1, max_size=4),
            st.floats(0, 2),
            st.floats(0, 3),
        ),
        max_size=3,
    ),
)


@settings(max_examples=150, deadline=None)
@given(
    w=worlds,
    origin=st.tuples(coord, coord),
    heading=st.floats(-10, 10),
    t=st.floats(0, 10),
    max_range=st.floats(0.5, 30),
    scattered=st.lists(st.floats(-20, 20), min_size=1, max_size=40),
)
def test_ray_cast_equals_all_pairs(w, origin, heading, t, max_range, scattered) -> None:
    for angles in (heading + (np.arange(1081) - 540) * (2 * np.pi / 1440), np.array(scattered)):
        ours = w.ray_cast(origin, angles, t, max_range)
        ref = brute_ray_cast(w, origin, angles, t, max_range)
        assert np.array_equal(np.isinf(ours), np.isinf(ref))
        np.testing.assert_allclose(ours[np.isfinite(ours)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)


def forest(n: int, radius: float = 0.15, seed: int = 1) -> World:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-50, 50, (4 * n, 2))
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > 1.0][:n]
    return World(waypoints=[(1.0, 0.0)], circles=[{"center": tuple(p), "radius": radius} for p in pts])


def test_a_scan_of_ten_thousand_posts_tests_only_the_beams_they_cover() -> None:
    """The cost is counted, not timed: all pairs would be 1081 × 10,000 = 10.8 M tests."""
    w = forest(10_000)
    angles = (np.arange(1081) - 540) * (2 * np.pi / 1440)
    cost = w.scan_cost((0.0, 0.0), angles, 0.0, 60.0)
    assert cost < 1081 * 10_000 / 200
    ours = w.ray_cast((0.0, 0.0), angles, 0.0, 60.0)
    np.testing.assert_allclose(ours, brute_ray_cast(w, (0.0, 0.0), angles, 0.0, 60.0), atol=1e-9)


def test_a_turning_scan_reuses_its_beams_and_stays_exact() -> None:
    """A URG's beams are the same offsets turned with the robot: their sort is found once and reused (the cache
    keeps one _Beams), and every scan still equals all pairs, also one of another spacing after them."""
    w = forest(300)
    offsets = (np.arange(1081) - 540) * (2 * np.pi / 1440)
    kept = []
    for heading in np.linspace(-7.0, 7.0, 15):
        ours = w.ray_cast((0.3, -0.2), heading + offsets, 0.0, 40.0)
        np.testing.assert_allclose(ours, brute_ray_cast(w, (0.3, -0.2), heading + offsets, 0.0, 40.0), atol=1e-9)
        kept.append(w.__dict__["_beams_cache"][1])
    assert all(b is kept[0] for b in kept)
    other = 1.0 + (np.arange(1081) - 540) * (2 * np.pi / 720)  # 0.5° apart: not the cached set
    np.testing.assert_allclose(
        w.ray_cast((0.3, -0.2), other, 0.0, 40.0), brute_ray_cast(w, (0.3, -0.2), other, 0.0, 40.0), atol=1e-9
    )


def test_obstacles_beyond_the_range_cost_nothing() -> None:
    w = World(waypoints=[(1.0, 0.0)], circles=[{"center": (100.0 + i, 0.0), "radius": 0.2} for i in range(100)])
    assert w.scan_cost((0.0, 0.0), np.linspace(-2, 2, 1081), 0.0, 60.0) == 0


def test_movers_walk_their_path_then_stand() -> None:
    w = World(
        waypoints=[(1.0, 0.0)],
        movers=[
            {"path": [(0.0, 0.0), (3.0, 0.0), (3.0, 0.0), (3.0, 4.0)], "speed": 1.0, "start_time": 1.0},
            {"path": [(9.0, 9.0)], "speed": 2.0},
        ],
    )
    at = {t: w.mover_circles(t)[:, :2].tolist() for t in (0.0, 1.0, 2.5, 4.0, 6.0, 100.0)}
    assert at[0.0][0] == at[1.0][0] == [0.0, 0.0]
    assert at[2.5][0] == pytest.approx([1.5, 0.0])
    assert at[4.0][0] == pytest.approx([3.0, 0.0])
    assert at[6.0][0] == pytest.approx([3.0, 2.0])
    assert at[100.0][0] == pytest.approx([3.0, 4.0])
    assert all(v[1] == [9.0, 9.0] for v in at.values())


@settings(max_examples=60, deadline=None)
@given(
    k=st.lists(st.integers(0, 1080), min_size=2, max_size=8),
    r=st.lists(st.floats(0.3, 20), min_size=8, max_size=8),
    heading=st.sampled_from([0.0, 0.1, -math.pi, math.pi / 4]),
    along=st.floats(1e-6, 5.0),
)
def test_a_room_scan_is_exact_on_the_edges(k, r, heading, along) -> None:
    """A room's scan tests each object on the beams of its interval, in full only near the interval's edges
    (`_cast_room`): walls and posts whose end points and rims lie exactly on beams, walls seen edge-on (on the
    line through the origin) and from a metre to ten thousand times their length, give the all-pairs answer."""
    angles = heading + (np.arange(1081) - 540) * (2 * np.pi / 1440)
    ends = [(r[i % 8] * math.cos(angles[j]), r[i % 8] * math.sin(angles[j])) for i, j in enumerate(k)]
    walls = [(*a, *b) for a, b in itertools.pairwise(ends)]
    a = angles[k[0]]
    walls.append((along * math.cos(a), along * math.sin(a), 2 * along * math.cos(a), 2 * along * math.sin(a)))
    walls.append((1.0, -1e-4 * along, 1.0, 1e-4 * along))  # tiny and far, relative to its length
    circles = [{"center": (r[1] * math.cos(angles[j]), r[1] * math.sin(angles[j])), "radius": 0.05} for j in k[:2]]
    w = World(waypoints=[(1.0, 0.0)], walls=walls, circles=circles)
    ours = w.ray_cast((0.0, 0.0), angles, 0.0, 30.0)
    ref = brute_ray_cast(w, (0.0, 0.0), angles, 0.0, 30.0)
    assert np.array_equal(np.isinf(ours), np.isinf(ref))
    np.testing.assert_allclose(ours[np.isfinite(ours)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)
