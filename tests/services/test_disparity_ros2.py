"""``stereonav disparity --ros2 rmw-zenoh``: the DisparityImage a ROS 2 node receives holds
exactly the map stereonav published, with rmw_zenoh's key, tokens, attachment and GID, and
the camera's mounting is on /tf_static for a subscriber that joins later."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import zenoh
import zenoh.ext

from stereonav.common.ros2 import perception as P
from stereonav.common.ros2 import rmw_zenoh as rz
from stereonav.common.wire import images, keys, messages
from stereonav.common.wire.messages import Camera
from tests.services.test_drive import Samples

ROBOT = "robot"


def _pair(seq: int, camera: Camera | None) -> bytes:
    rng = np.random.default_rng(seq)
    wide = rng.integers(0, 256, (120, 170), dtype=np.uint8)
    pair = images.pair_from_images(wide[:, :160].copy(), wide[:, 10:170].copy(), robot=ROBOT,
                                   seq=seq, stamp_ns=time.time_ns(), camera=camera)
    return messages.encode_pair(pair)


@pytest.mark.parametrize("argv, words", [
    (["--ros2", "rmw-zenoh", "--disparity-topic", "bad topic"], "bad ROS 2 topic name"),
    (["--ros2", "rmw-zenoh", "--height-m", "-1"], "--height-m"),
    (["--ros2", "rmw-zenoh", "--node-name", "9x"], "node name"),
])
def test_bad_ros2_flags_are_exit_2(argv: list[str], words: str) -> None:
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "disparity", *argv],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_disparity_image_and_tf_static_over_rmw_zenoh(cluster: object) -> None:
    cluster.start_router()  # type: ignore[attr-defined]
    s: zenoh.Session = cluster.session  # type: ignore[attr-defined]
    ros = Samples(s, f"0/disparity/{P.DISPARITY_IMAGE.dds_name}/**")
    ours = cluster.collect(keys.disparity_key(ROBOT),  # type: ignore[attr-defined]
                           messages.decode_disparity)
    points = Samples(s, f"0/points2/{P.POINT_CLOUD2.dds_name}/**")
    cluster.start_service("disparity", "--ros2", "rmw-zenoh",  # type: ignore[attr-defined]
                          "--points-topic", "points2", "--max-disparity", "16", "--window", "5",
                          "--height-m", "0.35",
                          "--pitch-deg", "8", "--mount-x-m", "0.1")
    camera = Camera(focal_px=400.0, baseline_m=0.12)
    try:
        for seq in range(1, 4):     # one at a time: the service serves the freshest pair
            payload = _pair(seq, camera)
            for _attempt in range(4):   # the first put may race the subscriber's routing
                cluster.put(keys.pair_key(ROBOT), payload)  # type: ignore[attr-defined]
                with contextlib.suppress(AssertionError):
                    ros.wait(lambda items, n=seq: len(items) >= n, timeout=5)  # type: ignore[misc]
                    break
        cluster.put(keys.pair_key(ROBOT), _pair(9, None))  # type: ignore[attr-defined]
        assert ours.wait_for(lambda v: any(d.camera is None for d in v), 10)

        key = f"0/disparity/{P.DISPARITY_IMAGE.dds_name}/{P.DISPARITY_IMAGE.type_hash}"
        assert {k for _, k, _, _ in ros.items} == {key}
        tokens = {str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/0/**", timeout=3)
                  if r.ok is not None}
        node = [t for t in tokens if t.endswith("/NN/%/%/stereonav_disparity")]
        assert len(node) == 1
        zid = node[0].split("/")[2]
        pub_token = (f"@ros2_lv/0/{zid}/0/1/MP/%/%/stereonav_disparity/%disparity/"
                     f"{P.DISPARITY_IMAGE.dds_name}/{P.DISPARITY_IMAGE.type_hash}/2::,1:,:,:,,")
        tf_token = (f"@ros2_lv/0/{zid}/0/2/MP/%/%/stereonav_disparity/%tf_static/"
                    f"{P.TF_MESSAGE.dds_name}/{P.TF_MESSAGE.type_hash}/:1:,1:,:,:,,")
        assert pub_token in tokens and tf_token in tokens
        atts = [rz.decode_attachment(a)[0] for _, _, _, a in ros.items]
        seqs = [a.sequence_number for a in atts]     # rising from 1 (best effort: a sample
        assert seqs[0] >= 1 and seqs == sorted(set(seqs))   # may be dropped, never repeated)
        assert all(a.gid == rz.gid_of(pub_token) for a in atts)

        # the ROS message holds the very map stereonav published, with f and T for f * T / d
        by_stamp = {d.stamp_ns: d for d in ours.values()}
        no_camera = next(d.stamp_ns for d in ours.values() if d.camera is None)
        for _, _, payload, _ in ros.items:
            msg = P.decode_disparity_image(payload)
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            assert stamp != no_camera       # a map without a camera block is not sent
            mine = by_stamp[stamp]
            got = np.frombuffer(bytes(msg.image.data), "<f4").reshape(120, 160)
            want = np.frombuffer(mine.data, np.uint8).reshape(120, 160)
            np.testing.assert_array_equal(got, want.astype(np.float32))
            assert (msg.f, msg.t, msg.max_disparity) == (400.0, pytest.approx(0.12), 15.0)
            assert msg.header.frame_id == P.OPTICAL_FRAME
            assert np.median(got[10:-10, 30:-10]) == 10.0     # the pair's 10 px shift

        # the point cloud: z = f * T / d = 400 * 0.12 / 10 at the pair's shift
        points.wait(lambda items: len(items) >= 1)   # best effort, DROP: maybe not all
        cloud = P.decode_point_cloud2(points.items[0][2])
        xyz = np.frombuffer(bytes(cloud.data), "<f4").reshape(120, 160, 3)
        assert np.nanmedian(xyz[10:-10, 30:-10, 2]) == pytest.approx(4.8, rel=1e-6)

        # /tf_static, published before this subscriber existed, from the publisher's cache
        heard: list[zenoh.Sample] = []
        done = threading.Event()

        def on_tf(sample: zenoh.Sample) -> None:
            heard.append(sample)
            done.set()

        sub = zenoh.ext.declare_advanced_subscriber(
            s, f"0/tf_static/{P.TF_MESSAGE.dds_name}/{P.TF_MESSAGE.type_hash}", on_tf,
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True))
        try:
            assert done.wait(5.0)
        finally:
            sub.undeclare()
        tf = P.decode_tf(heard[0].payload.to_bytes())
        assert [(p, c) for p, c, _, _ in tf] == [(P.BASE_FRAME, P.CAMERA_FRAME),
                                                 (P.CAMERA_FRAME, P.OPTICAL_FRAME),
                                                 (P.BASE_FRAME, P.SCAN_FRAME)]
        assert tf[0][2] == (0.1, 0.0, 0.35)
        assert rz.decode_attachment(heard[0].attachment.to_bytes())[0].gid == \
            rz.gid_of(tf_token)
    finally:
        ros.close()
        points.close()
