"""The README's demo output is what ``stereonav demo`` prints: each decision row shown is
the method's decision on that sample frame, in demo's own format, and the summary lines
are demo's."""

from __future__ import annotations

import re
from pathlib import Path

from stereonav.common import compute_disparity, decide_from_map
from stereonav.common.datasets.scenes import expected_actions
from stereonav.common.media.sources import open_source
from stereonav.common.wire import messages
from stereonav.tools.run import demo

ROOT = Path(__file__).resolve().parents[2]
BLOCK = re.compile(r"^```\n(router tcp/.*?^demo ok\n)```$", re.S | re.M)
ROW = re.compile(r"\s+(\d+)\s+(\w+)\s+([+-]\d+\.\d) deg\s+back (\d\.\d\d)\s+T\s+(\S+)\s+(\S+)"
                 r"\s+(\S+) %\s+(\S+) ms\s+ok")


def demo_block() -> list[str]:
    found = BLOCK.findall((ROOT / "README.md").read_text(encoding="utf-8"))
    assert len(found) == 1, "the README shows the demo's output once"
    return found[0].splitlines()


def test_the_decision_rows_are_the_methods_decisions_on_the_sample() -> None:
    rows = [(ln, m) for ln in demo_block() if (m := ROW.fullmatch(ln))]
    assert len(rows) >= 3
    expected = expected_actions()
    for line, match in rows:
        seq, *_, latency = match.groups()
        frame = next(iter(open_source("sample", start=int(seq), count=1)))
        windows, decision = decide_from_map(compute_disparity(frame.left, frame.right), 64)
        d = messages.Direction("robot", int(seq), 1, decision.angle_deg, decision.backward,
                               decision.action, windows.left_pct, windows.center_pct,
                               windows.right_pct, float(latency))
        assert demo.format_decision(d, expected[int(seq)]) == line


def test_the_summary_is_demos() -> None:
    lines = demo_block()
    expected = expected_actions()
    tally = demo.Tally(expected)
    for seq, action in enumerate(expected):
        tally.add(messages.Direction("robot", seq, 1, 0.0, 0.5, action, 0, 0, 0, 10.0))
    (agree, latency), ok = demo.summary(tally, sent=60)
    assert ok and agree in lines and lines[-1] == "demo ok"
    shown = next(ln for ln in lines if ln.startswith("latency"))
    assert shown.split(":")[0] == latency.split(":")[0]


def test_the_extras_the_readme_names_are_pyprojects_and_each_has_its_row() -> None:
    import tomllib

    extras = set(tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
                 ["project"]["optional-dependencies"])
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    named = {e for group in re.findall(r"\.\[([a-z0-9,-]+)\]", text) for e in group.split(",")}
    named |= set(re.findall(r"`\[([a-z0-9-]+)\]`", text))
    assert named and named <= extras, f"the README names extras pyproject lacks: {named - extras}"
    rows = set(re.findall(r"^\| `\[([a-z0-9-]+)\]` \|", text, re.M))
    assert extras - {"all"} <= rows, f"extras without a row in the README's table: " \
                                     f"{sorted(extras - {'all'} - rows)}"
