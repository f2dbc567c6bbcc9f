"""Issue 13 (helper V8): work that does not depend on this cycle's input is done once. A scan at the very same
pose among movers at the very same places is the same array: the Simulator casts it once and the simulated URG
encodes its lines once; Urg_to_Obstacles computes the circles of a scan equal to the last one once. Each reuse
is compared with the work done afresh, bit for bit, and the work is counted, never timed."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rtcpy_components.obstacle_monitor as om
from rtcpy_components.hokuyo import scip
from rtcpy_components.hokuyo.simulated import UTM_30LX, SimulatedURG
from rtcpy_components.simulator import NO_ECHO, Simulator, _scan_key
from rtcpy_components.world import World, load_world

from .test_obstacle_components import Harness, one_point, run_harness
from .test_simulator import build, cycles, world_file

WALLS = [[-1.0, -1.6, 14.0, -1.6], [-1.0, 1.6, 14.0, 1.6], [-1.0, -1.6, -1.0, 1.6], [14.0, -1.6, 14.0, 1.6]]
BOX = [{"center": [3.0, 0.45], "size": [0.5, 0.8], "yaw": 0.3}]
POSTS = [{"center": [5.0, -0.8], "radius": 0.1}, {"center": [1.5, 1.0], "radius": 0.05}]
MOVER = [{"radius": 0.25, "path": [[2.0, -1.3], [2.0, 1.3]], "speed": 0.5, "start_time": 1.0}]  # moves t 1–6.2 s


def fresh_ranges(path: Path, x: float, y: float, th: float, t: float) -> np.ndarray:
    """The URG's ranges [mm] as `Simulator._ranges` computed them before the reuse: a cast of a world loaded
    afresh (no cache of any earlier scan), rounded and coded the same way."""
    p = UTM_30LX.params
    angles = th + (np.arange(p.amax + 1) - p.afrt) * (2 * np.pi / p.ares)
    dist = load_world(path).ray_cast((x, y), angles, t, p.dmax / 1000.0)
    mm = np.rint(dist * 1000.0)
    return np.where((mm >= p.dmin) & (mm <= p.dmax), mm, NO_ECHO).astype(np.int64)


def standing(tmp_path: Path, vrun, poses: list[tuple[float, float, float, float]]) -> tuple[list[Any], int, int]:
    """The Simulator's ranges at each (x, y, θ, t [s since activation]), asked twice each as a URG scanning
    while the robot stands would; (the ranges, casts done, scans reused)."""
    world = world_file(tmp_path, walls=WALLS, boxes=BOX, circles=POSTS, movers=MOVER)
    casts = [0]
    real = World.ray_cast

    def counted(self: World, *a: Any, **k: Any) -> np.ndarray:
        casts[0] += 1
        return real(self, *a, **k)

    async def main() -> tuple[list[Any], int]:
        s = build(tmp_path, world, cmd={"vx": 0.0})
        await s.start()
        await cycles(s, 2)
        sim: Simulator = s.components["Simulator0"]
        run = sim._run
        assert run is not None
        out = []
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(World, "ray_cast", counted)
            for x, y, th, t in poses:
                run.x, run.y, run.th = x, y, th
                first = sim._ranges(run.t0 + t)
                again = sim._ranges(run.t0 + t)
                out.append((first, again))
        reused = run.scans_reused
        await s.stop()
        return out, reused

    out, reused = vrun(main())
    return out, casts[0], reused


def test_a_standing_robot_is_cast_once_and_gets_the_fresh_scan_bit_for_bit(tmp_path: Path, vrun) -> None:
    """Random poses in a corridor with a box, posts and a person (before, while and after it walks): the scan
    asked again at the same pose and time is the same array as the first (one cast for the two), and both are
    the ranges a world loaded afresh gives. Before the reuse: two casts per pose."""
    rng = np.random.default_rng(13)
    poses = [
        (float(rng.uniform(0, 12)), float(rng.uniform(-1.2, 1.2)), float(rng.uniform(-math.pi, math.pi)), t)
        for t in (0.5, 2.0, 3.3, 7.0, 9.0)
        for _ in range(8)
    ]
    out, casts, reused = standing(tmp_path, vrun, poses)
    assert casts == len(poses) and reused == len(poses)
    world = tmp_path / "world.yaml"
    for (first, again), (x, y, th, t) in zip(out, poses, strict=True):
        assert again is first and not first.flags.writeable
        assert np.array_equal(first, fresh_ranges(world, x, y, th, t))


def test_a_moving_person_or_a_turned_pose_is_cast_again(tmp_path: Path, vrun) -> None:
    """The same pose while the person walks (t 2.0 then 2.1 s) is a new cast with its new ranges; after it stands
    (t 7 then 8 s) the scan is reused; −0.0 and 0.0 as a heading are two keys (their bits differ)."""
    pose = (0.5, 0.0, 0.0)
    poses = [(*pose, 2.0), (*pose, 2.1), (*pose, 7.0), (*pose, 8.0), (0.5, 0.0, -0.0, 8.0)]
    out, casts, _ = standing(tmp_path, vrun, poses)
    assert casts == 4  # 2.0, 2.1, 7.0 (8.0 reuses 7.0's: the person stands), −0.0
    assert not np.array_equal(out[0][0], out[1][0])  # the person is in view and moved
    assert out[3][0] is out[2][0]
    world = tmp_path / "world.yaml"
    for (first, _), (x, y, th, t) in zip(out, poses, strict=True):
        assert np.array_equal(first, fresh_ranges(world, x, y, th, t))


@settings(max_examples=200, deadline=None)
@given(
    a=st.tuples(st.floats(allow_nan=True), st.floats(allow_nan=True), st.floats(allow_nan=True)),
    b=st.tuples(st.floats(allow_nan=True), st.floats(allow_nan=True), st.floats(allow_nan=True)),
    movers=st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(0, 1)), max_size=3),
)
def test_two_scan_keys_are_equal_only_for_the_same_bits(a, b, movers) -> None:
    """The key is the bits of the pose and the movers (a NaN is itself, −0.0 is not 0.0), and the model."""
    same_bits = np.array(a, dtype=float).tobytes() == np.array(b, dtype=float).tobytes()
    assert (_scan_key(UTM_30LX.params, *a, movers) == _scan_key(UTM_30LX.params, *b, movers)) == same_bits
    assert _scan_key(UTM_30LX.params, *a, movers) != _scan_key(None, *a, movers)
    if movers:
        moved = [(movers[0][0] + 1.0, *movers[0][1:]), *movers[1:]]
        assert _scan_key(UTM_30LX.params, *a, movers) != _scan_key(UTM_30LX.params, *a, moved)


# -- the simulated URG's lines --------------------------------------------------------------------------------
def frames(ranges: Any, count: int, before_each: Any = None) -> tuple[list[bytes], int]:
    """`count` MD frames of a SimulatedURG fed by `ranges`, and how many times it encoded data lines."""
    urg = SimulatedURG(UTM_30LX, ranges=ranges)
    encoded = [0]
    real = urg._encode_lines

    def counted(*a: Any) -> bytes:
        encoded[0] += 1
        return real(*a)

    urg._encode_lines = counted  # type: ignore[method-assign]

    async def main() -> list[bytes]:
        out = []
        for i in range(count):
            if before_each is not None:
                before_each(i)
            out.append(urg._scan_frame(b"MD0000108001000", "99", "MD", 0, 1080, 1))
            await asyncio.sleep(0.025)
        return out

    import rtcpy

    return rtcpy.run(main(), clock="virtual"), encoded[0]


def data_part(frame: bytes) -> bytes:
    """The frame without its echo, status and time stamp lines (the time stamp changes every scan)."""
    return frame.split(b"\n", 3)[3]


def test_the_urg_encodes_an_equal_scan_once_and_a_changed_one_every_time() -> None:
    values = np.random.default_rng(3).integers(0, 60000, UTM_30LX.params.amax + 1)
    reused, encoded = frames(lambda t: values.copy(), 4)  # new arrays, the same values
    assert encoded == 1
    assert {data_part(f) for f in reused} == {SimulatedURG._encode_lines(values, "MD", 0, 1080, 1) + b"\n"}
    live = values.copy()  # an array its owner changes in place between two scans: encoded afresh
    changed, encoded_live = frames(lambda t: live, 4, before_each=lambda i: live.__setitem__(100, 1000 + i))
    assert encoded_live == 4
    assert len({data_part(f) for f in changed}) == 4
    held = values.copy()  # BV8: read-only, made writeable, changed, read-only again: still encoded afresh
    held.flags.writeable = False

    def person_steps_in(i: int) -> None:
        if i == 2:
            held.flags.writeable = True
            held[540] = 600
            held.flags.writeable = False

    seen, encoded_held = frames(lambda t: held, 4, before_each=person_steps_in)
    assert encoded_held == 2 and b"" != data_part(seen[1]) != data_part(seen[2]) == data_part(seen[3])
    fresh = [SimulatedURG._encode_lines(held, "MD", 0, 1080, 1) + b"\n"]
    assert data_part(seen[3]) == fresh[0]


def test_the_urg_encodes_again_for_another_window_or_cluster_of_the_same_scan() -> None:
    """BV8: the lines' key without the request passed every test; the window switched while the robot stands
    (the same scan) must give the new window's lines."""
    values = np.random.default_rng(5).integers(0, 60000, UTM_30LX.params.amax + 1)
    urg = SimulatedURG(UTM_30LX, ranges=lambda t: values)
    for kind, start, end, cluster in [("MD", 0, 1080, 1), ("MD", 180, 900, 1), ("MD", 180, 900, 2), ("MS", 180, 900, 2),
                                      ("MD", 0, 1080, 1)]:  # fmt: skip
        assert urg._lines(values, kind, start, end, cluster) == SimulatedURG._encode_lines(
            values, kind, start, end, cluster
        )


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["MD", "MS", "ME"]), cluster=st.integers(1, 4))
def test_a_reused_frame_is_the_frame_encoded_afresh(seed, kind, cluster) -> None:
    values = np.random.default_rng(seed).integers(0, 70000, UTM_30LX.params.amax + 1)
    held = values.copy()
    held.flags.writeable = False
    urg = SimulatedURG(UTM_30LX, ranges=lambda t: held)
    echo = f"{kind}0000108{cluster:02d}000".encode()

    async def main() -> tuple[bytes, bytes, bytes]:
        first = urg._scan_frame(echo, "99", kind, 0, 1080, cluster)
        again = urg._scan_frame(echo, "99", kind, 0, 1080, cluster)
        return first, again, urg._encode_lines(values.copy(), kind, 0, 1080, cluster)

    import rtcpy

    first, again, lines = rtcpy.run(main(), clock="virtual")
    assert first == again and data_part(first) == lines + b"\n"


# -- Urg_to_Obstacles ------------------------------------------------------------------------------------------
def test_urg_to_obstacles_computes_an_equal_scan_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Three equal scans (new arrays, the same values), then another: two computations, and every list written is
    the one computed afresh for its scan; a configuration change computes again. Before: one per scan."""
    import rtcpy_components.urg_to_obstacles as u2o

    computed = [0]
    real = u2o.scan_to_obstacles

    def counted(*a: Any, **k: Any) -> np.ndarray:
        computed[0] += 1
        return real(*a, **k)

    monkeypatch.setattr(u2o, "scan_to_obstacles", counted)
    wall = np.full(1081, 1500, dtype=np.int32)
    wall[480:600] = 800
    post = one_point(540, 1081)

    async def script(h: Harness) -> tuple[list[np.ndarray], int, dict[str, Any]]:
        got = []
        for scan in (wall, wall.copy(), wall.copy(), post):
            await h.step(scan=scan)
            got.append(h.out.last_obstacles)
        before = computed[0]
        await h.x.set_config("obstacle_max_radius", 0.2)
        await h.step(scan=post)
        got.append(h.out.last_obstacles)
        return got, computed[0] - before, h.x.extra_status()

    got, after_change, status = run_harness(tmp_path, "Urg_to_Obstacles", script)
    assert computed[0] == 3 and after_change == 1 and status["obstacles_reused"] == 2
    for out, scan, radius in zip(got, (wall, wall, wall, post, post), (0.05,) * 4 + (0.2,), strict=True):
        fresh = real(scan, obstacle_max_radius=radius, max_dist=3.0, urg_res=0.25, urg_anglefront=540,
                     urg_anglemin=0, urg_pos_x=0.0, urg_pos_y=0.0, urg_pos_theta=0.0)  # fmt: skip
        assert np.array_equal(out, fresh)


U2O_DEFAULTS = dict(obstacle_max_radius=0.05, max_dist=3.0, urg_res=0.25, urg_anglefront=540, urg_anglemin=0,
                   urg_pos_x=0.0, urg_pos_y=0.0, urg_pos_theta=0.0)  # fmt: skip


@pytest.mark.parametrize(
    ("name", "value"),
    [("obstacle_max_radius", 0.2), ("max_dist", 2.0), ("urg_res", 0.3), ("urg_anglefront", 500), ("urg_anglemin", 3),
     ("urg_pos_x", 0.2), ("urg_pos_y", -0.1), ("urg_pos_theta", 0.3), ("urg_dmin", 200)],
)  # fmt: skip
def test_urg_to_obstacles_computes_again_when_any_parameter_changes(
    tmp_path: Path, name: str, value: float
) -> None:
    """BV8: a key without max_dist, urg_pos_x/y/theta or the error-code bound passed every test. The same scan
    (new arrays, the same values) before and after a runtime change of each parameter: the list after is the
    one computed afresh for the new configuration (the mount changes at runtime on a real robot)."""
    import rtcpy_components.urg_to_obstacles as u2o

    scan = np.full(1081, 2500, dtype=np.int32)  # a wall 2.5 m away all round, a thin post 15 cm ahead
    scan[536:545] = 150

    def fresh(**change: float) -> np.ndarray:
        c = {**U2O_DEFAULTS, "urg_dmin": 20, **change}
        dmin = c.pop("urg_dmin")
        return u2o.scan_to_obstacles(scan.copy(), **c, min_valid_mm=dmin)

    async def script(h: Harness) -> tuple[np.ndarray, np.ndarray]:
        await h.step(scan=scan.copy())
        before = h.out.last_obstacles
        await h.x.set_config(name, value)
        await h.step(scan=scan.copy())
        return before, h.out.last_obstacles

    before, after = run_harness(tmp_path, "Urg_to_Obstacles", script)
    assert np.array_equal(before, fresh())
    assert np.array_equal(after, fresh(**{name: value})) and not np.array_equal(after, before)


# -- ObstacleMonitor ------------------------------------------------------------------------------------------
class Afresh(om.MonitorStateMachine):
    """The machine computing every cycle's free lengths afresh (before the reuse); `asked` keeps what of each
    call decides its answer (the command's bits, the radii, the obstacles' bytes)."""

    def __init__(self, **kw: Any) -> None:
        super().__init__(**kw)
        self.asked: list[tuple[Any, ...]] = []

    def _lengths_of(self, vx: float, va: float, obstacles: np.ndarray, radii: tuple[float, ...]) -> Any:
        self.asked.append((np.array([vx, va]).tobytes(), radii, obstacles.tobytes()))
        return om.free_arc_length_radii(vx, va, obstacles, radii)


MONITOR = dict(body_radius=0.3, acceleration=0.5, space=0.3, interval_length=0.3, waittime=0.2, obstacle_timeout=0.5)
scene = st.tuples(
    st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(0, 0.3)), max_size=20),
    st.sampled_from([0.0, -0.0, 0.2, 0.4]),
    st.sampled_from([0.0, -0.0, 0.5]),
)


@settings(max_examples=150, deadline=None)
@given(scenes=st.lists(st.tuples(scene, st.integers(1, 4)), min_size=1, max_size=8), keep=st.sampled_from([0, 0.15]))
def test_the_monitor_decides_as_when_it_computed_every_cycle(scenes, keep) -> None:
    """Random scenes, each held for 1–4 cycles (new arrays of the same values, as a standing robot's): the same
    decisions and s_free, step by step, as the machine computing afresh; a computation only where what decides
    it differs from the last one's."""
    fast, fresh = om.MonitorStateMachine(**MONITOR, keep_clear=keep), Afresh(**MONITOR, keep_clear=keep)
    calls = [0]
    real = om.free_arc_length_radii

    def counted(*a: Any, **k: Any) -> Any:
        calls[0] += 1
        return real(*a, **k)

    i = 0
    with pytest.MonkeyPatch.context() as mp:
        for (obs, vx, va), repeat in scenes:
            for _ in range(repeat):
                obstacles = np.array(obs, dtype=float).reshape(-1, 3)
                t = 0.15 * i
                i += 1
                mp.setattr(om, "free_arc_length_radii", counted)
                a = fast.step(t, (vx, va), obstacles, t, t)
                mp.setattr(om, "free_arc_length_radii", real)
                b = fresh.step(t, (vx, va), obstacles, t, t)
                assert a == b and np.array_equal([fast.s_free], [fresh.s_free], equal_nan=True)
    changes = sum(1 for k, key in enumerate(fresh.asked) if k == 0 or key != fresh.asked[k - 1])
    assert calls[0] == changes


# -- SCIP decoding ---------------------------------------------------------------------------------------------
def decode_by_product(data: bytes, width: int) -> np.ndarray:
    """`scip.decode` of data longer than a time stamp as it was: Σ digit_i · 64^(width − 1 − i), a product."""
    six = np.frombuffer(data, dtype=np.uint8) - np.uint8(0x30)
    weights = np.array([64 ** (width - 1 - i) for i in range(width)], dtype=np.int32)
    return six.reshape(-1, width) @ weights


@settings(max_examples=300, deadline=None)
@given(width=st.integers(1, 5), digits=st.lists(st.integers(0, 63), min_size=9, max_size=4000))
def test_decoding_by_shifts_is_the_product_bit_for_bit(width, digits) -> None:
    digits = digits[: len(digits) - len(digits) % width] or [0] * width * 9
    data = bytes(d + 0x30 for d in digits)
    ours, product = scip.decode(data, width), decode_by_product(data, width)
    assert ours.dtype == product.dtype == np.int32 and np.array_equal(ours, product)
