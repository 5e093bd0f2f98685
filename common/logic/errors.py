"""Errors of the service logic."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["PipelineError"]


class PipelineError(UsageError):
    """Unusable service parameters (bad flag values); the message says what to change."""
