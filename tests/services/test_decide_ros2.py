"""``stereonav decide --ros2 rmw-zenoh``: the scan decide plans on as a LaserScan on /scan,
the mounting on /tf_static, and nav_msgs/msg/Odometry from /odom feeding the footprint
planner, over a real router with rmw_zenoh's keys, tokens and GIDs."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from stereonav.common.ros2 import perception as P
from stereonav.common.ros2 import rmw_zenoh as rz
from stereonav.common.wire import images, keys, messages
from tests.services.test_drive import Samples

ROBOT = "robot"
CAMERA = messages.Camera(277.0, 0.12, height_m=0.6, pitch_deg=0.0, mount_x_m=0.05,
                         mount_y_m=0.0)


def _ground(h: int = 240, w: int = 320) -> np.ndarray:
    """The exact disparity of open ground seen by a level camera 0.6 m up."""
    v = np.arange(h, dtype=np.float64)[:, None] - (h - 1) / 2
    return np.clip(np.rint(0.12 * v / 0.6 * np.ones((1, w))), 0, 63).astype(np.uint8)


def _map(seq: int) -> bytes:
    d = images.disparity_from_array(_ground(), robot=ROBOT, seq=seq, stamp_ns=time.time_ns(),
                                    max_disparity=64, camera=CAMERA)
    return messages.encode_disparity(d)


@pytest.mark.parametrize("argv, words", [
    (["--ros2", "rmw-zenoh", "--scan-topic", "bad topic"], "bad ROS 2 topic name"),
    (["--ros2", "rmw-zenoh", "--robot", "*"], "--ros2 serves one robot"),
])
def test_bad_ros2_flags_are_exit_2(argv: list[str], words: str) -> None:
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "decide", *argv],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_footprint_decide_speaks_scan_tf_and_odometry_over_rmw_zenoh(cluster: object) -> None:
    c = cluster
    c.start_router()  # type: ignore[attr-defined]
    s = c.session  # type: ignore[attr-defined]
    scans = Samples(s, f"0/scan/{P.LASER_SCAN.dds_name}/**")
    tf = Samples(s, f"0/tf_static/{P.TF_MESSAGE.dds_name}/**")
    directions = c.collect(keys.direction_key(ROBOT),  # type: ignore[attr-defined]
                           messages.decode_direction)
    c.start_service("decide", "--planner", "footprint",  # type: ignore[attr-defined]
                    "--ros2", "rmw-zenoh", "--odom-topic", "/base/odom")
    try:
        time.sleep(0.5)
        odom_key = f"0/base/odom/{P.ODOMETRY.dds_name}/{P.ODOMETRY.type_hash}"
        def moving(v: list[messages.Direction]) -> bool:
            return any(d.linear_mps is not None and d.linear_mps > 0.1 for d in v)

        # a ROS base's odometry, then a map, until decide has moved and sent three scans:
        # under load the first map's kernels compile for seconds, and the maps sent
        # meanwhile are dropped for the freshest (a fixed count of maps was flaky)
        deadline = time.monotonic() + 30.0
        seq = 0
        while time.monotonic() < deadline and not (
                directions.wait_for(moving, 0.0) and len(scans.items) >= 3):
            seq += 1
            s.put(odom_key, P.encode_odometry(0.0, 0.0, 0.0, 0.0, 0.0, time.time_ns()))
            time.sleep(0.05)
            c.put(keys.disparity_key(ROBOT), _map(seq))  # type: ignore[attr-defined]
            time.sleep(0.1)
        # odometry from ROS is fresh odometry: the footprint planner moves
        assert directions.wait_for(moving, 5), c.logs()  # type: ignore[attr-defined]
        got = scans.wait(lambda items: len(items) >= 3)
        tokens = {str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/0/**", timeout=3)
                  if r.ok is not None}
        node = [t for t in tokens if t.endswith("/NN/%/%/stereonav_decide")]
        assert len(node) == 1
        zid = node[0].split("/")[2]
        scan_token = (f"@ros2_lv/0/{zid}/0/1/MP/%/%/stereonav_decide/%scan/"
                      f"{P.LASER_SCAN.dds_name}/{P.LASER_SCAN.type_hash}/2::,5:,:,:,,")
        assert scan_token in tokens
        assert any(f"/MS/%/%/stereonav_decide/%base%odom/{P.ODOMETRY.dds_name}/" in t
                   for t in tokens)
        assert all(rz.decode_attachment(a)[0].gid == rz.gid_of(scan_token)
                   for _, _, _, a in got)
        msg = P.decode_laser_scan(got[-1][2])
        ranges = np.asarray(msg.ranges)
        assert msg.header.frame_id == "stereonav_scan" and msg.angle_min < 0 < msg.angle_max
        # open ground: rays free (+inf) or unknown at the edge, none an obstacle
        assert not np.isfinite(ranges).any() and np.isposinf(ranges).sum() > 0.8 * ranges.size
        first_tf = tf.wait(lambda items: len(items) >= 1)
        assert P.decode_tf(first_tf[0][2])[0][2] == (0.05, 0.0, 0.6)
    finally:
        scans.close()
        tf.close()
