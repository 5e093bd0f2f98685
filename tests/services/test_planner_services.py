"""decide --planner footprint and drive --monitor as real processes over a loopback router."""

from __future__ import annotations

import time

import numpy as np
import pytest

from stereonav.common.wire import images, keys, messages

pytestmark = pytest.mark.slow     # real router and services

ROBOT = "robot"
CAMERA = messages.Camera(277.0, 0.12, height_m=0.6, pitch_deg=0.0, mount_x_m=0.0,
                         mount_y_m=0.0)


def _ground(h: int = 240, w: int = 320) -> np.ndarray:
    """The exact disparity of open ground seen by a level camera 0.6 m up (d = B (v - cy) / h)."""
    v = np.arange(h, dtype=np.float64)[:, None] - (h - 1) / 2
    d = np.clip(np.rint(0.12 * v / 0.6 * np.ones((1, w))), 0, 63)
    return d.astype(np.uint8)


def _odom(seq: int, x: float = 0.0) -> bytes:
    return messages.encode_odom(messages.Odometry(
        robot=ROBOT, seq=seq, stamp_ns=time.time_ns(), x_m=x, y_m=0.0, yaw_rad=0.0,
        linear_mps=0.0, angular_radps=0.0, source="test"))


def test_footprint_decide_publishes_scans_and_velocities_and_stops_without_odometry(cluster):
    cluster.start_router()
    cluster.start_service("decide", "--planner", "footprint")
    directions = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    scans = cluster.collect(keys.scan_key(ROBOT), messages.decode_scan)
    time.sleep(0.5)
    arr = _ground()
    for seq in range(3):                    # no odometry yet: stop, saying why
        d = images.disparity_from_array(arr, robot=ROBOT, seq=seq, stamp_ns=time.time_ns(),
                                        max_disparity=64, camera=CAMERA)
        cluster.put(keys.disparity_key(ROBOT), messages.encode_disparity(d))
        time.sleep(0.1)
    assert directions.wait_for(lambda v: any(not d.stale for d in v), 10), cluster.logs()
    first = next(d for d in directions.values() if not d.stale)
    assert first.action == "stop" and first.reason == "no fresh odometry"
    for seq in range(3, 10):
        cluster.put(keys.odom_key(ROBOT), _odom(seq))
        time.sleep(0.05)
        d = images.disparity_from_array(arr, robot=ROBOT, seq=seq, stamp_ns=time.time_ns(),
                                        max_disparity=64, camera=CAMERA)
        cluster.put(keys.disparity_key(ROBOT), messages.encode_disparity(d))
        time.sleep(0.1)
    assert directions.wait_for(
        lambda v: any(d.linear_mps is not None and d.linear_mps > 0.1 for d in v), 10), \
        cluster.logs()
    assert scans.wait_for(lambda v: len(v) >= 3, 5)
    scan = scans.values()[-1]
    # open ground: every ray seen free (+inf) or unknown at the image's edge, none an obstacle
    assert not np.isfinite(scan.ranges_m).any()
    assert np.isinf(scan.ranges_m).sum() > 0.8 * scan.ranges_m.size
    # and it says which rig measured it, for drive's monitor
    assert scan.camera == CAMERA and scan.max_disparity == 64


def _scan_of_wall(seq: int, distance_m: float) -> bytes:
    n = 61
    angles = np.linspace(-0.5, 0.5, n)
    return messages.encode_scan(messages.Scan(
        robot=ROBOT, seq=seq, stamp_ns=time.time_ns(), angle_min_rad=-0.5,
        angle_increment_rad=1.0 / (n - 1), range_min_m=0.2, range_max_m=3.0,
        ranges_m=(distance_m / np.cos(angles)).astype(np.float32)))


def _forward(seq: int) -> bytes:
    return messages.encode_direction(messages.Direction(
        robot=ROBOT, seq=seq, stamp_ns=time.time_ns(), angle_deg=0.0, backward=0.0,
        action="forward", left_pct=0.0, center_pct=0.0, right_pct=0.0, latency_ms=1.0))


def test_drive_monitor_stops_the_paper_forward_before_a_wall_and_counts_it(cluster):
    cluster.start_router()
    cluster.start_service("drive", "--monitor", "--publish-odom")
    cmds = cluster.collect(keys.cmd_vel_key(ROBOT), messages.decode_cmd_vel)
    odom = cluster.collect(keys.odom_key(ROBOT), messages.decode_odom)
    time.sleep(0.5)
    for seq in range(10):                       # far wall: the forward decision drives
        cluster.put(keys.scan_key(ROBOT), _scan_of_wall(seq, 2.5))
        cluster.put(keys.direction_key(ROBOT), _forward(seq))
        time.sleep(0.05)
    assert cmds.wait_for(lambda v: any(c.linear_x_mps > 0.25 for c in v), 5), cluster.logs()
    for seq in range(10, 20):                   # the wall 0.3 m ahead: stopped
        cluster.put(keys.scan_key(ROBOT), _scan_of_wall(seq, 0.3))
        cluster.put(keys.direction_key(ROBOT), _forward(seq))
        time.sleep(0.05)
    assert cmds.wait_for(lambda v: any(c.reason.startswith("monitor stop") for c in v), 5)
    stopped = [c for c in cmds.values() if c.reason.startswith("monitor stop")]
    assert all(c.linear_x_mps == 0.0 for c in stopped)
    assert odom.wait_for(lambda v: len(v) > 5 and v[-1].x_m > 0.0, 5)
    status = cluster.status(ROBOT, "drive")
    assert status["monitor"]["stop"] >= 1
