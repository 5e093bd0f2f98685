"""``stereonav bench``: stereonav's stereo vs OpenCV StereoBM and StereoSGBM.

Times ``stereonav.common.method.stereo.compute_disparity`` (LoG enhancement included) against
``cv2.StereoBM`` (block 19, the stereonav window) and ``cv2.StereoSGBM`` (block 5) on a
synthetic textured pair, per image size and disparity count, in one process: the methods
run in turn inside each round so that machine noise hits them alike; the table shows the
median of the rounds. ``stereonav bench --pipeline ...`` benchmarks the whole pipeline
instead (``tools/bench/bench_pipeline.py``).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable

import cv2
import numpy as np

from stereonav.common.errors import UsageError
from stereonav.common.method import stereo
from stereonav.common.runtime import process
from stereonav.common.runtime.process import parse_size

log = logging.getLogger(__name__)

DEFAULT_SIZES = ("320x240", "640x480")
DEFAULT_DISPARITIES = (64, 128)
BM_BLOCK = 19
SGBM_BLOCK = 5
METHODS = ("stereonav", "bm", "sgbm")


def parse_sizes(text: str) -> list[tuple[int, int]]:
    """One or more sizes: ``640x480`` or ``640x480,320x240`` (as ``bench --pipeline``)."""
    try:
        return [parse_size(part) for part in text.split(",") if part]
    except UsageError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parse_ints(text: str) -> list[int]:
    try:
        return [int(part) for part in text.split(",") if part]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected whole numbers, got {text!r}") from None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="stereonav bench",
        description="Milliseconds per frame of stereonav's stereo (LoG enhancement included) "
                    f"vs OpenCV StereoBM (block {BM_BLOCK}) and StereoSGBM (block {SGBM_BLOCK}), "
                    "median of --runs rounds in one process. Use --pipeline for the "
                    "end-to-end pipeline benchmark.",
    )
    p.add_argument("--pipeline", action="store_true",
                   help="benchmark the whole pipeline instead (other options: see "
                        "'stereonav bench --pipeline --help')")
    p.add_argument("--sizes", nargs="+", type=parse_sizes, default=None, metavar="WxH",
                   help=f"image sizes, by spaces or commas (default {' '.join(DEFAULT_SIZES)})")
    p.add_argument("--disparities", nargs="+", type=parse_ints, default=None, metavar="D",
                   help="disparity counts, multiples of 16 for OpenCV "
                        f"(default {' '.join(map(str, DEFAULT_DISPARITIES))})")
    p.add_argument("--runs", type=int, default=20, metavar="N",
                   help="timed rounds per configuration (default 20; median reported)")
    p.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS),
                   help="methods to time (default all; ratios need bm)")
    p.add_argument("--no-enhance", action="store_true",
                   help="time stereonav without the LoG enhancement")
    p.add_argument("--json", action="store_true", help="print the raw numbers as JSON")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    return p


def textured_pair(width: int, height: int, max_disparity: int,
                  seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A synthetic rectified pair: multi-scale random texture on three depth layers.

    Background at 15 % of D, a box at 45 %, a near post at 75 %, plus camera noise; the
    right view samples the texture at x + d (left x matches right x - d).
    """
    rng = np.random.default_rng(seed)
    tw = width + max_disparity + 8
    tex = np.zeros((height, tw), np.float32)
    for scale, amp in ((32, 60.0), (8, 45.0), (2, 30.0)):
        small = rng.standard_normal((height // scale + 2, tw // scale + 2)).astype(np.float32)
        big = cv2.resize(small, (small.shape[1] * scale, small.shape[0] * scale),
                         interpolation=cv2.INTER_CUBIC)
        tex += amp * big[:height, :tw]
    tex = np.clip(tex + 128.0, 0, 255)
    disp = np.full((height, width), round(0.15 * max_disparity), np.int64)
    disp[height // 4 : 3 * height // 4, width // 5 : width // 2] = round(0.45 * max_disparity)
    disp[height // 3 :, 3 * width // 5 : 3 * width // 5 + width // 8] = round(
        0.75 * max_disparity)
    ys, xs = np.mgrid[0:height, 0:width]
    left = tex[:, :width]
    right = tex[ys, xs + disp]
    noise = rng.normal(0.0, 2.0, (2, height, width))
    return (np.clip(left + noise[0], 0, 255).astype(np.uint8),
            np.clip(right + noise[1], 0, 255).astype(np.uint8))


def matchers(max_disparity: int, enhance: bool) -> dict[str, Callable[[np.ndarray, np.ndarray],
                                                                   object]]:
    params = stereo.StereoParams(max_disparity=max_disparity, enhance=enhance)
    bm = cv2.StereoBM.create(numDisparities=max_disparity, blockSize=BM_BLOCK)
    sgbm = cv2.StereoSGBM.create(minDisparity=0, numDisparities=max_disparity,
                                 blockSize=SGBM_BLOCK)
    return {
        "stereonav": lambda left, right: stereo.compute_disparity(left, right, params),
        "bm": bm.compute,
        "sgbm": sgbm.compute,
    }


def run(sizes: list[tuple[int, int]], disparities: list[int], runs: int,
        methods: list[str], enhance: bool = True) -> dict:
    """Time every (size, D, method); returns the raw numbers (JSON-ready)."""
    t0 = time.perf_counter()
    stereo.warm_up(stereo.StereoParams(enhance=enhance))
    warm_s = time.perf_counter() - t0
    results = []
    for width, height in sizes:
        for ndisp in disparities:
            left, right = textured_pair(width, height, ndisp)
            fns = {m: f for m, f in matchers(ndisp, enhance).items() if m in methods}
            for fn in fns.values():  # first call: allocation, numba dispatch
                fn(left, right)
            samples: dict[str, list[float]] = {m: [] for m in fns}
            for _ in range(runs):
                for name, fn in fns.items():
                    t = time.perf_counter()
                    fn(left, right)
                    samples[name].append((time.perf_counter() - t) * 1e3)
            bm_ms = statistics.median(samples["bm"]) if "bm" in samples else None
            bm_min = min(samples["bm"]) if "bm" in samples else None
            for name, values in samples.items():
                ms = statistics.median(values)
                results.append({
                    "width": width, "height": height, "max_disparity": ndisp,
                    "method": name, "ms": ms, "fps": 1e3 / ms if ms > 0 else float("inf"),
                    "ratio_to_bm": ms / bm_ms if bm_ms else None,
                    "min_ms": min(values),
                    "min_ratio_to_bm": min(values) / bm_min if bm_min else None,
                    "samples_ms": values,
                })
                log.info("%dx%d D=%d %s: %.2f ms", width, height, ndisp, name, ms)
    try:
        import numba

        threads = numba.get_num_threads()
    except ImportError:
        threads = None
    return {
        "runs": runs,
        "enhance": enhance,
        "bm_block": BM_BLOCK,
        "sgbm_block": SGBM_BLOCK,
        "cpu_count": os.cpu_count(),
        "numba_threads": threads,
        "opencv_threads": cv2.getNumThreads(),
        "machine": platform.machine(),
        "opencv": cv2.__version__,
        "first_warm_up_s": warm_s,
        "results": results,
    }


def format_table(report: dict) -> str:
    lines = [
        f"stereo benchmark: median of {report['runs']} rounds, one process, "
        f"{report['cpu_count']} CPUs (numba threads {report['numba_threads']}); "
        f"stereonav {'with' if report['enhance'] else 'without'} LoG enhancement, "
        f"StereoBM block {report['bm_block']}, StereoSGBM block {report['sgbm_block']}",
        "",
        f"{'size':>9} {'D':>4}  {'method':<10} {'ms/frame':>9} {'frames/s':>9} "
        f"{'x StereoBM':>10} {'best ms':>8} {'best x BM':>9}",
    ]
    for r in report["results"]:
        ratio = f"{r['ratio_to_bm']:.2f}" if r["ratio_to_bm"] is not None else "-"
        best = f"{r['min_ratio_to_bm']:.2f}" if r["min_ratio_to_bm"] is not None else "-"
        lines.append(
            f"{r['width']:>4}x{r['height']:<4} {r['max_disparity']:>4}  {r['method']:<10} "
            f"{r['ms']:9.2f} {r['fps']:9.1f} {ratio:>10} {r['min_ms']:8.2f} {best:>9}"
        )
    lines.append("")
    lines.append("ms/frame, frames/s and x StereoBM: medians; best: the fastest round "
                 "(less sensitive to other load on the machine)")
    lines.append("")
    lines.append(f"first warm_up in this process (numba import + compile or cache load): "
                 f"{report['first_warm_up_s']:.2f} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args_in = list(sys.argv[1:] if argv is None else argv)
    if "--pipeline" in args_in:
        try:  # lazy: the pipeline benchmark pulls in Zenoh and starts the services
            from stereonav.tools.bench import bench_pipeline
        except ModuleNotFoundError as exc:
            if exc.name != "stereonav.tools.bench.bench_pipeline":
                raise
            print("stereonav bench: error: the pipeline benchmark (tools/bench/bench_pipeline.py) "
                  "is not installed", file=sys.stderr)
            return 1
        return bench_pipeline.main([a for a in args_in if a != "--pipeline"])
    parser = build_parser()
    args = parser.parse_args(args_in)
    process.setup_logging(args.verbose, default=logging.WARNING)
    return process.run_main("bench", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    sizes = ([size for group in args.sizes for size in group] if args.sizes
             else [parse_size(s) for s in DEFAULT_SIZES])
    disparities = ([d for group in args.disparities for d in group] if args.disparities
                   else list(DEFAULT_DISPARITIES))
    if args.runs < 1:
        raise UsageError(f"--runs must be >= 1, got {args.runs}")
    for d in disparities:
        if d < 16 or d % 16 or d > stereo.MAX_DISPARITY_LIMIT:
            raise UsageError(f"--disparities: {d} is not a multiple of 16 in 16..256 "
                             "(OpenCV needs multiples of 16)")
    for w, h in sizes:
        for d in disparities:
            if w < d + max(BM_BLOCK, stereo.StereoParams().window):
                raise UsageError(f"--sizes: {w}x{h} is too narrow for D = {d} "
                                 f"(needs width >= {d + BM_BLOCK})")
            if h < BM_BLOCK:
                raise UsageError(f"--sizes: {w}x{h} is lower than the {BM_BLOCK} px block")
    report = run(sizes, disparities, args.runs, args.methods, enhance=not args.no_enhance)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_table(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
