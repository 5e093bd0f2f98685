"""numba kernels behind ``common.stereo`` (imported lazily: importing numba takes ~0.3 s).

All kernels run in parallel over horizontal bands of rows (``prange``), keep per-band
buffers small (one band's cost rows for one disparity at a time, never a cost volume),
and use float32 with the inner loops over x so that LLVM vectorises them. Borders are
reflected with the edge pixel repeated (abc|cba), as ``cv2.BORDER_REFLECT``.

``cache=True``: the compiled code is stored beside this file (``__pycache__``), or, when
that directory is not writable (a read-only site-packages), in numba's user-wide cache
directory (~/.cache/numba); ``NUMBA_CACHE_DIR`` overrides both, and ``common.stereo``
falls back to a per-user temporary directory when nothing else is writable.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: the unrolled matching kernel handles windows up to this radius (window 19)
UNROLLED_RADIUS = 9


@njit(cache=True, nogil=True, inline="always")
def _reflect(i: int, n: int) -> int:
    """Index i of a row of n mirrored abc|cba (any i: the mirror repeats with period 2n)."""
    if 0 <= i < n:
        return i
    m = i % (2 * n)
    return m if m < n else 2 * n - 1 - m


@njit(cache=True, nogil=True)
def _pad_indices(r: int, n: int):
    """Columns that the r reflected pixels left of 0 and right of n - 1 copy (abc|cba)."""
    lpad = np.empty(r, np.int64)
    rpad = np.empty(r, np.int64)
    for j in range(r):
        lpad[j] = _reflect(-1 - j, n)
        rpad[j] = _reflect(n + j, n)
    return lpad, rpad


# --------------------------------------------------------------------------- enhancement


@njit(cache=True, nogil=True, fastmath={"contract"})
def _enhance_band(gray, g, g2, y0, y1, out):
    """Rows y0..y1 of: gray with the zero crossings of LoG(gray) set to 255.

    LoG = (g2 along x, g along y) + (g along x, g2 along y). A pixel is an edge when the
    sign (> 0 or not) of its response differs from its right or its lower neighbour.
    """
    h, w = gray.shape
    rk = g.shape[0] // 2
    nk = 2 * rk + 1
    nr = y1 - y0 + 1  # one more row for the lower neighbour
    ext = nr + 2 * rk
    row = np.empty(w + 2 * rk, np.float32)
    lpad, rpad = _pad_indices(rk, w)
    a = np.zeros((ext, w), np.float32)  # g2 along x
    c = np.zeros((ext, w), np.float32)  # g along x
    for i in range(ext):
        ys = _reflect(y0 - rk + i, h)
        src = gray[ys]
        for x in range(w):
            row[rk + x] = np.float32(src[x])
        for j in range(rk):
            row[rk - 1 - j] = row[rk + lpad[j]]
            row[rk + w + j] = row[rk + rpad[j]]
        ai = a[i]
        ci = c[i]
        for k in range(nk):
            g2k = g2[k]
            gk = g[k]
            rv = row[k : k + w]
            for x in range(w):
                ai[x] += g2k * rv[x]
                ci[x] += gk * rv[x]
    pos = np.empty((nr, w), np.bool_)
    resp = np.zeros(w, np.float32)
    for yy in range(nr):
        resp[:] = 0.0
        for k in range(nk):
            gk = g[k]
            g2k = g2[k]
            ak = a[yy + k]
            ck = c[yy + k]
            for x in range(w):
                resp[x] += gk * ak[x] + g2k * ck[x]
        p = pos[yy]
        for x in range(w):
            p[x] = resp[x] > 0.0
    for yy in range(y1 - y0):
        y = y0 + yy
        p = pos[yy]
        src = gray[y]
        dst = out[y]
        lower = y + 1 < h
        q = pos[yy + 1]
        for x in range(w):
            e = False
            if x + 1 < w:
                e = p[x] != p[x + 1]
            if lower:
                e = e or (p[x] != q[x])
            dst[x] = 255 if e else src[x]


@njit(cache=True, parallel=True, nogil=True)
def log_enhance(gray, g, g2, nbands, out):
    """out = gray with its LoG zero crossings set to 255 (see ``_enhance_band``)."""
    h = gray.shape[0]
    band = (h + nbands - 1) // nbands
    for b in prange(nbands):
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            _enhance_band(gray, g, g2, y0, y1, out)


@njit(cache=True, parallel=True, nogil=True)
def log_enhance_pair(left, right, g, g2, nbands, out_left, out_right):
    """``log_enhance`` of both images of a pair in one parallel region."""
    h = left.shape[0]
    band = (h + nbands - 1) // nbands
    for t in prange(2 * nbands):
        b = t % nbands
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            if t < nbands:
                _enhance_band(left, g, g2, y0, y1, out_left)
            else:
                _enhance_band(right, g, g2, y0, y1, out_right)


# --------------------------------------------------------------------------- matching


@njit(cache=True, nogil=True, inline="always")
def _cost_rows(left, right, d, trunc, y0, r, cost, nrows):
    """cost[i] = min(|L - R(x - d)|, trunc) of image row reflect(y0 - r + i); trunc where x < d."""
    h, w = left.shape
    n = w - d
    for i in range(nrows):
        ys = _reflect(y0 - r + i, h)
        c = cost[i]
        for x in range(d):
            c[x] = trunc
        cd = c[d:]
        ld = left[ys, d:]
        rd = right[ys, :n]
        for x in range(n):
            v = abs(np.float32(ld[x]) - np.float32(rd[x]))
            cd[x] = min(v, trunc)


@njit(cache=True, parallel=True, nogil=True, fastmath={"contract"})
def wta_unrolled(left, right, ndisp, wts, trunc, nbands, out):
    """WTA over Gaussian-aggregated truncated AD, window radius <= 9 (weights zero-padded to 19).

    ``wts``: 19 symmetric float32 weights (only wts[9:] are read).

    Per band and disparity: cost rows of the band plus 9 margin rows, then per output row
    a 19-tap vertical pass into a reflected-padded row, a 19-tap horizontal pass fused with
    the running min/argmin (strict <: ties keep the smaller d).
    """
    h, w = left.shape
    r = 9
    w0 = wts[9]
    w1 = wts[10]
    w2 = wts[11]
    w3 = wts[12]
    w4 = wts[13]
    w5 = wts[14]
    w6 = wts[15]
    w7 = wts[16]
    w8 = wts[17]
    w9 = wts[18]
    band = (h + nbands - 1) // nbands
    for b in prange(nbands):
        y0 = b * band
        y1 = min(h, y0 + band)
        bh = y1 - y0
        if bh <= 0:
            continue
        ext = bh + 2 * r
        cost = np.empty((ext, w), np.float32)
        vrow = np.empty(w + 2 * r, np.float32)
        vo = vrow[r : r + w]
        lpad, rpad = _pad_indices(r, w)
        best = np.empty((bh, w), np.float32)
        arg = np.zeros((bh, w), np.int32)
        best[:] = np.inf
        for d in range(ndisp):
            dd = np.int32(d)
            _cost_rows(left, right, d, trunc, y0, r, cost, ext)
            for yy in range(bh):
                c0 = cost[yy]
                c1 = cost[yy + 1]
                c2 = cost[yy + 2]
                c3 = cost[yy + 3]
                c4 = cost[yy + 4]
                c5 = cost[yy + 5]
                c6 = cost[yy + 6]
                c7 = cost[yy + 7]
                c8 = cost[yy + 8]
                c9 = cost[yy + 9]
                c10 = cost[yy + 10]
                c11 = cost[yy + 11]
                c12 = cost[yy + 12]
                c13 = cost[yy + 13]
                c14 = cost[yy + 14]
                c15 = cost[yy + 15]
                c16 = cost[yy + 16]
                c17 = cost[yy + 17]
                c18 = cost[yy + 18]
                for x in range(w):
                    sa = w0 * c9[x] + w2 * (c7[x] + c11[x])
                    sb = w1 * (c8[x] + c10[x]) + w3 * (c6[x] + c12[x])
                    sa += w4 * (c5[x] + c13[x])
                    sb += w5 * (c4[x] + c14[x])
                    sa += w6 * (c3[x] + c15[x])
                    sb += w7 * (c2[x] + c16[x])
                    sa += w8 * (c1[x] + c17[x])
                    sb += w9 * (c0[x] + c18[x])
                    vo[x] = sa + sb
                for j in range(r):
                    vrow[r - 1 - j] = vrow[r + lpad[j]]
                    vrow[r + w + j] = vrow[r + rpad[j]]
                h0 = vrow[0:w]
                h1 = vrow[1 : 1 + w]
                h2 = vrow[2 : 2 + w]
                h3 = vrow[3 : 3 + w]
                h4 = vrow[4 : 4 + w]
                h5 = vrow[5 : 5 + w]
                h6 = vrow[6 : 6 + w]
                h7 = vrow[7 : 7 + w]
                h8 = vrow[8 : 8 + w]
                h9 = vrow[9 : 9 + w]
                h10 = vrow[10 : 10 + w]
                h11 = vrow[11 : 11 + w]
                h12 = vrow[12 : 12 + w]
                h13 = vrow[13 : 13 + w]
                h14 = vrow[14 : 14 + w]
                h15 = vrow[15 : 15 + w]
                h16 = vrow[16 : 16 + w]
                h17 = vrow[17 : 17 + w]
                h18 = vrow[18 : 18 + w]
                bst = best[yy]
                ag = arg[yy]
                for x in range(w):
                    sa = w0 * h9[x] + w2 * (h7[x] + h11[x])
                    sb = w1 * (h8[x] + h10[x]) + w3 * (h6[x] + h12[x])
                    sa += w4 * (h5[x] + h13[x])
                    sb += w5 * (h4[x] + h14[x])
                    sa += w6 * (h3[x] + h15[x])
                    sb += w7 * (h2[x] + h16[x])
                    sa += w8 * (h1[x] + h17[x])
                    sb += w9 * (h0[x] + h18[x])
                    a = sa + sb
                    lt = a < bst[x]
                    bst[x] = a if lt else bst[x]
                    ag[x] = dd if lt else ag[x]
        for yy in range(bh):
            src = arg[yy]
            dst = out[y0 + yy]
            for x in range(w):
                dst[x] = np.uint8(src[x])


@njit(cache=True, parallel=True, nogil=True, fastmath={"contract"})
def wta_generic(left, right, ndisp, wts, trunc, nbands, out):
    """Same as ``wta_unrolled`` for any window (tap loops not unrolled: slower)."""
    h, w = left.shape
    r = wts.shape[0] // 2
    nk = 2 * r + 1
    band = (h + nbands - 1) // nbands
    for b in prange(nbands):
        y0 = b * band
        y1 = min(h, y0 + band)
        bh = y1 - y0
        if bh <= 0:
            continue
        ext = bh + 2 * r
        cost = np.empty((ext, w), np.float32)
        vrow = np.empty(w + 2 * r, np.float32)
        vo = vrow[r : r + w]
        lpad, rpad = _pad_indices(r, w)
        hrow = np.empty(w, np.float32)
        best = np.empty((bh, w), np.float32)
        arg = np.zeros((bh, w), np.int32)
        best[:] = np.inf
        for d in range(ndisp):
            for i in range(ext):
                ys = _reflect(y0 - r + i, h)
                c = cost[i]
                for x in range(d):
                    c[x] = trunc
                for x in range(d, w):
                    v = np.float32(abs(np.int32(left[ys, x]) - np.int32(right[ys, x - d])))
                    c[x] = min(v, trunc)
            for yy in range(bh):
                vo[:] = 0.0
                for k in range(nk):
                    wk = wts[k]
                    ck = cost[yy + k]
                    for x in range(w):
                        vo[x] += wk * ck[x]
                for j in range(r):
                    vrow[r - 1 - j] = vrow[r + lpad[j]]
                    vrow[r + w + j] = vrow[r + rpad[j]]
                hrow[:] = 0.0
                for k in range(nk):
                    wk = wts[k]
                    hk = vrow[k : k + w]
                    for x in range(w):
                        hrow[x] += wk * hk[x]
                bst = best[yy]
                ag = arg[yy]
                for x in range(w):
                    a = hrow[x]
                    lt = a < bst[x]
                    bst[x] = a if lt else bst[x]
                    ag[x] = d if lt else ag[x]
        for yy in range(bh):
            src = arg[yy]
            dst = out[y0 + yy]
            for x in range(w):
                dst[x] = np.uint8(src[x])
