"""Where a running system keeps its per-user files: the control socket and the runtime directory.

    control_dir()          $RTCPY_CONTROL_DIR, else $XDG_RUNTIME_DIR/rtcpy, else /tmp/rtcpy-<uid>
    runtime_dir()          $RTCPY_RUNTIME_DIR: set by `rtcpy run` to <control_dir>/<system name>/ (mode 0700),
                           so two systems, or two users, never share a device path; outside `rtcpy run`, a
                           private temporary directory of this process
    expand(text)           `$RTCPY_RUNTIME_DIR` / `${RTCPY_RUNTIME_DIR}` in a configuration value → that directory

Components name per-system files (a simulated sensor's pty, ...) as `${RTCPY_RUNTIME_DIR}/urg0`.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["control_dir", "expand", "runtime_dir"]

RUNTIME_ENV = "RTCPY_RUNTIME_DIR"
_private: Path | None = None


def control_dir() -> Path:
    if os.environ.get("RTCPY_CONTROL_DIR"):
        return Path(os.environ["RTCPY_CONTROL_DIR"])
    if os.environ.get("XDG_RUNTIME_DIR"):
        return Path(os.environ["XDG_RUNTIME_DIR"]) / "rtcpy"
    return Path(f"/tmp/rtcpy-{os.getuid()}")


def runtime_dir() -> Path:
    """The runtime directory (module docstring); created on first use outside `rtcpy run`."""
    global _private
    if os.environ.get(RUNTIME_ENV):
        return Path(os.environ[RUNTIME_ENV])
    if _private is None:
        import atexit  # here, not at the top: the control verbs' client imports this module (tempfile is heavy)
        import shutil
        import tempfile

        _private = Path(tempfile.mkdtemp(prefix="rtcpy-run-"))  # 0700, ours: removed at exit
        atexit.register(shutil.rmtree, _private, True)
    return _private


def expand(text: str) -> str:
    """Replace $RTCPY_RUNTIME_DIR / ${RTCPY_RUNTIME_DIR} in `text` by `runtime_dir()`."""
    if RUNTIME_ENV not in text:
        return text
    d = str(runtime_dir())
    return text.replace("${" + RUNTIME_ENV + "}", d).replace("$" + RUNTIME_ENV, d)
