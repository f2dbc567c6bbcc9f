"""System checks: rules about several components at once, run before anything they judge can take effect.

A component bounds each of its own parameters (`rtcpy.param`); what no single component can know, such as
whether a sensor's window and range still cover what another component must see, is a *system check*: a
callable ``check(view: SystemView) -> Iterable[Problem]``, found through the ``rtcpy.system_checks``
entry-point group (a package registers its own, as component types are registered in ``rtcpy.components``).
The framework knows nothing of what a check looks for; it runs every check

- when a system is built (`build_system`: `rtcpy check`, `rtcpy run` at start), each problem reported at the
  line of the instance's configuration (the parameter's own line when the check names it);
- before a runtime configuration change is applied (`conf set` / `conf act`, every front end), on a view with
  the *proposed* values: a change that adds a problem is refused with the reason and the old values kept;
- before a runtime rate change (`set_rate`), on a view with the proposed rate.

A view (`SystemView`) is read-only and plain: instances with their type and configuration values, the data
connections as (``INST.PORT``, ``INST.PORT``) pairs, the service connections, the contexts' rates. Checks find
the instances they care about by type and by connection, never by name (an instance name is the user's).

Built in (the framework's own, generic rule): `rate_problems`. A component type may declare ``min_rate`` [Hz],
the slowest rate at which it is safe (a control loop at 0.001 Hz acts once every 1000 s); a periodic context
whose rate is below the largest ``min_rate`` of its participants is refused, naming the component and the bound.

A check that raises is a fault of the check, and is reported as a problem (so it refuses): a safety rule that
could not run has not said "safe".
"""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, replace
from importlib.metadata import entry_points
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .._core.component import DataFlowComponent
    from .build import System

__all__ = [
    "CHECK_GROUP",
    "InstanceView",
    "Problem",
    "SystemCheck",
    "SystemView",
    "rate_problems",
    "run_checks",
    "system_checks",
    "view_of",
]

log = logging.getLogger("rtcpy.checks")

CHECK_GROUP = "rtcpy.system_checks"


@dataclass(frozen=True)
class Problem:
    """What a check found: the instance (or context) at fault, the parameter when one is to blame, and why
    (a sentence for a user: the values compared and the bound, with units)."""

    instance: str
    message: str
    parameter: str | None = None
    context: str | None = None  # a context's rate is to blame (rate_problems)
    check_failed: bool = False  # the check itself raised: never taken as a problem that already existed

    def __str__(self) -> str:
        where = f"context {self.context}" if self.context else self.instance
        if self.parameter and not self.context:
            where += f".{self.parameter}"
        return f"{where}: {self.message}"


@dataclass(frozen=True)
class InstanceView:
    """One instance as a check sees it: its type, its configuration values (validated ConfigModel; the
    proposed ones while a change is judged), its context's name, and the directory its configuration's relative
    paths are taken from (the system file's; None when unknown)."""

    name: str
    cls: type[DataFlowComponent]  # the component's type
    config: Any
    context: str | None
    base_dir: Path | None = None

    def is_a(self, kind: type) -> bool:
        return issubclass(self.cls, kind)

    def port_type(self, port: str) -> type | None:
        """The data type of a declared data port, None for an unknown or service port."""
        decl = self.cls.declared_ports().get(port)
        return getattr(decl, "data_type", None)


@dataclass(frozen=True)
class SystemView:
    """A read-only picture of a system for checks (module docstring)."""

    name: str
    instances: Mapping[str, InstanceView]
    connections: tuple[tuple[str, str], ...]  # (INST.OUTPORT, INST.INPORT), local ends only
    services: tuple[tuple[str, str], ...]  # (INST.PROVIDED, INST.REQUIRED)
    rates: Mapping[str, float | None]  # context → rate [Hz], None for a stepped context
    # (INST.OUTPORT, INST.INPORT) data connections with one end in another process (``PATH/INSTANCE.PORT``):
    # a check can tell "goes nowhere" from "goes to a process it cannot see"
    remote: tuple[tuple[str, str], ...] = ()
    exported: bool = False  # the instances are bound on a naming service (corba:): any port may reach a process

    def of_type(self, cls: type) -> list[InstanceView]:
        return [v for v in self.instances.values() if v.is_a(cls)]

    def into(self, ref: str) -> list[str]:
        """The out ports connected to the in port `ref` (INST.PORT)."""
        return [a for a, b in self.connections if b == ref]

    def out_of(self, ref: str) -> list[str]:
        """The in ports the out port `ref` (INST.PORT) is connected to."""
        return [b for a, b in self.connections if a == ref]

    def provider_of(self, consumer: str) -> str | None:
        """The provided service port that the required port `consumer` (INST.PORT) is connected to."""
        return next((p for p, c in self.services if c == consumer), None)

    def instance(self, ref: str) -> InstanceView | None:
        """The instance of INST.PORT (or INST)."""
        return self.instances.get(ref.partition(".")[0])

    def with_config(self, instance: str, config: Any) -> SystemView:
        """This view with `instance`'s configuration values replaced (a proposed change)."""
        changed = dict(self.instances)
        changed[instance] = replace(changed[instance], config=config)
        return replace(self, instances=changed)

    def with_rate(self, context: str, rate: float) -> SystemView:
        return replace(self, rates={**self.rates, context: rate})

    def with_connection(self, source: str, target: str, *, connected: bool) -> SystemView:
        """This view with the data connection source → target made (`connected`) or removed (a proposed
        `con` / `dis`)."""
        pairs = [p for p in self.connections if p != (source, target)]
        return replace(self, connections=tuple([*pairs, (source, target)] if connected else pairs))


SystemCheck = Callable[[SystemView], Iterable[Problem]]


def view_of(system: System) -> SystemView:
    """The view of a built or running system: the live connectors once started (connections change at run
    time), the file's connections before."""
    from .._core.context import PeriodicExecutionContext
    from .build import is_remote

    instances = {
        name: InstanceView(name, type(c), c.config, c.ec.name if c.ec is not None else None, c.base_dir)
        for name, c in system.components.items()
    }
    if system.started:
        pairs = [(c.source, c.target) for c in system.connectors]
    else:
        pairs = [(cn.from_, cn.to) for cn in system.spec.connections]
    connections = tuple((a, b) for a, b in pairs if not (is_remote(a) or is_remote(b)))
    remote = tuple((a, b) for a, b in pairs if is_remote(a) or is_remote(b))
    services = tuple(
        (s.provider, s.consumer) for s in system.spec.services if not (is_remote(s.provider) or is_remote(s.consumer))
    )
    rates = {
        name: ec.rate if isinstance(ec, PeriodicExecutionContext) else None for name, ec in system.contexts.items()
    }
    exported = system.spec.corba is not None
    return SystemView(system.name, instances, connections, services, rates, remote, exported)


@functools.cache
def system_checks() -> tuple[tuple[str, SystemCheck], ...]:
    """(name, check) of every entry point of ``rtcpy.system_checks``, the framework's own first; a check that
    cannot be loaded becomes one that reports it (fail closed)."""
    found: list[tuple[str, SystemCheck]] = [("min_rate", rate_problems)]
    for ep in sorted(entry_points(group=CHECK_GROUP), key=lambda e: e.name):
        try:
            found.append((ep.name, ep.load()))
        except Exception as e:  # a broken plug-in must not pass as "no problem"
            found.append((ep.name, _unloadable(ep.value, e)))
    return tuple(found)


def _unloadable(target: str, error: Exception) -> SystemCheck:
    def check(view: SystemView) -> Iterator[Problem]:
        yield Problem("(system)", f"the system check {target} cannot be loaded: {type(error).__name__}: {error}")

    return check


def run_checks(view: SystemView, checks: Iterable[tuple[str, SystemCheck]] | None = None) -> list[Problem]:
    """Every problem every check finds in `view`; a check that raises is reported as a problem."""
    problems: list[Problem] = []
    for name, check in system_checks() if checks is None else checks:
        try:
            problems.extend(check(view))
        except Exception as e:
            log.exception("system check %s failed", name)
            problems.append(
                Problem("(system)", f"the system check {name} failed: {type(e).__name__}: {e}", check_failed=True)
            )
    return problems


def new_problems(before: SystemView, after: SystemView) -> list[Problem]:
    """The problems of `after` that `before` does not have: what a proposed change would add (a change that
    leaves an existing problem as it was is not refused for it; a check that raises refuses every change, as
    it cannot say the change is safe)."""
    old = {str(p) for p in run_checks(before) if not p.check_failed}
    return [p for p in run_checks(after) if str(p) not in old]


def rate_problems(view: SystemView) -> Iterator[Problem]:
    """A periodic context slower than the largest ``min_rate`` [Hz] of its participants (module docstring)."""
    for context, rate in view.rates.items():
        if rate is None:
            continue
        bounds = [
            (v.cls.min_rate, v)
            for v in view.instances.values()
            if v.context == context and v.cls.min_rate is not None
        ]
        if not bounds:
            continue
        need, who = max(bounds, key=lambda b: b[0])
        if rate < need:
            yield Problem(
                who.name,
                f"rate {rate:g} Hz is below {need:g} Hz, the slowest rate {who.name} ({who.cls.__name__}) is safe "
                f"at (its min_rate)",
                context=context,
            )
