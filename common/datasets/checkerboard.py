"""Synthetic checkerboard pairs seen by a stereo rig whose calibration is known exactly.

A :class:`Rig` is two pinhole cameras with lens distortion (OpenCV's model: k1, k2, p1,
p2, k3), the right one ``baseline_m`` to the right of the left one and slightly rotated. A
:class:`Board` is a printed checkerboard (``cols`` x ``rows`` inner corners, as OpenCV
counts them, squares of ``square_m``, a white margin). :func:`render_pair` ray-traces the
board at a pose into both cameras (each pixel's ray through the distortion model, 2 x 2
supersampled, sensor noise); :func:`calibration_views` gives board poses that cover the
image (near, far, tilted, in the corners) the way a person waving a board would.

Used by the calibration tests and by ``stereonav calibrate --demo DIR`` (a folder of pairs
and the true calibration, to try the whole procedure without a rig).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

log = logging.getLogger(__name__)

#: intensities of the rendered scene
BLACK, WHITE, BACKGROUND = 35.0, 215.0, 120.0


def rotation(rx_deg: float, ry_deg: float, rz_deg: float) -> np.ndarray:
    """3 x 3 rotation from a Rodrigues vector given in degrees."""
    vec = np.radians(np.array([rx_deg, ry_deg, rz_deg], np.float64)).reshape(3, 1)
    return cv2.Rodrigues(vec)[0]


@dataclass(frozen=True)
class Rig:
    """A stereo rig; OpenCV's convention: a point X in the left camera's frame is
    ``R @ X + T`` in the right camera's frame."""

    width: int = 640
    height: int = 480
    focal_px: float = 500.0
    baseline_m: float = 0.12
    centre1: tuple[float, float] = (322.0, 238.5)
    centre2: tuple[float, float] = (317.5, 242.0)
    focal2_ratio: float = 1.004      # the right lens is a little longer
    dist1: tuple[float, ...] = (-0.16, 0.07, 0.0006, -0.0004, 0.0)
    dist2: tuple[float, ...] = (-0.13, 0.05, -0.0003, 0.0005, 0.0)
    #: rotation of the right camera relative to the left (Rodrigues vector, degrees)
    rotation_deg: tuple[float, float, float] = (0.6, -1.2, 0.5)

    @property
    def size(self) -> tuple[int, int]:
        return self.width, self.height

    @property
    def K1(self) -> np.ndarray:
        f = self.focal_px
        return np.array([[f, 0, self.centre1[0]], [0, f, self.centre1[1]], [0, 0, 1]], float)

    @property
    def K2(self) -> np.ndarray:
        f = self.focal_px * self.focal2_ratio
        return np.array([[f, 0, self.centre2[0]], [0, f, self.centre2[1]], [0, 0, 1]], float)

    @property
    def D1(self) -> np.ndarray:
        return np.array(self.dist1, float)

    @property
    def D2(self) -> np.ndarray:
        return np.array(self.dist2, float)

    @property
    def R(self) -> np.ndarray:
        return rotation(*self.rotation_deg)

    @property
    def T(self) -> np.ndarray:
        """The right camera sits at (baseline, 0, 0) in the left frame: T = -R @ centre."""
        return (-self.R @ np.array([self.baseline_m, 0.0, 0.0])).reshape(3, 1)

    def camera(self, which: int) -> tuple[np.ndarray, np.ndarray]:
        """(K, D) of camera 1 (left) or 2 (right)."""
        return (self.K1, self.D1) if which == 1 else (self.K2, self.D2)


def corner_points(cols: int, rows: int, square_m: float) -> np.ndarray:
    """(cols * rows, 3) float32 positions in metres of a board's inner corners, in OpenCV's
    order (row by row), on the board's plane z = 0: what calibration matches detections to."""
    xs, ys = np.meshgrid(np.arange(cols), np.arange(rows))
    pts = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    return (pts * square_m).astype(np.float32)


@dataclass(frozen=True)
class Board:
    """A checkerboard with ``cols`` x ``rows`` inner corners (OpenCV's pattern size)."""

    cols: int = 9
    rows: int = 6
    square_m: float = 0.04
    margin_squares: float = 0.8

    @property
    def pattern(self) -> tuple[int, int]:
        return self.cols, self.rows

    def object_points(self) -> np.ndarray:
        """(cols * rows, 3) float32 corner positions in metres, row by row, z = 0."""
        return corner_points(self.cols, self.rows, self.square_m)

    @property
    def centre(self) -> np.ndarray:
        return np.array([(self.cols - 1) / 2, (self.rows - 1) / 2, 0.0]) * self.square_m


@dataclass(frozen=True)
class Pose:
    """Board pose in the left camera's frame: X_cam = R @ X_board + t."""

    R: np.ndarray
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))


class Renderer:
    """Ray-traces a board into both cameras of a rig; the rays are computed once."""

    def __init__(self, rig: Rig, board: Board, supersample: int = 2) -> None:
        self.rig, self.board, self.ss = rig, board, int(supersample)
        self._rays = {1: self._camera_rays(1), 2: self._camera_rays(2)}

    def _camera_rays(self, which: int) -> np.ndarray:
        K, D = self.rig.camera(which)
        w, h, s = self.rig.width, self.rig.height, self.ss
        us = (np.arange(w * s) + 0.5) / s - 0.5
        vs = (np.arange(h * s) + 0.5) / s - 0.5
        uu, vv = np.meshgrid(us, vs)
        pts = np.stack([uu.ravel(), vv.ravel()], axis=1).reshape(-1, 1, 2)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        norm = cv2.undistortPoints(pts, K, D, criteria=criteria).reshape(h * s, w * s, 2)
        return np.dstack([norm, np.ones((h * s, w * s))])

    def _shade(self, rays: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        b = self.board
        normal = R[:, 2]
        denom = rays @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            scale = float(normal @ t) / denom
        hit = rays * scale[..., None]
        local = (hit - t) @ R            # board coordinates (R^T (X - t)), metres
        bx, by = local[..., 0] / b.square_m, local[..., 1] / b.square_m
        out = np.full(rays.shape[:2], BACKGROUND, np.float32)
        front = np.isfinite(scale) & (scale > 0)
        m = b.margin_squares
        paper = front & (bx > -1 - m) & (bx < b.cols + m) & (by > -1 - m) & (by < b.rows + m)
        out[paper] = WHITE
        squares = front & (bx > -1) & (bx < b.cols) & (by > -1) & (by < b.rows)
        dark = squares & ((np.floor(bx).astype(np.int64) + np.floor(by).astype(np.int64)) % 2
                          == 0)
        out[dark] = BLACK
        return out

    def render(self, pose: Pose, noise: float = 1.0,
               rng: np.random.Generator | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(left, right) uint8 gray images of the board at ``pose``."""
        rng = rng or np.random.default_rng(0)
        t = np.asarray(pose.t, float).reshape(3)
        R_r, t_r = self.rig.R @ pose.R, self.rig.R @ t + self.rig.T.reshape(3)
        images = []
        size = self.rig.size
        for rays, (R, tt) in ((self._rays[1], (pose.R, t)), (self._rays[2], (R_r, t_r))):
            img = cv2.resize(self._shade(rays, R, tt), size, interpolation=cv2.INTER_AREA)
            if noise > 0:
                img = img + np.asarray(rng.normal(0.0, noise, img.shape), np.float32)
            images.append(np.clip(np.rint(img), 0, 255).astype(np.uint8))
        return images[0], images[1]

    def visible(self, pose: Pose, margin_px: float = 12.0) -> bool:
        """Every corner of the board (margin included) inside both images."""
        b = self.board
        m = 1 + b.margin_squares
        outline = np.array([[-m, -m, 0], [b.cols - 1 + m, -m, 0], [b.cols - 1 + m,
                            b.rows - 1 + m, 0], [-m, b.rows - 1 + m, 0]]) * b.square_m
        t = np.asarray(pose.t, float).reshape(3)
        for which, (R, tt) in ((1, (pose.R, t)),
                               (2, (self.rig.R @ pose.R, self.rig.R @ t + self.rig.T.ravel()))):
            cam = outline @ R.T + tt
            if np.any(cam[:, 2] <= 0.05):
                return False
            K, D = self.rig.camera(which)
            px, _ = cv2.projectPoints(outline, cv2.Rodrigues(R)[0], tt, K, D)
            px = px.reshape(-1, 2)
            if (np.any(px < margin_px) or np.any(px[:, 0] > self.rig.width - margin_px)
                    or np.any(px[:, 1] > self.rig.height - margin_px)):
                return False
        return True


def pose_at(rig: Rig, board: Board, u: float, v: float, depth_m: float,
            tilt_deg: tuple[float, float, float]) -> Pose:
    """The board's centre on the left camera's ray through pixel (u, v) at ``depth_m``,
    tilted by a Rodrigues vector in degrees (0, 0, 0: facing the camera)."""
    ray = np.linalg.solve(rig.K1, np.array([u, v, 1.0]))
    centre = ray * depth_m
    R = rotation(*tilt_deg)
    return Pose(R, centre - R @ board.centre)


def calibration_views(rig: Rig, board: Board, n: int = 18, seed: int = 1,
                      renderer: Renderer | None = None) -> list[Pose]:
    """``n`` board poses, all fully visible in both cameras: near and far, facing and
    tilted up to about 35 degrees, in the middle and in the four corners of the image."""
    rng = np.random.default_rng(seed)
    renderer = renderer or Renderer(rig, board, supersample=1)
    w, h = rig.width, rig.height
    spots = [(0.5, 0.5), (0.22, 0.25), (0.78, 0.25), (0.22, 0.75), (0.78, 0.75),
             (0.5, 0.28), (0.5, 0.72), (0.28, 0.5), (0.72, 0.5)]
    poses: list[Pose] = []
    attempt = 0
    while len(poses) < n and attempt < 50 * n:
        i = len(poses)
        sx, sy = spots[i % len(spots)]
        near = i % len(spots) in (0, 5, 6, 7)    # a near board only fits mid-image
        depth = rng.uniform(0.48, 0.56) if near else rng.uniform(0.65, 1.3)
        depth *= 1 + 0.03 * (attempt // 10)  # step back when it does not fit
        tilt_mag = 0.0 if i % 4 == 1 else rng.uniform(15, 35)
        phi = rng.uniform(0, 2 * math.pi)
        tilt = (tilt_mag * math.cos(phi), tilt_mag * math.sin(phi), rng.uniform(-12, 12))
        jitter = 0.05 * (attempt // 10)      # move towards the centre when it does not fit
        u = w * (sx + (0.5 - sx) * min(1.0, jitter))
        v = h * (sy + (0.5 - sy) * min(1.0, jitter))
        pose = pose_at(rig, board, u, v, depth, tilt)
        attempt += 1
        if renderer.visible(pose):
            poses.append(pose)
            attempt = 0
    if len(poses) < n:
        raise ValueError(f"only {len(poses)} of {n} board poses fit in the rig's images; "
                         "use a smaller board or a wider lens")
    return poses


def render_views(rig: Rig, board: Board, n: int = 18, seed: int = 1,
                 noise: float = 1.0) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``n`` rendered (left, right) pairs of :func:`calibration_views`."""
    renderer = Renderer(rig, board)
    rng = np.random.default_rng(seed + 1000)
    for pose in calibration_views(rig, board, n, seed, renderer):
        yield renderer.render(pose, noise, rng)


def write_views(folder: str | Path, rig: Rig, board: Board, n: int = 18,
                seed: int = 1) -> int:
    """Write ``n`` pairs as ``left/NNNNNN.png`` + ``right/NNNNNN.png``; returns n."""
    folder = Path(folder)
    (folder / "left").mkdir(parents=True, exist_ok=True)
    (folder / "right").mkdir(parents=True, exist_ok=True)
    count = 0
    for i, (left, right) in enumerate(render_views(rig, board, n, seed)):
        for side, img in (("left", left), ("right", right)):
            if not cv2.imwrite(str(folder / side / f"{i:06d}.png"), img):
                raise OSError(f"cannot write images into {folder / side}")
        count += 1
    return count
