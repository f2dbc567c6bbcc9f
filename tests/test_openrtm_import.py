"""`rtcpy import` / `export` / cryo: real RTSProfile samples, real OpenRTM conf files, OpenRTM's precedence,
every connector property, nothing dropped silently, the round trip, a running system saved."""

from __future__ import annotations

import asyncio
import re
import shutil
from pathlib import Path
from typing import Any, Protocol

import pytest

from rtcpy import (
    ConfigModel,
    ConnectorProfile,
    DataFlowComponent,
    InPort,
    OutPort,
    ServiceConsumer,
    ServiceProvider,
    SourceError,
    load_system,
    param,
    read_properties,
    run,
)
from rtcpy._system.spec import parse_system
from rtcpy.openrtm.cli import main as cli
from rtcpy.openrtm.exporter import SHORT_PROPERTIES, export_profile, system_to_spec
from rtcpy.openrtm.importer import import_system
from rtcpy.openrtm.specfile import spec_yaml
from rtcpy_idl import RTC

from .conftest import ROOT, fixture_path

LEGACY = ROOT / "examples" / "legacy_avoid"
HERE = "tests.test_openrtm_import"


class Echo(Protocol):
    def echo(self, text: str) -> str: ...


class SampleComponent(DataFlowComponent):
    Comp1_outport1 = OutPort(RTC.TimedLong)
    Comp1_outport2 = OutPort(RTC.TimedLong)
    Comp1_outport3 = OutPort(RTC.TimedDouble)
    SrvPort2: ServiceConsumer[Echo] = ServiceConsumer(Echo)

    class Config(ConfigModel):
        name_1: str = param("", description="sample", max_length=64)
        name_2: str = param("", description="sample", max_length=64)


class SampleComponent2(DataFlowComponent):
    Comp2_inport1 = InPort(RTC.TimedLong)


class SampleComponent3(DataFlowComponent):
    Comp3_inport2 = InPort(RTC.TimedDouble)
    SrvPort4: ServiceProvider[Echo] = ServiceProvider(Echo)


SAMPLE_MAPS = {t: f"{HERE}:{t}" for t in ("SampleComponent", "SampleComponent2", "SampleComponent3")}


class ConfigSample(DataFlowComponent):
    class Config(ConfigModel):
        int_param0: int = param(0, description="sample")
        int_param1: int = param(1, description="sample")
        double_param0: float = param(0.11, description="sample")
        double_param1: float = param(9.9, description="sample")
        str_param0: str = param("hoge", description="sample", max_length=64)
        str_param1: str = param("dara", description="sample", max_length=64)
        vector_param0: list[float] = param([0.0, 1.0, 2.0], description="sample")


class Layers(DataFlowComponent):
    out = OutPort(RTC.TimedLong)
    inp = InPort(RTC.TimedLong)

    class Config(ConfigModel):
        x: str = param("0", description="layer", max_length=8)
        y: str = param("0", description="layer", max_length=8)
        z: str = param("0", description="layer", max_length=8)
        w: str = param("0", description="layer", max_length=8)
        v: str = param("0", description="layer", max_length=8)


def profile_xml(components: str, connectors: str = "", tail: str = "") -> str:
    return f"""<?xml version="1.0" encoding="UTF-8" standalone="yes"?>
<rts:RtsProfile rts:updateDate="2011-02-14T18:25:36" rts:creationDate="2011-02-14T17:02:11" rts:abstract="t"
    rts:version="0.2" rts:id="RTSystem:Test:tiny:1.0" xmlns:rtsExt="http://www.openrtp.org/namespaces/rts_ext"
    xmlns:rts="http://www.openrtp.org/namespaces/rts" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance">
{components}{connectors}{tail}</rts:RtsProfile>
"""


def component(inst: str, type_name: str, category: str = "example", rate: float = 40.0, inner: str = "",
              active: str = "") -> str:  # fmt: skip
    act = f' rts:activeConfigurationSet="{active}"' if active else ""
    return f"""    <rts:Components xsi:type="rtsExt:component_ext" rts:isRequired="true" rts:compositeType="None"{act}
        rts:instanceName="{inst}" rts:pathUri="localhost/{inst}.rtc" rts:id="RTC:Test:{category}:{type_name}:1.0">
{inner}        <rts:ExecutionContexts xsi:type="rtsExt:execution_context_ext" rts:rate="{rate}"
            rts:kind="PeriodicExecutionContext" rts:id="0"/>
    </rts:Components>
"""


def do_import(tmp_path: Path, profile: str | Path, **kw: Any) -> Any:
    path = profile if isinstance(profile, Path) else tmp_path / "profile.xml"
    if not isinstance(profile, Path):
        path.write_text(profile)
    result = import_system(path, output=tmp_path / "systems" / "out.yaml", **kw)
    result.write()
    return result


def notes(result: Any) -> str:
    return "\n".join(str(n) for n in result.sorted_notes())


# -- the rtsprofile project's samples ---------------------------------------------------------------------------
def test_sample_xml(tmp_path: Path) -> None:
    result = do_import(tmp_path, fixture_path("rtsprofile", "rtsystem.xml"), maps=SAMPLE_MAPS)
    spec = result.spec
    assert spec.name == "SampleRTS"
    assert {n: (c.type, c.rate) for n, c in spec.contexts.items()} == {
        "Comp1Ec1": ("periodic", 1000.0), "Comp2Ec1": ("periodic", 500.0), "Comp3Ec1": ("periodic", 300.0),
    }  # fmt: skip
    assert [c.context for c in spec.components.values()] == ["Comp1Ec1", "Comp2Ec1", "Comp3Ec1"]
    assert spec.activation_order == ["SampleComponent_1", "SampleComponent2_1", "SampleComponent3_1"]
    (cn,) = spec.connections  # the other one names a port the component does not have: left out
    assert (cn.from_, cn.to, cn.id, cn.name) == (
        "SampleComponent_1.Comp1_outport1", "SampleComponent2_1.Comp2_inport1",
        "9c477198-dbf4-4298-9713-c5e1b1b30607", "Comp1_outport1_Comp2_inport1",
    )  # fmt: skip
    assert cn.properties == {"dataport.dataflow_type": "push", "dataport.subscription_type": "flush"}
    (sv,) = spec.services  # the provider is found from the types, whichever end the profile calls source
    assert (sv.provider, sv.consumer) == ("SampleComponent3_1.SrvPort4", "SampleComponent_1.SrvPort2")
    assert spec.components["SampleComponent_1"].active_set == "configSet_1"
    text = notes(result)
    for expected in [
        "rtsystem.xml:74: connector Comp1_outport3_Comp3_inport2: SampleComponent3_1 (tests.test_openrtm_import:"
        "SampleComponent3) has no InPort Comp3_inort2; it has Comp3_inport2 (connection left out)",
        "rtsystem.xml:33: SampleComponent2_1: active set configSet_1 is not among its sets",
        "rtsystem.xml:97: StartUp SampleComponent_1: wait 1000 ms: not mapped",
        "rtsystem.xml:123: ShutDown SampleComponent2_1: Preceding condition: not mapped",
        "rtsystem.xml:62, 74: interface CORBA_Any → in-process",
        "rtsystem.xml:9: SampleComponent_1: not mapped: pathUri file://localhost/C:/RTM/XMLSample/XML/SampleXML.xml",
        "rtsExt:Location (editor layout)",
    ]:
        assert expected in text, expected
    assert not result.complete
    out = (tmp_path / "systems" / "out.yaml").read_text()
    assert out.startswith("# Imported by `rtcpy import` from ") and "rtsystem.xml" in out.splitlines()[0]
    assert "#   connections: {from: SampleComponent_1.Comp1_outport3, to: SampleComponent3_1.Comp3_inort2}" in out
    assert "#   rtsystem.xml:74: connector Comp1_outport3_Comp3_inport2:" in out  # the report is in the file too
    system = load_system(tmp_path / "systems" / "out.yaml")  # passes rtcpy check
    assert system.components["SampleComponent_1"].config.name_1 == "value"


def test_sample_yaml(tmp_path: Path) -> None:
    result = do_import(tmp_path, fixture_path("rtsprofile", "rtsystem.yaml"), maps=SAMPLE_MAPS)
    text = notes(result)
    for expected in [
        "rtsystem.yaml:13: SampleComponent_1: tests.test_openrtm_import:SampleComponent has no parameter name1",
        "rtsystem.yaml:54: SampleComponent2_1: the profile lists port Comp2_inort1, which",
        "rtsystem.yaml:54: SampleComponent2_1: active set configSet_1 is not among its sets with values (none)",
        "rtsystem.yaml:117: connector Comp1_outport1_Comp2_inport1: SampleComponent2_1",
        "rtsystem.yaml:162: ShutDown SampleComponent3_1: WaitTime condition: not mapped",
        "rtsystem.yaml:207: StartUp SampleComponent_1: wait 1000 ms",
    ]:
        assert expected in text, expected
    assert result.spec.connections == []  # both connectors of the YAML sample name ports the types lack
    load_system(tmp_path / "systems" / "out.yaml")


def test_unmapped_types_are_left_out_and_named(tmp_path: Path) -> None:
    out = tmp_path / "x.yaml"
    code = cli(["import", str(fixture_path("rtsprofile", "rtsystem.xml")), "-o", str(out)])
    assert code == 1
    text = out.read_text()
    assert "use --map SampleComponent=TYPE" in text and "components: {}" in text
    load_system(out)
    assert cli(["import", str(tmp_path / "nothing.xml"), "-o", str(out)]) == 2


# -- real OpenRTM conf files ----------------------------------------------------------------------------------
def test_configsample_conf_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """ConfigSample's rtc.conf names its conf file by <category>.<type>.config_file; that file's active set
    (mode1) breaks its own constraint (int_param0 -999 against 0<=x<=150): the import says so, naming the
    line, and the same system with the profile's active set mode0 passes."""
    shutil.copy(fixture_path("openrtm", "ConfigSample_rtc.conf"), tmp_path / "rtc.conf")
    shutil.copy(fixture_path("openrtm", "ConfigSample_configsample.conf"), tmp_path / "configsample.conf")
    prof = tmp_path / "p.xml"
    prof.write_text(profile_xml(component("ConfigSample0", "ConfigSample", rate=0.0)))
    out = tmp_path / "systems" / "cs.yaml"
    argv = ["import", str(prof), "--rtc-conf", str(tmp_path / "rtc.conf"), "--map", f"ConfigSample={HERE}:ConfigSample",
            "-o", str(out)]  # fmt: skip
    assert cli(argv) == 1
    err = capsys.readouterr().err
    assert "does not pass `rtcpy check`" in err and "int_param0: -999 is outside 0<=x<=150" in err
    conf = (tmp_path / "systems" / "cs_conf" / "ConfigSample0.conf").read_text()
    assert "configuration.active_config: mode1" in conf
    assert "conf.mode0.int_param0: 12345" in conf and "conf.mode1.vector_param0: 1,2,3,4,5,6,7,8,9" in conf
    assert "conf.__constraints__.int_param0: 0<=x<=150" in conf and "conf.__widget__.int_param0: slider.10" in conf
    # each value names its source
    assert "configsample.conf:19\nconf.mode1.int_param0: -999" in conf
    rtc = (tmp_path / "systems" / "cs_conf" / "rtc.conf").read_text()
    assert "logger.enable: NO" in rtc and "logger.log_level: PARANOID" in rtc
    # the profile's active set wins over the conf file's: mode0 breaks the constraints too (12345), default not
    prof.write_text(profile_xml(component("ConfigSample0", "ConfigSample", rate=0.0, active="mode0")))
    assert cli(argv) == 1
    assert "set 'mode0' refused: int_param0: 12345 is outside 0<=x<=150" in capsys.readouterr().err
    prof.write_text(profile_xml(component("ConfigSample0", "ConfigSample", rate=0.0, active="default")))
    # every set is validated, not only the active one (issue 9): the two bad ones are named at their lines; with
    # them gone the default set loads
    assert cli(argv) == 1
    captured = capsys.readouterr()
    err = captured.err
    assert "ConfigSample0.conf:22: ConfigSample0: set 'mode0' refused: int_param0: 12345" in err
    assert "ConfigSample0.conf:37: ConfigSample0: set 'mode1' refused: int_param0: -999" in err
    conf_file = tmp_path / "systems" / "cs_conf" / "ConfigSample0.conf"
    kept = [ln for ln in conf_file.read_text().splitlines() if not re.match(r"conf\.mode[01]\.", ln)]
    conf_file.write_text("\n".join(kept) + "\n")
    system = load_system(out)
    c = system.components["ConfigSample0"]
    assert (c.active_set, c.config.int_param0, c.config.double_param0) == ("default", 0, 0.99)
    assert c.config.vector_param0 == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert system.contexts["ConfigSample0_ec0"].rate == 1000.0  # no rate anywhere: OpenRTM's default
    report = captured.out
    assert "corba.nameservers=localhost: not mapped" in report and "naming.formats %n.rtc: not mapped" in report


def test_rtc_conf_sample_and_component_conf(tmp_path: Path) -> None:
    """OpenRTM's annotated rtc.conf.sample: the keys rtcpy reads are taken (the last exec_cxt.periodic.rate,
    logger.*), every other one is listed with its line; component.conf's exec_cxt keys likewise."""
    shutil.copy(fixture_path("openrtm", "rtc.conf.sample"), tmp_path / "rtc.conf")
    shutil.copy(fixture_path("openrtm", "component.conf"), tmp_path / "component.conf")
    with (tmp_path / "rtc.conf").open("a") as f:
        f.write("\nexample.Layers.config_file: component.conf\n")
    prof = profile_xml(component("Layers0", "Layers", rate=0.0))
    result = do_import(tmp_path, prof, rtc_confs=[tmp_path / "rtc.conf"], maps={"Layers": f"{HERE}:Layers"})
    text = notes(result)
    lines = (tmp_path / "rtc.conf").read_text().splitlines()

    def line(prefix: str) -> int:
        return max(i for i, s in enumerate(lines, 1) if s.startswith(prefix))

    assert f"rtc.conf:{line('corba.endpoints:')}: corba.endpoints=all: not mapped" in text  # the last one counts
    assert f"rtc.conf:{line('timer.tick:')}: timer.tick=0.1: not mapped" in text
    assert f"rtc.conf:{line('logger.plugins:')}: logger.plugins=FluentBit.so: not mapped" in text
    assert "component.conf:89: Layers0: active set mode0 is not among its sets with values (none)" in text
    assert "component.conf:146: Layers0: exec_cxt.sync_transition=YES: not mapped" in text
    assert result.spec.contexts["Layers0_ec0"].rate == 1000.0  # component.conf's own exec_cxt.periodic.rate
    rtc = (tmp_path / "systems" / "out_conf" / "rtc.conf").read_text()
    assert "exec_cxt.periodic.rate: 1000" in rtc and "logger.log_level: PARANOID" in rtc  # the last of each
    assert "logger.file_name: ../../rtc%p.log, stderr" in rtc  # rebased: still next to the original rtc.conf
    load_system(tmp_path / "systems" / "out.yaml")


def test_openrtm_precedence_of_configuration(tmp_path: Path) -> None:
    """type conf file < rtc.conf <cat>.<type>.* < instance conf file < rtc.conf <cat>.<instance>.* < RTSProfile."""
    (tmp_path / "type.conf").write_text("conf.default.x: 1\nconf.default.y: 1\nconf.default.z: 1\nconf.default.w: 1\n"
                                        "conf.default.v: 1\nexec_cxt.periodic.rate: 20\n")  # fmt: skip
    (tmp_path / "inst.conf").write_text("conf.default.z: 3\nconf.default.w: 3\nconf.default.v: 3\n")
    (tmp_path / "rtc.conf").write_text(
        "example.Layers.config_file: type.conf\nexample.Layers.conf.default.y: 2\nexample.Layers.conf.default.z: 2\n"
        "example.Layers0.config_file: inst.conf\nexample.Layers0.conf.default.w: 4\nexample.Layers0.conf.default.v: 4\n"
        "exec_cxt.periodic.rate: 10\n"
    )
    inner = '        <rts:ConfigurationSets rts:id="default"><rts:ConfigurationData rts:data="5" rts:name="v"/></rts:ConfigurationSets>\n'  # noqa: E501
    prof = profile_xml(component("Layers0", "Layers", rate=0.0, inner=inner))
    result = do_import(tmp_path, prof, rtc_confs=[tmp_path / "rtc.conf"], maps={"Layers": f"{HERE}:Layers"})
    c = load_system(tmp_path / "systems" / "out.yaml").components["Layers0"].config
    assert (c.x, c.y, c.z, c.w, c.v) == ("1", "2", "3", "4", "5")
    assert result.spec.contexts["Layers0_ec0"].rate == 20.0  # the component's rate beats rtc.conf's
    assert "rtc.conf:7: Layers0: rate 10 Hz here; 20 Hz of" in notes(result)


def test_manager_keys_of_rtc_conf(tmp_path: Path) -> None:
    (tmp_path / "rtc.conf").write_text(
        "manager.components.precreate: Layers, Source?instance_name=A0\n"
        "manager.components.preconnect: A0.out?port=Layers0.inp&subscription_type=new&buffer.length=2\n"
        "manager.components.preactivation: Layers0, A0\n"
    )
    result = do_import(tmp_path, profile_xml(component("A0", "Source")), rtc_confs=[tmp_path / "rtc.conf"],
                       maps={"Layers": f"{HERE}:Layers", "Source": f"{HERE}:Layers"})  # fmt: skip
    spec = result.spec
    assert list(spec.components) == ["Layers0", "A0"]  # precreated, and ordered by preactivation
    assert spec.activation_order == ["Layers0", "A0"]
    (cn,) = spec.connections
    assert (cn.from_, cn.to) == ("A0.out", "Layers0.inp")
    assert cn.properties == {"dataport.subscription_type": "new", "dataport.buffer.length": "2"}
    assert "Layers0 added: precreated by rtc.conf" in notes(result)
    load_system(tmp_path / "systems" / "out.yaml")


def test_every_connector_property(tmp_path: Path) -> None:
    props = {
        "dataport.publisher.push_policy": "skip", "dataport.publisher.skip_count": "2",
        "dataport.buffer.length": "3", "dataport.buffer.write.full_policy": "block",
        "dataport.buffer.write.timeout": "0.5", "dataport.buffer.read.empty_policy": "do_nothing",
        "dataport.buffer.read.timeout": "2.0", "dataport.serializer.cdr.endian": "big,little",
        "dataport.outport.buffer.length": "5", "dataport.corba_cdr.inport_ior": "IOR:0000", "dataport.data_type":
        "IDL:RTC/TimedLong:1.0",
    }  # fmt: skip
    p = "".join(f'        <rtsExt:Properties rtsExt:value="{v}" rtsExt:name="{k}"/>\n' for k, v in props.items())
    connector = f"""    <rts:DataPortConnectors xsi:type="rtsExt:dataport_connector_ext" rts:subscriptionType="Periodic"
        rts:pushInterval="25.0" rts:dataflowType="PUSH" rts:interfaceType="corba_cdr" rts:dataType="RTC::TimedDouble"
        rts:name="a_b" rts:connectorId="cid-1">
        <rts:sourceDataPort rts:portName="A0.out" rts:instanceName="A0" rts:componentId="RTC:Test:example:Layers:1.0"/>
        <rts:targetDataPort rts:portName="B0.inp" rts:instanceName="B0" rts:componentId="RTC:Test:example:Layers:1.0"/>
{p}    </rts:DataPortConnectors>
"""
    comps = component("A0", "Layers") + component("B0", "Layers")
    result = do_import(tmp_path, profile_xml(comps, connector), maps={"Layers": f"{HERE}:Layers"})
    (cn,) = result.spec.connections
    profile = ConnectorProfile.from_properties(cn.properties)
    assert (profile.dataflow_type, profile.subscription_type, profile.push_rate) == ("push", "periodic", 25.0)
    assert (profile.push_policy, profile.skip_count, profile.endian) == ("skip", 2, "big")
    assert (profile.inport.length, profile.inport.full_policy, profile.inport.write_timeout) == (3, "block", 0.5)
    assert (profile.inport.empty_policy, profile.inport.read_timeout, profile.outport.length) == ("do_nothing", 2.0, 5)
    assert "dataport.corba_cdr.inport_ior" not in cn.properties and "dataport.data_type" not in cn.properties
    text = notes(result)
    assert "dataport.corba_cdr.inport_ior not kept (a runtime value)" in text
    assert "the profile says RTC::TimedDouble, A0.out is RTC::TimedLong" in text
    assert cn.id == "cid-1"
    load_system(tmp_path / "systems" / "out.yaml")


# -- the round trip -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", ["xml", "yaml"])
def test_import_export_import_gives_the_same_system(tmp_path: Path, suffix: str) -> None:
    out = tmp_path / "systems" / "avoid.yaml"
    kw: dict[str, Any] = {"rtc_confs": [LEGACY / "rtc.conf"], "legacy_dirs": [LEGACY],
                          "maps": {"LRFCapture_URG": "LRFCapture_URG"}}  # fmt: skip
    first = import_system(LEGACY / "avoid.xml", output=out, **kw)
    first.write()
    sets1 = {k: read_properties(out.parent / k).values for k in first.conf_files}
    profile = export_profile(out, tmp_path / f"exported.{suffix}")
    second = import_system(profile, output=out)
    assert second.spec == first.spec
    second.write()
    assert {k: read_properties(out.parent / k).values for k in second.conf_files} == sets1
    assert parse_system(out)[0] == first.spec  # the written YAML reads back as the spec


def test_export_of_a_native_system_reads_back(tmp_path: Path) -> None:
    profile = export_profile(ROOT / "systems" / "avoid.yaml", tmp_path / "avoid.xml")
    result = import_system(profile, output=tmp_path / "systems" / "imported_check.yaml")
    spec = result.spec
    native = parse_system(ROOT / "systems" / "avoid.yaml")[0]
    assert list(spec.components) == native.activation_order
    assert {c.type for c in spec.components.values()} == {c.type for c in native.components.values()}
    assert len(spec.connections) == len(native.connections) and spec.services == native.services
    for a, b in zip(native.connections, spec.connections, strict=True):
        assert (a.from_, a.to) == (b.from_, b.to)
        assert ConnectorProfile.from_properties(a.properties) == ConnectorProfile.from_properties(b.properties)
    lrf = result.conf_files["imported_check_conf/LRFCapture_URG0.conf"]
    assert "conf.mode0.device_port: ${RTCPY_RUNTIME_DIR}/urg0" in lrf and "conf.mode2.start_deg: -45" in lrf


def test_short_property_names_all_have_their_openrtm_name() -> None:
    shorts = [k for k in ConnectorProfile.known_keys() if not k.startswith("dataport.")]
    assert sorted(shorts) == sorted(SHORT_PROPERTIES)
    samples = {
        "dataport.dataflow_type": "pull", "dataport.interface_type": "in_process", "dataport.subscription_type": "new",
        "dataport.publisher.push_rate": 7, "dataport.publisher.push_policy": "fifo", "dataport.publisher.skip_count": 3,
        "dataport.serializer.cdr.endian": "big", "dataport.allow_dup_connection": "YES", "dataport.buffer.length": 4,
        "dataport.buffer.write.full_policy": "do_nothing", "dataport.buffer.write.timeout": 3,
        "dataport.buffer.read.empty_policy": "block", "dataport.buffer.read.timeout": 4,
    }  # fmt: skip
    for short, long in SHORT_PROPERTIES.items():
        v = samples[long]  # never the default: a wrong mapping gives another profile
        assert ConnectorProfile.from_properties({short: v}) == ConnectorProfile.from_properties({long: v}), short
        if long != "dataport.interface_type":  # in_process is the only transport yet, and the default
            assert ConnectorProfile.from_properties({short: v}) != ConnectorProfile(), short


# -- cryo -----------------------------------------------------------------------------------------------------
def test_cryo_saves_the_running_system_after_changes(tmp_path: Path) -> None:
    example = ROOT / "systems" / "examples" / "pipeline.yaml"

    async def main() -> Any:
        system = load_system(example)
        await system.start()
        await asyncio.sleep(0.2)
        first = system.connectors[0]
        system.disconnect(first.id)
        system.connect("Source0.out", "Scaler0.inp", {"buffer_length": 2, "subscription": "new"},
                       connector_id="made-at-run-time")  # fmt: skip
        scaler = system.components["Scaler0"]
        await scaler.activate_config_set("double")
        await scaler.set_config("gain", "5")
        await system.contexts["main"].set_rate(25.0)
        await asyncio.sleep(0.2)
        spec, confs = system_to_spec(system, tmp_path / "saved.yaml")
        await system.stop()
        return spec, confs

    spec, confs = run(main(), clock="virtual")
    assert spec.contexts["main"].rate == 25.0
    assert spec.components["Scaler0"].active_set == "double"
    conf = confs["saved_conf/Scaler0.conf"]
    assert "conf.double.gain: 5" in conf and "conf.negative.gain: -1" in conf
    assert "conf.__constraints__.gain: -10<=x<=10" in conf
    made = [c for c in spec.connections if c.id == "made-at-run-time"]
    assert len(made) == 1 and made[0].properties == {"dataport.subscription_type": "new", "dataport.buffer.length": 2}
    assert len(spec.connections) == 2
    # written, it is a system that builds with what the running one had
    from rtcpy.openrtm.cli import _write_cryo

    _write_cryo({"yaml": spec_yaml(spec), "conf_files": confs}, tmp_path / "saved.yaml")
    again = load_system(tmp_path / "saved.yaml")
    assert again.components["Scaler0"].config.gain == 5.0 and again.components["Scaler0"].active_set == "double"
    with pytest.raises(SourceError):
        load_system(tmp_path / "missing.yaml")


def test_cryo_keeps_the_corba_section(tmp_path: Path) -> None:
    """A system that reaches other processes keeps its name servers, endpoint and names when saved: without the
    ``corba:`` section the saved file fails `rtcpy check` (a connection to another process needs one) and an
    RTSProfile exported from it names ``localhost/…`` instead of the name server."""
    text = (ROOT / "systems" / "examples" / "pipeline.yaml").read_text()
    text += "\ncorba: {nameservers: ['10.0.0.7:2811', '127.0.0.1'], naming_format: 'side/%n.rtc', naming_check: 3}\n"
    (tmp_path / "scaler.conf").write_text((ROOT / "systems" / "examples" / "scaler.conf").read_text())
    (tmp_path / "src.yaml").write_text(text)
    system = load_system(tmp_path / "src.yaml")
    spec, confs = system_to_spec(system, tmp_path / "out" / "saved.yaml")
    assert spec.corba == system.spec.corba and spec.corba is not None
    from rtcpy.openrtm.cli import _write_cryo

    _write_cryo({"yaml": spec_yaml(spec), "conf_files": confs}, tmp_path / "out" / "saved.yaml")
    assert parse_system(tmp_path / "out" / "saved.yaml")[0] == spec  # written and read back the same
    from rtsprofile.rts_profile import RtsProfile

    xml = export_profile(tmp_path / "out" / "saved.yaml", tmp_path / "saved.xml").read_text()
    assert "10.0.0.7:2811/side/Scaler0.rtc" in {c.path_uri for c in RtsProfile(xml_spec=xml).components}


@pytest.mark.parametrize("fmt", ["%p/%n.rtc", "$(RTCPY_LAB)/%n.rtc", "${RTCPY_LAB}.cxt/%n.rtc", "%n%%.%p.rtc"])
def test_export_does_not_expand_what_only_the_running_process_knows(tmp_path: Path, fmt: str) -> None:
    """%p (the pid) and $(VAR) (the environment) of a naming format are the running process's: expanded by
    `rtcpy export` they would be the exporter's. The path falls back to <name server>/<instance>.rtc, said."""
    text = (ROOT / "systems" / "examples" / "pipeline.yaml").read_text()
    text += f"\ncorba: {{nameservers: ['127.0.0.1:2811'], naming_format: '{fmt}'}}\n"
    (tmp_path / "scaler.conf").write_text((ROOT / "systems" / "examples" / "scaler.conf").read_text())
    (tmp_path / "p.yaml").write_text(text)
    left_out: list[str] = []
    xml = export_profile(tmp_path / "p.yaml", tmp_path / "p.xml", left_out).read_text()
    assert 'rts:pathUri="127.0.0.1:2811/Scaler0.rtc"' in xml, xml
    assert f"components.Scaler0: naming format {fmt!r} depends on the running process" in "\n".join(left_out)
    assert len(left_out) == 3  # one per component


def test_export_expands_a_naming_format_without_process_values(tmp_path: Path) -> None:
    text = (ROOT / "systems" / "examples" / "pipeline.yaml").read_text()
    text += "\ncorba: {nameservers: ['127.0.0.1:2811'], naming_format: 'lab.cxt/%t-%n%%p.rtc'}\n"
    (tmp_path / "scaler.conf").write_text((ROOT / "systems" / "examples" / "scaler.conf").read_text())
    (tmp_path / "p.yaml").write_text(text)
    left_out: list[str] = []
    xml = export_profile(tmp_path / "p.yaml", tmp_path / "p.xml", left_out).read_text()
    assert 'rts:pathUri="127.0.0.1:2811/lab.cxt/Scaler-Scaler0%p.rtc"' in xml and left_out == [], left_out
