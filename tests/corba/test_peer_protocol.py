"""The peer's answers on the wire, call by call, against openrtm-wire.md: connect's return codes (§5.7), the
handshake's property keys (§5.5), put's return codes and the shared ring buffer (§6.4), pull (§6.6)."""

from __future__ import annotations

import re
from typing import Any

import pytest

from ..conftest import require_corba


@pytest.fixture(autouse=True)
def _corba(corba: Any) -> None:
    require_corba()


def _stubs() -> Any:
    from rtcpy.corba import stubs

    return stubs.openrtm()


def _props(**kv: str) -> list[Any]:
    from omniORB import CORBA

    s = _stubs()
    return [s.SDOPackage.NameValue(k.replace("__", "."), CORBA.Any(CORBA.TC_string, v)) for k, v in kv.items()]


def _text(props: list[Any], key: str) -> Any:
    for p in props:
        if p.name == key:
            return p.value.value()
    return None


PUSH = {"dataport__interface_type": "corba_cdr", "dataport__dataflow_type": "push",
        "dataport__subscription_type": "flush", "dataport__data_type": "IDL:RTC/TimedLong:1.0"}


def _connect(port: Any, ports: list[Any], connector_id: str = "", **props: str) -> tuple[Any, Any]:
    s = _stubs()
    return port.connect(s.RTC.ConnectorProfile("c", connector_id, ports, _props(**props)))


def test_connect_handshake_keys_and_uuid(peers: Any) -> None:
    s = _stubs()
    out, inp = peers("KeysA").ref().get_ports()[0], peers("KeysB").ref().get_ports()[1]
    rc, cp = _connect(out, [out, inp], **PUSH)
    assert rc == s.RTC.RTC_OK
    assert re.fullmatch(r"[0-9a-f]{8}-[0-9a-f]{4}-1[0-9a-f]{3}-[0-9a-f]{4}-[0-9a-f]{12}", cp.connector_id)  # uuid1
    keys = [p.name for p in cp.properties]
    assert keys[:4] == [k.replace("__", ".") for k in PUSH]  # the caller's keys first, in its order
    assert keys[4:] == ["dataport.serializer.cdr.endian", "dataport.outport.data_type", "dataport.inport.data_type",
                        "dataport.corba_cdr.inport_ior", "dataport.corba_cdr.inport_ref"]
    assert _text(cp.properties, "dataport.serializer.cdr.endian") == "little,big"
    assert _text(cp.properties, "dataport.corba_cdr.inport_ior").startswith("IOR:")
    # both ends store the same profile
    (theirs,) = inp.get_connector_profiles()
    assert theirs.connector_id == cp.connector_id and [p.name for p in theirs.properties] == keys


def test_connect_return_codes(peers: Any) -> None:
    RTC = _stubs().RTC
    out, inp = peers("CodesA").ref().get_ports()[0], peers("CodesB").ref().get_ports()[1]
    assert _connect(out, [out, inp], **{**PUSH, "dataport__interface_type": "foo"})[0] == RTC.BAD_PARAMETER
    no_flow = {k: v for k, v in PUSH.items() if k != "dataport__dataflow_type"}
    assert _connect(out, [out, inp], **no_flow)[0] == RTC.BAD_PARAMETER
    assert _connect(out, [out, inp], **{**PUSH, "dataport__subscription_type": "bogus"})[0] == RTC.RTC_ERROR
    assert _connect(out, [], **PUSH)[0] == RTC.BAD_PARAMETER
    assert out.get_connector_profiles() == [] and inp.get_connector_profiles() == []  # failures leave nothing
    rc, cp = _connect(out, [out, inp], "my-fixed-id", **PUSH)
    assert rc == RTC.RTC_OK and cp.connector_id == "my-fixed-id"  # a supplied id is kept (rtresurrect)
    assert _connect(out, [out, inp], "my-fixed-id", **PUSH)[0] == RTC.PRECONDITION_NOT_MET
    assert _connect(out, [out, inp], **PUSH)[0] == RTC.PRECONDITION_NOT_MET  # duplicate guard
    assert _connect(out, [out, inp], **PUSH, dataport__allow_dup_connection="YES")[0] == RTC.RTC_OK
    assert out.disconnect("nosuch") == RTC.BAD_PARAMETER and out.notify_disconnect("nosuch") == RTC.BAD_PARAMETER
    assert out.disconnect("my-fixed-id") == RTC.RTC_OK
    ids = [c.connector_id for c in out.get_connector_profiles()]
    assert [c.connector_id for c in inp.get_connector_profiles()] == ids
    assert out.get_connector_profile("nosuch").connector_id == ""


def test_inport_first_in_the_list_works_too(peers: Any) -> None:
    RTC = _stubs().RTC
    src, dst = peers("OrderA", "--activate"), peers("OrderB", "--activate")
    out, inp = src.ref().get_ports()[0], dst.ref().get_ports()[1]
    rc, _ = _connect(inp, [inp, out], **PUSH)
    assert rc == RTC.RTC_OK
    assert dst.wait_for("received", count=2)


def _sink(cp: Any) -> Any:
    """The InPortCdr a connector profile publishes."""
    from rtcpy.corba import orb

    ior = _text(cp.properties, "dataport.corba_cdr.inport_ior")
    return orb.orb().string_to_object(ior)._narrow(_stubs().OpenRTM.InPortCdr)


def test_put_codes_and_the_shared_ring_buffer(peers: Any) -> None:
    """An Inactive InPort does not read: with length 2 and do_nothing, put answers OK, OK, BUFFER_FULL; the
    payload is not checked; a later connector without buffer keys keeps the earlier policy (§6.4)."""
    s = _stubs()
    inp = peers("Buffer").ref().get_ports()[1]
    props = {**PUSH, "dataport__buffer__length": "2", "dataport__buffer__write__full_policy": "do_nothing"}
    rc, cp = inp.notify_connect(s.RTC.ConnectorProfile("c", "one", [inp], _props(**props)))
    assert rc == s.RTC.RTC_OK
    sink = _sink(cp)
    assert [sink.put(b"\x01\x02\x03") for _ in range(3)] == [
        s.OpenRTM.PORT_OK, s.OpenRTM.PORT_OK, s.OpenRTM.BUFFER_FULL,
    ]
    rc, cp2 = inp.notify_connect(s.RTC.ConnectorProfile("c", "two", [inp], _props(**PUSH)))
    sink2 = _sink(cp2)
    assert sink2.put(b"") == s.OpenRTM.BUFFER_FULL  # one buffer for all connectors, its policy persisted
    assert inp.disconnect("one") == s.RTC.RTC_OK
    from omniORB import CORBA

    with pytest.raises(CORBA.OBJECT_NOT_EXIST):  # the servant goes with its connector
        sink.put(b"")


def test_pull_get_raises_bad_param_without_new_data_as_openrtm(peers: Any) -> None:
    s = _stubs()
    from omniORB import CORBA

    from rtcpy.corba import orb

    out = peers("Pull").ref().get_ports()[0]  # Inactive: writes nothing
    rc, cp = out.notify_connect(
        s.RTC.ConnectorProfile("c", "p", [out], _props(**{**PUSH, "dataport__dataflow_type": "pull"}))
    )
    assert rc == s.RTC.RTC_OK
    assert _text(cp.properties, "dataport.corba_cdr.outport_ior").startswith("IOR:")
    source = orb.orb().string_to_object(_text(cp.properties, "dataport.corba_cdr.outport_ior"))
    with pytest.raises(CORBA.BAD_PARAM):
        source._narrow(s.OpenRTM.OutPortCdr).get()
    quiet = peers("PullEmpty", "--pull-empty", "buffer_empty").ref().get_ports()[0]
    rc, cp = quiet.notify_connect(
        s.RTC.ConnectorProfile("c", "p", [quiet], _props(**{**PUSH, "dataport__dataflow_type": "pull"}))
    )
    src2 = orb.orb().string_to_object(_text(cp.properties, "dataport.corba_cdr.outport_ior"))
    assert src2._narrow(s.OpenRTM.OutPortCdr).get() == (s.OpenRTM.BUFFER_EMPTY, b"")


def test_repository_ids_of_the_peer(peers: Any) -> None:
    comp = peers("Ids").ref()
    for repo_id in ("IDL:openrtm.aist.go.jp/OpenRTM/DataFlowComponent:1.0", "IDL:omg.org/RTC/RTObject:1.0",
                    "IDL:omg.org/RTC/LightweightRTObject:1.0", "IDL:org.omg/SDOPackage/SDO:1.0"):
        assert comp._is_a(repo_id)
    assert comp.get_owned_contexts()[0]._is_a("IDL:omg.org/RTC/ExecutionContextService:1.0")
    assert comp.get_ports()[0]._is_a("IDL:omg.org/RTC/PortService:1.0")
    assert comp.get_configuration()._is_a("IDL:org.omg/SDOPackage/Configuration:1.0")
