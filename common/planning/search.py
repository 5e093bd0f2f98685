"""A small search on a coarse grid: the cost to go to a goal, and the way out of dead ends.

:func:`cost_to_go` is Dijkstra's distance on an 8-connected grid, computed as a
vectorised wavefront (every cell relaxed against its eight neighbours until nothing
changes): on 80 x 80 cells it takes a few milliseconds in numpy. Blocked cells are never
entered; each cell has its own cost per metre (unknown cells cost more than seen-free
ones, so a path through the unseen is taken only when no seen one exists). The goal is
given as the cost of *seed* cells: a point goal seeds its cell with 0, a goal outside the
grid or a heading seeds the border cells with their distance beyond the grid.
:func:`path_heading` walks down the cost from the robot and says where the path goes.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["cost_to_go", "dilate", "path_heading"]

_STEPS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


def dilate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """``mask`` grown by a disc of ``radius_cells`` (cells within that distance of a True)."""
    out = mask.copy()
    r = math.floor(radius_cells)
    h, w = mask.shape
    for dr in range(-r, r + 1):
        for dc in range(-r, r + 1):
            if (dr or dc) and dr * dr + dc * dc <= radius_cells * radius_cells:
                out[max(0, dr):h + min(0, dr), max(0, dc):w + min(0, dc)] |= \
                    mask[max(0, -dr):h - max(0, dr), max(0, -dc):w - max(0, dc)]
    return out


def cost_to_go(cost: np.ndarray, seeds: np.ndarray, *, max_iterations: int = 1000
               ) -> np.ndarray:
    """Least cost (in cells times each cell's cost) from every cell to a seed.

    ``cost``: per-cell cost of entering it (inf = blocked); ``seeds``: the cost already
    paid at each seed cell (inf elsewhere)."""
    dist = np.where(np.isfinite(cost), seeds, np.inf).astype(np.float64)
    h, w = cost.shape
    for _ in range(max_iterations):
        best = dist.copy()
        for dr, dc in _STEPS:
            step = math.sqrt(2.0) if dr and dc else 1.0
            # dist of cell (r, c) via its neighbour (r + dr, c + dc)
            src = dist[max(0, dr):h + min(0, dr), max(0, dc):w + min(0, dc)]
            dst = best[max(0, -dr):h - max(0, dr), max(0, -dc):w - max(0, dc)]
            own = cost[max(0, -dr):h - max(0, dr), max(0, -dc):w - max(0, dc)]
            np.minimum(dst, src + step * own, out=dst)
        if np.array_equal(best, dist):
            break
        dist = best
    return dist


def path_heading(dist: np.ndarray, start: tuple[int, int], steps: int
                 ) -> tuple[int, int] | None:
    """The cell reached by walking ``steps`` cells down the steepest slope of ``dist``
    from ``start`` (None when the start cannot reach any seed)."""
    h, w = dist.shape
    r, c = start
    if not (0 <= r < h and 0 <= c < w) or not np.isfinite(dist[r, c]):
        return None
    for _ in range(steps):
        best, nxt = 0.0, None           # the steepest way down: drop per metre of step
        for dr, dc in _STEPS:
            rr, cc = r + dr, c + dc
            if 0 <= rr < h and 0 <= cc < w and dist[rr, cc] < dist[r, c]:
                slope = (dist[r, c] - dist[rr, cc]) / (math.sqrt(2.0) if dr and dc else 1.0)
                if slope > best + 1e-9:
                    best, nxt = slope, (rr, cc)
        if nxt is None:
            break
        r, c = nxt
    return r, c
