"""The live view's server (`rtcpy run --view`): the page and its API over real HTTP on 127.0.0.1, against a
running avoid system. The page itself, in a headless Chromium: tests/test_view_browser.py."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from .running import running_system, slow_crossing

ROOT = Path(__file__).resolve().parents[1]
AVOID = ROOT / "systems" / "avoid.yaml"


def get(url: str) -> Any:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


def post(url: str, msg: Any) -> Any:
    req = urllib.request.Request(
        url, data=json.dumps(msg).encode(), method="POST", headers={"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


@pytest.fixture(scope="module")
def view(tmp_path_factory: pytest.TempPathFactory) -> Any:
    tmp = tmp_path_factory.mktemp("view")
    with running_system(AVOID, tmp / "ctl", "--view", "--duration", "120", *slow_crossing(tmp)) as run:
        yield run.url, run.env


def test_the_page_and_its_script_are_served_from_loopback(view: Any) -> None:
    url, _ = view
    with urllib.request.urlopen(url, timeout=10) as r:
        html = r.read().decode()
    assert "<canvas" in html and 'src="/view.js"' in html and "http" not in html.replace(url, "")
    with urllib.request.urlopen(url + "view.js", timeout=10) as r:
        assert "api/live" in r.read().decode()
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(url + "nothing", timeout=10)
    assert e.value.code == 404


def test_the_robot_moves_in_the_live_data(view: Any) -> None:
    url, _ = view
    deadline = time.monotonic() + 30
    first = None
    while time.monotonic() < deadline:
        live = get(url + "api/live")
        pose = live["latest"].get(live["pose_port"] or "")
        if pose is not None:
            xy = (pose["data"]["position"]["x"], pose["data"]["position"]["y"])
            first = first or xy
            if abs(xy[0] - first[0]) + abs(xy[1] - first[1]) > 0.05:
                break
        time.sleep(0.2)
    else:
        pytest.fail("the robot did not move")
    assert len(live["trail"]) >= 2 and any(k.endswith(".state") for k in live["latest"])
    for _ in range(150):  # once the LRF service answers
        live = get(url + "api/live")
        if live["scan"]:
            break
        time.sleep(0.2)
    assert 100 < len(live["scan"]) <= 1081
    assert all(0.02 <= (x * x + y * y) ** 0.5 <= 60.0 for x, y in live["scan"])


def test_switching_mode1_from_the_page_gives_721_points(view: Any) -> None:
    url, env = view
    sys_view = get(url + "api/system")
    lrf = next(i for i in sys_view["instances"] if i["instance"] == "LRFCapture_URG0")
    assert "mode1" in lrf["sets"] and sys_view["contexts"]["main"]["rate"] == 40
    assert post(url + "api/request", {"verb": "conf", "instance": "LRFCapture_URG0", "action": "act", "set": "mode1"})[
        "ok"
    ]
    deadline = time.monotonic() + 30
    points = None
    while time.monotonic() < deadline:
        r = subprocess.run(
            [sys.executable, "-m", "rtcpy", "call", "LRFCapture_URG0.LRF", "getTotalScanPoints"],
            env=env,
            capture_output=True,
            text=True,
        )
        points = r.stdout.strip()
        if points == "721":
            break
        time.sleep(0.3)
    assert points == "721"


def test_a_refusal_is_the_clis_message(view: Any) -> None:
    url, _ = view
    a = post(url + "api/request", {"verb": "conf", "instance": "LRFCapture_URG0", "action": "act", "set": "nope"})
    assert not a["ok"] and "nope" in a["error"]
    a = post(url + "api/request", {"verb": "exit"})
    assert not a["ok"] and "may ask for" in a["error"]
    req = urllib.request.Request(url + "api/request", data=b"x" * (65 * 1024), method="POST")
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(req, timeout=10)
    assert e.value.code == 413


def test_rtcpy_view_serves_a_system_running_elsewhere(view: Any) -> None:
    """`rtcpy view` in its own process, through the control socket: the same page and API."""
    _, env = view
    p = subprocess.Popen(
        [sys.executable, "-m", "rtcpy", "view"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    try:
        assert p.stderr is not None
        m = None
        while m is None:
            line = p.stderr.readline()
            assert line, "rtcpy view ended before printing its address"
            m = re.search(r"rtcpy view: (http://127\.0\.0\.1:\d+/)", line)
        url = m.group(1)
        assert len(get(url + "api/system")["instances"]) == 7
        for _ in range(150):
            live = get(url + "api/live")
            if live["pose_port"] and live["latest"].get(live["pose_port"]) and live["scan"]:
                break
            time.sleep(0.2)
        assert live["latest"][live["pose_port"]]["data"]["position"]["x"] > 0 and len(live["scan"]) > 100
        a = post(url + "api/request", {"verb": "act", "instance": "Nobody0"})
        assert not a["ok"] and "Nobody0" in a["error"]
        port = url.rsplit(":", 1)[1].strip("/")
        again = subprocess.run(
            [sys.executable, "-m", "rtcpy", "view", "--port", port], env=env, capture_output=True, text=True, timeout=60
        )
        assert again.returncode == 1 and "Traceback" not in again.stderr
        assert f"rtcpy view: cannot serve on 127.0.0.1:{port}: Address already in use" in again.stderr
    finally:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(timeout=20)
        finally:
            if p.poll() is None:  # (BW9: one that ignored SIGINT was left under init)
                p.kill()
                p.wait()


def test_the_world_comes_through_the_api(view: Any) -> None:
    """The Simulator's world (through `profile`'s extra status, never from the component): /api/system has
    its static shapes exactly as the world file says, /api/live the person where the world says they are."""
    import yaml

    url, _ = view
    world = yaml.safe_load((ROOT / "configs" / "worlds" / "default.yaml").read_text())
    shapes = get(url + "api/system")["world"]
    assert shapes["walls"] == world["walls"] and shapes["circles"] == []
    (cx, cy), (w, h) = world["boxes"][0]["center"], world["boxes"][0]["size"]
    corners = sorted(map(tuple, shapes["boxes"][0]))
    assert corners == sorted((round(cx + sx * w / 2, 3), round(cy + sy * h / 2, 3)) for sx in (-1, 1) for sy in (-1, 1))
    mover = world["movers"][0]
    ys = set()
    deadline = time.monotonic() + 60
    while len(ys) < 3 and time.monotonic() < deadline:
        (x, y, r), *rest = get(url + "api/live")["movers"]
        assert not rest and r == mover["radius"] and x == mover["path"][0][0]
        assert mover["path"][0][1] <= y <= mover["path"][1][1]
        ys.add(y)
        time.sleep(0.3)
    assert len(ys) >= 3, f"the person does not move: {sorted(ys)}"


# -- the HTTP server in process: who may ask, and the bounds ---------------------------------------------------
PIPELINE = ROOT / "systems" / "examples" / "pipeline.yaml"


async def _exchange(port: int, raw: bytes, *, read_timeout: float = 10.0) -> tuple[int, bytes]:
    """Send `raw` bytes to 127.0.0.1:`port`, read until the server closes: (status, body); status 0 when the
    server closed without an answer."""
    import asyncio

    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(raw)
    await writer.drain()
    async with asyncio.timeout(read_timeout):
        answer = await reader.read()
    writer.close()
    if not answer:
        return 0, b""
    head, _, body = answer.partition(b"\r\n\r\n")
    return int(head.split(b" ")[1]), body


def _post(
    port: int, body: bytes, *, host: str | None = None, extra: str = "", ctype: str = "application/json"
) -> bytes:
    host = host or f"127.0.0.1:{port}"
    ct = f"Content-Type: {ctype}\r\n" if ctype else ""
    return (
        f"POST /api/request HTTP/1.1\r\nHost: {host}\r\n{ct}{extra}Content-Length: {len(body)}\r\n\r\n".encode() + body
    )


def _in_process(check: Any, **server_kw: Any) -> Any:
    """Run `check(server, service, system)` against the pipeline system served by a ViewServer, real clock."""
    import asyncio

    from rtcpy import load_system
    from rtcpy._front.view.server import ViewServer
    from rtcpy._system.service import SystemService

    async def main() -> Any:
        system = load_system(PIPELINE)
        service = SystemService(system)
        await system.start()
        service.started()
        server = ViewServer(service, **server_kw)
        await server.start()
        try:
            return await check(server, service, system)
        finally:
            await server.stop()
            await service.close()
            await system.stop()

    return asyncio.run(main())


DEACT = b'{"verb":"deact","instance":"Scaler0"}'


def test_a_forged_host_or_origin_or_a_text_post_changes_nothing() -> None:
    """The reviewer's curl (another website or a rebound DNS name): 403/415, Scaler0 stays ACTIVE; the page's
    own request (its Host, its Origin, application/json) deactivates it."""

    async def check(server: Any, service: Any, system: Any) -> None:
        port = server.port
        scaler = system.components["Scaler0"]
        evil = "Origin: http://evil.example\r\n"
        for raw, status in (
            (_post(port, DEACT, host="evil.example", extra=evil, ctype="text/plain"), 403),
            (_post(port, DEACT, host="evil.example"), 403),  # DNS rebinding: the browser sends the evil name
            (_post(port, DEACT, host=f"127.0.0.1:{port + 1}"), 403),
            (_post(port, DEACT, extra=evil), 403),  # right Host, another site's page
            (_post(port, DEACT, extra="Origin: null\r\n"), 403),
            (_post(port, DEACT, ctype="text/plain"), 415),  # a "simple" cross-site request needs no preflight
            (_post(port, DEACT, ctype=""), 415),
            (f"GET /api/system HTTP/1.1\r\nHost: evil.example:{port}\r\n\r\n".encode(), 403),
            (b"GET / HTTP/1.1\r\n\r\n", 403),  # no Host at all
        ):
            got, body = await _exchange(port, raw)
            assert got == status, (raw, body)
            assert scaler.lifecycle_state.value == "ACTIVE"
        assert server.refused == 9
        status, body = await _exchange(port, f"GET / HTTP/1.1\r\nHost: localhost:{port}\r\n\r\n".encode())
        assert status == 200 and b"<canvas" in body
        own = f"Origin: http://127.0.0.1:{port}\r\n"
        status, body = await _exchange(port, _post(port, DEACT, extra=own, ctype="application/json; charset=utf-8"))
        assert status == 200 and json.loads(body)["ok"], body
        assert scaler.lifecycle_state.value == "INACTIVE"

    _in_process(check)


def test_the_http_bounds_head_length_and_idle_peers() -> None:

    from rtcpy._front.view.server import MAX_HEAD

    async def check(server: Any, service: Any, system: Any) -> None:
        port = server.port
        host = f"Host: 127.0.0.1:{port}\r\n"
        big = f"GET / HTTP/1.1\r\n{host}X-Pad: {'a' * MAX_HEAD}\r\n\r\n".encode()
        assert (await _exchange(port, big))[0] == 413
        no_length = f"POST /api/request HTTP/1.1\r\n{host}Content-Type: application/json\r\n\r\n".encode() + DEACT
        assert (await _exchange(port, no_length))[0] == 411
        assert system.components["Scaler0"].lifecycle_state.value == "ACTIVE"
        # an idle peer (half a request line, then nothing): closed without an answer after `timeout`
        assert await _exchange(port, b"GET / HT", read_timeout=5.0) == (0, b"")
        assert not server._clients

    _in_process(check, timeout=0.5)


def test_idle_connections_give_their_slot_and_the_system_view_is_shared() -> None:
    """MAX_CLIENTS idle connections held open (the breaker's lock-out: 503 for ~5 s, again and again): a
    request that comes takes the slot of the longest idle one (counted) and is answered. Many requests within
    SYSTEM_TTL cost one computation of the system view (counted: the service's `conf` calls)."""
    import asyncio

    from rtcpy._front.view.server import MAX_CLIENTS

    async def check(server: Any, service: Any, system: Any) -> None:
        port = server.port
        held = [await asyncio.open_connection("127.0.0.1", port) for _ in range(MAX_CLIENTS)]
        for _ in range(100):
            if len(server._clients) == MAX_CLIENTS:
                break
            await asyncio.sleep(0.01)
        assert len(server._clients) == MAX_CLIENTS
        get = f"GET /api/system HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode()
        for n in range(1, 4):  # each time the slots are all taken by idle connections
            status, body = await _exchange(port, get)
            assert status == 200, body
            assert server.evicted == n
            held.append(await asyncio.open_connection("127.0.0.1", port))
            for _ in range(100):
                if len(server._clients) == MAX_CLIENTS:
                    break
                await asyncio.sleep(0.01)
        for _, w in held:
            w.close()
        for _ in range(100):
            if not server._clients:
                break
            await asyncio.sleep(0.05)
        server._system_cache = None
        calls = {"conf": 0}
        handle = service.handle

        async def counting(verb: str, payload: Any) -> Any:
            calls[verb] = calls.get(verb, 0) + 1
            return await handle(verb, payload)

        service.handle = counting
        answers = await asyncio.gather(*(_exchange(port, get) for _ in range(5)))
        answers += [await _exchange(port, get) for _ in range(3)]
        assert all(s == 200 for s, _ in answers)
        assert calls["conf"] == len(system.components)  # one view for eight requests
        own = f"Origin: http://127.0.0.1:{port}\r\n"
        assert (await _exchange(port, _post(port, DEACT, extra=own)))[0] == 200
        status, body = await _exchange(port, get)
        scaler = next(i for i in json.loads(body)["instances"] if i["instance"] == "Scaler0")
        assert scaler["state"] == "INACTIVE"  # a request from the page is seen at once, not a second later

    _in_process(check, timeout=2.0)


def test_only_when_every_slot_serves_a_request_is_the_next_one_503() -> None:
    """Every slot busy with a request (a POST whose body is on its way counts as still sending; here the
    requests are held inside the service): the next connection gets 503, nothing is evicted."""
    import asyncio

    from rtcpy._front.view.server import MAX_CLIENTS

    async def check(server: Any, service: Any, system: Any) -> None:
        port = server.port
        gate = asyncio.Event()
        handle = service.handle

        async def held(verb: str, payload: Any) -> Any:
            await gate.wait()
            return await handle(verb, payload)

        service.handle = held
        server._system_cache = None
        get = f"GET /api/system HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode()
        pending = [asyncio.ensure_future(_exchange(port, get)) for _ in range(MAX_CLIENTS)]
        for _ in range(200):
            if len(server._clients) == MAX_CLIENTS and not server._waiting:
                break
            await asyncio.sleep(0.01)
        status, body = await _exchange(port, b"")  # answered before it reads anything
        assert status == 503 and b"at most" in body and server.evicted == 0
        gate.set()
        done = await asyncio.gather(*pending, return_exceptions=True)
        assert all(not isinstance(d, BaseException) and d[0] == 200 for d in done), done

    _in_process(check, timeout=5.0)


def test_two_host_or_two_content_length_headers_are_400() -> None:
    """RFC 9112 §3.2 (a request with more than one Host) and §6.3 (differing Content-Lengths): 400, and the
    request does nothing."""

    async def check(server: Any, service: Any, system: Any) -> None:
        port = server.port
        me = f"127.0.0.1:{port}"
        two_hosts = f"GET /api/system HTTP/1.1\r\nHost: {me}\r\nHost: evil.example\r\n\r\n".encode()
        assert (await _exchange(port, two_hosts))[0] == 400
        assert (await _exchange(port, two_hosts.replace(b"evil.example", me.encode())))[0] == 400
        two_lengths = _post(port, DEACT, extra=f"Content-Length: {len(DEACT) - 1}\r\n")
        assert (await _exchange(port, two_lengths))[0] == 400
        assert system.components["Scaler0"].lifecycle_state.value == "ACTIVE"
        assert (await _exchange(port, f"GET / HTTP/1.1\r\nHost: {me}\r\n\r\n".encode()))[0] == 200

    _in_process(check)


def test_the_system_snapshot_costs_the_loop_a_bounded_share_whatever_the_clients(vrun: Any) -> None:
    """A system view that takes 1.5 s to make (900 instances on a busy loop), 20 pages each asking again 1 s
    after its answer, for 60 s of the clock: the view is made at most once per (1 + SYSTEM_COST) × its cost,
    encoded once for all (the same bytes to every page). Before: remade at each request 1 s after the last
    answer, its 585 KB encoded once per client."""
    import asyncio

    from rtcpy._front.view.server import SYSTEM_COST, ViewServer

    cost, horizon = 1.5, 60.0

    async def main() -> tuple[int, int, float]:
        server = ViewServer(service=None)

        async def slow() -> dict[str, Any]:
            await asyncio.sleep(cost)
            return {"instances": [], "contexts": {}, "world": None}

        server._compute_system_view = slow  # type: ignore[method-assign]
        loop = asyncio.get_running_loop()
        end = loop.time() + horizon
        answers: list[bytes] = []

        async def page() -> None:
            while loop.time() < end:
                answers.append(await server._system_bytes())
                await asyncio.sleep(1.0)

        await asyncio.gather(*(page() for _ in range(20)))
        return server.system_views, len({id(a) for a in answers}), len(answers)

    views, distinct, n = vrun(main())
    assert views <= horizon / (cost * (1 + SYSTEM_COST)) + 1  # ≤ 20 % of the loop: 9 views, not 24
    assert distinct == views and n >= 20 * views  # every page got the snapshot's bytes, encoded once


def test_a_view_port_in_use_is_one_line(tmp_path: Path) -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        env = {**os.environ, "PYTHONPATH": str(ROOT), "RTCPY_CONTROL_DIR": str(tmp_path)}
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "rtcpy",
                "run",
                str(PIPELINE),
                "--headless",
                "--clock",
                "virtual",
                "--duration",
                "1",
                "--view",
                "--view-port",
                str(port),
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert f"--view: cannot serve on 127.0.0.1:{port}: Address already in use" in r.stderr


def test_obstacles_go_to_the_page_as_finite_circles_once_per_datum() -> None:
    """The page's encoding of TimedObstacles: x, y, r of the finite rows; made once per datum, for any
    number of pages; a non-finite pose never enters the trail."""
    import math

    import numpy as np

    from rtcpy._front.view.server import ViewServer
    from rtcpy._system.service import Datum
    from rtcpy_idl import IIS, RTC

    v = ViewServer(None)
    xyr = np.array([[1.0, 2.0, 0.1], [math.nan, 0.0, 0.1], [3.0, math.inf, 0.2], [0.5, -0.25, 0.05]])
    v._offer("U0.obstacle")(Datum(1, RTC.TimedObstacles.from_xyr(xyr, RTC.Time(1, 2))))
    first = v._encode("U0.obstacle")
    assert first == {
        "tm": {"sec": 1, "nsec": 2},
        "obstacles": [{"x": 1.0, "y": 2.0, "r": 0.1}, {"x": 0.5, "y": -0.25, "r": 0.05}],
    }
    assert v._encode("U0.obstacle") is first  # not made again for the next page
    v._offer("U0.obstacle")(Datum(2, RTC.TimedObstacles.from_xyr(xyr[:1], RTC.Time(1, 3))))
    assert len(v._encode("U0.obstacle")["obstacles"]) == 1
    v._pose_port = "S0.pose"
    offer = v._offer("S0.pose")
    for x in (0.1234567, math.nan, 0.2):
        pose = IIS.TimedPose2D()
        pose.data.position.x = x
        offer(Datum(0, pose))
    assert list(v.trail) == [(0.123, 0.0), (0.2, 0.0)]


def test_live_answers_carry_the_trails_tail_and_the_page_asks_for_the_whole_once(vrun: Any) -> None:
    """The trail (up to 2,000 poses, ~34 KB of JSON) went whole in every /api/live answer, 10 times a second:
    now the last TRAIL_TAIL poses with `trail_end` (poses ever added); /api/trail gives the whole for a page
    that starts or fell behind. Tail + whole rebuild the trail exactly."""
    from rtcpy._front.view.server import TRAIL, TRAIL_TAIL, ViewServer
    from rtcpy._system.service import Datum
    from rtcpy_idl import IIS

    v = ViewServer(None)
    v._pose_port = "S0.pose"
    offer = v._offer("S0.pose")
    copy: list[list[float]] = []
    end = 0

    def poses(n: int) -> None:
        for _ in range(n):
            pose = IIS.TimedPose2D()
            pose.data.position.x = v.trail_end / 1000
            offer(Datum(0, pose))

    async def poll() -> dict[str, Any]:
        return json.loads(json.dumps(await v.live_view()))

    for n in (3, 50, 1, TRAIL_TAIL, 700, 2 * TRAIL):  # as the page does (view.js extendTrail)
        poses(n)
        live = vrun(poll())
        assert len(live["trail"]) == min(TRAIL_TAIL, v.trail_end) and live["trail_end"] == v.trail_end
        first = live["trail_end"] - len(live["trail"])
        if first > end:
            whole = json.loads(json.dumps(v.trail_view()))
            copy, end = whole["trail"], whole["trail_end"]
        else:
            copy += live["trail"][end - first :]
            end = live["trail_end"]
        copy = copy[-TRAIL:]
        assert copy == [list(p) for p in v.trail]
