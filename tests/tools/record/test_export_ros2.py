"""``stereonav export-ros2``: a recording becomes a rosbag2 folder (MCAP storage) that
rosbags' reader reads back message for message, with the values stereonav recorded."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from ruamel.yaml import YAML

from stereonav.common.media.recording import Recorder
from stereonav.common.ros2 import bag, cdr
from stereonav.common.ros2 import perception as P
from stereonav.common.wire import images
from stereonav.common.wire.messages import Camera, CmdVel, Odometry, Scan
from stereonav.tools.record import export_ros2

T0 = 1_700_000_000_000_000_000
CAMERA = Camera(focal_px=300.0, baseline_m=0.1)


def _recording(path: Path, frames: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(1)
    maps = []
    with Recorder(path, foxglove=False) as rec:
        for i in range(frames):
            stamp = T0 + i * 200_000_000
            left = rng.integers(0, 256, (48, 64), dtype=np.uint8)
            rec.write_message(images.pair_from_images(left, np.roll(left, -4, axis=1),
                                                      robot="r1", seq=i, stamp_ns=stamp,
                                                      camera=CAMERA), log_time_ns=stamp + 1)
            disp = (np.arange(48 * 64).reshape(48, 64) % 16).astype(np.uint8)
            maps.append(disp)
            rec.write_message(images.disparity_from_array(
                disp, robot="r1", seq=i, stamp_ns=stamp, max_disparity=16, camera=CAMERA),
                log_time_ns=stamp + 2)
            rec.write_message(Scan(robot="r1", seq=i, stamp_ns=stamp, angle_min_rad=-0.5,
                                   angle_increment_rad=0.25, range_min_m=0.2, range_max_m=5.0,
                                   ranges_m=np.array([1.0, np.inf, np.nan, 2.0 + i, 5.0],
                                                     np.float32)),
                              log_time_ns=stamp + 2)
            rec.write_message(Odometry(robot="r1", seq=i, stamp_ns=stamp, x_m=0.1 * i, y_m=0.0,
                                       yaw_rad=0.05 * i, linear_mps=0.5, angular_radps=0.25,
                                       source="sim"), log_time_ns=stamp + 2)
            rec.write_message(CmdVel(robot="r1", seq=i, stamp_ns=stamp + 3,
                                     linear_x_mps=0.2, angular_z_radps=-0.1 * i),
                              log_time_ns=stamp + 3)
    return maps


def test_export_reads_back_message_for_message(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    maps = _recording(run)
    out = tmp_path / "bag"
    assert export_ros2.main([str(run), "-o", str(out), "--height-m", "0.3",
                             "--pitch-deg", "5"]) == 0
    printed = capsys.readouterr().out
    assert "wrote" in printed and "/cmd_vel" in printed

    meta = YAML(typ="safe").load((out / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]
    assert meta["storage_identifier"] == "mcap" and meta["version"] == bag.BAG_VERSION
    assert meta["relative_file_paths"][0].endswith(".mcap")
    hashes = {t["topic_metadata"]["name"]: t["topic_metadata"]["type_description_hash"]
              for t in meta["topics_with_message_count"]}
    assert hashes[bag.DISPARITY] == P.DISPARITY_IMAGE.type_hash
    assert hashes[bag.LEFT_IMAGE] == hashes[bag.RIGHT_IMAGE] == cdr.IMAGE.type_hash
    assert hashes[bag.CMD_VEL] == cdr.TWIST.type_hash
    assert hashes[bag.TF_STATIC] == P.TF_MESSAGE.type_hash
    assert hashes[bag.SCAN] == P.LASER_SCAN.type_hash
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in meta["topics_with_message_count"]}
    assert counts == {bag.LEFT_IMAGE: 3, bag.RIGHT_IMAGE: 3, bag.LEFT_INFO: 3,
                      bag.RIGHT_INFO: 3, bag.DISPARITY: 3, bag.SCAN: 3, bag.CMD_VEL: 3,
                      bag.ODOM: 3, bag.TF_STATIC: 1}

    got = list(bag.read_bag(out))
    assert [ts for _, _, ts, _ in got] == sorted(ts for _, _, ts, _ in got)
    disparities = [m for topic, _, _, m in got if topic == bag.DISPARITY]
    for want, msg in zip(maps, disparities, strict=True):
        values = np.frombuffer(bytes(msg.image.data), "<f4").reshape(48, 64)
        np.testing.assert_array_equal(values, want.astype(np.float32))
        assert (msg.f, msg.t) == (300.0, pytest.approx(0.1))
    scans = [m for topic, _, _, m in got if topic == bag.SCAN]
    assert [float(m.ranges[3]) for m in scans] == [2.0, 3.0, 4.0]
    first = np.asarray(scans[0].ranges)     # +inf (free) and NaN (unknown) kept as they are
    assert first[0] == 1.0 and np.isposinf(first[1]) and np.isnan(first[2]) and first[4] == 5
    assert scans[0].header.frame_id == "stereonav_scan" and scans[0].angle_min == -0.5
    odoms = [m for topic, _, _, m in got if topic == bag.ODOM]
    assert [round(m.pose.pose.position.x, 6) for m in odoms] == [0.0, 0.1, 0.2]
    assert odoms[2].twist.twist.angular.z == 0.25 and odoms[2].child_frame_id == "base_link"
    twists = [(m.linear.x, m.angular.z) for topic, _, _, m in got if topic == bag.CMD_VEL]
    assert twists == [(0.2, 0.0), (0.2, -0.1), (0.2, -0.2)]
    lefts = [m for topic, _, _, m in got if topic == bag.LEFT_IMAGE]
    assert lefts[1].header.stamp.nanosec == 200_000_000 and lefts[1].encoding == "mono8"
    right_info = next(m for topic, _, _, m in got if topic == bag.RIGHT_INFO)
    assert right_info.p[3] == pytest.approx(-300.0 * 0.1)
    tf = next(m for topic, _, _, m in got if topic == bag.TF_STATIC)
    assert tf.transforms[0].transform.translation.z == pytest.approx(0.3)


def test_export_refuses_an_existing_folder_and_a_missing_recording(tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    _recording(run, frames=1)
    (tmp_path / "bag").mkdir()
    for argv, words in (([str(run), "-o", str(tmp_path / "bag")], "exists"),
                        ([str(tmp_path / "none.mcap"), "-o", str(tmp_path / "b2")],
                         "no such recording")):
        res = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "export-ros2",
                              *argv], capture_output=True, text=True, timeout=60)
        assert res.returncode != 0 and words in res.stderr and "Traceback" not in res.stderr
