"""Stereo calibration (common/calibration/calibrate.py) on checkerboard pairs rendered with a
known rig (common/datasets/checkerboard.py): the recovered rig, the file the Rectifier reads,
coverage, outliers."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.calibration import calibrate as cal
from stereonav.common.calibration.rectification import Rectifier
from stereonav.common.datasets import checkerboard as cb

RIG = cb.Rig()
BOARD = cb.Board()
SPEC = cal.BoardSpec(BOARD.cols, BOARD.rows, BOARD.square_m)


@pytest.fixture(scope="module")
def renderer() -> cb.Renderer:
    return cb.Renderer(RIG, BOARD)


@pytest.fixture(scope="module")
def coverage(renderer: cb.Renderer) -> cal.Coverage:
    """The corners of 16 rendered views, through the coverage filter the tool uses."""
    cov = cal.Coverage(SPEC, RIG.size)
    rng = np.random.default_rng(5)
    for i, pose in enumerate(cb.calibration_views(RIG, BOARD, 16, seed=1)):
        left, right = renderer.render(pose, 1.0, rng)
        cov.offer(cal.find_board(left, SPEC), cal.find_board(right, SPEC), i)
    return cov


@pytest.fixture(scope="module")
def result(coverage: cal.Coverage) -> cal.Calibration:
    return cal.calibrate(coverage.kept, SPEC, RIG.size, coverage.indices)


@pytest.mark.slow  # the 16 rendered views and their calibration: ~10 s CPU
def test_every_view_is_found_and_enough_are_kept(coverage: cal.Coverage) -> None:
    assert coverage.seen == 16 and coverage.found_both == 16
    assert 10 <= len(coverage.kept) <= 16


@pytest.mark.slow  # the 16 rendered views and their calibration: ~10 s CPU
def test_recovers_focal_length_and_baseline_within_1_percent(result: cal.Calibration) -> None:
    assert result.K1[0, 0] == pytest.approx(RIG.focal_px, rel=0.01)
    assert result.K1[1, 1] == pytest.approx(RIG.focal_px, rel=0.01)
    assert result.K2[0, 0] == pytest.approx(RIG.K2[0, 0], rel=0.01)
    assert result.baseline_m == pytest.approx(RIG.baseline_m, rel=0.01)
    # the rotation between the cameras, to a tenth of a degree
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(result.R @ RIG.R.T)[0]))
    assert angle < 0.1
    assert result.rms_px < 0.3


@pytest.mark.slow  # the 16 rendered views and their calibration: ~10 s CPU
def test_rectified_epipolar_error_is_under_half_a_pixel(result: cal.Calibration) -> None:
    assert result.epipolar_error_px < 0.5
    assert result.epipolar_p95_px < 0.5


@pytest.mark.slow  # the 16 rendered views and their calibration: ~10 s CPU
def test_written_file_rectifies_a_new_view(result: cal.Calibration, renderer: cb.Renderer,
                                           tmp_path: Path) -> None:
    """The file, read by the camera's Rectifier, rectifies a pose never calibrated on: the
    same corner lands on the same row in both images (and did not before)."""
    path = tmp_path / "calib.yaml"
    cal.write_calibration(path, result, mounting={"height_m": 0.5, "pitch_deg": 4.0})
    rect = Rectifier(path)
    assert rect.size == RIG.size
    assert cal.read_mounting(path) == {"height_m": 0.5, "pitch_deg": 4.0}
    pose = cb.pose_at(RIG, BOARD, 300, 260, 0.8, (12.0, -20.0, 6.0))
    left, right = renderer.render(pose, 1.0, np.random.default_rng(9))
    raw_l, raw_r = cal.find_board(left, SPEC), cal.find_board(right, SPEC)
    assert raw_l is not None and raw_r is not None
    raw_dy = np.abs(raw_l[:, 1] - cal.match_orientation(raw_l, raw_r)[:, 1])
    assert np.percentile(raw_dy, 95) > 2.0            # the rig really is not rectified
    rl, rr = rect(left, right)
    cl, cr = cal.find_board(rl, SPEC), cal.find_board(rr, SPEC)
    assert cl is not None and cr is not None
    dy = np.abs(cl[:, 1] - cal.match_orientation(cl, cr)[:, 1])
    assert dy.mean() < 0.5 and np.percentile(dy, 95) < 0.5
    assert rect.focal_px == pytest.approx(result.focal_px)
    assert rect.baseline_m == pytest.approx(RIG.baseline_m, rel=0.01)


@pytest.mark.slow  # the 16 rendered views and their calibration: ~10 s CPU
def test_file_holds_the_report_numbers(result: cal.Calibration, tmp_path: Path) -> None:
    path = tmp_path / "calib.yml"
    cal.write_calibration(path, result)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    try:
        assert fs.getNode("image_width").real() == 640
        assert fs.getNode("rms_px").real() == pytest.approx(result.rms_px)
        assert fs.getNode("board").string() == "9x6"
        np.testing.assert_allclose(fs.getNode("K1").mat(), result.K1)
    finally:
        fs.release()
    assert "baseline        0.12" in result.report()
    assert result.summary()["views"] == result.views


@pytest.mark.slow  # the 16 rendered views and their calibration: ~10 s CPU
def test_outlier_view_is_flagged_and_dropping_it_helps(coverage: cal.Coverage) -> None:
    views = [(a.copy(), b.copy()) for a, b in coverage.kept]
    bad = 3
    views[bad][0][:] += np.random.default_rng(2).normal(0, 1.5, views[bad][0].shape)
    noisy = cal.calibrate(views, SPEC, RIG.size, coverage.indices)
    assert noisy.outliers() == [bad]
    assert "<- outlier" in noisy.report().splitlines()[6 + bad]
    kept, idx = cal.drop_views(views, coverage.indices, noisy.outliers())
    clean = cal.calibrate(kept, SPEC, RIG.size, idx)
    assert clean.outliers() == [] and clean.rms_px < noisy.rms_px / 2
    assert coverage.indices[bad] not in idx


def _corners(u: float, v: float, depth: float,
             tilt: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    pose = cb.pose_at(RIG, BOARD, u, v, depth, tilt)
    px, _ = cv2.projectPoints(BOARD.object_points(), cv2.Rodrigues(pose.R)[0], pose.t,
                              RIG.K1, RIG.D1)
    return px.reshape(-1, 2).astype(np.float32)


def test_coverage_keeps_new_views_and_says_what_is_missing() -> None:
    cov = cal.Coverage(SPEC, RIG.size)
    far = _corners(320, 240, 1.4)
    assert cov.offer(far, far.copy()) is True
    assert cov.offer(far + 1.0, far.copy()) is False           # the same view again
    assert cov.offer(far, None) is False                       # not in the right image
    assert cov.missing() == ["near", "tilted", "corner top-left", "corner top-right",
                             "corner bottom-left", "corner bottom-right"]
    assert cov.offer(_corners(320, 240, 0.5), far) is True    # near
    assert cov.offer(_corners(320, 240, 0.9, (0.0, 35.0, 0.0)), far) is True
    for u, v in ((110, 95), (530, 95), (110, 385), (530, 385)):
        assert cov.offer(_corners(u, v, 1.1), far) is True
    assert cov.missing() == []
    assert not cov.complete(15) and cov.complete(7)
    assert cov.line(15) == ("kept 7/15 views (pairs seen 9, board in both 8); "
                            "coverage complete")


def test_right_corners_numbered_from_the_other_end_are_reordered() -> None:
    left = _corners(320, 240, 1.0)
    right = left - np.float32([40, 0])
    np.testing.assert_array_equal(cal.match_orientation(left, right[::-1].copy()), right)
    np.testing.assert_array_equal(cal.match_orientation(left, right), right)


def test_bad_boards_and_too_few_views_are_refused() -> None:
    assert cal.BoardSpec.parse("9x6", 0.025) == cal.BoardSpec(9, 6, 0.025)
    for text, square, words in (("9x9", 0.04, "square"), ("9", 0.04, "look like 9x6"),
                                ("1x6", 0.04, "inner corners"), ("9x6", 0.0, "> 0")):
        with pytest.raises(cal.CalibrationError, match=words):
            cal.BoardSpec.parse(text, square)
    view = _corners(320, 240, 1.0)
    with pytest.raises(cal.CalibrationError, match="at least 6"):
        cal.calibrate([(view, view)] * 5, SPEC, RIG.size)
    assert cal.find_board(np.full((240, 320), 128, np.uint8), SPEC) is None


@pytest.mark.slow  # the 16 rendered views and their calibration: ~10 s CPU
def test_write_refuses_unknown_suffix_and_missing_folder(result: cal.Calibration,
                                                         tmp_path: Path) -> None:
    with pytest.raises(cal.CalibrationError, match=r"\.yaml"):
        cal.write_calibration(tmp_path / "calib.txt", result)
    with pytest.raises(cal.CalibrationError, match="no folder"):
        cal.write_calibration(tmp_path / "nope" / "calib.yaml", result)


def test_the_mounting_is_read_from_the_calibration_file_and_checked(tmp_path):
    from stereonav.common.calibration.calibrate import read_mounting

    path = tmp_path / "rig.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("focal_px", 277.0)
    fs.write("height_m", 0.6)
    fs.write("pitch_deg", 10)            # an integer node is a number too
    fs.release()
    assert read_mounting(path) == {"height_m": 0.6, "pitch_deg": 10.0}
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("height_m", -2.0)
    fs.release()
    with pytest.raises(cal.CalibrationError, match="height_m = -2 is outside"):
        read_mounting(path)
    with pytest.raises(cal.CalibrationError, match="no calibration file"):
        read_mounting(tmp_path / "missing.yaml")
