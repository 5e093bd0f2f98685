"""Folders of image pairs: the recognised layouts (left/right, KITTI, Middlebury, Tsukuba)
or ``left_glob``/``right_glob`` patterns, frames in sorted name order."""

from __future__ import annotations

import glob
import json
import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from stereonav.common.media.errors import SourceError
from stereonav.common.media.sources.base import FrameSource, read_image, to_uint8

__all__ = ["FOLDER_LAYOUTS", "IMAGE_EXTENSIONS", "PAIR_FILES", "FolderSource", "folder_source"]

log = logging.getLogger(__name__)

IMAGE_EXTENSIONS = (".png", ".ppm", ".pgm", ".pnm", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
#: sub-folder layouts recognised in a folder, tried in order
FOLDER_LAYOUTS: tuple[tuple[str, str], ...] = (
    ("left", "right"),
    ("image_2", "image_3"),
    ("image_0", "image_1"),
    ("image_02/data", "image_03/data"),
)
#: single-pair file names recognised in a folder (left stem, right stem)
PAIR_FILES: tuple[tuple[str, str], ...] = (
    ("im2", "im6"),
    ("im0", "im1"),
    ("scene1.row3.col3", "scene1.row3.col4"),
)



class FolderSource(FrameSource):
    """Pairs of image files, matched by sorted name order."""

    kind = "folder"

    def __init__(self, lefts: list[Path], rights: list[Path], description: str,
                 **options: Any) -> None:
        if len(lefts) != len(rights):
            raise SourceError(
                f"{description}: {len(lefts)} left images but {len(rights)} right images; "
                "every left image needs a right one"
            )
        if not lefts:
            raise SourceError(f"{description}: no images found")
        self.lefts = lefts
        self.rights = rights
        super().__init__(description, len(lefts), **options)

    def _pairs(self, start: int) -> Iterator[tuple[np.ndarray, np.ndarray, int, int | None]]:
        for i in range(start, len(self.lefts)):
            left = read_image(self.lefts[i])
            right = read_image(self.rights[i])
            if left.shape[:2] != right.shape[:2]:
                raise SourceError(
                    f"{self.lefts[i].name} is {left.shape[1]}x{left.shape[0]} but "
                    f"{self.rights[i].name} is {right.shape[1]}x{right.shape[0]}; the two "
                    "images of a pair must have the same size"
                )
            if left.ndim != right.ndim:  # one gray, one colour: make both gray
                left, right = to_uint8(left, True), to_uint8(right, True)
            yield left, right, i, None


def _images_in(folder: Path) -> list[Path]:
    return sorted(
        p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS
    )


def _glob(folder: Path, pattern: str) -> list[Path]:
    pat = pattern if os.path.isabs(pattern) else str(folder / pattern)
    return sorted(Path(p) for p in glob.glob(pat) if Path(p).is_file())


def folder_source(
    folder: Path,
    *,
    left_glob: str | None = None,
    right_glob: str | None = None,
    **options: Any,
) -> FolderSource:
    """A folder of pairs: the recognised layouts, or ``left_glob``/``right_glob`` patterns."""
    if (left_glob is None) != (right_glob is None):
        raise SourceError("give both left_glob and right_glob, or neither")
    if left_glob is not None and right_glob is not None:
        lefts, rights = _glob(folder, left_glob), _glob(folder, right_glob)
        if not lefts:
            raise SourceError(f"no file in {folder} matches left_glob {left_glob!r}")
        if not rights:
            raise SourceError(f"no file in {folder} matches right_glob {right_glob!r}")
        overlap = set(lefts) & set(rights)
        if overlap:
            raise SourceError(
                f"left_glob and right_glob both match {sorted(overlap)[0].name}; "
                "make the patterns distinct"
            )
        return FolderSource(lefts, rights, f"{folder} ({left_glob} + {right_glob})", **options)
    for lname, rname in FOLDER_LAYOUTS:
        ldir, rdir = folder / lname, folder / rname
        if ldir.is_dir() and rdir.is_dir():
            desc = f"{folder} ({lname}/ + {rname}/)"
            src = FolderSource(_images_in(ldir), _images_in(rdir), desc, **options)
            src.camera = _manifest_camera(folder)
            return src
    for lstem, rstem in PAIR_FILES:
        for ext in (".png", ".ppm", ".pgm", ".pnm", ".jpg", ".bmp", ".tif"):
            lp, rp = folder / f"{lstem}{ext}", folder / f"{rstem}{ext}"
            if lp.is_file() and rp.is_file():
                return FolderSource([lp], [rp], f"{folder} ({lp.name} + {rp.name})", **options)
    layouts = ", ".join(f"{a}/+{b}/" for a, b in FOLDER_LAYOUTS)
    files = ", ".join(f"{a}+{b}" for a, b in PAIR_FILES)
    raise SourceError(
        f"{folder}: no stereo layout recognised (sub-folders {layouts}; files {files}); "
        "name the files with left_glob and right_glob (e.g. --left-glob '*_L.png')"
    )


def _manifest_camera(folder: Path) -> Any:
    """focal/baseline from a synth ``manifest.json`` in the folder, if there is one."""
    path = folder / "manifest.json"
    if not path.is_file():
        return None
    from stereonav.common.wire.messages import Camera

    try:
        cam = json.loads(path.read_text(encoding="utf-8")).get("camera", {})
        return Camera(float(cam["focal_px"]), float(cam["baseline_m"]))
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as exc:
        log.warning("ignoring camera of %s: %s", path, exc)
        return None

