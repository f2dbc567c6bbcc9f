"""The control channel of a running system: rtshell's verbs over a local Unix socket.

The socket is `<dir>/<system name>.sock`, where `<dir>` is `$RTCPY_CONTROL_DIR`, else
`$XDG_RUNTIME_DIR/rtcpy`, else `/tmp/rtcpy-<uid>`; the directory is mode 0700 and the socket 0600, so only
the owner can talk to it. Nothing listens on the network.

Protocol: one JSON object per line each way. A request is `{"verb": ..., ...}`; the answer is
`{"ok": true, "result": ...}` or `{"ok": false, "error": "..."}`. `print` answers with a stream of
`{"data": ...}` lines ending with `{"ok": true}`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import stat
from pathlib import Path
from typing import Any

from .._config.sets import ConfigurationError
from .._core.component import LifeCycleState
from .._core.paths import control_dir
from .._jsonable import jsonable
from .._ports.ports import InPort, OutPort, PortError
from .._ports.services import ServiceError, ServiceProvider
from .._system.build import System

__all__ = ["ControlError", "ControlServer", "control_dir", "find_socket", "request"]


class ControlError(Exception):
    """The running system refused a request, or none could be reached."""


def find_socket(system: str | None = None) -> Path:
    d = control_dir()
    if system:
        p = d / f"{system}.sock"
        if not p.exists():
            running = sorted(s.stem for s in d.glob("*.sock")) if d.is_dir() else []
            raise ControlError(f"no running system {system!r} in {d}; running: {', '.join(running) or 'none'}")
        return p
    socks = sorted(d.glob("*.sock")) if d.is_dir() else []
    if not socks:
        raise ControlError(f"no running rtcpy system (no socket in {d}); start one with `rtcpy run FILE`")
    if len(socks) > 1:
        raise ControlError(f"several systems are running ({', '.join(s.stem for s in socks)}); use --system NAME")
    return socks[0]


async def request(sock: Path, message: dict[str, Any], on_data: Any = None) -> Any:
    try:
        reader, writer = await asyncio.open_unix_connection(str(sock))
    except (ConnectionRefusedError, FileNotFoundError):
        raise ControlError(f"the system at {sock} does not answer (not running?)") from None
    try:
        writer.write((json.dumps(message) + "\n").encode())
        await writer.drain()
        while True:
            line = await reader.readline()
            if not line:
                raise ControlError("the system closed the connection without answering")
            answer = json.loads(line)
            if "data" in answer and on_data is not None:
                on_data(answer["data"])
                continue
            if not answer.get("ok"):
                raise ControlError(answer.get("error", "refused"))
            return answer.get("result")
    finally:
        writer.close()
        with contextlib.suppress(Exception):
            await writer.wait_closed()


def _parse_value(text: str) -> Any:
    """Arguments of `rtcpy call` are JSON where they parse as JSON, else strings."""
    try:
        return json.loads(text)
    except ValueError:
        return text


class ControlServer:
    def __init__(self, system: System) -> None:
        self.system = system
        self.path = control_dir() / f"{system.name}.sock"
        self._server: asyncio.AbstractServer | None = None

    async def start(self) -> None:
        d = self.path.parent
        d.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = d.stat()
        if st.st_uid != os.getuid() or stat.S_IMODE(st.st_mode) & 0o077:
            os.chmod(d, 0o700)
        if self.path.exists():
            try:
                await request(self.path, {"verb": "ping"})
            except ControlError:
                self.path.unlink()  # left by a process that died
            else:
                raise ControlError(f"a system named {self.system.name!r} is already running ({self.path})")
        old = os.umask(0o177)
        try:
            self._server = await asyncio.start_unix_server(self._client, str(self.path))
        finally:
            os.umask(old)
        os.chmod(self.path, 0o600)

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), 1.0)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            line = await reader.readline()
            if not line:
                return
            try:
                msg = json.loads(line)
                verb = msg.get("verb", "")
                if verb == "print":
                    await self._print(msg, writer)
                    result = None
                else:
                    handler = getattr(self, f"_do_{verb}", None)
                    if handler is None:
                        raise ControlError(f"unknown verb {verb!r}")
                    result = await handler(msg)
                answer = {"ok": True, "result": jsonable(result)}
            except (
                ControlError,
                KeyError,
                ValueError,
                TypeError,
                PortError,
                ServiceError,
                ConfigurationError,
                RuntimeError,
                TimeoutError,
            ) as e:
                text = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
                answer = {"ok": False, "error": str(text)}
            writer.write((json.dumps(answer) + "\n").encode())
            await writer.drain()
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        finally:
            writer.close()

    # -- verbs ----------------------------------------------------------------------------------------
    async def _do_ping(self, msg: dict[str, Any]) -> Any:
        return {"system": self.system.name, "pid": os.getpid()}

    async def _do_ls(self, msg: dict[str, Any]) -> Any:
        return [
            {
                "instance": n,
                "type": c.type_name,
                "state": c.lifecycle_state.value,
                "active_set": c.active_set,
                "context": c.ec.name if c.ec else None,
            }
            for n, c in self.system.components.items()
        ]

    async def _do_cat(self, msg: dict[str, Any]) -> Any:
        c = self.system.component(msg["instance"])
        d = c.describe()
        d["context_stats"] = c.ec.describe() if c.ec else None
        return d

    async def _do_conf(self, msg: dict[str, Any]) -> Any:
        c = self.system.component(msg["instance"])
        action = msg.get("action", "list")
        if action == "act":
            await c.activate_config_set(msg["set"])
        elif action == "set":
            await c.set_config(msg["param"], msg["value"], msg.get("set"))
        elif action != "list":
            raise ControlError(f"conf takes list, act or set, not {action!r}")
        return {"active_set": c.active_set, "values": c.config.model_dump(), **c.configuration.describe()}

    async def _transition(self, msg: dict[str, Any], which: str) -> Any:
        c = self.system.component(msg["instance"])
        if c.ec is None:
            raise ControlError(f"{c.instance_name} has no execution context")
        fn = {
            "act": c.ec.activate_component,
            "deact": c.ec.deactivate_component,
            "reset": c.ec.reset_component,
        }[which]
        state = await fn(c)
        if which == "act" and state is LifeCycleState.ERROR:
            raise ControlError(f"{c.instance_name} entered ERROR on activation: {c.last_error}")
        return {"instance": c.instance_name, "state": state.value}

    async def _do_act(self, msg: dict[str, Any]) -> Any:
        return await self._transition(msg, "act")

    async def _do_deact(self, msg: dict[str, Any]) -> Any:
        return await self._transition(msg, "deact")

    async def _do_reset(self, msg: dict[str, Any]) -> Any:
        return await self._transition(msg, "reset")

    async def _do_con(self, msg: dict[str, Any]) -> Any:
        c = self.system.connect(msg["source"], msg["target"], msg.get("properties") or {})
        return c.describe()

    async def _do_dis(self, msg: dict[str, Any]) -> Any:
        return {"removed": len(self.system.disconnect_ports(msg["source"], msg["target"]))}

    async def _do_call(self, msg: dict[str, Any]) -> Any:
        port = self.system.port(msg["port"])
        if not isinstance(port, ServiceProvider):
            raise ControlError(f"{msg['port']} is not a provided service port")
        args = [_parse_value(a) for a in msg.get("args", [])]
        return await port.call(msg["method"], *args)

    async def _print(self, msg: dict[str, Any], writer: asyncio.StreamWriter) -> None:
        """Stream data passing a port (as rtprint): an OutPort gets a private connector, an InPort a
        received-listener."""
        port = self.system.port(msg["port"])
        count = msg.get("count")
        queue: asyncio.Queue[Any] = asyncio.Queue(maxsize=256)

        def put(_connector: Any, value: Any) -> None:
            if queue.full():
                queue.get_nowait()
            queue.put_nowait(value)

        if not isinstance(port, OutPort | InPort):
            raise ControlError(f"{msg['port']} is not a data port")
        observer = port.observe(lambda value: put(None, value))
        cleanup = observer.close
        try:
            n = 0
            while count is None or n < count:
                value = await queue.get()
                writer.write((json.dumps({"data": jsonable(value)}) + "\n").encode())
                await writer.drain()
                n += 1
        finally:
            cleanup()
