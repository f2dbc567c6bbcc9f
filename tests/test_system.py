"""System YAML: building, validation errors with file:line, services, running the example system."""

from __future__ import annotations

import asyncio
import os
import re
import sys
from pathlib import Path

import pytest

from rtcpy import (
    DataFlowComponent,
    InPort,
    LifeCycleState,
    ServiceConsumer,
    ServiceError,
    ServiceNotConnectedError,
    ServiceProvider,
    SourceError,
    connect_service,
    load_system,
)
from rtcpy.cli import main as cli_main
from rtcpy_idl import RTC

from .conftest import ROOT

EXAMPLE = ROOT / "systems" / "examples" / "pipeline.yaml"

GOOD = """\
name: t
contexts:
  main: {type: periodic, rate: 20}
components:
  Source0:
    type: ConstantSource
    config: {value: 2.0}
  Scaler0:
    type: Scaler
    config: {gain: 3}
  Recorder0: {type: Recorder}
connections:
  - from: Source0.out
    to: Scaler0.inp
  - from: Scaler0.out
    to: Recorder0.inp
"""


def write(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "sys.yaml"
    f.write_text(text)
    return f


@pytest.mark.parametrize(
    ("old", "new", "line", "message"),
    [
        ("    type: Scaler\n", "    type: Scalar\n", 9, "unknown component type 'Scalar'; known: .*Scaler"),
        (
            "    config: {gain: 3}\n",
            "    config: {gian: 3}\n",
            10,
            "no configuration parameter 'gian'; known: gain",
        ),
        ("    config: {gain: 3}\n", "    config: {gain: fast}\n", 10, "gain='fast'"),
        (
            "    to: Scaler0.inp\n",
            "    to: Scaler0.input\n",
            14,
            r"Scaler0.input: no such port; Scaler0 \(Scaler\) has as an InPort: inp",
        ),
        ("    to: Scaler0.inp\n", "    to: Scaler0.out\n", 14, "Scaler0.out: out is OutPort"),
        (
            "  Recorder0: {type: Recorder}\n",
            "  Recorder0: {type: Recorder, contxt: main}\n",
            11,
            "unknown key 'contxt' in components.Recorder0; expected one of: type, context, config_file",
        ),
        ("  main: {type: periodic, rate: 20}\n", "  main: {type: periodic, rate: -5}\n", 3, "greater than or equal to"),
        ("  main: {type: periodic, rate: 20}\n", "  main: {type: sometimes}\n", 3, "periodic"),
        (
            "  - from: Source0.out\n",
            "  - from: Source1.out\n",
            13,
            "unknown instance 'Source1'; instances: Source0",
        ),
        (
            "    config: {value: 2.0}\n",
            "    config: {value: 2.0\n",
            8,
            "not valid YAML.*flow mapping at line 7",
        ),
        ("name: t\n", "name: t\nname: u\n", 2, "duplicate key 'name'"),
    ],
)
def test_bad_file_gives_file_line_and_expected(tmp_path, old, new, line, message) -> None:
    assert old in GOOD
    f = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(SourceError) as e:
        load_system(f)
    assert e.value.line == line, str(e.value)
    assert str(e.value).startswith(f"{f}:{line}: ")
    assert re.search(message, str(e.value)), str(e.value)


class LongSink(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


def test_type_mismatch_in_file_names_both_types(tmp_path) -> None:
    text = GOOD.replace(
        "  Recorder0: {type: Recorder}\n",
        "  Recorder0: {type: Recorder}\n  Sink0: {type: 'tests.test_system:LongSink'}\n",
    )
    text += "  - {from: Source0.out, to: Sink0.inp}\n"
    f = write(tmp_path, text)
    with pytest.raises(SourceError) as e:
        load_system(f)
    assert e.value.line == 18
    assert "type mismatch: Source0.out is RTC::TimedDouble, Sink0.inp is RTC::TimedLong" in str(e.value)


def test_module_class_type_that_does_not_exist(tmp_path) -> None:
    f = write(tmp_path, GOOD.replace("type: Recorder}", "type: 'nowhere.at_all:Thing'}"))
    with pytest.raises(SourceError, match="sys.yaml:11: No module named 'nowhere'"):
        load_system(f)


def test_cli_check_exit_codes(tmp_path, capsys) -> None:
    assert cli_main(["check", str(EXAMPLE)]) == 0
    assert "3 components" in capsys.readouterr().out
    f = write(tmp_path, GOOD.replace("Scaler\n", "Scalar\n"))
    assert cli_main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"{f}:9:" in err and "Traceback" not in err


def test_graph_is_mermaid(capsys) -> None:
    assert cli_main(["graph", str(EXAMPLE)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "flowchart LR"
    assert out[1] == '  subgraph main["main (periodic 20 Hz)"]'
    assert '    Scaler0["Scaler0<br/><i>Scaler</i>"]' in out
    edges = [line for line in out if "-->" in line]
    assert edges == [
        '  Source0 -->|"out → inp<br/>RTC::TimedDouble, flush"| Scaler0',
        '  Scaler0 -->|"out → inp<br/>RTC::TimedDouble, new"| Recorder0',
    ]


def test_example_system_runs_and_computes(vrun) -> None:
    async def main() -> list[float]:
        s = load_system(EXAMPLE)
        assert s.components["Scaler0"].config.gain == 2.0  # from scaler.conf
        await s.start()
        await asyncio.sleep(1.0)
        values = list(s.components["Recorder0"].values)
        await s.stop()
        assert all(c.lifecycle_state is LifeCycleState.INACTIVE for c in s.components.values())
        return values

    values = vrun(main())
    assert len(values) >= 15
    # source emits 1, 2, 3, ... ; scaler doubles; recorder sees a gap-free ramp
    assert values[:3] == [2.0, 4.0, 6.0]


def test_set_and_config_set_options() -> None:
    s = load_system(EXAMPLE, overrides=[("Source0", "value", "10")], config_sets={"Scaler0": "double"})
    assert s.components["Scaler0"].active_set == "double"
    assert s.components["Source0"].configuration.resolve("default").value == 10.0
    with pytest.raises(SourceError, match="no instance 'Nope'"):
        load_system(EXAMPLE, overrides=[("Nope", "value", "1")])
    with pytest.raises(SourceError, match="outside -10<=x<=10"):
        load_system(EXAMPLE, overrides=[("Scaler0", "gain", "11")])


def test_crash_isolated_in_a_running_system(vrun) -> None:
    async def main() -> dict[str, LifeCycleState]:
        s = load_system(EXAMPLE, overrides=[("Scaler0", "fail_above", "5")])
        await s.start()
        await asyncio.sleep(1.0)
        states = {n: c.lifecycle_state for n, c in s.components.items()}
        await s.stop()
        return states

    states = vrun(main())
    assert states == {
        "Source0": LifeCycleState.ACTIVE,
        "Scaler0": LifeCycleState.ERROR,
        "Recorder0": LifeCycleState.ACTIVE,
    }


class Greeter:
    def hello(self) -> str: ...
    def add(self, a: int, b: int) -> int: ...


class Server(DataFlowComponent):
    svc = ServiceProvider(Greeter)

    def on_initialize(self) -> None:
        outer = self

        class Impl:
            def hello(self) -> str:
                return f"hello from {outer.instance_name}"

            async def add(self, a: int, b: int) -> int:
                await asyncio.sleep(0)
                return a + b

        self.svc.register(Impl())


class Client(DataFlowComponent):
    svc = ServiceConsumer(Greeter)


def test_service_calls_are_awaitable_and_unconnected_is_clear(vrun) -> None:
    async def main() -> None:
        srv, cli = Server("Srv0"), Client("Cli0")
        await srv._initialize()
        with pytest.raises(ServiceNotConnectedError, match="Cli0.svc is not connected to a provider of Greeter"):
            await cli.svc.hello()
        connect_service(srv.svc, cli.svc)
        assert await cli.svc.hello() == "hello from Srv0"
        assert await cli.svc.add(2, 3) == 5
        with pytest.raises(AttributeError):
            cli.svc.goodbye  # noqa: B018

    vrun(main())


def test_provider_must_implement_interface() -> None:
    srv = Server("S0")
    with pytest.raises(ServiceError, match="missing add"):
        srv.svc.register(type("Half", (), {"hello": lambda self: "x"})())
    _ = RTC


def test_a_bad_world_file_is_reported_before_anything_starts(tmp_path) -> None:
    world = tmp_path / "w.yaml"
    world.write_text("robot: {start: [0, 0, 0]}\nwaypoints: [[1, 2]]\nboxes:\n  - {center: [1, 2], sise: [1, 1]}\n")
    f = write(tmp_path, f"name: w\ncomponents:\n  Simulator0: {{type: Simulator, config: {{world: {world}}}}}\n")
    with pytest.raises(SourceError) as e:
        load_system(f)
    assert str(e.value).startswith(f"{world}:4: unknown key 'sise' in boxes.0; expected one of: center, size, yaw")


# -- issue 8 §4: parse → spec → build ---------------------------------------------------------------------
def test_check_reports_every_problem_with_its_line(tmp_path, capsys) -> None:
    text = (
        GOOD.replace("    type: Scaler\n", "    type: Scalar\n")
        .replace("config: {value: 2.0}", "config: {value: two}")
        .replace("    to: Recorder0.inp\n", "    to: Recorder0.input\n")
    )
    f = write(tmp_path, text)
    with pytest.raises(SourceError) as e:
        load_system(f)
    lines = str(e.value).splitlines()
    assert [int(line.split(":")[1]) for line in lines] == [7, 9, 16], lines
    assert "unknown component type 'Scalar'" in lines[1] and "Recorder0.input: no such port" in lines[2]
    assert cli_main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"{f}:7:" in err and f"{f}:9:" in err and f"{f}:16:" in err and "more problem" not in err


def test_a_bad_config_file_is_blamed_on_its_line(tmp_path) -> None:
    (tmp_path / "bad.conf").write_text("conf.default.gian: 3\n")
    text = GOOD.replace("    config: {gain: 3}\n", "    config_file: bad.conf\n")
    f = write(tmp_path, text)
    with pytest.raises(SourceError) as e:
        load_system(f)
    assert "bad.conf:1: Scaler0 has no configuration parameter 'gian'" in str(e.value)
    assert e.value.line == 10, str(e.value)  # the config_file: line, not the component's


def test_rtc_conf_per_instance_config_file_wins_over_per_type(tmp_path) -> None:
    (tmp_path / "type.conf").write_text("conf.default.gain: 2\n")
    (tmp_path / "inst.conf").write_text("conf.default.gain: 5\n")
    (tmp_path / "rtc.conf").write_text(
        "example.Scaler.config_file: type.conf\nexample.Scaler1.config_file: inst.conf\n"
    )
    f = write(
        tmp_path,
        "name: rc\nrtc_conf: rtc.conf\ncomponents:\n  Scaler0: {type: Scaler}\n  Scaler1: {type: Scaler}\n",
    )
    s = load_system(f)
    assert s.components["Scaler0"].config.gain == 2 and s.components["Scaler1"].config.gain == 5


class Grower(DataFlowComponent):
    """Adds its ports and a parameter in on_initialize, as OpenRTM components do."""

    dynamic_ports = True

    def on_initialize(self) -> None:
        from rtcpy import OutPort, param

        self.add_parameter("offset", float, param(0.0, ge=-10, le=10, unit="", description="added"))
        self.grown_in = self.add_port("grown_in", InPort(RTC.TimedDouble))
        self.grown_out = self.add_port("grown_out", OutPort(RTC.TimedDouble))

    def on_execute(self, ec_id: int) -> None:
        while self.grown_in.is_new():
            v = self.grown_in.read()
            self.grown_out.write(RTC.TimedDouble(v.tm, v.data + self.config.offset))


GROWN = """\
name: grown
contexts: {main: {type: periodic, rate: 20}}
components:
  Source0: {type: ConstantSource, config: {value: 1.0}}
  Grower0: {type: 'tests.test_system:Grower', config: {offset: 2.5}}
  Recorder0: {type: Recorder}
connections:
  - {from: Source0.out, to: Grower0.grown_in}
  - {from: Grower0.grown_out, to: Recorder0.inp, id: grown-feed}
"""


def test_ports_and_parameters_added_in_on_initialize_are_connected_after_it(tmp_path, vrun) -> None:
    f = write(tmp_path, GROWN)

    async def main() -> list[float]:
        s = load_system(f)
        assert s.connectors == []  # nothing is connected before on_initialize
        await s.start()
        assert s.connector("grown-feed").source == "Grower0.grown_out"
        await asyncio.sleep(0.5)
        values = list(s.components["Recorder0"].values)
        await s.stop()
        return values

    values = vrun(main())
    assert values and set(values) == {3.5}


def test_a_connection_to_a_port_never_added_fails_at_start_with_its_line(tmp_path, vrun) -> None:
    f = write(tmp_path, GROWN.replace("to: Grower0.grown_in", "to: Grower0.nowhere"))

    async def main() -> None:
        s = load_system(f)
        with pytest.raises(SourceError, match=r"sys.yaml:8: Grower0.nowhere: no such port"):
            await s.start()
        await s.stop()

    vrun(main())


def test_a_parameter_unknown_after_on_initialize_is_refused_with_its_source(tmp_path, vrun) -> None:
    from rtcpy import StateError

    f = write(tmp_path, GROWN.replace("config: {offset: 2.5}", "config: {offest: 2.5}"))

    async def main() -> None:
        s = load_system(f)
        with pytest.raises(StateError, match=r"no configuration parameter 'offest'; known: offset"):
            await s.start()
        await s.stop()

    vrun(main())


def test_a_spec_built_from_code_builds_and_runs(vrun) -> None:
    from rtcpy._system.build import build_system
    from rtcpy._system.spec import ComponentSpec, ConnectionSpec, SystemSpec

    spec = SystemSpec(
        name="coded",
        components={"Source0": ComponentSpec(type="ConstantSource"), "Recorder0": ComponentSpec(type="Recorder")},
        connections=[ConnectionSpec(**{"from": "Source0.out", "to": "Recorder0.inp"})],
    )

    async def main() -> int:
        s = build_system(spec)
        await s.start()
        await asyncio.sleep(0.2)
        n = len(s.components["Recorder0"].values)
        await s.stop()
        return n

    assert vrun(main()) > 0
    bad = spec.model_copy(update={"components": {"Source0": ComponentSpec(type="Nope")}, "connections": []})
    with pytest.raises(SourceError, match=r"<spec>: components.Source0.type: unknown component type 'Nope'"):
        build_system(bad)


def test_system_connectors_have_ids_refuse_duplicates_and_disconnect_by_id(vrun) -> None:
    async def main() -> None:
        s = load_system(EXAMPLE)
        await s.start()
        from rtcpy import PortError

        with pytest.raises(PortError, match="already connected"):
            s.connect("Source0.out", "Scaler0.inp")
        dup = s.connect("Source0.out", "Scaler0.inp", {"dataport.allow_dup_connection": "YES"}, connector_id="dup")
        assert len(s.connectors) == 3 and dup.id == "dup"
        s.disconnect("dup")
        assert [c.id for c in s.connectors if c.id == "dup"] == []
        assert len(s.connectors) == 2
        with pytest.raises(KeyError, match="no connector 'dup'"):
            s.disconnect("dup")
        await s.stop()

    vrun(main())


def test_check_finds_the_problems_connect_would_find(tmp_path, capsys) -> None:
    text = GOOD + (
        "  - {from: Source0.out, to: Scaler0.inp}\n"  # a duplicate pair
        "  - {from: Scaler0.out, to: Recorder0.inp, id: x, properties: {allow_dup_connection: YES,"
        " empty_policy: do_nothing}}\n"  # an empty side that disagrees
        "  - {from: Source0.out, to: Recorder0.inp, properties: {interface: carrier_pigeon}}\n"
    )
    f = write(tmp_path, text)
    assert cli_main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"{f}:17: PRECONDITION_NOT_MET: Source0.out → Scaler0.inp is already connected" in err
    assert f"{f}:18: Recorder0.inp: its connectors read with empty_policy=readback" in err
    assert f"{f}:19: dataport.interface_type 'carrier_pigeon' is not available" in err
    assert cli_main(["check", str(EXAMPLE)]) == 0
    assert "2 connections" in capsys.readouterr().out


def test_a_bad_value_in_an_inactive_set_is_refused_with_its_file_and_line(tmp_path, capsys) -> None:
    """Every set is validated, not only the active one: `conf act` must never meet a value `check` passed."""
    lrf = (ROOT / "configs" / "config_lrf.conf").read_text()
    bad = lrf.replace("conf.mode2.start_deg: -45", "conf.mode2.start_deg: nan")
    line = 1 + bad.splitlines().index("conf.mode2.start_deg: nan")
    (tmp_path / "lrf.conf").write_text(bad)
    avoid = (ROOT / "systems" / "avoid.yaml").read_text().replace("../configs/config_lrf.conf", "lrf.conf")
    f = write(tmp_path, avoid.replace("../configs", str(ROOT / "configs")))
    with pytest.raises(SourceError) as e:
        load_system(f)
    assert e.value.file == str(tmp_path / "lrf.conf") and e.value.line == line, str(e.value)
    assert "set 'mode2' refused: start_deg='nan'" in str(e.value) and "(from" not in str(e.value)
    assert cli_main(["check", str(f)]) == 2
    assert f"lrf.conf:{line}: LRFCapture_URG0: set 'mode2' refused" in capsys.readouterr().err
    # an out-of-range value in a YAML set is refused the same way, at its own line
    (tmp_path / "lrf.yaml").write_text("configuration: {active_config: a}\na: {start_deg: 0}\nb:\n  end_deg: 1e9\n")
    f2 = write(
        tmp_path,
        avoid.replace("lrf.conf", "lrf.yaml")
        .replace("active_set: mode0", "active_set: a")
        .replace("../configs", str(ROOT / "configs")),
    )
    with pytest.raises(SourceError) as e:
        load_system(f2)
    assert e.value.line == 4 and "set 'b' refused: end_deg='1e9': Input should be less than or equal to 360" in str(
        e.value
    ), str(e.value)


def test_a_component_type_installed_after_the_types_were_read_is_found(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The entry points are read again when sys.path or one of its directories changed (component_types): a
    distribution declaring an `rtcpy.components` entry point, installed into a directory already on sys.path
    or on a directory added later, is found by the next load."""
    from rtcpy._system.build import component_types

    text = "name: plugged\ncontexts: {main: {type: periodic, rate: 10}}\ncomponents:\n  P0: {type: Plugged}\n"
    f = write(tmp_path, text)
    for where in ("on_path", "added"):
        site = tmp_path / where
        site.mkdir()
        if where == "on_path":
            monkeypatch.syspath_prepend(str(site))
        assert "Plugged" not in component_types()
        (site / "plugged_rtc.py").write_text(
            "from rtcpy import DataFlowComponent\n\nclass Plugged(DataFlowComponent):\n    pass\n"
        )
        info = site / "plugged_rtc-1.0.dist-info"
        info.mkdir()
        (info / "METADATA").write_text("Metadata-Version: 2.1\nName: plugged-rtc\nVersion: 1.0\n")
        (info / "entry_points.txt").write_text("[rtcpy.components]\nPlugged = plugged_rtc:Plugged\n")
        stamp = site.stat().st_mtime_ns + 10_000_000  # (as a later install would: the kernel's clock may not
        os.utime(site, ns=(stamp, stamp))  # have ticked since the directory was made)
        if where == "added":
            monkeypatch.syspath_prepend(str(site))
        assert type(load_system(f).components["P0"]).__name__ == "Plugged", where
        monkeypatch.undo()
        sys.modules.pop("plugged_rtc", None)  # (the module this test made)
