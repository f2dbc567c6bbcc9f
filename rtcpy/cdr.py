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
connector property `dataport.serializer.cdr.endian` says. Field order is declaration order. Padding is
written as zeros and ignored when read (omniORB leaves whatever was in its buffer there).

Text (`string`, `char`) is in the *code set* of the connector, as omniORB does it: there is no negotiation
inside a CDR body, so both ends must agree.

- ``"ISO-8859-1"`` (the default): omniORB's native char code set, what OpenRTM-aist-Python peers send unless
  started with ``-ORBnativeCharCodeSet UTF-8``. Every byte decodes; a character above U+00FF cannot be encoded
  and is refused (omniORB raises DATA_CONVERSION).
- ``"UTF-8"``: bytes that are not valid UTF-8 are refused with the offset and the bytes named; they are never
  guessed as Latin-1, since a wrong guess would pass garbled text on as if it were good. A `char` is one octet,
  so only ASCII fits one in UTF-8.

Every refusal is a `CdrError` (a ValueError) that names the field and the reason. Decoding untrusted bytes is
bounded: time is linear in the input, and a length prefix (string or sequence) that claims more than the bytes
that remain is refused before anything is allocated for it.

The encoder and decoder for a type are built once (`codec_for`) and cached.
"""

from __future__ import annotations

import dataclasses
import math
import operator
import struct
import typing
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any, Literal

import numpy as np

__all__ = [
    "CODE_SETS",
    "Boolean",
    "CdrError",
    "Char",
    "CodeSet",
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
CodeSet = Literal["ISO-8859-1", "UTF-8"]
#: The code sets the codec speaks, by their OSF registry names (omniORB's ``-ORBnativeCharCodeSet`` values).
CODE_SETS: tuple[CodeSet, ...] = ("ISO-8859-1", "UTF-8")
_PYTHON_CODEC = {"ISO-8859-1": "latin-1", "UTF-8": "utf-8"}
#: The connector property that names a CDR connector's code set (OpenRTM's; ISO-8859-1 when absent).
CODE_SET_KEY = "dataport.serializer.cdr.codeset"


def code_set_named(text: Any) -> CodeSet:
    """The code set a ``dataport.serializer.cdr.codeset`` value names (case aside; ``UTF8`` is UTF-8); a
    ValueError naming the known ones for any other (``EBCDIC`` was taken for ISO-8859-1 before, in silence)."""
    name = str(text).strip().upper()
    name = "UTF-8" if name == "UTF8" else name
    if name not in CODE_SETS:
        raise ValueError(f"{CODE_SET_KEY}={str(text)[:64]!r}: not a code set rtcpy speaks ({', '.join(CODE_SETS)})")
    return typing.cast(CodeSet, name)
_PAD = b"\0"  # what padding is written as (a test swaps it to locate the padding bytes)


class CdrError(ValueError):
    """A value that cannot be encoded as its IDL type, or bytes that are not a CDR body of the type."""


@dataclass(frozen=True)
class Prim:
    """An IDL primitive: its name, struct format character, size [bytes] and numpy kind."""

    name: str
    fmt: str
    size: int
    dtype: str

    def __repr__(self) -> str:
        return self.name


Octet = Prim("octet", "B", 1, "u1")
Char = Prim("char", "B", 1, "S1")  # one octet in the code set; a 1-character str in Python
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


def is_struct(m: Any) -> bool:
    """True for an IDL struct type (a dataclass), as opposed to a marker."""
    return isinstance(m, type) and dataclasses.is_dataclass(m)


@cache
def fields_of(cls: type) -> tuple[tuple[str, Any], ...]:
    """The (name, marker) pairs of an IDL struct, in declaration order."""
    hints = typing.get_type_hints(cls, include_extras=True)
    return tuple((f.name, _marker(hints[f.name])) for f in dataclasses.fields(cls))


def _is_numeric(m: Any) -> bool:
    return isinstance(m, Prim) and m is not Char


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
        if _is_numeric(m):
            sub: np.dtype = np.dtype(m.dtype)
            align = m.size
        elif is_struct(m):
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


def is_flat(cls: type) -> bool:
    """True for a struct whose sequences are numpy structured arrays (`numpy_dtype` has its dtype)."""
    return is_struct(cls) and _flat_dtype(cls) is not None


def _alignment(m: Any) -> int:
    if isinstance(m, Prim):
        return m.size
    if m is String or isinstance(m, Seq):
        return 4
    return max((_alignment(f) for _, f in fields_of(m)), default=1)


@cache
def _min_size(m: Any) -> int:
    """The fewest bytes one value of `m` takes (padding not counted): bounds a sequence length before reading."""
    if isinstance(m, Prim):
        return m.size
    if m is String:
        return 5  # length + the terminating NUL
    if isinstance(m, Seq):
        return 4
    return sum(_min_size(f) for _, f in fields_of(m))


def _packed_here(pos: int, el: Any) -> bool:
    """True when elements starting at `pos` lie exactly as the packed numpy dtype (no CDR padding)."""
    first, most = _first_alignment(el), _alignment(el)
    return (pos + -pos % first) == (pos + -pos % most)


def _first_alignment(m: Any) -> int:
    if is_struct(m):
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


def _np_order(order: str) -> Literal["<", ">"]:
    return "<" if order == "<" else ">"


# --- text ---------------------------------------------------------------------------------------------------


def _encode_text(s: Any, codeset: CodeSet) -> bytes:
    if not isinstance(s, str):
        raise CdrError(f"expected str, got {type(s).__name__}")
    nul = s.find("\0")
    if nul >= 0:
        raise CdrError(f"embedded NUL at position {nul} (a CDR string ends at its first NUL)")
    try:
        return s.encode(_PYTHON_CODEC[codeset])
    except UnicodeEncodeError as e:
        bad = s[e.start]
        hint = " (omniORB: DATA_CONVERSION); use UTF-8 on both ends of the connector" if codeset == "ISO-8859-1" else ""
        raise CdrError(
            f"{bad!r} (U+{ord(bad):04X}) at position {e.start} cannot be encoded in the {codeset} code set{hint}"
        ) from None


def _decode_text(raw: bytes, codeset: CodeSet, offset: int) -> str:
    try:
        return raw.decode(_PYTHON_CODEC[codeset])
    except UnicodeDecodeError as e:
        bad = raw[e.start : e.end].hex()
        raise CdrError(
            f"bytes {bad} at offset {offset + e.start} are not valid {codeset} (a peer with omniORB's default "
            "code set sends ISO-8859-1: set the connector's code set to ISO-8859-1)"
        ) from None


def _char_code(v: Any, codeset: CodeSet) -> int:
    if not isinstance(v, str) or len(v) != 1:
        raise CdrError(f"a char is one character, got {v!r}")
    code = ord(v)
    limit = 0x100 if codeset == "ISO-8859-1" else 0x80
    if code >= limit:
        raise CdrError(f"{v!r} (U+{code:04X}) is not one octet in the {codeset} code set")
    return code


# --- writer and reader --------------------------------------------------------------------------------------


class _Writer:
    __slots__ = ("buf", "codeset", "order")

    def __init__(self, order: str, codeset: CodeSet) -> None:
        self.buf = bytearray()
        self.order = order
        self.codeset = codeset

    def align(self, n: int) -> None:
        pad = -len(self.buf) % n
        if pad:
            self.buf += _PAD * pad

    def prim(self, p: Prim, v: Any) -> None:
        self.align(p.size)
        try:
            self.buf += struct.pack(self.order + p.fmt, v)
        except OverflowError:
            if p is not Float:
                raise CdrError(f"{v!r} is out of range for {p.name}") from None
            self.buf += struct.pack(self.order + "f", math.copysign(math.inf, v))  # as omniORB: ±inf
        except struct.error:
            raise CdrError(_invalid(p, v)) from None


def _invalid(p: Prim, v: Any) -> str:
    if isinstance(v, int) and p.dtype[0] in "iu":
        info = np.iinfo(p.dtype)
        return f"{v} is out of range for {p.name} ({info.min}..{info.max})"
    return f"{v!r} is not a valid {p.name}"


class _Reader:
    __slots__ = ("codeset", "data", "order", "pos")

    def __init__(self, data: bytes, order: str, codeset: CodeSet) -> None:
        self.data = memoryview(data)
        self.order = order
        self.codeset = codeset
        self.pos = 0

    def align(self, n: int) -> None:
        self.pos += -self.pos % n

    def remaining(self) -> int:
        return len(self.data) - self.pos

    def take(self, n: int) -> memoryview:
        if self.pos + n > len(self.data):
            left, size = len(self.data) - self.pos, len(self.data)
            raise CdrError(f"CDR data truncated: need {n} bytes at offset {self.pos}, {left} left of {size}")
        chunk = self.data[self.pos : self.pos + n]
        self.pos += n
        return chunk

    def prim(self, p: Prim) -> Any:
        self.align(p.size)
        return struct.unpack(self.order + p.fmt, self.take(p.size))[0]

    def count(self, el: Any) -> int:
        """A sequence length, refused if its elements cannot fit in the bytes that remain."""
        at = self.pos
        n: int = self.prim(ULong)
        if n * _min_size(el) > self.remaining():
            raise CdrError(
                f"sequence length {n} at offset {at} needs at least {n * _min_size(el)} bytes, "
                f"{self.remaining()} remain"
            )
        return n


# --- encode -------------------------------------------------------------------------------------------------


def _write(w: _Writer, m: Any, v: Any) -> None:
    if isinstance(m, Prim):
        w.prim(m, _char_code(v, w.codeset) if m is Char else v)
    elif m is String:
        raw = _encode_text(v, w.codeset) + b"\0"
        w.prim(ULong, len(raw))
        w.buf += raw
    elif isinstance(m, Seq):
        _write_seq(w, m.element, v)
    elif isinstance(v, np.void):  # one row of a structured array
        for name, fm in fields_of(m):
            _write_field(w, m, name, fm, v[name].item() if isinstance(fm, Prim) else v[name])
    else:
        if not isinstance(v, m):
            raise CdrError(f"expected a {idl_name(m)}, got {type(v).__name__}")
        for name, fm in fields_of(m):
            _write_field(w, m, name, fm, getattr(v, name))


def _write_field(w: _Writer, m: Any, name: str, fm: Any, v: Any) -> None:
    try:
        _write(w, fm, v)
    except CdrError as e:
        raise CdrError(f"{idl_name(m)}.{name}: {e}") from None


def _write_seq(w: _Writer, el: Any, v: Any) -> None:
    if isinstance(v, str) or not hasattr(v, "__len__"):
        raise CdrError(f"a sequence<{idl_name(el)}> is not a {type(v).__name__}")
    w.prim(ULong, len(v))
    if _is_numeric(el):
        arr = _numeric_array(el, v)
        if len(arr):  # an empty sequence has no padding
            w.align(el.size)
        if el is Float and arr.dtype != np.float32:
            with np.errstate(over="ignore"):  # a double beyond float's range is ±inf, as omniORB writes it
                arr = arr.astype(np.float32)
        w.buf += arr.astype(_np_order(w.order) + el.dtype, copy=False).tobytes()
    elif isinstance(v, np.ndarray) and v.dtype.names is not None and _packed_here(len(w.buf), el):
        if len(v):
            w.align(_alignment(el))
        w.buf += v.astype(numpy_dtype(el).newbyteorder(_np_order(w.order)), copy=False).tobytes()
    else:
        for i, item in enumerate(v):
            try:
                _write(w, el, item)
            except CdrError as e:
                raise CdrError(f"[{i}]: {e}") from None


def _numeric_array(el: Prim, v: Any) -> np.ndarray:
    """`v` as an array of `el`'s kind, refusing what omniORB refuses (out-of-range or fractional integers)."""
    try:
        if isinstance(v, bytes | bytearray | memoryview):
            if el is not Octet:
                raise CdrError(f"a sequence<{el.name}> is not bytes")
            return np.frombuffer(v, dtype="u1")
        arr = np.asarray(v)
        if arr.ndim != 1:
            raise CdrError(f"a sequence<{el.name}> is one-dimensional, got shape {arr.shape}")
        if el.dtype[0] in "iu" and len(arr) and arr.dtype != np.dtype(el.dtype):  # an array of the kind fits
            if arr.dtype.kind not in "biu":
                raise CdrError(f"sequence<{el.name}> needs integers, got {arr.dtype}")
            info = np.iinfo(el.dtype)
            lo, hi = int(arr.min()), int(arr.max())
            if lo < info.min or hi > info.max:
                raise CdrError(f"{lo if lo < info.min else hi} is out of range for {el.name}")
        elif el is Boolean:
            arr = arr.astype(bool)
        return arr
    except (TypeError, ValueError, OverflowError) as e:
        if isinstance(e, CdrError):
            raise
        raise CdrError(f"not a sequence<{el.name}>: {e}") from None


# --- decode -------------------------------------------------------------------------------------------------


def _read(r: _Reader, m: Any) -> Any:
    if isinstance(m, Prim):
        if m is Char:
            return _read_char(r)
        return r.prim(m)
    if m is String:
        return _read_string(r)
    if isinstance(m, Seq):
        return _read_seq(r, m.element)
    values = {}
    for name, fm in fields_of(m):
        try:
            values[name] = _read(r, fm)
        except CdrError as e:
            raise CdrError(f"{idl_name(m)}.{name}: {e}") from None
    return m(**values)


def _read_char(r: _Reader) -> str:
    at = r.pos
    code: int = r.prim(Octet)
    if code >= 0x80 and r.codeset == "UTF-8":
        raise CdrError(f"char 0x{code:02x} at offset {at} is not one octet of UTF-8")
    return chr(code)


def _read_string(r: _Reader) -> str:
    at = r.pos
    n: int = r.prim(ULong)
    if n == 0:
        raise CdrError(f"string of length 0 at offset {at}: a CDR string carries at least its terminating NUL")
    raw = r.take(n)
    if raw[-1] != 0:
        raise CdrError(f"string of length {n} at offset {at} does not end with NUL")
    body = bytes(raw[:-1])
    nul = body.find(b"\0")
    if nul >= 0:
        raise CdrError(f"string at offset {at} has an embedded NUL at position {nul}")
    return _decode_text(body, r.codeset, at + 4)


def _read_seq(r: _Reader, el: Any) -> Any:
    n = r.count(el)
    if _is_numeric(el):
        if n:
            r.align(el.size)
        dt = np.dtype(_np_order(r.order) + el.dtype)
        raw = r.take(n * dt.itemsize)
        if el is Boolean:  # any non-zero octet is TRUE, as omniORB reads it
            return np.frombuffer(raw, dtype="u1") != 0
        return np.frombuffer(raw, dtype=dt).astype(el.dtype)
    if is_struct(el) and _flat_dtype(el) is not None:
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



# --- decode, fixed layouts ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Fixed:
    """A struct whose CDR body is laid out at fixed offsets, up to one numeric sequence as its last field
    (``TimedLong``, ``TimedPose2D``, ``TimedLongSeq``, ``TimedDoubleSeq``, ...): one ``struct.unpack_from``
    of the fixed part (padding included as ``x``; the sequence's length last) and one ``np.frombuffer`` of
    the elements, instead of a walk of the fields. It only takes a body it reads whole and exactly: anything
    else (truncated, a length that does not fit, trailing bytes) is left to the field walk, which says why."""

    layouts: dict[str, struct.Struct]  # byte order ("<", ">") → the fixed part
    build: Callable[[tuple[Any, ...]], Any]  # the fixed part's values (with the elements for the length)
    element: Prim | None  # the last field's sequence element, or None: no sequence
    dtypes: dict[str, np.dtype]  # byte order → the elements' dtype as sent

    def decode(self, data: Any, order: str) -> Any | None:
        layout = self.layouts[order]
        fixed = layout.size
        if self.element is None:
            return self.build(layout.unpack_from(data)) if len(data) == fixed else None
        if len(data) < fixed:
            return None
        values = layout.unpack_from(data)
        n, size = values[-1], self.element.size
        start = fixed + (-fixed % size if n else 0)
        if len(data) != start + n * size:
            return None
        items = np.frombuffer(data, dtype=self.dtypes[order], count=n, offset=start).astype(self.element.dtype)
        return self.build((*values[:-1], items))


Take = Callable[[tuple[Any, ...]], Any]  # one field's value out of the fixed part's flat values


def _fixed_fields(fields: Any, fmt: list[str], offset: int, index: int) -> tuple[int, int, list[Take]] | None:
    """Append the fixed layout of `fields` ((name, marker) pairs) to `fmt` from byte `offset`, their values
    from position `index` of the flat values; the offset and index after them and how each field's value
    is taken. None when a field is not a fixed-size numeric (or a struct of them: a char, a string, a
    sequence), or a struct is not built from its fields in order (a field outside ``__init__`` or keyword
    only)."""
    takes: list[Take] = []
    for _, m in fields:
        if _is_numeric(m):
            fmt.append("x" * (-offset % m.size) + m.fmt)
            offset += -offset % m.size + m.size
            takes.append(operator.itemgetter(index))
            index += 1
        elif is_struct(m) and _positional(m):
            inner = _fixed_fields(fields_of(m), fmt, offset, index)
            if inner is None:
                return None
            offset, index, sub = inner
            takes.append(_builder(m, sub))
        else:
            return None
    return offset, index, takes


def _positional(cls: type) -> bool:
    return all(f.init and not f.kw_only for f in dataclasses.fields(cls))


def _builder(cls: type, takes: list[Take]) -> Take:
    def build(values: tuple[Any, ...]) -> Any:
        return cls(*[take(values) for take in takes])

    return build


@cache
def _fixed(cls: type) -> _Fixed | None:
    """The fixed layout of `cls` (`_Fixed`), or None when it has none."""
    fields = fields_of(cls)
    last = fields[-1][1] if fields else None
    element = last.element if isinstance(last, Seq) and _is_numeric(last.element) else None
    if element is Boolean:
        element = None  # any non-zero octet is TRUE: the field walk reads those
    fmt: list[str] = []
    inner = _fixed_fields(fields[:-1] if element is not None else fields, fmt, 0, 0)
    if inner is None or not _positional(cls):
        return None
    offset, index, takes = inner
    if element is not None:
        fmt.append("x" * (-offset % 4) + "I")
        takes.append(operator.itemgetter(index))
    text = "".join(fmt)
    dtypes = {o: np.dtype(_np_order(o) + element.dtype) for o in "<>"} if element is not None else {}
    return _Fixed({o: struct.Struct(o + text) for o in "<>"}, _builder(cls, takes), element, dtypes)


# --- codecs -------------------------------------------------------------------------------------------------


_ORDERS = {"little": "<", "big": ">"}


def _order(endian: str) -> str:
    if endian == "little":
        return "<"
    if endian == "big":
        return ">"
    raise CdrError(f"endian must be 'little' or 'big', got {endian!r}")


def _check_codeset(codeset: str) -> CodeSet:
    if codeset not in CODE_SETS:
        raise CdrError(f"code set must be one of {', '.join(CODE_SETS)}, got {codeset!r}")
    return typing.cast(CodeSet, codeset)


@dataclass(frozen=True)
class Codec:
    """Encoder and decoder of one type; `Codec.encode(value, "little")` → raw CDR body.

    Both take ``codeset`` (keyword, default ``"ISO-8859-1"``) for the text fields; see the module docstring.
    """

    cls: type
    encode: Callable[..., bytes]
    decode: Callable[..., Any]
    walk: Callable[..., Any]  # decode by the field walk alone (the fixed-layout path's reference, in tests)


@cache
def codec_for(cls: type) -> Codec:
    if not is_struct(cls):
        raise TypeError(f"{cls!r} is not an IDL struct")
    fields_of(cls)  # fail early on a field without marker

    def enc(value: Any, endian: Endian = "little", *, codeset: CodeSet = "ISO-8859-1") -> bytes:
        if not isinstance(value, cls):
            raise CdrError(f"expected a {idl_name(cls)}, got {type(value).__name__}")
        w = _Writer(_order(endian), _check_codeset(codeset))
        _write(w, cls, value)
        return bytes(w.buf)

    fixed = _fixed(cls)

    def dec(data: bytes, endian: Endian = "little", *, codeset: CodeSet = "ISO-8859-1") -> Any:
        if fixed is not None and codeset in CODE_SETS and endian in _ORDERS:
            value = fixed.decode(data, _ORDERS[endian])
            if value is not None:
                return value
        return walk(data, endian, codeset=codeset)

    def walk(data: bytes, endian: Endian = "little", *, codeset: CodeSet = "ISO-8859-1") -> Any:
        """The field walk: every type, every refusal with its reason."""
        r = _Reader(data, _order(endian), _check_codeset(codeset))
        value = _read(r, cls)
        if r.pos != len(r.data):
            raise CdrError(f"{len(r.data) - r.pos} trailing bytes after a {idl_name(cls)}")
        return value

    return Codec(cls, enc, dec, walk)


def encode(value: Any, endian: Endian = "little", *, codeset: CodeSet = "ISO-8859-1") -> bytes:
    """The raw CDR body of `value` (an IDL struct instance)."""
    cls: type = type(value)
    return codec_for(cls).encode(value, endian, codeset=codeset)


def decode(cls: type, data: bytes, endian: Endian = "little", *, codeset: CodeSet = "ISO-8859-1") -> Any:
    """The value of type `cls` that the raw CDR body `data` holds; `CdrError` if it holds none."""
    return codec_for(cls).decode(data, endian, codeset=codeset)
