"""Link bandwidth of the ``pair`` topic per encoding: what topology C puts on the Wi-Fi.

    stereonav bandwidth                     # synthetic scenes, 320x240 and 640x480
    stereonav bandwidth --pair L.png R.png  # a real pair, resized to each size
    stereonav bandwidth --json

Encodes each frame with ``pair_from_images`` + ``encode_pair`` (common/wire; the exact
bytes the camera publishes) as mono8, png, jpeg q=90 and jpeg q=75, and reports the median
message size and that size x rate in Mbit/s (payload only: add ~2-5 % for Zenoh, TCP/IP
and TLS framing). The ``disparity`` topic (mono8 HxW + a few fields) and ``direction``
(~200 bytes) are shown too, for topology B.
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from stereonav.common.errors import UsageError
from stereonav.common.media.errors import SourceError
from stereonav.common.media.limits import decode_image_file
from stereonav.common.runtime import process
from stereonav.common.wire import images, messages

log = logging.getLogger(__name__)

SIZES: tuple[tuple[int, int], ...] = ((320, 240), (640, 480))
ENCODINGS: tuple[tuple[str, str, int], ...] = (
    ("mono8", "mono8", 90), ("png", "png", 90), ("jpeg q=90", "jpeg", 90),
    ("jpeg q=75", "jpeg", 75),
)


class BandwidthError(UsageError):
    """Bad input for the measurement (unreadable images, bad sizes or rate)."""


def synthetic_frames(width: int, height: int, count: int = 5
                     ) -> list[tuple[np.ndarray, np.ndarray]]:
    """Frames of the bundled sample's scenarios rendered natively at ``width`` x ``height``."""
    from stereonav.common.datasets import scenes

    camera = scenes.SceneCamera(width=width, height=height,
                                focal_px=scenes.default_focal(width))
    names = scenes.SCENARIOS
    frames = []
    for i in range(count):
        scene = scenes.scenario_scene(names[i % len(names)], progress=0.5, camera=camera,
                                      seed=7, noise_std=2.0)
        rendered = scenes.render(scene)
        frames.append((rendered.left, rendered.right))
    return frames


def file_frames(left: str, right: str, width: int, height: int
                ) -> list[tuple[np.ndarray, np.ndarray]]:
    """One real pair (PNG, JPEG, PNM, BMP, TIFF or WebP; size checked first), converted to
    gray, resized (area/cubic)."""
    import cv2

    images = []
    for path in (left, right):
        try:
            img = decode_image_file(path, cv2.IMREAD_GRAYSCALE)
        except SourceError as exc:
            raise BandwidthError(str(exc)) from None
        shrink = img.shape[1] > width
        images.append(cv2.resize(img, (width, height),
                                 interpolation=cv2.INTER_AREA if shrink else cv2.INTER_CUBIC))
    return [(images[0], images[1])]


def pair_sizes(frames: Iterable[tuple[np.ndarray, np.ndarray]], encoding: str,
               quality: int) -> tuple[list[int], list[float]]:
    """Encoded message sizes in bytes and encode times in ms of each frame."""
    sizes, times = [], []
    for seq, (left, right) in enumerate(frames):
        t0 = time.perf_counter()
        pair = images.pair_from_images(left, right, robot="robot", seq=seq,
                                         stamp_ns=time.time_ns(), encoding=encoding,
                                         jpeg_quality=quality)
        payload = messages.encode_pair(pair)
        times.append((time.perf_counter() - t0) * 1e3)
        sizes.append(len(payload))
    return sizes, times


def disparity_size(width: int, height: int) -> int:
    disp = messages.Disparity(
        robot="robot", seq=1, stamp_ns=time.time_ns(), width=width, height=height,
        max_disparity=64, data=bytes(width * height),
        timings_ms={"decode": 1.0, "stereo": 30.0, "encode": 0.1},
    )
    return len(messages.encode_disparity(disp))


def mbit_s(size_bytes: float, rate_hz: float) -> float:
    return size_bytes * 8 * rate_hz / 1e6


def measure(sizes: Sequence[tuple[int, int]] = SIZES, rate_hz: float = 30.0,
            pair_files: tuple[str, str] | None = None, frames_per_size: int = 5
            ) -> list[dict[str, object]]:
    if rate_hz <= 0:
        raise BandwidthError(f"--rate must be > 0, got {rate_hz}")
    rows: list[dict[str, object]] = []
    for width, height in sizes:
        if pair_files:
            frames = file_frames(pair_files[0], pair_files[1], width, height)
            source = f"{Path(pair_files[0]).name} resized"
        else:
            frames = synthetic_frames(width, height, frames_per_size)
            source = "synthetic scenes"
        for label, encoding, quality in ENCODINGS:
            byte_sizes, times = pair_sizes(frames, encoding, quality)
            size = statistics.median(byte_sizes)
            rows.append({"topic": "pair", "size": f"{width}x{height}", "encoding": label,
                         "source": source, "bytes": int(size),
                         "mbit_s": round(mbit_s(size, rate_hz), 2),
                         "encode_ms": round(statistics.median(times), 2)})
        dsize = disparity_size(width, height)
        rows.append({"topic": "disparity", "size": f"{width}x{height}", "encoding": "mono8",
                     "source": "-", "bytes": dsize, "mbit_s": round(mbit_s(dsize, rate_hz), 2),
                     "encode_ms": None})
    return rows


def table(rows: Sequence[dict[str, object]], rate_hz: float) -> str:
    head = ["topic", "size", "encoding", "source", "message (KiB)", f"Mbit/s at {rate_hz:g} Hz",
            "encode (ms)"]
    body = [[str(r["topic"]), str(r["size"]), str(r["encoding"]), str(r["source"]),
             f"{int(r['bytes']) / 1024:.1f}", f"{r['mbit_s']:.1f}",  # type: ignore[call-overload]
             "-" if r["encode_ms"] is None else f"{r['encode_ms']:.1f}"] for r in rows]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    lines += ["| " + " | ".join(cells) + " |" for cells in body]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="stereonav bandwidth",
                                     description="bytes and Mbit/s of the pair topic per "
                                                 "encoding and image size")
    parser.add_argument("--pair", nargs=2, metavar=("LEFT", "RIGHT"),
                        help="a real stereo pair to measure instead of synthetic scenes")
    parser.add_argument("--rate", type=float, default=30.0, help="frames per second (30)")
    parser.add_argument("--frames", type=int, default=5,
                        help="synthetic frames per size (median taken; default 5)")
    parser.add_argument("--json", action="store_true", help="one JSON list instead of a table")
    args = parser.parse_args(argv)
    process.setup_logging(0, default=logging.WARNING)
    return process.run_main("bandwidth", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise BandwidthError("--frames must be >= 1")
    rows = measure(rate_hz=args.rate, pair_files=tuple(args.pair) if args.pair else None,
                   frames_per_size=args.frames)
    print(json.dumps(rows, indent=1) if args.json else table(rows, args.rate))
    return 0


if __name__ == "__main__":
    sys.exit(main())
