"""``stereonav camera``: publish stereo pairs from a folder, video, devices, an MCAP file or
the bundled sample (``--source sample``) on ``stereonav/<robot>/pair``.

``seq`` counts the pairs published from 0 (a looped replay keeps counting); ``stamp_ns`` is
the capture time (when the frame was taken from the source). A replay (a finite source)
first waits until the pair key has a subscriber, so no frame is lost at start
(``--no-wait``), shows a progress bar on a terminal, and exits 0 after its last frame; its
pairs are published with congestion control BLOCK (lossless when paced), a live device's
with DROP (freshest frame).
Liveliness token ``stereonav/<robot>/alive/camera``; status queryable
``stereonav/<robot>/status/camera``.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import threading
import time
from typing import Any, TextIO

import zenoh

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_robot,
    zenoh_config,
    zenoh_encoding,
)
from stereonav.common.bus.session import run_session, undeclare_all, wait_for_subscriber
from stereonav.common.bus.shm import ShmPayloads
from stereonav.common.bus.status import declare_alive, declare_status
from stereonav.common.errors import UsageError
from stereonav.common.logic.counters import Counters
from stereonav.common.logic.pacing import RatePacer, StampPacer, parse_rate
from stereonav.common.media.options import add_source_arguments, check_source_globs
from stereonav.common.media.recording import add_chunk_argument, chunk_limit
from stereonav.common.ros2 import cdr
from stereonav.common.ros2.node import Ros2StereoSource, add_ros2_source_arguments, is_ros2_spec
from stereonav.common.runtime.process import bound_heap, parse_size, run_main, setup_logging
from stereonav.common.runtime.progress import ProgressBar
from stereonav.common.wire import images, keys, messages
from stereonav.common.wire.messages import Camera, MessageError

log = logging.getLogger(__name__)

SERVICE = "camera"
#: seconds the session stays open after the last frame, so it leaves the machine
LINGER_S = 0.2


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav camera",
        description="Publish stereo pairs on stereonav/<robot>/pair from a folder, a "
                    "side-by-side video, camera devices, an MCAP recording or 'sample'.")
    add_source_arguments(parser, more_kinds="or ros2:LEFT_TOPIC,RIGHT_TOPIC (ROS 2 images "
                                          "over rmw_zenoh)")
    parser.add_argument("--fps", type=float, default=30.0,
                        help="publishing rate (default 30; 0 = as fast as possible)")
    parser.add_argument("--loop", action="store_true", help="replay the source forever")
    parser.add_argument("--start", type=int, default=0, metavar="FRAME",
                        help="first frame of the source (default 0)")
    parser.add_argument("--count", type=int, metavar="N", help="frames per pass")
    parser.add_argument("--calibration", metavar="FILE",
                        help="OpenCV stereo calibration to rectify with")
    parser.add_argument("--size", metavar="WxH", help="resize frames to WxH")
    parser.add_argument("--encoding", choices=messages.ENCODINGS, default="mono8",
                        help="pair encoding (default mono8: raw gray, lossless)")
    parser.add_argument("--jpeg-quality", type=int, default=90, metavar="Q",
                        help="JPEG quality 0..100 with --encoding jpeg (default 90)")
    parser.add_argument("--focal-px", type=float, metavar="F",
                        help="focal length (pixels) for the camera block of the messages "
                             "(default: from the source, e.g. the sample's manifest)")
    parser.add_argument("--baseline-m", type=float, metavar="B",
                        help="stereo baseline (metres) for the camera block")
    mount = parser.add_argument_group(
        "mounting", "where the camera sits on the robot, for metric perception (the scan): "
                    "sent in the camera block; each overrides the --calibration file's")
    mount.add_argument("--height-m", type=float, metavar="H",
                       help="optical centre above the ground (metres)")
    mount.add_argument("--pitch-deg", type=float, metavar="P",
                       help="tilt, positive = looking down (ROS pitch about y-left; default 0)")
    mount.add_argument("--mount-x-m", type=float, metavar="X",
                       help="camera position in base_link, forward (metres; default 0)")
    mount.add_argument("--mount-y-m", type=float, metavar="Y",
                       help="camera position in base_link, left (metres; default 0)")
    parser.add_argument("--progress", action="store_true",
                        help="progress bar on stderr even when it is not a terminal")
    parser.add_argument("--no-wait", action="store_true",
                        help="replays: do not wait for a subscriber before the first frame")
    parser.add_argument("--wait-timeout", type=float, metavar="S",
                        help="give up waiting for a subscriber after S seconds and start "
                             "anyway (default: wait as long as it takes)")
    parser.add_argument("--rate", default=None, metavar="X|max",
                        help="RUN.mcap sources: replay speed, paced by the recorded stamps "
                             "(1 = recorded pace, the default; 0.5, 2, or max); --fps is "
                             "ignored for them")
    parser.add_argument("--from", dest="from_s", type=float, default=0.0, metavar="SECONDS",
                        help="RUN.mcap sources: start SECONDS into the recording")
    add_chunk_argument(parser)
    parser.add_argument("--check-rectification", type=float, nargs="?", const=60.0,
                        default=None, metavar="SECONDS",
                        help="check the rectification (vertical disparity of matched "
                             "features) once a minute, or every SECONDS: logged, and the "
                             "status shows the last result")
    add_ros2_source_arguments(parser)
    add_zenoh_arguments(parser)
    return parser


def congestion_control(source: Any) -> zenoh.CongestionControl:
    """BLOCK for finite sources (folders, videos, recordings: a paced replay is lossless,
    the publisher waits rather than drop a pair on a full link); DROP for live devices
    (the freshest frame matters, an old one is worth nothing)."""
    if getattr(source, "kind", None) == "device":
        return zenoh.CongestionControl.DROP
    return zenoh.CongestionControl.BLOCK


def mounting(args: argparse.Namespace) -> dict[str, float]:
    """The rig's mounting for the camera block: the --calibration file's fields, each
    overridden by its flag (CalibrationError, a one-line usage error, if out of bounds)."""
    from stereonav.common.calibration.calibrate import check_mounting, read_mounting

    values: dict[str, float] = read_mounting(args.calibration) if args.calibration else {}
    flags = {name: getattr(args, name) for name in MOUNTING_FLAGS}
    values.update(check_mounting(flags, "--height-m/--pitch-deg/--mount-x-m/--mount-y-m"))
    return values


#: the mounting flags, named as the camera block's fields
MOUNTING_FLAGS = ("height_m", "pitch_deg", "mount_x_m", "mount_y_m")


def source_camera(source: Any, args: argparse.Namespace,
                  mount: dict[str, float] | None = None) -> Camera | None:
    """The camera block: --focal-px/--baseline-m or the source's, with ``mount`` added."""
    camera = (Camera(args.focal_px, args.baseline_m) if args.focal_px is not None
              else getattr(source, "camera", None))
    if camera is not None and mount:
        camera = dataclasses.replace(camera, **mount)
    elif camera is None and mount:
        log.warning("the mounting (%s) is not sent: the camera block needs the focal length "
                    "and baseline too (--focal-px, --baseline-m)", ", ".join(sorted(mount)))
    return camera


def run(session: zenoh.Session, args: argparse.Namespace, robot: str, source: Any,
        stop: threading.Event, stderr: TextIO = sys.stderr) -> int:
    counters = Counters(SERVICE, robot)
    congestion = congestion_control(source)
    params = {"source": args.source, "fps": args.fps, "loop": args.loop,
              "start": args.start, "count": args.count, "encoding": args.encoding,
              "size": args.size,
              "congestion_control": ("drop" if congestion == zenoh.CongestionControl.DROP
                                     else "block")}
    checker = None
    if args.check_rectification is not None:
        from stereonav.common.calibration.drift import PeriodicCheck

        checker = PeriodicCheck(args.check_rectification)
    status = declare_status(session, keys.status_key(robot, SERVICE), counters, params,
                            extra=None if checker is None else checker.status_fields)
    publisher = session.declare_publisher(keys.pair_key(robot),
                                          encoding=zenoh_encoding(messages.PAIR),
                                          express=True, congestion_control=congestion)
    shared = ShmPayloads()  # same-host subscribers map the pair instead of copying it
    if isinstance(source, Ros2StereoSource):
        source.attach(session, counters, stop)
    token = declare_alive(session, robot, SERVICE)
    total = None if source.count is None or args.loop else int(source.count)
    bar = (ProgressBar(total, stderr, unit="fps")
           if total is not None and (args.progress or stderr.isatty()) else None)
    recorded_pace = source.kind == "mcap"
    rate = parse_rate(args.rate or "1") if recorded_pace else None
    pacer = RatePacer(0.0 if recorded_pace else args.fps)
    stamp_pacer = StampPacer(rate, stop=stop) if recorded_pace else None
    seq = 0
    try:
        if total is not None and not args.no_wait:
            if not wait_for_subscriber([publisher], stop, args.wait_timeout):
                if stop.is_set():
                    return 0
                log.warning("no subscriber on %s after %g s: starting anyway",
                            keys.pair_key(robot), args.wait_timeout)
        if recorded_pace:
            pace = ("full speed" if rate is None else "the recorded pace" if rate == 1.0
                    else f"the recorded pace x {rate:g}")
        else:
            pace = f"{args.fps:g} fps" if args.fps > 0 else "full speed"
        log.info("camera publishing %s on %s at %s", source.description, keys.pair_key(robot),
                 pace)
        camera = None
        mount = mounting(args)
        # a ROS 2 camera's block follows its latest valid CameraInfo (not only the first)
        follows = isinstance(source, Ros2StereoSource) and args.focal_px is None
        followed = None
        frames = iter(source)
        # a fixed rate ticks first, then takes the frame (stamps are fresh); recorded stamps
        # are known only once the frame is read
        while pacer.wait(stop):
            frame = next(frames, None)
            if frame is None:
                break
            if stamp_pacer is not None and not stamp_pacer.wait(frame.recorded_stamp_ns):
                break
            stamp_ns = time.time_ns()
            counters.on_received(robot)
            latest = source.camera if follows else None    # the latest valid CameraInfo
            if camera is None or latest != followed:
                camera, followed = source_camera(source, args, mount), latest
            try:
                pair = images.pair_from_images(
                    frame.left, frame.right, robot=robot, seq=seq, stamp_ns=stamp_ns,
                    encoding=args.encoding, jpeg_quality=args.jpeg_quality, camera=camera,
                    recorded_stamp_ns=frame.recorded_stamp_ns)
                payload = messages.encode_pair(pair)
            except MessageError as exc:
                counters.on_rejected(exc.reason, str(exc))
                log.warning("frame %d not published: %s", frame.index, exc)
                continue
            publisher.put(shared.wrap(payload))
            seq += 1
            counters.on_processed()
            counters.on_published()
            if checker is not None:
                checker.offer(frame.left, frame.right, frame.index)
            if bar is not None:
                bar.update(seq)
            if stop.is_set():
                break
        if bar is not None:
            bar.finish(seq)
        if not stop.is_set():
            time.sleep(LINGER_S)
        log.info("camera done: %d pairs published", seq)
    finally:
        undeclare_all(token, publisher, status)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    bound_heap()  # a frame's payload buffers reused from the heap, no fresh pages per frame
    return run_main(SERVICE, lambda: _main(args))


def _check_flags(args: argparse.Namespace) -> None:
    if (args.focal_px is None) != (args.baseline_m is None):
        raise UsageError("give --focal-px and --baseline-m together")
    for name in ("focal_px", "baseline_m"):
        value = getattr(args, name)
        if value is not None and not value > 0:
            raise UsageError(f"--{name.replace('_', '-')} must be > 0, got {value:g}")
    if not 0 <= args.jpeg_quality <= 100:
        raise UsageError(f"--jpeg-quality must be in 0..100, got {args.jpeg_quality}")
    if args.wait_timeout is not None and args.wait_timeout < 0:
        raise UsageError(f"--wait-timeout must be >= 0, got {args.wait_timeout:g}")
    RatePacer(args.fps)  # validates --fps
    check_source_globs(args.left_glob, args.right_glob)
    mounting(args)  # validates the mounting flags and the calibration file's
    if args.check_rectification is not None and not args.check_rectification > 0:
        raise UsageError(f"--check-rectification must be > 0 seconds, got "
                         f"{args.check_rectification:g}")


def _main(args: argparse.Namespace) -> int:
    from stereonav.common.media import sources  # OpenCV: only when actually running a camera

    robot = check_robot(args.robot)
    _check_flags(args)
    size = parse_size(args.size) if args.size else None
    conf = zenoh_config(args.mode, args.connect, args.listen, args.config)
    options: dict[str, Any] = {"start": args.start, "count": args.count, "loop": args.loop,
                               "calibration": args.calibration, "size": size,
                               "left_glob": args.left_glob, "right_glob": args.right_glob}
    if not is_ros2_spec(args.source) and sources.parse_spec(args.source).kind == "mcap":
        parse_rate(args.rate or "1")  # validates --rate
        options["start_s"] = args.from_s
        options["max_chunk_bytes"] = chunk_limit(args.max_chunk_mb)
    elif args.rate is not None or args.from_s:
        raise UsageError("--rate and --from apply to RUN.mcap sources only")
    source: Any
    if is_ros2_spec(args.source):
        cdr.typestore()          # the ros2 extra, before any connecting
        source = Ros2StereoSource(args.source, domain=args.ros2_domain,
                                  tolerance_ms=args.sync_tolerance_ms)
    else:
        source = sources.open_source(args.source,
                                     **{k: v for k, v in options.items() if v is not None})
    with source:
        return run_session(conf, lambda session, stop: run(session, args, robot, source, stop),
                           what=SERVICE)


if __name__ == "__main__":
    sys.exit(main())
