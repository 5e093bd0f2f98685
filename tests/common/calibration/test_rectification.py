"""Rectification (common/calibration/rectification.py) through the frame sources that apply
it: identity, given R1/R2/P1/P2, stereoRectify from R and T, and bad files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.calibration.errors import CalibrationError
from stereonav.common.calibration.rectification import Rectifier
from stereonav.common.media.sources import SourceError, open_source
from tests.support.pairs import write_pairs

K = np.array([[80.0, 0.0, 39.5], [0.0, 80.0, 29.5], [0.0, 0.0, 1.0]])


def _write_calib(path: Path, **mats: np.ndarray | tuple[int, int]) -> Path:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name, value in mats.items():
        if name == "image_size":
            fs.write(name, np.array(value, np.float64).reshape(1, 2))
        else:
            fs.write(name, np.asarray(value, np.float64))
    fs.release()
    return path


def _rot_y(deg: float) -> np.ndarray:
    r, _ = cv2.Rodrigues(np.array([0.0, np.deg2rad(deg), 0.0]))
    return r


def _textured(seed: int, shape: tuple[int, int] = (60, 80)) -> np.ndarray:
    small = np.random.default_rng(seed).integers(0, 256, (shape[0] // 4, shape[1] // 4))
    return cv2.resize(small.astype(np.uint8), (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def test_identity_calibration_keeps_images(tmp_path: Path) -> None:
    write_pairs(tmp_path, "left", "right", 1)
    left, right = _textured(1), _textured(2)
    cv2.imwrite(str(tmp_path / "left" / "0000.png"), left)
    cv2.imwrite(str(tmp_path / "right" / "0000.png"), right)
    for ext in (".yml", ".xml"):
        calib = _write_calib(
            tmp_path / f"calib{ext}", K1=K, D1=np.zeros((1, 5)), K2=K, D2=np.zeros((1, 5)),
            R=np.eye(3), T=np.array([[-0.12], [0.0], [0.0]]), image_size=(80, 60),
        )
        f = next(open_source(tmp_path, calibration=calib))
        assert np.array_equal(f.left, left) and np.array_equal(f.right, right)


def test_given_rectification_rotation(tmp_path: Path) -> None:
    left, right = _textured(3), _textured(4)
    cv2.imwrite(str(tmp_path / "im0.png"), left)
    cv2.imwrite(str(tmp_path / "im1.png"), right)
    r2 = _rot_y(4.0)
    p1 = np.hstack([K, np.zeros((3, 1))])
    p2 = np.hstack([K, np.array([[-80.0 * 0.12], [0.0], [0.0]])])
    calib = _write_calib(tmp_path / "c.yml", M1=K, M2=K, R1=np.eye(3), R2=r2, P1=p1, P2=p2)
    rect = Rectifier(calib)
    f = next(open_source(tmp_path, calibration=rect))
    assert np.array_equal(f.left, left)
    # rectified(x) = raw(K R2^T K^-1 x): a homography warp by H = K R2 K^-1
    expected = cv2.warpPerspective(right, K @ r2 @ np.linalg.inv(K), (80, 60))
    inner = (slice(5, -5), slice(12, -12))
    diff = np.abs(f.right[inner].astype(int) - expected[inner].astype(int))
    assert diff.max() <= 2 and not np.array_equal(f.right, right)
    assert rect.focal_px == 80.0 and rect.baseline_m == pytest.approx(0.12)


def _blobs(shape: tuple[int, int], points: np.ndarray) -> np.ndarray:
    ys, xs = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    img = np.zeros(shape)
    for x, y in points:
        img += 250.0 * np.exp(-((xs - x) ** 2 + (ys - y) ** 2) / (2 * 1.2**2))
    return np.clip(img, 0, 255).astype(np.uint8)


def _centroids(img: np.ndarray) -> np.ndarray:
    n, labels = cv2.connectedComponents((img > 60).astype(np.uint8))
    out = []
    for k in range(1, n):
        m = labels == k
        w = img.astype(np.float64) * m
        ys, xs = np.nonzero(m)
        out.append(((w[ys, xs] * xs).sum() / w[ys, xs].sum(), (w[ys, xs] * ys).sum() / w.sum()))
    return np.array(sorted(out, key=lambda p: p[1]))


def test_stereo_rectify_aligns_rows(tmp_path: Path) -> None:
    """Raw cameras with a known relative rotation: after rectification, each 3-D point lies
    on the same row in both views, and to the right in the left view."""
    size = (160, 120)
    k = np.array([[150.0, 0.0, 79.5], [0.0, 150.0, 59.5], [0.0, 0.0, 1.0]])
    r = _rot_y(3.0) @ cv2.Rodrigues(np.array([0.02, 0.0, 0.01]))[0]
    t = np.array([-0.12, 0.0, 0.0])
    pts = np.array([[-0.3, -0.25, 2.0], [0.2, -0.1, 1.5], [0.0, 0.05, 3.0], [-0.2, 0.2, 2.5],
                    [0.3, 0.3, 2.2]])
    raw_l = [(k @ p)[:2] / (k @ p)[2] for p in pts]
    raw_r = [(k @ (r @ p + t))[:2] / (k @ (r @ p + t))[2] for p in pts]
    cv2.imwrite(str(tmp_path / "im2.png"), _blobs(size[::-1], np.array(raw_l)))
    cv2.imwrite(str(tmp_path / "im6.png"), _blobs(size[::-1], np.array(raw_r)))
    raw = _centroids(_blobs(size[::-1], np.array(raw_r)))
    calib = _write_calib(tmp_path / "stereo.yml", K1=k, D1=np.zeros(5), K2=k, D2=np.zeros(5),
                         R=r, T=t.reshape(3, 1))
    f = next(open_source(tmp_path, calibration=calib))
    cl, cr = _centroids(f.left), _centroids(f.right)
    assert len(cl) == len(cr) == len(pts)
    assert np.abs(cl[:, 1] - cr[:, 1]).max() < 0.3  # same rows after rectification
    assert (cl[:, 0] - cr[:, 0]).min() > 1.0  # positive disparities
    raw_l_c = _centroids(_blobs(size[::-1], np.array(raw_l)))
    assert np.abs(raw_l_c[:, 1] - raw[:, 1]).max() > 1.0  # they were not aligned before


def test_calibration_errors(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="no calibration file"):
        Rectifier(tmp_path / "none.yml")
    (tmp_path / "bad.yml").write_text("this: [is not\n")
    with pytest.raises(CalibrationError, match="cannot read calibration"):
        Rectifier(tmp_path / "bad.yml")
    with pytest.raises(CalibrationError, match="K1 and K2"):
        Rectifier(_write_calib(tmp_path / "nok.yml", R=np.eye(3)))
    with pytest.raises(CalibrationError, match="R and T"):
        Rectifier(_write_calib(tmp_path / "nor.yml", K1=K, K2=K))
    write_pairs(tmp_path / "pairs", "left", "right", 1)
    calib = _write_calib(tmp_path / "c.yml", K1=K, K2=K, R=np.eye(3),
                         T=np.array([-0.1, 0, 0]), image_size=(640, 480))
    with pytest.raises(SourceError, match="640x480"):
        next(open_source(tmp_path / "pairs", calibration=calib))
