"""The OpenRTM-style peer seen and driven by the real rtshell (rtshell-aist 4.2.10 on rtctree-aist 4.2.5):
listed, described, configured, activated, connected to a second peer (push and pull), disconnected, exited."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

from ..conftest import require_corba
from .conftest import RunProcess, pipeline_file

pytestmark = pytest.mark.usefixtures("corba")


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def test_rtls_and_rtcat_see_the_peer(peers: Any, rtshell: Any) -> None:
    a = peers("Lister")
    listing = rtshell("rtls", "-l", f"/{a.name_server.endpoint}/").stdout
    assert re.search(rf"^Inactive\s+2/0\s+1/0\s+1/0\s+0/0\s+{a.name}\.rtc$", listing, re.M), listing
    cat = rtshell("rtcat", "-ll", a.path).stdout
    assert f"{a.name}.rtc  Inactive" in cat
    assert "Kind   Periodic" in cat and "Rate   20.0" in cat
    assert re.search(r"-DataOutPort: out\n(\s+.*\n)*?\s+dataport.data_type\s+IDL:RTC/TimedLong:1.0", cat), cat
    assert "-DataInPort: in" in cat and "dataport.subscription_type           Any" in cat


def test_rtconf_lists_sets_and_activates(peers: Any, rtshell: Any) -> None:
    a = peers("Conf")
    assert re.search(r"\+default\*", rtshell("rtconf", a.path, "list").stdout)
    rtshell("rtconf", a.path, "set", "gain", "5")
    assert re.search(r"gain\s+5", rtshell("rtconf", a.path, "-l", "list").stdout)
    rtshell("rtconf", a.path, "-s", "mode0", "act")
    assert re.search(r"\+mode0\*", rtshell("rtconf", a.path, "list").stdout)


def test_rtact_and_rtdeact_change_the_state(peers: Any, rtshell: Any) -> None:
    a = peers("State")
    rtshell("rtact", a.path)
    a.wait_for("state", state="ACTIVE_STATE")  # applied by the EC thread (within 0.5 s unless it is starved)
    assert f"{a.name}.rtc  Active" in rtshell("rtcat", a.path).stdout
    rtshell("rtdeact", a.path)
    a.wait_for("state", state="INACTIVE_STATE")
    assert f"{a.name}.rtc  Inactive" in rtshell("rtcat", a.path).stdout


def test_rtcon_between_two_peers_delivers_data_and_rtdis_stops_it(peers: Any, rtshell: Any) -> None:
    src, dst = peers("Src"), peers("Dst")
    rtshell("rtcon", f"{src.path}:out", f"{dst.path}:in")  # rtcon's defaults: push, corba_cdr, new
    rtshell("rtact", src.path)
    rtshell("rtact", dst.path)
    got = dst.wait_for("received", count=5)
    values = [e["data"] for e in got]
    assert values == sorted(values) and len(set(values)) == 5  # in order, none twice
    assert {e["endian"] for e in got} == {"little"}  # the first token of little,big
    # both ends hold the same connector, with OpenRTM's keys; rtcat hides the IOR keys
    cat = rtshell("rtcat", "-ll", f"{src.path}:out").stdout
    assert "dataport.serializer.cdr.endian  little,big" in cat and "inport_ior" not in cat, cat
    (conn,) = src.of("connected", port="out")
    assert dst.of("connected", port="in")[0]["connector"] == conn["connector"]
    assert conn["subscription"] == "new"
    assert f"Connected to  /{src.name_server.endpoint}/{dst.name}.rtc:in" in rtshell("rtcat", "-l", src.path).stdout
    rtshell("rtdis", f"{src.path}:out", f"{dst.path}:in")
    dst.wait_for("disconnected", port="in")
    src.wait_for("disconnected", port="out")
    assert "Connected to" not in rtshell("rtcat", "-l", src.path).stdout


def test_rtcon_with_properties_big_endian_flush(peers: Any, rtshell: Any) -> None:
    src, dst = peers("BigSrc", "--activate"), peers("BigDst", "--activate")
    rtshell(
        "rtcon", f"{src.path}:out", f"{dst.path}:in",
        "-p", "dataport.subscription_type=flush", "-p", "dataport.serializer.cdr.endian=big",
    )
    got = dst.wait_for("received", count=3)
    assert {e["endian"] for e in got} == {"big"}
    assert [e["data"] for e in got] == sorted(e["data"] for e in got)
    assert src.of("connected")[0]["subscription"] == "flush"


def test_rtcon_pull_gets_data_through_outportcdr(peers: Any, rtshell: Any) -> None:
    src, dst = peers("PullSrc", "--activate", "--rate", "10"), peers("PullDst", "--activate", "--rate", "40")
    rtshell("rtcon", f"{src.path}:out", f"{dst.path}:in", "-p", "dataport.dataflow_type=pull")
    got = dst.wait_for("received", count=4)
    values = [e["data"] for e in got]
    assert values == sorted(values) and len(set(values)) == 4  # each datum once, although polled 4x as often
    assert dst.of("connected")[0]["dataflow"] == "pull"


def test_a_second_rtcon_of_the_same_ports_is_refused(peers: Any, rtshell: Any) -> None:
    src, dst = peers("DupSrc"), peers("DupDst")
    rtshell("rtcon", f"{src.path}:out", f"{dst.path}:in")
    again = rtshell("rtcon", f"{src.path}:out", f"{dst.path}:in", check=False)
    assert again.returncode != 0 and "Precondition not met" in again.stderr + again.stdout
    assert len(src.ref().get_ports()[0].get_connector_profiles()) == 1


def test_rtexit_disconnects_the_peer_of_each_connection_and_unbinds(peers: Any, rtshell: Any) -> None:
    src, dst = peers("ExitSrc"), peers("ExitDst")
    rtshell("rtcon", f"{src.path}:out", f"{dst.path}:in")
    rtshell("rtexit", src.path)
    dst.wait_for("disconnected", port="in")
    assert src.proc.wait(10) == 0
    assert f"{src.name}.rtc" not in rtshell("rtls", f"/{src.name_server.endpoint}/").stdout


def test_a_killed_peer_is_a_zombie_and_its_connector_is_pruned(peers: Any, rtshell: Any) -> None:
    src, dst = peers("DeadSrc"), peers("DeadDst")
    rtshell("rtcon", f"{src.path}:out", f"{dst.path}:in")
    dst.kill()  # as OpenRTM when killed: no notify_disconnect, the binding stays
    assert f"*{dst.name}.rtc" in rtshell("rtls", f"/{src.name_server.endpoint}/").stdout
    assert src.ref().get_ports()[0].get_connector_profiles() == []  # §5.6: pruned on the next look
    src.wait_for("dead_connection", port="out")


def test_a_yaml_link_refused_by_rtcpys_port_leaves_the_far_outport_unconnected(
    tmp_path: Path, peers: Any, rtshell: Any, name_server: Any
) -> None:
    """A link of the system file from an OpenRTM-style OutPort into this process, refused by rtcpy's InPort
    (the second port of the list) at notify_connect: the far port made its half before (as OpenRTM does on a
    failed step) and rtcpy saved nothing, so its clean-up ``disconnect(id)`` answered BAD_PARAMETER and never
    reached the far port: ``rtcat`` showed the peer connected, and each retry got PRECONDITION_NOT_MET. Now
    the far port is told notify_disconnect: it drops its half, and every retry is refused by rtcpy again."""
    src = peers.named("HalfOut", "--type", "TimedDouble")
    # Recorder0.inp reads with readback (Scaler0's connector): a do_nothing connector would disagree
    link = "  - {from: /HalfOut.out, to: Recorder0.inp, properties: {empty_policy: do_nothing}}\n"
    file = pipeline_file(tmp_path, "corbahalf", name_server.endpoint)
    file.write_text(file.read_text().replace("activation_order:", link + "activation_order:"))
    run = RunProcess(file)
    try:
        run.wait_for(r"CORBA: bound \w+\.rtc", count=3)
        run.wait_for(r"HalfOut.out -> Recorder0.inp waits: connect answered")
        src.wait_for("disconnected", port="out")  # the far half was made and taken back
        assert "Connected to" not in rtshell("rtcat", "-ll", src.path + ":out").stdout
        assert "PRECONDITION_NOT_MET" not in "".join(run.lines)
    finally:
        run.stop()
