"""What a command-line target names: an instance of a system of this machine (reached through the control
socket) or an rtshell path on a naming service (reached over CORBA, `rtcpy.corba.call`). One rule for both:
`rtcpy call` routes by it before anything of CORBA is imported, and rtcpy.corba.call re-exports it. Standard
library only (tests/test_lazy_imports.py counts what a control verb imports)."""

from __future__ import annotations

__all__ = ["is_corba_path"]


def is_corba_path(target: str) -> bool:
    """An rtshell path (``/HOST:PORT/…/INSTANCE.rtc:PORT``) rather than an instance of a local system
    (``INSTANCE.PORT``: an instance name never starts with "/")."""
    return target.startswith("/")
