"""`LegacyComponent`: the rtcpy component that runs one OpenRTM-aist-Python component object.

The loader (`loader.py`) makes one subclass per component file (its `type_name` is the file's `type_name`);
an instance creates the legacy object in `on_initialize` and forwards every rtcpy callback to the legacy
`on*` callback of the same meaning, on the component's own worker thread (`worker.py`):

    on_initialize → <Class>(manager) + onInitialize      on_activated → (bound variables) + onActivated
    on_execute    → onExecute + onStateUpdate            on_error / on_reset / on_aborting / on_finalize …

Return values are OpenRTM's: anything but `RTC.RTC_OK` (None included) is a failure and puts the component
in ERROR, as OpenRTM's execution context does; so does an exception. Every other component runs on.

Cycles. A context cycle hands the legacy component's onExecute (and onStateUpdate) to its thread:
- on the virtual clock and in a stepped context, the cycle waits for it, and virtual time stands still while
  it runs (`Worker`): runs are deterministic, and a legacy component's outputs reach the components after it
  in the same cycle, as a native component's do;
- on the real clock a periodic context does not wait: it hands the cycle over and goes on with its next
  component, so a legacy onExecute that blocks (a serial read, `time.sleep`, `input()`) delays nobody else.
  A cycle that comes while the previous one still runs is skipped and counted (`skipped_cycles` in
  `rtcpy cat`), as an OpenRTM component on its own overrunning context would miss it. What the legacy cycle
  writes reaches the connectors as it is written (so the components after it see it one cycle later).

Configuration. `bindParameter(name, var, default)` declares an rtcpy parameter whose type is that of
`var[0]` (bool, int, float, str, or a list of one of them), with the default converted as OpenRTM does; the
component's `<name>_spec` gives the `conf.default.*`, `__widget__` and `__constraints__` (enforced, as all
constraints in rtcpy). Bound variables hold the active set's values from activation on, and are updated on
the worker (between two legacy cycles) after every change.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import copy
import logging
from pathlib import Path
from typing import Annotated, Any, ClassVar

from pydantic import AfterValidator

from .._config.params import param
from .._core.clock import is_virtual
from .._core.component import DataFlowComponent, LifeCycleState
from .._ports.ports import InPort as RtcInPort
from .._ports.ports import OutPort as RtcOutPort
from .._ports.services import ServiceConsumer, ServiceProvider, operations
from .facade import (
    CALLBACKS,
    RTC_OK,
    CorbaPort,
    DataFlowComponentBase,
    FacadeError,
    Manager,
    Properties,
)
from .modules import INTERFACES, interface_of
from .worker import HOLD_LIMIT, Worker, copy_outcome

__all__ = ["LEGACY_CALL_TIMEOUT", "LegacyCallbackError", "LegacyComponent", "annotation_of", "convert_text"]

log = logging.getLogger("rtcpy.openrtm")

LEGACY_CALL_TIMEOUT = 30.0  # [s] a lifecycle callback (onInitialize, onActivated, ...) may take on the real clock
CYCLE_WAIT = 5.0  # [s] of real time stopping or deactivating waits for a running cycle
_SETS_NOT_VALUES = ("__widget__", "__constraints__", "__type__", "__description__")


class LegacyCallbackError(RuntimeError):
    """A legacy callback returned something other than RTC.RTC_OK, or did what rtcpy cannot do."""


# -- OpenRTM's string conversion --------------------------------------------------------------------------------
def annotation_of(sample: Any) -> Any:
    """The parameter type of a bound variable's value: bool, int, float, str or list[...] of one of them."""
    if isinstance(sample, bool):
        return bool
    if isinstance(sample, int):
        return int
    if isinstance(sample, float):
        return float
    if isinstance(sample, str):
        return str
    if isinstance(sample, list | tuple):
        return list[annotation_of(sample[0]) if sample else str]  # type: ignore[misc]
    raise TypeError(f"bindParameter: a bound value of type {type(sample).__name__} needs a conversion function")


_TRUE = ("true", "1", "yes", "on")
_FALSE = ("false", "0", "no", "off")


def convert_text(sample: Any, text: str) -> Any:
    """OpenRTM's stringTo: `text` as the type of `sample` (`1,2,3` → list); ValueError when it cannot."""
    t = str(text).strip()
    if isinstance(sample, bool):
        if t.lower() in _TRUE:
            return True
        if t.lower() in _FALSE:
            return False
        raise ValueError(f"{text!r} is not a boolean (true/false, yes/no, 1/0)")
    if isinstance(sample, int):
        return int(t)
    if isinstance(sample, float):
        return float(t)
    if isinstance(sample, str):
        return str(text)
    if isinstance(sample, list | tuple):
        item = sample[0] if sample else ""
        return [convert_text(item, x) for x in t.split(",")] if t else []
    raise TypeError(f"no conversion to {type(sample).__name__}")


def _trans_check(trans: Any, var: list[Any]) -> Any:
    """A validator running a bindParameter conversion function on a scratch copy of the bound variable."""

    def check(value: str) -> str:
        scratch = [copy.deepcopy(var[0])]
        if trans(scratch, value) is False:
            raise ValueError(f"{value!r}: the component's conversion function refused it")
        return value

    return check


# -- the host -----------------------------------------------------------------------------------------------
class LegacyComponent(DataFlowComponent):
    """Runs one OpenRTM-aist-Python component object (module docstring). Subclassed per file by the loader."""

    dynamic_ports = True
    legacy_class: ClassVar[type] = DataFlowComponentBase
    legacy_profile: ClassVar[Properties] = Properties()
    legacy_file: ClassVar[Path] = Path()

    def __init__(self, instance_name: str | None = None, *, base_dir: Path | None = None) -> None:
        super().__init__(instance_name, base_dir=base_dir)
        self.legacy: Any = None
        self.worker: Any = None
        self.legacy_properties = Properties(prop=self.legacy_profile)
        self.legacy_properties.setProperty("instance_name", self.instance_name)
        self.legacy_cycles = 0
        self.skipped_cycles = 0
        self._initialized = False
        self._cycle_task: asyncio.Task[None] | None = None
        self._error_job: asyncio.Future[Any] | None = None
        self._cycle_job_fut: asyncio.Future[Any] | None = None  # the cycle on the worker (virtual clock, stepped)
        self._bindings: dict[str, tuple[list[Any], Any]] = {}
        self._spec_only: set[str] = set()
        self._servants: concurrent.futures.ThreadPoolExecutor | None = None
        self._legacy_inports: list[Any] = []
        self._seed_configuration()

    def _seed_configuration(self) -> None:
        """The `<name>_spec` list's conf.* keys: the lowest layer of the sets (a conf file's values win)."""
        by_set: dict[str, dict[str, str]] = {}
        for key in self.legacy_profile.propertyNames():
            parts = key.split(".", 2)
            if parts[0] == "conf" and len(parts) == 3 and parts[1] not in ("__type__", "__description__"):
                by_set.setdefault(parts[1], {})[parts[2]] = self.legacy_profile.getProperty(key)
        where = f"{self.legacy_file.name} ({self.type_name}_spec)"
        for set_name, values in by_set.items():
            if set_name == "__constraints__":
                values = {k: v for k, v in values.items() if v.strip()}
            self.configuration.add_set(set_name, values, where)
        for meta in _SETS_NOT_VALUES:
            if not self.configuration.sets.get(meta):
                self.configuration.sets.pop(meta, None)
        self._spec_only = set(by_set.get("default", {}))

    # -- helpers ------------------------------------------------------------------------------------------
    def _overrides(self, name: str) -> bool:
        return getattr(type(self.legacy), name, None) is not getattr(DataFlowComponentBase, name)

    def _waits(self) -> bool:
        """Whether a cycle waits for the legacy callbacks: on the virtual clock and in a stepped context."""
        return is_virtual() or getattr(self.ec, "kind", "") == "stepped"

    @staticmethod
    def _checked(name: str, result: Any) -> None:
        if result is not RTC_OK:
            raise LegacyCallbackError(f"{name} returned {result!r}; OpenRTM needs RTC.RTC_OK")

    async def _legacy(self, name: str, *args: Any, timeout: float = LEGACY_CALL_TIMEOUT) -> None:
        """Run one legacy callback on the worker and check its return value."""
        if self.legacy is None or not self._overrides(name):
            return
        fut = self.worker.submit(getattr(self.legacy, name), *args, limit=timeout)
        try:
            async with asyncio.timeout(timeout):
                result = await fut
        except TimeoutError:
            raise LegacyCallbackError(f"{name} did not return within {timeout} s (its thread is left to it)") from None
        self._checked(name, result)

    async def _await_cycle(self) -> None:
        """Wait for a legacy cycle still running on the worker (its failure, if any, is already ERROR), at most
        CYCLE_WAIT real seconds: one that never ends (a callback blocked in `input()`, spinning) is abandoned to
        its thread (a daemon), its hold on virtual time dropped, and the component goes to ERROR saying so,
        so that stopping and deactivating always end. (On the virtual clock the cycle's own HOLD_LIMIT may give
        it up first: the context waits for its cycle while time is held.)"""
        for job in (self._cycle_task, self._cycle_job_fut, self._error_job):
            if job is not None and not job.done() and not await self.worker.wait(job, CYCLE_WAIT):
                self.worker.abandon()
                raise LegacyCallbackError(
                    f"the running cycle did not end within {CYCLE_WAIT} s; its thread is abandoned to it"
                )

    # -- lifecycle ------------------------------------------------------------------------------------------
    async def on_initialize(self) -> None:
        loop = asyncio.get_running_loop()
        self.worker = Worker(f"openrtm:{self.instance_name}", loop, self)
        manager = Manager(self)

        def create() -> Any:
            self.legacy = self.legacy_class(manager)
            if self.legacy.__dict__.get("_rtcpy_host") is None:
                self.legacy._rtcpy_host = self
            return self.legacy.onInitialize() if self._overrides("onInitialize") else RTC_OK

        # it may import for long (not pumped: nothing runs beside it yet), as long as any lifecycle callback
        fut = self.worker.submit(create, pump=False, limit=LEGACY_CALL_TIMEOUT)
        try:
            async with asyncio.timeout(LEGACY_CALL_TIMEOUT):
                result = await fut
        except TimeoutError:
            raise LegacyCallbackError(f"onInitialize did not return within {LEGACY_CALL_TIMEOUT} s") from None
        self._checked("onInitialize", result)
        self._initialized = True
        self._forget_unbound_spec_defaults()

    def _forget_unbound_spec_defaults(self) -> None:
        """A `conf.default.x` of the spec that onInitialize never binds is ignored, as OpenRTM ignores it."""
        for name in self._spec_only - set(self._bindings):
            if self.configuration.sources.get(("default", name), "").endswith("_spec)"):
                self.configuration.sets["default"].pop(name, None)
                self.configuration.sources.pop(("default", name), None)
                self.log.info("%s: spec's conf.default.%s is never bound (ignored)", self.legacy_file.name, name)

    async def on_finalize(self) -> None:
        if self.worker is None:
            return
        try:
            await self._await_cycle()
            if self._initialized:
                await self._legacy("onFinalize")
        finally:
            self.worker.stop()
            if self._servants is not None:
                self._servants.shutdown(wait=False, cancel_futures=True)

    async def on_startup(self, ec_id: int) -> None:
        await self._legacy("onStartup", 0)

    async def on_shutdown(self, ec_id: int) -> None:
        await self._await_cycle()
        await self._legacy("onShutdown", 0)

    async def on_activated(self, ec_id: int) -> None:
        values = self.config
        self.worker.post(self._apply_bindings, values, None, what="bound variables")
        await self._legacy("onActivated", 0)

    async def on_deactivated(self, ec_id: int) -> None:
        await self._await_cycle()
        if self.lifecycle_state is LifeCycleState.ERROR:  # the last cycle failed: stay in ERROR
            raise LegacyCallbackError(f"the last cycle failed before deactivation: {self.last_error}")
        await self._legacy("onDeactivated", 0)

    async def on_aborting(self, ec_id: int) -> None:
        await self._legacy("onAborting", 0)

    async def on_reset(self, ec_id: int) -> None:
        await self._await_cycle()
        await self._legacy("onReset", 0)

    async def on_rate_changed(self, ec_id: int) -> None:
        await self._legacy("onRateChanged", 0)

    def on_config_changed(self, changed: frozenset[str]) -> None:
        if self.worker is not None:
            self.worker.post(self._apply_bindings, self.config, changed, what="bound variables")

    # -- cycles ---------------------------------------------------------------------------------------------
    def on_execute(self, ec_id: int) -> Any:
        if self.legacy is None or not (self._overrides("onExecute") or self._overrides("onStateUpdate")):
            return None
        if self._waits():
            self._snapshot_inputs()
            return self._run_cycle()
        if self._cycle_task is not None and not self._cycle_task.done():
            self._skip()
            return None
        self._snapshot_inputs()
        self._cycle_task = self.spawn(self._run_cycle(), "onExecute")
        return None

    def _snapshot_inputs(self) -> None:
        for p in self._legacy_inports:
            p._snapshot()

    def _skip(self) -> None:
        self.skipped_cycles += 1
        if self.skipped_cycles == 1:
            self.log.warning("onExecute still runs at the next cycle: cycles are skipped while it does (counted)")

    async def _run_cycle(self) -> None:
        self._cycle_job_fut = job = self.worker.submit(self._cycle_job)
        problem = await job
        self.legacy_cycles += 1
        if problem:
            raise LegacyCallbackError(problem)

    def _cycle_job(self) -> str | None:
        """On the worker: onExecute, then onStateUpdate, as OpenRTM's periodic context calls them."""
        legacy = self.legacy
        try:
            for name in ("onExecute", "onStateUpdate"):
                if self._overrides(name):
                    r = getattr(legacy, name)(0)
                    if r is not RTC_OK:
                        return f"{name} returned {r!r}; OpenRTM needs RTC.RTC_OK"
            return None
        finally:
            for p in self._legacy_inports:
                p._new = None

    def on_error(self, ec_id: int) -> Any:
        """onError each cycle in ERROR: waited for where cycles are, else handed over (failures logged)."""
        if self.legacy is None or not self._overrides("onError"):
            return None
        if self._waits():
            return self._legacy("onError", 0)
        if self._error_job is not None and not self._error_job.done():
            self._skip()
            return None
        self._error_job = self.worker.submit(self.legacy.onError, 0)
        self._error_job.add_done_callback(self._error_done)
        return None

    def _error_done(self, fut: asyncio.Future[Any]) -> None:
        if fut.cancelled():
            return
        exc = fut.exception()
        if exc is not None or fut.result() is not RTC_OK:
            self.log.debug("onError failed in ERROR: %s", exc or fut.result())

    # -- what the facade asks for (called on the worker) ----------------------------------------------------
    def legacy_add_data_port(self, name: str, fport: Any, direction: str) -> bool:
        cls = RtcInPort if direction == "in" else RtcOutPort
        bound = self.worker.on_loop(self.add_port, str(name), cls(fport._rtcpy_type))
        fport._bind(self, bound)
        if direction == "in":
            self._legacy_inports.append(fport)
        return True

    def legacy_add_service_port(self, cport: CorbaPort) -> bool:
        regs = [("provider", *r) for r in cport._providers] + [("consumer", *r) for r in cport._consumers]
        if len(regs) != 1:
            where = regs[1][4] if len(regs) > 1 else "addPort"
            raise LegacyCallbackError(
                f"{where}: CorbaPort {cport._name!r} registers {len(regs)} interfaces; rtcpy has one interface per "
                "service port (use one CorbaPort per interface)"
            )
        role, _inst, type_name, obj, where = regs[0]
        iface = interface_of(obj if role == "provider" else obj._interface_type) or _interface_named(type_name)
        if iface is None:
            known = ", ".join(n for m in INTERFACES.values() for n in m)
            raise FacadeError(f"{where}: interface {type_name!r} is not known to rtcpy (known: {known})")
        if role == "provider":
            missing = [op for op in operations(iface) if not callable(getattr(obj, op, None))]
            if missing:
                raise LegacyCallbackError(f"{where}: {type(obj).__name__} lacks {', '.join(missing)} of {type_name}")
            bound = self.worker.on_loop(self.add_port, cport._name, ServiceProvider(iface))
            self.worker.on_loop(bound.register, self._servant_adapter(obj, iface))
        else:
            bound = self.worker.on_loop(self.add_port, cport._name, ServiceConsumer(iface))
            obj._port, obj._host = bound, self
        cport._port = bound
        return True

    def _servant_adapter(self, servant: Any, iface: Any) -> Any:
        """An object with the interface's operations as coroutines that run the servant's methods on a thread
        of their own (as omniORB runs servants on ORB threads), holding virtual time meanwhile."""
        if self._servants is None:
            self._servants = concurrent.futures.ThreadPoolExecutor(1, f"openrtm:{self.instance_name}:servant")
        host = self

        def operation(name: str) -> Any:
            method = getattr(servant, name)

            async def call(*args: Any) -> Any:
                loop = asyncio.get_running_loop()
                inner = loop.run_in_executor(host._servants, lambda: method(*args))
                if not is_virtual(loop):
                    return await inner
                # held as a job of the component's worker: given up after HOLD_LIMIT like one (JobAbandoned)
                outer: asyncio.Future[Any] = loop.create_future()
                inner.add_done_callback(lambda f: copy_outcome(f, outer))
                host.worker._hold(outer, HOLD_LIMIT)
                try:
                    return await outer
                finally:
                    host.worker._unhold(outer)

            return call

        methods = {op: staticmethod(operation(op)) for op in operations(iface)}
        return type(f"{type(servant).__name__}Adapter", (), methods)()

    def legacy_bind_parameter(self, name: str, var: Any, default: str, trans: Any, where: str) -> bool:
        if not isinstance(var, list) or not var:
            raise TypeError(f"{where}: bindParameter({name!r}, ...) needs a one-element list to bind, as OpenRTM")
        description = f"OpenRTM parameter bound by bindParameter at {Path(where).name}"
        if trans is not None:
            annotation: Any = Annotated[str, AfterValidator(_trans_check(trans, var))]
            trans(var, str(default))
            value: Any = str(default)
        else:
            annotation = annotation_of(var[0])
            try:
                value = convert_text(var[0], default)
            except (ValueError, TypeError) as e:
                raise LegacyCallbackError(f"{where}: bindParameter({name!r}): default {default!r}: {e}") from None
            var[0] = value
        self.worker.on_loop(self.add_parameter, str(name), annotation, param(value, description=description))
        self._bindings[str(name)] = (var, trans)
        return True

    def _apply_bindings(self, values: Any, changed: frozenset[str] | None) -> None:
        """On the worker, between two legacy cycles: the bound variables get the values in force."""
        for name, (var, trans) in self._bindings.items():
            if changed is not None and name not in changed:
                continue
            value = getattr(values, name)
            if trans is not None:
                trans(var, value)
            else:
                var[0] = list(value) if isinstance(value, list) else value

    # -- status ---------------------------------------------------------------------------------------------
    def extra_status(self) -> dict[str, Any]:
        return {
            "legacy_file": str(self.legacy_file),
            "legacy_cycles": self.legacy_cycles,
            "skipped_cycles": self.skipped_cycles,
            "worker_busy": bool(self.worker is not None and self.worker.busy),
            "worker_pumped": bool(self.worker is not None and self.worker.pumped),  # virtual clock: deterministic
        }

    def status_text(self) -> str:
        return f"openrtm {self.legacy_file.name}" + (f" skipped={self.skipped_cycles}" if self.skipped_cycles else "")


def _interface_named(type_name: str) -> Any:
    for interfaces in INTERFACES.values():
        if type_name in interfaces:
            return interfaces[type_name]
    return None


assert set(CALLBACKS) <= set(vars(DataFlowComponentBase))
