"""The exact stereo against this machine's limit: its float32 multiply-add throughput.

Useful work of the exact path, per pixel and disparity: the separable ``window x window``
Gaussian aggregation takes ``window`` multiply-adds down each column and ``window``
along each row, 2 x 19 = 38 for the paper's window. The kernels
(``common/method/_kernels.py``) fold the symmetric taps (10 multiplies and 9 adds of the
mirror pairs per pass, 20 floating-point instructions, about one FMA slot each), and add
5 for the cost (convert, subtract, absolute value, truncate) and 2 for the winner (compare,
select) that are not counted: the count is the aggregation's, what any exact
implementation must do. The skipped work (columns x < d, windows where d cannot win)
is counted as done, so a share can exceed what the instructions alone would give.

The machine's limit is measured, not taken from a data sheet: :func:`peak_multiply_adds`
runs a register-only kernel (``PEAK_CHAINS`` independent vector FMA chains, no memory
access in its loop) on the stereo's own threads, beside the same load, so
``share = useful multiply-adds per second / peak multiply-adds per second``.
"""

from __future__ import annotations

import itertools
import statistics
import time
from dataclasses import dataclass, field

import numpy as np

from stereonav.common.method import stereo

__all__ = ["STAGES", "PeakSample", "StageProfile", "measure_peak", "multiply_adds",
           "multiply_adds_per_pixel_disparity", "peak_multiply_adds", "stage_profile"]


def multiply_adds_per_pixel_disparity(params: stereo.StereoParams) -> int:
    """Multiply-adds of the exact aggregation per pixel and disparity: 2 x window."""
    return 2 * params.window


def multiply_adds(width: int, height: int, params: stereo.StereoParams) -> int:
    """Useful multiply-adds of one exact frame: W x H x D x 2 x window."""
    return width * height * params.max_disparity * multiply_adds_per_pixel_disparity(params)


_ITERATIONS_PER_S: float | None = None


@dataclass(frozen=True)
class PeakSample:
    """One run of the peak kernel: the multiply-adds it did, in how long."""

    multiply_adds: int
    wall_s: float
    #: this process's CPU time over the run (every thread: the kernel's and any other)
    cpu_s: float

    @property
    def per_s(self) -> float:
        """Multiply-adds per wall second."""
        return self.multiply_adds / max(self.wall_s, 1e-9)

    @property
    def per_cpu_s(self) -> float:
        """Multiply-adds per CPU second (time off a core, other processes', not counted)."""
        return self.multiply_adds / max(self.cpu_s, 1e-9)


def measure_peak(seconds: float = 0.02) -> PeakSample:
    """Run the register-only FMA kernel on the stereo's threads (all of them together)
    for about ``seconds``. Raises :class:`stereo.StereoError` without numba."""
    global _ITERATIONS_PER_S
    kernels = stereo._kernels()
    if kernels is None:
        raise stereo.StereoError("the machine's peak is measured with numba: install numba")
    threads = stereo._threads()
    out = np.zeros(threads, np.float32)
    if _ITERATIONS_PER_S is None:  # compile (or load) and calibrate once
        with stereo._LOCK:
            kernels.peak_fma_tasks(1000, 0.999, out, 0, 1)
            t = time.perf_counter()
            kernels.peak_fma_tasks(200_000, 0.999, out, 0, 1)
            _ITERATIONS_PER_S = 200_000 / max(time.perf_counter() - t, 1e-6)
    n = max(1000, int(_ITERATIONS_PER_S * seconds))
    with stereo._LOCK:
        t, c = time.perf_counter(), time.process_time()
        stereo._run_tasks(kernels.peak_fma_tasks, threads, n, 0.999, out)
        wall, cpu = time.perf_counter() - t, time.process_time() - c
    return PeakSample(threads * n * kernels.PEAK_CHAINS * kernels.PEAK_LANES, wall, cpu)


def peak_multiply_adds(seconds: float = 0.02) -> float:
    """float32 multiply-adds per second of this machine on the stereo's threads, measured
    now for about ``seconds`` (:func:`measure_peak`)."""
    return measure_peak(seconds).per_s


#: the exact path's stages as :func:`stage_profile` reports them, in the order they run:
#: the LoG enhancement of both images; the matching kernel's float rows of the pair (and
#: its per-band buffers), costs, vertical pass, horizontal pass with the winner update, and
#: uint8 output; ``other``: the rest of a frame (checks, copies, the threads' hand-offs)
STAGES = ("enhance", "rows", "costs", "vertical", "horizontal", "output", "other")


@dataclass(frozen=True)
class StageProfile:
    """Where one exact frame's CPU time goes (:func:`stage_profile`), medians of the rounds.

    ``stages_cpu_s``: each of :data:`STAGES` in the real kernel (the matching stages as
    increments: the kernel run with the stages up to this one, less the kernel up to the
    one before). ``cached_cpu_s``: ``costs``, ``vertical``, ``horizontal`` and
    ``aggregation`` (vertical and horizontal together) each run alone with every column
    chunk's work on the same columns, so that its data stays in the caches: the stage's
    rate without the traffic between stages (the float rows' time subtracted).
    """

    width: int
    height: int
    max_disparity: int
    window: int
    runs: int
    threads: int
    #: the peak kernel's multiply-adds per CPU second (per thread), median of the rounds
    peak_per_cpu_s: float
    #: ``stereo.compute_disparity``'s CPU seconds per frame (every thread)
    frame_cpu_s: float
    stages_cpu_s: dict[str, float] = field(default_factory=dict)
    cached_cpu_s: dict[str, float] = field(default_factory=dict)

    @property
    def useful(self) -> int:
        """Useful multiply-adds per pixel and disparity (2 x window)."""
        return 2 * self.window

    def slots(self, cpu_s: float) -> float:
        """``cpu_s`` as multiply-adds at the peak rate per pixel and disparity: the useful
        work is :attr:`useful` of them, so the share is ``useful / slots(frame)``."""
        return cpu_s * self.peak_per_cpu_s / (self.width * self.height * self.max_disparity)

    @property
    def share(self) -> float:
        """The frame's share of the peak by CPU time (``roofline_share_cpu``)."""
        return self.useful / max(self.slots(self.frame_cpu_s), 1e-12)

    @property
    def ceiling(self) -> float:
        """The share with every stage at its rate on cached data and nothing else: the
        enhancement, the float rows and the output as measured, the costs and the
        aggregation (both passes and the winner update) as run alone on cached data."""
        t = self.stages_cpu_s
        cached = (t["enhance"] + t["rows"] + self.cached_cpu_s["costs"]
                  + self.cached_cpu_s["aggregation"] + t["output"])
        return self.useful / max(self.slots(cached), 1e-12)

    @property
    def aggregation_ceiling(self) -> float:
        """The share of the aggregation alone on cached data (no costs, enhancement, rows)."""
        return self.useful / max(self.slots(self.cached_cpu_s["aggregation"]), 1e-12)


def stage_profile(left: np.ndarray, right: np.ndarray,
                  params: stereo.StereoParams | None = None, runs: int = 11) -> StageProfile:
    """Time the exact path's stages on one pair (every stage in every round, the peak
    kernel beside them) by this process's CPU time. Window 11-19 (the 19-tap kernel) and
    ``precision="exact"``; raises :class:`stereo.StereoError` without numba."""
    params = stereo.StereoParams() if params is None else params
    kernels = stereo._kernels()
    if kernels is None:
        raise stereo.StereoError("the stages are timed with numba: install numba")
    if params.precision != "exact":
        raise stereo.StereoError("the stages are the exact path's: precision must be exact")
    if runs < 1:
        raise stereo.StereoError(f"runs must be >= 1, got {runs}")
    stereo._check_pair(left, right, params)
    lg, rg = stereo.to_gray(left, "left"), stereo.to_gray(right, "right")
    k = kernels
    real = {"rows": k.STAGE_ROWS, "costs": k.STAGE_ROWS | k.STAGE_COSTS,
            "vertical": k.STAGE_ROWS | k.STAGE_COSTS | k.STAGE_VERTICAL,
            "horizontal": k.STAGE_ALL & ~k.STAGE_OUTPUT, "output": k.STAGE_ALL}
    cached = {name: k.STAGE_ROWS | k.STAGE_IN_L1 | mask for name, mask in (
        ("costs", k.STAGE_COSTS), ("vertical", k.STAGE_VERTICAL),
        ("horizontal", k.STAGE_HORIZONTAL),
        ("aggregation", k.STAGE_VERTICAL | k.STAGE_HORIZONTAL))}

    def enhanced() -> tuple[np.ndarray, np.ndarray]:
        if not params.enhance:
            return lg, rg
        el, er = np.empty_like(lg), np.empty_like(rg)
        stereo._enhance_numba(kernels, lg, rg, float(params.log_sigma), el, er, 2)
        return el, er

    el, er = enhanced()
    stereo._disparity_numba(kernels, el, er, params, k.STAGE_ALL)  # compile / buffers
    times: dict[str, list[float]] = {}

    def timed(name: str, fn: object, *args: object) -> None:
        c = time.process_time()
        fn(*args)  # type: ignore[operator]
        times.setdefault(name, []).append(time.process_time() - c)

    peaks = []
    for _ in range(runs):
        peaks.append(measure_peak(0.02).per_cpu_s)
        timed("frame", stereo.compute_disparity, left, right, params)
        timed("enhance", enhanced)
        for name, mask in real.items():
            timed(name, stereo._disparity_numba, kernels, el, er, params, mask)
        for name, mask in cached.items():
            timed("cached " + name, stereo._disparity_numba, kernels, el, er, params, mask)
    med = {name: statistics.median(v) for name, v in times.items()}
    order = list(real)
    stages = {"enhance": med["enhance"] if params.enhance else 0.0, "rows": med["rows"]}
    for prev, name in itertools.pairwise(order):
        stages[name] = max(0.0, med[name] - med[prev])
    stages["other"] = max(0.0, med["frame"] - stages["enhance"] - med["output"])
    return StageProfile(
        width=lg.shape[1], height=lg.shape[0], max_disparity=params.max_disparity,
        window=params.window, runs=runs, threads=stereo._threads(),
        peak_per_cpu_s=statistics.median(peaks), frame_cpu_s=med["frame"],
        stages_cpu_s=stages,
        cached_cpu_s={name: max(0.0, med["cached " + name] - med["rows"]) for name in cached})
