"""Parameters with bounds, a unit and a description (as ROS 2's ParameterDescriptor), on pydantic.

    class Config(ConfigModel):
        acceleration: float = param(0.1, gt=0, le=10, unit="m/s²", description="deceleration used to stop")

`ConfigModel` refuses unknown names, NaN everywhere, and ±inf unless a parameter says `allow_inf=True`. The
bounds are pydantic's (`ge`, `gt`, `le`, `lt`, `max_length`), so a refused value names the bound. The same
bounds give OpenRTM's `__constraints__` text (`0<x<=10`) that `rtcpy conf … describe`, `rtcpy describe` and
rtshell show (`constraint_text`).
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass
from typing import Any

import annotated_types
from pydantic import BaseModel, ConfigDict, Field, field_validator

__all__ = ["ConfigModel", "ParameterInfo", "describe_parameters", "param"]


def param(
    default: Any,
    *,
    description: str,
    unit: str = "",
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    max_length: int | None = None,
    allow_inf: bool = False,
) -> Any:
    """A configuration parameter: default, bounds, unit and one-line description (module docstring)."""
    extra: dict[str, Any] = {"unit": unit}
    return Field(
        default,
        description=description,
        ge=ge,
        gt=gt,
        le=le,
        lt=lt,
        max_length=max_length,
        allow_inf_nan=True if allow_inf else None,
        json_schema_extra=extra,
    )


def _has_nan(v: Any) -> bool:
    if isinstance(v, float):
        return math.isnan(v)
    if isinstance(v, list | tuple):
        return any(_has_nan(x) for x in v)
    return False


class ConfigModel(BaseModel):
    """Base of every component's `Config`: unknown names refused, values immutable, floats finite (NaN is
    refused even where a parameter allows ±inf)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @field_validator("*", mode="after")
    @classmethod
    def _no_nan(cls, value: Any) -> Any:
        """Per field, so the refusal names the parameter (its `loc`), as the bound checks do."""
        if _has_nan(value):
            raise ValueError("NaN is not a value")
        return value


@dataclass(frozen=True)
class ParameterInfo:
    """What `describe` shows of one parameter."""

    name: str
    type: str
    default: Any
    unit: str
    description: str
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    max_length: int | None = None
    choices: tuple[str, ...] | None = None
    allow_inf: bool = False

    @property
    def constraint(self) -> str:
        """OpenRTM's `__constraints__` spelling of the bounds (`0<x<=10`, `x>=0`, `(a,b)`), or ''."""
        if self.choices:
            return "(" + ",".join(self.choices) + ")"
        lo = f"{_num(self.ge)}<=" if self.ge is not None else f"{_num(self.gt)}<" if self.gt is not None else ""
        hi = f"<={_num(self.le)}" if self.le is not None else f"<{_num(self.lt)}" if self.lt is not None else ""
        return f"{lo}x{hi}" if lo or hi else ""

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "type": self.type,
            "default": self.default,
            "unit": self.unit,
            "description": self.description,
            "constraint": self.constraint,
        }


def _num(v: float | None) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _type_name(annotation: Any) -> str:
    origin = typing.get_origin(annotation)
    if origin is typing.Literal:
        return "string"
    if origin in (list, tuple):
        args = typing.get_args(annotation)
        return f"list[{_type_name(args[0]) if args else 'any'}]"
    return {float: "double", int: "int", str: "string", bool: "boolean"}.get(annotation, str(annotation))


def describe_parameters(model: type[BaseModel]) -> list[ParameterInfo]:
    """Every parameter of a Config model, with its bounds, unit and description."""
    out = []
    for name, f in model.model_fields.items():
        bounds: dict[str, Any] = {}
        for m in f.metadata:
            for key, cls in (
                ("ge", annotated_types.Ge),
                ("gt", annotated_types.Gt),
                ("le", annotated_types.Le),
                ("lt", annotated_types.Lt),
                ("max_length", annotated_types.MaxLen),
            ):
                if isinstance(m, cls):
                    bounds[key] = getattr(m, key)
        extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
        choices = None
        if typing.get_origin(f.annotation) is typing.Literal:
            choices = tuple(str(a) for a in typing.get_args(f.annotation))
        out.append(
            ParameterInfo(
                name=name,
                type=_type_name(f.annotation),
                default=f.default,
                unit=str(extra.get("unit", "")),
                description=f.description or "",
                choices=choices,
                allow_inf=any(getattr(m, "allow_inf_nan", False) for m in f.metadata),
                **bounds,
            )
        )
    return out
