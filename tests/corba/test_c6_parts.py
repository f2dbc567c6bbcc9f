"""The parts of corba_cdr connector halves in one process, on a real POA (issues 10 and 11, breaker BC4):

- two halves of one connector id on two ports each keep their own InPortCdr servant: closing one (a remake,
  an ``rtdis -i``) never deactivates the other's, and the closed one's servant is deactivated (it stayed
  active for ever, a leak);
- the puts a far InPortCdr refuses are counted in the sender's connector stats (`send_failed`) and logged
  once, not lost unseen;
- the data types of two ports compared as OpenRTM writes them (repository ids, bare names of older peers);
- a connector id names one connector of a system: ``rtcpy check`` refuses a second ``id:`` naming the first's
  file:line, and a connect with an id that another connector has is refused.
"""

from __future__ import annotations

import asyncio
import logging
import subprocess
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rtcpy import DataFlowComponent, InPort, OutPort
from rtcpy._ports.connector import Connector
from rtcpy._ports.ports import PortError
from rtcpy._ports.profile import ConnectorProfile
from rtcpy_idl import RTC

from .. import zygote
from ..conftest import require_corba
from .conftest import ROOT
from .test_cdr_transport import long_body, received, settle, transports_kept


class Reader(DataFlowComponent):
    inp = InPort(RTC.TimedLong)


class Writer(DataFlowComponent):
    out = OutPort(RTC.TimedLong)


def activated(servant: Any) -> Any:
    """`servant` active on the process's root POA and released as the CORBA front end releases it (deactivated
    with its connector); its InPortCdr object reference."""
    from rtcpy.corba import orb, stubs

    poa = orb.root_poa()
    oid = poa.activate_object(servant)
    servant.oid = oid
    servant.release = lambda: poa.deactivate_object(oid)
    return poa.id_to_reference(oid)._narrow(stubs.openrtm().OpenRTM.InPortCdr)


def in_half(component: Reader, connector_id: str) -> tuple[Connector, Any]:
    """On the running loop: a corba_cdr connector half into `component.inp` with this id, made as the
    handshake makes it (servant published under (port, id), then the half built); the servant's reference."""
    from rtcpy.corba import cdr_transport

    cdr_transport.register(asyncio.get_running_loop())
    servant = cdr_transport.make_inport_servant()
    ref = activated(servant)
    cdr_transport.TRANSPORT.servants[cdr_transport.key(component.inp.full_name, connector_id)] = servant
    conn = Connector(
        ConnectorProfile.from_properties({"dataport.interface_type": "corba_cdr"}),
        source="far.out",
        target=component.inp.full_name,
        connector_id=connector_id,
    )
    conn.inport = component.inp
    cdr_transport._build(conn, None, component.inp)
    component.inp._attach(conn)
    return conn, ref


def test_closing_one_of_two_halves_with_one_id_leaves_the_other_whole_and_releases_its_own() -> None:
    """Two readers, one connector id: closing the first's half (what a remake or ``rtdis -i`` does) popped the
    *second's* servant (keyed by id alone), whose writer then met OBJECT_NOT_EXIST, and left the first's
    servant active (a leak). Now each half has its own parts: the second still takes puts, the first's object
    is gone."""
    require_corba()
    with transports_kept():
        got = asyncio.run(_two_halves())
    assert got["first_gone"] and got["second"] == "PORT_OK" and got["values"] == [7], got
    assert got["left"] == [("Reader1.inp", "same")], got


async def _two_halves() -> dict[str, Any]:
    from omniORB import CORBA

    from rtcpy.corba import cdr_transport

    a, b = Reader("Reader0"), Reader("Reader1")
    conn_a, ref_a = in_half(a, "same")
    conn_b, ref_b = in_half(b, "same")
    conn_a.close()

    def after() -> tuple[bool, str]:
        try:
            gone = bool(ref_a._non_existent())
        except CORBA.Exception:
            gone = True
        return gone, str(ref_b.put(long_body(7)))

    first_gone, second = await asyncio.to_thread(after)
    await settle()
    left = sorted(cdr_transport.TRANSPORT.servants)
    values = [v for v in received(b.inp)]
    conn_b.close()
    return {"first_gone": first_gone, "second": second, "values": values, "left": left,
            "after_close": sorted(cdr_transport.TRANSPORT.servants)}  # fmt: skip


def test_puts_the_far_end_refuses_are_counted_in_the_senders_stats_and_logged_once(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """A writer's half pushing into an InPortCdr that answers PORT_ERROR (here one attached to no connector,
    as a half that is gone): each put was counted nowhere `rtcpy cat` shows (send_failed 0, refused 0). Now
    each is a `send_failed` of the connector, and the log says it once."""
    require_corba()
    with transports_kept(), caplog.at_level(logging.WARNING, logger="rtcpy.corba.cdr"):
        got = asyncio.run(_refused_puts(12))
    assert got["send_failed"] == 12 and got["written"] == 12, got
    lines = [r.getMessage() for r in caplog.records if "was answered PORT_ERROR" in r.getMessage()]
    assert len(lines) == 1 and "a put was answered PORT_ERROR" in lines[0], lines


async def _refused_puts(n: int) -> dict[str, Any]:
    from rtcpy.corba import cdr_transport

    cdr_transport.register(asyncio.get_running_loop())
    w = Writer("Writer0")
    ref = activated(cdr_transport.make_inport_servant())  # never attached: every put answers PORT_ERROR
    conn = Connector(
        ConnectorProfile.from_properties({"dataport.interface_type": "corba_cdr", "subscription": "flush"}),
        source=w.out.full_name,
        target="far.inp",
    )
    cdr_transport.TRANSPORT.pending_consumers[cdr_transport.key(w.out.full_name, conn.id)] = ref
    conn.outport = w.out
    cdr_transport._build(conn, w.out, None)
    w.out._attach(conn)
    for i in range(n):
        w.out.write(RTC.TimedLong(RTC.Time(1, 0), i))
    for _ in range(2000):  # counts, not time: until the sender thread has had every answer folded in
        if conn.stats.send_failed >= n:
            break
        await asyncio.sleep(0.005)
    stats = conn.stats
    conn.close()
    return {"send_failed": stats.send_failed, "written": stats.written}


@settings(deadline=None)  # the first example imports the CORBA front end
@given(module=st.sampled_from(["RTC", "IIS", "Mod::Sub"]), name=st.sampled_from(["TimedLong", "TimedPose2D"]))
def test_same_type_takes_every_spelling_of_one_type_and_no_other(module: str, name: str) -> None:
    require_corba()
    from rtcpy.corba.front import same_type

    repo = f"IDL:{module.replace('::', '/')}/{name}:1.0"
    assert same_type(repo, f"{module}::{name}") and same_type(repo, repo) and same_type(name, repo)
    other = "TimedVelocity2D" if name != "TimedVelocity2D" else "TimedLong"
    assert not same_type(repo, f"IDL:{module.replace('::', '/')}/{other}:1.0") and not same_type(repo, other)
    assert not same_type(repo, f"IDL:Other/{name}:1.0") and not same_type(repo, "") and not same_type("", "")


def test_rtcpy_check_refuses_two_connections_with_one_id_naming_the_first(tmp_path: Path) -> None:
    """breaker/dup_id_yaml.sh: the same ``id:`` on Source0 -> Scaler0 and Scaler0 -> Recorder0 passed check
    (the ports' own check sees only their connectors) and ``rtcpy dis ID`` then removed one of them."""
    file = _dup_pipeline(tmp_path)
    p = subprocess.run(zygote.command("check", str(file)), capture_output=True, text=True,
                       timeout=60, cwd=ROOT)  # fmt: skip
    assert p.returncode != 0
    assert f"{file}:16: connector id 'twice' is already the id of connection 1" in p.stderr, p.stderr
    assert f"(Source0.out -> Scaler0.inp, {file}:15)" in p.stderr, p.stderr


def _dup_pipeline(tmp_path: Path, ids: tuple[str, str] = ("twice", "twice")) -> Path:
    src = ROOT / "systems" / "examples"
    (tmp_path / "scaler.conf").write_text((src / "scaler.conf").read_text())
    text = (src / "pipeline.yaml").read_text()
    text = text.replace("to: Scaler0.inp}", f"to: Scaler0.inp, id: {ids[0]}}}")
    text = text.replace("buffer_length: 1}}", f"buffer_length: 1}}, id: {ids[1]}}}")
    file = tmp_path / "dup.yaml"
    file.write_text(text)
    return file


def test_a_connect_with_an_id_another_connector_has_is_refused_naming_it(tmp_path: Path) -> None:
    """``rtcpy con --id <existing id>`` (System.connect) between two other ports was accepted: two connectors of
    one id. Now refused, naming the connector that has it; the system's connectors are unchanged."""
    from rtcpy._system.build import load_system

    system = load_system(_dup_pipeline(tmp_path, ("first", "second")))
    system._connect_all()
    before = [c.id for c in system.connectors]
    with pytest.raises(PortError, match=r"connector id 'first' is already used by Source0.out -> Scaler0.inp"):
        system.connect("Source0.out", "Recorder0.inp", connector_id="first")
    assert [c.id for c in system.connectors] == before == ["first", "second"]
    made = system.connect("Source0.out", "Recorder0.inp", {"buffer_length": 1, "subscription": "new"},
                          connector_id="third")  # fmt: skip
    assert made.id == "third"


def test_a_truncated_body_says_how_many_bytes_are_left() -> None:
    """Cosmetic (BC4): 11 bytes as a TimedDouble said "need 8 bytes at offset 8, have 11" (11 is the whole
    length); it says what is left now."""
    from rtcpy import cdr

    with pytest.raises(cdr.CdrError, match=r"need 8 bytes at offset 8, 3 left of 11$"):
        cdr.decode(RTC.TimedDouble, bytes(11), "little")
