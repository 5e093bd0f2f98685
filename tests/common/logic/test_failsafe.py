"""The decide service's fail-safe state machine (common/logic/failsafe.py)."""

from __future__ import annotations

import pytest

from stereonav.common.logic.errors import PipelineError
from stereonav.common.logic.failsafe import FailSafe
from stereonav.common.wire.errors import MessageError
from tests.support import FakeClock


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
    assert fs.is_stale("r2"), "only input received after the loss ends it"
    fs.seen("r2")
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


# ------------------------------------------------------------------ old data never steers

NOW = 1_765_630_000_000_000_000
MS = 1_000_000


def _refused(fs: FailSafe, robot: str, seq: int, stamp_ns: int) -> str:
    try:
        fs.check(robot, seq, stamp_ns)
    except MessageError as exc:
        return exc.reason
    return ""


@pytest.mark.parametrize("age_ms, reason", [
    (0, ""), (499, ""), (501, "stale_stamp"), (2_000, "stale_stamp"), (10_000, "stale_stamp"),
    (3_600_000, "stale_stamp"), (-200, ""), (-251, "future_stamp"),
    (-3_600_000, "future_stamp"),
])
def test_a_map_is_judged_by_its_stamp_against_the_clock(age_ms, reason):
    fs = FailSafe(stale_ms=500, wall=lambda: NOW)
    assert _refused(fs, "r1", 1, NOW - age_ms * MS) == reason
    assert _refused(fs, "r1", 1, 0) == "stale_stamp"            # stamped 0


def test_max_age_and_skew_are_their_own_flags():
    fs = FailSafe(stale_ms=500, wall=lambda: NOW, max_age_ms=2000, max_skew_ms=10)
    assert _refused(fs, "r1", 1, NOW - 1500 * MS) == ""
    assert _refused(fs, "r1", 1, NOW + 11 * MS) == "future_stamp"
    with pytest.raises(PipelineError, match="max-age-ms"):
        FailSafe(500, max_age_ms=0)
    with pytest.raises(PipelineError, match="max-skew-ms"):
        FailSafe(500, max_skew_ms=-1)


def test_seq_must_increase_unless_the_camera_restarted():
    wall = [NOW]
    fs = FailSafe(stale_ms=500, wall=lambda: wall[0])
    fs.seen("r1", seq=41, stamp_ns=NOW - 30 * MS)
    assert _refused(fs, "r1", 41, NOW - 30 * MS) == "old_seq"      # the same map again
    assert _refused(fs, "r1", 40, NOW - 60 * MS) == "old_seq"      # an older one
    assert _refused(fs, "r2", 41, NOW - 30 * MS) == ""             # per robot
    assert _refused(fs, "r1", 42, NOW - 5 * MS) == ""
    # restart: seq back to 0, a new stamp
    assert _refused(fs, "r1", 0, NOW - 1 * MS) == ""
    fs.seen("r1", seq=0, stamp_ns=NOW - 1 * MS)
    assert _refused(fs, "r1", 0, NOW - 1 * MS) == "old_seq"
    assert _refused(fs, "r1", 1, NOW) == ""


def test_a_silent_robot_is_forgotten_after_its_stop_episode_unless_watched():
    clock = FakeClock()
    fs = FailSafe(stale_ms=500, clock=clock, forget_s=10)
    fs.watch("mine")
    fs.seen("made-up-1")
    clock.t += 0.5 + 9.9
    assert fs.forget_silent() == []
    assert sorted(r for r, *_ in fs.due()) == ["made-up-1", "mine"]
    clock.t += 0.2
    assert fs.forget_silent() == ["made-up-1"]
    assert fs.robots() == ["mine"] and [r for r, *_ in fs.due()] == ["mine"]
    assert FailSafe(500, clock=clock).forget_silent() == []      # no forget_s: never
