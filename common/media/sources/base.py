"""The frame source base: :class:`Frame` (one pair) and :class:`FrameSource` (count, loop,
rectification, resizing and gray for every source), and the image helpers they share.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stereonav.common.calibration.errors import CalibrationError
from stereonav.common.calibration.rectification import Rectifier
from stereonav.common.media.errors import RecordingError, SourceError, SourceReadError
from stereonav.common.media.limits import decode_image_file

__all__ = ["Frame", "FrameSource", "RawPairs", "read_image", "split_side_by_side", "to_uint8"]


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
    return to_uint8(decode_image_file(path), gray)      # its declared size checked first


def _check_pair(left: np.ndarray, right: np.ndarray, what: str) -> None:
    if left.shape != right.shape:
        raise SourceError(
            f"{what}: left and right differ in size or channels ({left.shape} vs {right.shape})"
        )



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
            try:
                self.rectifier = Rectifier(calibration)
            except CalibrationError as exc:
                raise SourceError(str(exc)) from None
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
        except (SourceError, RecordingError, CalibrationError) as exc:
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



def split_side_by_side(frame: np.ndarray, what: str = "frame") -> tuple[np.ndarray, np.ndarray]:
    """Left half, right half of a side-by-side frame (the width must be even)."""
    w = frame.shape[1]
    if w % 2:
        raise SourceError(f"{what} is {w} px wide; a side-by-side frame needs an even width")
    return frame[:, : w // 2], frame[:, w // 2 :]

