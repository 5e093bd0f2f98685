"""Image files are read only when their header says a size within the limits."""

from __future__ import annotations

import struct
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.media.errors import SourceError
from stereonav.common.media.limits import decode_image_file, read_image_file
from stereonav.common.media.sources.base import read_image


def tiff_declaring(path: Path, width: int, height: int) -> Path:
    """A 38-byte little-endian TIFF whose first directory says width x height (LONG)."""
    entries = [(256, 4, 1, width), (257, 4, 1, height)]
    ifd = struct.pack("<H", len(entries)) + b"".join(
        struct.pack("<HHII", *e) for e in entries) + struct.pack("<I", 0)
    path.write_bytes(b"II*\x00" + struct.pack("<I", 8) + ifd)
    return path


def test_a_tiff_declaring_20000_by_20000_is_refused_before_decoding(tmp_path, monkeypatch):
    calls: list[int] = []
    monkeypatch.setattr(cv2, "imdecode", lambda *a: calls.append(1))
    with pytest.raises(SourceError, match="declares 20000x20000 exceeds the limit 4096x4096"):
        read_image(tiff_declaring(tmp_path / "bomb.tif", 20000, 20000))
    assert calls == []


def test_a_format_whose_size_cannot_be_read_is_refused_whatever_its_name(tmp_path):
    # OpenCV would decode OpenEXR (magic 76 2f 31 01) by content, even named .png
    exr = tmp_path / "left.png"
    exr.write_bytes(b"\x76\x2f\x31\x01" + bytes(60))
    with pytest.raises(SourceError, match="not a PNG, JPEG, PNM, PFM, BMP, TIFF or WebP"):
        read_image_file(exr)


@pytest.mark.parametrize("ext", [".tif", ".webp", ".png", ".bmp"])
def test_real_files_of_every_format_decode(tmp_path, ext):
    img = (np.arange(37 * 53, dtype=np.uint32).reshape(37, 53) % 251).astype(np.uint8)
    path = tmp_path / f"x{ext}"
    params = [cv2.IMWRITE_WEBP_QUALITY, 101] if ext == ".webp" else []
    assert cv2.imwrite(str(path), img, params)
    out = decode_image_file(path, cv2.IMREAD_GRAYSCALE)
    assert out.shape == (37, 53)
    assert np.array_equal(out, img)
