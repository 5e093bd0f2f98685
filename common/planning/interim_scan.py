"""A stand-in for ``stereonav.common.perception.scan`` until that area lands on main.

:func:`scan_from_disparity` turns a disparity map (pixels, 0 = no match) of a level or
pitched rectified camera into a LaserScan-like :class:`Scan`: for each angle bin the
``support``-th nearest horizontal range of the points more than ``min_height_m`` above
the ground (and below ``max_height_m``); +inf where the bin saw only ground or far points,
NaN where it saw nothing at all or lies in the band a left-reference map cannot match
(the leftmost ``unmatched_px`` columns). Same field names and conventions as the
perception area's Scan (REP 103, index 0 = rightmost).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Scan", "scan_from_disparity"]


@dataclass(frozen=True)
class Scan:
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray


def scan_from_disparity(disparity: np.ndarray, focal_px: float, baseline_m: float, *,
                        height_m: float = 0.6, pitch_deg: float = 0.0,
                        min_height_m: float = 0.15, max_height_m: float = 2.0,
                        height_per_m: float = 0.04, range_max_m: float = 4.0, support: int = 6,
                        unmatched_px: int = 0) -> Scan:
    d = np.asarray(disparity, dtype=np.float64)
    h, w = d.shape
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    valid = d > 0.5
    z = np.where(valid, focal_px * baseline_m / np.where(valid, d, 1.0), 0.0)
    u = np.arange(w, dtype=np.float64)[None, :]
    v = np.arange(h, dtype=np.float64)[:, None]
    x_cam = (u - cx) * z / focal_px
    y_cam = (v - cy) * z / focal_px
    p = math.radians(pitch_deg)
    forward = z * math.cos(p) - y_cam * math.sin(p)
    up = height_m - (y_cam * math.cos(p) + z * math.sin(p))
    rng = np.hypot(forward, x_cam)
    # far points need more height: a disparity off by a pixel lifts far ground
    obstacle = valid & (up > min_height_m + height_per_m * rng) & (up < max_height_m) \
        & (rng <= range_max_m)
    ranges = np.where(obstacle, rng, np.inf)
    k = min(support, h) - 1
    nearest = np.partition(ranges, k, axis=0)[k] if k > 0 else ranges.min(axis=0)
    seen = valid.sum(axis=0) > 0
    col = np.where(seen, nearest, np.nan)
    if unmatched_px > 0:
        col[:min(w, unmatched_px)] = np.nan
    half = math.atan2(cx, focal_px)
    inc = 2.0 * half / max(1, w - 1)
    angles = np.arctan2(cx - np.arange(w), focal_px)          # column u -> angle, CCW
    bins = np.clip(np.round((angles + half) / inc).astype(np.int64), 0, w - 1)
    out = np.full(w, np.nan)
    for b, r in zip(bins.tolist(), col.tolist(), strict=True):
        if math.isnan(r):
            continue
        out[b] = r if math.isnan(out[b]) else min(out[b], r)
    return Scan(-half, inc, 0.05, range_max_m, out.astype(np.float32))
