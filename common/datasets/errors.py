"""Errors of synthetic scenes, the sample and evaluation."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["EvaluationError", "SceneError"]


class EvaluationError(UsageError):
    """Inputs that cannot be scored (shapes differ, empty region, bad scale...)."""


class SceneError(UsageError):
    """A scene, camera or manifest that cannot be used (the message says what to change)."""
