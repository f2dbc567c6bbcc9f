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

ROOT = Path(__file__).resolve().parents[1]
AVOID = ROOT / "systems" / "avoid.yaml"


def get(url: str) -> Any:
    with urllib.request.urlopen(url, timeout=10) as r:
        return json.loads(r.read())


def post(url: str, msg: Any) -> Any:
    req = urllib.request.Request(url, data=json.dumps(msg).encode(), method="POST")
    with urllib.request.urlopen(req, timeout=10) as r:
        return json.loads(r.read())


@pytest.fixture(scope="module")
def view(tmp_path_factory: pytest.TempPathFactory) -> Any:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RTCPY_CONTROL_DIR": str(tmp_path_factory.mktemp("ctl"))}
    p = subprocess.Popen(
        [sys.executable, "-m", "rtcpy", "run", str(AVOID), "--headless", "--view", "--duration", "120"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    url = None
    assert p.stderr is not None
    deadline = time.monotonic() + 60
    while url is None and time.monotonic() < deadline:
        line = p.stderr.readline()
        m = re.search(r"rtcpy view: (http://127\.0\.0\.1:\d+/)", line)
        if m:
            url = m.group(1)
    assert url is not None, "no view address printed"
    yield url, env
    p.send_signal(signal.SIGINT)
    p.wait(timeout=30)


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
    finally:
        p.send_signal(signal.SIGINT)
        p.wait(timeout=20)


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
