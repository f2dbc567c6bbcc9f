"""`rtcpy run FILE --view`: a page on 127.0.0.1 that shows the running system, through the system service.

    GET  /                 the page (static/index.html, static/view.js: shipped, no CDN)
    GET  /api/system       instances (state, set, sets), their ports and connectors with counters, contexts,
                           the static world (walls, boxes, posts) when an instance says it (below)
    GET  /api/live         the newest datum of each watched OutPort (poses, obstacles, states, velocities),
                           the end of the robot's trail (its last TRAIL_TAIL poses and `trail_end`, the number
                           of poses ever added), the newest scan as points [m], the movers
    GET  /api/trail        the whole trail (the last TRAIL poses) and `trail_end`: the page asks once, then
                           extends its own copy from /api/live's tail (asks again only after a gap)

The world comes through the management API like everything else: an instance whose extra status
(`DataFlowComponent.extra_status`, in `profile`) has a key ``world`` = {walls [[x1, y1, x2, y2]], boxes
[[[x, y] × 4]], circles [[x, y, r]], movers [[x, y, r]], t} [m, world frame] is the world's source (the
Simulator). The static part goes with /api/system (once a second), the movers with /api/live (asked at each
poll of the page, so people move at its rate).
    POST /api/request      {"verb": act|deact|reset|conf, ...}: the service's answer, or its refusal as the
                           CLI shows it ({"ok": false, "error": "..."})

The server listens on the loopback interface only, and answers only its own page. Another website open in
the same browser can make it send requests (a form, a `fetch` with `mode: "no-cors"`, a DNS name rebound to
127.0.0.1), so every request must name this server in its Host (``127.0.0.1:PORT`` or ``localhost:PORT``:
a rebound name is refused), and a POST must come from the page itself: Origin absent (not a browser) or the
page's own origin ``http://HOST``, and ``Content-Type: application/json`` (a browser sends that
cross-origin only after a CORS preflight, which this server never grants). Refused with 403 (415 for the
content type).

Requests are bounded: the request line and headers within `MAX_HEAD` bytes (413), a body within `MAX_BODY`
bytes with a Content-Length (411 without one on a POST), one Host and at most one Content-Length (400, RFC
9112 §3.2 and §6.3), `head_timeout` seconds (`HEAD_TIMEOUT` = 1 s) from the connection to a complete request
and `timeout` seconds to take the answer (an idle or slow peer is cut off; a request to the system, once
accepted, runs to its end), at most `MAX_CLIENTS` connections at a time. A connection beyond them takes the
slot of the one that has waited longest for its request without sending it (counted: `evicted`), so idle
connections cannot lock the page out; only when every slot is serving a request is it answered 503. One
request per connection. Watching a port costs its writer one append (the service's observer).

The system view (`ls`, `profile` and `conf` of every instance; 585 KB of JSON and 1.3-2.4 s on a saturated
loop of 900 instances) is a snapshot shared by every client, encoded once: it is made again no sooner than
`SYSTEM_TTL` after the last one was finished, and never sooner than `SYSTEM_COST` times what that one took
(so however many pages ask, making it costs the loop at most 1 / (1 + SYSTEM_COST) = 20 % of its time; a
request from the page makes the next one fresh, within that floor). The movers are made at most once a
`MOVERS_TTL`, the live answer once a `LIVE_TTL` (each datum turned into JSON data once); the page chains its
requests (the next poll is set once the last answer came), so a slow system or browser never piles them up.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from rtcpy_idl import RTC

from ..._jsonable import jsonable
from ..._system.service import Datum, Subscription, SystemService, SystemServiceError

__all__ = ["ViewServer"]

log = logging.getLogger("rtcpy.view")

STATIC = Path(__file__).parent / "static"
FILES = {"/": ("index.html", "text/html; charset=utf-8"), "/view.js": ("view.js", "text/javascript; charset=utf-8")}
MAX_HEAD = 16 * 1024  # [bytes] request line and headers
MAX_BODY = 64 * 1024  # [bytes]
MAX_CLIENTS = 64  # connections served at a time (a page keeps at most two: its /api/live and /api/system polls)
HEAD_TIMEOUT = 1.0  # [s] from the connection to a complete request (a browser sends it at once)
SYSTEM_TTL = 1.0  # [s] a system view is reused at least this long after it was made
SYSTEM_COST = 4.0  # the next system view waits at least this many times what the last one took to make
MOVERS_TTL = 0.2  # [s] the movers likewise (the page asks 10 times a second)
LIVE_TTL = 0.05  # [s] /api/live's encoded answer is shared by the pages asking within this
TRAIL = 2000  # poses kept for the trail
TRAIL_TAIL = 64  # poses of the trail in each /api/live answer (1.6 s at 40 Hz: the page polls at 10 Hz)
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


_REASONS = {
    200: "OK",
    400: "Bad Request",
    403: "Forbidden",
    404: "Not Found",
    405: "Method Not Allowed",
    411: "Length Required",
    413: "Payload Too Large",
    415: "Unsupported Media Type",
    500: "Internal Server Error",
    503: "Service Unavailable",
}


@dataclass
class _Request:
    method: str
    path: str
    headers: dict[str, str]  # lower-case names; a repeated header keeps its last value
    body: bytes


class ViewServer:
    """Serve the page for `service` on 127.0.0.1:`port` (0: any free port; `url` says which). `service` is
    the system service, or anything with its `handle` and `subscribe` (`remote.RemoteService`: `rtcpy view`)."""

    def __init__(
        self, service: SystemService | Any, port: int = 0, *, timeout: float = 5.0, head_timeout: float = HEAD_TIMEOUT
    ) -> None:
        self.service, self.port, self.timeout, self.head_timeout = service, port, timeout, head_timeout
        self.latest: dict[str, Any] = {}
        self._encoded: dict[str, Any] = {}  # port → its newest datum as JSON data, made once per datum
        self.trail: deque[tuple[float, float]] = deque(maxlen=TRAIL)
        self.trail_end = 0  # poses ever added to the trail (the index after the newest)
        self._pose_port: str | None = None
        self._scan_port: str | None = None
        self._lrf_port: str | None = None
        self._scan: Any = None
        self._geometry: tuple[int, float, float] | None = None  # (points, angle of data[0] from the front, step)
        self._world_instance: str | None = None  # the instance whose extra status has the world
        self._subs: list[Subscription] = []
        self._server: asyncio.Server | None = None
        self._clients: dict[asyncio.Task[None], asyncio.StreamWriter] = {}  # connections being served
        self._waiting: dict[asyncio.Task[None], float] = {}  # those still sending their request: since when
        self.evicted = 0  # connections that had sent no request, closed to make room for a new one
        self._system_cache: tuple[float, dict[str, Any], bytes] | None = None  # (loop time when made, view, JSON)
        self._system_cost = 0.0  # [s of the loop clock] what making the last system view took
        self._system_fresh = False  # a request changed the system: the next view is made as soon as allowed
        self.system_views = 0  # system views made (each shared by every client until the next)
        self._system_lock = asyncio.Lock()  # one computation at a time; the others wait for its result
        self._movers_cache: tuple[float, list[Any]] | None = None
        self._live_cache: tuple[float, bytes] | None = None
        self._faults: set[str] = set()  # kinds of exceptions already logged
        self.refused = 0  # requests answered 403/411/413/415/503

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
            self._encoded.pop(ref, None)
            pos = datum.value.data.position if ref == self._pose_port else None
            if pos is not None and math.isfinite(pos.x) and math.isfinite(pos.y):
                self.trail.append((round(float(pos.x), 3), round(float(pos.y), 3)))  # [m], to the mm: half the JSON
                self.trail_end += 1
            return True

        return offer

    async def stop(self) -> None:
        for s in self._subs:
            s.close()
        if self._server is not None:
            self._server.close()
            # closing a connection ends its task (its read or write fails); a cancelled connection task
            # would make asyncio's stream callback log a CancelledError as an error
            for w in list(self._clients.values()):
                w.transport.abort()
            if self._clients:
                _, late = await asyncio.wait(list(self._clients), timeout=self.timeout)
                for t in late:
                    t.cancel()
            await self._server.wait_closed()

    # -- HTTP ------------------------------------------------------------------------------------------
    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        assert task is not None
        busy = len(self._clients) >= MAX_CLIENTS and not self._evict_idle()
        self._clients[task] = writer
        try:
            try:
                if busy:
                    raise _HttpError(503, f"at most {MAX_CLIENTS} connections at a time, each serving a request")
                self._waiting[task] = asyncio.get_running_loop().time()
                try:
                    async with asyncio.timeout(self.head_timeout):  # to send the request
                        req = await self._read(reader)
                finally:
                    self._waiting.pop(task, None)
                self._check_origin(req)
                # not cut short: a request to the system (act, conf) runs to its end once accepted
                status, ctype, data = await self._route(req.method, req.path, req.body)
            except _HttpError as e:
                status, ctype = e.status, "application/json"
                data = json.dumps({"ok": False, "error": str(e)}).encode()
                if status in (403, 411, 413, 415, 503):
                    self.refused += 1
            except (TimeoutError, ConnectionError, asyncio.IncompleteReadError):
                raise
            except Exception as e:  # a fault of the view itself: said once per kind, the page gets a 500
                status, ctype = 500, "application/json"
                data = json.dumps({"ok": False, "error": f"{type(e).__name__}: {e}"}).encode()
                if type(e).__name__ not in self._faults:
                    self._faults.add(type(e).__name__)
                    log.exception("view: a request failed")
            async with asyncio.timeout(self.timeout):  # to take the answer
                await self._answer(writer, status, ctype, data)
        except (TimeoutError, ConnectionError, asyncio.IncompleteReadError):
            pass  # an idle, slow or vanished peer: cut off
        finally:
            self._clients.pop(task, None)
            writer.close()

    def _evict_idle(self) -> bool:
        """Close the connection that has waited longest for its request without sending it, to make room
        for a new one; False when every connection is serving a request."""
        if not self._waiting:
            return False
        task = min(self._waiting, key=self._waiting.__getitem__)
        del self._waiting[task]
        writer = self._clients.pop(task, None)
        if writer is not None:
            writer.transport.abort()  # its read fails: its task ends without an answer
        self.evicted += 1
        return True

    @staticmethod
    async def _answer(writer: asyncio.StreamWriter, status: int, ctype: str, data: bytes) -> None:
        head = (
            f"HTTP/1.1 {status} {_REASONS.get(status, '')}\r\nContent-Type: {ctype}\r\n"
            f"Content-Length: {len(data)}\r\nCache-Control: no-store\r\nConnection: close\r\n\r\n"
        )
        writer.write(head.encode() + data)
        await writer.drain()

    def _check_origin(self, req: _Request) -> None:
        """403 unless the request names this server (Host) and, for a POST, comes from its page (Origin,
        Content-Type): the module docstring says why."""
        host = req.headers.get("host", "")
        if host not in (f"127.0.0.1:{self.port}", f"localhost:{self.port}"):
            raise _HttpError(403, f"Host must be 127.0.0.1:{self.port} or localhost:{self.port}, not {host[:100]!r}")
        if req.method != "POST":
            return
        origin = req.headers.get("origin")
        if origin is not None and origin != f"http://{host}":
            raise _HttpError(403, f"Origin must be absent or http://{host}, not {origin[:100]!r}")
        ctype = req.headers.get("content-type", "").split(";", 1)[0].strip().lower()
        if ctype != "application/json":
            raise _HttpError(415, f"a POST is application/json, not {ctype[:100]!r}")

    async def _read(self, reader: asyncio.StreamReader) -> _Request:
        try:
            head = await reader.readuntil(b"\r\n\r\n")
        except asyncio.LimitOverrunError:
            raise _HttpError(413, f"request head over {MAX_HEAD} bytes") from None
        lines = head.decode("latin-1").split("\r\n")
        parts = lines[0].split(" ")
        if len(parts) != 3 or not parts[2].startswith("HTTP/1."):
            raise _HttpError(400, "not an HTTP/1.x request line")
        method, path = parts[0], parts[1].split("?", 1)[0]
        headers: dict[str, str] = {}
        for line in lines[1:]:
            name, sep, value = line.partition(":")
            if sep:
                key = name.strip().lower()
                if key in headers and key in ("host", "content-length"):  # RFC 9112 §3.2, §6.3: 400
                    raise _HttpError(400, f"more than one {name.strip()[:40]} header")
                headers[key] = value.strip()
        length = 0
        if "content-length" in headers:
            try:
                length = int(headers["content-length"])
            except ValueError:
                raise _HttpError(400, "Content-Length is not a number") from None
        elif method == "POST":
            raise _HttpError(411, "a POST needs a Content-Length")
        if length < 0 or length > MAX_BODY:
            raise _HttpError(413, f"a body is at most {MAX_BODY} bytes")
        body = await reader.readexactly(length) if length else b""
        return _Request(method, path, headers, body)

    async def _route(self, method: str, path: str, body: bytes) -> tuple[int, str, bytes]:
        if path in FILES:
            if method != "GET":
                raise _HttpError(405, f"{path}: GET only")
            name, ctype = FILES[path]
            return 200, ctype, (STATIC / name).read_bytes()
        if path == "/api/system" and method == "GET":
            return 200, "application/json", await self._system_bytes()
        if path == "/api/trail" and method == "GET":
            return 200, "application/json", json.dumps(self.trail_view()).encode()
        if path == "/api/live" and method == "GET":
            return 200, "application/json", await self._live_bytes()
        if path == "/api/request":
            if method != "POST":
                raise _HttpError(405, "/api/request: POST only")
            return 200, "application/json", json.dumps(await self.request(body)).encode()
        raise _HttpError(404, f"no page {path[:100]}")

    # -- what the page shows -------------------------------------------------------------------------
    async def system_view(self) -> dict[str, Any]:
        """The system as the page draws it: the shared snapshot (module docstring: how often it is made)."""
        return (await self._system_snapshot())[1]

    async def _system_bytes(self) -> bytes:
        return (await self._system_snapshot())[2]

    async def _system_snapshot(self) -> tuple[float, dict[str, Any], bytes]:
        """(when it was finished [s, loop clock], the view, its JSON), made again only when it is due: no
        sooner than `SYSTEM_TTL` after the last was finished, and never sooner than `SYSTEM_COST` × what the
        last took; after a request from the page, as soon as that floor allows (the asker waits for it, so it
        sees what it did). One is made at a time; the others wait for it."""
        async with self._system_lock:
            loop = asyncio.get_running_loop()
            now = loop.time()
            cache = self._system_cache
            floor = SYSTEM_COST * self._system_cost
            if cache is not None and self._system_fresh and now - cache[0] < floor:
                await asyncio.sleep(floor - (now - cache[0]))  # what the page just did is in the next view
                now = loop.time()
            if cache is None or self._due(now - cache[0]):
                self._system_fresh = False
                view = await self._compute_system_view()
                data = json.dumps(view).encode()
                done = loop.time()
                self._system_cost = done - now
                self.system_views += 1
                cache = self._system_cache = (done, view, data)
            return cache

    def _due(self, age: float) -> bool:
        """Whether a snapshot `age` seconds old is to be made again (`_system_snapshot`)."""
        floor = SYSTEM_COST * self._system_cost
        return age >= floor and (self._system_fresh or age >= SYSTEM_TTL)

    def forget_system_view(self) -> None:
        """After a request that changes the system, the next view is made as soon as the cost floor allows."""
        self._system_fresh = True

    async def _compute_system_view(self) -> dict[str, Any]:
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
        now = asyncio.get_running_loop().time()
        if self._movers_cache is not None and now - self._movers_cache[0] < MOVERS_TTL:
            return self._movers_cache[1]
        try:
            prof = await self.service.handle("profile", {"instance": self._world_instance})
        except SystemServiceError:
            return []
        shapes = _world_of(prof)
        movers = shapes["movers"] if shapes is not None else []
        self._movers_cache = (now, movers)
        return movers

    def _encode(self, ref: str) -> Any:
        """The newest datum of `ref` as JSON data, once per datum for every client. Obstacles go as
        {tm, obstacles: [{x, y, r}]} [m, robot frame] from their array (the page draws nothing else; the
        generic encoding of 200 structs cost ~6 ms a request), rows that are not finite left out."""
        if ref not in self._encoded:
            value = self.latest[ref]
            if isinstance(value, RTC.TimedObstacles) and isinstance(value.obstacles, np.ndarray):
                xyr = value.xyr
                xyr = np.round(xyr[np.isfinite(xyr).all(axis=1)], 4)
                rows = [{"x": x, "y": y, "r": r} for x, y, r in xyr.tolist()]
                self._encoded[ref] = {"tm": jsonable(value.tm), "obstacles": rows}
            else:
                self._encoded[ref] = jsonable(value)
        return self._encoded[ref]

    async def _live_bytes(self) -> bytes:
        """/api/live's answer, encoded at most once a `LIVE_TTL` for every page together."""
        now = asyncio.get_running_loop().time()
        if self._live_cache is None or now - self._live_cache[0] >= LIVE_TTL:
            self._live_cache = (now, json.dumps(await self.live_view(), allow_nan=False).encode())
        return self._live_cache[1]

    async def live_view(self) -> dict[str, Any]:
        return {
            "latest": {ref: self._encode(ref) for ref in self.latest},
            "pose_port": self._pose_port,
            "trail": list(itertools.islice(self.trail, max(0, len(self.trail) - TRAIL_TAIL), None)),
            "trail_end": self.trail_end,
            "scan": await self._scan_points(),
            "movers": await self._movers(),
        }

    def trail_view(self) -> dict[str, Any]:
        """The whole trail [[x, y] m] and the number of poses ever added (the page's copy starts from it)."""
        return {"trail": list(self.trail), "trail_end": self.trail_end}

    async def request(self, body: bytes) -> dict[str, Any]:
        try:
            msg = json.loads(body)
        except ValueError:
            return {"ok": False, "error": "a request is a JSON object"}
        if not isinstance(msg, dict) or msg.get("verb") not in VERBS:
            return {"ok": False, "error": f"the page may ask for {', '.join(VERBS)}"}
        verb = msg.pop("verb")
        self.forget_system_view()
        try:
            return {"ok": True, "result": await self.service.handle(verb, msg)}
        except SystemServiceError as e:
            return {"ok": False, "error": str(e)}
        finally:
            self.forget_system_view()
