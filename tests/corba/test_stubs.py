"""rtcpy.corba.stubs and orb: OpenRTM's stubs are rtctree's, ours are generated at first use and work on the
wire (an LRFInfo servant called from another process), the ORB is one per process."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from ..conftest import require_corba

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def test_openrtm_stubs_are_rtctrees_with_openrtms_ids(corba: Any) -> None:
    import rtctree.rtc.RTC

    from rtcpy.corba import stubs

    s = stubs.openrtm()
    assert s.RTC is rtctree.rtc.RTC  # one set of classes per repository id in a process
    assert s.OpenRTM.InPortCdr._NP_RepositoryId == "IDL:OpenRTM/InPortCdr:1.0"  # no prefix (§1.1)
    assert s.OpenRTM.DataFlowComponent._NP_RepositoryId == "IDL:openrtm.aist.go.jp/OpenRTM/DataFlowComponent:1.0"
    assert s.SDOPackage.Configuration._NP_RepositoryId == "IDL:org.omg/SDOPackage/Configuration:1.0"
    assert stubs.stub_class("IDL:RTC/TimedLong:1.0") is s.RTC.TimedLong


GENERATE = """
import os
from rtcpy.corba import stubs
ours = stubs.ours()
print(*(c._NP_RepositoryId for c in (ours.IIS.TimedVelocity2D, ours.RTC.TimedObstacles, ours.LRFInfo)))
print(sorted(os.listdir(os.environ["TMPDIR"])))
"""


def test_our_stubs_are_generated_at_first_use_leaving_no_files(tmp_path: Path) -> None:
    env = dict(os.environ, TMPDIR=str(tmp_path))
    proc = subprocess.run(
        [sys.executable, "-c", GENERATE], capture_output=True, text=True, timeout=60, cwd=ROOT, env=env
    )
    assert proc.returncode == 0, proc.stderr
    ids, left = proc.stdout.splitlines()
    assert ids.split() == ["IDL:IIS/TimedVelocity2D:1.0", "IDL:RTC/TimedObstacles:1.0", "IDL:LRFInfo:1.0"]
    assert left == "[]"  # the generated files were in a private directory, removed after import


def test_unknown_repository_ids_are_named(corba: Any) -> None:
    from rtcpy.corba import stubs

    with pytest.raises(KeyError, match="no CORBA stub declares the struct 'IDL:RTC/Nothing:1.0'"):
        stubs.stub_class("IDL:RTC/Nothing:1.0")


CLIENT = """
import sys
from rtcpy.corba import orb, stubs
ref = orb.orb().string_to_object(sys.argv[1])._narrow(stubs.ours().LRFInfo)
print(ref.getTotalScanPoints(), ref.getResolution(), ref.getOffsetFOV())
"""


def test_a_service_of_our_idl_answers_another_process(corba: Any) -> None:
    """LRFInfo from idl_types/idl/LRFInfo.idl, served here, called from a second process."""
    from rtcpy.corba import orb, stubs

    class LRF(stubs.ours().LRFInfo__POA):  # type: ignore[name-defined,misc]
        def getTotalScanPoints(self) -> int:
            return 1081

        def getResolution(self) -> float:
            return 0.25

        def getOffsetFOV(self) -> float:
            return -2.25

    poa = orb.root_poa()
    oid = poa.activate_object(LRF())
    try:
        ior = orb.orb().object_to_string(poa.id_to_reference(oid))
        proc = subprocess.run([sys.executable, "-c", CLIENT, ior], capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert proc.returncode == 0, proc.stderr
        assert proc.stdout.split() == ["1081", "0.25", "-2.25"]
    finally:
        poa.deactivate_object(oid)


ORB_LIFE = """
from rtcpy.corba import orb
first = orb.orb()
assert orb.orb() is first
try:
    orb.orb(["-ORBtraceLevel", "1"])
except RuntimeError as e:
    print("REFUSED", e)
orb.shutdown()
print("NEW", orb.orb() is not first)
orb.shutdown()
"""


def test_one_orb_per_process_and_its_options_fixed() -> None:
    proc = subprocess.run([sys.executable, "-c", ORB_LIFE], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "REFUSED the ORB of this process was initialised with -ORBendPoint giop:tcp:127.0.0.1:" in proc.stdout
    assert "NEW True" in proc.stdout
