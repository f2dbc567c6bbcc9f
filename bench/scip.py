"""SCIP: decoding one 1081-step MD frame (checksums, block joining, 3-character values) by components.hokuyo.scip
against a straightforward per-character pure-Python decoder."""

from __future__ import annotations

import numpy as np

from components.hokuyo import scip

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


def run() -> None:
    f = frame()
    ours_values = scip.parse_scan(scip.parse_response(f)).ranges.tolist()
    assert ours_values == naive_decode(f)
    print("scip: decode one 1081-step MD frame (with checksum checks)")
    ours = best_of(lambda: scip.parse_scan(scip.parse_response(f)), repeat=15, number=300)
    ref = best_of(lambda: naive_decode(f), repeat=15, number=50)
    row("parse_response + parse_scan vs per-character", ours, ref)
