"""`rtcpy import` of a profile whose context rate is no rate (negative, zero-crossing, inf): the value is named
at its line, not used, and the import ends with exit code 1 (issue 11's breaker: `rts:rate="-1e9"` gave a
1000 Hz context and exit 0, saying "no rate anywhere")."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from rtcpy.openrtm.cli import main as openrtm_cli
from rtcpy.openrtm.importer import import_system

from .conftest import ROOT

LEGACY = ROOT / "examples" / "legacy_avoid"


@pytest.mark.parametrize("bad", ["-1e9", "inf", "1e12"])
def test_a_rate_that_is_no_rate_is_named_and_not_used(tmp_path: Path, bad: str, capsys) -> None:
    text = (LEGACY / "avoid.xml").read_text()
    profile = tmp_path / "avoid.xml"
    profile.write_text(re.sub(r'rts:rate="[^"]*"', f'rts:rate="{bad}"', text, count=1))
    (tmp_path / "systems").mkdir()
    (tmp_path / "configs").symlink_to(ROOT / "configs")
    result = import_system(profile, rtc_confs=[LEGACY / "rtc.conf"], output=tmp_path / "systems" / "x.yaml",
                           legacy_dirs=[LEGACY])  # fmt: skip
    refused = [n for n in result.notes if "is not a rate" in n.what]
    assert len(refused) == 1 and refused[0].left_out and refused[0].where.startswith("avoid.xml:")
    assert all(0 < c.rate <= 10_000 for c in result.spec.contexts.values() if c.rate is not None)
    out = tmp_path / "systems" / "y.yaml"
    code = openrtm_cli(["import", str(profile), "--rtc-conf", str(LEGACY / "rtc.conf"), "-o", str(out),
                        "--legacy-dir", str(LEGACY)])  # fmt: skip
    assert code == 1 and "is not a rate" in capsys.readouterr().out
