"""IDL module ``IIS``: the mobile-robot interfaces of the 2010 mobility sub-working-group (移動 SWG 共通 IF),
used by ObstacleMonitor, CollisionDetection and ObstacleAvoidance."""

from __future__ import annotations

import enum
from dataclasses import field
from typing import Annotated

import numpy as np

from rtcpy.cdr import Boolean, Double, Long, Seq

from ._base import idl_struct
from .rtc import Pose2D, Time, Velocity2D


@idl_struct("IIS::TimedVelocity2D", "IIS.idl")
class TimedVelocity2D:
    tm: Time = field(default_factory=Time)
    id: Annotated[np.ndarray, Seq(Long)] = field(default_factory=lambda: np.zeros(0, dtype="i4"))
    data: Velocity2D = field(default_factory=Velocity2D)
    error: Annotated[np.ndarray, Seq(Double)] = field(default_factory=lambda: np.zeros(0, dtype="f8"))


@idl_struct("IIS::TimedPose2D", "IIS.idl")
class TimedPose2D:
    tm: Time = field(default_factory=Time)
    id: Annotated[np.ndarray, Seq(Long)] = field(default_factory=lambda: np.zeros(0, dtype="i4"))
    data: Pose2D = field(default_factory=Pose2D)
    error: Annotated[np.ndarray, Seq(Double)] = field(default_factory=lambda: np.zeros(0, dtype="f8"))


class State(enum.IntEnum):
    """`IIS::TimedState.id` values, in the seed's enum order."""

    INITIAL = 0
    NO_OBSTACLE = 1
    STOP = 2
    WAITING = 3
    AVOID = 4
    WARNING = 5
    RUNNING = 6


@idl_struct("IIS::TimedState", "IIS.idl")
class TimedState:
    tm: Time = field(default_factory=Time)
    id: Annotated[int, Long] = 0
    isStop: Annotated[bool, Boolean] = False
