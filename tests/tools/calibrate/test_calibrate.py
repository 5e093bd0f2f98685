"""``stereonav calibrate``: the demo rig from rendered pairs to a calibration file the
camera reads; bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import pytest

from stereonav.common.calibration.rectification import Rectifier
from stereonav.common.datasets import checkerboard as cb
from stereonav.common.datasets.scenes import sample_dir
from stereonav.tools.calibrate import calibrate


@pytest.mark.slow  # whole-tool calibrations: ~10 s of CPU each
def test_demo_pairs_calibrate_to_the_known_rig(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    demo = tmp_path / "demo"
    assert calibrate.main(["--demo", str(demo)]) == 0
    out = capsys.readouterr().out
    assert "wrote 18 pairs" in out and "--board 9x6 --square-m 0.04" in out
    assert len(list((demo / "left").glob("*.png"))) == 18

    path = tmp_path / "calib.yaml"
    assert calibrate.main(["--source", str(demo), "--board", "9x6", "--square-m", "0.04",
                           "-o", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    report = json.loads(captured.out)
    rig = cb.Rig()
    assert report["fx_left"] == pytest.approx(rig.focal_px, rel=0.01)
    assert report["baseline_m"] == pytest.approx(rig.baseline_m, rel=0.01)
    assert report["epipolar_error_px"] < 0.5 and report["rms_px"] < 0.3
    assert report["views"] >= 10 and report["output"] == str(path)
    assert "kept" in captured.err                     # the progress line
    rect = Rectifier(path)
    assert rect.size == (640, 480) and rect.baseline_m == pytest.approx(0.12, rel=0.01)

    # the text report: focal, baseline, per-view errors
    assert calibrate.main(["--source", str(demo), "--board", "9x6", "--square-m", "0.04",
                           "-o", str(tmp_path / "again.yml")]) == 0
    text = capsys.readouterr().out
    assert "baseline        0.1" in text and "per view RMS" in text
    assert "wrote " in text and "--calibration" in text


def test_no_board_in_the_pairs_is_exit_2(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    pairs = tmp_path / "pairs"
    for side in ("left", "right"):
        (pairs / side).mkdir(parents=True)
        for i in range(4):
            shutil.copy(sample_dir() / side / f"{i:06d}.png", pairs / side)
    code = calibrate.main(["--source", str(pairs), "--board", "9x6", "--square-m", "0.04",
                           "-o", str(tmp_path / "c.yaml")])
    assert code == 2
    err = capsys.readouterr().err
    assert "kept 0/20 views (pairs seen 4, board in both 0)" in err
    assert "at least 6" in err
    assert not (tmp_path / "c.yaml").exists()


@pytest.mark.parametrize("argv, words", [
    (["--board", "9x6", "--square-m", "0.04", "-o", "x.yaml"], "give --source"),
    (["--source", "sample", "--board", "9x9", "--square-m", "0.04", "-o", "x.yaml"],
     "square"),
    (["--source", "sample", "--board", "9x6", "--square-m", "-1", "-o", "x.yaml"], "> 0"),
    (["--source", "sample", "--board", "9x6", "--square-m", "0.04", "-o", "x.txt"],
     ".yaml"),
    (["--source", "sample", "--board", "9x6", "--square-m", "0.04", "-o", "x.yaml",
      "--views", "3"], "--views"),
    (["--source", "nowhere", "--board", "9x6", "--square-m", "0.04", "-o", "x.yaml"],
     "no file or folder"),
])
def test_bad_input_is_exit_2(argv: list[str], words: str, tmp_path: Path,
                             monkeypatch: pytest.MonkeyPatch,
                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    assert calibrate.main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("stereonav calibrate: ") and words in err


@pytest.mark.slow  # whole-tool calibrations: ~10 s of CPU each
def test_outliers_are_offered_for_dropping(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """A blurred pair gives a view whose corners are off: flagged, then dropped."""
    folder = tmp_path / "pairs"
    rig, board = cb.Rig(), cb.Board()
    cb.write_views(folder, rig, board, n=12, seed=4)
    bad = folder / "left" / "000005.png"
    img = cv2.imread(str(bad), cv2.IMREAD_GRAYSCALE)
    h, w = img.shape
    # a lens that moved for one shot: the left image of view 5 shifted and slightly scaled
    m = cv2.getRotationMatrix2D((w / 2, h / 2), 0.8, 1.02)
    cv2.imwrite(str(bad), cv2.warpAffine(img, m, (w, h), borderMode=cv2.BORDER_REPLICATE))
    args = ["--source", str(folder), "--board", "9x6", "--square-m", "0.04",
            "-o", str(tmp_path / "c.yaml"), "--json", "--min-distance", "0"]
    assert calibrate.main(args) == 0
    first = capsys.readouterr()
    report = json.loads(first.out)
    flagged = [report["source_frames"][i] for i in report["outliers"]]
    assert flagged == [5]
    assert "--drop-outliers calibrates without them" in first.err
    assert calibrate.main([*args, "--drop-outliers"]) == 0
    second = json.loads(capsys.readouterr().out)
    assert 5 not in second["source_frames"] and second["outliers"] == []
    assert second["rms_px"] < report["rms_px"]
