"""``stereonav synth``: files, manifest, ground truth formats, bad flags."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.datasets import scenes
from stereonav.tools.bench import synth


def test_writes_sequence(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert synth.main([str(out), "--frames", "5", "--seed", "3"]) == 0
    assert "wrote 5 frames" in capsys.readouterr().out
    for sub in ("left", "right", "disparity"):
        assert sorted(p.name for p in (out / sub).iterdir()) == [f"{i:06d}.png" for i in range(5)]
    m = scenes.load_manifest(out)
    assert m["camera"]["focal_px"] == 277.0 and m["camera"]["baseline_m"] == 0.12
    assert m["generator"]["seed"] == 3 and m["disparity"] == {"format": "png16", "scale": 256}
    assert [f["scenario"] for f in m["frames"]] == list(scenes.SCENARIOS)
    assert scenes.expected_actions(m) == ["forward", "right", "left", "forward", "backward"]
    fr = m["frames"][1]
    assert set(fr["truth"]) == {"left_pct", "center_pct", "right_pct", "angle_deg", "backward",
                                "action"}
    assert fr["truth"]["right_pct"] < 5 and fr["truth"]["left_pct"] > 35
    left = cv2.imread(str(out / fr["left"]), cv2.IMREAD_UNCHANGED)
    assert left.dtype == np.uint8 and left.shape == (240, 320)
    # the 16-bit ground truth decodes to the generator's disparity within 1/512 px
    scene = scenes.scene_for_frame(m, 1)
    r = scenes.render(scene)
    assert np.array_equal(left, r.left)
    gt = synth.read_disparity(out / fr["disparity"])
    assert np.abs(gt - r.disparity).max() <= 1 / 512 + 1e-6


def test_npy_none_and_size(tmp_path: Path) -> None:
    out = tmp_path / "npy"
    args = [str(out), "--scenario", "left", "--frames", "3", "--width", "200", "--height",
            "150", "--disparity", "npy", "--noise", "0"]
    assert synth.main(args) == 0
    m = json.loads((out / "manifest.json").read_text())
    assert m["camera"]["width"] == 200 and m["camera"]["focal_px"] == pytest.approx(173.125)
    assert [f["progress"] for f in m["frames"]] == [0.0, 0.5, 1.0]
    gt = synth.read_disparity(out / m["frames"][2]["disparity"])
    assert gt.dtype == np.float32 and gt.shape == (150, 200)
    assert np.array_equal(gt, scenes.render_disparity(scenes.scene_for_frame(m, 2)))
    # rerun with fewer frames and no ground truth: stale files go
    assert synth.main([str(out), "--scenario", "open", "--frames", "2", "--disparity",
                       "none"]) == 0
    assert len(list((out / "left").iterdir())) == 2
    assert not list((out / "disparity").glob("*.npy"))
    m = scenes.load_manifest(out)
    assert m["disparity"] is None and "disparity" not in m["frames"][0]


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--frames", "0"], "--frames"),
        (["--frames", "x"], "invalid int"),
        (["--scenario", "sideways"], "invalid choice"),
        (["--width", "10"], "--width"),
        (["--width", "100", "--max-disparity", "64"], "too narrow"),
        (["--max-disparity", "1"], "--max-disparity"),
        (["--noise", "-1"], "--noise"),
        (["--baseline-m", "0"], "--baseline-m"),
        (["--disparity", "tiff"], "invalid choice"),
    ],
)
def test_bad_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str],
                   message: str) -> None:
    assert synth.main([str(tmp_path / "o"), *flags]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "o" / "manifest.json").exists()


def test_usage(capsys: pytest.CaptureFixture[str]) -> None:
    assert synth.main([]) == 2
    assert "OUT_DIR" in capsys.readouterr().err
    assert synth.main(["--help"]) == 0
    assert "--scenario" in capsys.readouterr().out


def test_refuses_foreign_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "mine.txt").write_text("keep me")
    assert synth.main([str(tmp_path), "--frames", "1"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (tmp_path / "mine.txt").read_text() == "keep me"
    (tmp_path / "file").write_text("x")
    assert synth.main([str(tmp_path / "file"), "--frames", "1"]) == 2


def test_cli_dispatch(tmp_path: Path) -> None:
    from stereonav.tools.cli import main

    assert main(["synth", str(tmp_path / "c"), "--frames", "1", "--scenario", "everywhere"]) == 0
    assert scenes.expected_actions(scenes.load_manifest(tmp_path / "c")) == ["backward"]
