"""``rtcpy call /HOST:PORT/PATH/INSTANCE.rtc:PORT METHOD ARGS...``: a provided service port called over CORBA.

The target is an rtshell path on a naming service: a component of another rtcpy system (any host), or an
OpenRTM-aist one. An RT-Component does not hand out its provided objects: a consumer gets one by connecting
(openrtm-wire.md §7). So this does what a consumer port does, for one call:

1. resolve ``PATH/INSTANCE.rtc`` on the name server at ``HOST:PORT`` (2809 if none), narrow to RTObject;
2. pick the port (``PortProfile.name`` is ``INSTANCE.PORT``, or ``PORT``) and its PROVIDED interface;
3. ``connect`` a connector with that port alone: the provider publishes ``port.<type>.<instance>`` (the IOR);
4. narrow it with the interface's stub (rtcpy_idl's IDL, compiled by omniidl at first use) and call METHOD;
5. ``disconnect`` (always, even when the call failed; a connector the far port keeps is said, with the
   ``rtdis`` command that removes it).

Without METHOD it lists the operations. Arguments are JSON values where they parse (as the local verb);
omniORB checks their number and types against the IDL. Every CORBA call is bounded by omniORB's call timeout
(`CALL_TIMEOUT_MS`, connecting included), and the first that fails ends the command: a name server or host
that does not answer ends it within one bound (5 s), naming the step (resolve on HOST:PORT, connect to the
port, the call). The result is printed as JSON (structs as objects, enums as their names).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable
from typing import Any

from .._front.targets import is_corba_path  # the CLI's rule, in the CLI's light module
from . import lookup, naming, orb, stubs
from ._omniorb import omniorb

__all__ = ["CALL_TIMEOUT_MS", "CallError", "call", "is_corba_path", "parse_path"]

CALL_TIMEOUT_MS = 5000  # [ms] omniORB's bound on each CORBA call made here (resolve, connect, the call itself)
MAX_PATH = 1024  # characters of a path


class CallError(Exception):
    """The call could not be made: the one line says why (no such name, port, interface or operation, ...)."""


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


def call(target: str, method: str | None, args: list[Any], *, timeout_ms: int = CALL_TIMEOUT_MS,
         warn: Callable[[str], None] | None = None) -> Any:  # fmt: skip
    """The result of METHOD(*args) on the provided port at `target` (module docstring); without `method`,
    ``{"port", "type", "operations"}``. Every CORBA call of the process is bounded by `timeout_ms` [ms] from
    then on (connecting included): a host that does not answer ends the command after one bound. A
    CallError names the step that failed and what the CORBA exception means; a connector that could not be
    removed afterwards is said through `warn` (stderr by default)."""
    if not 1 <= timeout_ms <= 600_000:
        raise ValueError(f"timeout_ms must be within [1, 600000] ms, got {timeout_ms}")
    server, name, port_name = parse_path(target)
    where = f"{naming.to_path(name)}:{port_name}"
    the_orb = orb.orb()
    # the process's default, whatever options its ORB was made with (omniORB's per-thread timeouts need an ORB
    # option, supportPerThreadTimeOut, that an ORB made earlier may lack); `rtcpy call` is a process of its own
    omniorb().setClientCallTimeout(timeout_ms)
    CORBA = omniorb().CORBA
    step = f"resolve {naming.to_path(name)} on {server}"
    try:
        port, type_name = _provided_port(the_orb, server, name, port_name)
        cls = _objref_class(type_name)
        ops = _operations(cls)
        if not method:
            return {"port": port_name, "type": type_name, "operations": ops}
        if method not in ops:
            raise CallError(f"{type_name} has no operation {method!r}; operations: {', '.join(ops)}")
        step = f"connect to the port {where}"
        cp, obj = _connect(port, type_name, cls)
        try:
            step = f"the call {type_name}.{method}"
            return _invoke(obj, type_name, method, args)
        finally:
            _disconnect(port, cp.connector_id, f"/{server}/{where}", warn or _warn)
    except CORBA.Exception as e:
        raise CallError(f"{target}: {step} failed: {_why(e, timeout_ms)}") from None


def _warn(text: str) -> None:
    print(f"rtcpy call: warning: {text}", file=sys.stderr)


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


def _connect(port: Any, type_name: str, cls: Any) -> tuple[Any, Any]:
    """A connector with the port alone (§7): the provider publishes ``port.<type>.<instance>``; that object,
    narrowed with the interface's stub, and the connector profile (to disconnect it)."""
    m = stubs.openrtm()
    rc, cp = port.connect(m.RTC.ConnectorProfile("rtcpy call", "", [port], []))
    if rc != m.RTC.RTC_OK:
        raise CallError(f"connect to the port answered {rc}")
    props = {str(p.name): p.value.value() for p in cp.properties}
    iors = [v for k, v in props.items() if k.startswith(f"port.{type_name}.") and isinstance(v, str)]
    target = orb.orb().string_to_object(iors[0])._narrow(cls) if iors else None
    if target is None:
        with contextlib.suppress(omniorb().CORBA.Exception):
            port.disconnect(cp.connector_id)
        raise CallError(f"the port published no port.{type_name}.* object reference of a {type_name}")
    return cp, target


def _invoke(target: Any, type_name: str, method: str, args: list[Any]) -> Any:
    try:
        result = getattr(target, method)(*args)
    except (TypeError, omniorb().CORBA.BAD_PARAM) as e:  # omniORB checks count and types against the IDL
        raise CallError(f"{type_name}.{method}{tuple(args)!r}: {e}") from None
    return _jsonable(result)


def _disconnect(port: Any, connector_id: str, path: str, warn: Callable[[str], None]) -> None:
    """Remove the call's connector; if the far port keeps it (no answer, or a refusal), say how to remove it."""
    m = stubs.openrtm()
    try:
        rc = port.disconnect(connector_id)
        why = "" if rc == m.RTC.RTC_OK else f"it answered {rc}"
    except omniorb().CORBA.Exception as e:
        why = _why(e)
    if why:
        warn(f"could not disconnect connector {connector_id} from {path} ({why}): it may stay on the far port; "
             f"remove it with `rtdis -i {connector_id} {path}`")  # fmt: skip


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


_MEANING = {
    "TRANSIENT": "no answer: nothing listens at that address, or the process behind it is busy or gone",
    "TIMEOUT": "no answer within {ms} ms (the host is unreachable or the server hangs)",
    "COMM_FAILURE": "the connection failed or broke (no route to the host, or the peer closed it)",
    "OBJECT_NOT_EXIST": "the object is gone (its process restarted), or the component is not ACTIVE",
    "INV_OBJREF": "the object reference is not usable from here",
}


def _why(e: BaseException, timeout_ms: int = CALL_TIMEOUT_MS) -> str:
    """A CORBA exception as a reader needs it: what it means, then its name and minor code."""
    name = type(e).__name__
    code = name
    if hasattr(e, "minor"):
        detail = omniorb().minorCodeToString(e)  # e.g. TRANSIENT_ConnectFailed, or None
        code = f"{detail or name}, minor {e.minor:#x}"
    meaning = _MEANING.get(name)
    return f"{meaning.format(ms=timeout_ms)} ({code})" if meaning else code
