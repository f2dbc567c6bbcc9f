"""Urg_to_Obstacles (障害物検知コンポーネント, seed 3.2): URG ranges → obstacle circles in the robot frame.

Ports (seed 3.2.3)
    urg       InPort   RTC::TimedLongSeq   ranges [mm], data[0] is sensor step `urg_anglemin`
    obstacle  OutPort  RTC::TimedObstacles circles x, y, r [m] in the robot frame, with the scan's time stamp

Configuration (seed 3.2.4): obstacle_max_radius 0.05 [m], max_dist 3.0 [m], urg_res 0.25 [deg],
urg_anglefront 540 [step], urg_anglemin 0 [step], urg_pos_x 0.0 [m], urg_pos_y 0.0 [m], urg_pos_theta 0.0 [rad].
Bounds, units and descriptions: `Config`.

Algorithm (`scan_to_obstacles`)
1. angle of data[i] from the sensor front: θ_i = (urg_anglemin + i − urg_anglefront) · urg_res [deg], CCW;
2. keep 20 mm ≤ d_i and d_i / 1000 ≤ max_dist (values under 20 are error codes on every URG);
3. sensor point (d cos θ, d sin θ) → robot frame: rotate by urg_pos_theta, translate by (urg_pos_x, urg_pos_y);
4. thin out (適度な大きさに間引く): consecutive kept points form a run until two neighbours are farther apart
   than R = obstacle_max_radius (another object); each run is cut into pieces of at most 2R of path length
   along the scan; a piece becomes one circle centred at the point half-way along its path, so every point
   of the piece is within R of the centre (path distance bounds straight distance);
5. size (障害物サイズ情報を付加): r = the largest distance from the centre to a point of the piece, at least
   10 mm (a single point still has the size of the sensor's accuracy) and never more than R.

Extension: an optional service port `LRF` (consumer of LRFInfo). Connected to LRFCapture_URG's provider, the
angle of data[0] and the resolution come from the sensor, so a switch of the LRF's configuration set (mode0 →
mode1) keeps the obstacles where they are; unconnected, the configuration above is used, as in the seed.
- The service is asked on every scan (three in-process calls, a few µs): a set that moves the window but
  keeps the number of points is followed from the next scan, which a cache keyed on the scan length missed.
- A scan whose length differs from getTotalScanPoints was taken under other settings than the service now
  describes (a switch happened in between): its angles are unknown, so it is dropped (`mismatched_scans`).
- Before the sensor's first PP the service raises LRFNotReadyError and the configuration stands; any other
  error of the service (or an answer that is not a finite positive resolution) is a fault: ERROR.

Bounds: every parameter is bounded (`Config`); a scan longer than MAX_SCAN_POINTS (SCIP's step fields have four
digits, so no URG sends more) is dropped and counted (`oversized_scans`), so a cycle's work stays bounded.

Contract (spec 3.2): every kept point lies inside a circle; 0 < r ≤ obstacle_max_radius; circles come from
neighbouring points; a wall 1 m away gives ≥ 10× fewer circles than points; deterministic; no point → none.
"""

from __future__ import annotations

import contextlib
import functools
import math
from typing import Any, ClassVar, NamedTuple

import numpy as np

from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, ServiceConsumer, param
from rtcpy_idl import RTC, LRFInfo, LRFNotReadyError

__all__ = ["ScanGeometry", "Urg_to_Obstacles", "scan_points", "scan_to_obstacles"]

MIN_VALID_MM = 20
MIN_RADIUS = 0.01  # [m]
MAX_SCAN_POINTS = 10_000  # SCIP's step fields have four digits: no URG sends a longer scan
MAX_STEP = 9999  # the largest step number SCIP can name


def scan_points(
    ranges_mm: np.ndarray,
    *,
    max_dist: float,
    urg_res: float,
    urg_anglefront: int,
    urg_anglemin: int,
    urg_pos_x: float,
    urg_pos_y: float,
    urg_pos_theta: float,
) -> np.ndarray:
    """Steps 1–3: the kept scan points in the robot frame, (M, 2), in scan order."""
    x, y = _scan_xy(ranges_mm, max_dist, urg_res, urg_anglefront, urg_anglemin, urg_pos_x, urg_pos_y, urg_pos_theta)
    return np.column_stack((x, y))


def _scan_xy(
    ranges_mm: np.ndarray,
    max_dist: float,
    urg_res: float,
    urg_anglefront: int,
    urg_anglemin: int,
    urg_pos_x: float,
    urg_pos_y: float,
    urg_pos_theta: float,
) -> tuple[np.ndarray, np.ndarray]:
    """`scan_points` as two arrays x, y."""
    d = np.asarray(ranges_mm, dtype=float)
    keep = np.flatnonzero((d >= MIN_VALID_MM) & (d / 1000.0 <= max_dist))
    cos, sin = _directions(d.size, urg_res, urg_anglefront, urg_anglemin, urg_pos_theta)
    dist = d[keep] / 1000.0
    return urg_pos_x + dist * cos[keep], urg_pos_y + dist * sin[keep]


@functools.lru_cache(maxsize=8)
def _directions(n: int, urg_res: float, urg_anglefront: int, urg_anglemin: int, urg_pos_theta: float) -> Any:
    """cos θ_i, sin θ_i of the n steps of a scan, θ_i = (urg_anglemin + i − urg_anglefront)·urg_res [deg] +
    urg_pos_theta: the same every scan, so computed once per geometry (read-only)."""
    theta = np.deg2rad((urg_anglemin + np.arange(n) - urg_anglefront) * urg_res) + urg_pos_theta
    cos, sin = np.cos(theta), np.sin(theta)
    cos.flags.writeable = sin.flags.writeable = False
    return cos, sin


def scan_to_obstacles(
    ranges_mm: np.ndarray,
    *,
    obstacle_max_radius: float,
    max_dist: float,
    urg_res: float,
    urg_anglefront: int,
    urg_anglemin: int,
    urg_pos_x: float,
    urg_pos_y: float,
    urg_pos_theta: float,
) -> np.ndarray:
    """Obstacle circles (N, 3) of x, y, r [m] in the robot frame (module docstring, steps 1–5)."""
    x, y = _scan_xy(ranges_mm, max_dist, urg_res, urg_anglefront, urg_anglemin, urg_pos_x, urg_pos_y, urg_pos_theta)
    n = len(x)
    if n == 0:
        return np.zeros((0, 3))
    big_r = obstacle_max_radius
    step = np.hypot(x[1:] - x[:-1], y[1:] - y[:-1])
    breaks = step > big_r
    # arc length along the scan, with a jump of 4R at every break so that runs never share a piece
    path = np.zeros(n)
    np.cumsum(np.where(breaks, 4 * big_r, step), out=path[1:])
    # Runs and pieces are consecutive in scan order (path never decreases), so each is found by where it
    # starts: no sorting, no scattered reductions.
    run_first = np.flatnonzero(np.concatenate(([True], breaks)))
    run = np.cumsum(np.concatenate(([0], breaks)))
    piece_in_run = np.floor((path - path[run_first][run]) / (2 * big_r)).astype(np.int64)
    key = run * (n + 1) + piece_in_run
    new_piece = np.concatenate(([True], key[1:] != key[:-1]))
    first = np.flatnonzero(new_piece)  # where each piece starts
    last = np.concatenate((first[1:], [n])) - 1
    piece = np.cumsum(new_piece) - 1
    mid = (path[first] + path[last]) / 2
    cx = np.interp(mid, path, x)
    cy = np.interp(mid, path, y)
    reach = np.hypot(x - cx[piece], y - cy[piece])
    r = np.clip(np.maximum.reduceat(reach, first), min(MIN_RADIUS, big_r), big_r)
    return np.column_stack((cx, cy, r))


class ScanGeometry(NamedTuple):
    """Where a scan's values point: data[i] is (anglemin + i − anglefront)·res_deg degrees from the front."""

    res_deg: float  # [deg/step]
    anglefront: int  # [step]
    anglemin: int  # [step] of data[0]


class Urg_to_Obstacles(DataFlowComponent):
    """URG ranges in, obstacle circles out (module docstring)."""

    events: ClassVar[dict[str, str] | None] = {}  # emits none

    urg = InPort(RTC.TimedLongSeq)
    obstacle = OutPort(RTC.TimedObstacles)
    LRF: ServiceConsumer[LRFInfo] = ServiceConsumer(LRFInfo)  # extension: optional, see _sensor_geometry

    class Config(ConfigModel):
        """Steps are SCIP's (four digits); lengths have physical minimums (1 mm circles, 20 mm ranges)."""

        obstacle_max_radius: float = param(
            0.05, ge=0.001, le=1, unit="m", description="largest obstacle circle (障害物の最大半径)"
        )
        max_dist: float = param(
            3.0, ge=MIN_VALID_MM / 1000, le=100, unit="m", description="farthest range kept (検出する最大距離)"
        )
        urg_res: float = param(0.25, ge=0.01, le=10, unit="deg", description="angle between two steps (角度分解能)")
        urg_anglefront: int = param(540, ge=0, le=MAX_STEP, unit="step", description="the front step (中心値)")
        urg_anglemin: int = param(0, ge=0, le=MAX_STEP, unit="step", description="the step of data[0] (最小値)")
        urg_pos_x: float = param(0.0, ge=-10, le=10, unit="m", description="sensor position, forward (取り付け位置)")
        urg_pos_y: float = param(0.0, ge=-10, le=10, unit="m", description="sensor position, left (取り付け位置)")
        urg_pos_theta: float = param(
            0.0, ge=-2 * math.pi, le=2 * math.pi, unit="rad", description="sensor heading, CCW (取り付け角)"
        )

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.start_afresh()

    def start_afresh(self) -> None:
        """Every per-activation attribute with its initial value, in one place: called at construction (so
        status_text and extra_status answer before activation) and at each activation."""
        self.sensor_geometry: ScanGeometry | None = None  # the last geometry the LRF service gave
        self.obstacle_count = 0  # circles in the last list written
        self.oversized_scans = 0
        self.mismatched_scans = 0

    def on_activated(self, ec_id: int) -> None:
        self.start_afresh()

    async def on_execute(self, ec_id: int) -> None:
        scan = self.urg.read_newest()
        if scan is None:
            return
        length = len(scan.data)
        if length > MAX_SCAN_POINTS:
            self.oversized_scans += 1
            return
        geometry: ScanGeometry | None = self.configured_geometry()
        if self.LRF.provider is not None:
            with contextlib.suppress(LRFNotReadyError):  # no PP yet: the configuration stands
                geometry = await self._sensor_geometry(length)
        if geometry is None:
            self.mismatched_scans += 1
            return
        circles = self.obstacles_for(scan.data, geometry)
        self.obstacle.write(RTC.TimedObstacles.from_xyr(circles, scan.tm))
        self.obstacle_count = len(circles)

    def configured_geometry(self) -> ScanGeometry:
        c = self.config
        return ScanGeometry(c.urg_res, c.urg_anglefront, c.urg_anglemin)

    def obstacles_for(self, ranges_mm: np.ndarray, geometry: ScanGeometry) -> np.ndarray:
        """`scan_to_obstacles` with this component's configuration and the scan's geometry."""
        c = self.config
        return scan_to_obstacles(
            ranges_mm,
            obstacle_max_radius=c.obstacle_max_radius,
            max_dist=c.max_dist,
            urg_res=geometry.res_deg,
            urg_anglefront=geometry.anglefront,
            urg_anglemin=geometry.anglemin,
            urg_pos_x=c.urg_pos_x,
            urg_pos_y=c.urg_pos_y,
            urg_pos_theta=c.urg_pos_theta,
        )

    async def _sensor_geometry(self, length: int) -> ScanGeometry | None:
        """Extension: the step geometry from the LRF service, asked for every scan (module docstring); None
        when the scan's length is not what the service publishes now."""
        if await self.LRF.getTotalScanPoints() != length:
            return None
        offset, res = await self.LRF.getOffsetFOV(), await self.LRF.getResolution()
        if not (math.isfinite(offset) and abs(offset) <= 4 * math.pi and 0 < res <= 2 * math.pi):
            raise ValueError(f"the LRF service answered offset {offset!r} rad, resolution {res!r} rad/step")
        res_deg = math.degrees(res)
        first = round((math.degrees(offset) - 90.0) / res_deg)  # data[0] in steps from the front
        geometry = ScanGeometry(res_deg, 0, first)
        if geometry != self.sensor_geometry:
            self.log.info("scan geometry from LRF: %d points, first at %d steps from the front", length, first)
            self.sensor_geometry = geometry
        return geometry

    def status_text(self) -> str:
        return f"{self.obstacle_count} obstacles"

    def extra_status(self) -> dict[str, Any]:
        return {
            "obstacles": self.obstacle_count,
            "geometry": "from LRF" if self.sensor_geometry else "configured",
            "oversized_scans": self.oversized_scans,
            "mismatched_scans": self.mismatched_scans,
        }
