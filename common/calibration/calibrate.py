"""Stereo calibration from checkerboard pairs (pure OpenCV), written in the file
``stereonav camera --calibration`` reads
(:class:`stereonav.common.calibration.rectification.Rectifier`).

The steps, each usable alone:

1. :func:`find_board` finds the ``cols`` x ``rows`` inner corners (OpenCV's pattern size)
   in one image, to sub-pixel accuracy (``cv2.findChessboardCornersSB``).
2. :class:`Coverage` keeps a pair only when the board is found in both images and the view
   differs enough from the ones kept (position, size, tilt, as ROS's camera_calibration
   judges it), and says what is still missing: near, far, tilted, corners of the image.
3. :func:`calibrate` runs ``cv2.stereoCalibrateExtended`` (intrinsics first estimated per
   camera), ``cv2.stereoRectify`` (zero disparity at infinity, alpha 0, as the Rectifier
   does), and measures the RMS reprojection error overall and per view, the outlier views,
   the focal length, the baseline and the rectified epipolar error (|y_left - y_right| of
   the corners after rectification).
4. :func:`write_calibration` writes ``K1 D1 K2 D2 R T R1 R2 P1 P2 Q image_width
   image_height`` (plus the report's numbers) with ``cv2.FileStorage``: one format, the one
   the Rectifier reads.

The file may also carry the rig's mounting on the robot (``height_m``, ``pitch_deg``,
``mount_x_m``, ``mount_y_m``: the optional fields of the messages' camera block, added by
hand or by ``write_calibration(..., mounting=)``); :func:`read_mounting` reads them for
``stereonav camera --calibration``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stereonav.common.calibration.errors import CalibrationError
from stereonav.common.datasets.checkerboard import corner_points

log = logging.getLogger(__name__)

#: fewest kept views :func:`calibrate` accepts (OpenCV needs a few; a good result ~15-25)
MIN_VIEWS = 6
#: a view whose RMS error exceeds max(OUTLIER_FACTOR x median, OUTLIER_FLOOR_PX) is an outlier
OUTLIER_FACTOR = 2.0
OUTLIER_FLOOR_PX = 0.5


@dataclass(frozen=True)
class BoardSpec:
    """A printed checkerboard: ``cols`` x ``rows`` inner corners, squares of ``square_m``."""

    cols: int
    rows: int
    square_m: float

    def __post_init__(self) -> None:
        if not (2 <= self.cols <= 64 and 2 <= self.rows <= 64):
            raise CalibrationError(
                f"board {self.cols}x{self.rows}: count inner corners, 2..64 each way "
                "(a board of 10 x 7 squares has 9x6 inner corners)")
        if self.cols == self.rows:
            raise CalibrationError(
                f"board {self.cols}x{self.rows} is square: its orientation is ambiguous; use "
                "a board with different corner counts (e.g. 9x6)")
        if not (math.isfinite(self.square_m) and self.square_m > 0):
            raise CalibrationError(f"square size must be > 0 metres, got {self.square_m}")

    @classmethod
    def parse(cls, text: str, square_m: float) -> BoardSpec:
        """``"9x6"`` -> BoardSpec(9, 6, square_m)."""
        parts = str(text).lower().replace(",", "x").split("x")
        try:
            cols, rows = (int(p) for p in parts)
        except ValueError:
            raise CalibrationError(f"board must look like 9x6 (inner corners), got {text!r}"
                                   ) from None
        return cls(cols, rows, float(square_m))

    @property
    def pattern(self) -> tuple[int, int]:
        return self.cols, self.rows

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) float32 corner positions in metres, in OpenCV's corner order."""
        return corner_points(self.cols, self.rows, self.square_m)


def _gray(image: np.ndarray) -> np.ndarray:
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


def find_board(image: np.ndarray, board: BoardSpec) -> np.ndarray | None:
    """The inner corners (N x 2 float32, OpenCV's order) of ``board`` in ``image``, or None."""
    gray = _gray(np.asarray(image))
    flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY   # EXHAUSTIVE: 4x slower
    found, corners = cv2.findChessboardCornersSB(gray, board.pattern, flags=flags)
    if not found or corners is None:
        return None
    return np.asarray(corners, np.float32).reshape(-1, 2)


def match_orientation(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """The right corners in the left's order: the detector may number a board from the
    opposite corner in one image; the same corner is roughly on the same row in both."""
    same = float(np.abs(left[0, 1] - right[0, 1]) + np.abs(left[-1, 1] - right[-1, 1]))
    flipped = float(np.abs(left[0, 1] - right[-1, 1]) + np.abs(left[-1, 1] - right[0, 1]))
    return right[::-1].copy() if flipped < same else right


# --------------------------------------------------------------------------- coverage


@dataclass(frozen=True)
class ViewParams:
    """Where the board is in the image, normalised: centre x, y (0..1), size (sqrt of the
    board's area / image area) and tilt (0 facing the camera, ~1 at 45 degrees and more)."""

    x: float
    y: float
    size: float
    tilt: float

    def distance(self, other: ViewParams) -> float:
        return (abs(self.x - other.x) + abs(self.y - other.y) + abs(self.size - other.size)
                + abs(self.tilt - other.tilt))


def view_params(corners: np.ndarray, board: BoardSpec, image_size: tuple[int, int]
                ) -> ViewParams:
    """:class:`ViewParams` of the corners of one view (image_size = (width, height))."""
    w, h = image_size
    grid = corners.reshape(board.rows, board.cols, 2)
    outline = np.array([grid[0, 0], grid[0, -1], grid[-1, -1], grid[-1, 0]], np.float32)
    area = abs(cv2.contourArea(outline))
    centre = corners.mean(axis=0)
    # perspective foreshortening: the ratio of opposite sides departs from 1 when tilted
    top, bottom = (float(np.linalg.norm(grid[0, -1] - grid[0, 0])),
                   float(np.linalg.norm(grid[-1, -1] - grid[-1, 0])))
    left, right = (float(np.linalg.norm(grid[-1, 0] - grid[0, 0])),
                   float(np.linalg.norm(grid[-1, -1] - grid[0, -1])))
    ratio = max(top / max(bottom, 1e-6), bottom / max(top, 1e-6),
                left / max(right, 1e-6), right / max(left, 1e-6))
    tilt = min(1.0, (ratio - 1.0) / 0.5)
    return ViewParams(float(centre[0] / w), float(centre[1] / h),
                      float(math.sqrt(area / (w * h))), float(tilt))


#: what "near", "far" and "tilted" mean for the coverage line
NEAR_SIZE, FAR_SIZE, TILTED = 0.34, 0.2, 0.3
#: a corner of the image is covered when a board corner lies in this share of each side
CORNER_SHARE = 0.22
IMAGE_CORNERS = ("top-left", "top-right", "bottom-left", "bottom-right")


@dataclass
class Coverage:
    """The views kept so far and what the set still lacks.

    :meth:`offer` keeps a pair of corner sets when its :class:`ViewParams` is at least
    ``min_distance`` (sum of absolute differences) from every kept view.
    """

    board: BoardSpec
    image_size: tuple[int, int]
    min_distance: float = 0.2
    kept: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)
    params: list[ViewParams] = field(default_factory=list)
    indices: list[int] = field(default_factory=list)
    seen: int = 0
    found_both: int = 0
    _corners_hit: set[str] = field(default_factory=set)

    def offer(self, left: np.ndarray | None, right: np.ndarray | None,
              index: int | None = None) -> bool:
        """Count one pair; keep it (True) when the board is in both and the view is new."""
        self.seen += 1
        if left is None or right is None:
            return False
        self.found_both += 1
        right = match_orientation(left, right)
        p = view_params(left, self.board, self.image_size)
        if any(p.distance(q) < self.min_distance for q in self.params):
            return False
        self.kept.append((left, right))
        self.params.append(p)
        self.indices.append(self.seen - 1 if index is None else index)
        w, h = self.image_size
        for name in IMAGE_CORNERS:
            xs = left[:, 0] / w
            ys = left[:, 1] / h
            hx = xs < CORNER_SHARE if "left" in name else xs > 1 - CORNER_SHARE
            hy = ys < CORNER_SHARE if name.startswith("top") else ys > 1 - CORNER_SHARE
            if np.any(hx & hy):
                self._corners_hit.add(name)
        return True

    def missing(self) -> list[str]:
        """What the kept views lack: ``near``, ``far``, ``tilted``, ``corner top-left``..."""
        out = []
        if not any(p.size >= NEAR_SIZE for p in self.params):
            out.append("near")
        if not any(p.size <= FAR_SIZE for p in self.params):
            out.append("far")
        if not any(p.tilt >= TILTED for p in self.params):
            out.append("tilted")
        out += [f"corner {c}" for c in IMAGE_CORNERS if c not in self._corners_hit]
        return out

    def complete(self, want: int) -> bool:
        return len(self.kept) >= want and not self.missing()

    def line(self, want: int) -> str:
        """One progress line: kept/wanted, pairs seen, boards found, what is missing."""
        missing = self.missing()
        lack = f"missing: {', '.join(missing)}" if missing else "coverage complete"
        return (f"kept {len(self.kept)}/{want} views (pairs seen {self.seen}, board in both "
                f"{self.found_both}); {lack}")


# --------------------------------------------------------------------------- calibration


@dataclass
class Calibration:
    """The result of :func:`calibrate`: the rig (OpenCV's names) and the report."""

    image_size: tuple[int, int]
    K1: np.ndarray
    D1: np.ndarray
    K2: np.ndarray
    D2: np.ndarray
    R: np.ndarray
    T: np.ndarray
    R1: np.ndarray
    R2: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    rms_px: float
    per_view_rms_px: np.ndarray          # (views, 2): left, right
    epipolar_error_px: float             # mean |y_left - y_right| of rectified corners
    epipolar_p95_px: float
    views: int
    square_m: float
    board: tuple[int, int]
    indices: list[int] = field(default_factory=list)   # source positions of the views

    @property
    def focal_px(self) -> float:
        """Focal length of the rectified images (what the disparity-to-depth uses)."""
        return float(self.P1[0, 0])

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.T))

    def outliers(self) -> list[int]:
        """Positions (in the kept views) whose RMS error stands out from the others."""
        worst = self.per_view_rms_px.max(axis=1)
        limit = max(OUTLIER_FACTOR * float(np.median(worst)), OUTLIER_FLOOR_PX)
        return [i for i, e in enumerate(worst) if e > limit]

    def report(self) -> str:
        """The report as text lines (what ``stereonav calibrate`` prints)."""
        w, h = self.image_size
        lines = [
            f"views           {self.views} ({self.board[0]}x{self.board[1]} inner corners, "
            f"squares {self.square_m * 1000:g} mm), images {w}x{h}",
            f"RMS reprojection error  {self.rms_px:.3f} px",
            f"focal length    left {self.K1[0, 0]:.2f} x {self.K1[1, 1]:.2f} px, right "
            f"{self.K2[0, 0]:.2f} x {self.K2[1, 1]:.2f} px; rectified {self.focal_px:.2f} px",
            f"baseline        {self.baseline_m:.4f} m",
            f"rectified epipolar error  mean {self.epipolar_error_px:.3f} px, "
            f"p95 {self.epipolar_p95_px:.3f} px",
            "per view RMS (left, right) px:",
        ]
        bad = set(self.outliers())
        for i, (el, er) in enumerate(self.per_view_rms_px):
            where = f" (source frame {self.indices[i]})" if i < len(self.indices) else ""
            flag = "  <- outlier" if i in bad else ""
            lines.append(f"  view {i:3d}{where}: {el:.3f}  {er:.3f}{flag}")
        return "\n".join(lines)

    def summary(self) -> dict[str, Any]:
        """The report's numbers as plain JSON-able values."""
        return {
            "views": self.views, "image_width": self.image_size[0],
            "image_height": self.image_size[1], "rms_px": self.rms_px,
            "focal_px": self.focal_px, "fx_left": float(self.K1[0, 0]),
            "fx_right": float(self.K2[0, 0]), "baseline_m": self.baseline_m,
            "epipolar_error_px": self.epipolar_error_px,
            "epipolar_p95_px": self.epipolar_p95_px,
            "per_view_rms_px": [[float(a), float(b)] for a, b in self.per_view_rms_px],
            "outliers": self.outliers(), "source_frames": list(self.indices),
        }


def rectified_epipolar_error(left: Sequence[np.ndarray], right: Sequence[np.ndarray],
                             K1: np.ndarray, D1: np.ndarray, K2: np.ndarray, D2: np.ndarray,
                             R1: np.ndarray, R2: np.ndarray, P1: np.ndarray, P2: np.ndarray
                             ) -> np.ndarray:
    """|y_left - y_right| (px) of every corresponding corner after rectification."""
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)
    errors = []
    for cl, cr in zip(left, right, strict=True):
        ul = cv2.undistortPoints(cl.reshape(-1, 1, 2), K1, D1, R=R1, P=P1, criteria=criteria)
        ur = cv2.undistortPoints(cr.reshape(-1, 1, 2), K2, D2, R=R2, P=P2, criteria=criteria)
        errors.append(np.abs(ul.reshape(-1, 2)[:, 1] - ur.reshape(-1, 2)[:, 1]))
    return np.concatenate(errors) if errors else np.zeros(0)


def calibrate(views: Sequence[tuple[np.ndarray, np.ndarray]], board: BoardSpec,
              image_size: tuple[int, int], indices: Sequence[int] | None = None
              ) -> Calibration:
    """Stereo calibration of the (left corners, right corners) of each view."""
    if len(views) < MIN_VIEWS:
        raise CalibrationError(
            f"{len(views)} usable views; calibration needs at least {MIN_VIEWS} pairs with "
            "the whole board in both images (15-25 varied views give a good result)")
    obj = [board.object_points().reshape(-1, 1, 3) for _ in views]
    left = [np.asarray(a, np.float32).reshape(-1, 1, 2) for a, _ in views]
    right = [np.asarray(b, np.float32).reshape(-1, 1, 2) for _, b in views]
    size = (int(image_size[0]), int(image_size[1]))
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-10)
    _, K1, D1, *_ = cv2.calibrateCamera(obj, left, size, None, None, criteria=criteria)
    _, K2, D2, *_ = cv2.calibrateCamera(obj, right, size, None, None, criteria=criteria)
    R0, T0 = np.eye(3), np.zeros((3, 1))
    rms, K1, D1, K2, D2, R, T, _E, _F, _rv, _tv, per_view = cv2.stereoCalibrateExtended(
        obj, left, right, K1, D1, K2, D2, size, R0, T0,
        flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=criteria)
    R1, R2, P1, P2, Q, *_ = cv2.stereoRectify(K1, D1, K2, D2, size, R, T,
                                              flags=cv2.CALIB_ZERO_DISPARITY, alpha=0.0)
    epi = rectified_epipolar_error([a for a, _ in views], [b for _, b in views],
                                   K1, D1, K2, D2, R1, R2, P1, P2)
    return Calibration(
        image_size=size, K1=K1, D1=D1.reshape(-1), K2=K2, D2=D2.reshape(-1), R=R,
        T=T.reshape(3, 1), R1=R1, R2=R2, P1=P1, P2=P2, Q=Q, rms_px=float(rms),
        per_view_rms_px=np.asarray(per_view, float).reshape(-1, 2),
        epipolar_error_px=float(epi.mean()), epipolar_p95_px=float(np.percentile(epi, 95)),
        views=len(views), square_m=board.square_m, board=board.pattern,
        indices=list(indices) if indices is not None else list(range(len(views))),
    )


def drop_views(views: Sequence[tuple[np.ndarray, np.ndarray]], indices: Sequence[int],
               drop: Sequence[int]) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[int]]:
    """The views (and their source indices) without the positions in ``drop``."""
    gone = set(drop)
    kept = [(v, i) for k, (v, i) in enumerate(zip(views, indices, strict=True))
            if k not in gone]
    return [v for v, _ in kept], [i for _, i in kept]


#: the mounting fields a calibration file may hold, with their bounds (the camera block's,
#: docs/messages.md): (lowest, highest, lowest excluded)
MOUNTING: dict[str, tuple[float, float, bool]] = {
    "height_m": (0.0, 100.0, True), "pitch_deg": (-90.0, 90.0, False),
    "mount_x_m": (-100.0, 100.0, False), "mount_y_m": (-100.0, 100.0, False)}


def check_mounting(values: dict[str, float | None], where: str) -> dict[str, float]:
    """The given (not None) mounting values, checked against :data:`MOUNTING`'s bounds;
    CalibrationError naming ``where`` (a file, or ``--height-m`` ...) otherwise."""
    out: dict[str, float] = {}
    for name, value in values.items():
        if name not in MOUNTING:
            raise CalibrationError(f"{where}: unknown mounting field {name!r}: use "
                                   f"{', '.join(MOUNTING)}")
        if value is None:
            continue
        lo, hi, lo_open = MOUNTING[name]
        if not (math.isfinite(value) and (value > lo if lo_open else value >= lo)
                and value <= hi):
            low = f"({lo:g}" if lo_open else f"[{lo:g}"
            raise CalibrationError(f"{where}: {name} = {value:g} is outside {low}, {hi:g}]")
        out[name] = float(value)
    return out


def read_mounting(path: str | Path) -> dict[str, float]:
    """The mounting fields (:data:`MOUNTING`) a calibration file holds, checked (missing
    ones are left out: none at all gives ``{}``)."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"no calibration file {path}")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # OpenCV wraps parse errors in SystemError
        reason = str(exc.__cause__ or exc).strip().splitlines()[-1]
        raise CalibrationError(f"cannot read calibration {path}: {reason}") from None
    try:
        if not fs.isOpened():
            raise CalibrationError(f"cannot read calibration {path} (not a cv2.FileStorage "
                                   "file)")
        values: dict[str, float | None] = {}
        for name in MOUNTING:
            node = fs.getNode(name)
            if node.empty():
                continue
            if not node.isReal() and not node.isInt():
                raise CalibrationError(f"{path}: {name} must be a number")
            values[name] = float(node.real())
    finally:
        fs.release()
    return check_mounting(values, str(path))


def write_calibration(path: str | Path, calib: Calibration,
                      mounting: dict[str, float] | None = None) -> None:
    """Write the calibration file ``camera --calibration`` reads (cv2.FileStorage; YAML
    for ``.yaml``/``.yml``, XML for ``.xml``, JSON for ``.json``), with the rig's
    ``mounting`` (:data:`MOUNTING` fields) when given."""
    mount = check_mounting(dict(mounting or {}), "mounting")
    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".xml", ".json"):
        raise CalibrationError(f"calibration file must end in .yaml, .yml, .xml or .json, "
                               f"not {path.name!r}")
    if not path.parent.is_dir():
        raise CalibrationError(f"no folder {path.parent} for {path.name}")
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise CalibrationError(f"cannot write {path}")
    try:
        fs.write("image_width", int(calib.image_size[0]))
        fs.write("image_height", int(calib.image_size[1]))
        for name in ("K1", "D1", "K2", "D2", "R", "T", "R1", "R2", "P1", "P2", "Q"):
            value = np.asarray(getattr(calib, name), np.float64)
            fs.write(name, value.reshape(1, -1) if name in ("D1", "D2") else value)
        fs.write("rms_px", float(calib.rms_px))
        fs.write("focal_px", calib.focal_px)
        fs.write("baseline_m", calib.baseline_m)
        fs.write("epipolar_error_px", float(calib.epipolar_error_px))
        fs.write("views", int(calib.views))
        fs.write("board", f"{calib.board[0]}x{calib.board[1]}")
        fs.write("square_m", float(calib.square_m))
        for key, number in mount.items():
            fs.write(key, number)
    finally:
        fs.release()

