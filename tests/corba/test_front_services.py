"""Service ports over CORBA: LRFInfo provided by LRFCapture_URG called by a plain omniORB client, and a consumer
(Urg_to_Obstacles) in one rtcpy process bound by rtcon to the provider in another (openrtm-wire.md §7)."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from ..conftest import free_port, require_corba
from .conftest import ROOT, RunProcess

CLIENT = """
name: lrfclient
corba: {{nameservers: ['{ns}'], naming_format: 'client/%n.rtc'}}
contexts: {{main: {{type: periodic, rate: 40}}}}
components:
  UrgB: {{type: Urg_to_Obstacles}}
  UrgC: {{type: Urg_to_Obstacles}}
connections:
  - {{from: sensor/LRFCapture_URG0.RangeData, to: UrgB.urg, properties: {{subscription: flush, buffer_length: 1}}}}
  - {{from: sensor/LRFCapture_URG0.RangeData, to: UrgC.urg, properties: {{subscription: flush, buffer_length: 1}}}}
services:
  - {{provider: sensor/LRFCapture_URG0.LRF, consumer: UrgC.LRF}}   # bound from the file
"""


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


@pytest.fixture
def two_systems(tmp_path: Path) -> Iterator[str]:
    """The avoid_split sensor side (simulated URG in memory) and a client system with one Urg_to_Obstacles fed
    by it, on a private name server; its address."""
    from rtcpy.corba.nameserver import NameServer

    port = free_port()
    ns = f"127.0.0.1:{port}"
    text = (ROOT / "systems" / "avoid_split" / "sensor.yaml").read_text()
    text = text.replace("127.0.0.1:2809", ns).replace("../../configs", str(ROOT / "configs"))
    text = text.replace("'${RTCPY_RUNTIME_DIR}/urg0'", f"'mem:{tmp_path.name}'")
    (tmp_path / "sensor.yaml").write_text(text)
    (tmp_path / "client.yaml").write_text(CLIENT.format(ns=ns))
    with NameServer(port):
        procs = [RunProcess(tmp_path / "sensor.yaml"), RunProcess(tmp_path / "client.yaml")]
        try:
            procs[0].wait_for(r"CORBA: bound sensor/\w+\.rtc", count=3)
            procs[1].wait_for(r"CORBA: connected sensor/LRFCapture_URG0.RangeData -> UrgB.urg")
            yield ns
        finally:
            for p in procs:
                p.stop()


def rtcpy(*args: str) -> str:
    return subprocess.run([sys.executable, "-m", "rtcpy", *args], capture_output=True, text=True, timeout=60,
                          cwd=ROOT, check=True).stdout


def urg_b(name: str = "UrgB") -> dict[str, Any]:
    return json.loads(rtcpy("cat", name, "--json", "--system", "lrfclient"))


def test_a_service_connection_of_the_file_binds_a_consumer_to_a_provider_elsewhere(two_systems: str) -> None:
    deadline = time.monotonic() + 20
    while urg_b("UrgC")["extra"]["geometry"] != "from LRF":
        assert time.monotonic() < deadline, urg_b("UrgC")
        time.sleep(0.2)


def test_a_plain_omniorb_client_calls_the_provider(two_systems: str) -> None:
    import CosNaming

    from rtcpy.corba import orb, stubs

    m = stubs.openrtm()
    root = orb.orb().string_to_object(f"corbaloc::{two_systems}/NameService")._narrow(CosNaming.NamingContext)
    comp = root.resolve([CosNaming.NameComponent("sensor", ""), CosNaming.NameComponent("LRFCapture_URG0", "rtc")])
    (lrf,) = [p for p in comp._narrow(m.RTC.RTObject).get_ports() if p.get_port_profile().name.endswith(".LRF")]
    prof = lrf.get_port_profile()
    assert [(i.instance_name, i.type_name, i.polarity) for i in prof.interfaces] == [("LRF", "LRFInfo", m.RTC.PROVIDED)]
    rc, cp = lrf.connect(m.RTC.ConnectorProfile("probe", "", [lrf], []))
    assert rc == m.RTC.RTC_OK
    props = {p.name: p.value.value() for p in cp.properties}
    ior = props["port.LRFInfo.LRF"]
    assert props["LRFCapture_URG0.port.LRF.provided.LRFInfo.LRF"] == ior
    info = orb.orb().string_to_object(ior)._narrow(stubs.ours().LRFInfo)
    deadline = time.monotonic() + 15
    while True:  # until the first PP answer: the provider raises before it (TRANSIENT over CORBA)
        try:
            total = info.getTotalScanPoints()
            break
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    assert total == int(rtcpy("call", "LRFCapture_URG0.LRF", "getTotalScanPoints", "--system", "avoid_sensor"))
    assert 0 < info.getResolution() < 0.01 and isinstance(info.getOffsetFOV(), float)
    assert lrf.disconnect(cp.connector_id) == m.RTC.RTC_OK


def test_a_consumer_in_another_process_is_bound_by_rtcon_and_unbound_by_rtdis(two_systems: str,
                                                                           rtshell: Any) -> None:
    assert urg_b()["extra"]["geometry"] == "configured"
    ns = f"/{two_systems}"
    rtshell("rtcon", f"{ns}/sensor/LRFCapture_URG0.rtc:LRF", f"{ns}/client/UrgB.rtc:LRF")
    deadline = time.monotonic() + 15
    while urg_b()["extra"]["geometry"] != "from LRF":  # asked at every scan once bound
        assert time.monotonic() < deadline, urg_b()
        time.sleep(0.2)
    (lrf_port,) = [p for p in urg_b()["ports"] if p["name"] == "LRF"]
    assert lrf_port["connectors"] == ["(another process) LRFInfo"]
    rtshell("rtdis", f"{ns}/sensor/LRFCapture_URG0.rtc:LRF", f"{ns}/client/UrgB.rtc:LRF")
    (lrf_port,) = [p for p in urg_b()["ports"] if p["name"] == "LRF"]
    assert lrf_port["connectors"] == []
