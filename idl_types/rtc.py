"""IDL module ``RTC``: OpenRTM's BasicDataType and ExtendedDataTypes that rtcpy users need, and the
obstacle types of the 2011 platform (``RTC::TimedObstacle``/``TimedObstacles``).

The OpenRTM types are declared by OpenRTM's own `BasicDataType.idl` and `ExtendedDataTypes.idl`; rtcpy mirrors
no IDL of them (`idl_types/idl/BasicDataTypes.idl` includes those files). The classes have their field names
and order, so the CDR bodies match those of an OpenRTM peer, and a test checks them field by field against
those files. The obstacle types are declared in `idl_types/idl/Obstacles.idl`.

Numeric sequences are numpy arrays; ``TimedObstacles.obstacles`` is a structured array with fields
``x, y, r, tm`` (use `TimedObstacles.from_xyr` / `.xyr`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import field
from typing import Annotated

import numpy as np

from rtcpy.cdr import Boolean, Char, Double, Float, Long, Octet, Seq, Short, String, ULong, numpy_dtype

from ._base import idl_struct


@idl_struct("RTC::Time", "BasicDataType.idl")
class Time:
    sec: Annotated[int, ULong] = 0
    nsec: Annotated[int, ULong] = 0

    @classmethod
    def from_seconds(cls, t: float) -> Time:
        sec = math.floor(t)
        return cls(sec & 0xFFFFFFFF, min(round((t - sec) * 1e9), 999_999_999))

    def to_seconds(self) -> float:
        return self.sec + self.nsec * 1e-9

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Time) and (self.sec, self.nsec) == (other.sec, other.nsec)

    def __hash__(self) -> int:
        return hash((self.sec, self.nsec))

    def __repr__(self) -> str:
        return f"Time({self.sec}, {self.nsec})"


def _tm() -> Time:
    return Time()


def _empty(dtype: str) -> Callable[[], np.ndarray]:
    return lambda: np.zeros(0, dtype=dtype)


@idl_struct("RTC::TimedBoolean", "BasicDataType.idl")
class TimedBoolean:
    tm: Time = field(default_factory=_tm)
    data: Annotated[bool, Boolean] = False


@idl_struct("RTC::TimedOctet", "BasicDataType.idl")
class TimedOctet:
    tm: Time = field(default_factory=_tm)
    data: Annotated[int, Octet] = 0


@idl_struct("RTC::TimedChar", "BasicDataType.idl")
class TimedChar:
    tm: Time = field(default_factory=_tm)
    data: Annotated[str, Char] = "\0"


@idl_struct("RTC::TimedShort", "BasicDataType.idl")
class TimedShort:
    tm: Time = field(default_factory=_tm)
    data: Annotated[int, Short] = 0


@idl_struct("RTC::TimedLong", "BasicDataType.idl")
class TimedLong:
    tm: Time = field(default_factory=_tm)
    data: Annotated[int, Long] = 0


@idl_struct("RTC::TimedULong", "BasicDataType.idl")
class TimedULong:
    tm: Time = field(default_factory=_tm)
    data: Annotated[int, ULong] = 0


@idl_struct("RTC::TimedFloat", "BasicDataType.idl")
class TimedFloat:
    tm: Time = field(default_factory=_tm)
    data: Annotated[float, Float] = 0.0


@idl_struct("RTC::TimedDouble", "BasicDataType.idl")
class TimedDouble:
    tm: Time = field(default_factory=_tm)
    data: Annotated[float, Double] = 0.0


@idl_struct("RTC::TimedString", "BasicDataType.idl")
class TimedString:
    tm: Time = field(default_factory=_tm)
    data: Annotated[str, String] = ""


@idl_struct("RTC::TimedOctetSeq", "BasicDataType.idl")
class TimedOctetSeq:
    tm: Time = field(default_factory=_tm)
    data: Annotated[np.ndarray, Seq(Octet)] = field(default_factory=_empty("u1"))


@idl_struct("RTC::TimedShortSeq", "BasicDataType.idl")
class TimedShortSeq:
    tm: Time = field(default_factory=_tm)
    data: Annotated[np.ndarray, Seq(Short)] = field(default_factory=_empty("i2"))


@idl_struct("RTC::TimedLongSeq", "BasicDataType.idl")
class TimedLongSeq:
    tm: Time = field(default_factory=_tm)
    data: Annotated[np.ndarray, Seq(Long)] = field(default_factory=_empty("i4"))


@idl_struct("RTC::TimedFloatSeq", "BasicDataType.idl")
class TimedFloatSeq:
    tm: Time = field(default_factory=_tm)
    data: Annotated[np.ndarray, Seq(Float)] = field(default_factory=_empty("f4"))


@idl_struct("RTC::TimedDoubleSeq", "BasicDataType.idl")
class TimedDoubleSeq:
    tm: Time = field(default_factory=_tm)
    data: Annotated[np.ndarray, Seq(Double)] = field(default_factory=_empty("f8"))


@idl_struct("RTC::Point2D", "ExtendedDataTypes.idl")
class Point2D:
    x: Annotated[float, Double] = 0.0
    y: Annotated[float, Double] = 0.0


@idl_struct("RTC::Velocity2D", "ExtendedDataTypes.idl")
class Velocity2D:
    vx: Annotated[float, Double] = 0.0
    vy: Annotated[float, Double] = 0.0
    va: Annotated[float, Double] = 0.0


@idl_struct("RTC::Pose2D", "ExtendedDataTypes.idl")
class Pose2D:
    position: Point2D = field(default_factory=Point2D)
    heading: Annotated[float, Double] = 0.0


@idl_struct("RTC::TimedVelocity2D", "ExtendedDataTypes.idl")
class TimedVelocity2D:
    tm: Time = field(default_factory=_tm)
    data: Velocity2D = field(default_factory=Velocity2D)


@idl_struct("RTC::TimedPose2D", "ExtendedDataTypes.idl")
class TimedPose2D:
    tm: Time = field(default_factory=_tm)
    data: Pose2D = field(default_factory=Pose2D)


@idl_struct("RTC::TimedObstacle", "Obstacles.idl")
class TimedObstacle:
    """One obstacle circle; the time stamp is *last*, as in this platform's original IDL."""

    x: Annotated[float, Double] = 0.0
    y: Annotated[float, Double] = 0.0
    r: Annotated[float, Double] = 0.0
    tm: Time = field(default_factory=_tm)


OBSTACLE_DTYPE = numpy_dtype(TimedObstacle)


@idl_struct("RTC::TimedObstacles", "Obstacles.idl")
class TimedObstacles:
    tm: Time = field(default_factory=_tm)
    obstacles: Annotated[np.ndarray, Seq(TimedObstacle)] = field(
        default_factory=lambda: np.zeros(0, dtype=OBSTACLE_DTYPE)
    )

    @classmethod
    def from_xyr(cls, xyr: np.ndarray, tm: Time) -> TimedObstacles:
        """Build from an (N, 3) array of x, y, r [m]; every obstacle carries `tm`."""
        xyr = np.asarray(xyr, dtype=float).reshape(-1, 3)
        obs = np.zeros(len(xyr), dtype=OBSTACLE_DTYPE)
        obs["x"], obs["y"], obs["r"] = xyr[:, 0], xyr[:, 1], xyr[:, 2]
        obs["tm"]["sec"], obs["tm"]["nsec"] = tm.sec, tm.nsec
        return cls(tm, obs)

    @property
    def xyr(self) -> np.ndarray:
        """The obstacles as an (N, 3) float array of x, y, r [m]."""
        o = self.obstacles
        return np.column_stack((o["x"], o["y"], o["r"])) if len(o) else np.zeros((0, 3))
