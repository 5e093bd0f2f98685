"""The whole pipeline as real processes: router, camera, disparity, decide on loopback."""

from __future__ import annotations

import itertools
import time

import pytest

from stereonav.common.datasets import scenes
from stereonav.common.wire import keys, messages

pytestmark = pytest.mark.slow

ROBOT = "robot"


def _decisions(values: list[messages.Direction]) -> list[messages.Direction]:
    return [d for d in values if not d.stale]


def test_every_sample_frame_yields_its_decision(cluster):
    expected = scenes.expected_actions()
    cluster.start_router()
    cluster.start_service("disparity")
    cluster.start_service("decide")
    pairs = cluster.collect(keys.pair_key(ROBOT), messages.decode_pair)
    directions = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    camera = cluster.start("camera", "--source", "sample", "--fps", "10", "--robot", ROBOT)
    assert camera.wait(60) == 0, cluster.logs()
    n = len(expected)
    assert directions.wait_for(lambda v: len(_decisions(v)) >= n, 10), cluster.logs()

    sent = {p.seq: p for p in pairs.values()}
    got = _decisions(directions.values())
    assert sorted(sent) == list(range(n))
    assert [d.seq for d in got] == list(range(n)), "every frame decided once, in order"
    for d in got:
        assert d.robot == ROBOT
        assert d.stamp_ns == sent[d.seq].stamp_ns
        assert 0 < d.latency_ms < 5000
    actions = [d.action for d in got]
    mismatches = [(i, a, e) for i, (a, e) in enumerate(zip(actions, expected, strict=True))
                  if a != e]
    assert not mismatches, mismatches
    status = cluster.status(ROBOT, "disparity")
    assert status["received"] == n and status["processed"] == n and status["dropped"] == 0
    assert cluster.status(ROBOT, "decide")["processed"] == n


def test_kill_9_of_disparity_means_stop_then_recovery(cluster):
    stale_ms = 500
    cluster.start_router()
    disparity = cluster.start_service("disparity")
    cluster.start_service("decide", "--stale-ms", str(stale_ms))
    directions = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    cluster.start("camera", "--source", "sample", "--loop", "--fps", "10", "--robot", ROBOT)
    assert directions.wait_for(lambda v: len(_decisions(v)) >= 15, 60), cluster.logs()
    # the baseline, measured here and now: how late this host delivers the camera's
    # 10 decisions a second (the longest gap of the last ten, beyond 100 ms)
    arrivals = [t for t, _, d in directions.items if not d.stale][-10:]
    slack_s = max(0.0, max(b - a for a, b in itertools.pairwise(arrivals)) - 0.1)

    killed_at = time.monotonic()
    disparity.kill9()
    assert directions.wait_for(lambda v: v and v[-1].stale, 5), cluster.logs()
    first_stop = next(t for t, _, d in directions.items if d.stale and t >= killed_at)
    print(f"\nkill -9: first stop after {(first_stop - killed_at) * 1e3:.0f} ms "
          f"(--stale-ms {stale_ms}; host slack {slack_s * 1e3:.0f} ms)")
    assert first_stop - killed_at < (stale_ms + 200) / 1e3 + slack_s
    stop = next(d for t, _, d in directions.items if d.stale and t >= killed_at)
    assert stop.action == "stop" and stop.reason

    time.sleep(1.0)  # stops keep coming: 20 a second, at least half of them here
    window = [t for t, _, d in directions.items if d.stale and first_stop <= t < first_stop + 1]
    assert len(window) >= 10 - slack_s / 0.05, (len(window), slack_s)

    restarted = time.monotonic()
    cluster.start_service("disparity")
    assert directions.wait_for(
        lambda v: any(not d.stale for d in v[-3:]) and not v[-1].stale, 30), cluster.logs()
    back = [t for t, _, d in directions.items if not d.stale and t > restarted]
    assert back, "decisions came back after the restart"
    # no stop after decisions resumed (the stream is live again)
    assert not [t for t, _, d in directions.items if d.stale and t > back[0] + 0.2]


def test_a_blind_camera_means_stop_within_one_frame_never_forward(cluster, tmp_path):
    """Black frame, a NaN calibration's output and a lens-cap sequence fed to the running
    pipeline: each is decided ``stop`` (reason ``blind``) on its own frame, none
    ``forward``; the view recovering gives the paper's decisions again; decide's status
    counts the blind stops. The NaN calibration itself is refused by the camera."""
    import cv2
    import numpy as np

    from stereonav.common.wire import images

    bad = tmp_path / "k1_nan.yaml"
    bad.write_text("%YAML:1.0\n---\nK1: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                   "   data: [.nan, 0., 160., 0., 277., 120., 0., 0., 1.]\n"
                   "K2: [277., 0., 160., 0., 277., 120., 0., 0., 1.]\n"
                   "R: [1., 0., 0., 0., 1., 0., 0., 0., 1.]\nT: [-0.12, 0., 0.]\n")
    camera = cluster.start("camera", "--source", "sample", "--calibration", str(bad),
                           "--robot", ROBOT, connect=False)
    assert camera.wait(60) == 2
    assert "K1 holds a value that is not finite" in camera.log() and "Traceback" not in camera.log()

    cluster.start_router()
    cluster.start_service("disparity")
    cluster.start_service("decide")
    directions = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    folder = scenes.sample_dir()
    lefts = sorted((folder / "left").glob("*.png"))
    rights = sorted((folder / "right").glob("*.png"))

    def sample(i):
        return cv2.imread(str(lefts[i]), 0), cv2.imread(str(rights[i]), 0)

    nan_maps = np.full((240, 320), np.nan, np.float32)
    rng = np.random.default_rng(0)

    def cap():
        return tuple(np.clip(8 + rng.normal(0, 2, (240, 320)), 0, 255).astype(np.uint8)
                     for _ in range(2))

    frames = ([("sample", sample(i)) for i in (0, 13, 26)]
              + [("black", (np.zeros((240, 320), np.uint8),) * 2)]
              + [("nan calibration", tuple(cv2.remap(img, nan_maps, nan_maps, cv2.INTER_LINEAR)
                                           for img in sample(5)))]
              + [("lens cap", cap()) for _ in range(5)]
              + [("sample", sample(i)) for i in (1, 14, 27)])
    got = []
    for seq, (_, (left, right)) in enumerate(frames):
        cluster.put(keys.pair_key(ROBOT), messages.encode_pair(images.pair_from_images(
            left, right, robot=ROBOT, seq=seq, stamp_ns=time.time_ns())))
        assert directions.wait_for(lambda v, s=seq: any(d.seq == s and not d.stale for d in v),
                                   10), cluster.logs()
        got.append(next(d for d in directions.values() if d.seq == seq and not d.stale))
    kinds = [k for k, _ in frames]
    for kind, d in zip(kinds, got, strict=True):
        if kind == "sample":
            assert d.action != "stop", (kind, d)
        else:
            assert d.action == "stop" and d.reason.startswith("blind"), (kind, d)
    assert [d.action for d in got[:3]] == ["forward", "right", "left"]
    assert [d.action for d in got[-3:]] == ["forward", "right", "left"]
    assert not any(d.action == "forward" for k, d in zip(kinds, got, strict=True) if k != "sample")
    status = cluster.status(ROBOT, "decide")
    assert status["blind_stops"] == {ROBOT: 7} and status["blind"] == []
