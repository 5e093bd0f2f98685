"""Video files that browsers play: H.264 in MP4 (PyAV's libx264), VP9 in WebM (OpenCV).

OpenCV's wheel cannot encode H.264 (its FFmpeg is built without an H.264 encoder; the
``avc1``/``H264`` fourccs fail to open), and the ``mp4v`` it writes into ``.mp4`` is MPEG-4
Part 2, which Chrome, Firefox and Safari do not play. So ``.mp4`` goes through PyAV (the
``av`` package, FFmpeg with libx264, extra ``video``): H.264 High profile, yuv420p, the
``moov`` atom first (``+faststart``) so a browser starts playing before the whole file is
loaded. ``.webm`` is VP9 through OpenCV (no extra package); ``.avi`` (MJPG) and ``.mkv``
(MPEG-4 Part 2) stay for desktop players.
"""

from __future__ import annotations

import logging
from fractions import Fraction
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stereonav.common.errors import UsageError

log = logging.getLogger(__name__)

#: suffix -> (codec, who encodes it)
FORMATS: dict[str, tuple[str, str]] = {
    ".mp4": ("h264", "pyav"),
    ".webm": ("vp9", "opencv"),
    ".avi": ("mjpeg", "opencv"),
    ".mkv": ("mpeg4", "opencv"),
}
_FOURCC = {"vp9": "VP90", "mjpeg": "MJPG", "mpeg4": "mp4v"}


class VideoError(UsageError):
    """A video that cannot be written here (format, missing encoder); says what to do."""


def nominal_fps(measured: float, tolerance: float = 0.01) -> Fraction:
    """The exact frame rate a video gets for a rate measured from stamps: the nearest of
    the whole numbers and the NTSC rates (23.976, 29.97, 59.94... = N x 1000/1001) when
    within ``tolerance`` (1 %); else the measurement itself as a fraction with a
    denominator up to 1001. A 10 fps run whose stamps give 10.004 plays at 10, not at
    7823/782."""
    if not measured > 0:
        raise VideoError(f"a frame rate must be > 0, got {measured}")
    nice = [Fraction(max(1, round(measured)))]
    nice += [Fraction(n * 1000, 1001) for n in (24, 30, 48, 60, 120)]
    best = min(nice, key=lambda rate: abs(float(rate) - measured))
    if abs(float(best) - measured) <= tolerance * measured:
        return best
    return Fraction(measured).limit_denominator(1001)


class VideoWriter:
    """Writes BGR uint8 frames of one size (even width and height) to ``path``; the codec
    follows the suffix (:data:`FORMATS`). A context manager; :meth:`close` finishes the file."""

    def __init__(self, path: str | Path, fps: float, size: tuple[int, int]) -> None:
        self.path = Path(path)
        suffix = self.path.suffix.lower()
        if suffix not in FORMATS:
            raise VideoError(f"videos are {', '.join(FORMATS)}, not {self.path.name!r}")
        w, h = int(size[0]), int(size[1])
        if w % 2 or h % 2 or w <= 0 or h <= 0:
            raise VideoError(f"video frames need an even width and height, got {w}x{h}")
        self.size, self.fps = (w, h), float(fps)
        self.codec, backend = FORMATS[suffix]
        self.frames = 0
        self._cv: cv2.VideoWriter | None = None
        self._container: Any = None
        self._stream: Any = None
        if backend == "pyav":
            self._open_pyav()
        else:
            fourcc = cv2.VideoWriter.fourcc(*_FOURCC[self.codec])
            self._cv = cv2.VideoWriter(str(self.path), fourcc, self.fps, self.size)
            if not self._cv.isOpened():
                raise VideoError(f"OpenCV cannot write {self.codec} into {self.path}")

    def _open_pyav(self) -> None:
        try:
            import av
        except ImportError:
            raise VideoError(
                "H.264 .mp4 needs PyAV: pip install 'stereonav[video]' (or pip install av); "
                "or write -o RUN.webm (VP9, through OpenCV)") from None
        self._container = av.open(str(self.path), mode="w",
                                  options={"movflags": "+faststart"})
        rate = Fraction(self.fps).limit_denominator(1001)
        stream = self._container.add_stream("libx264", rate=rate)
        stream.width, stream.height = self.size
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "20", "preset": "veryfast", "profile": "high"}
        self._stream = stream
        self._av = av

    def write(self, image: np.ndarray) -> None:
        image = np.ascontiguousarray(image)
        if image.shape != (self.size[1], self.size[0], 3) or image.dtype != np.uint8:
            raise VideoError(f"frame {self.frames}: expected {self.size[0]}x{self.size[1]} "
                             f"BGR uint8, got {image.shape} {image.dtype}")
        if self._cv is not None:
            self._cv.write(image)
        else:
            frame = self._av.VideoFrame.from_ndarray(image, format="bgr24")
            for packet in self._stream.encode(frame):
                self._container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self._cv is not None:
            self._cv.release()
            self._cv = None
        if self._container is not None:
            for packet in self._stream.encode():    # flush the encoder
                self._container.mux(packet)
            self._container.close()
            self._container = None

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def mp4_codecs(path: str | Path) -> list[str]:
    """The sample entry names (``avc1``, ``mp4v``, ``hvc1``...) of an MP4 file's tracks,
    read from its ``stsd`` boxes: what a browser checks before it plays a track."""
    data = Path(path).read_bytes()
    out: list[str] = []

    def walk(start: int, end: int) -> None:
        at = start
        while at + 8 <= end:
            size = int.from_bytes(data[at:at + 4], "big")
            kind = data[at + 4:at + 8].decode("latin-1")
            header = 8
            if size == 1:
                size, header = int.from_bytes(data[at + 8:at + 16], "big"), 16
            elif size == 0:
                size = end - at
            if size < header or at + size > end:
                return
            if kind in ("moov", "trak", "mdia", "minf", "stbl"):
                walk(at + header, at + size)
            elif kind == "stsd":                     # version/flags, count, then entries
                entry = at + header + 8
                out.append(data[entry + 4:entry + 8].decode("latin-1"))
            at += size

    walk(0, len(data))
    return out
