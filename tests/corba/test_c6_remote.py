"""Connections between an rtcpy process and other processes that must not be made, or must be unmade whole
(issues 10 and 11, breaker BC4), with the real peers: ``rtcpy run`` processes, the OpenRTM-style peer
(``peer.py``), rtshell, and a plain omniORB client that calls ``connect`` as any CORBA program may.

- two ports of different data types (``remote_type_mismatch.sh``, ``typemix.py``): refused at connect with
  both types named, by a declared link and by ``connect``/``notify_connect``, the far side left clean;
- a connector id another port of the process uses (``dup_id_servant.sh``): refused, the other untouched;
- ``rtcpy dis ID`` of a connector between two rtcpy processes (``rtcpy_dis_half.sh``): the far half goes too.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from ..conftest import require_corba
from .conftest import ROOT, RunProcess, pipeline_file
from .test_front_data import connectors, wait_until


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def port_ref(name_server: Any, component: str, port: str) -> Any:
    """A PortService of a component bound at the name server's root, in this test process."""
    import CosNaming

    from rtcpy.corba import lookup, orb

    root = orb.orb().string_to_object(name_server.corbaloc)._narrow(CosNaming.NamingContext)
    return lookup.find_port(root, [(component, "rtc")], port)[0]


def omniorb_connect(on: Any, ports: list[Any], connector_id: str) -> tuple[Any, Any]:
    """``connect`` on `on` with these ports and rtcon's default properties but no ``dataport.data_type``: no
    client-side check (as breaker/typemix.py)."""
    from rtcpy.corba import stubs
    from rtcpy.corba.front import _nv

    props = [_nv("dataport.interface_type", "corba_cdr"), _nv("dataport.dataflow_type", "push"),
             _nv("dataport.subscription_type", "flush")]  # fmt: skip
    return on.connect(stubs.openrtm().RTC.ConnectorProfile("typemix", connector_id, ports, props))


def test_a_declared_link_between_two_types_is_refused_once_with_both_named(
    tmp_path: Path, peers: Any, name_server: Any
) -> None:
    """remote_type_mismatch.sh: a link of the system file from a far TimedLong OutPort into a TimedDouble
    InPort was connected (``rtcpy check`` cannot know the far type) and each put read as the other type. Now
    the far port's ``dataport.data_type`` is read first: not connected, one WARNING naming both types, and
    the peer was never asked (no half there)."""
    src = peers.named("MixLong", "--type", "TimedLong", "--activate")
    link = "  - {from: /MixLong.out, to: Recorder0.inp, id: mixed}\n"
    file = pipeline_file(tmp_path, "c6mix", name_server.endpoint, extra=", naming_check: 1")
    file.write_text(file.read_text().replace("activation_order:", link + "activation_order:"))
    run = RunProcess(file)
    try:
        run.wait_for(r"/MixLong.out -> Recorder0.inp refused: type mismatch: /MixLong.out is "
                     r"IDL:RTC/TimedLong:1.0, Recorder0.inp is IDL:RTC/TimedDouble:1.0")  # fmt: skip
        time.sleep(2.5)  # two passes or more (1 s apart while a link waits): refused again, not logged again
        assert "mixed" not in connectors("Recorder0", "c6mix")
        assert src.of("connected") == [] and src.of("connect_failed") == []
        assert sum("refused: type mismatch" in x for x in run.lines) == 1, "".join(run.lines)[-3000:]
    finally:
        run.stop()


@pytest.mark.parametrize("rtcpy_first", [True, False], ids=["rtcpy-port-first", "peer-port-first"])
def test_connect_between_two_types_is_refused_and_leaves_both_sides_clean(
    running: Any, peers: Any, name_server: Any, rtcpy_first: bool
) -> None:
    """typemix.py: a plain omniORB ``connect`` joining a TimedLong port of the peer and a TimedDouble port of
    rtcpy, with no ``dataport.data_type`` in the profile (rtcon's client-side check bypassed), was made by both
    sides. rtcpy's port refuses it at notify_connect (BAD_PARAMETER): first in the list before the peer is asked,
    second after the peer's half is made (and the peer's connect takes it back, as OpenRTM does)."""
    running("c6typemix")
    if rtcpy_first:  # Scaler0.out (TimedDouble) -> peer.in (TimedLong), connect on rtcpy's port
        peer = peers("MixIn", "--type", "TimedLong", "--activate")
        ours, theirs = port_ref(name_server, "Scaler0", "out"), port_ref(name_server, peer.name, "in")
        rc, _ = omniorb_connect(ours, [ours, theirs], "typemix-a")
        instance = "Scaler0"
    else:  # peer.out (TimedLong) -> Recorder0.inp (TimedDouble), connect on the peer's port
        peer = peers("MixOut", "--type", "TimedLong", "--activate")
        ours, theirs = port_ref(name_server, "Recorder0", "inp"), port_ref(name_server, peer.name, "out")
        rc, _ = omniorb_connect(theirs, [theirs, ours], "typemix-b")
        instance = "Recorder0"
        peer.wait_for("disconnected")  # its half, made before rtcpy's port refused, taken back
    assert str(rc) == "BAD_PARAMETER"
    assert peer.of("connected") == []
    assert not [k for k in connectors(instance, "c6typemix") if k.startswith("typemix")]
    assert theirs.get_connector_profiles() == []
    assert not [k for k in ours.get_connector_profiles() if k.connector_id.startswith("typemix")]


def test_rtcon_with_an_id_another_port_uses_is_refused_and_the_other_keeps_running(
    running: Any, peers: Any, rtshell: Any, name_server: Any
) -> None:
    """dup_id_servant.sh: ``rtcon -i same-id`` into Recorder0.inp, then into Scaler0.inp of the same process:
    both were made, sharing one InPortCdr slot, and the rtdis of the first killed the second's servant. Now the
    second is refused (the id names one connector of the system) with the other connector named; the first
    keeps delivering, and the refused writer has no half left."""
    run = running("c6dupid")
    ns = f"/{name_server.endpoint}"
    a = peers("DupA", "--type", "TimedDouble", "--activate")
    b = peers("DupB", "--type", "TimedDouble", "--activate")
    rtshell("rtcon", "-i", "same-id", a.path + ":out", f"{ns}/Recorder0.rtc:inp")
    second = rtshell("rtcon", "-i", "same-id", b.path + ":out", f"{ns}/Scaler0.rtc:inp", check=False)
    assert second.returncode != 0 and "Precondition not met" in second.stdout + second.stderr, second
    run.wait_for(r"connect Scaler0\.inp: connector id 'same-id' is already used by .*-> Recorder0\.inp")
    b.wait_for("disconnected", port="out")
    assert b.of("connected") == [] and "same-id" not in connectors("Scaler0", "c6dupid")
    n = connectors("Recorder0", "c6dupid")["same-id"]["stats"]["delivered"]
    wait_until(lambda: connectors("Recorder0", "c6dupid")["same-id"]["stats"]["delivered"] > n + 3)
    assert not a.of("write_failed")


def _dis(system: str, connector_id: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rtcpy", "dis", "--system", system, connector_id],
                          capture_output=True, text=True, timeout=60, cwd=ROOT, check=True)  # fmt: skip


@pytest.mark.parametrize("side", ["reader", "writer"])
def test_rtcpy_dis_of_a_connector_between_two_processes_removes_both_halves(
    running: Any, rtshell: Any, name_server: Any, side: str
) -> None:
    """rtcpy_dis_half.sh: ``rtcpy dis ID`` in one process removed only its half; the far writer went on
    putting into it (PORT_ERROR each time, counted nowhere). Now the far ends are told (OpenRTM §5.4, as
    rtdis): after a dis in either process neither lists the connector."""
    running(f"c6dis{side}a")
    running(f"c6dis{side}b", suffix="B")
    ns = f"/{name_server.endpoint}"
    rtshell("rtcon", "-i", "across", f"{ns}/Source0.rtc:out", f"{ns}/ScalerB.rtc:inp")
    wait_until(lambda: (c := connectors("ScalerB", f"c6dis{side}b").get("across")) and c["stats"]["delivered"] >= 3)
    _dis(f"c6dis{side}b" if side == "reader" else f"c6dis{side}a", "across")
    wait_until(lambda: "across" not in connectors("Source0", f"c6dis{side}a"), timeout=10)
    wait_until(lambda: "across" not in connectors("ScalerB", f"c6dis{side}b"), timeout=10)
    assert "ScalerB.rtc" not in rtshell("rtcat", "-ll", f"{ns}/Source0.rtc:out").stdout
