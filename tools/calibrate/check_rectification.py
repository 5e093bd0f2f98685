"""``stereonav check-rectification``: is the calibration still good?

    stereonav check-rectification --source SOURCE [--calibration FILE] [--frames N]

Matches features between the left and right images of up to N pairs of any source
(folder, video, device, MCAP; rectified with ``--calibration`` first, as the camera does)
and reports the vertical disparity |y_left - y_right|: median and 95th percentile in px
per pair and over all of them, with the verdict: good (p95 under 0.5 px), fair, poor (above
1 px: recalibrate), unknown (too little texture). Exit 0 for good or fair, 1 for poor or
unknown, 2 for bad input. The camera service runs the same check once a minute with
``--check-rectification``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import TextIO

import numpy as np

from stereonav.common.calibration import drift as rc
from stereonav.common.errors import UsageError
from stereonav.common.media.options import add_source_arguments, check_source_globs
from stereonav.common.runtime.process import install_stop_handlers, run_main, setup_logging

log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav check-rectification",
        description="Vertical disparity of matched features between left and right: is the "
                    "pair (still) rectified?")
    add_source_arguments(parser)
    parser.add_argument("--calibration", metavar="FILE",
                        help="rectify with this calibration first (as camera --calibration)")
    parser.add_argument("--frames", type=int, default=5, metavar="N",
                        help="check N pairs (default 5)")
    parser.add_argument("--step", type=int, default=1, metavar="K",
                        help="use every K-th pair of the source (default 1)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-v info, -vv debug)")
    return parser


def run(args: argparse.Namespace, stdout: TextIO | None = None) -> int:
    stdout = stdout or sys.stdout
    if args.frames < 1:
        raise UsageError(f"--frames must be >= 1, got {args.frames}")
    if args.step < 1:
        raise UsageError(f"--step must be >= 1, got {args.step}")
    check_source_globs(args.left_glob, args.right_glob)
    from stereonav.common.media.sources import open_source

    options = {"calibration": args.calibration, "left_glob": args.left_glob,
               "right_glob": args.right_glob}
    stop = install_stop_handlers()
    per_frame: list[tuple[int, rc.RectificationCheck]] = []
    pooled: list[np.ndarray] = []
    with open_source(args.source, **{k: v for k, v in options.items() if v}) as source:
        for n, frame in enumerate(source):
            if stop.is_set() or len(per_frame) >= args.frames:
                break
            if n % args.step:
                continue
            dy = rc.vertical_disparities(frame.left, frame.right)
            check = rc.summarise(dy)
            per_frame.append((frame.index, check))
            pooled.append(dy)
            if not args.json:
                print(f"frame {frame.index:6d}  {check.line()}", file=stdout, flush=True)
    if not per_frame:
        raise UsageError(f"{args.source} gave no frames to check")
    overall = rc.summarise(np.concatenate(pooled))
    if args.json:
        print(json.dumps({**overall.as_dict(), "frames": [
            {"index": i, **c.as_dict()} for i, c in per_frame]}), file=stdout)
    else:
        print(f"overall ({len(per_frame)} pairs)  {overall.line()}", file=stdout)
    return 0 if overall.verdict in ("good", "fair") else 1


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("check-rectification", lambda: run(args))


if __name__ == "__main__":
    sys.exit(main())
