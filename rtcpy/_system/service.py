"""The system service: every operation on a running `System`, for every front end.

The control socket (`rtcpy/_front/control.py`) is one front end; CORBA servants, a browser view and a
recorder are the next. None of them reaches into a component, port or connector: they call this service,
which validates each request (a pydantic model: bounded strings, sizes and counts), runs it with a timeout,
makes connector and port changes between two cycles of every context concerned (so they never race a cycle),
and raises one exception type, `SystemServiceError`, whose message is meant for a user.

    verb       request                                  result
    ping       -                                        {system, pid, phase, file (absolute)}
    source     -                                        {file, text, error}: the system file as it was loaded
    ls         -                                        [{instance, type, state, active_set, context}]
    profile    instance          (alias: cat)           the instance: ports (IDL types, connectors with ids and
                                                        counters), configuration and its sets, its context
    act, deact, reset   instance                        {instance, state}
    conf       instance, action (list|act|set|describe), set, param, value
    con        source, target, properties, connector_id   the connector: {id, name, from, to, properties, stats}
    dis        connector_id | source and target         {removed: [ids]}
    set_rate   context, rate [Hz]                       {context, rate}
    call       port, method, args                       the operation's result
    observe    port, count                              a `Subscription` (`subscribe`): a bounded stream
    exit       -                                        {stopping: true}

Until the system has started, read-only verbs answer at once and the others wait for it (at most
`start_wait` seconds), so a `rtcpy act` right after `rtcpy run` neither fails nor races the start-up.

Observing a port costs its writer one append per datum, whatever the number of subscribers: one observer per
port feeds a bounded inbox; a pump task, off the cycle, hands each datum to the subscribers in chunks and
yields between chunks, so a thousand clients never delay a deadline by more than a chunk. Each subscriber
takes a datum without blocking or drops it (counted); the front end encodes a datum once for all its clients
(`Datum.encoded`).
"""

from __future__ import annotations

import asyncio
import inspect
import logging
import os
import typing
from collections import deque
from collections.abc import Awaitable, Callable, Coroutine
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, JsonValue, StringConstraints, ValidationError

from .._config.params import describe_parameters
from .._config.sets import ConfigurationError
from .._core.component import DataFlowComponent, LifeCycleState, StateError
from .._core.context import MAX_RATE, MIN_RATE, PeriodicExecutionContext
from .._jsonable import jsonable
from .._ports.connector import Connector
from .._ports.ports import InPort, OutPort, PortError
from .._ports.services import ServiceConsumer, ServiceError, ServiceProvider, operations
from .build import System
from .checks import Problem, new_problems, view_of

__all__ = ["Datum", "Subscription", "SystemService", "SystemServiceError", "describe_type"]

log = logging.getLogger("rtcpy.service")


class SystemServiceError(Exception):
    """A request the system refused, could not do, or did not finish in time; the message says which."""


# -- requests --------------------------------------------------------------------------------------------
Name = Annotated[str, StringConstraints(min_length=1, max_length=256)]
PortRef = Annotated[str, StringConstraints(min_length=1, max_length=513)]  # INSTANCE.PORT
Text = Annotated[str, StringConstraints(max_length=4096)]
Scalar = bool | int | float | Text


class Request(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class Empty(Request):
    pass


class InstanceRequest(Request):
    instance: Name


class ConfRequest(Request):
    instance: Name
    action: Literal["list", "act", "set", "describe"] = "list"
    set: Name | None = None
    param: Name | None = None
    value: Scalar | Annotated[list[Scalar], Field(max_length=4096)] | None = None


class ConnectRequest(Request):
    source: PortRef
    target: PortRef
    properties: Annotated[dict[Name, Scalar], Field(max_length=64)] = Field(default_factory=dict)
    connector_id: Name | None = None


class DisconnectRequest(Request):
    connector_id: Name | None = None
    source: PortRef | None = None
    target: PortRef | None = None


class SetRateRequest(Request):
    context: Name
    rate: float = Field(ge=MIN_RATE, le=MAX_RATE, allow_inf_nan=False, description="[Hz]")


class CallRequest(Request):
    port: PortRef
    method: Annotated[str, StringConstraints(max_length=128)] | None = None
    args: Annotated[list[JsonValue], Field(max_length=64)] = Field(default_factory=list)


class CryoRequest(Request):
    output: Annotated[str, StringConstraints(max_length=4096)] = Field(description="where the file will be written")


class ObserveRequest(Request):
    port: PortRef
    count: int | None = Field(default=None, ge=1, le=1_000_000, description="stop after this many data")


def _invalid(verb: str, e: ValidationError) -> SystemServiceError:
    parts = []
    for err in e.errors()[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "request"
        text = f"{loc}: {err['msg']}"
        if err["type"] not in ("missing", "extra_forbidden"):
            text += f" (found {_short(err.get('input'))})"
        elif err["type"] == "extra_forbidden":
            text = f"unknown field {loc!r}"
        parts.append(text)
    more = len(e.errors()) - 3
    return SystemServiceError(f"{verb}: " + "; ".join(parts) + (f" (and {more} more)" if more > 0 else ""))


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 1] + "…"


# -- observing ---------------------------------------------------------------------------------------------
@dataclass(eq=False)
class Datum:
    """One datum a port wrote (or received), as every subscriber of that port sees it."""

    seq: int  # 1, 2, ...: data the port passed since the tap opened (a gap is data dropped on the way)
    value: Any
    _encoded: dict[str, bytes] = field(default_factory=dict, repr=False)

    def encoded(self, key: str, encode: Callable[[Datum], bytes]) -> bytes:
        """`encode(self)`, computed once per `key` for all subscribers (JSON for the socket, CDR for CORBA)."""
        data = self._encoded.get(key)
        if data is None:
            data = self._encoded[key] = encode(self)
        return data


class Subscription:
    """One consumer of a port's data. `offer(datum) -> bool` belongs to the front end: called off the cycle,
    once per datum, it must not block; it returns False when it dropped the datum (its consumer is slow).

    `done` resolves with why the stream ended: "count" (the `count` asked for was sent), "closed" (by the
    consumer), "stopped" (the system stops)."""

    def __init__(self, port: str, type_name: str, offer: Callable[[Datum], bool], count: int | None) -> None:
        self.port, self.type_name = port, type_name
        self._offer = offer
        self.count = count
        self.sent = 0
        self.dropped = 0  # offered but not taken: the consumer was slow
        self.done: asyncio.Future[str] = asyncio.get_running_loop().create_future()
        self.tap: _Tap | None = None  # the port's tap, once subscribed

    def _take(self, datum: Datum) -> None:
        if self.done.done():
            return
        if self._offer(datum):
            self.sent += 1
        else:
            self.dropped += 1
        if self.count is not None and self.sent >= self.count:
            self._end("count")

    def _end(self, reason: str) -> None:
        if self.done.done():
            return
        self.done.set_result(reason)
        if self.tap is not None:
            self.tap.remove(self)

    def close(self) -> None:
        """Stop receiving (the consumer went away); the port's observer goes when its last subscriber does."""
        self._end("closed")

    def stats(self) -> dict[str, Any]:
        """sent and dropped for this subscriber; dropped_upstream: data the port passed that no subscriber
        was offered (the pump fell behind the writer)."""
        return {
            "port": self.port,
            "sent": self.sent,
            "dropped": self.dropped,
            "dropped_upstream": self.tap.dropped if self.tap is not None else 0,
        }


class _Tap:
    """The one observer of one port, shared by all its subscribers (module docstring)."""

    INBOX = 256  # data waiting for the pump; beyond, the oldest is dropped (counted)
    CHUNK = 32  # subscribers served between two yields to the loop

    def __init__(self, service: SystemService, ref: str, port: Any) -> None:
        self.service, self.ref, self.port = service, ref, port
        self.subscribers: list[Subscription] = []
        self.inbox: deque[tuple[int, Any]] = deque()
        self.seq = 0
        self.dropped = 0
        self._wake = asyncio.Event()
        self._observer: Any = None
        self._opened = asyncio.Event()
        self._pump: asyncio.Task[None] | None = None
        self.closing = False

    def on_value(self, value: Any) -> None:
        """The observer: runs inside the writer's cycle, so O(1) and nothing that can fail."""
        self.seq += 1
        if len(self.inbox) >= self.INBOX:
            self.inbox.popleft()
            self.dropped += 1
        self.inbox.append((self.seq, value))
        self._wake.set()

    async def open(self) -> None:
        def attach() -> None:
            self._observer = self.port.observe(self.on_value)

        try:
            await self.service._between_cycles([self.port.owner], attach)
        finally:
            self._opened.set()
        self._pump = asyncio.get_running_loop().create_task(self._run(), name=f"observe {self.ref}")

    async def _run(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            while self.inbox:
                seq, value = self.inbox.popleft()
                datum = Datum(seq, value)
                subscribers = list(self.subscribers)
                for i in range(0, len(subscribers), self.CHUNK):
                    if i:
                        await asyncio.sleep(0)
                    for s in subscribers[i : i + self.CHUNK]:
                        try:
                            s._take(datum)
                        except Exception:  # a front end's offer failed: that subscriber ends, the others go on
                            log.exception("subscriber of %s failed", self.ref)
                            s._end("failed")
                await asyncio.sleep(0)

    def remove(self, s: Subscription) -> None:
        if s in self.subscribers:
            self.subscribers.remove(s)
        if not self.subscribers:
            self.service._tap_empty(self)

    async def close(self) -> None:
        await self._opened.wait()
        if self._pump is not None:
            self._pump.cancel()
            await asyncio.wait([self._pump])
        observer, self._observer = self._observer, None
        if observer is not None:
            await self.service._between_cycles([self.port.owner], observer.close)


# -- describing ------------------------------------------------------------------------------------------
def _signature(interface: Any, op: str) -> inspect.Signature:
    """The operation's signature without `self`, annotations resolved (`Annotated[int, Short]` → `short`)."""
    try:
        sig = inspect.signature(getattr(interface, op), eval_str=True)
    except (NameError, TypeError):
        sig = inspect.signature(getattr(interface, op))
    params = list(sig.parameters.values())
    if params and params[0].name == "self":
        params = params[1:]
    return sig.replace(parameters=params)


def _format_signature(op: str, sig: inspect.Signature) -> str:
    def ann(a: Any) -> str:
        if typing.get_origin(a) is typing.Annotated:  # an IDL marker: its IDL name (short, double, …)
            return repr(typing.get_args(a)[1])
        return a if isinstance(a, str) else getattr(a, "__name__", str(a))

    params = ", ".join(
        p.name + (f": {ann(p.annotation)}" if p.annotation is not inspect.Parameter.empty else "")
        for p in sig.parameters.values()
    )
    ret = f" -> {ann(sig.return_annotation)}" if sig.return_annotation is not inspect.Signature.empty else ""
    return f"{op}({params}){ret}"


def _operations(interface: Any) -> list[str]:
    return [_format_signature(op, _signature(interface, op)) for op in operations(interface)]


def _declared_port(name: str, decl: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"name": name, "direction": decl.direction, "type": decl.type_name}
    if isinstance(decl, ServiceProvider | ServiceConsumer):
        d["operations"] = _operations(decl.interface)
    return d


def describe_type(cls: type[DataFlowComponent]) -> dict[str, Any]:
    """What a component type declares, for `rtcpy describe TYPE` and `conf INST describe` (as ROS 2's
    `ros2 param describe` and rtcprof): ports with IDL types, and every parameter with type, default,
    unit, bounds (the raw ones and OpenRTM's constraint text) and description; the events it declares."""
    params = []
    for p in describe_parameters(cls.Config):
        d = p.as_dict()
        d.update({k: getattr(p, k) for k in ("ge", "gt", "le", "lt", "max_length") if getattr(p, k) is not None})
        if p.choices:
            d["choices"] = list(p.choices)
        if p.allow_inf:
            d["allow_inf"] = True
        params.append(d)
    doc = inspect.getdoc(cls) or ""
    events = getattr(cls, "events", None)
    return jsonable(
        {
            "type": cls.type_name,
            "class": f"{cls.__module__}:{cls.__qualname__}",
            "summary": doc.split("\n\n")[0].replace("\n", " "),
            "ports": [_declared_port(n, d) for n, d in cls.declared_ports().items()],
            "parameters": params,
            "events": dict(events) if isinstance(events, dict) else None,
            "min_rate": cls.min_rate,  # [Hz] the slowest context rate it is safe at (None: any)
        }
    )


# -- the service -----------------------------------------------------------------------------------------
Phase = Literal["starting", "running", "stopping", "stopped"]
_REFUSED = (KeyError, ValueError, TypeError, PortError, ServiceError, ConfigurationError, StateError)


class SystemService:
    """Operations on one `System` (module docstring). `timeout` [s] bounds every operation's answer (one
    that takes longer goes on in the background, owned by the service); `start_wait` [s] is how long a
    mutating request waits for the system to finish starting."""

    def __init__(self, system: System, *, timeout: float = 10.0, start_wait: float = 10.0) -> None:
        self.system = system
        self._abs_file = os.path.abspath(system.file) if system.file is not None else None
        self.timeout = timeout
        self.start_wait = start_wait
        self.phase: Phase = "starting"
        self.on_exit: Callable[[], None] | None = None
        self._running = asyncio.Event()
        self._taps: dict[str, _Tap] = {}
        self._subscriptions: set[Subscription] = set()
        self._background: set[asyncio.Task[Any]] = set()
        self._changes = asyncio.Lock()  # configuration and rate changes, judged and applied one at a time
        self._verbs: dict[str, tuple[type[Request], Callable[[Any], Awaitable[Any]], bool]] = {
            # verb: (request model, operation, waits for the system to be running)
            "ping": (Empty, self.ping, False),
            "ls": (Empty, self.ls, False),
            "profile": (InstanceRequest, self.profile, False),
            "cat": (InstanceRequest, self.profile, False),
            "act": (InstanceRequest, self.activate, True),
            "deact": (InstanceRequest, self.deactivate, True),
            "reset": (InstanceRequest, self.reset, True),
            "conf": (ConfRequest, self.conf, True),  # list and describe do not wait
            "con": (ConnectRequest, self.connect, True),
            "dis": (DisconnectRequest, self.disconnect, True),
            "set_rate": (SetRateRequest, self.set_rate, True),
            "call": (CallRequest, self.call, True),
            "exit": (Empty, self.exit, False),
            "cryo": (CryoRequest, self.cryo, True),
            "source": (Empty, self.source, False),
        }

    # -- phases (set by the runner) ---------------------------------------------------------------------
    def started(self) -> None:
        self.phase = "running"
        self._running.set()

    async def close(self) -> None:
        """The system stops: refuse new work, end every stream ("stopped"), remove the observers, and wait
        (at most `timeout`) for operations still running in the background."""
        self.phase = "stopping"
        self._running.set()  # waiters wake and see "stopping"
        for s in list(self._subscriptions):
            s._end("stopped")
        for tap in list(self._taps.values()):
            self._tap_empty(tap)
        if self._background:
            await asyncio.wait(set(self._background), timeout=self.timeout)
        self.phase = "stopped"

    # -- one entry for front ends that speak verbs ----------------------------------------------------------
    def request_model(self, verb: str) -> type[Request]:
        return self._verb(verb)[0]

    async def handle(self, verb: str, payload: dict[str, Any]) -> Any:
        """Validate `payload` for `verb`, run the operation, return its JSON-able result."""
        model, operation, needs_running = self._verb(verb)
        try:
            request = model.model_validate(payload)
        except ValidationError as e:
            raise _invalid(verb, e) from None
        if needs_running and not (isinstance(request, ConfRequest) and request.action in ("list", "describe")):
            await self._until_running(verb)
        elif self.phase in ("stopping", "stopped") and verb not in ("ping", "source", "ls", "profile", "cat", "exit"):
            raise SystemServiceError(f"{verb}: system {self.system.name} is stopping")
        return jsonable(await self._bounded(verb, operation(request)))

    def _verb(self, verb: str) -> tuple[type[Request], Callable[[Any], Awaitable[Any]], bool]:
        if verb in ("observe", "print"):
            raise SystemServiceError(f"{verb} is a stream: front ends call SystemService.subscribe")
        try:
            return self._verbs[verb]
        except KeyError:
            known = ", ".join([*self._verbs, "observe"])
            raise SystemServiceError(f"unknown verb {_short(verb)}; verbs: {known}") from None

    async def _until_running(self, verb: str) -> None:
        if self.phase == "starting":
            done, _ = await asyncio.wait([asyncio.ensure_future(self._running.wait())], timeout=self.start_wait)
            if not done:
                raise SystemServiceError(
                    f"{verb}: system {self.system.name} is still starting after {self.start_wait:g} s; try again"
                )
        if self.phase != "running":
            raise SystemServiceError(f"{verb}: system {self.system.name} is stopping")

    async def _bounded(self, verb: str, work: Awaitable[Any]) -> Any:
        """Run `work` as a task the service owns; answer within `timeout`, or say that it goes on (a
        transition cancelled half-way would leave a component between states)."""
        task = asyncio.ensure_future(work)
        self._background.add(task)
        try:
            done, _ = await asyncio.wait([task], timeout=self.timeout)
        finally:
            if not task.done():  # timed out, or the front end went away: finish alone, say what happened
                task.add_done_callback(self._background_done)
        if not done:
            raise SystemServiceError(f"{verb} did not finish within {self.timeout:g} s; it goes on in the background")
        self._background.discard(task)
        try:
            return task.result()
        except SystemServiceError:
            raise
        except TimeoutError as e:
            raise SystemServiceError(f"{verb}: {e or 'timed out'}") from None
        except _REFUSED as e:
            text = e.args[0] if isinstance(e, KeyError) and e.args else str(e)
            raise SystemServiceError(str(text)) from None
        except Exception as e:
            log.exception("%s failed", verb)
            raise SystemServiceError(f"{verb} failed: {type(e).__name__}: {e} (see the system's log)") from None

    async def _between_cycles(self, components: list[Any], action: Callable[[], Any]) -> Any:
        """Run `action()` while no cycle of any context of `components` runs (their locks, by context id)."""
        contexts = sorted({c.ec for c in components if c is not None and c.ec is not None}, key=lambda e: e.id)

        async def step(i: int) -> Any:
            if i == len(contexts):
                return action()
            return await contexts[i].run_between_cycles(lambda: step(i + 1))

        return await step(0)

    # -- operations ----------------------------------------------------------------------------------------
    def _file(self) -> str | None:
        """The system file's absolute path, resolved when the service was made (the runner's cwd then), None
        when the system was built in code."""
        return self._abs_file

    async def ping(self, _: Empty) -> dict[str, Any]:
        return {"system": self.system.name, "pid": os.getpid(), "phase": self.phase, "file": self._file()}

    async def source(self, _: Empty) -> dict[str, Any]:
        """The system file as the system loaded it: its absolute path and its text (what a recorder, in this
        process or through the socket, stores), never what is at that path now; `error` says why there is no
        text (None when there is)."""
        text = self.system.source.text
        error = None
        if text is None:
            error = "built in code, from no file" if self.system.file is None else "its text was not kept"
        return {"file": self._file(), "text": text, "error": error}

    async def ls(self, _: Empty) -> list[dict[str, Any]]:
        return [
            {
                "instance": n,
                "type": c.type_name,
                "state": c.lifecycle_state.value,
                "active_set": c.active_set,
                "context": c.ec.name if c.ec else None,
            }
            for n, c in self.system.components.items()
        ]

    def _component(self, name: str) -> DataFlowComponent:
        try:
            return self.system.component(name)
        except KeyError as e:
            raise SystemServiceError(str(e.args[0])) from None

    def _port(self, ref: str) -> Any:
        try:
            return self.system.port(ref)
        except KeyError as e:
            raise SystemServiceError(str(e.args[0])) from None

    async def profile(self, req: InstanceRequest) -> dict[str, Any]:
        c = self._component(req.instance)
        d = c.describe()
        ports = []
        for p in d["ports"]:
            port = c.ports[p["name"]]
            if isinstance(port, InPort | OutPort):
                p["connectors"] = [k.describe() for k in port.connectors]
                tap = self._taps.get(port.full_name)
                p["observers"] = len(tap.subscribers) if tap is not None else 0
            elif isinstance(port, ServiceProvider | ServiceConsumer):
                p["operations"] = _operations(port.interface)
            ports.append(p)
        d["ports"] = ports
        ec = c.ec
        d["execution_context"] = None
        if ec is not None:
            d["execution_context"] = {**ec.describe(), "rate": getattr(ec, "rate", None)}
        return d

    async def _transition(self, req: InstanceRequest, which: str) -> dict[str, Any]:
        c = self._component(req.instance)
        ec = c.ec
        if ec is None:
            raise SystemServiceError(f"{c.instance_name} has no execution context")
        fn = {"act": ec.activate_component, "deact": ec.deactivate_component, "reset": ec.reset_component}[which]
        state = await fn(c)
        if which == "act" and state is LifeCycleState.ERROR:
            raise SystemServiceError(f"{c.instance_name} entered ERROR on activation: {c.last_error}")
        if which == "reset" and state is LifeCycleState.ERROR:
            raise SystemServiceError(f"{c.instance_name} stays in ERROR: {c.last_error}")
        return {"instance": c.instance_name, "state": state.value}

    async def activate(self, req: InstanceRequest) -> dict[str, Any]:
        return await self._transition(req, "act")

    async def deactivate(self, req: InstanceRequest) -> dict[str, Any]:
        return await self._transition(req, "deact")

    async def reset(self, req: InstanceRequest) -> dict[str, Any]:
        return await self._transition(req, "reset")

    async def conf(self, req: ConfRequest) -> dict[str, Any]:
        c = self._component(req.instance)
        if req.action == "act":
            if req.set is None:
                raise SystemServiceError("conf act: which set? (conf INST act SET)")
            async with self._changes:
                self._refuse_unsafe(c, c.configuration.resolve(req.set), f"conf act {req.set}")
                await c.activate_config_set(req.set)
        elif req.action == "set":
            if req.param is None or req.value is None:
                raise SystemServiceError("conf set: give a parameter and a value (conf INST set PARAM VALUE)")
            async with self._changes:
                if (req.set or c.active_set) == c.active_set:  # another set is judged when it is activated
                    c.configuration._known(req.param, "set")
                    proposed = c.configuration.resolve(c.active_set, {req.param: req.value})
                    self._refuse_unsafe(c, proposed, f"conf set {req.param}")
                await c.set_config(req.param, req.value, req.set)
        result: dict[str, Any] = {
            "instance": c.instance_name,
            "active_set": c.active_set,
            "values": c.config.model_dump(),
            **c.configuration.describe(),
        }
        if req.action == "describe":
            result["describe"] = describe_type(type(c))
        return result

    async def connect(self, req: ConnectRequest) -> dict[str, Any]:
        src, dst = self._port(req.source), self._port(req.target)
        async with self._changes:
            self._refuse_unsafe_connection(req.source, req.target, True, f"con {req.source} {req.target}")
            conn = await self._between_cycles(
                [src.owner, dst.owner],
                lambda: self.system.connect(
                    req.source, req.target, dict(req.properties), connector_id=req.connector_id
                ),
            )
        return conn.describe()

    #: Set by a front end that makes connectors with one half in another process (the CORBA front end): told
    #: of ``dis ID`` of such a half, it disconnects the far ends too (False: not one of its connectors).
    far_disconnect: Callable[[Connector], Awaitable[bool]] | None = None

    async def _disconnect_far(self, c: Connector) -> bool:
        """``dis`` of a connector half whose other half is in another process: the far end is told by the front
        end that made it (as rtshell's rtdis does, OpenRTM §5.4), else it would put into a half that is gone
        for ever. True when a front end did; the service closes whatever is left open."""
        hook = self.far_disconnect
        if hook is None or (c.outport is None) == (c.inport is None):
            return False
        return await hook(c)

    async def disconnect(self, req: DisconnectRequest) -> dict[str, Any]:
        if req.connector_id is not None:
            if req.source is not None or req.target is not None:
                raise SystemServiceError("dis: give a connector id, or the two ports, not both")
            try:
                c = self.system.connector(req.connector_id)
            except KeyError as e:
                raise SystemServiceError(str(e.args[0])) from None
            owners = [p.owner for p in (c.outport, c.inport) if p is not None]
            async with self._changes:
                self._refuse_unsafe_connection(c.source, c.target, False, f"dis {c.id}")
                await self._disconnect_far(c)
                if not c.closed:
                    await self._between_cycles(owners, c.close)
            return {"removed": [c.id]}
        if req.source is None or req.target is None:
            raise SystemServiceError("dis: give a connector id, or the two ports (dis A.OUT B.IN)")
        src, dst = self._port(req.source), self._port(req.target)
        if not any(c.inport is dst for c in getattr(src, "connectors", ())):
            raise SystemServiceError(f"{req.source} and {req.target} are not connected")
        async with self._changes:
            self._refuse_unsafe_connection(req.source, req.target, False, f"dis {req.source} {req.target}")
            removed = await self._between_cycles(
                [src.owner, dst.owner], lambda: self.system.disconnect_ports(req.source or "", req.target or "")
            )
        return {"removed": removed}

    async def set_rate(self, req: SetRateRequest) -> dict[str, Any]:
        ec = self.system.contexts.get(req.context)
        if ec is None:
            raise SystemServiceError(f"no context {req.context!r}; contexts: {', '.join(self.system.contexts)}")
        if not isinstance(ec, PeriodicExecutionContext):
            raise SystemServiceError(f"context {req.context} is {ec.kind}: only a periodic context has a rate")
        async with self._changes:
            view = view_of(self.system)
            self._refuse(new_problems(view, view.with_rate(ec.name, req.rate)), f"set_rate {ec.name} {req.rate:g}")
            await ec.run_between_cycles(lambda: ec.set_rate(req.rate))
        return {"context": ec.name, "rate": ec.rate}

    def _refuse_unsafe(self, c: DataFlowComponent, proposed: Any, what: str) -> None:
        """SystemServiceError when the proposed values of `c` add a problem a system check finds
        (rtcpy._system.checks): the change is not applied, the old values stay."""
        view = view_of(self.system)
        self._refuse(new_problems(view, view.with_config(c.instance_name, proposed)), what)

    def _refuse_unsafe_connection(self, source: str, target: str, connected: bool, what: str) -> None:
        """SystemServiceError when making (or removing) the data connection source → target adds a problem a
        system check finds (unplugging the scan, then turning it away, then plugging it back: each step is
        judged)."""
        view = view_of(self.system)
        self._refuse(new_problems(view, view.with_connection(source, target, connected=connected)), what)

    @staticmethod
    def _refuse(problems: list[Problem], what: str) -> None:
        if problems:
            reasons = "; ".join(str(p) for p in problems)
            raise SystemServiceError(f"{what} refused, the old value kept: {reasons}")

    async def call(self, req: CallRequest) -> Any:
        port = self._port(req.port)
        if not isinstance(port, ServiceProvider):
            raise SystemServiceError(f"{req.port} is not a provided service port")
        ops = _operations(port.interface)
        if req.method is None or req.method == "":
            raise SystemServiceError(f"name an operation of {req.port} ({port.type_name}): {', '.join(ops)}")
        if req.method not in operations(port.interface):
            raise SystemServiceError(f"{port.type_name} has no operation {req.method!r}; operations: {', '.join(ops)}")
        sig = _signature(port.interface, req.method)
        try:
            sig.bind(*req.args)
        except TypeError:
            n = len(sig.parameters)
            takes = "no arguments" if n == 0 else f"{n} argument{'s' if n > 1 else ''}"
            given = ", ".join(_short(a, 20) for a in req.args)
            raise SystemServiceError(
                f"{req.port} {_format_signature(req.method, sig)} takes {takes}; given {len(req.args)}"
                + (f" ({given})" if given else "")
            ) from None
        try:
            return await port.call(req.method, *req.args)
        except Exception as e:  # the provider's failure, not the service's
            raise SystemServiceError(f"{req.port} {req.method} raised {type(e).__name__}: {e}") from None

    async def cryo(self, req: CryoRequest) -> dict[str, Any]:
        """The running system as a system file (its state now: sets, values, connectors), as rtshell's rtcryo;
        the front end writes it (`rtcpy cryo -o FILE`)."""
        from ..openrtm.cli import cryo_reply  # the snapshot is written in the importer's terms

        return cryo_reply(self.system, req.output)

    async def exit(self, _: Empty) -> dict[str, Any]:
        if self.on_exit is None:
            raise SystemServiceError("this system cannot be stopped from here")
        asyncio.get_running_loop().call_soon(self.on_exit)
        return {"stopping": True}

    # -- observe -----------------------------------------------------------------------------------------
    async def subscribe(self, payload: dict[str, Any] | ObserveRequest, offer: Callable[[Datum], bool]) -> Subscription:
        """A subscription to the data passing a port (`offer`: see `Subscription`); end it with `close()`."""
        try:
            req = payload if isinstance(payload, ObserveRequest) else ObserveRequest.model_validate(payload)
        except ValidationError as e:
            raise _invalid("observe", e) from None
        if self.phase in ("stopping", "stopped"):
            raise SystemServiceError(f"observe: system {self.system.name} is stopping")
        port = self._port(req.port)
        if not isinstance(port, InPort | OutPort):
            raise SystemServiceError(f"{req.port} is not a data port")
        key = port.full_name
        s = Subscription(key, port.type_name, offer, req.count)
        tap = self._taps.get(key)
        new = tap is None
        if tap is None:
            tap = self._taps[key] = _Tap(self, key, port)
        tap.subscribers.append(s)
        s.tap = tap
        self._subscriptions.add(s)
        s.done.add_done_callback(lambda _: self._subscriptions.discard(s))
        if new:
            try:
                await self._bounded("observe", tap.open())
            except BaseException:
                s._end("closed")
                raise
        return s

    def observed(self) -> dict[str, dict[str, int]]:
        """Ports being observed: subscribers; data seen; dropped before any subscriber was offered them (the
        pump fell behind); dropped by slow subscribers, summed."""
        return {
            k: {
                "subscribers": len(t.subscribers),
                "seen": t.seq,
                "dropped": t.dropped,
                "dropped_by_subscribers": sum(s.dropped for s in t.subscribers),
            }
            for k, t in self._taps.items()
        }

    def _tap_empty(self, tap: _Tap) -> None:
        if self._taps.get(tap.ref) is tap:
            del self._taps[tap.ref]
        for s in list(tap.subscribers):
            s._end("stopped")
        if not tap.closing:
            tap.closing = True
            self._spawn(tap.close(), f"unobserve {tap.ref}")

    def _spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> None:
        task = asyncio.get_running_loop().create_task(coro, name=name)
        self._background.add(task)
        task.add_done_callback(self._background_done)

    def _background_done(self, task: asyncio.Task[Any]) -> None:
        self._background.discard(task)
        if not task.cancelled() and task.exception() is not None:
            log.error("%s failed: %s: %s", task.get_name(), type(task.exception()).__name__, task.exception())
