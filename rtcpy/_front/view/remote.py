"""`rtcpy view`: the live page for a system running in another process, through its control socket.

`RemoteService` offers the two calls the view makes of the system service, `handle(verb, payload)` and
`subscribe(payload, offer)`, over the socket: each request in a thread (the stdlib client blocks), each
subscription a thread reading the `observe` stream and handing every datum, rebuilt as its IDL type, to the
loop (`call_soon_threadsafe`).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rtcpy_idl  # noqa: F401  (registers every IDL type)
from rtcpy_idl import registry

from ..._system.service import Datum, SystemServiceError
from ...record.schema import from_jsonable
from ..client import ControlError, request, stream

__all__ = ["RemoteService"]


class _RemoteSubscription:
    def __init__(self) -> None:
        self.closed = threading.Event()

    def close(self) -> None:
        self.closed.set()  # the thread's next datum is dropped; the daemon thread ends with the stream


class RemoteService:
    """The system service of the system whose control socket is `sock` (module docstring)."""

    def __init__(self, sock: Path) -> None:
        self.sock = sock
        self._types: dict[str, type] = {}

    async def handle(self, verb: str, payload: dict[str, Any]) -> Any:
        try:
            result = await asyncio.to_thread(request, self.sock, {"verb": verb, **payload})
        except ControlError as e:
            raise SystemServiceError(str(e)) from None
        if verb in ("profile", "cat"):  # remember the types of data ports, to rebuild their data
            for p in result.get("ports", []):
                if p.get("direction") in ("in", "out"):
                    self._types[f"{result['instance']}.{p['name']}"] = registry.by_name(p["type"]).cls
        return result

    async def subscribe(self, payload: dict[str, Any], offer: Callable[[Datum], bool]) -> _RemoteSubscription:
        port = payload["port"]
        cls = self._types.get(port)
        if cls is None:
            raise SystemServiceError(f"observe: {port}: profile its instance first")
        loop = asyncio.get_running_loop()
        sub = _RemoteSubscription()

        def on_data(seq: int, data: Any) -> None:
            if not sub.closed.is_set():
                datum = Datum(seq, from_jsonable(cls, data))
                loop.call_soon_threadsafe(offer, datum)

        def run() -> None:
            with contextlib.suppress(ControlError, RuntimeError):  # the system stopped, or the loop closed
                stream(self.sock, {"verb": "observe", "port": port}, on_data)

        threading.Thread(target=run, name=f"view {port}", daemon=True).start()
        return sub
