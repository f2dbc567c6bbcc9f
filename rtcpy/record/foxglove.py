"""Derived channels in Foxglove's well-known schemas, so the Foxglove app (and other MCAP-aware viewers that
know them) show a run with no configuration: JSON messages (``json`` encoding) whose schema is named as
Foxglove names it (``foxglove.LaserScan``, ...), with a JSON schema of the fields we write.

    from (IDL type of an OutPort)          derived topic                         schema
    RTC::TimedLongSeq of an LRF's owner    /foxglove/scan/INST.PORT              foxglove.LaserScan  (ranges m)
    RTC::TimedObstacles                    /foxglove/obstacles/INST.PORT         foxglove.SceneUpdate (cylinders)
    IIS::TimedPose2D / RTC::TimedPose2D    /tf                                   foxglove.FrameTransform world→base_link
                                           /foxglove/footprint                   foxglove.SceneUpdate (the robot)
    IIS::TimedState                        /foxglove/log                         foxglove.Log

Frames: ``world`` (the simulator's world frame), ``base_link`` (the robot; obstacles and scans are in it: the
LRF's mounting offset is not applied). A scan's angles come from the LRF service (`getOffsetFOV`,
`getResolution`, asked through the system service once the sensor answers): until then no LaserScan is written.

The derivation runs in the recorder's writer thread, from the CDR bytes it writes (never on the loop).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from rtcpy_idl import IIS

__all__ = ["SCHEMAS", "Derivation", "footprint", "laser_scan", "obstacles_scene", "pose_transform", "state_log"]

Derivation = Callable[[Any], list[tuple[str, dict[str, Any]]]]


def _obj(**props: Any) -> dict[str, Any]:
    return {"type": "object", "properties": props}


_NUM = {"type": "number"}
_TIME = _obj(sec={"type": "integer"}, nsec={"type": "integer"})
_VEC3 = _obj(x=_NUM, y=_NUM, z=_NUM)
_QUAT = _obj(x=_NUM, y=_NUM, z=_NUM, w=_NUM)
_POSE = _obj(position=_VEC3, orientation=_QUAT)
_COLOR = _obj(r=_NUM, g=_NUM, b=_NUM, a=_NUM)
_ENTITY = _obj(
    timestamp=_TIME,
    frame_id={"type": "string"},
    id={"type": "string"},
    lifetime=_TIME,
    frame_locked={"type": "boolean"},
    cylinders={"type": "array", "items": _obj(pose=_POSE, size=_VEC3, bottom_scale=_NUM, top_scale=_NUM, color=_COLOR)},
)

#: schema name → JSON schema text
SCHEMAS: dict[str, bytes] = {
    name: json.dumps({"title": name, **schema}).encode()
    for name, schema in {
        "foxglove.LaserScan": _obj(
            timestamp=_TIME,
            frame_id={"type": "string"},
            pose=_POSE,
            start_angle=_NUM,
            end_angle=_NUM,
            ranges={"type": "array", "items": _NUM},
            intensities={"type": "array", "items": _NUM},
        ),
        "foxglove.SceneUpdate": _obj(deletions={"type": "array"}, entities={"type": "array", "items": _ENTITY}),
        "foxglove.FrameTransform": _obj(
            timestamp=_TIME,
            parent_frame_id={"type": "string"},
            child_frame_id={"type": "string"},
            translation=_VEC3,
            rotation=_QUAT,
        ),
        "foxglove.Log": _obj(
            timestamp=_TIME,
            level={"type": "integer"},
            message={"type": "string"},
            name={"type": "string"},
            file={"type": "string"},
            line={"type": "integer"},
        ),
    }.items()
}

_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _stamp(value: Any) -> dict[str, int]:
    tm = value.tm
    return {"sec": int(tm.sec), "nsec": int(tm.nsec)}


def _yaw(theta: float) -> dict[str, float]:
    """The quaternion of a rotation by `theta` [rad] about z: (0, 0, sin θ/2, cos θ/2)."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)}


def laser_scan(topic: str, geometry: Callable[[], tuple[int, float, float] | None]) -> Derivation:
    """RangeData [mm] → LaserScan [m]; `geometry()` gives (points, angle of data[0], step [rad]) or None (not
    known yet); a scan of another length than `points` (taken under another set) gives nothing. A range
    below 20 mm (the URG's error codes) is written as null (no return)."""

    def derive(value: Any) -> list[tuple[str, dict[str, Any]]]:
        g = geometry()
        if g is None or g[0] != len(value.data):
            return []
        _, first, step = g
        mm = np.asarray(value.data, dtype=float)
        m = np.where(mm >= 20, mm / 1000.0, np.nan)
        ranges = [None if math.isnan(x) else x for x in m.tolist()]  # JSON has no NaN: null
        msg = {
            "timestamp": _stamp(value),
            "frame_id": "base_link",
            "pose": _IDENTITY,
            "start_angle": first,
            "end_angle": first + step * max(len(ranges) - 1, 0),
            "ranges": ranges,
            "intensities": [],
        }
        return [(topic, msg)]

    return derive


def _cylinder(x: float, y: float, r: float, color: dict[str, float], height: float = 0.1) -> dict[str, Any]:
    return {
        "pose": {"position": {"x": x, "y": y, "z": height / 2}, "orientation": _IDENTITY["orientation"]},
        "size": {"x": 2 * r, "y": 2 * r, "z": height},
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": color,
    }


def obstacles_scene(topic: str, source: str) -> Derivation:
    """TimedObstacles → one SceneUpdate entity (id `source`) of red cylinders in base_link, replacing the last."""

    def derive(value: Any) -> list[tuple[str, dict[str, Any]]]:
        o = value.obstacles
        red = {"r": 0.9, "g": 0.2, "b": 0.1, "a": 0.8}
        cyl = [_cylinder(float(x), float(y), float(r), red) for x, y, r in zip(o["x"], o["y"], o["r"], strict=True)]
        entity = {
            "timestamp": _stamp(value),
            "frame_id": "base_link",
            "id": source,
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": False,
            "cylinders": cyl,
        }
        return [(topic, {"deletions": [], "entities": [entity]})]

    return derive


def pose_transform(topic: str) -> Derivation:
    """A 2-D pose (x, y [m], heading [rad]) in the world → FrameTransform world → base_link."""

    def derive(value: Any) -> list[tuple[str, dict[str, Any]]]:
        p = value.data
        return [
            (
                topic,
                {
                    "timestamp": _stamp(value),
                    "parent_frame_id": "world",
                    "child_frame_id": "base_link",
                    "translation": {"x": float(p.position.x), "y": float(p.position.y), "z": 0.0},
                    "rotation": _yaw(float(p.heading)),
                },
            )
        ]

    return derive


def footprint(topic: str, radius: float, every: int = 40) -> Derivation:
    """The robot's footprint, a disc of `radius` [m] locked to base_link, with every `every`-th pose (so a
    viewer that starts in the middle shows it within `every` poses)."""
    count = [0]

    def derive(value: Any) -> list[tuple[str, dict[str, Any]]]:
        count[0] += 1
        if count[0] % every != 1:
            return []
        entity = {
            "timestamp": _stamp(value),
            "frame_id": "base_link",
            "id": "footprint",
            "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": True,
            "cylinders": [_cylinder(0.0, 0.0, radius, {"r": 0.2, "g": 0.4, "b": 0.9, "a": 0.5}, 0.05)],
        }
        return [(topic, {"deletions": [], "entities": [entity]})]

    return derive


_LEVEL = {"STOP": 3, "WAITING": 3, "AVOID": 3}  # foxglove.Log: 2 INFO, 3 WARNING


def state_log(topic: str, source: str) -> Derivation:
    """TimedState → a Log line "SOURCE: STATE" when the state changes (WARNING for STOP, WAITING, AVOID)."""
    last: list[int | None] = [None]

    def derive(value: Any) -> list[tuple[str, dict[str, Any]]]:
        if value.id == last[0]:
            return []
        last[0] = value.id
        try:
            name = IIS.State(value.id).name
        except ValueError:
            name = f"state {value.id}"
        msg = {
            "timestamp": _stamp(value),
            "level": _LEVEL.get(name, 2),
            "message": f"{source}: {name}" + (" (isStop)" if value.isStop else ""),
            "name": source,
            "file": "",
            "line": 0,
        }
        return [(topic, msg)]

    return derive
