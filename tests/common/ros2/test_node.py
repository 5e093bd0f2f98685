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


def test_decide_side_scan_out_tf_and_odometry_in(
        two_peers: tuple[zenoh.Session, zenoh.Session]) -> None:
    import argparse

    import numpy as np

    from stereonav.common.ros2.node import DecideRos2, add_ros2_output_arguments
    from stereonav.common.wire import messages

    parser = argparse.ArgumentParser()
    add_ros2_output_arguments(parser, "stereonav_decide",
                              {"--scan-topic": ("scan", "LaserScan"),
                               "--odom-topic": ("odom", "Odometry (in)")})
    args = parser.parse_args(["--ros2", "rmw-zenoh", "--odom-topic", "/base/odom"])
    ours, ros = two_peers
    heard: list[tuple[str, bytes]] = []
    ros.declare_subscriber("0/**", lambda s: heard.append((str(s.key_expr),
                                                           s.payload.to_bytes())))
    taken: list[messages.Odometry] = []
    side = DecideRos2(ours, args, "r1",
                      take_odometry=lambda payload, now: taken.append(
                          messages.decode_odom(payload)))
    try:
        time.sleep(0.3)
        scan = messages.Scan(robot="r1", seq=1, stamp_ns=9, angle_min_rad=-0.5,
                             angle_increment_rad=0.5, range_min_m=0.2, range_max_m=4.0,
                             ranges_m=np.array([1.0, np.inf, np.nan], np.float32))
        side.publish(scan, messages.Camera(300.0, 0.1, height_m=0.3, pitch_deg=5.0))
        for i in range(2):
            ros.put(f"0/base/odom/{P.ODOMETRY.dds_name}/{P.ODOMETRY.type_hash}",
                    P.encode_odometry(0.5 * i, 0.0, 0.0, 0.2, 0.0, 100 + i))
        deadline = time.monotonic() + 5
        while (len(taken) < 2 or len(heard) < 2) and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        side.close()
    scans = [p for k, p in heard if k.startswith(f"0/scan/{P.LASER_SCAN.dds_name}/")]
    tfs = [p for k, p in heard if k.startswith("0/tf_static/")]
    assert len(scans) == 1 and len(tfs) == 1
    ranges = np.asarray(P.decode_laser_scan(scans[0]).ranges)
    assert ranges[0] == 1.0 and np.isposinf(ranges[1]) and np.isnan(ranges[2])
    assert P.decode_tf(tfs[0])[0][2] == (0.0, 0.0, 0.3)
    assert [(o.seq, o.x_m, o.source) for o in taken] == [(1, 0.0, "ros2"), (2, 0.5, "ros2")]
