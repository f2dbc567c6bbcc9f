"""SCIP 2.0 on the real sensors' bytes (shared/fixtures/urg) and on frames of our own encoder."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from unittest import mock

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy_components.hokuyo import scip

from .conftest import fixture_path


def frames_of(name: str) -> list[scip.Response]:
    reader = scip.FrameReader()
    reader.feed(fixture_path("urg", f"{name}.logr.bin").read_bytes())
    out = list(reader.frames())
    assert all(isinstance(f, scip.Response) for f in out), [f for f in out if not isinstance(f, scip.Response)]
    assert reader.pending() == 0 and reader.garbage_bytes == 0
    return out  # type: ignore[return-value]


def commands_of(name: str) -> list[str]:
    return fixture_path("urg", f"{name}.logw.bin").read_text().split()


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        (
            "example_utm_30lx",
            scip.SensorParams("UTM-30LX(Hokuyo Automatic Co.,Ltd.)", 23, 60000, 1440, 0, 1080, 540, 2400),
        ),
        (
            "example_urg_04lx",
            scip.SensorParams("URG-04LX(Hokuyo Automatic Co.,Ltd.)", 20, 5600, 1024, 44, 725, 384, 600),
        ),
        (
            "example_uxm_30lx_e",
            scip.SensorParams("UXM-30LX-E(Hokuyo Automatic Co.,Ltd.)", 100, 100000, 1440, 0, 760, 380, 1200),
        ),
    ],
)
def test_real_pp_answers(name: str, expected: scip.SensorParams) -> None:
    pp = [f for f in frames_of(name) if f.command == "PP"]
    assert pp and all(scip.parse_params(f) == expected for f in pp)


def test_every_answer_echoes_a_command_that_was_sent() -> None:
    for name in ("example_utm_30lx", "example_urg_04lx", "example_uxm_30lx_e"):
        sent = commands_of(name)
        echoes = [f.echo for f in frames_of(name)]
        assert all(any(e == c or e[:-2] == c[:-2] for c in sent) for e in echoes), (name, echoes)


def test_vv_info() -> None:
    vv = scip.parse_info(frames_of("example_utm_30lx")[0])
    assert vv["VEND"] == "Hokuyo Automatic Co.,Ltd." and vv["PROT"] == "SCIP 2.0"
    assert vv["PROD"] == "SOKUIKI Sensor TOP-URG UTM-30LX"


def test_utm_me_scan_of_1081_ranges_and_intensities() -> None:
    me = [f for f in frames_of("example_utm_30lx") if f.command == "ME" and f.status == "99"]
    assert len(me) == 1
    scan = scip.parse_scan(me[0])
    assert (scan.start, scan.end, scan.cluster) == (0, 1080, 1)
    assert scan.ranges.shape == (1081,) and scan.intensities is not None and scan.intensities.shape == (1081,)
    assert scan.ranges[:5].tolist() == [45, 48, 49, 50, 49]
    assert scan.intensities[:5].tolist() == [1809, 1780, 1792, 1746, 1779]
    assert scan.ranges.max() <= 60000 and scan.timestamp_ms == 4821609
    assert scan.remaining == 0


def test_urg04_gd_scan_of_682_ranges() -> None:
    gd = [f for f in frames_of("example_urg_04lx") if f.command == "GD"]
    scan = scip.parse_scan(gd[0])
    assert (scan.start, scan.end) == (44, 725) and scan.ranges.shape == (682,)
    assert scan.ranges[:4].tolist() == [392, 392, 391, 385]
    assert scan.ranges.min() >= 0 and scan.ranges.max() <= 5600


def test_status_codes_have_meanings() -> None:
    bm = next(f for f in frames_of("example_utm_30lx") if f.command == "BM")
    assert bm.status == "02" and bm.ok()  # laser already on: not an error
    assert scip.status_meaning("BM", "02") == "laser was already on"
    cr = next(f for f in frames_of("example_utm_30lx") if f.echo == "CR00")
    with pytest.raises(scip.StatusError) as e:
        cr.raise_for_status()
    assert e.value.code == "04"
    assert scip.status_meaning("MD", "04") == "end step is out of range"
    assert scip.status_meaning("XX", "0E") == "undefined command 2"
    assert "hardware" in scip.status_meaning("MD", "55")


def test_hand_computed_encoding() -> None:
    # 1234 = 0b010011_010010 → chars 0x30+19, 0x30+18 = "CB"; 3-char "0CB"; 4-char time "00CB"
    assert scip.encode([1234], 2) == b"CB"
    assert scip.encode([1234], 3) == b"0CB"
    assert scip.decode(b"0CB", 3).tolist() == [1234]
    assert scip.checksum(b"00") == ord("P") and scip.checksum(b"99") == ord("b")


def test_scan_command_formats() -> None:
    assert scip.scan_command("MD", 0, 1080) == b"MD0000108001000\n"
    assert scip.scan_command("GD", 44, 725) == b"GD0044072501\n"


@settings(max_examples=60)
@given(
    kind=st.sampled_from(["MD", "MS", "GD", "GS", "ME"]),
    start=st.integers(0, 200),
    n=st.integers(1, 1081),
    data=st.data(),
)
def test_encode_decode_random_scans(kind: str, start: int, n: int, data: st.DataObject) -> None:
    width = 2 if kind in ("MS", "GS") else 3
    top = (1 << (6 * width)) - 1
    ranges = np.array(data.draw(st.lists(st.integers(0, top), min_size=n, max_size=n)))
    echo = scip.scan_command(kind, start, start + n - 1).rstrip(b"\n")
    payload = (
        scip.encode(np.column_stack((ranges, ranges[::-1])).ravel(), 3) if kind == "ME" else scip.encode(ranges, width)
    )
    ts = scip.encode([123456], 4)
    frame = scip.encode_response(echo, "99" if kind[0] == "M" else "00", [ts])[:-1] + scip.blocks(payload) + b"\n"
    scan = scip.parse_scan(scip.parse_response(frame))
    assert scan.ranges.tolist() == ranges.tolist() and scan.timestamp_ms == 123456
    if kind == "ME":
        assert scan.intensities is not None and scan.intensities.tolist() == ranges[::-1].tolist()


def test_value_split_across_64_char_blocks() -> None:
    ranges = np.arange(30) * 1000  # 90 chars: the 22nd value straddles the first line break
    frame = (
        scip.encode_response(b"GD0000002901", "00", [scip.encode([0], 4)])[:-1]
        + scip.blocks(scip.encode(ranges, 3))
        + b"\n"
    )
    lines = frame.split(b"\n")
    assert len(lines[3]) == 65 and len(lines[4]) == 90 - 64 + 1
    assert scip.parse_scan(scip.parse_response(frame)).ranges.tolist() == ranges.tolist()


def make_md_frame(values: np.ndarray, remaining: int = 0) -> bytes:
    echo = f"MD0000{len(values) - 1:04d}010{remaining:02d}".encode()
    return scip.encode_response(echo, "99", [scip.encode([42], 4)])[:-1] + scip.blocks(scip.encode(values, 3)) + b"\n"


def test_corrupted_checksum_is_typed_error() -> None:
    frame = bytearray(make_md_frame(np.arange(100) + 500))
    frame[40] = ord("0") if frame[40] != ord("0") else ord("1")
    with pytest.raises(scip.ChecksumError):
        scip.parse_response(bytes(frame))


def test_stream_with_garbage_truncation_and_corruption_resyncs_and_counts() -> None:
    good = make_md_frame(np.arange(1081) % 4000 + 20)
    bad = bytearray(good)
    bad[100] ^= 0x01
    truncated = good[: len(good) // 2]
    stream = b"\x00\xffnoise" + good + bytes(bad) + b"junk\n\n" + truncated + good + good[:10]
    reader = scip.FrameReader()
    got: list[scip.Response | scip.ScipError] = []
    for i in range(0, len(stream), 37):  # arrives in pieces
        reader.feed(stream[i : i + 37])
        got.extend(reader.frames())
    responses = [g for g in got if isinstance(g, scip.Response)]
    errors = [g for g in got if isinstance(g, scip.ScipError)]
    assert len(responses) == 2  # the first and last good frames
    assert all(scip.parse_scan(r).ranges.shape == (1081,) for r in responses)
    assert any(isinstance(e, scip.ChecksumError) for e in errors)
    assert reader.resyncs >= 2 and reader.garbage_bytes >= len(b"\x00\xffnoise")
    assert reader.pending() == 10


def read_all(
    stream: bytes, chunks: list[int] | None = None
) -> tuple[scip.FrameReader, list[scip.Response | scip.ScipError]]:
    """Feed `stream` in pieces of the given sizes (cycled; all at once without), collecting every item."""
    reader = scip.FrameReader()
    got: list[scip.Response | scip.ScipError] = []
    i, k = 0, 0
    while i < len(stream):
        n = chunks[k % len(chunks)] if chunks else len(stream)
        reader.feed(stream[i : i + n])
        got.extend(reader.frames())
        i, k = i + n, k + 1
    return reader, got


def same(a: scip.Response | scip.ScipError, b: scip.Response) -> bool:
    return isinstance(a, scip.Response) and (a.echo, a.status, a.lines) == (b.echo, b.status, b.lines)


GOOD = make_md_frame(np.arange(50) + 100)
GOOD_QT = scip.encode_response(b"QT", "00")
PP_LINES = ["MODL:UTM-30LX", "DMIN:23", "DMAX:60000", "ARES:1440", "AMIN:0", "AMAX:1080", "AFRT:540", "SCAN:2400"]


def pp_frame(lines: list[str] = PP_LINES, **change: str) -> bytes:
    out = [f"{k}:{change.pop(k)};" if k in change else f"{line};" for line in lines for k in [line.split(":")[0]]]
    out += [f"{k}:{v};" for k, v in change.items()]
    return scip.encode_response(b"PP", "00", [x.encode() for x in out], info=True)


@settings(max_examples=300, deadline=None)
@given(noise=st.binary(max_size=2000), chunks=st.lists(st.integers(1, 300), min_size=1, max_size=5))
def test_the_good_answer_after_any_noise_is_recovered_exactly(noise: bytes, chunks: list[int]) -> None:
    """After arbitrary bytes, the next good answer comes out whole and last, however the bytes arrive."""
    for good in (GOOD, GOOD_QT, pp_frame()):
        _, results = read_all(noise + good, chunks)
        assert results and same(results[-1], scip.parse_response(good)), (noise, good, results[-3:])


def test_a_cut_answer_then_a_whole_one_at_every_cut() -> None:
    """An answer cut after any of its bytes (a replug, a lost USB packet), then whole answers: each whole one
    is recovered exactly."""
    for first in (GOOD, pp_frame(), GOOD_QT):
        for second in (GOOD, GOOD_QT, pp_frame()):
            for cut in range(len(first) - 1):
                _, results = read_all(first[:cut] + second)
                assert same(results[-1], scip.parse_response(second)), (first[:cut], second, results)


def test_any_split_gives_the_same_answers() -> None:
    """A stream split at every byte, or at random sizes, gives the same items as in one piece."""
    stream = b"junk" + GOOD + pp_frame() + b"x" * 200 + GOOD_QT + GOOD[:-40] + GOOD + b"\n\n" + GOOD
    whole = [(type(r), getattr(r, "echo", str(r))) for r in read_all(stream)[1]]
    for chunks in ([1], [2, 7, 64], [65, 1, 3], [4096]):
        _, got = read_all(stream, chunks)
        assert [(type(r), getattr(r, "echo", str(r))) for r in got] == whole
    assert sum(isinstance(r, scip.Response) for r in read_all(stream)[1]) == 5


def adversarial() -> st.SearchStrategy[bytes]:
    """Byte streams built to make a framer rescan: long runs without LF (capitals: they begin echoes; digits:
    they continue them), many LFs, echo + status pairs, cut answers, info lines that never end, noise."""
    piece = st.one_of(
        st.integers(1, 5_000).map(lambda n: b"A" * n),
        st.integers(1, 5_000).map(lambda n: b"AB" + b"0" * n),
        st.integers(1, 5_000).map(lambda n: b"AB0\n" * n),
        st.integers(1, 20_000).map(lambda n: b"\n" * n),
        st.integers(1, 3_000).map(lambda n: b"AA\n00P\n" * n),
        st.integers(1, 3_000).map(lambda n: b"VV\n00P\n" + b"K:v\n" * n),
        st.integers(1, 300).map(lambda n: b"MD0000004901000\n99b\n" + b"0" * 65 * n),
        st.integers(0, len(GOOD)).map(lambda k: GOOD[:k]),
        st.binary(max_size=3000),
    )
    return st.lists(piece, min_size=1, max_size=8).map(b"".join)


@contextlib.contextmanager
def counting_parse() -> Iterator[list[int]]:
    """Counts, from outside the reader, the bytes it hands to parse_response."""
    sizes: list[int] = []
    real = scip.parse_response

    def counting(frame: bytes) -> scip.Response:
        sizes.append(len(frame))
        return real(frame)

    with mock.patch.object(scip, "parse_response", counting):
        yield sizes


@settings(max_examples=60, deadline=None)
@given(stream=adversarial(), chunks=st.lists(st.sampled_from([1, 3, 64, 1000, 65536]), min_size=1, max_size=3))
def test_work_per_byte_and_memory_are_bounded(stream: bytes, chunks: list[int]) -> None:
    """Operations, not seconds: every step of the reader adds the bytes it looks at to `examined`, and the
    bytes handed to parse_response are counted from outside. Both stay within a constant times the bytes
    fed, and the reader never holds more than a line and an answer."""
    reader = scip.FrameReader()
    with counting_parse() as parsed:
        i, k = 0, 0
        while i < len(stream):
            n = chunks[k % len(chunks)]
            reader.feed(stream[i : i + n])
            list(reader.frames())
            i, k = i + n, k + 1
            assert reader.pending() <= scip.MAX_LINE + scip.MAX_ANSWER
    assert reader.examined <= 6 * len(stream) + 64
    assert sum(parsed) <= len(stream) + 64


def test_issue_inputs_cost_a_few_operations_per_byte() -> None:
    """The issue's inputs: 128 KiB of capitals then an empty line (41 s before: the echo regex backtracked),
    1 MiB without a frame end in 64-byte reads (12 s: the buffer was rescanned on every read)."""
    reader = scip.FrameReader()
    reader.feed(b"A" * (128 * 1024) + b"\n\n")
    assert reader.examined <= 2 * 128 * 1024 + 64 and reader.pending() <= scip.MAX_LINE
    reader = scip.FrameReader()
    for _ in range((1 << 20) // 64):
        reader.feed(b"x" * 64)
        assert reader.pending() <= scip.MAX_LINE
    assert reader.examined <= 3 * (1 << 20)
    reader.feed(GOOD)  # and the next answer still comes through
    assert same(list(reader.frames())[-1], scip.parse_response(GOOD))
    assert reader.garbage_bytes == 1 << 20 and reader.resyncs == 1


def test_an_over_long_line_is_garbage_and_the_echo_at_its_end_is_kept() -> None:
    reader, got = read_all(b"#" * 10_000 + GOOD + b"y" * 500 + b"\n" + GOOD_QT, [777])
    assert [r.echo for r in got if isinstance(r, scip.Response)] == ["MD0000004901000", "QT"]
    assert reader.garbage_bytes == 10_000 + 501


def test_a_broken_answer_is_at_most_one_error_and_never_swallows_the_next() -> None:
    long_pp = scip.encode_response(b"PP", "00", [b"K:" + b"v" * 60 + b";"] * 1200, info=True)  # > 64 KiB
    for bad in (GOOD.replace(b"99b", b"99c"), GOOD[:30] + b"\n" + GOOD[30:], long_pp, b"QT\n00P\nK:v;Q\n\n"):
        _, got = read_all(bad + GOOD)
        assert same(got[-1], scip.parse_response(GOOD)), (bad[:40], got)
        assert len(got) <= 2


def test_garbage_is_counted_not_reported_line_by_line() -> None:
    reader, got = read_all(b"\n" * 1000 + b"noise\n\n" + GOOD)
    assert len(got) == 1 and reader.garbage_bytes == 1000 + 7 and reader.resyncs == 1


def test_timestamp_wraps() -> None:
    unwrap = scip.TimestampUnwrapper()
    assert [unwrap(t) for t in (16_777_000, 16_777_200, 100, 400)] == [16_777_000, 16_777_200, 16_777_316, 16_777_616]


def test_data_lines_are_kept_in_order() -> None:
    frame = make_md_frame(np.arange(100) + 500)
    resp = scip.parse_response(frame)
    raw_lines = frame[:-2].split(b"\n")[2:]
    assert resp.lines == [line[:-1] for line in raw_lines]
    assert resp.payload == b"".join(resp.lines[1:])


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"SCAN": "0"}, "SCAN=0"),  # ZeroDivisionError in scan_period before
        ({"SCAN": "100000"}, "SCAN=100000"),
        ({"ARES": "0"}, "ARES=0"),
        ({"DMIN": "-5"}, "DMIN='-5'"),
        ({"AMAX": "99999999"}, "AMAX=99999999"),
        ({"AMIN": "900", "AMAX": "100"}, "AMIN=900"),
        ({"AFRT": "2000"}, "AFRT=2000"),
        ({"DMIN": "70000"}, "DMIN=70000"),
        ({"ARES": "360"}, "ARES=360"),  # 0..1080 is more than one turn of 360 steps
        ({"SCAN": "1_000"}, "SCAN='1_000'"),  # int() would take it
        ({"SCAN": " 600"}, "SCAN=' 600'"),
        ({"SCAN": "+600"}, "SCAN='+600'"),
        ({"SCAN": "1e3"}, "SCAN='1e3'"),
    ],
)
def test_hostile_pp_values_are_refused_naming_key_and_value(change: dict[str, str], named: str) -> None:
    with pytest.raises(scip.BadParameters, match=named.replace("+", r"\+")):
        scip.parse_params(scip.parse_response(pp_frame(**change)))


@pytest.mark.parametrize("dmin", ["0", "201", "5000", "262143"])
def test_a_pp_dmin_outside_1_to_its_bound_is_refused(dmin: str) -> None:
    """Reviewer, issue 9: DMIN was taken anywhere in 0..262143 mm. Every value under it is an error code, so
    DMIN=5000 blinded the robot (with blind_fraction 1: no obstacle published), and DMIN=0 made the codes 1..19
    obstacles 1 cm away. The PP answer is refused naming the key and the value and the bound."""
    with pytest.raises(scip.BadParameters, match=rf"PP: DMIN={dmin} is outside 1\.\.{scip.DMIN_MAX_MM} \[mm\]"):
        scip.parse_params(scip.parse_response(pp_frame(DMIN=dmin)))


@pytest.mark.parametrize("dmin", ["1", "20", "23", "100", "200"])
def test_the_dmin_of_every_known_model_is_taken(dmin: str) -> None:
    """URG-04LX 20, UTM-30LX 23, UXM-30LX-E 100 (the fixtures' PP answers), and the bounds themselves."""
    assert scip.parse_params(scip.parse_response(pp_frame(DMIN=dmin))).dmin == int(dmin)


def test_a_device_saying_dmin_5000_puts_lrf_capture_in_error_naming_it(vrun) -> None:
    """End to end on real SCIP bytes: a simulated URG whose PP says DMIN:5000 → LRFCapture_URG goes to ERROR with
    the key, the value and the device in last_error, and publishes no scan."""
    from rtcpy import LifeCycleState
    from rtcpy_components.hokuyo.transport import register_memory_device, unregister_memory_device

    from .test_lrf_capture_urg import HostileURG, start, stop, until, world

    async def main() -> None:
        sim = HostileURG(ranges=world)
        sim.hostile = {"DMIN": 5000}
        register_memory_device("mem:dmin5000", sim.memory_stream)
        try:
            lrf, _sink, ec = await start("mem:dmin5000")
            await until(lambda: lrf.lifecycle_state is LifeCycleState.ERROR, "ERROR")
            assert "DMIN=5000" in (lrf.last_error or "") and "mem:dmin5000" in (lrf.last_error or "")
            assert lrf.counters.scans == 0
            await stop(lrf, ec, sim)
        finally:
            unregister_memory_device("mem:dmin5000")

    vrun(main())


def test_pp_without_a_key_is_refused() -> None:
    with pytest.raises(scip.BadParameters, match="lacks SCAN"):
        scip.parse_params(scip.parse_response(pp_frame([x for x in PP_LINES if not x.startswith("SCAN")])))


PP_VALUE = st.one_of(st.integers(-10, 300_000).map(str), st.sampled_from(["", "x", "1_0", " 5", "+5", "٣", "1e3"]))


@settings(max_examples=300, deadline=None)
@given(values=st.dictionaries(st.sampled_from([x.split(":")[0] for x in PP_LINES[1:]]), PP_VALUE))
def test_any_pp_answer_gives_usable_params_or_bad_parameters(values: dict[str, str]) -> None:
    """Whatever a PP answer says: either parameters every formula can use, or BadParameters."""
    try:
        params = scip.parse_params(scip.parse_response(pp_frame(**values)))
    except scip.BadParameters:
        return
    assert 0.01 <= params.scan_period <= 1.0 and 0 < params.resolution <= 2 * np.pi
    assert params.amin <= params.afrt <= params.amax and params.dmin < params.dmax


def _blocks_line_by_line(data: bytes) -> bytes:
    out = b""
    for i in range(0, len(data), scip.BLOCK):
        chunk = data[i : i + scip.BLOCK]
        out += chunk + bytes([scip.checksum(chunk)]) + b"\n"
    return out


@given(st.binary(max_size=700).map(lambda b: bytes(0x30 + (x & 0x3F) for x in b)))
def test_vectorised_blocks_equal_the_line_by_line_definition(data: bytes) -> None:
    assert scip.blocks(data) == _blocks_line_by_line(data)


class LineByLine(scip.FrameReader):
    """The reader without its fast path for whole scans: every answer read line by line."""

    def _whole_scan(self, start: int, echo_end: int) -> int:
        return 0


def _items(reader: scip.FrameReader, stream: bytes, chunks: list[int]) -> list[tuple[object, ...]]:
    out: list[tuple[object, ...]] = []
    i, k = 0, 0
    while i < len(stream):
        n = chunks[k % len(chunks)]
        reader.feed(stream[i : i + n])
        for r in reader.frames():
            out.append((r.echo, r.status, r.first, r.payload, r.lines) if isinstance(r, scip.Response) else (type(r),))
        i, k = i + n, k + 1
    return out


def echo_tail_scan(corrupt: int | None = None) -> bytes:
    """A 22-step MD answer whose last two data lines read as an echo (a row ending in 'AB12' and a digit
    checksum) and a status line ('00P'); with `corrupt`, that byte of the answer flipped."""
    row = next(
        r for k in range(64) for r in [b"0" * 59 + bytes([0x30 + k]) + b"AB12"] if chr(scip.checksum(r)).isdigit()
    )
    frame = bytearray(scip.encode_response(b"MD0000002101000", "99", [scip.encode([42], 4)])[:-1])
    frame += scip.blocks(row + b"00") + b"\n"
    if corrupt is not None:
        frame[corrupt % len(frame)] ^= 0x01
    return bytes(frame)


def with_lf(frame: bytes, i: int) -> bytes:
    b = bytearray(frame)
    b[i % len(b)] = 0x0A
    return bytes(b)


def scan_pieces() -> st.SearchStrategy[bytes]:
    """Scan answers of every length (a last line of 0, 1, 2 or more characters), whole, cut, with a flipped
    byte, or with an echo + status looking tail; and noise between them."""
    frame = st.integers(1, 200).map(lambda n: make_md_frame(np.arange(n) * 7 % 4000 + 20))

    def flipped(f: bytes, i: int, bit: int) -> bytes:
        b = bytearray(f)
        b[i % len(b)] ^= 1 << bit
        return bytes(b)

    piece = st.one_of(
        frame,
        st.tuples(frame, st.integers(0, 10_000), st.integers(0, 6)).map(lambda a: flipped(*a)),
        st.tuples(frame, st.integers(0, 10_000)).map(lambda a: a[0][: a[1] % len(a[0])]),
        st.sampled_from([b"AB12\n00P\n", b"QT\n00P\n\n", b"\n", b"xyz", GOOD_QT]),
        st.one_of(st.none(), st.integers(0, 200)).map(echo_tail_scan),
        st.tuples(frame, st.integers(0, 10_000)).map(lambda a: with_lf(*a)),
        st.binary(max_size=80),
    )
    return st.lists(piece, min_size=1, max_size=10).map(b"".join)


@settings(max_examples=300, deadline=None)
@given(stream=scan_pieces(), chunks=st.lists(st.sampled_from([1, 5, 66, 700, 4096, 65536]), min_size=1, max_size=3))
def test_the_fast_path_reads_exactly_what_the_line_path_reads(stream: bytes, chunks: list[int]) -> None:
    """Issue 13: whole scans are checked at the positions their echo fixes and parsed once (no step per line).
    On any stream of good, cut and corrupted scans and noise, split anyhow, the items, the counters and what is
    held are those of the line-by-line reader."""
    fast, slow = scip.FrameReader(), LineByLine()
    assert _items(fast, stream, chunks) == _items(slow, stream, chunks)
    assert (fast.garbage_bytes, fast.resyncs, fast.pending()) == (slow.garbage_bytes, slow.resyncs, slow.pending())


def test_a_broken_scan_whose_tail_is_an_answer_is_left_to_the_line_path() -> None:
    """Its last two lines are an answer of their own ('AB12x', '00P'): cut short, the line path reads them as
    that answer; the fast path must not swallow them with the error."""
    stream = echo_tail_scan(corrupt=20)  # the time stamp's checksum
    got = _items(scip.FrameReader(), stream, [4096])
    assert got == _items(LineByLine(), stream, [4096]) and len(got) == 2 and got[1][0].startswith("AB12")
    assert [r[0] for r in _items(scip.FrameReader(), echo_tail_scan(), [4096])] == ["MD0000002101000"]


def test_the_fast_path_is_taken_for_whole_scans() -> None:
    reader = scip.FrameReader()
    with mock.patch.object(scip.FrameReader, "_answer_line", side_effect=AssertionError("line by line")):
        reader.feed(GOOD * 3 + make_md_frame(np.arange(1081) + 20))
        assert [len(scip.parse_scan(r).ranges) for r in reader.frames()] == [50, 50, 50, 1081]  # type: ignore[arg-type]


def test_drop_partial_forgets_the_answer_in_progress_and_keeps_the_finished_ones() -> None:
    """What LRFCapture_URG's intake calls when it starts dropping: a half-read answer is never glued to the
    bytes read after the gap; finished answers stay; what comes next is read as after garbage."""
    big = make_md_frame(np.arange(1081) + 20)
    reader = scip.FrameReader()
    reader.feed(GOOD_QT + big[:100])
    assert reader.ready() == 1 and reader.drop_partial() == 100 and reader.pending() == 0
    reader.feed(big[200:] + GOOD)  # the rest of the cut answer, then a whole one
    items = list(reader.frames())
    assert [type(i) for i in items] == [scip.Response, scip.Response] and same(items[1], scip.parse_response(GOOD))
    assert items[0].echo == "QT" and reader.garbage_bytes == len(big) - 200


def test_feed_stops_at_max_ready_and_drops_the_rest_counted() -> None:
    """S4 item 5: a caller bounding the answers it takes says so (max_ready): the reader stops framing there, the
    rest of the data and the answer in progress are dropped and their size returned; what comes next is read
    as after garbage (a whole answer is found again)."""
    tiny = b"AA\n00P\n\n"
    reader = scip.FrameReader()
    data = tiny * 100 + b"QT\n00P\n"  # 100 tiny answers and the front of one more
    left = reader.feed(data, max_ready=5)
    assert reader.ready() == 5 and left == len(data) - 5 * len(tiny)
    examined = reader.examined
    assert examined <= 4 * 5 * len(tiny)  # the 95 others were not looked at
    assert [r.echo for r in reader.frames()] == ["AA"] * 5
    assert reader.feed(b"\n" + tiny) == 0 and [r.echo for r in reader.frames()] == ["AA"]
    assert reader.feed(tiny * 3) == 0 and reader.ready() == 3  # no bound: everything, as before
