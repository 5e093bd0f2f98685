"""Which pixels of a disparity map the stereo could not match (beyond the paper).

The method assigns every pixel a disparity, and an unmatched pixel usually gets a small
one: "far", hence "free" to the traversability stage. Two kinds are unknown:

- the left band where the right image has no counterpart: left pixel x has its match at
  x - d, outside the right image when x < d (the method's cost there is the truncation
  value, so nothing can be matched; a near wall at the left edge leaves a band as wide as
  its disparity);
- pixels failing a left-right consistency check: the disparity map with the *right* image
  as reference (:func:`right_disparity`: the method run on the horizontally flipped,
  swapped pair) must give, at the matched right pixel x - d, the same d within
  ``tolerance`` pixels. Occlusions, the band above and textureless areas fail it.

:func:`unknown_mask` returns both as one boolean map;
:func:`stereonav.common.method.traversability.traversability` takes it (``unknown=``) to
count unknown pixels as near or to leave them out of the shares. It costs a second
stereo computation per frame.
"""

from __future__ import annotations

import logging

import numpy as np

from stereonav.common.method.stereo import StereoParams, compute_disparity

__all__ = ["right_disparity", "unknown_mask"]

log = logging.getLogger(__name__)


def _gray(img: np.ndarray) -> np.ndarray:
    if img.ndim == 3:
        import cv2

        return cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_BGR2GRAY)
    return img


def right_disparity(left: np.ndarray, right: np.ndarray, params: StereoParams
                    ) -> np.ndarray:
    """The disparity map with the right image as reference: right pixel (x, y) matches
    left pixel (x + d, y). The method itself, on the mirrored, swapped pair."""
    flipped_left = np.ascontiguousarray(_gray(right)[:, ::-1])
    flipped_right = np.ascontiguousarray(_gray(left)[:, ::-1])
    return np.ascontiguousarray(compute_disparity(flipped_left, flipped_right, params)[:, ::-1])


def unknown_mask(left: np.ndarray, right: np.ndarray, params: StereoParams, *,
                 disparity: np.ndarray | None = None, tolerance: int = 1) -> np.ndarray:
    """True where the left-reference map (``disparity``, computed if not given) is not a
    match: ``x - d < 0`` (no counterpart in the right image) or the left-right check
    ``|d_L(x) - d_R(x - d_L(x))| > tolerance`` fails."""
    if isinstance(tolerance, bool) or not isinstance(tolerance, int) or tolerance < 0:
        raise ValueError(f"tolerance must be an integer >= 0 (pixels), got {tolerance!r}")
    d_left = compute_disparity(left, right, params) if disparity is None else disparity
    d_right = right_disparity(left, right, params)
    if d_left.shape != d_right.shape:
        raise ValueError(f"disparity is {d_left.shape}, the pair {d_right.shape}")
    width = d_left.shape[1]
    d_l = d_left.astype(np.int32)
    x_r = np.arange(width, dtype=np.int32)[None, :] - d_l
    outside = x_r < 0
    d_r = np.take_along_axis(d_right, np.clip(x_r, 0, width - 1), axis=1).astype(np.int32)
    mask: np.ndarray = outside | (np.abs(d_l - d_r) > tolerance)
    return mask
