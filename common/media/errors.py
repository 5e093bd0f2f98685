"""Errors of frame sources and recordings."""

from __future__ import annotations

from typing import ClassVar

from stereonav.common.errors import UsageError

__all__ = ["CorruptRecordingError", "RecordingError", "SourceError", "SourceReadError"]


class RecordingError(UsageError):
    """A recording cannot be written or read (missing, not MCAP, corrupt or truncated, no
    stereonav channels...)."""


class CorruptRecordingError(RecordingError):
    """A recording whose bytes are damaged past its header (a chunk whose CRC does not match
    or that does not decompress): found while reading, a failure (exit 1) rather than bad
    input."""

    exit_code: ClassVar[int] = 1


class SourceError(UsageError):
    """A source that cannot be opened or read (the message says what to change)."""


class SourceReadError(SourceError):
    """A source that opened fine but failed while being read (an unreadable image, a
    damaged chunk of a recording): a failure, exit 1."""

    exit_code: ClassVar[int] = 1
