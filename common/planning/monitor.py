"""A safety monitor for any planner, after Nav2's collision_monitor.

It sits between the planner and the base and judges each velocity command on the obstacles
it knows. Without odometry that is the latest fresh scan's points. With odometry (the
normal case: drive integrates its own commands) every scan goes into the monitor's own
small rolling evidence grid in the odometry frame (``grid_m`` square, ``cell_m`` cells,
log-odds as the planner's grid: a hit +1.2, seen free -0.4, within +-1.6), judged per cell
centre against the ray through it:

- a cell nearer than its ray's hit by a centimetre (a ``+inf`` ray: than ``free_range_m``)
  and at least ``min_free_m`` from the camera is **seen free** (nearer than the stereo's
  nearest measurable range, ``focal x baseline / max disparity``, an obstacle reads as
  nothing: seeing "free" there says nothing);
- a cell up to ``shadow_m`` **behind** a hit the memory holds for an obstacle is
  **hidden**: the flank or corner behind the face the camera saw.

The judged obstacles are every occupied cell, at the exact point of its latest hit, and
every hidden cell not seen free since (an obstacle until seen free: the footprint planner's
rule). Occupied evidence fades with the time constant ``memory_s`` (an obstacle that left
the view still counts while the robot stands beside it). One ray in a cell seen free
before (a stereo mismatch) does not count until a second frame confirms it; a ray in
space never seen counts at once.
A cell seen free from ``through_m`` nearer than the range it was last hit from loses its
occupied evidence at once: stereo's depth error grows with the square of the range, so
the nearer look that saw through it is the better one.
A remembered point is where it was seen in the odometry frame, and the robot's pose in
that frame has drifted since: each judged point counts ``drift_m_per_m`` times the
distance driven since it was last hit (or found hidden) nearer than it is.

The robot's disc is swept along the commanded arc:

- **stop** zone: a point within ``radius_m + stop_m`` of the disc swept for
  ``stop_horizon_s`` (at least ``min_sweep_m``), among the points the motion approaches
  -> linear speed 0 (turning in place is let through: a disc turning on the spot sweeps
  nothing). The stop **holds**: it is released only when the same sweep keeps
  ``release_m`` more than the stop zone (no creeping on the scan's centimetre of jitter
  at the zone's edge); drive then ramps up from zero;
- **slowdown**: the stop zone reached within ``horizon_s`` of travel (Nav2's approach:
  contact ahead), or the disc's clearance along that arc falling below ``slow_m`` *and*
  below the clearance it has now by more than ``approach_m`` (the nearest point ahead or
  beside the disc) -> linear speed times ``slow_ratio``. A wall alongside, parallel to
  the motion, keeps the clearance the robot has and does not slow it; driving toward an
  obstacle, or curving toward the wall, does;
- no scan younger than ``max_age_s`` -> stop (linear and angular 0), as Nav2 does when a
  source times out.

Every intervention is counted (:attr:`SafetyMonitor.counts`, output periods).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stereonav.common.planning.errors import PlanningError
from stereonav.common.planning.geometry import (
    Pose2D,
    ScanLike,
    scan_angles,
    scan_points,
    shift_cells,
    to_frame,
)

__all__ = ["RIG_BASELINE_M", "MonitorParams", "SafetyMonitor", "Verdict", "approach_clearance",
           "nearest_free_m", "sweep_gap"]

#: the simulator's rig, whose numbers are the defaults: focal_px 277, this baseline, the
#: disparity service's max disparity 64
RIG_BASELINE_M = 0.12


def nearest_free_m(focal_px: float, baseline_m: float, max_disparity_px: float) -> float:
    """The nearest range a stereo rig can see free space at (``min_free_m``): its nearest
    measurable depth, focal x baseline / max disparity, plus 6 %, to the centimetre (0.55
    m for the simulator's rig)."""
    return round(1.06 * focal_px * baseline_m / max_disparity_px, 2)


@dataclass(frozen=True)
class MonitorParams:
    """Zones in metres around the disc of ``radius_m``, horizons in seconds of travel at
    the commanded speed, memory in seconds (the occupied evidence's time constant)."""

    radius_m: float = 0.25
    stop_m: float = 0.03
    slow_m: float = 0.12
    slow_ratio: float = 0.4
    horizon_s: float = 1.0
    stop_horizon_s: float = 0.2
    min_sweep_m: float = 0.1
    max_age_s: float = 0.5
    memory_s: float = 20.0
    shadow_m: float = 0.25
    release_m: float = 0.01
    approach_m: float = 0.03
    min_free_m: float = 0.55
    focal_px: float = 277.0
    max_disparity_px: float = 64.0
    window_px: float = 9.0
    free_range_m: float = 2.0
    grid_m: float = 8.0
    cell_m: float = 0.05
    recentre_m: float = 0.5
    through_m: float = 0.02
    #: the odometry's expected error per metre driven (0.01: 1 cm per metre, half the
    #: planner's GridParams.drift_m_per_m: a stop here holds the robot, and the planner's
    #: arc check already keeps its margin grown by 2 %): a point remembered since the
    #: robot drove s metres counts ``drift_m_per_m * s`` nearer
    drift_m_per_m: float = 0.01

    def __post_init__(self) -> None:
        for name in ("radius_m", "horizon_s", "stop_horizon_s", "max_age_s", "grid_m",
                     "cell_m", "free_range_m", "max_disparity_px"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise PlanningError(f"monitor {name} must be > 0, got {value}")
        for name in ("stop_m", "slow_m", "min_sweep_m", "memory_s", "shadow_m", "release_m",
                     "approach_m", "min_free_m", "recentre_m", "focal_px", "window_px",
                     "through_m", "drift_m_per_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise PlanningError(f"monitor {name} must be >= 0, got {value}")
        if not self.slow_m >= self.stop_m:
            raise PlanningError("monitor slow_m must be >= stop_m")
        if not 0 <= self.slow_ratio <= 1:
            raise PlanningError(f"monitor slow_ratio must be in 0..1, got {self.slow_ratio}")
        if not self.grid_m >= 4 * (self.radius_m + self.slow_m) + 1.0:
            raise PlanningError("monitor grid_m must cover the zones around the robot")
        if not self.recentre_m <= self.grid_m / 4.0:
            raise PlanningError("monitor recentre_m must be at most a quarter of grid_m")
        if not self.grid_m / self.cell_m <= 400:
            raise PlanningError("monitor grid: at most 400 x 400 cells")


#: the memory's evidence (log-odds per cell, the planner grid's hit and miss): a cell never
#: seen is occupied at its first hit; occupied evidence (at most 1.6) fades below the
#: threshold after memory_s (1.6 e^-1 = 0.59), three free looks clear it. Free evidence
#: goes deeper (to -3.2, eight looks): a cell seen free that often needs four hits to be
#: remembered as an obstacle (-3.2 + 4 x 1.2), so three frames of stray rays where the
#: stereo saw free floor are not kept once out of the latest scans (doorway 524: the robot
#: held 10 s, 0.42 m from anything, by such a cell within 0.55 m of the camera, where
#: nothing can be seen free); while in the latest scan a hit counts from its second frame
#: in a row (:data:`_CONFIRM_S`), as before
_HIT, _MISS, _LIMIT, _FREE_LIMIT, _OCCUPIED = 1.2, 0.4, 1.6, 3.2, 0.6
#: a hidden cell whose free evidence is below -this (seen free twice over) is no obstacle
#: (doorway 507: a cell seen free from 1-1.5 m, then hidden behind the door's jamb from
#: the mouth, held the robot 9 s 0.21 m from the jamb)
_SEEN_FREE = 0.6
#: a hit in the latest scan counts when the cell was hit by a scan this much older too
_CONFIRM_S = 0.5


@dataclass(frozen=True)
class Verdict:
    """The command let through and what the monitor did: ``pass``, ``slow``, ``stop`` or
    ``no_scan``."""

    linear_mps: float
    angular_radps: float
    action: str
    reason: str = ""


class SafetyMonitor:
    def __init__(self, params: MonitorParams = MonitorParams()) -> None:
        self.params = params
        self._scan_stamp_s: float | None = None
        self._latest = np.zeros((0, 2))          # robot frame of the latest scan's pose
        n = round(params.grid_m / params.cell_m)
        self._n = n
        self._origin = (-params.grid_m / 2.0, -params.grid_m / 2.0)   # odometry, cell (0, 0)
        self._stamp_s: float | None = None
        self._logodds = np.zeros((n, n), np.float32)
        self._hit_xy = np.full((n, n, 2), np.nan)     # per cell: the odometry xy of its last hit
        self._hit_s = np.full((n, n), -np.inf)        # ... when it was hit last
        self._prev_hit_s = np.full((n, n), -np.inf)   # ... the time before
        self._hit_r = np.full((n, n), np.inf)         # ... from how far (the camera's range)
        self._seen_s = np.full((n, n), -np.inf)       # per cell: when a scan last saw it free
        self._hidden_s = np.full((n, n), -np.inf)     # ... last found it behind a face
        self._hit_odo = np.zeros((n, n))              # ... the odometer at its last hit
        self._hidden_odo = np.zeros((n, n))           # ... when last found hidden
        self._odometer_m = 0.0                        # distance driven (scan poses' steps)
        self._last_xy: tuple[float, float] | None = None
        self._obstacles = np.zeros((0, 2))            # odometry frame: what is judged
        self._grow = np.zeros(0)                      # ... and its drift (m) per point
        self._held = False                            # a stop holds until the way is clear
        self.counts = {"stop": 0, "slow": 0, "no_scan": 0}

    # ------------------------------------------------------------------ evidence
    def add_scan(self, scan: ScanLike, stamp_s: float, pose: Pose2D | None = None, *,
                 mount_x_m: float = 0.0, mount_y_m: float = 0.0) -> None:
        """A scan taken at ``stamp_s`` (and, with odometry, at ``pose``)."""
        self._scan_stamp_s = stamp_s
        self._latest = scan_points(scan, mount_x_m, mount_y_m)
        if pose is None or self.params.memory_s == 0:
            return
        if self._last_xy is not None:
            self._odometer_m += math.hypot(pose.x - self._last_xy[0],
                                           pose.y - self._last_xy[1])
        self._last_xy = (pose.x, pose.y)
        self._recentre(pose)
        self._decay(stamp_s)
        self._evidence(scan, pose, stamp_s, mount_x_m, mount_y_m)
        self._obstacles, self._grow = self._judged(stamp_s)

    def _recentre(self, pose: Pose2D) -> None:
        """Shift by whole cells so the robot stays within ``recentre_m`` of the centre
        (what falls off the edge is forgotten): the grid reaches ``grid_m / 2 -
        recentre_m`` from the robot every way, as far as the scan sees (3.5 m by default,
        against the scan's 3 m), so an obstacle is held from the first frame that sees it.
        (It reached only 1 m ahead before a recentring: a cylinder seen 2 m ahead in world
        522 kept its near half and lost the flank the robot later turned into, out of
        the view by then.)"""
        p = self.params
        cx, cy = self._origin[0] + p.grid_m / 2.0, self._origin[1] + p.grid_m / 2.0
        if abs(pose.x - cx) <= p.recentre_m and abs(pose.y - cy) <= p.recentre_m:
            return
        dc, dr = round((pose.x - cx) / p.cell_m), round((pose.y - cy) / p.cell_m)

        def shifted(values: np.ndarray, empty: float) -> np.ndarray:
            return shift_cells(values, dr, dc, empty)

        self._logodds = shifted(self._logodds, 0.0)
        self._hit_xy = shifted(self._hit_xy, np.nan)
        self._hit_s = shifted(self._hit_s, -np.inf)
        self._prev_hit_s = shifted(self._prev_hit_s, -np.inf)
        self._hit_r = shifted(self._hit_r, np.inf)
        self._seen_s = shifted(self._seen_s, -np.inf)
        self._hidden_s = shifted(self._hidden_s, -np.inf)
        self._hit_odo = shifted(self._hit_odo, self._odometer_m)
        self._hidden_odo = shifted(self._hidden_odo, self._odometer_m)
        self._origin = (self._origin[0] + dc * p.cell_m, self._origin[1] + dr * p.cell_m)

    def _decay(self, stamp_s: float) -> None:
        if self._stamp_s is not None and stamp_s > self._stamp_s:
            self._logodds *= np.float32(math.exp(-(stamp_s - self._stamp_s)
                                                 / self.params.memory_s))
        if self._stamp_s is None or stamp_s > self._stamp_s:
            self._stamp_s = stamp_s

    def _evidence(self, scan: ScanLike, pose: Pose2D, stamp_s: float, mount_x_m: float,
                  mount_y_m: float) -> None:
        """One scan's evidence, judged per cell centre: a cell in the view nearer than the
        hit of the ray through it (a ``+inf`` ray: than ``free_range_m``) by a centimetre
        or more, and at least ``min_free_m`` from the camera, was seen free; a cell up to
        ``shadow_m`` behind a hit is hidden behind a face; the cells of the hits are
        occupied evidence, at their exact points. Only the window of cells the scan can
        reach is computed."""
        p, n = self.params, self._n
        r = np.asarray(scan.ranges_m, dtype=np.float64)
        if r.size < 2:
            return
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        ox = pose.x + c * mount_x_m - s * mount_y_m
        oy = pose.y + s * mount_x_m + c * mount_y_m
        valid = np.isfinite(r) & (r >= scan.range_min_m) & (r <= scan.range_max_m)
        reach_m = max(float(r[valid].max()) if valid.any() else 0.0,
                      min(p.free_range_m, scan.range_max_m)) + p.shadow_m + p.cell_m
        a = scan_angles(scan) + pose.yaw
        # the bounding box of the view's wedge out to reach_m (its two edges, and every
        # axis direction between them)
        lo, hi = float(a[0]), float(a[-1])
        axes = [k * math.pi / 2 for k in range(math.ceil(lo / (math.pi / 2)),
                                               math.floor(hi / (math.pi / 2)) + 1)]
        ends = [lo, hi, *axes]
        xs = [ox, *(ox + reach_m * math.cos(e) for e in ends)]
        ys = [oy, *(oy + reach_m * math.sin(e) for e in ends)]
        c0 = max(0, math.floor((min(xs) - p.cell_m - self._origin[0]) / p.cell_m))
        c1 = min(n, math.ceil((max(xs) + p.cell_m - self._origin[0]) / p.cell_m))
        r0 = max(0, math.floor((min(ys) - p.cell_m - self._origin[1]) / p.cell_m))
        r1 = min(n, math.ceil((max(ys) + p.cell_m - self._origin[1]) / p.cell_m))
        hx = ox + np.where(valid, r, 0.0) * np.cos(a)
        hy = oy + np.where(valid, r, 0.0) * np.sin(a)
        col = np.floor((hx - self._origin[0]) / p.cell_m).astype(np.int64)
        row = np.floor((hy - self._origin[1]) / p.cell_m).astype(np.int64)
        valid &= (row >= r0) & (row < r1) & (col >= c0) & (col < c1)
        if r0 >= r1 or c0 >= c1:
            return
        logodds = self._logodds[r0:r1, c0:c1]           # views: written in place
        seen_s, hidden_s = self._seen_s[r0:r1, c0:c1], self._hidden_s[r0:r1, c0:c1]
        dx = (self._origin[0] + (np.arange(c0, c1) + 0.5) * p.cell_m)[None, :] - ox
        dy = (self._origin[1] + (np.arange(r0, r1) + 0.5) * p.cell_m)[:, None] - oy
        dist = np.hypot(dx, dy)
        bearing = np.arctan2(-s * dx + c * dy, c * dx + s * dy)
        index = np.rint((bearing - scan.angle_min_rad) / scan.angle_increment_rad)
        inside = (index >= 0) & (index < r.size)
        ray_index = np.clip(index, 0, r.size - 1).astype(np.int64)
        ray = r[ray_index]
        hit = inside & np.isfinite(ray) & (ray >= scan.range_min_m) \
            & (ray <= scan.range_max_m)
        reach = np.where(hit, ray, np.where(inside & np.isposinf(ray),
                                            min(p.free_range_m, scan.range_max_m), 0.0))
        near = _nearest_free(scan, p)
        free = (dist < reach - 0.01) & (dist >= np.maximum(near[ray_index], scan.range_min_m))
        occupied = np.zeros(logodds.shape, bool)
        occupied[row[valid] - r0, col[valid] - c0] = True
        self._hit_xy[row[valid], col[valid], 0] = hx[valid]
        self._hit_xy[row[valid], col[valid], 1] = hy[valid]
        self._hit_r[row[valid], col[valid]] = r[valid]
        self._hit_odo[row[valid], col[valid]] = self._odometer_m
        free &= ~occupied
        logodds[free] -= np.float32(_MISS)
        if p.through_m > 0:
            # seen through from nearer than it was hit from: the nearer look is the better
            # one (stereo's depth error grows with the square of the range), so its
            # occupied evidence goes
            through = free & (dist < self._hit_r[r0:r1, c0:c1] - p.through_m)
            np.minimum(logodds, np.float32(0.0), out=logodds, where=through)
        logodds[occupied] += np.float32(_HIT)
        np.clip(logodds, -_FREE_LIMIT, _LIMIT, out=logodds)
        hit_s, prev_s = self._hit_s[r0:r1, c0:c1], self._prev_hit_s[r0:r1, c0:c1]
        prev_s[occupied] = hit_s[occupied]
        hit_s[occupied] = stamp_s
        # behind a hit the memory takes for an obstacle (a stray ray in space seen free is
        # none): hidden
        judged = self._occupied(logodds, hit_s, prev_s, stamp_s)
        confirmed = np.zeros(r.size, bool)
        confirmed[valid] = judged[row[valid] - r0, col[valid] - c0]
        behind = hit & confirmed[ray_index]
        hidden = behind & (dist > ray + 0.01) & (dist <= ray + p.shadow_m) & ~free
        seen_s[free] = stamp_s
        hidden_s[hidden] = stamp_s
        self._hidden_odo[r0:r1, c0:c1][hidden] = self._odometer_m

    @staticmethod
    def _occupied(logodds: np.ndarray, hit_s: np.ndarray, prev_s: np.ndarray,
                  now_s: float) -> np.ndarray:
        """Cells held for obstacles: remembered (log-odds over the threshold), or hit by
        the scan of ``now_s`` and by one within :data:`_CONFIRM_S` before it."""
        return (logodds > _OCCUPIED) | ((hit_s == now_s) & (prev_s >= now_s - _CONFIRM_S))

    def _judged(self, now_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Odometry-frame points judged: the occupied cells at their last hit; the cells
        hidden behind a face within ``memory_s`` and not seen free since, at their
        centres. And per point, the odometry's drift since it was hit or found hidden
        (``drift_m_per_m`` times the distance driven since)."""
        p = self.params
        occ = self._occupied(self._logodds, self._hit_s, self._prev_hit_s, now_s)
        pts = self._hit_xy[occ]
        since = [self._odometer_m - self._hit_odo[occ]]
        missing = np.isnan(pts[:, 0])
        if missing.any():
            rows, cols = np.nonzero(occ)
            pts[missing, 0] = self._origin[0] + (cols[missing] + 0.5) * p.cell_m
            pts[missing, 1] = self._origin[1] + (rows[missing] + 0.5) * p.cell_m
        if p.shadow_m > 0:
            # hidden since last seen free, and not seen free twice over: a cell the camera
            # saw free is not an obstacle because a face hides it from a new viewpoint
            shadow = ((self._hidden_s > self._seen_s) & (self._hidden_s >= now_s - p.memory_s)
                      & ~occ & (self._logodds > -_SEEN_FREE))
            rows, cols = np.nonzero(shadow)
            pts = np.concatenate([pts, np.stack(
                [self._origin[0] + (cols + 0.5) * p.cell_m,
                 self._origin[1] + (rows + 0.5) * p.cell_m], axis=1)])
            since.append(self._odometer_m - self._hidden_odo[shadow])
        return pts, p.drift_m_per_m * np.concatenate(since)

    def points(self, pose: Pose2D | None) -> np.ndarray:
        """The points judged, in the robot frame of ``pose`` (without a pose, or before any
        scan with one: the latest scan's own)."""
        if pose is None or self._stamp_s is None:
            return self._latest
        return to_frame(self._obstacles, pose)

    # ------------------------------------------------------------------ judging
    def check(self, linear_mps: float, angular_radps: float, now_s: float,
              pose: Pose2D | None = None) -> Verdict:
        p = self.params
        if self._scan_stamp_s is None or now_s - self._scan_stamp_s > p.max_age_s:
            if linear_mps == 0.0 and angular_radps == 0.0:
                return Verdict(0.0, 0.0, "pass")
            self.counts["no_scan"] += 1
            return Verdict(0.0, 0.0, "no_scan", "no fresh scan")
        if linear_mps == 0.0:
            return Verdict(0.0, angular_radps, "pass")
        pts = self.points(pose)
        remembered = pose is not None and self._stamp_s is not None
        grow = self._grow if remembered else np.zeros(len(pts))
        reach = (max(abs(linear_mps) * max(p.horizon_s, p.stop_horizon_s), p.min_sweep_m)
                 + p.radius_m + p.slow_m + p.release_m + 0.05)
        if pts.size:
            near = np.hypot(pts[:, 0], pts[:, 1]) <= reach + grow
            pts, grow = pts[near], grow[near]
        if pts.size == 0:
            self._held = False
            return Verdict(linear_mps, angular_radps, "pass")
        gap = sweep_gap(pts, linear_mps, angular_radps,
                        max(abs(linear_mps) * p.stop_horizon_s, p.min_sweep_m), grow)
        zone = p.radius_m + p.stop_m + (p.release_m if self._held else 0.0)
        if gap < zone:
            self._held = True
            self.counts["stop"] += 1
            return Verdict(0.0, angular_radps, "stop", f"obstacle {gap - p.radius_m:.2f} m "
                                                        "from the footprint")
        self._held = False
        length = max(abs(linear_mps) * p.horizon_s, p.min_sweep_m)
        contact = sweep_gap(pts, linear_mps, angular_radps, length, grow)
        now, along = approach_clearance(pts, linear_mps, angular_radps, length, p.radius_m,
                                        grow)
        if contact < p.radius_m + p.stop_m:
            why = f"the stop zone reached within {p.horizon_s:g} s"
        elif along - p.radius_m < p.slow_m and along < now - p.approach_m:
            why = f"approaching an obstacle {along - p.radius_m:.2f} m from the footprint"
        else:
            return Verdict(linear_mps, angular_radps, "pass")
        self.counts["slow"] += 1
        return Verdict(linear_mps * p.slow_ratio, angular_radps, "slow", why)


def _nearest_free(scan: ScanLike, p: MonitorParams) -> np.ndarray:
    """Per ray, the nearest range at which it can say "free": ``min_free_m`` (the
    stereo's nearest measurable depth, focal x baseline / max disparity), farther in the
    left band. A match for disparity ``d`` at column ``x`` of the left image lies at
    ``x - d`` in the right one, and the method's window needs ``window_px`` more columns
    there: at ``x`` (counted from the left edge, the scan's ``angle_max``, at ``focal_px``
    per unit of tangent) only ``d <= x - window_px`` can be matched, depths from
    ``focal x baseline / (x - window_px)`` out, so the nearest measurable range grows as
    the left edge nears, to nothing at the edge. A nearer obstacle there reads as the
    background behind it (world 522: a cylinder 1.6 m away at 26 degrees left, column
    22, read 2.86 m, and those rays cleared its flank, which the robot later drove into
    out of the view). ``focal_px`` 0: no band."""
    angles = scan_angles(scan)
    near = np.full(angles.size, float(p.min_free_m))
    if p.focal_px == 0.0:
        return near
    edge = math.tan(scan.angle_min_rad + (angles.size - 1) * scan.angle_increment_rad)
    matchable = p.focal_px * (edge - np.tan(angles)) - p.window_px   # largest d there
    inside = matchable < p.max_disparity_px
    near[inside] = p.min_free_m * p.max_disparity_px / np.maximum(matchable[inside], 1e-3)
    return near


def _arc(v: float, w: float, length_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre positions along the arc of (v, w) for ``length_m`` of travel, 2 cm apart
    (the start included)."""
    steps = max(2, math.ceil(length_m / 0.02) + 1)
    s = np.linspace(0.0, length_m, steps) * math.copysign(1.0, v)
    if abs(w) < 1e-9:
        return s, np.zeros_like(s)
    k = w / abs(v)                          # curvature of the path (1/m)
    return np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k


def sweep_gap(pts: np.ndarray, v: float, w: float, length_m: float,
              grow_m: np.ndarray | None = None) -> float:
    """Smallest distance from a robot-frame point to the disc's centre along the arc of
    (v, w) for ``length_m`` of travel, among the points the motion approaches (a wall
    alongside does not stop a robot driving parallel to it, nor does what it drives away
    from); inf when there is none. ``grow_m`` (one per point): each point's distance less
    that much (how far off odometry drift may have put a remembered point)."""
    if pts.size == 0 or v == 0.0:
        return math.inf
    xs, ys = _arc(v, w, length_m)
    d2 = (pts[:, 0:1] - xs[None, 1:]) ** 2 + (pts[:, 1:2] - ys[None, 1:]) ** 2
    d_min = np.sqrt(d2.min(axis=1))
    d_now = np.hypot(pts[:, 0], pts[:, 1])
    closing = d_min < d_now - 1e-3
    if grow_m is not None:
        d_min = d_min - grow_m
    return float(d_min[closing].min()) if closing.any() else math.inf


def approach_clearance(pts: np.ndarray, v: float, w: float, length_m: float,
                       beside_m: float = 0.0, grow_m: np.ndarray | None = None
                       ) -> tuple[float, float]:
    """(distance now, smallest distance along the arc) from the disc's centre to the
    nearest robot-frame point not behind it -- ahead, or beside within ``beside_m``
    behind the centre (the disc's radius: what its flank passes) -- along the arc of
    (v, w) for ``length_m``: the clearance the robot has, and the one it will have if the
    command goes on. Equal for a wall parallel to the motion; inf without points.
    ``grow_m``: as :func:`sweep_gap`'s."""
    if pts.size == 0 or v == 0.0:
        return math.inf, math.inf
    keep = pts[:, 0] * math.copysign(1.0, v) >= -beside_m
    ahead = pts[keep]
    if ahead.size == 0:
        return math.inf, math.inf
    xs, ys = _arc(v, w, length_m)
    d = np.sqrt((ahead[:, 0:1] - xs[None, :]) ** 2 + (ahead[:, 1:2] - ys[None, :]) ** 2)
    if grow_m is not None:
        d = d - grow_m[keep][:, None]
    per_step = d.min(axis=0)
    return float(per_step[0]), float(per_step.min())
