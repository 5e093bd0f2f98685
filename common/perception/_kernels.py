"""numba kernel behind :mod:`.scan` (imported lazily; the numpy path runs without numba).

One serial pass over the map classifies every pixel and keeps, per ray, the
``min_support`` nearest obstacle ranges and the count of free points; a second pass over
the obstacle pixels averages each ray's cluster (from its ``min_support``-th nearest point
to one pixel of disparity farther). Exact ranges, no histogram. ``cache=True`` as the
method's kernels (``common/method/_kernels.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def left_band(d: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """True where ``x`` is below the disparity of a pixel at most ``max(d)`` columns to its
    right on the same row (see :func:`.scan._left_band`)."""
    height, width = d.shape
    top = 0
    for y in range(height):
        for x in range(width):
            if d[y, x] > top:
                top = d[y, x]
    span = min(width, top + 1)
    band = np.zeros((height, width), np.bool_)
    if span <= 1:
        return band
    diff = np.zeros(span + 1, np.int32)
    for y in range(height):
        diff[:] = 0
        for xr in range(min(width, 2 * span)):
            lo = max(0, xr - span + 1)
            hi = min(int(d[y, xr]), xr + 1, span)
            if hi > lo:
                diff[lo] += 1
                diff[hi] -= 1
        run = 0
        for x in range(span):
            run += diff[x]
            band[y, x] = run > 0
    return band


@njit(cache=True, nogil=True)
def scan(d: np.ndarray, band: np.ndarray, unknown: np.ndarray, use_unknown: bool,
         up: np.ndarray, reach: np.ndarray, ray: np.ndarray, depth: np.ndarray,
         depth_far: np.ndarray, height_m: float, min_h: float, max_h: float,
         range_min: float, range_max: float, free_reach: float, support: int,
         free_support: int, bins: int, focal_baseline: float, dominance: int,
         unseen_fraction: float) -> np.ndarray:  # pragma: no cover - compiled
    """float32 ranges per ray: the cluster mean of the ``support``-th nearest obstacle;
    +inf with ``free_support`` free points, ``dominance`` times more free points than
    obstacle and below-ground ones (mismatches), and at most ``unseen_fraction`` of the
    sight lines that meet the ground before ``free_reach`` unmatched; else NaN."""
    rows, cols = d.shape
    nearest = np.full((bins, support), np.inf, np.float32)
    free = np.zeros(bins, np.int32)
    obstacles = np.zeros(bins, np.int32)
    low = np.zeros(bins, np.int32)
    unseen = np.zeros(bins, np.int32)
    for y in range(rows):
        u = up[y]
        ground_z = height_m / -u if u < 0.0 else np.inf     # depth where it meets the ground
        for x in range(cols):
            b = ray[y, x]
            if b < 0:
                continue
            dv = d[y, x]
            invalid = dv == 0 or band[y, x] or (use_unknown and unknown[y, x])
            if ground_z * reach[y, x] < free_reach:
                low[b] += 1                 # a sight line that must be seen for +inf
                if invalid:
                    unseen[b] += 1
            if invalid:
                continue
            z = depth[dv]
            h = height_m + z * u
            r = z * reach[y, x]
            above = height_m + depth_far[dv] * u > min_h
            if above and h <= max_h and range_min <= r <= range_max:
                obstacles[b] += 1
                row = nearest[b]
                if r < row[support - 1]:
                    i = support - 1
                    while i > 0 and row[i - 1] > r:
                        row[i] = row[i - 1]
                        i -= 1
                    row[i] = r
            elif h < -min_h:
                obstacles[b] += 1       # below the ground: a mismatch, counted against free
            elif u <= 0.0 and (not above or r > range_max) and r >= free_reach:
                free[b] += 1            # a line of sight going down, clear that far
    out = np.empty(bins, np.float32)
    kth = np.empty(bins, np.float32)
    upper = np.empty(bins, np.float32)
    for b in range(bins):
        kth[b] = nearest[b, support - 1]
        # one pixel of disparity farther than the k-th nearest
        upper[b] = kth[b] * (1.0 + kth[b] / focal_baseline)
        if free[b] >= free_support and free[b] >= dominance * obstacles[b] \
                and unseen[b] <= unseen_fraction * low[b]:
            out[b] = np.inf
        else:
            out[b] = np.nan
    total = np.zeros(bins, np.float64)
    count = np.zeros(bins, np.int32)
    for y in range(rows):
        u = up[y]
        for x in range(cols):
            dv = d[y, x]
            b = ray[y, x]
            if dv == 0 or b < 0 or band[y, x] or (use_unknown and unknown[y, x]):
                continue
            if kth[b] == np.inf:
                continue
            z = depth[dv]
            r = z * reach[y, x]
            if r < kth[b] or r > upper[b]:
                continue
            h = height_m + z * u
            if height_m + depth_far[dv] * u > min_h and h <= max_h and r <= range_max:
                total[b] += r
                count[b] += 1
    for b in range(bins):
        if count[b] > 0:
            out[b] = total[b] / count[b]
    return out
