"""Errors of metric perception."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["ScanError"]


class ScanError(UsageError):
    """Unusable scan parameters, or a map or camera block a scan cannot be made from (no
    mounting height, sizes that do not match); the message says what to change."""
