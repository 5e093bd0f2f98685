"""A calibration file is untrusted input: every value is checked when it is read.

NaN or zero in K1, a principal point off the image or a wild distortion used to load
without error and make the camera publish black or garbled frames that the method reads
as free space. :func:`read_matrix` reads a matrix bounded (no allocation for a declared
10^5 x 10^5), :func:`check_rig` checks the values, :func:`check_zoom` and
:func:`check_maps` the rectification they give; each failure is a
:class:`CalibrationError` naming the field (docs/reliability.md lists them).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from stereonav.common.calibration.errors import CalibrationError
from stereonav.common.wire import limits
from stereonav.common.wire.limits import BASELINE_RANGE_M

__all__ = ["BASELINE_RANGE_M", "DISTORTION_SIZES", "MAX_CALIBRATION_BYTES",
           "MAX_MATRIX_VALUES", "MAX_ZOOM", "MIN_INSIDE_SHARE", "check_baseline",
           "check_calibration_file", "check_maps", "check_principal_point", "check_rig",
           "check_zoom", "read_matrix"]

#: the largest calibration file read (a real one is a few KB)
MAX_CALIBRATION_BYTES = 1 << 20
#: the most values a matrix of the file may declare (3 x 4 is the largest; D up to 14)
MAX_MATRIX_VALUES = 16
#: the distortion models OpenCV takes (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1..s4 [tx ty]]]])
DISTORTION_SIZES = (0, 4, 5, 8, 12, 14)
#: each rectified view must take at least this share of its pixels from inside the image
MIN_INSIDE_SHARE = 0.5


def check_calibration_file(path: str | Path) -> None:
    """CalibrationError when ``path`` is too large to be a calibration file."""
    size = Path(path).stat().st_size
    if size > MAX_CALIBRATION_BYTES:
        raise CalibrationError(f"{path}: {size} bytes is not a calibration file (the limit "
                               f"is {MAX_CALIBRATION_BYTES} bytes)")


def read_matrix(fs: cv2.FileStorage, path: str, *names: str) -> np.ndarray | None:
    """The first of ``names`` in ``fs`` as float64 values (None when absent), bounded:
    text, non-numbers and matrices declaring more than :data:`MAX_MATRIX_VALUES` values
    are a CalibrationError naming the field, before anything is allocated."""
    for name in names:
        node = fs.getNode(name)
        if node.empty():
            continue
        if node.isString():
            raise CalibrationError(f"{path}: {name} must be numbers, got text "
                                   f"{node.string()[:40]!r}")
        if node.isSeq():
            if node.size() > MAX_MATRIX_VALUES:
                raise CalibrationError(f"{path}: {name} has {node.size()} values, at most "
                                       f"{MAX_MATRIX_VALUES} make sense")
            items = [node.at(i) for i in range(node.size())]
            if not all(i.isReal() or i.isInt() for i in items):
                raise CalibrationError(f"{path}: {name} must be a list of numbers")
            return np.array([i.real() for i in items], np.float64)
        if node.isReal() or node.isInt():  # before mat(): OpenCV 5 asserts on a scalar
            return np.array([node.real()], np.float64)
        if node.isMap():
            sizes, data = node.getNode("sizes"), node.getNode("data")   # nd-matrix: sizes
            dims = ([sizes.at(i) for i in range(min(sizes.size(), 4))] if sizes.isSeq()
                    else [node.getNode("rows"), node.getNode("cols")])
            if not (all(d.isInt() for d in dims) and data.isSeq()):
                raise CalibrationError(f"{path}: {name} must be an opencv-matrix with rows, "
                                       "cols and data")
            shape = [int(d.real()) for d in dims]
            count = int(np.prod(shape, dtype=np.float64)) if all(n >= 1 for n in shape) else 0
            text = " x ".join(str(n) for n in shape)
            if not 1 <= count <= MAX_MATRIX_VALUES:
                raise CalibrationError(f"{path}: {name} declares {text} values, at most "
                                       f"{MAX_MATRIX_VALUES} make sense")
            if data.size() != count:
                raise CalibrationError(f"{path}: {name} declares {text} values but holds "
                                       f"{data.size()}")
        try:
            mat = node.mat()
        except cv2.error as exc:
            raise CalibrationError(f"{path}: {name} is not a matrix OpenCV can read: "
                                   f"{str(exc).strip().splitlines()[-1]}") from None
        if mat is None:
            raise CalibrationError(f"{path}: {name} is not a matrix of numbers")
        return np.asarray(mat, np.float64)
    return None


def _finite(path: str, name: str, m: np.ndarray | None) -> None:
    if m is not None and not np.all(np.isfinite(m)):
        raise CalibrationError(f"{path}: {name} holds a value that is not finite "
                               f"({m.reshape(-1)[~np.isfinite(m.reshape(-1))][0]})")


def check_rig(path: str, *, K1: np.ndarray, D1: np.ndarray, K2: np.ndarray, D2: np.ndarray,
              R: np.ndarray | None, T: np.ndarray | None, R1: np.ndarray | None,
              R2: np.ndarray | None, P1: np.ndarray | None, P2: np.ndarray | None,
              size: tuple[int, int] | None) -> None:
    """CalibrationError naming the field when the rig cannot give usable images: values
    not finite, focal lengths not positive, the principal point off the image (when the
    size is known), a distortion OpenCV does not take, a rotation that is not one, a
    baseline outside :data:`BASELINE_RANGE_M`."""
    for name, m in (("K1", K1), ("D1", D1), ("K2", K2), ("D2", D2), ("R", R), ("T", T),
                    ("R1", R1), ("R2", R2), ("P1", P1), ("P2", P2)):
        _finite(path, name, m)
    for name, k in (("K1", K1), ("K2", K2)):
        if not (k[0, 0] > 0 and k[1, 1] > 0):
            raise CalibrationError(f"{path}: {name} focal lengths must be > 0 px, got fx "
                                   f"{k[0, 0]:g}, fy {k[1, 1]:g}")
        if size is not None:
            check_principal_point(path, name, k, size)
    for name, d in (("D1", D1), ("D2", D2)):
        if d.size not in DISTORTION_SIZES:
            raise CalibrationError(f"{path}: {name} has {d.size} coefficients; OpenCV takes "
                                   f"{', '.join(str(n) for n in DISTORTION_SIZES[1:])}")
    for name, rot in (("R", R), ("R1", R1), ("R2", R2)):
        if rot is not None and (np.abs(rot @ rot.T - np.eye(3)).max() > 1e-3
                                or abs(np.linalg.det(rot) - 1.0) > 1e-3):
            raise CalibrationError(f"{path}: {name} is not a rotation matrix")
    for name, p in (("P1", P1), ("P2", P2)):
        if p is not None and not (p[0, 0] > 0 and p[1, 1] > 0):
            raise CalibrationError(f"{path}: {name} focal lengths must be > 0 px, got "
                                   f"{p[0, 0]:g}, {p[1, 1]:g}")
    if P2 is not None and P1 is not None:
        check_baseline(path, "P2", abs(P2[0, 3] / P2[0, 0]))
    elif T is not None:
        check_baseline(path, "T", float(np.linalg.norm(T)))


def check_principal_point(path: str, name: str, k: np.ndarray, size: tuple[int, int]) -> None:
    """CalibrationError when the principal point of ``k`` is outside a ``size`` image."""
    w, h = size
    cx, cy = float(k[0, 2]), float(k[1, 2])
    if not (0.0 <= cx < w and 0.0 <= cy < h):
        raise CalibrationError(f"{path}: {name} principal point ({cx:g}, {cy:g}) is outside "
                               f"the {w}x{h} image")


def check_baseline(path: str, name: str, baseline: float) -> None:
    problem = limits.baseline_problem(baseline)
    if problem:
        raise CalibrationError(f"{path}: {name} gives {problem}")


#: the rectified focal length must stay within this factor of the cameras' (a rectification
#: zooming far in or out is a distortion model gone wrong)
MAX_ZOOM = 4.0


def check_zoom(path: str, K1: np.ndarray, P1: np.ndarray) -> None:
    """CalibrationError when the rectified focal length (P1) is more than :data:`MAX_ZOOM`
    times away from the camera's (K1)."""
    ratio = float(P1[0, 0] / K1[0, 0])
    if not 1.0 / MAX_ZOOM <= ratio <= MAX_ZOOM:
        raise CalibrationError(f"{path}: the rectification scales the image by {ratio:.3g} "
                               f"(P1 focal {P1[0, 0]:g} px, K1 {K1[0, 0]:g} px; at most "
                               f"{MAX_ZOOM:g}x either way): check D1, D2")


def check_maps(path: str, maps: Sequence[np.ndarray], size: tuple[int, int]) -> None:
    """CalibrationError when a rectified view takes less than :data:`MIN_INSIDE_SHARE` of
    its pixels from inside the image (a huge distortion, a rotation turning away)."""
    w, h = size
    for eye, (mx, my) in (("left", maps[:2]), ("right", maps[2:])):
        inside = (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)   # NaN: outside
        share = float(inside.mean())
        if share < MIN_INSIDE_SHARE:
            raise CalibrationError(
                f"{path}: the {eye} rectification maps only {share * 100:.0f} % of the image "
                f"inside itself (at least {MIN_INSIDE_SHARE * 100:.0f} % expected): check "
                f"{'K1, D1, R1' if eye == 'left' else 'K2, D2, R2'}")
