"""CDR (Common Data Representation) codec for IDL data types.

Data types are dataclasses whose fields are annotated with IDL markers::

    @dataclass
    class TimedLong:
        tm: Time
        data: Annotated[int, Long] = 0

A field is a primitive (`Long`, `Double`, ...), a `String`, a nested struct (another such dataclass) or a
`Seq(element)`. A sequence of a numeric primitive is a 1-D numpy array; a sequence of a struct whose fields are
all fixed-size numerics is a numpy structured array (one `np.frombuffer` instead of a Python loop); any
other sequence is a list.

Wire form as OpenRTM's `OpenRTM::InPortCdr::put(sequence<octet>)`: a raw CDR body with no encapsulation
byte-order octet, every primitive aligned to its size counted from offset 0, little- or big-endian as the
connector property `dataport.serializer.cdr.endian` says. Field order is declaration order.

The encoder and decoder for a type are built once (`codec_for`) and cached.
"""

from __future__ import annotations

import dataclasses
import struct
import typing
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any, Literal

import numpy as np

__all__ = [
    "Boolean",
    "Char",
    "Codec",
    "Double",
    "Float",
    "Long",
    "LongLong",
    "Octet",
    "Seq",
    "Short",
    "String",
    "ULong",
    "ULongLong",
    "UShort",
    "codec_for",
    "decode",
    "encode",
]

Endian = Literal["little", "big"]


@dataclass(frozen=True)
class Prim:
    """An IDL primitive: its name, struct format character and numpy kind."""

    name: str
    fmt: str
    size: int
    dtype: str

    def __repr__(self) -> str:
        return self.name


Octet = Prim("octet", "B", 1, "u1")
Char = Prim("char", "c", 1, "S1")
Boolean = Prim("boolean", "?", 1, "?")
Short = Prim("short", "h", 2, "i2")
UShort = Prim("unsigned short", "H", 2, "u2")
Long = Prim("long", "i", 4, "i4")
ULong = Prim("unsigned long", "I", 4, "u4")
LongLong = Prim("long long", "q", 8, "i8")
ULongLong = Prim("unsigned long long", "Q", 8, "u8")
Float = Prim("float", "f", 4, "f4")
Double = Prim("double", "d", 8, "f8")


class _StringMarker:
    def __repr__(self) -> str:
        return "string"


String = _StringMarker()


@dataclass(frozen=True)
class Seq:
    """`sequence<element>`."""

    element: Any

    def __repr__(self) -> str:
        return f"sequence<{idl_name(self.element)}>"


def idl_name(t: Any) -> str:
    """The IDL spelling of a marker or struct type, for messages."""
    if isinstance(t, type):
        return getattr(t, "__idl_name__", t.__name__)
    return repr(t)


def _marker(hint: Any) -> Any:
    if typing.get_origin(hint) is typing.Annotated:
        return typing.get_args(hint)[1]
    if dataclasses.is_dataclass(hint):
        return hint
    raise TypeError(f"field type {hint!r} has no IDL marker (use Annotated[..., Long] or a struct)")


@cache
def fields_of(cls: type) -> tuple[tuple[str, Any], ...]:
    """The (name, marker) pairs of an IDL struct, in declaration order."""
    hints = typing.get_type_hints(cls, include_extras=True)
    return tuple((f.name, _marker(hints[f.name])) for f in dataclasses.fields(cls))


def _flat_dtype(cls: type) -> np.dtype | None:
    """A packed numpy dtype equal to the CDR layout of `cls`, if it has one.

    Only structs of fixed-size numerics whose natural alignment needs no padding qualify, so that an array of
    them laid end to end is exactly a CDR sequence body.
    """
    names: list[str] = []
    formats: list[Any] = []
    offset = 0
    max_align = 1
    for name, m in fields_of(cls):
        if isinstance(m, Prim) and m is not Char:
            sub: np.dtype = np.dtype(m.dtype)
            align = m.size
        elif isinstance(m, type) and dataclasses.is_dataclass(m):
            inner = _flat_dtype(m)
            if inner is None:
                return None
            sub, align = inner, _alignment(m)
        else:
            return None
        if offset % align:
            return None
        names.append(name)
        formats.append(sub)
        offset += sub.itemsize
        max_align = max(max_align, align)
    if offset % max_align:
        return None
    return np.dtype({"names": names, "formats": formats})


def _alignment(m: Any) -> int:
    if isinstance(m, Prim):
        return m.size
    if m is String or isinstance(m, Seq):
        return 4
    return max((_alignment(f) for _, f in fields_of(m)), default=1)


def _packed_here(pos: int, el: Any) -> bool:
    """True when elements starting at `pos` lie exactly as the packed numpy dtype (no CDR padding)."""
    first, most = _first_alignment(el), _alignment(el)
    return (pos + -pos % first) == (pos + -pos % most)


def _first_alignment(m: Any) -> int:
    if isinstance(m, type) and dataclasses.is_dataclass(m):
        fs = fields_of(m)
        return _first_alignment(fs[0][1]) if fs else 1
    return _alignment(m)


@cache
def numpy_dtype(cls: type) -> np.dtype:
    """The packed structured dtype of a flat struct (raises TypeError if it has none)."""
    dt = _flat_dtype(cls)
    if dt is None:
        raise TypeError(f"{idl_name(cls)} is not a flat numeric struct")
    return dt


class _Writer:
    __slots__ = ("buf", "order")

    def __init__(self, order: str) -> None:
        self.buf = bytearray()
        self.order = order

    def align(self, n: int) -> None:
        pad = -len(self.buf) % n
        if pad:
            self.buf += b"\0" * pad

    def prim(self, p: Prim, v: Any) -> None:
        self.align(p.size)
        self.buf += struct.pack(self.order + p.fmt, v)


class _Reader:
    __slots__ = ("data", "order", "pos")

    def __init__(self, data: bytes, order: str) -> None:
        self.data = memoryview(data)
        self.order = order
        self.pos = 0

    def align(self, n: int) -> None:
        self.pos += -self.pos % n

    def take(self, n: int) -> memoryview:
        if self.pos + n > len(self.data):
            raise ValueError(f"CDR data truncated: need {n} bytes at offset {self.pos}, have {len(self.data)}")
        chunk = self.data[self.pos : self.pos + n]
        self.pos += n
        return chunk

    def prim(self, p: Prim) -> Any:
        self.align(p.size)
        return struct.unpack(self.order + p.fmt, self.take(p.size))[0]


def _np_order(order: str) -> Literal["<", ">"]:
    return "<" if order == "<" else ">"


def _write(w: _Writer, m: Any, v: Any) -> None:
    if isinstance(m, Prim):
        if m is Char:
            v = v.encode() if isinstance(v, str) else v
        w.prim(m, v)
    elif m is String:
        raw = v.encode("utf-8") + b"\0"
        w.prim(ULong, len(raw))
        w.buf += raw
    elif isinstance(m, Seq):
        w.prim(ULong, len(v))
        el = m.element
        if isinstance(el, Prim) and el is not Char:
            if len(v):  # an empty sequence has no padding
                w.align(el.size)
            w.buf += np.asarray(v, dtype=_np_order(w.order) + el.dtype).tobytes()
        elif isinstance(v, np.ndarray) and v.dtype.names is not None and _packed_here(len(w.buf), el):
            if len(v):
                w.align(_alignment(el))
            w.buf += v.astype(numpy_dtype(el).newbyteorder(_np_order(w.order)), copy=False).tobytes()
        else:
            for item in v:
                _write(w, el, item)
    elif isinstance(v, np.void):  # one row of a structured array
        for name, fm in fields_of(m):
            _write(w, fm, v[name].item() if isinstance(fm, Prim) else v[name])
    else:
        for name, fm in fields_of(m):
            _write(w, fm, getattr(v, name))


def _read(r: _Reader, m: Any) -> Any:
    if isinstance(m, Prim):
        v = r.prim(m)
        return v.decode() if m is Char else v
    if m is String:
        n = r.prim(ULong)
        raw = bytes(r.take(n))
        return raw[:-1].decode("utf-8") if raw.endswith(b"\0") else raw.decode("utf-8")
    if isinstance(m, Seq):
        n = r.prim(ULong)
        el = m.element
        if isinstance(el, Prim) and el is not Char:
            if n:
                r.align(el.size)
            dt = np.dtype(_np_order(r.order) + el.dtype)
            return np.frombuffer(r.take(n * dt.itemsize), dtype=dt).astype(el.dtype)
        if isinstance(el, type) and dataclasses.is_dataclass(el) and _flat_dtype(el) is not None:
            dt = numpy_dtype(el)
            if n == 0:
                return np.zeros(0, dtype=dt)
            if _packed_here(r.pos, el):
                r.align(_alignment(el))
                arr = np.frombuffer(r.take(n * dt.itemsize), dtype=dt.newbyteorder(_np_order(r.order)))
                return arr.astype(dt)
            rows = [_read(r, el) for _ in range(n)]
            return np.array([dataclasses.astuple(x) for x in rows], dtype=dt)
        return [_read(r, el) for _ in range(n)]
    return m(**{name: _read(r, fm) for name, fm in fields_of(m)})


@dataclass(frozen=True)
class Codec:
    """Encoder and decoder of one type; `Codec.encode(value, "little")` → raw CDR body."""

    cls: type
    encode: Callable[[Any, Endian], bytes]
    decode: Callable[[bytes, Endian], Any]


@cache
def codec_for(cls: type) -> Codec:
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not an IDL struct")
    fields_of(cls)  # fail early on a field without marker

    def enc(value: Any, endian: Endian = "little") -> bytes:
        w = _Writer("<" if endian == "little" else ">")
        _write(w, cls, value)
        return bytes(w.buf)

    def dec(data: bytes, endian: Endian = "little") -> Any:
        r = _Reader(data, "<" if endian == "little" else ">")
        value = _read(r, cls)
        if r.pos != len(r.data):
            raise ValueError(f"{len(r.data) - r.pos} trailing bytes after a {idl_name(cls)}")
        return value

    return Codec(cls, enc, dec)


def encode(value: Any, endian: Endian = "little") -> bytes:
    cls: type = type(value)
    return codec_for(cls).encode(value, endian)


def decode(cls: type, data: bytes, endian: Endian = "little") -> Any:
    return codec_for(cls).decode(data, endian)
