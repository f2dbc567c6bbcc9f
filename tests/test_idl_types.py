"""One source of truth for types: the registry (repository id ↔ class ↔ IDL), and every IDL declaration checked
against its class field by field with omniidl's own front end, beside OpenRTM's IDL."""

from __future__ import annotations

import functools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import pytest

import rtcpy_idl
from rtcpy import cdr
from rtcpy_idl import IIS, RTC, LRFInfo, registry
from rtcpy_idl._base import idl_struct

from .conftest import require_corba

DUMP_BACKEND_DIR = Path(__file__).resolve().parent / "corba"


# --- the registry (no omniORB needed) -----------------------------------------------------------------------


def test_by_repo_id_gives_class_and_idl() -> None:
    info = registry.by_repo_id("IDL:RTC/TimedLong:1.0")
    assert info.cls is RTC.TimedLong
    assert info.idl == "module RTC { struct TimedLong { RTC::Time tm; long data; }; };"
    assert info.idl_file == "BasicDataType.idl" and info.openrtm
    assert registry.by_class(IIS.TimedState).repo_id == "IDL:IIS/TimedState:1.0"
    assert registry.by_name("RTC::TimedObstacles").cls is RTC.TimedObstacles
    assert not registry.by_name("RTC::TimedObstacles").openrtm


def test_repository_ids_carry_no_prefix() -> None:
    ids = {e.repo_id for e in registry.entries() if e.cls.__module__.startswith("rtcpy_idl.")}
    assert "IDL:RTC/Time:1.0" in ids and "IDL:IIS/TimedVelocity2D:1.0" in ids and "IDL:LRFInfo:1.0" in ids
    for i in ids:  # no "omg.org/" or "openrtm.aist.go.jp/" before the module
        assert re.fullmatch(r"IDL:[A-Za-z_]\w*(/[A-Za-z_]\w*)*:1\.0", i), i
    for e in registry.entries():
        if e.kind == "struct":
            assert e.cls.__repo_id__ == e.repo_id  # the class attribute and the registry agree


def test_interface_is_registered_without_touching_the_protocol() -> None:
    info = registry.by_class(LRFInfo)
    assert info.kind == "interface"
    ops = "short getTotalScanPoints(); double getResolution(); double getOffsetFOV();"
    assert info.idl == f"interface LRFInfo {{ {ops} }};"

    class Impl:  # an implementation needs the operations only, not registry attributes
        def getTotalScanPoints(self) -> int:
            return 1

        def getResolution(self) -> float:
            return 0.1

        def getOffsetFOV(self) -> float:
            return 0.0

    assert isinstance(Impl(), LRFInfo)


def test_unknown_ids_are_named() -> None:
    with pytest.raises(KeyError, match="IDL:RTC/NoSuch:1.0"):
        registry.by_repo_id("IDL:RTC/NoSuch:1.0")


def test_a_second_class_cannot_claim_a_repository_id() -> None:
    with pytest.raises(TypeError, match="IDL:RTC/TimedLong:1.0 is already the type of rtcpy_idl.rtc.TimedLong"):

        @idl_struct("RTC::TimedLong", "Mine.idl")
        class TimedLong:
            data: Annotated[int, cdr.Long] = 0


def test_user_types_register_too() -> None:
    @idl_struct("Demo::Reading", "Demo.idl")
    class Reading:
        value: Annotated[float, cdr.Double] = 0.0
        tm: RTC.Time = RTC.Time()

    assert registry.by_repo_id("IDL:Demo/Reading:1.0").cls is Reading
    assert registry.by_class(Reading).idl == "module Demo { struct Reading { double value; RTC::Time tm; }; };"


# --- the IDL files against the classes (omniidl's front end) ------------------------------------------------


def _dump_type(m: Any) -> Any:
    """A field marker in idl_dump's notation."""
    if isinstance(m, cdr.Seq):
        return ["sequence", _dump_type(m.element)]
    if cdr.is_struct(m):
        return ["struct", m.__repo_id__]
    return "string" if m is cdr.String else m.name


@functools.cache
def _declarations(*idl_files: str) -> list[dict[str, Any]]:
    """What omniidl's front end parses from `idl_files` (and everything they include)."""
    require_corba()
    from rtcpy.corba import idl

    out = idl.run_omniidl([f"-p{DUMP_BACKEND_DIR}", "-bidl_dump", *idl_files], cwd=DUMP_BACKEND_DIR)
    return json.loads(out)


def _all_declarations() -> dict[str, dict[str, Any]]:
    from rtcpy.corba import idl

    decls: dict[str, dict[str, Any]] = {}
    for f in idl.our_idl_files():
        for d in _declarations(str(f)):
            decls.setdefault(d.get("repo_id", d["name"]), d)
    return decls


def _our_entries() -> list[registry.TypeInfo]:
    return [e for e in registry.entries() if e.cls.__module__.startswith("rtcpy_idl.")]


def test_every_class_matches_its_idl_declaration_field_by_field() -> None:
    decls = _all_declarations()
    checked = 0
    for e in _our_entries():
        d = decls.get(e.repo_id)
        assert d is not None, f"{e.idl_name} ({e.repo_id}) is declared in no IDL file idl_types/idl/ reaches"
        assert d["file"] == e.idl_file, f"{e.idl_name} is declared in {d['file']}, the class says {e.idl_file}"
        assert d["name"] == e.idl_name
        if e.kind == "struct":
            fields = [[name, _dump_type(m)] for name, m in cdr.fields_of(e.cls)]
            assert fields == d["members"], f"{e.idl_name}: class {fields} != IDL {d['members']}"
        else:
            ops = [[op, _dump_type(ret), []] for op, ret in registry.operations(e.cls)]
            assert ops == d["operations"], f"{e.idl_name}: class {ops} != IDL {d['operations']}"
        checked += 1
    assert checked == len(_our_entries()) >= 26


def test_every_declaration_of_our_idl_files_has_its_class() -> None:
    from rtcpy.corba import idl

    ours = {f.name for f in idl.our_idl_files()}
    declared = [d for d in _all_declarations().values() if d["file"] in ours]
    assert {d["file"] for d in declared} == ours - {"BasicDataTypes.idl"}  # that one declares nothing itself
    for d in declared:
        if d["kind"] == "typedef":  # a name for a sequence of one of our structs (TimedObstacleSeq)
            assert d["type"][0] == "sequence" and registry.by_repo_id(d["type"][1][1])
            continue
        assert d["kind"] in ("struct", "interface"), d
        assert registry.by_repo_id(d["repo_id"]).idl_file == d["file"]


def test_our_idl_compiles_together_with_openrtms(tmp_path: Path) -> None:
    """The defect of issue 8 §5: BasicDataTypes.idl redefined RTC::Time and OpenRTM's structs, so it could not be
    compiled beside OpenRTM's IDL. Every file of ours and every file rtctree's stubs come from, in one unit, in
    both orders."""
    require_corba()
    from rtcpy.corba import idl

    # OpenRTM.idl includes RTC.idl, which includes SDOPackage.idl; those two have no include guard in OpenRTM
    # (a second #include of either clashes with itself), so each is reached once
    openrtm = ["OpenRTM.idl", "DataPort.idl", "BasicDataType.idl", "ExtendedDataTypes.idl", "InterfaceDataTypes.idl",
               "SDOPackage.idl"]
    ours = [f.name for f in idl.our_idl_files()]
    for name, order in (("ours_first", ours + openrtm), ("openrtm_first", openrtm + ours)):
        unit = tmp_path / f"{name}.idl"
        unit.write_text("".join(f'#include "{f}"\n' for f in order))
        decls = json.loads(
            idl.run_omniidl([f"-p{DUMP_BACKEND_DIR}", "-bidl_dump", str(unit)], cwd=DUMP_BACKEND_DIR)
        )
        names = [d["name"] for d in decls if d["kind"] in ("struct", "typedef", "interface")]  # not forward ones
        assert len(names) == len(set(names)), "a declaration appears twice"
        for e in _our_entries():
            assert e.idl_name in names
        assert "RTC::RTObject" in names and "OpenRTM::InPortCdr" in names


def test_idl_types_classes_are_the_registered_ones() -> None:
    # the public modules expose exactly the registered classes (no second definition of a type)
    for e in _our_entries():
        module = {"RTC": rtcpy_idl.RTC, "IIS": rtcpy_idl.IIS}.get(e.module)
        if module is not None:
            assert getattr(module, e.name) is e.cls


@dataclass
class _Unregistered:
    x: Annotated[int, cdr.Long] = 0


def test_idl_text_of_an_unregistered_struct_field_is_refused() -> None:
    @idl_struct("Demo::Holder", "Demo.idl")
    class Holder:
        inner: _Unregistered

    with pytest.raises(KeyError, match="_Unregistered is not a registered IDL type"):
        _ = registry.by_class(Holder).idl
