"""The closed loop without Zenoh: render, ask for a direction, smooth, drive, check.

:func:`run` owns simulated time. The velocity smoother
(:class:`stereonav.common.logic.velocity.VelocitySmoother`) steps at its ``rate_hz`` (20 Hz:
one *tick*); the camera renders a frame every ``1 / fps`` seconds of simulated time; each
tick the robot drives the smoother's command for one tick, its disc checked against walls
and obstacles on the way. Directions come from a :class:`Link` (the real services over
Zenoh in ``stereonav sim``; :class:`InProcessLink` for tests and quick looks).

- ``lockstep``: frame k is sent, the loop waits for the direction with seq k (up to
  ``frame_timeout_s`` wall seconds; none = a missed frame, the smoother keeps its last
  target until it is the drive service's max age old, 500 ms after its frame, or the
  timeout) and hands it to the smoother at the frame's own time. Time
  advances by ticks, not by the wall clock, so a run repeats bit for bit on any machine.
- ``realtime``: simulated time is wall time. Ticks are paced by the clock; a frame is
  rendered and sent when due (late frames are skipped, as a camera drops them); every
  direction that has arrived is given to the smoother at the tick it is seen, so latency,
  dropped frames and fail-safe stops count as on a robot.

The :class:`Summary` says what happened; :func:`plot_run` draws it from above.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import logging
import math
import struct
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from stereonav.common.logic.drive import DEFAULT_MAX_AGE_MS, EXIT_REASON
from stereonav.common.logic.velocity import VelocityParams, VelocitySmoother
from stereonav.common.planning.geometry import Pose2D, ScanLike
from stereonav.common.planning.monitor import MonitorParams, SafetyMonitor
from stereonav.common.sim.errors import WorldError
from stereonav.common.sim.render import StereoFrame, StereoRenderer
from stereonav.common.sim.robot import move
from stereonav.common.sim.world import Box, Pose, World
from stereonav.common.wire.messages import Camera, Direction

__all__ = ["MODES", "CommandSink", "FrameRecord", "InProcessLink", "Link", "LocalPlanner",
           "RunResult", "SimParams", "Summary", "plot_run", "run"]

log = logging.getLogger(__name__)
#: a direction steers until it is this old by its frame's time, as in the drive service
MAX_AGE_S = DEFAULT_MAX_AGE_MS / 1000.0

MODES = ("lockstep", "realtime")
#: actions that end forward motion: a run of frames with one of these is one stop
_HALTS = ("backward", "stop", None)


class Link(Protocol):
    """How the loop reaches a decision maker: ``send`` a frame as pair ``seq`` (with the
    odometry pose it was taken at); ``wait`` for the decision on ``seq`` (lockstep; None
    after ``timeout_s``); ``poll`` every decision that has arrived since the last call
    (realtime); ``scan`` the scan computed from frame ``seq`` if one came (the monitor's
    input)."""

    def send(self, seq: int, frame: StereoFrame, stamp_ns: int,
             odom: Pose2D | None = None) -> None: ...

    def wait(self, seq: int, timeout_s: float) -> Direction | None: ...

    def poll(self) -> list[Direction]: ...

    def scan(self, seq: int) -> ScanLike | None: ...


class CommandSink(Protocol):
    """Told each velocity command the simulated drive applied, once per tick (after the
    monitor): simulated time ``t_s``, the command, whether it is a fail-safe zero
    (``stale``) and why (drive's ``reason``); the last one is the exit zero. Only
    observes: the run does not depend on it."""

    def __call__(self, t_s: float, linear_mps: float, angular_radps: float, stale: bool,
                 reason: str) -> None: ...


@dataclass(frozen=True)
class SimParams:
    duration_s: float = 30.0
    fps: float = 10.0
    mode: str = "lockstep"
    frame_timeout_s: float = 5.0
    velocity: VelocityParams = field(default_factory=VelocityParams)
    #: the drive service's safety monitor (``drive --monitor``); None: off
    monitor: MonitorParams | None = None
    #: odometry drift: distance error per metre driven (a fraction), yaw error per radian
    #: turned (a fraction); the signs are drawn from the world's seed
    odom_noise_m: float = 0.0
    odom_noise_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("odom_noise_m", "odom_noise_rad"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 0.5):
                raise WorldError(f"--{name.replace('_', '-')} must be in 0..0.5, got {value:g}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise WorldError(f"--duration must be > 0 seconds, got {self.duration_s:g}")
        if not (math.isfinite(self.fps) and 0 < self.fps <= self.velocity.rate_hz):
            raise WorldError(f"--fps must be in (0, {self.velocity.rate_hz:g}] (the velocity "
                             f"smoother's rate), got {self.fps:g}")
        if self.mode not in MODES:
            raise WorldError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if not self.frame_timeout_s > 0:
            raise WorldError(f"--frame-timeout must be > 0, got {self.frame_timeout_s:g}")


@dataclass(frozen=True)
class FrameRecord:
    """One camera frame: when (simulated s), where, and the decision it got (if any)."""

    seq: int
    t_s: float
    pose: Pose
    action: str | None
    angle_deg: float | None
    inputs: tuple[float, float, float] | None


@dataclass(frozen=True)
class Summary:
    """What a run did. Everything but ``fps`` and ``wall_s`` repeats exactly in lockstep.

    ``distance_m``: path length driven (backwards too); ``stops``: episodes of frames whose
    decision stopped forward motion (backward, stop, or no decision in time);
    ``angle_change_*``: |angle| change between consecutive decided frames."""

    collided: bool
    collision_time_s: float | None
    collision_with: str | None
    distance_m: float
    displacement_m: float
    min_clearance_m: float
    frames: int
    decided: int
    missed_frames: int
    stops: int
    backward_frames: int
    mean_abs_angle_change_deg: float
    max_abs_angle_change_deg: float
    sim_time_s: float
    end_pose: dict[str, float]
    mode: str
    path_digest: str
    fps: float
    wall_s: float
    #: output periods in which the safety monitor stopped / slowed the robot, or stopped
    #: it for want of a fresh scan (all 0 without --monitor)
    monitor_stops: int = 0
    monitor_slows: int = 0
    monitor_no_scan: int = 0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class RunResult:
    summary: Summary
    frames: list[FrameRecord]
    #: per tick: x, y, the action being driven (None before the first decision)
    path: list[tuple[float, float, str | None]]
    collision_point: tuple[float, float] | None


class InProcessLink:
    """The disparity and decide logic called directly (no bus): for tests and quick runs.
    ``decide(frame) -> Direction`` does the work; ``wait`` returns its answer."""

    def __init__(self, decide: Callable[..., Direction], *, odom: bool = False) -> None:
        self._decide = decide
        self._odom = odom
        self._pending: list[Direction] = []
        self._answers: dict[int, Direction] = {}

    def send(self, seq: int, frame: StereoFrame, stamp_ns: int,
             odom: Pose2D | None = None) -> None:
        d = (self._decide(seq, frame, stamp_ns, odom) if self._odom
             else self._decide(seq, frame, stamp_ns))
        self._answers[seq] = d
        self._pending.append(d)

    def scan(self, seq: int) -> ScanLike | None:
        scans = getattr(self._decide, "scans", None)
        return None if scans is None else scans.pop(seq, None)

    def wait(self, seq: int, timeout_s: float) -> Direction | None:
        self._pending.clear()
        return self._answers.pop(seq, None)

    def poll(self) -> list[Direction]:
        out, self._pending = self._pending, []
        self._answers.clear()
        return out


def run(world: World, link: Link, params: SimParams = SimParams(), *,
        renderer: StereoRenderer | None = None,
        on_frame: Callable[[FrameRecord], None] | None = None,
        on_command: CommandSink | None = None,
        should_stop: Callable[[], bool] | None = None) -> RunResult:
    """Drive the robot through ``world`` for ``params.duration_s`` or until it collides;
    ``on_command`` sees every command driven (for a recording)."""
    renderer = renderer or StereoRenderer(world)
    vel = params.velocity
    smoother = VelocitySmoother(vel)
    dt = vel.period_s
    ticks = max(1, round(params.duration_s * vel.rate_hz))
    pose = world.robot.pose
    start = pose
    clearance, _ = world.clearance(pose.x, pose.y, world.robot.radius)
    min_clear = clearance
    frames: list[FrameRecord] = []
    path: list[tuple[float, float, str | None]] = [(pose.x, pose.y, None)]
    digest = hashlib.sha256()
    distance = 0.0
    collided, hit, collision_t = False, None, None
    next_frame = 0          # index of the next due frame on the fps grid
    sent = 0                # pairs published (the seq of the next one)
    realtime = params.mode == "realtime"
    wall0 = time.monotonic()
    pending: dict[int, FrameRecord] = {}
    monitor = None if params.monitor is None else SafetyMonitor(params.monitor)
    mount = camera_block(world)          # where the scans' origin sits on the robot
    odom = Pose2D(start.x, start.y, math.radians(start.yaw_deg))
    signs = np.random.default_rng([world.seed, 0x0D0]).choice([-1.0, 1.0], size=2)
    bias_m, bias_rad = signs[0] * params.odom_noise_m, signs[1] * params.odom_noise_rad
    odom_at: dict[int, Pose2D] = {}
    if realtime:
        # the clock starts when this process is warm: a process's first render compiles
        # (or loads from numba's cache) the render kernels, seconds on a loaded machine,
        # which would make the run's first frames late (skipped, and then sent faster than
        # the services can take them); the link's own warm-up, if it has one, after it
        renderer.render(pose, 0)
        warm_up = getattr(link, "warm_up", None)
        if warm_up is not None:
            warm_up()
        wall0 = time.monotonic()
    tick = 0
    for tick in range(ticks):
        if should_stop is not None and should_stop():
            break
        t = tick * dt
        if realtime:
            delay = wall0 + t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            for d in link.poll():
                rec = pending.pop(d.seq, None)
                # as the drive service: it steers until it is max-age old by its capture
                captured = frames[d.seq].t_s if 0 <= d.seq < len(frames) else t
                smoother.update(d, t, valid_until_s=captured + MAX_AGE_S)
                if rec is not None and not d.stale:
                    frames[rec.seq] = _decided(rec, d)
            if monitor is not None:
                # as drive's own scan subscriber: each scan when it arrives, whether its
                # direction came before it, after it or not at all, placed at its capture
                for seq in sorted(odom_at):
                    if frames[seq].t_s < t - MAX_AGE_S:       # too old to be taken
                        del odom_at[seq]
                    elif _monitor_scan(monitor, link, seq, frames[seq].t_s, odom_at[seq],
                                       mount):
                        del odom_at[seq]
        due = 0
        while next_frame * vel.rate_hz <= tick * params.fps + 1e-9:
            next_frame += 1
            due += 1
        if due:
            if realtime and due > 1:
                log.debug("%d frame(s) skipped: the loop is behind", due - 1)
            frame = renderer.render(pose, sent)
            link.send(sent, frame, time.time_ns(), odom=odom)
            if monitor is not None:
                odom_at[sent] = odom
            rec = FrameRecord(sent, t, pose, None, None, None)
            frames.append(rec)
            if realtime:
                pending[sent] = rec
            else:
                answer = link.wait(sent, params.frame_timeout_s)
                if answer is not None and answer.seq == sent and not answer.stale:
                    smoother.update(answer, t, valid_until_s=t + MAX_AGE_S)
                    frames[-1] = _decided(rec, answer)
                if monitor is not None:
                    _monitor_scan(monitor, link, sent, t, odom_at.pop(sent, None), mount)
            if on_frame is not None and not realtime:
                on_frame(frames[-1])
            sent += 1
        linear, angular = smoother.step(t)
        reason = ""
        if monitor is not None:
            verdict = monitor.check(linear, angular, t, odom)
            if verdict.linear_mps == 0.0 and linear != 0.0:      # as drive: ramp from the stop
                smoother.held_to(0.0, verdict.angular_radps)
            linear, angular = verdict.linear_mps, verdict.angular_radps
            if verdict.action != "pass":
                reason = f"monitor {verdict.action}: {verdict.reason}"
        if on_command is not None:
            _command(on_command, smoother, t, linear, angular, reason)
        motion = move(world, pose, linear, angular, dt)
        odom = _odometry(odom, pose, motion.pose, bias_m, bias_rad)
        distance += abs(linear) * dt if not motion.collided else math.hypot(
            motion.pose.x - pose.x, motion.pose.y - pose.y)
        pose = motion.pose
        min_clear = min(min_clear, motion.min_clearance_m)
        last = smoother.last_direction
        path.append((pose.x, pose.y, None if last is None else last.action))
        digest.update(struct.pack("<3d", pose.x, pose.y, pose.yaw_deg))
        if motion.collided:
            collided, hit, collision_t = True, motion.hit, t + dt
            break
    if on_command is not None:     # as drive on exit: the last command is zero
        on_command((tick + 1) * dt, 0.0, 0.0, True, EXIT_REASON)
    if realtime:       # decisions still in flight get a short grace period
        deadline = time.monotonic() + 0.3
        while pending and time.monotonic() < deadline:
            for d in link.poll():
                rec = pending.pop(d.seq, None)
                if rec is not None and not d.stale:
                    frames[rec.seq] = _decided(rec, d)
            time.sleep(0.01)
    wall = time.monotonic() - wall0
    summary = _summarise(frames, distance, start, pose, min_clear, collided, hit, collision_t,
                         (tick + 1) * dt, params.mode, digest.hexdigest()[:16], wall)
    if monitor is not None:
        summary = dataclasses.replace(summary, monitor_stops=monitor.counts["stop"],
                                      monitor_slows=monitor.counts["slow"],
                                      monitor_no_scan=monitor.counts["no_scan"])
    return RunResult(summary, frames, path, (pose.x, pose.y) if collided else None)


def _command(sink: CommandSink, smoother: VelocitySmoother, t_s: float, linear: float,
             angular: float, reason: str) -> None:
    """Tell ``sink`` one tick's command, stale and reason as drive would mark it."""
    last = smoother.last_direction
    why = ("no direction yet" if last is None
           else f"decide: {last.reason or 'stale'}" if last.stale else "")
    zero = linear == 0.0 and angular == 0.0
    if why and not reason:
        reason = why if zero else f"slowing down: {why}"
    elif not reason and last is not None and last.action == "stop":
        reason = "stop decision"
    sink(t_s, linear, angular, bool(zero and (why or reason.startswith("monitor no_scan"))),
         reason)


def _monitor_scan(monitor: SafetyMonitor, link: Link, seq: int, t_s: float,
                  odom: Pose2D | None, camera: Camera) -> bool:
    """Give the monitor the scan of frame ``seq`` if it has come (True)."""
    scan = link.scan(seq)
    if scan is not None:
        monitor.add_scan(scan, t_s, odom, mount_x_m=camera.mount_x_m or 0.0,
                         mount_y_m=camera.mount_y_m or 0.0)
    return scan is not None


def _odometry(odom: Pose2D, before: Pose, after: Pose, bias_m: float, bias_rad: float
              ) -> Pose2D:
    """Odometry after the robot moved from ``before`` to ``after``: the true motion in the
    robot's frame, its length off by ``bias_m`` per metre, its turn by ``bias_rad`` per
    radian (and ``bias_m`` radians per metre driven), applied to the odometry pose."""
    yaw0 = math.radians(before.yaw_deg)
    dx, dy = after.x - before.x, after.y - before.y
    fwd = math.cos(yaw0) * dx + math.sin(yaw0) * dy
    side = -math.sin(yaw0) * dx + math.cos(yaw0) * dy
    dyaw = math.radians((after.yaw_deg - before.yaw_deg + 180.0) % 360.0 - 180.0)
    dist = math.hypot(fwd, side)
    scale = 1.0 + bias_m
    yaw_mid = odom.yaw + 0.5 * dyaw * (1.0 + bias_rad)
    c, s = math.cos(yaw_mid - 0.5 * dyaw), math.sin(yaw_mid - 0.5 * dyaw)
    x = odom.x + scale * (c * fwd - s * side)
    y = odom.y + scale * (s * fwd + c * side)
    yaw = odom.yaw + dyaw * (1.0 + bias_rad) + bias_m * dist
    return Pose2D(x, y, (yaw + math.pi) % (2.0 * math.pi) - math.pi)


def _decided(rec: FrameRecord, d: Direction) -> FrameRecord:
    return FrameRecord(rec.seq, rec.t_s, rec.pose, d.action, float(d.angle_deg),
                       (float(d.left_pct), float(d.center_pct), float(d.right_pct)))


def _summarise(frames: list[FrameRecord], distance: float, start: Pose, end: Pose,
               min_clear: float, collided: bool, hit: int | None, collision_t: float | None,
               sim_time: float, mode: str, digest: str, wall: float) -> Summary:
    decided = [f for f in frames if f.action is not None]
    changes = [abs(b.angle_deg - a.angle_deg)  # type: ignore[operator]
               for a, b in itertools.pairwise(decided)]
    stops, halted = 0, False
    for f in frames:
        now = f.action in _HALTS
        if now and not halted:
            stops += 1
        halted = now
    return Summary(
        collided=collided,
        collision_time_s=None if collision_t is None else round(collision_t, 6),
        collision_with=None if not collided else ("wall" if hit is None
                                                  else f"obstacles[{hit}]"),
        distance_m=round(distance, 6),
        displacement_m=round(math.hypot(end.x - start.x, end.y - start.y), 6),
        min_clearance_m=round(min_clear, 6),
        frames=len(frames), decided=len(decided), missed_frames=len(frames) - len(decided),
        stops=stops, backward_frames=sum(1 for f in frames if f.action == "backward"),
        mean_abs_angle_change_deg=round(float(np.mean(changes)), 6) if changes else 0.0,
        max_abs_angle_change_deg=round(max(changes), 6) if changes else 0.0,
        sim_time_s=round(sim_time, 6),
        end_pose={"x": round(end.x, 6), "y": round(end.y, 6), "yaw_deg": round(end.yaw_deg, 6)},
        mode=mode, path_digest=digest,
        fps=round(len(frames) / wall, 2) if wall > 0 else 0.0, wall_s=round(wall, 3))


# --------------------------------------------------------------------------- the plot

#: BGR colours of the path by the action being driven
ACTION_COLOURS: dict[str | None, tuple[int, int, int]] = {
    "forward": (60, 170, 60), "left": (200, 110, 20), "right": (0, 140, 255),
    "backward": (40, 40, 220), "stop": (120, 120, 120), None: (160, 160, 160)}


def plot_run(world: World, result: RunResult, *, max_side_px: int = 800) -> np.ndarray:
    """A top-down BGR picture: arena, obstacles, the path coloured by action, start, end,
    the collision point (a red cross) and the summary's headline, on metre axes (x to the
    right, y up, ticks and grid every metre or two), with a 1 m scale bar and the robot's
    heading as arrows: at the start (the world's ``yaw_deg``) and at the end (the way it
    last moved; backwards, the other way)."""
    import cv2

    xs = [p[0] for p in result.path]
    ys = [p[1] for p in result.path]
    a = world.arena
    if a.walls:
        x0, x1, y0, y1 = a.x_min, a.x_max, a.y_min, a.y_max
    else:
        pts_x = xs + [o.x for o in world.obstacles]
        pts_y = ys + [o.y for o in world.obstacles]
        x0, x1 = min(pts_x) - 1.0, max(pts_x) + 1.0
        y0, y1 = min(pts_y) - 1.0, max(pts_y) + 1.0
    margin, left, top, bottom = 20, 48, 30, 58      # room for the legend, ticks, summary
    scale = (max_side_px - left - margin) / max(x1 - x0, y1 - y0)
    width = math.ceil((x1 - x0) * scale) + left + margin
    height = math.ceil((y1 - y0) * scale) + top + bottom
    img = np.full((height, width, 3), 255, np.uint8)

    def px(x: float, y: float) -> tuple[int, int]:   # x to the right, y up
        return (round(left + (x - x0) * scale), round(top + (y1 - y) * scale))

    font, grey = cv2.FONT_HERSHEY_SIMPLEX, (120, 120, 120)
    step = 1.0 if max(x1 - x0, y1 - y0) <= 12 else 2.0
    for gx in np.arange(math.ceil(x0 / step) * step, x1 + 1e-9, step):
        (u, v0), (_, v1) = px(gx, y0), px(gx, y1)
        cv2.line(img, (u, v1), (u, v0), (235, 235, 235), 1)
        cv2.putText(img, f"{gx:g}", (u - 6, v0 + 14), font, 0.35, grey, 1, cv2.LINE_AA)
    for gy in np.arange(math.ceil(y0 / step) * step, y1 + 1e-9, step):
        (u0, v), (u1, _) = px(x0, gy), px(x1, gy)
        cv2.line(img, (u0, v), (u1, v), (235, 235, 235), 1)
        cv2.putText(img, f"{gy:g}", (u0 - 28, v + 4), font, 0.35, grey, 1, cv2.LINE_AA)
    cv2.putText(img, "x (m)", (px(x1, y0)[0] - 34, px(x1, y0)[1] + 28), font, 0.4, grey, 1,
                cv2.LINE_AA)
    cv2.putText(img, "y (m)", (4, top - 8), font, 0.4, grey, 1, cv2.LINE_AA)
    # a 1 m scale bar, bottom left under the axis labels
    sx, sy = left, px(x0, y0)[1] + 28
    cv2.line(img, (sx, sy), (sx + round(scale), sy), (0, 0, 0), 2)
    for end in (sx, sx + round(scale)):
        cv2.line(img, (end, sy - 4), (end, sy + 4), (0, 0, 0), 1)
    cv2.putText(img, "1 m", (sx + round(scale) + 6, sy + 4), font, 0.4, (0, 0, 0), 1,
                cv2.LINE_AA)

    if a.walls:
        cv2.rectangle(img, px(a.x_min, a.y_max), px(a.x_max, a.y_min), (0, 0, 0), 2)
    for i, ob in enumerate(world.obstacles):
        if isinstance(ob, Box):
            poly = np.array([px(x, y) for x, y in ob.corners()], np.int32)
            cv2.fillPoly(img, [poly], (150, 150, 150))
        else:
            cv2.circle(img, px(ob.x, ob.y), max(1, round(ob.radius * scale)),
                       (150, 150, 150), -1, cv2.LINE_AA)
        cv2.putText(img, str(i), px(ob.x, ob.y), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1,
                    cv2.LINE_AA)
    for (xa, ya, _), (xb, yb, act) in zip(result.path, result.path[1:], strict=False):
        cv2.line(img, px(xa, ya), px(xb, yb), ACTION_COLOURS.get(act, (0, 0, 0)), 2,
                 cv2.LINE_AA)
    r = max(2, round(world.robot.radius * scale))
    cv2.circle(img, px(xs[0], ys[0]), r, (0, 160, 0), 1, cv2.LINE_AA)
    cv2.circle(img, px(xs[-1], ys[-1]), r, (0, 0, 0), 1, cv2.LINE_AA)

    def heading(x: float, y: float, yaw_rad: float, colour: tuple[int, int, int]) -> None:
        tip = (x + 2.2 * world.robot.radius * math.cos(yaw_rad),
               y + 2.2 * world.robot.radius * math.sin(yaw_rad))
        cv2.arrowedLine(img, px(x, y), px(*tip), colour, 2, cv2.LINE_AA, tipLength=0.35)

    heading(xs[0], ys[0], math.radians(world.robot.yaw_deg), (0, 160, 0))
    moves = [(xa, ya, xb, yb, act) for (xa, ya, _), (xb, yb, act)
             in zip(result.path, result.path[1:], strict=False)
             if math.hypot(xb - xa, yb - ya) > 1e-6]
    if moves:
        xa, ya, xb, yb, act = moves[-1]
        yaw = math.atan2(yb - ya, xb - xa) + (math.pi if act == "backward" else 0.0)
        heading(xs[-1], ys[-1], yaw, (0, 0, 0))
    if result.collision_point is not None:
        cx, cy = px(*result.collision_point)
        arm = max(6, r)
        cv2.line(img, (cx - arm, cy - arm), (cx + arm, cy + arm), (0, 0, 255), 2, cv2.LINE_AA)
        cv2.line(img, (cx - arm, cy + arm), (cx + arm, cy - arm), (0, 0, 255), 2, cv2.LINE_AA)
    s = result.summary
    head = (f"COLLIDED at {s.collision_time_s:.1f} s" if s.collided else "no collision")
    text = (f"{head}  {s.distance_m:.1f} m  clearance {s.min_clearance_m:.2f} m  stops {s.stops}")
    cv2.putText(img, text, (left, height - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1,
                cv2.LINE_AA)
    x = width - margin - 5 * 72
    for name in ("forward", "left", "right", "backward", "stop"):
        cv2.line(img, (x, 10), (x + 14, 10), ACTION_COLOURS[name], 3)
        cv2.putText(img, name, (x + 17, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1,
                    cv2.LINE_AA)
        x += 72
    return img


def camera_block(world: World) -> Camera:
    """The camera block of the simulated rig's pairs: focal length, baseline and its
    mounting (height, pitch, and where the camera sits in base_link). The rig's optical
    centres straddle the robot's centre, so the left one -- the disparity map's reference
    view, the scan's origin -- is half a baseline to the left: ``mount_y_m = B / 2``.
    (Taken as 0, every scan point lands half a baseline, 6 cm, to the right of where it
    is: the left flank of an obstacle on the right vanishes from the planner's and the
    monitor's map.)"""
    rig = world.camera
    return Camera(rig.focal_px, rig.baseline_m, height_m=rig.height_m,
                  pitch_deg=rig.pitch_deg, mount_x_m=0.0, mount_y_m=0.5 * rig.baseline_m)


def local_decider(robot: str = "sim", *, stereo_params: Any = None, decide_params: Any = None,
                  world: World | None = None) -> Callable[[int, StereoFrame, int], Direction]:
    """The disparity and decide services' logic in this process, message by message (the
    same functions the services call): for :class:`InProcessLink`."""
    from stereonav.common.logic.decide import DecideParams, decide_from_disparity
    from stereonav.common.logic.disparity import DEFAULT_STEREO, process_pair
    from stereonav.common.wire import images, messages

    sp = stereo_params or DEFAULT_STEREO
    dp = decide_params or DecideParams()
    system = dp.system()
    camera = None if world is None else camera_block(world)

    def decide(seq: int, frame: StereoFrame, stamp_ns: int) -> Direction:
        pair = images.pair_from_images(frame.left, frame.right, robot=robot, seq=seq,
                                         stamp_ns=stamp_ns, camera=camera)
        disp = process_pair(messages.decode_pair(messages.encode_pair(pair)), sp)
        return decide_from_disparity(disp, dp, system=system)

    return decide


class LocalPlanner:
    """A decider in this process for any ``--planner``, with the scans it computed kept
    for the monitor (:meth:`InProcessLink.scan`): ``paper`` (the services' fuzzy decision,
    unchanged), ``footprint`` (decide's footprint planner on the frame's scan at the
    odometry pose) or ``truth`` (the same planner on the world's true map: the upper bound).
    ``exact``: the renderer's exact disparity instead of the stereo method (fast, for
    development). Its clock is the frame's simulated time (``seq / fps``), so runs repeat."""

    def __init__(self, world: World, planner: str = "footprint", *, fps: float = 10.0,
                 exact: bool = False, planner_params: Any = None, robot: str = "sim",
                 stereo_params: Any = None, decide_params: Any = None) -> None:
        from stereonav.common.logic.decide import DecideParams, FootprintDecider, ScanSettings
        from stereonav.common.logic.disparity import DEFAULT_STEREO

        if planner not in ("paper", "footprint", "truth"):
            raise WorldError(f"planner must be paper, footprint or truth, got {planner!r}")
        self.world, self.planner, self.fps, self.exact, self.robot = (
            world, planner, fps, exact, robot)
        self.stereo = stereo_params or DEFAULT_STEREO
        self.params = decide_params or DecideParams()
        self.system = self.params.system()
        self.camera = camera_block(world)
        settings = ScanSettings()
        self.footprint = FootprintDecider(planner_params, settings, self.params)
        self.settings = settings
        self.scans: dict[int, Any] = {}
        self._truth: np.ndarray | None = None

    def _disparity(self, seq: int, frame: StereoFrame, stamp_ns: int) -> Any:
        from stereonav.common.logic.disparity import process_pair
        from stereonav.common.wire import images, messages

        if self.exact:
            d = np.clip(np.rint(frame.disparity), 0, self.stereo.max_disparity - 1)
            return images.disparity_from_array(d.astype(np.uint8), robot=self.robot, seq=seq,
                                               stamp_ns=stamp_ns,
                                               max_disparity=self.stereo.max_disparity,
                                               camera=self.camera)
        pair = images.pair_from_images(frame.left, frame.right, robot=self.robot, seq=seq,
                                         stamp_ns=stamp_ns, camera=self.camera)
        return process_pair(messages.decode_pair(messages.encode_pair(pair)), self.stereo)

    def truth_points(self) -> np.ndarray:
        """Odometry-frame (= world-frame) centres of the cells the world occupies."""
        if self._truth is None:
            cell = self.footprint.planner.grid.params.cell_m
            a = self.world.arena
            xs = np.arange(a.x_min - 0.5, a.x_max + 0.5, cell) + cell / 2
            ys = np.arange(a.y_min - 0.5, a.y_max + 0.5, cell) + cell / 2
            pts = [(x, y) for x in xs for y in ys
                   if self.world.clearance(float(x), float(y), 0.0)[0] <= cell / 2]
            self._truth = np.array(pts, np.float64).reshape(-1, 2)
        return self._truth

    def __call__(self, seq: int, frame: StereoFrame, stamp_ns: int,
                 odom: Pose2D | None = None) -> Direction:
        from stereonav.common.logic.decide import decide_from_disparity, scan_of

        sim_ns = round(seq / self.fps * 1e9)
        disp = self._disparity(seq, frame, sim_ns)
        if self.planner == "paper":
            self.scans[seq] = scan_of(disp, self.settings, self.params)
            d = decide_from_disparity(disp, self.params, system=self.system)
        elif self.planner == "footprint":
            d = self.footprint.decide(disp, odom)
            self.scans[seq] = self.footprint.last_scan
        else:
            assert odom is not None
            planner = self.footprint.planner
            planner.grid.recentre(odom)
            planner.grid.logodds[:] = -planner.grid.params.limit
            pts = self.truth_points()
            planner.grid.mark(pts[:, 0], pts[:, 1], planner.grid.params.limit)
            cmd = planner.step(None, odom, seq / self.fps)
            base = decide_from_disparity(disp, self.params, system=self.system)
            d = dataclasses.replace(base, action=cmd.action, angle_deg=cmd.angle_deg,
                                    backward=1.0 if cmd.linear_mps < 0 else 0.0,
                                    linear_mps=float(cmd.linear_mps),
                                    angular_radps=float(cmd.angular_radps), reason=cmd.reason)
            self.scans[seq] = scan_of(disp, self.settings, self.params)
        return dataclasses.replace(d, seq=seq, stamp_ns=stamp_ns)
