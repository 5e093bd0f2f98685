"""The services' logic without Zenoh (common/logic/pipeline.py)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from stereonav.common.errors import UsageError
from stereonav.common.logic.decide import (
    DecideParams,
    decide_from_disparity,
    stop_direction,
    threshold_for,
)
from stereonav.common.logic.disparity import check_key_robot, process_pair
from stereonav.common.logic.errors import PipelineError
from stereonav.common.logic.failsafe import FailSafe
from stereonav.common.logic.process import parse_size
from stereonav.common.logic.slots import LatestSlots
from stereonav.common.logic.stats import RateLimitedLog, RecentTimes, percentiles
from stereonav.common.method import stereo, traversability
from stereonav.common.wire import messages
from stereonav.common.wire.messages import Camera, MessageError
from tests.support import FakeClock


def _pair(w: int = 160, h: int = 120, shift: int = 8, seq: int = 3, **kw) -> messages.Pair:
    rng = np.random.default_rng(seq)
    right = rng.integers(0, 256, (h, w + shift), dtype=np.uint8)
    left = right[:, :w].copy()            # left(x) = right(x - shift) over the valid part
    right = right[:, shift:shift + w].copy()
    return messages.pair_from_images(left, right, robot="r1", seq=seq, stamp_ns=123_456,
                                     **kw)


def _disp(value: int, w: int = 200, h: int = 100, d: int = 64, region=None,
          camera: Camera | None = None) -> messages.Disparity:
    arr = np.zeros((h, w), np.uint8)
    if region is None:
        arr[:] = value
    else:
        x0, x1 = region
        arr[:, x0:x1] = value
    return messages.disparity_from_array(arr, robot="r1", seq=7, stamp_ns=1_000_000_000,
                                         max_disparity=d, camera=camera)


# --------------------------------------------------------------------------- process_pair

def test_process_pair_keeps_identity_and_measures_the_shift():
    cam = Camera(277.0, 0.12)
    pair = _pair(camera=cam)
    params = stereo.StereoParams(max_disparity=16)
    disp = process_pair(pair, params)
    assert (disp.robot, disp.seq, disp.stamp_ns, disp.camera) == ("r1", 3, 123_456, cam)
    assert (disp.width, disp.height, disp.max_disparity) == (160, 120, 16)
    arr = messages.disparity_array(disp)
    inner = arr[20:-20, 40:-20]
    assert np.median(inner) == 8
    assert set(disp.timings_ms) == {"decode", "stereo", "total"}
    assert disp.timings_ms["total"] >= disp.timings_ms["stereo"] > 0


def test_process_pair_rejects_images_too_small_for_the_parameters():
    pair = _pair(w=40, h=30)
    with pytest.raises(MessageError) as err:
        process_pair(pair, stereo.StereoParams(max_disparity=64))
    assert err.value.reason == "bad_field"


def test_process_pair_rejects_beyond_max_size():
    with pytest.raises(MessageError) as err:
        process_pair(_pair(), max_size=(100, 100))
    assert err.value.reason == "too_large"


def test_process_pair_unknown_near_marks_what_the_stereo_cannot_match():
    pair = _pair(shift=8)            # left x < 8 has no counterpart in the right image
    params = stereo.StereoParams(max_disparity=16)
    paper = messages.disparity_array(process_pair(pair, params))
    near_disp = process_pair(pair, params, unknown="near")
    near = messages.disparity_array(near_disp)
    assert "confidence" in near_disp.timings_ms
    changed = near != paper
    assert np.all(near[changed] == 15)                # unknown -> D - 1, nothing else moves
    assert changed[20:-20, :8].mean() > 0.9           # the unmatched band
    assert changed[20:-20, 40:-20].mean() < 0.01      # matched pixels stay as they were
    with pytest.raises(ValueError, match="unknown must be one of paper, near"):
        process_pair(pair, params, unknown="far")


# --------------------------------------------------------------------------- decide

def test_safer_rules_steer_away_from_a_centre_only_obstacle():
    # inner area x in [20, 180): centre window [73, 126) near, both sides free
    disp = _disp(50, region=(73, 126))
    assert decide_from_disparity(disp).action == "forward"      # the paper's blind spot
    safer = decide_from_disparity(disp, DecideParams(rules="safer"))
    assert safer.action == "left" and safer.angle_deg < -15
    with pytest.raises(PipelineError, match="--rules must be one of paper, safer"):
        DecideParams(rules="bold")


def test_decide_open_scene_is_forward_with_latency_from_the_stamp():
    d = decide_from_disparity(_disp(0), now_ns=1_025_000_000)
    assert (d.robot, d.seq, d.stamp_ns) == ("r1", 7, 1_000_000_000)
    assert d.action == "forward" and d.angle_deg == 0.0 and d.backward == pytest.approx(0.5)
    assert d.latency_ms == pytest.approx(25.0)
    assert not d.stale


def test_decide_obstacle_left_and_centre_turns_right():
    # inner area x in [20, 180): windows 53 px wide from 20: left [20, 73), centre [73, 126)
    d = decide_from_disparity(_disp(50, region=(0, 126)))
    assert (d.left_pct, d.center_pct, d.right_pct) == (100.0, 100.0, 0.0)
    assert d.action == "right" and d.angle_deg > 15


def test_everything_near_means_backward_and_the_threshold_flag_matters():
    disp = _disp(50)
    assert decide_from_disparity(disp).action == "backward"
    # 50 px at D=64 is 202 in 8 bits: a threshold above that sees nothing near
    assert decide_from_disparity(disp, DecideParams(threshold=210)).action == "forward"
    assert decide_from_disparity(disp, DecideParams(threshold_px=50)).action == \
        "forward"
    assert decide_from_disparity(disp, DecideParams(threshold_px=49)).action == \
        "backward"


def test_backward_threshold_changes_the_action():
    disp = _disp(50)
    high = DecideParams(backward_threshold=0.99)
    assert decide_from_disparity(disp, high).action != "backward"


def test_near_m_uses_the_camera_of_the_message_or_the_flags():
    cam = Camera(277.0, 0.12)            # d = 50 px is 0.66 m away
    disp = _disp(50, camera=cam)
    assert decide_from_disparity(disp, DecideParams(near_m=0.6)).action == "forward"
    with pytest.raises(MessageError, match="closer than the nearest"):
        decide_from_disparity(disp, DecideParams(near_m=0.3))
    assert decide_from_disparity(disp, DecideParams(near_m=1.0)).action == "backward"
    bare = _disp(50)
    with pytest.raises(MessageError) as err:
        decide_from_disparity(bare, DecideParams(near_m=1.0))
    assert err.value.reason == "missing_field"
    flags = DecideParams(near_m=1.0, focal_px=277.0, baseline_m=0.12)
    assert decide_from_disparity(bare, flags).action == "backward"
    expect = traversability.threshold_from_distance(1.0, 277.0, 0.12, 64)
    assert threshold_for(bare, flags) == pytest.approx(expect)


@pytest.mark.parametrize("kwargs, words", [
    ({"threshold": 100, "near_m": 1.0}, "only one"),
    ({"threshold": 300}, "0..255"),
    ({"near_m": -1}, "> 0"),
    ({"focal_px": 277.0}, "together"),
    ({"backward_threshold": 2}, "0..1"),
    ({"border": -1}, ">= 0"),
])
def test_bad_decide_parameters_say_what_to_change(kwargs, words):
    with pytest.raises(PipelineError, match=words):
        DecideParams(**kwargs)


def test_stop_direction_carries_the_last_input():
    d = stop_direction("r1", "no disparity for 600 ms", seq=9, stamp_ns=10**9,
                                now_ns=10**9 + 600_000_000)
    assert d.action == "stop" and d.stale and d.reason.startswith("no disparity")
    assert (d.seq, d.stamp_ns, d.latency_ms) == (9, 10**9, pytest.approx(600.0))
    assert messages.decode_direction(messages.encode_direction(d)) == d


# --------------------------------------------------------------------------- LatestSlots

def test_latest_slots_keep_only_the_newest_and_count_overwrites():
    slots: LatestSlots[int] = LatestSlots()
    assert slots.put("a", 1) is False
    assert slots.put("a", 2) is True
    assert slots.put("a", 3) is True
    assert slots.take(0) == ("a", 3)
    assert slots.take(0.01) is None


def test_latest_slots_are_fair_across_robots():
    slots: LatestSlots[int] = LatestSlots()
    slots.put("a", 1)
    slots.put("b", 1)
    slots.put("a", 2)          # a keeps its place in line: it has waited longest
    assert [slots.take(0)[0] for _ in range(2)] == ["a", "b"]


def test_latest_slots_wake_and_close_release_a_waiting_take():
    slots: LatestSlots[int] = LatestSlots()
    results = []
    t = threading.Thread(target=lambda: results.append(slots.take(5)))
    t.start()
    time.sleep(0.05)
    slots.wake()
    t.join(1)
    assert results == [None]
    slots.close()
    t0 = time.monotonic()
    assert slots.take(5) is None
    assert time.monotonic() - t0 < 1


# --------------------------------------------------------------------------- FailSafe

def test_failsafe_stale_after_stale_ms_then_every_period_until_input():
    clock = FakeClock()
    fs = FailSafe(stale_ms=500, period_s=0.05, clock=clock)
    fs.seen("r1", seq=4, stamp_ns=99)
    clock.t += 0.4
    assert fs.due() == [] and not fs.is_stale("r1")
    assert fs.next_due_in() == pytest.approx(0.101, abs=1e-6)
    clock.t += 0.2
    (robot, reason, seq, stamp), = fs.due()
    assert (robot, seq, stamp) == ("r1", 4, 99)
    assert reason == "no disparity for 600 ms"
    assert fs.due() == []                 # not again within the period
    sent = 0
    for _ in range(100):                  # one simulated second
        clock.t += 0.01
        sent += len(fs.due())
    assert sent == 20
    assert fs.seen("r1", 5, 100) is True  # input resumed
    assert fs.due() == [] and fs.stale_robots() == []


def test_failsafe_watched_robot_stops_even_if_nothing_ever_came():
    clock = FakeClock()
    fs = FailSafe(stale_ms=500, clock=clock)
    fs.watch("r1")
    clock.t += 0.6
    (robot, reason, _seq, stamp), = fs.due()
    assert robot == "r1" and reason.startswith("no disparity yet") and stamp is None


def test_failsafe_liveliness_loss_is_immediate_and_per_robot():
    clock = FakeClock()
    fs = FailSafe(stale_ms=500, clock=clock)
    fs.seen("r1")
    fs.seen("r2")
    assert fs.lost(["r2", "ghost"], "disparity service lost (liveliness)") == ["r2"]
    due = fs.due()
    assert [(r, why) for r, why, _, _ in due] == [("r2", "disparity service lost (liveliness)")]
    fs.regained(["r2"])                    # token back: stale by the timer only
    assert not fs.is_stale("r2")
    clock.t += 0.6
    assert sorted(r for r, *_ in fs.due()) == ["r1", "r2"]
    assert fs.lost(None, "gone") == ["r1", "r2"]


def test_failsafe_a_map_received_before_the_loss_does_not_end_it():
    clock = FakeClock()
    wall = [1_000_000_000]
    fs = FailSafe(stale_ms=500, clock=clock, wall=lambda: wall[0])
    fs.seen("r1", received_ns=wall[0])
    in_flight = wall[0] + 10                  # received, not yet handled...
    wall[0] += 20
    fs.lost(["r1"], "disparity service lost (liveliness)")   # ...when the token went away
    assert fs.seen("r1", seq=7, received_ns=in_flight) is False
    assert fs.is_stale("r1")
    assert [why for _, why, _, _ in fs.due()] == ["disparity service lost (liveliness)"]
    assert fs.seen("r1", seq=8, received_ns=wall[0] + 5) is True   # input after the loss
    assert not fs.is_stale("r1")


def test_failsafe_rejects_nonpositive_stale_ms():
    with pytest.raises(PipelineError, match="stale-ms"):
        FailSafe(0)


# --------------------------------------------------------------------------- helpers

def test_parse_size():
    assert parse_size("640x480") == (640, 480)
    assert parse_size("64X48") == (64, 48)
    for bad in ("640", "ax4", "0x5", "1x2x3"):
        with pytest.raises(UsageError):
            parse_size(bad)


def test_rate_limited_log_holds_back_a_flood(caplog):
    import logging

    clock = FakeClock()
    limited = RateLimitedLog(logging.getLogger("t"), period_s=1.0, clock=clock)
    with caplog.at_level(logging.WARNING, "t"):
        assert limited.warning("a", "bad %d", 1)
        assert not limited.warning("a", "bad %d", 2)
        assert limited.warning("b", "other")
        clock.t += 1.5
        assert limited.warning("a", "bad %d", 3)
    assert [r.getMessage() for r in caplog.records] == [
        "bad 1", "other", "bad 3 (1 more like it not logged)"]


def test_percentiles_and_recent_times():
    p = percentiles(range(1, 101))
    assert p["p50"] == pytest.approx(50.5) and p["max"] == 100
    rt = RecentTimes(n=3)
    assert rt.summary()["p50"] is None
    for v in (1, 2, 3, 100):
        rt.add(v)
    s = rt.summary()
    assert s["n"] == 3 and s["last"] == 100 and s["p50"] == 3


def test_check_key_robot_names_both_robots():
    check_key_robot("pair", "r1", "r1")
    with pytest.raises(MessageError, match="pair of robot 'r2' published on robot 'r1'") as err:
        check_key_robot("pair", "r2", "r1")
    assert err.value.reason == "bad_field"
