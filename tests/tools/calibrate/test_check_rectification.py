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
