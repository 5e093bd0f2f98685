"""``stereonav calibrate``: a stereo calibration file from checkerboard pairs.

    stereonav calibrate --source SOURCE --board 9x6 --square-m 0.025 -o calib.yaml

SOURCE is anything ``stereonav camera --source`` reads: a folder of pairs (every pair is
tried), a side-by-side video, an MCAP recording, or live cameras ``device:N`` / ``N,M``
(capture goes on until ``--views`` varied views are kept and nothing is missing, or
Ctrl-C). A pair is kept when the board is found in both images and the view differs
enough from those kept; one progress line says how many are kept and what is missing
(near, far, tilted, corners of the image). Then OpenCV's stereo calibration, the report
(RMS error overall and per view, outliers flagged, focal length, baseline, rectified
epipolar error) and the file ``stereonav camera --calibration`` reads. Outlier views are
dropped with ``--drop-outliers`` (asked for on a terminal).

``--demo DIR`` writes rendered pairs of a rig whose calibration is known into DIR, to try
the procedure without a rig.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading
from pathlib import Path
from typing import TextIO

from stereonav.common.calibration import calibrate as cal
from stereonav.common.errors import UsageError
from stereonav.common.media.options import add_source_arguments, check_source_globs
from stereonav.common.runtime.process import install_stop_handlers, run_main, setup_logging

log = logging.getLogger(__name__)

DEFAULT_VIEWS = 20


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav calibrate",
        description="Stereo calibration from checkerboard pairs (a folder, a video, an MCAP "
                    "recording or live cameras); writes the file camera --calibration reads.")
    add_source_arguments(parser, required=False)
    parser.add_argument("--board", metavar="COLSxROWS",
                        help="inner corners of the checkerboard, as OpenCV counts them (a "
                             "board of 10 x 7 squares is 9x6)")
    parser.add_argument("--square-m", type=float, metavar="S",
                        help="side of one square in metres, measured on the print")
    parser.add_argument("-o", "--output", metavar="CALIB.yaml",
                        help="calibration file to write (.yaml, .yml, .xml or .json)")
    parser.add_argument("--views", type=int, default=DEFAULT_VIEWS, metavar="N",
                        help=f"live cameras: stop once N varied views are kept and nothing "
                             f"is missing (default {DEFAULT_VIEWS})")
    parser.add_argument("--min-distance", type=float, default=0.2, metavar="D",
                        help="how different a view must be from those kept (sum of the "
                             "changes in x, y, size, tilt, each 0..1; default 0.2)")
    parser.add_argument("--drop-outliers", action="store_true",
                        help="calibrate again without the views flagged as outliers")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument("--demo", metavar="DIR",
                        help="write rendered checkerboard pairs of a known rig into DIR "
                             "(then calibrate them: the command is printed)")
    parser.add_argument("--progress", action="store_true",
                        help="one progress line per pair even when stderr is not a terminal")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-v info, -vv debug)")
    return parser


def write_demo(folder: str, out: TextIO) -> int:
    from stereonav.common.datasets import checkerboard as cb

    rig, board = cb.Rig(), cb.Board()
    path = Path(folder)
    n = cb.write_views(path, rig, board)
    print(f"wrote {n} pairs into {path}/left and {path}/right: a {rig.width}x{rig.height} "
          f"rig, focal {rig.focal_px:g} px, baseline {rig.baseline_m:g} m, "
          f"board {board.cols}x{board.rows}, squares {board.square_m:g} m", file=out)
    print(f"next: stereonav calibrate --source {path} --board {board.cols}x{board.rows} "
          f"--square-m {board.square_m:g} -o {path / 'calib.yaml'}", file=out)
    return 0


def collect(source: object, board: cal.BoardSpec, want: int, min_distance: float,
            stop: threading.Event, stderr: TextIO, progress: bool) -> cal.Coverage:
    """Offer every pair of ``source`` to a Coverage; live sources stop when complete."""
    live = getattr(source, "count", None) is None
    cov: cal.Coverage | None = None
    tty = stderr.isatty()
    last = ""
    for frame in source:  # type: ignore[attr-defined]
        if cov is None:
            cov = cal.Coverage(board, (frame.width, frame.height), min_distance=min_distance)
        elif (frame.width, frame.height) != cov.image_size:
            raise UsageError(f"frame {frame.index} is {frame.width}x{frame.height}, the first "
                             f"was {cov.image_size[0]}x{cov.image_size[1]}: one rig, one size")
        left = cal.find_board(frame.left, board)
        right = cal.find_board(frame.right, board) if left is not None else None
        cov.offer(left, right, frame.index)
        line = cov.line(want)
        if tty:
            stderr.write("\r\x1b[2K" + line)
            stderr.flush()
        elif progress or (line != last and live):
            print(line, file=stderr, flush=True)
        last = line
        if stop.is_set() or (live and cov.complete(want)):
            break
    if tty:
        stderr.write("\n")
    elif not (progress or live) and cov is not None:
        print(last, file=stderr, flush=True)
    if cov is None:
        raise UsageError("the source gave no frames")
    return cov


def _ask(question: str, stdin: TextIO, stderr: TextIO) -> bool:
    if not stdin.isatty():
        return False
    stderr.write(question)
    stderr.flush()
    return stdin.readline().strip().lower() in ("y", "yes")


def run(args: argparse.Namespace, stdout: TextIO | None = None, stderr: TextIO | None = None,
        stdin: TextIO | None = None) -> int:
    stdout, stderr, stdin = stdout or sys.stdout, stderr or sys.stderr, stdin or sys.stdin
    if args.demo:
        return write_demo(args.demo, stdout)
    missing = [flag for flag, value in (("--source", args.source), ("--board", args.board),
                                        ("--square-m", args.square_m), ("-o", args.output))
               if value is None]
    if missing:
        raise UsageError(f"give {', '.join(missing)} (or --demo DIR)")
    if args.views < cal.MIN_VIEWS:
        raise UsageError(f"--views must be >= {cal.MIN_VIEWS}, got {args.views}")
    if not args.min_distance >= 0:
        raise UsageError(f"--min-distance must be >= 0, got {args.min_distance:g}")
    check_source_globs(args.left_glob, args.right_glob)
    board = cal.BoardSpec.parse(args.board, args.square_m)
    out = Path(args.output)
    if out.suffix.lower() not in (".yaml", ".yml", ".xml", ".json"):
        raise UsageError(f"-o must end in .yaml, .yml, .xml or .json, not {out.name!r}")
    if not out.parent.is_dir():
        raise UsageError(f"no folder {out.parent} for {out.name}")
    from stereonav.common.media.sources import open_source

    options = {"left_glob": args.left_glob, "right_glob": args.right_glob}
    stop = install_stop_handlers()
    with open_source(args.source, **{k: v for k, v in options.items() if v}) as source:
        cov = collect(source, board, args.views, args.min_distance, stop, stderr,
                      args.progress)
    if len(cov.kept) < cal.MIN_VIEWS:
        raise UsageError(
            f"{cov.line(args.views)}: calibration needs at least {cal.MIN_VIEWS} varied views "
            f"with the whole {board.cols}x{board.rows} board in both images (check --board: "
            "inner corners)")
    result = cal.calibrate(cov.kept, board, cov.image_size, cov.indices)
    outliers = result.outliers()
    if outliers and (args.drop_outliers or _ask(
            f"{len(outliers)} outlier view(s) (source frames "
            f"{', '.join(str(result.indices[i]) for i in outliers)}): drop them and "
            "calibrate again? [y/N] ", stdin, stderr)):
        print(result.report(), file=stderr)
        views, indices = cal.drop_views(cov.kept, cov.indices, outliers)
        result = cal.calibrate(views, board, cov.image_size, indices)
        print(f"dropped {len(outliers)} outlier view(s); calibrated again", file=stderr)
    elif outliers:
        print(f"{len(outliers)} outlier view(s) flagged below: --drop-outliers calibrates "
              "without them", file=stderr)
    cal.write_calibration(out, result)
    missing_now = cov.missing()
    if args.json:
        body = {**result.summary(), "output": str(out), "missing": missing_now}
        print(json.dumps(body), file=stdout)
    else:
        print(result.report(), file=stdout)
        if missing_now:
            print(f"note: the views lack {', '.join(missing_now)}; the calibration may be "
                  "poor away from where the board was", file=stdout)
        print(f"wrote {out}: stereonav camera --source ... --calibration {out}", file=stdout)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("calibrate", lambda: run(args))


if __name__ == "__main__":
    sys.exit(main())
