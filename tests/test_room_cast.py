"""The room scan (`rtcpy_components.world._cast_room`) casts the sure beams of many objects in one pass
(`_segments_sure`, `_circles_inner`, from `_BATCH_SEGMENTS` / `_BATCH_CIRCLES` ranges): on random rooms of
walls and posts (the cluttered worlds' kind, up to `_FEW_OBJECTS` objects) it gives the all-pairs answer, and
the one-pass and one-slice-per-object casts agree bit for bit (the replay and the worlds' times depend on it)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import rtcpy_components.world as world_module
from rtcpy_components.world import World

from .test_world import brute_ray_cast

ANGLES = (np.arange(1081) - 540) * (2 * np.pi / 1440)  # a UTM-30LX scan's offsets
coord = st.floats(-8, 8)
posts = st.lists(st.tuples(coord, coord, st.floats(0.01, 0.5)), min_size=0, max_size=20)
walls = st.lists(st.tuples(coord, coord, coord, coord), min_size=0, max_size=11)


def _world(wall_list: list[tuple[float, ...]], post_list: list[tuple[float, float, float]]) -> World:
    circles = [{"center": (x, y), "radius": r} for x, y, r in post_list]
    return World(waypoints=[(1.0, 0.0)], walls=wall_list, circles=circles)


@settings(max_examples=80, deadline=None)
@given(wall_list=walls, post_list=posts, heading=st.floats(-math.pi, math.pi), ox=coord, oy=coord)
def test_a_cluttered_room_scan_is_the_all_pairs_answer(wall_list, post_list, heading, ox, oy) -> None:
    w = _world(wall_list, post_list)
    angles = heading + ANGLES
    ours = w.ray_cast((ox, oy), angles, 0.0, 30.0)
    ref = brute_ray_cast(w, (ox, oy), angles, 0.0, 30.0)
    assert np.array_equal(np.isinf(ours), np.isinf(ref))
    np.testing.assert_allclose(ours[np.isfinite(ours)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(wall_list=walls, post_list=posts, heading=st.floats(-math.pi, math.pi), ox=coord, oy=coord)
def test_one_pass_and_one_slice_per_object_agree_bit_for_bit(wall_list, post_list, heading, ox, oy) -> None:
    w = _world(wall_list, post_list)
    angles = heading + ANGLES
    step = float(ANGLES[1] - ANGLES[0])
    segs, circles = w.segments, w.circles_at(0.0)
    answers = []
    with pytest.MonkeyPatch.context() as mp:
        for batch in (1, 10**6):  # every range in one pass; a slice per range
            mp.setattr(world_module, "_BATCH_SEGMENTS", batch)
            mp.setattr(world_module, "_BATCH_CIRCLES", batch)
            answers.append(world_module._cast_room(ox, oy, angles, step, segs, circles, 30.0))
    assert np.array_equal(answers[0], answers[1])


def test_a_post_field_takes_the_room_scan_in_one_pass() -> None:
    """A scan among posts: the circles' sure beams go through the one-pass cast (counted), with the answer of
    the all-pairs reference."""
    rng = np.random.default_rng(3)
    post_list = [(float(x), float(y), 0.15) for x, y in rng.uniform(1.0, 6.0, (20, 2))]
    w = _world([], post_list)
    calls = []
    real = np.minimum.at

    def counted(a, idx, b):  # type: ignore[no-untyped-def]
        calls.append(len(idx))
        return real(a, idx, b)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(world_module.np, "minimum", _Minimum(np.minimum, counted))
        ours = w.ray_cast((0.0, 0.0), ANGLES, 0.0, 30.0)
    assert calls and calls[0] > 20  # one pass over the pairs of many posts
    ref = brute_ray_cast(w, (0.0, 0.0), ANGLES, 0.0, 30.0)
    assert np.array_equal(np.isinf(ours), np.isinf(ref))
    np.testing.assert_allclose(ours[np.isfinite(ours)], ref[np.isfinite(ref)], rtol=0, atol=1e-9)


class _Minimum:
    """np.minimum with its `at` counted."""

    def __init__(self, ufunc: np.ufunc, at: object) -> None:
        self._ufunc, self.at = ufunc, at

    def __call__(self, *args: object, **kwargs: object) -> object:
        return self._ufunc(*args, **kwargs)


@settings(max_examples=60, deadline=None)
@given(
    wall_list=walls,
    post_list=posts,
    headings=st.lists(st.sampled_from([0.0, -0.0, 0.3, 0.3 + 1e-15, -2.0, math.pi]), min_size=1, max_size=8),
    ox=coord,
    oy=coord,
)
def test_a_scan_whose_angles_come_again_casts_as_afresh(wall_list, post_list, headings, ox, oy) -> None:
    """Issue 13 (V7): the cosines of a scan's angles are kept while the very same angles come again (a heading
    held); every scan of a sequence of headings (repeats, −0.0 beside 0.0, a heading one ulp off) is the scan of
    a fresh world bit for bit, and the cosines are computed only when the angles' bytes change."""
    w = _world(wall_list, post_list)
    computed = []
    real = World._directions

    def counted(self: World, angles: np.ndarray, key: bytes | None = None) -> tuple[np.ndarray, np.ndarray]:
        if self is w and self.__dict__.get("_directions_cache", (b"",))[0] != angles.tobytes():
            computed.append(1)
        return real(self, angles, key)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(World, "_directions", counted)
        for heading in headings:
            angles = heading + ANGLES
            ours = w.ray_cast((ox, oy), angles, 0.0, 30.0)
            fresh = _world(wall_list, post_list).ray_cast((ox, oy), angles, 0.0, 30.0)
            assert np.array_equal(ours, fresh) and np.array_equal(np.signbit(ours), np.signbit(fresh))
    changes = 1 + sum((a + ANGLES).tobytes() != (b + ANGLES).tobytes() for a, b in itertools.pairwise(headings))
    assert len(computed) <= changes
