"""``rtcpy call /HOST:PORT/PATH/INSTANCE.rtc:PORT METHOD ARGS...``: a provided service port called over CORBA.

The target is an rtshell path on a naming service: a component of another rtcpy system (any host), or an
OpenRTM-aist one. An RT-Component does not hand out its provided objects: a consumer gets one by connecting
(openrtm-wire.md §7). So this does what a consumer port does, for one call:

1. resolve ``PATH/INSTANCE.rtc`` on the name server at ``HOST:PORT`` (2809 if none), narrow to RTObject;
2. pick the port (``PortProfile.name`` is ``INSTANCE.PORT``, or ``PORT``) and its PROVIDED interface;
3. ``connect`` a connector with that port alone: the provider publishes ``port.<type>.<instance>`` (the IOR);
4. narrow it with the interface's stub (rtcpy_idl's IDL, compiled by omniidl at first use) and call METHOD;
5. ``disconnect`` (always, even when the call failed).

Without METHOD it lists the operations. Arguments are JSON values where they parse (as the local verb);
omniORB checks their number and types against the IDL. Every CORBA call is bounded by omniORB's call timeout
(`CALL_TIMEOUT_MS`). The result is printed as JSON (structs as objects, enums as their names).
"""

from __future__ import annotations

import contextlib
from typing import Any

from . import lookup, naming, orb, stubs
from ._omniorb import omniorb

__all__ = ["CALL_TIMEOUT_MS", "CallError", "call", "is_corba_path", "parse_path"]

CALL_TIMEOUT_MS = 5000  # [ms] omniORB's bound on each CORBA call made here (resolve, connect, the call itself)
MAX_PATH = 1024  # characters of a path


class CallError(Exception):
    """The call could not be made: the one line says why (no such name, port, interface or operation, ...)."""


def is_corba_path(target: str) -> bool:
    """An rtshell path (``/HOST:PORT/…/INSTANCE.rtc:PORT``) rather than an instance of a local system."""
    return target.startswith("/")


def parse_path(target: str) -> tuple[str, list[tuple[str, str]], str]:
    """``/127.0.0.1:2809/sensor/LRFCapture_URG0.rtc:LRF`` → (``127.0.0.1:2809``, the name
    ``[("sensor", ""), ("LRFCapture_URG0", "rtc")]``, ``LRF``). Raises CallError naming the expected form."""
    form = "/HOST[:PORT]/[CONTEXT/...]INSTANCE.rtc:PORT"
    if len(target) > MAX_PATH:
        raise CallError(f"a path longer than {MAX_PATH} characters")
    parts = [p for p in target.split("/") if p]
    if len(parts) < 2 or ":" not in parts[-1]:
        raise CallError(f"{target!r} is not {form}")
    leaf, _, port = parts[-1].rpartition(":")
    if not leaf or not port:
        raise CallError(f"{target!r} is not {form}")
    try:
        naming.corbaloc(parts[0])
    except ValueError as e:
        raise CallError(str(e)) from None
    return parts[0], naming.to_name("/".join([*parts[1:-1], leaf])), port


def call(target: str, method: str | None, args: list[Any]) -> Any:
    """The result of METHOD(*args) on the provided port at `target` (module docstring); without `method`,
    ``{"port", "type", "operations"}``."""
    server, name, port_name = parse_path(target)
    the_orb = orb.orb(["-ORBclientCallTimeOutPeriod", str(CALL_TIMEOUT_MS)])
    CORBA = omniorb().CORBA
    try:
        port, type_name = _provided_port(the_orb, server, name, port_name)
        cls = _objref_class(type_name)
        ops = _operations(cls)
        if not method:
            return {"port": port_name, "type": type_name, "operations": ops}
        if method not in ops:
            raise CallError(f"{type_name} has no operation {method!r}; operations: {', '.join(ops)}")
        return _call_connected(port, type_name, cls, method, args)
    except CORBA.Exception as e:
        raise CallError(f"{target}: {_why(e)}") from None


def _provided_port(the_orb: Any, server: str, name: list[tuple[str, str]], port_name: str) -> tuple[Any, str]:
    """The port (`lookup.find_port`) and the type name of the interface it provides."""
    import CosNaming

    root = the_orb.string_to_object(naming.corbaloc(server))._narrow(CosNaming.NamingContext)
    try:
        port, profile = lookup.find_port(root, name, port_name)
    except lookup.NotBound as e:
        raise CallError(f"{e} on {server}") from None
    except lookup.NoPort as e:
        raise CallError(str(e)) from None
    provided = [i for i in profile.interfaces if i.polarity == stubs.openrtm().RTC.PROVIDED]
    if not provided:
        raise CallError(f"{naming.to_path(name)}:{port_name} provides no interface (a data port, or a consumer)")
    return port, str(provided[0].type_name)


def _objref_class(type_name: str) -> Any:
    stubs.ours()
    repo = f"IDL:{type_name.replace('::', '/')}:1.0"
    cls = omniorb().objrefMapping.get(repo)
    if cls is None:
        raise CallError(f"no IDL of {type_name} ({repo}) among rtcpy_idl's: it cannot be called from here")
    return cls


def _operations(cls: Any) -> list[str]:
    """The interface's operations, from its stub (omniORB's objref class: one method per operation)."""
    CORBA = omniorb().CORBA
    own = {n for n in dir(cls) if not n.startswith("_") and callable(getattr(cls, n))}
    return sorted(own - set(dir(CORBA.Object)))


def _call_connected(port: Any, type_name: str, cls: Any, method: str, args: list[Any]) -> Any:
    m = stubs.openrtm()
    cp = m.RTC.ConnectorProfile("rtcpy call", "", [port], [])
    rc, cp = port.connect(cp)
    if rc != m.RTC.RTC_OK:
        raise CallError(f"connect to the port answered {rc}")
    try:
        props = {str(p.name): p.value.value() for p in cp.properties}
        iors = [v for k, v in props.items() if k.startswith(f"port.{type_name}.") and isinstance(v, str)]
        if not iors:
            raise CallError(f"the port published no port.{type_name}.* object reference")
        target = orb.orb().string_to_object(iors[0])._narrow(cls)
        if target is None:
            raise CallError(f"the published object is not a {type_name}")
        try:
            result = getattr(target, method)(*args)
        except (TypeError, omniorb().CORBA.BAD_PARAM) as e:  # omniORB checks count and types against the IDL
            raise CallError(f"{type_name}.{method}{tuple(args)!r}: {e}") from None
        return _jsonable(result)
    finally:
        with contextlib.suppress(Exception):
            port.disconnect(cp.connector_id)


def _jsonable(v: Any) -> Any:
    """omniORB's Python mapping as JSON values: structs as objects, enums by name, octets as a list."""
    if isinstance(v, bool | int | float | str) or v is None:
        return v
    if isinstance(v, bytes):
        return list(v)
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, omniorb().EnumItem):
        return str(v)
    if hasattr(v, "__dict__"):
        return {k: _jsonable(x) for k, x in vars(v).items() if not k.startswith("_")}
    return str(v)


def _why(e: BaseException) -> str:
    return type(e).__name__ + (f" (minor {e.minor:#x})" if hasattr(e, "minor") else "")
