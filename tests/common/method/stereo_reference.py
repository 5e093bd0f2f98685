"""Plain float64 reference of docs/method.md section 1, for testing method/stereo.py.

Written straight from the text, independent of the library: numpy only (OpenCV only for
BGR -> gray, no OpenCV filters), ``np.pad(mode="symmetric")`` for the abc|cba borders,
one loop over d, float64 everywhere. Slow; use it on small images.
"""

from __future__ import annotations

import cv2
import numpy as np


def gray(image: np.ndarray) -> np.ndarray:
    """BGR -> gray as the spec says: cv2.COLOR_BGR2GRAY (its rounding is OpenCV's own)."""
    if image.ndim == 2:
        return image.astype(np.uint8)
    return cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_BGR2GRAY)


def correlate_rows(img: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """out[y, x] = sum_k kernel[k] * img[y, x + k - r], borders abc|cba."""
    r = len(kernel) // 2
    padded = np.pad(img, ((0, 0), (r, r)), mode="symmetric")
    out = np.zeros(img.shape, np.float64)
    w = img.shape[1]
    for k, weight in enumerate(kernel):
        out += weight * padded[:, k : k + w]
    return out


def correlate_cols(img: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    return correlate_rows(img.T, kernel).T


def log_response(img: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    radius = int(4 * sigma + 0.5)
    x = np.arange(-radius, radius + 1, dtype=np.float64)
    g = np.exp(-0.5 * x**2 / sigma**2)
    g /= g.sum()
    g2 = g * (x**2 - sigma**2) / sigma**4
    f = img.astype(np.float64)
    return correlate_cols(correlate_rows(f, g2), g) + correlate_cols(correlate_rows(f, g), g2)


def edges(img: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    pos = log_response(img, sigma) > 0
    e = np.zeros(pos.shape, bool)
    e[:, :-1] |= pos[:, :-1] != pos[:, 1:]
    e[:-1, :] |= pos[:-1, :] != pos[1:, :]
    return e


def enhance(img: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    out = img.copy()
    out[edges(img, sigma)] = 255
    return out


def aggregated_costs(
    left: np.ndarray,
    right: np.ndarray,
    max_disparity: int,
    window: int = 19,
    truncation: float = 0.04,
):
    """Yield (d, aggregated cost slice) for d = 0 .. D-1 (float64 H x W)."""
    r = window // 2
    sigma = r / 3.0
    k = np.arange(-r, r + 1, dtype=np.float64)
    weights = np.exp(-(k**2) / (2 * sigma**2))
    weights /= weights.sum()
    lf = left.astype(np.float64)
    rf = right.astype(np.float64)
    h, w = lf.shape
    trunc = truncation * 255.0
    for d in range(max_disparity):
        cost = np.full((h, w), trunc)
        cost[:, d:] = np.minimum(np.abs(lf[:, d:] - rf[:, : w - d]), trunc)
        yield d, correlate_cols(correlate_rows(cost, weights), weights)


def disparity(
    left: np.ndarray,
    right: np.ndarray,
    max_disparity: int = 64,
    window: int = 19,
    truncation: float = 0.04,
    log_sigma: float = 2.0,
    enhance_images: bool = True,
) -> np.ndarray:
    lg, rg = gray(left), gray(right)
    if enhance_images:
        lg, rg = enhance(lg, log_sigma), enhance(rg, log_sigma)
    best = np.full(lg.shape, np.inf)
    arg = np.zeros(lg.shape, np.uint8)
    for d, agg in aggregated_costs(lg, rg, max_disparity, window, truncation):
        better = agg < best  # strict: ties keep the smaller d
        best[better] = agg[better]
        arg[better] = d
    return arg
