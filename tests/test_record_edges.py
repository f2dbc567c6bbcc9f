"""Recordings at their edges (issue 12's breaker): a file timed on CLOCK_MONOTONIC replayed on the virtual clock,
hostile text in `rtcpy info`, the messages of `play` and the `t` of `rtcpy report`."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import unicodedata
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

pytest.importorskip("mcap", reason="the record extra (mcap) is not installed")

from mcap.reader import make_reader
from mcap.writer import Writer

from rtcpy.record import info as recording_info
from rtcpy.record.info import format_info, info, read_messages
from rtcpy.record.report import recorded_report

from . import zygote

ROOT = Path(__file__).resolve().parents[1]
AVOID = ROOT / "systems" / "avoid.yaml"
SCAN = "LRFCapture_URG0.RangeData"
MONOTONIC = 14_452.05  # [s] where `rtcpy record`'s log times start on a host up for four hours
REMOTE_CLOCK = "real (recorded through the control socket)"  # what `rtcpy record` writes as `clock`


def rtcpy(*args: str, tmp: Path, ok: bool = True) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RTCPY_CONTROL_DIR": str(tmp)}
    r = subprocess.run(zygote.command(*args), env=env, capture_output=True, text=True, timeout=120)
    if ok:
        assert r.returncode == 0, r.stderr[-3000:]
    return r


def rewrite(src: Path, dst: Path, shift_s: float, clock: str, spoil: int | None = None) -> None:
    """`src` again as `dst`: every log time `shift_s` later, metadata ``rtcpy.clock`` = `clock`, and the
    `spoil`-th message of SCAN (when given) cut to 5 bytes, so that it does not decode."""
    with open(src, "rb") as f, open(dst, "wb") as g:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        w = Writer(g)
        w.start()
        sch = {i: w.register_schema(s.name, s.encoding, s.data) for i, s in summary.schemas.items()}
        chs = {
            i: w.register_channel(c.topic, c.message_encoding, sch.get(c.schema_id, 0))
            for i, c in summary.channels.items()
        }
        for m in reader.iter_metadata():
            values = dict(m.metadata)
            if m.name == "rtcpy":
                values["clock"] = clock
            w.add_metadata(m.name, values)
        n = 0
        for _, ch, msg in reader.iter_messages(log_time_order=True):
            data = msg.data
            if ch.topic == SCAN:
                data = data[:5] if n == spoil else data
                n += 1
            w.add_message(chs[ch.id], msg.log_time + round(shift_s * 1e9), data, msg.publish_time)
        w.finish()


@pytest.fixture(scope="module")
def avoid_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s of the avoid system recorded on the virtual clock."""
    tmp = tmp_path_factory.mktemp("edges")
    path = tmp / "avoid.mcap"
    rtcpy("run", str(AVOID), "--clock", "virtual", "--duration", "3", "--headless", "--record", str(path), tmp=tmp)
    return path


def log_times(path: Path, topic: str) -> list[int]:
    return [m.log_time for _, _, m in read_messages(path, [topic])]


# -- 1. a recording timed on CLOCK_MONOTONIC, replayed on the virtual clock -----------------------------------
def test_a_monotonic_recording_replays_on_the_virtual_clock_from_its_first_message(
    avoid_run: Path, tmp_path: Path
) -> None:
    """Before: the first datum was due at virtual time 14,452 s, and `--duration 20` stopped with 0 written and
    nothing said. Now the replay starts with the first message, every datum keeps its spacing, and the end
    says how many were written."""
    shifted, out = tmp_path / "killed.mcap", tmp_path / "replayed.mcap"
    rewrite(avoid_run, shifted, MONOTONIC, REMOTE_CLOCK)
    recorded = log_times(shifted, SCAN)
    assert len(recorded) > 100 and recorded[0] > MONOTONIC * 1e9
    r = rtcpy(
        "play", str(shifted), "--into", str(AVOID), "--clock", "virtual", "--ports", SCAN,
        "--duration", "20", "--record", str(out), tmp=tmp_path,
    )  # fmt: skip
    replayed = log_times(out, SCAN)
    assert len(replayed) == len(recorded)
    assert replayed[0] < 1e9  # in the replay's first second, not after 14,452 s
    spacing = [b - a for a, b in itertools.pairwise(recorded)]
    replayed_spacing = [b - a for a, b in itertools.pairwise(replayed)]
    assert all(abs(x - y) <= 1_000 for x, y in zip(spacing, replayed_spacing, strict=True))  # [ns]
    assert f"replay starts: the first datum (log time {recorded[0] / 1e9:.3f} s, clock {REMOTE_CLOCK})" in r.stderr
    assert "aligned to the first message" in r.stderr
    assert f"replay done: {len(recorded)} of {len(recorded)} data written ({SCAN} {len(recorded)}), 0 undecodable" in (
        r.stderr
    )


def test_a_replay_stopped_before_the_end_says_what_it_replayed(avoid_run: Path, tmp_path: Path) -> None:
    shifted = tmp_path / "killed.mcap"
    rewrite(avoid_run, shifted, MONOTONIC, REMOTE_CLOCK)
    total = len(log_times(shifted, SCAN))
    r = rtcpy(
        "play", str(shifted), "--into", str(AVOID), "--clock", "virtual", "--ports", SCAN, "--duration", "1",
        tmp=tmp_path,
    )  # fmt: skip
    line = next(x for x in r.stderr.splitlines() if "replay stopped before the end of the recording" in x)
    written = int(line.split("recording: ")[1].split(" of ")[0])
    assert 30 <= written <= 45  # 1 s of a 40 Hz scan
    assert f"{written} of {total} data written" in line and f"{total - written} not replayed" in line


def test_a_virtual_recording_keeps_its_instants_and_a_late_one_is_aligned(avoid_run: Path, tmp_path: Path) -> None:
    """A virtual-clock file of `rtcpy run --record` is replayed at its recorded instants (the deterministic
    replay of test_record_play); the same file shifted 100 s later is aligned to its first message."""
    out = tmp_path / "kept.mcap"
    args = ("--into", str(AVOID), "--clock", "virtual", "--ports", SCAN, "--record")
    r = rtcpy("play", str(avoid_run), *args, str(out), tmp=tmp_path)
    assert log_times(out, SCAN) == log_times(avoid_run, SCAN) and "at its recorded instant" in r.stderr
    late, out2 = tmp_path / "late.mcap", tmp_path / "late_replayed.mcap"
    rewrite(avoid_run, late, 100.0, "virtual")
    r = rtcpy("play", str(late), *args, str(out2), tmp=tmp_path)
    assert "aligned to the first message" in r.stderr
    assert log_times(out2, SCAN)[0] < 1e9


# -- 2. hostile text in `rtcpy info` ---------------------------------------------------------------------------
CLEAR, TITLE = "\x1b[2J\x1b[H", "\x1b]0;owned\x07"
LONG = "T" * 100_000


def hostile(path: Path) -> None:
    """A recording whose topics, schema name and metadata act on a terminal or pad every row."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema(f"RTC::TimedLong{TITLE}", "omgidl", b"")
        for topic in (f"{CLEAR}A0.out", LONG, "B0.out\u202e\r\nforged line"):
            w.add_message(w.register_channel(topic, "cdr", sid), 1_000, b"\x00\x01\x00\x00", 1_000)
        w.add_metadata(f"rtcpy{TITLE}", {f"key{CLEAR}": f"value{TITLE}\n{CLEAR}", "long": "v" * 5_000})
        w.finish()


def test_info_escapes_control_characters_and_bounds_each_field(tmp_path: Path) -> None:
    """Before: ESC and BEL went to the terminal raw, and the 100,000-character topic padded every row (about
    300 kB for three channels)."""
    path = tmp_path / "hostile.mcap"
    hostile(path)
    out = rtcpy("info", str(path), tmp=tmp_path).stdout
    bad = {ch for ch in out if ch != "\n" and unicodedata.category(ch) in ("Cc", "Cf", "Zl", "Zp")}
    assert not bad, bad
    assert len(out) < 4_000 and max(map(len, out.splitlines())) < 300  # 80 characters a field
    assert "\\x1b[2J\\x1b[HA0.out" in out and "\\x1b]0;owned\\x07" in out  # shown, escaped, not acted on
    assert "B0.out\\u202e\\x0d\\x0aforged line" in out  # no line forged
    assert "… (100000 characters)" in out and "… (5000 characters)" in out
    assert out.rstrip().endswith("`rtcpy info --json` gives it whole)")
    whole = json.loads(rtcpy("info", str(path), "--json", tmp=tmp_path).stdout)
    assert LONG in [c["topic"] for c in whole["channels"]]


def test_error_messages_listing_a_files_channels_escape_and_bound_them(tmp_path: Path) -> None:
    """`print --from` and `play` name the channels of the file when the asked one is not there: escaped, each
    cut at 80 characters (before: raw, the 100,000-character topic whole)."""
    path = tmp_path / "hostile.mcap"
    hostile(path)
    errors = [
        rtcpy("print", "Nobody0.out", "--from", str(path), tmp=tmp_path, ok=False),
        rtcpy("play", str(path), "--into", str(AVOID), "--ports", "Nobody0.out", tmp=tmp_path, ok=False),
    ]
    for r in errors:
        assert r.returncode != 0 and "has no channel Nobody0.out; channels: \\x1b[2J" in r.stderr
        assert "\x1b" not in r.stderr and "\x07" not in r.stderr and len(r.stderr) < 5_000


def test_info_of_an_ordinary_recording_shows_its_topics_whole(avoid_run: Path) -> None:
    """Nothing escaped; every topic and type as it is; only long metadata values (the system file's text, as
    before) are shortened, and the last line says so."""
    d = info(avoid_run)
    text = format_info(d)
    assert "\\x" not in text and "system_file: " in text
    rows = {line.split()[0]: line.split()[1] for line in text.splitlines() if " count " in line}
    assert rows == {c["topic"]: c["type"] for c in d["channels"]}
    assert "text: # The obstacle-avoidance system" in text and text.endswith("gives it whole)")


@given(st.text(max_size=300), st.integers(min_value=32, max_value=200))
def test_shown_is_bounded_printable_and_faithful(text: str, limit: int) -> None:
    out = recording_info.shown(text, limit)
    assert len(out) <= limit
    assert not any(unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp") for ch in out)
    plain = all(unicodedata.category(ch)[0] not in "CZ" or ch == " " for ch in text) and "\\" not in text
    if plain and len(text) <= limit:
        assert out == text
    if out.endswith(f"… ({len(text)} characters)") and len(text) > limit:
        assert len(out) >= limit - 12  # cut to fit, not far short of it


# -- 3. messages -----------------------------------------------------------------------------------------------
def test_play_rate_is_a_speed_factor(avoid_run: Path, tmp_path: Path) -> None:
    r = rtcpy("play", str(avoid_run), "--into", str(AVOID), "--rate", "0", tmp=tmp_path, ok=False)
    assert r.returncode == 2 and "a speed factor" in r.stderr and "Hz" not in r.stderr


def test_replay_done_counts_the_undecodable(avoid_run: Path, tmp_path: Path) -> None:
    spoiled = tmp_path / "spoiled.mcap"
    rewrite(avoid_run, spoiled, 0.0, "virtual", spoil=3)
    total = len(log_times(spoiled, SCAN))
    r = rtcpy("play", str(spoiled), "--into", str(AVOID), "--clock", "virtual", "--ports", SCAN, tmp=tmp_path)
    assert f"replay done: {total - 1} of {total} data written ({SCAN} {total - 1}), 1 undecodable, 0 not" in r.stderr


def changes_file(path: Path, changes: list[Any]) -> None:
    """A recording of `/rtcpy/changes` only, one change a second from log time 5 s."""
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel("/rtcpy/changes", "json", w.register_schema("rtcpy.Change", "jsonschema", b"{}"))
        for i, c in enumerate(changes):
            t = (5 + i) * 1_000_000_000
            w.add_message(cid, t, json.dumps(c).encode(), t)
        w.finish()


def test_report_times_changes_by_the_recording_not_by_the_message(tmp_path: Path) -> None:
    """Before: a ``"t"`` inside the message replaced the computed one (the report said t = 999)."""
    path = tmp_path / "changes.mcap"
    forged = {"t": 999, "kind": "state", "instance": "A0", "value": "ERROR", "was": "ACTIVE"}
    odd = {"kind": "state", "instance": ["not", "a", "name"], "value": "ACTIVE"}
    changes_file(path, [{"kind": "state", "instance": "A0", "value": "ACTIVE", "was": "INACTIVE"}, forged, odd])
    report = recorded_report(path)
    assert [c["t"] for c in report["changes"]] == [0.0, 1.0, 2.0]
    assert report["changes"][1] == {**forged, "t": 1.0}
    assert report["components"] == {"A0": "ERROR"}


def test_report_of_hand_made_metadata_is_a_report(tmp_path: Path) -> None:
    """Configuration metadata and closing statistics that are not JSON cost their entry (before: a traceback)."""
    path = tmp_path / "changes.mcap"
    changes_file(path, [{"kind": "active_set", "instance": "A0", "value": "mode1"}])
    spoiled = tmp_path / "spoiled.mcap"
    with open(path, "rb") as f, open(spoiled, "wb") as g:
        reader = make_reader(f)
        w = Writer(g)
        w.start()
        cid = w.register_channel("/rtcpy/changes", "json", w.register_schema("rtcpy.Change", "jsonschema", b"{}"))
        for _, _, m in reader.iter_messages():
            w.add_message(cid, m.log_time, m.data, m.publish_time)
        w.add_metadata("configuration", {"A0": "not json", "B0": "[1, 2]"})
        w.add_metadata("rtcpy.recording", {"stats": "{cut"})
        w.finish()
    report = recorded_report(spoiled)
    assert report["active_sets"] == {"A0": "mode1", "B0": None}
    assert "not JSON" in report["recording"]["error"]
