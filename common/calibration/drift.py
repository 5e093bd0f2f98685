"""Is a stereo pair still rectified? The vertical disparity of matched features.

In a rectified pair a scene point lies on the same row in both images. :func:`check_pair`
matches features between left and right (SIFT, Lowe's ratio test and mutual best matches,
then a RANSAC fundamental matrix that keeps only geometrically consistent matches, whatever
the rectification), refines each match to sub-pixel accuracy by normalised
cross-correlation of a patch around it, and reports ``|y_left - y_right|``: median and 95th
percentile in pixels, with a verdict: ``good`` when the 95th percentile is under 0.5 px,
``poor`` above 1 px (recalibrate), ``fair`` between, ``unknown`` when too few features
match (a blank wall, a dark room).

A scene that repeats itself (the checkerboard of a calibration) matches corners to their
neighbours one square away, and a plane lets such matches pass the fundamental matrix
(planar points do not determine it): a correct calibration was called poor with a p95 of
31 px. Three rules keep those out: a left feature that looks like another place of the
left image (Lowe's ratio test against the left image itself) matches nothing; a
correlation peak more than :data:`MAX_MOVE_PX` from the
feature is another place of the pattern (the match is dropped), and a match whose
vertical disparity is more than :data:`SMOOTH_PX` off the error the other matches share is
a mismatch: a rectification error is smooth across the image (a vertical shift, a small
rotation or scale: ``dy = a + b x + c y``, fitted around the densest value of ``dy``), and
stays in whole. On the
calibration's own rendered checkerboards a good calibration (RMS 0.12 px) is now ``good``
or ``fair`` (p95 0.3-0.75 px: the board's corners are all the scene has), and the same
pairs shifted by 1.5 px are ``poor``.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

from stereonav.common.method.stereo import to_gray

log = logging.getLogger(__name__)

GOOD_PX = 0.5
POOR_PX = 1.0
#: fewest consistent matches for a verdict
MIN_MATCHES = 20
#: half size of the patch refined by correlation, and how far it may move (px)
PATCH = 7
SEARCH = 3
#: farthest a correlation peak may lie from its feature for the refinement to count (px)
MAX_MOVE_PX = 1.0
#: how far a match's vertical disparity may be from the smooth error of the others (px)
SMOOTH_PX = 2.0


@dataclass(frozen=True)
class RectificationCheck:
    """The vertical disparity of one pair (or of several, pooled)."""

    matches: int
    median_px: float
    p95_px: float
    verdict: str          # good | fair | poor | unknown

    def line(self) -> str:
        if self.verdict == "unknown":
            return (f"rectification: unknown ({self.matches} consistent matches, need "
                    f"{MIN_MATCHES}: point the camera at a textured scene)")
        advice = {"good": "", "fair": " (watch it)",
                  "poor": ": recalibrate (stereonav calibrate)"}[self.verdict]
        return (f"rectification: {self.verdict}{advice}: vertical disparity median "
                f"{self.median_px:.2f} px, p95 {self.p95_px:.2f} px over {self.matches} "
                "matches")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def verdict(p95_px: float, matches: int) -> str:
    if matches < MIN_MATCHES:
        return "unknown"
    if p95_px < GOOD_PX:
        return "good"
    return "poor" if p95_px > POOR_PX else "fair"


def summarise(dy: np.ndarray) -> RectificationCheck:
    """The check of a set of |y_left - y_right| values (px)."""
    dy = np.abs(np.asarray(dy, np.float64).reshape(-1))
    n = int(dy.size)
    if n == 0:
        return RectificationCheck(0, float("nan"), float("nan"), "unknown")
    med, p95 = float(np.median(dy)), float(np.percentile(dy, 95))
    return RectificationCheck(n, med, p95, verdict(p95, n))


def _subpixel(scores: np.ndarray, i: int, j: int) -> tuple[float, float]:
    """Parabola fit of the correlation peak at (row i, column j): (dx, dy) offsets."""
    def fit(a: float, b: float, c: float) -> float:
        den = a - 2 * b + c
        return 0.0 if abs(den) < 1e-12 else float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))

    h, w = scores.shape
    dx = fit(scores[i, j - 1], scores[i, j], scores[i, j + 1]) if 0 < j < w - 1 else 0.0
    dy = fit(scores[i - 1, j], scores[i, j], scores[i + 1, j]) if 0 < i < h - 1 else 0.0
    return dx, dy


def refine(left: np.ndarray, right: np.ndarray, pl: np.ndarray, pr: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel right positions of the matches ``pl`` -> ``pr`` (N x 2 each) by normalised
    cross-correlation of the left patch over +-SEARCH px; returns (right points, kept mask)."""
    h, w = left.shape
    out = np.array(pr, np.float64)
    keep = np.zeros(len(pl), bool)
    r = PATCH + SEARCH
    for k, ((xl, yl), (xr, yr)) in enumerate(zip(pl, pr, strict=True)):
        xl_i, yl_i, xr_i, yr_i = (round(xl), round(yl), round(xr), round(yr))
        if not (PATCH <= xl_i < w - PATCH and PATCH <= yl_i < h - PATCH
                and r <= xr_i < w - r and r <= yr_i < h - r):
            continue
        patch = left[yl_i - PATCH:yl_i + PATCH + 1, xl_i - PATCH:xl_i + PATCH + 1]
        if float(patch.std()) < 4.0:      # flat: correlation is meaningless
            continue
        area = right[yr_i - r:yr_i + r + 1, xr_i - r:xr_i + r + 1]
        scores = cv2.matchTemplate(area, patch, cv2.TM_CCOEFF_NORMED)
        _, best, _, (j, i) = cv2.minMaxLoc(scores)
        if best < 0.8:
            continue
        dx, dy = _subpixel(scores, i, j)
        # the left patch's centre is at (xl_i, yl_i); keep the keypoint's own sub-pixel offset
        refined = (xr_i - SEARCH + j + dx + (xl - xl_i), yr_i - SEARCH + i + dy + (yl - yl_i))
        if max(abs(refined[0] - xr), abs(refined[1] - yr)) > MAX_MOVE_PX:
            continue                      # the peak is another place of a repeating texture
        out[k] = refined
        keep[k] = True
    return out, keep


def smooth_error_inliers(points: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Mask of the matches (left positions ``points``, N x 2) whose signed vertical
    disparity ``dy`` is within :data:`SMOOTH_PX` of the smooth error ``a + b x + c y`` most
    of them share: first the densest value of ``dy`` (most matches within SMOOTH_PX of
    it), then least-squares refits of the plane on the matches near it, which re-admit
    those a tilt or scale error moved away. All kept when there are fewer than 6 matches."""
    n = len(dy)
    if n < 6:
        return np.ones(n, bool)
    near = np.abs(dy[:, None] - dy[None, :]) <= SMOOTH_PX
    inliers = near[int(np.argmax(near.sum(axis=1)))]
    a = np.column_stack([np.ones(n), points[:, 0] / 1000.0, points[:, 1] / 1000.0])
    for _ in range(3):
        if int(inliers.sum()) < 3:
            break
        coef = np.linalg.lstsq(a[inliers], dy[inliers], rcond=None)[0]
        refit = np.abs(a @ coef - dy) <= SMOOTH_PX
        if np.array_equal(refit, inliers):
            break
        inliers = refit
    return np.asarray(inliers)


def _twin_distances(keypoints: Any, descriptors: np.ndarray) -> np.ndarray:
    """Per feature, the descriptor distance to the most similar *other* feature of the same
    image (more than 3 px away: not the same corner found twice); inf if none."""
    out = np.full(len(keypoints), np.inf)
    points = np.array([k.pt for k in keypoints], np.float64)
    for matches in cv2.BFMatcher(cv2.NORM_L2).knnMatch(descriptors, descriptors, k=4):
        for m in matches:
            if (m.trainIdx != m.queryIdx
                    and np.hypot(*(points[m.trainIdx] - points[m.queryIdx])) > 3.0):
                out[m.queryIdx] = m.distance
                break
    return out


def vertical_disparities(left: np.ndarray, right: np.ndarray,
                         max_features: int = 2000) -> np.ndarray:
    """|y_left - y_right| (px) of the consistent, refined feature matches of one pair."""
    gl, gr = to_gray(left, "left"), to_gray(right, "right")
    if gl.shape != gr.shape:
        raise ValueError(f"left and right differ in size ({gl.shape} vs {gr.shape})")
    sift = cv2.SIFT_create(nfeatures=max_features)  # type: ignore[attr-defined]
    kl, dl = sift.detectAndCompute(gl, None)
    kr, dr = sift.detectAndCompute(gr, None)
    if dl is None or dr is None or len(kl) < 8 or len(kr) < 8:
        return np.zeros(0)
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(dl, dr, k=2)
    back = {m.queryIdx: m.trainIdx for m in cv2.BFMatcher(cv2.NORM_L2).match(dr, dl)}
    twins = _twin_distances(kl, dl)
    good = [m[0] for m in pairs if len(m) == 2 and m[0].distance < 0.75 * m[1].distance
            and back.get(m[0].trainIdx) == m[0].queryIdx       # each the other's best
            and m[0].distance < 0.75 * twins[m[0].queryIdx]]   # not a repeating texture
    if len(good) < 8:
        return np.zeros(0)
    pl = np.array([kl[m.queryIdx].pt for m in good], np.float64)
    pr = np.array([kr[m.trainIdx].pt for m in good], np.float64)
    _, mask = cv2.findFundamentalMat(pl, pr, cv2.FM_RANSAC, 1.5, 0.999)
    if mask is None:
        return np.zeros(0)
    inl = mask.reshape(-1).astype(bool)
    pl, pr = pl[inl], pr[inl]
    pr, keep = refine(gl, gr, pl, pr)
    pl, pr = pl[keep], pr[keep]
    dy = pl[:, 1] - pr[:, 1]
    return np.abs(dy[smooth_error_inliers(pl, dy)])


def check_pair(left: np.ndarray, right: np.ndarray) -> RectificationCheck:
    """The rectification check of one pair (ValueError for images it cannot use)."""
    return summarise(vertical_disparities(left, right))


class PeriodicCheck:
    """The check of a running camera: at most once every ``interval_s``, the pair offered is
    copied and checked in a background thread (the publishing loop never waits for it);
    each result is logged (a warning when poor) and kept for the status."""

    def __init__(self, interval_s: float = 60.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not interval_s > 0:
            raise ValueError(f"check interval must be > 0 s, got {interval_s}")
        self.interval_s = float(interval_s)
        self._clock = clock
        self._next = -float("inf")
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._last: dict[str, Any] | None = None
        self.checks = 0

    def offer(self, left: np.ndarray, right: np.ndarray, index: int | None = None) -> bool:
        """Start a check of this pair if one is due and none is running (True if started)."""
        now = self._clock()
        if now < self._next or (self._thread is not None and self._thread.is_alive()):
            return False
        self._next = now + self.interval_s
        pair = (np.array(left, copy=True), np.array(right, copy=True))
        self._thread = threading.Thread(target=self._run, args=(*pair, index),
                                        name="rectification-check", daemon=True)
        self._thread.start()
        return True

    def _run(self, left: np.ndarray, right: np.ndarray, index: int | None) -> None:
        try:
            result = check_pair(left, right)
        except (ValueError, cv2.error) as exc:
            log.warning("rectification check failed: %s", exc)
            return
        where = "" if index is None else f" (frame {index})"
        if result.verdict in ("poor", "unknown"):   # unknown: a blank or blind view, too
            log.warning("%s%s", result.line(), where)
        else:
            log.info("%s%s", result.line(), where)
        with self._lock:
            self._last = {**result.as_dict(), "frame": index, "stamp_ns": time.time_ns()}
            self.checks += 1

    def status(self) -> dict[str, Any] | None:
        """The last result (verdict, median_px, p95_px, matches, frame, stamp_ns) or None."""
        with self._lock:
            return None if self._last is None else dict(self._last)

    def status_fields(self) -> dict[str, Any]:
        """``{"rectification": last result or None}``, for a service's status."""
        return {"rectification": self.status()}

    def wait(self, timeout: float | None = None) -> None:
        """Wait for a running check to finish (tests; shutting down)."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout)
