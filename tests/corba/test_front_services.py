"""Service ports over CORBA: LRFInfo provided by LRFCapture_URG called by a plain omniORB client, and a consumer
(Urg_to_Obstacles) in one rtcpy process bound by rtcon to the provider in another (openrtm-wire.md §7)."""

from __future__ import annotations

import json
import os
import re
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


@pytest.fixture(scope="module")
def _systems_ctl(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One control directory for the module: the systems of `two_systems` outlive a test, and every test's
    `rtcpy cat/call/cryo --system` must find them there (conftest's directory is a new one per test)."""
    return tmp_path_factory.mktemp("ctl")


@pytest.fixture(autouse=True)
def _control_dir(_systems_ctl: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """This module's tests use the module's control directory (overrides tests/conftest.py's)."""
    monkeypatch.setenv("RTCPY_CONTROL_DIR", str(_systems_ctl))


@pytest.fixture(scope="module")
def two_systems(tmp_path_factory: pytest.TempPathFactory, _systems_ctl: Path) -> Iterator[str]:
    """The avoid_split sensor side (simulated URG in memory) and a client system with one Urg_to_Obstacles fed
    by it, on a private name server; its address. Started once for the module's four tests (two processes and
    a name server each time cost ~1.5 s of CPU and 2 s): each test leaves them as it found them (the plain
    client disconnects its probe, rtcon's binding of UrgB is undone by rtdis, every `rtcpy call` disconnects
    its connector, which the last test asserts), and only the rtcon test binds UrgB, whose geometry it asserts
    "configured" first."""
    from rtcpy.corba.nameserver import NameServer

    tmp_path = tmp_path_factory.mktemp("two_systems")
    port = free_port()
    ns = f"127.0.0.1:{port}"
    text = (ROOT / "systems" / "avoid_split" / "sensor.yaml").read_text()
    text = text.replace("127.0.0.1:2809", ns).replace("../../configs", str(ROOT / "configs"))
    text = text.replace("'${RTCPY_RUNTIME_DIR}/urg0'", f"'{tmp_path / 'urg'}'")  # a pty link of the test's own
    (tmp_path / "sensor.yaml").write_text(text)
    (tmp_path / "client.yaml").write_text(CLIENT.format(ns=ns))
    with NameServer(port):
        with pytest.MonkeyPatch.context() as env:  # the processes take the module's control directory
            env.setenv("RTCPY_CONTROL_DIR", str(_systems_ctl))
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
    from rtcpy.corba import orb, stubs

    m = stubs.openrtm()
    lrf = lrf_port(two_systems)
    prof = lrf.get_port_profile()
    assert [(i.instance_name, i.type_name, i.polarity) for i in prof.interfaces] == [("LRF", "LRFInfo", m.RTC.PROVIDED)]
    rc, cp = lrf.connect(m.RTC.ConnectorProfile("probe", "", [lrf], []))
    assert rc == m.RTC.RTC_OK
    try:  # the module's systems are shared: the probe's connector goes whatever happens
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
    finally:
        assert lrf.disconnect(cp.connector_id) == m.RTC.RTC_OK


def test_a_consumer_in_another_process_is_bound_by_rtcon_and_unbound_by_rtdis(two_systems: str, rtshell: Any,
                                                                           tmp_path: Path) -> None:
    assert urg_b()["extra"]["geometry"] == "configured"
    ns = f"/{two_systems}"
    rtshell("rtcon", f"{ns}/sensor/LRFCapture_URG0.rtc:LRF", f"{ns}/client/UrgB.rtc:LRF")
    try:  # the module's systems are shared: the binding goes whatever happens
        deadline = time.monotonic() + 15
        while urg_b()["extra"]["geometry"] != "from LRF":  # asked at every scan once bound
            assert time.monotonic() < deadline, urg_b()
            time.sleep(0.2)
        (lrf_port,) = [p for p in urg_b()["ports"] if p["name"] == "LRF"]
        assert lrf_port["connectors"] == ["(another process) LRFInfo"]
        _cryo_keeps_the_declared_service_and_names_the_one_bound_by_rtcon(tmp_path)
    finally:
        rtshell("rtdis", f"{ns}/sensor/LRFCapture_URG0.rtc:LRF", f"{ns}/client/UrgB.rtc:LRF")
    (lrf_port,) = [p for p in urg_b()["ports"] if p["name"] == "LRF"]
    assert lrf_port["connectors"] == []


def _cryo_keeps_the_declared_service_and_names_the_one_bound_by_rtcon(tmp_path: Path) -> None:
    """cryo of the client: the file's service to the provider in the other process is kept as declared; UrgB's,
    bound by rtcon, has no naming-service path on this side: named in left_out, not written as nonsense."""
    from rtcpy._system.spec import ServiceSpec, parse_system

    saved = tmp_path / "saved" / "client.yaml"
    p = subprocess.run([sys.executable, "-m", "rtcpy", "cryo", "-o", str(saved), "--system", "lrfclient"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert p.returncode == 1, p.stderr
    assert re.search(r"left out: service connector \S+ \(UrgB\.LRF -> LRFCapture_URG0\.LRF\) to another process, "
                     r"bound at run time", p.stderr), p.stderr  # fmt: skip
    assert "(another process)" not in saved.read_text()
    spec = parse_system(saved)[0]
    assert spec.services == [ServiceSpec(provider="sensor/LRFCapture_URG0.LRF", consumer="UrgC.LRF")]
    assert [cn.from_ for cn in spec.connections] == ["sensor/LRFCapture_URG0.RangeData"] * 2


def rtcpy_elsewhere(*args: str, tmp: Path) -> subprocess.CompletedProcess[str]:
    """`rtcpy ARGS` from a process that sees no running system (an empty control directory): what it reaches,
    it reaches over CORBA."""
    env = dict(os.environ, RTCPY_CONTROL_DIR=str(tmp))
    return subprocess.run([sys.executable, "-m", "rtcpy", *args], capture_output=True, text=True, timeout=60,
                          cwd=ROOT, env=env)


def test_rtcpy_call_of_a_naming_service_path_goes_over_corba(two_systems: str, tmp_path: Path) -> None:
    ctl = tmp_path / "ctl"
    ctl.mkdir(mode=0o700)
    path = f"/{two_systems}/sensor/LRFCapture_URG0.rtc:LRF"
    deadline = time.monotonic() + 15
    while (p := rtcpy_elsewhere("call", path, "getTotalScanPoints", tmp=ctl)).returncode != 0:
        assert "TRANSIENT" in p.stderr and time.monotonic() < deadline, p.stderr  # before the URG's first answer
        time.sleep(0.2)
    local = rtcpy("call", "LRFCapture_URG0.LRF", "getTotalScanPoints", "--system", "avoid_sensor")
    assert json.loads(p.stdout) == json.loads(local) == 1081
    listed = json.loads(rtcpy_elsewhere("call", path, tmp=ctl).stdout)
    assert listed["type"] == "LRFInfo" and {"getTotalScanPoints", "getResolution"} <= set(listed["operations"])
    for args, said in (
        (["getNothing"], "LRFInfo has no operation 'getNothing'; operations: "),
        (["getTotalScanPoints", "5"], "LRFInfo.getTotalScanPoints(5,)"),  # omniORB's count check
    ):
        bad = rtcpy_elsewhere("call", path, *args, tmp=ctl)
        assert bad.returncode == 1 and said in bad.stderr, bad.stderr
    for target, said in (
        (f"/{two_systems}/sensor/Nobody0.rtc:LRF", "sensor/Nobody0.rtc is not bound on"),
        (f"/{two_systems}/sensor/LRFCapture_URG0.rtc:Nope", "has no port 'Nope'; ports: RangeData, LRF"),
        (f"/{two_systems}/sensor/LRFCapture_URG0.rtc:RangeData", "provides no interface"),
        (f"/{two_systems}/sensor/LRFCapture_URG0.rtc", "is not /HOST[:PORT]/"),
    ):
        bad = rtcpy_elsewhere("call", target, "getTotalScanPoints", tmp=ctl)
        assert bad.returncode == 1 and said in bad.stderr, bad.stderr
    names = [cp.name for cp in lrf_port(two_systems).get_connector_profiles()]
    assert names == ["sensor/LRFCapture_URG0.LRF->UrgC.LRF"], names  # every call's connector was disconnected


def lrf_port(ns: str) -> Any:
    """The PortService of sensor/LRFCapture_URG0.rtc:LRF, through plain omniORB."""
    import CosNaming

    from rtcpy.corba import orb, stubs

    m = stubs.openrtm()
    root = orb.orb().string_to_object(f"corbaloc::{ns}/NameService")._narrow(CosNaming.NamingContext)
    comp = root.resolve([CosNaming.NameComponent("sensor", ""), CosNaming.NameComponent("LRFCapture_URG0", "rtc")])
    (lrf,) = [p for p in comp._narrow(m.RTC.RTObject).get_ports() if p.get_port_profile().name.endswith(".LRF")]
    return lrf


def test_rtcpy_call_says_which_step_failed_and_what_it_means(tmp_path: Path) -> None:
    """Nothing listens at the name server's address: the message names the step and says what TRANSIENT means;
    --system (a local system) with a CORBA path is refused rather than ignored."""
    ctl = tmp_path / "ctl"
    ctl.mkdir(mode=0o700)
    port = free_port()
    bad = rtcpy_elsewhere("call", f"/127.0.0.1:{port}/sensor/LRFCapture_URG0.rtc:LRF", "getResolution", tmp=ctl)
    assert bad.returncode == 1, bad.stderr
    assert f"resolve sensor/LRFCapture_URG0.rtc on 127.0.0.1:{port} failed: no answer: nothing listens" in bad.stderr
    assert "(TRANSIENT_ConnectFailed, minor 0x41540002)" in bad.stderr, bad.stderr
    both = rtcpy_elsewhere("call", f"/127.0.0.1:{port}/A0.rtc:LRF", "--system", "x", tmp=ctl)
    assert both.returncode == 2 and "give one or the other" in both.stderr, both.stderr


def test_a_call_to_a_host_that_does_not_answer_ends_after_one_timeout() -> None:
    """A name server address that accepts the TCP connection and never answers (as a hung or firewalled host):
    the resolve ends with omniORB's TIMEOUT after the call's bound, not never."""
    import socket

    from rtcpy.corba.call import CallError, call

    with socket.socket() as silent:
        silent.bind(("127.0.0.1", 0))
        silent.listen(8)  # the kernel completes the handshake; nobody reads the request
        port = silent.getsockname()[1]
        try:
            with pytest.raises(CallError) as e:
                call(f"/127.0.0.1:{port}/A0.rtc:LRF", "getResolution", [], timeout_ms=300)
        finally:
            import omniORB

            omniORB.setClientCallTimeout(0)  # this process's default again (its ORB was made without one)
    assert f"resolve A0.rtc on 127.0.0.1:{port} failed: no answer within 300 ms" in str(e.value), e.value
    assert "(TIMEOUT_CallTimedOutOnClient, minor 0x" in str(e.value)


def test_a_connector_that_could_not_be_removed_is_said_with_its_rtdis() -> None:
    from omniORB import CORBA

    from rtcpy.corba import call, stubs

    RTC = stubs.openrtm().RTC

    class Port:
        def __init__(self, answer: Any) -> None:
            self.answer = answer

        def disconnect(self, connector_id: str) -> Any:
            if isinstance(self.answer, Exception):
                raise self.answer
            return self.answer

    said: list[str] = []
    path = "/127.0.0.1:2809/sensor/LRFCapture_URG0.rtc:LRF"
    call._disconnect(Port(RTC.RTC_OK), "c-1", path, said.append)
    assert said == []
    call._disconnect(Port(CORBA.TRANSIENT(0x41540002, CORBA.COMPLETED_NO)), "c-2", path, said.append)
    call._disconnect(Port(RTC.RTC_ERROR), "c-3", path, said.append)
    assert "connector c-2 from " + path in said[0] and f"`rtdis -i c-2 {path}`" in said[0], said
    assert "TRANSIENT_ConnectFailed, minor 0x41540002" in said[0] and "it answered RTC_ERROR" in said[1], said
