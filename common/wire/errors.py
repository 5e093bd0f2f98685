"""Errors of the wire format."""

from __future__ import annotations

from typing import ClassVar

from stereonav.common.errors import StereonavError, UsageError

__all__ = ["KeyExprError", "MessageError"]


class MessageError(StereonavError, ValueError):
    """A message that cannot be encoded or decoded; ``reason`` is one of ``REASONS``.

    ``str(err)`` is a one-line explanation for the log, ending with ``[reason]``. A command
    that reads a message from the user's input exits 2 on it.
    """

    exit_code: ClassVar[int] = 2

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{detail} [{reason}]")
        self.reason = reason
        self.detail = detail

    def __reduce__(self) -> tuple[type[MessageError], tuple[str, str]]:
        return (type(self), (self.reason, self.detail))


class KeyExprError(UsageError):
    """A robot id, service name or key expression that is not one of stereonav's."""
