"""The corba: section and connections with an end in another process, as `rtcpy check` sees them (no omniORB)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from rtcpy.cli import main

from .conftest import ROOT

BASE = """
name: remote
contexts: {main: {type: periodic, rate: 20}}
components:
  Scaler0: {type: Scaler}
"""


@dataclass
class Checked:
    returncode: int
    stderr: str


@pytest.fixture
def check(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]):
    """`rtcpy check [EXTRA] FILE` of BASE + text, run from the repository: the command line's own main() in this
    process (what `python -m rtcpy` calls), its exit code and what it wrote to stderr. In this process rather
    than a new interpreter each: ten checks cost ~5 s of CPU as processes (tests/test_cli.py calls main() the
    same way); the file is fresh each time, so nothing of an earlier check is reused."""
    monkeypatch.chdir(ROOT)

    def run(tmp_path: Path, text: str, *extra: str) -> Checked:
        f = tmp_path / "s.yaml"
        f.write_text(BASE + text)
        capsys.readouterr()
        code = main(["check", *extra, str(f)])
        return Checked(code, capsys.readouterr().err)

    return run


def test_a_remote_end_is_accepted_with_a_corba_section(tmp_path: Path, check) -> None:
    ok = check(tmp_path, "corba: {}\nconnections:\n  - {from: sensor/Src0.out, to: Scaler0.inp}\n")
    assert ok.returncode == 0, ok.stderr


def test_remote_connections_are_refused_where_they_cannot_work(tmp_path: Path, check) -> None:
    no_corba = check(tmp_path, "connections:\n  - {from: sensor/Src0.out, to: Scaler0.inp}\n")
    assert no_corba.returncode == 2 and "reaches another process: add a corba: section" in no_corba.stderr
    both = check(tmp_path, "corba: {}\nconnections:\n  - {from: a/X0.out, to: b/Y0.inp}\n")
    assert both.returncode == 2 and "one end must be a port of this system" in both.stderr
    bad_local = check(tmp_path, "corba: {}\nconnections:\n  - {from: a/X0.out, to: Scaler0.nosuch}\n")
    assert bad_local.returncode == 2 and "no such port" in bad_local.stderr
    virtual = check(tmp_path, "corba: {}\n", "--clock", "virtual")
    assert virtual.returncode == 2 and "CORBA peers run on the real clock" in virtual.stderr


def test_an_unknown_code_set_of_a_declared_link_is_refused_at_check(tmp_path: Path, check) -> None:
    """A reviewer's case: `dataport.serializer.cdr.codeset: EBCDIC` on a declared cross-process link passed
    `rtcpy check` and was refused only when the link was made; the connector profile refuses it, with its line."""
    props = "properties: {dataport.serializer.cdr.codeset: %s}"
    bad = check(tmp_path, "corba: {}\nconnections:\n  - {from: Scaler0.out, to: b/Y0.inp, %s}\n" % (props % "EBCDIC"))
    assert bad.returncode == 2, bad.stderr
    assert "not a code set rtcpy speaks (ISO-8859-1, UTF-8)" in bad.stderr and ":" in bad.stderr.split("EBCDIC")[0]
    good = check(tmp_path, "corba: {}\nconnections:\n  - {from: Scaler0.out, to: b/Y0.inp, %s}\n" % (props % "UTF-8"))
    assert good.returncode == 0, good.stderr


def test_a_corba_cdr_connection_needs_the_real_clock_too(tmp_path: Path, check) -> None:
    text = "connections:\n  - {from: Scaler0.out, to: Scaler0.inp, properties: {dataport.interface_type: corba_cdr}}\n"
    p = check(tmp_path, text, "--clock", "virtual")
    assert p.returncode == 2 and "is a corba_cdr connector; CORBA connectors run on the real clock" in p.stderr


def test_remote_service_connections_are_checked_like_data_ones(tmp_path: Path, check) -> None:
    ok = check(tmp_path, "corba: {}\nservices:\n  - {provider: sensor/LRFCapture_URG0.LRF, consumer: Scaler0.nosuch}\n")
    assert ok.returncode == 2 and "no such port" in ok.stderr
    both = check(tmp_path, "corba: {}\nservices:\n  - {provider: a/X0.LRF, consumer: b/Y0.LRF}\n")
    assert both.returncode == 2 and "one end must be a port of this system" in both.stderr
    no_corba = check(tmp_path, "services:\n  - {provider: a/X0.LRF, consumer: Scaler0.LRF}\n")
    assert no_corba.returncode == 2 and "add a corba: section" in no_corba.stderr
