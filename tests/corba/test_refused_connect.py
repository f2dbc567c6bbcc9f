"""A refused connect on an rtcpy InPort (BC7 finding 6, s9_bad_connects): the profile it answers names no
InPortCdr (its servant was deactivated with the refusal), and a property value of thousands of characters
is not echoed whole into the log (its middle cut, the length said). A plain omniORB client on a real
``rtcpy run`` process."""

from __future__ import annotations

from typing import Any

import pytest

from ..conftest import require_corba
from .test_c6_remote import port_ref


@pytest.fixture(autouse=True)
def _corba() -> None:
    require_corba()


def connect(inp: Any, **props: str) -> tuple[Any, dict[str, str]]:
    """``connect`` on `inp` alone (rtcon's default properties and these); (return code, answered properties)."""
    from omniORB import any as oany

    from rtcpy.corba import stubs
    from rtcpy.corba.front import _nv

    base = {"dataport.interface_type": "corba_cdr", "dataport.dataflow_type": "push",
            "dataport.subscription_type": "flush", "dataport.data_type": "IDL:RTC/TimedDouble:1.0"}  # fmt: skip
    nv = [_nv(k, v) for k, v in {**base, **props}.items()]
    rc, cp = inp.connect(stubs.openrtm().RTC.ConnectorProfile("bad", "", [inp], nv))
    return rc, {x.name: oany.from_any(x.value) for x in cp.properties}


def test_a_refused_connect_names_no_servant_and_a_long_value_is_cut_in_the_log(
    running: Any, name_server: Any
) -> None:
    from rtcpy.corba import stubs

    r = running("refusedcon")
    inp = port_ref(name_server, "Recorder0", "inp")
    value = "9" * 5000
    rc, props = connect(inp, **{"dataport.buffer.length": value})
    assert rc == stubs.openrtm().RTC.BAD_PARAMETER
    assert not any(k.startswith("dataport.corba_cdr.inport_") for k in props), sorted(props)
    r.wait_for(r"connect Recorder0\.inp: .*characters cut")
    line = next(x for x in r.lines if "connect Recorder0.inp" in x)
    assert value not in line and len(line) < 1000 and "dataport.buffer.length" in line, line[:2000]
    rc, props = connect(inp)  # a good one still publishes its InPortCdr
    assert rc == stubs.openrtm().RTC.RTC_OK and props["dataport.corba_cdr.inport_ior"].startswith("IOR:")
