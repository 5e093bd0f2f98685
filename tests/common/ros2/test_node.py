"""One ROS 2 node with several rmw_zenoh publishers, and /tf_static's transient-local
publisher that a subscriber joining later still hears (two Zenoh peers on loopback)."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh
import zenoh.ext

from stereonav.common.ros2 import perception as P
from stereonav.common.ros2 import rmw_zenoh as rz
from stereonav.common.ros2.node import Ros2Node


def _tokens(session: zenoh.Session) -> set[str]:
    return {str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**", timeout=2)
            if r.ok is not None}


def test_node_tokens_gids_and_late_joiner_of_tf_static(
        two_peers: tuple[zenoh.Session, zenoh.Session]) -> None:
    ours, ros = two_peers
    mount = P.Mounting(height_m=0.4, pitch_deg=12.0)
    with Ros2Node(ours, "stereonav_disparity") as node:
        disp = node.publisher(P.DISPARITY_IMAGE, "disparity", rz.Qos("best_effort", 1))
        tf = node.publisher(P.TF_MESSAGE, "/tf_static", rz.Qos("reliable", 1, "transient_local"))
        tf.put(P.encode_tf_static(mount, 5))
        time.sleep(0.3)
        zid = str(ours.info.zid())
        tokens = _tokens(ros)
        assert f"@ros2_lv/0/{zid}/0/0/NN/%/%/stereonav_disparity" in tokens
        tf_token = (f"@ros2_lv/0/{zid}/0/2/MP/%/%/stereonav_disparity/%tf_static/"
                    f"{P.TF_MESSAGE.dds_name}/{P.TF_MESSAGE.type_hash}/:1:,1:,:,:,,")
        assert tf_token in tokens and tf.gid == rz.gid_of(tf_token)
        assert disp.key == f"0/disparity/{P.DISPARITY_IMAGE.dds_name}/" \
                           f"{P.DISPARITY_IMAGE.type_hash}"
        assert disp.gid != tf.gid and len(tokens) == 3

        # a subscriber declared after the put, as rmw_zenoh declares a transient-local one
        # (advanced subscriber with history, detecting late publishers), gets the sample
        got: list[zenoh.Sample] = []
        done = threading.Event()

        def on_sample(sample: zenoh.Sample) -> None:
            got.append(sample)
            done.set()

        sub = zenoh.ext.declare_advanced_subscriber(
            ros, tf.key, on_sample,
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True))
        try:
            assert done.wait(5.0)
        finally:
            sub.undeclare()
        att, _ = rz.decode_attachment(got[0].attachment.to_bytes())
        assert att.sequence_number == 1 and att.gid == tf.gid
        assert P.decode_tf(got[0].payload.to_bytes())[0][2] == (0.0, 0.0, 0.4)
    time.sleep(0.3)
    assert not _tokens(ros)


def test_odometry_subscription_decodes_counts_and_announces(
        two_peers: tuple[zenoh.Session, zenoh.Session]) -> None:
    from stereonav.common.logic.counters import Counters

    ours, ros = two_peers
    got: list[P.Odom] = []
    counters = Counters("decide", "robot")
    with Ros2Node(ours, "stereonav_decide") as node:
        node.publisher(P.LASER_SCAN, "scan", rz.Qos("best_effort", 1))
        sub = node.subscription(P.ODOMETRY, "odom", P.decode_odometry, got.append,
                                counters=counters, max_payload=P.ODOMETRY_PAYLOAD_LIMIT)
        time.sleep(0.3)
        zid = str(ours.info.zid())
        tokens = _tokens(ros)
        assert (f"@ros2_lv/0/{zid}/0/2/MS/%/%/stereonav_decide/%odom/"
                f"{P.ODOMETRY.dds_name}/{P.ODOMETRY.type_hash}/2::,1:,:,:,,") in tokens
        # a robot base's publisher, with a Humble-style hash chunk: any hash is taken
        key = f"0/odom/{P.ODOMETRY.dds_name}/TypeHashNotSupported"
        ros.put(key, P.encode_odometry(2.0, 1.0, 0.5, 0.25, 0.1, 7))
        ros.put(key, b"\x00\x01\x00\x00garbage")
        ros.put(key, bytes(P.ODOMETRY_PAYLOAD_LIMIT + 1))
        deadline = time.monotonic() + 5
        while (sub.received + sub.rejected) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
    assert len(got) == 1 and (got[0].x_m, got[0].y_m, got[0].v_mps) == (2.0, 1.0, 0.25)
    assert got[0].yaw_rad == pytest.approx(0.5) and got[0].stamp_ns == 7
    assert sub.rejected == 2
    assert counters.status()["rejected"] == {"bad_cdr": 1, "too_large": 1}
