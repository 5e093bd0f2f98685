"""The root of stereonav's errors: catch :class:`StereonavError` to catch them all.

Each area has its own errors module whose classes subclass it (and ``ValueError`` or
``RuntimeError`` where callers rely on that). :class:`UsageError` is bad input from the
person at the command line: a command reports it in one line and exits 2.
"""

from __future__ import annotations

__all__ = ["StereonavError", "UsageError"]


class StereonavError(Exception):
    """Any error stereonav raises on purpose; its message says what to change."""


class UsageError(StereonavError, ValueError):
    """A bad command-line value or input file; the message says what to pass instead."""
