"""Image files read with their size checked first (folder sources, calibration images,
check-rectification): the header says what decoding would allocate, so a 389 KB PNG pair
declaring 20000 x 20000 is one line instead of 2.4-5.9 GB and an out-of-memory traceback.
The limits themselves are :mod:`stereonav.common.wire.limits`'."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from stereonav.common.media.errors import SourceError
from stereonav.common.wire import limits

__all__ = ["MAX_IMAGE_FILE_BYTES", "decode_image_file", "read_image_file"]

#: the largest image file read: a 16-bit 4-channel image at the side limit
MAX_IMAGE_FILE_BYTES = limits.MAX_IMAGE_SIDE * limits.MAX_IMAGE_SIDE * 8 + (1 << 20)


def read_image_file(path: str | Path, max_side: int = limits.MAX_IMAGE_SIDE) -> bytes:
    """The bytes of the image file ``path``, once its size (on disk, and as its header
    declares: PNG, JPEG, PNM, PFM, BMP, TIFF, WebP) is within the limits; SourceError naming
    the limit otherwise, or saying the format's size could not be read (not decoded)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_IMAGE_FILE_BYTES:
            raise SourceError(f"image {path}: {size} bytes exceeds the limit of "
                              f"{MAX_IMAGE_FILE_BYTES} bytes")
        data = path.read_bytes()
    except OSError as exc:
        raise SourceError(f"cannot read image {path} ({exc.strerror or exc})") from None
    declared = limits.declared_image_size(data)
    if declared is None:
        # OpenCV decodes more formats than these (by content, whatever the name says:
        # OpenEXR, JPEG 2000, Radiance HDR ...), and an unread header is an unbounded
        # allocation: refused rather than decoded
        raise SourceError(f"cannot read image {path}: not a PNG, JPEG, PNM, PFM, BMP, TIFF "
                          f"or WebP file whose header gives its size (not decoded)")
    problem = limits.image_size_problem(*declared, max_side, max_side)
    if problem:
        raise SourceError(f"image {path} declares {problem} (not decoded)")
    return data


def decode_image_file(path: str | Path, flags: int | None = None) -> np.ndarray:
    """The image in ``path`` decoded by OpenCV (``flags``: ``cv2.IMREAD_*``, default
    unchanged) after :func:`read_image_file`'s checks; SourceError when it cannot be."""
    import cv2

    data = read_image_file(path)
    img = cv2.imdecode(np.frombuffer(data, np.uint8),
                       cv2.IMREAD_UNCHANGED if flags is None else flags) if data else None
    if img is None:
        raise SourceError(f"cannot read image {path} (missing, unreadable or not an image)")
    return img
