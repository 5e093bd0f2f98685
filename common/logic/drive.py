"""The drive service's logic without Zenoh: directions in, one CmdVel per output period.

:class:`DriveLoop` wraps the :class:`~stereonav.common.logic.velocity.VelocitySmoother`
and numbers the commands. A command is marked ``stale`` (with its ``reason``) when it is a
fail-safe zero: no direction yet, none for ``timeout_s``, a stale (fail-safe) decision from
decide, or the service exiting. An explicit ``stop`` decision gives zero, not stale.

Old data never steers (:mod:`~stereonav.common.logic.freshness`, decide's rules for maps):
a direction that would move the robot is refused when it was captured more than
``max_age_ms`` ago by its ``stamp_ns`` (``stale_stamp``), is stamped more than
``max_skew_ms`` ahead (``future_stamp``), or its ``seq`` does not increase while its stamp
is not newer (``old_seq``: a replay, a duplicate; a restarted camera, seq 0 with new stamps,
passes). A refused direction is no input: it never becomes the target, and the timeout
(from the last direction taken) zeroes. A direction taken steers only while it is younger
than ``max_age_ms`` by its stamp: one taken at 400 ms old moves the robot for at most
100 ms more (then zero, stale, "direction older than 500 ms"), however long the timeout;
its age is counted from 0 when it is stamped ahead (within ``max_skew_ms``).
``stop`` and ``stale`` directions only zero, so they are always taken.

With a :class:`~stereonav.common.planning.monitor.SafetyMonitor` (``drive --monitor``) each
command is judged on the latest fresh scan (:meth:`DriveLoop.on_scan`, checked like a
direction) and the points remembered from recent ones, placed by the loop's own odometry:
stop and slowdown zones around the footprint, no fresh scan -> zero; every intervention is
counted. A scan is placed at the pose the loop had when it was captured (its ``stamp_ns``,
interpolated in the poses of the last output periods), not at the pose when it arrives: a
scan 150 ms old taken while turning at 1 rad/s would otherwise put everything 8.6 degrees
off, 15 cm at a metre. When the monitor zeroes the speed the smoother is told
(``held_to``), so a stop released ramps up from zero at the smoother's acceleration. The
loop integrates its commands into odometry (:attr:`DriveLoop.odometry`, the last Odometry
message: what ``drive --publish-odom`` publishes when the base gives nothing better).
"""

from __future__ import annotations

import bisect
import math
import threading
from collections import deque
from typing import Any

from stereonav.common.logic.failsafe import DEFAULT_STALE_MS
from stereonav.common.logic.freshness import DEFAULT_MAX_SKEW_MS, Freshness
from stereonav.common.logic.velocity import VelocityParams, VelocitySmoother
from stereonav.common.wire.messages import CmdVel, Direction, MessageError

EXIT_REASON = "drive service exiting"
#: the age decide allows the map a direction was decided from (its --stale-ms default):
#: a direction is as old as its map
DEFAULT_MAX_AGE_MS = DEFAULT_STALE_MS


class DriveLoop:
    """Thread-safe: :meth:`on_direction` from the subscriber callback, :meth:`tick` from
    the output loop. Clocks are passed in (``now_s`` monotonic seconds, ``wall_ns``).
    ``max_age_ms`` / ``max_skew_ms``: the freshness limits (UsageError when unusable).
    ``scan_mount_m``: (x, y) in base_link of the scans' origin, the camera the disparity
    map is of; None: each scan's own camera block says (its ``mount_x_m``, ``mount_y_m``;
    0 when not given). ``scan_rig``: each scan carrying its camera block and max disparity
    sets the monitor's stereo geometry (``focal_px``, ``max_disparity_px``, ``min_free_m``:
    where the rig can see free space); False: the ``monitor`` parameters' stand."""

    def __init__(self, robot: str, params: VelocityParams, *,
                 max_age_ms: float = DEFAULT_MAX_AGE_MS,
                 max_skew_ms: float = DEFAULT_MAX_SKEW_MS, monitor: Any = None,
                 scan_mount_m: tuple[float, float] | None = (0.0, 0.0),
                 scan_rig: bool = False) -> None:
        from stereonav.common.motion.odometry import OdometryIntegrator
        from stereonav.common.planning.monitor import SafetyMonitor

        self.robot = robot
        self.monitor = None if monitor is None else SafetyMonitor(monitor)
        #: where the scans' origin (the camera the disparity map is of) sits in base_link
        #: (None: from each scan's camera block)
        self.scan_mount_m = None if scan_mount_m is None else (float(scan_mount_m[0]),
                                                               float(scan_mount_m[1]))
        self.scan_rig = scan_rig
        #: scans that carried no camera block where one was wanted (the mounting or the
        #: rig from the scans): the flags' or the simulator's rig was assumed for them
        self.scans_without_rig = 0
        self.integrator = OdometryIntegrator(robot, source="drive")
        self.odometry: Any = None
        self._odom_ns = 0
        #: (wall ns, x, y, yaw) after each output period: where a scan was captured
        self._poses: deque[tuple[int, float, float, float]] = deque()
        self.scan_freshness = Freshness(max_age_ms, max_skew_ms, what="scan")
        self._scan_last: tuple[int, int] | None = None
        self.params = params
        self.freshness = Freshness(max_age_ms, max_skew_ms, what="direction")
        self.smoother = VelocitySmoother(params)
        self.seq = 0
        self.zeros = 0
        self.last: CmdVel | None = None
        self._accepted: tuple[int, int] | None = None   # (seq, stamp_ns) last taken to move
        self._refused = ""           # reason of a refusal since the last direction taken
        self._lock = threading.Lock()

    def on_direction(self, direction: Direction, now_s: float, wall_ns: int) -> None:
        """Take a direction received at ``now_s`` (monotonic s) and ``wall_ns`` (wall clock,
        against which its ``stamp_ns`` is judged).

        Raises MessageError ``stale_stamp``, ``future_stamp`` or ``old_seq`` for one that
        would move the robot but must not steer; nothing changes (the caller counts it).
        A ``stop`` or ``stale`` direction can only zero: it is always taken (decide's
        fail-safe stops carry the last map's seq and stamp, old by design) and does not
        count as the last accepted seq.
        """
        with self._lock:
            valid_until_s = None
            if not (direction.stale or direction.action == "stop"):
                try:
                    self.freshness.check(self.robot, direction.seq, direction.stamp_ns,
                                         wall_ns, self._accepted)
                except MessageError as exc:
                    self._refused = exc.reason
                    raise
                self._accepted = (direction.seq, direction.stamp_ns)
                age_ns = max(0, wall_ns - direction.stamp_ns)
                valid_until_s = now_s + (self.freshness.max_age_ns - age_ns) / 1e9
            self._refused = ""
            self.smoother.update(direction, now_s, valid_until_s)

    def on_scan(self, scan: Any, wall_ns: int) -> None:
        """Take a Scan message for the monitor (MessageError when stale, future or old)."""
        if self.monitor is None:
            return
        with self._lock:
            self.scan_freshness.check(self.robot, scan.seq, scan.stamp_ns, wall_ns,
                                      self._scan_last)
            self._scan_last = (scan.seq, scan.stamp_ns)
            pose = self._pose_at(scan.stamp_ns)
            mount_x, mount_y = self._rig_of(scan)
            self.monitor.add_scan(scan, scan.stamp_ns / 1e9, pose,
                                  mount_x_m=mount_x, mount_y_m=mount_y)

    def _rig_of(self, scan: Any) -> tuple[float, float]:
        """The scan's origin in base_link, and (``scan_rig``) the monitor's stereo geometry
        set from the scan's camera block and max disparity when it carries them."""
        from dataclasses import replace

        from stereonav.common.planning.monitor import nearest_free_m

        assert self.monitor is not None
        camera = getattr(scan, "camera", None)
        max_disparity = getattr(scan, "max_disparity", None)
        wanted = self.scan_mount_m is None or self.scan_rig
        if wanted and (camera is None or (self.scan_rig and max_disparity is None)):
            self.scans_without_rig += 1
        if self.scan_rig and camera is not None and max_disparity is not None:
            p = self.monitor.params
            rig = (float(camera.focal_px), float(max_disparity),
                   nearest_free_m(camera.focal_px, camera.baseline_m, max_disparity))
            if rig != (p.focal_px, p.max_disparity_px, p.min_free_m):
                self.monitor.params = replace(p, focal_px=rig[0], max_disparity_px=rig[1],
                                              min_free_m=rig[2])
        if self.scan_mount_m is not None:
            return self.scan_mount_m
        if camera is None:
            return 0.0, 0.0
        return (float(camera.mount_x_m or 0.0), float(camera.mount_y_m or 0.0))

    def _pose(self) -> Any:
        from stereonav.common.planning.geometry import Pose2D

        p = self.integrator.pose
        return Pose2D(p.x_m, p.y_m, p.yaw_rad)

    def _pose_at(self, stamp_ns: int) -> Any:
        """The integrated pose at ``stamp_ns``: interpolated between the output periods
        around it, the oldest kept before them, the latest after."""
        from stereonav.common.planning.geometry import Pose2D

        poses = self._poses
        if not poses or stamp_ns >= poses[-1][0]:
            return self._pose()
        if stamp_ns <= poses[0][0]:
            return Pose2D(*poses[0][1:])
        k = bisect.bisect_right([p[0] for p in poses], stamp_ns)
        (t0, x0, y0, a0), (t1, x1, y1, a1) = poses[k - 1], poses[k]
        f = (stamp_ns - t0) / (t1 - t0) if t1 > t0 else 1.0
        turn = math.remainder(a1 - a0, math.tau)
        return Pose2D(x0 + f * (x1 - x0), y0 + f * (y1 - y0), a0 + f * turn)

    def _why_halt(self, now_s: float) -> str:
        last = self.smoother.last_direction
        refused = f" (refused: {self._refused})" if self._refused else ""
        if last is None:
            return f"no direction yet{refused}"
        if self.smoother.timed_out(now_s):
            return f"no direction for {self.params.timeout_s:g} s{refused}"
        if self.smoother.expired(now_s):
            return f"direction older than {self.freshness.max_age_ms:g} ms{refused}"
        if last.stale:
            return f"decide: {last.reason or 'stale'}"
        return ""

    def tick(self, now_s: float, wall_ns: int) -> CmdVel:
        """The command for this output period."""
        with self._lock:
            linear, angular = self.smoother.step(now_s)
            why = self._why_halt(now_s)
            last = self.smoother.last_direction
            zero = linear == 0.0 and angular == 0.0
            if why and zero:
                stale, reason = True, why
            elif why:
                stale, reason = False, f"slowing down: {why}"
            elif last is not None and last.action == "stop":
                stale, reason = False, "stop decision"
            else:
                stale, reason = False, ""
            if self.monitor is not None:
                verdict = self.monitor.check(linear, angular, wall_ns / 1e9, self._pose())
                if verdict.action != "pass":
                    if verdict.linear_mps == 0.0 and linear != 0.0:
                        self.smoother.held_to(0.0, verdict.angular_radps)
                    linear, angular = verdict.linear_mps, verdict.angular_radps
                    reason = f"monitor {verdict.action}: {verdict.reason}"
                    stale = stale or (linear == 0.0 and angular == 0.0
                                      and verdict.action == "no_scan")
            # a wall clock stepped back (NTP) integrates nothing rather than failing
            self._odom_ns = max(self._odom_ns, wall_ns)
            self.odometry = self.integrator.update(linear, angular, self._odom_ns)
            if self.monitor is not None:
                p = self.integrator.pose
                self._poses.append((self._odom_ns, p.x_m, p.y_m, p.yaw_rad))
                keep_ns = self._odom_ns - 2 * self.scan_freshness.max_age_ns
                while len(self._poses) > 2 and self._poses[0][0] < keep_ns:
                    self._poses.popleft()
            return self._emit(linear, angular, stale, reason, wall_ns)

    def final(self, wall_ns: int) -> CmdVel:
        """The last command, sent on exit: zero, stale."""
        with self._lock:
            return self._emit(0.0, 0.0, True, EXIT_REASON, wall_ns)

    def _emit(self, linear: float, angular: float, stale: bool, reason: str,
              wall_ns: int) -> CmdVel:
        cmd = CmdVel(robot=self.robot, seq=self.seq, stamp_ns=wall_ns, linear_x_mps=linear,
                     angular_z_radps=angular, stale=stale, reason=reason)
        self.seq += 1
        if linear == 0.0 and angular == 0.0:
            self.zeros += 1
        self.last = cmd
        return cmd
