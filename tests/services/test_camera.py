"""``stereonav camera``: replays, seq/stamps/camera block, waiting for a subscriber."""

from __future__ import annotations

import io
import subprocess
import sys
import time

import cv2
import numpy as np
import pytest

from common import keys, messages, scenes
from services import camera

ROBOT = "robot"


def _run(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tools.cli", "camera", *argv],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("argv, words", [
    (["--source", "/no/such/folder"], "no file or folder"),
    (["--source", "sample", "--fps", "-1"], "--fps must be >= 0"),
    (["--source", "sample", "--focal-px", "300"], "together"),
    (["--source", "sample", "--jpeg-quality", "101"], "0..100"),
    (["--source", "sample", "--size", "big"], "WIDTHxHEIGHT"),
    (["--source", "sample", "--robot", "a/b"], "bad robot id"),
    (["--source", "sample", "--start", "999"], "past the end"),
])
def test_bad_input_is_exit_2_with_one_clear_line(argv, words):
    out = _run(*argv)
    assert out.returncode == 2, out.stderr
    assert words in out.stderr and "Traceback" not in out.stderr


def test_progress_bar_text():
    buf = io.StringIO()
    bar = camera.ProgressBar(4, buf, width=8)
    bar.update(2, force=True)
    bar.finish(4)
    text = buf.getvalue()
    assert text.startswith("\r[####....]     2/4")
    assert "\r[########]     4/4" in text and text.endswith("\n")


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
    left, _right = messages.pair_images(first)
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
                        "--focal-px", "300", "--baseline-m", "0.1")
    assert pairs.wait_for(lambda v: len(v) >= 8, 30), cluster.logs()
    status = cluster.status(ROBOT, "camera")
    assert status["processed"] >= 8 and status["params"]["encoding"] == "jpeg"
    t0 = time.monotonic()
    assert cam.stop() == 0
    assert time.monotonic() - t0 < 2.0
    got = pairs.values()
    assert [p.seq for p in got] == list(range(len(got)))
    assert all(p.encoding == "jpeg" for p in got)
    assert got[0].camera == messages.Camera(300.0, 0.1)
    left0, _ = messages.pair_images(got[0])
    left3, _ = messages.pair_images(got[3])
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
    left, _ = messages.pair_images(p)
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
