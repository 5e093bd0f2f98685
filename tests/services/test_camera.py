"""``stereonav camera``: replays, seq/stamps/camera block, waiting for a subscriber."""

from __future__ import annotations

import subprocess
import sys
import time
import types

import cv2
import numpy as np
import pytest
import zenoh

from stereonav.common.datasets import scenes
from stereonav.common.wire import images, keys, messages
from stereonav.services import camera
from tests.support import damage_a_chunk

ROBOT = "robot"


def _run(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "camera", *argv],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("argv, words", [
    (["--source", "/no/such/folder"], "no file or folder"),
    (["--source", "sample", "--fps", "-1"], "--fps must be >= 0"),
    (["--source", "sample", "--focal-px", "300"], "together"),
    (["--source", "sample", "--jpeg-quality", "101"], "0..100"),
    (["--source", "sample", "--size", "big"], "WIDTHxHEIGHT"),
    (["--source", "sample", "--robot", "a/b"], "bad robot id"),
    (["--source", "sample", "--start", "999"], "past the end"),
    (["--source", ".", "--left-glob", "*_L.png"], "--left-glob and --right-glob together"),
    (["--source", "sample", "--left-glob", "*_L.png", "--right-glob", "*_R.png"],
     "apply to a folder source only"),
    (["--source", "sample", "--check-rectification", "0"], "--check-rectification must be > 0"),
    (["--source", "sample", "--height-m", "-0.5"], "height_m = -0.5 is outside (0, 100]"),
    (["--source", "sample", "--pitch-deg", "120"], "pitch_deg = 120 is outside [-90, 90]"),
])
def test_bad_input_is_exit_2_with_one_clear_line(argv, words):
    out = _run(*argv)
    assert out.returncode == 2, out.stderr
    assert words in out.stderr and "Traceback" not in out.stderr


def test_finite_sources_block_on_congestion_and_live_devices_drop():
    from stereonav.common.media import sources

    with sources.open_source("sample", count=2) as src:
        assert camera.congestion_control(src) == zenoh.CongestionControl.BLOCK
    for kind, want in (("folder", zenoh.CongestionControl.BLOCK),
                       ("video", zenoh.CongestionControl.BLOCK),
                       ("mcap", zenoh.CongestionControl.BLOCK),
                       ("device", zenoh.CongestionControl.DROP)):
        assert camera.congestion_control(types.SimpleNamespace(kind=kind)) == want, kind
    assert sources.DeviceSource.kind == "device"


@pytest.mark.slow
def test_replay_waits_for_a_subscriber_and_loses_nothing(cluster):
    cluster.start_router()
    cam = cluster.start("camera", "--source", "sample", "--start", "10", "--count", "5",
                        "--fps", "20", "--robot", ROBOT, "--progress")
    cluster.wait_alive(ROBOT, "camera", proc=cam)
    time.sleep(1.0)                      # nobody listens yet: the camera must wait
    assert cam.alive()
    pairs = cluster.collect(keys.pair_key(ROBOT), messages.decode_pair)
    assert cam.wait(30) == 0, cluster.logs()
    assert pairs.wait_for(lambda v: len(v) >= 5, 5)
    got = pairs.values()
    assert [p.seq for p in got] == [0, 1, 2, 3, 4]
    stamps = [p.stamp_ns for p in got]
    assert stamps == sorted(stamps) and len(set(stamps)) == 5
    assert 0.03 < (stamps[-1] - stamps[0]) / 4e9 < 0.1, "paced at about 20 fps"
    manifest = scenes.load_manifest()
    cam_block = manifest["camera"]
    first = got[0]
    assert (first.width, first.height, first.encoding) == (320, 240, "mono8")
    assert first.camera == messages.Camera(cam_block["focal_px"], cam_block["baseline_m"])
    left, _right = images.pair_images(first)
    want = cv2.imread(str(scenes.sample_dir() / manifest["frames"][10]["left"]),
                      cv2.IMREAD_GRAYSCALE)
    assert np.array_equal(left, want), "frame 10 first, lossless"
    log = cam.log()
    assert "5/5" in log and "\r[" in log and "5 pairs published" in log


@pytest.mark.slow
def test_loop_keeps_counting_and_sigterm_is_a_clean_exit(cluster):
    cluster.start_router()
    pairs = cluster.collect(keys.pair_key(ROBOT), messages.decode_pair)
    cam = cluster.start("camera", "--source", "sample", "--count", "3", "--loop", "--fps",
                        "50", "--robot", ROBOT, "--encoding", "jpeg", "--jpeg-quality", "80",
                        "--focal-px", "300", "--baseline-m", "0.1", "--height-m", "0.45",
                        "--pitch-deg", "7.5")
    assert pairs.wait_for(lambda v: len(v) >= 8, 30), cluster.logs()
    status = cluster.status(ROBOT, "camera")
    assert status["processed"] >= 8 and status["params"]["encoding"] == "jpeg"
    assert status["params"]["congestion_control"] == "block"     # a finite source
    t0 = time.monotonic()
    assert cam.stop() == 0
    assert time.monotonic() - t0 < 2.0
    got = pairs.values()
    assert [p.seq for p in got] == list(range(len(got)))
    assert all(p.encoding == "jpeg" for p in got)
    assert got[0].camera == messages.Camera(300.0, 0.1, height_m=0.45, pitch_deg=7.5)
    left0, _ = images.pair_images(got[0])
    left3, _ = images.pair_images(got[3])
    assert np.abs(left0.astype(int) - left3.astype(int)).mean() < 1.0, "frame 0 again"


@pytest.mark.slow
def test_no_wait_publishes_at_once_and_png_is_lossless(cluster):
    cluster.start_router()
    cam = cluster.start("camera", "--source", "sample", "--count", "2", "--fps", "0",
                        "--robot", ROBOT, "--no-wait", "--encoding", "png")
    assert cam.wait(30) == 0, cluster.logs()   # nobody listened; it did not wait
    pairs = cluster.collect(keys.pair_key(ROBOT), messages.decode_pair)
    cam = cluster.start("camera", "--source", "sample", "--count", "1", "--fps", "0",
                        "--robot", ROBOT, "--encoding", "png")
    assert cam.wait(30) == 0
    assert pairs.wait_for(lambda v: len(v) >= 1, 5)
    (p,) = pairs.values()
    left, _ = images.pair_images(p)
    manifest = scenes.load_manifest()
    want = cv2.imread(str(scenes.sample_dir() / manifest["frames"][0]["left"]),
                      cv2.IMREAD_GRAYSCALE)
    assert p.encoding == "png" and np.array_equal(left, want)


@pytest.mark.slow
def test_wait_timeout_starts_anyway(cluster):
    cluster.start_router()
    cam = cluster.start("camera", "--source", "sample", "--count", "1", "--robot", ROBOT,
                        "--wait-timeout", "0.5")
    assert cam.wait(30) == 0
    assert "starting anyway" in cam.log()


@pytest.mark.slow
def test_left_and_right_globs_name_the_files_of_a_folder(cluster, tmp_path):
    manifest = scenes.load_manifest()
    want = []
    for i in (3, 4):
        frame = manifest["frames"][i]
        left = cv2.imread(str(scenes.sample_dir() / frame["left"]), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(scenes.sample_dir() / frame["right"]), cv2.IMREAD_GRAYSCALE)
        cv2.imwrite(str(tmp_path / f"shot{i}_L.png"), left)
        cv2.imwrite(str(tmp_path / f"shot{i}_R.png"), right)
        want.append((left, right))
    out = _run("--source", str(tmp_path), "--no-wait", "--fps", "0")
    assert out.returncode == 2 and "--left-glob" in out.stderr      # no layout recognised
    cluster.start_router()
    pairs = cluster.collect(keys.pair_key(ROBOT), messages.decode_pair)
    cam = cluster.start("camera", "--source", str(tmp_path), "--left-glob", "*_L.png",
                        "--right-glob", "*_R.png", "--fps", "0", "--robot", ROBOT)
    assert cam.wait(30) == 0, cluster.logs()
    assert pairs.wait_for(lambda v: len(v) >= 2, 5)
    got = [images.pair_images(p) for p in pairs.values()]
    assert len(got) == 2
    for (gl, gr), (wl, wr) in zip(got, want, strict=True):
        assert np.array_equal(gl, wl) and np.array_equal(gr, wr)


def _recording(path, n: int = 12, chunk_size: int = 4000) -> None:
    from stereonav.common.media.recording import Recorder

    rng = np.random.default_rng(0)
    with Recorder(path, foxglove=False, chunk_size=chunk_size) as rec:
        for i in range(n):
            left = rng.integers(0, 256, (48, 128), dtype=np.uint8)
            pair = images.pair_from_images(left, np.roll(left, -2, axis=1), robot=ROBOT,
                                             seq=i, stamp_ns=10**9 + i * 10**8)
            rec.write_message(pair, log_time_ns=10**9 + i * 10**8)


def test_a_junk_or_truncated_recording_is_exit_2_with_one_clear_line(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a recording at all\n" * 10)
    out = _run("--source", str(junk))
    assert out.returncode == 2
    assert out.stderr.strip() == f"stereonav camera: {junk} is not an MCAP file"
    good = tmp_path / "good.mcap"
    _recording(good)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(good.read_bytes()[:40])        # the header only: no pair left
    out = _run("--source", str(cut))
    assert out.returncode == 2 and "holds no recorded pairs" in out.stderr
    assert "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) <= 2


def test_from_past_the_last_pair_is_exit_2_saying_where_the_pairs_are(tmp_path):
    run = tmp_path / "run.mcap"
    _recording(run)                                 # pairs 0.0 .. 1.1 s into the recording
    out = _run("--source", str(run), "--from", "10")
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == (f"stereonav camera: {run}: no pairs at or after 10 s "
                                  "(its pairs span 0.0-1.1 s)")


@pytest.mark.slow
def test_a_damaged_chunk_mid_replay_is_a_clear_failure(cluster, tmp_path):
    good = tmp_path / "good.mcap"
    _recording(good)
    bad = tmp_path / "bad.mcap"
    damage_a_chunk(good, bad)
    cluster.start_router()
    cam = cluster.start("camera", "--source", str(bad), "--rate", "max", "--no-wait",
                        "--robot", ROBOT)
    assert cam.wait(30) == 1
    log = cam.log()
    assert f"stereonav camera: {bad} is corrupt or truncated" in log
    assert "Traceback" not in log


@pytest.mark.slow
def test_check_rectification_is_logged_and_in_the_status(cluster):
    """--check-rectification 1: the check runs every second on the frame being published;
    its last result is in the status and in the log."""
    cluster.start_router()
    cam = cluster.start("camera", "--source", "sample", "--loop", "--fps", "10", "--robot",
                        ROBOT, "--check-rectification", "1", "-v")
    cluster.wait_alive(ROBOT, "camera", proc=cam)
    status = cluster.wait_status(
        ROBOT, "camera", lambda s: (s.get("rectification") or {}).get("frame") not in
        (None, 0) and s["processed"] > 20, timeout=30)
    check = status["rectification"]
    assert check["verdict"] == "good", cluster.logs()
    assert check["p95_px"] < 0.5 and check["matches"] > 100
    assert "rectification: good: vertical disparity median" in cam.log()


def _args(*argv: str):
    return camera.build_parser().parse_args(["--source", "sample", *argv])


def test_mounting_comes_from_the_calibration_file_and_the_flags_override_it(tmp_path):
    path = tmp_path / "calib.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("height_m", 0.55)
    fs.write("pitch_deg", 12.0)
    fs.write("mount_x_m", 0.2)
    fs.release()
    source = types.SimpleNamespace(camera=messages.Camera(277.0, 0.12))
    args = _args("--calibration", str(path), "--pitch-deg", "5")
    cam = camera.source_camera(source, args, camera.mounting(args))
    assert cam == messages.Camera(277.0, 0.12, height_m=0.55, pitch_deg=5.0, mount_x_m=0.2)
    # no mounting anywhere: the camera block stays as the source gives it
    args = _args()
    assert camera.source_camera(source, args, camera.mounting(args)) == source.camera


def test_mounting_without_focal_length_is_not_sent(caplog):
    args = _args("--height-m", "0.5")
    got = camera.source_camera(types.SimpleNamespace(camera=None), args, camera.mounting(args))
    assert got is None and "needs the focal length" in caplog.text
