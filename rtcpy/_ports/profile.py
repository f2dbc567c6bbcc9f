"""Connector properties: OpenRTM's names, defaults and meaning, with bounds.

    dataport.dataflow_type            push | pull                       (dataflow)
    dataport.interface_type           a registered transport            (interface)
    dataport.subscription_type        flush | new | periodic            (subscription)
    dataport.publisher.push_rate      (0, 1000] Hz, periodic            (push_rate)
    dataport.publisher.push_policy    all | fifo | skip | new           (push_policy)
    dataport.publisher.skip_count     0 … 10000                         (skip_count)
    dataport.buffer.length            1 … 10000 data                    (buffer_length)
    dataport.buffer.write.full_policy overwrite | do_nothing | block    (full_policy)
    dataport.buffer.write.timeout     0 … 3600 s                        (write_timeout)
    dataport.buffer.read.empty_policy readback | do_nothing | block     (empty_policy)
    dataport.buffer.read.timeout      0 … 3600 s                        (read_timeout)
    dataport.serializer.cdr.endian    little | big, or OpenRTM's list `little,big` (the first is used)
    dataport.serializer.cdr.codeset   ISO-8859-1 | UTF-8 (carried for corba_cdr; any other is refused)
    dataport.allow_dup_connection     YES | NO: a second connector between the same two ports

The short names in parentheses are YAML spellings of the same keys. `dataport.inport.buffer.*` and
`dataport.outport.buffer.*` override the buffer keys for one side (OpenRTM's side overrides): the InPort's
buffer and the OutPort-side queue of the new / periodic publishers. Any other `dataport.*` or `port.*` key that
OpenRTM tools send (`dataport.data_type`, `dataport.corba_cdr.inport_ior`, …) is carried verbatim (`extra`),
bounded in count and size; anything else is refused with the keys that exist.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from .. import cdr
from .._config.params import describe_parameters, param

__all__ = ["BufferPolicy", "ConnectorProfile", "PropertyError"]

MAX_PROPERTIES = 256
MAX_KEY = 256
MAX_VALUE = 8192  # an IOR string is a few hundred to a few thousand characters


class PropertyError(ValueError):
    """A connector property was refused; the message names the key, the value and the bound."""


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


FullPolicy = Literal["overwrite", "do_nothing", "block"]
EmptyPolicy = Literal["readback", "do_nothing", "block"]


class BufferPolicy(_Frozen):
    """One side's buffer: OpenRTM's `dataport.buffer.*`."""

    length: int = param(8, ge=1, le=10000, unit="data", description="buffer length")
    full_policy: FullPolicy = param("overwrite", description="what a write does when the buffer is full")
    write_timeout: float = param(1.0, ge=0, le=3600, unit="s", description="how long a blocked write waits")
    empty_policy: EmptyPolicy = param("readback", description="what a read does when the buffer is empty")
    read_timeout: float = param(1.0, ge=0, le=3600, unit="s", description="how long a blocking read waits")


# OpenRTM key → (attribute, short aliases); buffer keys are relative to `dataport.[inport.|outport.]buffer.`
_TOP: dict[str, tuple[str, tuple[str, ...]]] = {
    "dataport.dataflow_type": ("dataflow_type", ("dataflow_type", "dataflow")),
    "dataport.interface_type": ("interface_type", ("interface_type", "interface")),
    "dataport.subscription_type": ("subscription_type", ("subscription_type", "subscription")),
    "dataport.publisher.push_rate": ("push_rate", ("push_rate",)),
    "dataport.publisher.push_policy": ("push_policy", ("push_policy",)),
    "dataport.publisher.skip_count": ("skip_count", ("skip_count",)),
    "dataport.serializer.cdr.endian": ("endian", ("endian",)),
    "dataport.allow_dup_connection": ("allow_dup_connection", ("allow_dup_connection",)),
}
_BUFFER: dict[str, tuple[str, tuple[str, ...]]] = {
    "length": ("length", ("buffer_length",)),
    "write.full_policy": ("full_policy", ("full_policy", "write_full_policy")),
    "write.timeout": ("write_timeout", ("write_timeout",)),
    "read.empty_policy": ("empty_policy", ("empty_policy", "read_empty_policy")),
    "read.timeout": ("read_timeout", ("read_timeout",)),
}
_CARRIED_PREFIXES = ("dataport.", "port.")
# keys OpenRTM peers and rtshell put in connector profiles (openrtm-wire.md §5), carried without a typo check
_OPENRTM_CARRIED = frozenset(
    {"dataport.data_type", "dataport.marshaling_type", "dataport.marshaling_types", "dataport.io_mode",
     "dataport.fan_in", "dataport.fan_out", "port.port_type", "port.connection.strictness"}
)  # fmt: skip
_OPENRTM_CARRIED_PREFIXES = (
    "dataport.corba_cdr.",
    "dataport.inport.",
    "dataport.outport.",
    "dataport.interface_option.",
    "dataport.serializer.",
)


def _short_names() -> dict[str, tuple[str, str]]:
    """short alias → ("top" | "buffer", attribute)"""
    out: dict[str, tuple[str, str]] = {}
    for attr, aliases in _TOP.values():
        for a in aliases:
            out[a] = ("top", attr)
    for attr, aliases in _BUFFER.values():
        for a in aliases:
            out[a] = ("buffer", attr)
    return out


_SHORT = _short_names()
_LONG_KEYS = [*_TOP] + [f"dataport.{side}buffer.{k}" for side in ("", "inport.", "outport.") for k in _BUFFER]


class ConnectorProfile(_Frozen):
    """The validated properties of one connector (module docstring). `inport` / `outport` are the buffer
    policies of each side after the side overrides; `extra` holds the carried keys."""

    dataflow_type: Literal["push", "pull"] = param("push", description="who moves the data")
    interface_type: str = param("in_process", max_length=64, description="the transport (registered name)")
    subscription_type: Literal["flush", "new", "periodic"] = param("flush", description="when a write is sent")
    push_rate: float = param(100.0, gt=0, le=1000, unit="Hz", description="rate of the periodic publisher")
    push_policy: Literal["all", "fifo", "skip", "new"] = param("new", description="what a publisher sends")
    skip_count: int = param(0, ge=0, le=10000, description="data passed over between two sent (skip)")
    endian: Literal["little", "big"] = param("little", description="CDR byte order on the wire")
    allow_dup_connection: bool = param(False, description="allow a second connector between the same ports")
    inport: BufferPolicy = BufferPolicy()
    outport: BufferPolicy = BufferPolicy()
    extra: dict[str, str] = {}

    # The InPort side's buffer is what OpenRTM's `dataport.buffer.*` is about: shortcuts for it.
    @property
    def buffer_length(self) -> int:
        return self.inport.length

    @property
    def full_policy(self) -> str:
        return self.inport.full_policy

    @property
    def empty_policy(self) -> str:
        return self.inport.empty_policy

    @property
    def write_timeout(self) -> float:
        return self.inport.write_timeout

    @property
    def read_timeout(self) -> float:
        return self.inport.read_timeout

    @staticmethod
    def known_keys() -> list[str]:
        """Every property name rtcpy interprets: OpenRTM's long names, then the short YAML spellings."""
        longs = list(_TOP) + [f"dataport.buffer.{k}" for k in _BUFFER]
        return longs + sorted(_SHORT)

    @classmethod
    def from_properties(cls, props: Mapping[str, Any] | None = None, **short: Any) -> ConnectorProfile:
        """Validate OpenRTM-named or short properties (module docstring); PropertyError names the problem."""
        items = dict(props or {})
        items.update(short)
        if len(items) > MAX_PROPERTIES:
            raise PropertyError(f"{len(items)} connector properties: at most {MAX_PROPERTIES}")
        top: dict[str, Any] = {}
        common: dict[str, Any] = {}
        sides: dict[str, dict[str, Any]] = {"inport": {}, "outport": {}}
        extra: dict[str, str] = {}
        for key, raw in items.items():
            key = str(key)
            if len(key) > MAX_KEY:
                raise PropertyError(f"connector property key of {len(key)} characters: at most {MAX_KEY}")
            value = raw if isinstance(raw, bool | int | float) else str(raw)
            if isinstance(value, str) and len(value) > MAX_VALUE:
                raise PropertyError(f"{key}: value of {len(value)} characters: at most {MAX_VALUE}")
            where, attr = _locate(key)
            if where == "top":
                top[attr] = _prepare(attr, value)
            elif where == "buffer":
                common[attr] = _prepare(attr, value)
            elif where in ("inport", "outport"):
                sides[where][attr] = _prepare(attr, value)
            else:
                if key == cdr.CODE_SET_KEY:  # carried, but only a code set the codec speaks (at check too)
                    try:
                        cdr.code_set_named(raw)
                    except ValueError as e:
                        raise PropertyError(str(e)) from None
                extra[key] = str(raw)
        try:
            return cls(
                **top,
                inport=BufferPolicy(**{**common, **sides["inport"]}),
                outport=BufferPolicy(**{**common, **sides["outport"]}),
                extra=extra,
            )
        except ValidationError as e:
            raise PropertyError(_explain(e, items)) from None

    def properties(self) -> dict[str, Any]:
        """The profile as OpenRTM property names (effective values), then the carried keys."""
        out: dict[str, Any] = {}
        for long, (attr, _) in _TOP.items():
            v = getattr(self, attr)
            out[long] = ("YES" if v else "NO") if isinstance(v, bool) else v
        for key, (attr, _) in _BUFFER.items():
            out[f"dataport.buffer.{key}"] = getattr(self.inport, attr)
            if getattr(self.outport, attr) != getattr(self.inport, attr):
                out[f"dataport.outport.buffer.{key}"] = getattr(self.outport, attr)
        out.update(self.extra)
        return out

    @classmethod
    def describe(cls) -> list[dict[str, Any]]:
        """Every property with its default, bounds and meaning (for `rtcpy describe`)."""
        rows = [p.as_dict() | {"name": long} for long, p in zip(_TOP, _top_infos(), strict=True)]
        for key, info in zip(_BUFFER, describe_parameters(BufferPolicy), strict=True):
            rows.append(info.as_dict() | {"name": f"dataport.buffer.{key}"})
        return rows


def _top_infos() -> list[Any]:
    infos = {p.name: p for p in describe_parameters(ConnectorProfile)}
    return [infos[attr] for attr, _ in _TOP.values()]


def _locate(key: str) -> tuple[str, str]:
    if key in _TOP:
        return "top", _TOP[key][0]
    if key in _SHORT:
        return _SHORT[key]
    for side in ("", "inport.", "outport."):
        prefix = f"dataport.{side}buffer."
        if key.startswith(prefix) and key[len(prefix) :] in _BUFFER:
            return (side.rstrip(".") or "buffer"), _BUFFER[key[len(prefix) :]][0]
    if key.startswith(_CARRIED_PREFIXES):
        if key in _OPENRTM_CARRIED or key.startswith(_OPENRTM_CARRIED_PREFIXES):
            return "extra", key
        close = difflib.get_close_matches(key, _LONG_KEYS, n=1, cutoff=0.9)
        if close:  # a typo of a key rtcpy knows would otherwise be carried, unused, in silence
            raise PropertyError(f"unknown connector property {key!r}: did you mean {close[0]!r}?")
        return "extra", key
    raise PropertyError(
        f"unknown connector property {key!r}; known: {', '.join([*_TOP, 'dataport.buffer.*'])} "
        f"(or short: {', '.join(sorted(_SHORT))}); other dataport.* keys are carried as they are"
    )


_CHOICE_ATTRS = {"dataflow_type", "subscription_type", "push_policy", "full_policy", "empty_policy", "endian"}


def _prepare(attr: str, value: Any) -> Any:
    """OpenRTM's textual forms: choices case-insensitive, `little,big` lists, YES/NO booleans."""
    if attr == "allow_dup_connection" and isinstance(value, str):
        text = value.strip().upper()
        if text in ("YES", "TRUE", "ON", "1"):
            return True
        if text in ("NO", "FALSE", "OFF", "0", ""):
            return False
        return value
    if attr in _CHOICE_ATTRS and isinstance(value, str):
        text = value.strip().lower()
        return text.split(",")[0].strip() if attr == "endian" else text
    if isinstance(value, str):
        return value.strip()
    return value


def _explain(e: ValidationError, items: Mapping[str, Any]) -> str:
    problems = []
    for err in e.errors():
        loc = [str(p) for p in err["loc"]]
        attr = loc[-1] if loc else "?"
        key = next((k for k in items if _matches(k, loc)), attr)
        problems.append(f"{key}: {items.get(key, err.get('input'))!r}: {err['msg']}")
    return "; ".join(problems)


def _matches(key: str, loc: list[str]) -> bool:
    try:
        where, attr = _locate(key)
    except PropertyError:
        return False
    if not loc or attr != loc[-1]:
        return False
    return where == "top" or len(loc) == 1 or where in ("buffer", loc[0])
