"""Byte streams to a URG: one interface, several back ends (as httpx's transports).

`open_stream(device)` returns an asyncio `(StreamReader, writer)` pair whatever the device is:

- ``tcp://host:port``: an Ethernet URG (UST/UTM-30LX-EW answer SCIP on port 10940);
- a registered in-process device (`register_memory_device`): the simulated URG under the virtual clock, where
  no real I/O may wait on real time;
- anything else: a serial port or pseudo-terminal path, through pyserial-asyncio (115200 baud; USB-ACM
  models ignore the rate).

Device names may name the system's runtime directory, `${RTCPY_RUNTIME_DIR}/urg0` (`rtcpy.expand`), so that two
systems, or two users, never share a device: the simulator and LRFCapture_URG name it the same way and meet.
An in-process device belongs to whoever registered it: a second registration of the same name by another
factory is refused, and `unregister_memory_device(name, factory)` removes only the caller's own.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any
from urllib.parse import urlparse

from rtcpy import expand

__all__ = [
    "MemoryWriter",
    "memory_pipe",
    "open_stream",
    "register_memory_device",
    "unregister_memory_device",
]


class MemoryWriter:
    """The writing end of an in-process pipe: bytes go straight into the peer's StreamReader."""

    def __init__(self, peer: asyncio.StreamReader) -> None:
        self._peer = peer
        self._closed = False
        self.on_close: Callable[[], None] | None = None

    def write(self, data: bytes) -> None:
        if self._closed:
            raise ConnectionResetError("in-process stream closed")
        self._peer.feed_data(data)

    async def drain(self) -> None:
        if self._closed:
            raise ConnectionResetError("in-process stream closed")
        await asyncio.sleep(0)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._peer.feed_eof()
            if self.on_close is not None:
                self.on_close()

    def is_closing(self) -> bool:
        return self._closed

    async def wait_closed(self) -> None:
        return None


def memory_pipe() -> tuple[tuple[asyncio.StreamReader, MemoryWriter], tuple[asyncio.StreamReader, MemoryWriter]]:
    """Two connected ends ((reader, writer) of side A, of side B)."""
    a, b = asyncio.StreamReader(), asyncio.StreamReader()
    wa, wb = MemoryWriter(b), MemoryWriter(a)
    wa.on_close, wb.on_close = wb.close, wa.close
    return (a, wa), (b, wb)


MemoryFactory = Callable[[], tuple[asyncio.StreamReader, Any]]
_MEMORY: dict[str, MemoryFactory] = {}


def register_memory_device(name: str, factory: MemoryFactory) -> None:
    """Serve `factory()` as the device `name` (expanded); ValueError if another factory serves it already."""
    name = expand(name)
    other = _MEMORY.get(name)
    if other is not None and other != factory:
        raise ValueError(f"in-process device {name!r} is already served by another simulator")
    _MEMORY[name] = factory


def unregister_memory_device(name: str, factory: MemoryFactory | None = None) -> None:
    """Stop serving `name`: only when `factory` is the one registered (None: whoever it is)."""
    name = expand(name)
    if factory is None or _MEMORY.get(name) == factory:
        _MEMORY.pop(name, None)


async def open_stream(device: str, baudrate: int = 115200) -> tuple[asyncio.StreamReader, Any]:
    """Open `device` (`${RTCPY_RUNTIME_DIR}` expanded); raises OSError (or serial.SerialException, an OSError
    subclass) when it cannot."""
    device = expand(device)
    if device in _MEMORY:
        return _MEMORY[device]()
    if device.startswith("tcp://"):
        url = urlparse(device)
        if not url.hostname:
            raise OSError(f"no host in {device!r} (expected tcp://host:port)")
        return await asyncio.open_connection(url.hostname, url.port or 10940)
    import serial_asyncio  # pyserial-asyncio

    return await serial_asyncio.open_serial_connection(url=device, baudrate=baudrate)
