"""No file can freeze or exhaust the runtime (issue 9 §3): alias bombs, huge, deep, binary and endless files.

Every reader (system, world and configuration YAML, `.conf`, `rtc.conf`) is tried with what a careless or hostile
user could hand it. Work is asserted by counting (values the loader produced, bytes it read), never by timing.
"""

from __future__ import annotations

import contextlib
import tracemalloc
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import Field

import rtcpy._config.yaml as yaml_mod
from rtcpy import ConfigModel, ConfigurationError, ConfigurationSets, SourceError, load_system
from rtcpy._config import properties
from rtcpy._config.properties import read_properties, read_rtc_conf
from rtcpy._config.yaml import MAX_ALIAS_NODES, MAX_CONF_BYTES, MAX_YAML_BYTES, MAX_YAML_DEPTH, load_yaml
from rtcpy_components.world import load_world

from .conftest import fixture_path

MiB = 1024 * 1024


def billion_laughs(levels: int = 9, width: int = 10, indent: str = "") -> str:
    """The classic bomb: level i is a list of `width` aliases to level i-1, so level 8 expands to 10**9 strings."""
    rows = [f"{indent}lol0: &l0 [{', '.join(['lol'] * width)}]"]
    rows += [f"{indent}lol{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]" for i in range(1, levels)]
    return "\n".join(rows) + "\n"


# the 100,000 alias values are reached inside lol4 (110 + 1,110 + 11,110 + 8 × 11,111 > 100,000)
BOMB_LINE_AT_TOP = 5


@pytest.fixture
def builders(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every YAML builder made while the test runs, to read its counters after a refusal."""
    made: list[Any] = []

    class Counted(yaml_mod._Builder):
        def __init__(self, file: Path) -> None:
            super().__init__(file)
            made.append(self)

    monkeypatch.setattr(yaml_mod, "_Builder", Counted)
    return made


def assert_bounded_work(builder: Any, source_values: int) -> None:
    """The loader produced at most the file's own values plus the alias bound: nothing was expanded past it."""
    assert builder.nodes <= source_values + MAX_ALIAS_NODES, builder.nodes
    assert builder.alias_nodes <= MAX_ALIAS_NODES + 11_111  # the refused alias is counted, never copied


# -- alias bombs ------------------------------------------------------------------------------------------
def test_alias_bomb_in_a_system_file_is_refused_at_the_alias_with_bounded_work(tmp_path, builders) -> None:
    f = tmp_path / "sys.yaml"
    f.write_text(billion_laughs() + "name: bomb\ncomponents: {}\n")
    tracemalloc.start()
    try:
        with pytest.raises(SourceError) as e:
            load_system(f)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert e.value.file == str(f) and e.value.line == BOMB_LINE_AT_TOP, str(e.value)
    assert str(e.value).startswith(f"{f}:{BOMB_LINE_AT_TOP}: alias *l3 ")
    assert f"beyond {MAX_ALIAS_NODES} values" in str(e.value)
    assert_bounded_work(builders[-1], source_values=200)
    assert peak < 64 * MiB, peak  # generous: the 1e9 expansion took 1.5 GB


def test_alias_bomb_in_a_world_file_is_refused(tmp_path, builders) -> None:
    world = tmp_path / "w.yaml"
    world.write_text("robot: {start: [0, 0, 0]}\nwaypoints: [[1, 2]]\nbombs:\n" + billion_laughs(indent="  "))
    with pytest.raises(SourceError) as e:
        load_world(world)
    assert e.value.line == 3 + BOMB_LINE_AT_TOP and "alias *l3" in str(e.value), str(e.value)
    assert_bounded_work(builders[-1], source_values=200)


class Gains(ConfigModel):
    gain: float = 1.0
    samples: list[float] = Field(default_factory=lambda: [0.0])


def test_alias_bomb_in_an_inactive_config_set_is_refused_at_load(tmp_path, builders) -> None:
    """The bomb that passed `check` (safe_load shares the lists) and froze `conf list` (str() expands them)."""
    bomb = ", ".join(
        [f"&l0 [{', '.join(['1.0'] * 10)}]"] + [f"&l{i} [{', '.join([f'*l{i - 1}'] * 10)}]" for i in range(1, 9)]
    )
    f = tmp_path / "gains.yaml"
    f.write_text(f"configuration: {{active_config: default}}\ndefault: {{gain: 2.0}}\nmode1:\n  samples: [{bomb}]\n")
    sets = ConfigurationSets(Gains, "Gains0")
    with pytest.raises(SourceError) as e:
        sets.load(f)
    assert e.value.file == str(f) and e.value.line == 4 and "alias *l3" in str(e.value), str(e.value)
    assert sets.sets == {"default": {}}  # nothing half-loaded
    assert_bounded_work(builders[-1], source_values=200)


def test_aliases_within_the_bound_still_work_and_keep_their_lines(tmp_path) -> None:
    f = tmp_path / "a.yaml"
    f.write_text(
        "props: &p {buffer_length: 8, push_policy: all}\n"
        "connections:\n"
        "  - {from: a.out, to: b.in, properties: *p}\n"
        "  - from: c.out\n"
        "    properties:\n"
        "      <<: *p\n"
        "      buffer_length: 16\n"
    )
    doc = load_yaml(f)
    assert doc.data == yaml.safe_load(f.read_text())
    assert doc.data["connections"][1]["properties"] == {"buffer_length": 16, "push_policy": "all"}
    assert doc.line(("connections", 0, "properties")) == 3  # the alias, not the anchor
    assert doc.line(("connections", 0, "properties", "push_policy")) == 1  # where the value is written
    assert doc.line(("connections", 1, "properties", "push_policy")) == 6  # the `<<` that brought it
    assert doc.line(("connections", 1, "properties", "buffer_length")) == 7
    assert doc.nodes == 7 + 2 + 11 + 13  # keys and values; each *p copies 5 (its mapping, 2 keys, 2 values)


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        ("a: &a [1, *a]\n", 1, "inside its own anchor"),  # PyYAML builds a cycle: the old loader recursed for ever
        ("a: 1\nb: *x\n", 2, "names no anchor"),
        ("a: &a 1\nb: &a 2\n", 2, "defined twice"),
        (
            "".join(f"a{i}: &a{i} [{'*a' + str(i - 1) if i else 0}, 0]\n" for i in range(7)),
            7,
            "nests aliases 6 deep; at most 5",
        ),
    ],
)
def test_bad_aliases_are_refused_with_their_line(tmp_path, text, line, message) -> None:
    f = tmp_path / "a.yaml"
    f.write_text(text)
    with pytest.raises(SourceError, match=message) as e:
        load_yaml(f)
    assert e.value.line == line, str(e.value)


# -- size -------------------------------------------------------------------------------------------------
@pytest.fixture
def reads(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The number of bytes of each read the loader made."""
    done: list[int] = []
    real = yaml_mod._read_at_most

    def counted(f: Any, n: int) -> bytes:
        data = real(f, n)
        done.append(len(data))
        return data

    monkeypatch.setattr(yaml_mod, "_read_at_most", counted)
    return done


def test_a_50_mb_world_is_refused_before_it_is_read(tmp_path, reads) -> None:
    world = tmp_path / "big.yaml"
    with world.open("wb") as fh:
        fh.write(b"robot: {start: [0, 0, 0]}\nwaypoints: [[1, 2]]\nwalls:\n")
        fh.truncate(50 * MiB)  # sparse: 50 MB on paper, nothing on disk
    with pytest.raises(SourceError) as e:
        load_world(world)
    assert reads == []  # refused on its size, not one byte read
    assert str(e.value) == (
        f"{world}: refused before reading: 50.0 MiB ({50 * MiB} bytes) is more than the 4.0 MiB "
        f"({MAX_YAML_BYTES} bytes) allowed for a YAML file"
    )


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_an_endless_file_is_read_to_the_limit_and_refused(reads) -> None:
    with pytest.raises(SourceError, match=r"refused: 4194305 bytes read is more than the 4.0 MiB"):
        load_yaml("/dev/zero")
    assert sum(reads) == MAX_YAML_BYTES + 1
    with pytest.raises(SourceError, match="allowed for a .conf file"):
        read_properties("/dev/zero")
    assert sum(reads) == MAX_YAML_BYTES + 1 + MAX_CONF_BYTES + 1


def test_a_file_at_the_limit_is_read(tmp_path) -> None:
    f = tmp_path / "pad.yaml"
    f.write_bytes(b"a: 1\n" + b"#" * (MAX_YAML_BYTES - 6) + b"\n")
    assert load_yaml(f).data == {"a": 1}


def test_a_conf_with_a_10_mb_line_is_refused_before_it_is_read(tmp_path, reads) -> None:
    f = tmp_path / "big.conf"
    f.write_bytes(b"conf.default.gain: " + b"9" * (10 * MiB) + b"\n")
    with pytest.raises(SourceError, match=r"refused before reading: 10.0 MiB .* allowed for a .conf file"):
        read_properties(f)
    with pytest.raises(SourceError, match="allowed for a rtc.conf"):
        read_rtc_conf(f)
    with pytest.raises(SourceError, match="allowed for a .conf file"):
        ConfigurationSets(Gains, "Gains0").load(f)
    assert reads == []


# -- depth, keys, numbers ---------------------------------------------------------------------------------
def test_deep_nesting_is_refused_without_recursion(tmp_path, builders) -> None:
    f = tmp_path / "deep.yaml"
    f.write_text("".join(" " * i + f"k{i}:\n" for i in range(1000)))  # block style: libyaml has no bound for it
    with pytest.raises(SourceError, match=f"nested deeper than {MAX_YAML_DEPTH} levels") as e:
        load_yaml(f)
    assert e.value.line == MAX_YAML_DEPTH + 1  # the first level too deep is the mapping of k32, on line 33
    assert builders[-1].nodes <= 2 * MAX_YAML_DEPTH  # a mapping and a key a level: stopped there
    f.write_text("a:\n  b: " + "[" * 100_000 + "]" * 100_000 + "\n")  # the old loader: RecursionError
    with pytest.raises(
        SourceError, match=f"nested deeper than {MAX_YAML_DEPTH} levels|exceeded maximum nesting depth"
    ) as e:
        load_yaml(f)
    assert e.value.line == 2


def test_nested_anchors_around_a_long_list_cost_its_size_once(tmp_path) -> None:
    """Each anchor used to keep its own copy of the lines inside it: 60 nested anchors around a 200,000-value
    list (a 600 KB file) took 87 s and 4 GB. Now they share one record."""
    levels = MAX_YAML_DEPTH - 2
    f = tmp_path / "n.yaml"
    f.write_text("a: " + "".join(f"&a{i} [" for i in range(levels)) + ", ".join(["0"] * 20_000) + "]" * levels + "\n")
    tracemalloc.start()
    try:
        doc = load_yaml(f)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert doc.nodes == 2 + levels + 20_000
    assert peak < 40 * MiB, peak  # one path tuple a value (~300 bytes at this depth), not one per anchor


def test_deep_nesting_through_an_alias_is_refused(tmp_path) -> None:
    half = MAX_YAML_DEPTH // 2 + 1
    f = tmp_path / "deep.yaml"
    f.write_text(f"a: &d {'[' * half}{']' * half}\nb: {'[' * half}*d{']' * half}\n")
    with pytest.raises(SourceError, match=f"alias \\*d nests deeper than {MAX_YAML_DEPTH}") as e:
        load_yaml(f)
    assert e.value.line == 2


def test_too_many_keys_in_one_mapping(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(yaml_mod, "MAX_MAPPING_KEYS", 50)
    f = tmp_path / "k.yaml"
    f.write_text("".join(f"k{i}: {i}\n" for i in range(51)))
    with pytest.raises(SourceError, match="more than 50 keys in one mapping") as e:
        load_yaml(f)
    assert e.value.line == 51


def test_too_many_values_in_one_file(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(yaml_mod, "MAX_YAML_NODES", 1000)
    f = tmp_path / "n.yaml"
    f.write_text("walls:\n" + "".join(f"  - [{i}, 0, {i}, 1]\n" for i in range(300)))
    with pytest.raises(SourceError, match="more than 1000 values in one file") as e:
        load_yaml(f)
    assert e.value.line == 201  # the mapping, its key and the list are 3 values, then 5 a wall: 1001 in wall 199


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("1" + ":00" * 200_000, "a number of 600001 characters; at most 100"),  # sexagesimal: quadratic
        ("9" * 5000, "a number of 5000 characters"),  # past Python's 4300-digit int limit: ValueError
        ("2020-13-45", "cannot read '2020-13-45' as timestamp: month must be in 1..12"),
        ("!!python/object:os.system x", "tag tag:yaml.org,2002:python/object:os.system is not supported"),
        ("!!set {a, b}", "tag tag:yaml.org,2002:set is not supported"),
    ],
)
def test_scalars_that_cost_or_fail_are_refused_with_their_line(tmp_path, value, message) -> None:
    f = tmp_path / "s.yaml"
    f.write_text(f"a: 1\nb: {value}\n")
    with pytest.raises(SourceError, match=message) as e:
        load_yaml(f)
    assert e.value.line == 2


def test_bytes_that_are_not_utf8_are_refused_with_their_line(tmp_path) -> None:
    f = tmp_path / "b.yaml"
    f.write_bytes("a: 1\nb: 'caf\u00e9'\nc: ".encode() + b"\x82\xa0\n")  # Shift_JIS
    with pytest.raises(SourceError) as e:
        load_yaml(f)
    assert str(e.value) == f"{f}:3: not UTF-8: byte 0x82 at column 4 (a YAML file is read as UTF-8)"
    c = tmp_path / "b.conf"
    c.write_bytes(b"# \x93\xfa\x96\x7b\nconf.default.gain: 1\n")
    with pytest.raises(SourceError, match=r"b.conf:1: not UTF-8: byte 0x93 at column 3"):
        read_properties(c)


def test_control_characters_are_refused_with_their_line(tmp_path) -> None:
    f = tmp_path / "c.yaml"
    f.write_text("a: 'caf\u00e9'\nb: x\x01y\n")
    with pytest.raises(SourceError, match="not valid YAML: .*character #x0001") as e:
        load_yaml(f)
    assert e.value.line == 2


# -- .conf and rtc.conf -----------------------------------------------------------------------------------
def test_conf_line_and_continuation_bounds(tmp_path) -> None:
    f = tmp_path / "c.conf"
    f.write_text("a: 1\nb: " + "x" * properties.MAX_CONF_LINE_CHARS + "\n")
    with pytest.raises(SourceError, match="b?c.conf:2: a line longer than 16384 characters"):
        read_properties(f)
    f.write_text("a: 1\nb: x\\\n" + "y\\\n" * properties.MAX_CONF_CONTINUATIONS + "z\n")
    with pytest.raises(SourceError, match="c.conf:2: a line continued over more than 100 lines"):
        read_properties(f)
    f.write_text("a: 1\nb: x\\\n" + "y\\\n" * (properties.MAX_CONF_CONTINUATIONS - 2) + "z\nc: 3\n")
    props = read_properties(f)
    assert props.values["b"] == "x" + "y" * 98 + "z" and props.lines["c"] == 102


def test_conf_key_bound(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(properties, "MAX_CONF_KEYS", 20)
    f = tmp_path / "k.conf"
    f.write_text("# keys\n" + "".join(f"conf.default.p{i}: {i}\n" for i in range(21)) + "conf.default.p0: again\n")
    with pytest.raises(SourceError, match="k.conf:22: more than 20 keys"):
        read_properties(f)
    f.write_text("# keys\n" + "".join(f"conf.default.p{i % 20}: {i}\n" for i in range(40)))
    assert len(read_properties(f).values) == 20  # a key set twice is one key (the later value wins)


def test_conf_crlf_cr_bom_and_continuation_at_eof(tmp_path) -> None:
    text = "# c\nexec_cxt.periodic.rate: 25\nmanager.components.preconnect: a.out?\\\n   port=b.in\nlast: x\\"
    f = tmp_path / "rtc.conf"
    expected = None
    for newline in ("\n", "\r\n", "\r"):
        f.write_bytes(("\ufeff" if newline == "\r" else "").encode() + text.replace("\n", newline).encode())
        props = read_properties(f)
        got = (props.values, props.lines)
        expected = expected or got
        assert got == expected, newline
    assert expected == (
        {"exec_cxt.periodic.rate": "25", "manager.components.preconnect": "a.out?port=b.in", "last": "x"},
        {"exec_cxt.periodic.rate": 2, "manager.components.preconnect": 3, "last": 5},
    )


@pytest.mark.parametrize("rate", ["nan", "inf", "-5", "0", "fast", "1e-300", "0.0009", "10001"])
def test_rtc_conf_rate_must_be_finite_and_positive(tmp_path, rate) -> None:
    f = tmp_path / "rtc.conf"
    f.write_text(f"logger.enable: NO\nexec_cxt.periodic.rate: {rate}\n")
    with pytest.raises(SourceError) as e:
        read_rtc_conf(f)
    assert str(e.value) == f"{f}:2: exec_cxt.periodic.rate {rate!r} is not a number in [0.001, 10000] [Hz]"


def test_real_openrtm_files_read_as_before() -> None:
    """What the reader returns for OpenRTM's own files (these numbers were taken before the reader was bounded)."""
    counts = {
        "ConfigSample_configsample.conf": 36,
        "ConfigSample_rtc.conf": 5,
        "TkLRFViewer_rtc.conf": 3,
        "component.conf": 12,  # CRLF line ends
        "rtc.conf.sample": 92,  # continuations inside comments, long comments
    }
    got = {name: read_properties(fixture_path("openrtm", name)) for name in counts}
    assert {name: len(p.values) for name, p in got.items()} == counts
    sample = got["ConfigSample_configsample.conf"]
    assert sample.values["conf.default.vector_param0"] == "0.0,0.1,0.2,0.3,0.4,0.5,0.6"
    assert sample.lines["conf.default.vector_param0"] == 9
    assert sample.values["conf.__constraints__.str_param0"] == "(default,mode0,mode1,foo,bar,radio)"
    assert sample.values["conf.__constraints__.double_param1"] == ""
    assert (
        got["component.conf"].values["exec_cxt.periodic.rate"],
        got["component.conf"].lines["exec_cxt.periodic.rate"],
    ) == ("1000", 128)
    assert got["component.conf"].values["configuration.active_config"] == "mode0"
    rtc = got["rtc.conf.sample"]
    assert (rtc.values["corba.nameservers"], rtc.lines["corba.nameservers"]) == ("localhost", 504)  # the last wins
    assert (rtc.values["logger.file_name"], rtc.lines["logger.file_name"]) == ("rtc%p.log, stderr", 1312)
    assert rtc.values["manager.components.preconnect"] == "" and rtc.lines["naming.formats"] == 190
    assert read_rtc_conf(fixture_path("openrtm", "TkLRFViewer_rtc.conf")).logger_enable is False


def test_config_yaml_values_keep_their_line_and_bad_shapes_are_refused(tmp_path) -> None:
    f = tmp_path / "g.yaml"
    f.write_text("configuration: {active_config: mode1}\ndefault:\n  gain: 2.0\nmode1:\n  gain: x\n")
    sets = ConfigurationSets(Gains, "Gains0")
    sets.load(f)
    assert sets.file_active_set == "mode1" and sets.sources[("mode1", "gain")] == f"{f}:5"
    with pytest.raises(ConfigurationError, match=f"from {f}:5"):
        sets.resolve("mode1")
    f.write_text("configuration: [mode1]\n")
    with pytest.raises(ConfigurationError, match=f"{f}:1: configuration must be a mapping"):
        ConfigurationSets(Gains, "Gains0").load(f)
    f.write_text("- default\n")
    with pytest.raises(ConfigurationError, match=f"{f}:1: expected a mapping of configuration sets"):
        ConfigurationSets(Gains, "Gains0").load(f)


# -- random input -----------------------------------------------------------------------------------------
TOKENS = [*"ab01 :-,[]{}&*!?|#'\"\n\t.\\%", "<<", "\r\n", "\u00e9", "&a ", "*a", "&b ", "*b", "- ", ": ", "\n  "]
YAMLISH = st.lists(st.sampled_from(TOKENS), max_size=80).map("".join)
HOSTILE = (SourceError, ConfigurationError)


def _write(tmp_path_factory: pytest.TempPathFactory, suffix: str, data: bytes) -> Path:
    f = tmp_path_factory.mktemp("h") / f"f{suffix}"
    f.write_bytes(data)
    return f


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.one_of(st.binary(max_size=300), YAMLISH.map(str.encode)))
def test_random_bytes_raise_only_source_or_configuration_errors(tmp_path_factory, data: bytes) -> None:
    for suffix, read in [
        (".yaml", load_yaml),
        (".yaml", load_world),
        (".yaml", lambda f: ConfigurationSets(Gains, "G0").load(f)),
        (".conf", lambda f: ConfigurationSets(Gains, "G0").load(f)),
        (".conf", read_rtc_conf),
    ]:
        f = _write(tmp_path_factory, suffix, data)
        with contextlib.suppress(HOSTILE):
            read(f)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=YAMLISH)
def test_what_the_loader_accepts_is_what_safe_load_reads(tmp_path_factory, text: str) -> None:
    """The bounded loader reads every document it accepts as PyYAML's safe loader on the same parser does (it
    refuses more, never reads differently); the line map has a line for every value."""
    f = _write(tmp_path_factory, ".yaml", text.encode())
    try:
        doc = load_yaml(f)
    except SourceError:
        return
    assert repr(doc.data) == repr(yaml.load(text, Loader=yaml_mod._Loader))
    assert all(isinstance(n, int) and n >= 1 for n in doc.lines.values())


def test_without_libyaml_the_pure_python_parser_is_bounded_the_same(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(yaml_mod, "_Loader", yaml.SafeLoader)
    f = tmp_path / "p.yaml"
    f.write_text(billion_laughs())
    with pytest.raises(SourceError, match=f"p.yaml:{BOMB_LINE_AT_TOP}: alias \\*l3"):
        load_yaml(f)
    f.write_text("a: 'caf\u00e9'\nb: x\x01y\n")
    with pytest.raises(SourceError, match="p.yaml:2: not valid YAML: .*#x0001"):
        load_yaml(f)
    f.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(SourceError, match=f"p.yaml:1: nested deeper than {MAX_YAML_DEPTH} levels"):
        load_yaml(f)
    f.write_text("props: &p {a: 1}\nc: {<<: *p, b: 2}\n")
    assert load_yaml(f).data == {"props": {"a": 1}, "c": {"a": 1, "b": 2}}
