"""The closed loop without Zenoh: reproducibility, collisions, the summary, the plot."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stereonav.common.sim.run import (
    FrameRecord,
    InProcessLink,
    SimParams,
    _summarise,
    local_decider,
    plot_run,
    run,
)
from stereonav.common.sim.world import (
    Arena,
    Cylinder,
    Pose,
    RobotStart,
    World,
    WorldError,
    random_world,
)
from stereonav.common.wire.messages import Direction


def _fixed(action: str, angle: float = 0.0):
    def decide(seq: int, frame: object, stamp_ns: int) -> Direction:
        return Direction(robot="sim", seq=seq, stamp_ns=stamp_ns, angle_deg=angle,
                         backward=0.5, action=action, left_pct=0.0, center_pct=0.0,
                         right_pct=0.0, latency_ms=0.0)
    return decide


SMALL = dataclasses.replace(random_world(5, 6), camera=dataclasses.replace(
    random_world(5, 6).camera, width=160, height=120, focal_px=138.5))


def test_lockstep_runs_repeat_bit_for_bit() -> None:
    params = SimParams(duration_s=2.0, fps=5.0)
    world = random_world(2, 8)
    a = run(world, InProcessLink(local_decider(world=world)), params)
    b = run(world, InProcessLink(local_decider(world=world)), params)
    strip = {"fps", "wall_s"}
    sa = {k: v for k, v in a.summary.to_json().items() if k not in strip}
    sb = {k: v for k, v in b.summary.to_json().items() if k not in strip}
    assert sa == sb
    assert a.path == b.path and a.summary.frames == 10 and a.summary.decided == 10
    assert a.summary.distance_m > 0.4                # it drove (0.3 m/s at most)


def test_driving_straight_into_a_cylinder_collides_where_the_disc_touches_it() -> None:
    world = World(Arena(-5, 5, -5, 5), (Cylinder(1.5, 0.0, 0.3, 1.0),),
                  camera=SMALL.camera)
    result = run(world, InProcessLink(_fixed("forward")), SimParams(duration_s=20, fps=5))
    s = result.summary
    assert s.collided and s.collision_with == "obstacles[0]"
    assert result.collision_point is not None
    assert result.collision_point[0] == pytest.approx(1.5 - 0.55, abs=0.011)
    assert s.min_clearance_m <= 0 and s.distance_m == pytest.approx(0.95, abs=0.011)
    # 0.3 m/s after the smoother's ramp: about 3.2 s
    assert 3.0 < s.collision_time_s < 3.6
    img = plot_run(world, result)
    assert img.ndim == 3 and (img[..., 2] > 200).any() and img.shape[1] == 800


def test_the_plot_has_metre_axes_a_scale_bar_and_the_heading() -> None:
    world = World(Arena(-5, 5, -5, 5), robot=RobotStart(yaw_deg=90.0), camera=SMALL.camera)
    result = run(world, InProcessLink(_fixed("forward")), SimParams(duration_s=2, fps=5))
    img = plot_run(world, result)
    scale = (800 - 48 - 20) / 10.0                      # px per metre (layout of plot_run)
    bar_y = 30 + round(10 * scale) + 28
    bar = img[bar_y, 48:48 + round(scale)]
    assert (bar.sum(axis=1) < 100).all()                 # the 1 m bar, black, 1 m long
    assert (img[bar_y, 48 + round(scale) + 40:48 + round(scale) + 60] > 200).all()
    # the start heading: yaw 90 deg points up (+y): green pixels above the start circle
    sx, sy = 48 + round(5 * scale), 30 + round(5 * scale)
    above = img[sy - round(2.2 * 0.25 * scale):sy - round(0.25 * scale) - 2, sx]
    assert ((above[:, 1] > 120) & (above[:, 2] < 80)).any()
    # grid lines every metre (light grey) between the walls
    assert tuple(img[30 + round(2.5 * scale), 48 + round(1 * scale)]) == (235, 235, 235)


def test_a_decider_that_never_answers_leaves_the_robot_still() -> None:
    class Silent(InProcessLink):
        def wait(self, seq: int, timeout_s: float) -> Direction | None:
            return None

    world = World(Arena(-5, 5, -5, 5), camera=SMALL.camera)
    s = run(world, Silent(_fixed("forward")), SimParams(duration_s=1.0, fps=5,
                                                        frame_timeout_s=0.01)).summary
    assert (s.frames, s.decided, s.missed_frames, s.distance_m) == (5, 0, 5, 0.0)
    assert s.stops == 1                                  # one episode without a decision


def test_the_summary_counts_stops_as_episodes_and_angle_changes() -> None:
    acts = ["forward", "backward", "backward", "forward", None, "stop", "left"]
    angles = [0.0, 2.0, 2.0, 0.0, None, 0.0, -20.0]
    frames = [FrameRecord(i, i * 0.1, Pose(0, 0, 0), a, g, None)
              for i, (a, g) in enumerate(zip(acts, angles, strict=True))]
    s = _summarise(frames, 1.0, Pose(0, 0, 0), Pose(1, 0, 0), 0.5, False, None, None, 0.7,
                   "lockstep", "x", 1.0)
    assert s.stops == 2 and s.backward_frames == 2 and s.missed_frames == 1
    assert s.max_abs_angle_change_deg == 20.0
    assert s.mean_abs_angle_change_deg == pytest.approx(np.mean([2, 0, 2, 0, 20]))


def test_realtime_mode_paces_by_the_clock() -> None:
    world = World(Arena(-5, 5, -5, 5), camera=SMALL.camera)
    s = run(world, InProcessLink(_fixed("forward")), SimParams(duration_s=0.5, fps=10,
                                                               mode="realtime")).summary
    assert s.wall_s >= 0.45 and s.frames == 5 and s.decided == 5 and s.mode == "realtime"


def test_a_realtime_run_starts_its_clock_when_the_renderer_is_warm() -> None:
    """A process's first render loads the render kernels (seconds under load). Counted in
    the run, the frames due meanwhile went out in a burst once it ended (on the bus: faster
    than the services take them, so decisions were missed); done before the clock starts,
    the frames go out a frame period apart. The link's warm-up (if it has one) runs before
    the clock too."""
    import time

    from stereonav.common.sim.render import StereoRenderer

    world = World(Arena(-5, 5, -5, 5), camera=SMALL.camera)

    class Cold(StereoRenderer):
        renders = 0

        def render(self, pose, frame=0):  # type: ignore[no-untyped-def]
            Cold.renders += 1
            if Cold.renders == 1:
                time.sleep(1.0)            # five frame periods at 5 fps
            return super().render(pose, frame)

    sent: list[float] = []

    class Timed(InProcessLink):
        warmed = 0

        def warm_up(self) -> None:
            Timed.warmed += 1

        def send(self, seq, frame, stamp_ns, odom=None):  # type: ignore[no-untyped-def]
            sent.append(time.monotonic())
            super().send(seq, frame, stamp_ns, odom)

    s = run(world, Timed(_fixed("forward")), SimParams(duration_s=1.0, fps=5,
                                                       mode="realtime"),
            renderer=Cold(world)).summary
    assert s.frames == 5 and s.decided == 5 and s.missed_frames == 0
    assert sent[4] - sent[1] >= 0.4         # 0.6 s apart, not a burst
    assert Timed.warmed == 1 and Cold.renders == 6
    assert s.wall_s < 1.5                                # the warm-up is not the run's


def test_bad_run_parameters_say_what_to_change() -> None:
    with pytest.raises(WorldError, match="--fps must be in"):
        SimParams(fps=50)
    with pytest.raises(WorldError, match="--duration must be > 0"):
        SimParams(duration_s=0)


class _FirstFrameOnly:
    """A link that answers frame 0 (forward) and then never again: missed frames."""

    def send(self, seq: int, frame: object, stamp_ns: int, odom: object = None) -> None:
        self.stamp_ns = stamp_ns

    def wait(self, seq: int, timeout_s: float) -> Direction | None:
        return _fixed("forward")(0, None, self.stamp_ns) if seq == 0 else None

    def poll(self) -> list[Direction]:
        return []

    def scan(self, seq: int) -> None:
        return None


def test_a_lone_direction_steers_until_it_is_drive_max_age_old_then_the_robot_stops() -> None:
    world = World(Arena(-5, 5, -5, 5), camera=SMALL.camera)
    s = run(world, _FirstFrameOnly(), SimParams(duration_s=2.0, fps=5)).summary
    # 11 ticks of 50 ms up to 0.5 s (0.125, 0.25, then 0.3 m/s): 0.154 m; with the 1 s
    # timeout alone it drove 21 ticks, 0.304 m
    assert s.frames == 10 and s.decided == 1 and not s.collided
    assert s.distance_m == pytest.approx(0.15375)


@pytest.mark.slow
def test_the_monitor_stops_the_papers_blind_forward_before_a_wall() -> None:
    from stereonav.common.planning.monitor import MonitorParams
    from stereonav.common.sim.run import LocalPlanner

    world = World(Arena(-1, 2.0, -3, 3), robot=random_world(0).robot.__class__(0, 0, 0, 0.25),
                  camera=dataclasses.replace(SMALL.camera, noise_std=0.0))
    # the paper's forward everywhere (a fixed decider), with the scans of the frames
    local = LocalPlanner(world, "paper", fps=5, exact=True)

    def forward(seq: int, frame, stamp_ns: int, odom=None) -> Direction:
        local(seq, frame, stamp_ns, odom)
        return _fixed("forward")(seq, frame, stamp_ns)

    forward.scans = local.scans  # type: ignore[attr-defined]
    blind = run(world, InProcessLink(forward, odom=True), SimParams(duration_s=8.0, fps=5))
    assert blind.summary.collided and blind.summary.collision_with == "wall"
    safe = run(world, InProcessLink(forward, odom=True),
               SimParams(duration_s=8.0, fps=5, monitor=MonitorParams()))
    s = safe.summary
    assert not s.collided and s.monitor_stops > 0 and 0.0 < s.min_clearance_m < 0.2


def test_odometry_drift_is_per_metre_and_per_radian() -> None:
    from stereonav.common.planning.geometry import Pose2D
    from stereonav.common.sim.run import _odometry

    odom = Pose2D(0.0, 0.0, 0.0)
    exact = _odometry(odom, Pose(0, 0, 0), Pose(1.0, 0, 0), 0.0, 0.0)
    assert (exact.x, exact.y, exact.yaw) == pytest.approx((1.0, 0.0, 0.0))
    drift = _odometry(odom, Pose(0, 0, 0), Pose(1.0, 0, 0), 0.02, 0.0)
    assert drift.x == pytest.approx(1.02) and drift.yaw == pytest.approx(0.02)
    turn = _odometry(odom, Pose(0, 0, 0), Pose(0, 0, 90.0), 0.0, 0.02)
    assert turn.yaw == pytest.approx(math.pi / 2 * 1.02)


def test_on_command_sees_every_tick_driven_then_the_exit_zero_and_changes_nothing() -> None:
    world = World(Arena(-5, 5, -5, 5), camera=SMALL.camera)
    params = SimParams(duration_s=1.0, fps=5)
    seen: list[tuple[float, float, float, bool, str]] = []
    plain = run(world, InProcessLink(_fixed("forward")), params)
    heard = run(world, InProcessLink(_fixed("forward")), params,
                on_command=lambda *cmd: seen.append(cmd))
    assert heard.summary.path_digest == plain.summary.path_digest
    assert len(seen) == 20 + 1                       # 20 ticks of 50 ms, then the exit zero
    assert [c[0] for c in seen[:3]] == pytest.approx([0.0, 0.05, 0.1])
    # 0.125 m/s per tick up to 0.3 m/s, the robot's path length is what it was told
    assert [c[1] for c in seen[:4]] == pytest.approx([0.125, 0.25, 0.3, 0.3])
    assert sum(c[1] for c in seen[:-1]) * 0.05 == pytest.approx(heard.summary.distance_m)
    assert seen[-1] == (1.0, 0.0, 0.0, True, "drive service exiting")
    assert not any(c[3] for c in seen[:-1])


def test_commands_without_a_direction_are_stale_zeros_saying_why() -> None:
    seen: list[tuple[float, float, float, bool, str]] = []
    run(World(Arena(-5, 5, -5, 5), camera=SMALL.camera), _FirstFrameOnly(),
        SimParams(duration_s=0.2, fps=5), on_command=lambda *cmd: seen.append(cmd))
    assert seen[0][1:] == (0.125, 0.0, False, "")        # frame 0's forward, at once
    silent = [c for c in seen if c[1] == 0.0]
    assert silent == [(0.2, 0.0, 0.0, True, "drive service exiting")]
    gone: list[tuple[float, float, float, bool, str]] = []

    class Silent(_FirstFrameOnly):
        def wait(self, seq: int, timeout_s: float) -> Direction | None:
            return None

    run(World(Arena(-5, 5, -5, 5), camera=SMALL.camera), Silent(),
        SimParams(duration_s=0.2, fps=5, frame_timeout_s=0.01),
        on_command=lambda *cmd: gone.append(cmd))
    assert [c[0] for c in gone] == pytest.approx([0.0, 0.05, 0.1, 0.15, 0.2])
    assert [c[1:] for c in gone[:4]] == [(0.0, 0.0, True, "no direction yet")] * 4


def test_the_scan_is_placed_from_the_left_camera_so_a_post_ahead_lies_on_the_centre_line(
        ) -> None:
    """The disparity map is the left view's: the scan's origin is the left optical centre,
    half a baseline left of the robot's centre (taken as the centre, everything the
    planner and the monitor see lay 6 cm to the right of where it is)."""
    from stereonav.common.planning.geometry import scan_points
    from stereonav.common.sim.render import render
    from stereonav.common.sim.run import LocalPlanner, camera_block
    from stereonav.common.sim.world import CameraRig

    world = World(Arena(-1.0, 6.0, -3.0, 3.0, walls=False), (Cylinder(1.5, 0.0, 0.05, 1.0),),
                  RobotStart(0.0, 0.0, 0.0), CameraRig(), seed=1)
    camera = camera_block(world)
    assert camera.mount_y_m == pytest.approx(world.camera.baseline_m / 2)
    local = LocalPlanner(world, "paper", fps=5, exact=True)
    local(0, render(world), 0)
    pts = scan_points(local.scans[0], camera.mount_x_m or 0.0, camera.mount_y_m or 0.0)
    post = pts[np.hypot(pts[:, 0] - 1.5, pts[:, 1]) < 0.3]
    assert post.size and abs(float(np.median(post[:, 1]))) < 0.02


class _ScanAfterDirection:
    """Realtime over a bus: each frame's direction arrives first, its scan a moment
    later (decide publishes them one after the other); here at the next poll."""

    def __init__(self) -> None:
        self._sent: list[tuple[int, int]] = []
        self._asked: set[int] = set()

    def send(self, seq: int, frame: object, stamp_ns: int, odom: object = None) -> None:
        self._sent.append((seq, stamp_ns))

    def wait(self, seq: int, timeout_s: float) -> Direction | None:
        return None

    def poll(self) -> list[Direction]:
        out = [_fixed("forward")(seq, None, stamp) for seq, stamp in self._sent]
        self._sent.clear()
        return out

    def scan(self, seq: int) -> object:
        from stereonav.common.perception.scan import Scan

        if seq not in self._asked:           # not here yet when its direction is
            self._asked.add(seq)
            return None
        half = math.radians(30)
        return Scan(-half, 2 * half / 60, 0.2, 3.0, np.full(61, np.inf, np.float32))


def test_realtime_the_monitor_takes_a_scan_that_arrives_after_its_direction() -> None:
    from stereonav.common.planning.monitor import MonitorParams

    world = World(Arena(-5, 5, -5, 5), camera=SMALL.camera)
    s = run(world, _ScanAfterDirection(), SimParams(duration_s=1.0, fps=10, mode="realtime",
                                                    monitor=MonitorParams())).summary
    # every scan reached the monitor: it never lacked a fresh one after the first
    assert s.monitor_no_scan <= 3 and s.distance_m > 0.15


@pytest.mark.slow
def test_the_footprint_planner_and_monitor_keep_the_flank_off_a_corner_seen_at_its_edge() -> None:
    """Random world 727 (the 700-749 table): the robot curves left between boxes 3 and 2
    at 18 s, box 3's lower corner beside its left flank. With the scan's edge erosion on
    (``ScanParams(edge_left_rays=3, edge_right_rays=1)``, the default for an hour) the
    corner's rays were unknown and the flank touched it (-0.002 m); the scan keeps its
    edges by default, and the run passes 0.089 m from it (stereo, lockstep)."""
    from stereonav.common.planning.monitor import MonitorParams
    from stereonav.common.sim.run import LocalPlanner

    world = random_world(727)
    local = LocalPlanner(world, "footprint", fps=5)
    result = run(world, InProcessLink(local, odom=True),
                 SimParams(duration_s=20.0, fps=5, monitor=MonitorParams()))
    s = result.summary
    assert not s.collided and s.min_clearance_m > 0.05
    assert s.displacement_m > 3.0


@pytest.mark.slow
@pytest.mark.parametrize(("monitor", "drift"), [
    (False, 0.0),
    # touched on the branch's merged main (09:00: the look turned the robot to the corner
    # from 0.3 m, nearer than the stereo sees, and the +inf rays cleared the box); with
    # doorway's beyond_unknown on (the freeze, 09:10) 0.168 m and 0.099 m
    (True, 0.02),
    (False, 0.02),
])
def test_vfh_mode_keeps_the_flank_off_727s_unseen_corner_with_drift_and_without_the_monitor(
        monitor: bool, drift: float) -> None:
    """Random world 727 again, in the two runs of the 700-749 table that touched box 3's
    lower corner (never in the view) and one more: without the monitor (touched at 14.7
    s), with it under 2 % odometry drift (17.4 s), and without it under drift. VFH+ mode
    now looks before its flank passes ground never seen near a seen obstacle, and the
    remembered points count the drift since they were seen: without drift it passes
    with a margin, and under drift on the frozen code (2026-12-20 09:10)."""
    from stereonav.common.planning.monitor import MonitorParams
    from stereonav.common.sim.run import LocalPlanner

    world = random_world(727)
    local = LocalPlanner(world, "footprint", fps=5)
    result = run(world, InProcessLink(local, odom=True),
                 SimParams(duration_s=20.0, fps=5, monitor=MonitorParams() if monitor else None,
                           odom_noise_m=drift, odom_noise_rad=drift))
    s = result.summary
    assert not s.collided and s.min_clearance_m > 0.05
    assert s.displacement_m > 3.0
