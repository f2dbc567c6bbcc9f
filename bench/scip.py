"""SCIP: decoding one 1081-step MD frame (checksums, block joining, 3-character values) by rtcpy_components.hokuyo.scip
against a straightforward per-character pure-Python decoder; and the frame reader's time per byte on the
adversarial inputs of issue 9 (the seed's reader: 16 KiB of capitals then an empty line 1.1 s, 128 KiB 41 s;
1 MiB without a frame end in 64-byte reads 12 s) against its time per byte on a stream of good MD frames."""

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


def read_time(stream: bytes, chunk: int) -> float:
    """[s] for a fresh FrameReader to take `stream` in `chunk`-byte reads."""
    reader = scip.FrameReader()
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
