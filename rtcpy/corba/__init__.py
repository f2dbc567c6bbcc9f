"""rtcpy on the wire with OpenRTM (optional: ``pip install 'rtcpy[corba]'``).

What is here so far, the ground the servants and ``corba_cdr`` connectors stand on:

- `nameserver`: start and stop a private omniNames (``rtcpy nameserver``);
- `stubs`: OpenRTM's stubs (rtctree-aist's) and rtcpy_idl' (generated with omniidl at first use), and
  conversion of rtcpy_idl values to and from omniORB's;
- `idl`: the omniidl include path (our IDL beside OpenRTM's) and stub generation;
- `orb`: the process's one ORB, on loopback by default.

Importing this package imports no omniORB: each module asks for it when it needs it, and without the extra
the first such call raises `CorbaUnavailable`, whose one-line message names the extra.
"""

from __future__ import annotations

from ._omniorb import EXTRA, CorbaUnavailable, omniorb

__all__ = ["EXTRA", "CorbaUnavailable", "require"]


def require() -> None:
    """Raise `CorbaUnavailable` (naming ``pip install 'rtcpy[corba]'``) unless omniORB and the stubs import."""
    from ._omniorb import rtc_stubs

    omniorb()
    rtc_stubs()
