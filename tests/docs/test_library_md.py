"""docs/library.md's examples run as written: every ```python block, top to bottom, in one
namespace (as a reader pastes them into one session)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "library.md"
BLOCK = re.compile(r"^```python\n(.*?)^```$", re.S | re.M)


def python_blocks(text: str) -> list[tuple[int, str]]:
    """(first line number, code) of each ```python block of a Markdown text."""
    return [(text.count("\n", 0, m.start(1)) + 1, m.group(1)) for m in BLOCK.finditer(text)]


def test_the_extractor_finds_blocks_and_their_lines() -> None:
    text = "intro\n```python\nx = 1\n```\n```sh\nls\n```\n```python\ny = 2\nz = 3\n```\n"
    assert python_blocks(text) == [(3, "x = 1\n"), (9, "y = 2\nz = 3\n")]


def test_every_python_example_of_library_md_runs() -> None:
    blocks = python_blocks(PAGE.read_text(encoding="utf-8"))
    assert len(blocks) >= 8, "docs/library.md lost its examples"
    namespace: dict[str, object] = {"__name__": "library_md"}
    for line, code in blocks:
        # padded so that a failing example's traceback names docs/library.md and its line
        compiled = compile("\n" * (line - 1) + code, str(PAGE), "exec")
        exec(compiled, namespace)
