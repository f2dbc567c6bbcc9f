"""RT-Components: the lifecycle of OMG RTC 1.1 / OpenRTM-aist, with Python names.

    CREATED ──initialize──▶ INACTIVE ◀──deactivate── ACTIVE
                              │  ▲                      ▲ │
                              │  └─────────reset─── ERROR │
                              └──────activate───────────┘ └─(a callback failed)─▶ ERROR

Every callback may be a plain or an async method: `on_initialize`, `on_finalize`, `on_startup`,
`on_shutdown`, `on_activated`, `on_deactivated`, `on_execute`, `on_state_update` (after `on_execute`),
`on_rate_changed`, `on_aborting` (on entering ERROR), `on_error` (each cycle in ERROR), `on_reset`, and
rtcpy's `on_config_changed` (after new configuration values were applied).

A callback that raises, or returns `False` / `ReturnCode.ERROR`, moves *this* component to ERROR; its
traceback is logged once, and every other component runs on.
"""

from __future__ import annotations

import asyncio
import enum
import inspect
import logging
import traceback
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from .._config.params import ConfigModel
from .._config.sets import ConfigurationError, ConfigurationSets
from .._ports.ports import _Port, disconnect
from .._ports.services import _ServicePort
from .._tasks import TaskGroup, call
from .clock import timestamp

if TYPE_CHECKING:
    from .._core.context import ExecutionContext

__all__ = ["DataFlowComponent", "LifeCycleState", "ReturnCode", "StateError"]


class LifeCycleState(enum.Enum):
    """OpenRTM's `RTC::LifeCycleState` (CREATED_STATE, INACTIVE_STATE, ...)."""

    CREATED = "CREATED"
    INACTIVE = "INACTIVE"
    ACTIVE = "ACTIVE"
    ERROR = "ERROR"


class ReturnCode(enum.Enum):
    """OpenRTM's `RTC::ReturnCode_t`; returning ERROR from a callback is the same as raising."""

    OK = "RTC_OK"
    ERROR = "RTC_ERROR"


class StateError(RuntimeError):
    """A lifecycle transition asked in a state that does not allow it."""


_CALLBACKS = (
    "on_initialize",
    "on_finalize",
    "on_startup",
    "on_shutdown",
    "on_activated",
    "on_deactivated",
    "on_execute",
    "on_state_update",
    "on_rate_changed",
    "on_aborting",
    "on_error",
    "on_reset",
    "on_config_changed",
)


class DataFlowComponent:
    """Base of every component (OpenRTM's `DataFlowComponentBase`).

    Declare ports and configuration at the top of the subclass::

        class Scaler(DataFlowComponent):
            '''Multiplies its input.'''
            inp = InPort(RTC.TimedDouble)
            out = OutPort(RTC.TimedDouble)

            class Config(ConfigModel):
                gain: float = param(1.0, ge=-1e3, le=1e3, description="the factor applied")

            def on_execute(self, ec_id: int) -> None:
                while (v := self.inp.read_newest()) is not None:
                    self.out.write(RTC.TimedDouble(v.tm, v.data * self.config.gain))

    `type_name` (the class name by default) is what a system file's `type:` names; `instance_prefix`
    (the type name) gives default instance names `<prefix>0`, `<prefix>1`, ...
    """

    Config: ClassVar[type[ConfigModel]] = ConfigModel
    type_name: ClassVar[str] = ""
    instance_prefix: ClassVar[str] = ""
    #: True for components that add ports / parameters in on_initialize (`add_port`, `add_parameter`, as
    #: OpenRTM components do in onInitialize): connections and configuration names are checked after it.
    dynamic_ports: ClassVar[bool] = False
    #: The events `emit` may send, name → meaning (`rtcpy run --until EVENT` checks against them); None: not
    #: declared (then any name is accepted, with a warning).
    events: ClassVar[dict[str, str] | None] = None
    #: The slowest context rate [Hz] this type is safe at (None: any); a slower rate is refused at check and at
    #: run time, naming the component (rtcpy._system.checks.rate_problems).
    min_rate: ClassVar[float | None] = None

    @property
    def lifecycle_state(self) -> LifeCycleState:
        """CREATED, INACTIVE, ACTIVE or ERROR; setting it tells the `change_listeners`."""
        return self._lifecycle_state

    @lifecycle_state.setter
    def lifecycle_state(self, state: LifeCycleState) -> None:
        self._lifecycle_state = state
        if self.change_listeners:
            self._changed()

    def _changed(self) -> None:
        for listener in list(self.change_listeners):
            try:
                listener(self)
            except Exception:  # an observer's fault is its own: logged, the component goes on
                self.log.exception("a change listener of %s failed", self.instance_name)

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        for name in cls.declared_ports():
            if name in _RESERVED:
                raise TypeError(f"{cls.__name__}: port name {name!r} is taken by DataFlowComponent; choose another")
        if not cls.__dict__.get("type_name"):
            cls.type_name = cls.__name__
        if not cls.__dict__.get("instance_prefix"):
            cls.instance_prefix = cls.type_name

    def __init__(self, instance_name: str | None = None, *, base_dir: Path | None = None) -> None:
        self.instance_name = instance_name or f"{self.instance_prefix}0"
        self.base_dir = base_dir or Path.cwd()
        self.log = logging.getLogger(f"rtcpy.{self.instance_name}")
        #: Called with this component on the loop each time its lifecycle state or active configuration set is
        #: set (the recorder's runtime changes as they happen: a state that lasts less than a poll is not lost).
        #: Framework observers only: one that raises is logged and never changes the component's state.
        self.change_listeners: list[Callable[[DataFlowComponent], None]] = []
        self.lifecycle_state = LifeCycleState.CREATED
        self.ec: ExecutionContext | None = None
        self.last_error: str | None = None
        self._ports: dict[str, Any] = {}
        for name, decl in self.declared_ports().items():
            self._ports[name] = decl.bind(self)
        self.configuration = ConfigurationSets(self.Config, self.instance_name)
        self.configuration.names_pending = self.dynamic_ports
        self.active_set = "default"
        self.config: Any = self.Config()
        self._config_lock = asyncio.Lock()  # configuration changes, one at a time
        self._error_logged = False
        self._tasks = TaskGroup(self.instance_name, self._task_failed)
        self._aborting: asyncio.Task[None] | None = None
        self._awaiting: list[tuple[str, Any]] | None = None
        self._event_sink: Any = None  # set by the System: receives emit()

    # -- declarations ---------------------------------------------------------------------------------
    @classmethod
    def declared_ports(cls) -> dict[str, _Port[Any] | _ServicePort]:
        found: dict[str, Any] = {}
        for klass in reversed(cls.__mro__):
            for name, value in vars(klass).items():
                if isinstance(value, _Port | _ServicePort):
                    found[name] = value
        return found

    @property
    def ports(self) -> dict[str, Any]:
        return dict(self._ports)

    def add_port(self, name: str, port: Any) -> Any:
        """Add a data or service port in on_initialize (OpenRTM's addInPort / addOutPort / addPort); returns
        the bound port. Refused after initialization, for a taken name, or a name of the framework."""
        if self.lifecycle_state is not LifeCycleState.CREATED:
            state = self.lifecycle_state.value
            raise StateError(f"{self.instance_name}: ports are added in on_initialize, not when {state}")
        if name in self._ports or name in _RESERVED:
            raise ValueError(f"{self.instance_name}: port name {name!r} is taken")
        if not isinstance(port, _Port | _ServicePort):
            raise TypeError(f"{self.instance_name}: {port!r} is not an InPort, OutPort or service port")
        port.name = name
        bound = port.bind(self)
        self._ports[name] = bound
        return bound

    def add_parameter(self, name: str, annotation: Any, field: Any) -> None:
        """Declare a configuration parameter in on_initialize (OpenRTM's bindParameter): `annotation` its
        type, `field` e.g. `param(default, description=..., unit=..., ge=...)`; its value from the sets is in
        `self.config` once on_initialize returns."""
        if self.lifecycle_state is not LifeCycleState.CREATED:
            raise StateError(f"{self.instance_name}: parameters are added in on_initialize")
        self.configuration.add_parameter(name, annotation, field)

    def port(self, name: str) -> Any:
        try:
            return self._ports[name]
        except KeyError:
            raise KeyError(f"{self.instance_name} has no port {name!r}; ports: {', '.join(self._ports)}") from None

    def emit(self, event: str, **data: Any) -> None:
        """Tell the running system that something happened (`rtcpy run --until EVENT` stops on it)."""
        self.log.info("event %s %s", event, data or "")
        if self._event_sink is not None:
            self._event_sink(self.instance_name, event, **data)

    def now(self) -> float:
        """Seconds for time stamps, on the clock the system runs on (real or virtual)."""
        return timestamp()

    # -- callbacks (override what you need) -----------------------------------------------------------
    def on_initialize(self) -> Any: ...
    def on_finalize(self) -> Any: ...
    def on_startup(self, ec_id: int) -> Any: ...
    def on_shutdown(self, ec_id: int) -> Any: ...
    def on_activated(self, ec_id: int) -> Any: ...
    def on_deactivated(self, ec_id: int) -> Any: ...
    def on_execute(self, ec_id: int) -> Any: ...
    def on_state_update(self, ec_id: int) -> Any: ...
    def on_rate_changed(self, ec_id: int) -> Any: ...
    def on_aborting(self, ec_id: int) -> Any: ...
    def on_error(self, ec_id: int) -> Any: ...
    def on_reset(self, ec_id: int) -> Any: ...
    def on_config_changed(self, changed: frozenset[str]) -> Any: ...

    # -- machinery (called by execution contexts and the system) --------------------------------------
    async def _call(self, name: str, *args: Any) -> bool:
        """Run one callback (plain or async, through `tasks.call`); on failure enter ERROR and return False."""
        try:
            result = await call(getattr(self, name), *args)
        except Exception as e:
            self._enter_error(name, f"{type(e).__name__}: {e}", _traceback_text(e))
            return False
        if result is False or result is ReturnCode.ERROR:
            self._enter_error(name, f"{name} returned {result!r}", "")
            return False
        return True

    def spawn(self, coro: Coroutine[Any, Any, Any], name: str = "") -> asyncio.Task[Any]:
        """Start a task owned by this component: cancelled and awaited when it is deactivated, finalized or
        enters ERROR; if it dies with an exception the component enters ERROR with that cause."""
        return self._tasks.spawn(coro, name)

    def _task_failed(self, name: str, exc: BaseException) -> None:
        self._enter_error(f"task {name}", f"{type(exc).__name__}: {exc}", _traceback_text(exc))

    def _enter_error(self, where: str, message: str, tb: str) -> None:
        if self.lifecycle_state is LifeCycleState.ERROR:
            if not self._error_logged:
                self.log.error("%s failed again in ERROR: %s\n%s", where, message, tb)
                self._error_logged = True
            return
        self.last_error = f"{where}: {message}"
        self.log.error("%s failed, entering ERROR: %s%s", where, message, "\n" + tb.rstrip() if tb else "")
        previous = self.lifecycle_state
        self.lifecycle_state = LifeCycleState.ERROR
        self._error_logged = False
        if previous is LifeCycleState.CREATED:
            return
        # on_aborting, then the component's own tasks are stopped: one framework task, awaited by reset/finalize
        self._aborting = asyncio.get_running_loop().create_task(self._abort(), name=f"{self.instance_name}.abort")

    async def _abort(self) -> None:
        try:
            result = await call(self.on_aborting, self.ec.id if self.ec else 0)
            if result is False or result is ReturnCode.ERROR:
                self.log.error("on_aborting returned %r", result)
        except Exception:
            self.log.exception("on_aborting failed")
        await self._tasks.close()

    async def _settle(self) -> None:
        """Wait for an ERROR entry's on_aborting and task shutdown to finish."""
        task, self._aborting = self._aborting, None
        if task is not None and task is not asyncio.current_task():
            await asyncio.wait([task])

    async def _initialize(self) -> None:
        if self.lifecycle_state is not LifeCycleState.CREATED:
            raise StateError(f"{self.instance_name} is {self.lifecycle_state.value}; initialize needs CREATED")
        values = self.configuration.resolve(self.active_set)
        self.config = values
        if not await self._call("on_initialize"):
            raise StateError(f"{self.instance_name}: on_initialize failed: {self.last_error}")
        if self.configuration.names_pending:  # parameters were added in on_initialize: check and apply
            try:
                self.configuration.check_names()
                self.config = self.configuration.resolve(self.active_set)
            except ConfigurationError as e:
                self.lifecycle_state = LifeCycleState.ERROR
                self.last_error = str(e)
                raise StateError(f"{self.instance_name}: {e}") from None
        self.lifecycle_state = LifeCycleState.INACTIVE

    async def _activate(self, ec_id: int) -> None:
        if self.lifecycle_state is not LifeCycleState.INACTIVE:
            raise StateError(f"{self.instance_name} is {self.lifecycle_state.value}; activate needs INACTIVE")
        if await self._call("on_activated", ec_id):
            self.lifecycle_state = LifeCycleState.ACTIVE

    async def _deactivate(self, ec_id: int) -> None:
        if self.lifecycle_state is not LifeCycleState.ACTIVE:
            raise StateError(f"{self.instance_name} is {self.lifecycle_state.value}; deactivate needs ACTIVE")
        ok = await self._call("on_deactivated", ec_id)
        await self._tasks.close()
        if ok and self.lifecycle_state is LifeCycleState.ACTIVE:  # a task that would not end: ERROR stays
            self.lifecycle_state = LifeCycleState.INACTIVE

    async def _reset(self, ec_id: int) -> None:
        """ERROR → INACTIVE. A failing on_reset leaves the component in ERROR (on_aborting is not called
        again: the component never left ERROR)."""
        if self.lifecycle_state is not LifeCycleState.ERROR:
            raise StateError(f"{self.instance_name} is {self.lifecycle_state.value}; reset needs ERROR")
        await self._settle()
        try:
            result = await call(self.on_reset, ec_id)
        except Exception as e:
            self.last_error = f"on_reset: {type(e).__name__}: {e}"
            self.log.error("on_reset failed, staying in ERROR: %s\n%s", e, traceback.format_exc().rstrip())
            return
        if result is False or result is ReturnCode.ERROR:
            self.last_error = f"on_reset: on_reset returned {result!r}"
            self.log.error("on_reset returned %r, staying in ERROR", result)
            return
        self.lifecycle_state = LifeCycleState.INACTIVE

    async def _finalize(self) -> None:
        """Deactivate if active, stop the tasks, then on_finalize. A failing on_finalize is logged and kept in
        `last_error`; it does not enter ERROR (nothing would run on_aborting for a finalized component)."""
        if self.lifecycle_state is LifeCycleState.ACTIVE:
            await self._deactivate(self.ec.id if self.ec else 0)
        await self._settle()
        await self._tasks.close()
        try:
            result = await call(self.on_finalize)
        except Exception as e:
            self.last_error = f"on_finalize: {type(e).__name__}: {e}"
            tb = _traceback_text(e)
            self.log.error("on_finalize failed: %s%s", e, "\n" + tb.rstrip() if tb else "")
        else:
            if result is False or result is ReturnCode.ERROR:
                self.last_error = f"on_finalize: on_finalize returned {result!r}"
                self.log.error("on_finalize returned %r", result)
        for port in self._ports.values():
            if isinstance(port, _Port):
                for c in list(port.connectors):
                    disconnect(c)

    async def _cycle(self, ec_id: int) -> None:
        """One execution-context cycle: pending configuration, then on_execute + on_state_update."""
        state = self.lifecycle_state
        if state is LifeCycleState.ACTIVE:
            # plain callbacks are not awaited (the common case, 40 times a second); awaitable results are
            if self._step("on_execute", self.on_execute, ec_id) is not _FAILED:
                self._step("on_state_update", self.on_state_update, ec_id)
            if self._awaiting is not None:
                await self._finish_async()
        elif state is LifeCycleState.ERROR:
            await self._call("on_error", ec_id)

    def _step(self, name: str, fn: Callable[[int], Any], ec_id: int) -> Any:
        """Call one cycle callback without awaiting; an awaitable result is kept for `_finish_async`."""
        if self._awaiting is not None:  # the previous callback of this cycle is async: keep the order
            self._awaiting.append((name, fn))
            return None
        try:
            r = fn(ec_id)
        except Exception as e:
            self._enter_error(name, f"{type(e).__name__}: {e}", traceback.format_exc())
            return _FAILED
        if r is None:  # the common case, 14 times a cycle in the demo: not awaitable, not an error
            return None
        if inspect.isawaitable(r):
            self._awaiting = [(name, r)]
            return None
        if r is False or r is ReturnCode.ERROR:
            self._enter_error(name, f"{name} returned {r!r}", "")
            return _FAILED
        return r

    async def _finish_async(self) -> None:
        pending, self._awaiting = self._awaiting or [], None
        ec_id = self.ec.id if self.ec else 0
        for name, item in pending:
            try:
                r = await item if inspect.isawaitable(item) else await call(item, ec_id)
            except Exception as e:
                self._enter_error(name, f"{type(e).__name__}: {e}", traceback.format_exc())
                return
            if r is False or r is ReturnCode.ERROR:
                self._enter_error(name, f"{name} returned {r!r}", "")
                return

    # -- configuration --------------------------------------------------------------------------------
    async def activate_config_set(self, set_name: str) -> None:
        """Switch to a named set: validated now (ConfigurationError, old values kept), applied at once when
        inactive, or between two cycles when active. Changes are serialised per component."""
        async with self._config_lock:
            values = self.configuration.resolve(set_name)
            await self._schedule_config(set_name, values)

    async def set_config(self, name: str, value: Any, set_name: str | None = None) -> None:
        """Set one parameter of a set (the active one by default), validated first. Nothing is stored when the
        value is refused or the change times out. Concurrent changes are serialised: each one is resolved
        against the values the previous one left, so none is lost."""
        async with self._config_lock:
            target = set_name or self.active_set
            self.configuration._known(name, "set")
            values = self.configuration.resolve(target, {name: value})
            override = self.configuration.overrides.get(name, _MISSING)
            if target == self.active_set:
                self.configuration.overrides.pop(name, None)  # the value set now wins over a start-up override
                try:
                    await self._schedule_config(target, values)
                except BaseException:
                    if override is not _MISSING:
                        self.configuration.overrides[name] = override
                    raise
            self.configuration.sets.setdefault(target, {})[name] = value
            self.configuration.sources[(target, name)] = "set at run time"

    async def _schedule_config(self, set_name: str, values: ConfigModel) -> None:
        """Apply now when inactive, else between two cycles (inside the context's lock). A change that times out
        is withdrawn: it was never applied and never will be (TimeoutError names the context)."""
        ec = self.ec
        if self.lifecycle_state is LifeCycleState.ACTIVE and ec is not None and ec.running:
            await ec.run_between_cycles(lambda: self._apply_config(set_name, values))
        else:
            await self._apply_config(set_name, values)

    async def _apply_config(self, set_name: str, values: ConfigModel) -> None:
        old = self.config
        changed = frozenset(n for n in type(values).model_fields if getattr(old, n) != getattr(values, n))
        self.config, self.active_set = values, set_name
        if self.change_listeners:
            self._changed()
        if changed and self.lifecycle_state is not LifeCycleState.CREATED:
            await self._call("on_config_changed", changed)

    # -- description ----------------------------------------------------------------------------------
    def describe(self) -> dict[str, Any]:
        return {
            "instance": self.instance_name,
            "type": self.type_name,
            "state": self.lifecycle_state.value,
            "last_error": self.last_error,
            "context": self.ec.name if self.ec else None,
            "ports": [p.describe() for p in self._ports.values()],
            "active_set": self.active_set,
            "config": {k: _plain(v) for k, v in self.config.model_dump().items()},
            "configuration": self.configuration.describe(),
            "extra": self.extra_status(),
        }

    def check(self) -> None:
        """Validate what the configuration refers to (files, ...), before anything starts; raise
        `rtcpy.SourceError` or ValueError. Called by `load_system`, so `rtcpy check` reports it."""

    def status_text(self) -> str:
        """One short line for the live status panel of `rtcpy run` (override). Called on the event loop,
        whatever the lifecycle state (also before activation): must not raise."""
        return ""

    def extra_status(self) -> dict[str, Any]:
        """Component-specific counters for `rtcpy cat` (override to add your own); JSON-able values.
        Called in any lifecycle state: must not raise."""
        return {}

    def report(self, directory: Path) -> dict[str, Any]:
        """For `rtcpy run --report DIR`: keys merged into report.json (document them with units), and any
        files written into `directory`. Called once after the system stopped, in any lifecycle state."""
        return {}


_RESERVED = frozenset(
    {
        "instance_name",
        "base_dir",
        "log",
        "lifecycle_state",
        "change_listeners",
        "ec",
        "last_error",
        "configuration",
        "active_set",
        "config",
        "ports",
        "port",
        "add_port",
        "add_parameter",
        "dynamic_ports",
        "events",
        "check",
        "now",
        "emit",
        "describe",
        "status_text",
        "extra_status",
        "report",
        "spawn",
        *_CALLBACKS,
    }
)

_FAILED = object()  # what _step returns when the callback failed
_MISSING = object()


def _traceback_text(exc: BaseException) -> str:
    """The traceback logged with a failure; none for an exception whose class sets `show_traceback = False`
    (an operational fault its message explains, such as a missing device: one log line, not a bug report)."""
    if getattr(exc, "show_traceback", True) is False:
        return ""
    return "".join(traceback.format_exception(exc))


def _plain(v: Any) -> Any:
    if isinstance(v, Path):
        return str(v)
    return v
