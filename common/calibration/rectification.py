"""Rectification: undistort and rectify both views with an OpenCV stereo calibration file
(the file :mod:`stereonav.common.calibration.calibrate` writes, or any ``cv2.FileStorage``
file with the same matrices). Every frame source applies it (``calibration=``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stereonav.common.calibration import checks
from stereonav.common.calibration.errors import CalibrationError

__all__ = ["Rectifier"]


class Rectifier:
    """Undistort + rectify both views from an OpenCV stereo calibration file.

    The file (``cv2.FileStorage`` YAML/XML/JSON) holds ``K1``, ``D1``, ``K2``, ``D2`` (also
    named ``M1``/``M2``, ``cameraMatrix1``/``cameraMatrix2``, ``distCoeffs1``/``distCoeffs2``)
    and either ``R`` + ``T`` (then ``cv2.stereoRectify`` computes ``R1, R2, P1, P2`` with zero
    disparity at infinity and ``alpha`` = 0) or ``R1``, ``R2``, ``P1``, ``P2`` directly.
    The image size is ``image_size``/``imageSize`` ([w, h]) or ``image_width`` +
    ``image_height``; without it, the size of the first frame. Maps are computed once.
    """

    def __init__(self, path: str | Path, alpha: float = 0.0) -> None:
        self.path = str(path)
        if not Path(self.path).is_file():
            raise CalibrationError(f"no calibration file {self.path}")
        checks.check_calibration_file(self.path)
        try:
            fs = cv2.FileStorage(self.path, cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as exc:  # OpenCV wraps parse errors in SystemError
            reason = str(exc.__cause__ or exc).strip().splitlines()[-1]
            raise CalibrationError(f"cannot read calibration {self.path}: {reason}") from None
        if not fs.isOpened():
            raise CalibrationError(
                f"cannot read calibration {self.path} (not a cv2.FileStorage file)")
        def _read_mat(fs: cv2.FileStorage, *names: str) -> np.ndarray | None:
            return checks.read_matrix(fs, self.path, *names)

        try:
            self.K1 = _read_mat(fs, "K1", "M1", "cameraMatrix1", "camera_matrix_1")
            self.D1 = _read_mat(fs, "D1", "distCoeffs1", "dist_coeffs_1")
            self.K2 = _read_mat(fs, "K2", "M2", "cameraMatrix2", "camera_matrix_2")
            self.D2 = _read_mat(fs, "D2", "distCoeffs2", "dist_coeffs_2")
            self.R = _read_mat(fs, "R")
            self.T = _read_mat(fs, "T")
            self.R1 = _read_mat(fs, "R1")
            self.R2 = _read_mat(fs, "R2")
            self.P1 = _read_mat(fs, "P1")
            self.P2 = _read_mat(fs, "P2")
            size = _read_mat(fs, "image_size", "imageSize", "size")
            w = _read_mat(fs, "image_width", "width")
            h = _read_mat(fs, "image_height", "height")
        finally:
            fs.release()
        self.alpha = float(alpha)
        if self.K1 is None or self.K2 is None:
            raise CalibrationError(f"{self.path}: needs camera matrices K1 and K2 (or M1 and M2)")
        for name in ("K1", "K2", "R", "R1", "R2"):
            m = getattr(self, name)
            if m is not None and m.size != 9:
                raise CalibrationError(f"{self.path}: {name} must be 3x3, got {m.size} values")
            if m is not None:
                setattr(self, name, m.reshape(3, 3))
        for name in ("P1", "P2"):
            m = getattr(self, name)
            if m is not None and m.size != 12:
                raise CalibrationError(f"{self.path}: {name} must be 3x4, got {m.size} values")
            if m is not None:
                setattr(self, name, m.reshape(3, 4))
        self.D1 = np.zeros(5) if self.D1 is None else self.D1.reshape(-1)
        self.D2 = np.zeros(5) if self.D2 is None else self.D2.reshape(-1)
        have_rect = all(m is not None for m in (self.R1, self.R2, self.P1, self.P2))
        if not have_rect and (self.R is None or self.T is None or self.T.size != 3):
            raise CalibrationError(f"{self.path}: needs R and T (3 values), or R1, R2, P1 and P2")
        self.size: tuple[int, int] | None = None
        if size is not None and size.size == 2:
            self.size = (int(size.reshape(-1)[0]), int(size.reshape(-1)[1]))
        elif w is not None and h is not None:
            self.size = (int(w[0]), int(h[0]))
        self._maps: tuple[Any, Any, Any, Any] | None = None
        checks.check_rig(self.path, K1=self.K1, D1=self.D1, K2=self.K2, D2=self.D2, R=self.R,
                         T=self.T, R1=self.R1, R2=self.R2, P1=self.P1, P2=self.P2,
                         size=self.size)

    def _compute(self, size: tuple[int, int]) -> None:
        try:
            self._build(size)
        except cv2.error as exc:
            raise CalibrationError(f"{self.path}: OpenCV cannot rectify with it: "
                                   f"{str(exc).strip().splitlines()[-1]}") from None

    def _build(self, size: tuple[int, int]) -> None:
        k1, d1, k2, d2 = (np.asarray(m, np.float64) for m in (self.K1, self.D1, self.K2, self.D2))
        if self.R1 is None or self.R2 is None or self.P1 is None or self.P2 is None:
            T = np.asarray(self.T, np.float64).reshape(3, 1)
            r1, r2, p1, p2, *_ = cv2.stereoRectify(
                k1, d1, k2, d2, size, np.asarray(self.R, np.float64), T,
                flags=cv2.CALIB_ZERO_DISPARITY, alpha=self.alpha,
            )
            self.R1, self.R2, self.P1, self.P2 = r1, r2, p1, p2
        for name, k in (("K1", k1), ("K2", k2)):
            checks.check_principal_point(self.path, name, k, size)
        checks.check_zoom(self.path, k1, np.asarray(self.P1))
        m1 = cv2.initUndistortRectifyMap(k1, d1, np.asarray(self.R1), np.asarray(self.P1), size,
                                         cv2.CV_32FC1)
        m2 = cv2.initUndistortRectifyMap(k2, d2, np.asarray(self.R2), np.asarray(self.P2), size,
                                         cv2.CV_32FC1)
        checks.check_maps(self.path, (m1[0], m1[1], m2[0], m2[1]), size)
        self._maps = (m1[0], m1[1], m2[0], m2[1])
        self.size = size

    @property
    def focal_px(self) -> float | None:
        """Focal length of the rectified views (after the first frame or with P1 given)."""
        return None if self.P1 is None else float(self.P1[0, 0])

    @property
    def baseline_m(self) -> float | None:
        """Baseline in the calibration's units (metres if T was), from P2 or T."""
        if self.P2 is not None and self.P2[0, 0] != 0 and self.P2[0, 3] != 0:
            return float(abs(self.P2[0, 3] / self.P2[0, 0]))
        if self.T is not None:
            return float(np.linalg.norm(self.T))
        return None

    def __call__(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        size = (int(left.shape[1]), int(left.shape[0]))
        if self._maps is None:
            if self.size is not None and self.size != size:
                raise CalibrationError(
                    f"calibration {self.path} is for {self.size[0]}x{self.size[1]} images, "
                    f"the source gives {size[0]}x{size[1]}"
                )
            self._compute(size)
        elif self.size != size:
            raise CalibrationError(
                f"frame size changed to {size[0]}x{size[1]} (calibration maps are for "
                f"{self.size[0]}x{self.size[1]})"  # type: ignore[index]
            )
        assert self._maps is not None
        a, b, c, d = self._maps
        return (
            cv2.remap(left, a, b, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
            cv2.remap(right, c, d, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
        )

