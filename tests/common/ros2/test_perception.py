"""LaserScan, DisparityImage, TF and Odometry CDR: pinned hashes, the values stereonav
computed read back by rosbags, depthimage_to_laserscan's and stereo_image_proc's rules."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from stereonav.common.ros2 import cdr
from stereonav.common.ros2 import perception as P
from stereonav.common.ros2.errors import CdrError

STAMP = 1_700_000_000_123_456_789


@pytest.mark.parametrize("rtype", P.PERCEPTION_TYPES, ids=lambda t: t.ros_name)
def test_pinned_hashes_are_what_rosbags_computes(rtype: cdr.RosType) -> None:
    assert cdr.typestore().hash_rihs01(rtype.ros_name) == rtype.type_hash


def test_dds_names() -> None:
    assert P.LASER_SCAN.dds_name == "sensor_msgs::msg::dds_::LaserScan_"
    assert P.DISPARITY_IMAGE.dds_name == "stereo_msgs::msg::dds_::DisparityImage_"


def test_laser_scan_reads_back_with_depthimage_to_laserscan_rules() -> None:
    ranges = [0.2, 0.45, 1.5, math.inf, math.nan, 12.0, -math.inf, 10.0]
    data = P.encode_laser_scan(ranges, angle_min_rad=-0.5, angle_increment_rad=0.125,
                               range_min_m=0.45, range_max_m=10.0, stamp_ns=STAMP,
                               scan_time_s=0.2)
    assert data[:4] == cdr.CDR_LE_HEADER
    msg = P.decode_laser_scan(data)
    assert msg.header.frame_id == P.SCAN_FRAME
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 123_456_789)
    assert msg.angle_min == -0.5 and msg.angle_max == pytest.approx(-0.5 + 7 * 0.125)
    assert msg.angle_increment == 0.125 and msg.time_increment == 0.0
    assert msg.scan_time == pytest.approx(0.2)
    assert (msg.range_min, msg.range_max) == (pytest.approx(0.45), 10.0)
    got = np.asarray(msg.ranges)
    assert got.dtype == np.float32 and got.size == 8 and len(msg.intensities) == 0
    # in range kept (limits included), +inf kept, NaN kept; too close, too far, -inf -> NaN
    assert got[1] == np.float32(0.45) and got[2] == 1.5 and got[7] == 10.0
    assert np.isposinf(got[3])
    assert np.isnan(got[[0, 4, 5, 6]]).all()


def test_laser_scan_bad_values() -> None:
    with pytest.raises(ValueError, match="range_min_m"):
        P.encode_laser_scan([1.0], angle_min_rad=0, angle_increment_rad=0.1, range_min_m=2,
                            range_max_m=1, stamp_ns=0)
    with pytest.raises(ValueError, match="angle_increment"):
        P.encode_laser_scan([1.0], angle_min_rad=0, angle_increment_rad=0.0,
                            range_min_m=0.1, range_max_m=1, stamp_ns=0)
    with pytest.raises(ValueError, match="ranges_m"):
        P.scan_ranges(np.zeros(P.MAX_SCAN_RANGES + 1), 0.1, 1.0)


def test_disparity_image_as_stereo_image_proc_fills_it() -> None:
    disp = np.arange(40 * 64, dtype=np.uint8).reshape(40, 64) % 32
    unknown = np.zeros(disp.shape, bool)
    unknown[5, 7] = True
    data = P.encode_disparity_image(disp, focal_px=400.0, baseline_m=0.12, max_disparity=32,
                                    window=19, stamp_ns=STAMP, unknown=unknown)
    msg = P.decode_disparity_image(data)
    assert msg.header.frame_id == msg.image.header.frame_id == P.OPTICAL_FRAME
    assert msg.image.header.stamp.nanosec == 123_456_789
    assert (msg.f, msg.t) == (400.0, pytest.approx(0.12))
    assert (msg.min_disparity, msg.max_disparity, msg.delta_d) == (0.0, 31.0, 1.0)
    img = msg.image
    assert (img.encoding, img.width, img.height, img.step, img.is_bigendian) == \
        ("32FC1", 64, 40, 256, 0)
    values = np.frombuffer(bytes(img.data), "<f4").reshape(40, 64)
    expect = disp.astype(np.float32)
    expect[5, 7] = -1.0
    np.testing.assert_array_equal(values, expect)
    # stereo_image_proc: left = range + min + border - 1, right = W - 1 - (border + min)
    roi = msg.valid_window
    assert (roi.x_offset, roi.y_offset, roi.width, roi.height) == (40, 9, 54 - 40, 30 - 9)
    # depth = f * T / d, the consumer's formula, gives the metres stereonav meant
    assert msg.f * msg.t / values[0, 12] == pytest.approx(400 * 0.12 / 12, rel=1e-6)


def test_disparity_image_needs_calibration() -> None:
    with pytest.raises(ValueError, match="focal_px"):
        P.encode_disparity_image(np.zeros((4, 4), np.uint8), focal_px=0.0, baseline_m=0.1,
                                 max_disparity=16, window=5, stamp_ns=0)


def test_tf_static_frames_and_pitch() -> None:
    mount = P.Mounting(height_m=0.5, pitch_deg=10.0, mount_x_m=0.1, mount_y_m=-0.02)
    got = P.decode_tf(P.encode_tf_static(mount, STAMP))
    assert [(p, c) for p, c, _, _ in got] == [(P.BASE_FRAME, P.CAMERA_FRAME),
                                              (P.CAMERA_FRAME, P.OPTICAL_FRAME),
                                              (P.BASE_FRAME, P.SCAN_FRAME)]
    (_, _, xyz, q), (_, _, _, q_opt), (_, _, xyz_scan, q_scan) = got
    assert xyz == (0.1, -0.02, 0.5) and xyz_scan == xyz and q_scan == (0.0, 0.0, 0.0, 1.0)
    # the camera's forward axis, rotated by q, points 10 degrees below the horizon
    x, y, z, w = q
    forward = (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))
    assert forward[2] == pytest.approx(-math.sin(math.radians(10.0)))
    assert forward[0] == pytest.approx(math.cos(math.radians(10.0)))
    # optical z (forward of the image) is the camera's x; optical x (image right) is -y
    x, y, z, w = q_opt
    z_axis = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
    x_axis = (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))
    assert z_axis == pytest.approx((1.0, 0.0, 0.0)) and x_axis == pytest.approx((0, -1, 0))


@pytest.mark.parametrize("bad", [dict(height_m=0.0), dict(height_m=0.5, pitch_deg=95.0),
                                 dict(height_m=math.nan)])
def test_bad_mounting(bad: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        P.Mounting(**bad)


def test_odometry_round_trip() -> None:
    data = P.encode_odometry(1.5, -2.0, 2.5, 0.3, -0.4, STAMP)
    odom = P.decode_odometry(data)
    assert (odom.x_m, odom.y_m, odom.v_mps, odom.w_radps) == (1.5, -2.0, 0.3, -0.4)
    assert odom.yaw_rad == pytest.approx(2.5)
    assert odom.stamp_ns == STAMP and (odom.frame_id, odom.child_frame_id) == \
        ("odom", "base_link")


def _patch_float64(payload: bytes, old: float, new: float) -> bytes:
    raw = struct.pack("<d", old)
    assert payload.count(raw) == 1
    return payload.replace(raw, struct.pack("<d", new))


def test_odometry_bad_input() -> None:
    good = P.encode_odometry(1.25, 0.0, 0.0, 0.3, 0.0, STAMP)
    with pytest.raises(CdrError) as exc:
        P.decode_odometry(_patch_float64(good, 1.25, math.nan))
    assert exc.value.reason == "bad_field"
    with pytest.raises(CdrError, match="out of bounds"):
        P.decode_odometry(_patch_float64(good, 1.25, 1e9))
    with pytest.raises(CdrError, match="unit quaternion"):
        P.decode_odometry(_patch_float64(good, 1.0, 3.0))   # orientation.w
    with pytest.raises(CdrError) as exc:
        P.decode_odometry(good[:40])
    assert exc.value.reason == "bad_cdr"
    with pytest.raises(CdrError) as exc:
        P.decode_odometry(good + bytes(P.ODOMETRY_PAYLOAD_LIMIT))
    assert exc.value.reason == "too_large"


def test_point_cloud2_projects_the_disparity_as_stereo_image_proc() -> None:
    disp = np.zeros((3, 5), np.uint8)
    disp[1, 4] = 12                 # centre row, right of centre: x > 0, y = 0
    disp[0, 0] = 24
    unknown = np.zeros(disp.shape, bool)
    unknown[2, 2] = True
    disp[2, 2] = 8
    pts = P.disparity_points(disp, focal_px=400.0, baseline_m=0.12, unknown=unknown)
    z = 400 * 0.12 / 12
    assert pts[1, 4] == pytest.approx((2.0 * z / 400, 0.0, z), rel=1e-6)
    assert pts[0, 0] == pytest.approx((-2.0 * 2 / 400, -1.0 * 2 / 400, 2.0), rel=1e-6)
    assert np.isnan(pts[2, 2]).all() and np.isnan(pts[1, 1]).all()   # unknown, d = 0
    cloud = P.decode_point_cloud2(P.encode_point_cloud2(pts, STAMP))
    assert (cloud.height, cloud.width, cloud.point_step, cloud.row_step) == (3, 5, 12, 60)
    assert [(f.name, f.offset, f.datatype) for f in cloud.fields] == \
        [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)]
    assert not cloud.is_dense and cloud.header.frame_id == P.OPTICAL_FRAME
    back = np.frombuffer(bytes(cloud.data), "<f4").reshape(3, 5, 3)
    np.testing.assert_array_equal(back, pts)


def test_mounting_of_a_camera_block() -> None:
    class Block:
        height_m, pitch_deg, mount_x_m, mount_y_m = 0.3, 7.0, None, 0.05

    fallback = P.Mounting(height_m=1.0, pitch_deg=1.0, mount_x_m=0.2)
    assert P.mounting_of(Block(), fallback) == P.Mounting(0.3, 7.0, 0.2, 0.05)
    assert P.mounting_of(Block()) == P.Mounting(0.3, 7.0, 0.0, 0.05)
    assert P.mounting_of(object(), fallback) is fallback      # an older block: no height
    assert P.mounting_of(None) is None


def test_a_frontal_wall_in_a_rendered_pair_reads_back_within_3_percent() -> None:
    """Through the whole chain a ROS 2 user gets: render -> the method's stereo ->
    perception's scan -> LaserScan CDR -> rosbags; angles as a ROS consumer computes them
    from angle_min and angle_increment."""
    from stereonav.common.method.stereo import StereoParams, compute_disparity
    from stereonav.common.perception.scan import scan_message
    from stereonav.common.sim.render import render
    from stereonav.common.sim.run import camera_block
    from stereonav.common.sim.world import Arena, CameraRig, RobotStart, World
    from stereonav.common.wire import images

    x_wall = 1.5
    world = World(Arena(-20.0, x_wall, -20.0, 20.0, walls=True), (), RobotStart(0.0, 0.0, 0.0),
                  CameraRig(), seed=3)
    frame = render(world)
    disp = images.disparity_from_array(
        compute_disparity(frame.left, frame.right, StereoParams()), robot="r1", seq=4,
        stamp_ns=STAMP, max_disparity=64, camera=camera_block(world))
    scan = scan_message(disp)
    msg = P.decode_laser_scan(P.encode_scan(scan))
    assert msg.header.frame_id == P.SCAN_FRAME == "stereonav_scan"
    assert (msg.range_min, msg.range_max) == (pytest.approx(scan.range_min_m),
                                              pytest.approx(scan.range_max_m))
    ranges = np.asarray(msg.ranges, np.float64)
    angles = msg.angle_min + np.arange(ranges.size) * msg.angle_increment
    assert msg.angle_max == pytest.approx(angles[-1])
    truth = x_wall / np.cos(angles)
    seen = np.isfinite(ranges)
    assert seen.mean() > 0.9 and not np.isposinf(ranges).any()
    assert np.abs(ranges[seen] / truth[seen] - 1.0).max() < 0.03
    np.testing.assert_array_equal(np.isnan(ranges), np.isnan(scan.ranges_m))


def test_ros_odometry_becomes_a_stereonav_odometry_message() -> None:
    from stereonav.common.wire import messages

    odom = P.decode_odometry(P.encode_odometry(1.0, 2.0, -0.5, 0.2, 0.1, STAMP))
    msg = P.odometry_message(odom, robot="r1", seq=3)
    back = messages.decode_odom(messages.encode_odom(msg))
    assert (back.robot, back.seq, back.stamp_ns, back.source) == ("r1", 3, STAMP, "ros2")
    assert (back.x_m, back.y_m, back.linear_mps, back.angular_radps) == (1.0, 2.0, 0.2, 0.1)
    assert back.yaw_rad == pytest.approx(-0.5)
