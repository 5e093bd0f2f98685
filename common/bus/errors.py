"""Errors of the bus: Zenoh configuration, sessions."""

from __future__ import annotations

from stereonav.common.errors import StereonavError, UsageError

__all__ = ["BusConfigError", "BusError"]


class BusError(StereonavError, RuntimeError):
    """A Zenoh configuration or session that cannot be used (message says what to change)."""


class BusConfigError(BusError, UsageError):
    """Zenoh flags or a config file that cannot be used (bad endpoint, robot id, file):
    bad input, exit 2."""
