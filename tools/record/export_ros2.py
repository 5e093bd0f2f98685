"""``stereonav export-ros2 RUN.mcap -o BAG/``: a stereonav recording as a rosbag2 folder
(MCAP storage, ``metadata.yaml``) of ROS 2 CDR messages that ``ros2 bag play`` takes.

Left and right ``sensor_msgs/msg/Image`` (and ``camera_info`` when the pairs carry a camera
block), ``stereo_msgs/msg/DisparityImage``, ``sensor_msgs/msg/LaserScan`` (recorded scans),
``geometry_msgs/msg/Twist`` from ``cmd_vel``, ``nav_msgs/msg/Odometry`` from ``odom``, and
the camera mounting on ``/tf_static``
(from the camera block, or ``--height-m/--pitch-deg``). The recording is read through the
same bounded reader as ``replay``; the bag is read back with rosbags' reader and its message
count per topic checked before the command reports success (docs/ros2.md).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections import Counter
from collections.abc import Sequence

from stereonav.common.errors import UsageError
from stereonav.common.media.recording import Recording
from stereonav.common.ros2 import bag, perception
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.wire import messages

log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav export-ros2",
        description="Export a stereonav MCAP recording as a ROS 2 bag (rosbag2 folder, "
                    "MCAP storage) of Image, DisparityImage, LaserScan, Twist and TF.")
    parser.add_argument("recording", metavar="RUN.mcap", help="a stereonav recording")
    parser.add_argument("-o", "--output", required=True, metavar="BAG",
                        help="the rosbag2 folder to create (must not exist)")
    parser.add_argument("--robot", default=None,
                        help="the robot to export when the recording holds several")
    parser.add_argument("--window", type=int, default=bag.DEFAULT_WINDOW, metavar="N",
                        help="the stereo window the maps were made with, for the "
                             "DisparityImage valid_window (default %(default)s)")
    group = parser.add_argument_group("camera mounting (/tf_static), when the recording's "
                                      "camera block carries none")
    group.add_argument("--height-m", type=float, default=None, metavar="M")
    group.add_argument("--pitch-deg", type=float, default=0.0, metavar="DEG",
                       help="positive looking down (default 0)")
    group.add_argument("--mount-x-m", type=float, default=0.0, metavar="M")
    group.add_argument("--mount-y-m", type=float, default=0.0, metavar="M")
    parser.add_argument("-v", "--verbose", action="store_true")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("export-ros2", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    mounting = None
    if args.height_m is not None:
        try:
            mounting = perception.Mounting(args.height_m, args.pitch_deg, args.mount_x_m,
                                           args.mount_y_m)
        except ValueError as exc:
            raise UsageError(f"--height-m/--pitch-deg/--mount-*: {exc}") from None
    with Recording(args.recording) as rec:
        robot = rec.choose_robot(args.robot)
        with bag.BagWriter(args.output, mounting=mounting, window=args.window) as out:
            for item in rec.messages(robot=robot):
                try:
                    msg = item.decode()
                except messages.MessageError as exc:
                    out.skipped[f"bad {item.kind}"] += 1
                    log.debug("skipping bad %s: %s", item.kind, exc)
                    continue
                out.add(msg, item.log_time_ns)
        written, skipped = out.counts, out.skipped
    read = Counter(topic for topic, _, _, _ in bag.read_bag(args.output))
    if read != written:
        raise bag.BagError(f"{args.output} reads back {dict(read)}, wrote {dict(written)}")
    for topic in sorted(written):
        print(f"{topic:34s} {written[topic]:6d}")
    if skipped:
        print("skipped: " + ", ".join(f"{k} {v}" for k, v in sorted(skipped.items())))
    print(f"wrote {args.output} ({sum(written.values())} messages, rosbag2 v"
          f"{bag.BAG_VERSION}, MCAP storage)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
