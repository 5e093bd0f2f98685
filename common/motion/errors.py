"""Errors of the motion model."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["MotionError"]


class MotionError(UsageError):
    """A pose, a velocity or a time step that cannot be integrated (not finite, a negative
    or huge step, time running backwards)."""
