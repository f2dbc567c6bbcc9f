"""Helpers shared by the IDL modules: the decorators that make a class an IDL struct or service interface and
record it in the type registry (`rtcpy_idl.registry`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypeVar, dataclass_transform

from . import registry

T = TypeVar("T")


@dataclass_transform(eq_default=False, field_specifiers=(field,))
def idl_struct(idl_name: str, idl_file: str) -> Callable[[type[T]], type[T]]:
    """Make `cls` a slotted dataclass with its IDL name (``RTC::TimedLongSeq``) and repository id, declared in
    `idl_file` (OpenRTM's ``BasicDataType.idl``, or one of ours in ``idl_types/idl/``)."""

    def wrap(cls: type[T]) -> type[T]:
        cls = dataclass(slots=True, eq=False)(cls)
        info = registry.register(cls, idl_name, idl_file)
        cls.__idl_name__ = idl_name  # type: ignore[attr-defined]
        cls.__repo_id__ = info.repo_id  # type: ignore[attr-defined]
        return cls

    return wrap


def idl_interface(protocol: type, idl_name: str, idl_file: str) -> None:
    """Record a service interface (a `typing.Protocol` whose methods return ``Annotated[..., marker]``).

    The protocol itself is left untouched: an attribute set on it would become a member that every
    implementation must have for `isinstance` to pass.
    """
    registry.operations(protocol)  # fail at import on an operation without an IDL return type
    registry.register(protocol, idl_name, idl_file, kind="interface")
