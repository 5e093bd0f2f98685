"""Errors of the simulator."""

from __future__ import annotations

from stereonav.common.errors import StereonavError, UsageError

__all__ = ["SimError", "WorldError"]


class WorldError(UsageError):
    """A world file (or world value) that cannot be used; the message names the field,
    e.g. ``obstacles[1].radius: must be > 0, got -0.3``."""


class SimError(StereonavError, RuntimeError):
    """A run that could not be done (services not up, a child failed); exit code 1."""
