"""`rtcpy run FILE --view`: a page on 127.0.0.1 that shows the running system, through the system service.

    GET  /                 the page (static/index.html, static/view.js: shipped, no CDN)
    GET  /api/system       instances (state, set, sets), their ports and connectors with counters, contexts,
                           the static world (walls, boxes, posts) when an instance says it (below)
    GET  /api/live         the newest datum of each watched OutPort (poses, obstacles, states, velocities),
                           the robot's trail (the last TRAIL poses), the newest scan as points [m], the movers

The world comes through the management API like everything else: an instance whose extra status
(`DataFlowComponent.extra_status`, in `profile`) has a key ``world`` = {walls [[x1, y1, x2, y2]], boxes
[[[x, y] × 4]], circles [[x, y, r]], movers [[x, y, r]], t} [m, world frame] is the world's source (the
Simulator). The static part goes with /api/system (once a second), the movers with /api/live (asked at each
poll of the page, so people move at its rate).
    POST /api/request      {"verb": act|deact|reset|conf, ...}: the service's answer, or its refusal as the
                           CLI shows it ({"ok": false, "error": "..."})

The server listens on the loopback interface only. Requests are bounded: the request line and headers
within `MAX_HEAD` bytes, a body within `MAX_BODY` bytes (Content-Length required), `timeout` seconds to send
them; one request per connection. Watching a port costs its writer one append (the service's observer);
the page polls, so a slow browser slows nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np

from ..._jsonable import jsonable
from ..._system.service import Datum, Subscription, SystemService, SystemServiceError

__all__ = ["ViewServer"]

log = logging.getLogger("rtcpy.view")

STATIC = Path(__file__).parent / "static"
FILES = {"/": ("index.html", "text/html; charset=utf-8"), "/view.js": ("view.js", "text/javascript; charset=utf-8")}
MAX_HEAD = 16 * 1024  # [bytes] request line and headers
MAX_BODY = 64 * 1024  # [bytes]
TRAIL = 2000  # poses kept for the trail
WATCHED = ("IIS::TimedPose2D", "RTC::TimedPose2D", "RTC::TimedObstacles", "IIS::TimedState", "IIS::TimedVelocity2D")
VERBS = ("act", "deact", "reset", "conf")


def _world_of(profile: dict[str, Any]) -> dict[str, Any] | None:
    """The ``world`` of an instance's extra status when it has the shape the page draws, else None."""
    world = (profile.get("extra") or {}).get("world")
    if not isinstance(world, dict):
        return None
    if not all(isinstance(world.get(k), list) for k in ("walls", "boxes", "circles", "movers")):
        return None
    return world


class _HttpError(Exception):
    def __init__(self, status: int, text: str) -> None:
        super().__init__(text)
        self.status = status


_REASONS = {200: "OK", 400: "Bad Request", 404: "Not Found", 405: "Method Not Allowed", 413: "Payload Too Large"}


class ViewServer:
    """Serve the page for `service` on 127.0.0.1:`port` (0: any free port; `url` says which). `service` is
    the system service, or anything with its `handle` and `subscribe` (`remote.RemoteService`: `rtcpy view`)."""

    def __init__(self, service: SystemService | Any, port: int = 0, *, timeout: float = 5.0) -> None:
        self.service, self.port, self.timeout = service, port, timeout
        self.latest: dict[str, Any] = {}
        self.trail: deque[tuple[float, float]] = deque(maxlen=TRAIL)
        self._pose_port: str | None = None
        self._scan_port: str | None = None
        self._lrf_port: str | None = None
        self._scan: Any = None
        self._geometry: tuple[int, float, float] | None = None  # (points, angle of data[0] from the front, step)
        self._world_instance: str | None = None  # the instance whose extra status has the world
        self._subs: list[Subscription] = []
        self._server: asyncio.Server | None = None
        self._clients: set[asyncio.Task[None]] = set()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}/"

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._client, "127.0.0.1", self.port, limit=MAX_HEAD)
        self.port = self._server.sockets[0].getsockname()[1]
        await self._watch()

    async def _watch(self) -> None:
        """Subscribe to the OutPorts the page draws, found through the service (`ls`, `profile`)."""
        for row in await self.service.handle("ls", {}):
            inst = row["instance"]
            ports = (await self.service.handle("profile", {"instance": inst}))["ports"]
            lrf = next((f"{inst}.{p['name']}" for p in ports if p["type"] == "LRFInfo"), None)
            for p in ports:
                ref = f"{inst}.{p['name']}"
                if p["direction"] != "out":
                    continue
                if p["type"] == "RTC::TimedLongSeq" and lrf and self._scan_port is None:
                    self._scan_port, self._lrf_port = ref, lrf
                    self._subs.append(await self.service.subscribe({"port": ref}, self._offer_scan))
                if p["type"] in WATCHED:
                    if p["type"].endswith("TimedPose2D") and self._pose_port is None:
                        self._pose_port = ref
                    self._subs.append(await self.service.subscribe({"port": ref}, self._offer(ref)))

    def _offer_scan(self, datum: Datum) -> bool:
        self._scan = datum.value  # turned into points when the page asks (at most its poll rate)
        return True

    async def _scan_points(self) -> list[list[float]]:
        """The newest scan as [x, y] [m] in the robot frame: range r = data[i] / 1000 at angle
        first + i·step (the LRF service's getOffsetFOV − π/2 and getResolution); error codes (< 20 mm) left out."""
        if self._scan is None or self._lrf_port is None:
            return []
        mm = np.asarray(self._scan.data, dtype=float)
        if self._geometry is None or self._geometry[0] != len(mm):  # none yet, or the sensor's set changed
            self._geometry = None
            try:
                total = await self.service.handle("call", {"port": self._lrf_port, "method": "getTotalScanPoints"})
                offset = await self.service.handle("call", {"port": self._lrf_port, "method": "getOffsetFOV"})
                step = await self.service.handle("call", {"port": self._lrf_port, "method": "getResolution"})
            except SystemServiceError:
                return []  # not ready (no PP yet): asked again at the next poll
            if total != len(mm) or not (isinstance(offset, int | float) and isinstance(step, int | float)):
                return []
            if not 0 < step < 1:
                return []
            self._geometry = (total, float(offset) - math.pi / 2, float(step))
        _, first, step = self._geometry
        angle = first + step * np.arange(len(mm))
        keep = mm >= 20
        r = mm[keep] / 1000.0
        xy = np.column_stack((r * np.cos(angle[keep]), r * np.sin(angle[keep])))
        return np.round(xy, 3).tolist()

    def _offer(self, ref: str) -> Any:
        def offer(datum: Datum) -> bool:
            self.latest[ref] = datum.value  # the newest wins; encoded when the page asks
            if ref == self._pose_port:
                pos = datum.value.data.position
                self.trail.append((float(pos.x), float(pos.y)))
            return True

        return offer

    async def stop(self) -> None:
        for s in self._subs:
            s.close()
        if self._server is not None:
            self._server.close()
            for t in list(self._clients):
                t.cancel()
            if self._clients:
                await asyncio.wait(self._clients)
            await self._server.wait_closed()

    # -- HTTP ------------------------------------------------------------------------------------------
    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        self._clients.add(task)
        try:
            try:
                async with asyncio.timeout(self.timeout):
                    method, path, body = await self._read(reader)
                status, ctype, data = await self._route(method, path, body)
            except _HttpError as e:
                status, ctype, data = e.status, "application/json", json.dumps({"ok": False, "error": str(e)}).encode()
            except TimeoutError:
                return
            head = (
                f"HTTP/1.1 {status} {_REASONS.get(status, '')}\r\nContent-Type: {ctype}\r\n"
                f"Content-Length: {len(data)}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n"
            )
            writer.write(head.encode() + data)
            with contextlib.suppress(ConnectionError):
                await writer.drain()
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        finally:
            self._clients.discard(task)
            writer.close()

    async def _read(self, reader: asyncio.StreamReader) -> tuple[str, str, bytes]:
        try:
            head = await reader.readuntil(b"\r\n\r\n")
        except asyncio.LimitOverrunError:
            raise _HttpError(413, f"request head over {MAX_HEAD} bytes") from None
        lines = head.decode("latin-1").split("\r\n")
        parts = lines[0].split(" ")
        if len(parts) != 3 or not parts[2].startswith("HTTP/1."):
            raise _HttpError(400, "not an HTTP/1.x request line")
        method, path = parts[0], parts[1].split("?", 1)[0]
        length = 0
        for line in lines[1:]:
            name, _, value = line.partition(":")
            if name.strip().lower() == "content-length":
                try:
                    length = int(value.strip())
                except ValueError:
                    raise _HttpError(400, "Content-Length is not a number") from None
        if length < 0 or length > MAX_BODY:
            raise _HttpError(413, f"a body is at most {MAX_BODY} bytes")
        body = await reader.readexactly(length) if length else b""
        return method, path, body

    async def _route(self, method: str, path: str, body: bytes) -> tuple[int, str, bytes]:
        if path in FILES:
            if method != "GET":
                raise _HttpError(405, f"{path}: GET only")
            name, ctype = FILES[path]
            return 200, ctype, (STATIC / name).read_bytes()
        if path == "/api/system" and method == "GET":
            return 200, "application/json", json.dumps(await self.system_view()).encode()
        if path == "/api/live" and method == "GET":
            return 200, "application/json", json.dumps(await self.live_view()).encode()
        if path == "/api/request":
            if method != "POST":
                raise _HttpError(405, "/api/request: POST only")
            return 200, "application/json", json.dumps(await self.request(body)).encode()
        raise _HttpError(404, f"no page {path[:100]}")

    # -- what the page shows -------------------------------------------------------------------------
    async def system_view(self) -> dict[str, Any]:
        instances = []
        contexts: dict[str, Any] = {}
        world: dict[str, Any] | None = None
        for row in await self.service.handle("ls", {}):
            prof = await self.service.handle("profile", {"instance": row["instance"]})
            conf = await self.service.handle("conf", {"instance": row["instance"]})
            ports = [
                {
                    "name": p["name"],
                    "direction": p["direction"],
                    "type": p["type"],
                    "connectors": [
                        {"id": k["id"], "from": k["from"], "to": k["to"], "stats": k["stats"]}
                        for k in p.get("connectors", [])
                        if isinstance(k, dict)
                    ],
                }
                for p in prof["ports"]
            ]
            instances.append({**row, "sets": list(conf["sets"]), "ports": ports, "last_error": prof.get("last_error")})
            ec = prof.get("execution_context")
            if ec:
                contexts[ec["name"]] = {"rate": ec.get("rate"), "stats": ec.get("stats")}
            shapes = _world_of(prof)
            if shapes is not None and (world is None or row["instance"] == self._world_instance):
                world = {k: shapes[k] for k in ("walls", "boxes", "circles")}
                self._world_instance = row["instance"]
        return {"instances": instances, "contexts": contexts, "world": world}

    async def _movers(self) -> list[Any]:
        """The world's movers [[x, y, r]] now, from its instance's extra status; [] when there is none."""
        if self._world_instance is None:
            return []
        try:
            prof = await self.service.handle("profile", {"instance": self._world_instance})
        except SystemServiceError:
            return []
        shapes = _world_of(prof)
        return shapes["movers"] if shapes is not None else []

    async def live_view(self) -> dict[str, Any]:
        return {
            "latest": jsonable(self.latest),
            "pose_port": self._pose_port,
            "trail": list(self.trail),
            "scan": await self._scan_points(),
            "movers": await self._movers(),
        }

    async def request(self, body: bytes) -> dict[str, Any]:
        try:
            msg = json.loads(body)
        except ValueError:
            return {"ok": False, "error": "a request is a JSON object"}
        if not isinstance(msg, dict) or msg.get("verb") not in VERBS:
            return {"ok": False, "error": f"the page may ask for {', '.join(VERBS)}"}
        verb = msg.pop("verb")
        try:
            return {"ok": True, "result": await self.service.handle(verb, msg)}
        except SystemServiceError as e:
            return {"ok": False, "error": str(e)}
