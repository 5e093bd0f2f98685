"""numba kernels behind :mod:`.stereo` (imported lazily: importing numba takes ~0.3 s).

Every kernel is serial and ``nogil``: it processes tasks ``t0 .. t1 - 1`` (horizontal
bands of rows) of a frame, and :mod:`.stereo` spreads the tasks over its own threads
(numba's ``parallel=True`` would add ~2.5 s of compile time per kernel). Per-band buffers
stay small (never a cost volume); float32, taps unrolled with mirror taps summed first.
The exact matching kernel is explicit LLVM vector code (8 disparities of one pixel per
vector, ``_wta_band``), the others numba loops over x that LLVM vectorises. Borders are
reflected with the edge pixel repeated (abc|cba), as ``cv2.BORDER_REFLECT``.

``cache=True``: the compiled code is stored beside this file (``__pycache__``), or, when
that directory is not writable (a read-only site-packages), in numba's user-wide cache
directory (~/.cache/numba); ``NUMBA_CACHE_DIR`` overrides both, and :mod:`.stereo`
falls back to a per-user temporary directory when nothing else is writable.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core.extending import intrinsic

#: the unrolled matching kernel handles windows up to this radius (window 19)
UNROLLED_RADIUS = 9
#: windows up to this radius (window 9, e.g. the blind-view check's half-resolution
#: stereo) run a variant without the zero-padded taps' terms (the same map)
SHORT_RADIUS = 4
#: row stride (floats) of the unrolled kernel's cost buffer: a compile-time constant, so
#: that the vertical pass addresses its 20 rows as one pointer plus constant offsets (20
#: row pointers do not fit in the registers); not a multiple of 4 KiB (cache sets)
COST_STRIDE = 4096 + 16
#: widest image the unrolled kernels take (a padded row must fit in one stride)
UNROLLED_MAX_WIDTH = COST_STRIDE - 2 * UNROLLED_RADIUS
#: the unrolled enhancement kernel takes LoG kernels up to this radius (sigma <= 2.1)
ENHANCE_RADIUS = 8


@njit(cache=True, nogil=True, inline="always")
def _reflect(i: int, n: int) -> int:
    """Index i of a row of n mirrored abc|cba (any i: the mirror repeats with period 2n)."""
    if 0 <= i < n:
        return i
    m = i % (2 * n)
    return m if m < n else 2 * n - 1 - m


@njit(cache=True, nogil=True)
def _pad_indices(r: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Columns that the r reflected pixels left of 0 and right of n - 1 copy (abc|cba)."""
    lpad = np.empty(r, np.int64)
    rpad = np.empty(r, np.int64)
    for j in range(r):
        lpad[j] = _reflect(-1 - j, n)
        rpad[j] = _reflect(n + j, n)
    return lpad, rpad


# --------------------------------------------------------------------------- enhancement


@njit(cache=True, nogil=True, fastmath={"contract"})
def _enhance_band(
    gray: np.ndarray, g: np.ndarray, g2: np.ndarray, y0: int, y1: int, out: np.ndarray,
    buf: np.ndarray
) -> None:
    """Rows y0..y1 of: gray with the zero crossings of LoG(gray) set to 255.

    LoG = (g2 along x, g along y) + (g along x, g2 along y), with g, g2 (symmetric)
    zero-padded to radius 8, width <= ``UNROLLED_MAX_WIDTH``; taps unrolled, mirror taps
    summed first. A pixel is an edge when the sign (> 0 or not) of its response differs
    from its right or its lower neighbour.
    """
    h, w = gray.shape
    rk = 8
    s = COST_STRIDE
    g0 = g[8]
    g1 = g[9]
    g2_ = g[10]
    g3 = g[11]
    g4 = g[12]
    g5 = g[13]
    g6 = g[14]
    g7 = g[15]
    g8 = g[16]
    e0 = g2[8]
    e1 = g2[9]
    e2 = g2[10]
    e3 = g2[11]
    e4 = g2[12]
    e5 = g2[13]
    e6 = g2[14]
    e7 = g2[15]
    e8 = g2[16]
    nr = y1 - y0 + 1  # one more row for the lower neighbour
    nr2 = nr + (nr & 1)  # the vertical pass makes two rows at a time
    ext = nr2 + 2 * rk
    row = np.empty(w + 2 * rk, np.float32)
    lpad, rpad = _pad_indices(rk, w)
    a = buf[: ext * s]  # g2 along x, row i at a[i * s]
    c = buf[ext * s : 2 * ext * s]  # g along x
    ta = buf[2 * ext * s : 2 * ext * s + w]  # two rows of the first vertical sums
    tb = buf[(2 * ext + 1) * s : (2 * ext + 1) * s + w]
    for i in range(ext):
        ys = _reflect(y0 - rk + i, h)
        src = gray[ys]
        for x in range(w):
            row[rk + x] = np.float32(src[x])
        for j in range(rk):
            row[rk - 1 - j] = row[rk + lpad[j]]
            row[rk + w + j] = row[rk + rpad[j]]
        ai = a[i * s : i * s + w]
        ci = c[i * s : i * s + w]
        for x in range(w):
            p0 = row[x + 8]
            p1 = row[x + 7] + row[x + 9]
            p2 = row[x + 6] + row[x + 10]
            p3 = row[x + 5] + row[x + 11]
            p4 = row[x + 4] + row[x + 12]
            p5 = row[x + 3] + row[x + 13]
            p6 = row[x + 2] + row[x + 14]
            p7 = row[x + 1] + row[x + 15]
            p8 = row[x] + row[x + 16]
            ai[x] = (e0 * p0 + e1 * p1 + e2 * p2 + e3 * p3 + e4 * p4) + (
                e5 * p5 + e6 * p6 + e7 * p7 + e8 * p8)
            ci[x] = (g0 * p0 + g1 * p1 + g2_ * p2 + g3 * p3 + g4 * p4) + (
                g5 * p5 + g6 * p6 + g7 * p7 + g8 * p8)
    # the vertical pass, two output rows at a time (18 + 18 loads for two outputs instead
    # of 34 + 34), its two sums in two loops so that each loop's 9 weights stay in
    # registers; each sum's operations are those of the one-row loop before (same bits)
    pos = np.empty((nr2, w), np.uint8)
    for yy in range(0, nr2, 2):
        av = a[yy * s :]  # rows yy .. yy + 17 at av[x + k * s]
        for x in range(w):
            ra = g0 * av[x + 8 * s] + g1 * (av[x + 7 * s] + av[x + 9 * s])
            ra += g2_ * (av[x + 6 * s] + av[x + 10 * s])
            ra += g3 * (av[x + 5 * s] + av[x + 11 * s])
            ra += g4 * (av[x + 4 * s] + av[x + 12 * s])
            ra += g5 * (av[x + 3 * s] + av[x + 13 * s])
            ra += g6 * (av[x + 2 * s] + av[x + 14 * s])
            ra += g7 * (av[x + 1 * s] + av[x + 15 * s])
            ra += g8 * (av[x] + av[x + 16 * s])
            sa = g0 * av[x + 9 * s] + g1 * (av[x + 8 * s] + av[x + 10 * s])
            sa += g2_ * (av[x + 7 * s] + av[x + 11 * s])
            sa += g3 * (av[x + 6 * s] + av[x + 12 * s])
            sa += g4 * (av[x + 5 * s] + av[x + 13 * s])
            sa += g5 * (av[x + 4 * s] + av[x + 14 * s])
            sa += g6 * (av[x + 3 * s] + av[x + 15 * s])
            sa += g7 * (av[x + 2 * s] + av[x + 16 * s])
            sa += g8 * (av[x + 1 * s] + av[x + 17 * s])
            ta[x] = ra
            tb[x] = sa
        cv = c[yy * s :]
        p = pos[yy]
        q = pos[yy + 1]
        for x in range(w):
            rc = e0 * cv[x + 8 * s] + e1 * (cv[x + 7 * s] + cv[x + 9 * s])
            rc += e2 * (cv[x + 6 * s] + cv[x + 10 * s])
            rc += e3 * (cv[x + 5 * s] + cv[x + 11 * s])
            rc += e4 * (cv[x + 4 * s] + cv[x + 12 * s])
            rc += e5 * (cv[x + 3 * s] + cv[x + 13 * s])
            rc += e6 * (cv[x + 2 * s] + cv[x + 14 * s])
            rc += e7 * (cv[x + 1 * s] + cv[x + 15 * s])
            rc += e8 * (cv[x] + cv[x + 16 * s])
            sc = e0 * cv[x + 9 * s] + e1 * (cv[x + 8 * s] + cv[x + 10 * s])
            sc += e2 * (cv[x + 7 * s] + cv[x + 11 * s])
            sc += e3 * (cv[x + 6 * s] + cv[x + 12 * s])
            sc += e4 * (cv[x + 5 * s] + cv[x + 13 * s])
            sc += e5 * (cv[x + 4 * s] + cv[x + 14 * s])
            sc += e6 * (cv[x + 3 * s] + cv[x + 15 * s])
            sc += e7 * (cv[x + 2 * s] + cv[x + 16 * s])
            sc += e8 * (cv[x + 1 * s] + cv[x + 17 * s])
            p[x] = np.uint8(ta[x] + rc > 0.0)
            q[x] = np.uint8(tb[x] + sc > 0.0)
    _mark_edges(gray, pos, y0, y1, out)


@njit(cache=True, nogil=True)
def _mark_edges(gray: np.ndarray, pos: np.ndarray, y0: int, y1: int, out: np.ndarray) -> None:
    """out rows y0..y1-1: 255 where pos (0/1, uint8) differs from its right or lower
    neighbour, else gray. Branch-free (xor, or, max) so that the loops vectorise."""
    h, w = gray.shape
    for yy in range(y1 - y0):
        y = y0 + yy
        p = pos[yy]
        q = pos[yy + 1]
        src = gray[y]
        dst = out[y]
        if y + 1 < h:
            for x in range(w - 1):
                e = (p[x] ^ p[x + 1]) | (p[x] ^ q[x])
                dst[x] = max(src[x], np.uint8(e * 255))
            e = p[w - 1] ^ q[w - 1]
            dst[w - 1] = max(src[w - 1], np.uint8(e * 255))
        else:
            for x in range(w - 1):
                e = p[x] ^ p[x + 1]
                dst[x] = max(src[x], np.uint8(e * 255))
            dst[w - 1] = src[w - 1]


@njit(cache=True, nogil=True, fastmath={"contract"})
def _enhance_band_generic(
    gray: np.ndarray, g: np.ndarray, g2: np.ndarray, y0: int, y1: int, out: np.ndarray,
) -> None:
    """``_enhance_band`` for any kernel radius and width (tap loops not unrolled)."""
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
    pos = np.empty((nr, w), np.uint8)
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
            p[x] = np.uint8(resp[x] > 0.0)
    _mark_edges(gray, pos, y0, y1, out)


@njit(cache=True, nogil=True)
def log_enhance_tasks(
    left: np.ndarray, right: np.ndarray, g: np.ndarray, g2: np.ndarray, nbands: int,
    out_left: np.ndarray, out_right: np.ndarray, buf: np.ndarray, t0: int, t1: int
) -> None:
    """Tasks t0..t1-1 of enhancing a pair: task t < nbands is band t of ``left``, task
    nbands + b is band b of ``right`` (``_enhance_band``: g, g2 of radius 8). One image:
    pass it as both and run tasks 0..nbands-1 only. ``buf``: the calling thread's buffer
    (:func:`enhance_scratch_floats`), kept by the caller from frame to frame."""
    h = left.shape[0]
    band = (h + nbands - 1) // nbands
    for t in range(t0, t1):
        b = t % nbands
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            if t < nbands:
                _enhance_band(left, g, g2, y0, y1, out_left, buf)
            else:
                _enhance_band(right, g, g2, y0, y1, out_right, buf)


@njit(cache=True, nogil=True)
def log_enhance_generic_tasks(
    left: np.ndarray, right: np.ndarray, g: np.ndarray, g2: np.ndarray, nbands: int,
    out_left: np.ndarray, out_right: np.ndarray, t0: int, t1: int
) -> None:
    """``log_enhance_tasks`` for any radius and width (``_enhance_band_generic``)."""
    h = left.shape[0]
    band = (h + nbands - 1) // nbands
    for t in range(t0, t1):
        b = t % nbands
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            if t < nbands:
                _enhance_band_generic(left, g, g2, y0, y1, out_left)
            else:
                _enhance_band_generic(right, g, g2, y0, y1, out_right)


# --------------------------------------------------------------------------- helpers


@njit(cache=True, nogil=True, inline="always")
def _round16(n: int) -> int:
    return (n + 15) // 16 * 16


def _vector_loop(builder: ir.IRBuilder, count: ir.Value, inits: list[ir.Value],
                 body: Callable[[ir.Value, list[ir.Value]], list[ir.Value]],
                 name: str) -> list[ir.Value]:
    """Emit ``for i in range(count): carried = body(i, carried)``; returns the carried
    values after the loop (``inits`` when count <= 0)."""
    i64 = ir.IntType(64)
    pre = builder.block
    loop = builder.append_basic_block(f"{name}.loop")
    done = builder.append_basic_block(f"{name}.done")
    builder.cbranch(builder.icmp_signed(">", count, ir.Constant(i64, 0)), loop, done)
    builder.position_at_end(loop)
    i = builder.phi(i64)
    carried = [builder.phi(v.type) for v in inits]
    i.add_incoming(ir.Constant(i64, 0), pre)
    for phi, init in zip(carried, inits, strict=True):
        phi.add_incoming(init, pre)
    new = body(i, list(carried))
    end = builder.block
    i1 = builder.add(i, ir.Constant(i64, 1))
    i.add_incoming(i1, end)
    for phi, value in zip(carried, new, strict=True):
        phi.add_incoming(value, end)
    builder.cbranch(builder.icmp_signed("<", i1, count), loop, done)
    builder.position_at_end(done)
    results = []
    for init, value in zip(inits, new, strict=True):
        res = builder.phi(init.type)
        res.add_incoming(init, pre)
        res.add_incoming(value, end)
        results.append(res)
    return results


def _splat(builder: ir.IRBuilder, x: ir.Value, n: int) -> ir.Value:
    vec = ir.VectorType(x.type, n)
    v = builder.insert_element(ir.Constant(vec, ir.Undefined), x, ir.Constant(ir.IntType(32), 0))
    return builder.shuffle_vector(v, ir.Constant(vec, ir.Undefined),
                                  ir.Constant(ir.VectorType(ir.IntType(32), n), [0] * n))


def _vec_at(builder: ir.IRBuilder, base: ir.Value, offset: ir.Value, vec: ir.Type) -> ir.Value:
    """Pointer to a vector at element ``offset`` of ``base`` (unaligned)."""
    return builder.bitcast(builder.gep(base, [offset]), vec.as_pointer())


def _smin(builder: ir.IRBuilder, a: ir.Value, b: ir.Value) -> ir.Value:
    return builder.select(builder.icmp_signed("<", a, b), a, b)


# --------------------------------------------------------------------------- matching

#: disparities per vector of the exact matching kernel (one AVX2 register of float32)
WTA_LANES = 8
#: stages of the exact matching kernel (``_wta_band``'s ``stages`` mask): the pair's float
#: rows, the costs, the vertical pass, the horizontal pass with the winner update, the
#: map's uint8 output
STAGE_ROWS, STAGE_COSTS, STAGE_VERTICAL, STAGE_HORIZONTAL, STAGE_OUTPUT = 1, 2, 4, 8, 16
STAGE_ALL = 31
#: with the stages: every column chunk's work done on the same columns, so that its data
#: stays in the caches (each stage's rate without the traffic between stages; no map)
STAGE_IN_L1 = 32
#: pixels per column chunk of the exact matching kernel: a chunk's cost rows (the band's
#: rows plus 18 margin rows, ``WTA_LANES`` disparities per pixel) stay in L1 while the
#: vertical pass reads them (16: 0.95-0.98 x the CPU time of 32-pixel chunks, 0.85 x of 64,
#: on this Zen 3); at least 9, as a chunk's horizontal pass reads the next chunk's first 9
WTA_CHUNK = 16


def _vec_ptr(b: ir.IRBuilder, base: ir.Value, off: ir.Value) -> ir.Value:
    return b.bitcast(b.gep(base, [off]), ir.VectorType(ir.FloatType(), WTA_LANES).as_pointer())


def _vload(b: ir.IRBuilder, base: ir.Value, off: ir.Value, align: int = 4) -> ir.Value:
    """The ``WTA_LANES`` floats at element ``off`` of ``base`` (no alignment assumed: the
    buffers are aligned for speed, not for correctness)."""
    return b.load(_vec_ptr(b, base, off), align=align)


def _vstore(b: ir.IRBuilder, v: ir.Value, base: ir.Value, off: ir.Value) -> None:
    b.store(v, _vec_ptr(b, base, off), align=4)


def _i64(n: int) -> ir.Constant:
    return ir.Constant(ir.IntType(64), n)


def _vfn(module: ir.Module, name: str, nargs: int) -> ir.Function:
    vec = ir.VectorType(ir.FloatType(), WTA_LANES)
    fn = module.globals.get(name)
    if fn is None:
        fn = ir.Function(module, ir.FunctionType(vec, [vec] * nargs), name)
    return fn


def _wta_weights(b: ir.IRBuilder, context: Any, arr_type: Any, arr: ir.Value) -> list[ir.Value]:
    """wts[9:19] (the symmetric 19-tap weights' centre and right half) splatted."""
    base = context.make_array(arr_type)(context, b, arr).data
    return [_splat(b, b.load(b.gep(base, [_i64(9 + k)]), align=4), WTA_LANES)
            for k in range(10)]


class _Taps:
    """Loads of taps 0..19 of two neighbouring outputs (A: taps 0..18, B: 1..19), each
    loaded once, and the weighted sums in exactly the float operations of the kernel
    before the disparity-lane layout (``fma(wa, xa, wb * xb)`` where that kernel's source
    read ``wa * xa + wb * xb``, as LLVM contracted it; checked in its assembly)."""

    def __init__(self, b: ir.IRBuilder, w: list[ir.Value],
                 load: Callable[[int], ir.Value]) -> None:
        self.b, self.w, self.load = b, w, load
        self.fma = _vfn(b.module, f"llvm.fma.v{WTA_LANES}f32", 3)
        self.taps: dict[int, ir.Value] = {}

    def t(self, k: int) -> ir.Value:
        if k not in self.taps:
            self.taps[k] = self.load(k)
        return self.taps[k]

    def pair(self, i: int, j: int) -> ir.Value:
        return self.b.fadd(self.t(i), self.t(j))

    def first(self, wa: int, xa: ir.Value, wb: int, xb: ir.Value) -> ir.Value:
        """``w[wa] * xa + w[wb] * xb``: the first product fused, the second rounded."""
        return self.b.call(self.fma, [self.w[wa], xa, self.b.fmul(self.w[wb], xb)])

    def then(self, wk: int, x: ir.Value, acc: ir.Value) -> ir.Value:
        """``acc += w[wk] * x``."""
        return self.b.call(self.fma, [self.w[wk], x, acc])

    def vertical(self) -> tuple[ir.Value, ir.Value]:
        """Both outputs of the vertical pass: s = w0 c9 + w2 (c7 + c11), += w4 (c5 + c13),
        w6, w8; t = w1 (c8 + c10) + w3 (c6 + c12), += w5, w7, w9; s + t (taps of A; B's are
        one further). Emitted along the chains that share loads (each tap used by both
        outputs right after its load), so that no register spills."""
        t, p, f, n = self.t, self.pair, self.first, self.then
        b_t = self.pair(9, 11)
        a_s = f(0, t(9), 2, p(7, 11))
        b_t = f(1, b_t, 3, p(7, 13))
        a_s = n(4, p(5, 13), a_s)
        b_t = n(5, p(5, 15), b_t)
        a_s = n(6, p(3, 15), a_s)
        b_t = n(7, p(3, 17), b_t)
        a_s = n(8, p(1, 17), a_s)
        b_t = n(9, p(1, 19), b_t)
        a_t = self.pair(8, 10)
        b_s = f(0, t(10), 2, p(8, 12))
        a_t = f(1, a_t, 3, p(6, 12))
        b_s = n(4, p(6, 14), b_s)
        a_t = n(5, p(4, 14), a_t)
        b_s = n(6, p(4, 16), b_s)
        a_t = n(7, p(2, 16), a_t)
        b_s = n(8, p(2, 18), b_s)
        a_t = n(9, p(0, 18), a_t)
        return self.b.fadd(a_s, a_t), self.b.fadd(b_s, b_t)

    def horizontal(self) -> tuple[ir.Value, ir.Value]:
        """Both outputs of the horizontal pass: p = w0 v9 + w1 (v8 + v10), += w2 (v7 + v11),
        w3 (v6 + v12); r = w4 (v5 + v13) + w5 (v4 + v14), += w6 .. w9; p + r."""
        t, p, f, n = self.t, self.pair, self.first, self.then
        a_p = f(0, t(9), 1, p(8, 10))
        b_p = f(0, t(10), 1, p(9, 11))
        a_p = n(2, p(7, 11), a_p)
        b_p = n(2, p(8, 12), b_p)
        a_p = n(3, p(6, 12), a_p)
        b_p = n(3, p(7, 13), b_p)
        a_r = f(4, p(5, 13), 5, p(4, 14))
        b_r = f(4, p(6, 14), 5, p(5, 15))
        b_r = n(6, p(4, 16), b_r)
        a_r = n(6, p(3, 15), a_r)
        b_r = n(7, p(3, 17), b_r)
        a_r = n(7, p(2, 16), a_r)
        b_r = n(8, p(2, 18), b_r)
        a_r = n(8, p(1, 17), a_r)
        b_r = n(9, p(1, 19), b_r)
        a_r = n(9, p(0, 18), a_r)
        return self.b.fadd(a_p, a_r), self.b.fadd(b_p, b_r)


@intrinsic
def _wta_costs(typingctx: object, buf: Any, lf: object, rr: object, co: object, nrows: object,
               lstride: object, rstride: object, x0: object, trunc: object) -> object:
    """Cost rows of one chunk: for rows i < nrows and chunk pixels j < ``WTA_CHUNK``,
    ``buf[co + (i WTA_CHUNK + j) WTA_LANES + k] = min(|L - R|, trunc)`` with L =
    ``buf[lf + i lstride + x0 + j]`` and R = ``buf[rr + i rstride - x0 - j + k]`` (the
    right row reversed, so that the lanes' right pixels x - d are one contiguous run)."""
    sig = types.void(buf, types.int64, types.int64, types.int64, types.int64, types.int64,
                     types.int64, types.int64, types.float32)

    def codegen(context: Any, b: ir.IRBuilder, signature: Any, args: Any) -> Any:
        buf_, lf_, rr_, co_, nrows_, ls_, rs_, x0_, t_ = args
        base = context.make_array(signature.args[0])(context, b, buf_).data
        fabs = _vfn(b.module, f"llvm.fabs.v{WTA_LANES}f32", 1)
        tv = _splat(b, t_, WTA_LANES)

        def row(i: ir.Value, carried: list[ir.Value]) -> list[ir.Value]:
            lrow = b.add(b.add(lf_, b.mul(i, ls_)), x0_)
            rrow = b.sub(b.add(rr_, b.mul(i, rs_)), x0_)
            crow = b.add(co_, b.mul(i, _i64(WTA_CHUNK * WTA_LANES)))
            for j in range(WTA_CHUNK):
                lv = _splat(b, b.load(b.gep(base, [b.add(lrow, _i64(j))]), align=4), WTA_LANES)
                e = b.call(fabs, [b.fsub(lv, _vload(b, base, b.sub(rrow, _i64(j))))])
                _vstore(b, b.select(b.fcmp_ordered("<", e, tv), e, tv), base,
                        b.add(crow, _i64(j * WTA_LANES)))
            return carried

        _vector_loop(b, nrows_, [], row, "wtac.row")
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _wta_vertical(typingctx: object, buf: Any, wts: Any, co: object, vo: object,
                  vstride: object, npairs: object, xo: object) -> object:
    """The vertical pass of one chunk, two output rows per pass (``_Taps.vertical``): rows
    2p and 2p + 1 of the chunk's cost rows (``_wta_costs``) to element ``xo`` of the
    vertical rows ``buf[vo + (2p) vstride ..]`` and ``buf[vo + (2p + 1) vstride ..]``."""
    sig = types.void(buf, wts, types.int64, types.int64, types.int64, types.int64, types.int64)

    def codegen(context: Any, b: ir.IRBuilder, signature: Any, args: Any) -> Any:
        buf_, wts_, co_, vo_, vs_, np_, xo_ = args
        base = context.make_array(signature.args[0])(context, b, buf_).data
        w = _wta_weights(b, context, signature.args[1], wts_)
        rs = WTA_CHUNK * WTA_LANES

        def pair(p: ir.Value, carried: list[ir.Value]) -> list[ir.Value]:
            cbase = b.add(co_, b.mul(p, _i64(2 * rs)))
            vrow = b.add(b.add(vo_, b.mul(b.mul(p, _i64(2)), vs_)), xo_)

            def col(j: ir.Value, cc: list[ir.Value]) -> list[ir.Value]:
                cj = b.add(cbase, b.mul(j, _i64(WTA_LANES)))
                va, vb = _Taps(b, w, lambda k: _vload(b, base, b.add(cj, _i64(k * rs)))
                               ).vertical()
                vj = b.add(vrow, b.mul(j, _i64(WTA_LANES)))
                _vstore(b, va, base, vj)
                _vstore(b, vb, base, b.add(vj, vs_))
                return cc

            _vector_loop(b, _i64(WTA_CHUNK), [], col, "wtav.col")
            return carried

        _vector_loop(b, np_, [], pair, "wtav.pair")
        return context.get_dummy_value()

    return sig, codegen


def _transpose8(b: ir.IRBuilder, rows: list[ir.Value]) -> list[ir.Value]:
    """The 8 x 8 transpose of 8 vectors of 8 floats (unpack, shuffle, 128-bit permute)."""
    def shuf(x: ir.Value, y: ir.Value, mask: list[int]) -> ir.Value:
        return b.shuffle_vector(x, y, ir.Constant(ir.VectorType(ir.IntType(32), 8), mask))

    t = []
    for k in range(4):
        t += [shuf(rows[2 * k], rows[2 * k + 1], [0, 8, 1, 9, 4, 12, 5, 13]),
              shuf(rows[2 * k], rows[2 * k + 1], [2, 10, 3, 11, 6, 14, 7, 15])]
    m0, m1 = [0, 1, 8, 9, 4, 5, 12, 13], [2, 3, 10, 11, 6, 7, 14, 15]
    s = [[shuf(t[4 * h], t[4 * h + 2], m0), shuf(t[4 * h], t[4 * h + 2], m1),
          shuf(t[4 * h + 1], t[4 * h + 3], m0), shuf(t[4 * h + 1], t[4 * h + 3], m1)]
         for h in range(2)]
    lo, hi = [0, 1, 2, 3, 8, 9, 10, 11], [4, 5, 6, 7, 12, 13, 14, 15]
    return ([shuf(s[0][k], s[1][k], lo) for k in range(4)]
            + [shuf(s[0][k], s[1][k], hi) for k in range(4)])


@intrinsic
def _wta_horizontal(typingctx: object, buf: Any, wts: Any, vo: object, vstride: object,
                    bo: object, ao: object, bstride: object, nrows: object, x0: object,
                    ngroups: object, dt: object, nvalid: object, ho: object) -> object:
    """The horizontal pass and the winner update of pixels x0 .. x0 + 8 ngroups - 1 of
    rows 0 .. nrows - 1: every pixel's ``WTA_LANES`` sums (``_Taps.horizontal``, two
    pixels per pass, taps at the vertical row's elements (x + t) ``WTA_LANES``) to the rows
    of ``WTA_CHUNK`` pixels at ``ho``, then per 8 pixels an 8 x 8 transpose (disparities
    to pixels) and
    for each of the first ``nvalid`` disparities k: where its sum < the running minimum
    ``buf[bo + ..]`` (strict: ties keep the smaller d), the minimum and its disparity
    ``buf[ao + ..]`` (a float, from the table ``buf[dt + k WTA_LANES ..]``) are replaced."""
    sig = types.void(buf, wts, *([types.int64] * 11))

    def codegen(context: Any, b: ir.IRBuilder, signature: Any, args: Any) -> Any:
        buf_, wts_, vo_, vs_, bo_, ao_, bs_, nr_, x0_, ng_, dt_, nv_, ho_ = args
        base = context.make_array(signature.args[0])(context, b, buf_).data
        w = _wta_weights(b, context, signature.args[1], wts_)
        valid = [b.icmp_signed(">", nv_, _i64(k)) for k in range(WTA_LANES)]
        lanes = _i64(WTA_LANES)

        hs = _i64(WTA_CHUNK * WTA_LANES)

        def sums(y: ir.Value, carried: list[ir.Value]) -> list[ir.Value]:
            vx = b.add(b.add(vo_, b.mul(y, vs_)), b.mul(x0_, lanes))
            hy = b.add(ho_, b.mul(y, hs))

            def two(j: ir.Value, cc: list[ir.Value]) -> list[ir.Value]:
                vj = b.add(vx, b.mul(j, _i64(2 * WTA_LANES)))
                oa, ob = _Taps(b, w, lambda t: _vload(b, base, b.add(vj, _i64(t * WTA_LANES)))
                               ).horizontal()
                hj = b.add(hy, b.mul(j, _i64(2 * WTA_LANES)))
                _vstore(b, oa, base, hj)
                _vstore(b, ob, base, b.add(hj, lanes))
                return cc

            _vector_loop(b, b.mul(ng_, _i64(4)), [], two, "wtah.px")
            return carried

        # all rows' sums first, then all rows' winner updates: in one loop the weights
        # stayed live through the updates and were spilled and reloaded in the sums
        _vector_loop(b, nr_, [], sums, "wtah.sums")

        def winners(y: ir.Value, carried: list[ir.Value]) -> list[ir.Value]:
            brow = b.add(bo_, b.mul(y, bs_))
            arow = b.add(ao_, b.mul(y, bs_))
            hy = b.add(ho_, b.mul(y, hs))

            def group(g: ir.Value, full: bool) -> None:
                xg = b.add(x0_, b.mul(g, _i64(8)))
                hg = b.add(hy, b.mul(g, _i64(8 * WTA_LANES)))
                cols = _transpose8(b, [_vload(b, base, b.add(hg, _i64(j * WTA_LANES)))
                                       for j in range(8)])
                pb, pa = b.add(brow, xg), b.add(arow, xg)
                best, arg = _vload(b, base, pb), _vload(b, base, pa)
                for k in range(WTA_LANES):
                    lt = b.fcmp_ordered("<", cols[k], best)
                    nb = b.select(lt, cols[k], best)
                    na = b.select(lt, _vload(b, base, b.add(dt_, _i64(k * WTA_LANES))), arg)
                    best = nb if full else b.select(valid[k], nb, best)
                    arg = na if full else b.select(valid[k], na, arg)
                _vstore(b, best, base, pb)
                _vstore(b, arg, base, pa)

            def every_lane(g: ir.Value, cc: list[ir.Value]) -> list[ir.Value]:
                group(g, True)
                return cc

            def valid_lanes(g: ir.Value, cc: list[ir.Value]) -> list[ir.Value]:
                group(g, False)
                return cc

            with b.if_else(b.icmp_signed("==", nv_, lanes)) as (every, some):
                with every:
                    _vector_loop(b, ng_, [], every_lane, "wtah.all")
                with some:
                    _vector_loop(b, ng_, [], valid_lanes, "wtah.some")
            return carried

        _vector_loop(b, nr_, [], winners, "wtah.rows")
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True)
def _wta_layout(bh: int, w: int, ndisp: int) -> tuple[int, ...]:
    """Strides and element offsets of ``_wta_band``'s buffer for a band of bh rows."""
    npairs = (bh + 1) // 2
    ext = 2 * npairs + 2 * UNROLLED_RADIUS
    nch = (w + WTA_CHUNK - 1) // WTA_CHUNK
    wc = nch * WTA_CHUNK
    lstride = _round16(wc)
    rstride = _round16(WTA_CHUNK + w + ndisp + WTA_LANES)
    vstride = _round16((wc + 2 * UNROLLED_RADIUS + 1) * WTA_LANES)
    bstride = _round16(w)
    vo = _round16(ext * WTA_CHUNK * WTA_LANES)  # the chunk's cost rows start at 0
    lf = _round16(vo + 2 * npairs * vstride)
    rr = _round16(lf + ext * lstride)
    bo = _round16(rr + ext * rstride)
    ao = _round16(bo + bh * bstride)
    ho = _round16(ao + bh * bstride)
    dt = ho + bh * WTA_CHUNK * WTA_LANES
    end = dt + WTA_LANES * WTA_LANES
    return (npairs, ext, nch, lstride, rstride, vstride, bstride, vo, lf, rr, bo, ao, ho, dt,
            end)


@intrinsic
def _copy_column(typingctx: object, buf: Any, dst: object, src: object, stride: object,
                 nrows: object) -> object:
    """``buf[dst + y stride ..][:WTA_LANES] = buf[src + y stride ..][:WTA_LANES]`` for
    y < nrows, one vector load and store each (numba's element loop did not vectorise)."""
    sig = types.void(buf, types.int64, types.int64, types.int64, types.int64)

    def codegen(context: Any, b: ir.IRBuilder, signature: Any, args: Any) -> Any:
        buf_, dst_, src_, stride_, nrows_ = args
        base = context.make_array(signature.args[0])(context, b, buf_).data

        def row(y: ir.Value, carried: list[ir.Value]) -> list[ir.Value]:
            off = b.mul(y, stride_)
            _vstore(b, _vload(b, base, b.add(src_, off)), base, b.add(dst_, off))
            return carried

        _vector_loop(b, nrows_, [], row, "copycol")
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True)
def _reflect_ends(buf: np.ndarray, vo: int, vstride: int, nrows: int, w: int, left: bool,
                  right: bool) -> None:
    """Pixels -1 .. -9 (``left``) and w .. w + 8 (``right``) of the vertical rows at
    ``buf[vo + y vstride ..]`` (pixel x at element (x + 9) ``WTA_LANES``), copied from
    the pixels they reflect (abc|cba)."""
    r = UNROLLED_RADIUS
    lanes = WTA_LANES
    # one call site in _wta_band for both ends: with two, LLVM inlined two copies of the
    # vector loop and _wta_band's compile took twice as long
    for j in range(2 * r):
        if (j < r and not left) or (j >= r and not right):
            continue
        x = -1 - j if j < r else w + j - r
        _copy_column(buf, vo + (r + x) * lanes, vo + (r + _reflect(x, w)) * lanes, vstride,  # type: ignore[call-arg]  # numba intrinsic
                     nrows)


@njit(cache=True, nogil=True)
def _wta_band(
    left: np.ndarray, right: np.ndarray, ndisp: int, wts: np.ndarray, trunc: float, y0: int,
    y1: int, out: np.ndarray, buf: np.ndarray, stages: int
) -> None:
    """Rows y0..y1-1 of the WTA disparity, window radius <= 9 (weights zero-padded to 19).

    ``wts``: 19 symmetric float32 weights (only wts[9:] are read). Disparities in the
    vector lanes: per block of ``WTA_LANES`` disparities d0 .. d0 + 7 and per chunk of
    ``WTA_CHUNK`` pixels, the chunk's costs (the band's rows plus 9 margin rows on each
    side, one more below for an odd row count; ``_wta_costs``), the vertical pass
    (``_wta_vertical``) into vertical rows of the whole band width, reflected at the row
    ends (abc|cba), and the previous chunk's horizontal pass with the winner update
    (``_wta_horizontal``: strict <, ties keep the smaller d; d0 in ascending order). Every
    tap is an aligned load of 8 disparities of one pixel, each loaded once for two outputs.

    The operations and their order for every output are those of the kernel before this
    layout (its source's sums as LLVM contracted them: ``_Taps``), so the map and every
    pixel's winning sum are the same, bit for bit. Work whose result is known is skipped
    as there: the chunks whose every window, for every disparity of the block, holds only
    truncated costs (x + 9 < d0) cannot win (every float operation here is monotonic, so
    such a sum is never below another window's). The disparities go to ``out`` (uint8:
    D <= 256) at the end of the band.

    ``stages``: ``STAGE_ALL`` for the map; other masks run only some stages (``STAGE_*``),
    for timing each one (``roofline.stage_profile``); the map is then meaningless.
    """
    h, w = left.shape
    r = UNROLLED_RADIUS
    lanes = WTA_LANES
    chunk = WTA_CHUNK
    bh = y1 - y0
    (npairs, ext, nch, lstride, rstride, vstride, bstride, vo, lf, rr, bo, ao, ho, dt,
     _) = _wta_layout(bh, w, ndisp)
    fixed = (stages & STAGE_IN_L1) != 0  # every chunk on the same columns (profiling)
    for i in range(ext if stages & STAGE_ROWS else 0):  # float rows: left as is, right
        # reversed (x - d < 0: huge)
        ys = _reflect(y0 - r + i, h)
        lrow = buf[lf + i * lstride : lf + (i + 1) * lstride]
        src = left[ys]
        for x in range(w):
            lrow[x] = np.float32(src[x])
        lrow[w:] = 0.0
        rrow = buf[rr + i * rstride : rr + (i + 1) * rstride]
        src = right[ys]
        rrow[:chunk] = 0.0
        for x in range(w):
            rrow[chunk + x] = np.float32(src[w - 1 - x])
        rrow[chunk + w :] = np.float32(1e30)
    buf[bo : bo + bh * bstride] = np.inf
    buf[ao : ao + bh * bstride] = 0.0
    for d0 in range(0, ndisp, lanes):
        nvalid = min(lanes, ndisp - d0)
        for k in range(lanes):
            buf[dt + k * lanes : dt + (k + 1) * lanes] = np.float32(d0 + k)
        rbase = rr + chunk + w - 1 + d0
        # chunks before hc hold only windows of truncated costs for every lane (x + 9 <
        # d0): no disparity of the block can win there, so their horizontal pass is
        # skipped, and their vertical pass too where no later chunk's horizontal reads it
        hc = max(0, d0 - r) // chunk
        for c in range(max(0, hc - 1), nch):
            x0 = chunk if fixed else c * chunk
            if stages & STAGE_COSTS:
                _wta_costs(buf, lf, rbase, 0, ext, lstride, rstride, x0, trunc)  # type: ignore[call-arg]  # numba intrinsic
            if stages & STAGE_VERTICAL:
                _wta_vertical(buf, wts, 0, vo, vstride, npairs, (x0 + r) * lanes)  # type: ignore[call-arg]  # numba intrinsic
                if c == 0 or c == nch - 1:  # pixels -1 .. -9 and w .. w + 8 of every
                    # vertical row, reflected (abc|cba), before any pass reads them
                    _reflect_ends(buf, vo, vstride, bh, w, c == 0, c == nch - 1)
            if c > hc and stages & STAGE_HORIZONTAL:
                _wta_horizontal(buf, wts, vo, vstride, bo, ao, bstride, bh, x0 if fixed  # type: ignore[call-arg]  # numba intrinsic
                                else x0 - chunk, chunk // 8, dt, nvalid, ho)
        xl = chunk if fixed else (nch - 1) * chunk
        if stages & STAGE_HORIZONTAL:
            _wta_horizontal(buf, wts, vo, vstride, bo, ao, bstride, bh, xl,  # type: ignore[call-arg]  # numba intrinsic
                            (w - (nch - 1) * chunk + 7) // 8, dt, nvalid, ho)
    for yy in range(bh if stages & STAGE_OUTPUT else 0):
        arg = buf[ao + yy * bstride : ao + yy * bstride + w]
        dst = out[y0 + yy]
        for x in range(w):
            dst[x] = np.uint8(arg[x])


@njit(cache=True, nogil=True, fastmath={"contract"})
def _wta_band_r4(
    left: np.ndarray, right: np.ndarray, ndisp: int, wts: np.ndarray, trunc: float, y0: int,
    y1: int, out: np.ndarray, buf: np.ndarray
) -> None:
    """``_wta_band``'s map for window radius <= 4 (``wts`` zero-padded to 19 as there,
    so wts[14:] are 0): the same operations in the same order without the terms of the
    zero weights (each of which adds an exact 0.0), so the same map with about half the
    arithmetic, in the layout before ``_wta_band``'s (pixels in the vector lanes, one
    disparity at a time: per disparity the band's cost rows with 9 margin rows on each
    side, a vertical pass computing two output rows from 10 loads, and a horizontal pass
    with the running min/argmin on the reflected-padded row). The running minimum and its
    disparity (as a float) are updated by unconditional loads and stores of selected
    values (``best = a if a < best else best`` compiles to masked stores, much slower);
    the ``+ 0.0`` (exact for these non-negative sums) keeps the compiler from recognising
    the unchanged value. Columns x < d hold only truncated costs, so their vertical sum is
    one constant, and the windows of columns x < d - 9 (all truncated) are skipped, as
    they cannot win. Loops start on columns that are multiples of 16 (aligned loads).
    """
    h, w = left.shape
    r = 9
    s = COST_STRIDE
    w0 = wts[9]
    w1 = wts[10]
    w2 = wts[11]
    w3 = wts[12]
    w4 = wts[13]
    bh = y1 - y0
    npairs = (bh + 1) // 2
    ext = 2 * npairs + 2 * r
    cost = buf[: ext * s]
    # two vertical rows, padded by r on each side: shifted so that their columns start
    # on a multiple of 16 floats, as the cost rows do (aligned stores)
    vrow = buf[ext * s + 16 - r : (ext + 2) * s + 16 - r]
    lpad, rpad = _pad_indices(r, w)
    best = buf[(ext + 3) * s : (ext + 3) * s + bh * w].reshape((bh, w))
    argf = buf[(ext + 3) * s + bh * w : (ext + 3) * s + 2 * bh * w].reshape((bh, w))
    argf[:] = 0.0  # the running argmin, as floats
    best[:] = np.inf
    # the vertical pass on a column of truncated costs, with the pass's own operations
    t = trunc
    sa = w0 * t + w2 * (t + t)
    sb = w1 * (t + t) + w3 * (t + t)
    sa += w4 * (t + t)
    vt = sa + sb
    for d in range(min(ndisp, w)):
        df = np.float32(d)
        n = w - d
        xv = d - d % 16  # first column of the vertical pass
        nv = w - xv
        hx = max(0, d - r)
        hx -= hx % 16  # first column where d can win
        fx = max(0, hx - r)  # first column the horizontal pass reads
        m = w - hx
        for i in range(ext):
            ys = _reflect(y0 - r + i, h)
            ct = cost[i * s + xv : i * s + d]
            for x in range(ct.size):
                ct[x] = trunc
            cd = cost[i * s + d : i * s + w]
            ld = left[ys, d:]
            rd = right[ys, :n]
            for x in range(n):
                e = abs(np.float32(ld[x]) - np.float32(rd[x]))
                cd[x] = min(e, trunc)
        for p in range(npairs):
            yy = 2 * p
            c = cost[yy * s + xv :]  # rows yy .. yy + 19 at c[x + k * s]
            va = vrow[r + xv : r + w]
            vb = vrow[s + r + xv : s + r + w]
            for x in range(nv):
                q = c[x + 10 * s]
                sa = w0 * c[x + 9 * s] + w2 * (c[x + 7 * s] + c[x + 11 * s])
                sb = w1 * (c[x + 8 * s] + q) + w3 * (c[x + 6 * s] + c[x + 12 * s])
                sa += w4 * (c[x + 5 * s] + c[x + 13 * s])
                ta = w0 * q + w2 * (c[x + 8 * s] + c[x + 12 * s])
                tb = w1 * (c[x + 9 * s] + c[x + 11 * s]) + w3 * (c[x + 7 * s] + c[x + 13 * s])
                ta += w4 * (c[x + 6 * s] + c[x + 14 * s])
                va[x] = sa + sb
                vb[x] = ta + tb
            for k in range(min(2, bh - yy)):
                v = vrow[k * s :]
                vtr = v[r + fx : r + xv]
                for x in range(vtr.size):
                    vtr[x] = vt
                for j in range(r):
                    v[r - 1 - j] = v[r + lpad[j]]
                    v[r + w + j] = v[r + rpad[j]]
                v = v[hx:]
                bst = best[yy + k, hx:]
                af = argf[yy + k, hx:]
                for x in range(m):
                    pa = w0 * v[x + 9] + w1 * (v[x + 8] + v[x + 10])
                    pa += w2 * (v[x + 7] + v[x + 11])
                    pa += w3 * (v[x + 6] + v[x + 12])
                    rb = w4 * (v[x + 5] + v[x + 13])
                    a = pa + rb
                    b = bst[x]
                    o = af[x]
                    lt = a < b
                    bst[x] = (a if lt else b) + np.float32(0.0)
                    af[x] = (df if lt else o) + np.float32(0.0)
    for yy in range(bh):
        src = argf[yy]
        dst = out[y0 + yy]
        for x in range(w):
            dst[x] = np.uint8(src[x])


@njit(cache=True, nogil=True)
def wta_r4_tasks(
    left: np.ndarray, right: np.ndarray, ndisp: int, wts: np.ndarray, trunc: float, nbands: int,
    out: np.ndarray, buf: np.ndarray, t0: int, t1: int
) -> None:
    """``wta_tasks`` for window radius <= 4 (``_wta_band_r4``: the same map, cheaper)."""
    h = left.shape[0]
    band = (h + nbands - 1) // nbands
    for b in range(t0, t1):
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            _wta_band_r4(left, right, ndisp, wts, trunc, y0, y1, out, buf)


def wta_scratch_floats(band_rows: int, width: int, ndisp: int) -> int:
    """Floats of one band's ``wta_tasks`` or ``wta_r4_tasks`` scratch buffer (cost rows,
    vertical rows, the float rows of the pair, the running minimum and its disparity)."""
    ext = 2 * ((band_rows + 1) // 2) + 2 * UNROLLED_RADIUS
    r4 = (ext + 3) * COST_STRIDE + 2 * band_rows * width
    return max(r4, int(_wta_layout(band_rows, width, ndisp)[-1]))


def enhance_scratch_floats(band_rows: int) -> int:
    """Floats of one task's ``log_enhance_tasks`` scratch buffer."""
    return (2 * (band_rows + 2 + 2 * ENHANCE_RADIUS) + 2) * COST_STRIDE


@njit(cache=True, nogil=True)
def wta_tasks(
    left: np.ndarray, right: np.ndarray, ndisp: int, wts: np.ndarray, trunc: float, nbands: int,
    out: np.ndarray, buf: np.ndarray, t0: int, t1: int
) -> None:
    """Bands t0..t1-1 (of nbands) of the WTA disparity map, radius <= 9, width <=
    ``UNROLLED_MAX_WIDTH`` (``_wta_band``). ``buf``: the calling thread's buffer
    (:func:`wta_scratch_floats`, 64-byte aligned: every vector load of the kernel is
    aligned), kept by the caller from frame to frame, so that no frame maps fresh memory
    (page faults)."""
    h = left.shape[0]
    band = (h + nbands - 1) // nbands
    for b in range(t0, t1):
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            _wta_band(left, right, ndisp, wts, trunc, y0, y1, out, buf, STAGE_ALL)


@njit(cache=True, nogil=True)
def wta_stage_tasks(
    left: np.ndarray, right: np.ndarray, ndisp: int, wts: np.ndarray, trunc: float, nbands: int,
    out: np.ndarray, stages: int, buf: np.ndarray, t0: int, t1: int
) -> None:
    """``wta_tasks`` running only the ``stages`` (``STAGE_*``) of every band, for timing
    them: ``stages = STAGE_ALL`` gives the map, any other mask a meaningless one."""
    h = left.shape[0]
    band = (h + nbands - 1) // nbands
    for b in range(t0, t1):
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            _wta_band(left, right, ndisp, wts, trunc, y0, y1, out, buf, stages)


@njit(cache=True, nogil=True, fastmath={"contract"})
def _wta_generic_band(
    left: np.ndarray, right: np.ndarray, ndisp: int, wts: np.ndarray, trunc: float, y0: int,
    y1: int, out: np.ndarray
) -> None:
    """Same as ``_wta_band`` for any window and width (tap loops not unrolled: slower)."""
    h, w = left.shape
    r = wts.shape[0] // 2
    nk = 2 * r + 1
    bh = y1 - y0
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


@njit(cache=True, nogil=True)
def wta_generic_tasks(
    left: np.ndarray, right: np.ndarray, ndisp: int, wts: np.ndarray, trunc: float, nbands: int,
    out: np.ndarray, t0: int, t1: int
) -> None:
    """Bands t0..t1-1 of ``_wta_generic_band``."""
    h = left.shape[0]
    band = (h + nbands - 1) // nbands
    for b in range(t0, t1):
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            _wta_generic_band(left, right, ndisp, wts, trunc, y0, y1, out)


# --------------------------------------------------------------------------- machine peak

#: independent accumulator chains of the peak kernel (FMA latency 4-5 cycles x 2 pipes:
#: 10 chains keep both busy; 12 leave registers spare on AVX2's 16 and NEON's 32)
PEAK_CHAINS = 12
#: float32 lanes per vector of the peak kernel: one AVX2 register (two NEON registers)
PEAK_LANES = 8


@intrinsic
def _fma_chains(typingctx: object, n: object, m: object) -> object:
    """``PEAK_CHAINS`` vectors of ``PEAK_LANES`` float32, each ``x = fma(x, m, c)`` ``n``
    times, summed to one float32: registers only (no load or store in the loop), so the
    loop runs at the machine's FMA issue rate. Emitted as LLVM vector FMAs, because the
    compiler does not vectorise independent scalar chains."""
    sig = types.float32(types.int64, types.float32)

    def codegen(context: object, builder: ir.IRBuilder, signature: object,
                args: tuple[ir.Value, ir.Value]) -> ir.Value:
        n_, m_ = args
        f32, i32, i64 = ir.FloatType(), ir.IntType(32), ir.IntType(64)
        vec = ir.VectorType(f32, PEAK_LANES)
        module = builder.module
        name = f"llvm.fma.v{PEAK_LANES}f32"
        fma = module.globals.get(name) or ir.Function(
            module, ir.FunctionType(vec, [vec, vec, vec]), name)

        def splat(x: ir.Value) -> ir.Value:
            v = ir.Constant(vec, ir.Undefined)
            for k in range(PEAK_LANES):
                v = builder.insert_element(v, x, ir.Constant(i32, k))
            return v

        mv = splat(m_)
        cv = splat(ir.Constant(f32, 1e-3))
        inits = [splat(ir.Constant(f32, 1.0 + 0.01 * k)) for k in range(PEAK_CHAINS)]
        pre = builder.block
        loop = builder.append_basic_block("peak.loop")
        done = builder.append_basic_block("peak.done")
        builder.cbranch(builder.icmp_signed(">", n_, ir.Constant(i64, 0)), loop, done)
        builder.position_at_end(loop)
        i = builder.phi(i64)
        accs = [builder.phi(vec) for _ in range(PEAK_CHAINS)]
        i.add_incoming(ir.Constant(i64, 0), pre)
        for acc, init in zip(accs, inits, strict=True):
            acc.add_incoming(init, pre)
        new = [builder.call(fma, [acc, mv, cv]) for acc in accs]
        i1 = builder.add(i, ir.Constant(i64, 1))
        for acc, value in zip(accs, new, strict=True):
            acc.add_incoming(value, loop)
        i.add_incoming(i1, loop)
        builder.cbranch(builder.icmp_signed("<", i1, n_), loop, done)
        builder.position_at_end(done)
        results = [builder.phi(vec) for _ in range(PEAK_CHAINS)]
        for res, init, value in zip(results, inits, new, strict=True):
            res.add_incoming(init, pre)
            res.add_incoming(value, loop)
        total = results[0]
        for res in results[1:]:
            total = builder.fadd(total, res)
        out = builder.extract_element(total, ir.Constant(i32, 0))
        for k in range(1, PEAK_LANES):
            out = builder.fadd(out, builder.extract_element(total, ir.Constant(i32, k)))
        return out

    return sig, codegen


@njit(cache=True, nogil=True)
def peak_fma_tasks(n: int, m: float, out: np.ndarray, t0: int, t1: int) -> None:
    """Tasks t0..t1-1 of the peak measurement: each runs ``n`` iterations of
    ``PEAK_CHAINS x PEAK_LANES`` float32 FMAs and stores its sum in ``out[t]``."""
    for t in range(t0, t1):
        out[t] = _fma_chains(n, np.float32(m))  # type: ignore[call-arg]  # numba intrinsic


# --------------------------------------------------------------------------- fast path

#: the fast path's costs are this multiple of the truncated absolute difference: whole
#: numbers (5 x the paper's 10.2 = 51), so every sum below is exact in integers
FAST_COST_SCALE = 5
#: the fast path's vertical sums are int16 and its first horizontal box uint16: the
#: numba kernel takes (top cost) x box^3 up to this (51 x 10^3 for the paper's window)
FAST_MAX_BOX_SUM = 65535
#: padding of the right rows where x - d < 0: any left value minus it exceeds every top
_FAST_PAD = -4000
#: int16 lanes per vector in the fast kernel's loops (one AVX2 register; D is padded up
#: to a multiple of it, the extra disparities computed and never chosen)
FAST_LANES = 16
#: added to the keys of the padding disparities (d >= D) so that they never win
_FAST_NEVER = 1 << 30


@intrinsic
def _fast_vertical_row(typingctx: object, buf: Any, lo: Any, ro: Any, tn: object,
                       tp: object, w: object, ndp: object, top: object) -> object:
    """One row of the vertical triangle recurrence, for every column x < w and every
    disparity lane: ``buf[tn + x ndp + k] = 2 buf[tp + x ndp + k] - buf[tn + x ndp + k]
    + c0 - 2 c1 + c2`` with ``cj = min(|buf[lo[j] + x] - buf[ro[j] + x + k]|, top)``
    (int16; ``lo``, ``ro``: UniTuples of 3 element offsets into ``buf``, the cost rows n,
    n - box and n - 2 box). Emitted as explicit 16-lane vector loops: numba's own loops
    re-check at every x whether the rows overlap, which cost as much as the work."""
    sig = types.void(buf, lo, ro, types.int64, types.int64, types.int64, types.int64,
                     types.int16)

    def codegen(context: Any, builder: ir.IRBuilder, signature: Any, args: Any) -> Any:
        b_, lo_, ro_, tn_, tp_, w_, ndp_, top_ = args
        base = context.make_array(signature.args[0])(context, builder, b_).data
        i16, i64 = ir.IntType(16), ir.IntType(64)
        vec = ir.VectorType(i16, FAST_LANES)
        los = [builder.extract_value(lo_, j) for j in range(3)]
        ros = [builder.extract_value(ro_, j) for j in range(3)]
        topv = _splat(builder, top_, FAST_LANES)
        zero = ir.Constant(vec, None)
        one = _splat(builder, ir.Constant(i16, 1), FAST_LANES)
        nvec = builder.sdiv(ndp_, ir.Constant(i64, FAST_LANES))

        def column(x: ir.Value, carried: list[ir.Value]) -> list[ir.Value]:
            ls = [_splat(builder, builder.load(builder.gep(base, [builder.add(o, x)]),
                                               align=2), FAST_LANES) for o in los]
            toff = builder.mul(x, ndp_)

            def lanes(i: ir.Value, c: list[ir.Value]) -> list[ir.Value]:
                k = builder.mul(i, ir.Constant(i64, FAST_LANES))
                costs = []
                for lv, ro in zip(ls, ros, strict=True):
                    rv = builder.load(_vec_at(builder, base, builder.add(builder.add(ro, x), k),
                                              vec), align=2)
                    dv = builder.sub(lv, rv)
                    av = builder.select(builder.icmp_signed("<", dv, zero),
                                        builder.sub(zero, dv), dv)
                    costs.append(_smin(builder, av, topv))
                off = builder.add(toff, k)
                pn = _vec_at(builder, base, builder.add(tn_, off), vec)
                vn = builder.load(pn, align=2)
                vp = builder.load(_vec_at(builder, base, builder.add(tp_, off), vec), align=2)
                t = builder.sub(builder.shl(vp, one), vn)
                t = builder.add(t, builder.sub(costs[0], builder.shl(costs[1], one)))
                builder.store(builder.add(t, costs[2]), pn, align=2)
                return c

            _vector_loop(builder, nvec, [], lanes, "fastv.lanes")
            return carried

        _vector_loop(builder, w_, [], column, "fastv.x")
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _fast_horizontal_step(typingctx: object, buf: Any, keys: Any, run: object,
                          old: object, ta: object, tb: object, ndp: object) -> object:
    """One column of the horizontal boxes, every disparity lane k < ndp (element offsets
    into ``buf``, int16; ``keys`` int32): ``P = buf[run + k] + buf[ta + k] - buf[tb + k]``
    (the first box, uint16 wrapping), ``keys[k] += (P - buf[old + k]) << 8`` (the second
    box of the P of the last box columns, on the keys 256 x sum + d), ``buf[run + k] =
    buf[old + k] = P``; returns the minimum key. Explicit 16-lane vectors (see
    ``_fast_vertical_row``)."""
    sig = types.int32(buf, keys, types.int64, types.int64, types.int64, types.int64,
                      types.int64)

    def codegen(context: Any, builder: ir.IRBuilder, signature: Any, args: Any) -> ir.Value:
        b_, k_, run_, old_, ta_, tb_, ndp_ = args
        base = context.make_array(signature.args[0])(context, builder, b_).data
        kbase = context.make_array(signature.args[1])(context, builder, k_).data
        i16, i32, i64 = ir.IntType(16), ir.IntType(32), ir.IntType(64)
        vec = ir.VectorType(i16, FAST_LANES)
        vec32 = ir.VectorType(i32, FAST_LANES)
        eight = _splat(builder, ir.Constant(i32, 8), FAST_LANES)
        nvec = builder.sdiv(ndp_, ir.Constant(i64, FAST_LANES))
        big = _splat(builder, ir.Constant(i32, 2**31 - 1), FAST_LANES)

        def lanes(i: ir.Value, c: list[ir.Value]) -> list[ir.Value]:
            k = builder.mul(i, ir.Constant(i64, FAST_LANES))
            prun = _vec_at(builder, base, builder.add(run_, k), vec)
            pold = _vec_at(builder, base, builder.add(old_, k), vec)
            va = builder.load(_vec_at(builder, base, builder.add(ta_, k), vec), align=2)
            vb = builder.load(_vec_at(builder, base, builder.add(tb_, k), vec), align=2)
            p = builder.sub(builder.add(builder.load(prun, align=2), va), vb)
            o = builder.load(pold, align=2)
            builder.store(p, prun, align=2)
            builder.store(p, pold, align=2)
            dlt = builder.shl(builder.sub(builder.zext(p, vec32), builder.zext(o, vec32)), eight)
            pk = _vec_at(builder, kbase, k, vec32)
            key = builder.add(builder.load(pk, align=4), dlt)
            builder.store(key, pk, align=4)
            return [_smin(builder, c[0], key)]

        (acc,) = _vector_loop(builder, nvec, [big], lanes, "fasth.lanes")
        n = FAST_LANES
        while n > 1:  # a tree of halves: log2(lanes) shuffles and minima
            n //= 2
            half = ir.VectorType(i32, n)
            lo = builder.shuffle_vector(acc, acc, ir.Constant(ir.VectorType(i32, n),
                                                              list(range(n))))
            hi = builder.shuffle_vector(acc, acc, ir.Constant(ir.VectorType(i32, n),
                                                              list(range(n, 2 * n))))
            acc = _smin(builder, lo, hi)
            assert acc.type == half
        return builder.extract_element(acc, ir.Constant(i32, 0))

    return sig, codegen


@njit(cache=True, nogil=True)
def _fast_band(
    left: np.ndarray, right: np.ndarray, ndisp: int, box: int, top: int, y0: int, y1: int,
    out: np.ndarray, buf: np.ndarray
) -> None:
    """Rows y0..y1-1 of the fast WTA disparity: costs c = min(5 AD, top) (whole numbers;
    x - d < 0: top) aggregated by a (2 box - 1)^2 triangle, two boxes of ``box`` in each
    direction, borders reflected (abc|cba), ties to the smaller d.

    Disparity is the innermost, contiguous dimension, padded to Dp (a multiple of
    ``FAST_LANES``) in the order k = Dp-1-d, so the right pixels of one left pixel's
    costs are one contiguous run of a right row padded on the left (``_FAST_PAD``: the
    cost there is top). Down the rows the triangle is the recurrence T(n) = 2 T(n-1) -
    T(n-2) + c(n) - 2 c(n-box) + c(n-2 box) on int16 lanes (the costs of rows n-box and
    n-2 box are recomputed, cheaper than stored), state W x Dp per row; along each
    finished row (its ends reflected into margin columns) two running boxes, the first in
    uint16 lanes (wrapping: its values are < 2^16), the second in int32 lanes on keys
    256 x sum + d, so that the winner of a pixel is the minimum of its keys (equal sums:
    the smaller d). Every operation is exact (integer, modulo 2^16 or 2^32 where the
    final value fits), so the map equals the model ``stereo._disparity_fast_opencv`` bit
    for bit. ``buf``: :func:`fast_scratch_floats` float32 slots, carved into int16 here.
    """
    h, w = left.shape
    lanes = FAST_LANES
    ndp = (ndisp + lanes - 1) // lanes * lanes
    r = box - 1
    bh = y1 - y0
    ext = bh + 2 * r
    nring = 2 * box + 1  # cost-input rows kept: n, n - box, n - 2 box
    zs = nring  # an all-zero slot: the rows before the band's first
    wp = w + 2 * r  # a vertical row with r reflected margin columns each side
    rw = w + ndp - 1
    b16 = buf.view(np.int16)
    # element offsets into b16 of: the two last vertical rows (wp + 1 columns of ndp,
    # the last column zero: the columns before the first), the scaled left and padded
    # right rows (nring + 1 slots), the first box's last box columns, its running sum
    st_o = 0
    st_n = (wp + 1) * ndp
    l_o = _round16(st_o + 2 * st_n)
    r_o = _round16(l_o + (nring + 1) * w)
    ring_o = _round16(r_o + (nring + 1) * rw)
    run_o = _round16(ring_o + box * ndp)
    keys = b16[_round16(run_o + ndp) :].view(np.int32)[:ndp]
    b16[: 2 * st_n] = 0
    b16[l_o + zs * w : l_o + (zs + 1) * w] = 0
    b16[r_o + zs * rw : r_o + (zs + 1) * rw] = 0
    scale = np.int16(FAST_COST_SCALE)
    top16 = np.int16(top)
    pad = np.int16(_FAST_PAD)
    for n in range(ext):
        slot = n % nring
        ys = _reflect(y0 - r + n, h)
        lr = b16[l_o + slot * w : l_o + (slot + 1) * w]
        rr = b16[r_o + slot * rw : r_o + (slot + 1) * rw]
        src = left[ys]
        for x in range(w):
            lr[x] = np.int16(np.int16(src[x]) * scale)
        rp = rr[: ndp - 1]
        for j in range(ndp - 1):
            rp[j] = pad
        rd = rr[ndp - 1 :]
        src = right[ys]
        for x in range(w):
            rd[x] = np.int16(np.int16(src[x]) * scale)
        s1 = (n - box) % nring if n >= box else zs
        s2 = (n - 2 * box) % nring if n >= 2 * box else zs
        cur = n & 1  # holds T(n - 2), becomes T(n)
        tn = st_o + cur * st_n + r * ndp
        tp = st_o + (1 - cur) * st_n + r * ndp
        _fast_vertical_row(b16, (l_o + slot * w, l_o + s1 * w, l_o + s2 * w),
                           (r_o + slot * rw, r_o + s1 * rw, r_o + s2 * rw), tn, tp, w, ndp,
                           top16)  # type: ignore[call-arg]  # numba intrinsic
        if n < 2 * r:
            continue
        row = b16[st_o + cur * st_n : st_o + (cur + 1) * st_n].reshape((wp + 1, ndp))
        for j in range(r):  # reflect the row's ends into its margins
            row[r - 1 - j] = row[r + _reflect(-1 - j, w)]
            row[r + w + j] = row[r + _reflect(w + j, w)]
        orow = out[y0 + n - 2 * r]
        for k in range(ndp):
            d = ndp - 1 - k
            keys[k] = d if d < ndisp else d + _FAST_NEVER  # 256 x 0 + d
        b16[ring_o : ring_o + box * ndp] = 0
        b16[run_o : run_o + ndp] = 0
        j = 0  # ring slot j: the first box box columns ago, replaced by this one's
        base = st_o + cur * st_n
        for m in range(wp):
            ta = base + m * ndp
            tb = base + ((m - box) if m >= box else wp) * ndp
            best = _fast_horizontal_step(b16, keys, run_o, ring_o + j * ndp, ta, tb, ndp)
            if m >= 2 * r:
                orow[m - 2 * r] = np.uint8(best & 255)
            j += 1
            if j == box:
                j = 0


def fast_scratch_floats(width: int, ndisp: int, box: int) -> int:
    """float32 slots of one thread's ``fast_tasks`` buffer (int16 arrays inside)."""
    def r16(n: int) -> int:
        return (n + 15) // 16 * 16

    ndp = r16(ndisp)
    nring = 2 * box + 1
    wp = width + 2 * (box - 1)
    shorts = (r16(2 * (wp + 1) * ndp) + r16((nring + 1) * width)
              + r16((nring + 1) * (width + ndp - 1)) + r16(box * ndp) + r16(ndp) + 2 * ndp)
    return (shorts + 1) // 2 + 8


@njit(cache=True, nogil=True)
def fast_tasks(
    left: np.ndarray, right: np.ndarray, ndisp: int, box: int, top: int, nbands: int,
    out: np.ndarray, buf: np.ndarray, t0: int, t1: int
) -> None:
    """Bands t0..t1-1 (of nbands) of the fast WTA disparity (``_fast_band``); ``buf``: the
    calling thread's buffer (:func:`fast_scratch_floats`), kept from frame to frame."""
    h = left.shape[0]
    band = (h + nbands - 1) // nbands
    for b in range(t0, t1):
        y0 = b * band
        y1 = min(h, y0 + band)
        if y1 > y0:
            _fast_band(left, right, ndisp, box, top, y0, y1, out, buf)
