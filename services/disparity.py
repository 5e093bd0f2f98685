"""``stereonav disparity``: stereo pairs in, disparity maps out.

Input ``stereonav/<robot>/pair`` (freshest pair per robot only: a pair that arrives while
the previous one of that robot is still waiting replaces it and counts as ``dropped``);
output ``stereonav/<robot>/disparity`` with the pair's seq, stamp_ns and camera, and
``timings_ms`` {transit, wait, decode, stereo, total}. ``--robot '*'`` serves every robot, each on
its own keys: at most ``--max-robots`` at a time (``--robots r1,r2``: only those), a robot
silent for ``--forget-s`` forgotten; the pending pairs hold at most two of the largest
accepted payloads together. Bad payloads are rejected, logged and counted by reason; the
service carries on. Liveliness token ``stereonav/<robot>/alive/disparity/<instance>``;
status queryable ``stereonav/<robot>/status/disparity``.

``--ros2 rmw-zenoh`` (or ``bridge``) also publishes each map as a ROS 2
``stereo_msgs/msg/DisparityImage`` (``--disparity-topic``, default ``disparity``) as
stereo_image_proc does, and the camera's mounting on ``/tf_static`` once it is first known
(the pair's camera block, or ``--height-m/--pitch-deg``), again whenever it changes
(docs/ros2.md).
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from dataclasses import asdict, replace

import numpy as np
import zenoh

from stereonav.common.bus.config import (
    DEFAULT_MAX_MESSAGE_BYTES,
    add_zenoh_arguments,
    check_robot,
    zenoh_config,
    zenoh_encoding,
)
from stereonav.common.bus.session import run_session
from stereonav.common.bus.shell import Publishers, ServiceShell
from stereonav.common.bus.shm import ShmPayloads
from stereonav.common.errors import UsageError
from stereonav.common.logic.counters import Counters
from stereonav.common.logic.disparity import (
    SCALES,
    UNKNOWN,
    check_key_robot,
    check_scale,
    process_pair,
)
from stereonav.common.logic.slots import (
    DEFAULT_FORGET_S,
    DEFAULT_MAX_ROBOTS,
    RobotGate,
    parse_robots,
)
from stereonav.common.logic.stats import RateLimitedLog, RecentTimes
from stereonav.common.method import stereo
from stereonav.common.ros2 import node as ros2_node
from stereonav.common.ros2 import perception as ros_perception
from stereonav.common.ros2 import rmw_zenoh as rz
from stereonav.common.ros2.errors import Ros2UsageError
from stereonav.common.runtime.process import bound_heap, parse_size, run_main, setup_logging
from stereonav.common.wire import images, keys, messages
from stereonav.common.wire.messages import MessageError

log = logging.getLogger(__name__)

SERVICE = "disparity"
#: sizes a first frame is likely to have: warmed up before the service declares itself
WARM_SIZES = ((320, 240),)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav disparity",
        description="Service: stereo pairs in (stereonav/<robot>/pair), disparity maps out "
                    "(stereonav/<robot>/disparity).")
    d = stereo.StereoParams()
    group = parser.add_argument_group("stereo")
    group.add_argument("--max-disparity", type=int, default=d.max_disparity, metavar="D",
                       help=f"disparity levels, output 0..D-1 (default {d.max_disparity})")
    group.add_argument("--window", type=int, default=d.window, metavar="N",
                       help=f"aggregation window side, odd (default {d.window})")
    group.add_argument("--truncation", type=float, default=d.truncation, metavar="T",
                       help=f"cost truncation as a share of 255 (default {d.truncation})")
    group.add_argument("--log-sigma", type=float, default=d.log_sigma, metavar="S",
                       help=f"sigma of the LoG enhancement (default {d.log_sigma})")
    group.add_argument("--no-enhance", action="store_true",
                       help="skip the LoG edge enhancement")
    group.add_argument("--precision", choices=stereo.PRECISIONS, default=d.precision,
                       help="'exact': the paper's Gaussian aggregation; 'fast': a triangle "
                            "of two box filters, about StereoBM's time (docs/method.md; "
                            f"default {d.precision})")
    group.add_argument("--unknown", choices=UNKNOWN, default="paper",
                       help="pixels the stereo cannot match (left-right check, the left "
                            "band x < d): 'paper' keeps the method's value, 'near' publishes "
                            "them as D-1 so decide counts them as obstacles (twice the "
                            "stereo work; default paper)")
    group.add_argument("--scale", type=float, default=1.0, metavar="S",
                       help="compute the map from the pair downscaled by S (one of "
                            f"{', '.join(f'{v:g}' for v in SCALES)}; max disparity scaled "
                            "with it) for small CPUs: about S^3 of the stereo work; the map "
                            "is published at full size in full-resolution disparity units, "
                            "so decide's thresholds (pixels or metres) keep their meaning "
                            "(default 1)")
    parser.add_argument("--max-size",
                        default=f"{messages.DEFAULT_MAX_WIDTH}x{messages.DEFAULT_MAX_HEIGHT}",
                        metavar="WxH", help="reject larger pairs (default %(default)s)")
    group = parser.add_argument_group("many robots (--robot '*')")
    group.add_argument("--max-robots", type=int, default=DEFAULT_MAX_ROBOTS, metavar="N",
                       help="serve at most N robots at a time; pairs of more are refused "
                            "and counted (default %(default)s)")
    group.add_argument("--robots", metavar="R1,R2", help="serve only these robots")
    group.add_argument("--forget-s", type=float, default=DEFAULT_FORGET_S, metavar="S",
                       help="forget a robot silent for S seconds, freeing its place "
                            "(default %(default)g)")
    ros2_node.add_ros2_output_arguments(
        parser, "stereonav_disparity",
        {"--disparity-topic": ("disparity", "stereo_msgs/msg/DisparityImage")})
    parser.add_argument("--points-topic", default=None, metavar="TOPIC",
                        help="with --ros2, also publish a sensor_msgs/msg/PointCloud2 (x, y, z "
                             "in the optical frame) on TOPIC, e.g. points2 (off by default: "
                             "about 3.7 MB and 2 ms per 640x480 frame)")
    group = parser.add_argument_group("camera mounting, for /tf_static with --ros2")
    group.add_argument("--height-m", type=float, default=None, metavar="M",
                       help="camera height above the ground, when the pair's camera block "
                            "carries none")
    group.add_argument("--pitch-deg", type=float, default=0.0, metavar="DEG",
                       help="camera pitch, positive looking down, with --height-m (default 0)")
    group.add_argument("--mount-x-m", type=float, default=0.0, metavar="M",
                       help="camera position forward of base_link (default 0)")
    group.add_argument("--mount-y-m", type=float, default=0.0, metavar="M",
                       help="camera position left of base_link (default 0)")
    add_zenoh_arguments(parser, allow_wildcard_robot=True)
    return parser


class DisparityRos2:
    """The ROS 2 side of the disparity service: a DisparityImage per map, the mounting on
    /tf_static when first known or changed. Maps without focal length and baseline (no
    camera block) are skipped and counted in ``without_camera``."""

    def __init__(self, session: zenoh.Session, args: argparse.Namespace,
                 params: stereo.StereoParams) -> None:
        self.args, self.params = args, params
        self.node = ros2_node.open_ros2_node(session, args)
        self.disparity = self.node.publisher(ros_perception.DISPARITY_IMAGE,
                                             args.disparity_topic, rz.Qos("best_effort", 1))
        self.tf = self.node.publisher(ros_perception.TF_MESSAGE, "/tf_static",
                                      rz.Qos("reliable", 1, "transient_local"))
        self.points = (None if args.points_topic is None else self.node.publisher(
            ros_perception.POINT_CLOUD2, args.points_topic, rz.Qos("best_effort", 1)))
        self.fallback = (None if args.height_m is None else ros_perception.Mounting(
            args.height_m, args.pitch_deg, args.mount_x_m, args.mount_y_m))
        self.mounting: ros_perception.Mounting | None = None
        self.without_camera = 0
        self._warm_up()
        self.bad_mounting = 0
        self._log = RateLimitedLog(log)

    @staticmethod
    def _warm_up() -> None:
        """rosbags generates each type's serializer on first use (tenths of a second):
        before the first frame, not during it."""
        tiny = np.ones((4, 4), np.uint8)
        ros_perception.encode_disparity_image(tiny, focal_px=1.0, baseline_m=1.0,
                                              max_disparity=2, window=1, stamp_ns=0)
        ros_perception.encode_point_cloud2(ros_perception.disparity_points(
            tiny, focal_px=1.0, baseline_m=1.0), 0)
        ros_perception.encode_tf_static(ros_perception.Mounting(1.0), 0)

    def _mounting(self, camera: object) -> ros_perception.Mounting | None:
        try:
            return ros_perception.mounting_of(camera, self.fallback)
        except ValueError as exc:
            self.bad_mounting += 1
            self._log.warning("mounting", "no /tf_static: %s", exc)
            return None

    def publish(self, disp: messages.Disparity) -> None:
        camera = disp.camera
        mounting = self._mounting(camera)
        if mounting is not None and mounting != self.mounting:
            self.tf.put(ros_perception.encode_tf_static(mounting, disp.stamp_ns))
            self.mounting = mounting
            log.info("/tf_static: %s", mounting)
        if camera is None:
            self.without_camera += 1
            self._log.warning("no_camera", "no DisparityImage for maps without a camera "
                                           "block (focal length, baseline): %d so far",
                              self.without_camera)
            return
        image = np.frombuffer(disp.data, np.uint8).reshape(disp.height, disp.width)
        self.disparity.put(ros_perception.encode_disparity_image(
            image, focal_px=camera.focal_px, baseline_m=camera.baseline_m,
            max_disparity=disp.max_disparity, window=self.params.window,
            stamp_ns=disp.stamp_ns))
        if self.points is not None:
            self.points.put(ros_perception.encode_point_cloud2(ros_perception.disparity_points(
                image, focal_px=camera.focal_px, baseline_m=camera.baseline_m),
                disp.stamp_ns))

    def describe(self) -> dict[str, object]:
        return {**self.node.describe(), "without_camera": self.without_camera,
                "mounting": None if self.mounting is None else asdict(self.mounting)}

    def close(self) -> None:
        self.node.close()


def warm_up(params: stereo.StereoParams, unknown: str = "paper", scale: float = 1.0) -> None:
    """Compile and allocate before declaring ourselves, so the first pair is full speed:
    a pair through the whole per-frame path, the blind-view check included (its
    half-resolution stereo has a window of its own, another kernel: compiled on the first
    pair, it took 5.7 s on a fresh install, and 3 of the demo's 60 frames were decided)."""
    stereo.warm_up(params)
    rng = np.random.default_rng(1)
    for w, h in WARM_SIZES:
        if w > params.max_disparity + params.window:
            img = rng.integers(0, 256, (h, w), dtype=np.uint8)
            pair = images.pair_from_images(img, img, robot="warmup", seq=0, stamp_ns=0)
            process_pair(pair, params, unknown=unknown, scale=scale)


class DisparityService:
    """The Zenoh shell around :func:`stereonav.common.logic.disparity.process_pair`."""

    def __init__(self, session: zenoh.Session, robot: str, params: stereo.StereoParams,
                 max_size: tuple[int, int], stop: threading.Event, *,
                 unknown: str = "paper", gate: RobotGate | None = None,
                 ros2: argparse.Namespace | None = None, scale: float = 1.0) -> None:
        self.session = session
        self.ros2_args = ros2
        self.ros: DisparityRos2 | None = None
        self.unknown = unknown
        self.scale = check_scale(scale)
        self.robot = robot
        self.params = params
        self.max_size = max_size
        self.stop = stop
        self.counters = Counters(SERVICE, robot)
        self.compute_ms = RecentTimes()
        self.publish_ms = RecentTimes()
        #: received (Zenoh's callback) -> handled here: the hand-over to the service loop,
        #: and the wait for the previous pair's stereo when pairs come faster than it
        self.wait_ms = RecentTimes()
        self.rejects = RateLimitedLog(log)
        self.shared = ShmPayloads()  # same-host subscribers map the map, no copy
        self.gate = gate
        self.status_params = {**asdict(params), "max_size": list(max_size), "unknown": unknown,
                              "scale": self.scale}
        if gate is not None:
            self.status_params.update(max_robots=gate.max_robots, forget_s=gate.forget_s,
                                      robots=sorted(gate.allow) if gate.allow else None)

    def run(self) -> None:
        if self.ros2_args is not None and self.ros2_args.ros2 is not None:
            self.ros = DisparityRos2(self.session, self.ros2_args, self.params)
        try:
            self._run()
        finally:
            if self.ros is not None:
                self.ros.close()

    def _extra(self) -> dict[str, object]:
        out: dict[str, object] = {"compute_ms": self.compute_ms.summary(),
                                  "publish_ms": self.publish_ms.summary(),
                                  "wait_ms": self.wait_ms.summary()}
        if self.ros is not None:
            out["ros2"] = self.ros.describe()
        return out

    def _run(self) -> None:
        limit = messages.pair_payload_limit(*self.max_size)
        with ServiceShell(self.session, SERVICE, self.robot, in_key=keys.pair_key,
                              out_key=keys.disparity_key,
                              encoding=zenoh_encoding(messages.DISPARITY),
                              counters=self.counters, params=self.status_params,
                              extra=self._extra,
                              gate=self.gate, max_payload=limit,
                              max_pending_bytes=2 * limit) as shell:
            shell.ready()
            log.info("disparity ready: %s -> %s (D=%d, window %d)",
                     keys.pair_key(self.robot), keys.disparity_key(self.robot),
                     self.params.max_disparity, self.params.window)
            shell.loop(self.stop, lambda robot, payload, recv_ns: self.handle(
                shell.pubs, robot, payload, recv_ns), tick=lambda: self.housekeeping(shell))

    def housekeeping(self, shell: ServiceShell) -> None:
        if self.gate is None:
            return
        for robot in self.gate.forget_silent():
            self.counters.forget(robot)
            shell.forget(robot)
            log.info("forgot robot %s (silent for %g s)", robot, self.gate.forget_s)

    def handle(self, pubs: Publishers, robot: str, payload: bytes, recv_ns: int) -> None:
        start_ns = time.time_ns()
        self.wait_ms.add((start_ns - recv_ns) / 1e6)
        try:
            pair = messages.decode_pair(payload, max_width=self.max_size[0],
                                        max_height=self.max_size[1])
            check_key_robot("pair", pair.robot, robot)
            disp = process_pair(pair, self.params, max_size=self.max_size,
                                unknown=self.unknown, scale=self.scale)
            # transit: capture stamp -> received here (meaningful with synchronised clocks)
            timings = {"transit": max(0.0, (recv_ns - pair.stamp_ns) / 1e6),
                       "wait": (start_ns - recv_ns) / 1e6, **disp.timings_ms}
            computed = time.perf_counter()
            out = messages.encode_disparity(replace(disp, timings_ms=timings))
        except MessageError as exc:
            self.counters.reject(exc, "pair", keys.pair_key(robot), self.rejects)
            return
        pubs.put(keys.disparity_key(robot), self.shared.wrap(out))
        # the map's message made and handed to Zenoh: the service's own part of its hop
        self.publish_ms.add((time.perf_counter() - computed) * 1e3)
        if self.ros is not None:
            self.ros.publish(disp)
        self.compute_ms.add(disp.timings_ms["total"])
        self.counters.on_processed()
        self.counters.on_published()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    bound_heap()
    return run_main(SERVICE, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    robot = check_robot(args.robot, allow_wildcard=True)
    try:
        check_scale(args.scale)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    params = stereo.StereoParams(max_disparity=args.max_disparity, window=args.window,
                                 truncation=args.truncation, log_sigma=args.log_sigma,
                                 enhance=not args.no_enhance, precision=args.precision)
    max_size = parse_size(args.max_size)
    robots = parse_robots(args.robots, robot)
    gate = RobotGate(args.max_robots, robots, args.forget_s)
    if args.ros2 is not None:
        ros2_node.check_ros2_output_arguments(
            args, ("disparity_topic",) + (("points_topic",) if args.points_topic else ()))
        if args.height_m is not None:
            try:
                ros_perception.Mounting(args.height_m, args.pitch_deg, args.mount_x_m,
                                        args.mount_y_m)
            except ValueError as exc:
                raise Ros2UsageError(f"--height-m/--pitch-deg/--mount-*: {exc}") from None
    conf = zenoh_config(args.mode, args.connect, args.listen, args.config,
                        max_message_bytes=max(DEFAULT_MAX_MESSAGE_BYTES,
                                              messages.pair_payload_limit(*max_size)))
    return run_session(
        conf, lambda session, stop: DisparityService(
            session, robot, params, max_size, stop, unknown=args.unknown, scale=args.scale,
            gate=gate if robot == keys.WILDCARD else None, ros2=args).run(),
        what=SERVICE, before_open=lambda: warm_up(params, args.unknown, args.scale))


if __name__ == "__main__":
    sys.exit(main())
