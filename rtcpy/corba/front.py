"""The CORBA front end of a running system: every instance an OpenRTM RT-Component on the naming service.

`CorbaFront(service, spec)` is started by ``rtcpy run`` when the system file has a ``corba:`` section. Per
instance it serves (openrtm-wire.md §12, the set that passed every rtshell verb):

- an RTObject on ``OpenRTM__POA.DataFlowComponent`` (IOR type ``IDL:openrtm.aist.go.jp/OpenRTM/
  DataFlowComponent:1.0``), bound as ``naming_format`` says (``%n.rtc`` by default) on every name server;
- an ExecutionContextService owned by it (the instance's context seen from that instance: rate, kind, and
  activate/deactivate/reset of the instance);
- a PortService per data and service port;
- an SDOPackage::Configuration (sets, hidden ``__widget__`` / ``__constraints__``, set and activate).

Threads: servant calls arrive on omniORB's threads. Every one that reads or changes the system crosses into
the event loop (`_Bridge.call`: ``asyncio.run_coroutine_threadsafe``, waited for at most `call_timeout` s)
and goes through the `SystemService` like any other front end, which validates it and makes changes between
cycles. Outgoing CORBA calls (the naming service) run in the loop's executor with omniORB's call timeout, so
the loop never blocks on the network.

Naming: registered at start; a check every `check_interval` s rebinds a name that has gone (a name server that
restarted has forgotten it) unless another object holds it now (OpenRTM's ``naming.update.rebind`` NO:
re-registration never steals a name); unbound at stop.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import dataclasses
import functools
import inspect
import logging
import os
import threading
import uuid
from collections.abc import Callable
from typing import Any

from .._core.component import DataFlowComponent, LifeCycleState
from .._ports.connector import Connector
from .._ports.listeners import Listener
from .._ports.ports import InPort, OutPort
from .._ports.profile import ConnectorProfile
from .._ports.services import ServiceConsumer, ServiceProvider, operations
from .._ports.transports import transport
from .._system.build import service_ids
from .._system.service import SystemService, SystemServiceError
from .._system.spec import CorbaSpec
from . import cdr_transport, lookup, naming, orb, stubs
from ._omniorb import omniorb

log = logging.getLogger("rtcpy.corba")

CALL_TIMEOUT_MS = 2000  # [ms] omniORB's bound on every outgoing call of this process (naming, peers)
SUBSCRIPTIONS = "flush,new,periodic"  # what an OutPort publishes (rtcon checks `new`)
INTERFACES = "corba_cdr,in_process"  # corba_cdr between two ports of this process becomes in_process


_text = naming.value_text
_latin1 = naming.latin1


class _Bridge:
    """Calls from ORB threads into the event loop, bounded."""

    def __init__(self, loop: asyncio.AbstractEventLoop, service: SystemService, timeout: float) -> None:
        self.loop = loop
        self.service = service
        self.timeout = timeout

    def call(self, fn: Callable[[], Any]) -> Any:
        """`fn()` run on the loop (awaited if it returns an awaitable); its result or its exception. A
        TimeoutError after `timeout` s (the work goes on, owned by the service)."""
        if threading.current_thread() is threading.main_thread() and self.loop.is_running():
            raise RuntimeError("a servant call on the loop's thread would deadlock")

        async def run() -> Any:
            r = fn()
            return await r if inspect.isawaitable(r) else r

        fut = asyncio.run_coroutine_threadsafe(run(), self.loop)
        try:
            return fut.result(self.timeout)
        except concurrent.futures.TimeoutError:
            fut.cancel()
            raise TimeoutError(f"the system did not answer within {self.timeout:g} s") from None

    def handle(self, verb: str, payload: dict[str, Any]) -> Any:
        return self.call(lambda: self.service.handle(verb, payload))


class CorbaFront:
    """The CORBA servants of one system and their names (module docstring)."""

    def __init__(
        self,
        service: SystemService,
        spec: CorbaSpec,
        *,
        check_interval: float = 10.0,
        call_timeout: float | None = None,
    ) -> None:
        if not 0.1 <= check_interval <= 3600:
            raise ValueError(f"check_interval must be within [0.1, 3600] s, got {check_interval}")
        self.service = service
        self.spec = spec
        self.check_interval = check_interval
        self.call_timeout = call_timeout if call_timeout is not None else service.timeout + 2.0
        self.components: dict[str, _Component] = {}
        self.bindings: list[tuple[str, list[tuple[str, str]], Any]] = []  # (name server, name, object)
        self.registered: set[tuple[str, str]] = set()  # (name server, "id.kind/...") bound now
        self.yielded: set[tuple[str, str]] = set()  # names another live object holds (warned once)
        self._task: asyncio.Task[None] | None = None
        self._links_task: asyncio.Task[None] | None = None
        self.links: list[_Link] = []
        self._executor = concurrent.futures.ThreadPoolExecutor(1, thread_name_prefix="rtcpy-corba")
        self._calls = concurrent.futures.ThreadPoolExecutor(4, thread_name_prefix="rtcpy-corba-call")  # consumers
        self.orb: Any = None
        self.poa: Any = None

    # -- lifetime --------------------------------------------------------------------------------------
    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        self.bridge = _Bridge(loop, self.service, self.call_timeout)
        cdr_transport.register(loop)
        self.service.far_disconnect = self._disconnect_far
        await loop.run_in_executor(self._executor, self._make_servants)
        await self._register()
        self._task = loop.create_task(self._keep_registered(), name="corba naming check")
        spec = self.service.system.spec
        self.links = [_Link(i, cn) for i, cn in enumerate(spec.connections) if _remote(cn)]
        self.links += [
            _Link(i, _ServiceLink(sv.provider, sv.consumer))
            for i, sv in enumerate(spec.services)
            if "/" in sv.provider or "/" in sv.consumer
        ]
        if self.links:
            self._links_task = loop.create_task(self._keep_linked(), name="corba connections")

    def _make_servants(self) -> None:
        args = ["-ORBclientCallTimeOutPeriod", str(CALL_TIMEOUT_MS)]
        self.orb = orb.orb(args, naming.endpoint(self.spec.endpoint))
        self.poa = orb.root_poa()
        for instance, component in self.service.system.components.items():
            self.components[instance] = _Component(self, component)
        for c in self.components.values():
            for server in self.spec.nameservers:
                for name in naming.names(self.spec.naming_format, c.identity()):
                    self.bindings.append((server, name, c.ref))
        log.info(
            "CORBA: %d instances served on %s; names %s on %s",
            len(self.components),
            self.spec.endpoint,
            self.spec.naming_format,
            ", ".join(self.spec.nameservers),
        )

    async def stop(self) -> None:
        """Stop checking, unbind every name (bounded), deactivate the servants and shut the ORB down."""
        for task in (self._task, self._links_task):
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
        loop = asyncio.get_running_loop()
        if self.orb is not None:
            try:
                async with asyncio.timeout(3 * CALL_TIMEOUT_MS / 1000 + 2):
                    await loop.run_in_executor(self._executor, self._unbind_all)
            except TimeoutError:
                log.warning("CORBA: unbinding the names took too long; some may stay behind as zombies")
            await loop.run_in_executor(self._executor, orb.shutdown)
        self._executor.shutdown(wait=False)
        self._calls.shutdown(wait=False)

    def _unbind_all(self) -> None:
        for c in self.components.values():  # as OpenRTM's exit: peers in other processes are told
            for p in c.ports:
                for cid in list(p.remote):
                    with contextlib.suppress(Exception):
                        p.servant.disconnect(cid)
        for server, name, ref in self.bindings:
            if (server, naming.to_path(name)) not in self.registered:
                continue
            try:
                root = self._root(server)
                if root is not None and _bound_to(root, name, ref):
                    root.unbind(lookup.cos_name(name))
                self.registered.discard((server, naming.to_path(name)))
            except omniorb().CORBA.Exception as e:
                log.warning("CORBA: cannot unbind %s on %s: %s", naming.to_path(name), server, _why(e))
        for c in self.components.values():
            c.deactivate()

    # -- naming ------------------------------------------------------------------------------------------
    def _root(self, server: str) -> Any:
        import CosNaming

        obj = self.orb.string_to_object(naming.corbaloc(server))
        return obj._narrow(CosNaming.NamingContext)

    async def _register(self) -> None:
        loop = asyncio.get_running_loop()
        await loop.run_in_executor(self._executor, self._register_missing)

    def _register_missing(self) -> None:
        """Bind every name that is not bound (or bound to a dead object); leave names others hold."""
        CORBA = omniorb().CORBA
        for server, name, ref in self.bindings:
            path = naming.to_path(name)
            key = (server, path)
            try:
                root = self._root(server)
                if root is None:
                    raise CORBA.TRANSIENT()
                current = lookup.resolve(root, name)
                if current is not None and current._is_equivalent(ref):
                    self.registered.add(key)
                    continue
                if current is not None and key not in self.registered and _alive(current):
                    if key not in self.yielded:  # said once; checked again at every pass
                        log.warning("CORBA: %s on %s is held by another live object: left to it", path, server)
                    self.yielded.add(key)
                    continue
                self.yielded.discard(key)
                _bind(root, name, ref)
                if key in self.registered:
                    log.warning("CORBA: %s had gone from %s (restarted?): bound again", path, server)
                else:
                    log.info("CORBA: bound %s on %s", path, server)
                self.registered.add(key)
            except CORBA.Exception as e:
                log.warning("CORBA: name server %s unreachable (%s); %s not bound yet", server, _why(e), path)

    async def _keep_registered(self) -> None:
        while True:
            await asyncio.sleep(self.check_interval)
            try:
                async with asyncio.timeout(len(self.bindings) * 3 * CALL_TIMEOUT_MS / 1000 + 2):
                    await self._register()
            except TimeoutError:
                log.warning("CORBA: the naming check took too long; trying again in %g s", self.check_interval)

    # -- connections declared in the file with an end in another process ---------------------------------
    async def _keep_linked(self) -> None:
        """Make each declared cross-process connection as soon as its far end is registered; check it every
        pass and make it again when the far end has gone (a restarted process). 1 s between passes while one
        waits, `check_interval` once all are up."""
        loop = asyncio.get_running_loop()
        while True:
            try:
                async with asyncio.timeout(len(self.links) * 4 * CALL_TIMEOUT_MS / 1000 + 2):
                    await loop.run_in_executor(self._executor, self._link_pass)
            except TimeoutError:
                log.warning("CORBA: a pass over the cross-process connections took too long")
            waiting = any(not link.up for link in self.links)
            await asyncio.sleep(min(1.0, self.check_interval) if waiting else self.check_interval)

    def _link_pass(self) -> None:
        for link in self.links:
            try:
                link.check(self)
            except omniorb().CORBA.Exception as e:
                link.down(f"{_why(e)}")

    async def _disconnect_far(self, c: Connector) -> bool:
        """The service's hook for ``rtcpy dis ID`` of a connector half made here whose other half is in
        another process: the far ends are told as rtshell's rtdis tells them (§5.4, `disconnect_remote`), in
        the call executor (omniORB's call timeout bounds each call), so the far writer stops instead of
        putting into a servant that is gone. False when no port here holds it as a connector to another
        process (the service closes it alone)."""
        p = self.port_named(c.source if c.outport is not None else c.target)
        cp = p.remote.get(c.id) if p is not None else None
        if p is None or cp is None:
            return False
        loop = asyncio.get_running_loop()
        try:
            async with asyncio.timeout(3 * CALL_TIMEOUT_MS / 1000):
                rc = await loop.run_in_executor(self._calls, lambda: p.servant.disconnect_remote(c.id, cp))
        except TimeoutError:
            log.warning("CORBA: dis %s: the far ends did not answer in time; this half is closed", c.id)
            return True
        if rc != _rtc().RTC_OK:
            log.warning("CORBA: dis %s: the far end answered %s; this half is closed", c.id, rc)
        return True

    # -- lookups for the servants (ORB threads) -----------------------------------------------------------
    def component_of(self, obj: Any) -> _Component | None:
        for c in self.components.values():
            if obj is not None and obj._is_equivalent(c.ref):
                return c
        return None

    def port_of(self, obj: Any) -> _Port | None:
        for c in self.components.values():
            for p in c.ports:
                if obj is not None and obj._is_equivalent(p.ref):
                    return p
        return None

    def port_named(self, full_name: str) -> _Port | None:
        inst, _, port = full_name.partition(".")
        c = self.components.get(inst)
        return next((p for p in c.ports if p.name == port), None) if c else None

    def activate(self, servant: Any) -> tuple[Any, Any]:
        oid = self.poa.activate_object(servant)
        return oid, self.poa.id_to_reference(oid)


def _remote(cn: Any) -> bool:
    return "/" in cn.from_ or "/" in cn.to


@dataclasses.dataclass(frozen=True)
class _ServiceLink:
    """A ``services:`` entry seen as a connection: provider → consumer."""

    from_: str
    to: str
    properties: dict[str, Any] = dataclasses.field(default_factory=dict)
    id: str | None = None
    name: str | None = None
    service = True


class _Link:
    """One connection (or service connection) of the system file with an end in another process
    (``PATH/INSTANCE.PORT``)."""

    def __init__(self, index: int, cn: Any) -> None:
        self.index = index
        self.spec = cn
        self.outgoing = "/" in cn.to  # this process holds the OutPort
        self.local_ref, self.remote_ref = (cn.from_, cn.to) if self.outgoing else (cn.to, cn.from_)
        self.connector_id: str = cn.id or str(uuid.uuid1())
        self.up = False
        self.said = ""  # the last reason logged while down (logged once per reason)
        self.remote_port: Any = None

    def down(self, why: str) -> None:
        self.up = False
        if why != self.said:
            log.info("CORBA: %s -> %s waits: %s", self.spec.from_, self.spec.to, why)
            self.said = why

    def refuse(self, why: str) -> None:
        """Not connected for a reason of the file's (a type mismatch): a WARNING, once per reason; the link
        is tried again at every pass, as one that waits (the far end may be replaced by the right one)."""
        self.up = False
        if why != self.said:
            log.warning("CORBA: %s -> %s refused: %s", self.spec.from_, self.spec.to, why)
            self.said = why

    def _type_refusal(self, port: _Port, far: Any) -> str | None:
        ours = port.properties().get("dataport.data_type", "")
        theirs = _far_data_type(far)
        if same_type(ours, theirs):
            return None
        return f"type mismatch: {self.remote_ref} is {theirs or '(no dataport.data_type)'}, {self.local_ref} is {ours}"

    def check(self, front: CorbaFront) -> None:
        port = front.port_named(self.local_ref)
        if port is None:
            self.down(f"no port {self.local_ref} here")
            return
        if self.up:
            if port.connector_known(self.connector_id) and _alive(self.remote_port):
                return
            log.warning(
                "CORBA: %s -> %s is down (far end gone or connection lost); making it again",
                self.spec.from_,
                self.spec.to,
            )
            self.up = False
        # a stale half of an earlier connection; or only its profile, when the half here was closed on
        # CONNECTION_LOST: the id left in `remote` would make our own connect refuse it as a duplicate
        if port.connector_known(self.connector_id) or self.connector_id in port.remote:
            port.servant._drop(self.connector_id)
        far = self._find_far(front)
        if far is None:
            return
        if not getattr(self.spec, "service", False) and (why := self._type_refusal(port, far)) is not None:
            self.refuse(why)
            return
        out_ref, in_ref = (port.ref, far) if self.outgoing else (far, port.ref)
        if getattr(self.spec, "service", False):
            props: dict[str, Any] = {"port.port_type": "CorbaPort"}  # as rtcon sets for service ports
        else:
            profile = ConnectorProfile.from_properties(self.spec.properties)
            props = {k: v for k, v in profile.properties().items() if v is not None}
            props["dataport.interface_type"] = "corba_cdr"
            props["dataport.data_type"] = port.properties().get("dataport.data_type", "")
        name = self.spec.name or f"{self.spec.from_}->{self.spec.to}"
        cp = _rtc().ConnectorProfile(_latin1(name), self.connector_id, [out_ref, in_ref], _nvlist(props))
        rc, _ = port.servant.connect(cp)
        if rc != _rtc().RTC_OK:
            self.down(f"connect answered {rc}")
            return
        self.remote_port, self.up, self.said = far, True, ""
        log.info("CORBA: connected %s -> %s (connector %s)", self.spec.from_, self.spec.to, self.connector_id)

    def _find_far(self, front: CorbaFront) -> Any:
        """The far port (`lookup.find_port`) on the first name server that has the component, or None."""
        path, _, inst_port = self.remote_ref.rpartition("/")
        inst, _, port_name = inst_port.partition(".")
        name = naming.to_name(f"{path}/{inst}.rtc")
        for server in front.spec.nameservers:
            root = front._root(server)
            if root is None:
                continue
            try:
                return lookup.find_port(root, name, port_name)[0]
            except lookup.NotBound:
                continue
            except lookup.NoPort as e:
                self.down(str(e))
                return None
        self.down(f"{naming.to_path(name)} is not registered on {', '.join(front.spec.nameservers)}")
        return None


# -- naming helpers ------------------------------------------------------------------------------------------
def _bound_to(root: Any, name: list[tuple[str, str]], ref: Any) -> bool:
    current = lookup.resolve(root, name)
    return current is not None and bool(current._is_equivalent(ref))


def _alive(obj: Any) -> bool:
    try:
        return not obj._non_existent()
    except omniorb().CORBA.Exception:
        return False


def same_type(a: str, b: str) -> bool:
    """Whether two ``dataport.data_type`` texts name one type: equal repository ids (``IDL:RTC/TimedLong:1.0``),
    or scoped names (``RTC::TimedLong``), or a bare name (older OpenRTM: ``TimedLong``) equal to the other's
    last component. An empty text names no type."""

    def scoped(t: str) -> str:
        t = t.strip()
        if t.startswith("IDL:"):
            t = t[4:].rpartition(":")[0] or t[4:]
        return t.replace("/", "::")

    x, y = scoped(a), scoped(b)
    if not x or not y:
        return False
    if "::" in x and "::" in y:
        return x == y
    return x.rpartition("::")[2] == y.rpartition("::")[2]


def _far_data_type(far: Any) -> str:
    """A far port's ``dataport.data_type`` from its PortProfile (an outgoing call: never on the loop), or ''
    when it has none or does not answer."""
    try:
        return _nv_dict(far.get_port_profile().properties).get("dataport.data_type", "")
    except omniorb().CORBA.Exception as e:
        log.warning("CORBA: a far port's profile cannot be read (%s)", _why(e))
        return ""


def _bind(root: Any, name: list[tuple[str, str]], ref: Any) -> None:
    """OpenRTM's CorbaNaming: contexts made (or found) along the path, the leaf rebound."""
    import CosNaming

    ctx = root
    for comp in lookup.cos_name(name)[:-1]:
        try:
            ctx = ctx.bind_new_context([comp])
        except CosNaming.NamingContext.AlreadyBound:
            ctx = ctx.resolve([comp])._narrow(CosNaming.NamingContext)
    ctx.rebind(lookup.cos_name(name)[-1:], ref)


PUBLISHED_KEYS = frozenset(  # what a port publishes for its half in the handshake (§5.2)
    f"dataport.corba_cdr.{side}_{kind}" for side in ("inport", "outport") for kind in ("ior", "ref")
)
LOGGED_TEXT = 400  # [characters] of a refusal's text in the log, at most (its middle cut, the length said)


def _clipped(text: str, limit: int = LOGGED_TEXT) -> str:
    """`text` for the log: whole up to `limit` characters; longer (a refused property value of up to 8192
    characters is in it), its head and tail kept (the key, and the bound the refusal names) and how many
    characters of how many were cut."""
    if len(text) <= limit:
        return text
    head, tail = limit * 2 // 3, limit // 3
    return f"{text[:head]} ... [{len(text) - head - tail} of {len(text)} characters cut] ... {text[-tail:]}"


def _why(e: BaseException) -> str:
    return type(e).__name__ + (f" ({e.minor:#x})" if hasattr(e, "minor") else "")


# -- values ------------------------------------------------------------------------------------------------------
def _nv(name: str, value: str) -> Any:
    CORBA = omniorb().CORBA
    return stubs.openrtm().SDOPackage.NameValue(_latin1(name), CORBA.Any(CORBA.TC_string, _latin1(value)))


def _nvlist(items: dict[str, Any]) -> list[Any]:
    return [_nv(k, _text(v)) for k, v in items.items()]


def _nv_dict(props: list[Any]) -> dict[str, str]:
    """An NVList as text (OpenRTM converts every Any with str())."""
    out = {}
    for p in props:
        try:
            v = p.value.value()
        except Exception:
            continue
        out[str(p.name)] = v if isinstance(v, str) else str(v)
    return out


_STATES = {
    LifeCycleState.CREATED: "CREATED_STATE",
    LifeCycleState.INACTIVE: "INACTIVE_STATE",
    LifeCycleState.ACTIVE: "ACTIVE_STATE",
    LifeCycleState.ERROR: "ERROR_STATE",
}


# -- servants ------------------------------------------------------------------------------------------------------
def _servant_classes() -> tuple[type, type, type, type]:
    m = stubs.openrtm()
    return (
        m.OpenRTM__POA.DataFlowComponent,
        m.RTC__POA.ExecutionContextService,
        m.RTC__POA.PortService,
        (m.SDOPackage__POA.Configuration),
    )


class _Component:
    """One instance's servants: the RTObject, its EC, its ports, its Configuration."""

    def __init__(self, front: CorbaFront, c: DataFlowComponent) -> None:
        self.front = front
        self.name = c.instance_name
        self.component = c
        Comp, Ec, _, Conf = _servant_classes()
        self.servant = _make(Comp, _RTObject, self)
        self.oid, self.ref = front.activate(self.servant)
        self.ports = [_Port(self, name, p) for name, p in c.ports.items()]
        self.ec = _make(Ec, _Context, self)
        self.ec_oid, self.ec_ref = front.activate(self.ec)
        self.conf = _make(Conf, _Configuration, self)
        self.conf_oid, self.conf_ref = front.activate(self.conf)

    def identity(self) -> dict[str, str]:
        c = self.component
        doc = (inspect.getdoc(type(c)) or "").split("\n\n")[0].replace("\n", " ")
        fields = {
            "instance_name": self.name,
            "type_name": c.type_name,
            "description": str(getattr(type(c), "description", "") or doc)[:256],
            **naming.identity(type(c)),
        }
        return {k: _latin1(v) for k, v in fields.items()}

    def deactivate(self) -> None:
        for oid in [self.oid, self.ec_oid, self.conf_oid, *(p.oid for p in self.ports)]:
            with contextlib.suppress(Exception):
                self.front.poa.deactivate_object(oid)


def _make(base: type, impl: type, owner: Any) -> Any:
    """A servant: `impl`'s methods on the generated skeleton `base` (made once per pair)."""
    key = (base, impl)
    cls = _CLASSES.get(key)
    if cls is None:
        cls = _CLASSES[key] = type(impl.__name__, (impl, base), {})
    return cls(owner)


_CLASSES: dict[tuple[type, type], type] = {}


def _rtc() -> Any:
    return stubs.openrtm().RTC


class _RTObject:
    """RTC::RTObject / OpenRTM::DataFlowComponent (openrtm-wire.md §3)."""

    def __init__(self, owner: _Component) -> None:
        self.o = owner

    def get_component_profile(self) -> Any:
        o = self.o
        ident = o.identity()
        props = dict(ident)
        props["implementation_id"] = ident["type_name"]
        props["language"] = "Python"
        props["lang_type"] = "SCRIPT"
        props["naming.formats"] = o.front.spec.naming_format
        props["naming.names"] = ",".join(naming.to_path(n) for n in naming.names(o.front.spec.naming_format, ident))
        props["corba.endpoints"] = o.front.spec.endpoint
        props["os.name"] = os.uname().sysname
        props["os.hostname"] = os.uname().nodename
        props["openrtm.name"] = "rtcpy"
        return _rtc().ComponentProfile(
            ident["instance_name"],
            ident["type_name"],
            ident["description"],
            ident["version"],
            ident["vendor"],
            ident["category"],
            [p.get_port_profile() for p in o.ports],
            None,
            _nvlist(props),
        )

    def get_ports(self) -> list[Any]:
        return [p.ref for p in self.o.ports]

    def get_owned_contexts(self) -> list[Any]:
        return [self.o.ec_ref] if self.o.component.ec is not None else []

    def get_participating_contexts(self) -> list[Any]:
        return []

    def get_context_handle(self, cxt: Any) -> int:
        return 0 if cxt is not None and cxt._is_equivalent(self.o.ec_ref) else -1

    def get_context(self, handle: int) -> Any:
        return self.o.ec_ref if handle == 0 else None

    def is_alive(self, ec: Any) -> bool:
        return ec is not None and bool(ec._is_equivalent(self.o.ec_ref))

    def get_owned_organizations(self) -> list[Any]:
        return []

    def get_organizations(self) -> list[Any]:
        return []

    def get_configuration(self) -> Any:
        return self.o.conf_ref

    def get_sdo_id(self) -> str:
        return self.o.name

    def get_sdo_type(self) -> str:
        return self.o.identity()["description"]

    def get_device_profile(self) -> Any:
        return stubs.openrtm().SDOPackage.DeviceProfile("", "", "", "", [])

    def get_service_profiles(self) -> list[Any]:
        return []

    def get_status_list(self) -> list[Any]:
        return []

    def get_monitoring(self) -> Any:
        raise stubs.openrtm().SDOPackage.InterfaceNotImplemented("no monitoring")

    def initialize(self) -> Any:
        return _rtc().PRECONDITION_NOT_MET  # already initialized by rtcpy run; OpenRTM's second call is a bug

    def finalize(self) -> Any:
        return _rtc().PRECONDITION_NOT_MET  # as OpenRTM for a live RTC (exit() is the way)

    def exit(self) -> Any:
        """The whole system stops (as ``rtcpy exit``): its instances live and die together."""
        try:
            self.o.front.bridge.handle("exit", {})
        except (SystemServiceError, TimeoutError) as e:
            log.warning("exit: %s", e)
            return _rtc().RTC_ERROR
        return _rtc().RTC_OK

    def attach_context(self, ec: Any) -> int:
        return -1  # driving rtcpy instances from a foreign EC is not supported

    def detach_context(self, handle: int) -> Any:
        return _rtc().BAD_PARAMETER


class _Context:
    """RTC::ExecutionContextService: the instance's context as that instance owns it (§9)."""

    def __init__(self, owner: _Component) -> None:
        self.o = owner

    def _ec(self) -> Any:
        return self.o.component.ec

    def get_profile(self) -> Any:
        ec = self._ec()
        rtc = _rtc()
        rate = float(getattr(ec, "rate", 0.0) or 0.0)
        props = {
            "type": "PeriodicExecutionContext" if getattr(ec, "kind", "") == "periodic" else "ExtTrigExecutionContext",
            "rate": _text(rate),
            "sync_transition": "YES",
            "transition_timeout": _text(getattr(ec, "transition_timeout", 5.0)),
            "name": ec.name if ec is not None else "",
        }
        return rtc.ExecutionContextProfile(rtc.PERIODIC, rate, self.o.ref, [], _nvlist(props))

    def get_kind(self) -> Any:
        return _rtc().PERIODIC

    def get_rate(self) -> float:
        return float(getattr(self._ec(), "rate", 0.0) or 0.0)

    def set_rate(self, rate: float) -> Any:
        ec = self._ec()
        if ec is None or not rate > 0:
            return _rtc().BAD_PARAMETER
        try:
            self.o.front.bridge.handle("set_rate", {"context": ec.name, "rate": float(rate)})
        except (SystemServiceError, TimeoutError) as e:
            log.warning("set_rate %s: %s", ec.name, e)
            return _rtc().BAD_PARAMETER
        return _rtc().RTC_OK

    def is_running(self) -> bool:
        ec = self._ec()
        return bool(ec is not None and ec.running)

    def start(self) -> Any:
        return _rtc().PRECONDITION_NOT_MET if self.is_running() else _rtc().UNSUPPORTED

    def stop(self) -> Any:
        return _rtc().UNSUPPORTED  # a context shared by several instances is not stopped by one of them

    def _target(self, obj: Any) -> DataFlowComponent | None:
        c = self.o.front.component_of(obj)
        if c is None or c.component.ec is None or c.component.ec is not self._ec():
            return None
        return c.component

    def _transition(self, obj: Any, verb: str, needs: LifeCycleState | tuple[LifeCycleState, ...]) -> Any:
        rtc = _rtc()
        c = self._target(obj)
        if c is None:
            return rtc.BAD_PARAMETER
        wanted = needs if isinstance(needs, tuple) else (needs,)
        state = self.o.front.bridge.call(lambda: c.lifecycle_state)
        if state not in wanted:
            return rtc.PRECONDITION_NOT_MET
        try:
            self.o.front.bridge.handle(verb, {"instance": c.instance_name})
        except SystemServiceError as e:
            log.warning("%s %s: %s", verb, c.instance_name, e)
            return rtc.PRECONDITION_NOT_MET if c.lifecycle_state is LifeCycleState.ERROR else rtc.RTC_ERROR
        except TimeoutError:
            return rtc.RTC_ERROR
        return rtc.RTC_OK

    def activate_component(self, obj: Any) -> Any:
        return self._transition(obj, "act", LifeCycleState.INACTIVE)

    def deactivate_component(self, obj: Any) -> Any:
        return self._transition(obj, "deact", LifeCycleState.ACTIVE)

    def reset_component(self, obj: Any) -> Any:
        return self._transition(obj, "reset", LifeCycleState.ERROR)

    def get_component_state(self, obj: Any) -> Any:
        c = self._target(obj)
        rtc = _rtc()
        if c is None:
            return rtc.CREATED_STATE  # as OpenRTM for a component not in this context
        state = self.o.front.bridge.call(lambda: c.lifecycle_state)
        return getattr(rtc, _STATES[state])

    def add_component(self, obj: Any) -> Any:
        return _rtc().UNSUPPORTED

    def remove_component(self, obj: Any) -> Any:
        return _rtc().UNSUPPORTED


class _Port:
    """One data or service port: its PortService servant and what it shows (§4, §5)."""

    def __init__(self, owner: _Component, name: str, port: Any) -> None:
        self.owner = owner
        self.name = name
        self.port = port
        self.full_name = f"{owner.name}.{name}"
        _, _, PortBase, _ = _servant_classes()
        self.servant = _make(PortBase, _PortService, self)
        self.oid, self.ref = owner.front.activate(self.servant)
        self.remote: dict[str, Any] = {}  # connector id → the CORBA profile of a connector to another process
        self.provider_ref: Any = None  # a provided service port's object (answers while the owner is ACTIVE)
        if isinstance(port, ServiceProvider):
            try:
                self.provider_ref = owner.front.activate(_provider_servant(self))[1]
            except KeyError as e:  # an interface without IDL: the port is listed, not callable over CORBA
                log.warning("CORBA: %s", e.args[0])

    def properties(self) -> dict[str, str]:
        p = self.port
        if isinstance(p, OutPort | InPort):
            repo = getattr(p.data_type, "__repo_id__", p.type_name)
            out = isinstance(p, OutPort)
            return {
                "port.port_type": "DataOutPort" if out else "DataInPort",
                "dataport.data_type": repo,
                "dataport.subscription_type": SUBSCRIPTIONS if out else "Any",
                "dataport.marshaling_types": "cdr",
                "dataport.dataflow_type": "push,pull",
                "dataport.interface_type": INTERFACES,
                "data_type": repo,
            }
        return {"port.port_type": "CorbaPort"}

    def connector_known(self, connector_id: str) -> bool:
        port = self.port
        if not isinstance(port, OutPort | InPort):
            return connector_id in self.remote
        return bool(self.owner.front.bridge.call(lambda: any(c.id == connector_id for c in port.connectors)))

    def interfaces(self) -> list[Any]:
        rtc = _rtc()
        p = self.port
        if isinstance(p, ServiceProvider):
            return [rtc.PortInterfaceProfile(self.name, p.type_name, rtc.PROVIDED)]
        if isinstance(p, ServiceConsumer):
            return [rtc.PortInterfaceProfile(self.name, p.type_name, rtc.REQUIRED)]
        return []

    def get_port_profile(self) -> Any:
        return _rtc().PortProfile(
            _latin1(self.full_name),
            self.interfaces(),
            self.ref,
            self.connector_profiles(),
            self.owner.ref,
            _nvlist(self.properties()),
        )

    def connector_profiles(self) -> list[Any]:
        self.prune_dead()
        if not isinstance(self.port, OutPort | InPort):
            return list(self.remote.values()) + [cp for cp, _ in self.local_services()]
        described = self.owner.front.bridge.call(lambda: [k.describe() for k in self.port.connectors])
        live = {d["id"] for d in described}
        for gone in [cid for cid in self.remote if cid not in live]:  # closed here (CONNECTION_LOST, dis)
            self.remote.pop(gone, None)
        return [self.remote[d["id"]] if d["id"] in self.remote else self._profile(d) for d in described]

    def local_services(self) -> list[tuple[Any, Any]]:
        """The ``services:`` bindings of the file between two ports of this process that this port is an end
        of and that hold now (the consumer still bound to that provider): each as a CorbaPort connector
        profile under its `service_ids` id, as `rtcpy export` writes it and rtcryo would save it (rtresurrect
        of the exported profile finds it and leaves it; unlisted, it bound the consumer a second time,
        through CORBA, to its own process); with the consumer port, for a disconnect."""
        front = self.owner.front
        spec = front.service.system.spec
        shown = []
        for sv, sid in zip(spec.services, service_ids(spec), strict=True):
            if self.full_name not in (sv.provider, sv.consumer) or "/" in sv.provider + sv.consumer:
                continue
            consumer, provider = front.port_named(sv.consumer), front.port_named(sv.provider)
            if consumer is None or provider is None:
                continue
            if not front.bridge.call(functools.partial(_bound_to_provider, consumer.port, provider.port)):
                continue
            name = f"{consumer.name}_{provider.name}"
            props = _nvlist({"port.port_type": "CorbaPort"})
            shown.append((_rtc().ConnectorProfile(_latin1(name), sid, [consumer.ref, provider.ref], props), consumer))
        return shown

    def prune_dead(self) -> None:
        """§5.6: a connector to another process whose far port is gone (or does not answer) is dropped, as
        OpenRTM does whenever its port is asked for its profile or connectors."""
        for cid, cp in list(self.remote.items()):
            for far in cp.ports:
                if far._is_equivalent(self.ref):
                    continue
                if not _alive(far):
                    log.warning("CORBA: dead connection %s (%s): dropped", cid, self.full_name)
                    self.servant._drop(cid)
                    break

    def _profile(self, d: dict[str, Any]) -> Any:
        front = self.owner.front
        ports = [r for r in (front.port_named(d["from"]), front.port_named(d["to"])) if r is not None]
        props = {k: v for k, v in d["properties"].items() if v is not None}
        if "dataport.interface_type" in props:  # in_process is rtcpy's: CORBA clients are shown corba_cdr
            props["dataport.interface_type"] = naming.shown_interface(props["dataport.interface_type"])
        props.setdefault("dataport.dataflow_type", "push")
        props.setdefault("dataport.data_type", self.properties().get("dataport.data_type", ""))  # rtresurrect reads it
        return _rtc().ConnectorProfile(_latin1(d["name"]), _latin1(d["id"]), [p.ref for p in ports], _nvlist(props))


class _PortService:
    """RTC::PortService. A connection between two ports of this system is made through the service (an
    in_process connector); one to a port of another process follows OpenRTM's handshake (§5) and makes a
    corba_cdr connector half here (push; pull and service ports are not built yet)."""

    def __init__(self, owner: _Port) -> None:
        self.p = owner

    def get_port_profile(self) -> Any:
        return self.p.get_port_profile()

    def get_connector_profiles(self) -> list[Any]:
        return self.p.connector_profiles()

    def get_connector_profile(self, connector_id: str) -> Any:
        for cp in self.p.connector_profiles():
            if cp.connector_id == connector_id:
                return cp
        return _rtc().ConnectorProfile("", "", [], [])

    def connect(self, cp: Any) -> tuple[Any, Any]:
        rtc = _rtc()
        front = self.p.owner.front
        try:
            ends = [front.port_of(r) for r in cp.ports]
        except Exception:
            return rtc.BAD_PARAMETER, cp
        if len(ends) == 2 and all(e is not None for e in ends) and isinstance(self.p.port, OutPort | InPort):
            return self._connect_local(cp, ends)
        return self._connect_remote(cp)

    def _connect_local(self, cp: Any, ends: list[Any]) -> tuple[Any, Any]:
        """Both ports in this process: an in_process connector made by the service."""
        rtc = _rtc()
        front = self.p.owner.front
        src = next((e for e in ends if e is not None and isinstance(e.port, OutPort)), None)
        dst = next((e for e in ends if e is not None and isinstance(e.port, InPort)), None)
        if src is None or dst is None:
            return rtc.BAD_PARAMETER, cp
        props = _nv_dict(cp.properties)
        if props.get("dataport.interface_type", "corba_cdr") == "corba_cdr":
            props["dataport.interface_type"] = "in_process"  # both ends in this process
        # the connector's own dataport.* keys; the data types are the ports' (checked by the service), the
        # endian list (OpenRTM's connect-time offer) is for CDR between processes, one byte order is kept (a
        # profile that names one must find it again), and the name is the service's (INST.PORT->INST.PORT)
        keep = {
            k: v
            for k, v in props.items()
            if k.startswith("dataport.")
            and not (k == "dataport.serializer.cdr.endian" and "," in v)
            and not k.endswith("data_type")
        }
        payload: dict[str, Any] = {"source": src.full_name, "target": dst.full_name, "properties": keep}
        if cp.connector_id:
            payload["connector_id"] = cp.connector_id
        try:
            made = front.bridge.handle("con", payload)
        except SystemServiceError as e:
            text = str(e)
            log.warning("connect %s -> %s: %s", src.full_name, dst.full_name, _clipped(text))
            if "already" in text or "duplicate" in text.lower():
                return rtc.PRECONDITION_NOT_MET, cp
            return rtc.BAD_PARAMETER, cp
        except TimeoutError:
            return rtc.RTC_ERROR, cp
        cp.connector_id = made["id"]
        shown = {k: v for k, v in made["properties"].items() if v is not None}
        if "dataport.interface_type" in shown:
            shown["dataport.interface_type"] = naming.shown_interface(shown["dataport.interface_type"])
        cp.properties = _nvlist(shown)
        return rtc.RTC_OK, cp

    def _connect_remote(self, cp: Any) -> tuple[Any, Any]:
        """OpenRTM's PortBase.connect (§5.1): endian list, connector id, the notify_connect chain from the
        first port, clean-up on failure."""
        rtc = _rtc()
        try:
            data = isinstance(self.p.port, OutPort | InPort)  # OpenRTM offers byte orders on data ports only
            if data and "dataport.serializer.cdr.endian" not in _nv_dict(cp.properties):
                cp.properties.append(_nv("dataport.serializer.cdr.endian", "little,big"))
            if not cp.connector_id:
                cp.connector_id = str(uuid.uuid1())
            if cp.connector_id in self.p.remote or self.p.connector_known(cp.connector_id):
                return rtc.PRECONDITION_NOT_MET, cp
            rc, cp = cp.ports[0].notify_connect(cp)
        except Exception as e:
            log.warning("connect %s: %s", self.p.full_name, _why(e))
            return rtc.BAD_PARAMETER, cp
        if rc != rtc.RTC_OK:
            self._undo(cp)
        return rc, cp

    def _undo(self, cp: Any) -> None:
        """The clean-up of a refused connect. A far port that made its half before a later port refused keeps
        it (OpenRTM stores the profile even when a step failed); when this port saved nothing, its
        ``disconnect`` does not know the id and would never reach them: each other port of the list is told
        ``notify_disconnect`` itself (exceptions skipped), or the far port stays half-connected and refuses
        every retry with the same id."""
        cid = cp.connector_id
        if cid in self.p.remote or self.p.connector_known(cid):
            with contextlib.suppress(Exception):
                self.disconnect(cid)
            return
        for far in cp.ports:
            with contextlib.suppress(Exception):
                if not far._is_equivalent(self.p.ref):
                    far.notify_disconnect(cid)

    def notify_connect(self, cp: Any) -> tuple[Any, Any]:
        """§5.2, in order: side keys and guards, publish, the next port, subscribe, store."""
        rtc = _rtc()
        port = self.p.port
        if not isinstance(port, OutPort | InPort):
            return self._notify_connect_service(cp)
        side = "outport" if isinstance(port, OutPort) else "inport"
        props = [_nv(k, v) for k, v in _nv_dict(cp.properties).items() if k != f"dataport.{side}.data_type"]
        props.append(_nv(f"dataport.{side}.data_type", self.p.properties()["dataport.data_type"]))
        cp.properties = props
        cid = cp.connector_id
        if self._duplicate(cp):
            return rtc.PRECONDITION_NOT_MET, cp
        if (refusal := self._refusal(cp)) is not None:  # before the next port makes anything for it
            log.warning("connect %s: %s", self.p.full_name, _clipped(refusal[1]))
            return refusal[0], cp
        text = _nv_dict(cp.properties)
        if cdr_transport.CODESET_KEY in text:
            try:
                cdr_transport.codeset_named(text[cdr_transport.CODESET_KEY])
            except ValueError as e:  # refused before the next port makes anything for it
                log.warning("connect %s: %s", self.p.full_name, _clipped(str(e)))
                return rtc.BAD_PARAMETER, cp
        rc = rtc.RTC_OK
        flow = text.get("dataport.dataflow_type")
        if text.get("dataport.interface_type") != "corba_cdr" or flow not in ("push", "pull"):
            rc = rtc.BAD_PARAMETER  # other interface types are not built; a dataflow is required (§5.3)
        elif isinstance(port, InPort) and flow == "push":
            self._publish_inport(cp)
        elif isinstance(port, OutPort) and flow == "pull":
            self._publish_outport(cp)
        rc_next, cp = self._next(cp)
        if rc == rtc.RTC_OK and rc_next == rtc.RTC_OK and (isinstance(port, OutPort) == (flow == "push")):
            rc = self._subscribe(cp, "inport" if flow == "push" else "outport")
        if rc == rtc.RTC_OK and rc_next == rtc.RTC_OK:
            rc = self._store(cp)
        if rc != rtc.RTC_OK or rc_next != rtc.RTC_OK:
            self._release(cid)
            # its servant is deactivated: a refused connect names no object (each port of the chain releases
            # its own, so none published is left)
            cp.properties = [nv for nv in cp.properties if nv.name not in PUBLISHED_KEYS]
        return (rc if rc != rtc.RTC_OK else rc_next), cp

    def _notify_connect_service(self, cp: Any) -> tuple[Any, Any]:
        """OpenRTM's CorbaPort (§7): a provider publishes its object under the new and the old keys, a
        consumer binds the old key ``port.<type>.<instance>`` (the instance is the port's name here)."""
        port, p = self.p.port, self.p
        key = f"{port.type_name}.{p.name}"
        if isinstance(port, ServiceProvider) and p.provider_ref is not None:
            ior = p.owner.front.orb.object_to_string(p.provider_ref)
            cp.properties.append(_nv(f"{p.owner.name}.port.{p.name}.provided.{key}", ior))
            cp.properties.append(_nv(f"port.{key}", ior))
        rc_next, cp = self._next(cp)
        if isinstance(port, ServiceConsumer):
            ior = _nv_dict(cp.properties).get(f"port.{key}", "")
            if ior.startswith("IOR:"):
                proxy = _RemoteProvider(p, ior, cp.connector_id, self._far_name(cp))
                p.owner.front.bridge.call(lambda: _bind_consumer(port, proxy))
        p.remote[cp.connector_id] = cp
        return rc_next, cp

    def _refusal(self, cp: Any) -> tuple[Any, str] | None:
        """rtcpy's own refusals of a data connection to another process (OpenRTM makes them, §5.3; README
        Deviations), with the reason: its id already names a connector of another port of this process
        (PRECONDITION_NOT_MET: ``rtcpy dis ID`` and ``cat`` name connectors by id), or the data types differ
        (BAD_PARAMETER: the bodies of one type would be read as another of the same size)."""
        rtc = _rtc()
        if (other := self._id_taken(cp.connector_id)) is not None:
            return rtc.PRECONDITION_NOT_MET, f"connector id {cp.connector_id!r} is already used by {other}"
        if (why := self._type_mismatch(cp)) is not None:
            return rtc.BAD_PARAMETER, why
        return None

    def _id_taken(self, connector_id: str) -> str | None:
        """The connector of another port of this system that has this id, described; else None."""
        port, system = self.p.port, self.p.owner.front.service.system

        def find() -> str | None:
            for c in system.connectors:
                if c.id == connector_id and port is not c.outport and port is not c.inport:
                    return f"{c.name} ({c.source} -> {c.target})"
            return None

        return self.p.owner.front.bridge.call(find)  # type: ignore[no-any-return]

    def _type_mismatch(self, cp: Any) -> str | None:
        """Why the connector's types disagree with this port's ``dataport.data_type``, or None: the type the
        connector declares (rtcon copies the source's), and each other port's, read from what that port wrote
        into the profile under ``dataport.<side>.data_type`` when it comes earlier in the list (it has run its
        notify_connect), else from its PortProfile (one call)."""
        ours = self.p.properties()["dataport.data_type"]
        text = _nv_dict(cp.properties)
        declared = text.get("dataport.data_type", "")
        if declared and not same_type(declared, ours):
            return f"the connector declares dataport.data_type {declared}, {self.p.full_name} is {ours}"
        side = "inport" if isinstance(self.p.port, OutPort) else "outport"
        ports = list(cp.ports)
        me = next((i for i, q in enumerate(ports) if q._is_equivalent(self.p.ref)), len(ports))
        for i, far in enumerate(ports):
            if i == me:
                continue
            theirs = text.get(f"dataport.{side}.data_type", "") if i < me else ""
            theirs = theirs or _far_data_type(far)
            if not same_type(theirs, ours):
                theirs = theirs or "(no dataport.data_type)"
                return f"type mismatch: the far port is {theirs}, {self.p.full_name} is {ours}"
        return None

    def _duplicate(self, cp: Any) -> bool:
        text = _nv_dict(cp.properties)
        if text.get("dataport.allow_dup_connection", "").upper() == "YES":
            return False
        others = [p for p in cp.ports if not p._is_equivalent(self.p.ref)]
        return any(o._is_equivalent(q) for o in others for known in self.p.remote.values() for q in known.ports)

    def _publish_inport(self, cp: Any) -> None:
        front = self.p.owner.front
        servant = cdr_transport.make_inport_servant()
        ref = self._activate_part(servant, cp.connector_id)
        CORBA = omniorb().CORBA
        m = stubs.openrtm()
        cp.properties.append(_nv("dataport.corba_cdr.inport_ior", front.orb.object_to_string(ref)))
        cp.properties.append(
            m.SDOPackage.NameValue("dataport.corba_cdr.inport_ref", CORBA.Any(m.OpenRTM._tc_InPortCdr, ref))
        )

    def _next(self, cp: Any) -> tuple[Any, Any]:
        ports = list(cp.ports)
        for i, p in enumerate(ports):
            if p._is_equivalent(self.p.ref):
                if i + 1 < len(ports):
                    try:
                        return ports[i + 1].notify_connect(cp)
                    except omniorb().CORBA.Exception as e:
                        log.warning("notify_connect to the next port failed: %s", _why(e))
                        return _rtc().RTC_ERROR, cp
                return _rtc().RTC_OK, cp
        return _rtc().BAD_PARAMETER, cp

    def _publish_outport(self, cp: Any) -> None:
        front = self.p.owner.front
        servant = cdr_transport.make_outport_servant()
        ref = self._activate_part(servant, cp.connector_id)
        CORBA = omniorb().CORBA
        m = stubs.openrtm()
        cp.properties.append(_nv("dataport.corba_cdr.outport_ior", front.orb.object_to_string(ref)))
        cp.properties.append(
            m.SDOPackage.NameValue("dataport.corba_cdr.outport_ref", CORBA.Any(m.OpenRTM._tc_OutPortCdr, ref))
        )

    def _activate_part(self, servant: Any, connector_id: str) -> Any:
        """Activate the InPortCdr / OutPortCdr servant of one connector half, kept under (this port, id) and
        deactivated with it (`cdr_transport.CdrTransport.release`: when the connector closes, whoever closes
        it, or when the handshake is refused); its object reference."""
        poa = self.p.owner.front.poa
        oid, ref = self.p.owner.front.activate(servant)
        servant.oid = oid
        servant.release = lambda: poa.deactivate_object(oid)
        cdr_transport.TRANSPORT.servants[cdr_transport.key(self.p.full_name, connector_id)] = servant
        return ref

    def _subscribe(self, cp: Any, far: str) -> Any:
        """The far end's InPortCdr (push, at an OutPort) or OutPortCdr (pull, at an InPort), from its IOR."""
        front = self.p.owner.front
        ior = _nv_dict(cp.properties).get(f"dataport.corba_cdr.{far}_ior", "")
        cls = stubs.openrtm().OpenRTM.InPortCdr if far == "inport" else stubs.openrtm().OpenRTM.OutPortCdr
        try:
            obj = front.orb.string_to_object(ior) if ior.startswith("IOR:") else None
            consumer = obj._narrow(cls) if obj is not None else None
        except omniorb().CORBA.Exception:
            consumer = None
        if consumer is None:
            return _rtc().BAD_PARAMETER
        cdr_transport.TRANSPORT.pending_consumers[cdr_transport.key(self.p.full_name, cp.connector_id)] = consumer
        return _rtc().RTC_OK

    def _store(self, cp: Any) -> Any:
        """The local half, made on the loop between two cycles of the owner's context."""
        text = _nv_dict(cp.properties)
        props = {
            k: v
            for k, v in text.items()
            if k.startswith("dataport.") and not k.startswith("dataport.corba_cdr.") and not k.endswith("data_type")
        }
        far = self._far_name(cp)
        try:
            self.p.owner.front.bridge.call(lambda: _attach_remote(self.p, cp.connector_id, cp.name, props, far))
        except Exception as e:
            log.warning("connect %s: %s", self.p.full_name, _clipped(str(e)))
            return _rtc().BAD_PARAMETER
        self.p.remote[cp.connector_id] = cp
        return _rtc().RTC_OK

    def _far_name(self, cp: Any) -> str:
        for p in cp.ports:
            if not p._is_equivalent(self.p.ref):
                try:
                    return str(p.get_port_profile().name)
                except omniorb().CORBA.Exception:
                    return "(another process)"
        return "(another process)"

    def _release(self, connector_id: str) -> None:
        cdr_transport.TRANSPORT.release(cdr_transport.key(self.p.full_name, connector_id))

    def disconnect(self, connector_id: str) -> Any:
        rtc = _rtc()
        cp = self.p.remote.get(connector_id)
        if cp is not None:
            return self.disconnect_remote(connector_id, cp)
        if not isinstance(self.p.port, OutPort | InPort):
            for cp, consumer in self.p.local_services():
                if cp.connector_id == connector_id:  # the file's binding in this process: the consumer unbound
                    front = self.p.owner.front
                    front.bridge.call(functools.partial(setattr, consumer.port, "provider", None))
                    return rtc.RTC_OK
            return rtc.BAD_PARAMETER
        if not any(cp.connector_id == connector_id for cp in self.p.connector_profiles()):
            return rtc.BAD_PARAMETER
        try:
            self.p.owner.front.bridge.handle("dis", {"connector_id": connector_id})
        except (SystemServiceError, TimeoutError) as e:
            log.warning("disconnect %s: %s", connector_id, e)
            return rtc.RTC_ERROR
        return rtc.RTC_OK

    def disconnect_remote(self, connector_id: str, cp: Any) -> Any:
        """§5.4 for a connector to another process: notify_disconnect on its ports in list order, the first
        that answers (each tells the next; this port drops its half when its turn comes); RTC_ERROR, and this
        half dropped, when none answers. Outgoing calls: never on the loop's thread."""
        for p in cp.ports:
            try:
                return p.notify_disconnect(connector_id)
            except omniorb().CORBA.Exception:
                continue
        self._drop(connector_id)
        return _rtc().RTC_ERROR

    def notify_disconnect(self, connector_id: str) -> Any:
        rtc = _rtc()
        cp = self.p.remote.get(connector_id)
        if cp is None:
            return self.disconnect(connector_id)
        rc = rtc.RTC_OK
        ports = list(cp.ports)
        for i, p in enumerate(ports):
            if p._is_equivalent(self.p.ref) and i + 1 < len(ports):
                try:
                    rc = ports[i + 1].notify_disconnect(connector_id)
                except omniorb().CORBA.Exception:
                    rc = rtc.RTC_OK  # a later port that is gone is skipped
                break
        self._drop(connector_id)
        return rc

    def _drop(self, connector_id: str) -> None:
        self.p.remote.pop(connector_id, None)
        self._release(connector_id)
        port = self.p.port
        if isinstance(port, ServiceConsumer | ServiceProvider):
            if isinstance(port, ServiceConsumer):
                self.p.owner.front.bridge.call(lambda: _unbind_consumer(port, connector_id))
            return

        def close() -> Any:
            for c in list(port.connectors):
                if c.id == connector_id:
                    return _between_cycles(self.p, c.close)
            return None

        with contextlib.suppress(Exception):
            self.p.owner.front.bridge.call(close)

    def disconnect_all(self) -> Any:
        rc = _rtc().RTC_OK
        for cp in self.p.connector_profiles():
            r = self.disconnect(cp.connector_id)
            if r != _rtc().RTC_OK:
                rc = r
        return rc


def _provider_servant(p: _Port) -> Any:
    """A servant of the provided interface's skeleton (omniORB's, from our IDL) whose operations go to the
    provider through the service's ``call`` verb; OBJECT_NOT_EXIST while the owner is not ACTIVE (§7)."""
    import omniORB

    stubs.ours()
    repo = f"IDL:{p.port.type_name.replace('::', '/')}:1.0"
    skeleton = omniORB.skeletonMapping.get(repo)
    if skeleton is None:
        raise KeyError(f"{p.full_name}: no CORBA skeleton of {repo}")

    def operation(name: str) -> Callable[..., Any]:
        def call(self: Any, *args: Any) -> Any:
            CORBA = omniorb().CORBA
            if p.owner.component.lifecycle_state is not LifeCycleState.ACTIVE:
                raise CORBA.OBJECT_NOT_EXIST(0, CORBA.COMPLETED_NO)
            try:
                result = p.owner.front.bridge.handle("call", {"port": p.full_name, "method": name, "args": list(args)})
            except (SystemServiceError, TimeoutError) as e:
                log.warning("%s %s: %s", p.full_name, name, e)
                raise CORBA.TRANSIENT(0, CORBA.COMPLETED_NO) from None
            return result

        return call

    methods = {op: operation(op) for op in operations(p.port.interface)}
    return type(f"{p.port.type_name}Servant", (skeleton,), methods)()


class _RemoteProvider:
    """What a consumer port calls when its provider is in another process: each call in the front end's
    executor (never on the loop), with omniORB's call timeout."""

    def __init__(self, p: _Port, ior: str, connector_id: str, far: str = "") -> None:
        self.front = p.owner.front
        self.connector_id = connector_id
        self.far = far  # the provider's port name as it says (INSTANCE.PORT), for messages
        stubs.ours()
        import omniORB

        cls = omniORB.objrefMapping.get(f"IDL:{p.port.type_name.replace('::', '/')}:1.0")
        obj = self.front.orb.string_to_object(ior)
        self.obj = obj._narrow(cls) if cls is not None else obj
        self.full_name = f"(another process) {p.port.type_name}"

    async def call(self, operation: str, *args: Any) -> Any:
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self.front._calls, lambda: getattr(self.obj, operation)(*args))


def _bind_consumer(port: ServiceConsumer[Any], proxy: _RemoteProvider) -> None:
    port.provider = proxy  # type: ignore[assignment]  # duck-typed: call() and full_name


def _bound_to_provider(consumer: ServiceConsumer[Any], provider: Any) -> bool:
    return consumer.provider is provider


def _unbind_consumer(port: ServiceConsumer[Any], connector_id: str) -> None:
    if isinstance(port.provider, _RemoteProvider) and port.provider.connector_id == connector_id:
        port.provider = None


async def _between_cycles(p: _Port, action: Callable[[], Any]) -> Any:
    """`action()` while no cycle of the port owner's context runs."""
    ec = p.owner.component.ec

    async def run() -> Any:
        return action()

    return await (ec.run_between_cycles(run) if ec is not None else run())


async def _attach_remote(p: _Port, connector_id: str, name: str, props: dict[str, str], far: str) -> None:
    """This process's half of a corba_cdr connector at port `p`, listed among the system's connectors."""
    port = p.port
    system = p.owner.front.service.system
    profile = ConnectorProfile.from_properties(props)
    out = isinstance(port, OutPort)
    source, target = (p.full_name, far) if out else (far, p.full_name)
    c = Connector(profile, source=source, target=target, connector_id=connector_id, name=name)

    def attach() -> None:
        if out:
            c.outport = port
            transport("corba_cdr").build(c, port, None)
        else:
            c.inport = port
            port._agrees(profile)
            transport("corba_cdr").build(c, None, port)
        port._attach(c)
        system.connectors.append(c)
        c.on_close(system._forget)  # as build.py's connectors: kept, closed, in the run's report
        c.fire(Listener.ON_CONNECT, None)

    await _between_cycles(p, attach)


class _Configuration:
    """SDOPackage::Configuration over the instance's configuration sets (§8), through the service's ``conf``.

    OpenRTM's NotAvailable quirk (no active set after any change until an activation) is not imitated: rtcpy
    applies a change of the active set at once, validated, so there is always an active set, and rtconf's
    ``set`` without ``-s`` keeps working after a change."""

    def __init__(self, owner: _Component) -> None:
        self.o = owner

    def _sets(self) -> tuple[list[Any], str]:
        c = self.o.component

        def read() -> tuple[dict[str, dict[str, str]], str]:
            conf = c.configuration
            out: dict[str, dict[str, str]] = {}
            for name in conf.sets:
                try:
                    values = conf.resolve(name).model_dump()
                except Exception:
                    values = conf.raw(name)
                out[name] = {k: _text(v) for k, v in values.items()}
            if conf.widgets:
                out["__widget__"] = {k: _text(v) for k, v in conf.widgets.items()}
            constraints = conf.constraint_texts()
            if constraints:
                out["__constraints__"] = constraints
            return out, c.active_set

        sets, active = self.o.front.bridge.call(read)
        SDO = stubs.openrtm().SDOPackage
        return [SDO.ConfigurationSet(n, "", _nvlist(v)) for n, v in sets.items()], active

    def get_configuration_sets(self) -> list[Any]:
        return self._sets()[0]

    def get_configuration_set(self, set_id: str) -> Any:
        SDO = stubs.openrtm().SDOPackage
        if not set_id:
            raise SDO.InternalError("empty configuration set id")
        for s in self._sets()[0]:
            if s.id == set_id:
                return s
        raise SDO.InternalError("No such ConfigurationSet")

    def get_active_configuration_set(self) -> Any:
        sets, active = self._sets()
        for s in sets:
            if s.id == active:
                return s
        raise stubs.openrtm().SDOPackage.NotAvailable("no active configuration set")

    def set_configuration_set_values(self, cs: Any) -> bool:
        """Each value that differs from the set's is set through the service (validated, bounds named); a
        refused value raises InvalidParameter with the service's message, and the old value stays."""
        SDO = stubs.openrtm().SDOPackage
        if not cs.id:
            raise SDO.InvalidParameter("empty configuration set id")
        current = {s.id: _nv_dict(s.configuration_data) for s in self._sets()[0]}
        if cs.id not in current or cs.id.startswith("__"):
            return False
        for name, value in _nv_dict(cs.configuration_data).items():
            if current[cs.id].get(name) == value:
                continue
            try:
                self.o.front.bridge.handle(
                    "conf", {"instance": self.o.name, "action": "set", "set": cs.id, "param": name, "value": value}
                )
            except (SystemServiceError, TimeoutError) as e:
                raise SDO.InvalidParameter(str(e)) from None
        return True

    def activate_configuration_set(self, set_id: str) -> bool:
        SDO = stubs.openrtm().SDOPackage
        if not set_id:
            raise SDO.InvalidParameter("empty configuration set id")
        if set_id.startswith("_"):
            raise SDO.InternalError(f"{set_id} is a hidden set")
        try:
            self.o.front.bridge.handle("conf", {"instance": self.o.name, "action": "act", "set": set_id})
        except (SystemServiceError, TimeoutError) as e:
            raise SDO.InternalError(str(e)) from None
        return True

    def add_configuration_set(self, cs: Any) -> bool:
        return False  # sets come from the system file and the component's configuration files

    def remove_configuration_set(self, set_id: str) -> bool:
        return False

    def get_configuration_parameters(self) -> list[Any]:
        return []

    def get_configuration_parameter_values(self) -> list[Any]:
        return []

    def get_configuration_parameter_value(self, name: str) -> Any:
        raise stubs.openrtm().SDOPackage.InvalidParameter("not supported")

    def set_configuration_parameter(self, name: str, value: Any) -> bool:
        return False

    def get_device_profile(self) -> Any:
        return stubs.openrtm().SDOPackage.DeviceProfile("", "", "", "", [])

    def get_service_profiles(self) -> list[Any]:
        return []

    def add_service_profile(self, sp: Any) -> bool:
        return False

    def remove_service_profile(self, service_id: str) -> bool:
        return False

    def set_device_profile(self, dp: Any) -> bool:
        return False

    def add_organization(self, org: Any) -> bool:
        return False

    def remove_organization(self, org_id: str) -> bool:
        return False
