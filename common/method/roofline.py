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

import time
from dataclasses import dataclass

import numpy as np

from stereonav.common.method import stereo

__all__ = ["PeakSample", "measure_peak", "multiply_adds", "multiply_adds_per_pixel_disparity",
           "peak_multiply_adds"]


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
