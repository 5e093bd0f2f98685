"""The rectification check (common/calibration/drift.py): vertical disparity of matched
features on rectified pairs (the sample, Middlebury) and on pairs made worse on purpose."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.calibration import drift as rc
from stereonav.common.media.sources import open_source


@pytest.fixture(scope="module")
def frame() -> tuple[np.ndarray, np.ndarray]:
    with open_source("sample", start=12, count=1) as src:
        f = next(iter(src))
    return f.left, f.right


def _warp(image: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    h, w = image.shape[:2]
    return cv2.warpAffine(image, matrix, (w, h), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT)


def test_rectified_sample_is_good(frame: tuple[np.ndarray, np.ndarray]) -> None:
    check = rc.check_pair(*frame)
    assert check.verdict == "good"
    assert check.matches > 200
    assert check.median_px < 0.1 and check.p95_px < 0.3
    assert check.line().startswith("rectification: good: vertical disparity median 0.")


def test_middlebury_pair_is_good(data_dir: Path) -> None:
    d = data_dir / "middlebury" / "teddy"
    check = rc.check_pair(cv2.imread(str(d / "im2.png")), cv2.imread(str(d / "im6.png")))
    assert check.verdict == "good" and check.p95_px < 0.5


@pytest.mark.parametrize("shift, verdict", [(1.5, "poor"), (0.7, "fair")])
def test_vertical_shift_is_measured(frame: tuple[np.ndarray, np.ndarray], shift: float,
                                    verdict: str) -> None:
    left, right = frame
    check = rc.check_pair(left, _warp(right, np.float32([[1, 0, 0], [0, 1, shift]])))
    assert check.median_px == pytest.approx(shift, abs=0.1)
    assert check.verdict == verdict
    if verdict == "poor":
        assert "recalibrate" in check.line()


def test_matches_one_square_off_are_dropped_and_a_tilt_is_kept() -> None:
    """A checkerboard's corners matched to the next row (dy +-30 px, a third of them) are
    not the rectification error; a tilt of the rows (dy from -1.5 to +1.5 px across the
    image) is, and stays whole."""
    rng = np.random.default_rng(1)
    points = rng.uniform([0, 0], [640, 480], (90, 2))
    tilt = (points[:, 0] - 320) / 320 * 1.5 + rng.normal(0, 0.05, 90)
    off = rng.choice([-30.0, 30.0, 31.0], 30)
    dy = np.concatenate([tilt[:60], tilt[60:] + off])
    kept = rc.smooth_error_inliers(points, dy)
    assert kept[:60].all() and not kept[60:].any()


def test_small_rotation_is_poor(frame: tuple[np.ndarray, np.ndarray]) -> None:
    """Half a degree of roll: rows still agree in the middle, not at the sides."""
    left, right = frame
    h, w = right.shape
    check = rc.check_pair(left, _warp(right, cv2.getRotationMatrix2D((w / 2, h / 2), 0.5, 1)))
    assert check.p95_px > 1.0 and check.verdict == "poor"


def test_textureless_pair_is_unknown() -> None:
    flat = np.full((240, 320), 90, np.uint8)
    check = rc.check_pair(flat, flat)
    assert check.verdict == "unknown" and check.matches == 0
    assert "textured scene" in check.line()


def test_verdict_thresholds() -> None:
    many = rc.MIN_MATCHES
    assert rc.summarise(np.full(many, 0.49)).verdict == "good"
    assert rc.summarise(np.full(many, 0.5)).verdict == "fair"
    assert rc.summarise(np.full(many, 1.01)).verdict == "poor"
    assert rc.summarise(np.full(many - 1, 0.1)).verdict == "unknown"
    s = rc.summarise(np.r_[np.zeros(96), np.full(4, -3.0)])   # 4 % outliers
    assert s.median_px == 0.0 and s.p95_px == 0.0 and s.matches == 100
    assert s.as_dict() == {"matches": 100, "median_px": 0.0, "p95_px": s.p95_px,
                           "verdict": "good"}


def test_unusable_images_are_refused(frame: tuple[np.ndarray, np.ndarray]) -> None:
    left, right = frame
    with pytest.raises(ValueError, match="differ in size"):
        rc.check_pair(left, right[:, :-2])
    with pytest.raises(ValueError, match="uint8"):
        rc.check_pair(left.astype(np.float32), right)


def test_periodic_check_runs_once_per_interval(frame: tuple[np.ndarray, np.ndarray],
                                               caplog: pytest.LogCaptureFixture) -> None:
    clock = [100.0]
    checker = rc.PeriodicCheck(60.0, clock=lambda: clock[0])
    assert checker.status() is None
    left, right = frame
    with caplog.at_level("INFO", logger="stereonav.common.calibration.drift"):
        assert checker.offer(left, right, index=7) is True
        assert checker.offer(left, right) is False            # busy, and not due
        checker.wait(30)
        clock[0] += 59.0
        assert checker.offer(left, right) is False            # not due yet
        clock[0] += 1.0
        shifted = cv2.warpAffine(right, np.float32([[1, 0, 0], [0, 1, 1.5]]),
                                 right.shape[::-1], borderMode=cv2.BORDER_REFLECT)
        assert checker.offer(left, shifted, index=8) is True
        checker.wait(30)
    status = checker.status()
    assert status is not None and checker.checks == 2
    assert status["verdict"] == "poor" and status["frame"] == 8
    assert status["median_px"] == pytest.approx(1.5, abs=0.1)
    assert checker.status_fields() == {"rectification": status}
    lines = [(r.levelname, r.getMessage()) for r in caplog.records]
    assert lines[0][0] == "INFO" and "good" in lines[0][1] and "(frame 7)" in lines[0][1]
    assert lines[1][0] == "WARNING" and "recalibrate" in lines[1][1]
    with pytest.raises(ValueError, match="> 0"):
        rc.PeriodicCheck(0)


def test_a_blank_view_is_a_warning_not_an_info_line(caplog: pytest.LogCaptureFixture) -> None:
    """The camera of a NaN calibration published black frames and the drift check only
    said "unknown ... point the camera at a textured scene" at INFO."""
    checker = rc.PeriodicCheck(60.0)
    black = np.zeros((240, 320), np.uint8)
    with caplog.at_level("INFO", logger="stereonav.common.calibration.drift"):
        assert checker.offer(black, black, index=3) is True
        checker.wait(30)
    assert [(r.levelname, "unknown" in r.getMessage()) for r in caplog.records] == [
        ("WARNING", True)]
