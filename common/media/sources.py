"""Frame sources: stereo pairs from folders, videos, camera devices or MCAP recordings.

``open_source(spec, **options)`` returns a :class:`FrameSource`, an iterator of
:class:`Frame` objects, behind which the camera service runs one loop whatever the origin.

Spec syntax (the first that applies wins):

=====================================  =====================================================
``sample``                             the bundled sample (when no such path exists)
``RUN.mcap``                           a recording's pairs (media/mcap_source.py)
a folder                               pairs of images, layout recognised by itself:
                                       ``left/`` + ``right/``; KITTI ``image_2/`` +
                                       ``image_3/`` (also ``image_0/``+``image_1/``,
                                       ``image_02/data``+``image_03/data``); Middlebury
                                       ``im2`` + ``im6`` (or ``im0`` + ``im1``) ``.png/.ppm``;
                                       Tsukuba ``scene1.row3.col3`` + ``scene1.row3.col4``.
                                       Other names: ``left_glob=``/``right_glob=`` patterns
                                       (relative to the folder). Frames in sorted name order.
a video file                           side by side: left half = left image
``device:N`` / ``device:/dev/videoN``  one side-by-side camera device
``N,M`` / ``/dev/videoN,/dev/videoM``  two camera devices (left, right)
=====================================  =====================================================

Options (all sources): ``start`` (first frame index), ``count`` (frames per pass),
``loop`` (start over at ``start`` after the last frame; ``Frame.index`` stays the position
in the source), ``calibration`` (an OpenCV stereo calibration file, see :class:`Rectifier`),
``size=(w, h)`` (resize after rectification), ``gray`` (convert to grayscale).
Devices also take ``capture_size=(w, h)``. Pacing is not the source's job: a folder or a
file is read as fast as the caller iterates; the camera service paces.
"""

from __future__ import annotations

import glob
import logging
import os
import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stereonav.common.media import calibration as calib
from stereonav.common.media.errors import RecordingError, SourceError, SourceReadError

log = logging.getLogger(__name__)

IMAGE_EXTENSIONS = (".png", ".ppm", ".pgm", ".pnm", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
VIDEO_EXTENSIONS = (".avi", ".mkv", ".mp4", ".mov", ".webm", ".m4v", ".mpg", ".mpeg", ".ogv")
#: sub-folder layouts recognised in a folder, tried in order
FOLDER_LAYOUTS: tuple[tuple[str, str], ...] = (
    ("left", "right"),
    ("image_2", "image_3"),
    ("image_0", "image_1"),
    ("image_02/data", "image_03/data"),
)
#: single-pair file names recognised in a folder (left stem, right stem)
PAIR_FILES: tuple[tuple[str, str], ...] = (
    ("im2", "im6"),
    ("im0", "im1"),
    ("scene1.row3.col3", "scene1.row3.col4"),
)


@dataclass(frozen=True)
class Frame:
    """One rectified stereo pair. ``left``/``right``: uint8, H x W (gray) or H x W x 3 (BGR),
    same shape. ``index``: position in the source (0 = its first frame, whatever ``start``).
    ``recorded_stamp_ns``: the original capture time when the source knows it (recordings).

    A frame also unpacks as ``left, right, recorded_stamp_ns``.
    """

    left: np.ndarray
    right: np.ndarray
    index: int
    recorded_stamp_ns: int | None = None

    def __iter__(self) -> Iterator[Any]:
        return iter((self.left, self.right, self.recorded_stamp_ns))

    @property
    def width(self) -> int:
        return int(self.left.shape[1])

    @property
    def height(self) -> int:
        return int(self.left.shape[0])


# --------------------------------------------------------------------------- images


def to_uint8(image: np.ndarray, gray: bool = False) -> np.ndarray:
    """uint8 gray (H x W) or BGR (H x W x 3) from what ``cv2.imread`` or a capture returns."""
    if image.dtype == np.uint16:
        image = ((image.astype(np.uint32) + 128) // 257).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise SourceError(f"unsupported pixel type {image.dtype}; use 8- or 16-bit images")
    if image.ndim == 3:
        if image.shape[2] == 1:
            image = image[:, :, 0]
        elif image.shape[2] == 4:
            image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
        elif image.shape[2] != 3:
            raise SourceError(f"unsupported image shape {image.shape}")
    if gray and image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return np.ascontiguousarray(image)


def read_image(path: str | Path, gray: bool = False) -> np.ndarray:
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise SourceError(f"cannot read image {path} (missing, unreadable or not an image)")
    return to_uint8(img, gray)


def _check_pair(left: np.ndarray, right: np.ndarray, what: str) -> None:
    if left.shape != right.shape:
        raise SourceError(
            f"{what}: left and right differ in size or channels ({left.shape} vs {right.shape})"
        )


# --------------------------------------------------------------------------- rectification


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
            raise SourceError(f"no calibration file {self.path}")
        calib.check_calibration_file(self.path)
        try:
            fs = cv2.FileStorage(self.path, cv2.FILE_STORAGE_READ)
        except (cv2.error, SystemError) as exc:  # OpenCV wraps parse errors in SystemError
            reason = str(exc.__cause__ or exc).strip().splitlines()[-1]
            raise SourceError(f"cannot read calibration {self.path}: {reason}") from None
        if not fs.isOpened():
            raise SourceError(f"cannot read calibration {self.path} (not a cv2.FileStorage file)")
        try:
            def _read_mat(fs: cv2.FileStorage, *names: str) -> np.ndarray | None:
                return calib.read_matrix(fs, self.path, *names)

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
            raise SourceError(f"{self.path}: needs camera matrices K1 and K2 (or M1 and M2)")
        for name in ("K1", "K2", "R", "R1", "R2"):
            m = getattr(self, name)
            if m is not None and m.size != 9:
                raise SourceError(f"{self.path}: {name} must be 3x3, got {m.size} values")
            if m is not None:
                setattr(self, name, m.reshape(3, 3))
        for name in ("P1", "P2"):
            m = getattr(self, name)
            if m is not None and m.size != 12:
                raise SourceError(f"{self.path}: {name} must be 3x4, got {m.size} values")
            if m is not None:
                setattr(self, name, m.reshape(3, 4))
        self.D1 = np.zeros(5) if self.D1 is None else self.D1.reshape(-1)
        self.D2 = np.zeros(5) if self.D2 is None else self.D2.reshape(-1)
        have_rect = all(m is not None for m in (self.R1, self.R2, self.P1, self.P2))
        if not have_rect and (self.R is None or self.T is None or self.T.size != 3):
            raise SourceError(f"{self.path}: needs R and T (3 values), or R1, R2, P1 and P2")
        self.size: tuple[int, int] | None = None
        if size is not None and size.size == 2:
            self.size = (int(size.reshape(-1)[0]), int(size.reshape(-1)[1]))
        elif w is not None and h is not None:
            self.size = (int(w[0]), int(h[0]))
        self._maps: tuple[Any, Any, Any, Any] | None = None
        calib.check_rig(self.path, K1=self.K1, D1=self.D1, K2=self.K2, D2=self.D2, R=self.R,
                        T=self.T, R1=self.R1, R2=self.R2, P1=self.P1, P2=self.P2,
                        size=self.size)

    def _compute(self, size: tuple[int, int]) -> None:
        try:
            self._build(size)
        except cv2.error as exc:
            raise calib.CalibrationError(f"{self.path}: OpenCV cannot rectify with it: "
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
            calib.check_principal_point(self.path, name, k, size)
        calib.check_zoom(self.path, k1, np.asarray(self.P1))
        m1 = cv2.initUndistortRectifyMap(k1, d1, np.asarray(self.R1), np.asarray(self.P1), size,
                                         cv2.CV_32FC1)
        m2 = cv2.initUndistortRectifyMap(k2, d2, np.asarray(self.R2), np.asarray(self.P2), size,
                                         cv2.CV_32FC1)
        calib.check_maps(self.path, (m1[0], m1[1], m2[0], m2[1]), size)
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
                raise SourceError(
                    f"calibration {self.path} is for {self.size[0]}x{self.size[1]} images, "
                    f"the source gives {size[0]}x{size[1]}"
                )
            self._compute(size)
        elif self.size != size:
            raise SourceError(
                f"frame size changed to {size[0]}x{size[1]} (calibration maps are for "
                f"{self.size[0]}x{self.size[1]})"  # type: ignore[index]
            )
        assert self._maps is not None
        a, b, c, d = self._maps
        return (
            cv2.remap(left, a, b, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
            cv2.remap(right, c, d, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT),
        )


# --------------------------------------------------------------------------- sources


RawPairs = Callable[[int], Iterator[tuple[np.ndarray, np.ndarray, int, int | None]]]


class FrameSource:
    """An iterator of :class:`Frame`; ``count``: frames in one pass (None: live/unknown).

    Subclasses provide ``_pairs(start)``: raw (left, right, index, stamp) from position
    ``start`` on. This class applies count/loop, rectification, resizing and gray.
    """

    kind = "source"

    def __init__(
        self,
        description: str,
        total: int | None,
        *,
        start: int = 0,
        count: int | None = None,
        loop: bool = False,
        size: Sequence[int] | None = None,
        calibration: str | Path | Rectifier | None = None,
        gray: bool = False,
    ) -> None:
        self.description = description
        self.start = _check_int("start", start, 0)
        if count is not None:
            count = _check_int("count", count, 1)
        remaining = None
        if total is not None:
            if total <= 0:
                raise SourceError(f"{description} holds no frames")
            if self.start >= total:
                raise SourceError(
                    f"start {self.start} is past the end of {description} ({total} frames)"
                )
            remaining = total - self.start
        self.total = total
        self.limit = count  # frames per pass asked for (None: all)
        #: frames in one pass: ``count`` clipped to what the source holds; None when unknown
        self.count = remaining if count is None else (
            count if remaining is None else min(count, remaining))
        self.loop = bool(loop)
        self.size = _check_size("size", size)
        if calibration is None or isinstance(calibration, Rectifier):
            self.rectifier = calibration
        else:
            self.rectifier = Rectifier(calibration)
        self.gray = bool(gray)
        self._camera: Any = None
        self._scale: float | None = None
        self._iter: Iterator[Frame] | None = None
        self._closed = False

    @property
    def camera(self) -> Any:
        """``messages.Camera`` (focal_px, baseline_m) when the source knows it, else None;
        the focal length follows ``size`` once the first frame has been read."""
        cam = self._camera
        if cam is None or self._scale is None or self._scale == 1.0:
            return cam
        from stereonav.common.wire.messages import Camera

        return Camera(cam.focal_px * self._scale, cam.baseline_m)

    @camera.setter
    def camera(self, value: Any) -> None:
        self._camera = value

    # subclasses
    def _pairs(self, start: int) -> Iterator[tuple[np.ndarray, np.ndarray, int, int | None]]:
        raise NotImplementedError

    def _release(self) -> None:
        pass

    def _frames(self) -> Iterator[Frame]:
        while True:
            produced = 0
            for left, right, index, stamp in self._pairs(self.start):
                if self._closed:
                    return
                if self.limit is not None and produced >= self.limit:
                    break
                yield self._finish(left, right, index, stamp)
                produced += 1
            if not self.loop or produced == 0 or self._closed:
                return

    def _finish(
        self, left: np.ndarray, right: np.ndarray, index: int, stamp: int | None
    ) -> Frame:
        left = to_uint8(left, self.gray)
        right = to_uint8(right, self.gray)
        _check_pair(left, right, f"{self.description} frame {index}")
        if self.rectifier is not None:
            left, right = self.rectifier(left, right)
        if self.size is not None and self._scale is None:
            self._scale = self.size[0] / left.shape[1]
        if self.size is not None and (left.shape[1], left.shape[0]) != self.size:
            shrink = self.size[0] * self.size[1] < left.shape[0] * left.shape[1]
            interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
            left = cv2.resize(left, self.size, interpolation=interp)
            right = cv2.resize(right, self.size, interpolation=interp)
        return Frame(left, right, index, stamp)

    def __iter__(self) -> Iterator[Frame]:
        return self

    def __next__(self) -> Frame:
        """The next frame; SourceReadError (a failure, exit 1) when reading fails after the
        source opened fine (an unreadable image, a damaged chunk of a recording)."""
        if self._closed:
            raise StopIteration
        if self._iter is None:
            self._iter = self._frames()
        try:
            return next(self._iter)
        except SourceReadError:
            raise
        except (SourceError, RecordingError) as exc:
            raise SourceReadError(str(exc)) from exc

    def __len__(self) -> int:
        if self.count is None:
            raise TypeError(f"{self.description} is live: it has no length")
        return self.count

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._release()

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.description} count={self.count}>"


def _check_int(name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise SourceError(f"{name} must be a whole number >= {minimum}, got {value!r}")
    return int(value)


def _check_size(name: str, size: Sequence[int] | str | None) -> tuple[int, int] | None:
    if size is None:
        return None
    if isinstance(size, str):
        m = re.fullmatch(r"\s*(\d+)\s*[xX,]\s*(\d+)\s*", size)
        if not m:
            raise SourceError(f"{name} must look like 320x240, got {size!r}")
        size = (int(m.group(1)), int(m.group(2)))
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise SourceError(f"{name} must be (width, height), got {size!r}") from None
    if not (8 <= w <= 8192 and 8 <= h <= 8192):
        raise SourceError(f"{name} must be from 8x8 to 8192x8192, got {w}x{h}")
    return w, h


class FolderSource(FrameSource):
    """Pairs of image files, matched by sorted name order."""

    kind = "folder"

    def __init__(self, lefts: list[Path], rights: list[Path], description: str,
                 **options: Any) -> None:
        if len(lefts) != len(rights):
            raise SourceError(
                f"{description}: {len(lefts)} left images but {len(rights)} right images; "
                "every left image needs a right one"
            )
        if not lefts:
            raise SourceError(f"{description}: no images found")
        self.lefts = lefts
        self.rights = rights
        super().__init__(description, len(lefts), **options)

    def _pairs(self, start: int) -> Iterator[tuple[np.ndarray, np.ndarray, int, int | None]]:
        for i in range(start, len(self.lefts)):
            left = read_image(self.lefts[i])
            right = read_image(self.rights[i])
            if left.shape[:2] != right.shape[:2]:
                raise SourceError(
                    f"{self.lefts[i].name} is {left.shape[1]}x{left.shape[0]} but "
                    f"{self.rights[i].name} is {right.shape[1]}x{right.shape[0]}; the two "
                    "images of a pair must have the same size"
                )
            if left.ndim != right.ndim:  # one gray, one colour: make both gray
                left, right = to_uint8(left, True), to_uint8(right, True)
            yield left, right, i, None


def _images_in(folder: Path) -> list[Path]:
    return sorted(
        p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS
    )


def _glob(folder: Path, pattern: str) -> list[Path]:
    pat = pattern if os.path.isabs(pattern) else str(folder / pattern)
    return sorted(Path(p) for p in glob.glob(pat) if Path(p).is_file())


def folder_source(
    folder: Path,
    *,
    left_glob: str | None = None,
    right_glob: str | None = None,
    **options: Any,
) -> FolderSource:
    """A folder of pairs: the recognised layouts, or ``left_glob``/``right_glob`` patterns."""
    if (left_glob is None) != (right_glob is None):
        raise SourceError("give both left_glob and right_glob, or neither")
    if left_glob is not None and right_glob is not None:
        lefts, rights = _glob(folder, left_glob), _glob(folder, right_glob)
        if not lefts:
            raise SourceError(f"no file in {folder} matches left_glob {left_glob!r}")
        if not rights:
            raise SourceError(f"no file in {folder} matches right_glob {right_glob!r}")
        overlap = set(lefts) & set(rights)
        if overlap:
            raise SourceError(
                f"left_glob and right_glob both match {sorted(overlap)[0].name}; "
                "make the patterns distinct"
            )
        return FolderSource(lefts, rights, f"{folder} ({left_glob} + {right_glob})", **options)
    for lname, rname in FOLDER_LAYOUTS:
        ldir, rdir = folder / lname, folder / rname
        if ldir.is_dir() and rdir.is_dir():
            desc = f"{folder} ({lname}/ + {rname}/)"
            src = FolderSource(_images_in(ldir), _images_in(rdir), desc, **options)
            src.camera = _manifest_camera(folder)
            return src
    for lstem, rstem in PAIR_FILES:
        for ext in (".png", ".ppm", ".pgm", ".pnm", ".jpg", ".bmp", ".tif"):
            lp, rp = folder / f"{lstem}{ext}", folder / f"{rstem}{ext}"
            if lp.is_file() and rp.is_file():
                return FolderSource([lp], [rp], f"{folder} ({lp.name} + {rp.name})", **options)
    layouts = ", ".join(f"{a}/+{b}/" for a, b in FOLDER_LAYOUTS)
    files = ", ".join(f"{a}+{b}" for a, b in PAIR_FILES)
    raise SourceError(
        f"{folder}: no stereo layout recognised (sub-folders {layouts}; files {files}); "
        "name the files with left_glob and right_glob (e.g. --left-glob '*_L.png')"
    )


def _manifest_camera(folder: Path) -> Any:
    """focal/baseline from a synth ``manifest.json`` in the folder, if there is one."""
    path = folder / "manifest.json"
    if not path.is_file():
        return None
    import json

    from stereonav.common.wire.messages import Camera

    try:
        cam = json.loads(path.read_text(encoding="utf-8")).get("camera", {})
        return Camera(float(cam["focal_px"]), float(cam["baseline_m"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        log.warning("ignoring camera of %s: %s", path, exc)
        return None


class VideoSource(FrameSource):
    """A side-by-side video file: the left half of each frame is the left image."""

    kind = "video"

    def __init__(self, path: Path, **options: Any) -> None:
        self.path = path
        cap = self._open()
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        cap.release()
        super().__init__(f"video {path}", n if n > 0 else None, **options)

    def _open(self) -> cv2.VideoCapture:
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise SourceError(f"cannot open video {self.path} (unsupported codec or not a video)")
        return cap

    def _pairs(self, start: int) -> Iterator[tuple[np.ndarray, np.ndarray, int, int | None]]:
        cap = self._open()
        self._cap = cap
        try:
            for _ in range(start):  # grab() is exact where seeking is not
                if not cap.grab():
                    return
            i = start
            while True:
                ok, frame = cap.read()
                if not ok or frame is None:
                    return
                yield (*split_side_by_side(frame, f"{self.path} frame {i}"), i, None)
                i += 1
        finally:
            cap.release()

    def _release(self) -> None:
        cap = getattr(self, "_cap", None)
        if cap is not None:
            cap.release()


def split_side_by_side(frame: np.ndarray, what: str = "frame") -> tuple[np.ndarray, np.ndarray]:
    """Left half, right half of a side-by-side frame (the width must be even)."""
    w = frame.shape[1]
    if w % 2:
        raise SourceError(f"{what} is {w} px wide; a side-by-side frame needs an even width")
    return frame[:, : w // 2], frame[:, w // 2 :]


def _device_arg(text: str) -> int | str:
    text = text.strip()
    if re.fullmatch(r"\d+", text):
        return int(text)
    if re.fullmatch(r"/dev/video\d+", text) or text.startswith("/dev/"):
        return text
    raise SourceError(f"bad camera device {text!r}: use a number (0) or a path (/dev/video0)")


class DeviceSource(FrameSource):
    """Live cameras: one side-by-side device, or two devices (left, right)."""

    kind = "device"

    def __init__(self, devices: Sequence[int | str], *,
                 capture_size: Sequence[int] | str | None = None, **options: Any) -> None:
        self.devices = list(devices)
        self._caps: list[cv2.VideoCapture] = []
        cap_size = _check_size("capture_size", capture_size)
        for dev in self.devices:
            cap = cv2.VideoCapture(dev)
            if not cap.isOpened():
                self._release()
                raise SourceError(f"cannot open camera device {dev!r}")
            cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # freshest frame, not the driver's queue
            if cap_size is not None:
                cap.set(cv2.CAP_PROP_FRAME_WIDTH, cap_size[0])
                cap.set(cv2.CAP_PROP_FRAME_HEIGHT, cap_size[1])
            self._caps.append(cap)
        names = ",".join(str(d) for d in self.devices)
        kind = "side-by-side device" if len(self.devices) == 1 else "devices"
        super().__init__(f"{kind} {names}", None, **options)

    def _pairs(self, start: int) -> Iterator[tuple[np.ndarray, np.ndarray, int, int | None]]:
        i = 0
        while True:
            if not all(cap.grab() for cap in self._caps):  # grab both first: closest in time
                raise SourceError(f"{self.description} stopped delivering frames")
            images = []
            for cap in self._caps:
                ok, img = cap.retrieve()
                if not ok or img is None:
                    raise SourceError(f"{self.description} stopped delivering frames")
                images.append(img)
            if i >= start:
                if len(images) == 1:
                    left, right = split_side_by_side(images[0], self.description)
                else:
                    left, right = images
                yield left, right, i, None
            i += 1

    def _release(self) -> None:
        for cap in self._caps:
            cap.release()
        self._caps = []


# --------------------------------------------------------------------------- entry point

_DEVICE_PREFIX = "device:"
_COMMON = ("start", "count", "loop", "size", "calibration", "gray")


@dataclass(frozen=True)
class ParsedSpec:
    kind: str  # "sample" | "mcap" | "folder" | "video" | "devices"
    path: Path | None = None
    devices: tuple[int | str, ...] = ()


def parse_spec(spec: str) -> ParsedSpec:
    """What ``spec`` names, without opening it (see the module docstring for the syntax)."""
    if not isinstance(spec, str | os.PathLike) or not str(spec).strip():
        raise SourceError("empty source: give a folder, a video, an .mcap file or device:N")
    text = str(spec).strip()
    path = Path(text).expanduser()
    if text.lower().startswith(_DEVICE_PREFIX):
        return ParsedSpec("devices", devices=(_device_arg(text[len(_DEVICE_PREFIX):]),))
    if path.suffix.lower() == ".mcap":
        return ParsedSpec("mcap", path=path)
    if path.is_dir():
        return ParsedSpec("folder", path=path)
    if path.is_file():
        return ParsedSpec("video", path=path)
    if text == "sample":
        return ParsedSpec("sample")
    if "," in text:
        parts = [p for p in text.split(",")]
        if len(parts) != 2:
            raise SourceError(f"two camera devices are written LEFT,RIGHT (e.g. 0,2), got {text!r}")
        return ParsedSpec("devices", devices=(_device_arg(parts[0]), _device_arg(parts[1])))
    if re.fullmatch(r"/dev/video\d+", text):
        return ParsedSpec("devices", devices=(text,))
    if path.suffix.lower() in VIDEO_EXTENSIONS:
        raise SourceError(f"no video file {text}")
    raise SourceError(
        f"no file or folder {text!r}; a source is a folder of pairs, a side-by-side video, "
        "an .mcap recording, device:N (one side-by-side camera), N,M (two cameras) or 'sample'"
    )


def open_source(spec: str | os.PathLike[str], **options: Any) -> FrameSource:
    """Open the frame source named by ``spec`` (syntax and options: module docstring).

    ``.mcap`` files also take ``robot`` and ``start_s`` (see
    :class:`~stereonav.common.media.mcap_source.McapSource`); unknown options are refused.
    """
    parsed = parse_spec(str(spec))
    common = {k: options.pop(k) for k in _COMMON if k in options and options[k] is not None}
    globs = {k: options.pop(k) for k in ("left_glob", "right_glob") if k in options}
    if parsed.kind != "folder" and any(v is not None for v in globs.values()):
        raise SourceError("left_glob/right_glob apply to a folder source only")
    capture = options.pop("capture_size", None)
    if parsed.kind == "mcap":
        assert parsed.path is not None
        if not parsed.path.is_file():
            raise SourceError(f"no recording {parsed.path}")
        from stereonav.common.media.mcap_source import McapSource

        extra = {k: options.pop(k) for k in ("robot", "start_s") if k in options}
        if options:
            raise SourceError(f"unknown source option(s): {', '.join(sorted(options))}")
        try:
            return McapSource(parsed.path, **extra, **common)
        except RecordingError as exc:
            raise SourceError(str(exc)) from None
    if options:
        raise SourceError(f"unknown source option(s): {', '.join(sorted(options))}")
    if parsed.kind == "sample":
        from stereonav.common.datasets.scenes import sample_dir

        return folder_source(sample_dir(), **common)
    if parsed.kind == "folder":
        assert parsed.path is not None
        return folder_source(parsed.path, **globs, **common)
    if parsed.kind == "video":
        assert parsed.path is not None
        return VideoSource(parsed.path, **common)
    return DeviceSource(parsed.devices, capture_size=capture, **common)
