"""The method end to end after stereo: a disparity map -> its three windows' shares of near
pixels -> the fuzzy decision (docs/method.md sections 2 and 3)."""

from __future__ import annotations

import numpy as np

from stereonav.common.method.fuzzy import DEFAULT_SYSTEM, Decision, FuzzySystem, decide
from stereonav.common.method.traversability import (
    DEFAULT_BORDER,
    DEFAULT_THRESHOLD,
    Traversability,
    traversability,
)

__all__ = ["decide_from_map"]


def decide_from_map(disp: np.ndarray, max_disparity: int,
                    threshold: float = DEFAULT_THRESHOLD, border: int = DEFAULT_BORDER,
                    system: FuzzySystem = DEFAULT_SYSTEM) -> tuple[Traversability, Decision]:
    """The traversability of ``disp`` (uint8, 0..max_disparity-1) and the decision on it.

    ``threshold`` is in 8-bit units (the paper's 120), ``border`` the excluded frame in
    pixels; errors are those of :func:`traversability` and :func:`decide`.
    """
    t = traversability(disp, max_disparity, threshold, border)
    return t, decide(t.left_pct, t.center_pct, t.right_pct, system)
