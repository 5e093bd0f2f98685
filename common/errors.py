"""The root of stereonav's errors: catch :class:`StereonavError` to catch them all.

Each area has its own errors module whose classes subclass it (and ``ValueError`` or
``RuntimeError`` where callers rely on that). :class:`UsageError` is bad input from the
person at the command line: a command reports it in one line and exits 2.
"""

from __future__ import annotations

from typing import ClassVar

__all__ = ["StereonavError", "UsageError"]


class StereonavError(Exception):
    """Any error stereonav raises on purpose; its message says what to change.

    ``exit_code`` is what a command exits with when it stops on this error: 1 (the work
    failed) unless a subclass says otherwise.
    """

    exit_code: ClassVar[int] = 1


class UsageError(StereonavError, ValueError):
    """A bad command-line value or input file; the message says what to pass instead."""

    exit_code: ClassVar[int] = 2
