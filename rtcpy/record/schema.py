"""What a recorded datum looks like in the file: the `omgidl` schema of its type and its `cdr` framing.

MCAP's registry (mcap.dev/spec/registry) defines the message encoding ``cdr`` as "an XCDR1 or XCDR2 stream
using the usual (RTPS SerializedPayload) framing": a 4-byte encapsulation header, then the body

    octet 0-1  representation identifier: 0x00 0x01 = CDR_LE (plain XCDR1, little-endian), 0x00 0x00 = CDR_BE
    octet 2-3  representation options: 0x00 0x00

with every primitive of the body aligned to its size counted from the first octet *after* the header. OpenRTM's
`InPortCdr::put` body (`rtcpy.cdr.encode`) is the same XCDR1 body aligned from its own first octet, so a
recorded message is exactly ``HEADER + rtcpy.cdr.encode(value, "little")``, and replay strips the 4 octets.
Text is written in UTF-8 (what DDS and MCAP readers expect), whatever code set a connector uses.

The schema of a channel is encoded ``omgidl``: its name is the scoped IDL name (``RTC::TimedLongSeq``) and its
text declares that type and every struct it uses, dependencies first, rendered by `rtcpy_idl.registry`.
"""

from __future__ import annotations

import dataclasses
import operator
import struct
from typing import Any

import numpy as np

from rtcpy import cdr
from rtcpy_idl import registry

__all__ = ["CDR_LE", "decode", "encode", "from_jsonable", "omgidl", "publish_time_ns"]

CDR_LE = b"\x00\x01\x00\x00"  # XCDR1, little-endian, no options
_CDR_BE = b"\x00\x00\x00\x00"


def _structs_used(cls: type, seen: dict[type, None]) -> None:
    """`cls` and the structs its fields use, dependencies first (into the ordered dict `seen`)."""
    if cls in seen:
        return
    for _, m in cdr.fields_of(cls):
        el = m.element if isinstance(m, cdr.Seq) else m
        while isinstance(el, cdr.Seq):
            el = el.element
        if cdr.is_struct(el):
            _structs_used(el, seen)
    seen[cls] = None


def omgidl(cls: type) -> tuple[str, str]:
    """(schema name, IDL text) of a registered struct: ``("RTC::TimedLong", "module RTC { struct Time ...")``."""
    seen: dict[type, None] = {}
    _structs_used(cls, seen)
    text = "\n".join(registry.by_class(c).idl for c in seen)
    return registry.by_class(cls).idl_name, text + "\n"


class _Flat:
    """How to encode a struct of fixed-size numerics laid out without padding (`cdr._flat_dtype`) with one
    `struct.pack`: its leaves in field order (``tm.sec, tm.nsec, data``) and the struct types on the way.

    `rtcpy.cdr` writes each leaf with ``struct.pack(order + fmt, leaf)`` at its natural alignment; with no
    padding the body is the concatenation, so one pack of the same leaves gives the same bytes. What cdr
    refuses or rewrites (a wrong struct type, an integer out of range, a float32 beyond its range: ±inf) makes
    the pack fail or is caught before it, and the datum goes the general way. 5.4 µs → ~1 µs a TimedDouble:
    the loop encodes each datum of 600 OutPorts at 20 Hz."""

    def __init__(self, cls: type) -> None:
        leaves: list[str] = []
        structs: list[tuple[str, type]] = []
        fmt = "<"

        def walk(c: type, prefix: str) -> None:
            nonlocal fmt
            for name, m in cdr.fields_of(c):
                if isinstance(m, cdr.Prim):
                    leaves.append(prefix + name)
                    fmt += m.fmt
                else:  # a struct (`_flat_dtype` admits nothing else)
                    structs.append((prefix + name, m))
                    walk(m, prefix + name + ".")

        walk(cls, "")
        self.cls = cls
        self.packer = struct.Struct(fmt)
        self.leaves = operator.attrgetter(*leaves) if len(leaves) > 1 else _one(leaves[0])
        self.structs = [(operator.attrgetter(path), c) for path, c in structs]

    def encode(self, value: Any) -> bytes | None:
        """The body, or None when the general encoder must decide (its errors and rewrites)."""
        if type(value) is not self.cls:
            return None
        for get, c in self.structs:
            if type(get(value)) is not c:
                return None
        try:
            return self.packer.pack(*self.leaves(value))
        except (struct.error, OverflowError, TypeError):
            return None


def _one(path: str) -> Any:
    get = operator.attrgetter(path)
    return lambda v: (get(v),)


_FLAT: dict[type, _Flat | None] = {}


def _flat(cls: type) -> _Flat | None:
    """The one-pack encoder of `cls`, if it has one (made once per type)."""
    try:
        return _FLAT[cls]
    except KeyError:
        flat = _FLAT[cls] = _Flat(cls) if cdr.is_struct(cls) and cdr._flat_dtype(cls) is not None else None
        return flat


def encode(value: Any) -> bytes:
    """The `cdr` message of `value`: the encapsulation header and the little-endian XCDR1 body (one pack for a
    flat struct: `_Flat`)."""
    flat = _flat(type(value))
    body = flat.encode(value) if flat is not None else None
    if body is None:
        body = cdr.encode(value, "little", codeset="UTF-8")
    return CDR_LE + body


def decode(cls: type, data: bytes) -> Any:
    """The value a `cdr` message holds (either byte order); `CdrError` when it holds none."""
    head = bytes(data[:4])
    if head == CDR_LE:
        endian: cdr.Endian = "little"
    elif head == _CDR_BE:
        endian = "big"
    else:
        raise cdr.CdrError(f"not a plain CDR (XCDR1) message: encapsulation header {head.hex()}")
    return cdr.decode(cls, bytes(data[4:]), endian, codeset="UTF-8")


def publish_time_ns(value: Any, default: int) -> int:
    """The datum's own time stamp `tm` (RTC::Time: sec, nsec) in ns, or `default` when it has none."""
    tm = getattr(value, "tm", None)
    sec, nsec = getattr(tm, "sec", None), getattr(tm, "nsec", None)
    if isinstance(sec, int | np.integer) and isinstance(nsec, int | np.integer):
        return int(sec) * 1_000_000_000 + int(nsec)
    return default


def from_jsonable(cls: type, data: Any) -> Any:
    """Rebuild a value of IDL type `cls` from what `rtcpy._jsonable.jsonable` made of it (the control socket's
    `observe` stream): the inverse for every type `rtcpy.cdr` encodes. Non-finite floats came as strings."""
    if not isinstance(data, dict):
        raise ValueError(f"a {cdr.idl_name(cls)} is a JSON object, got {type(data).__name__}")
    kwargs = {name: _field(m, data.get(name)) for name, m in cdr.fields_of(cls) if name in data}
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in kwargs.items() if k in names})


def _field(m: Any, v: Any) -> Any:
    if isinstance(m, cdr.Seq):
        el = m.element
        items = list(v or [])
        if isinstance(el, cdr.Prim) and el is not cdr.Char and el is not cdr.Boolean:
            return np.asarray([_number(x) for x in items], dtype=el.dtype)
        return [_field(el, x) for x in items]
    if cdr.is_struct(m):
        return from_jsonable(m, v)
    if isinstance(v, str) and isinstance(m, cdr.Prim) and m is not cdr.Char:
        return float(v)  # "nan", "inf", "-inf"
    return v


def _number(x: Any) -> Any:
    return float(x) if isinstance(x, str) else x
