"""The CORBA stubs, and conversion between rtcpy_idl' dataclasses and omniORB's stub values.

- OpenRTM's interfaces and data types (``RTC``, ``SDOPackage``, ``OpenRTM`` and their ``__POA`` skeletons) are
  the stubs rtctree-aist ships, generated from OpenRTM's IDL: the same classes rtshell uses, so every repository
  id and signature is OpenRTM's (``IDL:omg.org/RTC/RTObject:1.0``, ``IDL:OpenRTM/InPortCdr:1.0``, ...).
- rtcpy_idl' own IDL (``idl_types/idl/``) is compiled with omniidl at first use into the package
  ``rtcpy.corba._idl`` (about 0.2 s, once per process), its includes of OpenRTM's files bound to rtctree's stubs.
  The files are generated in a private temporary directory, imported, and the directory removed.

`to_stub` / `from_stub` convert values field by field, guided by the dataclass; `stub_class` and `typecode`
find omniORB's class and TypeCode of a repository id.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import tempfile
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from rtcpy import cdr

from ._omniorb import omniorb, rtc_stubs
from .idl import generate_python, our_idl_files

PACKAGE = "rtcpy.corba._idl"


@functools.cache
def openrtm() -> SimpleNamespace:
    """OpenRTM's stub modules: ``RTC``, ``SDOPackage``, ``OpenRTM``, ``RTM`` and their ``*__POA``."""
    rtc_stubs()
    names = ("RTC", "SDOPackage", "OpenRTM", "RTM")
    mods = {n: importlib.import_module(f"rtctree.rtc.{n}") for n in names}
    mods |= {f"{n}__POA": importlib.import_module(f"rtctree.rtc.{n}__POA") for n in names}
    return SimpleNamespace(**mods)


@functools.cache
def ours() -> SimpleNamespace:
    """rtcpy_idl' stub modules: ``IIS``, ``RTC`` (the obstacle types only), ``LRFInfo`` (the interface class)
    and ``LRFInfo__POA`` (its skeleton), plus the module objects by IDL module name in ``modules``."""
    openrtm()
    pkg = importlib.import_module(PACKAGE)
    with tempfile.TemporaryDirectory(prefix="rtcpy-idl-") as tmp:
        generate_python(our_idl_files(), Path(tmp), PACKAGE)
        generated = Path(tmp, *PACKAGE.split("."))
        pkg.__path__.append(str(generated))
        try:
            importlib.invalidate_caches()
            names = sorted(p.stem if p.is_file() else p.name for p in generated.iterdir() if p.name != "__init__.py")
            modules = {n: importlib.import_module(f"{PACKAGE}.{n}") for n in names if not n.startswith("__")}
        finally:
            pkg.__path__.remove(str(generated))
    glob, glob_poa = modules["_GlobalIDL"], modules["_GlobalIDL__POA"]
    return SimpleNamespace(
        IIS=modules["IIS"],
        IIS__POA=modules["IIS__POA"],
        RTC=modules["RTC"],
        RTC__POA=modules["RTC__POA"],
        LRFInfo=glob.LRFInfo,
        LRFInfo__POA=glob_poa.LRFInfo,
        modules=modules,
    )


def typecode(repo_id: str) -> Any:
    """omniORB's TypeCode of a repository id (stubs loaded first); KeyError if no stub declares it."""
    ours()
    tc = omniorb().findTypeCode(repo_id)
    if tc is None:
        raise KeyError(f"no CORBA stub declares {repo_id!r}")
    return tc


def stub_class(repo_id: str) -> type:
    """omniORB's Python class of an IDL struct."""
    ours()
    omni = omniorb()
    desc = omni.findType(repo_id)
    if desc is None or desc[0] != omni.tcInternal.tv_struct:
        raise KeyError(f"no CORBA stub declares the struct {repo_id!r}")
    cls: type = desc[1]
    return cls


def to_stub(value: Any) -> Any:
    """An rtcpy_idl struct value as omniORB's stub value (the same fields, omniORB's Python mapping)."""
    return _to(type(value), value)


def from_stub(cls: type, obj: Any) -> Any:
    """omniORB's stub value of an IDL struct as the rtcpy_idl dataclass `cls`."""
    return _from(cls, obj)


def _to(m: Any, v: Any) -> Any:
    if isinstance(m, cdr.Prim):
        if m is cdr.Char:
            return v
        if m is cdr.Boolean:
            return bool(v)
        return float(v) if m in (cdr.Float, cdr.Double) else int(v)
    if m is cdr.String:
        return v
    if isinstance(m, cdr.Seq):
        el = m.element
        if el is cdr.Octet:
            return bytes(np.asarray(v, dtype="u1"))
        if isinstance(el, cdr.Prim) and el is not cdr.Char:
            return np.asarray(v).tolist()
        return [_to(el, item) for item in v]
    if isinstance(v, np.void):  # a row of a structured array
        values = [_to(fm, v[name].item() if isinstance(fm, cdr.Prim) else v[name]) for name, fm in cdr.fields_of(m)]
    else:
        values = [_to(fm, getattr(v, name)) for name, fm in cdr.fields_of(m)]
    return stub_class(m.__repo_id__)(*values)


def _from(m: Any, v: Any) -> Any:
    if isinstance(m, cdr.Prim) or m is cdr.String:
        return v
    if isinstance(m, cdr.Seq):
        el = m.element
        if el is cdr.Octet:
            return np.frombuffer(v, dtype="u1").copy()
        if isinstance(el, cdr.Prim) and el is not cdr.Char:
            return np.array(v, dtype=el.dtype)
        items = [_from(el, item) for item in v]
        if cdr.is_struct(el):
            try:
                dtype = cdr.numpy_dtype(el)  # a flat struct: rtcpy_idl keeps such sequences as structured arrays
            except TypeError:
                return items
            return np.array([dataclasses.astuple(x) for x in items], dtype=dtype)
        return items
    return m(**{name: _from(fm, getattr(v, name)) for name, fm in cdr.fields_of(m)})
