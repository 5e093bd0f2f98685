"""Errors of security: certificate creation and access-control configs."""

from __future__ import annotations

from stereonav.common.errors import UsageError

__all__ = ["CertError"]


class CertError(UsageError):
    """Bad input for certificate creation (names, hosts, days, output folder)."""
