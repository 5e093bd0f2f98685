from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import msgpack
import numpy as np
import pytest
import zenoh

from stereonav.common.bus.config import zenoh_encoding
from stereonav.common.wire import images
from stereonav.common.wire import messages as M

ROOT = Path(__file__).resolve().parents[3]
BIG_STAMP = 2**62 + 123_456_789          # > 2^53: must survive exactly
MAX_SEQ = 2**63 - 1
CAM = M.Camera(focal_px=277.13, baseline_m=0.12)


def scene(height: int = 48, width: int = 64, channels: int = 1, seed: int = 0) -> np.ndarray:
    """A smooth gradient with some texture (compresses well, jpeg stays close)."""
    y, x = np.mgrid[0:height, 0:width]
    img = (x * 200 / width + y * 40 / height).astype(np.float64)
    img += np.random.default_rng(seed).normal(0, 2, img.shape)
    img = np.clip(img, 0, 255).astype(np.uint8)
    if channels == 3:
        img = np.dstack([img, 255 - img, img // 2])
    return img


def imencode(ext: str, img: np.ndarray, params: tuple[int, ...] = ()) -> bytes:
    ok, buf = cv2.imencode(ext, img, list(params))
    assert ok
    return buf.tobytes()


def pack(m: dict) -> bytes:
    return msgpack.packb(m, use_bin_type=True)


def pair_map(**changes) -> dict:
    m = {"v": 1, "robot": "r1", "seq": 5, "stamp_ns": BIG_STAMP, "width": 4, "height": 3,
         "encoding": "mono8", "left": bytes(range(12)), "right": bytes(range(12, 24))}
    m.update(changes)
    return {k: v for k, v in m.items() if v is not DROP}


def disparity_map(**changes) -> dict:
    m = {"v": 1, "robot": "r1", "seq": 5, "stamp_ns": BIG_STAMP, "width": 4, "height": 2,
         "max_disparity": 64, "data": bytes([0, 1, 2, 63, 10, 20, 30, 40]),
         "timings_ms": {"decode": 0.25, "stereo": 12.5, "encode": 0.1}}
    m.update(changes)
    return {k: v for k, v in m.items() if v is not DROP}


def direction_map(**changes) -> dict:
    m = {"v": 1, "robot": "r1", "seq": 5, "stamp_ns": BIG_STAMP, "angle_deg": -17.1,
         "backward": 0.5, "action": "left",
         "inputs": {"left_pct": 8.75, "center_pct": 89.62, "right_pct": 44.53},
         "latency_ms": 31.5, "stale": False, "reason": ""}
    m.update(changes)
    return {k: v for k, v in m.items() if v is not DROP}


DROP = object()


def reason_of(fn, *args, **kwargs) -> str:
    with pytest.raises(M.MessageError) as info:
        fn(*args, **kwargs)
    assert str(info.value).endswith(f"[{info.value.reason}]")
    assert info.value.reason in M.REASONS
    return info.value.reason


# ------------------------------------------------------------------ names

def test_schema_and_encoding_strings():
    assert M.VERSION == 1
    assert M.schema_name("pair") == "stereonav.Pair.v1"
    assert M.schema_name("disparity") == "stereonav.Disparity.v1"
    assert M.schema_name("direction") == "stereonav.Direction.v1"
    assert M.encoding_string("pair") == "application/msgpack;stereonav.Pair.v1"
    with pytest.raises(ValueError, match="unknown message kind"):
        M.schema_name("image")


def test_zenoh_encoding_has_schema():
    enc = zenoh_encoding("direction")
    assert isinstance(enc, zenoh.Encoding)
    assert str(enc) == "application/msgpack;stereonav.Direction.v1"
    assert enc == zenoh.Encoding("application/msgpack;stereonav.Direction.v1")


def test_importable_and_usable_without_zenoh():
    code = (
        "import sys; sys.modules['zenoh'] = None\n"
        "from stereonav.common.wire import messages as M\n"
        "d = M.Direction('r', 0, 1, 0.0, 0.5, 'forward', 1.0, 2.0, 3.0, 4.0)\n"
        "assert M.decode_direction(M.encode_direction(d)) == d\n"
        "print(M.encoding_string('pair'))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "application/msgpack;stereonav.Pair.v1"


# ------------------------------------------------------------------ round trips

@pytest.mark.parametrize("encoding", ["mono8", "bgr8", "png"])
@pytest.mark.parametrize("channels", [1, 3])
def test_lossless_pair_round_trip(encoding, channels):
    left, right = scene(channels=channels, seed=1), scene(channels=channels, seed=2)
    pair = images.pair_from_images(left, right, robot="r1", seq=0, stamp_ns=BIG_STAMP,
                              encoding=encoding, camera=CAM)
    back = M.decode_pair(M.encode_pair(pair))
    assert back == pair
    assert back.seq == 0 and back.stamp_ns == BIG_STAMP and back.camera == CAM
    got_left, got_right = images.pair_images(back)
    if encoding == "mono8" and channels == 3:
        left, right = (cv2.cvtColor(i, cv2.COLOR_BGR2GRAY) for i in (left, right))
    if encoding == "bgr8" and channels == 1:
        left, right = (cv2.cvtColor(i, cv2.COLOR_GRAY2BGR) for i in (left, right))
    assert got_left.dtype == np.uint8
    np.testing.assert_array_equal(got_left, left)
    np.testing.assert_array_equal(got_right, right)


@pytest.mark.parametrize("channels", [1, 3])
def test_jpeg_pair_round_trip_is_close(channels):
    left, right = scene(channels=channels, seed=3), scene(channels=channels, seed=4)
    pair = images.pair_from_images(left, right, robot="r1", seq=MAX_SEQ, stamp_ns=BIG_STAMP,
                              encoding="jpeg", jpeg_quality=95)
    back = M.decode_pair(M.encode_pair(pair))
    assert back.seq == MAX_SEQ and back.camera is None
    assert back.left[:2] == b"\xff\xd8"
    got_left, got_right = images.pair_images(back)
    assert got_left.shape == left.shape and got_right.shape == right.shape
    err = np.abs(got_left.astype(int) - left.astype(int)).mean()
    assert err < 3.0, err
    # a lower quality makes smaller files
    small = images.pair_from_images(left, right, robot="r1", seq=0, stamp_ns=0, encoding="jpeg",
                               jpeg_quality=20)
    assert len(small.left) < len(pair.left)


def test_progressive_jpeg_size_read_from_header():
    img = scene(60, 80)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])
    assert ok
    assert M.image_size(buf.tobytes(), "jpeg") == (80, 60)
    ok, buf = cv2.imencode(".png", img)
    assert M.image_size(buf.tobytes(), "png") == (80, 60)


def test_pair_optional_fields_and_max_values():
    pair = M.Pair(robot="r" * 64, seq=MAX_SEQ, stamp_ns=MAX_SEQ, width=4, height=3,
                  encoding="mono8", left=bytes(12), right=bytes(12), camera=None,
                  recorded_stamp_ns=BIG_STAMP - 10**9)
    back = M.decode_pair(M.encode_pair(pair))
    assert back == pair and back.recorded_stamp_ns == BIG_STAMP - 10**9
    raw = msgpack.unpackb(M.encode_pair(pair))
    assert "camera" not in raw  # optional fields are omitted, not nil
    assert M.decode_pair(pack(pair_map(camera=None, recorded_stamp_ns=None))).camera is None


def root_buffer(arr: np.ndarray) -> object:
    base = arr
    while isinstance(base, np.ndarray) and base.base is not None:
        base = base.base
    return base


def payload_of(arr: np.ndarray) -> object:
    """The object whose memory ``arr`` shows (through numpy bases and memoryviews)."""
    base = root_buffer(arr)
    while isinstance(base, memoryview):
        base = base.obj
    return base


def test_raw_images_are_views_of_the_payload_without_copy():
    payload = pack(pair_map())
    pair = M.decode_pair(payload)
    left, right = images.pair_images(pair)
    assert payload_of(left) is payload and payload_of(right) is payload
    assert not left.flags.writeable
    assert left.shape == (3, 4) and int(left[2, 3]) == 11 and int(right[0, 0]) == 12
    assert pair.left == bytes(range(12)) and pair.right == bytes(range(12, 24))
    payload = pack(disparity_map())
    disp = M.decode_disparity(payload)
    arr = images.disparity_array(disp)
    assert payload_of(arr) is payload and arr.shape == (2, 4) and int(arr[0, 3]) == 63
    # a decoded message compares equal to the one it was made from, and re-encodes the same
    again = M.decode_pair(M.encode_pair(pair))
    assert again == pair and M.encode_pair(again) == M.encode_pair(pair)


def test_disparity_round_trip():
    arr = np.arange(64 * 48, dtype=np.uint32).reshape(48, 64) % 64
    d = images.disparity_from_array(arr.astype(np.uint8), robot="r1", seq=7, stamp_ns=BIG_STAMP,
                               max_disparity=64, timings_ms={"decode": 0.5, "stereo": 20.25},
                               camera=CAM)
    back = M.decode_disparity(M.encode_disparity(d))
    assert back == d
    assert back.timings_ms == {"decode": 0.5, "stereo": 20.25}
    np.testing.assert_array_equal(images.disparity_array(back), arr)
    no_cam = M.decode_disparity(pack(disparity_map(timings_ms=DROP)))
    assert no_cam.camera is None and no_cam.timings_ms == {}


def test_direction_round_trip_and_wire_form():
    d = M.Direction(robot="r1", seq=0, stamp_ns=BIG_STAMP, angle_deg=18.6, backward=0.5,
                    action="right", left_pct=81.45, center_pct=66.78, right_pct=7.62,
                    latency_ms=42.0)
    payload = M.encode_direction(d)
    assert M.decode_direction(payload) == d
    raw = msgpack.unpackb(payload)
    assert raw["inputs"] == {"left_pct": 81.45, "center_pct": 66.78, "right_pct": 7.62}
    assert raw["stamp_ns"] == BIG_STAMP and raw["stale"] is False
    assert "left_pct" not in raw
    stop = M.Direction(robot="r1", seq=9, stamp_ns=BIG_STAMP, angle_deg=0.0, backward=0.0,
                       action="stop", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                       latency_ms=1500.0, stale=True, reason="no disparity for 1.5 s")
    assert M.decode_direction(M.encode_direction(stop)) == stop


def test_numpy_scalars_are_accepted_on_encode():
    d = M.Direction(robot="r1", seq=np.int64(3), stamp_ns=np.uint64(BIG_STAMP),
                    angle_deg=np.float32(1.5), backward=np.float64(0.25), action="forward",
                    left_pct=np.float64(1), center_pct=2, right_pct=3.0, latency_ms=4)
    back = M.decode_direction(M.encode_direction(d))
    assert back.seq == 3 and back.stamp_ns == BIG_STAMP and back.angle_deg == 1.5
    assert isinstance(back.center_pct, float) and isinstance(back.seq, int)


def test_unknown_fields_are_ignored():
    extra = {"future": {"nested": [1, 2, 3]}, "note": "x", 7: "int key"}
    p = M.decode_pair(pack(pair_map(**{"future": extra, "camera": {
        "focal_px": 700, "baseline_m": 0.1, "distortion": [0.0, 0.1]}})))
    assert p.camera == M.Camera(700.0, 0.1) and isinstance(p.camera.focal_px, float)
    m = direction_map()
    m["inputs"]["rear_pct"] = 3.0
    m[7] = "int key"
    assert M.decode_direction(pack(m)).center_pct == 89.62
    assert M.decode_disparity(pack(disparity_map(extra=b"\x00" * 10))).width == 4


def test_zbytes_payload():
    payload = zenoh.ZBytes(pack(direction_map()))
    assert M.decode_direction(payload).action == "left"
    with pytest.raises(TypeError, match="bytes-like"):
        M.decode_direction("not bytes")


def test_memoryview_payload():
    buf = bytearray(pack(pair_map()))
    assert M.decode_pair(memoryview(buf)).width == 4


# ------------------------------------------------------------------ bad input, by reason

@pytest.mark.parametrize("payload", [
    b"", b"\xc1", b"\x85\xa1v", pack(pair_map())[:-3], pack(pair_map()) + b"\x00",
    b"\x81\xa1v\xd9\x02\xff\xfe",   # invalid UTF-8 string
])
def test_not_msgpack(payload):
    assert reason_of(M.decode_pair, payload) == "not_msgpack"
    assert reason_of(M.decode_direction, payload) == "not_msgpack"
    with pytest.raises(M.MessageError) as err:
        M.decode_pair(payload)
    text = str(err.value)
    assert not text.rstrip().endswith(":") and ":  " not in text   # a detail after the colon


def test_not_msgpack_says_why() -> None:
    with pytest.raises(M.MessageError) as err:
        M.decode_pair(b"\xc1\xc1 not msgpack")
    assert str(err.value) == ("pair payload is not one msgpack value: invalid msgpack type "
                              "byte [not_msgpack]")
    with pytest.raises(M.MessageError, match=r"not one msgpack value: .*extra data"):
        M.decode_pair(pack(pair_map()) + b"\x00")


@pytest.mark.parametrize("value", [[1, 2], 1, "pair", None, b"\x00"])
def test_not_a_map(value):
    assert reason_of(M.decode_pair, pack(value)) == "not_a_map"
    assert reason_of(M.decode_disparity, pack(value)) == "not_a_map"


@pytest.mark.parametrize("v", [0, 2, -1, "1", 1.0, True])
def test_bad_version(v):
    assert reason_of(M.decode_pair, pack(pair_map(v=v))) == "bad_version"
    assert reason_of(M.decode_direction, pack(direction_map(v=v))) == "bad_version"
    assert reason_of(M.decode_disparity, pack(disparity_map(v=v))) == "bad_version"


def test_missing_fields():
    assert reason_of(M.decode_pair, pack(pair_map(v=DROP))) == "missing_field"
    for name in ("robot", "seq", "stamp_ns", "width", "height", "encoding", "left", "right"):
        assert reason_of(M.decode_pair, pack(pair_map(**{name: DROP}))) == "missing_field", name
    for name in ("max_disparity", "data", "width"):
        assert reason_of(M.decode_disparity, pack(disparity_map(**{name: DROP}))) \
            == "missing_field", name
    for name in ("angle_deg", "backward", "action", "inputs", "latency_ms"):
        assert reason_of(M.decode_direction, pack(direction_map(**{name: DROP}))) \
            == "missing_field", name
    m = direction_map()
    del m["inputs"]["center_pct"]
    assert reason_of(M.decode_direction, pack(m)) == "missing_field"
    assert reason_of(M.decode_pair, pack(pair_map(camera={"focal_px": 1.0}))) == "missing_field"


def test_wrong_message_type_on_a_key():
    assert reason_of(M.decode_pair, pack(direction_map())) == "missing_field"
    assert reason_of(M.decode_direction, pack(pair_map())) == "missing_field"
    assert reason_of(M.decode_disparity, pack(pair_map())) == "missing_field"
    assert reason_of(M.decode_pair, pack(disparity_map())) == "missing_field"


@pytest.mark.parametrize("changes", [
    {"seq": -1}, {"seq": 2**63}, {"seq": 1.5}, {"seq": "5"}, {"seq": True},
    {"stamp_ns": -5}, {"stamp_ns": 2**64 - 1}, {"stamp_ns": 1.7e18},
    {"robot": "a/b"}, {"robot": "*"}, {"robot": ""}, {"robot": 5}, {"robot": "x" * 65},
    {"width": 0}, {"height": -3}, {"width": "4"},
    {"left": "text"}, {"right": [1, 2]},
    {"camera": {"focal_px": 0.0, "baseline_m": 0.1}},
    {"camera": {"focal_px": 500.0, "baseline_m": float("nan")}},
    {"camera": {"focal_px": float("inf"), "baseline_m": 0.1}},
    {"camera": {"focal_px": "700", "baseline_m": 0.1}},
    {"camera": [700.0, 0.1]},
    {"recorded_stamp_ns": -1},
    {"encoding": 8},
])
def test_bad_pair_fields(changes):
    assert reason_of(M.decode_pair, pack(pair_map(**changes))) == "bad_field"


@pytest.mark.parametrize("changes", [
    {"angle_deg": float("nan")}, {"angle_deg": float("inf")}, {"angle_deg": 181.0},
    {"angle_deg": "0"}, {"backward": 1.5}, {"backward": -0.1},
    {"action": "fly"}, {"action": "Forward"}, {"action": 1},
    {"inputs": {"left_pct": 101.0, "center_pct": 0.0, "right_pct": 0.0}},
    {"inputs": {"left_pct": -1.0, "center_pct": 0.0, "right_pct": 0.0}},
    {"inputs": [1.0, 2.0, 3.0]},
    {"latency_ms": float("nan")}, {"stale": 1}, {"stale": "yes"}, {"reason": 5},
    {"reason": "x" * 2000},
    {"stale": True},   # stale is only allowed on "stop"
])
def test_bad_direction_fields(changes):
    assert reason_of(M.decode_direction, pack(direction_map(**changes))) == "bad_field"


@pytest.mark.parametrize("changes", [
    {"max_disparity": 0}, {"max_disparity": 257}, {"max_disparity": 64.0},
    {"data": bytes([0, 1, 2, 64, 10, 20, 30, 40])},   # value 64 not below max_disparity
    {"timings_ms": {"stereo": -1.0}}, {"timings_ms": {"stereo": float("nan")}},
    {"timings_ms": {"stereo": "fast"}}, {"timings_ms": [1.0]}, {"timings_ms": {"": 1.0}},
    {"timings_ms": {f"s{i}": 1.0 for i in range(65)}},
])
def test_bad_disparity_fields(changes):
    assert reason_of(M.decode_disparity, pack(disparity_map(**changes))) == "bad_field"


def test_all_values_allowed_at_max_disparity_256():
    d = M.decode_disparity(pack(disparity_map(max_disparity=256, data=bytes([255] * 8))))
    assert int(images.disparity_array(d).max()) == 255


def test_bad_encoding():
    assert reason_of(M.decode_pair, pack(pair_map(encoding="rgb8"))) == "bad_encoding"
    assert reason_of(M.decode_pair, pack(pair_map(encoding="PNG"))) == "bad_encoding"
    img16 = (scene(3, 4).astype(np.uint16) * 256)
    ok, buf = cv2.imencode(".png", img16)
    assert ok
    pair = M.decode_pair(pack(pair_map(encoding="png", left=buf.tobytes(),
                                       right=buf.tobytes())))
    assert reason_of(images.pair_images, pair) == "bad_encoding"
    ok, rgba = cv2.imencode(".png", np.zeros((3, 4, 4), np.uint8))
    pair = M.decode_pair(pack(pair_map(encoding="png", left=rgba.tobytes(),
                                       right=rgba.tobytes())))
    assert reason_of(images.pair_images, pair) == "bad_encoding"


def test_size_mismatch():
    assert reason_of(M.decode_pair, pack(pair_map(width=5))) == "size_mismatch"
    assert reason_of(M.decode_pair, pack(pair_map(encoding="bgr8"))) == "size_mismatch"
    assert reason_of(M.decode_pair, pack(pair_map(left=bytes(13), right=bytes(13)))) \
        == "size_mismatch"
    assert reason_of(M.decode_disparity, pack(disparity_map(width=3))) == "size_mismatch"
    for ext, encoding in ((".png", "png"), (".jpg", "jpeg")):
        ok, buf = cv2.imencode(ext, scene(30, 40))
        assert ok
        m = pair_map(encoding=encoding, width=40, height=31, left=buf.tobytes(),
                     right=buf.tobytes())
        assert reason_of(M.decode_pair, pack(m)) == "size_mismatch"
        # a Pair built in memory is checked again by pair_images
        pair = M.Pair(robot="r1", seq=0, stamp_ns=0, width=41, height=30, encoding=encoding,
                      left=buf.tobytes(), right=buf.tobytes())
        assert reason_of(images.pair_images, pair) == "size_mismatch"
        assert reason_of(M.encode_pair, pair) == "size_mismatch"


def test_pair_size_mismatch():
    assert reason_of(M.decode_pair, pack(pair_map(right=bytes(11)))) == "pair_size_mismatch"
    a = imencode(".png", scene(30, 40))
    b = imencode(".png", scene(30, 41))
    m = pair_map(encoding="png", width=40, height=30, left=a, right=b)
    assert reason_of(M.decode_pair, pack(m)) == "pair_size_mismatch"
    # same size, one gray and one colour: caught when decoding
    c = imencode(".png", scene(30, 40, channels=3))
    m = pair_map(encoding="png", width=40, height=30, left=a, right=c)
    assert reason_of(images.pair_images, M.decode_pair(pack(m))) == "pair_size_mismatch"
    with pytest.raises(M.MessageError, match="left is"):
        images.pair_from_images(scene(3, 4), scene(3, 5), robot="r", seq=0, stamp_ns=0)


def test_too_large_is_checked_before_the_bytes():
    # claims a huge image with tiny bytes: too_large, not size_mismatch
    assert reason_of(M.decode_pair, pack(pair_map(width=4097))) == "too_large"
    assert reason_of(M.decode_pair, pack(pair_map(height=100_000))) == "too_large"
    assert reason_of(M.decode_disparity, pack(disparity_map(width=5000))) == "too_large"
    assert reason_of(M.decode_pair, pack(pair_map()), max_width=3) == "too_large"
    assert M.decode_pair(pack(pair_map()), max_width=4, max_height=3).width == 4
    pair = M.decode_pair(pack(pair_map()))
    assert reason_of(images.pair_images, pair, max_size=(4, 2)) == "too_large"


def test_payload_cap_is_checked_before_unpacking():
    limit = M.pair_payload_limit()
    assert limit == 2 * 3 * 4096 * 4096 + M.PAYLOAD_SLACK
    assert reason_of(M.decode_pair, b"\x00" * (M.pair_payload_limit(4, 3) + 1),
                     max_width=4, max_height=3) == "too_large"
    assert reason_of(M.decode_pair, pack(pair_map()), max_payload=10) == "too_large"
    big = pack(direction_map(reason="x" * 1000, padding=b"\x00" * M.DIRECTION_PAYLOAD_LIMIT))
    assert reason_of(M.decode_direction, big) == "too_large"
    assert reason_of(M.decode_disparity, b"\x00" * (M.disparity_payload_limit(4, 2) + 1),
                     max_width=4, max_height=2) == "too_large"


def test_png_header_claiming_a_huge_image_is_not_decoded():
    data = bytearray(imencode(".png", scene(3, 4)))
    data[16:24] = (60000).to_bytes(4, "big") + (60000).to_bytes(4, "big")
    m = pair_map(encoding="png", left=bytes(data), right=bytes(data))
    assert reason_of(M.decode_pair, pack(m)) == "size_mismatch"
    m = pair_map(encoding="png", width=60000, height=60000, left=bytes(data), right=bytes(data))
    assert reason_of(M.decode_pair, pack(m)) == "too_large"


def test_decode_failed():
    for encoding in ("png", "jpeg"):
        m = pair_map(encoding=encoding, left=b"not an image", right=b"not an image")
        assert reason_of(M.decode_pair, pack(m)) == "decode_failed"
        assert reason_of(M.decode_pair, pack(pair_map(encoding=encoding, left=b"",
                                                      right=b""))) == "decode_failed"
    # a valid header followed by garbage passes decode_pair, fails in pair_images
    for ext, encoding in ((".png", "png"), (".jpg", "jpeg")):
        data = imencode(ext, scene(30, 40))
        broken = data[:len(data) // 3]
        pair = M.decode_pair(pack(pair_map(encoding=encoding, width=40, height=30,
                                           left=broken, right=broken)))
        assert reason_of(images.pair_images, pair) == "decode_failed", encoding


def test_encode_refuses_what_decode_would_reject():
    pair = M.Pair(robot="r1", seq=-1, stamp_ns=0, width=4, height=3, encoding="mono8",
                  left=bytes(12), right=bytes(12))
    assert reason_of(M.encode_pair, pair) == "bad_field"
    d = M.Direction(robot="r/1", seq=0, stamp_ns=0, angle_deg=0.0, backward=0.5,
                    action="forward", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                    latency_ms=1.0)
    assert reason_of(M.encode_direction, d) == "bad_field"
    with pytest.raises(M.MessageError):
        M.encode_direction(M.Direction("r1", 0, 0, math.nan, 0.5, "forward", 0, 0, 0, 1.0))
    assert reason_of(images.pair_from_images, scene(3, 4).astype(np.float32), scene(3, 4),
                     robot="r1", seq=0, stamp_ns=0) == "bad_field"
    assert reason_of(images.pair_from_images, scene(3, 4), scene(3, 4), robot="r1", seq=0,
                     stamp_ns=0, encoding="tiff") == "bad_encoding"
    assert reason_of(images.pair_from_images, scene(3, 4), scene(3, 4), robot="r1", seq=0,
                     stamp_ns=0, encoding="jpeg", jpeg_quality=101) == "bad_field"
    with pytest.raises(TypeError):
        M.encode_pair(d)  # type: ignore[arg-type]


def test_message_error_is_a_value_error_with_a_log_line():
    with pytest.raises(ValueError) as info:
        M.decode_pair(pack(pair_map(width=5)))
    err = info.value
    assert isinstance(err, M.MessageError) and err.reason == "size_mismatch"
    assert "mono8 5x3 needs 15 bytes per image, got 12" in str(err)
    assert "\n" not in str(err)


# ------------------------------------------------------------------ generic helpers

def test_generic_encode_decode():
    for m, kind, key in ((pair_map(), "pair", "stereonav/r1/pair"),
                         (disparity_map(), "disparity", "stereonav/r1/disparity"),
                         (direction_map(), "direction", "stereonav/r1/direction")):
        msg = M.decode(kind, pack(m))
        assert M.kind_of(msg) == kind
        assert M.decode_for_key(key, M.encode(msg)) == msg
    with pytest.raises(ValueError, match="does not carry messages"):
        M.decode_for_key("stereonav/r1/status/decide", pack(direction_map()))
    with pytest.raises(TypeError):
        M.kind_of(object())  # type: ignore[arg-type]


def test_to_jsonable():
    pair = M.decode_pair(pack(pair_map(camera={"focal_px": 700.0, "baseline_m": 0.12})))
    out = M.to_jsonable(pair)
    assert out == {"v": 1, "robot": "r1", "seq": 5, "stamp_ns": BIG_STAMP, "width": 4,
                   "height": 3, "encoding": "mono8", "left_len": 12, "right_len": 12,
                   "camera": {"focal_px": 700.0, "baseline_m": 0.12}}
    assert json.loads(json.dumps(out))["stamp_ns"] == BIG_STAMP
    disp = M.to_jsonable(M.decode_disparity(pack(disparity_map())))
    assert disp["data_len"] == 8 and "data" not in disp and "camera" not in disp
    assert disp["timings_ms"]["stereo"] == 12.5
    direction = M.to_jsonable(M.decode_direction(pack(direction_map())))
    assert direction["inputs"] == {"left_pct": 8.75, "center_pct": 89.62, "right_pct": 44.53}
    assert direction["stale"] is False
    json.dumps(direction, allow_nan=False)


@pytest.mark.slow
def test_published_over_zenoh_with_its_schema(port):
    """The encoding reaches subscribers as the documented string; a payload published
    without one (shows up as ``zenoh/bytes``) decodes just the same."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    d = M.Direction(robot="r1", seq=3, stamp_ns=BIG_STAMP, angle_deg=-17.1, backward=0.5,
                    action="left", left_pct=8.75, center_pct=89.62, right_pct=44.53,
                    latency_ms=12.5)
    with zenoh.open(conf) as session:
        sub = session.declare_subscriber("stereonav/*/direction", zenoh.handlers.FifoChannel(4))
        try:
            session.put("stereonav/r1/direction", M.encode_direction(d),
                        encoding=zenoh_encoding("direction"))
            session.put("stereonav/r1/direction", M.encode_direction(d))
            first = sub.recv()
            second = sub.recv()
        finally:
            sub.undeclare()
    assert str(first.encoding) == "application/msgpack;stereonav.Direction.v1"
    assert str(second.encoding) == "zenoh/bytes"
    for sample in (first, second):
        assert M.decode_for_key(str(sample.key_expr), sample.payload) == d


def test_mangled_payloads_only_ever_raise_message_error():
    """Random byte flips, truncations and splices of valid payloads: every outcome is a
    valid message or a MessageError with a known reason, never another exception."""
    rng = np.random.default_rng(7)
    png_pair = images.pair_from_images(scene(12, 16), scene(12, 16, seed=1), robot="r1", seq=1,
                                  stamp_ns=BIG_STAMP, encoding="png", camera=CAM)
    jpeg_pair = images.pair_from_images(scene(12, 16), scene(12, 16, seed=1), robot="r1", seq=1,
                                   stamp_ns=BIG_STAMP, encoding="jpeg")
    cases = [
        (M.decode_pair, M.encode_pair(png_pair), True),
        (M.decode_pair, M.encode_pair(jpeg_pair), True),
        (M.decode_pair, pack(pair_map(camera={"focal_px": 700.0, "baseline_m": 0.1})), True),
        (M.decode_disparity, pack(disparity_map()), False),
        (M.decode_direction, pack(direction_map()), False),
    ]
    reasons: set[str] = set()
    for decode, payload, is_pair in cases:
        for _ in range(300):
            data = bytearray(payload)
            op = rng.integers(3)
            if op == 0:
                for pos in rng.integers(0, len(data), size=int(rng.integers(1, 4))):
                    data[pos] = int(rng.integers(256))
            elif op == 1:
                data = data[:int(rng.integers(0, len(data)))]
            else:
                at = int(rng.integers(0, len(data)))
                data[at:at] = bytes(rng.integers(0, 256, size=int(rng.integers(1, 9)),
                                                 dtype=np.uint8))
            try:
                msg = decode(bytes(data))
                if is_pair:
                    images.pair_images(msg)
            except M.MessageError as exc:
                reasons.add(exc.reason)
    assert reasons <= set(M.REASONS)
    assert {"not_msgpack", "bad_field", "missing_field"} <= reasons


def test_message_error_survives_pickling():
    import pickle

    err = pickle.loads(pickle.dumps(M.MessageError("too_large", "5000x10 exceeds the limit")))
    assert (err.reason, err.detail) == ("too_large", "5000x10 exceeds the limit")
    assert str(err) == "5000x10 exceeds the limit [too_large]"


# ------------------------------------------------------------------ CmdVel

def cmd_vel_map(**over: object) -> dict:
    m = {"v": 1, "robot": "r1", "seq": 7, "stamp_ns": BIG_STAMP, "linear_x_mps": 0.25,
         "angular_z_radps": -0.5, "stale": False, "reason": ""}
    m.update(over)
    return m


def test_cmd_vel_round_trip_and_generic() -> None:
    c = M.CmdVel(robot="r1", seq=7, stamp_ns=BIG_STAMP, linear_x_mps=0.25,
                 angular_z_radps=-0.5)
    payload = M.encode_cmd_vel(c)
    assert msgpack.unpackb(payload) == cmd_vel_map()
    assert M.decode_cmd_vel(payload) == c
    assert M.decode_for_key("stereonav/r1/cmd_vel", payload) == c
    assert M.kind_of(c) == "cmd_vel" and M.schema_name("cmd_vel") == "stereonav.CmdVel.v1"
    assert M.to_jsonable(c)["angular_z_radps"] == -0.5


@pytest.mark.parametrize("over, reason", [
    ({"linear_x_mps": math.inf}, "bad_field"),
    ({"angular_z_radps": 101.0}, "bad_field"),
    ({"linear_x_mps": "fast"}, "bad_field"),
    ({"stale": True}, "bad_field"),                  # stale only on a zero command
    ({"linear_x_mps": None}, "missing_field"),
    ({"v": 2}, "bad_version"),
])
def test_cmd_vel_rejects(over: dict, reason: str) -> None:
    with pytest.raises(M.MessageError) as info:
        M.decode_cmd_vel(pack(cmd_vel_map(**over)))
    assert info.value.reason == reason


def test_cmd_vel_stale_zero_is_accepted_and_oversize_rejected() -> None:
    zero = M.decode_cmd_vel(pack(cmd_vel_map(linear_x_mps=0.0, angular_z_radps=0.0,
                                             stale=True, reason="no direction")))
    assert zero.stale and zero.reason == "no direction"
    with pytest.raises(M.MessageError) as info:
        M.decode_cmd_vel(pack(cmd_vel_map(reason="x" * 70_000)))
    assert info.value.reason == "too_large"


# ------------------------------------------------------------------ bounded decoding (issue 12)

def _nil_array_field(payload: bytes, n: int) -> bytes:
    """``payload`` (a msgpack map) with one more field: ``junk`` = an array of ``n`` nils,
    written directly (packing a Python list that long would cost 8 bytes per element)."""
    count = payload[0] & 0x0F
    assert 0x80 <= payload[0] <= 0x8E
    return (bytes([0x80 | (count + 1)]) + payload[1:] + b"\xa4junk\xdd"
            + n.to_bytes(4, "big") + b"\xc0" * n)


def test_a_huge_unknown_array_costs_no_memory():
    """Measured before: a valid pair plus a 90-million nil array (90 MB) took the disparity
    service to 1.23 GB (8 bytes of list per nil byte). Unknown fields are now walked over
    by msgpack without building anything: the decode costs about the images' bytes."""
    import tracemalloc

    left = scene(240, 320)
    payload = M.encode_pair(images.pair_from_images(left, left, robot="r1", seq=1, stamp_ns=1))
    hostile = _nil_array_field(payload, 10_000_000)          # 10 MB of nils
    tracemalloc.start()
    try:
        pair = M.decode_pair(hostile)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert pair.width == 320 and pair.left == left.tobytes()
    image_bytes = 2 * left.size
    assert peak < image_bytes + 2_000_000, \
        f"peak {peak / 1e6:.1f} MB for {image_bytes / 1e6:.2f} MB"


def test_unknown_fields_of_any_msgpack_type_are_ignored():
    """A negative ext code (-1 with a length that is no timestamp, -5), an ext of a known
    code, an invalid UTF-8 string, deep nesting, a bin: all in unknown fields, all ignored."""
    base = pack(direction_map())
    extras = [b"\xc7\x03\xff" + b"abc", b"\xd4\xfb" + b"z", b"\xd5\x05" + b"zz",
              b"\xd9\x02\xff\xfe", b"\x91" * 200 + b"\xc0", b"\xc4\x03abc",
              b"\x81\xa1k\xd4\xfbz"]
    for extra in extras:
        payload = bytes([base[0] + 1]) + base[1:] + b"\xa6future" + extra
        d = M.decode_direction(payload)
        assert (d.action, d.center_pct) == ("left", 89.62), extra
    inner = pack(direction_map())     # also inside a known nested map (inputs)
    at = inner.index(b"\xa6inputs") + 7
    assert inner[at] == 0x83
    patched = inner[:at] + b"\x84" + inner[at + 1:]
    at2 = patched.index(b"\xa9right_pct") + 10 + 9      # after the right_pct float64
    patched = patched[:at2] + b"\xa3ext\xd4\xff\x01" + patched[at2:]
    assert M.decode_direction(patched).right_pct == 44.53


@pytest.mark.parametrize("value", [[1], {"a": 1}, msgpack.ExtType(5, b"x")])
def test_a_container_or_ext_in_a_known_field_is_bad_field_and_never_built(value):
    assert reason_of(M.decode_pair, pack(pair_map(seq=value))) == "bad_field"
    assert reason_of(M.decode_direction, pack(direction_map(reason=value))) == "bad_field"
    payload = _nil_array_field(pack(pair_map(left=DROP)), 1000).replace(b"\xa4junk",
                                                                          b"\xa4left")
    assert reason_of(M.decode_pair, payload) == "bad_field"


def test_timings_beyond_the_limit_are_not_all_built():
    many = {f"t{i}": 1.0 for i in range(5000)}
    assert reason_of(M.decode_disparity, pack(disparity_map(timings_ms=many))) == "bad_field"


@pytest.mark.parametrize("ext, encoding", [(".jpg", "jpeg"), (".png", "png")])
def test_a_cut_off_compressed_image_is_rejected_before_it_is_decoded(ext, encoding,
                                                                    monkeypatch):
    """Measured before (OpenCV 4): an 800-byte truncated JPEG declaring 4096 x 4096 was
    decoded (libjpeg fills in the rest with a warning) and went to stereo at full size.
    Whatever the decoder does, a file that does not end as its format says never reaches it."""
    img = scene(480, 640)
    data = imencode(ext, img)
    cut = data[:800]
    assert M.image_size(cut, encoding) == (640, 480)
    calls = []
    real = cv2.imdecode
    monkeypatch.setattr(cv2, "imdecode", lambda buf, flags: calls.append(len(buf)) or real(
        buf, flags))
    pair = M.decode_pair(pack(pair_map(encoding=encoding, width=640, height=480,
                                       left=cut, right=cut)))
    assert reason_of(images.pair_images, pair) == "decode_failed"
    assert calls == []
    padded = data + b"\x00" * 16 if encoding == "jpeg" else data
    ok = M.decode_pair(pack(pair_map(encoding=encoding, width=640, height=480,
                                     left=padded, right=padded)))
    assert images.pair_images(ok)[0].shape == (480, 640)



def test_image_files_declare_their_size_in_every_format_read(tmp_path) -> None:
    """What folder sources check before decoding (common/wire/limits.py)."""
    from stereonav.common.wire import limits
    from tests.support.bombs import png_declaring

    gray, colour = np.zeros((37, 53), np.uint8), np.zeros((37, 53, 3), np.uint8)
    for ext, img in ((".png", gray), (".jpg", gray), (".pgm", gray), (".ppm", colour),
                     (".bmp", gray), (".tif", gray), (".tif", colour), (".webp", colour),
                     (".pfm", gray.astype(np.float32))):
        ok, data = cv2.imencode(ext, img)
        assert ok and limits.declared_image_size(data.tobytes()) == (53, 37), ext
    ok, data = cv2.imencode(".webp", colour, [cv2.IMWRITE_WEBP_QUALITY, 101])   # lossless
    assert ok and data[12:16].tobytes() == b"VP8L"
    assert limits.declared_image_size(data.tobytes()) == (53, 37)
    assert limits.declared_image_size(b"GIF89a....") is None
    assert limits.declared_image_size(b"II*\x00\xff\xff\xff\x7f") is None   # IFD beyond the end
    bomb = png_declaring(tmp_path / "x.png", 20000, 20000).read_bytes()
    assert len(bomb) < 1000 and limits.declared_image_size(bomb) == (20000, 20000)
    assert limits.image_size_problem(20000, 20000) == "20000x20000 exceeds the limit 4096x4096"
