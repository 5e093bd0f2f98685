"""``stereonav disparity-image``: the disparity map and the decision for one stereo pair.

Reads a rectified LEFT and RIGHT image, computes the disparity map
(``compute_disparity``), the traversability of the three windows and the
fuzzy decision, prints them, and optionally writes the map as an 8-bit image
(``d * 255 / (D - 1)``) or a colour map.

``--json`` keys: left_pct, center_pct, right_pct, angle_deg, backward, action, width,
height, max_disparity, ms (disparity + traversability + decision for this pair, after a
warm-up), warmup_ms, threshold (8-bit), near_disparity_px (smallest disparity counted as
near), border, output, and near_distance_m when --focal-px/--baseline-m are given.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stereonav.common.errors import UsageError
from stereonav.common.media.errors import SourceError
from stereonav.common.media.limits import decode_image_file
from stereonav.common.method import fuzzy, stereo, traversability
from stereonav.common.method.decision import decide_from_map
from stereonav.common.runtime import process

log = logging.getLogger(__name__)

COLORMAPS: dict[str, int] = {
    name[len("COLORMAP_"):].lower(): getattr(cv2, name)
    for name in dir(cv2) if name.startswith("COLORMAP_")
}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stereonav disparity-image",
        description="Disparity map, traversability (T_L, T_C, T_R) and fuzzy decision "
                    "for one rectified stereo pair.",
    )
    p.add_argument("left", type=Path, metavar="LEFT", help="left (reference) image")
    p.add_argument("right", type=Path, metavar="RIGHT", help="right image, same size")
    p.add_argument("-o", "--output", type=Path, metavar="OUT.png",
                   help="write the disparity map here (8-bit d*255/(D-1), or --colormap)")
    p.add_argument("--max-disparity", type=int, default=64, metavar="N",
                   help="disparity levels D (the map holds 0..D-1; default 64)")
    p.add_argument("--no-enhance", action="store_true",
                   help="skip the LoG edge enhancement")
    p.add_argument("--colormap", action="store_true",
                   help="write a colour map instead of gray (see --cmap)")
    p.add_argument("--cmap", choices=sorted(COLORMAPS), default=None, metavar="NAME",
                   help="OpenCV colour map for --colormap (default turbo; e.g. jet); "
                        "implies --colormap")
    p.add_argument("--draw-windows", action="store_true",
                   help="outline the left, centre and right windows on the output")
    thr = p.add_mutually_exclusive_group()
    thr.add_argument("--threshold", type=float, default=None, metavar="T",
                     help="near when d*255/(D-1) > T (0..255; default 120)")
    thr.add_argument("--threshold-px", type=float, default=None, metavar="PX",
                     help="near when the disparity is above PX pixels")
    thr.add_argument("--near-m", type=float, default=None, metavar="M",
                     help="near when closer than M metres (needs --focal-px, --baseline-m)")
    p.add_argument("--focal-px", type=float, default=None, metavar="F",
                   help="focal length in pixels (for --near-m and the distance shown)")
    p.add_argument("--baseline-m", type=float, default=None, metavar="B",
                   help="stereo baseline in metres (for --near-m and the distance shown)")
    p.add_argument("--border", type=int, default=traversability.DEFAULT_BORDER, metavar="B",
                   help="pixels excluded on every side before the three windows (default 20)")
    p.add_argument("--backward-threshold", type=float,
                   default=fuzzy.DEFAULT_SYSTEM.backward_threshold, metavar="X",
                   help="move backwards when the indicator exceeds X (default 0.65)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object instead of the text block")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    return p


def _read(path: Path, what: str) -> np.ndarray:
    if not path.is_file():
        raise UsageError(f"{what} image {path}: no such file")
    try:
        return decode_image_file(path, cv2.IMREAD_GRAYSCALE)
    except SourceError as exc:
        raise UsageError(f"{what} image: {exc}") from None


def _threshold(args: argparse.Namespace) -> float:
    d = args.max_disparity
    if args.threshold_px is not None:
        return traversability.threshold_from_disparity(args.threshold_px, d)
    if args.near_m is not None:
        if args.focal_px is None or args.baseline_m is None:
            raise UsageError("--near-m needs --focal-px and --baseline-m")
        return traversability.threshold_from_distance(args.near_m, args.focal_px,
                                                      args.baseline_m, d)
    return traversability.DEFAULT_THRESHOLD if args.threshold is None else args.threshold


def _check_output(path: Path) -> None:
    if not path.parent.is_dir():
        raise UsageError(f"output {path}: directory {path.parent} does not exist")
    if not cv2.haveImageWriter(str(path)):
        raise UsageError(f"output {path}: unknown image type (use .png, .jpg, .tif ...)")


def render(disp: np.ndarray, max_disparity: int, *, cmap: str | None = None,
           border: int | None = None) -> np.ndarray:
    """The image written by ``-o``: 8-bit gray, or BGR with ``cmap``; with ``border``,
    the three windows outlined."""
    img = traversability.to_8bit(disp, max_disparity)
    if cmap is not None:
        img = cv2.applyColorMap(img, COLORMAPS[cmap])
    if border is not None:
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        for x0, y0, x1, y1 in traversability.windows(disp.shape[1], disp.shape[0], border):
            cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), (255, 255, 255), 1)
    return img


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Compute everything; returns the JSON-able result. Raises UsageError/ValueError."""
    if args.max_disparity < 2:
        raise UsageError(f"--max-disparity must be >= 2, got {args.max_disparity}")
    params = stereo.StereoParams(max_disparity=args.max_disparity,
                                 enhance=not args.no_enhance)
    if (args.focal_px is None) != (args.baseline_m is None):
        raise UsageError("give --focal-px and --baseline-m together")
    threshold = _threshold(args)
    cutoff = traversability.near_cutoff(threshold, args.max_disparity)
    near_m = None
    if args.focal_px is not None and args.baseline_m is not None:
        near_m = traversability.near_distance_m(threshold, args.max_disparity, args.focal_px,
                                                args.baseline_m)
    if not 0.0 <= args.backward_threshold <= 1.0:       # also NaN
        raise UsageError(f"--backward-threshold must be in 0..1, got {args.backward_threshold}")
    system = replace(fuzzy.DEFAULT_SYSTEM, backward_threshold=args.backward_threshold)
    if args.output is not None:
        _check_output(args.output)
    left = _read(args.left, "left")
    right = _read(args.right, "right")
    if left.shape != right.shape:
        raise UsageError(f"left is {left.shape[1]} x {left.shape[0]} but right is "
                         f"{right.shape[1]} x {right.shape[0]}; the pair must be one size")
    height, width = left.shape
    traversability.windows(width, height, args.border)     # fail before the stereo

    t0 = time.perf_counter()
    stereo.warm_up(params)          # JIT compile / allocate, so ``ms`` is one frame's time
    t1 = time.perf_counter()
    warmup_ms = (t1 - t0) * 1e3
    t0 = t1
    disp = stereo.compute_disparity(left, right, params)
    trav, decision = decide_from_map(disp, args.max_disparity, threshold, args.border, system)
    ms = (time.perf_counter() - t0) * 1e3
    log.info("%s + %s: %d x %d, D=%d in %.1f ms (warm-up %.1f ms)", args.left, args.right,
             width, height, args.max_disparity, ms, warmup_ms)

    if args.output is not None:
        cmap = args.cmap or ("turbo" if args.colormap else None)
        img = render(disp, args.max_disparity, cmap=cmap,
                     border=args.border if args.draw_windows else None)
        if not cv2.imwrite(str(args.output), img):
            raise OSError(f"could not write {args.output}")

    result: dict[str, Any] = {
        "left_pct": trav.left_pct, "center_pct": trav.center_pct,
        "right_pct": trav.right_pct, "angle_deg": decision.angle_deg,
        "backward": decision.backward, "action": decision.action,
        "width": width, "height": height, "max_disparity": args.max_disparity,
        "ms": ms, "warmup_ms": warmup_ms, "threshold": threshold, "near_disparity_px": cutoff,
        "border": args.border,
        "output": None if args.output is None else str(args.output),
    }
    if near_m is not None:
        result["near_distance_m"] = None if math.isinf(near_m) else near_m  # JSON has no inf
    return result


def format_text(r: dict[str, Any]) -> str:
    near = f"near: d >= {r['near_disparity_px']} px (threshold {r['threshold']:.4g}"
    if "near_distance_m" in r:
        z = r["near_distance_m"]
        near += ", at any distance" if z is None else f", closer than {z:.2f} m"
    near += ")"
    lines = [
        f"{r['width']} x {r['height']}, max disparity {r['max_disparity']}, "
        f"{r['ms']:.1f} ms",
        f"T_L {r['left_pct']:6.2f} %   T_C {r['center_pct']:6.2f} %   "
        f"T_R {r['right_pct']:6.2f} %   {near}",
        f"angle     {r['angle_deg']:+.1f} deg",
        f"backward  {r['backward']:.2f}",
        f"action    {r['action']}",
    ]
    if r["output"]:
        lines.append(f"wrote     {r['output']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    process.setup_logging(args.verbose, default=logging.WARNING)
    return process.run_main("disparity-image", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    result = run(args)
    print(json.dumps(result) if args.json else format_text(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
