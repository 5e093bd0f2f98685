"""Traversability of three windows of a disparity map (docs/method.md section 2).

A frame of ``border`` pixels (20 by default) is excluded on every side; the inner area,
``W' = W - 2 border`` columns wide, is split into three side-by-side windows of
``w = W' // 3`` columns each: left ``[0, w)``, centre ``[w, 2w)``, right ``[2w, 3w)`` of the
inner area. The ``W' mod 3`` columns left over at the right are not counted.

In each window, a pixel is *near* when its disparity ``d``, shown as an 8-bit image
(``d * 255 / (D - 1)``), is above the threshold ``Thres`` (120 in the paper). T_L, T_C,
T_R are the near pixels' share of each window, in percent; the smaller, the more
traversable.

The threshold is in 8-bit units. :func:`threshold_from_disparity` and
:func:`threshold_from_distance` convert a threshold given in disparity pixels or as an
obstacle distance in metres; :func:`near_distance_m` says what distance a threshold means
(at D = 64, f = 277 px, B = 0.12 m, Thres = 120 is about 1.12 m). :func:`near_cutoff`
gives the smallest disparity counted as near (30 px for Thres = 120 at D = 64).
"""

from __future__ import annotations

import logging
import math
import numbers
from dataclasses import dataclass
from fractions import Fraction
from typing import SupportsFloat, SupportsInt, TypeGuard

import numpy as np

from stereonav.common.method.errors import TraversabilityError as TraversabilityError

log = logging.getLogger(__name__)

DEFAULT_THRESHOLD = 120.0
DEFAULT_BORDER = 20

Window = tuple[int, int, int, int]


@dataclass(frozen=True)
class Traversability:
    """Share of near pixels (percent, 0..100) in the left, centre and right window."""

    left_pct: float
    center_pct: float
    right_pct: float


def _is_real(value: object) -> TypeGuard[SupportsFloat]:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _is_int(value: object) -> TypeGuard[SupportsInt]:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _check_max_disparity(max_disparity: object) -> int:
    if not _is_int(max_disparity) or int(max_disparity) < 2:
        raise TraversabilityError(
            f"max_disparity must be an integer >= 2 (the number of disparity levels D), "
            f"got {max_disparity!r}")
    return int(max_disparity)


def _check_threshold(threshold: object) -> float:
    if not _is_real(threshold) or not 0.0 <= float(threshold) <= 255.0:
        raise TraversabilityError(
            f"threshold must be a number in 0..255 (8-bit disparity units), got {threshold!r}")
    return float(threshold)


def _check_positive(name: str, value: object) -> float:
    if not _is_real(value) or not math.isfinite(float(value)) or float(value) <= 0.0:
        raise TraversabilityError(f"{name} must be a number > 0, got {value!r}")
    return float(value)


def windows(width: int, height: int, border: int = DEFAULT_BORDER
            ) -> tuple[Window, Window, Window]:
    """The left, centre and right windows as ``(x0, y0, x1, y1)`` in full-image pixel
    coordinates, ``x1``/``y1`` exclusive (``disp[y0:y1, x0:x1]``)."""
    for name, value in (("width", width), ("height", height), ("border", border)):
        if not _is_int(value) or int(value) < 0:
            raise TraversabilityError(f"{name} must be an integer >= 0, got {value!r}")
    width, height, border = int(width), int(height), int(border)
    w = (width - 2 * border) // 3
    if w < 1:
        raise TraversabilityError(
            f"image is {width} px wide: with a {border} px border on each side there is no "
            f"room for three windows (need width >= 2 * border + 3 = {2 * border + 3})")
    if height - 2 * border < 1:
        raise TraversabilityError(
            f"image is {height} px high: a {border} px border on each side leaves no rows "
            f"(need height >= 2 * border + 1 = {2 * border + 1})")
    y0, y1 = border, height - border
    return tuple((border + i * w, y0, border + (i + 1) * w, y1)  # type: ignore[return-value]
                 for i in range(3))


def near_cutoff(threshold: float, max_disparity: int) -> int:
    """The smallest whole disparity counted as near: ``d * 255 / (D - 1) > threshold``.

    May be ``D`` (nothing counts as near, e.g. threshold 255).
    """
    d_max = _check_max_disparity(max_disparity) - 1
    threshold = _check_threshold(threshold)
    # exact rational arithmetic, snapping values a rounding error away from a whole
    # disparity (so threshold_from_disparity(29, D) counts d > 29 exactly)
    t = Fraction(threshold) * d_max / 255
    nearest = round(t)
    if abs(t - nearest) < Fraction(1, 10**9):
        t = Fraction(nearest)
    return math.floor(t) + 1


def threshold_from_disparity(disparity_px: float, max_disparity: int) -> float:
    """The 8-bit threshold meaning "near = disparity above ``disparity_px`` pixels"."""
    d_max = _check_max_disparity(max_disparity) - 1
    if not _is_real(disparity_px) or not 0.0 <= float(disparity_px) <= d_max:
        raise TraversabilityError(
            f"disparity threshold must be in 0..{d_max} px (D - 1 for max_disparity "
            f"{max_disparity}), got {disparity_px!r}")
    return float(disparity_px) * 255.0 / d_max


def disparity_from_threshold(threshold: float, max_disparity: int) -> float:
    """The disparity (pixels, fractional) an 8-bit threshold stands for."""
    d_max = _check_max_disparity(max_disparity) - 1
    return _check_threshold(threshold) * d_max / 255.0


def threshold_from_distance(distance_m: float, focal_px: float, baseline_m: float,
                            max_disparity: int) -> float:
    """The 8-bit threshold meaning "near = closer than ``distance_m`` metres".

    Depth ``Z = focal_px * baseline_m / d``; a distance closer than the nearest the
    disparity range can see (``f B / (D - 1)``) is an error.
    """
    distance_m = _check_positive("distance_m", distance_m)
    focal_px = _check_positive("focal_px", focal_px)
    baseline_m = _check_positive("baseline_m", baseline_m)
    d_max = _check_max_disparity(max_disparity) - 1
    d = focal_px * baseline_m / distance_m
    if d > d_max:
        nearest = focal_px * baseline_m / d_max
        raise TraversabilityError(
            f"distance {distance_m:g} m is closer than the nearest measurable distance "
            f"f*B/(D-1) = {nearest:.3g} m at max_disparity {max_disparity}; use a larger "
            f"distance or a larger max_disparity")
    return d * 255.0 / d_max


def near_distance_m(threshold: float, max_disparity: int, focal_px: float,
                    baseline_m: float) -> float:
    """The distance (metres) below which a pixel counts as near for this threshold:
    ``f B / (threshold (D - 1) / 255)``; ``inf`` for threshold 0."""
    focal_px = _check_positive("focal_px", focal_px)
    baseline_m = _check_positive("baseline_m", baseline_m)
    d = disparity_from_threshold(threshold, max_disparity)
    return math.inf if d == 0.0 else focal_px * baseline_m / d


def to_8bit(disp: np.ndarray, max_disparity: int) -> np.ndarray:
    """The disparity map as an 8-bit image, ``round(d * 255 / (D - 1))`` (values above
    ``D - 1`` become 255). For display; :func:`traversability` compares the exact value."""
    if not isinstance(disp, np.ndarray) or disp.dtype != np.uint8:
        raise TraversabilityError("disparity map must be a uint8 array")
    d_max = _check_max_disparity(max_disparity) - 1
    lut = np.minimum(np.round(np.arange(256) * 255.0 / d_max), 255).astype(np.uint8)
    out: np.ndarray = lut[disp]
    return out


#: what :func:`traversability` does with pixels marked unknown
UNKNOWN_AS = ("near", "ignore")


def traversability(disp: np.ndarray, max_disparity: int, threshold: float = DEFAULT_THRESHOLD,
                   border: int = DEFAULT_BORDER, *, unknown: np.ndarray | None = None,
                   unknown_as: str = "near") -> Traversability:
    """T_L, T_C, T_R (percent) of a uint8 disparity map holding ``0 .. max_disparity - 1``.

    ``unknown`` (beyond the paper; see :mod:`stereonav.common.method.confidence`): a boolean
    map of the pixels the stereo could not match. ``unknown_as="near"`` counts them as
    near; ``"ignore"`` leaves them out: each share is over the window's known pixels (a
    window with none is 100 % near: unknown is not free). Without ``unknown`` the result
    is the paper's.

    Raises :class:`TraversabilityError` (a ``ValueError``) for a map that is not 2-D
    uint8, values above ``max_disparity - 1`` inside the windows, a threshold outside
    0..255, or a border leaving no room for the windows.
    """
    if not isinstance(disp, np.ndarray) or disp.ndim != 2 or disp.dtype != np.uint8:
        what = (f"{disp.dtype} array of shape {disp.shape}" if isinstance(disp, np.ndarray)
                else type(disp).__name__)
        raise TraversabilityError(f"disparity map must be a 2-D uint8 array, got {what}")
    cutoff = near_cutoff(threshold, max_disparity)
    height, width = disp.shape
    (x0, y0, x1, y1), _, (_, _, x3, _) = windows(width, height, border)
    inner = disp[y0:y1, x0:x3]
    top = int(inner.max())
    if top >= max_disparity:
        raise TraversabilityError(
            f"disparity map holds {top}, above max_disparity - 1 = {max_disparity - 1}; "
            f"pass the max_disparity the map was computed with")
    w = x1 - x0
    if unknown is not None:
        return _with_unknown(inner, cutoff, w, unknown, unknown_as, disp.shape,
                             (y0, y1, x0, x3))
    if cutoff > top:
        counts = [0, 0, 0]
    else:
        near = inner >= cutoff                               # (rows, 3 w), one pass
        counts = [int(np.count_nonzero(near[:, i * w:(i + 1) * w])) for i in range(3)]
    total = float(w * (y1 - y0))
    left, center, right = (100.0 * float(c) / total for c in counts)
    return Traversability(left, center, right)


def _with_unknown(inner: np.ndarray, cutoff: int, w: int, unknown: np.ndarray,
                  unknown_as: str, shape: tuple[int, ...],
                  box: tuple[int, int, int, int]) -> Traversability:
    if unknown_as not in UNKNOWN_AS:
        raise TraversabilityError(f"unknown_as must be one of {', '.join(UNKNOWN_AS)}, "
                                  f"got {unknown_as!r}")
    if not isinstance(unknown, np.ndarray) or unknown.dtype != np.bool_ \
            or unknown.shape != shape:
        raise TraversabilityError(f"unknown must be a boolean array of the map's shape "
                                  f"{shape}")
    y0, y1, x0, x3 = box
    mask = unknown[y0:y1, x0:x3]
    near = inner >= cutoff
    shares = []
    for i in range(3):
        cols = slice(i * w, (i + 1) * w)
        n_near = np.count_nonzero(near[:, cols] & ~mask[:, cols])
        n_unknown = np.count_nonzero(mask[:, cols])
        total = near[:, cols].size
        if unknown_as == "near":
            shares.append(100.0 * float(n_near + n_unknown) / float(total))
        else:
            known = total - n_unknown
            shares.append(100.0 * float(n_near) / float(known) if known else 100.0)
    return Traversability(*shares)
