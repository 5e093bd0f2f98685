"""Sanity limits shared by every place a camera or an image enters stereonav: what a
camera can be (calibration files, ROS 2 CameraInfo), how large an image may be and what
an encoded image declares before it is decoded (folder sources, calibration images, png
and jpeg pairs). A value outside them is refused naming it (docs/reliability.md)."""

from __future__ import annotations

from typing import Literal

__all__ = ["BASELINE_RANGE_M", "FOCAL_RANGE_PX", "MAX_IMAGE_SIDE", "baseline_problem",
           "declared_image_size", "focal_problem", "image_size_problem"]

#: the stereo baselines accepted, metres (a longer one is usually T in millimetres)
BASELINE_RANGE_M = (0.005, 5.0)
#: the focal lengths accepted, pixels (a 60 degree lens on a 4096 px sensor: 3547 px)
FOCAL_RANGE_PX = (1.0, 100_000.0)


def baseline_problem(baseline_m: float) -> str | None:
    """What is wrong with a baseline (metres), or None."""
    lo, hi = BASELINE_RANGE_M
    if lo <= baseline_m <= hi:      # also False for NaN
        return None
    hint = " (is it in millimetres?)" if baseline_m > hi and baseline_m < hi * 1000 else ""
    return f"a baseline of {baseline_m:g} m, outside {lo:g}..{hi:g} m{hint}"


def focal_problem(focal_px: float) -> str | None:
    """What is wrong with a focal length (pixels), or None."""
    lo, hi = FOCAL_RANGE_PX
    if lo <= focal_px <= hi:
        return None
    return f"a focal length of {focal_px:g} px, outside {lo:g}..{hi:g} px"


#: the largest image side read anywhere (folder sources, calibration images, pair payloads)
MAX_IMAGE_SIDE = 4096


def declared_image_size(data: bytes | bytearray | memoryview) -> tuple[int, int] | None:
    """(width, height) an encoded image declares in its header, read without decoding it:
    PNG and JPEG (:func:`stereonav.common.wire.messages.image_size`, what pair payloads are
    checked with), PNM (P1..P6), PFM, BMP, TIFF and WebP; None for another format or a header
    cut short.
    What a decoder would allocate, so a 389 KB PNG declaring 20000 x 20000 can be refused
    before it costs 1.2 GB."""
    from stereonav.common.wire.messages import image_size

    head = bytes(memoryview(data)[:64])
    if head.startswith(b"\x89PNG"):
        return image_size(data, "png")
    if head.startswith(b"\xff\xd8"):
        return image_size(data, "jpeg")
    if head[:1] == b"P" and head[1:2] in b"123456fF" and len(head) > 2:     # PNM, PFM
        return _pnm_size(bytes(memoryview(data)[:4096]))
    if head.startswith(b"BM") and len(head) >= 26:
        width = int.from_bytes(head[18:22], "little", signed=True)
        height = int.from_bytes(head[22:26], "little", signed=True)
        return abs(width), abs(height)
    if head[:4] in (b"II*\x00", b"MM\x00*"):
        return _tiff_size(memoryview(data))
    if head[:4] == b"RIFF" and head[8:12] == b"WEBP":
        return _webp_size(head)
    return None


#: the most TIFF directory entries read (a real first directory has a few dozen)
_TIFF_MAX_ENTRIES = 512


def _tiff_size(data: memoryview) -> tuple[int, int] | None:
    """ImageWidth (tag 256) and ImageLength (257) of a classic TIFF's first directory,
    SHORT or LONG, either byte order; None if the directory is cut short or lacks them."""
    order: Literal["little", "big"] = "little" if bytes(data[:2]) == b"II" else "big"

    def num(at: int, size: int) -> int | None:
        return int.from_bytes(data[at:at + size], order) if at + size <= len(data) else None

    ifd = num(4, 4)
    count = num(ifd, 2) if ifd is not None else None
    if ifd is None or count is None or count > _TIFF_MAX_ENTRIES:
        return None
    found: dict[int, int] = {}
    for i in range(count):
        at = ifd + 2 + 12 * i
        tag, kind = num(at, 2), num(at + 2, 2)
        if tag in (256, 257) and kind in (3, 4):          # SHORT, LONG
            value = num(at + 8, 2 if kind == 3 else 4)
            if value is None:
                return None
            found[tag] = value
    if 256 in found and 257 in found:
        return found[256], found[257]
    return None


def _webp_size(head: bytes) -> tuple[int, int] | None:
    """The canvas of a WebP: lossy (VP8), lossless (VP8L) or extended (VP8X)."""
    chunk = head[12:16]
    if chunk == b"VP8 " and len(head) >= 30:
        return (int.from_bytes(head[26:28], "little") & 0x3FFF,
                int.from_bytes(head[28:30], "little") & 0x3FFF)
    if chunk == b"VP8L" and len(head) >= 25:
        bits = int.from_bytes(head[21:25], "little")
        return (bits & 0x3FFF) + 1, ((bits >> 14) & 0x3FFF) + 1
    if chunk == b"VP8X" and len(head) >= 30:
        return (int.from_bytes(head[24:27], "little") + 1,
                int.from_bytes(head[27:30], "little") + 1)
    return None


def _pnm_size(head: bytes) -> tuple[int, int] | None:
    tokens: list[int] = []
    for line in head[2:].split(b"\n"):
        for word in line.split(b"#", 1)[0].split():
            if not word.isdigit():
                return None
            tokens.append(int(word))
            if len(tokens) == 2:
                return tokens[0], tokens[1]
    return None


def image_size_problem(width: int, height: int, max_width: int = MAX_IMAGE_SIDE,
                       max_height: int = MAX_IMAGE_SIDE) -> str | None:
    """What is wrong with an image of ``width`` x ``height`` (beyond the limit), or None."""
    if width > max_width or height > max_height:
        return f"{width}x{height} exceeds the limit {max_width}x{max_height}"
    return None
