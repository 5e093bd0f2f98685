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

from stereonav.common.datasets import scenes
from stereonav.common.errors import UsageError
from stereonav.common.logic.disparity import SCALES, downscaled_disparity
from stereonav.common.method import roofline, stereo
from stereonav.common.method.decision import decide_from_map
from stereonav.common.runtime import process
from stereonav.common.runtime.process import parse_size

log = logging.getLogger(__name__)

DEFAULT_SIZES = ("320x240", "640x480")
DEFAULT_DISPARITIES = (64, 128)
BM_BLOCK = 19
SGBM_BLOCK = 5
#: stereonav's exact path, its opt-in fast path (``precision="fast"``), OpenCV's two
METHODS = ("stereonav", "fast", "bm", "sgbm")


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


def parse_floats(text: str) -> list[float]:
    try:
        return [float(part) for part in text.split(",") if part]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers, got {text!r}") from None


def parse_precisions(text: str) -> list[str]:
    values = [part for part in text.split(",") if part]
    for v in values:
        if v not in stereo.PRECISIONS:
            raise argparse.ArgumentTypeError(
                f"{v!r} is not a precision; choose from {', '.join(stereo.PRECISIONS)}")
    return values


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
                   help="methods to time: stereonav (the exact path), fast (precision "
                        "fast), bm, sgbm (default all; ratios need bm)")
    p.add_argument("--no-enhance", action="store_true",
                   help="time stereonav without the LoG enhancement")
    p.add_argument("--decisions", action="store_true",
                   help="instead: on the bundled sample sequence, CPU ms per frame of each "
                        "--scales entry and the share of frames whose action equals the "
                        "full-resolution exact path's (sizes default 320x240 640x480, D 64)")
    p.add_argument("--scales", type=parse_floats, default=list(SCALES), metavar="S,...",
                   help="with --decisions: the disparity service's --scale values "
                        f"(default {','.join(f'{v:g}' for v in SCALES)})")
    p.add_argument("--precisions", type=parse_precisions, default=list(stereo.PRECISIONS),
                   metavar="P,...",
                   help="with --decisions: the stereo precisions to compare (default "
                        f"{','.join(stereo.PRECISIONS)}), each at every --scales entry")
    p.add_argument("--stages", action="store_true",
                   help="instead: where the exact path's CPU time goes (enhancement, float "
                        "rows, costs, vertical, horizontal + winner, output), each matching "
                        "stage also alone on cached data, against the machine's peak "
                        "(sizes default 640x480)")
    p.add_argument("--json", action="store_true",
                   help="print one line of JSON: the whole report, the last configuration's "
                        "summary at its top level")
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
    fast = stereo.StereoParams(max_disparity=max_disparity, enhance=enhance, precision="fast")
    bm = cv2.StereoBM.create(numDisparities=max_disparity, blockSize=BM_BLOCK)
    sgbm = cv2.StereoSGBM.create(minDisparity=0, numDisparities=max_disparity,
                                 blockSize=SGBM_BLOCK)
    return {
        "stereonav": lambda left, right: stereo.compute_disparity(left, right, params),
        "fast": lambda left, right: stereo.compute_disparity(left, right, fast),
        "bm": bm.compute,
        "sgbm": sgbm.compute,
    }


#: the machine's peak, measured in every round beside the methods (seconds per round)
PEAK_SECONDS = 0.02


def run(sizes: list[tuple[int, int]], disparities: list[int], runs: int,
        methods: list[str], enhance: bool = True) -> dict:
    """Time every (size, D, method), and this machine's float32 multiply-add peak in every
    round beside them; returns the raw numbers (JSON-ready)."""
    t0 = time.perf_counter()
    stereo.warm_up(stereo.StereoParams(enhance=enhance))
    if "fast" in methods:
        stereo.warm_up(stereo.StereoParams(enhance=enhance, precision="fast"))
    warm_s = time.perf_counter() - t0
    roofline.measure_peak(PEAK_SECONDS)  # compile or load the peak kernel
    results = []
    configurations = []
    for width, height in sizes:
        for ndisp in disparities:
            left, right = textured_pair(width, height, ndisp)
            fns = {m: f for m, f in matchers(ndisp, enhance).items() if m in methods}
            for fn in fns.values():  # first call: allocation, numba dispatch
                fn(left, right)
            samples: dict[str, list[float]] = {m: [] for m in fns}
            peaks: list[tuple[float, float]] = []  # (per wall second, per CPU second)
            cpu: list[float] = []  # stereonav's CPU ms (every thread of this process)
            for _ in range(runs):
                peak = roofline.measure_peak(PEAK_SECONDS)
                peaks.append((peak.per_s, peak.per_cpu_s))
                for name, fn in fns.items():
                    t, c = time.perf_counter(), time.process_time()
                    fn(left, right)
                    samples[name].append((time.perf_counter() - t) * 1e3)
                    if name == "stereonav":
                        cpu.append((time.process_time() - c) * 1e3)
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
            configurations.append(configuration(width, height, ndisp, enhance, samples, cpu,
                                                peaks))
    try:
        import numba

        threads = numba.get_num_threads()
    except ImportError:
        threads = None
    return {
        **(configurations[-1] if configurations else {}),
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
        "configurations": configurations,
        "results": results,
    }


def configuration(width: int, height: int, ndisp: int, enhance: bool,
                  samples: dict[str, list[float]], cpu: list[float],
                  peaks: list[tuple[float, float]]) -> dict:
    """One (size, D)'s summary: the medians, and the exact path against the machine's peak:
    useful multiply-adds per second over the peak kernel's, by wall time (both medians of
    the rounds: ``roofline_share``) and by CPU time (``roofline_share_cpu``: steadier when
    other processes take the cores, since neither counts the time they are off a core)."""
    params = stereo.StereoParams(max_disparity=ndisp, enhance=enhance)
    work = roofline.multiply_adds(width, height, params)

    def median(name: str) -> float | None:
        return statistics.median(samples[name]) if name in samples else None

    stereo_ms = median("stereonav")
    peak = statistics.median(p for p, _ in peaks)
    peak_cpu = statistics.median(p for _, p in peaks)
    useful = work / (stereo_ms / 1e3) if stereo_ms else None
    cpu_ms = statistics.median(cpu) if cpu else None
    useful_cpu = work / (cpu_ms / 1e3) if cpu_ms else None
    return {
        "width": width, "height": height, "max_disparity": ndisp,
        "stereo_ms": stereo_ms, "stereobm_ms": median("bm"), "sgbm_ms": median("sgbm"),
        "fast_ms": median("fast"),
        "stereo_cpu_ms": cpu_ms,
        "multiply_adds_per_pixel_disparity":
            roofline.multiply_adds_per_pixel_disparity(params),
        # GFLOPS: 2 floating-point operations per multiply-add
        "peak_gflops": 2 * peak / 1e9,
        "stereo_gflops": 2 * useful / 1e9 if useful else None,
        "roofline_share": useful / peak if useful else None,
        "peak_gflops_per_cpu_s": 2 * peak_cpu / 1e9,
        "stereo_gflops_per_cpu_s": 2 * useful_cpu / 1e9 if useful_cpu else None,
        "roofline_share_cpu": useful_cpu / peak_cpu if useful_cpu else None,
    }



def decisions(sizes: list[tuple[int, int]], max_disparity: int,
              variants: list[dict]) -> dict:
    """Per size and variant (``{"scale": s}``, optionally ``"precision": p``): the median CPU
    ms per frame (this process, every thread) and the share of the sample's frames whose
    action (the paper's decide: threshold 120, border 20) equals the exact
    full-resolution path's."""
    rows = []
    for size in sizes:
        pairs = scenes.sample_pairs(size)
        reference: list[str] = []
        for variant in [{"scale": 1.0, "precision": "exact"}, *variants]:
            params = stereo.StereoParams(max_disparity=max_disparity,
                                         precision=variant.get("precision", "exact"))
            downscaled_disparity(*pairs[0], params, variant["scale"])  # buffers, dispatch
            actions, cpu = [], []
            for left, right in pairs:
                c = time.process_time()
                disp = downscaled_disparity(left, right, params, variant["scale"])
                cpu.append((time.process_time() - c) * 1e3)
                actions.append(decide_from_map(disp, max_disparity)[1].action)
            row = {"width": size[0], "height": size[1], "max_disparity": max_disparity,
                   **variant, "cpu_ms": statistics.median(cpu), "frames": len(pairs),
                   "same_action": None, "agreement": None}  # the reference: no agreement
            if reference:
                same = sum(a == b for a, b in zip(actions, reference, strict=True))
                row.update(same_action=same, agreement=same / len(pairs))
            else:
                reference = actions
            rows.append(row)
    return {"sample_frames": len(scenes.load_manifest()["frames"]), "rows": rows,
            "numba_threads": stereo._threads() if stereo._kernels() is not None else None}


def format_decisions(report: dict) -> str:
    lines = [f"bundled sample ({report['sample_frames']} frames): CPU per frame (median, "
             f"this process, {report['numba_threads']} threads) and actions equal to the "
             "exact full-resolution path's", "",
             f"{'size':>9} {'D':>4} {'precision':>9} {'scale':>6} {'CPU ms/frame':>12} "
             f"{'same action':>12}"]
    for r in report["rows"]:
        lines.append(f"{r['width']:>4}x{r['height']:<4} {r['max_disparity']:>4} "
                     f"{r.get('precision', 'exact'):>9} {r['scale']:>6g} {r['cpu_ms']:12.2f} "
                     + ("   reference" if r["agreement"] is None
                        else f"{100 * r['agreement']:10.1f} %"))
    return "\n".join(lines)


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
    lines.append(f"{'size':>9} {'D':>4}  {'peak GFLOPS':>11} {'stereonav GFLOPS':>16} "
                 f"{'share':>6}   {'per CPU s: peak':>15} {'stereonav':>9} {'share':>6}")
    for c in report["configurations"]:
        if c["roofline_share"] is None:
            continue
        lines.append(f"{c['width']:>4}x{c['height']:<4} {c['max_disparity']:>4}  "
                     f"{c['peak_gflops']:11.1f} {c['stereo_gflops']:16.1f} "
                     f"{c['roofline_share']:6.2f}   {c['peak_gflops_per_cpu_s']:15.1f} "
                     f"{c['stereo_gflops_per_cpu_s']:9.1f} {c['roofline_share_cpu']:6.2f}")
    if report["configurations"]:
        per = report["configurations"][0]["multiply_adds_per_pixel_disparity"]
        lines.append(f"the exact path against this machine's float32 multiply-add peak (a "
                     f"register-only FMA loop on the same {report['numba_threads']} threads, "
                     f"every round): useful work W x H x D x {per} multiply-adds (the "
                     "19 x 19 Gaussian, 19 per pass), 2 FLOPs each; share: of the medians, "
                     "by wall time and by CPU time")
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
    if args.decisions:
        return _decisions(args, sizes if args.sizes else [(320, 240), (640, 480)],
                          disparities[0] if args.disparities else 64)
    if args.stages:
        return _stages(args, sizes if args.sizes else [(640, 480)], disparities)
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
    if args.json:  # one line: the whole report, the last (size, D) at its top level
        print(json.dumps(report))
    else:
        print(format_table(report))
    return 0


def stages(sizes: list[tuple[int, int]], disparities: list[int], runs: int,
           enhance: bool = True) -> dict:
    """Per size and D, :func:`roofline.stage_profile` on the benchmark's pair (JSON-ready):
    CPU ms and peak multiply-add slots per pixel and disparity of every stage."""
    stereo.warm_up()
    rows = []
    for width, height in sizes:
        for ndisp in disparities:
            left, right = textured_pair(width, height, ndisp)
            prof = roofline.stage_profile(
                left, right, stereo.StereoParams(max_disparity=ndisp, enhance=enhance), runs)
            rows.append({
                "width": width, "height": height, "max_disparity": ndisp,
                "useful_multiply_adds": prof.useful, "frame_cpu_ms": prof.frame_cpu_s * 1e3,
                "frame_slots": prof.slots(prof.frame_cpu_s),
                "peak_gflops_per_cpu_s": 2 * prof.peak_per_cpu_s / 1e9,
                "roofline_share_cpu": prof.share, "ceiling_share": prof.ceiling,
                "aggregation_share": prof.aggregation_ceiling,
                "stages": {k: {"cpu_ms": v * 1e3, "slots": prof.slots(v)}
                           for k, v in prof.stages_cpu_s.items()},
                "cached": {k: {"cpu_ms": v * 1e3, "slots": prof.slots(v)}
                           for k, v in prof.cached_cpu_s.items()},
            })
    return {"runs": runs, "enhance": enhance, "numba_threads": stereo._threads(), "rows": rows}


def format_stages(report: dict) -> str:
    useful = report["rows"][0]["useful_multiply_adds"] if report["rows"] else 38
    lines = [f"the exact path's stages: CPU time per frame (this process, "
             f"{report['numba_threads']} threads, median of {report['runs']} rounds) and in "
             "multiply-adds at the machine's peak rate per pixel and disparity ('slots'; the "
             f"useful work is {useful} of them, the Gaussian's)", ""]
    for r in report["rows"]:
        lines.append(f"{r['width']}x{r['height']}, D = {r['max_disparity']}: frame "
                     f"{r['frame_cpu_ms']:.2f} ms CPU = {r['frame_slots']:.1f} slots, share "
                     f"{r['roofline_share_cpu']:.2f} of the peak "
                     f"({r['peak_gflops_per_cpu_s']:.1f} GFLOPS per CPU second)")
        lines.append(f"  {'stage':<11} {'CPU ms':>7} {'slots':>6}   {'alone, cached':>13} "
                     f"{'slots':>6}")
        for name, v in r["stages"].items():
            c = r["cached"].get(name)
            alone = f"{c['cpu_ms']:13.2f} {c['slots']:6.1f}" if c else ""
            lines.append(f"  {name:<11} {v['cpu_ms']:7.2f} {v['slots']:6.1f}   {alone}")
        agg = r["cached"]["aggregation"]
        lines.append(f"  vertical + horizontal alone, cached: {agg['cpu_ms']:.2f} ms, "
                     f"{agg['slots']:.1f} slots: share {r['aggregation_share']:.2f}; with "
                     f"the enhancement, rows, cached costs and output: ceiling "
                     f"{r['ceiling_share']:.2f}")
        lines.append("")
    lines.append("matching stages: increments (the kernel up to this stage less the kernel "
                 "before it); cached: the stage alone with every column chunk on the same "
                 "columns (its data stays in the caches), the float rows' time subtracted; "
                 "other: the rest of compute_disparity (checks, copies, threads)")
    return "\n".join(lines)


def _stages(args: argparse.Namespace, sizes: list[tuple[int, int]],
            disparities: list[int]) -> int:
    for w, h in sizes:
        for d in disparities:
            if w < d + stereo.StereoParams().window or h < 1:
                raise UsageError(f"--sizes: {w}x{h} is too narrow for D = {d}")
            if d > stereo.MAX_DISPARITY_LIMIT:
                raise UsageError(f"--disparities: {d} is above {stereo.MAX_DISPARITY_LIMIT}")
    if stereo._kernels() is None:
        raise UsageError("--stages times the numba kernels: install numba")
    report = stages(sizes, disparities, args.runs, enhance=not args.no_enhance)
    print(json.dumps(report) if args.json else format_stages(report))
    return 0


def _decisions(args: argparse.Namespace, sizes: list[tuple[int, int]], ndisp: int) -> int:
    for scale in args.scales:
        if scale not in SCALES:
            raise UsageError(f"--scales: {scale:g} is not one of "
                             f"{', '.join(f'{v:g}' for v in SCALES)}")
    for precision in args.precisions:
        stereo.warm_up(stereo.StereoParams(max_disparity=ndisp, precision=precision))
    variants = [{"scale": s, "precision": p} for p in args.precisions for s in args.scales
                if (s, p) != (1.0, "exact")]
    report = decisions(sizes, ndisp, variants)
    print(json.dumps(report) if args.json else format_decisions(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
