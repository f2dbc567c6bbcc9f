"""The declaration mechanism shared by data ports and service ports.

A port is declared as a class attribute of a component (`inp = InPort(T)`); each component instance binds
its own copy (`bind`), kept in `component._ports`, which attribute access on the instance returns."""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING, Self, overload

if TYPE_CHECKING:
    from .._core.component import DataFlowComponent


class Declared:
    name: str
    owner: DataFlowComponent | None

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, objtype: type | None = None) -> Self: ...
    @overload
    def __get__(self, obj: object, objtype: type | None = None) -> Self: ...
    def __get__(self, obj: object | None, objtype: type | None = None) -> Self:
        if obj is None:
            return self
        return obj._ports[self.name]  # type: ignore[attr-defined, no-any-return]

    def bind(self, owner: DataFlowComponent) -> Self:
        """This declaration's port for one component instance (override `_bound` to reset per-instance state)."""
        port = copy.copy(self)
        port.owner = owner
        port._bound()
        return port

    def _bound(self) -> None:
        pass

    @property
    def full_name(self) -> str:
        return f"{self.owner.instance_name if self.owner else '?'}.{self.name}"

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.full_name}>"
