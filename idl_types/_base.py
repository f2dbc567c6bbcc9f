"""Helpers shared by the IDL modules: one decorator that makes a dataclass an IDL struct."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar, dataclass_transform

T = TypeVar("T")


@dataclass_transform(eq_default=False, field_specifiers=(field,))
def idl_struct(idl_name: str) -> Callable[[type[T]], type[T]]:
    """Make `cls` a slotted dataclass with its IDL name (``RTC::TimedLongSeq``) and repository id."""

    def wrap(cls: type[T]) -> type[T]:
        cls = dataclass(slots=True, eq=False)(cls)
        module, _, name = idl_name.rpartition("::")
        cls.__idl_name__ = idl_name  # type: ignore[attr-defined]
        cls.__repo_id__ = f"IDL:{module.replace('::', '/')}/{name}:1.0"  # type: ignore[attr-defined]
        return cls

    return wrap
