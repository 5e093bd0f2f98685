"""A safety monitor for any planner, after Nav2's collision_monitor.

It sits between the planner and the base and judges each velocity command on the obstacle
points it knows: the latest fresh scan plus, with odometry, the points of the scans of
the last ``memory_s`` seconds (kept in the odometry frame, so an obstacle that left the
camera's view still counts). The robot's disc is swept along the commanded arc (at least
``min_sweep_m`` of travel):

- **stop** zone: a point within ``radius_m + stop_m`` of the disc swept for
  ``stop_horizon_s`` (about one braking distance plus an output period) -> linear speed
  0 (turning in place is let through: a disc turning on the spot sweeps nothing);
- **slowdown** zone: a point within ``radius_m + slow_m`` of the disc swept for
  ``horizon_s`` -> linear speed times ``slow_ratio``;
- no scan younger than ``max_age_s`` -> stop (linear and angular 0), as Nav2 does when a
  source times out.

Every intervention is counted (:attr:`SafetyMonitor.counts`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from stereonav.common.planning.errors import PlanningError
from stereonav.common.planning.geometry import Pose2D, ScanLike, scan_points, to_frame, to_odom

__all__ = ["MonitorParams", "SafetyMonitor", "Verdict", "sweep_gap"]


@dataclass(frozen=True)
class MonitorParams:
    radius_m: float = 0.25
    stop_m: float = 0.05
    slow_m: float = 0.25
    slow_ratio: float = 0.4
    horizon_s: float = 1.0
    stop_horizon_s: float = 0.2
    min_sweep_m: float = 0.1
    max_age_s: float = 0.5
    memory_s: float = 6.0

    def __post_init__(self) -> None:
        for name in ("radius_m", "horizon_s", "stop_horizon_s", "max_age_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise PlanningError(f"monitor {name} must be > 0, got {value}")
        for name in ("stop_m", "slow_m", "min_sweep_m", "memory_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise PlanningError(f"monitor {name} must be >= 0, got {value}")
        if not self.slow_m >= self.stop_m:
            raise PlanningError("monitor slow_m must be >= stop_m")
        if not 0 <= self.slow_ratio <= 1:
            raise PlanningError(f"monitor slow_ratio must be in 0..1, got {self.slow_ratio}")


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
        self._latest_pose: Pose2D | None = None
        self._memory: deque[tuple[float, np.ndarray]] = deque()
        self.counts = {"stop": 0, "slow": 0, "no_scan": 0}

    def add_scan(self, scan: ScanLike, stamp_s: float, pose: Pose2D | None = None, *,
                 mount_x_m: float = 0.0, mount_y_m: float = 0.0) -> None:
        """A scan taken at ``stamp_s`` (and, with odometry, at ``pose``)."""
        pts = scan_points(scan, mount_x_m, mount_y_m)
        self._scan_stamp_s = stamp_s
        self._latest = pts
        self._latest_pose = pose
        if pose is not None and self.params.memory_s > 0:
            self._memory.append((stamp_s, to_odom(pts, pose)))
            while self._memory and stamp_s - self._memory[0][0] > self.params.memory_s:
                self._memory.popleft()

    def points(self, pose: Pose2D | None) -> np.ndarray:
        """The points judged, in the robot frame of ``pose`` (without a pose: the latest
        scan's own)."""
        if pose is None or self._latest_pose is None:
            return self._latest
        parts = [to_frame(p, pose) for _, p in self._memory if p.size]
        return np.concatenate(parts) if parts else np.zeros((0, 2))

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
        if pts.size == 0:
            return Verdict(linear_mps, angular_radps, "pass")
        gap = sweep_gap(pts, linear_mps, angular_radps,
                        max(abs(linear_mps) * p.stop_horizon_s, p.min_sweep_m))
        if gap < p.radius_m + p.stop_m:
            self.counts["stop"] += 1
            return Verdict(0.0, angular_radps, "stop", f"obstacle {gap - p.radius_m:.2f} m "
                                                        "from the footprint")
        gap = sweep_gap(pts, linear_mps, angular_radps,
                        max(abs(linear_mps) * p.horizon_s, p.min_sweep_m))
        if gap < p.radius_m + p.slow_m:
            self.counts["slow"] += 1
            return Verdict(linear_mps * p.slow_ratio, angular_radps, "slow",
                           f"obstacle {gap - p.radius_m:.2f} m from the footprint")
        return Verdict(linear_mps, angular_radps, "pass")


def sweep_gap(pts: np.ndarray, v: float, w: float, length_m: float) -> float:
    """Smallest distance from a robot-frame point to the disc's centre along the arc of
    (v, w) for ``length_m`` of travel, among the points the motion approaches (a wall
    alongside does not stop a robot driving parallel to it, nor does what it drives away
    from); inf when there is none."""
    if pts.size == 0 or v == 0.0:
        return math.inf
    steps = max(2, math.ceil(length_m / 0.02) + 1)
    s = np.linspace(0.0, length_m, steps) * math.copysign(1.0, v)
    if abs(w) < 1e-9:
        xs, ys = s, np.zeros_like(s)
    else:
        k = w / abs(v)                      # curvature of the path (1/m)
        xs = np.sin(k * s) / k
        ys = (1.0 - np.cos(k * s)) / k
    d2 = (pts[:, 0:1] - xs[None, 1:]) ** 2 + (pts[:, 1:2] - ys[None, 1:]) ** 2
    d_min = np.sqrt(d2.min(axis=1))
    d_now = np.hypot(pts[:, 0], pts[:, 1])
    closing = d_min < d_now - 1e-3
    return float(d_min[closing].min()) if closing.any() else math.inf
