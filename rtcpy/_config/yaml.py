"""Reading the files rtcpy is given, bounded: `read_source` for every file, `load_yaml` for YAML with lines.

Every file (system, world and configuration YAML, OpenRTM `.conf` and `rtc.conf`) is read by `read_source`:
its size is checked with `fstat` *before* reading, at most `limit + 1` bytes are ever read (so a file that grows,
a pipe or `/dev/zero` is refused too), and bytes that are not UTF-8 are refused with their line.

`load_yaml` returns plain Python data and a map from each value's path (`("components", "Foo", "type")`) to
its 1-based line, so every validation error can say `file:line`. It builds the data from PyYAML's event stream
(libyaml's parser when present) in one pass, so its work is linear in the file: a value is produced once for
each node of the file, plus once for each node an alias copies, and the copies are bounded (a "billion laughs"
alias bomb is refused at the alias that crosses the bound, before anything is expanded). As uvicorn's h11
bounds every line and body, every dimension is bounded:

| bound | value | why |
|---|---|---|
| `MAX_YAML_BYTES` | 4 MiB | our largest file is 3.4 KB; a world of 10,000 circles 0.4 MB |
| `MAX_YAML_NODES` | 250,000 values | the whole document, aliases expanded (at the bound: 1.3 s, +60 MB) |
| `MAX_ALIAS_NODES` | 100,000 values | what aliases may add to the file's own values |
| `MAX_ALIAS_NESTING` | 5 | aliases to anchors that hold aliases, nested (a 9-level bomb needs 8) |
| `MAX_YAML_DEPTH` | 32 levels | collections in collections, aliases expanded (our files: 4) |
| `MAX_MAPPING_KEYS` | 10,000 | keys in one mapping |
| `MAX_NUMBER_CHARS` | 100 | one number (YAML 1.1's sexagesimal `1:00:00…` is quadratic to convert) |

`MAX_CONF_BYTES` (1 MiB) is the size bound of OpenRTM's `.conf` and `rtc.conf` (see `_config/properties.py`).
"""

from __future__ import annotations

import os
import stat
import typing
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)

__all__ = [
    "MAX_CONF_BYTES",
    "MAX_YAML_BYTES",
    "SourceError",
    "YamlDoc",
    "load_yaml",
    "read_source",
]

Path_ = tuple[str | int, ...]


class SourceError(Exception):
    """An error in a file, with where it is: `file:line: message`."""

    def __init__(self, file: str | Path, line: int | None, message: str) -> None:
        where = f"{file}:{line}: " if line else f"{file}: "
        message = message.removeprefix(where)  # a message that already says where (from a lower layer)
        self.file, self.line, self.message = str(file), line, message
        super().__init__(where + message)


@dataclass
class YamlDoc:
    file: Path
    data: Any
    lines: dict[Path_, int]
    nodes: int = 0  # values produced, keys and alias copies included
    text: str | None = None  # the text as read (a system serves it to its recorders: `ping`)

    def line(self, path: Path_) -> int | None:
        """The line of `path`, or of its nearest ancestor that has one."""
        p = tuple(path)
        while p:
            if p in self.lines:
                return self.lines[p]
            p = p[:-1]
        return self.lines.get((), 1)

    def error(self, path: Path_, message: str) -> SourceError:
        return SourceError(self.file, self.line(path), message)

    def validate(self, model: type[M]) -> M:
        """`model.model_validate(data)`, with the first problem as a SourceError at its line."""
        try:
            return model.model_validate(self.data)
        except ValidationError as e:
            raise self._source_error(model, e) from None

    def _source_error(self, model: type[BaseModel], e: ValidationError) -> SourceError:
        errors = e.errors()
        err = next((x for x in errors if x["type"] == "extra_forbidden"), errors[0])  # a typo explains the rest
        loc = tuple(err["loc"])
        where = ".".join(str(p) for p in loc) or "(top)"
        if err["type"] == "extra_forbidden":
            parent = ".".join(map(str, loc[:-1])) or "the top level"
            msg = f"unknown key {loc[-1]!r} in {parent}; expected one of: {', '.join(expected_keys(model, loc))}"
        elif err["type"] == "missing":
            msg = f"missing key {where}"
        else:
            msg = f"{where}: {err['msg']} (found {err.get('input')!r})"
        more = len(e.errors()) - 1
        if more:
            msg += f" (and {more} more problem{'s' if more > 1 else ''})"
        return self.error(loc, msg)


def expected_keys(root: type[BaseModel], loc: tuple[Any, ...]) -> list[str]:
    """The keys allowed where the unknown key `loc[-1]` was found."""
    model: Any = root
    skip = False  # the next part is a dict key or list index of a container field
    for part in loc[:-1]:
        if skip or isinstance(part, int):
            skip = False
            continue
        f = model.model_fields.get(part)
        if f is None:
            return []
        ann = f.annotation
        inner = [a for a in typing.get_args(ann) if isinstance(a, type) and issubclass(a, BaseModel)]
        if inner:
            model, skip = inner[0], typing.get_origin(ann) in (dict, list)
        elif isinstance(ann, type) and issubclass(ann, BaseModel):
            model = ann
        else:
            return []
    return [f.alias or n for n, f in model.model_fields.items()]


KiB, MiB = 1024, 1024 * 1024
MAX_YAML_BYTES = 4 * MiB
MAX_CONF_BYTES = 1 * MiB  # OpenRTM .conf / rtc.conf (the annotated rtc.conf.sample is 49 KB)
MAX_YAML_NODES = 250_000
MAX_ALIAS_NODES = 100_000
MAX_ALIAS_NESTING = 5
MAX_YAML_DEPTH = 32
MAX_MAPPING_KEYS = 10_000
MAX_NUMBER_CHARS = 100

_READ_CHUNK = 64 * KiB


def read_source(file: str | Path, limit: int, what: str = "file") -> str:
    """The text of `file`, refused as a SourceError when larger than `limit` bytes or not UTF-8.

    A regular file's size is checked before reading; whatever it is, at most `limit + 1` bytes are read. The
    file is opened non-blocking, so a FIFO without a writer cannot hang the open."""
    data = _read_bytes(Path(file), limit, what)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data.count(b"\n", 0, e.start) + 1
        column = e.start - (data.rfind(b"\n", 0, e.start) + 1) + 1
        raise SourceError(
            file, line, f"not UTF-8: byte 0x{data[e.start]:02x} at column {column} (a {what} is read as UTF-8)"
        ) from None


def _read_bytes(file: Path, limit: int, what: str) -> bytes:
    try:
        fd = os.open(file, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise SourceError(file, None, f"cannot read: {e.strerror}") from None
    with os.fdopen(fd, "rb", buffering=0) as f:
        try:
            st = os.fstat(fd)
            if stat.S_ISREG(st.st_mode) and st.st_size > limit:
                raise SourceError(file, None, f"refused before reading: {_size(st.st_size)}{_too_large(what, limit)}")
            os.set_blocking(fd, True)
            data = _read_at_most(f, limit + 1)
        except OSError as e:
            raise SourceError(file, None, f"cannot read: {e.strerror}") from None
    if len(data) > limit:
        raise SourceError(file, None, f"refused: {limit + 1} bytes read{_too_large(what, limit)}, stopped there")
    return data


def _read_at_most(f: typing.BinaryIO, n: int) -> bytes:
    """Up to `n` bytes of `f`, in chunks (a pipe or device may return less than asked)."""
    chunks: list[bytes] = []
    left = n
    while left > 0:
        chunk = f.read(min(left, _READ_CHUNK))
        if not chunk:
            break
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _too_large(what: str, limit: int) -> str:
    return f" is more than the {_size(limit)} allowed for a {what}"


def _size(n: int) -> str:
    if n >= MiB:
        return f"{n / MiB:.1f} MiB ({n} bytes)"
    if n >= KiB:
        return f"{n / KiB:.1f} KiB ({n} bytes)"
    return f"{n} bytes"


def load_yaml(file: str | Path, *, limit: int = MAX_YAML_BYTES, what: str = "YAML file") -> YamlDoc:
    """Read `file` (at most `limit` bytes) and build its single document with the line of every value."""
    file = Path(file)
    text = read_source(file, limit, what)
    builder = _Builder(file)
    try:
        builder.build(yaml.parse(text, Loader=_Loader))
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        context = ""
        if e.context and e.context_mark is not None:
            context = f" ({e.context} at line {e.context_mark.line + 1})"
        raise SourceError(file, mark.line + 1 if mark else None, f"not valid YAML: {e.problem}{context}") from None
    except yaml.reader.ReaderError as e:
        # libyaml counts positions in UTF-8 bytes, PyYAML's own reader in characters
        before = (
            text.encode()[: e.position].count(b"\n")
            if _Loader is not yaml.SafeLoader
            else text.count("\n", 0, e.position)
        )
        raise SourceError(file, before + 1, f"not valid YAML: {e.reason} (character #x{e.character:04x})") from None
    except yaml.YAMLError as e:
        raise SourceError(file, None, f"not valid YAML: {e}") from None
    return YamlDoc(file, builder.root, builder.lines, nodes=builder.nodes, text=text)


_Loader: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # libyaml's parser is ~25x faster
_TAG = "tag:yaml.org,2002:"
_SCALAR_TAGS = {_TAG + t for t in ("null", "bool", "int", "float", "str", "timestamp", "binary")}
_NUMBER_TAGS = {_TAG + "int", _TAG + "float"}
_COLLECTION_TAGS = {None, "!", _TAG + "map", _TAG + "seq"}
_MERGE = _TAG + "merge"
_NO_KEY: Any = object()


@dataclass
class _Anchor:
    """An anchored value, kept to be copied by its aliases. Its lines are a range of the builder's record, not
    a copy: 60 anchors nested around one list would otherwise hold 60 copies of its lines."""

    value: Any
    path: Path_  # where it was written
    lines: range  # indexes into _Builder._record of the values inside it
    size: int  # values in it, aliases expanded
    height: int  # levels of collections in it (a scalar is 0)
    nesting: int  # aliases nested in it


@dataclass
class _Frame:
    """An open mapping or sequence."""

    value: dict[Any, Any] | list[Any]
    path: Path_
    line: int
    anchor: str | None
    nodes_before: int
    lines_from: int
    height: int = 1
    nesting: int = 0
    key: Any = _NO_KEY
    key_line: int = 0
    merged: dict[Any, Any] = field(default_factory=dict)


class _Builder:
    """Plain data and its line map from PyYAML events, in one pass, every bound checked as it grows.

    `nodes` counts every value produced (keys included, alias copies included); `alias_nodes` the part that
    aliases copied. An alias is refused *before* it is copied if it would cross a bound, at its own line."""

    def __init__(self, file: Path) -> None:
        self.file = file
        self.root: Any = None
        self.lines: dict[Path_, int] = {(): 1}
        self.nodes = 0
        self.alias_nodes = 0
        self._stack: list[_Frame] = []
        self._anchors: dict[str, _Anchor | None] = {}  # None: still open (an alias to it would be a cycle)
        self._record: list[tuple[Path_, int]] = []  # (path, line) of every value written inside an anchor
        self._open_anchors = 0
        self._documents = 0
        self._resolver = yaml.SafeLoader("")  # resolves and constructs scalars exactly as yaml.safe_load

    def build(self, events: Iterable[yaml.Event]) -> None:
        for ev in events:
            if isinstance(ev, yaml.ScalarEvent):
                self._scalar(ev)
            elif isinstance(ev, yaml.MappingStartEvent | yaml.SequenceStartEvent):
                self._start(ev)
            elif isinstance(ev, yaml.CollectionEndEvent):
                self._end()
            elif isinstance(ev, yaml.AliasEvent):
                self._alias(ev)
            elif isinstance(ev, yaml.DocumentStartEvent):
                self._documents += 1
                if self._documents > 1:
                    raise self._error(ev, "expected a single document, found a second one")

    # -- events ------------------------------------------------------------------------------------------
    def _scalar(self, ev: yaml.ScalarEvent) -> None:
        tag = ev.tag
        if tag is None or tag == "!":
            tag = self._resolver.resolve(yaml.ScalarNode, ev.value, ev.implicit)
        self._count(ev, 1)
        if self._stack and self._stack[-1].key is _NO_KEY and tag == _MERGE and isinstance(self._stack[-1].value, dict):
            value: Any = _MERGE_KEY
        else:
            value = self._construct(ev, tag)
        line = ev.start_mark.line + 1
        self._place(ev, value, line, height=0, nesting=0)
        if ev.anchor:
            self._define(ev, _Anchor(value, (), range(0), 1, 0, 0))

    def _start(self, ev: yaml.MappingStartEvent | yaml.SequenceStartEvent) -> None:
        if ev.tag not in _COLLECTION_TAGS:
            raise self._error(ev, f"tag {ev.tag} is not supported here (plain mappings and sequences only)")
        path = self._slot(ev)
        if len(self._stack) + 1 > MAX_YAML_DEPTH:
            raise self._error(ev, f"nested deeper than {MAX_YAML_DEPTH} levels")
        self._count(ev, 1)
        if ev.anchor:
            self._define(ev, None)
            self._open_anchors += 1
        value: dict[Any, Any] | list[Any] = {} if isinstance(ev, yaml.MappingStartEvent) else []
        frame = _Frame(value, path, ev.start_mark.line + 1, ev.anchor, self.nodes - 1, len(self._record))
        self._stack.append(frame)

    def _end(self) -> None:
        frame = self._stack.pop()
        value = frame.value
        if frame.merged:  # explicit keys win over merged ones, which come first (as PyYAML)
            assert isinstance(value, dict)
            value = {**{k: v for k, v in frame.merged.items() if k not in value}, **value}
        if frame.anchor:
            size = self.nodes - frame.nodes_before
            inside = range(frame.lines_from, len(self._record))
            self._open_anchors -= 1
            self._anchors[frame.anchor] = _Anchor(value, frame.path, inside, size, frame.height, frame.nesting)
        self._place(None, value, frame.line, frame.height, frame.nesting)

    def _alias(self, ev: yaml.AliasEvent) -> None:
        if ev.anchor not in self._anchors:
            raise self._error(ev, f"alias *{ev.anchor} names no anchor defined before it")
        anchor = self._anchors[ev.anchor]
        if anchor is None:
            raise self._error(ev, f"alias *{ev.anchor} is inside its own anchor &{ev.anchor} (a cycle)")
        if anchor.nesting + 1 > MAX_ALIAS_NESTING:
            raise self._error(
                ev, f"alias *{ev.anchor} nests aliases {anchor.nesting + 1} deep; at most {MAX_ALIAS_NESTING}"
            )
        if len(self._stack) + anchor.height > MAX_YAML_DEPTH:
            raise self._error(ev, f"alias *{ev.anchor} nests deeper than {MAX_YAML_DEPTH} levels")
        self.alias_nodes += anchor.size
        if self.alias_nodes > MAX_ALIAS_NODES:
            raise self._error(
                ev,
                f"alias *{ev.anchor} expands to {anchor.size} values, which takes the aliases of this file beyond "
                f"{MAX_ALIAS_NODES} values (an alias bomb?)",
            )
        self._count(ev, anchor.size)
        path = self._slot(ev)
        cut = len(anchor.path)
        for i in anchor.lines:  # the copy keeps the lines of the values where they are written
            inner, line = self._record[i]
            self._line((*path, *inner[cut:]), line)
        line = ev.start_mark.line + 1
        self._place(ev, _copy(anchor.value), line, anchor.height, anchor.nesting + 1)

    # -- placing values ----------------------------------------------------------------------------------
    def _slot(self, ev: yaml.Event) -> Path_:
        """The path of the value that `ev` starts; a collection cannot be a key."""
        if not self._stack:
            return ()
        top = self._stack[-1]
        if isinstance(top.value, list):
            return (*top.path, len(top.value))
        if top.key is _NO_KEY:
            if not isinstance(ev, yaml.ScalarEvent | yaml.AliasEvent):
                raise self._error(ev, "a key must be a plain value")
            return top.path
        return (*top.path, top.key)

    def _place(self, ev: yaml.Event | None, value: Any, line: int, height: int, nesting: int) -> None:
        if not self._stack:
            self.root = value
            self.lines[()] = line
            return
        top = self._stack[-1]
        top.height = max(top.height, height + 1)
        top.nesting = max(top.nesting, nesting)
        if isinstance(top.value, list):
            self._line((*top.path, len(top.value)), line)
            top.value.append(value)
        elif top.key is _NO_KEY:
            self._key(ev, top, value, line)
        else:
            key, top.key = top.key, _NO_KEY
            if key is _MERGE_KEY:
                self._merge(ev, top, value, top.key_line)
                return
            top.value[key] = value
            self._line((*top.path, key), top.key_line)

    def _key(self, ev: yaml.Event | None, top: _Frame, key: Any, line: int) -> None:
        assert isinstance(top.value, dict)
        if isinstance(key, dict | list):
            raise self._error(ev, "a key must be a plain value")
        if key in top.value:
            raise self._error(ev, f"duplicate key {key!r}")
        if len(top.value) >= MAX_MAPPING_KEYS:
            raise self._error(ev, f"more than {MAX_MAPPING_KEYS} keys in one mapping")
        top.key, top.key_line = key, line

    def _merge(self, ev: yaml.Event | None, top: _Frame, value: Any, line: int) -> None:
        """`<<: *defaults` (or a list of them): their keys, unless the mapping has its own."""
        sources = value if isinstance(value, list) else [value]
        if not all(isinstance(s, dict) for s in sources):
            raise SourceError(self.file, line, "<< (merge) takes a mapping or a list of mappings")
        for s in reversed(sources):  # the first one listed wins
            for k, v in s.items():
                top.merged[k] = v
                self._line((*top.path, k), line)

    def _line(self, path: Path_, line: int) -> None:
        if _MERGE_KEY in path:
            return  # inside a `<<:` value: its keys get the line of the `<<` (see _merge)
        self.lines[path] = line
        if self._open_anchors:
            self._record.append((path, line))

    # -- bounds and scalars ------------------------------------------------------------------------------
    def _count(self, ev: yaml.Event, n: int) -> None:
        self.nodes += n
        if self.nodes > MAX_YAML_NODES:
            raise self._error(ev, f"more than {MAX_YAML_NODES} values in one file")

    def _define(self, ev: yaml.NodeEvent, anchor: _Anchor | None) -> None:
        if ev.anchor in self._anchors:
            raise self._error(ev, f"anchor &{ev.anchor} is defined twice")
        self._anchors[ev.anchor] = anchor

    def _construct(self, ev: yaml.ScalarEvent, tag: str) -> Any:
        if tag not in _SCALAR_TAGS:
            raise self._error(ev, f"tag {tag} is not supported here")
        if tag in _NUMBER_TAGS and len(ev.value) > MAX_NUMBER_CHARS:
            raise self._error(ev, f"a number of {len(ev.value)} characters; at most {MAX_NUMBER_CHARS}")
        node = yaml.ScalarNode(tag, ev.value, ev.start_mark, ev.end_mark, ev.style)
        try:
            return self._resolver.yaml_constructors[tag](self._resolver, node)
        except (ValueError, OverflowError, yaml.YAMLError) as e:
            raise self._error(ev, f"cannot read {ev.value[:40]!r} as {tag.removeprefix(_TAG)}: {e}") from None

    def _error(self, ev: yaml.Event | None, message: str) -> SourceError:
        mark = ev.start_mark if ev is not None else None
        line = mark.line + 1 if mark is not None else (self._stack[-1].line if self._stack else None)
        return SourceError(self.file, line, message)


class _MergeKey:
    def __repr__(self) -> str:
        return "<<"


_MERGE_KEY: Any = _MergeKey()


def _copy(value: Any) -> Any:
    """A fresh copy of a tree of dicts and lists (scalars are immutable); its depth is bounded."""
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value
