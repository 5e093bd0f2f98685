"""Dense disparity from a rectified stereo pair (docs/method.md section 1).

LoG enhancement (zero crossings superimposed as 255), truncated absolute difference,
separable Gaussian aggregation over a ``window x window`` square, winner takes all.
The left image is the reference: left pixel (x, y) matches right pixel (x - d, y).

The work runs in numba kernels (``common/method/_kernels.py``): float32, row bands
spread over ``NUMBA_NUM_THREADS`` threads (default one per core; the kernels release the
GIL); per band and block of 8 disparities, the costs, vertical and horizontal sums of
one 16-pixel column chunk at a time (never a cost volume), with the disparities in the
vector lanes, and the running min/argmin updated by branch-free vector selects.
It equals the float64 reference of docs/method.md except at floating-point near-ties. The
first call in a process compiles the kernels (7-12 s of CPU) or loads them from
numba's cache (well under 1 s); services call ``warm_up`` before subscribing. Without numba an
OpenCV per-disparity loop gives the same maps, several times slower.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType
from typing import Any

import cv2
import numpy as np

from stereonav.common.method.errors import StereoError as StereoError
from stereonav.common.method.numba_import import import_kernels

log = logging.getLogger(__name__)

#: largest ``max_disparity`` accepted (the output is uint8)
MAX_DISPARITY_LIMIT = 256
#: ``StereoParams.precision`` values: the paper's aggregation, or the opt-in fast one
PRECISIONS = ("exact", "fast")


@dataclass(frozen=True)
class StereoParams:
    """Parameters of the stereo algorithm (defaults: the paper's).

    max_disparity: number of disparity levels D; the output holds 0 .. D-1.
    window: side of the square aggregation window (odd); Gaussian sigma = (window // 2) / 3.
    truncation: absolute differences are capped at ``truncation * 255``.
    log_sigma: sigma of the Laplacian of Gaussian used for the edge enhancement.
    enhance: superimpose the LoG zero crossings (as 255) before matching.
    precision: ``"exact"`` (the paper's Gaussian aggregation, equal to the float64
    reference) or ``"fast"``: the same enhancement and costs aggregated by a
    ``window x window`` triangle (two boxes of ``(window + 1) / 2`` per direction) in
    integer arithmetic, a different map at about a third of the exact path's time
    (docs/method.md section 1, docs/benchmarks.md).
    """

    max_disparity: int = 64
    window: int = 19
    truncation: float = 0.04
    log_sigma: float = 2.0
    enhance: bool = True
    precision: str = "exact"

    def __post_init__(self) -> None:
        validate_params(self)


def validate_params(params: StereoParams) -> None:
    """Raise ``ValueError`` naming the field to change when ``params`` is unusable."""
    d = params.max_disparity
    if isinstance(d, bool) or not isinstance(d, int | np.integer):
        raise StereoError(f"max_disparity must be an integer, got {d!r}")
    if not 1 <= d <= MAX_DISPARITY_LIMIT:
        raise StereoError(
            f"max_disparity must be between 1 and {MAX_DISPARITY_LIMIT}, got {d}"
        )
    w = params.window
    if isinstance(w, bool) or not isinstance(w, int | np.integer) or w < 3 or w % 2 == 0:
        raise StereoError(f"window must be an odd integer >= 3, got {w!r}")
    t = params.truncation
    if not isinstance(t, int | float | np.floating) or not 0.0 < float(t) <= 1.0:
        raise StereoError(f"truncation must be in (0, 1] (a share of 255), got {t!r}")
    s = params.log_sigma
    if not isinstance(s, int | float | np.floating) or not float(s) > 0.0 or s != s:
        raise StereoError(f"log_sigma must be > 0, got {s!r}")
    if not isinstance(params.precision, str) or params.precision not in PRECISIONS:
        raise StereoError(f"precision must be one of {', '.join(PRECISIONS)}, got "
                          f"{params.precision!r}")


# --------------------------------------------------------------------------- kernels


@lru_cache(maxsize=16)
def log_kernels(sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """The 1-D Gaussian ``g`` and its second derivative ``g2`` (radius round(4 sigma)).

    Same sampling as ``scipy.ndimage.gaussian_laplace(img, sigma, truncate=4)``.
    """
    radius = int(4.0 * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-0.5 * x * x / (sigma * sigma))
    g /= g.sum()
    g2 = g * (x * x - sigma * sigma) / sigma**4
    g.flags.writeable = False
    g2.flags.writeable = False
    return g, g2


@lru_cache(maxsize=16)
def aggregation_weights(window: int) -> np.ndarray:
    """1-D weights exp(-k^2 / (2 sigma^2)), k = -r..r, sigma = r / 3, normalised to sum 1."""
    r = window // 2
    sigma = r / 3.0
    k = np.arange(-r, r + 1, dtype=np.float64)
    w = np.exp(-(k * k) / (2.0 * sigma * sigma))
    w /= w.sum()
    w.flags.writeable = False
    return w


# --------------------------------------------------------------------------- input


def to_gray(image: np.ndarray, name: str = "image") -> np.ndarray:
    """A contiguous uint8 H x W view/copy of a uint8 grayscale or BGR image."""
    if not isinstance(image, np.ndarray):
        raise StereoError(f"{name} must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise StereoError(
            f"{name} must be uint8 (0..255), got {image.dtype}; convert it first, "
            "e.g. np.clip(img, 0, 255).astype(np.uint8)"
        )
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 2:
        gray = np.ascontiguousarray(image)
        # numba compiles one specialisation per array type, and a read-only array (such as
        # a np.frombuffer view of a bus payload) is another type: copy it, so every caller
        # runs the kernels that warm_up compiled or loaded, never a fresh compile.
        return gray if gray.flags.writeable else gray.copy()
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2GRAY)
    raise StereoError(
        f"{name} must be grayscale (H x W) or BGR (H x W x 3), got shape {image.shape}"
    )


def _check_pair(left: np.ndarray, right: np.ndarray, params: StereoParams) -> None:
    if not isinstance(params, StereoParams):
        raise StereoError(f"params must be a StereoParams, got {type(params).__name__}")
    for name, img in (("left", left), ("right", right)):
        if not isinstance(img, np.ndarray):
            raise StereoError(f"{name} must be a numpy array, got {type(img).__name__}")
    if left.shape != right.shape:
        raise StereoError(
            f"left and right must have the same shape, got {left.shape} and {right.shape}"
        )
    if left.ndim < 2:
        raise StereoError(f"images must be 2-D (H x W) or H x W x 3, got shape {left.shape}")
    h, w = left.shape[:2]
    need = params.max_disparity + params.window
    if w < need:
        raise StereoError(
            f"image is {w} px wide, narrower than max_disparity + window = {need}; "
            "use a smaller max_disparity or window, or a wider image"
        )
    if h < 1:
        raise StereoError("images are empty (0 rows)")


# --------------------------------------------------------------------------- algorithm

_KERNELS: object | None = None
_KERNELS_TRIED = False
#: serialises the first import and the frames (one frame at a time uses every thread)
_LOCK = threading.RLock()
_POOL: ThreadPoolExecutor | None = None
_POOL_SIZE = 0


def _forget_pool() -> None:  # a forked child has the pool object but not its threads
    global _POOL, _POOL_SIZE
    _POOL, _POOL_SIZE = None, 0


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def _kernels() -> Any:  # the module, or None
    """The numba kernels, imported (compiled or loaded from cache) on first use.

    None without numba: the slower OpenCV path runs instead. numba caches the compiled
    code beside the kernels module, else in the user cache dir (~/.cache/numba); when
    neither is writable, in a per-user temporary directory.
    """
    global _KERNELS, _KERNELS_TRIED
    if _KERNELS_TRIED:
        return _KERNELS
    with _LOCK:
        if not _KERNELS_TRIED:
            _KERNELS = _import_kernels()
            _KERNELS_TRIED = True
    return _KERNELS


def _import_kernels() -> Any:  # the module, or None
    return import_kernels("stereonav.common.method._kernels",
                          "using the slower OpenCV stereo path")


def _threads() -> int:
    """Threads for the kernels: ``NUMBA_NUM_THREADS`` (numba's default: one per core)."""
    from numba.core import config

    return max(1, int(config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


def _bands(height: int, rows: int | None = None) -> int:
    """Row bands for the kernels: a multiple of the thread count, about ``rows`` rows
    each (default ``BAND_ROWS``)."""
    threads = _threads()
    per_thread = max(1, round(height / (threads * (rows or BAND_ROWS))))
    return max(1, min(height, threads * per_thread))


def _run_tasks(kernel: Callable[..., None], ntasks: int, *args: object,
               scratch: np.ndarray | None = None) -> None:
    """``kernel(*args, t, t + 1)`` for every task t in 0..ntasks-1, on ``_threads()`` threads
    (with ``scratch``: ``kernel(*args, scratch[i], t, t + 1)`` on the i-th thread).

    The calling thread and pool threads take the next task until none is left (a thread
    slowed by other load on the machine takes fewer; the kernels are ``nogil``). Returns
    when all are done; re-raises the first error. Call with ``_LOCK`` held.
    """
    global _POOL, _POOL_SIZE
    threads = min(_threads(), ntasks)
    if scratch is not None:
        threads = min(threads, scratch.shape[0])
    if threads <= 1:
        kernel(*args, *(() if scratch is None else (scratch[0],)), 0, ntasks)
        return
    if _POOL is None or _POOL_SIZE < threads - 1:
        if _POOL is not None:
            _POOL.shutdown(wait=False)
        _POOL = ThreadPoolExecutor(threads - 1, thread_name_prefix="stereonav-stereo")
        _POOL_SIZE = threads - 1
    tasks = iter(range(ntasks))
    take = threading.Lock()

    def work(i: int) -> None:
        own = args if scratch is None else (*args, scratch[i])
        while True:
            with take:
                t = next(tasks, -1)
            if t < 0:
                return
            kernel(*own, t, t + 1)

    futures: list[Future[None]] = [_POOL.submit(work, i) for i in range(1, threads)]
    try:
        work(0)
    finally:
        for future in futures:
            future.result()


#: target rows per band of the enhancement kernel
BAND_ROWS = 64
#: target rows per band of the exact matching kernel (each band also computes the costs of
#: 18 margin rows): at 640 x 480 bands of 16-96 rows took the same CPU time within 3 %
#: (2026-12-20, Zen 3, the disparity-lane kernel)
WTA_BAND_ROWS = 32

#: the kernels' per-thread buffers, kept from frame to frame: allocating them per frame
#: maps fresh memory each time (thousands of page faults, milliseconds per frame)
_SCRATCH: dict[tuple[str, int, int], np.ndarray] = {}


#: alignment (bytes) of every thread's scratch buffer: one cache line, so that the
#: kernels' 32-byte loads at multiples of 8 floats never straddle two lines (numpy's
#: allocations are only 16-byte aligned: the exact path's vertical pass then took 1.5 x
#: as long on this Zen 3)
SCRATCH_ALIGN = 64


def _scratch(kind: str, floats: int) -> np.ndarray:
    """One float32 buffer of at least ``floats`` per kernel thread for ``kind``, each
    starting on a ``SCRATCH_ALIGN`` boundary; the last two sizes of each kind are kept.
    Call with ``_LOCK`` held."""
    key = (kind, _threads(), floats)
    buf = _SCRATCH.pop(key, None)
    if buf is None:
        per = SCRATCH_ALIGN // 4
        row = -(-floats // per) * per
        raw = np.empty(key[1] * row + per, np.float32)
        off = (-raw.ctypes.data % SCRATCH_ALIGN) // 4
        buf = raw[off : off + key[1] * row].reshape((key[1], row))
        same = [k for k in _SCRATCH if k[0] == kind]
        for old in same[:-1]:
            del _SCRATCH[old]
    _SCRATCH[key] = buf  # most recent last
    return buf


def enhance(gray: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    """LoG zero crossings (sign change to the right or below) set to 255 on ``gray``."""
    if not isinstance(gray, np.ndarray) or gray.ndim != 2 or gray.dtype != np.uint8:
        raise StereoError("enhance expects a uint8 H x W numpy array")
    if not float(sigma) > 0.0:
        raise StereoError(f"sigma must be > 0, got {sigma!r}")
    g, g2 = log_kernels(float(sigma))
    kernels = _kernels()
    gray = np.ascontiguousarray(gray)
    if kernels is not None:
        out = np.empty_like(gray)
        _enhance_numba(kernels, gray, gray, float(sigma), out, out, 1)
        return out
    return _enhance_opencv(gray, g, g2)


def _enhance_numba(kernels: ModuleType, left: np.ndarray, right: np.ndarray, sigma: float,
                   out_left: np.ndarray, out_right: np.ndarray, images: int) -> None:
    """Enhance ``left`` (images=1) or ``left`` and ``right`` (images=2) into the outs."""
    g, g2 = log_kernels(sigma)
    radius = g.size // 2
    bands = _bands(left.shape[0])
    if radius <= kernels.ENHANCE_RADIUS and left.shape[1] <= kernels.UNROLLED_MAX_WIDTH:
        off = kernels.ENHANCE_RADIUS - radius  # zero-padded to the unrolled 17 taps
        g32 = np.zeros(2 * kernels.ENHANCE_RADIUS + 1, np.float32)
        g2_32 = np.zeros_like(g32)
        g32[off : off + g.size] = g
        g2_32[off : off + g.size] = g2
        with _LOCK:
            band = -(-left.shape[0] // bands)
            scratch = _scratch("enhance", kernels.enhance_scratch_floats(band))
            _run_tasks(kernels.log_enhance_tasks, images * bands, left, right, g32, g2_32,
                       bands, out_left, out_right, scratch=scratch)
        return
    g32, g2_32 = g.astype(np.float32), g2.astype(np.float32)
    with _LOCK:
        _run_tasks(kernels.log_enhance_generic_tasks, images * bands, left, right, g32, g2_32,
                   bands, out_left, out_right)


def _enhance_opencv(gray: np.ndarray, g: np.ndarray, g2: np.ndarray) -> np.ndarray:
    src = gray.astype(np.float32)
    g, g2 = g.astype(np.float32), g2.astype(np.float32)
    resp: np.ndarray = cv2.sepFilter2D(src, cv2.CV_32F, g2, g, borderType=cv2.BORDER_REFLECT)
    resp += cv2.sepFilter2D(src, cv2.CV_32F, g, g2, borderType=cv2.BORDER_REFLECT)
    pos = resp > 0
    edge = np.zeros_like(pos)
    edge[:, :-1] = pos[:, :-1] != pos[:, 1:]
    edge[:-1, :] |= pos[:-1, :] != pos[1:, :]
    out = gray.copy()
    out[edge] = 255
    return out


def _disparity_opencv(left: np.ndarray, right: np.ndarray, params: StereoParams) -> np.ndarray:
    """Per-disparity loop with OpenCV (the fallback without numba; O(H W) memory)."""
    h, w = left.shape
    trunc = np.float32(params.truncation * 255.0)
    k = aggregation_weights(params.window).astype(np.float32)
    lf = left.astype(np.float32)
    rf = right.astype(np.float32)
    best = np.full((h, w), np.inf, np.float32)
    arg = np.zeros((h, w), np.uint8)
    cost = np.empty((h, w), np.float32)
    for d in range(params.max_disparity):
        cost[:, :d] = trunc
        cv2.absdiff(lf[:, d:], rf[:, : w - d], dst=cost[:, d:])
        np.minimum(cost, trunc, out=cost)
        agg = cv2.sepFilter2D(cost, cv2.CV_32F, k, k, borderType=cv2.BORDER_REFLECT)
        better = agg < best
        best[better] = agg[better]
        arg[better] = d
    return arg


def _disparity_numba(
    kernels: ModuleType, left: np.ndarray, right: np.ndarray, params: StereoParams,
    stages: int | None = None
) -> np.ndarray:
    """The exact map; with ``stages`` (a ``_kernels.STAGE_*`` mask, window 11-19 only),
    only those stages of the 19-tap kernel run, for timing them (a meaningless map)."""
    out = np.empty(left.shape, np.uint8)
    trunc = np.float32(params.truncation * 255.0)
    weights = aggregation_weights(params.window).astype(np.float32)
    r = params.window // 2
    bands = _bands(left.shape[0], WTA_BAND_ROWS)
    unrolled = r <= kernels.UNROLLED_RADIUS and left.shape[1] <= kernels.UNROLLED_MAX_WIDTH
    if stages is not None and (not unrolled or r <= kernels.SHORT_RADIUS):
        raise StereoError("stages are timed for the 19-tap kernel only (window 11 to 19, "
                          f"width <= {kernels.UNROLLED_MAX_WIDTH})")
    if unrolled:
        # zero-padded to the unrolled kernel's 19 taps
        padded = np.zeros(2 * kernels.UNROLLED_RADIUS + 1, np.float32)
        off = kernels.UNROLLED_RADIUS - r
        padded[off : off + weights.size] = weights
        with _LOCK:
            band = -(-left.shape[0] // bands)
            scratch = _scratch("wta", kernels.wta_scratch_floats(band, left.shape[1],
                                                                  params.max_disparity))
            args: tuple[object, ...] = (left, right, params.max_disparity, padded, trunc,
                                        bands, out)
            if stages is not None:
                _run_tasks(kernels.wta_stage_tasks, bands, *args, stages, scratch=scratch)
                return out
            task = kernels.wta_r4_tasks if r <= kernels.SHORT_RADIUS else kernels.wta_tasks
            _run_tasks(task, bands, *args, scratch=scratch)
        return out
    with _LOCK:
        _run_tasks(kernels.wta_generic_tasks, bands, left, right, params.max_disparity,
                   weights, trunc, bands, out)
    return out


@lru_cache(maxsize=16)
def triangle_weights(window: int) -> np.ndarray:
    """The fast path's 1-D aggregation: two boxes of (window + 1) / 2 convolved, the whole
    numbers 1, 2, .., (window + 1) / 2, .., 2, 1."""
    box = np.ones((window + 1) // 2)
    w = np.convolve(box, box)
    w.flags.writeable = False
    return w


#: the fast path's costs are this multiple of the truncated absolute difference (whole
#: numbers: 5 x the paper's 10.2 = 51); other truncations round the top to a whole number
FAST_COST_SCALE = 5


def fast_top(params: StereoParams) -> int:
    """The fast path's largest cost: ``FAST_COST_SCALE x truncation x 255``, rounded (>= 1)."""
    return max(1, round(FAST_COST_SCALE * params.truncation * 255.0))


def _disparity_fast_opencv(left: np.ndarray, right: np.ndarray,
                           params: StereoParams) -> np.ndarray:
    """The fast path with OpenCV: its model (whole-number costs and sums, the same borders
    and ties), used without numba and where the numba kernel's 16-bit sums would not
    hold (``window`` above 19 or a larger ``truncation``)."""
    h, w = left.shape
    top = np.float32(fast_top(params))
    k = triangle_weights(params.window).astype(np.float32)
    lf = left.astype(np.float32)
    rf = right.astype(np.float32)
    best = np.full((h, w), np.inf, np.float32)
    arg = np.zeros((h, w), np.uint8)
    cost = np.empty((h, w), np.float32)
    for d in range(min(params.max_disparity, w)):
        cost[:, :d] = top
        cv2.absdiff(lf[:, d:], rf[:, : w - d], dst=cost[:, d:])
        cost[:, d:] *= np.float32(FAST_COST_SCALE)
        np.minimum(cost, top, out=cost)
        agg = cv2.sepFilter2D(cost, cv2.CV_32F, k, k, borderType=cv2.BORDER_REFLECT)
        better = agg < best
        best[better] = agg[better]
        arg[better] = d
    return arg


#: target rows per band of the fast kernel: each band first runs 2 (box - 1) rows down
#: its vertical recurrence before its first output row, so bands are taller than the
#: exact path's
FAST_BAND_ROWS = 120


def _disparity_fast_numba(kernels: ModuleType, left: np.ndarray, right: np.ndarray,
                          params: StereoParams) -> np.ndarray:
    box = (params.window + 1) // 2
    top = fast_top(params)
    if top * box**3 > kernels.FAST_MAX_BOX_SUM:
        return _disparity_fast_opencv(left, right, params)
    h, w = left.shape
    out = np.empty((h, w), np.uint8)
    threads = _threads()
    bands = max(1, min(h, threads * max(1, round(h / (threads * FAST_BAND_ROWS)))))
    with _LOCK:
        scratch = _scratch("fast", kernels.fast_scratch_floats(w, params.max_disparity, box))
        _run_tasks(kernels.fast_tasks, bands, left, right, params.max_disparity, box, top,
                   bands, out, scratch=scratch)
    return out


def _match(kernels: ModuleType | None, left: np.ndarray, right: np.ndarray,
           params: StereoParams) -> np.ndarray:
    """Costs, aggregation and winner of an enhanced gray pair, by ``params.precision``."""
    if params.precision == "fast":
        if kernels is None:
            return _disparity_fast_opencv(left, right, params)
        return _disparity_fast_numba(kernels, left, right, params)
    if kernels is None:
        return _disparity_opencv(left, right, params)
    return _disparity_numba(kernels, left, right, params)


def compute_disparity(
    left: np.ndarray, right: np.ndarray, params: StereoParams = StereoParams()
) -> np.ndarray:
    """Disparity map (uint8 H x W, whole pixels 0 .. D-1) of a rectified pair.

    ``left`` and ``right``: uint8 grayscale (H x W) or BGR (H x W x 3), same shape; any
    strides. Raises ``ValueError`` for unusable input, saying what to change.
    """
    _check_pair(left, right, params)
    lg = to_gray(left, "left")
    rg = to_gray(right, "right")
    kernels = _kernels()
    if kernels is None:
        if params.enhance:
            g, g2 = log_kernels(float(params.log_sigma))
            lg, rg = _enhance_opencv(lg, g, g2), _enhance_opencv(rg, g, g2)
        return _match(None, lg, rg, params)
    if params.enhance:
        el, er = np.empty_like(lg), np.empty_like(rg)
        _enhance_numba(kernels, lg, rg, float(params.log_sigma), el, er, 2)
        lg, rg = el, er
    return _match(kernels, lg, rg, params)



def timed_stages(left: np.ndarray, right: np.ndarray, params: StereoParams = StereoParams()
                 ) -> tuple[np.ndarray, dict[str, tuple[float, float]]]:
    """``compute_disparity`` with each stage timed: (map, {stage: (wall ms, CPU ms)}).

    Stages: ``gray`` (input checks, gray / contiguous copies), ``enhance`` (both images),
    ``match`` (costs, aggregation and winner-takes-all: one fused pass per band). CPU is
    the process's CPU time (every thread), so run it where nothing else computes.
    """
    times: dict[str, tuple[float, float]] = {}

    def mark(name: str, t0: tuple[float, float]) -> tuple[float, float]:
        now = (time.perf_counter(), time.process_time())
        times[name] = ((now[0] - t0[0]) * 1e3, (now[1] - t0[1]) * 1e3)
        return now

    t = (time.perf_counter(), time.process_time())
    _check_pair(left, right, params)
    lg, rg = to_gray(left, "left"), to_gray(right, "right")
    kernels = _kernels()
    t = mark("gray", t)
    if params.enhance:
        if kernels is None:
            g, g2 = log_kernels(float(params.log_sigma))
            lg, rg = _enhance_opencv(lg, g, g2), _enhance_opencv(rg, g, g2)
        else:
            el, er = np.empty_like(lg), np.empty_like(rg)
            _enhance_numba(kernels, lg, rg, float(params.log_sigma), el, er, 2)
            lg, rg = el, er
    t = mark("enhance", t)
    disp = _match(kernels, lg, rg, params)
    mark("match", t)
    return disp, times

def warm_up(params: StereoParams = StereoParams()) -> None:
    """Compile (or load from numba's cache) and run once, so the first real frame is fast."""
    w = params.max_disparity + params.window + 8
    h = params.window + 8
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (h, w), dtype=np.uint8)
    compute_disparity(img, img, params)
