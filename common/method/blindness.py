"""Is the camera blind? Texture, structure and confident matches in the windows (beyond
the paper).

The method reads a map with nothing near as free space, and a view it cannot see gives
exactly such a map: a black frame (lens cap, dark room, a NaN calibration's remap), a
uniform or saturated one (cable fault, the sun) matches every pixel at disparity 0, so
all three windows read "free" and the paper's rules say ``forward``. Pure sensor noise
matches at random. Three measures of the left image and the pair, over the three windows
of :func:`traversability.windows`, tell such a view from a real one:

- ``textured_pct`` (worst window): the share of pixels whose gray-level gradient (Sobel
  magnitude) is at least :data:`TEXTURE_GRADIENT`; black, uniform or saturated: 0 %, a
  dark frame with faint sensor noise a few per cent, real views 35-99 %;
- ``correlation`` (worst window): the correlation of horizontally adjacent pixels; a
  real image is smooth at the pixel scale (0.85-0.97 on the sample, Middlebury and the
  simulator), pure noise is not (about 0.0);
- ``confident_pct`` (all three windows together): the share of pixels the left-right
  check of :mod:`stereonav.common.method.confidence` (what ``--unknown near`` computes)
  accepts, on the pair reduced to a quarter each way (:data:`REDUCTION`) unless the
  full-resolution mask is at hand. Real views give 62-90 %, independent noise in the two
  images 37-43 %; but an obstacle nearer than the largest disparity fails the check as
  well (a robot about to touch a box in the simulator: 29 % in that window), so this
  measure alone cannot tell noise from a near obstacle, and its default threshold is
  low.

:func:`blind_reason` is the judgement: blind when a measure is below its threshold. The
defaults never fire on the bundled sample, the Middlebury pairs of the tests or the
simulator's worlds and always fire on black, uniform, saturated and pure-noise frames
(docs/reliability.md has the figures). It lives with the method because it is a
judgement on the method's own input and matching, with no message or service in it: the
disparity service measures (it has the images), decide judges (it has the thresholds).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

from stereonav.common.method.errors import StereoError
from stereonav.common.method.traversability import DEFAULT_BORDER, windows

if TYPE_CHECKING:
    from stereonav.common.method.stereo import StereoParams

__all__ = ["DEFAULT_MIN_CONFIDENT_PCT", "DEFAULT_MIN_CORRELATION", "DEFAULT_MIN_TEXTURED_PCT",
           "TEXTURE_GRADIENT", "ViewQuality", "blind_reason", "check_thresholds",
           "confident_pct", "correlation", "textured_pct", "view_quality"]

#: Sobel gradient magnitude (3 x 3 kernel, gray levels) a pixel needs to count as textured
TEXTURE_GRADIENT = 16.0
#: the view is blind when a window has less texture than this share (per cent)
DEFAULT_MIN_TEXTURED_PCT = 10.0
#: ... or fewer pixels passing the left-right check than this share (per cent)
DEFAULT_MIN_CONFIDENT_PCT = 15.0
#: ... or a window's adjacent pixels correlate less than this (noise, not an image)
DEFAULT_MIN_CORRELATION = 0.5


@dataclass(frozen=True)
class ViewQuality:
    """The worst window's share of textured pixels (%) and adjacent-pixel correlation,
    and the three windows' share of confident matches (%)."""

    textured_pct: float
    confident_pct: float
    correlation: float = 1.0


def _gray(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3:
        return cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGR2GRAY)
    return img


def _shares(mask: np.ndarray, border: int, scale: int = 1) -> list[float]:
    """Per window: per cent of ``mask``'s pixels that are set (bool, or uint8 0/255)."""
    h, w = mask.shape
    flags = mask.view(np.uint8) if mask.dtype == np.bool_ else mask
    out = []
    for x0, y0, x1, y1 in windows(w * scale, h * scale, border):
        part = flags[y0 // scale:max(y0 // scale + 1, y1 // scale),
                     x0 // scale:max(x0 // scale + 1, x1 // scale)]
        out.append(cv2.countNonZero(part) / part.size * 100.0)
    return out


def _needed_gy() -> np.ndarray:
    """Per |gx| (0..255, saturated): the least |gy| with gx^2 + gy^2 >= TEXTURE_GRADIENT^2,
    as a 256-entry lookup table (whole numbers: Sobel of 8-bit images is exact)."""
    need = np.zeros((1, 256), np.uint8)
    limit = TEXTURE_GRADIENT ** 2
    for ax in range(256):
        ay = 0
        while ax * ax + ay * ay < limit:
            ay += 1
        need[0, ax] = ay
    return need


_NEEDED_GY = _needed_gy()


def textured_pct(image: np.ndarray, border: int = DEFAULT_BORDER) -> list[float]:
    """Per window (left, centre, right): per cent of pixels with a gradient of at least
    :data:`TEXTURE_GRADIENT` gray levels (8-bit image, gray or BGR).

    In 8-bit integers, exactly: the 3 x 3 Sobel of an 8-bit image is a whole number, so
    gx^2 + gy^2 >= 16^2 holds exactly when |gy| reaches the least value that |gx| needs
    (a lookup table; |g| saturated at 255 changes nothing above 16). The same pixels as
    in float32, at about an eighth of the CPU time (no float images of the frame's size)."""
    gray = _gray(np.asarray(image))
    if gray.dtype != np.uint8:
        raise StereoError(f"images must be uint8, got {gray.dtype}")
    ax = cv2.convertScaleAbs(cv2.Sobel(gray, cv2.CV_16S, 1, 0, ksize=3))
    ay = cv2.convertScaleAbs(cv2.Sobel(gray, cv2.CV_16S, 0, 1, ksize=3))
    return _shares(cv2.compare(ay, cv2.LUT(ax, _NEEDED_GY), cv2.CMP_GE), border)


def correlation(image: np.ndarray, border: int = DEFAULT_BORDER) -> list[float]:
    """Per window: the correlation of each pixel with its right-hand neighbour (-1..1; a
    window of one gray level counts as 1.0: it is :func:`textured_pct` that fails it).

    From variances alone, in double precision on the 8-bit image (no float copy of it):
    cov(a, b) = (var(a + b) - var(a) - var(b)) / 2, a and b the image without its last
    and first column, a + b in 16 bits."""
    gray = _gray(np.asarray(image))
    if gray.dtype != np.uint8:
        raise StereoError(f"images must be uint8, got {gray.dtype}")
    h, w = gray.shape
    out = []
    for x0, y0, x1, y1 in windows(w, h, border):
        a, b = gray[y0:y1, x0:x1 - 1], gray[y0:y1, x0 + 1:x1]
        var_a = float(cv2.meanStdDev(a)[1][0, 0]) ** 2
        var_b = float(cv2.meanStdDev(b)[1][0, 0]) ** 2
        var_ab = float(cv2.meanStdDev(cv2.add(a, b, dtype=cv2.CV_16U))[1][0, 0]) ** 2
        denom = float(np.sqrt(var_a * var_b))
        out.append(1.0 if denom < 1e-6 else (var_ab - var_a - var_b) / 2.0 / denom)
    return out



#: the left-right check of :func:`confident_pct` runs on the pair reduced this much each way
#: (a sixteenth of the pixels, a quarter of the disparities: 1.6 ms of CPU at 320 x 240
#: against 8.7 ms at half resolution; the separation it serves, real views against noise,
#: holds: 63-92 % against 37-42 %)
REDUCTION = 4


def _reduced_params(params: StereoParams, factor: int) -> StereoParams:
    from stereonav.common.method.stereo import StereoParams

    return StereoParams(max_disparity=max(2, params.max_disparity // factor),
                        window=max(3, (params.window // factor) | 1),
                        truncation=params.truncation, log_sigma=params.log_sigma,
                        enhance=params.enhance)


def confident_pct(left: np.ndarray, right: np.ndarray, params: StereoParams | None = None,
                  border: int = DEFAULT_BORDER, *, unknown: np.ndarray | None = None
                  ) -> list[float]:
    """Per window: per cent of pixels passing the left-right check. ``unknown`` is the
    full-resolution ``confidence.unknown_mask`` when already computed; otherwise the check
    runs on the pair reduced :data:`REDUCTION` times each way (less for a small pair)."""
    if unknown is not None:
        return _shares(~unknown, border)
    # the stereo (numba) only where measured: decide imports this module for the judgement
    from stereonav.common.method.confidence import unknown_mask
    from stereonav.common.method.stereo import StereoParams, compute_disparity

    params = StereoParams() if params is None else params
    small_l, small_r = _gray(np.asarray(left)), _gray(np.asarray(right))
    h, w = small_l.shape
    factor = 1
    while factor < REDUCTION:
        reduced = _reduced_params(params, factor * 2)
        if (w // (factor * 2) < reduced.max_disparity + reduced.window
                or h // (factor * 2) < reduced.window):
            break
        small_l, small_r, factor = cv2.pyrDown(small_l), cv2.pyrDown(small_r), factor * 2
    small = _reduced_params(params, factor) if factor > 1 else params
    mask = unknown_mask(small_l, small_r, small,
                        disparity=compute_disparity(small_l, small_r, small))
    return _shares(~mask[:h // factor, :w // factor], border, factor)


def view_quality(left: np.ndarray, right: np.ndarray, params: StereoParams | None = None,
                 border: int = DEFAULT_BORDER, *, unknown: np.ndarray | None = None
                 ) -> ViewQuality:
    """The worst window's :func:`textured_pct` and :func:`correlation` (left image), the
    mean of the windows' :func:`confident_pct` (equal-sized windows: the share of their
    union)."""
    conf = confident_pct(left, right, params, border, unknown=unknown)
    return ViewQuality(min(textured_pct(left, border)), sum(conf) / len(conf),
                       min(correlation(left, border)))


def check_thresholds(min_textured_pct: float, min_confident_pct: float,
                     min_correlation: float = DEFAULT_MIN_CORRELATION) -> None:
    """ValueError naming the flag when a threshold is out of its range."""
    for flag, value in (("--blind-texture-pct", min_textured_pct),
                        ("--blind-confident-pct", min_confident_pct)):
        if not 0.0 <= value <= 100.0:
            raise StereoError(f"{flag} must be in 0..100 (per cent), got {value}")
    if not 0.0 <= min_correlation <= 1.0:
        raise StereoError(f"--blind-correlation must be in 0..1, got {min_correlation}")


def blind_reason(quality: ViewQuality, min_textured_pct: float = DEFAULT_MIN_TEXTURED_PCT,
                 min_confident_pct: float = DEFAULT_MIN_CONFIDENT_PCT,
                 min_correlation: float = DEFAULT_MIN_CORRELATION) -> str | None:
    """``"blind: ..."`` saying which measure failed, or None when the view can be used.
    A threshold of 0 switches its measure off."""
    if quality.textured_pct < min_textured_pct:
        return (f"blind: a window has {quality.textured_pct:.1f} % textured pixels "
                f"(< {min_textured_pct:g} %)")
    if quality.correlation < min_correlation:
        return (f"blind: a window looks like noise (adjacent pixels correlate "
                f"{quality.correlation:.2f} < {min_correlation:g})")
    if quality.confident_pct < min_confident_pct:
        return (f"blind: {quality.confident_pct:.1f} % of the windows' pixels are "
                f"confident matches (< {min_confident_pct:g} %)")
    return None
