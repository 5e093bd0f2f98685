"""numba kernel behind :mod:`.scan` (imported lazily; the numpy path runs without numba).

One serial pass over the map classifies every pixel and keeps, per ray, a histogram of
its obstacle points in bins of ``f B / r`` (count and sum of ranges) and the count of free
points; a pass over each ray's bins finds its nearest cluster that holds enough points.
``cache=True`` as the method's kernels (``common/method/_kernels.py``).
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
         range_min: float, range_max: float, free_reach: float, need: np.ndarray,
         columns: np.ndarray, window: int, bins_per_px: int, scatter: int,
         free_support: int, bins: int,
         focal_baseline: float, dominance: int,
         unseen_fraction: float) -> np.ndarray:  # pragma: no cover - compiled
    """float32 ranges per ray: the mean range of the nearest cluster (``window`` bins of
    ``f B / r``, ``bins_per_px`` per pixel) holding ``need[bin]`` obstacle points per
    column of the ray (``columns[ray]``), NaN if more than ``scatter`` times its points
    lie nearer; +inf
    with ``free_support`` free points, ``dominance`` times more free points than obstacle
    and below-ground ones (mismatches), and at most ``unseen_fraction`` of the sight lines
    that meet the ground before ``free_reach`` unmatched; else NaN."""
    rows, cols = d.shape
    nb = need.size
    counts = np.zeros((bins, nb), np.int32)
    sums = np.zeros((bins, nb), np.float64)
    free = np.zeros(bins, np.int32)
    obstacles = np.zeros(bins, np.int32)
    low = np.zeros(bins, np.int32)
    unseen = np.zeros(bins, np.int32)
    scale = focal_baseline * bins_per_px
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
                j = min(int(scale / r), nb - 1)
                counts[b, j] += 1
                sums[b, j] += r
            elif h < -min_h:
                obstacles[b] += 1       # below the ground: a mismatch, counted against free
            elif u <= 0.0 and (not above or r > range_max) and r >= free_reach:
                free[b] += 1            # a line of sight going down, clear that far
    out = np.empty(bins, np.float32)
    for b in range(bins):
        if free[b] >= free_support and free[b] >= dominance * obstacles[b] \
                and unseen[b] <= unseen_fraction * low[b]:
            out[b] = np.inf
        else:
            out[b] = np.nan
        if obstacles[b] == 0:
            continue
        # from the nearest bin down: the first window (bins j-window+1 .. j) with enough
        n_in = 0
        s_in = 0.0
        for j in range(nb - 1, -1, -1):
            n_in += counts[b, j]
            s_in += sums[b, j]
            if j + window < nb:
                n_in -= counts[b, j + window]
                s_in -= sums[b, j + window]
            if j + window <= nb and n_in >= need[j + window - 1] * columns[b]:
                # the mean within one pixel of disparity of the median of the points up
                # to two windows farther than the window's near end
                top = j + window - 1
                lo = max(top - 2 * window + 1, 0)
                total = 0
                for k in range(lo, top + 1):
                    total += counts[b, k]
                mid = lo
                run = 0
                for k in range(lo, top + 1):
                    run += counts[b, k]
                    if 2 * run >= total:
                        mid = k
                        break
                n_avg = 0
                s_avg = 0.0
                for k in range(max(mid - window // 2, 0), min(mid + window // 2, nb)):
                    n_avg += counts[b, k]
                    s_avg += sums[b, k]
                out[b] = min(max(s_avg / n_avg, range_min), range_max)
                nearer = 0
                for k in range(top + 1, nb):
                    nearer += counts[b, k]
                if nearer > scatter * n_in:
                    out[b] = np.nan     # a mismatched column: its cluster is a random one
                break
    return out
