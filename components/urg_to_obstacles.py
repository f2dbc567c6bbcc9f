"""Urg_to_Obstacles (障害物検知コンポーネント, seed 3.2): URG ranges → obstacle circles in the robot frame.

Ports (seed 3.2.3)
    urg       InPort   RTC::TimedLongSeq   ranges [mm], data[0] is sensor step `urg_anglemin`
    obstacle  OutPort  RTC::TimedObstacles circles x, y, r [m] in the robot frame, with the scan's time stamp

Configuration (seed 3.2.4): obstacle_max_radius 0.05 [m], max_dist 3.0 [m], urg_res 0.25 [deg],
urg_anglefront 540 [step], urg_anglemin 0 [step], urg_pos_x 0.0 [m], urg_pos_y 0.0 [m], urg_pos_theta 0.0 [rad].
Bounds, units and descriptions: `Config`.

Algorithm (`scan_to_obstacles`)
1. angle of data[i] from the sensor front: θ_i = (urg_anglemin + i − urg_anglefront) · urg_res [deg], CCW;
2. keep DMIN ≤ d_i and d_i / 1000 ≤ max_dist (values under DMIN are error codes: DMIN is the device's, from
   PP through the LRF service, else `urg_dmin`, 20 mm by default as in the seed: see "Error codes" below);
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
- The service is asked on every scan (three calls; a provider's implementation in this process is called as
  the port calls it, `rtcpy._tasks.call`, without the port's layers: 8 µs instead of 35): a set that moves the
  window but keeps the number of points is followed from the next scan, which a cache keyed on the scan length
  missed. What follows from the geometry (cos/sin per step, the front sector's steps) is computed once per
  geometry, keyed on every term of θ_i.
- A scan whose length differs from getTotalScanPoints was taken under other settings than the service now
  describes (a switch happened in between): its angles are unknown, so it is dropped (`mismatched_scans`).
- Before the sensor's first PP the service raises LRFNotReadyError and the configuration stands; any other
  error of the service (or an answer that is not a finite positive resolution) is a fault: ERROR.

Bounds: every parameter is bounded (`Config`); a scan longer than MAX_SCAN_POINTS (SCIP's step fields have four
digits, so no URG sends more) is dropped and counted (`oversized_scans`), so a cycle's work stays bounded.

Error codes (extension). Values under the sensor's DMIN are its error codes, not ranges. The seed fixed the bound
at 20 mm, the URG-04LX's DMIN; a UTM-30LX's is 23 mm and other models' up to 100 mm, where 20..DMIN−1 would be
taken as obstacles at 2-10 cm and not counted by the blind rule. The bound is the device's DMIN when the LRF
service is connected in this process and the sensor has answered PP (LRFCapture_URG's `min_range_mm`, an
in-process extension beside the IDL's three operations), else `urg_dmin` (default 20 mm, the seed's).

Blind scans (extension, on by default: issue 9). Values under DMIN are the sensor's error codes, and they do
not all mean the same (SCIP 2.0 specification C-42-03320B, tables 3 and 4):

    URG-04LX  0 object possibly at 22 m (beyond range), 1–2 low intensity, 6 others, 7 error on both
              neighbours, 8 intensity difference of two waves, 9 error on this step in the last two scans,
              10–17 others, 18 strong reflective object, 19 non-measurable step
    UTM-30LX  1 no object in the range, 2 object too near (internal error), 3 measurement error (interference),
              4 object out of range (at the near end), 5 other errors

`NO_ECHO_CODES` = {0, 1} say "nothing within range" (an open field; the real URG-04LX capture in
shared/fixtures has 94 zeros where the corridor opens, 6 sevens and one 10 at edges, 1 % of its steps); every
other code says the sensor could not measure that step (covered, dazzled, too near). A scan is *blind* when,
in the sector the robot drives into, |θ + urg_pos_theta| ≤ `blind_sector` (front ±45°), more than
`blind_fraction` (25 %) of the steps carry such codes (`blind_share`). The seed dropped every error code alike,
so a covered sensor looked like an open field and the robot drove on. A blind scan publishes nothing: no
obstacle list is better than an empty one, since ObstacleMonitor's `obstacle_timeout` then stops the robot
with zero velocity, as for a silent sensor. Each blind scan is counted (`blind_scans`); an episode (blind
scans in a row) is logged once as a warning when it begins and once when the sensor sees again, emits the
events `blind` and `sighted`, shows BLIND in the status, and is kept for the report (`urg_blind`, the first
`MAX_EPISODES`). A scan is blind too when consecutive steps of the sector spanning more than `blind_wedge`
(5°) carry such codes: a covered wedge straight ahead (a 0.5 m box at 1.5 m is 19°) can be under a quarter of
the sector, while real scans show isolated codes (runs of 1–2 steps in the fixtures). An episode ends only
when the share and the wedge are below half their bounds (hysteresis). `blind_fraction` 1 turns the rule off
(the seed's behaviour). URG-04LX's codes 1 and 2
("low intensity") are a dark or far target as often as a dark cover: 1 counts as no echo, 2 as blind.

Contract (spec 3.2): every kept point lies inside a circle; 0 < r ≤ obstacle_max_radius; circles come from
neighbouring points; a wall 1 m away gives ≥ 10× fewer circles than points; deterministic; no point → none.
"""

from __future__ import annotations

import functools
import inspect
import math
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import numpy as np

from rtcpy import ConfigModel, DataFlowComponent, InPort, OutPort, ServiceConsumer, param
from rtcpy_idl import RTC, LRFInfo, LRFNotReadyError

from .hokuyo.scip import DMIN_MAX_MM

__all__ = ["ScanGeometry", "Urg_to_Obstacles", "blind_share", "longest_failed_run", "scan_points", "scan_to_obstacles"]

MIN_VALID_MM = 20  # [mm] the seed's fixed bound between error codes and ranges (the URG-04LX's DMIN)
# [mm] the largest urg_dmin accepted: the bound a PP's DMIN must keep (scip.DMIN_MAX_MM, twice the largest DMIN of a
# known model), one bound for both. 1000 hid a 2 cm pole on the path (BS4 F1: every range under urg_dmin is an
# error code); the system check judges it against the simulated URG's own DMIN (rtcpy_components.safety)
MAX_DMIN_MM = DMIN_MAX_MM
MIN_RADIUS = 0.01  # [m]
MAX_SCAN_POINTS = 10_000  # SCIP's step fields have four digits: no URG sends a longer scan
MAX_STEP = 9999  # the largest step number SCIP can name
NO_ECHO_CODES = (0, 1)  # error codes that mean "nothing within range" (module docstring); the others: blind
MAX_EPISODES = 100  # blind episodes kept for the report (all are counted)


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
    min_valid_mm: int = MIN_VALID_MM,
) -> np.ndarray:
    """Steps 1–3: the kept scan points in the robot frame, (M, 2), in scan order; values under `min_valid_mm`
    (the sensor's DMIN) are error codes."""
    x, y = _scan_xy(
        ranges_mm, max_dist, urg_res, urg_anglefront, urg_anglemin, urg_pos_x, urg_pos_y, urg_pos_theta, min_valid_mm
    )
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
    min_valid_mm: int = MIN_VALID_MM,
) -> tuple[np.ndarray, np.ndarray]:
    """`scan_points` as two arrays x, y (d/1000 computed once for the bound and the kept distances: the same
    values as d[keep]/1000)."""
    d = np.asarray(ranges_mm, dtype=float)
    dist = d / 1000.0
    keep = dist <= max_dist
    keep &= d >= min_valid_mm
    cos, sin = _directions(d.size, urg_res, urg_anglefront, urg_anglemin, urg_pos_theta)
    dist = dist[keep]
    x = dist * cos[keep]
    x += urg_pos_x
    dist *= sin[keep]
    dist += urg_pos_y
    return x, dist


@functools.lru_cache(maxsize=8)
def _directions(n: int, urg_res: float, urg_anglefront: int, urg_anglemin: int, urg_pos_theta: float) -> Any:
    """cos θ_i, sin θ_i of the n steps of a scan, θ_i = (urg_anglemin + i − urg_anglefront)·urg_res [deg] +
    urg_pos_theta: the same every scan, so computed once per geometry (read-only). Keyed on every term of θ_i,
    so a set that keeps the count but moves the window gets its own angles (issue 8, defect 20)."""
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
    min_valid_mm: int = MIN_VALID_MM,
) -> np.ndarray:
    """Obstacle circles (N, 3) of x, y, r [m] in the robot frame (module docstring, steps 1–5); values under
    `min_valid_mm` (the sensor's DMIN) are error codes."""
    x, y = _scan_xy(
        ranges_mm, max_dist, urg_res, urg_anglefront, urg_anglemin, urg_pos_x, urg_pos_y, urg_pos_theta, min_valid_mm
    )
    n = len(x)
    if n == 0:
        return np.zeros((0, 3))
    return _thin_out(x, y, obstacle_max_radius)


def _thin_out(x: np.ndarray, y: np.ndarray, big_r: float) -> np.ndarray:
    """Steps 4–5 on the n ≥ 1 kept points: the circles (N, 3). Runs and pieces are consecutive in scan order
    (path never decreases), so each is found by where it starts: no sorting, no scattered reductions; a few
    ufuncs into arrays made once (this runs every scan: numpy's per-call cost, ~1 µs, is most of it)."""
    n = len(x)
    step = np.hypot(x[1:] - x[:-1], y[1:] - y[:-1])
    breaks = step > big_r
    # arc length along the scan, with a jump of 4R at every break so that runs never share a piece
    path = np.zeros(n)
    np.add.accumulate(np.where(breaks, 4 * big_r, step), out=path[1:])  # np.cumsum, without its wrapper
    # a run starts at 0 and after each break; each point's run starts at the path of its run's first point
    # (np.repeat by run lengths: a copy, where a cumsum of run numbers and a gather cost 10× more)
    run_start = np.empty(n, dtype=bool)
    run_start[0] = True
    run_start[1:] = breaks
    start_path = path[run_start].repeat(_lengths(run_start.nonzero()[0], n))
    piece_in_run = np.floor((path - start_path) / (2 * big_r))
    # a piece starts where a run starts or the piece number within the run changes
    new_piece = run_start
    new_piece[1:] |= piece_in_run[1:] != piece_in_run[:-1]
    first = new_piece.nonzero()[0]  # where each piece starts (np.flatnonzero of a 1-D array, without its wrappers)
    size = _lengths(first, n)  # its points
    mid = path[first]
    mid += path[first + size - 1]  # the path at its last point
    mid /= 2
    out = np.empty((len(first), 3))
    cx, cy, r = out[:, 0], out[:, 1], out[:, 2]
    cx[:] = np.interp(mid, path, x)
    cy[:] = np.interp(mid, path, y)
    reach = np.hypot(x - cx.repeat(size), y - cy.repeat(size))  # each point from its piece's centre
    np.maximum(np.maximum.reduceat(reach, first), min(MIN_RADIUS, big_r), out=r)
    np.minimum(r, big_r, out=r)
    return out


def _lengths(starts: np.ndarray, n: int) -> np.ndarray:
    """The lengths of the consecutive groups of n items that begin at `starts` (ascending, starts[0] = 0)."""
    size = np.empty_like(starts)
    size[:-1] = starts[1:]
    size[-1] = n
    size -= starts
    return size


def blind_share(
    ranges_mm: np.ndarray,
    *,
    sector_deg: float,
    urg_res: float,
    urg_anglefront: int,
    urg_anglemin: int,
    urg_pos_theta: float,
    min_valid_mm: int = MIN_VALID_MM,
) -> tuple[float, int]:
    """(share, steps): of the `steps` of the scan inside the front sector, |wrap(θ_i + urg_pos_theta)| ≤
    sector_deg with θ_i = (urg_anglemin + i − urg_anglefront)·urg_res [deg], the share (0..1) whose value is an
    error code other than no echo: d < min_valid_mm (DMIN) and d ∉ NO_ECHO_CODES. No step in the sector: (1.0,
    0), blind: a scan that sees nothing ahead cannot say the way is open (issue 9's review)."""
    front = front_values(ranges_mm, sector_deg, urg_res, urg_anglefront, urg_anglemin, urg_pos_theta)
    return _share(front, min_valid_mm)


def longest_failed_run(
    ranges_mm: np.ndarray,
    *,
    sector_deg: float,
    urg_res: float,
    urg_anglefront: int,
    urg_anglemin: int,
    urg_pos_theta: float,
    min_valid_mm: int = MIN_VALID_MM,
) -> float:
    """[deg] the widest run of consecutive steps of the front sector (as `blind_share`) whose values are error
    codes other than no echo: run length × urg_res."""
    front = front_values(ranges_mm, sector_deg, urg_res, urg_anglefront, urg_anglemin, urg_pos_theta)
    return _wedge(front, urg_res, min_valid_mm)


def _share(front: np.ndarray, min_valid_mm: int = MIN_VALID_MM) -> tuple[float, int]:
    """`blind_share` of the front sector's values."""
    return _share_of(_failed(front, min_valid_mm))


def _share_of(failed: np.ndarray) -> tuple[float, int]:
    """`blind_share` from which steps of the front sector failed (`_failed`)."""
    if failed.size == 0:
        return 1.0, 0
    return float(np.count_nonzero(failed)) / failed.size, failed.size


def _wedge(front: np.ndarray, urg_res: float, min_valid_mm: int = MIN_VALID_MM) -> float:
    """`longest_failed_run` of the front sector's values."""
    return _wedge_of(_failed(front, min_valid_mm), urg_res)


def _wedge_of(failed: np.ndarray, urg_res: float) -> float:
    """`longest_failed_run` from which steps of the front sector failed (`_failed`)."""
    if not failed.any():
        return 0.0
    edges = np.diff(np.concatenate(([0], failed.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return float((ends - starts).max()) * urg_res


def front_values(
    ranges_mm: np.ndarray, sector_deg: float, urg_res: float, urg_anglefront: int, urg_anglemin: int, theta: float
) -> np.ndarray:
    """The values of the steps with |wrap(θ_i + theta)| ≤ sector_deg (one comparison: cos ≥ cos sector), in scan
    order; a view of `ranges_mm` when those steps are consecutive (the usual front sector), else a copy."""
    d = np.asarray(ranges_mm)
    return d[_front_steps(d.size, sector_deg, urg_res, urg_anglefront, urg_anglemin, theta)]


@functools.lru_cache(maxsize=8)
def _front_steps(
    n: int, sector_deg: float, urg_res: float, urg_anglefront: int, urg_anglemin: int, theta: float
) -> slice | np.ndarray:
    """Which of the n steps lie in the front sector (`front_values`): a slice when they are consecutive, else
    their indices (read-only); the same every scan of a geometry, so found once per geometry (keyed on every
    term of θ_i, as `_directions`)."""
    cos, _ = _directions(n, urg_res, urg_anglefront, urg_anglemin, theta)
    steps = np.flatnonzero(cos >= math.cos(math.radians(sector_deg)) - 1e-12)
    if steps.size == 0:
        return slice(0, 0)
    if steps[-1] - steps[0] + 1 == steps.size:
        return slice(int(steps[0]), int(steps[-1]) + 1)
    steps.flags.writeable = False
    return steps


def _failed(values: np.ndarray, min_valid_mm: int = MIN_VALID_MM) -> np.ndarray:
    """Which values are error codes (under `min_valid_mm`, the sensor's DMIN) other than no echo (a comparison
    per code: np.isin sorts, 10× slower)."""
    failed = values < min_valid_mm
    for code in NO_ECHO_CODES:
        failed &= values != code
    return failed


async def _answer(result: Any) -> Any:
    """An operation's result as the service port gives it (`rtcpy._tasks.call`): awaited when awaitable; a
    number (the LRF's plain methods) is returned at once, without the ABC check of inspect.isawaitable."""
    if type(result) in (int, float) or not inspect.isawaitable(result):
        return result
    return await result


class ScanGeometry(NamedTuple):
    """Where a scan's values point: data[i] is (anglemin + i − anglefront)·res_deg degrees from the front."""

    res_deg: float  # [deg/step]
    anglefront: int  # [step]
    anglemin: int  # [step] of data[0]


class Urg_to_Obstacles(DataFlowComponent):
    """URG ranges in, obstacle circles out (module docstring)."""

    events: ClassVar[dict[str, str] | None] = {
        "blind": "the URG cannot see ahead: scans are not published until it sees again (module docstring)",
        "sighted": "the URG sees ahead again after a blind episode",
    }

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
        blind_sector: float = param(
            45.0,
            gt=0,
            le=180,
            unit="deg",
            description="extension: half-width of the front sector (robot frame) judged for a blind sensor",
        )
        blind_fraction: float = param(
            0.25,
            ge=0.01,
            le=1.0,
            unit="1",
            description="extension: a scan is blind when more than this share of the front sector carries error "
            "codes other than no echo (covered, dazzled); it is not published; 1 turns the rule off",
        )
        blind_wedge: float = param(
            5.0,
            gt=0,
            le=360,
            unit="deg",
            description="extension: a scan is blind too when consecutive steps of the front sector spanning more "
            "than this carry such codes (a covered wedge straight ahead; real scans show runs of 1-2 steps)",
        )
        urg_dmin: int = param(
            MIN_VALID_MM,
            ge=1,
            le=MAX_DMIN_MM,
            unit="mm",
            description="extension: values below this are the sensor's error codes (its DMIN: 20 URG-04LX, 23 "
            "UTM-30LX); the device's own DMIN replaces it when the LRF service tells it",
        )

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.start_afresh()

    def start_afresh(self) -> None:
        """Every per-activation attribute with its initial value, in one place: called at construction (so
        status_text and extra_status answer before activation) and at each activation."""
        self.sensor_geometry: ScanGeometry | None = None  # the last geometry the LRF service gave
        self.device_dmin: int | None = None  # [mm] the DMIN the LRF service last gave (the device's, from PP)
        self.obstacle_count = 0  # circles in the last list written
        self.obstacles_reused = 0  # scans equal to the one before: its list written again (`_obstacles_reused`)
        self._last_obstacles: tuple[tuple[Any, ...], np.ndarray] | None = None
        self.oversized_scans = 0
        self.mismatched_scans = 0
        self.blind = False  # the last scan was blind
        self.blind_scans = 0
        self.blind_share = 0.0  # of the last scan's front sector
        self.blind_wedge_deg = 0.0  # [deg] the widest run of failed steps of the last scan's front sector
        self.blind_run = 0  # blind scans in the current episode
        self.blind_episodes: list[list[float | None]] = []  # [start, end] [s since activation], the first MAX_EPISODES
        self.blind_episodes_total = 0
        self.activated_at = self.now()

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
        geometry: ScanGeometry | None = None
        if self.LRF.provider is not None:
            try:
                geometry = await self._sensor_geometry(length)
            except LRFNotReadyError:  # no PP yet: the configuration stands (contextlib.suppress costs 4 µs more)
                geometry = self.configured_geometry()
        else:
            geometry = self.configured_geometry()
        if geometry is None:
            self.mismatched_scans += 1
            return
        dmin = self.min_valid_mm()
        if self._judge_blind(scan.data, geometry, dmin):
            return
        circles = self._obstacles_reused(scan.data, geometry, dmin)
        self.obstacle.write(RTC.TimedObstacles.from_xyr(circles, scan.tm))
        self.obstacle_count = len(circles)

    def min_valid_mm(self) -> int:
        """[mm] the bound under which values are error codes (module docstring: "Error codes"): the device's
        DMIN when the LRF service in this process tells it, else urg_dmin."""
        impl = getattr(self.LRF.provider, "implementation", None)
        get = getattr(impl, "min_range_mm", None)
        dmin = None
        if get is not None:
            try:
                dmin = int(get())
            except LRFNotReadyError:
                dmin = None  # no PP yet: urg_dmin stands
        if dmin != self.device_dmin:
            if dmin is not None:
                self.log.info("error codes below %d mm: the device's DMIN (urg_dmin %d)", dmin, self.config.urg_dmin)
            self.device_dmin = dmin
        return max(1, dmin) if dmin is not None else self.config.urg_dmin

    def _judge_blind(self, ranges_mm: np.ndarray, geometry: ScanGeometry, dmin: int = MIN_VALID_MM) -> bool:
        """Whether this scan is blind (module docstring); counts, logs and emits at an episode's edges."""
        c = self.config
        front = front_values(ranges_mm, c.blind_sector, *geometry, c.urg_pos_theta)  # once a scan, for both rules
        failed = _failed(front, dmin)
        share, steps = _share_of(failed)
        wedge = _wedge_of(failed, geometry.res_deg)
        self.blind_share, self.blind_wedge_deg = share, wedge
        # an episode begins above the bounds and ends only below half of them (hysteresis: a share or wedge
        # hovering at a bound would publish every other scan, so obstacle_timeout never stopped the robot)
        scale = 0.5 if self.blind else 1.0
        off = c.blind_fraction >= 1.0  # the rule turned off: the seed's behaviour
        blind = not off and (share > scale * c.blind_fraction or wedge > scale * c.blind_wedge)
        t = round(self.now() - self.activated_at, 3)
        if blind:
            self.blind_scans += 1
            self.blind_run += 1
            if not self.blind:
                self._blind_begins(t, share, steps, front, dmin)
        elif self.blind:
            self.log.info("URG sees ahead again after %d blind scans: publishing obstacles", self.blind_run)
            if self.blind_episodes and self.blind_episodes[-1][1] is None:
                self.blind_episodes[-1][1] = t
            self.emit("sighted", t=t, blind_scans=self.blind_run)
            self.blind_run = 0
        self.blind = blind
        return blind

    def _blind_begins(self, t: float, share: float, steps: int, front: np.ndarray, dmin: int) -> None:
        """An episode begins: counted, kept for the report, one warning with the codes seen ahead, one event."""
        self.blind_episodes_total += 1
        if len(self.blind_episodes) < MAX_EPISODES:
            self.blind_episodes.append([t, None])
        codes, counts = np.unique(front[_failed(front, dmin)], return_counts=True)
        seen = ", ".join(f"{int(code)}: {int(n)}" for code, n in zip(codes[:6], counts[:6], strict=False))
        self.log.warning(
            "URG blind: %.0f %% of the %d steps within ±%g° ahead answer error codes, the widest run %.1f° "
            "(code: steps %s); publishing no obstacles until it sees again (ObstacleMonitor stops on "
            "obstacle_timeout)",
            100 * share,
            steps,
            self.config.blind_sector,
            self.blind_wedge_deg,
            seen,
        )
        self.emit("blind", t=t, share=round(share, 3), steps=steps, wedge_deg=round(self.blind_wedge_deg, 2))

    def configured_geometry(self) -> ScanGeometry:
        c = self.config
        return ScanGeometry(c.urg_res, c.urg_anglefront, c.urg_anglemin)

    def obstacles_for(self, ranges_mm: np.ndarray, geometry: ScanGeometry, dmin: int | None = None) -> np.ndarray:
        """`scan_to_obstacles` with this component's configuration, the scan's geometry and the error-code bound
        (`min_valid_mm` unless given)."""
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
            min_valid_mm=self.min_valid_mm() if dmin is None else dmin,
        )

    def _obstacles_reused(self, ranges_mm: Any, geometry: ScanGeometry, dmin: int) -> np.ndarray:
        """`obstacles_for`, reused when the scan's values are those of the last scan bit for bit and nothing it
        depends on changed (the geometry, the bound, the configuration): a robot standing before a still world
        sends the same scan again (186 of the default run's 1604 scans). The comparison (the values' bytes, ~1 µs)
        costs a fraction of the computation (~60 µs). The list is only read (`TimedObstacles.from_xyr` copies)."""
        c = self.config
        data = np.asarray(ranges_mm)
        key = (
            data.dtype.str,
            data.shape,
            data.tobytes(),
            geometry,
            dmin,
            c.obstacle_max_radius,
            c.max_dist,
            c.urg_pos_x,
            c.urg_pos_y,
            c.urg_pos_theta,
        )
        last = self._last_obstacles
        if last is not None and last[0] == key:
            self.obstacles_reused += 1
            return last[1]
        circles = self.obstacles_for(data, geometry, dmin)
        self._last_obstacles = (key, circles)
        return circles

    async def _sensor_geometry(self, length: int) -> ScanGeometry | None:
        """Extension: the step geometry from the LRF service, asked for every scan (module docstring); None
        when the scan's length is not what the service publishes now."""
        impl = getattr(self.LRF.provider, "implementation", None)
        if impl is not None:  # in this process: called as the port calls it, without its layers (~30 µs)
            if await _answer(impl.getTotalScanPoints()) != length:
                return None
            offset, res = await _answer(impl.getOffsetFOV()), await _answer(impl.getResolution())
        else:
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
        if self.blind:
            return f"BLIND {100 * self.blind_share:.0f}% ahead: no obstacles published"
        return f"{self.obstacle_count} obstacles"

    def extra_status(self) -> dict[str, Any]:
        return {
            "obstacles": self.obstacle_count,
            "geometry": "from LRF" if self.sensor_geometry else "configured",
            "error_codes_below_mm": self.device_dmin if self.device_dmin is not None else self.config.urg_dmin,
            "oversized_scans": self.oversized_scans,
            "mismatched_scans": self.mismatched_scans,
            "obstacles_reused": self.obstacles_reused,
            "blind": self.blind,
            "blind_share": round(self.blind_share, 3),
            "blind_wedge_deg": round(self.blind_wedge_deg, 2),
            "blind_scans": self.blind_scans,
            "blind_episodes": self.blind_episodes_total,
        }

    def report(self, directory: Path) -> dict[str, Any]:
        """For `rtcpy run --report`: `urg_blind` = {scans: blind scans, episodes: [[start, end] [s since
        activation; end null while blind], the first MAX_EPISODES], episodes_total}."""
        return {
            "urg_blind": {
                "scans": self.blind_scans,
                "episodes": [list(e) for e in self.blind_episodes],
                "episodes_total": self.blind_episodes_total,
            }
        }
