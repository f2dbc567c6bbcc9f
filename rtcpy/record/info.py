"""`rtcpy info run.mcap`: what a recording holds, as `ros2 bag info` shows a bag.

A finished file is read from its summary (statistics, channels, schemas: no message is decompressed); a file
whose recorder was killed has no summary, so it is scanned from the start up to the last complete record,
and the answer says it is truncated.
"""

from __future__ import annotations

import json
import sys
import unicodedata
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

import rtcpy_idl  # noqa: F401  (registers every IDL type)
from rtcpy_idl import registry

from .._jsonable import jsonable
from . import schema

__all__ = ["RecordingError", "format_info", "info", "print_recorded", "read_messages", "shown", "topic_list"]

MAX_METADATA_TEXT = 200  # characters of one metadata value shown by `format_info`
MAX_FIELD = 80  # characters of one topic, type, encoding, metadata name or key shown by `format_info`
MAX_PATH = 300  # characters of the file's name shown by `format_info`
MAGIC = b"\x89MCAP0\r\n"  # the first 8 bytes of every MCAP file (its specification, "Magic")


class RecordingError(Exception):
    """A file that is not an MCAP recording, a channel whose schema rtcpy does not know, a message that does
    not decode: one line that names the file (and the message)."""


MAX_CHUNK_BYTES = 64 * 1024 * 1024  # [bytes] a chunk may decompress to at most this (rtcpy writes ~1 MiB ones)


def _check_magic(f: Any, path: Path) -> None:
    """Refuse, before reading it, a file that does not start with MCAP's magic (a YAML file, an empty one: it
    is not "a truncated recording with 0 messages"), and one with a chunk that declares more than
    MAX_CHUNK_BYTES uncompressed: the reader would allocate and fill that much (issue 12's breaker: 51 kB on
    disk, 1.5 GB of zeros in one zstd chunk, 3.2 GB of memory and a 2.9 s cycle in `play`). The chunks'
    headers are read without decompressing anything."""
    head = f.read(len(MAGIC))
    f.seek(0)
    if head != MAGIC:
        raise RecordingError(f"{path} is not an MCAP file (it does not start with MCAP's magic bytes)")
    try:
        for record in StreamReader(f, skip_magic=False, emit_chunks=True).records:
            if isinstance(record, Chunk) and record.uncompressed_size > MAX_CHUNK_BYTES:
                raise RecordingError(
                    f"{path}: a chunk declares {record.uncompressed_size} bytes uncompressed "
                    f"(at most {MAX_CHUNK_BYTES}): refused unread"
                )
    except RecordingError:
        raise
    except Exception:  # the end of what a killed recorder wrote: what follows is never read anyway
        pass
    finally:
        f.seek(0)


def info(path: Path) -> dict[str, Any]:
    """{file, size_bytes, truncated, start_ns, end_ns, duration_s, messages, channels: [{topic, type, encoding,
    count, rate_hz}], metadata: {name: {key: value}}}."""
    path = Path(path)
    with open(path, "rb") as f:
        _check_magic(f, path)
        summary = None
        try:
            summary = make_reader(f).get_summary()
        except (McapError, EOFError, ValueError, OSError):  # OSError: shorter than a footer (seek before 0)
            summary = None
        if summary is not None and summary.statistics is not None:
            f.seek(0)
            metadata = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
            st = summary.statistics
            counts = dict(st.channel_message_counts)
            channels, schemas = summary.channels, summary.schemas
            start, end, total, truncated = st.message_start_time, st.message_end_time, st.message_count, False
        else:
            f.seek(0)
            channels, schemas, counts, metadata, start, end, total = _scan(f)
            truncated = True
    duration = (end - start) / 1e9 if total else 0.0
    rows = []
    for cid, ch in sorted(channels.items()):
        n = counts.get(cid, 0)
        sch = schemas.get(ch.schema_id)
        rows.append(
            {
                "topic": ch.topic,
                "type": sch.name if sch is not None else "",
                "schema_encoding": sch.encoding if sch is not None else "",
                "encoding": ch.message_encoding,
                "count": n,
                "rate_hz": n / duration if duration > 0 else 0.0,
            }
        )
    return {
        "file": str(path),
        "size_bytes": path.stat().st_size,
        "truncated": truncated,
        "start_ns": start,
        "end_ns": end,
        "duration_s": duration,
        "messages": total,
        "channels": rows,
        "metadata": metadata,
    }


def _scan(
    f: Any,
) -> tuple[dict[int, Channel], dict[int, Schema], dict[int, int], dict[str, dict[str, str]], int, int, int]:
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    counts: dict[int, int] = {}
    metadata: dict[str, dict[str, str]] = {}
    start = end = total = 0
    for record in _complete_records(f):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Metadata):
            metadata[record.name] = dict(record.metadata)
        elif isinstance(record, Message):
            counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
            start = record.log_time if not total else min(start, record.log_time)
            end = max(end, record.log_time)
            total += 1
    return channels, schemas, counts, metadata, start, end, total


def _complete_records(f: Any) -> Any:
    """The file's records from the start, in file order, up to the last complete one: a parse error is the end
    of what a killed recorder wrote (a record cut short), after which nothing is read."""
    try:
        yield from StreamReader(f, skip_magic=False, emit_chunks=False).records
    except Exception:
        return


def read_messages(path: Path, topics: list[str] | None = None) -> Any:
    """(schema, channel, message) of every message in log-time order of the file, up to its last complete
    chunk when it is truncated (a killed recorder)."""
    with open(path, "rb") as f:
        _check_magic(f, Path(path))
        try:
            summary = make_reader(f).get_summary()
        except (McapError, EOFError, ValueError, OSError):  # OSError: shorter than a footer (seek before 0)
            summary = None
        f.seek(0)
        if summary is not None:
            yield from make_reader(f).iter_messages(topics=topics, log_time_order=True)
            return
        yield from _stream_messages(f, topics)


def _stream_messages(f: Any, topics: list[str] | None) -> Any:
    """Messages in file order from the start, up to the last complete record (a file without summary)."""
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    for record in _complete_records(f):
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            ch = channels.get(record.channel_id)
            if ch is not None and (topics is None or ch.topic in topics):
                yield schemas.get(ch.schema_id), ch, record


def print_recorded(path: Path, port: str, count: int | None, as_json: bool, short: Any) -> int:
    """`rtcpy print INST.PORT --from FILE.mcap`: the recorded data of a port as `rtcpy print` shows live ones
    (`short` renders one line; --json: one JSON object per line). 0, or 1 with a message when the port was not
    recorded."""
    try:
        d = info(path)
    except OSError as e:
        print(f"rtcpy print: {path}: {e.strerror}", file=sys.stderr)
        return 1
    except RecordingError as e:
        print(f"rtcpy print: {e}", file=sys.stderr)
        return 1
    channel = next((c for c in d["channels"] if c["topic"] == port), None)
    if channel is None:
        topics = topic_list([c["topic"] for c in d["channels"]])
        print(f"rtcpy print: {path} has no channel {port}; channels: {topics}", file=sys.stderr)
        return 1
    try:
        decode = decoder(channel)
        for n, (_, _, msg) in enumerate(read_messages(path, [port])):
            if count is not None and n >= count:
                break
            value = _decoded(decode, msg, port, path)
            print(json.dumps(value) if as_json else short(value), flush=True)
    except RecordingError as e:
        print(f"rtcpy print: {e}", file=sys.stderr)
        return 1
    return 0


def decoder(channel: dict[str, Any]) -> Any:
    """bytes → JSON data for a channel of `info` (``cdr`` with a registered rtcpy type, or ``json``)."""
    if channel["encoding"] == "json":
        return json.loads
    if channel["encoding"] != "cdr":
        raise RecordingError(f"{channel['topic']}: message encoding {channel['encoding']!r} (rtcpy reads cdr, json)")
    try:
        cls = registry.by_name(channel["type"]).cls
    except KeyError:
        raise RecordingError(f"{channel['topic']}: schema {channel['type']!r} is not an rtcpy type") from None
    return lambda data: jsonable(schema.decode(cls, data))


def _decoded(decode: Any, msg: Any, topic: str, path: Path) -> Any:
    try:
        return decode(bytes(msg.data))
    except Exception as e:  # CdrError, a JSON error, a value out of its type's range: the message is bad
        raise RecordingError(
            f"{path}: the message of {topic} at log time {msg.log_time} ns does not decode: {type(e).__name__}: {e}"
        ) from None


_TRUNCATED = "  (truncated: no summary; read to the last complete chunk)"
_UNPRINTABLE = {"Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp"}  # controls, format (bidi overrides), separators...


def _escaped(ch: str) -> str:
    """One character as the terminal may show it: itself, or a Python-style escape (``\\x1b``, ``\\u202e``)
    for what would act on the terminal instead of being shown (ESC starts CSI/OSC sequences) or mislead."""
    if ch == "\\":
        return "\\\\"
    if unicodedata.category(ch) not in _UNPRINTABLE:
        return ch
    n = ord(ch)
    return f"\\x{n:02x}" if n < 0x100 else f"\\u{n:04x}" if n < 0x10000 else f"\\U{n:08x}"


def shown(text: str, limit: int, newline: str | None = None) -> str:
    """`text` made safe for a terminal and at most `limit` characters (`_shown`)."""
    return _shown(text, limit, newline)[0]


def _shown(text: str, limit: int, newline: str | None = None) -> tuple[str, bool]:
    """(`text` made safe for a terminal and at most `limit` characters (limit > 30), whether it was cut):
    every control character escaped (`_escaped`; a backslash doubled, so an escape is never ambiguous;
    `newline` shown for a line feed when given), and a longer text cut to fit with ``… (N characters)``, N its
    length in the file."""
    pieces = [newline if (ch == "\n" and newline is not None) else _escaped(ch) for ch in text]
    if sum(map(len, pieces)) <= limit:
        return "".join(pieces), False
    suffix = f"… ({len(text)} characters)"
    kept: list[str] = []
    room = limit - len(suffix)
    for piece in pieces:
        if len(piece) > room:
            break
        kept.append(piece)
        room -= len(piece)
    return "".join(kept) + suffix, True


MAX_LISTED = 20  # topics named by an error message that lists a file's channels


def topic_list(topics: list[str]) -> str:
    """The channels of a file, for an error message: each `shown` (escaped, `MAX_FIELD` characters at most),
    the first `MAX_LISTED`, then how many more."""
    listed = ", ".join(shown(t, MAX_FIELD) for t in topics[:MAX_LISTED])
    return listed + (f" and {len(topics) - MAX_LISTED} more" if len(topics) > MAX_LISTED else "")


DROP_KINDS = ("dropped_queue", "dropped_budget", "dropped_encode", "dropped_write", "dropped_upstream")


def _recording_lines(d: dict[str, Any], field: Callable[[str], str]) -> list[str]:
    """What the recorder counted (its closing record ``rtcpy.recording``): the data dropped, by why, summed
    over the channels, the runtime changes dropped (``changes``), and its failure if it had one; nothing when
    the file has no closing record."""
    try:
        stats = json.loads(d["metadata"].get("rtcpy.recording", {}).get("stats", ""))
    except ValueError:
        return []
    if not isinstance(stats, dict):
        return []
    channels = [c for c in (stats.get("channels") or {}).values() if isinstance(c, dict)]
    kinds = {k: sum(int(c.get(k) or 0) for c in channels if isinstance(c.get(k) or 0, int)) for k in DROP_KINDS}
    changes = stats.get("changes_dropped") or 0  # runtime changes of /rtcpy/changes not written
    kinds["changes"] = changes if isinstance(changes, int) and not isinstance(changes, bool) and changes > 0 else 0
    detail = ", ".join(f"{k.removeprefix('dropped_')} {n}" for k, n in kinds.items() if n)
    out = [f"Dropped:           {sum(kinds.values())}" + (f" ({detail})" if detail else "")]
    if stats.get("failed"):
        out.append(f"Recording failed:  {field(str(stats['failed']))}")
    return out


def format_info(d: dict[str, Any]) -> str:
    """The text `rtcpy info` prints. Everything read from the file (and its name) goes through `_shown`: a
    hostile topic cannot clear the screen or set the title, and no field is wider than `MAX_FIELD`
    (`MAX_METADATA_TEXT` for a metadata value, `MAX_PATH` for the file's name); a last line says when a text
    was cut (`rtcpy info --json` gives every text whole, JSON-escaped)."""
    cut = False

    def field(text: str, limit: int = MAX_FIELD, newline: str | None = None) -> str:
        nonlocal cut
        out, shortened = _shown(text, limit, newline)
        cut = cut or shortened
        return out

    size = d["size_bytes"]
    out = [
        f"Files:             {field(d['file'], MAX_PATH)}" + (_TRUNCATED if d["truncated"] else ""),
        f"Bag size:          {size / 1e6:.3f} MB",
        "Storage id:        mcap",
        f"Duration:          {d['duration_s']:.3f} s",
        f"Start:             {d['start_ns'] / 1e9:.3f} s",
        f"End:               {d['end_ns'] / 1e9:.3f} s",
        f"Messages:          {d['messages']}",
        *_recording_lines(d, field),
        "Topic information:",
    ]
    rows = [(field(c["topic"]), field(c["type"]), field(c["encoding"]), c) for c in d["channels"]]
    width = max((len(topic) for topic, *_ in rows), default=10)
    for topic, type_name, encoding, c in rows:
        out.append(f"  {topic:<{width}}  {type_name:<24} {encoding:<5} count {c['count']:>7}  {c['rate_hz']:8.2f} Hz")
    out.append("Metadata:")
    for name, values in d["metadata"].items():
        out.append(f"  {field(name)}:")
        for k, v in values.items():
            out.append(f"    {field(k)}: {field(v, MAX_METADATA_TEXT, newline='⏎')}")
    if cut:
        out.append("(a text ending in '… (N characters)' is shortened; `rtcpy info --json` gives it whole)")
    return "\n".join(out)


def info_json(d: dict[str, Any]) -> str:
    return json.dumps(d, indent=2)
