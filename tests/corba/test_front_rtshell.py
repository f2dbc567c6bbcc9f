"""rtcpy instances as RT-Components: a real ``rtcpy run`` of a system with a ``corba:`` section, registered on the
session's omniNames and driven by the real rtshell (rtls, rtcat, rtconf, rtact/rtdeact, rtcon/rtdis, rtexit);
re-registered when the naming service restarts; unbound at exit."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from .. import zygote
from ..conftest import free_port, require_corba
from .conftest import ROOT, pipeline_file


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def test_rtls_rtcat_show_instances_as_openrtm_components(running: Any, rtshell: Any, name_server: Any) -> None:
    running("corbals")
    ns = f"/{name_server.endpoint}"
    listing = rtshell("rtls", "-l", f"{ns}/").stdout
    for line in (r"Active\s+2/2\s+1/1\s+1/1\s+0/0\s+Scaler0\.rtc", r"Active\s+1/1\s+0/0\s+1/1\s+0/0\s+Source0\.rtc"):
        assert re.search(line, listing), listing
    cat = rtshell("rtcat", "-ll", f"{ns}/Scaler0.rtc").stdout
    assert "Scaler0.rtc  Active" in cat and "Type name      Scaler" in cat
    assert "Kind   Periodic" in cat and "Rate   20.0" in cat
    assert re.search(r"-DataInPort: inp\n(\s+.*\n)*?\s+dataport.data_type\s+IDL:RTC/TimedDouble:1.0", cat), cat
    assert f"Connected to  {ns}/Source0.rtc:out" in cat
    assert f"Connected to  {ns}/Recorder0.rtc:inp" in cat
    assert re.search(r"Name\s+Source0.out->Scaler0.inp", cat), cat  # GIOP strings are Latin-1: no arrow
    assert re.search(r"dataport.buffer.length\s+1\n", cat), cat  # the connector's own properties


def test_rtconf_lists_sets_enforces_bounds_and_activates(running: Any, rtshell: Any, name_server: Any) -> None:
    running("corbaconf")
    path = f"/{name_server.endpoint}/Scaler0.rtc"
    listing = rtshell("rtconf", path, "list").stdout
    assert listing.split() == ["+default*", "+double", "+negative"], listing
    hidden = rtshell("rtconf", path, "-a", "-l", "list").stdout
    assert "-__constraints__" in hidden and "slider.0.5" in hidden
    rtshell("rtconf", path, "set", "gain", "5")
    assert re.search(r"-default\*\n(\s+.*\n)*?\s+gain\s+5.0", rtshell("rtconf", path, "-l", "list").stdout)
    refused = rtshell("rtconf", path, "set", "gain", "50", check=False)
    assert refused.returncode != 0 and "-10<=x<=10" in refused.stderr, refused.stderr  # the bound named
    assert re.search(r"gain\s+5.0", rtshell("rtconf", path, "-l", "list").stdout)  # the old value kept
    rtshell("rtconf", path, "-s", "double", "act")
    assert rtshell("rtconf", path, "list").stdout.split() == ["+default", "+double*", "+negative"]
    assert rtshell("rtconf", path, "-s", "double", "get", "gain").stdout.strip() == "4.0"


def test_rtdeact_rtact_change_the_state(running: Any, rtshell: Any, name_server: Any) -> None:
    running("corbaact")
    path = f"/{name_server.endpoint}/Scaler0.rtc"
    rtshell("rtdeact", path)
    assert "Scaler0.rtc  Inactive" in rtshell("rtcat", path).stdout
    rtshell("rtdeact", path)  # not active: PRECONDITION_NOT_MET, which rtshell ignores (exit 0) as for OpenRTM
    rtshell("rtact", path)
    assert "Scaler0.rtc  Active" in rtshell("rtcat", path).stdout


def test_rtdis_and_rtcon_between_two_instances_of_one_process(running: Any, rtshell: Any, name_server: Any) -> None:
    running("corbacon")
    ns = f"/{name_server.endpoint}"
    rtshell("rtdis", f"{ns}/Scaler0.rtc:out", f"{ns}/Recorder0.rtc:inp")
    assert "Connected to" not in rtshell("rtcat", "-l", f"{ns}/Recorder0.rtc").stdout
    rtshell("rtcon", f"{ns}/Scaler0.rtc:out", f"{ns}/Recorder0.rtc:inp", "-p", "dataport.buffer.length=4",
            "-i", "my-fixed-id")
    cat = rtshell("rtcat", "-ll", f"{ns}/Recorder0.rtc:inp").stdout
    assert "my-fixed-id" in cat and re.search(r"dataport.buffer.length\s+4\n", cat), cat
    again = rtshell("rtcon", f"{ns}/Scaler0.rtc:out", f"{ns}/Recorder0.rtc:inp", check=False)
    assert again.returncode != 0 and "Precondition not met" in again.stderr + again.stdout


def test_rtexit_stops_the_system_and_unbinds_every_name(running: Any, rtshell: Any, name_server: Any) -> None:
    r = running("corbaexit")
    rtshell("rtexit", f"/{name_server.endpoint}/Scaler0.rtc")
    assert r.proc.wait(30) == 0
    assert "stopped (rtcpy exit)" in "".join(r.lines)
    assert rtshell("rtls", f"/{name_server.endpoint}/").stdout.split() == []


def test_names_come_back_when_the_naming_service_restarts(running: Any, rtshell: Any) -> None:
    from rtcpy.corba.nameserver import NameServer

    port = free_port()
    with NameServer(port):
        r = running("corbareg", f"127.0.0.1:{port}", ", 'naming.update.interval': 0.2")
    r.wait_for("name server .* unreachable")  # it went away: noticed by the periodic check
    with NameServer(port) as fresh:  # a fresh one: it knows no names
        r.wait_for(r"had gone from .*: bound again", count=3)
        listing = subprocess.run(
            [sys.executable, "-c", _RTLS, fresh.endpoint], capture_output=True, text=True, timeout=60, cwd=ROOT
        ).stdout
        assert sorted(listing.split()) == ["Recorder0.rtc", "Scaler0.rtc", "Source0.rtc"], listing
        r.stop()


_RTLS = (
    "import inspect, sys; inspect.getargspec = lambda f: inspect.getfullargspec(f)[:4]; "
    "import rtshell.rtls; sys.argv = ['rtls', '/' + sys.argv[1] + '/']; sys.exit(rtshell.rtls.main())"
)


def test_rtcpy_check_refuses_a_corba_system_on_the_virtual_clock(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """`rtcpy run` in its own process; `rtcpy check` through the command line's main() in this one (as
    tests/test_cli.py does: the same code, without an interpreter's start of ~0.5 s of CPU each)."""
    from rtcpy.cli import main

    f = pipeline_file(tmp_path, "corbacheck", "127.0.0.1:2809")
    p = subprocess.run(
        zygote.command("run", "--headless", "--duration", "1", "--clock", "virtual", str(f)),
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert p.returncode == 2, p.stderr
    assert "CORBA peers run on the real clock, so --clock virtual cannot be used" in p.stderr
    monkeypatch.chdir(ROOT)
    capsys.readouterr()
    assert main(["check", "--clock", "virtual", str(f)]) == 2
    assert "CORBA peers run on the real clock, so --clock virtual cannot be used" in capsys.readouterr().err
    assert main(["check", str(f)]) == 0, capsys.readouterr().err


def test_rtcryo_then_rtresurrect_and_rtstart_after_a_restart(
    tmp_path: Path, running: Any, rtshell: Any, name_server: Any
) -> None:
    ns = f"/{name_server.endpoint}"
    r = running("corbacryo", ids=True)  # connections with ids in the file: rtresurrect skips those that exist
    rtshell("rtdis", f"{ns}/Source0.rtc:out", f"{ns}/Scaler0.rtc:inp")
    rtshell("rtcon", f"{ns}/Source0.rtc:out", f"{ns}/Scaler0.rtc:inp", "-i", "made-by-rtcon",
            "-p", "dataport.buffer.length=3")
    rtshell("rtconf", f"{ns}/Scaler0.rtc", "set", "gain", "3")
    rtshell("rtconf", f"{ns}/Scaler0.rtc", "-s", "double", "act")
    saved = tmp_path / "saved.rtsys"
    rtshell("rtcryo", name_server.endpoint, "-o", str(saved))
    text = saved.read_text()
    assert 'rts:connectorId="made-by-rtcon"' in text and 'rts:activeConfigurationSet="double"' in text, text
    r.stop()
    r = running("corbacryo", ids=True)  # fresh: the file's connections, default active, gain 2
    rtshell("rtdis", f"{ns}/Source0.rtc:out", f"{ns}/Scaler0.rtc:inp")
    rtshell("rtdeact", f"{ns}/Scaler0.rtc")
    rtshell("rtresurrect", str(saved))
    rtshell("rtstart", str(saved))
    cat = rtshell("rtcat", "-ll", f"{ns}/Scaler0.rtc:inp").stdout
    assert "made-by-rtcon" in cat and re.search(r"dataport.buffer.length\s+3\n", cat), cat
    conf = rtshell("rtconf", f"{ns}/Scaler0.rtc", "-l", "list").stdout
    assert re.search(r"-default\n(\s+.*\n)*?\s+gain\s+3.0", conf) and "-double*" in conf, conf
    assert "Scaler0.rtc  Active" in rtshell("rtcat", f"{ns}/Scaler0.rtc").stdout


def test_an_endpoint_this_host_lacks_ends_the_run_with_one_line(tmp_path: Path) -> None:
    f = pipeline_file(tmp_path, "corbabadep", "127.0.0.1:1", ", endpoint: 192.0.2.1")  # TEST-NET-1: not ours
    p = subprocess.run(zygote.command("run", "--headless", str(f)), capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert p.returncode == 1 and "the CORBA front end could not start: INITIALIZE" in p.stderr, p.stderr
