"""Service interface ``LRFInfo`` (seed 3.1.7): what LRFCapture_URG measures with its current settings."""

from __future__ import annotations

from typing import Annotated, Protocol, runtime_checkable

from rtcpy.cdr import Double, Short

from ._base import idl_interface

__all__ = ["LRFInfo", "LRFNotReadyError"]


class LRFNotReadyError(RuntimeError):
    """Raised by an LRFInfo provider that does not know its scan geometry yet (before the sensor's first
    successful `PP`). A consumer may wait for it; any other error is a fault."""


@runtime_checkable
class LRFInfo(Protocol):
    """IDL ``interface LRFInfo`` (``idl/LRFInfo.idl``). Methods may be plain or async; consumers always ``await``
    them. The return annotations carry the IDL types of the operations. Before the geometry is known, each
    raises `LRFNotReadyError`."""

    def getTotalScanPoints(self) -> Annotated[int, Short]:
        """Number of steps published in `RangeData` [points] (IDL ``short``)."""
        ...

    def getResolution(self) -> Annotated[float, Double]:
        """Angle between two steps [rad/step] (IDL ``double``)."""
        ...

    def getOffsetFOV(self) -> Annotated[float, Double]:
        """Angle of the first published step [rad], 0 at the sensor's 3 o'clock, CCW (IDL ``double``)."""
        ...


idl_interface(LRFInfo, "LRFInfo", "LRFInfo.idl")
