"""Service ports: a provider offers an object implementing an interface, a consumer calls it.

    class LRFCapture_URG(DataFlowComponent):
        LRF = ServiceProvider(LRFInfo)        # in on_initialize: self.LRF.register(impl)

    class Viewer(DataFlowComponent):
        LRF = ServiceConsumer(LRFInfo)        # later: n = await self.LRF.getTotalScanPoints()

An interface is a class (a `typing.Protocol` in `idl_types/`) whose public methods are the operations.
Calls through a consumer are always awaitable, whether the provider's method is plain or async; a call on
an unconnected consumer raises `ServiceNotConnectedError`. (OpenRTM's CorbaPort can hold several
interfaces; rtcpy has one interface per service port.)
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from functools import cache
from typing import TYPE_CHECKING, Any, Generic, TypeVar

from .._tasks import call
from ..cdr import idl_name
from .declared import Declared

if TYPE_CHECKING:
    from .._core.component import DataFlowComponent

T = TypeVar("T")

__all__ = ["ServiceConsumer", "ServiceError", "ServiceNotConnectedError", "ServiceProvider", "operations"]


class ServiceError(Exception):
    """A service cannot be registered, connected or called as asked."""


class ServiceNotConnectedError(ServiceError):
    pass


def operations(interface: type) -> tuple[str, ...]:
    """The operation names of an interface, in declaration order (computed once per interface: every service
    call checks against them)."""
    return _operations(interface)


@cache
def _operations(interface: type) -> tuple[str, ...]:
    return tuple(n for n, v in vars(interface).items() if callable(v) and not n.startswith("_"))


class _ServicePort(Declared, Generic[T]):
    direction = ""

    def __init__(self, interface: Any) -> None:  # a Protocol class (type[T] refuses those)
        self.interface = interface
        self.name = ""
        self.owner: DataFlowComponent | None = None

    @property
    def type_name(self) -> str:
        return idl_name(self.interface)

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "direction": self.direction,
            "type": self.type_name,
            "operations": operations(self.interface),
            "connectors": [],
        }


class ServiceProvider(_ServicePort[T]):
    direction = "provided"

    def __init__(self, interface: Any) -> None:  # a Protocol class (type[T] refuses those)
        super().__init__(interface)
        self.implementation: Any = None

    def register(self, implementation: T) -> None:
        missing = [op for op in operations(self.interface) if not callable(getattr(implementation, op, None))]
        if missing:
            raise ServiceError(
                f"{self.full_name}: {type(implementation).__name__} does not implement "
                f"{self.type_name}: missing {', '.join(missing)}"
            )
        self.implementation = implementation

    async def call(self, operation: str, *args: Any) -> Any:
        """Call an operation of the registered implementation (also used by `rtcpy call`)."""
        if operation not in operations(self.interface):
            raise ServiceError(
                f"{self.type_name} has no operation {operation!r}; operations: {', '.join(operations(self.interface))}"
            )
        if self.implementation is None:
            raise ServiceError(f"{self.full_name}: no implementation registered")
        return await call(getattr(self.implementation, operation), *args)


class ServiceConsumer(_ServicePort[T]):
    direction = "required"

    def __init__(self, interface: Any) -> None:  # a Protocol class (type[T] refuses those)
        super().__init__(interface)
        self.provider: ServiceProvider[T] | None = None

    def __getattr__(self, operation: str) -> Callable[..., Awaitable[Any]]:
        if operation.startswith("_") or operation not in operations(self.__dict__["interface"]):
            raise AttributeError(operation)

        async def call(*args: Any) -> Any:
            if self.provider is None:
                raise ServiceNotConnectedError(f"{self.full_name} is not connected to a provider of {self.type_name}")
            return await self.provider.call(operation, *args)

        return call

    def describe(self) -> dict[str, Any]:
        d = super().describe()
        d["connectors"] = [self.provider.full_name] if self.provider else []
        return d


def connect_service(provider: ServiceProvider[Any], consumer: ServiceConsumer[Any]) -> None:
    if not isinstance(provider, ServiceProvider) or not isinstance(consumer, ServiceConsumer):
        raise ServiceError(f"a service connection joins a provider and a consumer: {provider!r}, {consumer!r}")
    if provider.interface is not consumer.interface:
        raise ServiceError(
            f"interface mismatch: {provider.full_name} provides {provider.type_name}, "
            f"{consumer.full_name} requires {consumer.type_name}"
        )
    consumer.provider = provider
