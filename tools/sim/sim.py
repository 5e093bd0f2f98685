"""``stereonav sim``: a simulated robot in a JSON world, driven by the real services.

Renders what the robot's stereo camera sees (:mod:`stereonav.common.sim.render`),
publishes it on ``stereonav/<robot>/pair`` with the camera block, as the camera service
would; the real ``disparity`` and ``decide`` services (started here as child processes
with a router on a free loopback port, unless ``--connect`` points at running ones) answer
on ``stereonav/<robot>/direction``; the velocity policy
(:mod:`stereonav.common.logic.velocity`) turns the answers into commands and the robot
moves (:mod:`stereonav.common.sim.run`). Writes a JSON summary (``--json``: the last line of
stdout), a top-down PNG of the run and, asked, an MCAP recording (``--record``: pairs, maps,
directions, scans, odometry and the velocity commands driven, as on a robot's bus) that
``stereonav view``, ``export-ros2`` and Foxglove take.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, TextIO

import zenoh

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_robot,
    zenoh_config,
    zenoh_encoding,
)
from stereonav.common.bus.session import open_session, undeclare_all, wait_for_subscriber
from stereonav.common.bus.status import AliveWatcher, wait_alive
from stereonav.common.logic.decide import parse_goal
from stereonav.common.media.recording import Recorder
from stereonav.common.planning.geometry import Pose2D
from stereonav.common.planning.monitor import MonitorParams
from stereonav.common.runtime.children import Child
from stereonav.common.runtime.errors import LaunchError
from stereonav.common.runtime.launch import Launch, Pipeline, Router, Service
from stereonav.common.runtime.process import install_stop_handlers, run_main, setup_logging
from stereonav.common.sim.errors import SimError, WorldError
from stereonav.common.sim.render import StereoFrame
from stereonav.common.sim.run import MODES, RunResult, SimParams, camera_block, plot_run, run
from stereonav.common.sim.world import TEXTURES, World, load_world
from stereonav.common.wire import images, keys, messages
from stereonav.common.wire.messages import Direction, MessageError

log = logging.getLogger(__name__)

SERVICES = ("disparity", "decide")
#: how long the services may take to come up (a first start compiles the stereo kernels)
STARTUP_TIMEOUT_S = 90.0
#: lockstep on services sim starts: the pairs and odometry are stamped on the simulated
#: clock (frame k at k / fps s from 0, the clock of the in-process runs, as a simulator's
#: /clock starts at 0) and decide takes stamps this far from its own clock (100 years), so
#: no map or pose is refused for the time the machine took and the planner's memory decays
#: by simulated time: the wall clock plays no part
LOCKSTEP_MAX_AGE_MS = 100 * 365.25 * 86_400_000.0


#: decide's flag that turns the path follower off when it is the default
FOLLOW_OFF_FLAG = "--no-follow"


def follower_default() -> bool:
    """Whether the footprint planner follows the search's path by default (decide with no
    ``--follow`` flag; ``FootprintParams.follow``), rather than steering by VFH+."""
    from stereonav.common.planning.footprint import FootprintParams

    return FootprintParams().follow is not None


@dataclasses.dataclass(frozen=True)
class Config:
    """What the services are started with: the sim-bench configurations vary these."""

    rules: str = "paper"
    unknown: str = "paper"
    threshold: float | None = None
    backward_threshold: float | None = None
    max_disparity: int = 64
    planner: str = "paper"
    goal: tuple[float, float] | None = None
    #: decide publishes the scan of each map (the monitor's input; footprint always does)
    publish_scan: bool = False
    near_m: float | None = None
    #: the simulator applies drive's safety monitor (sim-bench; implies publish_scan)
    monitor: bool = False
    #: footprint: the path follower (planning/follow.py) on (True), off (False: VFH+
    #: mode) or decide's default (None: whatever ``FootprintParams.follow`` defaults to)
    follow: bool | None = None

    @property
    def name(self) -> str:
        return f"{self.rules}, unknown {'far (paper)' if self.unknown == 'paper' else 'near'}"

    def disparity_flags(self) -> list[str]:
        return ["--max-disparity", str(self.max_disparity), "--unknown", self.unknown]

    def decide_flags(self) -> list[str]:
        flags = ["--rules", self.rules]
        if self.threshold is not None:
            flags += ["--threshold", f"{self.threshold:g}"]
        if self.backward_threshold is not None:
            flags += ["--backward-threshold", f"{self.backward_threshold:g}"]
        if self.near_m is not None:
            flags += ["--near-m", f"{self.near_m:g}"]
        if self.planner != "paper":
            flags += ["--planner", self.planner]
        if self.planner == "footprint" and self.follow is not None \
                and self.follow != follower_default():
            flags += ["--follow"] if self.follow else [FOLLOW_OFF_FLAG]
        if self.goal is not None:
            flags += ["--goal", f"{self.goal[0]:g},{self.goal[1]:g}"]
        if (self.publish_scan or self.monitor) and self.planner == "paper":
            flags += ["--publish-scan"]
        return flags


class BusLink:
    """The loop's :class:`~stereonav.common.sim.run.Link` over Zenoh: pairs and odometry
    out, directions (and scans, for the monitor) in. ``base_seq`` keeps ``seq`` rising
    over several runs on the same services."""

    def __init__(self, session: zenoh.Session, robot: str, world: World,
                 recorder: Recorder | None = None, base_seq: int = 0,
                 sim_clock: tuple[int, float] | None = None, scans: bool = False) -> None:
        self.robot = robot
        #: (t0_ns, fps): frame seq is stamped t0 + seq / fps (lockstep), None: wall time;
        #: the commands recorded are stamped t0 + their simulated time
        self.sim_clock = sim_clock
        #: decide publishes a scan with each decision: :meth:`wait` waits for both, so the
        #: monitor judges each frame on its own scan however the two messages race
        self.scans = scans
        self.camera = camera_block(world)
        self.recorder = recorder
        self._scans: dict[int, Any] = {}
        self._odom_seq = 0
        self._cmd_seq = 0
        self.base_seq = base_seq
        self.bad = 0
        self._cond = threading.Condition()
        self._answers: dict[int, Direction] = {}
        self._arrived: list[Direction] = []
        self.pub = session.declare_publisher(
            keys.pair_key(robot), encoding=zenoh_encoding(messages.PAIR),
            congestion_control=zenoh.CongestionControl.BLOCK)
        self.odom_pub = session.declare_publisher(
            keys.odom_key(robot), encoding=zenoh_encoding(messages.ODOM),
            congestion_control=zenoh.CongestionControl.BLOCK)
        self._subs = [session.declare_subscriber(keys.direction_key(robot), self._on_direction),
                      session.declare_subscriber(keys.scan_key(robot), self._on_scan)]
        if recorder is not None:
            self._subs.append(session.declare_subscriber(keys.disparity_key(robot),
                                                         self._on_disparity))

    def wait_ready(self, stop: threading.Event, timeout: float) -> bool:
        return wait_for_subscriber([self.pub], stop, timeout)

    def _record(self, key: str, payload: bytes) -> None:
        if self.recorder is not None:
            self.recorder.write(key, payload)

    def _received(self, sample: zenoh.Sample, kind: str) -> Any:
        """The sample decoded as ``kind`` and recorded, or None (counted in ``bad``)."""
        payload = sample.payload.to_bytes()
        try:
            msg = messages.decode(kind, payload)
        except MessageError as exc:
            self.bad += 1
            log.warning("bad %s: %s", kind, exc)
            return None
        self._record(str(sample.key_expr), payload)
        return msg

    def _on_direction(self, sample: zenoh.Sample) -> None:
        d = self._received(sample, messages.DIRECTION)
        if d is None:
            return
        d = dataclasses.replace(d, seq=d.seq - self.base_seq)
        with self._cond:
            if not d.stale:
                self._answers[d.seq] = d
            self._arrived.append(d)
            self._cond.notify_all()

    def _on_scan(self, sample: zenoh.Sample) -> None:
        scan = self._received(sample, messages.SCAN)
        if scan is None:
            return
        with self._cond:
            self._scans[scan.seq - self.base_seq] = scan
            while len(self._scans) > 64:
                del self._scans[min(self._scans)]
            self._cond.notify_all()

    def scan(self, seq: int) -> Any:
        with self._cond:
            return self._scans.pop(seq, None)

    def _on_disparity(self, sample: zenoh.Sample) -> None:
        try:
            self.recorder.write(str(sample.key_expr), sample.payload.to_bytes())  # type: ignore[union-attr]
        except MessageError as exc:
            log.warning("bad disparity not recorded: %s", exc)

    def send(self, seq: int, frame: StereoFrame, stamp_ns: int,
             odom: Pose2D | None = None) -> None:
        if self.sim_clock is not None:
            stamp_ns = self.sim_clock[0] + round(seq / self.sim_clock[1] * 1e9)
        if odom is not None:        # first, so decide has it when the frame's map arrives
            odom_payload = messages.encode_odom(messages.Odometry(
                robot=self.robot, seq=self._odom_seq, stamp_ns=stamp_ns, x_m=odom.x,
                y_m=odom.y, yaw_rad=odom.yaw, linear_mps=0.0, angular_radps=0.0,
                source="sim"))
            self.odom_pub.put(odom_payload)
            self._odom_seq += 1
            self._record(keys.odom_key(self.robot), odom_payload)
        pair = images.pair_from_images(frame.left, frame.right, robot=self.robot,
                                         seq=self.base_seq + seq, stamp_ns=stamp_ns,
                                         camera=self.camera)
        payload = messages.encode_pair(pair)
        self.pub.put(payload)
        self._record(keys.pair_key(self.robot), payload)

    def command(self, t_s: float, linear_mps: float, angular_radps: float, stale: bool,
                reason: str) -> None:
        """Record a command the simulated drive applied (a
        :class:`~stereonav.common.sim.run.CommandSink`) as the drive service would publish
        it on ``stereonav/<robot>/cmd_vel``: its own ``seq``, stamped when it is applied."""
        if self.recorder is None:
            return
        stamp_ns = (time.time_ns() if self.sim_clock is None
                    else self.sim_clock[0] + round(t_s * 1e9))
        self.recorder.write_message(messages.CmdVel(
            robot=self.robot, seq=self._cmd_seq, stamp_ns=stamp_ns,
            linear_x_mps=float(linear_mps), angular_z_radps=float(angular_radps),
            stale=stale, reason=reason))
        self._cmd_seq += 1

    def wait(self, seq: int, timeout_s: float) -> Direction | None:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while seq not in self._answers:
                left = deadline - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)
            while self.scans and seq not in self._scans:
                left = deadline - time.monotonic()
                if left <= 0:
                    log.warning("no scan came with the decision on frame %d", seq)
                    break
                self._cond.wait(left)
            d = self._answers.pop(seq)
            for old in [s for s in self._answers if s < seq]:
                del self._answers[old]
            self._arrived.clear()
            return d

    def poll(self) -> list[Direction]:
        with self._cond:
            out, self._arrived = self._arrived, []
            self._answers.clear()
            return out

    def close(self) -> None:
        undeclare_all(*self._subs, self.pub, self.odom_pub)


class ServiceRig:
    """A session on the services: a router plus disparity and decide as child processes
    (``connect`` empty), or the running ones at ``connect``.

    ``lockstep`` (services started here only): the runs' pairs and odometry carry the
    simulated clock (from 0 at each run's start) and decide gets
    ``--max-age-ms``/``--max-skew-ms`` of :data:`LOCKSTEP_MAX_AGE_MS`: what decide does,
    its planner's memory included, then depends on the messages alone, not on how long the
    machine took (the same run on any machine, at any load)."""

    def __init__(self, robot: str, config: Config, log_dir: Path, *,
                 connect: Sequence[str] = (), mode: str | None = None,
                 config_file: str | None = None, stop: threading.Event | None = None,
                 lockstep: bool = False) -> None:
        self.robot = robot
        self.config = config
        self.sim_clock = lockstep and not connect
        self.log_dir = log_dir
        self.connect = list(connect)
        self.mode = mode
        self.config_file = config_file
        self.stop = stop or threading.Event()
        self.children: list[Child] = []
        self.session: zenoh.Session | None = None
        self.launch: Launch | None = None

    def __enter__(self) -> ServiceRig:
        try:
            self._start()
        except BaseException:
            self.close()
            raise
        return self

    def _start(self) -> None:
        if self.connect:
            conf = zenoh_config(self.mode, self.connect, (), self.config_file)
        else:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            decide = self.config.decide_flags()
            if self.sim_clock:
                decide += ["--max-age-ms", f"{LOCKSTEP_MAX_AGE_MS:.0f}",
                           "--max-skew-ms", f"{LOCKSTEP_MAX_AGE_MS:.0f}"]
            self.launch = Launch(
                Pipeline(services=(Service("disparity", args=tuple(self.config.disparity_flags())),
                                   Service("decide", args=tuple(decide))),
                         router=Router(listen=("tcp/127.0.0.1:0",)), robot=self.robot,
                         ready_timeout_s=STARTUP_TIMEOUT_S, name="sim"),
                watch=lambda endpoints: AliveWatcher.on(self.session), log_dir=self.log_dir,
                stop=self.stop)
            self.launch.start_router()
            self.launch.start(wait=False)
            self.children = [self.launch.child(name) for name in ("router", *SERVICES)]
            conf = zenoh_config("client", self.launch.endpoints)
        self.session = open_session(conf, self.stop, what="sim", timeout=STARTUP_TIMEOUT_S)
        if self.session is None:
            raise SimError("no zenoh session (router not reachable)")
        if self.launch is not None:
            try:
                self.launch.wait_ready(SERVICES)
            except LaunchError as exc:
                raise SimError(str(exc)) from None
            return
        tokens = [keys.alive_key(self.robot, name) for name in SERVICES]
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        missing = set(tokens)
        while missing and time.monotonic() < deadline and not self.stop.is_set():
            missing = wait_alive(self.session, tokens, timeout=1.0, stop=self.stop)
            for child in self.children:
                if not child.alive():
                    raise SimError(f"{child.name} exited early (exit {child.popen.returncode})"
                                   f":\n{child.text()[-2000:]}")
        if missing:
            logs = "".join(f"\n----- {c.name}\n{c.text()[-1500:]}" for c in self.children)
            raise SimError(f"services not up after {STARTUP_TIMEOUT_S:g} s: "
                           f"{', '.join(sorted(missing))}{logs}")

    def link(self, world: World, recorder: Recorder | None = None, base_seq: int = 0,
             fps: float = 10.0) -> BusLink:
        assert self.session is not None
        c = self.config
        link = BusLink(self.session, self.robot, world, recorder, base_seq,
                       sim_clock=(0, fps) if self.sim_clock else None,
                       scans=not self.connect and (c.planner == "footprint" or c.publish_scan
                                                   or c.monitor))
        if not link.wait_ready(self.stop, 10.0):
            link.close()
            raise SimError(f"nothing subscribes to {keys.pair_key(self.robot)}")
        return link

    def fresh_decide(self) -> None:
        """Restart decide (services started here): a planner with memory
        (``--planner footprint``) starts the next world knowing nothing of the last one
        (its grid, the heading it holds). Not possible with ``connect``."""
        if self.launch is None:
            raise SimError("the running services (--connect) cannot be restarted")
        try:
            self.launch.restart("decide")
        except LaunchError as exc:
            raise SimError(str(exc)) from None
        self.children = [self.launch.child(name) for name in ("router", *SERVICES)]
        # the disparity service learns of the new subscriber through the router
        time.sleep(0.3)

    def check_children(self) -> None:
        for child in self.children:
            if not child.alive():
                raise SimError(f"{child.name} died (exit {child.popen.returncode}):\n"
                               f"{child.text()[-2000:]}")

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None
        if self.launch is not None:
            self.launch.close()
            self.launch = None
        self.children = []

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def run_world(rig: ServiceRig, world: World, params: SimParams, *,
              recorder: Recorder | None = None, base_seq: int = 0) -> RunResult:
    """One run of ``world`` on the rig's services."""
    link = rig.link(world, recorder, base_seq, fps=params.fps)
    try:
        return run(world, link, params, should_stop=rig.stop.is_set,
                   on_command=None if recorder is None else link.command)
    finally:
        link.close()


# --------------------------------------------------------------------------- command line

def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("the services' settings (for the services sim starts)")
    group.add_argument("--rules", choices=("paper", "safer", "sides"), default=None,
                       help="decide's rule base (default paper)")
    group.add_argument("--threshold", type=float, metavar="T",
                       help="decide's near threshold, 8-bit units (default 120)")
    group.add_argument("--backward-threshold", type=float, metavar="X",
                       help="decide's move-backwards threshold (default 0.65)")
    group.add_argument("--unknown", choices=("paper", "near"), default=None,
                       help="disparity's treatment of unmatched pixels (default paper)")
    group.add_argument("--max-disparity", type=int, default=None, metavar="D",
                       help="disparity levels (default 64)")
    group.add_argument("--planner", choices=("paper", "footprint"), default=None,
                       help="decide's planner (default paper: the published rules, "
                            "unchanged; footprint: scan, odometry, grid memory, VFH+, search)")
    group.add_argument("--goal", metavar="X,Y",
                       help="footprint: drive to this point (world = odometry frame, metres)")
    group.add_argument("--follow", action="store_true",
                       help="footprint: decide --follow (follow the search's path instead "
                            "of steering by VFH+; opt-in)")
    group = parser.add_argument_group("the drive policy the simulator applies")
    group.add_argument("--monitor", action="store_true",
                       help="the safety monitor of drive --monitor on every command (any "
                            "planner; decide then publishes its scans)")
    group.add_argument("--odom-noise", type=float, default=0.0, metavar="F",
                       help="odometry drift: F per metre driven and per radian turned "
                            "(0.02 = 2 %%; default 0)")


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("the run")
    group.add_argument("--duration", type=float, default=30.0, metavar="S",
                       help="simulated seconds (default %(default)g), or until a collision")
    group.add_argument("--fps", type=float, default=10.0,
                       help="camera frames per simulated second (default %(default)g)")
    clock = group.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", dest="clock", action="store_const", const="lockstep",
                       help="one decision per frame, simulated time (default; exactly "
                            "reproducible)")
    clock.add_argument("--realtime", dest="clock", action="store_const", const="realtime",
                       help="simulated time is wall time: latency and dropped frames count")
    parser.set_defaults(clock="lockstep")
    group.add_argument("--frame-timeout", type=float, default=5.0, metavar="S",
                       help="lockstep: wall seconds to wait for a decision before the frame "
                            "counts as missed (default %(default)g)")
    parser.add_argument("--log-dir", metavar="DIR",
                        help="keep the services' logs in DIR (default: a temporary folder)")


def config_from(args: argparse.Namespace) -> Config:
    base = Config()
    goal = parse_goal(args.goal)
    planner = args.planner or base.planner
    if goal is not None and planner != "footprint":
        raise WorldError("--goal needs --planner footprint")
    if args.follow and planner != "footprint":
        raise WorldError("--follow needs --planner footprint")
    return Config(rules=args.rules or base.rules, unknown=args.unknown or base.unknown,
                  threshold=args.threshold, backward_threshold=args.backward_threshold,
                  max_disparity=args.max_disparity or base.max_disparity,
                  planner=planner, goal=goal, publish_scan=args.monitor,
                  follow=True if args.follow else None)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav sim",
        description="Drive a simulated robot through a JSON world with the real disparity "
                    "and decide services; print a summary, write a top-down PNG.")
    parser.add_argument("--world", required=True, metavar="W.json",
                        help="the world (docs/sim.md; stereonav sim-world makes random ones)")
    parser.add_argument("--texture", choices=TEXTURES, default=None,
                        help="none: render the world's walls and obstacles without texture "
                             "(uniformly shaded, where the stereo fails; default: the world "
                             "file's \"texture\", else textured)")
    parser.add_argument("--json", action="store_true",
                        help="print the summary as one JSON object, the last line of stdout")
    parser.add_argument("--plot", metavar="PNG",
                        help="top-down picture of the run (default: WORLD-run.png beside "
                             "the current directory's files, named after the world)")
    parser.add_argument("--no-plot", action="store_true", help="write no picture")
    parser.add_argument("--record", metavar="RUN.mcap",
                        help="record what the pipeline carried: pairs, disparity maps, "
                             "directions, scans, odometry and the velocity commands driven "
                             "(stereonav view, export-ros2)")
    add_run_arguments(parser)
    add_config_arguments(parser)
    add_zenoh_arguments(parser)
    return parser


def format_summary(s: dict[str, Any]) -> list[str]:
    head = (f"COLLIDED with {s['collision_with']} at {s['collision_time_s']:.2f} s"
            if s["collided"] else f"no collision in {s['sim_time_s']:g} s")
    return [
        head,
        f"distance {s['distance_m']:.2f} m (net {s['displacement_m']:.2f} m), "
        f"min clearance {s['min_clearance_m']:.3f} m",
        f"frames {s['frames']} (decided {s['decided']}, missed {s['missed_frames']}), "
        f"stops {s['stops']}, backward frames {s['backward_frames']}",
        f"|angle change| per frame: mean {s['mean_abs_angle_change_deg']:.2f} deg, "
        f"max {s['max_abs_angle_change_deg']:.2f} deg",
        f"{s['fps']:.1f} frames/s wall ({s['wall_s']:.1f} s, {s['mode']})",
    ]


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    return run_main("sim", lambda: _main(args, sys.stdout))


def _main(args: argparse.Namespace, out: TextIO) -> int:
    world = load_world(args.world)
    if args.texture is not None:
        world = dataclasses.replace(world, texture=args.texture)
    robot = check_robot(args.robot)
    params = SimParams(duration_s=args.duration, fps=args.fps, mode=args.clock,
                       frame_timeout_s=args.frame_timeout,
                       monitor=MonitorParams(radius_m=world.robot.radius) if args.monitor
                       else None, odom_noise_m=args.odom_noise, odom_noise_rad=args.odom_noise)
    given = [f"--{n.replace('_', '-')}" for n in ("rules", "threshold", "backward_threshold",
                                                  "unknown", "max_disparity", "planner", "goal")
             if getattr(args, n) is not None] + (["--follow"] if args.follow else [])
    if args.connect and given:
        raise WorldError(f"{', '.join(given)}: the running services' own settings apply "
                         f"with --connect; start them with these flags instead")
    config = config_from(args)
    plot = None if args.no_plot else Path(args.plot or f"{Path(args.world).stem}-run.png")
    stop = install_stop_handlers()
    # fps: the frames per simulated second; a lockstep run's stamps are wall time, so a
    # video of it (stereonav view) takes its rate from here, not from the stamps
    recorder = (Recorder(args.record, metadata={"world": args.world, "fps": f"{args.fps:g}"})
                if args.record else None)
    with tempfile.TemporaryDirectory(prefix="stereonav-sim-") as tmp:
        log_dir = Path(args.log_dir) if args.log_dir else Path(tmp)
        log_dir.mkdir(parents=True, exist_ok=True)
        try:
            with ServiceRig(robot, config, log_dir, connect=args.connect, mode=args.mode,
                            config_file=args.config, stop=stop,
                            lockstep=args.clock == "lockstep") as rig:
                result = run_world(rig, world, params, recorder=recorder)
                rig.check_children()
        finally:
            if recorder is not None:
                recorder.close()
    if stop.is_set():
        return 130
    summary = result.summary.to_json()
    if plot is not None:
        import cv2

        if not cv2.imwrite(str(plot), plot_run(world, result)):
            raise SimError(f"cannot write {plot}")
    for line in format_summary(summary):
        print(line, file=out)
    if plot is not None:
        print(f"wrote {plot}", file=out)
    if args.record:
        print(f"recorded {args.record}", file=out)
    if args.json:
        print(json.dumps(summary), file=out, flush=True)
    return 0


__all__ = ["FOLLOW_OFF_FLAG", "MODES", "BusLink", "Config", "ServiceRig", "build_parser",
           "follower_default", "main", "run_world"]


if __name__ == "__main__":
    sys.exit(main())
