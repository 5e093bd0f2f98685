"""``stereonav view``: watch a run, recorded (video / PNGs) or live (a page in the browser).

Recorded: ``stereonav view RUN.mcap -o OUT.mp4`` (or ``-o DIR/`` for PNGs) renders one view
per recorded disparity map: the left image with the steering arrow, the disparity colour map
with the 20 px frame, the three windows and their percentages, and the action in words. The
decision is the recorded direction of the same robot, seq and stamp; when none was recorded
it is computed from the disparity map (and the view says so). When the run holds scans
(``stereonav/<robot>/scan``, as a planner publishes them), the scan of the same frame is
drawn from above in a third panel.

Live: ``stereonav view --live --serve 127.0.0.1:8080`` serves the same view of one robot
in the browser: tools/inspect/live_view.py (the HTTP server and its endpoints).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections import OrderedDict
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stereonav.common.bus.config import add_zenoh_arguments, check_robot
from stereonav.common.errors import StereonavError, UsageError
from stereonav.common.media import render, video
from stereonav.common.media.recording import (
    DEFAULT_MAX_CHUNK_BYTES,
    Recording,
    add_chunk_argument,
    chunk_limit,
)
from stereonav.common.method import traversability
from stereonav.common.method.decision import decide_from_map
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.wire import images, messages

log = logging.getLogger(__name__)

#: .mp4 is H.264 and .webm VP9, which browsers play (common/media/video.py)
VIDEO_SUFFIXES = tuple(video.FORMATS)


class ViewError(UsageError):
    """Bad input for ``stereonav view`` (file, output, address)."""


# ---------------------------------------------------------------------------- recorded runs


def computed_direction(disp: np.ndarray, max_disparity: int, seq: int,
                       border: int = traversability.DEFAULT_BORDER) -> dict[str, Any]:
    """A decision computed from a disparity map (when none was recorded)."""
    t, d = decide_from_map(disp, max_disparity, border=border)
    return {"seq": seq, "angle_deg": d.angle_deg, "backward": d.backward, "action": d.action,
            "left_pct": t.left_pct, "center_pct": t.center_pct, "right_pct": t.right_pct,
            "latency_ms": 0.0, "stale": False, "reason": ""}


def iter_views(run: Recording, robot: str, *, border: int = traversability.DEFAULT_BORDER,
               limit: int | None = None) -> Iterator[tuple[int, int, np.ndarray]]:
    """(seq, stamp_ns, view image) for each recorded disparity map of ``robot`` (or each
    pair, when the run holds no disparity maps)."""
    directions: dict[tuple[int, int], messages.Direction] = {
        (d.seq, d.stamp_ns): d for d in run.decoded(["direction"], robot=robot)
    }
    scans: dict[tuple[int, int], messages.Scan] = {
        (s.seq, s.stamp_ns): s for s in run.decoded(["scan"], robot=robot)
    }
    driver = "disparity" if run.count("disparity", robot) else "pair"
    pairs: OrderedDict[tuple[int, int], messages.Pair] = OrderedDict()
    n = 0
    for rec in run.messages(["pair", driver], robot=robot):
        try:
            msg = rec.decode()
        except messages.MessageError as exc:
            log.warning("skipping bad recorded %s: %s", rec.kind, exc)
            continue
        key = (msg.seq, msg.stamp_ns)
        if rec.kind == "pair" and driver == "disparity":
            pairs[key] = msg
            while len(pairs) > 64:
                pairs.popitem(last=False)
            continue
        left = disp = None
        max_d = 64
        pair = msg if rec.kind == "pair" else pairs.pop(key, None)
        if pair is not None:
            try:
                left = images.pair_images(pair)[0]
            except messages.MessageError as exc:
                log.warning("cannot decode recorded pair %s: %s", pair.seq, exc)
        title = f"{robot}  seq {msg.seq}"
        direction: Any = directions.get(key)
        if rec.kind == "disparity":
            disp = images.disparity_array(msg)
            max_d = msg.max_disparity
            if direction is None:
                try:
                    direction = computed_direction(disp, max_d, msg.seq, border)
                    title += "  (decision computed: none recorded)"
                except ValueError as exc:
                    log.warning("no decision for seq %s: %s", msg.seq, exc)
        scan = scans.get(key)
        if scans and scan is None:
            # a run with scans keeps three panels: an empty scan says "none for this frame"
            title += "  (no scan)"
        yield msg.seq, msg.stamp_ns, render.render_view(left, disp, max_d, direction,
                                                        border=border, title=title,
                                                        scan=scan if scan is not None
                                                        else _no_scan(scans))
        n += 1
        if limit is not None and n >= limit:
            return


def _no_scan(scans: dict[tuple[int, int], messages.Scan]) -> Any:
    """None for a run without scans (two panels); for a frame without its scan in a run
    with scans, an all-unknown scan like the run's others (the video keeps its size)."""
    return render.unknown_scan_like(next(iter(scans.values()))) if scans else None


def estimate_fps(run: Recording, robot: str) -> float:
    """Frames per second of a run from the median gap between recorded disparity stamps,
    as the exact nominal rate (:func:`video.nominal_fps`: 10, not 10.004)."""
    kind = "disparity" if run.count("disparity", robot) else "pair"
    stamps = [m.publish_time_ns for m in run.messages([kind], robot=robot)]
    gaps = np.diff(np.asarray(stamps, dtype=np.int64)).astype(np.float64)
    gaps = gaps[gaps > 0]
    if gaps.size == 0:
        return 10.0
    return float(video.nominal_fps(min(60.0, max(1.0, 1e9 / float(np.median(gaps))))))


def recorded_fps(text: str) -> float | None:
    """The frame rate a recording states (the simulator's, in simulated time), as its
    exact nominal rate; None when it is not a usable number."""
    try:
        value = float(text)
    except ValueError:
        return None
    return float(video.nominal_fps(value)) if 0 < value <= 240 else None


def _even(img: np.ndarray) -> np.ndarray:
    h, w = img.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return img
    return cv2.copyMakeBorder(img, 0, h % 2, 0, w % 2, cv2.BORDER_CONSTANT, value=(0, 0, 0))


def output_kind(out: str) -> str:
    """``"video"`` or ``"folder"`` for ``-o``; ViewError for anything else."""
    path = Path(out)
    if out.endswith(("/", "\\")) or path.is_dir() or path.suffix == "":
        return "folder"
    if path.suffix.lower() in VIDEO_SUFFIXES:
        return "video"
    raise ViewError(f"-o must be a video ({', '.join(VIDEO_SUFFIXES)}) or a folder ending "
                    f"in '/', not {out!r}")


def render_run(path: str, out: str, *, robot: str | None = None, fps: float | None = None,
               border: int = traversability.DEFAULT_BORDER, limit: int | None = None,
               max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES) -> int:
    """Render a recording to a video or a folder of PNGs; returns the number of frames."""
    kind = output_kind(out)
    with Recording(path, max_chunk_bytes=max_chunk_bytes) as run:
        robot = run.choose_robot(robot)
        if fps is None and "fps" in run.metadata():
            fps = recorded_fps(run.metadata()["fps"])
        if fps is None:
            fps = estimate_fps(run, robot)
        writer: video.VideoWriter | None = None
        folder = Path(out)
        if kind == "folder":
            folder.mkdir(parents=True, exist_ok=True)
        elif not Path(out).parent.is_dir():
            raise ViewError(f"no folder {Path(out).parent} for {Path(out).name}")
        n = 0
        try:
            for _seq, _stamp, image in iter_views(run, robot, border=border, limit=limit):
                if kind == "folder":
                    if not cv2.imwrite(str(folder / f"frame_{n:06d}.png"), image):
                        raise ViewError(f"cannot write PNGs into {folder}")
                else:
                    image = _even(image)
                    if writer is None:
                        writer = video.VideoWriter(out, fps, (image.shape[1], image.shape[0]))
                    writer.write(image)
                n += 1
        finally:
            if writer is not None:
                writer.close()
    return n


# ------------------------------------------------------------------------------------ main


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav view",
        description="Render a recorded run to a video or PNGs (RUN.mcap -o OUT.mp4|DIR/), "
                    "or serve a live view in the browser (--live --serve HOST:PORT).",
    )
    parser.add_argument("run", nargs="?", metavar="RUN.mcap", help="recording to render")
    parser.add_argument("-o", "--output", metavar="OUT.mp4|DIR/",
                        help="video file (.mp4: H.264, .webm: VP9, both play in browsers; "
                             ".avi, .mkv) or folder of PNGs")
    parser.add_argument("--fps", type=float, default=None,
                        help="video frame rate (default: the recorded rate)")
    parser.add_argument("--limit", type=int, default=None, metavar="N",
                        help="render at most N frames")
    parser.add_argument("--border", type=int, default=traversability.DEFAULT_BORDER,
                        help="excluded frame in pixels, as the decide service (default 20)")
    add_chunk_argument(parser)
    parser.add_argument("--live", action="store_true", help="watch the bus live in a browser")
    parser.add_argument("--serve", default="127.0.0.1:8080", metavar="HOST:PORT",
                        help="address of the live page (default 127.0.0.1:8080; binds only "
                             "there)")
    add_zenoh_arguments(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("view", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    if args.live:
        if args.run or args.output:
            raise ViewError("--live takes no RUN.mcap or -o")
        from stereonav.tools.inspect import live_view

        host, port = live_view.parse_address(args.serve)
        return live_view.serve_live(check_robot(args.robot), host, port, border=args.border,
                                    mode=args.mode, connect=args.connect, listen=args.listen,
                                    config_file=args.config)
    if not args.run or not args.output:
        raise ViewError("give RUN.mcap and -o OUT.mp4 (or -o DIR/), or --live")
    if args.fps is not None and not 0 < args.fps <= 240:
        raise ViewError("--fps must be in (0, 240]")
    n = render_run(args.run, args.output, robot=args.robot, fps=args.fps,
                   border=args.border, limit=args.limit,
                   max_chunk_bytes=chunk_limit(args.max_chunk_mb))
    if n == 0:
        raise StereonavError(f"{args.run} holds no frames to render")
    print(f"wrote {args.output}: {n} frames", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
