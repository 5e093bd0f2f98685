"""Images in and out of messages: stereo pairs from arrays (raw or png/jpeg), the arrays of a
pair (raw payloads as read-only views, compressed ones decoded and checked against the
declared size), disparity maps to and from their uint8 arrays.

The wire format itself (fields, limits, validation) is :mod:`stereonav.common.wire.messages`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from stereonav.common.wire.messages import (
    ENCODINGS,
    MAX_HEIGHT,
    MAX_WIDTH,
    RAW_CHANNELS,
    Camera,
    Disparity,
    Pair,
    View,
    _check_pair_bytes,
    _disparity_map,
    _fail,
    _index,
    _pair_map,
    _parse_disparity,
    _parse_pair,
)

__all__ = ["disparity_array", "disparity_from_array", "pair_from_images", "pair_images"]


def _as_uint8_image(img: Any, name: str) -> np.ndarray:
    arr = np.asarray(img)
    if arr.dtype != np.uint8:
        raise _fail("bad_field", f"{name} image must be uint8, got {arr.dtype}")
    if arr.ndim == 3 and arr.shape[2] == 1:
        arr = arr[:, :, 0]
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] != 3):
        raise _fail("bad_field", f"{name} image must be HxW (gray) or HxWx3 (BGR), "
                                 f"got shape {arr.shape}")
    return arr


def pair_from_images(left: np.ndarray, right: np.ndarray, *, robot: str, seq: int,
                     stamp_ns: int, encoding: str = "mono8", jpeg_quality: int = 90,
                     camera: Camera | None = None,
                     recorded_stamp_ns: int | None = None) -> Pair:
    """Build a Pair from two uint8 images (gray HxW or BGR HxWx3, same shape).

    ``mono8`` converts BGR input to gray and ``bgr8`` converts gray input to BGR; ``png`` and
    ``jpeg`` keep the channels as given and compress with cv2.imencode (``jpeg_quality``
    0..100). Raises MessageError (a ValueError) for bad input.
    """
    import cv2

    if encoding not in ENCODINGS:
        raise _fail("bad_encoding", f"unknown pair encoding {encoding!r}: use one of "
                                    f"{', '.join(ENCODINGS)}")
    left_img = _as_uint8_image(left, "left")
    right_img = _as_uint8_image(right, "right")
    if left_img.shape != right_img.shape:
        raise _fail("pair_size_mismatch", f"left is {left_img.shape}, right {right_img.shape}")
    height, width = left_img.shape[:2]
    if encoding == "mono8" and left_img.ndim == 3:
        left_img = cv2.cvtColor(left_img, cv2.COLOR_BGR2GRAY)
        right_img = cv2.cvtColor(right_img, cv2.COLOR_BGR2GRAY)
    elif encoding == "bgr8" and left_img.ndim == 2:
        left_img = cv2.cvtColor(left_img, cv2.COLOR_GRAY2BGR)
        right_img = cv2.cvtColor(right_img, cv2.COLOR_GRAY2BGR)
    if encoding in RAW_CHANNELS:
        left_bytes = np.ascontiguousarray(left_img).tobytes()
        right_bytes = np.ascontiguousarray(right_img).tobytes()
    else:
        if encoding == "jpeg":
            quality = _index(jpeg_quality, "jpeg_quality")
            if not 0 <= quality <= 100:
                raise _fail("bad_field", f"jpeg_quality = {quality} is outside 0..100")
            ext, params = ".jpg", [cv2.IMWRITE_JPEG_QUALITY, quality]
        else:
            ext, params = ".png", [cv2.IMWRITE_PNG_COMPRESSION, 1]
        images = []
        for name, img in (("left", left_img), ("right", right_img)):
            ok, buf = cv2.imencode(ext, img, params)
            if not ok:
                raise _fail("decode_failed", f"cv2.imencode could not write {name} as {encoding}")
            images.append(buf.tobytes())
        left_bytes, right_bytes = images
    pair = Pair(robot=robot, seq=seq, stamp_ns=stamp_ns, width=int(width), height=int(height),
                encoding=encoding, left=left_bytes, right=right_bytes, camera=camera,
                recorded_stamp_ns=recorded_stamp_ns)
    _parse_pair(_pair_map(pair), MAX_WIDTH, MAX_HEIGHT)
    return pair


_PNG_END = b"IEND\xaeB`\x82"      # the IEND chunk's type and CRC: the last 8 bytes of a PNG
_JPEG_END = b"\xff\xd9"          # EOI


def _complete(data: bytes | bytearray | memoryview, encoding: str) -> bool:
    """Does the file end as its format says (PNG: the IEND chunk; JPEG: the EOI marker,
    trailing zero padding allowed)? Decoders fill in what a cut-off file lacks."""
    tail = bytes(memoryview(data)[-4096:])
    if encoding == "png":
        return tail.endswith(_PNG_END)
    return tail.rstrip(b"\x00").endswith(_JPEG_END)


def _decode_image(data: bytes | bytearray | memoryview, pair: Pair, side: str) -> np.ndarray:
    import cv2

    if not _complete(data, pair.encoding):
        end = "IEND chunk" if pair.encoding == "png" else "EOI marker"
        raise _fail("decode_failed", f"{side} {pair.encoding} is cut off (it does not end "
                                     f"with the {end})")
    try:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except cv2.error as exc:
        raise _fail("decode_failed", f"{side} {pair.encoding}: {exc}".splitlines()[0]) from None
    if img is None:
        raise _fail("decode_failed", f"{side} {pair.encoding} could not be decoded")
    if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
        channels = 1 if img.ndim == 2 else img.shape[2]
        raise _fail("bad_encoding", f"{side} {pair.encoding} decodes to {img.dtype} with "
                                    f"{channels} channels; only 8-bit gray or BGR are supported")
    if img.shape[:2] != (pair.height, pair.width):
        raise _fail("size_mismatch", f"{side} {pair.encoding} decodes to "
                                     f"{img.shape[1]}x{img.shape[0]}, the message says "
                                     f"{pair.width}x{pair.height}")
    return img


def pair_images(pair: Pair, max_size: tuple[int, int] = (MAX_WIDTH, MAX_HEIGHT)
                ) -> tuple[np.ndarray, np.ndarray]:
    """The two images of a Pair as uint8 arrays: HxW (mono8, gray png/jpeg) or HxWx3 (BGR).

    Raw encodings are returned without copying, as read-only views of the message bytes.
    ``max_size`` is (max_width, max_height), checked before anything is decoded.
    Raises MessageError (decode_failed, bad_encoding, size_mismatch, pair_size_mismatch,
    too_large).
    """
    max_width, max_height = max_size
    if pair.width > max_width or pair.height > max_height:
        raise _fail("too_large", f"{pair.width}x{pair.height} exceeds the limit "
                                 f"{max_width}x{max_height}")
    if pair.encoding not in ENCODINGS:
        raise _fail("bad_encoding", f"unknown pair encoding {pair.encoding!r}")
    _check_pair_bytes(pair.width, pair.height, pair.encoding, pair.left, pair.right)
    if pair.encoding in RAW_CHANNELS:
        shape: tuple[int, ...] = (pair.height, pair.width)
        if RAW_CHANNELS[pair.encoding] == 3:
            shape = (*shape, 3)
        return (np.frombuffer(pair.left, np.uint8).reshape(shape),
                np.frombuffer(pair.right, np.uint8).reshape(shape))
    left = _decode_image(pair.left, pair, "left")
    right = _decode_image(pair.right, pair, "right")
    if left.shape != right.shape:
        raise _fail("pair_size_mismatch", f"left decodes to shape {left.shape}, "
                                          f"right to {right.shape}")
    return left, right


def disparity_from_array(disp: np.ndarray, *, robot: str, seq: int, stamp_ns: int,
                         max_disparity: int, timings_ms: Mapping[str, float] | None = None,
                         camera: Camera | None = None, view: View | None = None
                         ) -> Disparity:
    """Build a Disparity from a uint8 HxW array (values below ``max_disparity``)."""
    arr = np.asarray(disp)
    if arr.dtype != np.uint8 or arr.ndim != 2:
        raise _fail("bad_field", f"disparity must be a uint8 HxW array, got {arr.dtype} "
                                 f"{arr.shape}")
    d = Disparity(robot=robot, seq=seq, stamp_ns=stamp_ns, width=int(arr.shape[1]),
                  height=int(arr.shape[0]), max_disparity=max_disparity,
                  data=np.ascontiguousarray(arr).tobytes(),
                  timings_ms=dict(timings_ms or {}), camera=camera, view=view)
    _parse_disparity(_disparity_map(d), MAX_WIDTH, MAX_HEIGHT)
    return d


def disparity_array(d: Disparity) -> np.ndarray:
    """The disparity map as a read-only uint8 HxW view of the message bytes (no copy)."""
    n = memoryview(d.data).nbytes
    if n != d.width * d.height:
        raise _fail("size_mismatch", f"disparity {d.width}x{d.height} needs "
                                     f"{d.width * d.height} bytes, got {n}")
    return np.frombuffer(d.data, np.uint8).reshape(d.height, d.width)
