"""CDR through rosbags: pinned type hashes, Twist out, Image/CameraInfo in, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from stereonav.common.ros2 import cdr
from stereonav.common.ros2.errors import CdrError

STAMP = 1_765_630_000_123_456_789


@pytest.mark.parametrize("rtype", cdr.PINNED, ids=lambda t: t.ros_name)
def test_pinned_hashes_are_what_rosbags_computes(rtype: cdr.RosType) -> None:
    assert cdr.typestore().hash_rihs01(rtype.ros_name) == rtype.type_hash


def test_dds_names() -> None:
    assert cdr.TWIST.dds_name == "geometry_msgs::msg::dds_::Twist_"
    assert cdr.CAMERA_INFO.dds_name == "sensor_msgs::msg::dds_::CameraInfo_"


def test_twist_bytes() -> None:
    data = cdr.encode_twist(0.25, -0.5)
    assert data[:4] == cdr.CDR_LE_HEADER and len(data) == 4 + 6 * 8
    assert np.frombuffer(data[4:], "<f8").tolist() == [0.25, 0.0, 0.0, 0.0, 0.0, -0.5]
    assert cdr.decode_twist(data) == (0.25, -0.5, None)


def test_twist_stamped_round_trip() -> None:
    data = cdr.encode_twist_stamped(0.1, 0.2, STAMP, "base_link")
    assert cdr.decode_twist(data, stamped=True) == (0.1, 0.2, STAMP)
    assert b"base_link\x00" in data
    msg = cdr.typestore().deserialize_cdr(data, cdr.TWIST_STAMPED.ros_name)
    assert msg.header.frame_id == "base_link" and msg.header.stamp.nanosec == 123_456_789


@pytest.mark.parametrize("encoding", ["mono8", "bgr8", "rgb8"])
def test_image_round_trip_with_row_padding(encoding: str) -> None:
    rng = np.random.default_rng(1)
    shape = (5, 7) if encoding == "mono8" else (5, 7, 3)
    img = rng.integers(0, 256, shape, dtype=np.uint8)
    channels = 1 if encoding == "mono8" else 3
    data = cdr.encode_image(img, STAMP, encoding=encoding, step=7 * channels + 3)
    out = cdr.decode_image(data)
    assert out.stamp_ns == STAMP and out.encoding == encoding and out.size == (7, 5)
    expected = img[:, :, ::-1] if encoding == "rgb8" else img    # rgb8 comes out as BGR
    assert np.array_equal(out.image, expected)


def test_camera_info_round_trip() -> None:
    info = cdr.decode_camera_info(cdr.encode_camera_info(640, 480, 500.0, STAMP,
                                                         tx=-500.0 * 0.12))
    assert (info.width, info.height, info.fx) == (640, 480, 500.0)
    assert info.p[3] == pytest.approx(-60.0)


def image_message(**over: object) -> bytes:
    types = cdr.typestore().types
    fields = {"header": types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="l"),
        "height": 4, "width": 6, "encoding": "mono8", "is_bigendian": 0, "step": 6,
        "data": np.zeros(24, np.uint8)}
    fields.update(over)
    msg = types["sensor_msgs/msg/Image"](**fields)
    return bytes(cdr.typestore().serialize_cdr(msg, "sensor_msgs/msg/Image"))


@pytest.mark.parametrize("payload, reason", [
    (b"", "bad_cdr"),
    (b"\x00\x07\x00\x00" + bytes(60), "bad_cdr"),               # unknown encapsulation
    (image_message()[:40], "bad_cdr"),                          # truncated
    (cdr.encode_twist(1.0, 0.0), "bad_cdr"),                    # another type
    (image_message(encoding="yuv422"), "bad_encoding"),
    (image_message(encoding="mono16", step=12, data=np.zeros(48, np.uint8)), "bad_encoding"),
    (image_message(data=np.zeros(23, np.uint8)), "size_mismatch"),
    (image_message(step=5, data=np.zeros(20, np.uint8)), "size_mismatch"),
    (image_message(width=5000, step=5000, data=np.zeros(20000, np.uint8)), "too_large"),
    (image_message(width=0, step=0, data=np.zeros(0, np.uint8)), "bad_field"),
])
def test_bad_images_are_rejected_with_a_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(CdrError) as info:
        cdr.decode_image(payload)
    assert info.value.reason == reason, str(info.value)
    assert reason in CdrError.REASONS


def test_oversized_payload_is_rejected_before_decoding() -> None:
    with pytest.raises(CdrError) as info:
        cdr.decode_image(b"\x00\x01\x00\x00" + bytes(70_000), max_width=4, max_height=4)
    assert info.value.reason == "too_large"
