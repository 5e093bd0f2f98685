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
