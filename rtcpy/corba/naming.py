"""Where an instance is bound on a naming service: OpenRTM's ``naming.formats`` (openrtm-wire.md §2.1).

Pure text handling, no omniORB: `names(format, fields)` gives the bindings of one instance, each a list of
``(id, kind)`` name components; `identity(cls)` the vendor, category and version of a component type, which
the servants show and `rtcpy export` writes into the component id ``RTC:<vendor>:<category>:<type>:<version>``
(rtresurrect and rtstart refuse a component whose id differs from the file's, so both take them from here).
"""

from __future__ import annotations

import os
import re
import socket
from collections.abc import Mapping
from typing import Any

MAX_FORMAT = 256  # characters of one naming.formats value
_CODES = {"n": "instance_name", "t": "type_name", "m": "type_name", "v": "version", "V": "vendor", "c": "category"}
_ENV = re.compile(r"\$\((\w+)\)|\$\{(\w+)\}")


DEFAULT_IDENTITY = {"vendor": "rtcpy", "category": "rtcpy", "version": "1.0.0"}  # rtc-template's version


def latin1(text: str) -> str:
    """A string GIOP can carry: omniORB's native char code set is ISO-8859-1 (as OpenRTM-aist-Python's), and a
    character outside it fails the whole reply (DATA_CONVERSION); ``→`` becomes ``->``, others ``?``."""
    return text.replace("\u2192", "->").encode("latin-1", "replace").decode("latin-1")


def value_text(value: Any) -> str:
    """A value as OpenRTM's text (the servants show every configuration and connector value so): sequences
    comma-separated, booleans as 1/0 like OpenRTM. `rtcpy export` writes connector properties the same way,
    since rtresurrect compares the file's text with what a running connector shows."""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, list | tuple):
        return ",".join(value_text(v) for v in value)
    return str(value)


def shown_interface(interface_type: str) -> str:
    """The interface type CORBA clients see and an RTSProfile carries: ``corba_cdr`` for rtcpy's
    ``in_process`` too. OpenRTM-aist components and RTSystemEditor know no ``in_process``, and rtcpy's own
    PortService makes a ``corba_cdr`` connector between two of its ports in-process: a profile that says
    corba_cdr is resurrected whether a component stayed in the process or moved to another (or to
    OpenRTM-aist)."""
    return "corba_cdr" if interface_type == "in_process" else interface_type


def identity(cls: Any) -> dict[str, str]:
    """``{"vendor", "category", "version"}`` of a component class: a legacy OpenRTM-aist-Python component's own
    profile (its ``<name>_spec``), else the class attributes ``vendor`` / ``category`` / ``version``, else
    `DEFAULT_IDENTITY`; as GIOP carries them (`latin1`), so that the servants and `rtcpy export` agree."""
    legacy = getattr(cls, "legacy_profile", None)
    out = {}
    for key, default in DEFAULT_IDENTITY.items():
        value = legacy.getProperty(key) if legacy is not None else None
        out[key] = latin1(str(value or getattr(cls, key, None) or default))
    return out


def expand(fmt: str, fields: Mapping[str, str]) -> str:
    """One format with OpenRTM's substitutions: %n %t %m %v %V %c %h %M %p %%, $(VAR) and ${VAR}."""
    if len(fmt) > MAX_FORMAT:
        raise ValueError(f"naming format longer than {MAX_FORMAT} characters")
    out: list[str] = []
    i = 0
    while i < len(fmt):
        ch = fmt[i]
        if ch == "%" and i + 1 < len(fmt):
            code = fmt[i + 1]
            i += 2
            if code == "%":
                out.append("%")
            elif code in _CODES:
                out.append(fields.get(_CODES[code], ""))
            elif code == "h":
                out.append(socket.gethostname())
            elif code == "M":
                out.append(fields.get("manager_name", "manager"))
            elif code == "p":
                out.append(str(os.getpid()))
            else:
                out.append("%" + code)
            continue
        out.append(ch)
        i += 1
    return _ENV.sub(lambda m: os.environ.get(m.group(1) or m.group(2), ""), "".join(out))


def has_variables(fmt: str) -> bool:
    """Whether a format names environment variables (``$(VAR)``, ``${VAR}``), which `expand` takes from the
    environment of the process that expands it."""
    return _ENV.search(fmt) is not None


def to_name(path: str) -> list[tuple[str, str]]:
    """``a.host_cxt/B0.rtc`` → ``[("a", "host_cxt"), ("B0", "rtc")]``: split at ``/``, then each component
    at its last ``.`` (no dot: kind ``""``)."""
    parts = [p for p in path.split("/") if p]
    if not parts:
        raise ValueError(f"naming format {path!r} gives an empty name")
    out = []
    for p in parts:
        ident, dot, kind = p.rpartition(".")
        out.append((ident, kind) if dot else (p, ""))
    return out


def to_path(name: list[tuple[str, str]]) -> str:
    """The inverse of `to_name`: ``[("a", "host_cxt"), ("B0", "rtc")]`` → ``a.host_cxt/B0.rtc`` (each component
    ``id.kind``, or ``id`` for an empty kind), as rtshell and the naming service's tools show a name."""
    return "/".join(f"{i}.{k}" if k else i for i, k in name)


def names(formats: str, fields: Mapping[str, str]) -> list[list[tuple[str, str]]]:
    """Every binding of one instance: one per comma-separated format."""
    return [to_name(expand(f.strip(), fields)) for f in formats.split(",") if f.strip()]


def corbaloc(address: str, default_port: int = 2809) -> str:
    """``host[:port]`` (IPv6 in brackets) → ``corbaloc::host:port/NameService``."""
    address = address.strip()
    if not address or len(address) > 256 or any(c.isspace() for c in address):
        raise ValueError(f"bad name server address {address!r}")
    host, port = address, str(default_port)
    if address.startswith("["):
        host, _, rest = address.partition("]")
        host += "]"
        if rest.startswith(":"):
            port = rest[1:]
    elif address.count(":") == 1:
        host, port = address.split(":")
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"bad port in name server address {address!r} (1..65535)")
    return f"corbaloc::{host}:{port}/NameService"


def endpoint(address: str) -> str:
    """The servants' endpoint: ``host`` or ``host:port`` → ``giop:tcp:host:port`` (a free port if none)."""
    address = address.strip()
    if not address or len(address) > 256 or any(c.isspace() for c in address):
        raise ValueError(f"bad endpoint {address!r}")
    if address.startswith("giop:"):
        return address
    host, port = address, ""
    if address.count(":") == 1:
        host, port = address.split(":")
    if port and (not port.isdigit() or not 1 <= int(port) <= 65535):
        raise ValueError(f"bad port in endpoint {address!r} (1..65535)")
    return f"giop:tcp:{host}:{port}"
