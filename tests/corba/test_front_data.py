"""Data between an rtcpy process and other processes over corba_cdr, connected by the real rtcon: to and from
the OpenRTM-style peer (``peer.py``), between two rtcpy processes; rtdis; a peer that dies (CONNECTION_LOST)."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import time
from typing import Any

import pytest

from ..conftest import require_corba
from .conftest import ROOT


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def connectors(instance: str, system: str) -> dict[str, dict[str, Any]]:
    """{connector name: its description} of an instance, through `rtcpy cat --json` (the control socket)."""
    p = subprocess.run(
        [sys.executable, "-m", "rtcpy", "cat", instance, "--json", "--system", system],
        capture_output=True, text=True, timeout=60, cwd=ROOT, check=True,
    )
    d = json.loads(p.stdout)
    return {k["id"]: k for port in d["ports"] for k in port.get("connectors", [])}


def wait_until(predicate: Any, timeout: float = 15.0) -> Any:
    deadline = time.monotonic() + timeout
    while not (result := predicate()):
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.1)
    return result


def test_rtcpy_to_peer_and_peer_to_rtcpy(running: Any, peers: Any, rtshell: Any, name_server: Any) -> None:
    running("corbadata")
    ns = f"/{name_server.endpoint}"
    peer = peers("Sink", "--type", "TimedDouble", "--activate")
    rtshell("rtcon", f"{ns}/Scaler0.rtc:out", peer.path + ":in")  # rtcon's defaults: push, corba_cdr, new
    got = peer.wait_for("received", count=5)
    values = [e["data"] for e in got]
    assert values == sorted(values) and len(set(values)) == 5 and {e["endian"] for e in got} == {"little"}
    cat = rtshell("rtcat", "-ll", f"{ns}/Scaler0.rtc:out").stdout
    assert f"Connected to  {peer.path}:in" in cat and "dataport.serializer.cdr.endian  little,big" in cat, cat
    assert "inport_ior" not in cat

    src = peers("Src", "--type", "TimedDouble", "--activate")
    rtshell("rtcon", src.path + ":out", f"{ns}/Recorder0.rtc:inp", "-p", "dataport.subscription_type=flush",
            "-p", "dataport.serializer.cdr.endian=big")
    (conn,) = src.wait_for("connected", port="out")
    assert conn["endian"] == "big"
    delivered = wait_until(lambda: connectors("Recorder0", "corbadata")[conn["connector"]]["stats"]["delivered"] >= 5)
    assert delivered

    rtshell("rtdis", src.path + ":out", f"{ns}/Recorder0.rtc:inp")
    src.wait_for("disconnected", port="out")
    assert conn["connector"] not in connectors("Recorder0", "corbadata")


def test_a_peer_that_dies_is_dropped_and_the_component_runs_on(running: Any, peers: Any, rtshell: Any,
                                                              name_server: Any) -> None:
    r = running("corbalost")
    ns = f"/{name_server.endpoint}"
    peer = peers("Dying", "--type", "TimedDouble", "--activate")
    rtshell("rtcon", f"{ns}/Scaler0.rtc:out", peer.path + ":in", "-p", "dataport.subscription_type=flush")
    peer.wait_for("received", count=2)
    (conn,) = peer.of("connected", port="in")
    peer.kill()
    wait_until(lambda: conn["connector"] not in connectors("Scaler0", "corbalost"))
    r.wait_for("CONNECTION_LOST")
    assert "Scaler0.rtc  Active" in rtshell("rtcat", f"{ns}/Scaler0.rtc").stdout


def test_two_rtcpy_processes(running: Any, rtshell: Any, name_server: Any) -> None:
    running("corbaone")
    running("corbatwo", suffix="B")
    ns = f"/{name_server.endpoint}"
    rtshell("rtcon", f"{ns}/Scaler0.rtc:out", f"{ns}/RecorderB.rtc:inp", "-i", "across")
    k = wait_until(lambda: (c := connectors("RecorderB", "corbatwo").get("across")) and c["stats"]["delivered"] >= 5
                   and c)
    assert k["from"] == "Scaler0.out" and k["properties"]["dataport.interface_type"] == "corba_cdr"
    assert "across" in connectors("Scaler0", "corbaone")
    rtshell("rtdis", f"{ns}/Scaler0.rtc:out", f"{ns}/RecorderB.rtc:inp")
    wait_until(lambda: "across" not in connectors("RecorderB", "corbatwo"))
    assert "across" not in connectors("Scaler0", "corbaone")


def test_pull_both_ways_with_the_peer(running: Any, peers: Any, rtshell: Any, name_server: Any) -> None:
    running("corbapull")
    ns = f"/{name_server.endpoint}"
    sink = peers("PullSink", "--type", "TimedDouble", "--activate")  # it calls get() on our OutPortCdr each cycle
    rtshell("rtcon", f"{ns}/Scaler0.rtc:out", sink.path + ":in", "-p", "dataport.dataflow_type=pull")
    got = sink.wait_for("received", count=5)
    values = [e["data"] for e in got]
    assert values == sorted(values) and len(set(values)) == 5
    src = peers("PullSrc", "--type", "TimedDouble", "--activate")  # BAD_PARAM when it has nothing new (OpenRTM's)
    rtshell("rtcon", src.path + ":out", f"{ns}/Recorder0.rtc:inp", "-p", "dataport.dataflow_type=pull")
    (conn,) = src.wait_for("connected", port="out")
    assert wait_until(lambda: connectors("Recorder0", "corbapull")[conn["connector"]]["stats"]["delivered"] >= 5)


def test_periodic_push_policy_all_sends_every_sample_in_order(running: Any, peers: Any, rtshell: Any,
                                                              name_server: Any) -> None:
    running("corbaperiodic")
    ns = f"/{name_server.endpoint}"
    sink = peers("Periodic", "--type", "TimedDouble", "--activate")
    rtshell("rtcon", f"{ns}/Scaler0.rtc:out", sink.path + ":in", "-p", "dataport.subscription_type=periodic",
            "-p", "dataport.publisher.push_rate=10", "-p", "dataport.publisher.push_policy=all",
            "-p", "dataport.outport.buffer.length=64")
    values = [e["data"] for e in sink.wait_for("received", count=12)]
    assert all(b - a == 2.0 for a, b in itertools.pairwise(values)), values  # gain 2, step 1: none lost
    (conn,) = sink.of("connected", port="in")
    assert conn["subscription"] == "periodic"


def test_a_dead_writer_is_pruned_when_the_inport_is_asked(running: Any, peers: Any, rtshell: Any,
                                                         name_server: Any) -> None:
    """§5.6: the InPort side never notices a writer that died (nothing comes); asked for its connectors, it
    drops those whose far port is gone, as OpenRTM does."""
    r = running("corbaprune")
    ns = f"/{name_server.endpoint}"
    src = peers("Gone", "--type", "TimedDouble", "--activate")
    rtshell("rtcon", src.path + ":out", f"{ns}/Recorder0.rtc:inp")
    (conn,) = src.wait_for("connected", port="out")
    assert conn["connector"] in connectors("Recorder0", "corbaprune")
    src.kill()
    assert f"{src.path}" not in rtshell("rtcat", "-l", f"{ns}/Recorder0.rtc").stdout
    assert conn["connector"] not in connectors("Recorder0", "corbaprune")
    r.wait_for("dead connection")


RELINK_A = """
name: relinka
contexts: {{main: {{type: periodic, rate: 20}}}}
components:
  SourceA: {{type: ConstantSource, config: {{value: 1.0, step: 1.0}}}}
  ScalerA: {{type: Scaler}}
connections:
  - {{from: SourceA.out, to: ScalerA.inp}}
  - {{from: ScalerA.out, to: /RecorderB.inp, id: across}}
corba: {{nameservers: ['{ns}'], naming_check: 1}}
"""
RELINK_B = """
name: relinkb
contexts: {{main: {{type: periodic, rate: 20}}}}
components:
  RecorderB: {{type: Recorder}}
corba: {{nameservers: ['{ns}'], naming_check: 1}}
"""


def _ids_at(instance: str, system: str) -> list[str]:
    """Every connector id of an instance's ports, repeats kept (`rtcpy cat --json`)."""
    p = subprocess.run(
        [sys.executable, "-m", "rtcpy", "cat", instance, "--json", "--system", system],
        capture_output=True, text=True, timeout=60, cwd=ROOT, check=True,
    )
    return [k["id"] for port in json.loads(p.stdout)["ports"] for k in port.get("connectors", [])]


def test_a_declared_link_between_two_rtcpy_processes_survives_either_restarting(tmp_path: Any,
                                                                                 name_server: Any) -> None:
    """systems/avoid_split's path: a connection declared in the file of the process holding the OutPort
    (`ScalerA.out -> /RecorderB.inp`, id `across`). (1) The InPort's process killed with SIGKILL and started
    again: the writer's connector was closed on CONNECTION_LOST, and its link is made again (its stale id was
    refused as a duplicate before). (2) The writer's process killed and started again: it makes the link with
    the same id; the reader drops its stale half instead of keeping two connectors of one id."""
    from .conftest import RunProcess

    a_file, b_file = tmp_path / "relinka.yaml", tmp_path / "relinkb.yaml"
    a_file.write_text(RELINK_A.format(ns=name_server.endpoint))
    b_file.write_text(RELINK_B.format(ns=name_server.endpoint))
    procs = [RunProcess(b_file), RunProcess(a_file)]

    def delivered() -> int:
        found = connectors("RecorderB", "relinkb").get("across")
        return int(found["stats"]["delivered"]) if found else 0

    try:
        procs[1].wait_for(r"CORBA: connected ScalerA\.out -> /RecorderB\.inp")
        wait_until(lambda: delivered() >= 3, timeout=30)
        procs[0].proc.kill()
        procs[0].proc.wait()
        procs[1].wait_for(r"ScalerA\.out -> /RecorderB\.inp is down", timeout=30)
        procs[0] = RunProcess(b_file)
        procs[1].wait_for(r"CORBA: connected ScalerA\.out -> /RecorderB\.inp", count=2, timeout=30)
        wait_until(lambda: delivered() >= 3, timeout=30)
        assert not any("PRECONDITION_NOT_MET" in x for x in procs[1].lines), "".join(procs[1].lines)[-3000:]
        procs[1].proc.kill()
        procs[1].proc.wait()
        procs[1] = RunProcess(a_file)
        procs[1].wait_for(r"CORBA: connected ScalerA\.out -> /RecorderB\.inp", timeout=30)
        before = delivered()
        wait_until(lambda: delivered() >= before + 3, timeout=30)
        assert _ids_at("RecorderB", "relinkb").count("across") == 1, _ids_at("RecorderB", "relinkb")
    finally:
        for p in procs:
            p.stop()
