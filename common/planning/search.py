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

__all__ = ["clearance", "coarse_walls", "cost_to_go", "descend", "dilate", "farthest_in_sight",
           "inflation", "path_heading", "wavefront"]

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


_CORNER_DISCS: dict[float, np.ndarray] = {}


def corner_disc(radius_cells: float) -> np.ndarray:
    """The cells whose centres lie within ``radius_cells`` of a cell *corner* (the one
    between the element's middle four cells) as an even-sized uint8 structuring element:
    with anchor ``(m, m)`` (``m`` = half its side), ``cv2.dilate`` gives at cell (r, c)
    whether any masked cell centre lies within the radius of cell (r, c)'s top-left
    corner."""
    kernel = _CORNER_DISCS.get(radius_cells)
    if kernel is None:
        m = max(1, math.ceil(radius_cells + 0.5))
        d = np.arange(2 * m) - m + 0.5
        kernel = (d[:, None] ** 2 + d[None, :] ** 2 <= radius_cells * radius_cells
                  ).astype(np.uint8)
        _CORNER_DISCS[radius_cells] = kernel
    return kernel


def coarse_walls(mask: np.ndarray, radius_cells: float, k: int) -> np.ndarray:
    """The cells of the grid ``k`` times coarser than ``mask`` (its shape divided by ``k``)
    whose *centre* lies within ``radius_cells`` (fine cells) of a True cell's centre: where
    a disc of that radius centred on the coarse cell touches the mask.

    The coarse cell's centre is where the search puts the robot. Counting a coarse cell
    blocked when *any* of its fine cells is (the dilated mask reduced by ``any``) grows
    every obstacle by up to another half coarse cell on each side: a 0.8 m door for a
    disc of 0.25 m plus 0.05 m leaves two or three 5 cm cells open, and when they
    straddle a 10 cm cell boundary the coarse copy had none (the door closed for the
    search, half the time, by where the jambs fell on the grid)."""
    h, w = mask.shape
    if h % k or w % k:
        raise ValueError(f"coarse_walls: {k} must divide the mask's shape {mask.shape}")
    if not mask.any():
        return np.zeros((h // k, w // k), bool)
    if k % 2:                       # odd: the coarse centre is a fine cell's centre
        grown = dilate(mask, radius_cells) if radius_cells >= 1 else mask
        return np.ascontiguousarray(grown[k // 2::k, k // 2::k])
    kernel = corner_disc(radius_cells)
    if not kernel.any():            # no cell centre that near a corner
        return np.zeros((h // k, w // k), bool)
    m = kernel.shape[0] // 2
    grown = cv2.dilate(mask.view(np.uint8), kernel, anchor=(m, m),
                       borderType=cv2.BORDER_CONSTANT, borderValue=0)
    # coarse cell (i, j)'s centre is the top-left corner of fine cell (i k + k/2, j k + k/2)
    return np.ascontiguousarray(grown[k // 2::k, k // 2::k]).view(bool)


def clearance(mask: np.ndarray) -> np.ndarray:
    """Per cell: the distance (in cells, exact Euclidean) from its centre to the nearest
    True cell's centre (0 on one; large everywhere when none is True)."""
    if not mask.any():
        return np.full(mask.shape, 1e6, np.float32)
    return cv2.distanceTransform((~mask).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)


def inflation(mask: np.ndarray, k: int, inner_cells: float, outer_cells: float
              ) -> np.ndarray:
    """Per cell of the grid ``k`` times coarser than ``mask``: 1 where its centre is
    within ``inner_cells`` (fine cells) of a True cell's centre, falling linearly to 0 at
    ``outer_cells`` and beyond (Nav2's inflation, linear): what a cell costs extra for
    being near an obstacle, so a way keeps off corners it could graze and goes through
    the middle of a door, not along a jamb."""
    h, w = mask.shape
    n, m = h // k, w // k
    if not mask.any() or outer_cells <= inner_cells:
        return np.zeros((n, m))
    # distance from every fine cell centre to the nearest True centre (exact Euclidean)
    d = cv2.distanceTransform((~mask).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    # a coarse centre: the mean of its middle fine cells' distances (k even: four cells
    # half a cell off; k odd: its own)
    lo, hi = (k - 1) // 2, k // 2 + 1
    near = d.reshape(n, k, m, k)[:, lo:hi, :, lo:hi].mean(axis=(1, 3))
    return np.clip((outer_cells - near) / (outer_cells - inner_cells), 0.0, 1.0)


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


def farthest_in_sight(cost: np.ndarray, dist: np.ndarray, start: tuple[float, float],
                      cells: list[tuple[int, int]], *, walls: np.ndarray | None = None,
                      k: int = 1, clear: np.ndarray | None = None, need: float = 0.0,
                      along: bool = False) -> int:
    """The index of the farthest of ``cells`` (a way down ``dist`` from the cell holding
    ``start``) that the straight line from ``start`` (row, column in cells, fractional:
    the robot's own position) reaches through unblocked cells for no more than the way
    costs (from ``start`` straight to the first cell's centre at that cell's cost, then
    ``dist`` of the first cell minus ``dist`` of that one): where to head, the way
    a string pulled tight along the path would go. ``walls``: a mask ``k`` times finer
    than ``cost`` the line must not cross either (the disc plus margin grown on the fine
    grid: a line through unblocked coarse cells can pass half a coarse cell nearer an
    obstacle than their centres). ``clear`` (on that fine grid, :func:`clearance` of the
    obstacles) and ``need``: the line must also keep ``need`` fine cells from every
    obstacle. ``along``: the way's cost is measured as the line's is, sampled along the
    polyline from ``start`` through the cells' centres (``dist`` charges a step the cost
    of the cell it leaves, the sampled line half of the cell it ends in: toward a door,
    where the inflation rises, a line straight down the way cost more than the way and
    nothing was in sight). 0 when no cell beyond the first is in sight.

    An 8-neighbour path runs straight and then at 45 degrees (or the other way round:
    they cost the same); read 0.8 m down it, its direction toward a door 1.5 m to the
    side and 2 m ahead pointed at the wall beside the door, and a robot that had turned
    toward the door was turned back. Through unknown cells (dearer) the line is taken
    only where it costs no more than the way round."""
    if len(cells) < 2:
        return 0
    h, w = cost.shape
    sr, sc = start
    ends = np.array(cells[1:], np.float64) + 0.5             # cell centres (row, col)
    length = np.hypot(ends[:, 0] - sr, ends[:, 1] - sc)
    # the way from the robot: to its own cell's centre, then down the path. The line
    # starts at the robot, not the centre: without that stretch a robot half a cell
    # behind its cell's centre saw nothing straight ahead (the line is longer than the
    # way counted from the centre) and VFH+ steered it away from a door it faced
    first = np.array(cells[0], np.float64) + 0.5
    lead = float(np.hypot(first[0] - sr, first[1] - sc))
    if 0 <= cells[0][0] < h and 0 <= cells[0][1] < w and np.isfinite(cost[cells[0]]):
        lead *= float(cost[cells[0]])
    budget = lead + float(dist[cells[0]]) - dist[tuple(np.array(cells[1:]).T)]
    if along:
        budget = np.cumsum(_polyline_cost(cost, np.vstack([[sr, sc], first, ends]), 4 * k))[1:]
    samples = max(2, math.ceil(float(length.max()) * 4 * k))  # a quarter of a fine cell
    t = (np.arange(samples) + 0.5) / samples
    fr = sr + t[None, :] * (ends[:, :1] - sr)
    fc = sc + t[None, :] * (ends[:, 1:] - sc)
    rows, cols = np.floor(fr).astype(np.int64), np.floor(fc).astype(np.int64)
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    own = np.where(inside, cost[np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)], np.inf)
    paid = own.mean(axis=1) * length                         # the line's cost, in cells
    ok = np.isfinite(paid) & (paid <= budget * (1.0 + 1e-9) + 1e-9)
    if walls is not None:
        wr, wc = np.floor(fr * k).astype(np.int64), np.floor(fc * k).astype(np.int64)
        wh, ww = walls.shape
        hit = walls[np.clip(wr, 0, wh - 1), np.clip(wc, 0, ww - 1)] & inside
        ok &= ~hit.any(axis=1)
    if clear is not None and need > 0:
        wr, wc = np.floor(fr * k).astype(np.int64), np.floor(fc * k).astype(np.int64)
        wh, ww = clear.shape
        near = (clear[np.clip(wr, 0, wh - 1), np.clip(wc, 0, ww - 1)] < need) & inside
        ok &= ~near.any(axis=1)
    seen = np.nonzero(ok)[0]
    return int(seen[-1]) + 1 if seen.size else 0


def _polyline_cost(cost: np.ndarray, pts: np.ndarray, per_cell: int) -> np.ndarray:
    """The cost of each stretch of the polyline ``pts`` (row, column, fractional), as
    :func:`farthest_in_sight` charges a line: the mean cost of ``per_cell`` samples per
    cell of length (at least 2) times the length; inf outside the grid."""
    h, w = cost.shape
    seg = np.diff(pts, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    n = max(2, math.ceil(float(length.max(initial=0.0)) * per_cell))
    t = (np.arange(n) + 0.5) / n
    fr = pts[:-1, :1] + t[None, :] * seg[:, :1]
    fc = pts[:-1, 1:] + t[None, :] * seg[:, 1:]
    rows, cols = np.floor(fr).astype(np.int64), np.floor(fc).astype(np.int64)
    inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
    own = np.where(inside, cost[np.clip(rows, 0, h - 1), np.clip(cols, 0, w - 1)], np.inf)
    return np.asarray(own.mean(axis=1) * length)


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
