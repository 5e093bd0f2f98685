"""Poses in the odometry frame and scans as points (REP 103: x forward, y left, yaw CCW)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["Pose2D", "ScanLike", "scan_points", "to_frame", "wrap"]


class ScanLike(Protocol):
    """What the planner reads of a scan (``stereonav.common.perception.scan.Scan`` is one):
    beam i points at ``angle_min_rad + i * angle_increment_rad`` (counter-clockwise, 0 =
    straight ahead); ``ranges_m[i]`` is the nearest obstacle, +inf nothing within
    ``range_max_m``, NaN unknown."""

    @property
    def angle_min_rad(self) -> float: ...

    @property
    def angle_increment_rad(self) -> float: ...

    @property
    def range_min_m(self) -> float: ...

    @property
    def range_max_m(self) -> float: ...

    @property
    def ranges_m(self) -> np.ndarray: ...


@dataclass(frozen=True)
class Pose2D:
    """A pose in the odometry frame: metres and radians (counter-clockwise)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0


def wrap(angle: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) into [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def scan_angles(scan: ScanLike) -> np.ndarray:
    n = len(scan.ranges_m)
    return scan.angle_min_rad + scan.angle_increment_rad * np.arange(n, dtype=np.float64)


def scan_points(scan: ScanLike, mount_x_m: float = 0.0, mount_y_m: float = 0.0
                ) -> np.ndarray:
    """The scan's obstacle points (finite ranges within the limits) in the robot frame
    (N x 2; the scan's origin at (mount_x_m, mount_y_m) in base_link)."""
    r = np.asarray(scan.ranges_m, dtype=np.float64)
    a = scan_angles(scan)
    ok = np.isfinite(r) & (r >= scan.range_min_m) & (r <= scan.range_max_m)
    return np.stack([mount_x_m + r[ok] * np.cos(a[ok]), mount_y_m + r[ok] * np.sin(a[ok])],
                    axis=1)


def to_frame(points_odom: np.ndarray, pose: Pose2D) -> np.ndarray:
    """Odometry-frame points (N x 2) in the robot frame of ``pose``."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    dx = points_odom[:, 0] - pose.x
    dy = points_odom[:, 1] - pose.y
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=1)


def to_odom(points_robot: np.ndarray, pose: Pose2D) -> np.ndarray:
    """Robot-frame points (N x 2) in the odometry frame."""
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    x, y = points_robot[:, 0], points_robot[:, 1]
    return np.stack([pose.x + c * x - s * y, pose.y + s * x + c * y], axis=1)


def point_along(path: np.ndarray, start: np.ndarray, length_m: float) -> np.ndarray:
    """The point ``length_m`` along the polyline ``path`` (its last point if shorter),
    measured from ``start`` (the robot, near the polyline's first point)."""
    pts = np.vstack([start, path[1:]]) if len(path) > 1 else path
    seg = np.hypot(*np.diff(pts, axis=0).T)
    run = np.cumsum(seg)
    k = int(np.searchsorted(run, length_m))
    if k >= len(seg):
        return pts[-1]
    before = run[k] - seg[k]
    f = (length_m - before) / seg[k] if seg[k] > 0 else 1.0
    return pts[k] + f * (pts[k + 1] - pts[k])


def shift_cells(values: np.ndarray, dr: int, dc: int, empty: float) -> np.ndarray:
    """``values`` (a square rolling grid's layer) moved by ``dr`` rows and ``dc`` columns
    as the grid recentres: cell (r, c) of the result is cell (r + dr, c + dc) of
    ``values``; cells that come in from outside hold ``empty``."""
    n_r, n_c = values.shape[:2]
    rs, re, cs, ce = max(0, dr), min(n_r, n_r + dr), max(0, dc), min(n_c, n_c + dc)
    moved = np.full_like(values, empty)
    if rs < re and cs < ce:
        moved[rs - dr:re - dr, cs - dc:ce - dc] = values[rs:re, cs:ce]
    return moved
