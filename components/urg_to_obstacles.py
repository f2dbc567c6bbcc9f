"""Urg_to_Obstacles (障害物検知コンポーネント, seed 3.2): URG ranges → obstacle circles in the robot frame.

Ports (seed 3.2.3)
    urg       InPort   RTC::TimedLongSeq   ranges [mm], data[0] is sensor step `urg_anglemin`
    obstacle  OutPort  RTC::TimedObstacles circles x, y, r [m] in the robot frame, with the scan's time stamp

Configuration (seed 3.2.4): obstacle_max_radius 0.05 [m], max_dist 3.0 [m], urg_res 0.25 [deg],
urg_anglefront 540 [step], urg_anglemin 0 [step], urg_pos_x 0.0 [m], urg_pos_y 0.0 [m], urg_pos_theta 0.0 [rad].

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
angle of data[0] and the resolution come from the sensor whenever the scan length changes, so a switch of the
LRF's configuration set (mode0 → mode1) keeps the obstacles where they are; unconnected, the configuration
above is used, as in the seed.

Contract (spec 3.2): every kept point lies inside a circle; 0 < r ≤ obstacle_max_radius; circles come from
neighbouring points; a wall 1 m away gives ≥ 10× fewer circles than points; deterministic; no point → none.
"""

from __future__ import annotations

import math

import numpy as np

from idl_types import RTC, LRFInfo
from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, ServiceConsumer

__all__ = ["Urg_to_Obstacles", "scan_points", "scan_to_obstacles"]

MIN_VALID_MM = 20
MIN_RADIUS = 0.01  # [m]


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
    d = np.asarray(ranges_mm, dtype=float)
    i = np.arange(d.size)
    keep = (d >= MIN_VALID_MM) & (d / 1000.0 <= max_dist)
    theta = np.deg2rad((urg_anglemin + i[keep] - urg_anglefront) * urg_res) + urg_pos_theta
    dist = d[keep] / 1000.0
    return np.column_stack((urg_pos_x + dist * np.cos(theta), urg_pos_y + dist * np.sin(theta)))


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
    pts = scan_points(
        ranges_mm,
        max_dist=max_dist,
        urg_res=urg_res,
        urg_anglefront=urg_anglefront,
        urg_anglemin=urg_anglemin,
        urg_pos_x=urg_pos_x,
        urg_pos_y=urg_pos_y,
        urg_pos_theta=urg_pos_theta,
    )
    n = len(pts)
    if n == 0:
        return np.zeros((0, 3))
    big_r = obstacle_max_radius
    step = np.hypot(*np.diff(pts, axis=0).T) if n > 1 else np.zeros(0)
    breaks = step > big_r
    run = np.concatenate(([0], np.cumsum(breaks)))
    # arc length along the scan, with a jump of 4R at every break so that runs never share a piece
    path = np.concatenate(([0.0], np.cumsum(np.where(breaks, 4 * big_r, step))))
    run_start = path[np.searchsorted(run, run, side="left")]
    piece_in_run = np.floor((path - run_start) / (2 * big_r)).astype(np.int64)
    key = run.astype(np.int64) * (n + 1) + piece_in_run
    _, piece = np.unique(key, return_inverse=True)  # pieces numbered in scan order
    count = piece.max() + 1
    lo = np.full(count, np.inf)
    hi = np.full(count, -np.inf)
    np.minimum.at(lo, piece, path)
    np.maximum.at(hi, piece, path)
    mid = (lo + hi) / 2
    cx = np.interp(mid, path, pts[:, 0])
    cy = np.interp(mid, path, pts[:, 1])
    reach = np.hypot(pts[:, 0] - cx[piece], pts[:, 1] - cy[piece])
    r = np.zeros(count)
    np.maximum.at(r, piece, reach)
    r = np.clip(r, min(MIN_RADIUS, big_r), big_r)
    return np.column_stack((cx, cy, r))


class Urg_to_Obstacles(DataFlowComponent):
    """URG ranges in, obstacle circles out (module docstring)."""

    urg = InPort(RTC.TimedLongSeq)
    obstacle = OutPort(RTC.TimedObstacles)
    LRF: ServiceConsumer[LRFInfo] = ServiceConsumer(LRFInfo)  # extension: optional, see _sensor_geometry

    class Config(ConfigModel):
        obstacle_max_radius: float = 0.05
        max_dist: float = 3.0
        urg_res: float = 0.25
        urg_anglefront: int = 540
        urg_anglemin: int = 0
        urg_pos_x: float = 0.0
        urg_pos_y: float = 0.0
        urg_pos_theta: float = 0.0

    def on_activated(self, ec_id: int) -> None:
        self._geometry: tuple[int, dict[str, float]] | None = None

    async def on_execute(self, ec_id: int) -> None:
        scan = self.urg.read_newest()
        if scan is None:
            return
        params = self.config.model_dump()
        if self.LRF.provider is not None:
            params.update(await self._sensor_geometry(len(scan.data)))
        circles = scan_to_obstacles(scan.data, **params)
        self.obstacle.write(RTC.TimedObstacles.from_xyr(circles, scan.tm))
        self._last_count = len(circles)

    async def _sensor_geometry(self, length: int) -> dict[str, float]:
        """Extension: with the LRF service connected, the step geometry comes from the sensor (asked again when
        the scan length changes), so switching LRFCapture_URG's set needs no change here."""
        if self._geometry is None or self._geometry[0] != length:
            try:
                offset, res = await self.LRF.getOffsetFOV(), await self.LRF.getResolution()
            except RuntimeError:  # no PP yet: the configuration stands
                return {}
            res_deg = math.degrees(res)
            first = round((math.degrees(offset) - 90.0) / res_deg)  # data[0] in steps from the front
            self._geometry = (length, {"urg_res": res_deg, "urg_anglefront": 0, "urg_anglemin": first})
            self.log.info("scan geometry from LRF: %d points, first at %d steps from the front", length, first)
        return self._geometry[1]

    def status_text(self) -> str:
        return f"{getattr(self, '_last_count', 0)} obstacles"
