"""Errors of calibration: checkerboard input, calibration files."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["CalibrationError"]


class CalibrationError(UsageError):
    """Calibration input that cannot work (too few views, bad board, no file, a file that
    does not describe a stereo rig); the message says what to change."""
