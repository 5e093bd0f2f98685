"""Errors of the method: bad inputs to traversability and the fuzzy decision."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["FuzzyError", "StereoError", "TraversabilityError"]


class FuzzyError(UsageError):
    """Bad input to the fuzzy decision, or an inconsistent :class:`FuzzySystem`."""


class TraversabilityError(UsageError):
    """Unusable disparity map, threshold or window geometry."""


class StereoError(UsageError):
    """Unusable stereo parameters or images (sizes, types, a map too narrow for max_disparity)."""
