"""Static check of a legacy component file against what the facade provides, before anything of it runs.

A component file that uses an OpenRTM API rtcpy does not provide must fail when it is loaded (`rtcpy check`,
`rtcpy run`), naming the API and its file:line, not minutes into a run when the branch is reached. The scan
reads the file's syntax tree and follows, with a little type inference:

- every attribute chain rooted at an imported facade module (`OpenRTM_aist.X.Y`, `RTC.TimedLong`,
  `from OpenRTM_aist import X`), checked against the module objects themselves;
- objects made from facade classes (`self._inport = OpenRTM_aist.InPort(...)`, `self.getExecutionContext(0)`,
  the `manager` of `<Name>Init(manager)`), whose attribute uses are checked against those classes;
- `self.<name>` in classes derived from `DataFlowComponentBase`, where `<name>` is an OpenRTM RTObject API
  the facade lacks and the file does not define itself;
- imports of modules that exist nowhere (an IDL module rtcpy does not know: `import SimpleService`).

`main()`, `MyModuleInit` and the `if __name__ == "__main__":` block are not scanned: rtcpy never runs them
(they drive OpenRTM's own manager).

Attribute checks never run user code: module members are looked up in the module's dict, class members with
`inspect.getattr_static`. The dynamic guard (`facade.FacadeError`) catches what a static scan cannot see.
"""

from __future__ import annotations

import ast
import importlib.util
import inspect
import types
from pathlib import Path
from typing import Any

from .facade import RTOBJECT_API, DataFlowComponentBase, Manager, _ExecutionContext
from .modules import facade_modules

__all__ = ["Problem", "scan_source"]

Problem = tuple[int, str]

_NOT_PROVIDED = "is not provided by rtcpy's OpenRTM-aist facade"


class _Instance:
    """An object of a facade class, as the scan infers it."""

    def __init__(self, cls: type) -> None:
        self.cls = cls


def _member(obj: Any, name: str) -> tuple[bool, Any]:
    """(found, value) of `obj.name` without running user code or the facade's guards."""
    if isinstance(obj, types.ModuleType):
        return (name in vars(obj), vars(obj).get(name))
    target = obj.cls if isinstance(obj, _Instance) else obj
    try:
        value = inspect.getattr_static(target, name)
    except AttributeError:
        return False, None
    return True, value


class _Scanner(ast.NodeVisitor):
    def __init__(self, file: Path) -> None:
        self.file = file
        self.modules = facade_modules()
        self.names: dict[str, Any] = {}  # local name → facade module / object / _Instance
        self.self_types: dict[str, _Instance] = {}  # self.<attr> → inferred facade instance
        self.problems: list[Problem] = []
        self.component_classes: list[ast.ClassDef] = []

    # -- pass 1: imports and inferred objects ---------------------------------------------------------------
    def collect(self, tree: ast.Module) -> None:
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                self._import(node)
            elif isinstance(node, ast.ImportFrom):
                self._import_from(node)
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef) and node.name.endswith("Init") and node.args.args:
                self.names.setdefault(node.args.args[0].arg, _Instance(Manager))
        for _ in range(2):  # assignments may refer to each other
            for node in ast.walk(tree):
                if isinstance(node, ast.Assign):
                    inferred = self._infer(node.value)
                    if isinstance(inferred, _Instance):
                        for t in node.targets:
                            if isinstance(t, ast.Name):
                                self.names[t.id] = inferred
                            elif _is_self_attr(t):
                                self.self_types[t.attr] = inferred  # type: ignore[attr-defined]
        for node in ast.walk(tree):
            if isinstance(node, ast.ClassDef) and any(self._is_component_base(b) for b in node.bases):
                self.component_classes.append(node)

    def _import(self, node: ast.Import) -> None:
        for alias in node.names:
            top, *rest = alias.name.split(".")
            if top in self.modules:
                obj: Any = self.modules[top]
                for part in rest:
                    found, obj = _member(obj, part)
                    if not found:
                        self._problem(node.lineno, f"module {alias.name} {_NOT_PROVIDED}")
                        break
                else:
                    self.names[alias.asname or top] = obj if alias.asname else self.modules[top]
            elif not self._importable(top):
                known = ", ".join(sorted(n for n in self.modules if not n.endswith("__POA")))
                self._problem(node.lineno, f"import {alias.name}: no such module (the facade provides {known})")

    def _import_from(self, node: ast.ImportFrom) -> None:
        if node.level or not node.module:
            return
        top, *rest = node.module.split(".")
        if top not in self.modules:
            if not self._importable(top):
                self._problem(node.lineno, f"from {node.module} import ...: no such module")
            return
        base: Any = self.modules[top]
        for part in rest:
            found, base = _member(base, part)
            if not found:
                self._problem(node.lineno, f"module {node.module} {_NOT_PROVIDED}")
                return
        for alias in node.names:
            if alias.name == "*":
                continue
            found, value = _member(base, alias.name)
            if not found:
                self._problem(node.lineno, f"{node.module}.{alias.name} {_NOT_PROVIDED}")
            else:
                self.names[alias.asname or alias.name] = value

    def _importable(self, top: str) -> bool:
        if (self.file.parent / f"{top}.py").is_file() or (self.file.parent / top / "__init__.py").is_file():
            return True
        try:
            return importlib.util.find_spec(top) is not None
        except (ImportError, ValueError):
            return False

    def _is_component_base(self, node: ast.expr) -> bool:
        obj = self._resolve(node)
        return isinstance(obj, type) and issubclass(obj, DataFlowComponentBase)

    def _resolve(self, node: ast.expr) -> Any:
        """The facade object an expression names (None when it names nothing of the facade)."""
        if isinstance(node, ast.Name):
            return self.names.get(node.id)
        if isinstance(node, ast.Attribute):
            if isinstance(node.value, ast.Name) and node.value.id == "self":
                return self.self_types.get(node.attr)
            base = self._resolve(node.value)
            if base is None:
                return None
            found, value = _member(base, node.attr)
            return value if found else None
        return self._infer(node)

    def _infer(self, node: ast.expr) -> Any:
        if isinstance(node, ast.Call):
            f = node.func
            if (
                isinstance(f, ast.Attribute)
                and isinstance(f.value, ast.Name)
                and f.value.id == "self"
                and f.attr in ("getExecutionContext", "get_context")
            ):
                return _Instance(_ExecutionContext)
            target = self._resolve(f)
            if isinstance(target, type) and target.__module__.startswith("rtcpy.openrtm"):
                return _Instance(target)
            return None
        if isinstance(node, ast.Name | ast.Attribute):
            return self._resolve(node)
        return None

    # -- pass 2: uses ---------------------------------------------------------------------------------------
    def check(self, tree: ast.Module) -> None:
        inner = {id(n.value) for n in ast.walk(tree) if isinstance(n, ast.Attribute)}
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and id(node) not in inner:
                self._chain(node)
        for cls in self.component_classes:
            self._self_uses(cls)

    def _chain(self, node: ast.Attribute) -> None:
        parts: list[ast.Attribute] = []
        cur: ast.expr = node
        while isinstance(cur, ast.Attribute):
            parts.append(cur)
            cur = cur.value
        parts.reverse()
        obj = self._infer(cur) if isinstance(cur, ast.Call) else self._resolve(cur)
        start = 0
        if isinstance(cur, ast.Name) and cur.id == "self" and parts:
            obj, start = self.self_types.get(parts[0].attr), 1
        if obj is None:
            return
        for part in parts[start:]:
            if isinstance(part.ctx, ast.Store):
                return
            found, value = _member(obj, part.attr)
            if not found:
                label = ast.unparse(part)
                if isinstance(obj, _Instance):
                    label += f" ({obj.cls.__name__}.{part.attr})"
                self._problem(part.lineno, f"{label} {_NOT_PROVIDED}")
                return
            if isinstance(obj, _Instance) or not (isinstance(value, type | types.ModuleType)):
                return  # a method or a constant: nothing to follow further
            obj = value

    def _self_uses(self, cls: ast.ClassDef) -> None:
        defined = {n.name for n in cls.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)}
        for node in ast.walk(cls):
            if _is_self_attr(node) and isinstance(node.ctx, ast.Store):  # type: ignore[attr-defined]
                defined.add(node.attr)  # type: ignore[attr-defined]
        for node in ast.walk(cls):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id == "self"
                and node.attr in RTOBJECT_API
                and node.attr not in defined
                and not _member(DataFlowComponentBase, node.attr)[0]
            ):
                self._problem(node.lineno, f"self.{node.attr} (OpenRTM RTObject) {_NOT_PROVIDED}")

    def _problem(self, line: int, message: str) -> None:
        self.problems.append((line, message))


def _is_self_attr(node: ast.AST) -> bool:
    return isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "self"


def _never_run(node: ast.stmt) -> bool:
    """The parts of a component file rtcpy never runs: `main()`, `MyModuleInit` (they drive OpenRTM's own
    manager) and the `if __name__ == "__main__":` block."""
    if isinstance(node, ast.FunctionDef) and node.name in ("main", "MyModuleInit"):
        return True
    if isinstance(node, ast.If) and isinstance(node.test, ast.Compare):
        sides = [node.test.left, *node.test.comparators]
        return any(isinstance(x, ast.Name) and x.id == "__name__" for x in sides)
    return False


def scan_source(text: str, file: Path) -> list[Problem]:
    """Every use of an OpenRTM API the facade lacks in one file: (line, message), in line order."""
    try:
        tree = ast.parse(text, str(file))
    except SyntaxError as e:
        return [(e.lineno or 0, f"syntax error: {e.msg}")]
    tree.body = [n for n in tree.body if not _never_run(n)]
    s = _Scanner(file)
    s.collect(tree)
    s.check(tree)
    return sorted(set(s.problems))


def declared_ports(text: str) -> dict[str, tuple[str, str]]:
    """The ports a legacy file adds, read from its source without running it: name → (kind, type), kind one
    of in / out / provider / consumer, type the data's IDL name (`RTC::TimedLong`) or the interface's name.
    What cannot be read statically (ports made in loops, names computed) is simply absent."""
    try:
        tree = ast.parse(text)
    except SyntaxError:
        return {}
    made: dict[str, tuple[str, str, str]] = {}  # variable → (kind, port name, type)
    roles: dict[str, tuple[str, str]] = {}  # CorbaPort variable → (role, interface)

    def var(node: ast.expr) -> str:
        return ast.unparse(node)

    def lit(node: ast.expr) -> str | None:
        return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None

    def idl_of(node: ast.expr) -> str:
        """`RTC::TimedLong` for `RTC.TimedLong(...)` or for a variable assigned from one."""
        if isinstance(node, ast.Call):
            f = node.func
            if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
                return f"{f.value.id}::{f.attr}"
            return ""
        return data.get(var(node), "")

    data: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.value, ast.Call):
            t = idl_of(node.value)
            if t:
                data[var(node.targets[0])] = t
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Call) and len(node.targets) == 1:
            func = node.value.func
            kind = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
            args = node.value.args
            if kind in ("InPort", "OutPort", "CorbaPort") and args and lit(args[0]) is not None:
                data_type = idl_of(args[1]) if kind != "CorbaPort" and len(args) > 1 else ""
                role = {"InPort": "in", "OutPort": "out"}.get(kind, "service")
                made[var(node.targets[0])] = (role, lit(args[0]) or "", data_type)
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            f = node.func
            if f.attr in ("registerProvider", "registerConsumer") and len(node.args) >= 2:
                role = "provider" if f.attr == "registerProvider" else "consumer"
                roles[var(f.value)] = (role, lit(node.args[1]) or "")
    out: dict[str, tuple[str, str]] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            f, args = node.func, node.args
            if f.attr in ("addInPort", "addOutPort", "registerInPort", "registerOutPort") and len(args) == 2:
                name, port = lit(args[0]), made.get(var(args[1]))
                if name is not None and port is not None:
                    out[name] = (port[0], port[2])
            elif f.attr in ("addPort", "registerPort") and len(args) == 1:
                port = made.get(var(args[0]))
                if port is not None and port[0] == "service" and var(args[0]) in roles:
                    out[port[1]] = roles[var(args[0])]
                elif port is not None and port[0] in ("in", "out"):
                    out[port[1]] = (port[0], port[2])
    return out
