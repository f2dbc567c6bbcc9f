"""SCIP: decoding one 1081-step MD frame (checksums, block joining, 3-character values) by rtcpy_components.hokuyo.scip
against a straightforward per-character pure-Python decoder; issue 13's before/after, side by side in one run:
the frame reader on whole MD frames with its fast path (a whole scan checked where its echo says its lines are,
parsed once) against the same reader line by line (what it did before), and `blocks` vectorised against the
line-by-line loop it was; and the frame reader's time per byte on the adversarial inputs of issue 9 (the seed's
reader: 16 KiB of capitals then an empty line 1.1 s, 128 KiB 41 s; 1 MiB without a frame end in 64-byte reads
12 s) against its time per byte on a stream of good MD frames."""

from __future__ import annotations

import time

import numpy as np

from rtcpy_components.hokuyo import scip

from ._util import best_of, row


def frame() -> bytes:
    values = (np.arange(1081) * 37) % 30000 + 20
    echo = b"MD0000108001000"
    return (
        scip.encode_response(echo, "99", [scip.encode([123456], 4)])[:-1] + scip.blocks(scip.encode(values, 3)) + b"\n"
    )


def naive_decode(data: bytes) -> list[int]:
    """Per character, per line, as a first implementation would."""
    lines = data.split(b"\n")
    payload = ""
    for line in lines[3:]:
        if not line:
            continue
        body, check = line[:-1], line[-1]
        total = 0
        for ch in body:
            total += ch
        if (total & 0x3F) + 0x30 != check:
            raise ValueError("checksum")
        payload += body.decode()
    out = []
    for i in range(0, len(payload), 3):
        v = 0
        for ch in payload[i : i + 3]:
            v = (v << 6) | (ord(ch) - 0x30)
        out.append(v)
    return out


class LineByLine(scip.FrameReader):
    """The frame reader before issue 13: every answer read line by line (no fast path for whole scans)."""

    def _whole_scan(self, start: int, echo_end: int) -> int:
        return 0


def blocks_line_by_line(data: bytes) -> bytes:
    """`scip.blocks` before issue 13: a Python step and a checksum call per 64-character line."""
    out = bytearray()
    for i in range(0, len(data), scip.BLOCK):
        chunk = data[i : i + scip.BLOCK]
        out += chunk
        out.append(scip.checksum(chunk))
        out += b"\n"
    return bytes(out)


def read_time(stream: bytes, chunk: int, reader_type: type[scip.FrameReader] = scip.FrameReader) -> float:
    """[s] for a fresh reader to take `stream` in `chunk`-byte reads."""
    reader = reader_type()
    t = time.perf_counter()
    for i in range(0, len(stream), chunk):
        reader.feed(stream[i : i + chunk])
        for _ in reader.frames():
            pass
    return time.perf_counter() - t


def run() -> None:
    f = frame()
    ours_values = scip.parse_scan(scip.parse_response(f)).ranges.tolist()
    assert ours_values == naive_decode(f)
    print("scip: decode one 1081-step MD frame (with checksum checks)")
    ours = best_of(lambda: scip.parse_scan(scip.parse_response(f)), repeat=15, number=300)
    ref = best_of(lambda: naive_decode(f), repeat=15, number=50)
    row("parse_response + parse_scan vs per-character", ours, ref)

    print("scip: issue 13, after vs before (the same reader line by line; blocks as a loop per line)")
    stream = f * 100
    ours = best_of(lambda: read_time(stream, 4096), repeat=7) / 100
    ref = best_of(lambda: read_time(stream, 4096, LineByLine), repeat=7) / 100
    row("FrameReader, MD frames in 4096-byte reads", ours, ref)  # most frames straddle two reads
    one = scip.FrameReader()

    def feed_one() -> None:
        one.feed(f)
        for _ in one.frames():
            pass

    lines = LineByLine()

    def feed_one_by_lines() -> None:
        lines.feed(f)
        for _ in lines.frames():
            pass

    row("  one whole frame a read (the simulated URG)", best_of(feed_one, 15, 300), best_of(feed_one_by_lines, 15, 300))
    data = scip.encode((np.arange(1081) * 37) % 30000 + 20, 3)
    assert scip.blocks(data) == blocks_line_by_line(data)
    row(
        "blocks, 1081 steps (the simulated URG)",
        best_of(lambda: scip.blocks(data), 15, 300),
        best_of(lambda: blocks_line_by_line(data), 15, 300),
    )

    print("scip: FrameReader time per byte, adversarial input vs a stream of good MD frames (4096-byte reads)")
    good = f * 300
    ref = min(read_time(good, 4096) for _ in range(5)) / len(good)
    cases = [
        ("128 KiB capitals + empty line, one read", b"A" * (128 << 10) + b"\n\n", 1 << 20),
        ("1 MiB without LF, 64-byte reads", b"x" * (1 << 20), 64),
        ("1 MiB of LF", b"\n" * (1 << 20), 4096),
        ("echo+status every 7 bytes (an error each)", b"AA\n00P\n" * (1 << 17), 4096),
    ]
    for name, stream, chunk in cases:
        ours = min(read_time(stream, chunk) for _ in range(3)) / len(stream)
        row(name, ours, ref, "ns/B", 1e9)
