"""``stereonav decide``: disparity maps in, directions out, with a fail-safe stop.

Input ``stereonav/<robot>/disparity`` (freshest map per robot); output
``stereonav/<robot>/direction``: the fuzzy decision on the map's three-window
traversability, with the pair's seq and stamp_ns and ``latency_ms`` = now - stamp_ns.

Fail-safe: when no disparity has arrived for ``--stale-ms`` (default 500) the robot gets
``action: stop, stale: true`` with a ``reason``, 20 times a second, until input resumes;
and at once when the liveliness token of a disparity service instance serving it
(``stereonav/<robot>/alive/disparity/<instance>``, or a ``*`` token of a many-robot
service) disappears, whatever other tokens remain. With a fixed ``--robot`` the stop
starts ``--stale-ms`` after startup if nothing ever arrives; with ``--robot '*'`` every
robot seen is watched on its own.

Old data never steers: a map captured more than ``--max-age-ms`` ago (by its
``stamp_ns`` against this machine's clock), stamped more than ``--max-skew-ms`` in the
future, or whose ``seq`` does not increase (a replay or a duplicate; a restarted camera,
seq 0 with new stamps, is accepted) is refused and counted; the fail-safe goes on.

Many robots (``--robot '*'``): at most ``--max-robots`` at a time (``--robots r1,r2``
only those, each watched from the start); a robot silent for ``--forget-s`` after its
stops began is forgotten.

``--ros2 rmw-zenoh`` (or ``bridge``, one robot): the scan of each map as a ROS 2
``sensor_msgs/msg/LaserScan`` on ``--scan-topic`` (default ``scan``), the maps' mounting on
``/tf_static``, and with ``--planner footprint`` ``nav_msgs/msg/Odometry`` from
``--odom-topic`` (default ``odom``) as its odometry (docs/ros2.md section 4).
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from collections.abc import Callable

import numpy as np
import zenoh

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_robot,
    zenoh_config,
    zenoh_encoding,
)
from stereonav.common.bus.session import run_session
from stereonav.common.bus.shell import Publishers, ServiceShell
from stereonav.common.logic.counters import Counters
from stereonav.common.logic.decide import (
    PLANNERS,
    RULE_BASES,
    DecideParams,
    FootprintDecider,
    OdometryInput,
    ScanSettings,
    decide_from_disparity,
    is_blind,
    parse_goal,
    scan_of,
    scan_to_message,
    stop_direction,
)
from stereonav.common.logic.disparity import check_key_robot
from stereonav.common.logic.errors import PipelineError
from stereonav.common.logic.failsafe import DEFAULT_STALE_MS, FailSafe
from stereonav.common.logic.freshness import DEFAULT_MAX_SKEW_MS
from stereonav.common.logic.slots import (
    DEFAULT_FORGET_S,
    DEFAULT_MAX_ROBOTS,
    RobotGate,
    parse_robots,
)
from stereonav.common.logic.stats import RateLimitedLog, RecentTimes
from stereonav.common.method import blindness, fuzzy, traversability
from stereonav.common.ros2 import node as ros2_node
from stereonav.common.runtime.process import bound_heap, parse_size, run_main, setup_logging
from stereonav.common.wire import images, keys, messages
from stereonav.common.wire.errors import KeyExprError, MessageError

log = logging.getLogger(__name__)

SERVICE = "decide"
UPSTREAM = "disparity"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav decide",
        description="Service: disparity maps in (stereonav/<robot>/disparity), directions "
                    "out (stereonav/<robot>/direction), stop when the input goes stale.")
    group = parser.add_argument_group("traversability and fuzzy decision")
    group.add_argument("--threshold", type=float, metavar="T",
                       help="near threshold on the 8-bit disparity image (default 120)")
    group.add_argument("--threshold-px", type=float, metavar="PX",
                       help="near threshold in disparity pixels instead")
    group.add_argument("--near-m", type=float, metavar="M",
                       help="near = closer than M metres (needs the camera block of the "
                            "messages, or --focal-px and --baseline-m)")
    group.add_argument("--focal-px", type=float, metavar="F",
                       help="focal length in pixels, when the messages carry no camera")
    group.add_argument("--baseline-m", type=float, metavar="B",
                       help="stereo baseline in metres, when the messages carry no camera")
    group.add_argument("--border", type=int, default=traversability.DEFAULT_BORDER,
                       metavar="PX",
                       help="frame excluded on every side of the map (default %(default)s)")
    group.add_argument("--backward-threshold", type=float,
                       default=fuzzy.DEFAULT_SYSTEM.backward_threshold, metavar="X",
                       help="move backwards when the indicator exceeds X (default "
                            "%(default)s)")
    group.add_argument("--rules", choices=tuple(RULE_BASES), default="paper",
                       help="rule base: the paper's four rules; safer: those plus a rule "
                            "steering left when only the centre is blocked; sides: safer "
                            "plus left blocked alone -> right, right alone -> left "
                            "(default paper)")
    group = parser.add_argument_group("planner (docs/planner.md)")
    group.add_argument("--planner", choices=PLANNERS, default="paper",
                       help="paper: the published fuzzy rules on the three windows (the "
                            "default, unchanged); footprint: a scan from each map, odometry "
                            "from stereonav/<robot>/odom, a grid with memory, VFH+ and a "
                            "search; its Direction carries linear_mps and angular_radps")
    group.add_argument("--goal", metavar="X,Y",
                       help="footprint: drive to this point of the odometry frame (metres); "
                            "default: keep the heading the robot started with")
    group.add_argument("--follow", action="store_true",
                       help="footprint: follow the search's path (pure pursuit, commitment "
                            "to a way round, the goal any way 3.5 m from the start; "
                            "planning/follow.py) instead of steering by VFH+ (opt-in)")
    group.add_argument("--publish-scan", action="store_true",
                       help="paper: also publish the scan of each map on "
                            "stereonav/<robot>/scan (for drive --monitor); footprint always does")
    group.add_argument("--camera-height-m", type=float, metavar="M",
                       help="the camera's height when the maps' camera block has no mounting")
    group.add_argument("--camera-pitch-deg", type=float, default=0.0, metavar="DEG",
                       help="its downward tilt then (default 0)")
    group = parser.add_argument_group("blind view: stop (reason 'blind'); 0 switches a check off")
    group.add_argument("--blind-texture-pct", type=float,
                       default=blindness.DEFAULT_MIN_TEXTURED_PCT, metavar="P",
                       help="stop when a window has fewer textured pixels than P %% "
                            "(default %(default)g)")
    group.add_argument("--blind-correlation", type=float,
                       default=blindness.DEFAULT_MIN_CORRELATION, metavar="R",
                       help="stop when a window's adjacent pixels correlate less than R: "
                            "noise, not an image (default %(default)g)")
    group.add_argument("--blind-confident-pct", type=float,
                       default=blindness.DEFAULT_MIN_CONFIDENT_PCT, metavar="P",
                       help="stop when fewer than P %% of the windows' pixels pass the "
                            "left-right check (default %(default)g)")
    ros2_node.add_ros2_output_arguments(
        parser, "stereonav_decide",
        {"--scan-topic": ("scan", "sensor_msgs/msg/LaserScan: the scan decide plans on"),
         "--odom-topic": ("odom", "nav_msgs/msg/Odometry taken in for --planner footprint")})
    group = parser.add_argument_group("fail-safe")
    group.add_argument("--stale-ms", type=float, default=DEFAULT_STALE_MS,
                       metavar="MS", help="say stop when no disparity arrived for MS "
                                          "(default %(default)g)")
    group.add_argument("--max-age-ms", type=float, metavar="MS",
                       help="refuse a map captured longer than MS ago, by its stamp_ns "
                            "against this clock (default: --stale-ms); the camera's and "
                            "this machine's clocks must be synchronised (chrony/NTP)")
    group.add_argument("--max-skew-ms", type=float, default=DEFAULT_MAX_SKEW_MS, metavar="MS",
                       help="refuse a map stamped more than MS in the future (clock skew "
                            "allowed; default %(default)g)")
    group = parser.add_argument_group("many robots (--robot '*')")
    group.add_argument("--max-robots", type=int, default=DEFAULT_MAX_ROBOTS, metavar="N",
                       help="serve at most N robots at a time; maps of more are refused "
                            "and counted (default %(default)s)")
    group.add_argument("--robots", metavar="R1,R2",
                       help="serve only these robots, each watched (stop) from the start")
    group.add_argument("--forget-s", type=float, default=DEFAULT_FORGET_S, metavar="S",
                       help="forget a robot S seconds after its stops began (it stays "
                            "silent), freeing its place (default %(default)g)")
    parser.add_argument("--max-size",
                        default=f"{messages.DEFAULT_MAX_WIDTH}x{messages.DEFAULT_MAX_HEIGHT}",
                        metavar="WxH", help="reject larger maps (default %(default)s)")
    add_zenoh_arguments(parser, allow_wildcard_robot=True)
    return parser


class UpstreamWatch:
    """Watches the liveliness tokens of disparity service instances
    (``stereonav/<robot>/alive/disparity/<instance>``; a ``*`` robot covers every robot).

    When one goes away, the robots it served are told to stop at once, whatever other
    tokens remain: a second process holding a token cannot mask the death of the one that
    served the maps. The stop lasts until a map received after the loss arrives (another
    live instance's next map ends it within a frame)."""

    def __init__(self, failsafe: FailSafe, on_change: Callable[[], None],
                 max_tokens: int = 4 * DEFAULT_MAX_ROBOTS) -> None:
        self.failsafe = failsafe
        self.on_change = on_change
        self.max_tokens = max_tokens
        self.alive: set[str] = set()
        self._lock = threading.Lock()

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            robot = keys.robot_of(key, allow_wildcard=True)
            keys.service_of(key)
        except KeyExprError:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                if len(self.alive) < self.max_tokens:
                    self.alive.add(key)
                log.info("disparity service up: %s", key)
                return
            self.alive.discard(key)
        affected = self.failsafe.lost(None if robot == keys.WILDCARD else [robot],
                                      "disparity service lost (liveliness)")
        log.warning("disparity service gone (%s): stop for %s", key,
                    ", ".join(affected) or "no robot yet")
        if affected:
            self.on_change()


def warm_up(params: DecideParams) -> None:
    """Run one decision on a blank map, so the first real one is full speed."""
    disp = images.disparity_from_array(np.zeros((240, 320), np.uint8), robot="warmup",
                                         seq=0, stamp_ns=0, max_disparity=64)
    try:
        decide_from_disparity(disp, params)
    except MessageError as exc:  # e.g. --near-m without a camera: real maps may carry one
        log.debug("warm-up decision skipped: %s", exc)


class DecideService:
    """The Zenoh shell around :func:`stereonav.common.logic.decide.decide_from_disparity`."""

    def __init__(self, session: zenoh.Session, robot: str, params: DecideParams,
                 stale_ms: float, max_size: tuple[int, int], stop: threading.Event, *,
                 max_age_ms: float | None = None, max_skew_ms: float = DEFAULT_MAX_SKEW_MS,
                 max_robots: int = DEFAULT_MAX_ROBOTS, robots: frozenset[str] | None = None,
                 forget_s: float = DEFAULT_FORGET_S, planner: str = "paper",
                 goal: tuple[float, float] | None = None, follow: bool = False,
                 publish_scan: bool = False,
                 scan_settings: ScanSettings | None = None,
                 ros2: argparse.Namespace | None = None) -> None:
        self.session = session
        self.ros2_args = ros2 if ros2 is not None and ros2.ros2 is not None else None
        self.ros: ros2_node.DecideRos2 | None = None
        self.planner = planner
        self.scan_settings = scan_settings = scan_settings or ScanSettings()
        self.publish_scan = publish_scan or planner == "footprint"
        self.footprint: FootprintDecider | None = None
        self.odometry: OdometryInput | None = None
        if planner == "footprint":
            from stereonav.common.planning.follow import FollowParams
            from stereonav.common.planning.footprint import FootprintParams

            self.footprint = FootprintDecider(
                FootprintParams(goal=goal, follow=FollowParams() if follow else None),
                scan_settings, params)
            self.odometry = OdometryInput(robot, stale_ms if max_age_ms is None else max_age_ms,
                                          max_skew_ms)
        self.scan_pub: zenoh.Publisher | None = None
        self.robot = robot
        self.params = params
        self.system = params.system()
        self.max_size = max_size
        self.stop = stop
        self.counters = Counters(SERVICE, robot)
        self.failsafe = FailSafe(stale_ms, max_age_ms=max_age_ms, max_skew_ms=max_skew_ms,
                                 forget_s=forget_s)
        watched = frozenset([robot]) if robot != keys.WILDCARD else (robots or frozenset())
        for name in watched:
            self.failsafe.watch(name)
        # a robot's place is held while it sends anything, for its stale time plus forget_s
        self.gate = None if robot != keys.WILDCARD else RobotGate(
            max_robots, robots, forget_s + stale_ms / 1e3, keep=watched)
        self._housekept = time.monotonic()
        self.compute_ms = RecentTimes()
        #: received (Zenoh's callback) -> handled here: the hand-over to the service loop
        self.wait_ms = RecentTimes()
        self.rejects = RateLimitedLog(log)
        self.stops_sent = 0
        #: robot -> stops sent in its current stale episode (the first one is logged)
        self.episodes: dict[str, int] = {}
        #: robot -> blind stops sent (status ``blind_stops``); robots blind now
        self.blind_stops: dict[str, int] = {}
        self.blind_now: set[str] = set()
        self.status_params = {
            **params.as_dict(), "stale_ms": stale_ms,
            "max_age_ms": stale_ms if max_age_ms is None else max_age_ms,
            "max_skew_ms": max_skew_ms, "max_size": list(max_size),
            "max_robots": max_robots, "robots": sorted(robots) if robots else None,
            "forget_s": forget_s, "planner": planner, "goal": list(goal) if goal else None,
            "publish_scan": self.publish_scan}

    def _extra(self) -> dict[str, object]:
        return {"compute_ms": self.compute_ms.summary(), "wait_ms": self.wait_ms.summary(),
                "stale": self.failsafe.stale_robots(),
                "stops_sent": self.stops_sent, "blind": sorted(self.blind_now),
                "blind_stops": dict(self.blind_stops)}

    def on_odom(self, sample: zenoh.Sample) -> None:
        assert self.odometry is not None
        try:
            self.odometry.take(sample.payload.to_bytes(), time.time_ns())
        except MessageError as exc:
            self.counters.reject(exc, "odometry", keys.odom_key(self.robot), self.rejects)

    def take_ros_odometry(self, payload: bytes, now_ns: int) -> None:
        """An odometry from ROS 2 /odom (already a stereonav Odometry message)."""
        assert self.odometry is not None and self.ros2_args is not None
        try:
            self.odometry.take(payload, now_ns)
        except MessageError as exc:
            self.counters.reject(exc, "odometry", self.ros2_args.odom_topic, self.rejects)

    def _ros_scan(self, disp: messages.Disparity) -> messages.Scan | None:
        """The paper planner's map as a scan for ROS 2 only: a map that gives none (no
        mounting) still gets its decision, and is logged once a second."""
        try:
            scan = scan_of(disp, self.scan_settings, self.params)
        except MessageError as exc:
            self.rejects.warning("ros2_scan", "no /scan for this map: %s", exc)
            return None
        return scan_to_message(scan, disp, self.scan_settings, self.params)

    def run(self) -> None:
        # decisions (and stops) are small and urgent: ahead of the image traffic
        with ServiceShell(self.session, SERVICE, self.robot, in_key=keys.disparity_key,
                              out_key=keys.direction_key,
                              encoding=zenoh_encoding(messages.DIRECTION),
                              counters=self.counters, params=self.status_params,
                              extra=self._extra, priority=zenoh.Priority.INTERACTIVE_HIGH,
                              gate=self.gate,
                              max_payload=messages.disparity_payload_limit(*self.max_size),
                              ) as shell:
            watch = UpstreamWatch(self.failsafe, shell.sub.slots.wake)
            shell.own(self.session.liveliness().declare_subscriber(
                keys.alive_pattern(self.robot, UPSTREAM), watch.on_sample, history=True))
            if self.publish_scan:
                self.scan_pub = shell.own(self.session.declare_publisher(
                    keys.scan_key(self.robot), encoding=zenoh_encoding(messages.SCAN),
                    express=True))
            if self.odometry is not None:
                shell.own(self.session.declare_subscriber(keys.odom_key(self.robot),
                                                          self.on_odom))
            if self.ros2_args is not None:
                self.ros = shell.own(ros2_node.DecideRos2(
                    self.session, self.ros2_args, self.robot,
                    take_odometry=self.take_ros_odometry if self.odometry else None))
            if self.footprint is not None:    # ready means warm: the first map on time
                self.footprint.warm_up()
            shell.ready()
            log.info("decide ready: %s -> %s (stale after %g ms)",
                     keys.disparity_key(self.robot), keys.direction_key(self.robot),
                     self.failsafe.stale_s * 1e3)

            def tick() -> None:
                for robot, reason, seq, stamp_ns in self.failsafe.due():
                    self.publish_stop(shell.pubs, robot, reason, seq, stamp_ns)
                self.housekeeping(shell)

            shell.loop(self.stop, lambda robot, payload, recv_ns: self.handle(
                shell.pubs, robot, payload, recv_ns), tick=tick,
                timeout=lambda: min(0.1, self.failsafe.next_due_in()))

    def housekeeping(self, shell: ServiceShell | None = None) -> list[str]:
        """Once a second: forget the robots silent long enough (their fail-safe state,
        place, publisher and counters); returns them."""
        now = time.monotonic()
        if now - self._housekept < 1.0:
            return []
        self._housekept = now
        gone = set(self.failsafe.forget_silent())
        if self.gate is not None:
            gone.update(self.gate.forget_silent())
        for robot in sorted(gone):
            self.failsafe.forget(robot)
            if self.gate is not None:
                self.gate.forget(robot)
            self.episodes.pop(robot, None)
            self.blind_now.discard(robot)
            self.blind_stops.pop(robot, None)
            self.counters.forget(robot)
            if shell is not None:
                shell.forget(robot)
            log.info("forgot robot %s (silent for --forget-s after its stops began)", robot)
        return sorted(gone)

    def publish_stop(self, pubs: Publishers, robot: str, reason: str, seq: int,
                     stamp_ns: int | None) -> None:
        msg = stop_direction(robot, reason, seq=seq, stamp_ns=stamp_ns)
        pubs.put(keys.direction_key(robot), messages.encode_direction(msg))
        sent = self.episodes.get(robot, 0)
        if sent == 0:
            log.warning("stop for %s: %s (repeated every %.0f ms until input resumes)",
                        robot, reason, self.failsafe.period_s * 1e3)
        else:
            log.debug("stop for %s: %s", robot, reason)
        self.episodes[robot] = sent + 1
        self.stops_sent += 1
        self.counters.on_published()

    def handle(self, pubs: Publishers, robot: str, payload: bytes,
               received_ns: int | None = None) -> None:
        t0 = time.perf_counter()
        if received_ns is not None:
            self.wait_ms.add((time.time_ns() - received_ns) / 1e6)
        try:
            disp = messages.decode_disparity(payload, max_width=self.max_size[0],
                                             max_height=self.max_size[1])
            check_key_robot("disparity", disp.robot, robot)
            self.failsafe.check(robot, disp.seq, disp.stamp_ns)
            scan_payload = None
            scan_msg = None
            if self.footprint is not None and self.odometry is not None:
                direction = self.footprint.decide(disp, self.odometry.pose(time.time_ns()),
                                                  odom_frame=self.odometry.frame)
                scan = self.footprint.last_scan
            else:
                direction = decide_from_disparity(disp, self.params, system=self.system)
                scan = scan_of(disp, self.scan_settings, self.params) if self.publish_scan \
                    else None
            if scan is not None:
                scan_msg = scan_to_message(scan, disp, self.scan_settings, self.params)
                scan_payload = messages.encode_scan(scan_msg)
            out = messages.encode_direction(direction)
        except MessageError as exc:
            self.counters.reject(exc, "disparity", keys.disparity_key(robot), self.rejects)
            return
        self.failsafe.seen(robot, disp.seq, disp.stamp_ns, received_ns)
        self.counters.on_processed()      # counted first: a status asked on the decision
        pubs.put(keys.direction_key(robot), out)  # finds it
        if scan_payload is not None and self.scan_pub is not None:
            self.scan_pub.put(scan_payload)
        if self.ros is not None:
            if scan_msg is None and self.footprint is None:
                scan_msg = self._ros_scan(disp)
            self.ros.publish(scan_msg, disp.camera)
        self.compute_ms.add((time.perf_counter() - t0) * 1e3)
        self.counters.on_published()
        self.note_blind(robot, direction)
        if self.failsafe.is_stale(robot):
            return  # a map received before its service's token went away: the loss stands
        stops = self.episodes.pop(robot, 0)
        if stops:
            log.info("input for %s resumed (seq %d) after %d stops", robot, disp.seq, stops)


    def note_blind(self, robot: str, direction: messages.Direction) -> None:
        """Count a blind stop; log the first of an episode (WARNING) and its end (INFO)."""
        if is_blind(direction):
            self.blind_stops[robot] = self.blind_stops.get(robot, 0) + 1
            if robot not in self.blind_now:
                self.blind_now.add(robot)
                log.warning("stop for %s: %s (until the view recovers)", robot,
                            direction.reason)
        elif robot in self.blind_now:
            self.blind_now.discard(robot)
            log.info("view of %s recovered (seq %d)", robot, direction.seq)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    bound_heap()
    return run_main(SERVICE, lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    robot = check_robot(args.robot, allow_wildcard=True)
    params = DecideParams(
        threshold=args.threshold, threshold_px=args.threshold_px, near_m=args.near_m,
        border=args.border, backward_threshold=args.backward_threshold,
        focal_px=args.focal_px, baseline_m=args.baseline_m, rules=args.rules,
        blind_texture_pct=args.blind_texture_pct, blind_confident_pct=args.blind_confident_pct,
        blind_correlation=args.blind_correlation)
    if not args.stale_ms > 0:
        raise PipelineError(f"--stale-ms must be > 0, got {args.stale_ms:g}")
    robots = parse_robots(args.robots, robot)
    goal = parse_goal(args.goal)
    if (args.planner == "footprint" or args.publish_scan) and robot == keys.WILDCARD:
        raise PipelineError("--planner footprint and --publish-scan serve one robot: give "
                            "--robot ID")
    if args.goal is not None and args.planner != "footprint":
        raise PipelineError("--goal needs --planner footprint")
    if args.follow and args.planner != "footprint":
        raise PipelineError("--follow needs --planner footprint")
    if args.ros2 is not None:
        if robot == keys.WILDCARD:
            raise PipelineError("--ros2 serves one robot: give --robot ID")
        ros2_node.check_ros2_output_arguments(args, ("scan_topic", "odom_topic"))
    settings = ScanSettings(height_m=args.camera_height_m, pitch_deg=args.camera_pitch_deg)
    max_size = parse_size(args.max_size)
    FailSafe(args.stale_ms, max_age_ms=args.max_age_ms, max_skew_ms=args.max_skew_ms)
    RobotGate(args.max_robots, robots, args.forget_s)       # the flags' checks, before Zenoh
    conf = zenoh_config(args.mode, args.connect, args.listen, args.config)
    return run_session(
        conf, lambda session, stop: DecideService(
            session, robot, params, args.stale_ms, max_size, stop, max_age_ms=args.max_age_ms,
            max_skew_ms=args.max_skew_ms, max_robots=args.max_robots, robots=robots,
            forget_s=args.forget_s, planner=args.planner, goal=goal, follow=args.follow,
            publish_scan=args.publish_scan, scan_settings=settings, ros2=args).run(),
        what=SERVICE, before_open=lambda: warm_up(params))


if __name__ == "__main__":
    sys.exit(main())
