"""Foxglove companions of stereonav messages (common/media/foxglove.py); their channels in a real
recording: tests/common/media/test_recording.py."""

from __future__ import annotations

import json
import logging

import cv2
import numpy as np
import pytest

from stereonav.common.media import foxglove, render
from stereonav.common.wire import images, messages
from tests.support.foxglove import decode_compressed_image

STAMP = 1_700_000_000_123_456_789


def _decode_image(data: bytes) -> tuple[dict, np.ndarray]:
    body = decode_compressed_image(data)
    image = cv2.imdecode(np.frombuffer(body["data"], np.uint8), cv2.IMREAD_UNCHANGED)
    return body, image


def test_topic_and_stamp_time() -> None:
    assert foxglove.topic("r1", "left") == "foxglove/r1/left"
    assert foxglove.stamp_time(STAMP) == {"sec": 1_700_000_000, "nsec": 123_456_789}
    assert foxglove.stamp_time(-5) == {"sec": 0, "nsec": 0}


def test_pair_companion_is_the_left_image_as_jpeg_or_passed_through_png() -> None:
    left = np.tile(np.arange(64, dtype=np.uint8) * 4, (48, 1))
    pair = images.pair_from_images(left, left, robot="r1", seq=2, stamp_ns=STAMP)
    (c,) = foxglove.companions("pair", pair)
    assert (c.topic, c.schema_name) == ("foxglove/r1/left", "foxglove.CompressedImage")
    assert (c.schema_encoding, c.message_encoding) == ("protobuf", "protobuf")
    assert b"CompressedImage" in c.schema_data and b"frameId" in c.schema_data   # protobuf
    data = c.data
    body, image = _decode_image(data)
    assert body["format"] == "jpeg" and body["frame_id"] == "r1/left"
    assert body["timestamp"] == {"sec": 1_700_000_000, "nsec": 123_456_789}
    assert image.shape == (48, 64) and np.abs(image.astype(int) - left).max() < 12
    png = images.pair_from_images(left, left, robot="r1", seq=2, stamp_ns=STAMP,
                                    encoding="png")
    body, image = _decode_image(foxglove.companions("pair", png)[0].data)
    assert body["format"] == "png" and body["data"] == bytes(png.left)
    np.testing.assert_array_equal(image, left)


def test_disparity_companion_is_the_lossless_colour_map_with_windows() -> None:
    disp = np.full((72, 96), 10, np.uint8)
    disp[:, 32:64] = 30
    msg = images.disparity_from_array(disp, robot="r1", seq=1, stamp_ns=STAMP,
                                        max_disparity=64)
    (c,) = foxglove.companions("disparity", msg)
    body, image = _decode_image(c.data)
    assert c.topic == "foxglove/r1/disparity" and body["format"] == "png"
    expected = render.disparity_colormap(disp, 64)
    np.testing.assert_array_equal(image[36, 44:54], expected[36, 44:54])
    assert image[5, 5].sum() < expected[5, 5].sum()           # the 20 px frame is dimmed


def test_direction_companion_is_flat_json_with_every_required_field() -> None:
    d = messages.Direction(robot="r1", seq=4, stamp_ns=STAMP, angle_deg=-12.5, backward=0.25,
                           action="left", left_pct=5.0, center_pct=80.0, right_pct=40.0,
                           latency_ms=30.0)
    (c,) = foxglove.companions("direction", d)
    body, schema = json.loads(c.data), json.loads(c.schema_data)
    assert c.topic == "foxglove/r1/direction" and schema == foxglove.DIRECTION_JSON_SCHEMA
    assert (c.schema_encoding, c.message_encoding) == ("jsonschema", "json")
    assert set(schema["required"]) <= set(body)
    assert (body["angle_deg"], body["action"], body["stale"]) == (-12.5, "left", False)


def test_cmd_vel_companion_is_flat_json() -> None:
    v = messages.CmdVel(robot="r1", seq=3, stamp_ns=STAMP, linear_x_mps=0.25,
                        angular_z_radps=-0.5)
    (c,) = foxglove.companions("cmd_vel", v)
    body, schema = json.loads(c.data), json.loads(c.schema_data)
    assert c.topic == "foxglove/r1/cmd_vel" and c.schema_name == "stereonav.CmdVel.v1"
    assert set(schema["required"]) <= set(body)
    assert (body["linear_x_mps"], body["angular_z_radps"]) == (0.25, -0.5)
    assert body["timestamp"] == {"sec": 1_700_000_000, "nsec": 123_456_789}


def test_a_bad_pair_gives_no_companion_and_one_warning(caplog: pytest.LogCaptureFixture) -> None:
    bad = messages.Pair(robot="r1", seq=9, stamp_ns=STAMP, width=4, height=4,
                        encoding="mono8", left=b"\0" * 3, right=b"\0" * 3)
    with caplog.at_level(logging.WARNING, logger="stereonav.common.media.foxglove"):
        assert foxglove.companions("pair", bad) == []
    assert len(caplog.records) == 1 and "seq 9" in caplog.text
    assert foxglove.companions("other", bad) == []


def test_scan_companion_is_a_foxglove_laser_scan() -> None:
    from tests.support.foxglove import decode_laser_scan

    ranges = np.array([np.inf, 2.5, 1.25, np.nan], np.float32)
    scan = messages.Scan("r1", 3, 1_765_630_000_123_456_789, -0.3, 0.2, 0.2, 3.0, ranges)
    (companion,) = foxglove.companions("scan", scan)
    assert companion.topic == "foxglove/r1/scan"
    assert (companion.schema_name, companion.schema_encoding,
            companion.message_encoding) == ("foxglove.LaserScan", "protobuf", "protobuf")
    got = decode_laser_scan(companion.data)
    assert got["timestamp"] == {"sec": 1_765_630_000, "nsec": 123_456_789}
    assert got["frame_id"] == "stereonav_scan"
    assert got["start_angle"] == pytest.approx(-0.3)
    assert got["end_angle"] == pytest.approx(0.3)          # counter-clockwise, 4 rays
    assert got["ranges"][0] == float("inf") and got["ranges"][1:3] == [2.5, 1.25]
    assert np.isnan(got["ranges"][3])


def test_odom_companion_is_flat_json() -> None:
    odom = messages.Odometry("r1", 9, 2_000_000_001, 1.5, -0.25, 0.5, 0.3, -0.1, "drive")
    (companion,) = foxglove.companions("odom", odom)
    assert companion.topic == "foxglove/r1/odom"
    body = json.loads(companion.data)
    assert body["timestamp"] == {"sec": 2, "nsec": 1}
    assert set(foxglove.ODOM_JSON_SCHEMA["required"]) <= set(body)
    assert (body["x_m"], body["yaw_rad"], body["source"]) == (1.5, 0.5, "drive")
