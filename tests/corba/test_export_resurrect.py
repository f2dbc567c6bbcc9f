"""Issue 11 §4: rtshell's ``rtresurrect`` + ``rtstart`` accept the RTSProfile written by ``rtcpy export`` (not
rtcryo's) against a running rtcpy system: the file's connections are made again with their ids and properties,
its configuration sets restored with their active set, its components activated."""

from __future__ import annotations

import contextlib
import re
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from .. import zygote
from ..conftest import free_port, require_corba
from .conftest import ROOT, RunProcess, pipeline_file


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def export(system: Path, out: Path) -> str:
    p = subprocess.run(zygote.command("export", str(system), "-o", str(out)), capture_output=True,
                       text=True, timeout=60, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    return out.read_text()


@pytest.mark.parametrize("suffix", [".xml", ".yaml"])
def test_rtresurrect_and_rtstart_take_an_exported_profile(
    suffix: str, tmp_path: Path, running: Any, rtshell: Any, name_server: Any
) -> None:
    ns = f"/{name_server.endpoint}"
    running(f"corbaexp{suffix[1:]}", ids=True)
    system = tmp_path / f"corbaexp{suffix[1:]}.yaml"
    text = export(system, tmp_path / f"exported{suffix}")
    assert f"{name_server.endpoint}/Scaler0.rtc" in text, text  # where rtresurrect finds it: the corba: section
    # the running system changed: one connection gone, another made by hand, a value and the active set
    rtshell("rtdis", f"{ns}/Source0.rtc:out", f"{ns}/Scaler0.rtc:inp")
    rtshell("rtdis", f"{ns}/Scaler0.rtc:out", f"{ns}/Recorder0.rtc:inp")
    rtshell("rtconf", f"{ns}/Scaler0.rtc", "set", "gain", "3")
    rtshell("rtconf", f"{ns}/Scaler0.rtc", "-s", "negative", "act")
    rtshell("rtdeact", f"{ns}/Scaler0.rtc")
    fmt = [] if suffix == ".xml" else ["--yaml"]
    rtshell("rtresurrect", *fmt, str(tmp_path / f"exported{suffix}"))
    rtshell("rtstart", *fmt, str(tmp_path / f"exported{suffix}"))
    cat = rtshell("rtcat", "-ll", f"{ns}/Scaler0.rtc").stdout
    assert "Scaler0.rtc  Active" in cat, cat
    assert "source-scaler" in cat and "scaler-recorder" in cat, cat  # the file's connector ids
    assert f"Connected to  {ns}/Source0.rtc:out" in cat and f"Connected to  {ns}/Recorder0.rtc:inp" in cat, cat
    assert re.search(r"dataport.buffer.length\s+1\n", cat), cat  # the file's connector properties
    assert re.search(r"dataport.subscription_type\s+new\n", cat), cat
    conf = rtshell("rtconf", f"{ns}/Scaler0.rtc", "-l", "list").stdout
    assert re.search(r"-default\*\n(\s+.*\n)*?\s+gain\s+2.0", conf), conf  # the file's values and active set
    assert re.search(r"-negative\n(\s+.*\n)*?\s+gain\s+-1", conf), conf


@contextlib.contextmanager
def _stopped(run: RunProcess) -> Iterator[RunProcess]:
    try:
        yield run
    finally:
        run.stop()


def _connector_ids(cat: str) -> list[str]:
    """The connector ids `rtcat -ll` lists (one ``ID`` line per connector of a port)."""
    return re.findall(r"^\s+ID\s+(\S+)$", cat, flags=re.M)


def test_a_second_rtresurrect_leaves_what_exists_and_remakes_what_is_missing(
    tmp_path: Path, running: Any, rtshell: Any, name_server: Any
) -> None:
    """Issue 11: OpenRTM users run rtresurrect on a system that is partly up. The profile of a system whose
    connections carry no ``id:`` names the connectors the running system has (same ids, same interface type
    and properties), so rtresurrect skips them ("Skipped existing connection") instead of failing, twice, and
    remakes one that was disconnected."""
    ns = f"/{name_server.endpoint}"
    running("corbaagain")
    profile = tmp_path / "again.xml"
    export(tmp_path / "corbaagain.yaml", profile)
    before = rtshell("rtcat", "-ll", f"{ns}/Scaler0.rtc").stdout
    ids = _connector_ids(before)
    assert len(ids) == 2 and len(set(ids)) == 2, before
    for _ in range(2):  # over the connections the running system made, then over those rtresurrect left
        rtshell("rtresurrect", str(profile))
        cat = rtshell("rtcat", "-ll", f"{ns}/Scaler0.rtc").stdout
        assert sorted(_connector_ids(cat)) == sorted(ids), cat  # each connection once, with the file's id
    rtshell("rtdis", f"{ns}/Source0.rtc:out", f"{ns}/Scaler0.rtc:inp")
    assert len(_connector_ids(rtshell("rtcat", "-ll", f"{ns}/Scaler0.rtc").stdout)) == 1
    rtshell("rtresurrect", str(profile))
    cat = rtshell("rtcat", "-ll", f"{ns}/Scaler0.rtc").stdout
    assert sorted(_connector_ids(cat)) == sorted(ids), cat  # the killed one made again, with its id
    assert f"Connected to  {ns}/Source0.rtc:out" in cat, cat


def test_the_exported_connectors_are_what_the_running_system_shows(tmp_path: Path, vrun: Any) -> None:
    """rtresurrect takes a connection as existing only when the file's id, interface type and every property
    text equal the running connector's: the exporter writes them as the servants show them (a float timeout
    as ``1.0``, an InPort-side buffer key under OpenRTM's name, a byte order kept), not as the YAML spells
    them; a connection without ``id:`` gets the same id in the running system and in the file."""
    from rtsprofile.rts_profile import RtsProfile

    from rtcpy._system.build import load_system
    from rtcpy.corba import naming

    system_file = tmp_path / "shown.yaml"
    system_file.write_text(
        "name: shown\ncomponents:\n  Source0: {type: ConstantSource}\n  Recorder0: {type: Recorder}\n"
        "connections:\n  - {from: Source0.out, to: Recorder0.inp, properties: {write_timeout: 1, endian: big,"
        " full_policy: block, dataport.inport.buffer.length: 3, subscription: periodic, push_rate: 25}}\n"
        "  - {from: Source0.out, to: Recorder0.inp, properties: {allow_dup_connection: YES}}\n"
    )
    text = export(system_file, tmp_path / "shown.xml")
    (tmp_path / "shown.xml").write_text(text)
    profile = RtsProfile(xml_spec=text)
    system = load_system(system_file)

    async def shown() -> dict[str, dict[str, str]]:
        await system.start()
        try:
            return {c.id: {k: naming.value_text(v) for k, v in c.describe()["properties"].items()}
                    for c in system.connectors}  # fmt: skip
        finally:
            await system.stop()

    running = vrun(shown())
    assert sorted(running) == sorted(str(c.connector_id) for c in profile.data_port_connectors)
    for c in profile.data_port_connectors:
        props = running[str(c.connector_id)]
        # in_process here, shown to CORBA clients and written as corba_cdr (what OpenRTM-aist knows)
        assert props["dataport.interface_type"] == "in_process" and str(c.interface_type) == "corba_cdr"
        assert str(c.subscription_type) == props["dataport.subscription_type"]
        for k, v in c.properties.items():
            assert props[str(k)] == str(v), (k, v, props)
    first = next(c for c in profile.data_port_connectors if "dataport.buffer.write.timeout" in c.properties)
    assert first.properties["dataport.buffer.write.timeout"] == "1.0"
    assert first.properties["dataport.serializer.cdr.endian"] == "big"
    assert first.properties["dataport.buffer.length"] == "3"
    # the push rate as the property too: rtresurrect sends the properties, never pushInterval
    assert first.properties["dataport.publisher.push_rate"] == "25.0" and float(first.push_interval) == 25.0


def test_two_exports_of_a_file_name_every_connector_alike(tmp_path: Path) -> None:
    """A profile exported again (after an edit elsewhere, on another day) names the connectors as the first
    did, services included, so rtresurrect of either finds what the other made (uuid4 each time before)."""
    from rtsprofile.rts_profile import RtsProfile

    from rtcpy.openrtm.exporter import export_profile

    def ids(name: str) -> list[str]:
        p = RtsProfile(xml_spec=export_profile(ROOT / "systems" / "avoid.yaml", tmp_path / name).read_text())
        return [str(c.connector_id) for c in (*p.data_port_connectors, *p.service_port_connectors)]

    first, second = ids("a.xml"), ids("b.xml")
    assert first == second and len(set(first)) == len(first) >= 12, first


def test_a_declared_id_that_a_derived_one_would_take_is_seen_by_check_and_start_alike(
    tmp_path: Path, vrun: Any
) -> None:
    """Two parallel connections, the first declaring the uuid5 the second would derive: `rtcpy check` said ok
    (it compared declared ids only) and start failed on the clash. The derived id is derived again, so both
    start, with distinct ids, the ones the export writes."""
    from rtsprofile.rts_profile import RtsProfile

    from rtcpy._system import build
    from rtcpy._system.spec import parse_system

    head = "name: clash\ncomponents:\n  Source0: {type: ConstantSource}\n  Recorder0: {type: Recorder}\nconnections:\n"
    dup = "  - {from: Source0.out, to: Recorder0.inp, properties: {allow_dup_connection: YES}}\n"
    system_file = tmp_path / "clash.yaml"
    system_file.write_text(head + "  - {from: Source0.out, to: Recorder0.inp}\n" + dup)
    second = build.connection_ids(parse_system(system_file)[0])[1]  # what the second gets when none declares
    system_file.write_text(head + f"  - {{from: Source0.out, to: Recorder0.inp, id: {second}}}\n" + dup)
    checked = subprocess.run(zygote.command("check", str(system_file)), capture_output=True,
                             text=True, timeout=60, cwd=ROOT)  # fmt: skip
    assert checked.returncode == 0, checked.stderr
    system = build.load_system(system_file)

    async def ids() -> list[str]:
        await system.start()
        try:
            return [c.id for c in system.connectors]
        finally:
            await system.stop()

    running = vrun(ids())
    assert len(running) == 2 and len(set(running)) == 2 and running[0] == second, running
    profile = RtsProfile(xml_spec=export(system_file, tmp_path / "clash.xml"))
    assert sorted(str(c.connector_id) for c in profile.data_port_connectors) == sorted(running)


def test_rtresurrect_remakes_a_periodic_connector_at_its_push_rate_as_corba_cdr(
    tmp_path: Path, rtshell: Any, name_server: Any
) -> None:
    """The export wrote the push rate only as ``pushInterval``, which rtresurrect never sends: a periodic
    connector remade from the file ran at 100 Hz. It wrote ``interface_type="in_process"``, which OpenRTM-aist
    does not know (nor rtcpy's notify_connect, once a component moved to another process). Now the remade
    connector has the file's rate, and the servants show every connector as corba_cdr."""
    ns = f"/{name_server.endpoint}"
    system = pipeline_file(tmp_path, "corbarate", name_server.endpoint)
    text = system.read_text()
    assert "subscription: new, buffer_length: 1" in text
    system.write_text(text.replace("subscription: new, buffer_length: 1", "subscription: periodic, push_rate: 5"))
    profile = export(system, tmp_path / "rate.xml")
    assert 'interfaceType="corba_cdr"' in profile and "in_process" not in profile, profile
    run = RunProcess(system)
    try:
        run.wait_for(r"CORBA: bound \w+\.rtc", count=3)
        cat = rtshell("rtcat", "-ll", f"{ns}/Recorder0.rtc:inp").stdout
        connector = cat.split("Connected to", 1)[1]  # the port's own properties list what it offers
        assert re.search(r"dataport.interface_type\s+corba_cdr\n", connector), cat
        assert "in_process" not in connector, cat
        rtshell("rtdis", f"{ns}/Scaler0.rtc:out", f"{ns}/Recorder0.rtc:inp")
        rtshell("rtresurrect", str(tmp_path / "rate.xml"))
        cat = rtshell("rtcat", "-ll", f"{ns}/Recorder0.rtc:inp").stdout
        assert f"Connected to  {ns}/Scaler0.rtc:out" in cat, cat
        assert re.search(r"dataport.publisher.push_rate\s+5.0\n", cat), cat
        assert re.search(r"dataport.subscription_type\s+periodic\n", cat), cat
    finally:
        run.stop()


def test_an_in_process_service_binding_is_shown_under_its_id_and_a_second_rtresurrect_leaves_it(
    tmp_path: Path, rtshell: Any
) -> None:
    """A ``services:`` binding between two ports of one process was not listed by the ports' connector
    profiles, so rtresurrect of the exported profile (which names it by its `service_ids` id) bound the consumer
    a second time, through CORBA, to its own process. Now both ports show it under that id, rtresurrect
    skips it, twice, and service connectors get no byte-order offer (OpenRTM makes it on data ports only)."""
    from rtcpy._system.build import service_ids
    from rtcpy._system.spec import parse_system
    from rtcpy.corba.nameserver import NameServer

    endpoint = f"127.0.0.1:{free_port()}"  # a name server of its own: the svc/ context stays on it
    ns = f"/{endpoint}"
    text = (ROOT / "systems" / "avoid_split" / "sensor.yaml").read_text()
    text = text.replace("127.0.0.1:2809", endpoint).replace("../../configs", str(ROOT / "configs"))
    text = text.replace("'${RTCPY_RUNTIME_DIR}/urg0'", f"'{tmp_path / 'urg'}'").replace("sensor/%n", "svc/%n")
    text = text.replace("name: avoid_sensor", "name: corbasvc")
    text += "services:\n  - {provider: LRFCapture_URG0.LRF, consumer: Urg_to_Obstacles0.LRF}\n"
    system = tmp_path / "corbasvc.yaml"
    system.write_text(text)
    (sid,) = service_ids(parse_system(system)[0])
    export(system, tmp_path / "svc.xml")
    with NameServer(int(endpoint.rsplit(":", 1)[1])), _stopped(RunProcess(system)) as run:
        run.wait_for(r"CORBA: bound svc/\w+\.rtc", count=3)
        consumer, provider = f"{ns}/svc/Urg_to_Obstacles0.rtc:LRF", f"{ns}/svc/LRFCapture_URG0.rtc:LRF"
        for port in (consumer, provider):
            assert _connector_ids(rtshell("rtcat", "-ll", port).stdout) == [sid], port
        for _ in range(2):
            rtshell("rtresurrect", str(tmp_path / "svc.xml"))
            cat = rtshell("rtcat", "-ll", consumer).stdout
            assert _connector_ids(cat) == [sid], cat  # left as it was: not bound a second time
            assert "dataport.serializer.cdr.endian" not in cat, cat
        rtshell("rtdis", consumer, provider)
        assert _connector_ids(rtshell("rtcat", "-ll", consumer).stdout) == []
        rtshell("rtcon", consumer, provider)  # through CORBA, to its own process: no byte order offered
        cat = rtshell("rtcat", "-ll", consumer).stdout
        assert len(_connector_ids(cat)) == 1 and "dataport.serializer.cdr.endian" not in cat, cat


def test_rtcon_between_two_local_ports_keeps_one_byte_order_and_drops_an_offer(
    running: Any, rtshell: Any, name_server: Any
) -> None:
    """Between two ports of one process the service makes an in-process connector: a byte-order list (OpenRTM's
    connect-time offer) means nothing there and is dropped, but one byte order is kept, so that a profile
    naming it (an export, rtresurrect's comparison) finds it again on the running connector."""
    ns = f"/{name_server.endpoint}"
    running("corbaendian")
    out, inp = f"{ns}/Scaler0.rtc:out", f"{ns}/Recorder0.rtc:inp"
    rtshell("rtdis", out, inp)
    rtshell("rtcon", out, inp, "-p", "dataport.serializer.cdr.endian=big")
    assert re.search(r"dataport.serializer.cdr.endian\s+big\n", rtshell("rtcat", "-ll", inp).stdout)
    rtshell("rtdis", out, inp)
    rtshell("rtcon", out, inp, "-p", "dataport.serializer.cdr.endian=little,big")
    cat = rtshell("rtcat", "-ll", inp).stdout
    assert "Connected to" in cat and "little,big" not in cat, cat
