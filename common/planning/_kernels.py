"""numba kernels behind :mod:`.search` (imported lazily: importing numba takes ~0.3 s).

``cache=True``: the compiled code is stored beside this file (``__pycache__``), or in
numba's user-wide cache directory when that is not writable; :mod:`.search` falls back to
a per-user temporary directory when neither is, and to its numpy wavefront without numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1], np.int64)
_DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1], np.int64)


@njit(cache=True, nogil=True, inline="always")
def _push(heap_d: np.ndarray, heap_i: np.ndarray, size: int, d: float, i: int) -> int:
    """Push (d, i) onto the binary min-heap of ``size`` entries; the new size."""
    k = size
    heap_d[k], heap_i[k] = d, i
    while k > 0:
        parent = (k - 1) // 2
        if heap_d[parent] <= heap_d[k]:
            break
        heap_d[parent], heap_d[k] = heap_d[k], heap_d[parent]
        heap_i[parent], heap_i[k] = heap_i[k], heap_i[parent]
        k = parent
    return size + 1


@njit(cache=True, nogil=True)
def dijkstra(cost: np.ndarray, dist: np.ndarray) -> None:
    """Least cost to a seed, in place: ``dist`` holds the seeds' costs (inf elsewhere and
    on blocked cells) and ends holding every cell's. Moving from a cell to one of its 8
    neighbours costs the step's length (1 or sqrt 2) times the cell's own ``cost``; the
    sums are formed as the numpy wavefront forms them (``neighbour + step * own``), so the
    result is the same to the bit."""
    h, w = cost.shape
    n = h * w
    diag = math.sqrt(2.0)
    cap = 8 * n + n
    heap_d = np.empty(cap, np.float64)
    heap_i = np.empty(cap, np.int64)
    size = 0
    done = np.zeros(n, np.bool_)
    flat = dist.reshape(n)
    for i in range(n):
        if flat[i] < np.inf:
            size = _push(heap_d, heap_i, size, flat[i], i)
    while size > 0:
        d, u = heap_d[0], heap_i[0]
        size -= 1
        if size > 0:                    # pop: the last entry sifts down from the root
            heap_d[0], heap_i[0] = heap_d[size], heap_i[size]
            k = 0
            while True:
                a = 2 * k + 1
                if a >= size:
                    break
                b = a + 1
                m = b if b < size and heap_d[b] < heap_d[a] else a
                if heap_d[k] <= heap_d[m]:
                    break
                heap_d[m], heap_d[k] = heap_d[k], heap_d[m]
                heap_i[m], heap_i[k] = heap_i[k], heap_i[m]
                k = m
        if done[u] or d > flat[u]:
            continue
        done[u] = True
        r, c = u // w, u % w
        for j in range(8):
            rr, cc = r + _DR[j], c + _DC[j]
            if rr < 0 or rr >= h or cc < 0 or cc >= w:
                continue
            own = cost[rr, cc]
            if not own < np.inf:
                continue
            v = rr * w + cc
            if done[v]:
                continue
            step = diag if _DR[j] != 0 and _DC[j] != 0 else 1.0
            nd = d + step * own
            if nd < flat[v]:
                flat[v] = nd
                size = _push(heap_d, heap_i, size, nd, v)
