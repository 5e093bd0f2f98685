"""The frame-source flags (``--source``, ``--left-glob``, ``--right-glob``), worded and
checked once for every command that reads stereo pairs (``camera``, ``calibrate``,
``check-rectification``). Only argparse here: building a parser does not import OpenCV.
"""

from __future__ import annotations

import argparse

from stereonav.common.errors import UsageError

__all__ = ["SOURCE_KINDS", "add_source_arguments", "check_source_globs"]

#: what every command's ``--source`` takes (:func:`.sources.open_source`)
SOURCE_KINDS = ("a folder of pairs, a side-by-side video, RUN.mcap, device:N (one "
                "side-by-side camera) or N,M (two cameras), or 'sample' (the bundled "
                "sequence)")


def add_source_arguments(parser: argparse.ArgumentParser, *, required: bool = True,
                         more_kinds: str = "") -> None:
    """Add ``--source`` (``required`` or not; ``more_kinds``: what else this command's
    source takes, appended to :data:`SOURCE_KINDS`), ``--left-glob`` and ``--right-glob``."""
    kinds = SOURCE_KINDS if not more_kinds else f"{SOURCE_KINDS}, {more_kinds}"
    parser.add_argument("--source", required=required, metavar="SOURCE",
                        help=f"where the pairs come from: {kinds}")
    parser.add_argument("--left-glob", metavar="PATTERN",
                        help="a folder whose files are not named as stereonav names them: "
                             "the left images, e.g. '*_L.png' (relative to the folder; "
                             "give --right-glob too)")
    parser.add_argument("--right-glob", metavar="PATTERN",
                        help="the right images of such a folder, e.g. '*_R.png' (give "
                             "--left-glob too)")


def check_source_globs(left_glob: str | None, right_glob: str | None) -> None:
    """Raise :class:`UsageError` unless both globs are given or neither is."""
    if (left_glob is None) != (right_glob is None):
        raise UsageError("give --left-glob and --right-glob together")
