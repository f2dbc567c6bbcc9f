"""A port of an RT-Component on a naming service, found the one way: resolve the name, narrow the object to
``RTC::RTObject``, pick the port whose ``PortProfile.name`` is ``INSTANCE.PORT`` (OpenRTM's form) or ``PORT``.

`rtcpy call` and the CORBA front end's cross-process connections both use `find_port`; every call it makes is
bounded by the ORB's call timeout (the caller's ``-ORBclientCallTimeOutPeriod``).
"""

from __future__ import annotations

from typing import Any

from . import naming, stubs

__all__ = ["NoPort", "NotBound", "cos_name", "find_port", "resolve"]


class NotBound(LookupError):
    """The name is not bound on that name server, or not to an RT-Component."""


class NoPort(LookupError):
    """The component has no port of that name (the message lists the ports it has)."""


def cos_name(name: list[tuple[str, str]]) -> list[Any]:
    """``[("a", "host_cxt"), ...]`` as CosNaming name components."""
    import CosNaming

    return [CosNaming.NameComponent(i, k) for i, k in name]


def resolve(root: Any, name: list[tuple[str, str]]) -> Any:
    """The object bound to `name` under the naming context `root`, or None (not bound, or a context on the way
    missing). Other CORBA exceptions (TRANSIENT, TIMEOUT) pass to the caller."""
    import CosNaming

    try:
        return root.resolve(cos_name(name))
    except (CosNaming.NamingContext.NotFound, CosNaming.NamingContext.CannotProceed):
        return None


def find_port(root: Any, name: list[tuple[str, str]], port_name: str) -> tuple[Any, Any]:
    """The PortService named `port_name` of the RT-Component bound to `name`, and its PortProfile.

    Raises NotBound or NoPort with a one-line message; CORBA exceptions pass to the caller."""
    path = naming.to_path(name)
    obj = resolve(root, name)
    if obj is None:
        raise NotBound(f"{path} is not bound")
    comp = obj._narrow(stubs.openrtm().RTC.RTObject)
    if comp is None:
        raise NotBound(f"{path} is not an RT-Component")
    instance = name[-1][0]
    seen = []
    for port in comp.get_ports():
        profile = port.get_port_profile()
        short = str(profile.name).removeprefix(f"{instance}.")
        if short == port_name:
            return port, profile
        seen.append(short)
    raise NoPort(f"{path} has no port {port_name!r}; ports: {', '.join(seen) or 'none'}")
