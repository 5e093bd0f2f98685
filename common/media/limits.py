"""Image files read with their size checked first (folder sources, calibration images,
check-rectification): the header says what decoding would allocate, so a 389 KB PNG pair
declaring 20000 x 20000 is one line instead of 2.4-5.9 GB and an out-of-memory traceback.
The limits themselves are :mod:`stereonav.common.wire.limits`'."""

from __future__ import annotations

from pathlib import Path

from stereonav.common.media.errors import SourceError
from stereonav.common.wire import limits

__all__ = ["MAX_IMAGE_FILE_BYTES", "read_image_file"]

#: the largest image file read: a 16-bit 4-channel image at the side limit
MAX_IMAGE_FILE_BYTES = limits.MAX_IMAGE_SIDE * limits.MAX_IMAGE_SIDE * 8 + (1 << 20)


def read_image_file(path: str | Path, max_side: int = limits.MAX_IMAGE_SIDE) -> bytes:
    """The bytes of the image file ``path``, once its size (on disk, and as its header
    declares: PNG, JPEG, PNM, BMP) is within the limits; SourceError naming the limit
    otherwise. Formats whose header is not read here are bounded by the file size only."""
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
    if declared is not None:
        problem = limits.image_size_problem(*declared, max_side, max_side)
        if problem:
            raise SourceError(f"image {path} declares {problem} (not decoded)")
    return data
