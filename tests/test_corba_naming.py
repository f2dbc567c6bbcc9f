"""OpenRTM's naming.formats and the address forms of the corba: section (no omniORB needed)."""

from __future__ import annotations

import os
import socket

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from rtcpy._system.spec import CorbaSpec
from rtcpy.corba import naming

FIELDS = {"instance_name": "Scaler0", "type_name": "Scaler", "version": "1.0", "vendor": "rtcpy", "category": "ex"}


def test_formats_substitute_as_openrtm() -> None:
    assert naming.names("%n.rtc", FIELDS) == [[("Scaler0", "rtc")]]
    host = socket.gethostname()
    assert naming.names("%h.host_cxt/%n.rtc", FIELDS) == [[(host, "host_cxt"), ("Scaler0", "rtc")]]
    assert naming.expand("%t-%m-%v-%V-%c-%%-%p", FIELDS) == f"Scaler-Scaler-1.0-rtcpy-ex-%-{os.getpid()}"
    os.environ["RTCPY_TEST_CXT"] = "lab"
    assert naming.expand("$(RTCPY_TEST_CXT)/${RTCPY_TEST_CXT}", FIELDS) == "lab/lab"
    assert naming.names("%n.rtc, x/%n.rtc", FIELDS) == [[("Scaler0", "rtc")], [("x", ""), ("Scaler0", "rtc")]]


def test_a_component_splits_at_its_last_dot() -> None:
    assert naming.to_name("a.b.c/d") == [("a.b", "c"), ("d", "")]
    with pytest.raises(ValueError, match="empty name"):
        naming.to_name("//")
    with pytest.raises(ValueError, match="longer than 256"):
        naming.expand("x" * 257, FIELDS)


@given(st.lists(st.tuples(st.text("abcXYZ09_.", min_size=1, max_size=8), st.text("abc", max_size=4)), min_size=1))
def test_to_name_inverts_the_path(parts: list[tuple[str, str]]) -> None:
    assume(all(k or "." not in i for i, k in parts))  # "a.b" with kind "" reads as id "a", kind "b" (OpenRTM's too)
    path = "/".join(f"{i}.{k}" if k else i for i, k in parts)
    got = naming.to_name(path)
    assert "/".join(f"{i}.{k}" if k else i for i, k in got) == path


def test_addresses() -> None:
    assert naming.corbaloc("127.0.0.1") == "corbaloc::127.0.0.1:2809/NameService"
    assert naming.corbaloc("10.0.0.2:28090") == "corbaloc::10.0.0.2:28090/NameService"
    assert naming.corbaloc("[::1]:5") == "corbaloc::[::1]:5/NameService"
    assert naming.endpoint("127.0.0.1") == "giop:tcp:127.0.0.1:"
    assert naming.endpoint("10.0.0.1:2810") == "giop:tcp:10.0.0.1:2810"
    for bad in ("", "a b", "h:0", "h:99999", "h:x"):
        with pytest.raises(ValueError):
            naming.corbaloc(bad)
    with pytest.raises(ValueError, match="bad port"):
        naming.endpoint("h:70000")


def test_corba_section_takes_rtc_conf_names_and_is_loopback_by_default() -> None:
    default = CorbaSpec()
    assert default.nameservers == ["127.0.0.1:2809"] and default.endpoint == "127.0.0.1"
    conf = CorbaSpec.model_validate({"corba.nameservers": ["h:1"], "corba.endpoints": "h", "naming.formats": "%n"})
    assert (conf.nameservers, conf.endpoint, conf.naming_format) == (["h:1"], "h", "%n")
    with pytest.raises(ValueError, match="naming.update.interval"):
        CorbaSpec.model_validate({"naming.update.interval": 0})


_PART = st.text(st.characters(blacklist_characters="/.", blacklist_categories=("Cs",)), min_size=1, max_size=8)


@given(st.lists(st.tuples(_PART | st.builds(lambda a, b: f"{a}.{b}", _PART, _PART), _PART | st.just("")),
                min_size=1, max_size=4).filter(lambda n: all(k or "." not in i for i, k in n)))  # fmt: skip
def test_to_path_is_the_inverse_of_to_name(name: list[tuple[str, str]]) -> None:
    """Every name whose ids carry no ``/`` (and, with an empty kind, no ``.``: ``a.b`` reads as id a, kind b)
    comes back from its path; the front end, `rtcpy call` and `rtcpy export` all write paths with it."""
    path = naming.to_path(name)
    assert naming.to_name(path) == name and naming.to_path(naming.to_name(path)) == path


def test_the_identity_is_what_giop_carries() -> None:
    """The servants show vendor / category / version through omniORB (ISO-8859-1) and `rtcpy export` writes
    them into the component id: one `identity` for both, with characters outside ISO-8859-1 replaced, so
    rtresurrect's id check agrees with what the running component says."""

    class Odd:
        vendor = "Mötör→Lab 日本"
        category = "naïve"
        version = "2.0"

    assert naming.identity(Odd) == {"vendor": "Mötör->Lab ??", "category": "naïve", "version": "2.0"}
    assert naming.identity(object) == naming.DEFAULT_IDENTITY
