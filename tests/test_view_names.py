"""Instance names (the `components:` keys) have a pattern and a length bound, as a system's name has: OpenRTM's
letters, digits, `_` and `-` (not first), at most 64 characters; the page copes with every name that passes
(`constructor`, `__proto__`: tests/test_view_browser.py draws them)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rtcpy._config.yaml import SourceError
from rtcpy._system.spec import MAX_NAME, parse_system

RULE = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_-]{0,63}")  # the rule, written independently of the spec's pattern


def _system(directory: Path, name: str) -> Path:
    f = directory / "names.yaml"
    doc = {
        "name": "names",
        "contexts": {"main": {"type": "periodic", "rate": 20}},
        "components": {name: {"type": "ConstantSource"}},
    }
    f.write_text(yaml.safe_dump(doc, allow_unicode=True))
    return f


@pytest.mark.parametrize(
    "name", ["constructor", "toString", "__proto__", "LRFCapture_URG0", "a-b", "0x", "x" * MAX_NAME]
)
def test_instance_names_openrtm_accepts_are_accepted(tmp_path: Path, name: str) -> None:
    spec, _ = parse_system(_system(tmp_path, name))
    assert list(spec.components) == [name]


@pytest.mark.parametrize(
    "name",
    ["<img src=x onerror=alert(1)>", "</script>", "ロボット", "a.b", "a b", "-x", "", "x" * (MAX_NAME + 1), "a/b"],
)
def test_other_instance_names_are_refused_with_their_line(tmp_path: Path, name: str) -> None:
    f = _system(tmp_path, name)
    with pytest.raises(SourceError) as e:
        parse_system(f)
    assert str(e.value).startswith(f"{f}:") and "[key]" in str(e.value), str(e.value)  # file:line, the key


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.text(alphabet=st.sampled_from("aZ09_-.: <>/\"'ロé\t"), max_size=70))
def test_a_name_is_accepted_exactly_when_it_follows_the_rule(tmp_path: Path, name: str) -> None:
    try:
        spec, _ = parse_system(_system(tmp_path, name))
        accepted = list(spec.components) == [name]
    except SourceError:
        accepted = False
    assert accepted == bool(RULE.fullmatch(name))
