"""`type: openrtm:path/File.py`: load an OpenRTM-aist-Python component file, unchanged, as an rtcpy type.

    load_component_file("../legacy/ConsoleIn.py", base_dir) → a LegacyComponent subclass named by its type_name

1. The file is scanned (`scan.py`): an OpenRTM API the facade lacks fails here, with its file:line.
2. It is executed as a module of its own (registered as `rtcpy.openrtm.loaded.<stem>_<hash>`, never under an
   OpenRTM name) whose `__builtins__` carry a scoped `__import__`: `import OpenRTM_aist`, `import RTC`,
   `import IIS`, `import _GlobalIDL` … get the facade modules (`modules.py`), `import time` a `time` whose
   clock follows the system's (virtual in simulated runs), a module next to the file is loaded the same way
   (the script directory comes first, as when OpenRTM runs `python File.py`), and everything else is the
   process's ordinary import. Nothing is put in `sys.modules` under the facade's names, so a real
   OpenRTM-aist installation elsewhere in the process is neither shadowed nor used. `if __name__ ==
   "__main__": main()` does not run.
3. `<Stem>Init(manager)` (or the only `...Init` function) is called with a recording manager; the factory it
   registers (`manager.registerFactory(profile, Class, OpenRTM_aist.Delete)`) becomes the rtcpy type, its
   profile (the `<name>_spec` list) the type's profile. A file registering several factories names one:
   `openrtm:File.py:TypeName`.

A file is loaded once per content (path, size, mtime); every problem raises `LegacyLoadError` (an
ImportError, so `rtcpy check` reports it at the system file's `type:` line).
"""

from __future__ import annotations

import builtins
import hashlib
import re
import sys
import threading
import traceback
import types
from pathlib import Path
from typing import Any

from .facade import Manager, legacy_signal_module, legacy_time_module
from .host import LegacyComponent
from .modules import facade_modules
from .scan import scan_source

__all__ = ["MAX_FILE", "LegacyLoadError", "load_component_file", "parse_ref"]

MAX_FILE = 2 * 1024 * 1024  # [bytes] a component file larger than this is refused unread
LOAD_TIMEOUT = 30.0  # [s] a component file's module code may run at load (a loop there is refused, named)

_LOADED: dict[tuple[Path, int, int, str], type[LegacyComponent]] = {}
_MODULES: dict[tuple[Path, int, int], types.ModuleType] = {}


class LegacyLoadError(ImportError):
    """A legacy component file cannot be loaded; the message names file:line."""


def parse_ref(ref: str) -> tuple[str, str]:
    """`path/File.py` or `path/File.py:TypeName` → (path, type name or '')."""
    m = re.fullmatch(r"(.+\.py)(?::([A-Za-z_][A-Za-z0-9_]*))?", ref.strip())
    if not m:
        raise LegacyLoadError(f"openrtm:{ref}: expected openrtm:path/File.py or openrtm:path/File.py:TypeName")
    return m.group(1), m.group(2) or ""


def load_component_file(ref: str, base_dir: Path) -> type[LegacyComponent]:
    """The rtcpy type of the component an OpenRTM-aist-Python file registers (module docstring)."""
    rel, type_hint = parse_ref(ref)
    path = (Path(base_dir) / rel).resolve()
    try:
        st = path.stat()
    except OSError as e:
        raise LegacyLoadError(f"openrtm:{rel}: cannot read {path}: {e.strerror}") from None
    key = (path, st.st_size, st.st_mtime_ns, type_hint)
    if key in _LOADED:
        return _LOADED[key]
    module = _load_module(path)
    cls = _register(module, path, type_hint)
    _LOADED[key] = cls
    return cls


def _read(path: Path) -> str:
    if path.stat().st_size > MAX_FILE:
        raise LegacyLoadError(f"{path}: {path.stat().st_size} bytes; a component file is at most {MAX_FILE}")
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        return path.read_text(encoding="latin-1")  # 2011 files are sometimes Shift_JIS/EUC comments


def _load_module(path: Path) -> types.ModuleType:
    st = path.stat()
    mkey = (path, st.st_size, st.st_mtime_ns)
    if mkey in _MODULES:
        return _MODULES[mkey]
    text = _read(path)
    problems = scan_source(text, path)
    if problems:
        raise LegacyLoadError("\n".join(f"{path}:{line}: {msg}" for line, msg in problems))
    digest = hashlib.sha1(str(path).encode()).hexdigest()[:8]
    name = f"rtcpy.openrtm.loaded.{re.sub(r'[^A-Za-z0-9_]', '_', path.stem)}_{digest}"
    module = types.ModuleType(name)
    module.__file__ = str(path)
    module.__dict__["__builtins__"] = _scoped_builtins(path.parent)
    sys.modules[name] = module  # so tracebacks, inspect and pickling find it (a private name, never OpenRTM's)
    try:
        _run_module(compile(text, str(path), "exec"), module, path)
    except LegacyLoadError:
        sys.modules.pop(name, None)
        raise
    except Exception as e:
        sys.modules.pop(name, None)
        raise LegacyLoadError(f"{_where(e, path)}: loading failed: {type(e).__name__}: {e}") from e
    except BaseException:  # the user's own Ctrl-C while waiting: not the file's failure
        sys.modules.pop(name, None)
        raise
    _MODULES[mkey] = module
    return module


def _run_module(code: Any, module: types.ModuleType, path: Path) -> None:
    """Run the file's module code on a thread of its own, at most LOAD_TIMEOUT seconds: a loop or a blocking
    call at module level must not hang `rtcpy check` or `run` (the thread, a daemon, is left to it)."""
    outcome: list[BaseException | None] = []

    def run() -> None:
        try:
            exec(code, module.__dict__)
            outcome.append(None)
        except BaseException as e:
            outcome.append(e)

    thread = threading.Thread(target=run, name=f"load {path.name}", daemon=True)
    thread.start()
    thread.join(LOAD_TIMEOUT)
    if not outcome:
        raise LegacyLoadError(f"{path}: did not finish loading within {LOAD_TIMEOUT} s (a loop or a blocking call "
                              "at module level?); its thread is left to it")  # fmt: skip
    failure = outcome[0]
    if isinstance(failure, Exception):
        raise failure
    if failure is not None:  # SystemExit, KeyboardInterrupt raised by the file's own code: it would end rtcpy
        raise LegacyLoadError(f"{_where(failure, path)}: loading failed: {type(failure).__name__}: {failure}")


def _where(e: BaseException, path: Path) -> str:
    """`file:line` of the deepest frame of `e` in a legacy file (else the file)."""
    line = None
    for frame in traceback.extract_tb(e.__traceback__):
        if frame.filename == str(path):
            line = frame.lineno
    return f"{path}:{line}" if line else str(path)


def _scoped_builtins(directory: Path) -> dict[str, Any]:
    mods = facade_modules()
    time_module = legacy_time_module()
    signal_module = legacy_signal_module()
    real_import = builtins.__import__

    def scoped_import(
        name: str, globals: Any = None, locals: Any = None, fromlist: Any = (), level: int = 0
    ) -> types.ModuleType:
        if level == 0:
            top = name.partition(".")[0]
            if top in mods:
                return mods[top]
            if name == "time":
                return time_module
            if name == "signal":
                return signal_module
            sibling = directory / f"{top}.py"
            if sibling.is_file() and top not in sys.builtin_module_names:
                return _load_module(sibling.resolve())
        return real_import(name, globals, locals, fromlist, level)

    scoped = dict(vars(builtins))
    scoped["__import__"] = scoped_import
    return scoped


def _register(module: types.ModuleType, path: Path, type_hint: str) -> type[LegacyComponent]:
    init = _init_function(module, path)
    manager = Manager()
    try:
        init(manager)
    except Exception as e:
        raise LegacyLoadError(f"{_where(e, path)}: {init.__name__}(manager) failed: {type(e).__name__}: {e}") from e
    if not manager.factories:
        raise LegacyLoadError(f"{path}: {init.__name__}(manager) registered no component (manager.registerFactory)")
    factories = {(p.getProperty("type_name") or c.__name__): (p, c) for p, c, _ in manager.factories}
    if type_hint:
        if type_hint not in factories:
            raise LegacyLoadError(f"{path}: registers {', '.join(factories)}, not {type_hint}")
        chosen = type_hint
    elif len(factories) == 1:
        chosen = next(iter(factories))
    else:
        raise LegacyLoadError(f"{path}: registers {', '.join(factories)}: name one (openrtm:{path.name}:TypeName)")
    profile, cls = factories[chosen]
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", chosen):
        raise LegacyLoadError(f"{path}: type_name {chosen!r} is not a name rtcpy can use")
    host: type[LegacyComponent] = type(
        chosen,
        (LegacyComponent,),
        {
            "__module__": module.__name__,
            "__doc__": f"OpenRTM-aist-Python component {chosen} of {path} ({profile.getProperty('description')})",
            "type_name": chosen,
            "instance_prefix": chosen,
            "legacy_class": cls,
            "legacy_profile": profile,
            "legacy_file": path,
        },
    )
    return host


def _init_function(module: types.ModuleType, path: Path) -> Any:
    """`<Stem>Init`, else the one function whose name ends in `Init` (OpenRTM's module init convention)."""
    named = getattr(module, f"{path.stem}Init", None)
    if callable(named):
        return named
    candidates = [
        v for k, v in vars(module).items() if k.endswith("Init") and callable(v) and k not in ("Init", "MyModuleInit")
    ]
    if len(candidates) == 1:
        return candidates[0]
    raise LegacyLoadError(
        f"{path}: no {path.stem}Init(manager) function (OpenRTM's module init"
        + (f"; found {', '.join(c.__name__ for c in candidates)})" if candidates else ")")
    )
