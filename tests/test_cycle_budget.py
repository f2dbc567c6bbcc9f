"""Issue 9: a cycle stays within its period with in-range parameters. ObstacleAvoidance's work is counted, never
timed: every (arc or heading, obstacle) pair handed to the geometry, at most WORK_BUDGET per call, reached by
leaving out the obstacles no check of the call looks at (beyond `call_reach`) and merging the others into
conservative circles (never by dropping one a check could see)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st

import rtcpy
import rtcpy_components.obstacle_avoidance as oa
from rtcpy_components.collision_detection import limit_velocity
from rtcpy_components.geometry import free_arc_length, free_arc_lengths

ROOT = Path(__file__).resolve().parent.parent
# ObstacleAvoidance's parameters as the shipped system sets them, by name (a dict: the tests vary some)
P = dataclasses.asdict(
    oa.AvoidanceParams.of(rtcpy.load_system(ROOT / "systems" / "avoid.yaml").components["ObstacleAvoidance0"].config)
)


@contextmanager
def counted() -> Iterator[list[int]]:
    """Count the pairs every geometry call of obstacle_avoidance gets: arcs (or headings) × obstacles."""
    pairs = [0]
    real = {name: getattr(oa, name) for name in ("free_arc_length", "free_arc_lengths", "free_ray_lengths")}

    def arc(vx: float, va: float, obstacles: np.ndarray, *a: Any, **k: Any) -> Any:
        pairs[0] += len(np.asarray(obstacles).reshape(-1, 3))
        return real["free_arc_length"](vx, va, obstacles, *a, **k)

    def arcs(vx: Any, va: Any, obstacles: np.ndarray, *a: Any, **k: Any) -> Any:
        pairs[0] += np.atleast_1d(vx).size * len(np.asarray(obstacles).reshape(-1, 3))
        return real["free_arc_lengths"](vx, va, obstacles, *a, **k)

    def rays(headings: Any, obstacles: np.ndarray, *a: Any, **k: Any) -> Any:
        pairs[0] += np.atleast_1d(headings).size * len(np.asarray(obstacles).reshape(-1, 3))
        return real["free_ray_lengths"](headings, obstacles, *a, **k)

    mp = pytest.MonkeyPatch()
    mp.setattr(oa, "free_arc_length", arc)
    mp.setattr(oa, "free_arc_lengths", arcs)
    mp.setattr(oa, "free_ray_lengths", rays)
    try:
        yield pairs
    finally:
        mp.undo()


def scan_ring(n: int, radius: float, r: float = 0.001, fov: float = 0.75 * math.pi) -> np.ndarray:
    """A wall all round the sensor's field of view: every arc is blocked, so every stage of the search runs."""
    a = np.linspace(-fov, fov, n)
    return np.column_stack((radius * np.cos(a), radius * np.sin(a), np.full(n, r)))


def field(seed: int, n: int, near: float, far: float, r: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a, d = rng.uniform(-math.pi, math.pi, n), rng.uniform(near, far, n)
    return np.column_stack((d * np.cos(a), d * np.sin(a), np.full(n, r)))


# -- the issue's case ------------------------------------------------------------------------------------------


def test_the_issue_case_stays_within_the_budget() -> None:
    """obstacle_max_radius 0.001 (one circle per scan point), max_dist 100, 24 × 24 samples, predict_time 30 s:
    before the bound a blocked call handed the geometry over two million pairs."""
    p = {**P, "speed_samples": 24, "turn_samples": 24, "predict_time": 30.0}
    for obstacles in (scan_ring(1081, 0.9), scan_ring(1081, 2.0), field(1, 10_000, 0.5, 12, 0.001)):
        for last in ((0.35, 0.0), (0.0, 0.0)):
            with counted() as pairs:
                plan = oa.plan_velocity(0.4, 0.0, obstacles, oa.AvoidanceParams(**p), last=last, dt=0.025)
            assert pairs[0] <= oa.WORK_BUDGET, pairs[0]
            assert math.isfinite(plan.vx) and math.isfinite(plan.va)


def test_a_list_within_the_budget_is_not_touched() -> None:
    obstacles = field(2, oa.obstacle_budget(20, 20), 0.5, 3, 0.05)
    out = oa.bounded_obstacles(obstacles, body_radius=0.3, speed_samples=20, turn_samples=20)
    assert out is obstacles


# -- properties -------------------------------------------------------------------------------------------------

fields = st.builds(
    field,
    seed=st.integers(0, 10**6),
    n=st.integers(1, 4000),
    near=st.floats(0.0, 1.0),
    far=st.floats(1.0, 100.0),
    r=st.floats(0.001, 0.3),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(obstacles=fields, count=st.integers(1, 600), keep_out=st.floats(0.02, 2.0))
def test_a_merge_covers_every_obstacle_with_at_most_count_circles(obstacles, count, keep_out) -> None:
    merged = oa.merge_obstacles(obstacles, count, keep_out=keep_out)
    assume(merged is not None)
    assert len(merged) <= max(count, 1) and np.isfinite(merged).all()
    # every obstacle inside some merged circle: |c_j − c_i| + r_i ≤ r_j
    gap = np.hypot(obstacles[:, None, 0] - merged[None, :, 0], obstacles[:, None, 1] - merged[None, :, 1])
    inside = gap + obstacles[:, None, 2] <= merged[None, :, 2] + 1e-9
    assert inside.any(axis=1).all()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    obstacles=fields,
    count=st.integers(1, 300),
    vx=st.lists(st.floats(-1, 1), min_size=2, max_size=30),
    va=st.floats(-3, 3),
    body=st.floats(0.05, 0.5),
)
def test_no_arc_is_freer_after_a_merge(obstacles, count, vx, va, body) -> None:
    merged = oa.merge_obstacles(obstacles, count, keep_out=body)
    assume(merged is not None)
    v = np.array(vx)
    w = np.full(v.shape, va)
    assert (free_arc_lengths(v, w, merged, body) <= free_arc_lengths(v, w, obstacles, body) + 1e-9).all()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    obstacles=fields,
    samples=st.tuples(st.integers(2, oa.MAX_SAMPLES), st.integers(2, oa.MAX_SAMPLES)),
    predict_time=st.floats(0.1, 30),
    cmd=st.tuples(st.floats(0, 0.6), st.floats(-1, 1)),
    last=st.tuples(st.floats(0, 0.6), st.floats(-1, 1)),
    dt=st.floats(0.01, 0.2),
)
def test_every_call_hands_the_geometry_at_most_the_budget(obstacles, samples, predict_time, cmd, last, dt) -> None:
    p = {**P, "speed_samples": samples[0], "turn_samples": samples[1], "predict_time": predict_time}
    with counted() as pairs:
        oa.plan_velocity(*cmd, obstacles, oa.AvoidanceParams(**p), last=last, dt=dt)
    assert pairs[0] <= oa.WORK_BUDGET


def admissible(v: float, w: float, obstacles: np.ndarray, p: dict) -> bool:
    return (
        v == 0
        or v * v / (2 * p["acceleration"]) <= free_arc_length(v, w, obstacles, p["body_radius"]) - p["space"] + 1e-9
    )


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    obstacles=st.builds(
        field,
        seed=st.integers(0, 10**6),
        n=st.integers(50, 1500),
        near=st.floats(0.5, 1.5),
        far=st.floats(1.5, 8),
        r=st.floats(0.001, 0.1),
    ),
    budget=st.integers(2_000, 60_000),
    cmd=st.tuples(st.floats(0, 0.4), st.floats(-1, 1)),
    last=st.tuples(st.floats(0, 0.4), st.floats(-1, 1)),
)
def test_a_merged_plan_never_takes_an_arc_through_an_obstacle(obstacles, budget, cmd, last) -> None:
    """With a small budget the merge is forced; whatever the planner drives forward on (a free command, an open
    arc) is admissible against the obstacles themselves: stoppable before contact with the body."""
    assume(len(obstacles) > budget // oa.checked_arcs(P["speed_samples"], P["turn_samples"]))
    mp = pytest.MonkeyPatch()
    mp.setattr(oa, "WORK_BUDGET", budget)
    try:
        plan = oa.plan_velocity(*cmd, obstacles, oa.AvoidanceParams(**P), last=last, dt=0.025)
    finally:
        mp.undo()
    if plan.kind in ("command", "arc", "tight") and plan.vx > 0:
        assert admissible(plan.vx, plan.va, obstacles, P), plan


def test_a_crowd_hugging_the_body_that_no_merge_can_bound_brakes() -> None:
    """4,000 circles just beyond the body: any merge of two would overlap it, so none is made, and a call cannot
    check that many: the planner brakes as hard as the window allows, on the last curvature (step 6)."""
    a = np.linspace(-math.pi, math.pi, 4000, endpoint=False)
    crowd = np.column_stack((0.312 * np.cos(a), 0.312 * np.sin(a), np.full(a.size, 0.01)))
    assert oa.merge_obstacles(crowd, 446, keep_out=0.301) is None
    with counted() as pairs:
        plan = oa.plan_velocity(0.4, 0.0, crowd, oa.AvoidanceParams(**P), last=(0.3, 0.1), dt=0.025)
    assert plan.kind == "brake" and plan.vx == pytest.approx(0.3 - 0.5 * 0.025) and pairs[0] == 0
    assert plan.va == pytest.approx(0.1 / 0.3 * plan.vx)


# -- issue 13: work that does not change the answer ------------------------------------------------------------


def shell_beyond(reach: float, rng: np.random.Generator) -> np.ndarray:
    """Circles all round the robot just past `reach`: reach < |O| − r ≤ reach + 0.02 m, radii 1–50 mm, one per
    2 cm of the ring on average (at least 400), so that any check looking that far meets a wall there."""
    n = max(400, math.ceil(2 * math.pi * (reach + 0.02) / 0.02))
    a, r = rng.uniform(-math.pi, math.pi, n), rng.uniform(0.001, 0.05, n)
    d = reach + r + rng.uniform(1e-6, 0.02, n)
    return np.column_stack((d * np.cos(a), d * np.sin(a), r))


def near_of(reach: float, n: int, sector: float, rng: np.random.Generator, p: oa.AvoidanceParams) -> np.ndarray:
    """Up to n circles within `reach` (|O| − r ≤ reach), outside the body, in a sector of ±`sector` [rad] around a
    random direction: a wall ahead or beside, so that the window, the room and the way out are all reached."""
    a = rng.uniform(-math.pi, math.pi) + rng.uniform(-sector, sector, n)
    r = rng.uniform(0.001, 0.1, n)
    d = rng.uniform(p.body_radius + 0.01, max(reach, p.body_radius + 0.02), n) + r
    near = np.column_stack((d * np.cos(a), d * np.sin(a), r))
    return near[np.hypot(near[:, 0], near[:, 1]) - near[:, 2] <= reach]


def reach_terms(vx_cmd: float, p: oa.AvoidanceParams) -> dict[str, float]:
    """The terms of call_reach's max, by name (which one wins is an event of the test below)."""
    v = max(vx_cmd, 0.0)
    return {
        "command": max(v * p.predict_time, float(p.need(v))),
        "length": p.reach,
        "stopping": float(p.need(p.max_speed)),
        "way out": max(p.needs),
    }


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    predict_time=st.floats(0.2, 6),
    space=st.floats(0, 0.5),
    max_speed=st.floats(0.1, 1.5),
    samples=st.tuples(st.integers(1, oa.MAX_SAMPLES), st.integers(1, oa.MAX_SAMPLES)),
    cmd=st.tuples(st.floats(0, 1), st.floats(-1.5, 1.5)),
    last=st.tuples(st.sampled_from([0.0, 0.25, 0.5, 1.0]), st.floats(-1, 1)),
    near=st.integers(0, 60),
    sector=st.floats(0.05, math.pi),
)
# Each fails a call_reach short by one of its parts (found by mutating it): the clearance with room (+ body_radius
# instead of + margin), the command's horizon (a command faster than max_speed), the way out's longest need.
@example(seed=3, predict_time=1.0, space=0.5, max_speed=0.5, samples=(1, 1), cmd=(0.0, 0.0), last=(0.25, 0.0),
         near=2, sector=1.0)  # fmt: skip
@example(seed=0, predict_time=1.0, space=0.0, max_speed=1.0, samples=(1, 1), cmd=(1.0, 0.0), last=(0.0, 0.0),
         near=0, sector=1.0)  # fmt: skip
@example(seed=0, predict_time=1.0, space=0.0625, max_speed=0.125, samples=(1, 1), cmd=(0.0, 0.0), last=(0.0, 0.0),
         near=1, sector=1.0)  # fmt: skip
def test_obstacles_beyond_the_reach_of_a_call_change_no_plan(
    seed, predict_time, space, max_speed, samples, cmd, last, near, sector
) -> None:
    """The plan of a list cut at `call_reach` is the plan of the whole list, unmerged: with a dense shell just
    past the reach (|O| − r ≤ reach + 0.02 m), so that a reach short by any term (the command's horizon, the
    window's, the way out's, the clearance with room) is seen by the check that looks farther. Parameters are
    drawn so that each term of call_reach's max wins on some examples (predict_time 0.2–6 s, space 0–0.5 m,
    max_speed 0.1–1.5 m/s, 1–24 samples, commands −0.2 m/s to 2·max_speed). The reference is the plan with no
    cut and no merge (obstacle_budget 10⁹); the cut run gets a budget of the near list's size, so the cut
    fires and nothing is merged."""
    p = oa.AvoidanceParams(
        **{**P, "predict_time": predict_time, "space": space, "max_speed": max_speed,
           "speed_samples": samples[0], "turn_samples": samples[1]}
    )  # fmt: skip
    vx_cmd = -0.2 + cmd[0] * (2 * max_speed + 0.2)
    terms = reach_terms(vx_cmd, p)
    event(f"call_reach: {max(terms, key=terms.__getitem__)}")
    reach = oa.call_reach(vx_cmd, p)
    rng = np.random.default_rng(seed)
    inner = near_of(reach, near, sector, rng, p)
    shell = shell_beyond(reach, rng)
    assert (np.hypot(shell[:, 0], shell[:, 1]) - shell[:, 2] > reach).all()
    obstacles = np.concatenate((inner, shell))
    plan = {}
    for name, budget in (("cut", max(len(inner), 1)), ("whole", 10**9)):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(oa, "obstacle_budget", lambda s, t, budget=budget: budget)
            plan[name] = oa.plan_velocity(vx_cmd, cmd[1], obstacles, p, last=(last[0] * max_speed, last[1]), dt=0.025)
    event(f"plan: {plan['whole'].kind}")
    assert plan["cut"] == plan["whole"]


def test_a_merge_builds_circles_once_it_counts_few_enough_cells() -> None:
    """The dense field of the bench (1,081 points within 2 m, merged to obstacle_budget(20, 20) = 441): the cell
    size grows by counting occupied cells (a sort), and circles are built at most twice; before, every pass
    built them (six passes)."""
    rng = np.random.default_rng(5)
    r, a = 2 * np.sqrt(rng.uniform(size=4000)), rng.uniform(-np.pi, np.pi, 4000)
    dense = np.column_stack((r * np.cos(a), r * np.sin(a), np.full(4000, 0.05)))
    dense = dense[np.hypot(dense[:, 0], dense[:, 1]) > 0.37][:1081]
    built = [0]
    real = oa._merge_cells

    def merge_cells(*args: Any) -> np.ndarray:
        built[0] += 1
        return real(*args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(oa, "_merge_cells", merge_cells)
        merged = oa.merge_obstacles(dense, oa.obstacle_budget(20, 20), keep_out=0.301)
    assert merged is not None and len(merged) <= oa.obstacle_budget(20, 20)
    assert 1 <= built[0] <= 2, built[0]


def test_the_bench_cycle_runs_what_the_components_run() -> None:
    """bench/dwa.py's one cycle of the stack copied MonitorStateMachine's and limit_velocity's parameters by hand
    and left out keep_clear (0.15 m in systems/avoid.yaml): its parts are now those the components build."""
    from bench import dwa

    _, monitor, cd = dwa.stack()
    components = dwa.SYSTEM.components
    assert vars(monitor) == vars(components["ObstacleMonitor0"]._machine()) and monitor.keep_clear == 0.15
    collision = components["CollisionDetection0"]
    rng = np.random.default_rng(7)
    for _ in range(20):
        obstacles = field(int(rng.integers(10**6)), 200, 0.35, 3, 0.05)
        vx, va = float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-1, 1))
        assert limit_velocity(vx, va, obstacles, **cd) == collision.velocity_for(vx, va, obstacles)
