"""Folders of random stereo pairs on disk, for the frame-source and rectification tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np


def noise(seed: int, shape: tuple[int, ...] = (48, 64)) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)


def write_pairs(root: Path, lname: str, rname: str, n: int, ext: str = ".png"
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """``n`` random pairs as ``root/lname/0000.png`` ... and ``root/rname/...``."""
    (root / lname).mkdir(parents=True)
    (root / rname).mkdir(parents=True)
    pairs = []
    for i in range(n):
        left, right = noise(2 * i), noise(2 * i + 1)
        # names sort by text: 2 < 10 must not matter, the zero padding decides
        cv2.imwrite(str(root / lname / f"{i:04d}{ext}"), left)
        cv2.imwrite(str(root / rname / f"{i:04d}{ext}"), right)
        pairs.append((left, right))
    return pairs
