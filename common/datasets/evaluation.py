"""Middlebury-style scores of a disparity map against ground truth.

Scores per region (non-occluded, all): bad-T = share of evaluated pixels whose estimate is
off by more than T pixels, *counting pixels without a valid estimate as bad*; mean absolute
error over the evaluated pixels that have a valid estimate; density = share of evaluated
pixels that have a valid estimate. Evaluated pixels = the region's mask AND known ground
truth (gt > 0). Invalid estimates are NaN in the float maps used here; OpenCV's fixed-point
maps (StereoBM / StereoSGBM: value / 16, negative = invalid) convert with
``from_opencv_fixed``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass

import numpy as np

from stereonav.common.datasets.errors import EvaluationError

log = logging.getLogger(__name__)

#: the usual Middlebury error thresholds, in pixels
THRESHOLDS = (1.0, 2.0)


@dataclass(frozen=True)
class Scores:
    """Scores over one region; shares in percent (0..100), MAE in pixels."""

    bad: dict[float, float]  # threshold -> % of evaluated pixels off by more than it
    mae: float  # mean |d - gt| over evaluated pixels with a valid estimate (NaN if none)
    density: float  # % of evaluated pixels with a valid estimate
    pixels: int  # evaluated pixels (mask and gt > 0)

    def to_jsonable(self) -> dict:
        out = asdict(self)
        out["bad"] = {f"{t:g}": v for t, v in self.bad.items()}
        return out


@dataclass(frozen=True)
class Evaluation:
    nonocc: Scores
    all: Scores

    def to_jsonable(self) -> dict:
        return {"nonocc": self.nonocc.to_jsonable(), "all": self.all.to_jsonable()}


def decode_ground_truth(gt: np.ndarray, scale: float) -> np.ndarray:
    """Ground truth image -> disparities in pixels (d = value / scale); 0 stays 0 (unknown)."""
    if not scale > 0:
        raise EvaluationError(f"scale must be > 0, got {scale!r}")
    if gt.ndim == 3:
        gt = gt[..., 0]
    if gt.ndim != 2:
        raise EvaluationError(f"ground truth must be a single-channel image, got {gt.shape}")
    return gt.astype(np.float64) / float(scale)


def from_opencv_fixed(raw: np.ndarray) -> np.ndarray:
    """StereoBM / StereoSGBM int16 output (fixed point, 4 fraction bits) -> float, NaN = invalid."""
    disp = raw.astype(np.float64) / 16.0
    disp[raw < 0] = np.nan
    return disp


def _mask(mask: np.ndarray | None, shape: tuple[int, ...], name: str) -> np.ndarray:
    if mask is None:
        return np.ones(shape, bool)
    if mask.ndim == 3:
        mask = mask[..., 0]
    if mask.shape != shape:
        raise EvaluationError(f"{name} mask is {mask.shape[::-1]} (W x H), expected "
                              f"{shape[::-1]}")
    return mask > 127


def score_region(
    disp: np.ndarray,
    gt: np.ndarray,
    region: np.ndarray,
    thresholds: tuple[float, ...] = THRESHOLDS,
) -> Scores:
    """Scores of ``disp`` (float, NaN = invalid) vs ``gt`` (pixels, 0 = unknown) over ``region``."""
    evaluated = region & (gt > 0)
    n = int(evaluated.sum())
    if n == 0:
        raise EvaluationError("no pixel to evaluate: the mask and the known ground truth "
                              "(gt > 0) do not overlap")
    d = disp[evaluated].astype(np.float64)
    g = gt[evaluated]
    valid = np.isfinite(d)
    err = np.abs(d - g)
    bad = {}
    for t in thresholds:
        wrong = ~valid | (err > t)  # invalid counts as bad (Middlebury style)
        bad[float(t)] = 100.0 * float(wrong.sum()) / n
    nvalid = int(valid.sum())
    mae = float(err[valid].mean()) if nvalid else float("nan")
    return Scores(bad=bad, mae=mae, density=100.0 * nvalid / n, pixels=n)


def evaluate(
    disp: np.ndarray,
    gt: np.ndarray,
    nonocc_mask: np.ndarray | None = None,
    all_mask: np.ndarray | None = None,
    thresholds: tuple[float, ...] = THRESHOLDS,
) -> Evaluation:
    """Scores over the non-occluded and the all region.

    ``disp``: estimated disparities in pixels (any numeric dtype; float NaN = no estimate).
    ``gt``: true disparities in pixels, 0 = unknown (see ``decode_ground_truth``).
    Masks: nonzero/255 = evaluated; a missing mask means every pixel with gt > 0.
    """
    if disp.shape != gt.shape:
        raise EvaluationError(f"disparity map is {disp.shape[::-1]} (W x H) but ground truth is "
                              f"{gt.shape[::-1]}")
    disp = disp.astype(np.float64)
    return Evaluation(
        nonocc=score_region(disp, gt, _mask(nonocc_mask, gt.shape, "non-occluded"), thresholds),
        all=score_region(disp, gt, _mask(all_mask, gt.shape, "all"), thresholds),
    )


#: above this share (%) of known ground truth at or beyond ``max_disparity`` the scores mean
#: nothing (those pixels cannot be matched): :func:`check_range` refuses
BEYOND_LIMIT_PCT = 5.0
#: the stored scales tried when guessing the right one (Middlebury 2001-2003: 16, 8, 4)
CANDIDATE_SCALES = (1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0)


def agreement(disp: np.ndarray, gt: np.ndarray, scale: float,
              max_disparity: int) -> dict[float, float]:
    """Per stored scale (:data:`CANDIDATE_SCALES` and ``scale``), the share (%) of known
    ground truth that, decoded with it, agrees within 1 px with the estimate ``disp``;
    ``gt`` was decoded with ``scale``."""
    raw = gt * scale
    known = gt > 0
    n = max(1, int(np.count_nonzero(known)))
    usable = known & np.isfinite(disp)
    d = np.where(usable, disp, -1e9)
    out = {}
    for s in (scale, *[c for c in CANDIDATE_SCALES if c != scale]):
        g = raw / s
        hits = usable & (g < max_disparity) & (np.abs(g - d) <= 1.0)
        out[s] = 100.0 * float(np.count_nonzero(hits)) / n
    return out


def likely_scale(disp: np.ndarray, gt: np.ndarray, scale: float, max_disparity: int) -> float:
    """The stored scale under which the ground truth agrees with the estimate at the most
    pixels (``scale`` itself wins ties)."""
    shares = agreement(disp, gt, scale, max_disparity)
    return max(shares, key=lambda s: (shares[s], s == scale))


#: a --scale the estimate agrees with at under this share (%), while another scale gets
#: over :data:`AGREE_PCT`, is taken for a wrong scale even inside the range
DISAGREE_PCT = 10.0
AGREE_PCT = 50.0


def check_range(disp: np.ndarray, gt: np.ndarray, max_disparity: int, scale: float,
                limit_pct: float = BEYOND_LIMIT_PCT) -> None:
    """EvaluationError saying what to pass when the ground truth (pixels, decoded with
    ``scale``) cannot be what the estimate ``disp`` is scored against: more than
    ``limit_pct`` % of it at or beyond ``max_disparity`` (a stored scale not given, or a
    range too small), or inside the range but agreeing with the estimate nowhere while
    another stored scale agrees almost everywhere (a wrong ``--scale``).

    Such scores would read "100 % bad" with nothing wrong in the method. Which stored scale
    fits is told by the estimate (:func:`agreement`).
    """
    known = gt > 0
    n = int(np.count_nonzero(known))
    if n == 0:
        return
    share = 100.0 * float(np.count_nonzero(known & (gt >= max_disparity))) / n
    shares = agreement(disp, gt, scale, max_disparity)
    better = max(shares, key=lambda s: (shares[s], s == scale))
    top = float(np.percentile(gt[known], 99))
    hint = (f"pass --scale {better:g} (the estimate then agrees at {shares[better]:.0f}% of "
            f"the pixels; Middlebury: Tsukuba 16, Venus 8, Teddy 4)")
    if share <= limit_pct:
        if shares[scale] < DISAGREE_PCT and shares[better] > AGREE_PCT:
            raise EvaluationError(
                f"the ground truth at --scale {scale:g} agrees with the estimate at only "
                f"{shares[scale]:.0f}% of the pixels: a wrong scale? {hint}")
        return
    head = (f"{share:.1f}% of the known ground truth is at or beyond --max-disparity "
            f"{max_disparity} (99th percentile {top:.0f} px at --scale {scale:g})")
    if better != scale:
        raise EvaluationError(f"{head}: it looks stored scaled; {hint}")
    needed = 16 * math.ceil((float(gt[known].max()) + 1) / 16)
    raise EvaluationError(
        f"{head}: the scene is nearer than the range; pass --max-disparity {needed} (or, "
        f"if the ground truth is stored scaled, --scale S for d = value / S)")
