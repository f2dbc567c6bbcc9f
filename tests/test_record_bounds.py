"""A recording whose chunk declares more than MAX_CHUNK_BYTES uncompressed is refused before anything is
decompressed (issue 12's breaker: 51 kB on disk, 1.5 GB of zeros in one zstd chunk: 3.2 GB of memory for
`info`, `print --from`, `report` and `play`, and a 2.9 s cycle)."""

from __future__ import annotations

import struct
from pathlib import Path

import pytest
from mcap.writer import CompressionType, Writer

from rtcpy.record.info import MAX_CHUNK_BYTES, RecordingError, info, read_messages
from rtcpy.record.recorder import McapSink

MAGIC_LEN = 8
CHUNK = 0x06


def recording(path: Path) -> Path:
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start()
        schema = w.register_schema("RTC::TimedLong", "omgidl", b"module RTC { struct TimedLong { long data; }; };")
        channel = w.register_channel("Source0.out", "cdr", schema)
        for i in range(10):
            w.add_message(channel, i, b"\x00\x01\x00\x00" + struct.pack("<i", i), i)
        w.finish()
    return path


def declare(path: Path, size: int) -> None:
    """Make the first chunk declare `size` bytes uncompressed (its content unchanged)."""
    data = bytearray(path.read_bytes())
    at = MAGIC_LEN
    while data[at] != CHUNK:
        (length,) = struct.unpack_from("<Q", data, at + 1)
        at += 1 + 8 + length
    struct.pack_into("<Q", data, at + 1 + 8 + 16, size)  # after start and end times
    path.write_bytes(bytes(data))


def test_a_chunk_declaring_too_much_is_refused_unread(tmp_path: Path) -> None:
    good = recording(tmp_path / "good.mcap")
    assert len(list(read_messages(good))) == 10 and info(good)["messages"] == 10
    bad = recording(tmp_path / "bomb.mcap")
    declare(bad, MAX_CHUNK_BYTES + 1)
    for read in (info, lambda p: list(read_messages(p))):
        with pytest.raises(RecordingError, match="declares .* bytes uncompressed"):
            read(bad)


@pytest.mark.parametrize("poll", [0.0, -1.0, 2.0])
def test_the_writer_threads_poll_is_bounded(tmp_path: Path, poll: float) -> None:
    """A reviewer's case: `McapSink(poll=0)` or a negative poll made the writer thread spin on an empty queue."""
    with pytest.raises(ValueError, match=r"must be in \(0, 1\]"):
        McapSink(tmp_path / "x.mcap", poll=poll)
    assert not (tmp_path / "x.mcap").exists()
