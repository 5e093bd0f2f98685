"""``stereonav check-rectification``: verdicts and exit codes on rectified and shifted
pairs."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.datasets.scenes import sample_dir
from stereonav.tools.calibrate import check_rectification


def test_sample_is_good(capsys: pytest.CaptureFixture[str]) -> None:
    assert check_rectification.main(["--source", "sample", "--frames", "3",
                                     "--step", "12"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[1] for ln in lines[:3]] == ["0", "12", "24"]
    assert lines[-1].startswith("overall (3 pairs)  rectification: good")


def test_shifted_pairs_are_poor_exit_1(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    for side in ("left", "right"):
        (tmp_path / side).mkdir()
    for i in range(2):
        left = cv2.imread(str(sample_dir() / "left" / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(sample_dir() / "right" / f"{i:06d}.png"), cv2.IMREAD_GRAYSCALE)
        shifted = cv2.warpAffine(right, np.float32([[1, 0, 0], [0, 1, 2.0]]),
                                 right.shape[::-1], borderMode=cv2.BORDER_REFLECT)
        cv2.imwrite(str(tmp_path / "left" / f"{i:06d}.png"), left)
        cv2.imwrite(str(tmp_path / "right" / f"{i:06d}.png"), shifted)
    assert check_rectification.main(["--source", str(tmp_path), "--json"]) == 1
    body = json.loads(capsys.readouterr().out)
    assert body["verdict"] == "poor" and body["median_px"] == pytest.approx(2.0, abs=0.1)
    assert [f["index"] for f in body["frames"]] == [0, 1]


@pytest.mark.parametrize("argv, words", [
    (["--source", "sample", "--frames", "0"], "--frames"),
    (["--source", "sample", "--calibration", "missing.yaml"], "no calibration file"),
    (["--source", "nowhere"], "no file or folder"),
])
def test_bad_input_is_exit_2(argv: list[str], words: str,
                             capsys: pytest.CaptureFixture[str]) -> None:
    assert check_rectification.main(argv) == 2
    assert words in capsys.readouterr().err


def _true_calibration(path: Path) -> None:
    """The calibration file of the renderer's rig itself (what a perfect calibration finds)."""
    from stereonav.common.calibration import calibrate as cal
    from stereonav.common.datasets import checkerboard as cb

    rig, board = cb.Rig(), cb.Board()
    R1, R2, P1, P2, Q, *_ = cv2.stereoRectify(rig.K1, rig.D1, rig.K2, rig.D2, rig.size,
                                              rig.R, rig.T, flags=cv2.CALIB_ZERO_DISPARITY,
                                              alpha=0.0)
    cal.write_calibration(path, cal.Calibration(
        image_size=rig.size, K1=rig.K1, D1=rig.D1, K2=rig.K2, D2=rig.D2, R=rig.R,
        T=np.asarray(rig.T, float).reshape(3, 1), R1=R1, R2=R2, P1=P1, P2=P2, Q=Q, rms_px=0.0,
        per_view_rms_px=np.zeros((1, 2)), epipolar_error_px=0.0, epipolar_p95_px=0.0,
        views=1, square_m=board.square_m, board=board.pattern))


@pytest.mark.slow  # renders 5 views and checks them twice: ~6 s CPU
def test_the_calibrations_own_checkerboards_are_not_called_poor(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`stereonav calibrate --demo`'s checkerboard pairs, rectified with the rig's true
    calibration: not poor (it said p95 31 px, corners matched one square off), and the same
    pairs 1.5 px out of line are poor."""
    from stereonav.common.datasets import checkerboard as cb

    cb.write_views(tmp_path / "pairs", cb.Rig(), cb.Board(), n=5)
    _true_calibration(tmp_path / "calib.yaml")
    argv = ["--source", str(tmp_path / "pairs"), "--calibration", str(tmp_path / "calib.yaml"),
            "--json"]
    assert check_rectification.main(argv) == 0
    body = json.loads(capsys.readouterr().out)
    assert body["verdict"] in ("good", "fair") and body["p95_px"] < 0.8, body
    assert body["matches"] >= 100

    for path in sorted((tmp_path / "pairs" / "right").glob("*.png")):
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(path), cv2.warpAffine(image, np.float32([[1, 0, 0], [0, 1, 1.5]]),
                                              image.shape[::-1],
                                              borderMode=cv2.BORDER_REPLICATE))
    assert check_rectification.main(argv) == 1
    body = json.loads(capsys.readouterr().out)
    assert body["verdict"] == "poor" and body["median_px"] == pytest.approx(1.5, abs=0.3)
