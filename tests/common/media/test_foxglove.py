"""Foxglove companions of stereonav messages (common/media/foxglove.py); their channels in a real
recording: tests/common/test_recording.py."""

from __future__ import annotations

import base64
import json
import logging

import cv2
import numpy as np
import pytest

from stereonav.common.media import foxglove, render
from stereonav.common.wire import messages

STAMP = 1_700_000_000_123_456_789


def _decode_image(data: bytes) -> tuple[dict, np.ndarray]:
    body = json.loads(data)
    image = cv2.imdecode(np.frombuffer(base64.b64decode(body["data"]), np.uint8),
                         cv2.IMREAD_UNCHANGED)
    return body, image


def test_topic_and_stamp_time() -> None:
    assert foxglove.topic("r1", "left") == "foxglove/r1/left"
    assert foxglove.stamp_time(STAMP) == {"sec": 1_700_000_000, "nsec": 123_456_789}
    assert foxglove.stamp_time(-5) == {"sec": 0, "nsec": 0}


def test_pair_companion_is_the_left_image_as_jpeg_or_passed_through_png() -> None:
    left = np.tile(np.arange(64, dtype=np.uint8) * 4, (48, 1))
    pair = messages.pair_from_images(left, left, robot="r1", seq=2, stamp_ns=STAMP)
    (topic, schema, data), = foxglove.companions("pair", pair)
    assert (topic, schema["title"]) == ("foxglove/r1/left", "foxglove.CompressedImage")
    body, image = _decode_image(data)
    assert body["format"] == "jpeg" and body["frame_id"] == "r1/left"
    assert body["timestamp"] == {"sec": 1_700_000_000, "nsec": 123_456_789}
    assert image.shape == (48, 64) and np.abs(image.astype(int) - left).max() < 12
    png = messages.pair_from_images(left, left, robot="r1", seq=2, stamp_ns=STAMP,
                                    encoding="png")
    (_, _, data), = foxglove.companions("pair", png)
    body, image = _decode_image(data)
    assert body["format"] == "png" and base64.b64decode(body["data"]) == bytes(png.left)
    np.testing.assert_array_equal(image, left)


def test_disparity_companion_is_the_lossless_colour_map_with_windows() -> None:
    disp = np.full((72, 96), 10, np.uint8)
    disp[:, 32:64] = 30
    msg = messages.disparity_from_array(disp, robot="r1", seq=1, stamp_ns=STAMP,
                                        max_disparity=64)
    (topic, _schema, data), = foxglove.companions("disparity", msg)
    body, image = _decode_image(data)
    assert topic == "foxglove/r1/disparity" and body["format"] == "png"
    expected = render.disparity_colormap(disp, 64)
    np.testing.assert_array_equal(image[36, 44:54], expected[36, 44:54])
    assert image[5, 5].sum() < expected[5, 5].sum()           # the 20 px frame is dimmed


def test_direction_companion_is_flat_json_with_every_required_field() -> None:
    d = messages.Direction(robot="r1", seq=4, stamp_ns=STAMP, angle_deg=-12.5, backward=0.25,
                           action="left", left_pct=5.0, center_pct=80.0, right_pct=40.0,
                           latency_ms=30.0)
    (topic, schema, data), = foxglove.companions("direction", d)
    body = json.loads(data)
    assert topic == "foxglove/r1/direction" and schema is foxglove.DIRECTION_JSON_SCHEMA
    assert set(schema["required"]) <= set(body)
    assert (body["angle_deg"], body["action"], body["stale"]) == (-12.5, "left", False)


def test_a_bad_pair_gives_no_companion_and_one_warning(caplog: pytest.LogCaptureFixture) -> None:
    bad = messages.Pair(robot="r1", seq=9, stamp_ns=STAMP, width=4, height=4,
                        encoding="mono8", left=b"\0" * 3, right=b"\0" * 3)
    with caplog.at_level(logging.WARNING, logger="stereonav.common.media.foxglove"):
        assert foxglove.companions("pair", bad) == []
    assert len(caplog.records) == 1 and "seq 9" in caplog.text
    assert foxglove.companions("other", bad) == []
