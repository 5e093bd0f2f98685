"""``stereonav drive``: directions in, velocity commands out at a fixed rate.

Input ``stereonav/<robot>/direction``; output every ``1 / --rate`` seconds (20 Hz):
``stereonav/<robot>/cmd_vel`` (CmdVel, msgpack, docs/messages.md) and, with ``--ros2``, a
ROS 2 ``geometry_msgs/msg/Twist`` (``TwistStamped`` with ``--stamped``):

- ``--ros2 rmw-zenoh``: on rmw_zenoh's key ``<domain>/<topic>/geometry_msgs::msg::dds_::
  Twist_/RIHS01_...`` with its attachment and the node and publisher liveliness tokens, so
  a ROS 2 node using rmw_zenoh receives it from the same Zenoh network (docs/ros2.md);
- ``--ros2 bridge``: the same CDR on ``<namespace>/<topic>`` for zenoh-bridge-ros2dds.

The velocity policy and smoother (common/logic/velocity.py): Nav2 bringup limits,
acceleration-limited like Nav2's velocity smoother; a stop, a stale (fail-safe) decision
or no direction for ``--timeout`` gives zero at the rate, at once; on exit one last zero.

Old data never steers, as in decide: a direction captured more than ``--max-age-ms`` ago
(by its ``stamp_ns`` against this machine's clock), stamped more than ``--max-skew-ms`` in
the future, or whose ``seq`` does not increase (a replay or a duplicate; a restarted
camera, seq 0 with new stamps, is accepted) is refused and counted by reason
(``stale_stamp``, ``future_stamp``, ``old_seq``): it is no input, so ``--timeout`` zeroes.
A direction taken steers only until it is ``--max-age-ms`` old by its stamp, then zero
(stale, "direction older than ... ms"), even within ``--timeout``.
A stop or stale direction only zeroes and is always taken.
Liveliness token ``stereonav/<robot>/alive/drive``; status queryable
``stereonav/<robot>/status/drive``.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import threading
import time
from typing import Any

import zenoh

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_robot,
    zenoh_config,
    zenoh_encoding,
)
from stereonav.common.bus.session import run_session, undeclare_all
from stereonav.common.bus.status import declare_alive, declare_status
from stereonav.common.calibration.calibrate import check_mounting
from stereonav.common.logic.counters import Counters
from stereonav.common.logic.disparity import check_key_robot
from stereonav.common.logic.drive import DEFAULT_MAX_AGE_MS, DriveLoop
from stereonav.common.logic.freshness import DEFAULT_MAX_SKEW_MS, Freshness
from stereonav.common.logic.stats import RateLimitedLog
from stereonav.common.logic.velocity import VelocityError, VelocityParams
from stereonav.common.planning.errors import PlanningError
from stereonav.common.planning.monitor import RIG_BASELINE_M, MonitorParams, nearest_free_m
from stereonav.common.ros2 import cdr
from stereonav.common.ros2 import node as ros2_node
from stereonav.common.ros2 import rmw_zenoh as rz
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.wire import keys, messages
from stereonav.common.wire.messages import CmdVel, MessageError

log = logging.getLogger(__name__)

SERVICE = "drive"
#: (flag, VelocityParams field, help)
VELOCITY_FLAGS = (
    ("--max-linear", "max_linear_mps", "largest forward speed, m/s"),
    ("--min-linear", "min_linear_mps", "largest reverse speed, m/s (<= 0)"),
    ("--max-angular", "max_angular_radps", "largest yaw rate, rad/s"),
    ("--max-accel", "max_accel_mps2", "linear acceleration limit, m/s^2"),
    ("--max-decel", "max_decel_mps2", "linear deceleration limit, m/s^2 (a magnitude)"),
    ("--max-accel-angular", "max_accel_radps2", "angular acceleration limit, rad/s^2"),
    ("--max-decel-angular", "max_decel_radps2", "angular deceleration limit, rad/s^2"),
    ("--rate", "rate_hz", "output rate, Hz"),
    ("--timeout", "timeout_s", "zero when no direction arrived for this long, s"),
    ("--forward-speed", "forward_mps", "speed of forward/left/right decisions, m/s"),
    ("--backward-speed", "backward_mps", "reverse speed of backward decisions, m/s"),
    ("--turn-gain", "turn_gain_per_s", "yaw rate per radian of steering angle, 1/s"),
    ("--turn-slowdown", "turn_slowdown", "fraction of the speed taken off at a full turn"),
    ("--full-turn-deg", "full_turn_deg", "steering angle counted as a full turn, degrees"),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav drive",
        description="Service: directions in (stereonav/<robot>/direction), velocity "
                    "commands out at a fixed rate (stereonav/<robot>/cmd_vel, and a ROS 2 "
                    "Twist with --ros2).")
    defaults = VelocityParams()
    group = parser.add_argument_group("velocity (defaults: Nav2 bringup)")
    for flag, name, text in VELOCITY_FLAGS:
        group.add_argument(flag, dest=name, type=float, default=getattr(defaults, name),
                           metavar="X", help=f"{text} (default %(default)g)")
    group.add_argument("--soft-stop", action="store_true",
                       help="decelerate to a stop at the limits instead of zero at once "
                            "(the default zeroes at once, like Nav2's collision monitor)")
    group = parser.add_argument_group("old data never steers (as in decide)")
    group.add_argument("--max-age-ms", type=float, default=DEFAULT_MAX_AGE_MS, metavar="MS",
                       help="refuse a direction captured longer than MS ago, and stop steering "
                            "on a taken one once it is that old, by its stamp_ns "
                            "against this clock (default %(default)g, the age decide allows "
                            "its map); the camera's and this machine's clocks must be "
                            "synchronised (chrony/NTP). A refused direction is no input: "
                            "--timeout zeroes")
    group.add_argument("--max-skew-ms", type=float, default=DEFAULT_MAX_SKEW_MS, metavar="MS",
                       help="refuse a direction stamped more than MS in the future (clock "
                            "skew allowed; default %(default)g)")
    group = parser.add_argument_group("safety monitor and odometry (docs/planner.md)")
    group.add_argument("--monitor", action="store_true",
                       help="judge every command on the latest fresh scan "
                            "(stereonav/<robot>/scan, e.g. decide --publish-scan) and the "
                            "points remembered from recent ones: stop and slowdown zones "
                            "around the footprint, no fresh scan -> zero; counted in status")
    mdef = MonitorParams()
    group.add_argument("--radius", type=float, default=mdef.radius_m, metavar="M",
                       help="the robot's footprint, a disc (default %(default)g m)")
    group.add_argument("--stop-zone", type=float, default=mdef.stop_m, metavar="M",
                       help="stop when an obstacle comes within M of the footprint on the "
                            "commanded arc (default %(default)g)")
    group.add_argument("--slow-zone", type=float, default=mdef.slow_m, metavar="M",
                       help="slow down within M (default %(default)g)")
    group.add_argument("--slow-ratio", type=float, default=mdef.slow_ratio, metavar="F",
                       help="speed factor in the slowdown zone (default %(default)g)")
    group.add_argument("--mount-x-m", type=float, default=None, metavar="X",
                       help="where the camera the scans are of sits in base_link, forward "
                            "(metres): the monitor places each scan from there (default: "
                            "each scan's camera block, as the camera's --mount-x-m or "
                            "calibration gave it; 0 when a scan has none)")
    group.add_argument("--mount-y-m", type=float, default=None, metavar="Y",
                       help="the same, left (the left camera's: a rig centred on the robot "
                            "is at half its baseline)")
    group.add_argument("--focal-px", type=float, default=None, metavar="PX",
                       help="the scans' stereo rig: focal length of the left camera (default: "
                            "each scan's camera block; for scans without one, "
                            f"{mdef.focal_px:g}, the simulator's)")
    group.add_argument("--baseline-m", type=float, default=None, metavar="M",
                       help=f"... its baseline (default: the scans'; else {RIG_BASELINE_M:g})")
    group.add_argument("--max-disparity", type=float, default=None, metavar="D",
                       help="... the disparity service's --max-disparity (default: the "
                            f"scans'; else {mdef.max_disparity_px:g}): with the two above, "
                            "where the stereo can see free space (from 1.06 focal x baseline "
                            "/ D out, farther in the left band: docs/planner.md section 2). "
                            "Give all three or none")
    group.add_argument("--publish-odom", action="store_true",
                       help="publish the odometry integrated from the commands sent on "
                            "stereonav/<robot>/odom (when the base gives nothing better)")
    group = parser.add_argument_group("ROS 2 output")
    group.add_argument("--ros2", choices=ros2_node.MODES, default=None,
                       help="also publish a ROS 2 Twist: rmw-zenoh (ROS 2 nodes with "
                            "rmw_zenoh on this Zenoh network) or bridge (zenoh-bridge-ros2dds)")
    group.add_argument("--topic", default="cmd_vel",
                       help="ROS 2 topic; relative names go under --namespace (default "
                            "cmd_vel: /cmd_vel, or /NS/cmd_vel; with Nav2 use cmd_vel_nav to "
                            "stay behind its velocity smoother and collision monitor)")
    group.add_argument("--domain", type=int, default=0, metavar="N",
                       help="ROS_DOMAIN_ID (default 0)")
    group.add_argument("--namespace", default="", metavar="NS",
                       help="ROS 2 namespace of the node (relative topics go under it)")
    group.add_argument("--node-name", default="stereonav_drive", metavar="NAME",
                       help="ROS 2 node name (default %(default)s)")
    group.add_argument("--stamped", action="store_true",
                       help="publish geometry_msgs/msg/TwistStamped (Jazzy's Nav2 default "
                            "with enable_stamped_cmd_vel)")
    group.add_argument("--frame-id", default="base_link",
                       help="frame_id of --stamped messages (default %(default)s)")
    group.add_argument("--reliability", choices=tuple(rz.RELIABILITIES), default="reliable",
                       help="QoS reliability (default %(default)s)")
    group.add_argument("--depth", type=int, default=10, help="QoS history depth (default 10)")
    group.add_argument("--attachment", choices=rz.ATTACHMENT_FORMATS, default=rz.POSITIONAL,
                       help="rmw_zenoh attachment format: positional (current releases, the "
                            "default) or labelled (older ones)")
    add_zenoh_arguments(parser)
    return parser


def velocity_params(args: argparse.Namespace) -> VelocityParams:
    values = {name: getattr(args, name) for _, name, _ in VELOCITY_FLAGS}
    try:
        return VelocityParams(**values, hard_stop=not args.soft_stop)
    except VelocityError as exc:
        text = str(exc)
        for flag, name, _ in VELOCITY_FLAGS:
            text = text.replace(name, flag)
        raise VelocityError(text) from None


class DriveService:
    """The Zenoh shell around :class:`stereonav.common.logic.drive.DriveLoop`."""

    def __init__(self, session: zenoh.Session, robot: str, params: VelocityParams,
                 args: argparse.Namespace, stop: threading.Event) -> None:
        self.session, self.robot, self.params, self.args, self.stop = (
            session, robot, params, args, stop)
        self.loop = DriveLoop(robot, params, max_age_ms=args.max_age_ms,
                              max_skew_ms=args.max_skew_ms, monitor=monitor_params(args),
                              scan_mount_m=scan_mount(args),
                              scan_rig=not rig_from_flags(args))
        self.counters = Counters(SERVICE, robot)
        self.rejects = RateLimitedLog(log)
        self.ros: ros2_node.Ros2Publisher | None = None
        self.rtype = cdr.TWIST_STAMPED if args.stamped else cdr.TWIST
        self.late = 0
        self.odom_pub: zenoh.Publisher | None = None
        self.status_params: dict[str, Any] = {**params.as_dict(), "ros2": args.ros2,
                                              "stamped": args.stamped,
                                              "max_age_ms": args.max_age_ms,
                                              "max_skew_ms": args.max_skew_ms,
                                              "monitor": args.monitor,
                                              "scan_mount_m": _listed(scan_mount(args)),
                                              "scan_rig": "flags" if rig_from_flags(args)
                                              else "scans",
                                              "publish_odom": args.publish_odom}

    def _extra(self) -> dict[str, Any]:
        last = self.loop.last
        return {"command": None if last is None else messages.to_jsonable(last),
                "zeros_sent": self.loop.zeros, "late_ticks": self.late,
                "monitor": (None if self.loop.monitor is None
                            else dict(self.loop.monitor.counts)),
                "scans_without_rig": self.loop.scans_without_rig,
                "ros2": None if self.ros is None else self.ros.describe()}

    def on_sample(self, sample: zenoh.Sample) -> None:
        self.counters.on_received(self.robot)
        try:
            direction = messages.decode_direction(sample.payload.to_bytes())
            check_key_robot("direction", direction.robot, self.robot)
            self.loop.on_direction(direction, time.monotonic(), time.time_ns())
        except MessageError as exc:
            self.counters.reject(exc, "direction", str(sample.key_expr), self.rejects)
            return
        self.counters.on_processed()

    def on_scan(self, sample: zenoh.Sample) -> None:
        try:
            scan = messages.decode_scan(sample.payload.to_bytes())
            check_key_robot("scan", scan.robot, self.robot)
            before = self.loop.scans_without_rig
            self.loop.on_scan(scan, time.time_ns())
            if before == 0 and self.loop.scans_without_rig:
                log.warning("the scans carry no camera block (an older decide?): the monitor "
                            "places them at 0, 0 and assumes the simulator's rig unless "
                            "--mount-x-m/--mount-y-m and --focal-px/--baseline-m/"
                            "--max-disparity say yours")
        except MessageError as exc:
            self.counters.reject(exc, "scan", str(sample.key_expr), self.rejects)

    def publish(self, pub: zenoh.Publisher, cmd: CmdVel) -> None:
        pub.put(messages.encode_cmd_vel(cmd))
        if self.ros is not None:
            if self.args.stamped:
                payload = cdr.encode_twist_stamped(cmd.linear_x_mps, cmd.angular_z_radps,
                                                   cmd.stamp_ns, self.args.frame_id)
            else:
                payload = cdr.encode_twist(cmd.linear_x_mps, cmd.angular_z_radps)
            self.ros.put(payload)
        self.counters.on_published()

    def run(self) -> None:
        owned: list[Any] = [declare_status(self.session, keys.status_key(self.robot, SERVICE),
                                           self.counters, self.status_params,
                                           extra=self._extra)]
        try:
            pub = self.session.declare_publisher(
                keys.cmd_vel_key(self.robot), encoding=zenoh_encoding(messages.CMD_VEL),
                express=True, congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.INTERACTIVE_HIGH)
            owned.append(pub)
            if self.args.ros2 is not None:
                self.ros = ros2_node.Ros2Publisher(
                    self.session, self.rtype, mode=self.args.ros2, topic=self.args.topic,
                    domain=self.args.domain, namespace=self.args.namespace or "/",
                    node_name=self.args.node_name,
                    qos=rz.Qos(self.args.reliability, self.args.depth),
                    attachment_format=self.args.attachment)
                owned.append(self.ros)
            owned.append(self.session.declare_subscriber(keys.direction_key(self.robot),
                                                         self.on_sample))
            if self.loop.monitor is not None:
                owned.append(self.session.declare_subscriber(keys.scan_key(self.robot),
                                                             self.on_scan))
            if self.args.publish_odom:
                self.odom_pub = self.session.declare_publisher(
                    keys.odom_key(self.robot), encoding=zenoh_encoding(messages.ODOM),
                    express=True)
                owned.append(self.odom_pub)
            owned.append(declare_alive(self.session, self.robot, SERVICE))
            log.info("drive ready: %s -> %s%s at %g Hz", keys.direction_key(self.robot),
                     keys.cmd_vel_key(self.robot),
                     f" and ROS 2 {self.rtype.ros_name} on {self.ros.key}" if self.ros else "",
                     self.params.rate_hz)
            try:
                self._ticks(pub)
            finally:   # whatever ends the loop (signal, exception, lost session): zero last
                self.final_zero(pub)
        finally:
            undeclare_all(*reversed(owned))

    def final_zero(self, pub: zenoh.Publisher) -> None:
        """The last command: zero, also when the loop ended by an exception (logged, and
        re-raised by the caller); a failure to send it is one line, never a traceback."""
        cmd = self.loop.final(time.time_ns())
        sent = True
        for what, send in (("cmd_vel", lambda: pub.put(messages.encode_cmd_vel(cmd))),
                           ("ROS 2 Twist", self._ros_zero)):
            try:        # each on its own: a failed one must not keep the other's zero back
                send()
            except Exception as exc:  # noqa: BLE001 - the session may be gone: say so, go on
                sent = False
                log.error("could not send the last zero on %s: %s", what, exc)
        if sent:
            self.counters.on_published()
            log.info("drive done: %d commands, the last one zero", self.loop.seq)

    def _ros_zero(self) -> None:
        if self.ros is None:
            return
        if self.args.stamped:
            self.ros.put(cdr.encode_twist_stamped(0.0, 0.0, time.time_ns(), self.args.frame_id))
        else:
            self.ros.put(cdr.encode_twist(0.0, 0.0))

    def _ticks(self, pub: zenoh.Publisher) -> None:
        """One command per period on a fixed grid (a late tick is counted, not repeated)."""
        period = self.params.period_s
        halted = True
        next_t = time.monotonic()
        while not self.stop.is_set():
            now = time.monotonic()
            cmd = self.loop.tick(now, time.time_ns())
            self.publish(pub, cmd)
            if self.odom_pub is not None and self.loop.odometry is not None:
                self.odom_pub.put(messages.encode_odom(self.loop.odometry))
            if cmd.stale and not halted:
                log.warning("zero velocity: %s", cmd.reason)
            halted = cmd.stale
            next_t += period
            if next_t < now:
                self.late += 1
                next_t = now + period
            self.stop.wait(max(0.0, next_t - time.monotonic()))


def monitor_params(args: argparse.Namespace) -> MonitorParams | None:
    """The monitor's zones from the flags (None without --monitor)."""
    if not args.monitor:
        return None
    try:
        rig = (args.focal_px, args.baseline_m, args.max_disparity)
        flags = ("--focal-px", "--baseline-m", "--max-disparity")
        if any(v is not None for v in rig) and any(v is None for v in rig):
            raise PlanningError("give --focal-px, --baseline-m and --max-disparity together "
                                "(or none: each scan's own rig)")
        for value, flag in zip(rig, flags, strict=True):
            if value is not None and not (math.isfinite(value) and value > 0):
                raise PlanningError(f"{flag} must be > 0, got {value:g}")
        defaults = MonitorParams()
        focal, baseline, max_disparity = (rig if rig_from_flags(args) else (
            defaults.focal_px, RIG_BASELINE_M, defaults.max_disparity_px))
        return MonitorParams(radius_m=args.radius, stop_m=args.stop_zone,
                             slow_m=args.slow_zone, slow_ratio=args.slow_ratio,
                             max_age_s=args.max_age_ms / 1e3, focal_px=focal,
                             max_disparity_px=max_disparity,
                             min_free_m=nearest_free_m(focal, baseline, max_disparity))
    except PlanningError as exc:
        text = str(exc)
        for name, flag in (("radius_m", "--radius"), ("stop_m", "--stop-zone"),
                           ("slow_m", "--slow-zone"), ("slow_ratio", "--slow-ratio")):
            text = text.replace(f"monitor {name}", flag).replace(name, flag)
        raise PlanningError(text) from None


def _listed(mount: tuple[float, float] | None) -> list[float] | str:
    return "scans" if mount is None else list(mount)


def rig_from_flags(args: argparse.Namespace) -> bool:
    """True when --focal-px/--baseline-m/--max-disparity say the scans' stereo rig (else
    each scan's camera block and max disparity do)."""
    return args.focal_px is not None


def scan_mount(args: argparse.Namespace) -> tuple[float, float] | None:
    """(x, y) of the scans' camera in base_link from the flags, within the mounting bounds
    a calibration file's are held to (CalibrationError naming the flag); None without
    either flag: each scan's camera block says."""
    if args.mount_x_m is None and args.mount_y_m is None:
        return None
    checked = check_mounting({"mount_x_m": args.mount_x_m or 0.0,
                              "mount_y_m": args.mount_y_m or 0.0}, "--mount-x-m/--mount-y-m")
    return checked["mount_x_m"], checked["mount_y_m"]


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main(SERVICE, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    robot = check_robot(args.robot)
    params = velocity_params(args)
    monitor_params(args)                                # the zones' checks, before Zenoh
    scan_mount(args)
    Freshness(args.max_age_ms, args.max_skew_ms)       # the flags' checks, before Zenoh
    rz.domain_id(args.domain)
    rz.Qos(args.reliability, args.depth)
    if args.ros2 == ros2_node.RMW_ZENOH:
        rz.node_name(args.node_name)
    rz.qualified_topic(args.topic, args.namespace or "/")
    conf = zenoh_config(args.mode, args.connect, args.listen, args.config)
    if args.ros2 is not None:
        cdr.typestore()   # the ros2 extra; the ROS types built before the first period
    return run_session(conf, lambda session, stop: DriveService(
        session, robot, params, args, stop).run(), what=SERVICE)


if __name__ == "__main__":
    sys.exit(main())
