"""Frame sources: stereo pairs from folders, videos, camera devices or MCAP recordings.

``open_source(spec, **options)`` returns a :class:`FrameSource`, an iterator of
:class:`Frame` objects, behind which the camera service runs one loop whatever the origin.

Spec syntax (the first that applies wins):

=====================================  =====================================================
``sample``                             the bundled sample (when no such path exists)
``RUN.mcap``                           a recording's pairs (``sources.mcap``)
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
in the source), ``calibration`` (an OpenCV stereo calibration file, see
:class:`~stereonav.common.calibration.rectification.Rectifier`),
``size=(w, h)`` (resize after rectification), ``gray`` (convert to grayscale).
Devices also take ``capture_size=(w, h)``. Pacing is not the source's job: a folder or a
file is read as fast as the caller iterates; the camera service paces.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stereonav.common.media.errors import RecordingError, SourceError, SourceReadError
from stereonav.common.media.sources.base import (
    Frame,
    FrameSource,
    read_image,
    split_side_by_side,
    to_uint8,
)
from stereonav.common.media.sources.device import DeviceSource, parse_device
from stereonav.common.media.sources.folder import FolderSource, folder_source
from stereonav.common.media.sources.video import VIDEO_EXTENSIONS, VideoSource

__all__ = ["DeviceSource", "FolderSource", "Frame", "FrameSource", "ParsedSpec", "SourceError",
           "SourceReadError", "VideoSource", "folder_source", "open_source", "parse_spec",
           "read_image", "split_side_by_side", "to_uint8"]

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
        return ParsedSpec("devices", devices=(parse_device(text[len(_DEVICE_PREFIX):]),))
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
        return ParsedSpec("devices", devices=(parse_device(parts[0]), parse_device(parts[1])))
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
    :class:`~stereonav.common.media.sources.mcap.McapSource`); unknown options are refused.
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
        from stereonav.common.media.sources.mcap import McapSource

        extra = {k: options.pop(k) for k in ("robot", "start_s", "max_chunk_bytes")
                 if k in options}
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
