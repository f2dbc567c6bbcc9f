"""Issue 11 §4: rtshell's ``rtresurrect`` + ``rtstart`` accept the RTSProfile written by ``rtcpy export`` (not
rtcryo's) against a running rtcpy system: the file's connections are made again with their ids and properties,
its configuration sets restored with their active set, its components activated."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from ..conftest import require_corba
from .conftest import ROOT


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def export(system: Path, out: Path) -> str:
    p = subprocess.run([sys.executable, "-m", "rtcpy", "export", str(system), "-o", str(out)], capture_output=True,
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
