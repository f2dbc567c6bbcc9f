"""Issue 14: the whole system (systems/avoid.yaml) through seeded cluttered and corridor worlds (tests/worldgen.py)
and through the post field of the issue's deadlock, in-process on the virtual clock, two worlds at a time in
worker processes, each judged from the simulator's trajectory and report:

- it reaches the goal, with no collision and no `stuck` report;
- it never stands still (|v| < 1 cm/s, whatever it turns) for more than waittime + 5 s outside WAITING;
- in worlds whose gaps are all 1.2 m or wider, it keeps at least 0.15 m beyond the robot's radius.

The configuration is systems/avoid.yaml as shipped everywhere (body_radius 0.3 m: the robot's 0.25 m and 5 cm,
which goes through the 0.9 m post fields): the 0.15 m come from ObstacleAvoidance keeping its room
(body_radius + space = 0.45 m, 0.2 m beyond the robot) wherever it has it, its turns to keep it counted per new
ground (rtcpy_components.obstacle_avoidance), and from ObstacleMonitor's keep_clear (0.15 m): an arc that would
graze something beside the body in RUNNING is blocked, so the avoid side steers round it instead of the stop side
driving past (rtcpy_components.obstacle_monitor). A world that falls short would go to KNOWN_SHORT with its
reason (empty now; strict: its test fails the day it passes). The per-world times and clearances are written to
a table (worlds.md under pytest's temporary directory; its path is printed).
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import yaml

import rtcpy
from rtcpy_components.world import load_world

from . import worldgen
from .worldgen import AVOID, Outcome, drive_job, standstills

WORLDS = worldgen.suite()
DEADLOCK = Path(__file__).parent / "worlds" / "posts_deadlock.yaml"
CLEARANCE = 0.15  # [m] beyond the robot's radius, where every gap is 1.2 m or wider
ROOMY_GAP = 1.2  # [m]
KNOWN_SHORT: dict[str, str] = {}  # world → why it falls short of CLEARANCE (strict: empty since issue 14's last
# three, posts_g120_s3/s4, the room's turns counted per avoidance, and corridor_w24_s3, the stop side's grazing)


@pytest.fixture(scope="module")
def waittime() -> float:
    return float(rtcpy.load_system(AVOID).components["ObstacleMonitor0"].config.waittime)


@pytest.fixture(scope="module")
def outcomes(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest) -> dict[str, Outcome]:
    """Every world driven once, in worker processes (spawned: a fresh interpreter, no state of pytest's), at
    most two at a time (the suite's machine has two cores); the table of times goes to worlds.md."""
    directory = tmp_path_factory.mktemp("worlds")
    jobs = [(str(w.write(directory)), ()) for w in WORLDS]
    jobs.append((str(DEADLOCK), ()))
    workers = max(1, min(2, os.cpu_count() or 1))
    with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        done = list(pool.map(drive_job, jobs))
    path = directory / "worlds.md"
    path.write_text(worldgen.table(done, {w.name: w.min_gap for w in WORLDS}))
    plugins = request.config.pluginmanager
    reporter, capture = plugins.get_plugin("terminalreporter"), plugins.get_plugin("capturemanager")
    if reporter is not None and capture is not None:
        with capture.global_and_fixture_disabled():  # (fixture output is captured otherwise)
            reporter.write_line(f"\nissue 14 worlds, time to goal and time stopped: {path}")
    return {o.world: o for o in done}


def judge(o: Outcome, waittime: float, clearance: float | None) -> None:
    story = f"{o.world}: states {o.states[-6:]}, events {o.events}"
    assert o.reached_goal, f"goal not reached in {o.time} s; {story}"
    assert o.collisions == 0, story
    assert "stuck" not in o.events, story
    assert o.longest_still_outside_waiting <= waittime + 5, (
        f"stood {o.longest_still_outside_waiting} s from {o.still_from} s; {story}"
    )
    if clearance is None:
        return
    kept = o.min_clearance >= clearance
    if o.world in KNOWN_SHORT:  # strict: a world that now keeps its margin must leave the list
        assert not kept, f"{o.world} now keeps {o.min_clearance} m: remove it from KNOWN_SHORT"
        pytest.xfail(f"clearance {o.min_clearance} m at {o.min_clearance_at}: {KNOWN_SHORT[o.world]}")
    assert kept, f"clearance {o.min_clearance} m at {o.min_clearance_at}; {story}"


@pytest.mark.parametrize("world", WORLDS, ids=[w.name for w in WORLDS])
def test_reaches_the_goal_without_standing_and_with_margin(world, outcomes, waittime) -> None:
    judge(outcomes[world.name], waittime, CLEARANCE if world.min_gap >= ROOMY_GAP else None)


def test_the_deadlock_of_issue_14_is_gone(outcomes, waittime) -> None:
    """Before the fix, systems/avoid.yaml in this field handed back to RUNNING beside a post at t = 16.1 s, was
    turned into it (STOP at 19.2 s, AVOID at 24.2 s), brushed it and stood from t = 29.7 s to the end of the run
    (240 s), the post inside its contact radius, turning ever slower toward it. Now: the goal at 45 s."""
    judge(outcomes[DEADLOCK.stem], waittime, None)
    assert outcomes[DEADLOCK.stem].time < 90


def test_the_suite_has_what_the_issue_asks_for() -> None:
    kinds = [w.kind for w in WORLDS]
    assert len(WORLDS) >= 20 and kinds.count("posts") >= 10 and kinds.count("corridor") >= 8
    assert sum(w.min_gap >= ROOMY_GAP for w in WORLDS) >= 10  # where the clearance is judged
    assert set(KNOWN_SHORT) <= {w.name for w in WORLDS if w.min_gap >= ROOMY_GAP} and len(KNOWN_SHORT) <= 3


def test_the_table_has_a_row_per_world_with_its_times() -> None:
    o = Outcome("w1", True, 31.25, 0, 0.2041, (12.5, "AVOID"), 5.5, 4.9, 0.3, 10.0, (), ("goal",))
    text = worldgen.table([o], {"w1": 1.2})
    header, rule, row = text.splitlines()
    assert "time [s]" in header and "stopped [s]" in header and rule.count("---") == 8
    assert row == "| w1 | 1.20 | yes | 31.2 | 5.5 | 4.9 | 0.3 | 0.204 at 12.5 s AVOID |"


# -- the generator ------------------------------------------------------------------------------------------
def surface_gaps(circles: np.ndarray) -> np.ndarray:
    d = np.hypot(circles[:, None, 0] - circles[None, :, 0], circles[:, None, 1] - circles[None, :, 1])
    g = d - circles[:, None, 2] - circles[None, :, 2]
    return g[np.triu_indices(len(circles), 1)]


@pytest.mark.parametrize("seed", range(1, 9))
@pytest.mark.parametrize("min_gap", [0.9, 1.2])
def test_post_fields_are_seeded_and_keep_their_gaps(tmp_path, seed, min_gap) -> None:
    kw = {} if min_gap == 0.9 else dict(min_gap=1.2, posts=(25, 26), length=10.0, width=7.5)
    world = worldgen.post_field(seed, **kw)
    assert world.yaml() == worldgen.post_field(seed, **kw).yaml()  # the same seed, the same world
    assert world.yaml() != worldgen.post_field(seed + 100, **kw).yaml()
    loaded = load_world(world.write(tmp_path))  # a valid world file
    circles = loaded.static_circles
    assert 25 <= len(circles) <= 30
    assert ((circles[:, 2] >= 0.06) & (circles[:, 2] <= 0.15)).all()
    assert surface_gaps(circles).min() >= min_gap and world.min_gap >= min_gap
    assert loaded.walls == [] and loaded.boxes == []  # open room around
    start, goal = np.array(loaded.robot.start[:2]), np.array(loaded.waypoints[-1])
    for end in (start, goal):
        assert (np.hypot(*(circles[:, :2] - end).T) - circles[:, 2] >= 1.2).all()


@pytest.mark.parametrize("seed", range(1, 13))
def test_corridors_turn_have_boxes_after_corners_and_doorways(tmp_path, seed) -> None:
    world = worldgen.corridor(seed)
    loaded = load_world(world.write(tmp_path))
    corners = len(loaded.waypoints) - 1
    assert corners in (1, 2)  # an L or a Z
    assert len(loaded.boxes) == corners  # one box right after each corner
    assert world.min_gap >= 1.2
    # the doorway: a cross wall leaving 1.5 m open (one or two wall pieces across the corridor)
    data = yaml.safe_load(world.yaml())
    assert len(data["walls"]) >= 2 * (corners + 1) + 2 + 1
    path = [loaded.robot.start[:2], *loaded.waypoints]
    # every waypoint of the centre line is free of every wall and box by more than the robot
    for x, y in path:
        assert loaded.clearance(x, y, loaded.robot.radius, 0.0) > 0.3


def test_standstills_are_counted_from_the_trajectory() -> None:
    rows = [
        (t * 0.1, 0, 0, 0, v, 0.0, s)
        for t, (v, s) in enumerate(
            [(0.3, "RUNNING")] * 5
            + [(0.0, "STOP")]
            + [(0.0, "WAITING")] * 50
            + [(0.005, "AVOID")] * 20
            + [(0.2, "AVOID")] * 5
        )
    ]
    total, waiting, longest, since = standstills(rows)
    assert total == pytest.approx(7.1) and waiting == pytest.approx(5.0)
    assert longest == pytest.approx(2.1) and since == pytest.approx(0.5)  # STOP + the crawl in AVOID
