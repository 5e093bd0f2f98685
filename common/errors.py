"""The root of stereonav's errors: catch :class:`StereonavError` to catch them all.

Each area has its own errors module whose classes subclass it (and ``ValueError`` or
``RuntimeError`` where callers rely on that). :class:`UsageError` is bad input from the
person at the command line: a command reports it in one line and exits 2.
:func:`import_extra` imports what an optional extra installs, or says which extra to install.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import ClassVar

__all__ = ["MissingExtraError", "StereonavError", "UsageError", "import_extra"]


class StereonavError(Exception):
    """Any error stereonav raises on purpose; its message says what to change.

    ``exit_code`` is what a command exits with when it stops on this error: 1 (the work
    failed) unless a subclass says otherwise.
    """

    exit_code: ClassVar[int] = 1


class UsageError(StereonavError, ValueError):
    """A bad command-line value or input file; the message says what to pass instead."""

    exit_code: ClassVar[int] = 2


class MissingExtraError(StereonavError, ImportError):
    """A feature needs a package of an optional extra that is not installed."""


def import_extra(module: str, extra: str, what: str) -> ModuleType:
    """``import module`` (a package of the ``extra`` of pyproject.toml), or
    MissingExtraError: "WHAT needs the EXTRA extra: pip install 'stereonav[EXTRA]'"."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(f"{what} needs the {extra} extra: "
                                f"pip install 'stereonav[{extra}]'") from None
