"""Sanity limits on what a camera can be, shared by every place a calibration enters
(calibration files, ROS 2 CameraInfo): a value outside them is refused naming the field,
since a stereo rig outside them gives no usable map (docs/reliability.md)."""

from __future__ import annotations

__all__ = ["BASELINE_RANGE_M", "FOCAL_RANGE_PX", "baseline_problem", "focal_problem"]

#: the stereo baselines accepted, metres (a longer one is usually T in millimetres)
BASELINE_RANGE_M = (0.005, 5.0)
#: the focal lengths accepted, pixels (a 60 degree lens on a 4096 px sensor: 3547 px)
FOCAL_RANGE_PX = (1.0, 100_000.0)


def baseline_problem(baseline_m: float) -> str | None:
    """What is wrong with a baseline (metres), or None."""
    lo, hi = BASELINE_RANGE_M
    if lo <= baseline_m <= hi:      # also False for NaN
        return None
    hint = " (is it in millimetres?)" if baseline_m > hi and baseline_m < hi * 1000 else ""
    return f"a baseline of {baseline_m:g} m, outside {lo:g}..{hi:g} m{hint}"


def focal_problem(focal_px: float) -> str | None:
    """What is wrong with a focal length (pixels), or None."""
    lo, hi = FOCAL_RANGE_PX
    if lo <= focal_px <= hi:
        return None
    return f"a focal length of {focal_px:g} px, outside {lo:g}..{hi:g} px"
