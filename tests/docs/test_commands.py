"""The commands the README and docs/ show are real: every ``stereonav COMMAND`` they write
(in shell blocks and inline code) names a subcommand, and every long flag written after it
is one that the subcommand's ``--help`` lists. A renamed flag or command fails here, not on a
reader's robot."""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from functools import cache
from pathlib import Path

import pytest

from stereonav.tools import cli

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
SHELL = re.compile(r"^[ \t]*```(?:sh|bash|console)\n(.*?)^[ \t]*```$", re.S | re.M)
INLINE = re.compile(r"`([^`\n]+)`")
COMMENT = re.compile(r"(^|\s)#.*")
SEPARATORS = re.compile(r"&&|\|\||[;&|]")


def invocations(text: str) -> list[tuple[str, list[str]]]:
    """(command, long flags) of each ``stereonav COMMAND ...`` in a Markdown text."""
    snippets = []
    for block in SHELL.findall(text):
        snippets += block.replace("\\\n", " ").splitlines()
    snippets += [c for c in INLINE.findall(SHELL.sub("", text)) if "stereonav " in c]
    found = []
    for snippet in snippets:
        for part in SEPARATORS.split(COMMENT.sub("", snippet)):
            try:
                words = shlex.split(part.replace("[", " ").replace("]", " "))
            except ValueError:          # an unbalanced quote in prose: plain words
                words = part.split()
            for i, word in enumerate(words[:-1]):
                command = words[i + 1]
                if (word == "stereonav" or word.endswith("/stereonav")) \
                        and re.fullmatch(r"[a-z][a-z0-9-]*", command):   # not a placeholder
                    flags = [w.split("=")[0] for w in words[i + 2:]
                             if re.fullmatch(r"--[a-z][a-z0-9-]*(=\S*)?", w)]
                    found.append((command, flags))
                    break
    return found


@cache
def help_text(command: str, mode: str = "") -> str:
    """``stereonav COMMAND [MODE] --help`` (a mode such as ``bench --pipeline`` has its own)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()), \
            contextlib.suppress(SystemExit):
        cli.main([command, *([mode] if mode else []), "--help"])
    return out.getvalue()


def test_invocations_are_found_in_blocks_and_inline_code() -> None:
    text = ("Run `stereonav echo --json` or\n```sh\nstereonav camera --source 0,2 \\\n"
            "    --fps 30 && stereonav status --robot '*'   # --not-this\n"
            "stereonav laptop --decide-args \"--stale-ms 300\" [--with-disparity]\n"
            "# stereonav on its own\n```\n"
            "what `stereonav` makes, `x` and `y`, `stereonav NAME: ERROR`\n")
    assert invocations(text) == [("camera", ["--source", "--fps"]), ("status", ["--robot"]),
                                 ("laptop", ["--decide-args", "--with-disparity"]),
                                 ("echo", ["--json"])]


def test_help_text_lists_a_commands_flags() -> None:
    assert "--stale-ms" in help_text("decide")
    assert help_text("no-such-command") == ""
    assert "--load" in help_text("bench", "--pipeline") and "--load" not in help_text("bench")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_command_and_flag_shown_exists(page: Path) -> None:
    wrong = []
    for command, flags in invocations(page.read_text(encoding="utf-8")):
        text = help_text(command) + (help_text(command, flags[0]) if flags else "")
        if not text:
            wrong.append(f"stereonav {command}: no such command")
            continue
        wrong += [f"stereonav {command} {flag}: no such flag" for flag in flags
                  if not re.search(re.escape(flag) + r"(?![a-z0-9-])", text)]
    assert not wrong, f"{page.relative_to(ROOT)}: {sorted(set(wrong))}"
