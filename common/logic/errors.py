"""Errors of the service logic."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["PacingError", "PipelineError", "VelocityError"]


class PipelineError(UsageError):
    """Unusable service parameters (bad flag values); the message says what to change."""


class VelocityError(UsageError):
    """Unusable velocity limits or policy parameters; the message names the field."""


class PacingError(UsageError):
    """A bad frame rate or replay speed (the message says what to change)."""
