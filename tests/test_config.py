"""Configuration sets: OpenRTM conf files (the real ConfigSample), YAML, conversions, constraints, refusal."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from rtcpy import ConfigModel, ConfigurationError, ConfigurationSets, Constraint, DataFlowComponent
from rtcpy._config.properties import read_properties, read_rtc_conf

from .conftest import fixture_path


class Sample(ConfigModel):
    int_param0: int = 0
    int_param1: int = 1
    double_param0: float = 0.11
    double_param1: float = 9.9
    str_param0: str = "hoge"
    str_param1: str = "dara"
    vector_param0: list[float] = [0.0, 1.0, 2.0, 3.0, 4.0]  # noqa: RUF012 (pydantic copies it)


def sample_sets() -> ConfigurationSets:
    sets = ConfigurationSets(Sample, "ConfigSample0")
    sets.load(fixture_path("openrtm", "ConfigSample_configsample.conf"))
    return sets


def test_reads_openrtm_sample_sets_widgets_constraints() -> None:
    sets = sample_sets()
    assert sets.file_active_set == "mode1"
    assert set(sets.sets) == {"default", "mode0", "mode1"}
    assert sets.widgets["int_param0"] == "slider.10"
    assert sets.constraints["int_param0"].text == "0<=x<=150"
    assert "double_param1" not in sets.constraints  # empty constraint = none
    d = sets.resolve("default")
    assert d.vector_param0 == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    assert d.str_param1 == "default set in conf file"


def test_sample_sets_violating_constraints_are_refused_with_file_and_line() -> None:
    """OpenRTM accepts mode1's -999 against 0<=x<=150; rtcpy refuses the set and says where."""
    sets = sample_sets()
    with pytest.raises(ConfigurationError, match=r"int_param0: -999 is outside 0<=x<=150.*configsample.conf:\d+"):
        sets.resolve("mode1")
    with pytest.raises(ConfigurationError, match="12345 is outside 0<=x<=150"):
        sets.resolve("mode0")


def test_falls_back_to_default_set_then_model_default() -> None:
    sets = ConfigurationSets(Sample, "X0")
    sets.add_set("default", {"int_param0": "5"})
    sets.add_set("m", {"int_param1": "7"})
    m = sets.resolve("m")
    assert (m.int_param0, m.int_param1, m.str_param0) == (5, 7, "hoge")


@pytest.mark.parametrize(
    ("name", "raw", "value"),
    [
        ("int_param0", "42", 42),
        ("double_param0", "2.97992458e+8", 2.97992458e8),
        ("vector_param0", "1,2,3", [1.0, 2.0, 3.0]),
        ("vector_param0", " 1 , 2 ", [1.0, 2.0]),
    ],
)
def test_string_conversion_as_openrtm(name: str, raw: str, value: object) -> None:
    sets = ConfigurationSets(Sample, "X0")
    assert getattr(sets.resolve("default", {name: raw}), name) == value


def test_bool_conversion() -> None:
    class B(ConfigModel):
        flag: bool = False

    sets = ConfigurationSets(B, "B0")
    for text, expected in (("YES", True), ("true", True), ("0", False), ("off", False)):
        assert sets.resolve("default", {"flag": text}).flag is expected


def test_failed_conversion_is_loud_not_a_silent_default() -> None:
    sets = ConfigurationSets(Sample, "X0")
    with pytest.raises(ConfigurationError, match=r"int_param0='abc'"):
        sets.resolve("default", {"int_param0": "abc"})


def test_unknown_parameter_names_the_known_ones(tmp_path) -> None:
    f = tmp_path / "c.conf"
    f.write_text("conf.default.int_param0: 1\nconf.default.int_parm1: 2\n")
    sets = ConfigurationSets(Sample, "X0")
    with pytest.raises(
        ConfigurationError,
        match=r"c.conf:2: X0 has no configuration parameter 'int_parm1'; known: int_param0",
    ):
        sets.load(f)


def test_yaml_config_file(tmp_path) -> None:
    f = tmp_path / "c.yaml"
    f.write_text(
        "configuration: {active_config: fast}\ndefault: {int_param0: 3}\nfast: {int_param1: 9}\n"
        "__constraints__: {int_param1: '0<=x<=10'}\n"
    )
    sets = ConfigurationSets(Sample, "X0")
    sets.load(f)
    assert sets.file_active_set == "fast" and sets.resolve("fast").int_param1 == 9
    with pytest.raises(ConfigurationError):
        sets.resolve("fast", {"int_param1": 11})


@pytest.mark.parametrize(
    ("text", "ok", "bad"),
    [
        ("0<=x<=150", [0, 150], [-1, 151]),
        ("x<5", [4.9], [5]),
        ("x>=0", [0], [-0.1]),
        ("0<x<1", [0.5], [0, 1]),
        ("(a,b)", ["a"], ["c"]),
    ],
)
def test_constraints(text: str, ok: list[object], bad: list[object]) -> None:
    c = Constraint.parse(text)
    assert c is not None
    assert all(c.check(v) is None for v in ok)
    assert all(c.check(v) for v in bad)


def test_runtime_invalid_value_refused_old_value_kept(vrun) -> None:
    class Comp(DataFlowComponent):
        Config = Sample

    async def main() -> Comp:
        c = Comp("C0")
        c.configuration.constraints["int_param0"] = Constraint.parse("0<=x<=150")  # type: ignore[assignment]
        await c._initialize()
        await c.set_config("int_param0", "7")
        with pytest.raises(ConfigurationError, match="outside"):
            await c.set_config("int_param0", "999")
        with pytest.raises(ConfigurationError, match="no configuration set 'nope'"):
            await c.activate_config_set("nope")
        return c

    c = vrun(main())
    assert c.config.int_param0 == 7 and c.configuration.sets["default"]["int_param0"] == "7"


def test_overrides_stay_across_set_switches(vrun) -> None:
    class Comp(DataFlowComponent):
        Config = Sample

    async def main() -> Comp:
        c = Comp("C0")
        c.configuration.add_set("other", {"int_param0": 3, "int_param1": 4})
        c.configuration.set_override("int_param1", 100)
        await c._initialize()
        await c.activate_config_set("other")
        return c

    c = vrun(main())
    assert (c.config.int_param0, c.config.int_param1) == (3, 100)


def test_rtc_conf_keys() -> None:
    conf = read_rtc_conf(fixture_path("openrtm", "ConfigSample_rtc.conf"))
    assert conf.config_files["ConfigSample"].name == "configsample.conf"
    assert conf.logger_enable is False and conf.log_level == "DEBUG"
    comp = read_properties(fixture_path("openrtm", "component.conf"))
    assert comp.values["exec_cxt.periodic.rate"] == "1000"
    sample = read_rtc_conf(fixture_path("openrtm", "rtc.conf.sample"))
    assert sample.periodic_rate == 1000.0  # line 1159 wins over line 41's 30: the last key counts, as in OpenRTM
    assert sample.logger_enable is True and sample.logger_level == "PARANOID" and sample.log_level == "DEBUG"
    assert [Path(f).name for f in sample.logger_files] == [f"rtc{os.getpid()}.log"]  # %p; stdout is the console


def test_line_continuation(tmp_path) -> None:
    f = tmp_path / "rtc.conf"
    f.write_text("# comment\nmanager.components.preconnect: a.out?\\\n   port=b.in\nexec_cxt.periodic.rate: 25\n")
    props = read_properties(f)
    assert props.values["manager.components.preconnect"] == "a.out?port=b.in"
    assert props.lines["exec_cxt.periodic.rate"] == 4
    assert read_rtc_conf(f).periodic_rate == 25.0


def test_rtc_conf_in_a_system_file_sets_rate_config_file_and_logging(tmp_path) -> None:
    from rtcpy import load_system
    from rtcpy._front.runner import setup_logging

    (tmp_path / "gain.conf").write_text("conf.default.gain: 3.5\n")
    (tmp_path / "rtc.conf").write_text(
        "exec_cxt.periodic.rate: 25\nexample.Scaler.config_file: gain.conf\n"
        "logger.enable: YES\nlogger.log_level: DEBUG\nlogger.file_name: rtc%p.log, stdout\n"
    )
    (tmp_path / "sys.yaml").write_text(
        "name: rc\nrtc_conf: rtc.conf\ncontexts: {main: {type: periodic}}\ncomponents:\n  Scaler0: {type: Scaler}\n"
    )
    s = load_system(tmp_path / "sys.yaml")
    assert s.contexts["main"].rate == 25.0
    assert s.components["Scaler0"].config.gain == 3.5
    assert s.rtc_conf is not None and s.rtc_conf.log_level == "DEBUG"
    files = s.rtc_conf.logger_files
    assert len(files) == 1 and files[0].endswith(".log") and "%p" not in files[0]
    import logging

    setup_logging("DEBUG", None, files)
    logging.getLogger("rtcpy.test").debug("hello file")
    for h in logging.getLogger().handlers:
        h.flush()
    assert "hello file" in Path(files[0]).read_text()
    logging.getLogger().handlers.clear()


def test_constraints_are_derived_from_the_declared_bounds() -> None:
    from typing import Literal

    from rtcpy import param

    class C(ConfigModel):
        a: float = param(1.0, gt=0, le=10, unit="m", description="a length")
        n: int = param(3, ge=2, le=400, description="samples")
        mode: Literal["fast", "slow"] = param("fast", description="how")
        free: str = param("x", description="anything")

    sets = ConfigurationSets(C, "X0")
    sets.constraints["free"] = Constraint.parse("(x,y)")
    assert sets.constraint_texts() == {"free": "(x,y)", "a": "0<x<=10", "n": "2<=x<=400", "mode": "(fast,slow)"}
    # the derived text reads back (OpenRTM syntax) as the same bounds
    for text, inside, outside in (("0<x<=10", [0.5, 10], [0, 10.1]), ("2<=x<=400", [2, 400], [1, 401])):
        c = Constraint.parse(text)
        assert c is not None
        assert [c.check(x) for x in inside] == [None, None] and all(c.check(x) for x in outside)
