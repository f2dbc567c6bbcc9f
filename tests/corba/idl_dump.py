"""An omniidl back-end for the tests: the declarations omniidl's own front end parsed, as JSON on stdout.

Run as ``omniidl -p<this dir> -bidl_dump FILE.idl``. One record per struct, typedef and interface, from the main
file and every file it includes: ``{"kind", "name" (scoped, "RTC::TimedLong"), "repo_id", "file" (base name),
"members": [[name, type], ...]}`` for structs, ``"type"`` for typedefs, ``"operations": [[name, return type,
[parameter types]], ...]`` for interfaces. A type is ``"long"``, ``"string"``, ``["sequence", T]`` or
``["struct", repo_id]``; typedefs are resolved to what they name.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

from omniidl import idlast, idltype

_BASE = {
    idltype.tk_short: "short",
    idltype.tk_long: "long",
    idltype.tk_ushort: "unsigned short",
    idltype.tk_ulong: "unsigned long",
    idltype.tk_longlong: "long long",
    idltype.tk_ulonglong: "unsigned long long",
    idltype.tk_float: "float",
    idltype.tk_double: "double",
    idltype.tk_boolean: "boolean",
    idltype.tk_char: "char",
    idltype.tk_octet: "octet",
    idltype.tk_void: "void",
}


def _type(t: Any) -> Any:
    if isinstance(t, idltype.Base):
        return _BASE.get(t.kind(), f"base:{t.kind()}")
    if isinstance(t, idltype.String):
        return "string" if t.bound() == 0 else f"string<{t.bound()}>"
    if isinstance(t, idltype.Sequence):
        return ["sequence", _type(t.seqType())] if t.bound() == 0 else ["bounded sequence", t.bound()]
    if isinstance(t, idltype.Declared):
        d = t.decl()
        if isinstance(d, idlast.Declarator) and isinstance(d.alias(), idlast.Typedef):
            return _type(d.alias().aliasType())
        kind = {idltype.tk_struct: "struct", idltype.tk_objref: "interface", idltype.tk_enum: "enum"}
        return [kind.get(t.kind(), f"declared:{t.kind()}"), d.repoId()]
    return f"unknown:{type(t).__name__}"


def _walk(decls: Any, out: list[dict[str, Any]]) -> None:
    for d in decls:
        where = {"file": os.path.basename(d.file()), "main": bool(d.mainFile())}
        if isinstance(d, idlast.Module):
            _walk(d.definitions(), out)
        elif isinstance(d, idlast.Struct):
            members = [[dec.identifier(), _type(m.memberType())] for m in d.members() for dec in m.declarators()]
            out.append({"kind": "struct", "name": "::".join(d.scopedName()), "repo_id": d.repoId(),
                        "members": members, **where})
        elif isinstance(d, idlast.Typedef):
            for dec in d.declarators():
                out.append({"kind": "typedef", "name": "::".join(dec.scopedName()), "repo_id": dec.repoId(),
                            "type": _type(d.aliasType()), **where})
        elif isinstance(d, idlast.Interface):
            ops = [[c.identifier(), _type(c.returnType()), [_type(p.paramType()) for p in c.parameters()]]
                   for c in d.callables() if isinstance(c, idlast.Operation)]
            out.append({"kind": "interface", "name": "::".join(d.scopedName()), "repo_id": d.repoId(),
                        "operations": ops, **where})
        else:
            out.append({"kind": type(d).__name__.lower(), "name": "::".join(d.scopedName()), **where})


def run(tree: Any, args: list[str]) -> None:
    out: list[dict[str, Any]] = []
    _walk(tree.declarations(), out)
    json.dump(out, sys.stdout)
