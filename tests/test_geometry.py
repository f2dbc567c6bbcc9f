"""Geometry of the four obstacle components, as properties on random scenes (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rtcpy_components.collision_detection import limit_velocity
from rtcpy_components.geometry import free_arc_length, free_arc_lengths, nearest_obstacles
from rtcpy_components.obstacle_avoidance import choose_velocity, dynamic_window
from rtcpy_components.urg_to_obstacles import scan_points, scan_to_obstacles

URG = dict(urg_res=0.25, urg_anglefront=540, urg_anglemin=0, urg_pos_x=0.0, urg_pos_y=0.0, urg_pos_theta=0.0)


def path_points(vx: float, va: float, s: np.ndarray) -> np.ndarray:
    """Centre of the robot after arc length s along the command's arc (independent closed form)."""
    sign = 1.0 if vx >= 0 else -1.0
    k = va / abs(vx)
    if abs(k) < 1e-12:
        return np.column_stack((sign * s, 0 * s))
    th = k * s
    return np.column_stack((sign * np.sin(th) / k, sign * (1 - np.cos(th)) / k))


def clearance(points: np.ndarray, obstacles: np.ndarray, body_radius: float) -> np.ndarray:
    d = np.hypot(points[:, None, 0] - obstacles[None, :, 0], points[:, None, 1] - obstacles[None, :, 1])
    return (d - body_radius - obstacles[None, :, 2]).min(axis=1)


obstacle_fields = arrays(
    float,
    st.tuples(st.integers(1, 12), st.just(3)),
    elements=st.floats(-4, 4, allow_nan=False),
).map(lambda a: np.column_stack((a[:, 0], a[:, 1], np.abs(a[:, 2]) * 0.05 + 0.01)))


@settings(max_examples=200, deadline=None)
@given(
    obstacles=obstacle_fields,
    vx=st.floats(-1, 1).filter(lambda v: abs(v) > 0.02),
    va=st.floats(-1.5, 1.5),
    body=st.floats(0.05, 0.5),
)
def test_free_arc_length_is_the_first_contact(obstacles, vx, va, body) -> None:
    s = free_arc_length(vx, va, obstacles, body)
    assume(clearance(np.zeros((1, 2)), obstacles, body)[0] > 1e-6)  # not touching at the start
    end = min(s, 20.0)
    samples = np.linspace(0, end, 4001)
    gaps = clearance(path_points(vx, va, samples), obstacles, body)
    assert (gaps[:-1] > -1e-6).all()  # nothing touched before s_free
    if s <= 20.0:
        assert gaps[-1] == pytest.approx(0, abs=1e-6)  # and contact exactly at s_free


def test_batched_equals_single() -> None:
    rng = np.random.default_rng(7)
    obs = np.column_stack((rng.uniform(-3, 3, 40), rng.uniform(-3, 3, 40), rng.uniform(0.01, 0.1, 40)))
    obs = obs[np.hypot(obs[:, 0], obs[:, 1]) > 0.8]
    v = rng.uniform(-1, 1, 50)
    w = rng.uniform(-1, 1, 50)
    w[:5] = 0
    v[5] = 0
    batch = free_arc_lengths(v, w, obs, 0.3)
    single = [free_arc_length(a, b, obs, 0.3) for a, b in zip(v, w, strict=True)]
    np.testing.assert_allclose(batch, single)
    assert batch[5] == math.inf  # pure rotation of a free body


def test_thin_obstacle_between_samples_is_not_missed() -> None:
    # a 1 cm post just off the path, between two 0.3 m samples: the exact model sees it
    s = free_arc_length(0.5, 0.0, np.array([[1.15, 0.1, 0.005]]), 0.1)
    assert s == pytest.approx(1.15 - math.sqrt(0.105**2 - 0.1**2))


# -- Urg_to_Obstacles ------------------------------------------------------------------------------------
scans = arrays(np.int64, 1081, elements=st.integers(0, 6000))


@settings(max_examples=80, deadline=None)
@given(
    ranges=scans,
    radius=st.floats(0.01, 0.3),
    max_dist=st.floats(0.5, 6.0),
    pose=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), st.floats(-math.pi, math.pi)),
)
def test_every_kept_point_is_inside_a_circle_of_bounded_radius(ranges, radius, max_dist, pose) -> None:
    kw = dict(URG, max_dist=max_dist, urg_pos_x=pose[0], urg_pos_y=pose[1], urg_pos_theta=pose[2])
    circles = scan_to_obstacles(ranges, obstacle_max_radius=radius, **kw)
    pts = scan_points(ranges, **kw)
    assert len(circles) <= len(pts)
    if len(pts) == 0:
        assert circles.shape == (0, 3)
        return
    assert ((circles[:, 2] > 0) & (circles[:, 2] <= radius + 1e-12)).all()
    d = np.hypot(pts[:, None, 0] - circles[None, :, 0], pts[:, None, 1] - circles[None, :, 1]) - circles[None, :, 2]
    assert (d.min(axis=1) <= 1e-9).all()
    np.testing.assert_array_equal(circles, scan_to_obstacles(ranges, obstacle_max_radius=radius, **kw))


def test_wall_one_metre_away_is_thinned_tenfold() -> None:
    theta = np.deg2rad((np.arange(1081) - 540) * 0.25)
    d = np.zeros(1081)
    front = np.abs(np.tan(theta)) <= 1.0  # a 2 m wide wall at x = 1 m
    front &= np.cos(theta) > 0
    d[front] = 1000 / np.cos(theta[front])
    circles = scan_to_obstacles(d.astype(int), obstacle_max_radius=0.05, max_dist=3.0, **URG)
    assert front.sum() >= 10 * len(circles) and len(circles) >= 2
    assert np.allclose(circles[:, 0], 1.0, atol=0.05)


def test_error_codes_and_far_points_are_dropped() -> None:
    d = np.full(1081, 15)  # error codes
    d[540] = 2000
    d[100] = 3500  # beyond max_dist 3.0
    circles = scan_to_obstacles(d, obstacle_max_radius=0.05, max_dist=3.0, **URG)
    assert circles.shape == (1, 3) and circles[0, 0] == pytest.approx(2.0)
    assert scan_to_obstacles(np.zeros(0), obstacle_max_radius=0.05, max_dist=3.0, **URG).shape == (0, 3)


def test_mode1_anglemin_and_mounting() -> None:
    d = np.zeros(721, dtype=int)
    d[360] = 1000  # step 540 = the front when data[0] is step 180
    c = scan_to_obstacles(
        d,
        obstacle_max_radius=0.05,
        max_dist=3.0,
        **{**URG, "urg_anglemin": 180, "urg_pos_x": 0.2, "urg_pos_theta": math.pi / 2},
    )
    assert c[0, :2] == pytest.approx([0.2, 1.0])


# -- CollisionDetection ----------------------------------------------------------------------------------
CD = dict(body_radius=0.3, acceleration=0.5, space=0.4, interval_length=0.3)


@settings(max_examples=200, deadline=None)
@given(
    obstacles=obstacle_fields,
    vx=st.floats(-1.2, 1.2),
    va=st.floats(-1.5, 1.5),
    a=st.floats(0.05, 2.0),
    space=st.floats(0.0, 1.0),
    body=st.floats(0.05, 0.6),
)
def test_braking_from_limited_velocity_never_touches(obstacles, vx, va, a, space, body) -> None:
    assume(clearance(np.zeros((1, 2)), obstacles, body)[0] > 1e-3)
    v2, w2 = limit_velocity(vx, va, obstacles, body_radius=body, acceleration=a, space=space, interval_length=0.3)
    assert math.isfinite(v2) and math.isfinite(w2)
    assert abs(v2) <= abs(vx) + 1e-12 and (v2 == 0 or math.copysign(1, v2) == math.copysign(1, vx))
    if abs(vx) < 1e-9 or v2 == 0:  # pure rotation (the model's threshold) or a full stop
        return
    assert w2 / v2 == pytest.approx(va / vx, rel=1e-9, abs=1e-12)  # the curvature is kept
    stop = v2 * v2 / (2 * a)
    s_contact = free_arc_length(v2, w2, obstacles, body)
    free_before = free_arc_length(vx, va, obstacles, body)
    if v2 != vx:
        assert stop <= s_contact - space + 1e-9  # stops at least `space` before the first contact
    else:
        assert vx * vx / (2 * a) <= free_before - space + 1e-9
    gaps = clearance(path_points(v2, w2, np.linspace(0, stop, 400)), obstacles, body)
    assert (gaps >= -1e-9).all()


def test_free_path_untouched_and_rotation_allowed() -> None:
    far = np.array([[10.0, 0.0, 0.05]])
    assert limit_velocity(0.8, 0.2, far, **CD) == (0.8, 0.2)
    near = np.array([[0.5, 0.0, 0.05]])
    assert limit_velocity(0.0, 1.0, near, **CD) == (0.0, 1.0)
    v, w = limit_velocity(0.8, 0.4, np.array([[1.0, 0.2, 0.05]]), **CD)
    assert 0 < v < 0.8 and w == pytest.approx(0.4 * v / 0.8)


def test_non_finite_inputs_are_a_stop() -> None:
    """`limit_velocity(0.5, nan)` returned (0.5, nan): a NaN reached the wheels."""
    far = np.array([[10.0, 0.0, 0.05]])
    nan, inf = math.nan, math.inf
    for vx, va, obs in [(0.5, nan, far), (nan, 0.1, far), (inf, 0.0, far), (0.0, -inf, far), (0.5, 0.0, far * nan)]:
        assert limit_velocity(vx, va, obs, **CD) == (0.0, 0.0), (vx, va, obs)
        assert choose_velocity(vx, va, obs, last=(0.3, 0.0), dt=0.025, **OA) == (0.0, 0.0), (vx, va, obs)


def test_backward_motion_is_checked_on_the_backward_arc() -> None:
    behind = np.array([[-0.9, 0.0, 0.05]])
    assert limit_velocity(0.5, 0.0, behind, **CD) == (0.5, 0.0)
    v, _ = limit_velocity(-0.5, 0.0, behind, **CD)
    assert -0.5 < v <= 0


# -- ObstacleAvoidance -----------------------------------------------------------------------------------
OA = dict(
    body_radius=0.25,
    speed_weight=0.3,
    turn_weight=0.3,
    length_weight=0.3,
    interval_length=0.3,
    space=0.3,
    acceleration=0.5,
    max_speed=0.6,
    max_turn_rate=1.0,
    turn_acceleration=2.0,
    predict_time=3.0,
    speed_samples=15,
    turn_samples=15,
)


def admissible(v: float, w: float, obstacles: np.ndarray, p: dict) -> bool:
    return (
        v == 0
        or v * v / (2 * p["acceleration"]) <= free_arc_length(v, w, obstacles, p["body_radius"]) - p["space"] + 1e-9
    )


@settings(max_examples=120, deadline=None)
@given(
    obstacles=obstacle_fields,
    cmd=st.tuples(st.floats(0, 0.6), st.floats(-1, 1)),
    last=st.tuples(st.floats(0, 0.6), st.floats(-1, 1)),
    dt=st.floats(0.01, 0.2),
    weights=st.tuples(st.floats(0, 1), st.floats(0, 1), st.floats(0, 1)),
)
def test_choose_velocity_is_safe_reachable_and_finite(obstacles, cmd, last, dt, weights) -> None:
    p = {**OA, "speed_weight": weights[0], "turn_weight": weights[1], "length_weight": weights[2]}
    assume(clearance(np.zeros((1, 2)), obstacles, p["body_radius"])[0] > 1e-3)
    v, w = choose_velocity(cmd[0], cmd[1], obstacles, last=last, dt=dt, **p)
    assert math.isfinite(v) and math.isfinite(w)
    if (v, w) == cmd and free_arc_length(*cmd, obstacles, p["body_radius"] + p["space"]) > cmd[0] * p["predict_time"]:
        return  # pass-through of a free command
    lo_v, hi_v, lo_w, hi_w = dynamic_window(
        last,
        dt,
        acceleration=p["acceleration"],
        turn_acceleration=p["turn_acceleration"],
        max_speed=p["max_speed"],
        max_turn_rate=p["max_turn_rate"],
    )
    assert lo_v - 1e-12 <= v <= hi_v + 1e-12 and lo_w - 1e-12 <= w <= hi_w + 1e-12
    vs, ws = np.linspace(lo_v, hi_v, 15), np.linspace(lo_w, hi_w, 15)
    any_ok = any(admissible(a, b, obstacles, p) for a in vs for b in ws)
    if any_ok:
        assert admissible(v, w, obstacles, p)


def blocked_scene() -> np.ndarray:
    ys = np.linspace(-0.4, 0.4, 17)
    return np.column_stack((np.full_like(ys, 1.6), ys, np.full_like(ys, 0.05)))


def test_weights_act_as_the_seed_says() -> None:
    obs = blocked_scene()
    base = {**OA, "turn_acceleration": 40.0, "acceleration": 0.5}
    last, dt = (0.4, 0.0), 0.1
    fast = choose_velocity(
        0.5, 0.0, obs, last=last, dt=dt, **{**base, "speed_weight": 1.0, "turn_weight": 0.01, "length_weight": 0.01}
    )
    slow = choose_velocity(
        0.5, 0.0, obs, last=last, dt=dt, **{**base, "speed_weight": 0.01, "turn_weight": 1.0, "length_weight": 0.01}
    )
    assert fast[0] >= slow[0]  # 回避優先 keeps speed
    assert abs(slow[1]) <= abs(fast[1])  # 減速優先 keeps the commanded turn rate
    assert abs(fast[1]) > 0.1  # and it does turn away


def test_pass_through_when_free_and_an_answer_when_blocked() -> None:
    assert choose_velocity(0.5, 0.1, np.array([[20.0, 0.0, 0.05]]), last=(0.5, 0.1), dt=0.025, **OA) == (0.5, 0.1)
    wall = np.column_stack((np.full(41, 0.7), np.linspace(-2, 2, 41), np.full(41, 0.05)))
    # from standstill with a wide window (dt = 1 s): the wall allows at most √(2·0.5·(0.7−0.3−0.3)) ≈ 0.32 m/s
    v, w = choose_velocity(0.5, 0.0, wall, last=(0.0, 0.0), dt=1.0, **OA)
    assert admissible(v, w, wall, OA) and v < 0.4
    # already too fast to stop before a wall this close: the strongest braking the window allows, curvature kept
    v, w = choose_velocity(0.6, 0.0, wall * [0.5, 1, 1], last=(0.6, 0.2), dt=0.025, **OA)
    assert v == pytest.approx(0.6 - 0.5 * 0.025) and w == pytest.approx(0.2 / 0.6 * v)


@settings(max_examples=100, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 300),
    count=st.integers(1, 100),
    body=st.floats(0.05, 0.5),
)
def test_nearest_obstacles_never_overstate_the_free_length(seed, n, count, body) -> None:
    """With only the nearest `count` obstacles and the horizon, s_free is never longer than the true one, and
    exact wherever it is shorter than the horizon."""
    rng = np.random.default_rng(seed)
    obs = np.column_stack((rng.uniform(-6, 6, n), rng.uniform(-6, 6, n), rng.uniform(0.01, 0.1, n)))
    v, w = rng.uniform(-1, 1, 40), rng.uniform(-2, 2, 40)
    subset, horizon = nearest_obstacles(obs, body, count)
    assert len(subset) == min(n, count) and (horizon == math.inf) == (n <= count)
    true = free_arc_lengths(v, w, obs, body)
    capped = np.minimum(free_arc_lengths(v, w, subset, body), horizon)
    assert (capped <= true).all()
    exact = capped < horizon
    np.testing.assert_allclose(capped[exact], true[exact], rtol=1e-12)


def test_nearly_straight_arcs_keep_their_precision() -> None:
    obs = np.array([[1.0, 0.0, 0.06]])
    for va in (1e-13, 1e-9, 1e-6, 1e-3):
        s = free_arc_length(1.0, va, obs, 0.5)
        assert s == pytest.approx(1.0 - 0.56, abs=1e-3), va


def test_nearest_first_pruning_is_exact_on_dense_scenes() -> None:
    """Many obstacles, many arcs: the batched answer equals the minimum over obstacles taken one by one."""
    rng = np.random.default_rng(11)
    obs = np.column_stack((rng.uniform(-4, 4, 300), rng.uniform(-4, 4, 300), rng.uniform(0.01, 0.1, 300)))
    obs = obs[np.hypot(obs[:, 0], obs[:, 1]) > 0.6]
    v = rng.uniform(-1, 1, 60)
    w = rng.uniform(-2, 2, 60)
    batch = free_arc_lengths(v, w, obs, 0.3)
    one_by_one = [
        min(free_arc_length(a, b, obs[j : j + 1], 0.3) for j in range(len(obs))) for a, b in zip(v, w, strict=True)
    ]
    np.testing.assert_allclose(batch, one_by_one, rtol=1e-12)


@settings(max_examples=150, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(0, 300),
    body=st.floats(0.05, 0.6),
    floor=st.one_of(st.none(), st.floats(0.0, 0.05)),
)
def test_relax_overlaps_with_the_distances_given_is_the_same(seed, n, body, floor) -> None:
    """relax_overlaps with the centres' |O| handed in (`dist`, which the planner has already) relaxes exactly
    the obstacles, to exactly the radii, that it does computing them itself; some rows overlap the body."""
    from rtcpy_components.geometry import relax_overlaps

    rng = np.random.default_rng(seed)
    obs = np.column_stack((rng.uniform(-1, 1, n), rng.uniform(-1, 1, n), rng.uniform(0.0, 0.3, n)))
    dist = np.hypot(obs[:, 0], obs[:, 1])
    np.testing.assert_array_equal(
        relax_overlaps(obs, body, floor=floor, dist=dist), relax_overlaps(obs, body, floor=floor)
    )


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(2, 300), n=st.integers(1, 200), backward=st.booleans())
def test_a_forward_batch_is_the_batch_of_its_mirrored_arcs(seed, k, n, backward) -> None:
    """The all-forward batch (its own shortcut: κ = va/vx, no direction arrays) and the general one agree: a
    backward arc (−vx, va) is the forward arc (vx, −va) of the obstacles mirrored in x, to the last bit (the
    general path then runs with one backward arc in the batch when `backward`)."""
    rng = np.random.default_rng(seed)
    obs = np.column_stack((rng.uniform(-4, 4, n), rng.uniform(-4, 4, n), rng.uniform(0.0, 0.2, n)))
    obs = obs[np.hypot(obs[:, 0], obs[:, 1]) > 0.7]
    vx, va = rng.uniform(0.01, 0.6, k), rng.uniform(-2.0, 2.0, k)
    forward = free_arc_lengths(vx, va, obs, 0.25)
    mirrored = obs * np.array([-1.0, 1.0, 1.0])
    vx_back = -vx
    if not backward:  # every arc backward: the general path
        np.testing.assert_array_equal(free_arc_lengths(vx_back, -va, mirrored, 0.25), forward)
    else:  # one forward arc among them keeps the batch mixed
        both = free_arc_lengths(np.append(vx_back, 0.3), np.append(-va, 0.0), mirrored, 0.25)
        np.testing.assert_array_equal(both[:-1], forward)
