"""drive --monitor's loop: a stop held on the zone's edge does not creep, a released stop
ramps up from zero, and the last command is still zero."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from stereonav.common.logic.drive import EXIT_REASON, DriveLoop
from stereonav.common.logic.velocity import VelocityParams
from stereonav.common.planning.monitor import MonitorParams
from stereonav.common.wire.messages import Camera, Direction, Scan

NOW = 1_765_630_000_000_000_000          # the drive machine's wall clock, ns
MS = 1_000_000


def forward(seq: int, stamp_ns: int) -> Direction:
    return Direction(robot="r", seq=seq, stamp_ns=stamp_ns, angle_deg=0.0, backward=0.0,
                     action="forward", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                     latency_ms=1.0)


def wall_ahead(seq: int, stamp_ns: int, distance_m: float | None) -> Scan:
    """A 60 degree scan of a wall across the heading at ``distance_m`` (None: open floor)."""
    n, half = 61, math.radians(30)
    angles = -half + 2 * half / (n - 1) * np.arange(n)
    ranges = (np.full(n, np.inf) if distance_m is None
              else distance_m / np.cos(angles)).astype(np.float32)
    return Scan(robot="r", seq=seq, stamp_ns=stamp_ns, angle_min_rad=-half,
                angle_increment_rad=2 * half / (n - 1), range_min_m=0.05, range_max_m=5.0,
                ranges_m=ranges)


def test_a_held_stop_does_not_creep_and_a_released_one_ramps_from_zero() -> None:
    loop = DriveLoop("r", VelocityParams(), monitor=MonitorParams())
    wall_x = 0.9                         # odometry x of a wall across the path
    linear: list[float] = []
    for tick in range(640):              # 32 s at 20 Hz; a frame every 0.2 s
        wall_ns = NOW + tick * 50 * MS
        if tick % 4 == 0:
            frame = tick // 4
            loop.on_direction(forward(frame, wall_ns - 40 * MS), tick * 0.05, wall_ns)
            x = loop.integrator.pose.x_m
            jitter = 0.004 if frame % 2 else -0.004      # the scan's centimetre noise
            distance = None if tick >= 160 else wall_x - x + jitter
            loop.on_scan(wall_ahead(frame, wall_ns - 40 * MS, distance), wall_ns)
        linear.append(loop.tick(tick * 0.05, wall_ns).linear_x_mps)
    first_stop = linear.index(0.0)
    # once stopped at the zone's edge, the jittering wall never lets it creep on
    assert first_stop < 100 and all(v == 0.0 for v in linear[first_stop:160])
    assert loop.monitor is not None and loop.monitor.counts["stop"] >= 160 - first_stop - 10
    # the wall is gone at 8 s; this near the camera (under min_free_m: the stereo cannot
    # see free space there) only the memory's fading (memory_s) releases the stop, and the
    # robot goes on ramping up from zero at the smoother's acceleration, not at 0.3 m/s
    moving = [v for v in linear[160:] if v > 0.0]
    assert linear[160:400] == [0.0] * 240
    assert moving and moving[0] <= VelocityParams().max_accel_mps2 / 20 + 1e-9
    assert loop.final(NOW + 10_000 * MS).reason == EXIT_REASON
    assert loop.last is not None and loop.last.linear_x_mps == 0.0


def test_scans_are_placed_from_where_the_camera_sits() -> None:
    # a wall 0.3 m ahead of a camera mounted 0.2 m forward of the centre is 0.5 m from
    # the centre: 0.1 m of travel leaves the disc 0.15 m clear, no stop; taken from the
    # centre it is 0.05 m from the disc already: inside the stop zone
    for mount, stopped in (((0.2, 0.0), False), ((0.0, 0.0), True)):
        loop = DriveLoop("r", VelocityParams(), monitor=MonitorParams(), scan_mount_m=mount)
        loop.on_direction(forward(1, NOW - 40 * MS), 0.0, NOW)
        loop.on_scan(wall_ahead(1, NOW - 40 * MS, 0.3), NOW)
        cmd = loop.tick(0.0, NOW)
        assert (cmd.linear_x_mps == 0.0) == stopped, mount


def test_a_scans_own_camera_block_places_it_when_drive_is_not_told() -> None:
    # the same wall as above, 0.3 m ahead of the camera: the scan's block says the camera
    # sits 0.2 m forward, so no stop; drive's own flags (scan_mount_m) win over the block
    cam = Camera(277.0, 0.12, height_m=0.3, mount_x_m=0.2, mount_y_m=0.0)
    for mount, stopped in ((None, False), ((0.0, 0.0), True)):
        loop = DriveLoop("r", VelocityParams(), monitor=MonitorParams(), scan_mount_m=mount)
        loop.on_direction(forward(1, NOW - 40 * MS), 0.0, NOW)
        scan = dataclasses.replace(wall_ahead(1, NOW - 40 * MS, 0.3), camera=cam,
                                   max_disparity=64)
        loop.on_scan(scan, NOW)
        assert (loop.tick(0.0, NOW).linear_x_mps == 0.0) == stopped, mount
        assert loop.scans_without_rig == 0


def test_a_scans_rig_sets_where_the_monitor_may_see_free_space() -> None:
    # a 640 px rig (focal 554, baseline 0.12 m) at 32 disparities sees nothing nearer than
    # 1.06 x 554 x 0.12 / 32 = 2.2 m: its scans must not clear the floor nearer than that
    loop = DriveLoop("r", VelocityParams(), monitor=MonitorParams(), scan_mount_m=None,
                     scan_rig=True)
    scan = dataclasses.replace(wall_ahead(1, NOW - 40 * MS, None),
                               camera=Camera(554.0, 0.12, height_m=0.3), max_disparity=32)
    loop.on_scan(scan, NOW)
    assert loop.monitor is not None
    p = loop.monitor.params
    assert (p.focal_px, p.max_disparity_px, p.min_free_m) == (554.0, 32.0, 2.2)
    # a scan without a block keeps the last rig, and is counted
    loop.on_scan(wall_ahead(2, NOW - 20 * MS, None), NOW)
    assert loop.monitor.params.min_free_m == 2.2 and loop.scans_without_rig == 1
    # told by drive's flags (scan_rig False), the scans' rig is not taken
    told = DriveLoop("r", VelocityParams(), monitor=MonitorParams(), scan_rig=False)
    told.on_scan(scan, NOW)
    assert told.monitor is not None and told.monitor.params.min_free_m == 0.55


def test_a_late_scan_is_placed_where_it_was_captured_not_where_it_arrives() -> None:
    # turning on the spot at 1 rad/s; a scan captured 200 ms before it arrives sees a wall
    # 1 m straight ahead of the heading of then: it lies 0.2 rad (11.5 deg) to the right of
    # the heading it arrives at (placed at the arrival pose it would be dead ahead)
    loop = DriveLoop("r", VelocityParams(), monitor=MonitorParams())
    turn = Direction(robot="r", seq=1, stamp_ns=NOW, angle_deg=30.0, backward=0.0,
                     action="left", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                     latency_ms=1.0, linear_mps=0.0, angular_radps=1.0)
    yaw_at: dict[int, float] = {}
    for tick in range(40):                       # 2 s at 20 Hz
        wall_ns = NOW + tick * 50 * MS
        if tick % 4 == 0:
            loop.on_direction(dataclasses.replace(turn, seq=tick, stamp_ns=wall_ns),
                              tick * 0.05, wall_ns)
            if tick < 32:                        # open floor: the monitor lets it turn
                loop.on_scan(wall_ahead(tick, wall_ns, None), wall_ns)
        loop.tick(tick * 0.05, wall_ns)
        yaw_at[wall_ns] = loop.integrator.pose.yaw_rad
    captured = NOW + 35 * 50 * MS                # four periods before the last one
    arrived = NOW + 39 * 50 * MS
    turned = yaw_at[arrived] - yaw_at[captured]
    assert turned == pytest.approx(0.2, abs=0.02)
    loop.on_scan(wall_ahead(35, captured, 1.0), arrived)
    assert loop.monitor is not None
    pts = loop.monitor.points(loop._pose())       # the robot frame now
    nearest = pts[np.argmin(np.hypot(pts[:, 0], pts[:, 1]))]    # the wall's foot
    assert math.atan2(nearest[1], nearest[0]) == pytest.approx(-turned, abs=0.03)
