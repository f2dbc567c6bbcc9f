"""OpenRTM's data types for legacy files: every struct of `BasicDataType.idl` and `ExtendedDataTypes.idl`,
twice over.

- the **rtcpy type** a port is declared with: the `rtcpy_idl` class where one exists (`RTC.TimedLong`,
  `IIS.TimedVelocity2D`, `RTC.TimedObstacles`, ...), so legacy and native ports connect; otherwise a dataclass
  built here from the table below with `rtcpy.cdr` markers (numeric sequences are numpy arrays, as everywhere
  in rtcpy), so every type has a CDR codec for the CORBA transport;
- the **legacy class** an OpenRTM-aist-Python file sees (`RTC.TimedLong(RTC.Time(0, 0), 0)`): a plain object
  with the IDL's fields in order, whose sequences are Python lists (`if d.data:`, `len`, `append`), as
  omniORBpy gives them.

`to_legacy(value)` and `from_legacy(obj, rtcpy_type)` convert at the port, once per datum: reading makes a
fresh legacy object (the file may mutate it freely), writing makes a fresh rtcpy value (copy on write: the
file mutates its bound object afterwards, the connectors keep what was written). `from_legacy` refuses what
omniORB would refuse (a float in a `long`, an integer out of range, a string in a `double`) and NaN, which
never reaches an output in rtcpy, naming the port and the field.

Limits: `wchar`/`wstring` are carried as Python `str` with the `string` CDR marker (their GIOP wire form is
version dependent; in-process they are exact); octet and char sequences are lists (omniORBpy gives bytes).
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Callable
from functools import cache
from typing import Annotated, Any

import numpy as np

from rtcpy import cdr
from rtcpy.cdr import Prim, Seq
from rtcpy_idl import IIS, RTC

__all__ = [
    "DataError",
    "LegacyStruct",
    "from_legacy",
    "legacy_class",
    "legacy_types",
    "rtcpy_type",
    "to_legacy",
]


class DataError(ValueError):
    """A datum written by a legacy file cannot become its port's type; the message names the field."""


_SCALARS: dict[str, Any] = {
    "short": cdr.Short,
    "ushort": cdr.UShort,
    "long": cdr.Long,
    "ulong": cdr.ULong,
    "longlong": cdr.LongLong,
    "ulonglong": cdr.ULongLong,
    "float": cdr.Float,
    "double": cdr.Double,
    "char": cdr.Char,
    "wchar": cdr.Char,
    "boolean": cdr.Boolean,
    "octet": cdr.Octet,
    "string": cdr.String,
    "wstring": cdr.String,
}

_D = "double"
# BasicDataType.idl: Timed<Scalar> {Time tm; <scalar> data;} and Timed<Scalar>Seq {Time tm; sequence data;}
_BASIC = {
    "State": "short",
    "Short": "short",
    "Long": "long",
    "UShort": "ushort",
    "ULong": "ulong",
    "Float": "float",
    "Double": "double",
    "Char": "char",
    "WChar": "wchar",
    "Boolean": "boolean",
    "Octet": "octet",
    "String": "string",
    "WString": "wstring",
}
_SEQ_OF = ["Short", "Long", "UShort", "ULong", "Float", "Double", "Char", "WChar", "Boolean", "Octet", "String",
           "WString"]  # fmt: skip

# ExtendedDataTypes.idl, field names and order as OpenRTM declares them.
_EXTENDED: dict[str, list[tuple[str, str]]] = {
    "RGBColour": [("r", _D), ("g", _D), ("b", _D)],
    "Point2D": [("x", _D), ("y", _D)],
    "Vector2D": [("x", _D), ("y", _D)],
    "Pose2D": [("position", "Point2D"), ("heading", _D)],
    "Velocity2D": [("vx", _D), ("vy", _D), ("va", _D)],
    "Acceleration2D": [("ax", _D), ("ay", _D)],
    "PoseVel2D": [("pose", "Pose2D"), ("velocities", "Velocity2D")],
    "Size2D": [("l", _D), ("w", _D)],
    "Geometry2D": [("pose", "Pose2D"), ("size", "Size2D")],
    "Covariance2D": [(n, _D) for n in ("xx", "xy", "xt", "yy", "yt", "tt")],
    "PointCovariance2D": [(n, _D) for n in ("xx", "xy", "yy")],
    "Carlike": [("speed", _D), ("steeringAngle", _D)],
    "SpeedHeading2D": [("speed", _D), ("heading", _D)],
    "Point3D": [("x", _D), ("y", _D), ("z", _D)],
    "Vector3D": [("x", _D), ("y", _D), ("z", _D)],
    "Orientation3D": [("r", _D), ("p", _D), ("y", _D)],
    "Pose3D": [("position", "Point3D"), ("orientation", "Orientation3D")],
    "Velocity3D": [(n, _D) for n in ("vx", "vy", "vz", "vr", "vp", "va")],
    "AngularVelocity3D": [(n, _D) for n in ("avx", "avy", "avz")],
    "Acceleration3D": [(n, _D) for n in ("ax", "ay", "az")],
    "AngularAcceleration3D": [(n, _D) for n in ("aax", "aay", "aaz")],
    "PoseVel3D": [("pose", "Pose3D"), ("velocities", "Velocity3D")],
    "Size3D": [("l", _D), ("w", _D), ("h", _D)],
    "Geometry3D": [("pose", "Pose3D"), ("size", "Size3D")],
    "Covariance3D": [
        (a + b, _D) for i, a in enumerate("xyzrpa") for b in "xyzrpa"[i:]
    ],  # the upper triangle, row by row: xx xy xz xr xp xa yy yz ... aa
    "SpeedHeading3D": [("speed", _D), ("direction", "Orientation3D")],
    "OAP": [("orientation", "Vector3D"), ("approach", "Vector3D"), ("position", "Vector3D")],
}


def _table() -> dict[str, list[tuple[str, str]]]:
    """Every struct of module RTC the facade offers, in dependency order: name → [(field, type)]."""
    t: dict[str, list[tuple[str, str]]] = {"Time": [("sec", "ulong"), ("nsec", "ulong")]}
    for name, scalar in _BASIC.items():
        t[f"Timed{name}"] = [("tm", "Time"), ("data", scalar)]
    for name in _SEQ_OF:
        t[f"Timed{name}Seq"] = [("tm", "Time"), ("data", f"seq<{_BASIC[name]}>")]
    t.update(_EXTENDED)
    for name in _EXTENDED:
        t[f"Timed{name}"] = [("tm", "Time"), ("data", name)]
    return t


RTC_STRUCTS = _table()
# The project's own IDL (idl_types/idl/Obstacles.idl and IIS.idl): existing classes only.
_PROJECT: dict[str, dict[str, type]] = {
    "RTC": {"TimedObstacle": RTC.TimedObstacle, "TimedObstacles": RTC.TimedObstacles},
    "IIS": {"TimedVelocity2D": IIS.TimedVelocity2D, "TimedPose2D": IIS.TimedPose2D, "TimedState": IIS.TimedState},
}


def _marker(spec: str, module: str) -> Any:
    if spec.startswith("seq<"):
        return Seq(_marker(spec[4:-1], module))
    if spec in _SCALARS:
        return _SCALARS[spec]
    return rtcpy_type(f"{module}::{spec}")


def _default(m: Any) -> Any:
    if isinstance(m, Seq):
        el = m.element
        if isinstance(el, Prim) and el is not cdr.Char:
            return dataclasses.field(default_factory=lambda: np.zeros(0, dtype=el.dtype))
        return dataclasses.field(default_factory=list)
    if m is cdr.String:
        return ""
    if m is cdr.Char:
        return "\0"
    if m is cdr.Boolean:
        return False
    if isinstance(m, Prim):
        return 0.0 if m.dtype[0] == "f" else 0
    return dataclasses.field(default_factory=m)


def _make_struct(module: str, name: str, fields: list[tuple[str, str]]) -> type:
    """An rtcpy IDL struct (slotted dataclass with cdr markers), as `rtcpy_idl` declares its own."""
    specs = []
    for fname, ftype in fields:
        m = _marker(ftype, module)
        hint = m if isinstance(m, type) else Annotated[Any, m]
        specs.append((fname, hint, _default(m)))
    cls = dataclasses.make_dataclass(name, specs, slots=True, eq=False)
    cls.__module__ = __name__
    cls.__idl_name__ = f"{module}::{name}"  # type: ignore[attr-defined]
    cls.__repo_id__ = f"IDL:{module}/{name}:1.0"  # type: ignore[attr-defined]
    return cls


@cache
def rtcpy_type(idl_name: str) -> type:
    """The rtcpy class of `RTC::TimedLong` (also `RTC/TimedLong`, `IDL:RTC/TimedLong:1.0`, `TimedLong`)."""
    name = _normalise(idl_name)
    module, _, short = name.rpartition("::")
    existing = _PROJECT.get(module, {}).get(short)
    if existing is not None:
        return existing
    if module == "RTC":
        found = getattr(RTC, short, None)
        if isinstance(found, type) and dataclasses.is_dataclass(found):
            return found
        if short in RTC_STRUCTS:
            return _make_struct("RTC", short, RTC_STRUCTS[short])
    raise KeyError(f"unknown IDL type {idl_name!r}")


def _normalise(name: str) -> str:
    """`IDL:RTC/TimedLong:1.0`, `RTC/TimedLong`, `RTC::TimedLong`, `TimedLong` → `RTC::TimedLong`."""
    n = name.strip()
    if n.startswith("IDL:"):
        n = n[4:].rsplit(":", 1)[0]
    n = n.replace("/", "::")
    return n if "::" in n else f"RTC::{n}"


def legacy_types(module: str) -> dict[str, type[LegacyStruct]]:
    """The legacy classes of one IDL module, by name (what `RTC.<name>` / `IIS.<name>` is in a legacy file)."""
    names = list(RTC_STRUCTS) + list(_PROJECT["RTC"]) if module == "RTC" else list(_PROJECT.get(module, {}))
    return {n: legacy_class(rtcpy_type(f"{module}::{n}")) for n in names}


# -- legacy plain objects -------------------------------------------------------------------------------------
class LegacyStruct:
    """Base of the plain objects legacy files see; fields in IDL order, positional or by name."""

    __slots__ = ()
    _fields: tuple[str, ...] = ()
    _defaults: tuple[Callable[[], Any], ...] = ()
    _rtcpy: type = object
    _NP_RepositoryId = ""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        if len(args) > len(self._fields):
            raise TypeError(f"{type(self).__name__} takes {len(self._fields)} fields, got {len(args)}")
        for i, name in enumerate(self._fields):
            if i < len(args):
                value = args[i]
            elif name in kwargs:
                value = kwargs.pop(name)
            else:
                value = self._defaults[i]()
            setattr(self, name, value)
        if kwargs:
            raise TypeError(f"{type(self).__name__} has no field {next(iter(kwargs))!r}; fields: {self._fields}")

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and all(getattr(self, f) == getattr(other, f) for f in self._fields)

    __hash__ = None  # type: ignore[assignment]  # mutable, as omniORB's structs

    def __repr__(self) -> str:
        inner = ", ".join(repr(getattr(self, f)) for f in self._fields)
        return f"{type(self)._NP_RepositoryId.split(':')[1].replace('/', '.')}({inner})"


def _legacy_default(m: Any) -> Callable[[], Any]:
    if isinstance(m, Seq):
        return list
    if m is cdr.String:
        return str
    if m is cdr.Char:
        return lambda: "\0"
    if m is cdr.Boolean:
        return lambda: False
    if isinstance(m, Prim):
        return float if m.dtype[0] == "f" else int
    return legacy_class(m)


@cache
def legacy_class(rtcpy_cls: type) -> type[LegacyStruct]:
    """The plain class legacy code sees for an rtcpy IDL struct."""
    fields = cdr.fields_of(rtcpy_cls)
    idl = cdr.idl_name(rtcpy_cls)
    module, _, short = idl.rpartition("::")
    ns = {
        "__slots__": tuple(n for n, _ in fields),
        "_fields": tuple(n for n, _ in fields),
        "_defaults": tuple(_legacy_default(m) for _, m in fields),
        "_rtcpy": rtcpy_cls,
        "_NP_RepositoryId": getattr(rtcpy_cls, "__repo_id__", f"IDL:{module}/{short}:1.0"),
        "__module__": module,
        "__qualname__": short,
    }
    return type(short, (LegacyStruct,), ns)


# -- rtcpy → legacy -------------------------------------------------------------------------------------------
def to_legacy(value: Any) -> LegacyStruct:
    """A fresh legacy object holding `value` (an rtcpy IDL struct); sequences become lists."""
    convert: Callable[[Any], LegacyStruct] = _to_legacy_fn(type(value))  # type: ignore[arg-type]
    return convert(value)


@cache
def _to_legacy_fn(m: Any) -> Callable[[Any], Any]:
    if isinstance(m, Prim):
        if m is cdr.Char:
            return lambda v: v.decode() if isinstance(v, bytes) else str(v)
        if m is cdr.Boolean:
            return bool
        return float if m.dtype[0] == "f" else int
    if m is cdr.String:
        return str
    if isinstance(m, Seq):
        el = m.element
        if isinstance(el, Prim) and el is not cdr.Char:
            return lambda v: np.asarray(v).tolist()
        if isinstance(el, type) and _flat(el):
            row, each = _from_row_fn(el), _to_legacy_fn(el)
            return lambda v: [row(t) for t in v.tolist()] if isinstance(v, np.ndarray) else [each(x) for x in v]
        item = _to_legacy_fn(el)
        return lambda v: [item(x) for x in v]
    fields = cdr.fields_of(m)
    body = [f"    o.{name} = c{i}(v.{name})" for i, (name, _) in enumerate(fields)]
    return _compiled("v", body, legacy_class(m), [_to_legacy_fn(fm) for _, fm in fields])


def _compiled(arg: str, body: list[str], cls: type, convs: list[Any]) -> Callable[[Any], Any]:
    """A converter built once per type as straight-line code (as dataclasses builds __init__): a datum
    converts without a loop over its fields, which matters for sequences of structs (obstacles)."""
    names = {f"c{i}": c for i, c in enumerate(convs)} | {"new": object.__new__, "cls": cls}
    src = f"def convert({arg}):\n    o = new(cls)\n" + "\n".join(body) + "\n    return o\n"
    exec(src, names)
    return names["convert"]  # type: ignore[no-any-return]


def _flat(cls: type) -> bool:
    try:
        cdr.numpy_dtype(cls)
    except TypeError:
        return False
    return True


@cache
def _from_row_fn(m: Any) -> Callable[[Any], Any]:
    """A legacy object from one row of a structured array (`ndarray.tolist()` gives nested tuples)."""
    fields = cdr.fields_of(m)
    body = [
        f"    o.{name} = c{i}(t[{i}])" if isinstance(fm, type) else f"    o.{name} = t[{i}]"
        for i, (name, fm) in enumerate(fields)
    ]
    convs = [_from_row_fn(fm) if isinstance(fm, type) else None for _, fm in fields]
    return _compiled("t", body, legacy_class(m), convs)


# -- legacy → rtcpy -------------------------------------------------------------------------------------------
def from_legacy(obj: Any, rtcpy_cls: type, where: str = "") -> Any:
    """A fresh rtcpy value of `rtcpy_cls` from a legacy object (DataError names the field when refused)."""
    return _from_legacy_fn(rtcpy_cls)(obj, where or cdr.idl_name(rtcpy_cls))


def _refuse(where: str, value: Any, expected: str) -> DataError:
    shown = repr(value)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return DataError(f"{where}: {shown} is not {expected}")


@cache
def _from_legacy_fn(m: Any) -> Callable[[Any, str], Any]:
    if isinstance(m, Prim):
        return _scalar_fn(m)
    if m is cdr.String:

        def string(v: Any, where: str) -> str:
            if isinstance(v, bytes):
                return v.decode("utf-8", "replace")
            if not isinstance(v, str):
                raise _refuse(where, v, "a string")
            return v

        return string
    if isinstance(m, Seq):
        return _seq_fn(m)
    convs = [(name, _from_legacy_fn(fm)) for name, fm in cdr.fields_of(m)]

    def struct(v: Any, where: str) -> Any:
        values = {}
        for name, conv in convs:
            try:
                field = getattr(v, name)
            except AttributeError:
                raise DataError(f"{where}: {type(v).__name__} has no field {name!r}") from None
            values[name] = conv(field, f"{where}.{name}")
        return m(**values)

    return struct


def _scalar_fn(m: Prim) -> Callable[[Any, str], Any]:
    if m is cdr.Char:

        def char(v: Any, where: str) -> str:
            if isinstance(v, bytes):
                v = v.decode("latin-1")
            if not isinstance(v, str) or len(v) != 1:
                raise _refuse(where, v, "one character")
            return v

        return char
    if m is cdr.Boolean:

        def boolean(v: Any, where: str) -> bool:
            if not isinstance(v, bool | int | np.bool_ | np.integer):
                raise _refuse(where, v, "a boolean")
            return bool(v)

        return boolean
    if m.dtype[0] == "f":

        def real(v: Any, where: str) -> float:
            if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
                raise _refuse(where, v, f"a number ({m.name})")
            f = float(v)
            if math.isnan(f):
                raise DataError(f"{where}: NaN never reaches an output")
            return f

        return real
    info = np.iinfo(m.dtype)

    def integer(v: Any, where: str) -> int:
        if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
            raise _refuse(where, v, f"an integer ({m.name})")
        i = int(v)
        if not info.min <= i <= info.max:
            raise DataError(f"{where}: {i} is outside {m.name} [{info.min}, {info.max}]")
        return i

    return integer


def _seq_fn(m: Seq) -> Callable[[Any, str], Any]:
    el = m.element
    if isinstance(el, Prim) and el is not cdr.Char:
        dtype = np.dtype(el.dtype)

        def numeric(v: Any, where: str) -> np.ndarray:
            if isinstance(v, bytes | bytearray) and dtype.itemsize == 1:
                return np.frombuffer(bytes(v), dtype=dtype).copy()
            if isinstance(v, str) or not hasattr(v, "__len__"):
                raise _refuse(where, v, f"a sequence of {el.name}")
            return _checked(v, dtype, el, where)

        return numeric
    item = _from_legacy_fn(el)
    if isinstance(el, type) and _flat(el):
        return _flat_seq_fn(el)

    def items(v: Any, where: str) -> list[Any]:
        _sequence(v, where, cdr.idl_name(el) if isinstance(el, type) else repr(el))
        return [item(x, f"{where}[{i}]") for i, x in enumerate(v)]

    return items


def _sequence(v: Any, where: str, what: str) -> None:
    if isinstance(v, str | bytes) or not hasattr(v, "__iter__"):
        raise _refuse(where, v, f"a sequence of {what}")


def _checked(values: Any, dtype: np.dtype, el: Prim, where: str) -> np.ndarray:
    """`values` (a list or array of numbers) as a 1-D array of `dtype`, refused as omniORB would refuse it."""
    try:
        raw = np.asarray(values)
    except (ValueError, TypeError):
        raise _refuse(where, values, f"a sequence of {el.name}") from None
    if raw.size == 0:
        return np.zeros(0, dtype=dtype)
    if raw.ndim != 1:
        raise DataError(f"{where}: a sequence of {el.name} is one-dimensional, not of shape {raw.shape}")
    kind = raw.dtype.kind
    if kind not in "biuf":  # strings, None, objects: name the first element that is not a number
        bad = next((x for x in values if isinstance(x, str | bytes) or not isinstance(x, int | float)), values)
        raise _refuse(where, bad, f"a number ({el.name})")
    if dtype.kind == "f":
        out = raw.astype(dtype)
        if np.isnan(out).any():
            raise DataError(f"{where}[{int(np.argmax(np.isnan(out)))}]: NaN never reaches an output")
        return out
    if dtype.kind == "b":
        if kind == "f":
            raise _refuse(where, raw.tolist()[0], "a boolean")
        return raw.astype(dtype)
    if kind == "f":
        bad = next((x for x in raw.tolist() if x != int(x)), raw.tolist()[0]) if np.isfinite(raw).all() else "inf/nan"
        raise _refuse(where, bad, f"an integer ({el.name})")
    info = np.iinfo(dtype)
    lo, hi = int(raw.min()), int(raw.max())
    if lo < info.min or hi > info.max:
        bad = lo if lo < info.min else hi
        raise DataError(f"{where}: {bad} is outside {el.name} [{info.min}, {info.max}]")
    return raw.astype(dtype)


def _leaves(m: Any, prefix: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], Prim]]:
    """The numeric leaves of a flat struct: (("tm", "sec"), ULong), ..."""
    out: list[tuple[tuple[str, ...], Prim]] = []
    for name, fm in cdr.fields_of(m):
        out += _leaves(fm, (*prefix, name)) if isinstance(fm, type) else [((*prefix, name), fm)]
    return out


def _flat_seq_fn(el: type) -> Callable[[Any, str], np.ndarray]:
    """A sequence of a flat struct (obstacles): one column per numeric leaf, checked with numpy at once."""
    dt = cdr.numpy_dtype(el)
    leaves = _leaves(el)

    getters = [(path, prim, operator.attrgetter(".".join(path))) for path, prim in leaves]

    def structs(v: Any, where: str) -> np.ndarray:
        _sequence(v, where, cdr.idl_name(el))
        out = np.zeros(len(v), dtype=dt)
        if not len(v):
            return out
        for path, prim, get in getters:
            label = f"{where}[].{'.'.join(path)}"
            try:
                values = [get(x) for x in v]
            except AttributeError as e:
                raise DataError(f"{label}: an element lacks the field ({e})") from None
            target: Any = out
            for p in path[:-1]:
                target = target[p]
            target[path[-1]] = _checked(values, np.dtype(prim.dtype), prim, label)
        return out

    return structs


