"""Issue 11 §4 / issue 10: a hybrid system, one of whose components stays on OpenRTM-aist. The OpenRTM-style
peer (``peer.py``: plain omniORB, its own execution context, bound as ``<name>.rtc`` at the root of the naming
service) stands in for an OpenRTM-aist component: the system file names its ports as ``/<name>.<port>``, the
CORBA front end connects them when the peer registers, data flow both ways through it and rtshell shows both
sides of both connections."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from .. import zygote
from ..conftest import require_corba
from .conftest import ROOT, RunProcess

SYSTEM = """
name: hybrid
contexts: {{main: {{type: periodic, rate: 20}}}}
components:
  Scaler0: {{type: Scaler, config: {{gain: 2.0}}}}
connections:
  - {{from: /{peer}.out, to: Scaler0.inp, id: peer-to-rtcpy, properties: {{subscription: flush}}}}
  - {{from: Scaler0.out, to: /{peer}.in, id: rtcpy-to-peer, properties: {{subscription: new, buffer_length: 8}}}}
corba: {{nameservers: ['{ns}']}}
"""


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def test_an_openrtm_component_in_a_system_file(tmp_path: Path, name_server: Any, peers: Any, rtshell: Any) -> None:
    ns = f"/{name_server.endpoint}"
    f = tmp_path / "hybrid.yaml"
    peer_name = "LegacyH"
    f.write_text(SYSTEM.format(peer=peer_name, ns=name_server.endpoint))
    run = RunProcess(f)
    try:
        run.wait_for(r"CORBA: bound Scaler0\.rtc")
        run.wait_for(rf"/{peer_name}\.out -> Scaler0\.inp waits: .*not registered")  # the peer is not up yet
        peer = peers.named(peer_name, "--type", "TimedDouble", "--activate")
        run.wait_for(rf"CORBA: connected /{peer_name}\.out -> Scaler0\.inp")
        run.wait_for(rf"CORBA: connected Scaler0\.out -> /{peer_name}\.in")
        # the peer writes n + 0.5 (n = 0, 1, ...); Scaler0 doubles it: odd numbers come back to the peer
        got = [e["data"] for e in peer.wait_for("received", count=10, timeout=20)]
        assert all(v % 2 == 1 for v in got) and got == sorted(got) and len(set(got)) == 10, got
        connected = {e["port"]: e for e in peer.of("connected")}
        assert connected["out"]["connector"] == "peer-to-rtcpy" and connected["out"]["subscription"] == "flush"
        assert connected["in"]["connector"] == "rtcpy-to-peer"
        ours = rtshell("rtcat", "-l", f"{ns}/Scaler0.rtc").stdout
        assert f"Connected to  {peer.path}:out" in ours and f"Connected to  {peer.path}:in" in ours, ours
        theirs = rtshell("rtcat", "-ll", peer.path).stdout
        assert re.search(rf"Connected to\s+{re.escape(ns)}/Scaler0.rtc:inp", theirs), theirs
        assert re.search(rf"Connected to\s+{re.escape(ns)}/Scaler0.rtc:out", theirs), theirs
        assert re.search(r"dataport.buffer.length\s+8\n", theirs), theirs  # the file's properties, on its side
        listing = rtshell("rtls", "-l", f"{ns}/").stdout
        assert re.search(rf"Active\s+.*{peer_name}\.rtc", listing) and re.search(r"Active\s+.*Scaler0\.rtc", listing)
        # rtcpy cryo keeps the file's connections to the peer; one made by rtcon is said, not dropped silently
        rtshell("rtcon", f"{ns}/Scaler0.rtc:out", f"{peer.path}:in", "-i", "by-hand",
                "-p", "dataport.allow_dup_connection=YES")
        saved = tmp_path / "saved.yaml"
        cryo = subprocess.run([sys.executable, "-m", "rtcpy", "cryo", "-o", str(saved), "--system", "hybrid"],
                              capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert cryo.returncode == 1 and "left out: connector by-hand (Scaler0.out -> " in cryo.stderr, cryo.stderr
        text = saved.read_text()
        assert f"from: /{peer_name}.out" in text and f"to: /{peer_name}.in" in text, text
        assert "# Left out: connector by-hand" in text, text
        # the saved file is a system that reaches the peer: its corba: section is kept, so it passes check
        from rtcpy._system.spec import parse_system

        assert parse_system(saved)[0].corba.nameservers == [name_server.endpoint]  # type: ignore[union-attr]
        check = subprocess.run(zygote.command("check", str(saved)), capture_output=True,
                               text=True, timeout=60, cwd=ROOT)
        assert check.returncode == 0, check.stdout + check.stderr
    finally:
        run.stop()


def test_export_of_a_hybrid_system_says_what_it_leaves_out(tmp_path: Path) -> None:
    """An RTSProfile connector names both components by id, which only the far component knows: the two
    connections to the peer are left out, each said on stderr, exit 1; the rest is a profile rtsprofile reads."""
    from rtsprofile.rts_profile import RtsProfile

    f = tmp_path / "hybrid.yaml"
    f.write_text(SYSTEM.format(peer="LegacyH", ns="127.0.0.1:2809"))
    out = tmp_path / "hybrid.xml"
    p = subprocess.run(zygote.command("export", str(f), "-o", str(out)), capture_output=True,
                       text=True, timeout=60, cwd=ROOT)
    assert p.returncode == 1, p.stderr
    assert "connections[0] /LegacyH.out -> Scaler0.inp: an end in another process" in p.stderr, p.stderr
    assert "connections[1] Scaler0.out -> /LegacyH.in: an end in another process" in p.stderr, p.stderr
    profile = RtsProfile(xml_spec=out.read_text())
    assert [c.instance_name for c in profile.components] == ["Scaler0"] and profile.data_port_connectors == []


def test_the_migration_guide_hybrid_block_is_a_valid_system(tmp_path: Path) -> None:
    """docs/migrating.md §7's ```yaml block, as a system with the instance it names: it loads (the local ends
    exist with those names and the properties are valid), and its connections reach the other process."""
    import yaml

    from rtcpy import load_system

    guide = (ROOT / "docs" / "migrating.md").read_text()
    section = guide[guide.index("## 7.") :]
    block = yaml.safe_load(re.findall(r"```yaml\n(.*?)```", section, flags=re.S)[0])
    system = {"name": "guide7", "components": {"ObstacleMonitor0": {"type": "ObstacleMonitor"}}, **block}
    (tmp_path / "guide7.yaml").write_text(yaml.safe_dump(system))
    loaded = load_system(tmp_path / "guide7.yaml")
    assert loaded.spec.corba is not None and loaded.spec.corba.nameservers == ["127.0.0.1:2809"]
    assert [(c.from_, c.to) for c in loaded.spec.connections] == [
        ("/Urg_to_Obstacles0.obstacle", "ObstacleMonitor0.obstacles"),
        ("ObstacleMonitor0.state", "/Simulator0.state"),
    ]


def test_both_links_come_back_after_the_peer_is_killed_and_restarted(
    tmp_path: Path, name_server: Any, peers: Any
) -> None:
    """A far end killed with SIGKILL and started again under the same name: the outgoing link (this process
    holds the OutPort; its connector was closed on CONNECTION_LOST) is made again as well as the incoming one,
    and data flow both ways again. The stale id of the closed connector must not make our own connect refuse
    it as a duplicate (it answered PRECONDITION_NOT_MET forever before)."""
    peer_name = "LegacyR"
    f = tmp_path / "hybrid.yaml"
    f.write_text(SYSTEM.format(peer=peer_name, ns=name_server.endpoint).replace("]}", "], naming_check: 1}"))
    run = RunProcess(f)
    try:
        run.wait_for(r"CORBA: bound Scaler0\.rtc")
        first = peers.named(peer_name, "--type", "TimedDouble", "--activate")
        run.wait_for(rf"CORBA: connected Scaler0\.out -> /{peer_name}\.in")
        first.wait_for("received", count=3, timeout=20)
        first.kill()  # SIGKILL: no disconnect, the name stays bound to a dead object
        run.wait_for(rf"Scaler0\.out -> /{peer_name}\.in is down", timeout=30)
        run.wait_for(rf"/{peer_name}\.out -> Scaler0\.inp is down", timeout=30)
        second = peers.named(peer_name, "--type", "TimedDouble", "--activate")
        run.wait_for(rf"CORBA: connected /{peer_name}\.out -> Scaler0\.inp", count=2, timeout=30)
        run.wait_for(rf"CORBA: connected Scaler0\.out -> /{peer_name}\.in", count=2, timeout=30)
        got = [e["data"] for e in second.wait_for("received", count=5, timeout=20)]
        assert all(v % 2 == 1 for v in got), got  # n + 0.5 from the new peer, doubled by Scaler0
        assert not any("PRECONDITION_NOT_MET" in x for x in run.lines), "".join(run.lines)[-3000:]
    finally:
        run.stop()
