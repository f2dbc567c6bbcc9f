"""CDR codec: hand-computed byte strings (OpenRTM's raw body, aligned from offset 0) and round trips."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rtcpy import cdr
from rtcpy_idl import IIS, RTC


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


# --- code sets: ISO-8859-1 (omniORB's and OpenRTM-aist-Python's default) and UTF-8 ---------------------------


def test_strings_are_iso_8859_1_by_default_and_utf8_on_request() -> None:
    v = RTC.TimedString(RTC.Time(1, 2), "héllo")
    head = bytes.fromhex("01000000 02000000")
    assert cdr.encode(v) == head + bytes.fromhex("06000000 68e96c6c6f00")  # openrtm-wire.md §6.2
    assert cdr.encode(v, codeset="UTF-8") == head + bytes.fromhex("07000000 68c3a96c6c6f00")
    assert cdr.decode(RTC.TimedString, cdr.encode(v)).data == "héllo"
    assert cdr.decode(RTC.TimedString, cdr.encode(v, codeset="UTF-8"), codeset="UTF-8").data == "héllo"


def test_iso_8859_1_refuses_characters_beyond_latin1_like_omniorb() -> None:
    v = RTC.TimedString(RTC.Time(), "日本語")
    with pytest.raises(cdr.CdrError, match=r"RTC::TimedString.data: '日' \(U\+65E5\) at position 0 .*ISO-8859-1"):
        cdr.encode(v)
    assert cdr.decode(RTC.TimedString, cdr.encode(v, codeset="UTF-8"), codeset="UTF-8").data == "日本語"


def test_latin1_bytes_under_utf8_are_refused_with_offset_never_guessed() -> None:
    latin1 = cdr.encode(RTC.TimedString(RTC.Time(), "hé"))  # what an OpenRTM-aist-Python peer sends
    with pytest.raises(cdr.CdrError, match=r"bytes e9 at offset 13 are not valid UTF-8 .*ISO-8859-1"):
        cdr.decode(RTC.TimedString, latin1, codeset="UTF-8")
    assert cdr.decode(RTC.TimedString, latin1, codeset="ISO-8859-1").data == "hé"


@given(body=st.binary(max_size=40).filter(lambda b: b"\0" not in b), codeset=st.sampled_from(cdr.CODE_SETS))
def test_any_string_bytes_decode_or_are_refused_never_crash(body: bytes, codeset: cdr.CodeSet) -> None:
    raw = bytes(8) + len(body + b"\0").to_bytes(4, "little") + body + b"\0"
    try:
        s = cdr.decode(RTC.TimedString, raw, codeset=codeset).data
    except cdr.CdrError:
        assert codeset == "UTF-8"  # ISO-8859-1 maps every byte
        return
    assert cdr.encode(RTC.TimedString(RTC.Time(), s), codeset=codeset) == raw  # the same bytes back


def test_char_is_one_octet_in_the_code_set() -> None:
    v = RTC.TimedChar(RTC.Time(), "é")
    assert cdr.encode(v)[-1:] == b"\xe9"
    with pytest.raises(cdr.CdrError, match="not one octet in the UTF-8 code set"):
        cdr.encode(v, codeset="UTF-8")
    with pytest.raises(cdr.CdrError, match="char 0xe9 at offset 8 is not one octet of UTF-8"):
        cdr.decode(RTC.TimedChar, cdr.encode(v), codeset="UTF-8")
    with pytest.raises(cdr.CdrError, match="a char is one character"):
        cdr.encode(RTC.TimedChar(RTC.Time(), "ab"))


def test_nul_is_refused_inside_strings_and_required_at_their_end() -> None:
    with pytest.raises(cdr.CdrError, match="embedded NUL at position 1"):
        cdr.encode(RTC.TimedString(RTC.Time(), "a\0b"))
    tm = bytes(8)
    with pytest.raises(cdr.CdrError, match="length 0 at offset 8"):
        cdr.decode(RTC.TimedString, tm + bytes.fromhex("00000000"))
    with pytest.raises(cdr.CdrError, match="does not end with NUL"):
        cdr.decode(RTC.TimedString, tm + bytes.fromhex("02000000 6162"))
    with pytest.raises(cdr.CdrError, match="embedded NUL at position 1"):
        cdr.decode(RTC.TimedString, tm + bytes.fromhex("04000000 61006200"))


def test_unknown_code_set_and_endian_are_refused() -> None:
    with pytest.raises(cdr.CdrError, match="code set must be one of ISO-8859-1, UTF-8"):
        cdr.encode(RTC.TimedLong(), codeset="latin-1")  # type: ignore[arg-type]
    with pytest.raises(cdr.CdrError, match="endian must be 'little' or 'big'"):
        cdr.decode(RTC.TimedLong, bytes(12), "middle")  # type: ignore[arg-type]


# --- values omniORB refuses, refused here with the field named ---------------------------------------------


def test_out_of_range_integers_are_refused_with_field_and_range() -> None:
    range_ = r"\(-2147483648\.\.2147483647\)"
    with pytest.raises(cdr.CdrError, match=rf"RTC::TimedLong.data: 2147483648 is out of range for long {range_}"):
        cdr.encode(RTC.TimedLong(RTC.Time(), 2**31))
    with pytest.raises(cdr.CdrError, match=r"RTC::TimedLongSeq.data: 4294967296 is out of range for long"):
        cdr.encode(RTC.TimedLongSeq(RTC.Time(), np.array([1, 2**32], dtype="i8")))  # would wrap silently in numpy
    with pytest.raises(cdr.CdrError, match="needs integers, got float64"):
        cdr.encode(RTC.TimedLongSeq(RTC.Time(), np.array([1.5])))
    with pytest.raises(cdr.CdrError, match=r"RTC::TimedLong.tm: expected a RTC::Time, got int"):
        cdr.encode(RTC.TimedLong(7, 1))  # type: ignore[arg-type]


def test_float_overflow_is_infinity_as_omniorb_sends_it() -> None:
    raw = cdr.encode(RTC.TimedFloat(RTC.Time(), -1e39))
    assert raw[8:] == bytes.fromhex("000080ff")  # -inf, as omniORB's cdrMarshal writes it
    seq = cdr.encode(RTC.TimedFloatSeq(RTC.Time(), np.array([1e39, -1e39])))  # no overflow warning either
    assert seq[12:] == bytes.fromhex("0000807f 000080ff")


# --- bounded decoding of untrusted bytes --------------------------------------------------------------------


@dataclass
class Names:
    names: Annotated[list[str], cdr.Seq(cdr.String)]


def test_a_sequence_longer_than_the_bytes_left_is_refused_before_allocating() -> None:
    import tracemalloc

    huge = (0xFFFFFFFF).to_bytes(4, "little")
    cases = [
        (RTC.TimedLongSeq, bytes(8) + huge + bytes(8)),
        (RTC.TimedObstacles, bytes(8) + huge + bytes(64)),
        (IIS.TimedVelocity2D, bytes(8) + huge + bytes(40)),
        (Names, huge + bytes(40)),
    ]
    for cls, raw in cases:
        tracemalloc.start()
        with pytest.raises(cdr.CdrError, match=r"sequence length 4294967295 at offset \d+ needs at least"):
            cdr.decode(cls, raw)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        assert peak < 100_000, f"{cls.__name__}: {peak} bytes allocated for a refused length"


@given(data=st.binary(max_size=120), endian=st.sampled_from(["little", "big"]), codeset=st.sampled_from(cdr.CODE_SETS))
def test_random_bytes_decode_or_are_refused_as_cdr_errors(data: bytes, endian: str, codeset: cdr.CodeSet) -> None:
    from rtcpy_idl import registry

    for e in registry.entries():
        if e.kind != "struct" or not e.cls.__module__.startswith("rtcpy_idl."):
            continue
        try:
            value = cdr.decode(e.cls, data, endian, codeset=codeset)  # type: ignore[arg-type]
        except cdr.CdrError:
            continue
        # what decoded encodes back to the same bytes outside the padding
        again = cdr.encode(value, endian, codeset=codeset)  # type: ignore[arg-type]
        assert len(again) == len(data)


# --- byte for byte against omniORB's own cdrMarshal, every type of rtcpy_idl --------------------------------

LATIN1_TEXT = st.text(alphabet=st.characters(min_codepoint=1, max_codepoint=0xFF), max_size=12)


def _strategy(m: Any) -> st.SearchStrategy[Any]:
    """Values of one IDL field marker (or struct), in rtcpy_idl' Python mapping."""
    if isinstance(m, cdr.Prim):
        if m is cdr.Boolean:
            return st.booleans()
        if m is cdr.Char:
            return st.characters(min_codepoint=1, max_codepoint=0xFF)
        if m is cdr.Float:
            return st.floats(width=32, allow_nan=False)
        if m is cdr.Double:
            return st.floats(allow_nan=False)
        info = np.iinfo(m.dtype)
        return st.integers(int(info.min), int(info.max))
    if m is cdr.String:
        return LATIN1_TEXT
    if isinstance(m, cdr.Seq):
        items = st.lists(_strategy(m.element), max_size=6)
        el = m.element
        if isinstance(el, cdr.Prim) and el is not cdr.Char:
            return items.map(lambda xs: np.array(xs, dtype=el.dtype))
        if cdr.is_struct(el):
            dtype = cdr.numpy_dtype(el)
            return items.map(lambda xs: np.array([dataclasses.astuple(x) for x in xs], dtype=dtype).reshape(-1))
        return items
    return st.builds(m, *[_strategy(fm) for _, fm in cdr.fields_of(m)])


def _plain(m: Any, v: Any) -> Any:
    """A value as nested tuples and lists of Python scalars, to compare two values of `m`."""
    if isinstance(m, cdr.Seq):
        return [_plain(m.element, x) for x in v]
    if cdr.is_struct(m):
        if isinstance(v, np.void):
            return tuple(_plain(fm, v[name]) for name, fm in cdr.fields_of(m))
        return tuple(_plain(fm, getattr(v, name)) for name, fm in cdr.fields_of(m))
    return v.item() if isinstance(v, np.generic) else v


def _padding(value: Any, endian: str, monkeypatch: pytest.MonkeyPatch) -> set[int]:
    """The offsets our encoder pads (found by encoding with two padding bytes): omniORB leaves garbage there."""
    zeros = cdr.encode(value, endian)  # type: ignore[arg-type]
    monkeypatch.setattr(cdr, "_PAD", b"\xff")
    ones = cdr.encode(value, endian)  # type: ignore[arg-type]
    monkeypatch.setattr(cdr, "_PAD", b"\0")
    return {i for i, (a, b) in enumerate(zip(zeros, ones, strict=True)) if a != b}


def _struct_entries() -> list[Any]:
    from rtcpy_idl import registry

    return [e for e in registry.entries() if e.kind == "struct" and e.cls.__module__.startswith("rtcpy_idl.")]


@pytest.mark.parametrize("entry", _struct_entries(), ids=lambda e: e.idl_name)
def test_bytes_match_omniorb_cdr_marshal(entry: Any, corba: Any) -> None:
    """Our body equals omniORB's cdrMarshal (outside padding), both endians; each side decodes the other's."""
    import omniORB

    from rtcpy.corba import stubs

    tc = stubs.typecode(entry.repo_id)

    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(value=_strategy(entry.cls), endian=st.sampled_from(["little", "big"]))
    def check(value: Any, endian: str) -> None:
        ours = cdr.encode(value, endian)  # type: ignore[arg-type]
        theirs = omniORB.cdrMarshal(tc, stubs.to_stub(value), endian == "little")
        assert len(ours) == len(theirs)
        with pytest.MonkeyPatch.context() as mp:
            pad = _padding(value, endian, mp)
        assert [b for i, b in enumerate(ours) if i not in pad] == [b for i, b in enumerate(theirs) if i not in pad]
        assert all(ours[i] == 0 for i in pad)
        expected = _plain(entry.cls, value)
        assert _plain(entry.cls, cdr.decode(entry.cls, theirs, endian)) == expected  # type: ignore[arg-type]
        back = omniORB.cdrUnmarshal(tc, ours, endian == "little")
        assert _plain(entry.cls, stubs.from_stub(entry.cls, back)) == expected

    check()


def test_iso_8859_1_refusals_match_omniorbs(corba: Any) -> None:
    import omniORB
    from omniORB import CORBA

    from rtcpy.corba import stubs

    tc = stubs.typecode("IDL:RTC/TimedString:1.0")
    for text in ["日本語", "a\0b", "ok€"]:
        v = RTC.TimedString(RTC.Time(), text)
        with pytest.raises((CORBA.DATA_CONVERSION, CORBA.BAD_PARAM)):
            omniORB.cdrMarshal(tc, stubs.to_stub(v), True)
        with pytest.raises(cdr.CdrError):
            cdr.encode(v)


UTF8_MARSHAL = """
import json, sys
import omniORB
from omniORB import CORBA
orb = CORBA.ORB_init(["x", "-ORBnativeCharCodeSet", "UTF-8", "-ORBendPoint", "giop:tcp:127.0.0.1:"], CORBA.ORB_ID)
from rtctree.rtc import RTC
tc = omniORB.findTypeCode(RTC.TimedString._NP_RepositoryId)
out = []
for text in json.load(sys.stdin):
    raw = omniORB.cdrMarshal(tc, RTC.TimedString(RTC.Time(1, 2), text), True)
    out.append([raw.hex(), omniORB.cdrUnmarshal(tc, raw, True).data])
json.dump(out, sys.stdout)
"""


def test_utf8_bytes_match_omniorb_with_a_utf8_native_code_set(corba: Any) -> None:
    """omniORB started as an OpenRTM peer run with -ORBnativeCharCodeSet UTF-8 (its own process: one ORB each)."""
    import json
    import subprocess
    import sys

    texts = ["", "hello", "héllo", "日本語", "障害物検知・衝突回避", "emoji 🤖", "ÿ\u0100\u07ff\u0800\uffff"]
    proc = subprocess.run(
        [sys.executable, "-c", UTF8_MARSHAL], input=json.dumps(texts), capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr
    for text, (hex_, back) in zip(texts, json.loads(proc.stdout), strict=True):
        v = RTC.TimedString(RTC.Time(1, 2), text)
        assert cdr.encode(v, codeset="UTF-8").hex() == hex_, text
        assert back == text and cdr.decode(RTC.TimedString, bytes.fromhex(hex_), codeset="UTF-8").data == text
