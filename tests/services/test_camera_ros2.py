"""``camera --source ros2:LEFT,RIGHT`` over a router: the test session publishes CDR
``sensor_msgs/msg/Image`` and ``CameraInfo`` on rmw_zenoh keys (with their attachment, as a
ROS 2 camera driver would), and the whole pipeline decides; bad images are rejected,
counted, and the camera carries on."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from stereonav.common.datasets import scenes
from stereonav.common.media.sources import read_image
from stereonav.common.ros2 import cdr
from stereonav.common.ros2 import rmw_zenoh as rz
from stereonav.common.wire import keys, messages

ROBOT = "robot"
SAMPLE = Path(scenes.__file__).resolve().parent / "sample"
LEFT, RIGHT = "/stereo/left/image_rect", "/stereo/right/image_rect"
FOCAL, BASELINE = 277.0, 0.12
T0 = 1_765_630_000_000_000_000


class RosCamera:
    """Publishes like a ROS 2 stereo driver on rmw_zenoh: images, camera infos, attachments."""

    def __init__(self, cluster: Any) -> None:
        self.cluster = cluster
        self.seq = 0
        self.gid = rz.gid_of("test-driver")
        self.baseline = BASELINE

    def put(self, topic: str, rtype: cdr.RosType, payload: bytes) -> None:
        self.seq += 1
        att = rz.encode_attachment(rz.Attachment(self.seq, time.time_ns(), self.gid))
        # blocking, as a reliable ROS 2 publisher: under CI load the router dropped one small
        # bad payload queued behind image fragments (congestion control ``drop``), and the
        # exact rejection counts below then read 1 where 2 were sent
        self.cluster.session.put(rz.data_key(0, topic, rtype.dds_name, rtype.type_hash),
                                 payload, attachment=att,
                                 congestion_control=zenoh.CongestionControl.BLOCK)

    def frame(self, index: int, stamp_ns: int) -> None:
        for side, topic in (("left", LEFT), ("right", RIGHT)):
            img = read_image(SAMPLE / side / f"{index:06d}.png", gray=True)
            tx = 0.0 if side == "left" else -FOCAL * self.baseline
            info_topic = topic.rsplit("/", 1)[0] + "/camera_info"
            self.put(info_topic, cdr.CAMERA_INFO,
                     cdr.encode_camera_info(img.shape[1], img.shape[0], FOCAL, stamp_ns, tx=tx))
            self.put(topic, cdr.IMAGE, cdr.encode_image(img, stamp_ns, frame_id=side))


def test_bad_ros2_specs_are_exit_2() -> None:
    for spec, words in (("ros2:/only_one", "ros2:LEFT_TOPIC,RIGHT_TOPIC"),
                        ("ros2:/a b,/c", "bad ROS 2 topic name"),
                        ("ros2:/x/img,/x/img", "one topic")):
        out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "camera",
                              "--source", spec], capture_output=True, text=True, timeout=60)
        assert out.returncode == 2 and words in out.stderr, out.stderr
        assert "Traceback" not in out.stderr


@pytest.mark.slow
def test_ros2_images_feed_the_pipeline(cluster: Any) -> None:
    expected = scenes.expected_actions()
    cluster.start_router()
    cluster.start_service("disparity")
    cluster.start_service("decide")
    pairs = cluster.collect(keys.pair_key(ROBOT), messages.decode_pair)
    directions = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    cluster.start_service("camera", "--source", f"ros2:{LEFT},{RIGHT}", "--fps", "0")
    driver = RosCamera(cluster)

    def decided() -> dict[int, str]:
        """frame index -> action, through the pair's recorded (header) stamp."""
        frame_of = {p.seq: (p.recorded_stamp_ns - T0) // 100_000_000 for p in pairs.values()}
        return {frame_of[d.seq]: d.action for d in directions.values()
                if not d.stale and d.seq in frame_of}

    for index in range(12):
        driver.frame(index, T0 + index * 100_000_000)
        time.sleep(0.1)
    assert directions.wait_for(lambda v: len(decided()) >= 6, 30), cluster.logs()
    got = decided()
    assert all(got[i] == expected[i] for i in got), (got, expected[:12])
    first = pairs.values()[-1]
    assert first.camera is not None and first.camera.focal_px == FOCAL
    assert first.camera.baseline_m == pytest.approx(BASELINE)
    assert (first.width, first.height, first.encoding) == (320, 240, "mono8")

    # bad input: rejected and counted by reason, and the camera carries on; one at a time,
    # each counted before the next is sent, so a count reads what was sent
    img = np.zeros((240, 320), np.uint8)
    good = cdr.encode_image(img, T0)
    short = cdr.typestore().deserialize_cdr(good, cdr.IMAGE.ros_name)
    short.data = short.data[:-7]
    bad = ((LEFT, good[:100], "bad_cdr", 1),                                   # truncated
           (LEFT, b"\x00\x01\x00\x00" + b"\xff" * 64, "bad_cdr", 2),            # garbage
           (RIGHT, cdr.encode_image(img, T0, encoding="yuv422"), "bad_encoding", 1),
           (RIGHT, bytes(cdr.typestore().serialize_cdr(short, cdr.IMAGE.ros_name)),
            "size_mismatch", 1))
    for topic, payload, reason, count in bad:
        driver.put(topic, cdr.IMAGE, payload)
        status = cluster.wait_status(ROBOT, "camera", lambda st, r=reason, n=count:
                                     st["rejected"].get(r, 0) >= n)
    assert {r: status["rejected"].get(r, 0) for r in ("bad_cdr", "bad_encoding",
            "size_mismatch")} == {"bad_cdr": 2, "bad_encoding": 1, "size_mismatch": 1}, status
    before = len(decided())
    for index in range(12, 20):
        driver.frame(index, T0 + index * 100_000_000)
        time.sleep(0.1)
    assert directions.wait_for(lambda v: len(decided()) >= before + 3, 30), cluster.logs()
    got = decided()
    assert all(got[i] == expected[i] for i in got)


@pytest.mark.slow
def test_camera_info_is_judged_by_what_it_implies_and_the_latest_valid_one_counts(
        cluster: Any) -> None:
    """fx = 1e-300, P[3] = -1e10 passed (finite) and implied an infinite baseline; the
    camera kept the first camera block it saw, so 0.12 m after 5.0 m was ignored; a payload
    was copied off the bus before its size was checked. Now: refused and counted, the block
    follows the latest valid CameraInfo, an oversized payload is refused uncopied."""
    cluster.start_router()
    pairs = cluster.collect(keys.pair_key(ROBOT), messages.decode_pair)
    cluster.start_service("camera", "--source", f"ros2:{LEFT},{RIGHT}", "--fps", "0")
    driver = RosCamera(cluster)

    def send(first: int, n: int) -> None:
        for index in range(first, first + n):
            driver.frame(index % 60, T0 + index * 100_000_000)
            time.sleep(0.1)

    def baselines() -> list[float]:
        return [p.camera.baseline_m for p in pairs.values() if p.camera is not None]

    driver.baseline = 5.0
    send(0, 5)
    assert pairs.wait_for(lambda v: 5.0 in baselines(), 20), cluster.logs()
    right_info = RIGHT.rsplit("/", 1)[0] + "/camera_info"
    driver.put(right_info, cdr.CAMERA_INFO,
               cdr.encode_camera_info(320, 240, 1e-300, T0, tx=-1e10))
    huge = b"\x00\x01\x00\x00" + bytes(cdr.image_payload_limit(1920, 1200))
    driver.put(LEFT, cdr.IMAGE, huge)
    status = cluster.wait_status(ROBOT, "camera", lambda st: {"bad_field", "too_large"}
                                 <= set(st["rejected"]))
    assert status["rejected"]["bad_field"] == 1 and status["rejected"]["too_large"] == 1
    driver.baseline = BASELINE
    send(5, 5)
    assert pairs.wait_for(lambda v: baselines()[-1:] == [pytest.approx(BASELINE)], 20), \
        baselines()
    assert all(b in (5.0, pytest.approx(BASELINE)) for b in baselines())
