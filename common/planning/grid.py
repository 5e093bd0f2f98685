"""A rolling occupancy grid in the odometry frame with memory that decays.

Each cell holds a log-odds value: 0 is unknown, positive occupied, negative free. A scan
adds evidence along every beam from the sensor: free up to the range, occupied at the
range (an obstacle point); a beam reading +inf marks free up to ``free_range_m`` (or the
scan's ``range_max_m`` if shorter); a NaN beam (unknown) adds nothing. Before each update
every cell decays toward unknown, free ones with time constant ``decay_s``, occupied ones
with ``occupied_decay_s`` (longer: an obstacle beside the robot, out of the camera's view,
must outlast the pass), so what left the view is remembered and then forgotten -- never
turned into free. The grid keeps
the robot near its centre by shifting whole cells (what falls off the edge is forgotten).

Odometry drifts: a point remembered out of the view sits where it was seen *in the
odometry frame*, and the robot's own pose in that frame has drifted since. The grid keeps,
per cell, the distance the robot had driven when the cell was last hit
(:attr:`OccupancyGrid.odometer_m`, summed from the poses of the updates), and
:meth:`OccupancyGrid.drift_m` gives each cell's expected error: ``drift_m_per_m`` times
the distance driven since. The planner grows what it keeps clear of by it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stereonav.common.planning.errors import PlanningError
from stereonav.common.planning.geometry import Pose2D, ScanLike, scan_angles, shift_cells

__all__ = ["FREE", "OCCUPIED", "UNKNOWN", "GridParams", "OccupancyGrid"]

FREE, UNKNOWN, OCCUPIED = -1, 0, 1


@dataclass(frozen=True)
class GridParams:
    """Size, resolution and evidence of the grid (metres, seconds, log-odds)."""

    size_m: float = 8.0
    cell_m: float = 0.05
    decay_s: float = 6.0
    occupied_decay_s: float = 20.0
    hit: float = 1.2
    miss: float = 0.4
    limit: float = 4.0
    occupied_above: float = 0.6
    free_below: float = -0.3
    free_range_m: float = 2.0
    confirm_beyond_m: float = math.inf
    #: the odometry's expected error per metre driven (a fraction: 0.02 is 2 cm per
    #: metre, a wheel odometry's usual 1-2 %); 0: remembered points are taken as exact
    drift_m_per_m: float = 0.02
    #: opt-in: free evidence only from this range on: nearer, a stereo rig measures
    #: nothing (its nearest depth, focal x baseline / max disparity: 0.52 m for the
    #: simulator's rig), so a ray reading past a near obstacle says nothing about it
    #: (0.55 passed random 727 under drift, not yet measured beyond). 0: from the sensor
    min_free_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("size_m", "cell_m", "decay_s", "occupied_decay_s", "hit", "miss",
                     "limit", "occupied_above", "free_range_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise PlanningError(f"grid {name} must be > 0, got {value}")
        if not self.confirm_beyond_m > 0:       # inf: every hit counts in full
            raise PlanningError(f"grid confirm_beyond_m must be > 0, got {self.confirm_beyond_m}")
        if not (math.isfinite(self.min_free_m) and self.min_free_m >= 0):
            raise PlanningError(f"grid min_free_m must be >= 0, got {self.min_free_m}")
        if not (math.isfinite(self.drift_m_per_m) and 0 <= self.drift_m_per_m <= 0.5):
            raise PlanningError(f"grid drift_m_per_m must be in 0..0.5, got {self.drift_m_per_m}")
        if not -self.limit < self.free_below < 0:
            raise PlanningError(f"grid free_below must be in (-limit, 0), got {self.free_below}")
        if self.size_m / self.cell_m > 1000:
            raise PlanningError("grid: at most 1000 x 1000 cells")

    @property
    def cells(self) -> int:
        return round(self.size_m / self.cell_m)


class OccupancyGrid:
    """The grid: ``update`` with each scan and the pose it was taken at; ``state`` gives
    FREE / UNKNOWN / OCCUPIED per cell; ``origin`` is the odometry position of cell (0, 0)'s
    corner (rows along y, columns along x)."""

    def __init__(self, params: GridParams = GridParams()) -> None:
        self.params = params
        n = params.cells
        self.logodds = np.zeros((n, n), np.float32)
        self.origin = (-params.size_m / 2.0, -params.size_m / 2.0)
        self.stamp_s: float | None = None
        self.updates = 0
        #: the distance driven (m, the sum of the update poses' steps)
        self.odometer_m = 0.0
        #: per cell: :attr:`odometer_m` when it was last hit
        self.hit_odometer_m = np.zeros((n, n), np.float64)
        self._last_xy: tuple[float, float] | None = None

    # ------------------------------------------------------------------ frames
    def cell_of(self, x: np.ndarray | float, y: np.ndarray | float
                ) -> tuple[np.ndarray, np.ndarray]:
        c = self.params.cell_m
        col = np.floor((np.asarray(x) - self.origin[0]) / c).astype(np.int64)
        row = np.floor((np.asarray(y) - self.origin[1]) / c).astype(np.int64)
        return row, col

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Odometry x and y of every cell centre (two n x n arrays)."""
        n, c = self.params.cells, self.params.cell_m
        xs = self.origin[0] + (np.arange(n) + 0.5) * c
        ys = self.origin[1] + (np.arange(n) + 0.5) * c
        return np.meshgrid(xs, ys)

    def recentre(self, pose: Pose2D) -> None:
        """Shift by whole cells so the robot is within a quarter of the size of the centre."""
        p = self.params
        cx = self.origin[0] + p.size_m / 2.0
        cy = self.origin[1] + p.size_m / 2.0
        if abs(pose.x - cx) < p.size_m / 4.0 and abs(pose.y - cy) < p.size_m / 4.0:
            return
        dc = round((pose.x - cx) / p.cell_m)
        dr = round((pose.y - cy) / p.cell_m)
        self.logodds = shift_cells(self.logodds, dr, dc, 0.0)
        self.hit_odometer_m = shift_cells(self.hit_odometer_m, dr, dc, self.odometer_m)
        self.origin = (self.origin[0] + dc * p.cell_m, self.origin[1] + dr * p.cell_m)

    # ------------------------------------------------------------------ evidence
    def decay(self, stamp_s: float) -> None:
        if self.stamp_s is not None and stamp_s > self.stamp_s:
            dt = stamp_s - self.stamp_s
            occupied = self.logodds > 0
            self.logodds *= np.where(
                occupied, np.float32(math.exp(-dt / self.params.occupied_decay_s)),
                np.float32(math.exp(-dt / self.params.decay_s)))
        if self.stamp_s is None or stamp_s > self.stamp_s:
            self.stamp_s = stamp_s

    def update(self, scan: ScanLike, pose: Pose2D, stamp_s: float, *,
               mount_x_m: float = 0.0, mount_y_m: float = 0.0) -> None:
        """Add one scan taken at ``pose`` (the robot's, in the odometry frame)."""
        p = self.params
        if self._last_xy is not None:
            self.odometer_m += math.hypot(pose.x - self._last_xy[0], pose.y - self._last_xy[1])
        self._last_xy = (pose.x, pose.y)
        self.recentre(pose)
        self.decay(stamp_s)
        n = p.cells
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        ox = pose.x + c * mount_x_m - s * mount_y_m
        oy = pose.y + s * mount_x_m + c * mount_y_m
        r = np.asarray(scan.ranges_m, dtype=np.float64)
        a = scan_angles(scan) + pose.yaw
        known = ~np.isnan(r)
        hit = known & np.isfinite(r) & (r >= scan.range_min_m) & (r <= scan.range_max_m)
        reach = np.where(hit, r, min(p.free_range_m, scan.range_max_m))
        reach = np.where(known & ~np.isnan(reach), reach, 0.0)
        # free: samples along each beam short of the hit, half a cell apart
        step = p.cell_m * 0.5
        steps = np.arange(0.0, float(reach.max(initial=0.0)), step)
        if steps.size:
            dist = steps[None, :]
            keep = (dist < (reach[:, None] - p.cell_m)) & (dist >= p.min_free_m)
            fx = (ox + dist * np.cos(a)[:, None])[keep]
            fy = (oy + dist * np.sin(a)[:, None])[keep]
            fr, fc = self.cell_of(fx, fy)
            inside = (fr >= 0) & (fr < n) & (fc >= 0) & (fc < n)
            free = np.zeros(n * n, bool)
            free[fr[inside] * n + fc[inside]] = True
        else:
            free = np.zeros(n * n, bool)
        occ = np.zeros(n * n, bool)
        far = np.zeros(n * n, bool)
        if hit.any():
            hr, hc = self.cell_of(ox + r[hit] * np.cos(a[hit]), oy + r[hit] * np.sin(a[hit]))
            inside = (hr >= 0) & (hr < n) & (hc >= 0) & (hc < n)
            near = inside & (r[hit] <= p.confirm_beyond_m)
            occ[hr[near] * n + hc[near]] = True
            far[hr[inside & ~near] * n + hc[inside & ~near]] = True
            far &= ~occ
        flat = self.logodds.reshape(-1)
        flat[free & ~occ & ~far] -= np.float32(p.miss)
        flat[occ] += np.float32(p.hit)
        # beyond ``confirm_beyond_m`` a hit is half the evidence: a second frame makes
        # it occupied (a stereo mismatch through a door 2.8 m off closed it for 20 s)
        flat[far] += np.float32(0.5 * p.hit)
        self.hit_odometer_m.reshape(-1)[occ | far] = self.odometer_m
        np.clip(self.logodds, -p.limit, p.limit, out=self.logodds)
        self.updates += 1

    def mark(self, x: np.ndarray, y: np.ndarray, value: float) -> None:
        """Set the cells holding the odometry points (x, y) to ``value`` (log-odds): how a
        map known in advance (the simulator's truth) is written in."""
        row, col = self.cell_of(x, y)
        n = self.params.cells
        inside = (row >= 0) & (row < n) & (col >= 0) & (col < n)
        self.logodds[row[inside], col[inside]] = value

    # ------------------------------------------------------------------ reading
    def state(self) -> np.ndarray:
        """int8 per cell: FREE (-1), UNKNOWN (0), OCCUPIED (1)."""
        p = self.params
        out = np.zeros(self.logodds.shape, np.int8)
        out[self.logodds > p.occupied_above] = OCCUPIED
        out[self.logodds < p.free_below] = FREE
        return out

    def drift_m(self) -> np.ndarray:
        """Per cell, the odometry's expected error (m) in where it was last hit:
        ``drift_m_per_m`` times the distance driven since (0 for a cell hit this update;
        meaningful for occupied cells)."""
        return self.params.drift_m_per_m * (self.odometer_m - self.hit_odometer_m)

    def occupied_points(self) -> np.ndarray:
        """Odometry-frame centres of the occupied cells (N x 2)."""
        rows, cols = np.nonzero(self.logodds > self.params.occupied_above)
        c = self.params.cell_m
        return np.stack([self.origin[0] + (cols + 0.5) * c, self.origin[1] + (rows + 0.5) * c],
                        axis=1)
