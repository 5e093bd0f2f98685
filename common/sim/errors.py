"""Errors of the simulator."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["WorldError"]


class WorldError(UsageError):
    """A world file (or world value) that cannot be used; the message names the field,
    e.g. ``obstacles[1].radius: must be > 0, got -0.3``."""
