"""media/options.py: one wording and one check of the source flags for every command."""

from __future__ import annotations

import argparse

import pytest

from stereonav.common.errors import UsageError
from stereonav.common.media.options import (
    SOURCE_KINDS,
    add_source_arguments,
    check_source_globs,
)
from stereonav.services import camera
from stereonav.tools.calibrate import calibrate, check_rectification


def _help(parser: argparse.ArgumentParser, flag: str) -> str:
    (action,) = [a for a in parser._actions if flag in a.option_strings]
    return str(action.help)


def test_the_flags_parse_and_source_can_be_optional():
    parser = argparse.ArgumentParser()
    add_source_arguments(parser)
    args = parser.parse_args(["--source", "pairs/", "--left-glob", "*_L.png",
                              "--right-glob", "*_R.png"])
    assert (args.source, args.left_glob, args.right_glob) == ("pairs/", "*_L.png", "*_R.png")
    with pytest.raises(SystemExit):
        parser.parse_args([])
    optional = argparse.ArgumentParser()
    add_source_arguments(optional, required=False, more_kinds="or ros2:L,R")
    assert optional.parse_args([]).source is None
    assert _help(optional, "--source").endswith(f"{SOURCE_KINDS}, or ros2:L,R")


@pytest.mark.parametrize(("left", "right"), [("*_L.png", None), (None, "*_R.png")])
def test_one_glob_without_the_other_is_a_usage_error(left, right):
    with pytest.raises(UsageError, match="give --left-glob and --right-glob together") as info:
        check_source_globs(left, right)
    assert info.value.exit_code == 2


def test_both_or_neither_glob_pass():
    check_source_globs(None, None)
    check_source_globs("*_L.png", "*_R.png")


def test_every_command_reading_pairs_words_the_flags_the_same():
    parsers = {"camera": camera.build_parser(), "calibrate": calibrate.build_parser(),
               "check-rectification": check_rectification.build_parser()}
    for flag in ("--left-glob", "--right-glob"):
        assert len({_help(p, flag) for p in parsers.values()}) == 1, flag
    for name, parser in parsers.items():
        source_help = _help(parser, "--source")
        assert source_help.startswith(f"where the pairs come from: {SOURCE_KINDS}"), name
    assert "ros2:" in _help(parsers["camera"], "--source")
