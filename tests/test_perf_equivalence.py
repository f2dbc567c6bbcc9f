"""The hot paths made cheaper per cycle (issue 13: ≤ 0.5 ms CPU per 25 ms cycle) give exactly what they gave:
each is compared, bit for bit, with the implementation it replaced (kept here as the reference) on random
inputs, and the caches are shown to follow what they cache."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import rtcpy
from rtcpy import ServiceProvider
from rtcpy_components import urg_to_obstacles as u
from rtcpy_components import velocity
from rtcpy_components.velocity import FAR, InputGuard, usable_circles
from rtcpy_idl import RTC, LRFInfo

from .test_obstacle_components import HARNESS, URG_PORTS, FakeLRF, Harness, one_point


# -- the references: the code these replaced, as it was ----------------------------------------------------
def old_scan_xy(d_mm, max_dist, res, front, amin, px, py, theta, dmin):
    d = np.asarray(d_mm, dtype=float)
    keep = np.flatnonzero((d >= dmin) & (d / 1000.0 <= max_dist))
    cos, sin = u._directions(d.size, res, front, amin, theta)
    dist = d[keep] / 1000.0
    return px + dist * cos[keep], py + dist * sin[keep]


def old_scan_to_obstacles(d_mm, *, obstacle_max_radius, max_dist, urg_res, urg_anglefront, urg_anglemin,
                          urg_pos_x, urg_pos_y, urg_pos_theta, min_valid_mm=u.MIN_VALID_MM):  # fmt: skip
    x, y = old_scan_xy(
        d_mm, max_dist, urg_res, urg_anglefront, urg_anglemin, urg_pos_x, urg_pos_y, urg_pos_theta, min_valid_mm
    )
    n = len(x)
    if n == 0:
        return np.zeros((0, 3))
    big_r = obstacle_max_radius
    step = np.hypot(x[1:] - x[:-1], y[1:] - y[:-1])
    breaks = step > big_r
    path = np.zeros(n)
    np.cumsum(np.where(breaks, 4 * big_r, step), out=path[1:])
    run_first = np.flatnonzero(np.concatenate(([True], breaks)))
    run = np.cumsum(np.concatenate(([0], breaks)))
    piece_in_run = np.floor((path - path[run_first][run]) / (2 * big_r)).astype(np.int64)
    key = run * (n + 1) + piece_in_run
    new_piece = np.concatenate(([True], key[1:] != key[:-1]))
    first = np.flatnonzero(new_piece)
    last = np.concatenate((first[1:], [n])) - 1
    piece = np.cumsum(new_piece) - 1
    mid = (path[first] + path[last]) / 2
    cx = np.interp(mid, path, x)
    cy = np.interp(mid, path, y)
    reach = np.hypot(x - cx[piece], y - cy[piece])
    r = np.clip(np.maximum.reduceat(reach, first), min(u.MIN_RADIUS, big_r), big_r)
    return np.column_stack((cx, cy, r))


def old_front_values(d_mm, sector_deg, res, front, amin, theta):
    d = np.asarray(d_mm)
    cos, _ = u._directions(d.size, res, front, amin, theta)
    return d[cos >= math.cos(math.radians(sector_deg)) - 1e-12]


def old_share(front, dmin):
    if front.size == 0:
        return 1.0, 0
    return float(np.count_nonzero(u._failed(front, dmin))) / front.size, front.size


def old_wedge(front, res, dmin):
    failed = u._failed(front, dmin).astype(np.int8)
    if not failed.any():
        return 0.0
    edges = np.diff(np.concatenate(([0], failed, [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return float((ends - starts).max()) * res


def old_guard_obstacles(message):
    """InputGuard.obstacles' conversion as it was: (circles, invalid)."""
    xyr = message.xyr
    valid = (np.abs(xyr) <= FAR).all(axis=1)
    negative = xyr[:, 2] < 0
    bad = int(np.count_nonzero(~valid) + np.count_nonzero(negative & valid))
    if bad == 0:
        return xyr, 0
    xyr = xyr[valid]
    xyr[:, 2] = np.maximum(xyr[:, 2], 0.0)
    return xyr, bad


# -- random scans: ranges with error codes, walls (runs) and jumps, over any geometry ----------------------
@st.composite
def scans(draw: Any) -> tuple[np.ndarray, dict[str, Any]]:
    n = draw(st.integers(0, 1200))
    kind = draw(st.sampled_from(["smooth", "noise", "codes"]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if kind == "smooth":  # walls: runs of neighbouring points, steps at their edges
        d = 500 + np.cumsum(rng.normal(0, draw(st.sampled_from([2.0, 20.0, 200.0])), n))
        d = np.where(rng.random(n) < 0.02, rng.integers(0, 20, n), d)
    elif kind == "noise":
        d = rng.integers(0, 5000, n)
    else:
        d = rng.choice([0, 1, 2, 7, 19, 22, 23, 30, 1000, 2999, 3000, 3001], n)
    ranges = np.clip(d, 0, 60_000).astype(np.int32)
    geometry = {
        "obstacle_max_radius": draw(st.sampled_from([0.001, 0.01, 0.05, 0.3, 1.0])),
        "max_dist": draw(st.sampled_from([0.02, 1.0, 3.0, 100.0])),
        "urg_res": draw(st.sampled_from([0.01, 0.25, 0.3515625, 1.0, 10.0])),
        "urg_anglefront": draw(st.integers(0, 1200)),
        "urg_anglemin": draw(st.integers(0, 1200)),
        "urg_pos_x": draw(st.floats(-10, 10)),
        "urg_pos_y": draw(st.floats(-10, 10)),
        "urg_pos_theta": draw(st.floats(-2 * math.pi, 2 * math.pi)),
        "min_valid_mm": draw(st.sampled_from([1, 20, 23, 100, 1000])),
    }
    return ranges, geometry


def real_scan(name: str) -> tuple[np.ndarray, dict[str, Any]]:
    from .test_blind_scan import real_scan as read

    ranges, g = read(name)
    return ranges, {**g, "obstacle_max_radius": 0.05, "max_dist": 3.0, "urg_pos_x": 0.1, "urg_pos_y": -0.05}


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Bit for bit: shape, dtype and every value."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@settings(max_examples=300, deadline=None)
@given(scans())
def test_scan_to_obstacles_gives_what_it_gave(scan: tuple[np.ndarray, dict[str, Any]]) -> None:
    ranges, g = scan
    assert same(u.scan_to_obstacles(ranges, **g), old_scan_to_obstacles(ranges, **g))
    kw = {k: v for k, v in g.items() if k != "obstacle_max_radius"}
    names = ("max_dist", "urg_res", "urg_anglefront", "urg_anglemin", "urg_pos_x", "urg_pos_y", "urg_pos_theta")
    x, y = old_scan_xy(ranges, *(kw[k] for k in (*names, "min_valid_mm")))
    assert same(u.scan_points(ranges, **kw), np.column_stack((x, y)))


@pytest.mark.parametrize("name", ["example_urg_04lx", "example_utm_30lx", "example_uxm_30lx_e"])
def test_the_real_captures_give_what_they_gave(name: str) -> None:
    ranges, g = real_scan(name)
    new, old = u.scan_to_obstacles(ranges, **g), old_scan_to_obstacles(ranges, **g)
    assert len(new) > 10 and same(new, old)


@st.composite
def fronts(draw: Any) -> tuple[np.ndarray, float, tuple[float, int, int, float], int]:
    n = draw(st.integers(0, 2000))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    ranges = rng.choice([0, 1, 2, 7, 19, 22, 30, 1000], n, p=draw(st.sampled_from([None, [0.02] * 7 + [0.86]])))
    if draw(st.booleans()):  # a covered wedge
        a = draw(st.integers(0, max(n - 1, 0)))
        ranges[a : a + draw(st.integers(0, 100))] = 19
    geometry = (
        draw(st.sampled_from([0.01, 0.25, 0.36, 1.0, 3.0, 10.0])),  # res: 10° over 2000 steps wraps 55 times
        draw(st.integers(0, 2000)),
        draw(st.integers(0, 2000)),
        draw(st.floats(-2 * math.pi, 2 * math.pi)),
    )
    return (
        ranges.astype(np.int32),
        draw(st.sampled_from([0.5, 10.0, 45.0, 90.0, 179.0, 180.0])),
        geometry,
        draw(st.sampled_from([1, 20, 23])),
    )


@settings(max_examples=300, deadline=None)
@given(fronts())
@example((np.full(1081, 19, np.int32), 45.0, (0.25, 540, 0, 0.0), 20))
@example((np.zeros(0, np.int32), 45.0, (0.25, 540, 0, 0.0), 20))
def test_the_blind_judgement_gives_what_it_gave(case: tuple[np.ndarray, float, tuple, int]) -> None:
    ranges, sector, (res, front, amin, theta), dmin = case
    old = old_front_values(ranges, sector, res, front, amin, theta)
    new = u.front_values(ranges, sector, res, front, amin, theta)
    assert same(np.ascontiguousarray(new), old)
    kw = {"sector_deg": sector, "urg_res": res, "urg_anglefront": front, "urg_anglemin": amin, "urg_pos_theta": theta}
    assert u.blind_share(ranges, **kw, min_valid_mm=dmin) == old_share(old, dmin)
    assert u.longest_failed_run(ranges, **kw, min_valid_mm=dmin) == old_wedge(old, res, dmin)
    failed = u._failed(new, dmin)
    assert (u._share_of(failed), u._wedge_of(failed, res)) == (old_share(old, dmin), old_wedge(old, res, dmin))


def test_the_front_sector_is_a_slice_where_it_is_one_and_indices_where_it_wraps() -> None:
    assert u._front_steps(1081, 45.0, 0.25, 540, 0, 0.0) == slice(360, 721)
    wrapped = u._front_steps(2000, 10.0, 10.0, 0, 0, 0.0)  # 10° a step: every 36th step and its neighbours
    assert isinstance(wrapped, np.ndarray) and not wrapped.flags.writeable and len(wrapped) > 100
    # a set that keeps the count but moves the window gets its own sector (issue 8, defect 20)
    assert u._front_steps(1081, 45.0, 0.25, 500, 0, 0.0) == slice(320, 681)


# -- the obstacle list converted once per datum, for every consumer ----------------------------------------
xyr_values = st.one_of(
    st.floats(-20, 20), st.sampled_from([math.nan, math.inf, -math.inf, 2 * FAR, -0.5, -FAR, FAR, 0.0])
)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 40), st.just(3)), elements=xyr_values))
def test_the_guard_gives_what_it_gave_and_counts_for_each_consumer(xyr: np.ndarray) -> None:
    message = RTC.TimedObstacles.from_xyr(xyr, RTC.Time(1, 0))
    expected, bad = old_guard_obstacles(message)
    monitor, avoid = InputGuard(), InputGuard()
    first, second = monitor.obstacles(message), avoid.obstacles(message)
    assert first is not None and same(first, expected) and second is first  # one conversion, one array
    assert monitor.invalid_obstacles == avoid.invalid_obstacles == bad
    assert not first.flags.writeable  # shared by the consumers: none may change it for the others
    other = RTC.TimedObstacles.from_xyr(xyr, RTC.Time(1, 0))  # equal, but another datum: converted afresh
    assert same(usable_circles(other)[0], expected) and usable_circles(other)[0] is not first


def test_a_datum_is_converted_once_whatever_the_consumers(monkeypatch: pytest.MonkeyPatch) -> None:
    conversions = []
    real = RTC.TimedObstacles.xyr
    monkeypatch.setattr(RTC.TimedObstacles, "xyr", property(lambda m: conversions.append(m) or real.fget(m)))
    a = RTC.TimedObstacles.from_xyr(np.array([[1.0, 0.0, 0.05], [math.nan, 0.0, 0.05]]), RTC.Time(1, 0))
    b = RTC.TimedObstacles.from_xyr(np.array([[2.0, 0.0, 0.05]]), RTC.Time(2, 0))
    guards = [InputGuard() for _ in range(3)]
    for message in (a, a, b, b, a):
        for g in guards:
            g.obstacles(message)
    assert conversions == [a, b, a]  # each new datum once (the cache holds the last one)
    assert [g.invalid_obstacles for g in guards] == [3, 3, 3]  # a's NaN, counted by each consumer each time
    a.obstacles = a.obstacles[:1].copy()  # the same message with another array: converted afresh
    assert len(guards[0].obstacles(a)) == 1 and conversions[-1] is a and len(conversions) == 4


def test_the_cache_holds_one_datum_only() -> None:
    for i in range(3):
        usable_circles(RTC.TimedObstacles.from_xyr(np.full((100, 3), float(i)), RTC.Time(i, 0)))
    assert velocity._last_cleaned is not None and velocity._last_cleaned[2][0, 0] == 2.0


# -- the LRF service asked every scan, its implementation called as the port calls it (plain or async) ------
class AsyncLRF(FakeLRF):
    """FakeLRF whose operations are coroutines: Urg_to_Obstacles must await them, as the port does."""

    LRF: ServiceProvider[LRFInfo] = ServiceProvider(LRFInfo)

    async def getTotalScanPoints(self) -> int:  # type: ignore[override]
        return self._answer(self.total)

    async def getResolution(self) -> float:  # type: ignore[override]
        return self._answer(self.resolution)

    async def getOffsetFOV(self) -> float:  # type: ignore[override]
        return self._answer(self.offset)


@pytest.mark.parametrize("provider", ["FakeLRF", "AsyncLRF"])
def test_the_lrf_is_asked_every_scan_and_a_moved_window_is_followed(tmp_path: Path, provider: str) -> None:
    text = HARNESS.format(type="Urg_to_Obstacles", config="{}", connections=URG_PORTS,
                          services="  - {provider: LRF0.LRF, consumer: X0.LRF}")  # fmt: skip
    text = text.replace("tests.test_obstacle_components:FakeLRF", f"tests.test_perf_equivalence:{provider}")
    (tmp_path / "h.yaml").write_text(text)

    async def main() -> Any:
        h = Harness(rtcpy.load_system(tmp_path / "h.yaml"))
        await h.system.start()
        try:
            seen = []
            for offset in (0.0, 0.0, 10.0, 10.0, -5.0):  # the window moves at the same count, twice
                h.lrf.offset = math.radians(offset)
                await h.step(scan=one_point(360))
                seen.append(h.out.last_obstacles[0, :2].copy())
            return seen, h.lrf.asked, h.x.lifecycle_state.name
        finally:
            await h.system.stop()

    seen, asked, state = rtcpy.run(main(), clock="virtual")
    assert state == "ACTIVE" and asked == 5 * 3  # three operations, every scan
    for (x, y), deg in zip(seen, (0.0, 0.0, 10.0, 10.0, -5.0), strict=True):
        assert (x, y) == pytest.approx((math.cos(math.radians(deg)), math.sin(math.radians(deg))), abs=1e-9)
