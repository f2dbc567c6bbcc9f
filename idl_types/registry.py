"""One source of truth for types: repository id ↔ Python class ↔ IDL declaration.

Every IDL struct (`idl_struct`) and service interface (`idl_interface`) registers itself here when its module is
imported, with the IDL file that declares it: OpenRTM's own file for OpenRTM's types (``BasicDataType.idl``,
``ExtendedDataTypes.idl``, found beside OpenRTM or in rtctree-aist), ours in ``idl_types/idl/`` for the rest.
The Python class is the source; `TypeInfo.idl` renders its declaration from the class fields, and a test
checks every declaration of the `.idl` files field by field against its class (`tests/test_idl_types.py`).

Repository ids are OpenRTM's: data types carry no ``#pragma prefix`` (``IDL:RTC/TimedLong:1.0``,
``IDL:IIS/TimedVelocity2D:1.0``), as in OpenRTM's data-type IDL and the 2011 platform's.

    >>> from rtcpy_idl import registry
    >>> registry.by_repo_id("IDL:RTC/TimedLong:1.0").cls
    <class 'rtcpy_idl.rtc.TimedLong'>
"""

from __future__ import annotations

import typing
from dataclasses import dataclass
from typing import Any, Literal

from rtcpy import cdr

__all__ = ["TypeInfo", "by_class", "by_name", "by_repo_id", "entries", "idl_type_name", "register", "repo_id_of"]

Kind = Literal["struct", "interface"]

#: OpenRTM's own data-type IDL files: a type declared there has a Python class here and no IDL of ours.
OPENRTM_FILES = frozenset({"BasicDataType.idl", "ExtendedDataTypes.idl", "InterfaceDataTypes.idl"})


@dataclass(frozen=True)
class TypeInfo:
    """What the registry knows of one type."""

    cls: type
    kind: Kind
    idl_name: str  # scoped IDL name: "RTC::TimedLong"
    repo_id: str  # "IDL:RTC/TimedLong:1.0"
    idl_file: str  # the file that declares it: "BasicDataType.idl" (OpenRTM's) or "Obstacles.idl" (ours)

    @property
    def module(self) -> str:
        """The IDL module ("RTC"), or "" for a declaration at global scope."""
        return self.idl_name.rpartition("::")[0]

    @property
    def name(self) -> str:
        """The unscoped name ("TimedLong")."""
        return self.idl_name.rpartition("::")[2]

    @property
    def openrtm(self) -> bool:
        """True when OpenRTM's own IDL declares the type (we only give it a Python class)."""
        return self.idl_file in OPENRTM_FILES

    @property
    def idl(self) -> str:
        """The IDL declaration, rendered from the class, with scoped type names.

        ``struct TimedLong { RTC::Time tm; long data; };``
        """
        if self.kind == "struct":
            body = " ".join(f"{idl_type_name(m)} {name};" for name, m in cdr.fields_of(self.cls))
            decl = f"struct {self.name} {{ {body} }};"
        else:
            ops = " ".join(f"{idl_type_name(ret)} {op}();" for op, ret in operations(self.cls))
            decl = f"interface {self.name} {{ {ops} }};"
        return f"module {self.module} {{ {decl} }};" if self.module else decl


_BY_REPO_ID: dict[str, TypeInfo] = {}
_BY_CLASS: dict[type, TypeInfo] = {}


def repo_id_of(idl_name: str) -> str:
    """The repository id of a scoped IDL name declared with no prefix: ``RTC::Time`` → ``IDL:RTC/Time:1.0``."""
    return f"IDL:{idl_name.replace('::', '/')}:1.0"


def register(cls: type, idl_name: str, idl_file: str, kind: Kind = "struct") -> TypeInfo:
    """Record `cls` as the Python class of `idl_name`; refuses a second class for the same repository id."""
    info = TypeInfo(cls, kind, idl_name, repo_id_of(idl_name), idl_file)
    old = _BY_REPO_ID.get(info.repo_id)
    if old is not None and (old.cls.__module__, old.cls.__qualname__) != (cls.__module__, cls.__qualname__):
        raise TypeError(
            f"{info.repo_id} is already the type of {old.cls.__module__}.{old.cls.__qualname__}; "
            f"{cls.__module__}.{cls.__qualname__} cannot claim it too"
        )
    if old is not None:  # the same class again (a module reloaded): the new object replaces the old
        _BY_CLASS.pop(old.cls, None)
    _BY_REPO_ID[info.repo_id] = info
    _BY_CLASS[cls] = info
    return info


def by_repo_id(repo_id: str) -> TypeInfo:
    """The type of a repository id (``IDL:RTC/TimedLong:1.0``); KeyError naming the id if none is known."""
    try:
        return _BY_REPO_ID[repo_id]
    except KeyError:
        raise KeyError(f"no rtcpy type has the repository id {repo_id!r}") from None


def by_name(idl_name: str) -> TypeInfo:
    """The type of a scoped IDL name (``RTC::TimedLong``)."""
    return by_repo_id(repo_id_of(idl_name))


def by_class(cls: type) -> TypeInfo:
    """The registry entry of a Python class."""
    try:
        return _BY_CLASS[cls]
    except KeyError:
        raise KeyError(f"{cls.__module__}.{cls.__qualname__} is not a registered IDL type") from None


def entries() -> tuple[TypeInfo, ...]:
    """Every registered type, in registration order (a struct after the structs it contains)."""
    return tuple(_BY_REPO_ID.values())


def idl_type_name(m: Any) -> str:
    """The IDL spelling of a field marker: ``long``, ``string``, ``sequence<double>``, ``RTC::Time``."""
    if isinstance(m, cdr.Seq):
        return f"sequence<{idl_type_name(m.element)}>"
    if cdr.is_struct(m):
        return by_class(m).idl_name
    return repr(m)


def operations(protocol: type) -> tuple[tuple[str, Any], ...]:
    """The (operation, return marker) pairs of a service interface: its methods whose return type is
    ``Annotated[..., marker]``, in declaration order. Operations take no arguments so far (LRFInfo)."""
    ops = []
    for name, fn in vars(protocol).items():
        if name.startswith("_") or not callable(fn):
            continue
        hint = typing.get_type_hints(fn, include_extras=True).get("return")
        if typing.get_origin(hint) is not typing.Annotated:
            raise TypeError(f"{protocol.__qualname__}.{name} returns {hint!r}: annotate it Annotated[..., marker]")
        ops.append((name, typing.get_args(hint)[1]))
    return tuple(ops)
