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


def test_an_image_declaring_20000_by_20000_is_one_line_not_gigabytes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 389 KB PNG pair declaring 20000 x 20000 took check-rectification to 2.4 GB and
    calibrate to 5.9 GB, then an out-of-memory traceback. Now refused from its header."""
    import resource

    from stereonav.tools.calibrate import calibrate
    from tests.support.bombs import png_declaring

    for side in ("left", "right"):
        png_declaring(tmp_path / "pairs" / side / "000000.png", 20000, 20000)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # found while reading the source, like an unreadable image: exit 1, one line
    assert check_rectification.main(["--source", str(tmp_path / "pairs")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.endswith("declares 20000x20000 exceeds the limit 4096x4096 (not decoded)"), err
    assert len(err.splitlines()) == 1
    assert calibrate.main(["--source", str(tmp_path / "pairs"), "--board", "9x6",
                           "--square-m", "0.04", "-o", str(tmp_path / "c.yaml")]) in (1, 2)
    err = capsys.readouterr().err
    assert "exceeds the limit 4096x4096" in err and "Traceback" not in err
    assert (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024 < 200


_RIG = {"K1": "[277., 0., 160., 0., 277., 120., 0., 0., 1.]",
        "K2": "[277., 0., 160., 0., 277., 120., 0., 0., 1.]",
        "R": "[1., 0., 0., 0., 1., 0., 0., 0., 1.]", "T": "[-0.12, 0., 0.]"}
_ZERO_P = "[" + ", ".join(["0."] * 12) + "]"


@pytest.mark.parametrize("override, words", [
    ({"T": "[0., 0., 0.]"}, "T gives a baseline of 0 m, outside 0.005..5 m"),
    ({"D1": "[" + ", ".join(["0."] * 1000) + "]"}, "D1 has 1000 values, at most 16"),
    ({"R1": _RIG["R"], "R2": _RIG["R"], "P1": _ZERO_P, "P2": _ZERO_P},
     "P1 focal lengths must be > 0 px"),
    ({"K1": "'abc'"}, "K1 must be numbers, got text 'abc'"),
    ({"K1": "!!opencv-matrix\n   rows: 100000\n   cols: 100000\n   dt: d\n   data: [1., 2.]"},
     "K1 declares 100000 x 100000 values"),
])
def test_a_bad_calibration_is_one_line_not_a_cv2_traceback(
        override: dict[str, str], words: str, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Each of these was a cv2 traceback, exit 1, in calibrate, check-rectification and
    camera (all read the file through the Rectifier)."""
    path = tmp_path / "bad.yaml"
    path.write_text("%YAML:1.0\n---\n" + "".join(
        f"{k}: {v}\n" for k, v in {**_RIG, **override}.items()))
    assert check_rectification.main(["--source", "sample", "--calibration", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert words in err and len(err.splitlines()) == 1 and "Traceback" not in err, err
