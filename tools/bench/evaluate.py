"""``stereonav eval``: Middlebury-style scores of a disparity map against ground truth.

Computes the disparity map of LEFT/RIGHT with stereonav (or OpenCV StereoBM / StereoSGBM
for comparison) and scores it against GT (``d = value / scale``, 0 = unknown): bad-1, bad-2,
mean absolute error and density, over the non-occluded pixels and over all pixels. Ground
truth mostly beyond ``--max-disparity`` is refused with what to pass (``--scale`` when it
looks stored scaled, else a larger ``--max-disparity``).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from stereonav.common.datasets import evaluation
from stereonav.common.errors import UsageError
from stereonav.common.media.errors import SourceError
from stereonav.common.media.limits import decode_image_file
from stereonav.common.method import stereo
from stereonav.common.runtime import process

log = logging.getLogger(__name__)

#: stereonav's exact path, its fast path (``precision="fast"``), OpenCV's two
METHODS = ("stereonav", "fast", "bm", "sgbm")
#: StereoSGBM block size used here (StereoBM uses the stereonav window, 19 by default)
SGBM_BLOCK = 5


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stereonav eval",
        description="Score a disparity method against ground truth, Middlebury style: "
                    "bad-1, bad-2 (% of evaluated pixels off by more than 1 / 2 px; pixels "
                    "without an estimate count as bad), mean absolute error (valid pixels) "
                    "and density (% with an estimate), over non-occluded and all pixels.",
    )
    p.add_argument("left", type=Path, metavar="LEFT", help="left (reference) image")
    p.add_argument("right", type=Path, metavar="RIGHT", help="right image, same size")
    p.add_argument("gt", type=Path, metavar="GT",
                   help="ground-truth disparity of the left view (0 = unknown)")
    p.add_argument("--scale", type=float, default=1.0, metavar="S",
                   help="GT decode: d = value / S (Middlebury: Tsukuba 16, Venus 8, "
                        "Teddy 4; default 1)")
    p.add_argument("--mask", type=Path, default=None, metavar="M",
                   help="non-occluded mask (255 = evaluated); default: every pixel with gt > 0")
    p.add_argument("--mask-all", type=Path, default=None, metavar="M",
                   help="'all' mask (255 = evaluated); default: every pixel with gt > 0")
    p.add_argument("--max-disparity", type=int, default=64, metavar="N",
                   help="disparity levels D (default 64; rounded up to a multiple of 16 "
                        "for bm and sgbm)")
    p.add_argument("--window", type=int, default=19, metavar="W",
                   help="stereonav window, also the StereoBM block size (default 19)")
    p.add_argument("--no-enhance", action="store_true", help="stereonav without LoG enhancement")
    p.add_argument("--method", choices=METHODS, default="stereonav",
                   help="stereonav (default: the exact path), fast (stereonav's "
                        "precision fast), bm (OpenCV StereoBM, block = --window) or "
                        f"sgbm (OpenCV StereoSGBM, block {SGBM_BLOCK})")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    return p


def _read(path: Path, flags: int, what: str) -> np.ndarray:
    if not path.is_file():
        raise UsageError(f"{what} {path} does not exist")
    try:
        return decode_image_file(path, flags)
    except SourceError as exc:
        raise UsageError(f"{what}: {exc}") from None


def opencv_levels(max_disparity: int) -> int:
    """numDisparities for StereoBM / SGBM: D rounded up to a multiple of 16."""
    return max(16, -(-max_disparity // 16) * 16)


def run_method(method: str, left: np.ndarray, right: np.ndarray, max_disparity: int,
               window: int = 19, enhance: bool = True) -> np.ndarray:
    """Disparity in pixels (float64, NaN = no estimate) of a BGR or gray pair."""
    if method in ("stereonav", "fast"):
        params = stereo.StereoParams(max_disparity=max_disparity, window=window, enhance=enhance,
                                     precision="fast" if method == "fast" else "exact")
        return stereo.compute_disparity(left, right, params).astype(np.float64)
    lg = stereo.to_gray(left, "left")
    rg = stereo.to_gray(right, "right")
    levels = opencv_levels(max_disparity)
    matcher: cv2.StereoMatcher
    if method == "bm":
        matcher = cv2.StereoBM.create(numDisparities=levels, blockSize=window)
    elif method == "sgbm":
        matcher = cv2.StereoSGBM.create(minDisparity=0, numDisparities=levels,
                                        blockSize=SGBM_BLOCK)
    else:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    return evaluation.from_opencv_fixed(matcher.compute(lg, rg))


def format_table(result: dict) -> str:
    lines = [
        f"{result['method']}: D = {result['max_disparity']}, "
        f"{result['width']} x {result['height']}, {result['ms']:.1f} ms",
        f"{'region':<8} {'bad-1':>7} {'bad-2':>7} {'MAE':>6} {'density':>8} {'pixels':>7}",
    ]
    for region in ("nonocc", "all"):
        s = result[region]
        lines.append(
            f"{region:<8} {s['bad']['1']:6.2f}% {s['bad']['2']:6.2f}% {s['mae']:6.3f} "
            f"{s['density']:7.2f}% {s['pixels']:7d}"
        )
    return "\n".join(lines)


def evaluate_files(args: argparse.Namespace) -> dict:
    left = _read(args.left, cv2.IMREAD_COLOR, "left image")
    right = _read(args.right, cv2.IMREAD_COLOR, "right image")
    gt_img = _read(args.gt, cv2.IMREAD_UNCHANGED, "ground truth")
    nonocc = _read(args.mask, cv2.IMREAD_GRAYSCALE, "mask") if args.mask else None
    allm = _read(args.mask_all, cv2.IMREAD_GRAYSCALE, "mask") if args.mask_all else None
    if left.shape != right.shape:
        raise UsageError(f"left is {left.shape[1]} x {left.shape[0]} but right is "
                         f"{right.shape[1]} x {right.shape[0]}: the pair must match")
    try:
        gt = evaluation.decode_ground_truth(gt_img, args.scale)
        if args.method in ("stereonav", "fast"):  # compile / load outside the timing
            stereo.warm_up(stereo.StereoParams(
                max_disparity=args.max_disparity, window=args.window,
                precision="fast" if args.method == "fast" else "exact"))
        t0 = time.perf_counter()
        disp = run_method(args.method, left, right, args.max_disparity, args.window,
                          not args.no_enhance)
        ms = (time.perf_counter() - t0) * 1e3
        evaluation.check_range(disp, gt, args.max_disparity, args.scale)
        scores = evaluation.evaluate(disp, gt, nonocc, allm)
    except ValueError as exc:  # StereoParams / compute_disparity / EvaluationError
        raise UsageError(str(exc)) from exc
    except cv2.error as exc:
        raise UsageError(f"OpenCV refused the input: {exc.err}") from exc
    return {
        "method": args.method,
        "max_disparity": args.max_disparity,
        "width": int(left.shape[1]),
        "height": int(left.shape[0]),
        "scale": args.scale,
        "ms": ms,
        **scores.to_jsonable(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    process.setup_logging(args.verbose, default=logging.WARNING)
    return process.run_main("eval", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    result = evaluate_files(args)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(format_table(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
