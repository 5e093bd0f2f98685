"""The Scan and Odometry messages and the camera block's mounting fields (docs/messages.md):
round trips, the REP 117 range values, bounded decoding, every rejection by its reason."""

from __future__ import annotations

import math

import msgpack
import numpy as np
import pytest

from stereonav.common.wire import keys
from stereonav.common.wire import messages as M

STAMP = 2**62 + 5
DROP = object()


def pack(m: dict) -> bytes:
    return msgpack.packb(m, use_bin_type=True)


def reason_of(fn, *args) -> str:
    with pytest.raises(M.MessageError) as info:
        fn(*args)
    return info.value.reason


def f32(*values: float) -> bytes:
    return np.array(values, "<f4").tobytes()


def scan_map(**changes) -> dict:
    m = {"v": 1, "robot": "r1", "seq": 9, "stamp_ns": STAMP, "angle_min_rad": -0.5,
         "angle_increment_rad": 0.25, "range_min_m": 0.2, "range_max_m": 3.0,
         "ranges_m": f32(1.5, math.inf, math.nan, 0.2, 3.0), "frame_id": "stereonav_scan"}
    m.update(changes)
    return {k: v for k, v in m.items() if v is not DROP}


def odom_map(**changes) -> dict:
    m = {"v": 1, "robot": "r1", "seq": 3, "stamp_ns": STAMP, "x_m": 1.25, "y_m": -0.5,
         "yaw_rad": 0.75, "linear_mps": 0.3, "angular_radps": -0.2, "source": "sim"}
    m.update(changes)
    return {k: v for k, v in m.items() if v is not DROP}


def test_keys_and_schemas():
    assert keys.scan_key("r1") == "stereonav/r1/scan"
    assert keys.odom_key("*") == "stereonav/*/odom"
    assert keys.topic_of("stereonav/r1/scan") == "scan"
    assert keys.robot_of("stereonav/r1/odom") == "r1"
    assert M.encoding_string("scan") == "application/msgpack;stereonav.Scan.v1"
    assert M.encoding_string("odom") == "application/msgpack;stereonav.Odometry.v1"
    assert {"scan", "odom"} <= set(M.KINDS)


def test_scan_round_trip_keeps_inf_and_nan():
    scan = M.decode_scan(pack(scan_map()))
    assert (scan.robot, scan.seq, scan.stamp_ns, scan.frame_id) == ("r1", 9, STAMP,
                                                                    "stereonav_scan")
    assert scan.ranges_m.dtype == np.float32 and scan.ranges_m.size == 5
    assert scan.ranges_m[0] == 1.5 and np.isposinf(scan.ranges_m[1])
    assert np.isnan(scan.ranges_m[2])
    assert not scan.ranges_m.flags.writeable, "a view of the payload"
    again = M.encode_scan(scan)
    assert again == pack(scan_map())
    assert M.decode_for_key("stereonav/r1/scan", again) == scan
    j = M.to_jsonable(scan)
    assert j["ranges_m_len"] == 20 and "ranges_m" not in j and j["range_max_m"] == 3.0
    # frame_id is optional: absent means stereonav_scan
    assert M.decode_scan(pack(scan_map(frame_id=DROP))).frame_id == M.SCAN_FRAME


def test_a_scan_from_floats_of_any_width_is_float32_on_the_wire():
    scan = M.Scan("r1", 0, 1, -0.1, 0.1, 0.2, 3.0, np.array([1.0, np.inf, np.nan]))
    back = M.decode_scan(M.encode_scan(scan))
    assert back.ranges_m.dtype == np.float32 and back == scan


@pytest.mark.parametrize("changes, reason", [
    ({"ranges_m": f32(1.0)[:3]}, "size_mismatch"),
    ({"ranges_m": b""}, "bad_field"),
    ({"ranges_m": f32(*([1.0] * (M.MAX_RANGES + 1)))}, "bad_field"),
    ({"ranges_m": f32(3.5)}, "bad_field"),            # beyond range_max: not a range
    ({"ranges_m": f32(0.1)}, "bad_field"),            # below range_min
    ({"ranges_m": f32(-math.inf)}, "bad_field"),      # REP 117's "too close": not used
    ({"ranges_m": [1.0, 2.0]}, "bad_field"),          # an array, not a bin
    ({"angle_increment_rad": 0.0}, "bad_field"),
    ({"angle_increment_rad": -0.1}, "bad_field"),
    ({"angle_min_rad": -4.0}, "bad_field"),
    ({"angle_min_rad": 3.0}, "bad_field"),           # the last ray beyond pi
    ({"range_min_m": 3.0}, "bad_field"),             # not below range_max
    ({"range_max_m": math.inf}, "bad_field"),
    ({"range_min_m": math.nan}, "bad_field"),
    ({"frame_id": "x" * 65}, "bad_field"),
    ({"ranges_m": DROP}, "missing_field"),
    ({"range_max_m": DROP}, "missing_field"),
    ({"v": 2}, "bad_version"),
])
def test_bad_scans_are_rejected_by_reason(changes, reason):
    assert reason_of(M.decode_scan, pack(scan_map(**changes))) == reason


def test_scan_payload_limit_is_checked_first():
    big = pack(scan_map(pad=bytes(M.SCAN_PAYLOAD_LIMIT)))
    assert reason_of(M.decode_scan, big) == "too_large"
    assert M.SCAN_PAYLOAD_LIMIT == 4 * M.MAX_RANGES + 65536


def test_encode_refuses_what_decode_rejects():
    with pytest.raises(M.MessageError):
        M.encode_scan(M.Scan("r1", 0, 1, -0.1, 0.1, 0.2, 3.0, np.array([5.0])))
    with pytest.raises(M.MessageError):
        M.encode_scan(M.Scan("r1", 0, 1, -0.1, 0.1, 0.2, 3.0, np.zeros((2, 2))))
    with pytest.raises(M.MessageError):
        M.encode_odom(M.Odometry("r1", 0, 1, 0.0, 0.0, 4.0, 0.0, 0.0))


def test_odometry_round_trip():
    odom = M.decode_odom(pack(odom_map()))
    assert (odom.x_m, odom.y_m, odom.yaw_rad, odom.linear_mps, odom.angular_radps,
            odom.source) == (1.25, -0.5, 0.75, 0.3, -0.2, "sim")
    assert M.encode_odom(odom) == pack(odom_map())
    assert M.decode(M.ODOM, M.encode(odom)) == odom
    assert M.decode_odom(pack(odom_map(source=DROP))).source == ""
    assert M.to_jsonable(odom)["yaw_rad"] == 0.75


@pytest.mark.parametrize("changes, reason", [
    ({"yaw_rad": 3.5}, "bad_field"), ({"x_m": math.nan}, "bad_field"),
    ({"y_m": 1e8}, "bad_field"), ({"linear_mps": 101.0}, "bad_field"),
    ({"angular_radps": "1"}, "bad_field"), ({"source": 7}, "bad_field"),
    ({"source": "s" * 65}, "bad_field"), ({"x_m": DROP}, "missing_field"),
    ({"angular_radps": DROP}, "missing_field"), ({"v": 0}, "bad_version"),
])
def test_bad_odometry_is_rejected_by_reason(changes, reason):
    assert reason_of(M.decode_odom, pack(odom_map(**changes))) == reason


def test_unknown_fields_are_ignored_in_both():
    assert M.decode_odom(pack(odom_map(covariance=[0.0] * 36))).x_m == 1.25
    assert M.decode_scan(pack(scan_map(intensities=f32(1.0, 2.0)))).seq == 9


# --------------------------------------------------------------------------- mounting

def _pair_with(camera: dict) -> bytes:
    return pack({"v": 1, "robot": "r1", "seq": 0, "stamp_ns": 1, "width": 2, "height": 1,
                 "encoding": "mono8", "left": bytes(2), "right": bytes(2), "camera": camera})


def test_mounting_travels_in_the_camera_block():
    cam = M.Camera(277.0, 0.12, height_m=0.6, pitch_deg=12.5, mount_x_m=0.1, mount_y_m=-0.02)
    assert cam.mounted and not M.Camera(277.0, 0.12).mounted
    pair = M.Pair("r1", 0, 1, 2, 1, "mono8", bytes(2), bytes(2), camera=cam)
    raw = M.encode_pair(pair)
    assert msgpack.unpackb(raw)["camera"] == {"focal_px": 277.0, "baseline_m": 0.12,
                                              "height_m": 0.6, "pitch_deg": 12.5,
                                              "mount_x_m": 0.1, "mount_y_m": -0.02}
    assert M.decode_pair(raw).camera == cam
    # older publishers send focal and baseline only: the mounting is None, not 0
    old = M.decode_pair(_pair_with({"focal_px": 277.0, "baseline_m": 0.12}))
    assert old.camera == M.Camera(277.0, 0.12) and old.camera.height_m is None
    # a camera block without mounting is written exactly as before (older readers)
    plain = M.Pair("r1", 0, 1, 2, 1, "mono8", bytes(2), bytes(2), camera=M.Camera(1.0, 2.0))
    assert set(msgpack.unpackb(M.encode_pair(plain))["camera"]) == {"focal_px", "baseline_m"}


def test_a_disparity_passes_the_mounting_on():
    cam = M.Camera(277.0, 0.12, height_m=0.6, pitch_deg=5.0)
    d = M.Disparity("r1", 0, 1, 2, 1, 64, bytes(2), camera=cam)
    assert M.decode_disparity(M.encode_disparity(d)).camera == cam


@pytest.mark.parametrize("extra", [
    {"height_m": 0.0}, {"height_m": -1.0}, {"height_m": 101.0}, {"height_m": math.inf},
    {"pitch_deg": 91.0}, {"pitch_deg": -90.5}, {"mount_x_m": 1e3}, {"mount_y_m": "0"},
])
def test_bad_mounting_is_bad_field(extra):
    camera = {"focal_px": 277.0, "baseline_m": 0.12, **extra}
    assert reason_of(M.decode_pair, _pair_with(camera)) == "bad_field"
