"""Live camera devices: one side-by-side device, or two devices (left, right)."""

from __future__ import annotations

import re
from collections.abc import Iterator, Sequence
from typing import Any

import cv2
import numpy as np

from stereonav.common.media.errors import SourceError
from stereonav.common.media.sources.base import FrameSource, _check_size, split_side_by_side

__all__ = ["DeviceSource", "parse_device"]


def parse_device(text: str) -> int | str:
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

