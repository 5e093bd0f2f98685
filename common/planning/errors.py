"""Errors of the planning area."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["PlanningError"]


class PlanningError(UsageError):
    """A planner or monitor parameter that cannot be used; the message names it."""
