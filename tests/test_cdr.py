"""CDR codec: hand-computed byte strings (OpenRTM's raw body, aligned from offset 0) and round trips."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from idl_types import IIS, RTC
from rtcpy import cdr


def test_timed_long_little_endian_matches_openrtm_example() -> None:
    v = RTC.TimedLong(RTC.Time(1, 2), 0x01020304)
    assert cdr.encode(v, "little") == bytes.fromhex("01000000 02000000 04030201")
    assert cdr.encode(v, "big") == bytes.fromhex("00000001 00000002 01020304")


def test_timed_long_seq_bytes() -> None:
    v = RTC.TimedLongSeq(RTC.Time(3, 4), np.array([1, -1], dtype="i4"))
    expected = bytes.fromhex("03000000 04000000 02000000 01000000 ffffffff")
    assert cdr.encode(v) == expected
    back = cdr.decode(RTC.TimedLongSeq, expected)
    assert back.tm == RTC.Time(3, 4) and back.data.tolist() == [1, -1]


def test_double_is_aligned_to_eight_from_offset_zero() -> None:
    v = RTC.TimedDouble(RTC.Time(1, 0), 1.0)  # tm is 8 bytes, so the double starts at 8: no padding
    assert cdr.encode(v) == bytes.fromhex("01000000 00000000") + np.float64(1.0).tobytes()
    obs = RTC.TimedObstacles.from_xyr(np.array([[1.0, 2.0, 0.5]]), RTC.Time(7, 8))
    raw = cdr.encode(obs)
    # tm(8) + length(4) + pad(4) + x y r (24) + tm (8)
    assert raw[:16] == bytes.fromhex("07000000 08000000 01000000 00000000")
    assert raw[16:40] == np.array([1.0, 2.0, 0.5]).tobytes()
    assert raw[40:] == bytes.fromhex("07000000 08000000")


def test_empty_sequences_have_no_padding() -> None:
    assert cdr.encode(RTC.TimedDoubleSeq(RTC.Time(1, 2))) == bytes.fromhex("01000000 02000000 00000000")
    empty = RTC.TimedObstacles(RTC.Time(1, 2))
    assert cdr.decode(RTC.TimedObstacles, cdr.encode(empty)).xyr.shape == (0, 3)


def test_string_and_boolean() -> None:
    v = RTC.TimedString(RTC.Time(0, 0), "ab")
    assert cdr.encode(v) == bytes.fromhex("00000000 00000000 03000000 616200")
    s = IIS.TimedState(RTC.Time(1, 1), 2, True)
    assert cdr.encode(s) == bytes.fromhex("01000000 01000000 02000000 01")
    assert cdr.decode(IIS.TimedState, cdr.encode(s, "big"), "big").isStop is True


def test_iis_velocity_field_order() -> None:
    v = IIS.TimedVelocity2D(RTC.Time(1, 2), np.array([5], dtype="i4"), RTC.Velocity2D(1.0, 0.0, -0.5), np.array([0.25]))
    raw = cdr.encode(v)
    # tm, id length 1, id 5, then Velocity2D aligned at 16
    assert raw[:16] == bytes.fromhex("01000000 02000000 01000000 05000000")
    assert raw[16:40] == np.array([1.0, 0.0, -0.5]).tobytes()
    assert raw[40:44] == bytes.fromhex("01000000")
    assert raw[48:] == np.float64(0.25).tobytes()  # double aligned to 48


def test_truncated_and_trailing_bytes_are_errors() -> None:
    raw = cdr.encode(RTC.TimedLong(RTC.Time(1, 2), 3))
    with pytest.raises(ValueError, match="truncated"):
        cdr.decode(RTC.TimedLong, raw[:-1])
    with pytest.raises(ValueError, match="trailing"):
        cdr.decode(RTC.TimedLong, raw + b"\0")


@given(
    sec=st.integers(0, 2**32 - 1),
    nsec=st.integers(0, 999_999_999),
    data=st.lists(st.integers(-(2**31), 2**31 - 1), max_size=50),
    endian=st.sampled_from(["little", "big"]),
)
def test_round_trip_long_seq(sec: int, nsec: int, data: list[int], endian: str) -> None:
    v = RTC.TimedLongSeq(RTC.Time(sec, nsec), np.array(data, dtype="i4"))
    back = cdr.decode(RTC.TimedLongSeq, cdr.encode(v, endian), endian)  # type: ignore[arg-type]
    assert back.tm == v.tm and back.data.tolist() == data


@given(
    xyr=st.lists(st.tuples(*[st.floats(-1e6, 1e6)] * 3), max_size=20),
    endian=st.sampled_from(["little", "big"]),
)
def test_round_trip_obstacles(xyr: list[tuple[float, float, float]], endian: str) -> None:
    v = RTC.TimedObstacles.from_xyr(np.array(xyr).reshape(-1, 3), RTC.Time(9, 10))
    back = cdr.decode(RTC.TimedObstacles, cdr.encode(v, endian), endian)  # type: ignore[arg-type]
    np.testing.assert_array_equal(back.xyr, v.xyr)
    assert back.tm == v.tm


@dataclass
class Odd:
    a: Annotated[int, cdr.Long] = 0
    b: Annotated[int, cdr.Long] = 0
    c: Annotated[float, cdr.Double] = 0.0


@dataclass
class Holder:
    items: Annotated[np.ndarray, cdr.Seq(Odd)]


def test_struct_with_padding_inside_a_sequence_falls_back_correctly() -> None:
    arr = np.array([(1, 2, 3.0), (4, 5, 6.0)], dtype=cdr.numpy_dtype(Odd))
    raw = cdr.encode(Holder(arr))
    # length at 0; a at 4, b at 8, c aligned to 16; next a at 24, b 28, c 32
    assert len(raw) == 40
    assert raw[4:8] == (1).to_bytes(4, "little") and raw[16:24] == np.float64(3.0).tobytes()
    back = cdr.decode(Holder, raw)
    assert back.items.tolist() == arr.tolist()
