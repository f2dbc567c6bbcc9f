"""The process's ORB. omniORB allows one per process; every part of rtcpy.corba shares it.

By default it listens on loopback only (``giop:tcp:127.0.0.1:``, a free port): CORBA has no authentication, so
reaching beyond this host must be asked for. Strings in GIOP requests use omniORB's native char code set,
ISO-8859-1, as OpenRTM-aist-Python peers do.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import Any

from ._omniorb import omniorb

_lock = threading.Lock()
_orb: Any = None
_orb_args: list[str] = []

DEFAULT_ENDPOINT = "giop:tcp:127.0.0.1:"

#: [µs] omniORB's ``connectionWatchPeriod`` (its default: 50,000). Once a connection has carried a call,
#: omniORB's connection-watching thread polls it with this timeout; each time-out is a wake-up of that thread
#: (its data and new connections wake it at once, whatever the period). At 50 ms that thread took 0.43-0.55 %
#: of a core in a receiver fed 40 puts/s, more than the thread serving the puts (bench/corba.py); at 250 ms
#: 0.04 %. What waits for the period: a second call multiplexed on one connection while the first is in its
#: upcall (omniORB clients open a connection per concurrent call, ``oneCallPerConnection``), up to 0.25 s.
CONNECTION_WATCH_US = 250_000


def orb(args: Sequence[str] = (), endpoint: str = DEFAULT_ENDPOINT) -> Any:
    """The process's ORB, initialised on the first call with ``-ORBendPoint endpoint``, the connection watch
    period (`CONNECTION_WATCH_US`) and `args` (omniORB ``-ORB…`` options); later calls return it, and refuse
    options other than those it was made with."""
    global _orb, _orb_args
    wanted = ["-ORBendPoint", endpoint, "-ORBconnectionWatchPeriod", str(CONNECTION_WATCH_US), *args]
    with _lock:
        if _orb is None:
            CORBA = omniorb().CORBA
            _orb = CORBA.ORB_init(["rtcpy", *wanted], CORBA.ORB_ID)
            _orb_args = wanted
        elif wanted != _orb_args and (args or endpoint != DEFAULT_ENDPOINT):
            raise RuntimeError(
                f"the ORB of this process was initialised with {' '.join(_orb_args)}; it cannot take "
                f"{' '.join(wanted)} now"
            )
        return _orb


def root_poa() -> Any:
    """The root POA, with its manager activated (servants answer from then on)."""
    poa = orb().resolve_initial_references("RootPOA")
    poa._get_the_POAManager().activate()
    return poa


def shutdown() -> None:
    """Shut the ORB down and destroy it (waits for calls in progress); a later `orb()` makes a new one."""
    global _orb
    with _lock:
        current, _orb = _orb, None
    if current is not None:
        current.shutdown(True)
        current.destroy()
