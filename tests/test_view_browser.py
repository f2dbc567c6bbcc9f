"""The live page in a real headless Chromium (Debian's `chromium`), driven over the DevTools protocol: the page
loads, the robot moves, switching LRFCapture_URG0 to `mode1` from the page's set selector makes
getTotalScanPoints 721. Screenshots go to out/ (test artefacts, gitignored).

Chromium is installed with apt-get when missing and this process may (root); otherwise the tests are skipped,
saying so."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import re
import shutil
import socket
import struct
import subprocess
import sys
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .running import running_system, slow_crossing

ROOT = Path(__file__).resolve().parents[1]
AVOID = ROOT / "systems" / "avoid.yaml"
OUT = ROOT / "out"


def _chromium() -> str:
    for name in ("chromium", "chromium-browser"):
        found = shutil.which(name)
        if found:
            return found
    if os.geteuid() == 0 and shutil.which("apt-get"):
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(["apt-get", "install", "-y", "-q", "chromium"], env=env, capture_output=True, timeout=900)
        found = shutil.which("chromium")
        if found:
            return found
    pytest.skip("no chromium here and `apt-get install chromium` was not possible: the browser test cannot run")


class DevTools:
    """The smallest DevTools-protocol client: one WebSocket (RFC 6455: masked frames out, plain frames in)."""

    def __init__(self, ws_url: str) -> None:
        m = re.match(r"ws://([\d.]+):(\d+)(/.*)", ws_url)
        assert m, ws_url
        self.sock = socket.create_connection((m.group(1), int(m.group(2))), timeout=30)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            f"GET {m.group(3)} HTTP/1.1\r\nHost: {m.group(1)}:{m.group(2)}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        assert b" 101 " in head.split(b"\r\n")[0], head
        self.next_id = 0

    def _recv_exact(self, n: int) -> bytes:
        buf = b""
        while len(buf) < n:
            chunk = self.sock.recv(n - len(buf))
            if not chunk:
                raise ConnectionError("DevTools closed")
            buf += chunk
        return buf

    def _frame(self) -> bytes:
        data = b""
        while True:
            b0, b1 = self._recv_exact(2)
            n = b1 & 0x7F
            if n == 126:
                n = struct.unpack(">H", self._recv_exact(2))[0]
            elif n == 127:
                n = struct.unpack(">Q", self._recv_exact(8))[0]
            data += self._recv_exact(n)
            if b0 & 0x80:  # FIN
                return data

    def call(self, method: str, **params: Any) -> Any:
        self.next_id += 1
        payload = json.dumps({"id": self.next_id, "method": method, "params": params}).encode()
        mask = os.urandom(4)
        n = len(payload)
        head = bytes([0x81]) + (bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n))
        self.sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))
        while True:
            msg = json.loads(self._frame())
            if msg.get("id") == self.next_id:
                if "error" in msg:
                    raise RuntimeError(msg["error"])
                return msg["result"]

    def js(self, expression: str) -> Any:
        return self.call("Runtime.evaluate", expression=expression, returnByValue=True)["result"].get("value")

    def screenshot(self, path: Path) -> None:
        path.parent.mkdir(exist_ok=True)
        path.write_bytes(base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"]))


@contextlib.contextmanager
def open_page(system: Path, tmp: Path, *args: str) -> Iterator[tuple[DevTools, dict[str, str]]]:
    """`rtcpy run SYSTEM --view ARGS` and a headless Chromium on its page: (DevTools, the run's environment)."""
    chromium = _chromium()
    with running_system(system, tmp / "ctl", "--view", *args) as run:
        browser = subprocess.Popen(
            [
                chromium,
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--remote-debugging-port=0",
                f"--user-data-dir={tmp / 'profile'}",
                "--window-size=1280,800",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            assert browser.stderr is not None
            ws = None
            while ws is None:
                line = browser.stderr.readline()
                assert line, "chromium ended before listening for DevTools"
                m = re.search(r"DevTools listening on (ws://\S+)", line)
                ws = m.group(1) if m else None
            port = re.match(r"ws://[\d.]+:(\d+)/", ws).group(1)  # type: ignore[union-attr]
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
                target = next(t for t in json.loads(r.read()) if t["type"] == "page")
            dt = DevTools(target["webSocketDebuggerUrl"])
            dt.call("Page.enable")
            dt.call("Page.navigate", url=run.url)
            yield dt, run.env
        finally:
            browser.terminate()
            browser.wait(timeout=30)


@pytest.fixture(scope="module")
def page(tmp_path_factory: pytest.TempPathFactory) -> Any:
    tmp = tmp_path_factory.mktemp("browser")
    with open_page(AVOID, tmp, "--duration", "180", *slow_crossing(tmp)) as opened:
        yield opened


def _until(check: Any, seconds: float = 30.0) -> Any:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.2)
    return None


def test_the_page_loads_and_the_robot_moves(page: Any) -> None:
    dt, _ = page
    first = _until(lambda: (t := dt.js("document.getElementById('clock').textContent")) and "pose" in t and t)
    assert first, "the page shows no pose"
    assert _until(lambda: dt.js("document.querySelectorAll('.inst').length") == 7)
    dt.screenshot(OUT / "view-start.png")
    moved = _until(lambda: dt.js("document.getElementById('clock').textContent") != first)
    assert moved, "the robot did not move on the page"
    state = dt.js("document.getElementById('state').textContent")
    assert state in ("RUNNING", "WARNING", "STOP", "WAITING", "AVOID", "NO_OBSTACLE")
    assert dt.js("document.getElementById('inst-Simulator0').dataset.state") == "ACTIVE"


def test_switching_mode1_from_the_page(page: Any) -> None:
    dt, env = page
    assert _until(lambda: dt.js("!!document.getElementById('sets-LRFCapture_URG0')"))
    dt.js(
        "(() => { const s = document.getElementById('sets-LRFCapture_URG0'); s.value = 'mode1';"
        " s.dispatchEvent(new Event('change')); })()"
    )

    def points() -> bool:
        r = subprocess.run(
            [sys.executable, "-m", "rtcpy", "call", "LRFCapture_URG0.LRF", "getTotalScanPoints"],
            env=env,
            capture_output=True,
            text=True,
        )
        return r.stdout.strip() == "721"

    assert _until(points), "getTotalScanPoints did not become 721"
    assert _until(lambda: dt.js("document.getElementById('sets-LRFCapture_URG0').value") == "mode1")
    time.sleep(1.0)
    dt.screenshot(OUT / "view-mode1.png")
    assert dt.js("document.getElementById('error').textContent") == ""


def _pixel(dt: Any, x: float, y: float) -> list[int]:
    """The canvas pixel [r, g, b] at world point (x, y) [m], through the page's own transform."""
    return dt.js(  # type: ignore[no-any-return]
        "(() => { const c = document.getElementById('world'), [px, py] = window.rtcpyView.toPx("
        f"{x}, {y}); return Array.from(c.getContext('2d').getImageData(Math.round(px), Math.round(py), 1, 1)"
        ".data.slice(0, 3)); })()"
    )


def test_the_page_draws_the_world(page: Any) -> None:
    """The simulator's world (configs/worlds/default.yaml: 4 walls, a box, a person crossing), through the
    management API: every shape is drawn, the box's inside has the box colour, a wall is dark, and the person
    walks along their path (x = 3 m, y from -1.3 to 1.3) on the page."""
    import yaml

    dt, _ = page
    world = yaml.safe_load((ROOT / "configs" / "worlds" / "default.yaml").read_text())
    want = {"walls": len(world["walls"]), "boxes": len(world["boxes"]), "circles": 0, "movers": len(world["movers"])}
    assert _until(lambda: dt.js("JSON.stringify(window.rtcpyView.drawn)") == json.dumps(want, separators=(",", ":")))
    (bx, by), (w, h) = world["boxes"][0]["center"], world["boxes"][0]["size"]
    assert _pixel(dt, bx + w * 0.4, by + h * 0.4) == [0x8D, 0x99, 0xAE]  # the box's far corner, inside
    assert max(_pixel(dt, 12.5, world["walls"][1][1])) < 0x60  # the left wall, far ahead of the robot
    path = world["movers"][0]["path"]
    seen: set[float] = set()

    def walking() -> bool:
        for x, y, _r in dt.js("live.movers"):
            assert x == pytest.approx(path[0][0]) and path[0][1] - 1e-9 <= y <= path[1][1] + 1e-9
            seen.add(round(y, 2))
        return len(seen) >= 3

    assert _until(walking, 60.0), f"the person did not move on the page: {sorted(seen)}"
    dt.screenshot(OUT / "view-world.png")


def test_the_diagram_draws_a_line_per_connection_with_its_counters(page: Any) -> None:
    """The system as RTSystemEditor draws it: an SVG arrow from out-port to in-port for each of the system
    file's connections, each labelled with its counters, which move as data flow."""
    import yaml

    dt, _ = page
    spec = yaml.safe_load(AVOID.read_text())
    want = sorted((c["from"], c["to"]) for c in spec["connections"])
    lines = "Array.from(document.querySelectorAll('#diagram-svg path.connection'))"
    drawn = _until(lambda: dt.js(f"{lines}.map(p => [p.dataset.from, p.dataset.to])") or None)
    assert sorted(map(tuple, drawn)) == want  # one line each, between the right ports
    lengths = dt.js(f"{lines}.map(p => p.getTotalLength())")
    assert all(n > 10 for n in lengths)  # drawn, not empty
    ids = dt.js(f"{lines}.map(p => p.dataset.id)")
    label = "document.querySelector(`#diagram-svg text.counters[data-id='${ID}']`).textContent"
    pose = ids[[tuple(d) for d in drawn].index(("Simulator0.pose", "PathFollower0.pose"))]
    ref = label.replace("${ID}", pose)
    first = dt.js(ref)
    assert first.startswith("w ")
    assert _until(lambda: dt.js(ref) != first), "the pose connection's counters did not change"
    dt.screenshot(OUT / "view-diagram.png")


PROTO_NAMES = """\
name: protonames
contexts:
  main: {type: periodic, rate: 20}
components:
  Source0: {type: ConstantSource}
  constructor: {type: Scaler}
  toString: {type: Recorder}
  __proto__: {type: Recorder}
  hasOwnProperty: {type: Recorder}
connections:
  - {from: Source0.out, to: constructor.inp}
  - {from: constructor.out, to: toString.inp}
"""


def test_instances_named_after_object_properties_are_drawn(tmp_path: Path) -> None:
    """Instances called `constructor`, `toString`, `__proto__`, `hasOwnProperty` (valid instance names):
    the diagram has a box for each and an arrow per connection, and a panel each (before: plain `{}` tested
    with `in` drew nothing at all)."""
    system = tmp_path / "protonames.yaml"
    system.write_text(PROTO_NAMES)
    with open_page(system, tmp_path, "--duration", "120") as (dt, _):
        drawn = _until(lambda: dt.js("document.querySelectorAll('#diagram-svg g.box').length") == 5, 30)
        assert drawn, dt.js("document.getElementById('diagram').innerHTML.length")
        assert dt.js("document.querySelectorAll('#diagram-svg path.connection').length") == 2
        assert dt.js("document.querySelectorAll('.inst').length") == 5
        boxes = dt.js("[...document.querySelectorAll('#diagram-svg g.box')].map(g => g.dataset.instance).sort()")
        assert boxes == sorted(["Source0", "constructor", "toString", "__proto__", "hasOwnProperty"])
        dt.screenshot(OUT / "view_object_property_names.png")


FEEDBACK = """\
name: feedback
contexts:
  main: {type: periodic, rate: 20}
components:
  Source0: {type: ConstantSource}
  Scaler0: {type: Scaler}
  Scaler1: {type: Scaler}
  Recorder0: {type: Recorder}
connections:
  - {from: Source0.out, to: Scaler0.inp}
  - {from: Scaler0.out, to: Scaler1.inp}
  - {from: Scaler1.out, to: Recorder0.inp}
  - {from: Scaler1.out, to: Scaler0.inp}
"""

# the points of each connection's path (every 2 px) strictly inside a box other than at its own two ports
_THROUGH_BOXES = """
(() => {
  const boxes = [...document.querySelectorAll('#diagram-svg g.box')].map(g => {
    const r = g.querySelector('rect'); const x = +r.getAttribute('x'), y = +r.getAttribute('y');
    return [g.dataset.instance, x + 6, y + 6, x + +r.getAttribute('width') - 6, y + +r.getAttribute('height') - 6];
  });
  const out = {};
  for (const p of document.querySelectorAll('#diagram-svg path.connection')) {
    const hits = new Set(), n = p.getTotalLength();
    for (let s = 0; s <= n; s += 2) {
      const q = p.getPointAtLength(s);
      for (const [name, x0, y0, x1, y1] of boxes) if (q.x > x0 && q.x < x1 && q.y > y0 && q.y < y1) hits.add(name);
    }
    out[`${p.dataset.from} -> ${p.dataset.to}`] = [...hits];
  }
  return out;
})()
"""


def test_a_back_link_is_drawn_around_the_boxes(tmp_path: Path) -> None:
    """A feedback loop (Scaler1.out back up to Scaler0.inp): its arrow goes around the boxes, through none
    (before: a cubic from Scaler1's bottom edge to Scaler0's top edge crossed both boxes); no other arrow
    crosses a box either."""
    system = tmp_path / "feedback.yaml"
    system.write_text(FEEDBACK)
    with open_page(system, tmp_path, "--duration", "120") as (dt, _):
        drawn = _until(lambda: dt.js("document.querySelectorAll('#diagram-svg path.connection').length") == 4, 30)
        assert drawn, dt.js("document.getElementById('diagram').innerHTML.length")
        through = dt.js(_THROUGH_BOXES)
        assert set(through) == {
            "Source0.out -> Scaler0.inp",
            "Scaler0.out -> Scaler1.inp",
            "Scaler1.out -> Recorder0.inp",
            "Scaler1.out -> Scaler0.inp",
        }
        assert all(hits == [] for hits in through.values()), through
        dt.screenshot(OUT / "view-diagram-feedback.png")
