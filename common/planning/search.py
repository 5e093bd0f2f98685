"""A small search on a coarse grid: the cost to go to a goal, and the way out of dead ends.

:func:`cost_to_go` is Dijkstra's distance on an 8-connected grid (a numba kernel, about
a millisecond on 80 x 80 cells; without numba a vectorised numpy wavefront with the same
numbers). Blocked cells are never
entered; each cell has its own cost per metre (unknown cells cost more than seen-free
ones, so a path through the unseen is taken only when no seen one exists). The goal is
given as the cost of *seed* cells: a point goal seeds its cell with 0, a goal outside the
grid or a heading seeds the border cells with their distance beyond the grid.
:func:`path_heading` walks down the cost from the robot and says where the path goes.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import cv2
import numpy as np

from stereonav.common.method.numba_import import import_kernels

__all__ = ["cost_to_go", "descend", "dilate", "path_heading", "wavefront"]

_STEPS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))


_DISCS: dict[float, np.ndarray] = {}


def disc(radius_cells: float) -> np.ndarray:
    """The disc of cell offsets within ``radius_cells`` (centre to centre) as a uint8
    structuring element."""
    kernel = _DISCS.get(radius_cells)
    if kernel is None:
        r = max(0, math.floor(radius_cells))
        d = np.arange(-r, r + 1)
        kernel = (d[:, None] ** 2 + d[None, :] ** 2 <= radius_cells * radius_cells
                  ).astype(np.uint8)
        kernel[r, r] = 1
        _DISCS[radius_cells] = kernel
    return kernel


def dilate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """``mask`` grown by a disc of ``radius_cells`` (cells within that distance of a True);
    nothing comes in from beyond the edges."""
    if radius_cells < 1 or not mask.any():
        return mask.copy()
    grown = cv2.dilate(mask.view(np.uint8), disc(radius_cells), borderType=cv2.BORDER_CONSTANT,
                       borderValue=0)
    return grown.view(bool)


def cost_to_go(cost: np.ndarray, seeds: np.ndarray, *, max_iterations: int = 1000
               ) -> np.ndarray:
    """Least cost (in cells times each cell's cost) from every cell to a seed: moving from
    a cell to one of its 8 neighbours costs the step's length (1 or sqrt 2) times the
    cell's ``cost`` (inf = blocked, never entered); ``seeds``: the cost already paid at
    each seed cell (inf elsewhere).

    Dijkstra's algorithm in a numba kernel (about 1 ms on 80 x 80 cells); without numba
    the numpy wavefront (:func:`wavefront`, the same numbers to the bit, tens of ms)."""
    dist = np.where(np.isfinite(cost), seeds, np.inf).astype(np.float64)
    kernels = _kernels()
    if kernels is None:
        return wavefront(cost, dist, max_iterations=max_iterations)
    kernels.dijkstra(np.ascontiguousarray(cost, dtype=np.float64), dist)
    return dist


def wavefront(cost: np.ndarray, seeds: np.ndarray, *, max_iterations: int = 1000
              ) -> np.ndarray:
    """:func:`cost_to_go` as a vectorised wavefront: every cell relaxed against its eight
    neighbours until nothing changes (or ``max_iterations`` rounds)."""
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


def descend(dist: np.ndarray, start: tuple[int, int], steps: int) -> list[tuple[int, int]]:
    """The cells visited walking up to ``steps`` cells down the steepest slope of ``dist``
    from ``start`` (``start`` first; stops early at a seed or a local minimum; empty when
    the start cannot reach any seed)."""
    h, w = dist.shape
    r, c = start
    if not (0 <= r < h and 0 <= c < w) or not np.isfinite(dist[r, c]):
        return []
    cells = [(r, c)]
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
        cells.append(nxt)
    return cells


def path_heading(dist: np.ndarray, start: tuple[int, int], steps: int
                 ) -> tuple[int, int] | None:
    """The cell reached by walking ``steps`` cells down the steepest slope of ``dist``
    from ``start`` (None when the start cannot reach any seed)."""
    cells = descend(dist, start, steps)
    return cells[-1] if cells else None


_KERNELS: Any = None
_KERNELS_TRIED = False
_LOCK = threading.Lock()


def _kernels() -> Any:  # the module, or None
    """The numba kernels, imported (compiled or loaded from cache) on first use; None
    without numba (the numpy wavefront runs instead)."""
    global _KERNELS, _KERNELS_TRIED
    if _KERNELS_TRIED:
        return _KERNELS
    with _LOCK:
        if not _KERNELS_TRIED:
            _KERNELS = _import_kernels()
            _KERNELS_TRIED = True
    return _KERNELS


def _import_kernels() -> Any:
    return import_kernels("stereonav.common.planning._kernels",
                          "the planner's search uses numpy")
