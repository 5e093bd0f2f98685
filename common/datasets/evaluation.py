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
