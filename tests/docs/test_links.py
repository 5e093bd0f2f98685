"""The README and docs/ hold together: every relative link resolves (file and #anchor),
every repository path they name in code exists, every docs page is linked from the README,
and the README stays short enough to follow."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^[ \t]*```.*?^[ \t]*```", re.S | re.M)
README_MAX_LINES = 350
#: a path of the repository written in inline code: `tests/common/...py`, `deploy/zenoh/`
PATH = re.compile(r"`((?:common|services|tools|tests|deploy|examples|docs)/[^`\s]*)`")
#: what a build writes (it is not in the repository)
GENERATED = ("examples/c/build",)


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to -."""
    text = re.sub(r"[^\w\- ]", "", heading.strip().lower().replace("`", ""))
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    seen: dict[str, int] = {}
    found = set()
    for line in text.splitlines():
        m = re.match(r"#{1,6}\s+(.*)", line)
        if m:
            base = slug(m.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            found.add(base if n == 0 else f"{base}-{n}")
    return found


def relative_links(path: Path) -> list[str]:
    text = FENCE.sub("", path.read_text(encoding="utf-8"))
    return [t for t in LINK.findall(text) if not re.match(r"[a-z][a-z0-9+.-]*:", t)]


def test_slug_and_link_finder_follow_github(tmp_path: Path) -> None:
    assert slug("6. Measured: the paper's rules in 50 random worlds") == \
        "6-measured-the-papers-rules-in-50-random-worlds"
    assert slug("`stereonav drive`") == "stereonav-drive"
    assert slug("Frame sources (`--source`)") == "frame-sources---source"
    text = "[a](x.md) [b](https://e.org) ![img](p.png) [c](#here)\n```\n[d](no.md)\n```\n"
    page = tmp_path / "page.md"
    page.write_text(text, encoding="utf-8")
    assert relative_links(page) == ["x.md", "#here"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path) -> None:
    broken = []
    for target in relative_links(page):
        file_part, _, anchor = target.partition("#")
        dest = (page.parent / file_part).resolve() if file_part else page
        if not dest.exists():
            broken.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading with that anchor in {dest.name}")
    assert not broken, f"{page.relative_to(ROOT)}: {broken}"


def named_paths(text: str) -> list[str]:
    """Repository paths named in inline code (``::test`` and trailing punctuation cut off;
    patterns with ``*``, ``<>``, ``{}`` or ``[]`` left out)."""
    paths = (m.split("::")[0].rstrip(",.:;") for m in PATH.findall(text))
    return [p for p in paths if not re.search(r"[*<>{}\[\]]", p)]


def test_named_paths_are_found() -> None:
    text = "`tests/a/test_b.py::test_c`, `deploy/zenoh/*.json5`, `docs/x.md`. `stereonav x`"
    assert named_paths(text) == ["tests/a/test_b.py", "docs/x.md"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_named_repository_path_exists(page: Path) -> None:
    missing = [p for p in named_paths(page.read_text(encoding="utf-8"))
               if not p.startswith(GENERATED) and not (ROOT / p).exists()]
    assert not missing, f"{page.relative_to(ROOT)} names paths that do not exist: {missing}"


def test_the_readme_links_every_docs_page() -> None:
    linked = {(ROOT / t.partition("#")[0]).resolve()
              for t in relative_links(ROOT / "README.md")}
    missing = [p.name for p in PAGES[1:] if p.resolve() not in linked]
    assert not missing, f"docs pages the README does not link: {missing}"


def test_the_readme_is_short_enough_to_follow() -> None:
    lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines (at most {README_MAX_LINES})"
