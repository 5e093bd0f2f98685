"""``python -m stereonav.tools.bench.bandwidth``: message sizes per encoding and the Mbit/s
they need."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.tools.bench import bandwidth


def test_sizes_follow_the_encodings() -> None:
    rows = bandwidth.measure(sizes=((160, 120),), rate_hz=30, frames_per_size=2)
    by = {r["encoding"]: r for r in rows if r["topic"] == "pair"}
    raw = int(by["mono8"]["bytes"])
    assert 2 * 160 * 120 <= raw < 2 * 160 * 120 + 1024  # two gray images + a few fields
    assert int(by["jpeg q=75"]["bytes"]) < int(by["jpeg q=90"]["bytes"]) < raw
    assert int(by["png"]["bytes"]) < raw
    assert by["mono8"]["mbit_s"] == pytest.approx(raw * 8 * 30 / 1e6, abs=0.01)
    disparity = next(r for r in rows if r["topic"] == "disparity")
    assert 160 * 120 <= int(disparity["bytes"]) < 160 * 120 + 1024
    assert "| pair | 160x120 | mono8 |" in bandwidth.table(rows, 30)


def test_a_real_pair_is_resized(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur(rng.integers(0, 255, (300, 400), dtype=np.uint8), (5, 5), 0)
    for name in ("l.png", "r.png"):
        cv2.imwrite(str(tmp_path / name), img)
    rows = bandwidth.measure(sizes=((200, 150),), pair_files=(str(tmp_path / "l.png"),
                                                               str(tmp_path / "r.png")))
    assert rows[0]["size"] == "200x150" and rows[0]["source"] == "l.png resized"
    assert int(rows[0]["bytes"]) >= 2 * 200 * 150


def test_cli(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    assert bandwidth.main(["--rate", "0"]) == 2
    assert "--rate" in capsys.readouterr().err
    assert bandwidth.main(["--pair", str(tmp_path / "no.png"), str(tmp_path / "no.png")]) == 2
    assert "cannot read image" in capsys.readouterr().err
    assert bandwidth.main(["--frames", "1", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["size"] for r in rows} == {"320x240", "640x480"}
