"""Side-by-side video files (the left half of each frame is the left image)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stereonav.common.media.errors import SourceError
from stereonav.common.media.sources.base import FrameSource, split_side_by_side
from stereonav.common.wire import limits

__all__ = ["VIDEO_EXTENSIONS", "VideoSource"]

VIDEO_EXTENSIONS = (".avi", ".mkv", ".mp4", ".mov", ".webm", ".m4v", ".mpg", ".mpeg", ".ogv")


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
        # the container's declared frame size, before a frame is decoded: a side-by-side
        # frame holds two images of at most the side limit each
        width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        problem = limits.image_size_problem(width, height, 2 * limits.MAX_IMAGE_SIDE,
                                            limits.MAX_IMAGE_SIDE)
        if problem:
            cap.release()
            raise SourceError(f"video {self.path} declares frames of {problem} "
                              f"(side by side: two images of at most "
                              f"{limits.MAX_IMAGE_SIDE} x {limits.MAX_IMAGE_SIDE}; not decoded)")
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

