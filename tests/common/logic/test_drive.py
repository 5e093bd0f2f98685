"""The drive loop: numbered commands, stale zeros with reasons, the last zero on exit, and
old, future or replayed directions never steer."""

from __future__ import annotations

import pytest

from stereonav.common.logic.drive import EXIT_REASON, DriveLoop
from stereonav.common.logic.errors import PipelineError
from stereonav.common.logic.velocity import VelocityParams
from stereonav.common.wire import messages
from stereonav.common.wire.messages import Direction, MessageError

NOW = 1_765_630_000_000_000_000          # the drive machine's wall clock, ns
MS = 1_000_000


def direction(action: str, angle: float = 0.0, stale: bool = False, *, seq: int = 3,
              stamp_ns: int = NOW - 40 * MS) -> Direction:
    return Direction(robot="r", seq=seq, stamp_ns=stamp_ns, angle_deg=angle, backward=0.0,
                     action=action, left_pct=0.0, center_pct=0.0, right_pct=0.0,
                     latency_ms=1.0, stale=stale, reason="no disparity" if stale else "")


def test_commands_count_and_carry_stale_reasons() -> None:
    loop = DriveLoop("r", VelocityParams())
    first = loop.tick(0.0, 1000)
    assert (first.seq, first.stale, first.reason) == (0, True, "no direction yet")
    loop.on_direction(direction("left", -20.0), 0.0, NOW)
    moving = loop.tick(0.05, 2000)
    assert moving.seq == 1 and not moving.stale and moving.angular_z_radps > 0
    loop.on_direction(direction("stop", stale=True), 0.1, NOW)
    stop = loop.tick(0.1, 3000)
    assert (stop.linear_x_mps, stop.angular_z_radps, stop.stale) == (0.0, 0.0, True)
    assert stop.reason == "decide: no disparity"
    messages.encode_cmd_vel(stop)                      # valid on the wire


def test_explicit_stop_is_zero_not_stale_and_timeout_is_stale() -> None:
    loop = DriveLoop("r", VelocityParams())
    loop.on_direction(direction("stop"), 0.0, NOW)
    cmd = loop.tick(0.05, 1)
    assert (cmd.linear_x_mps, cmd.stale, cmd.reason) == (0.0, False, "stop decision")
    cmd = loop.tick(1.5, 2)
    assert cmd.stale and cmd.reason == "no direction for 1 s"


def test_soft_stop_says_it_is_slowing_down() -> None:
    loop = DriveLoop("r", VelocityParams(hard_stop=False))
    loop.on_direction(direction("forward"), 0.0, NOW)
    for i in range(1, 6):
        loop.tick(0.05 * i, i)
    loop.on_direction(direction("stop", stale=True), 0.3, NOW)
    cmd = loop.tick(0.35, 9)
    assert cmd.linear_x_mps == pytest.approx(0.175) and not cmd.stale
    assert cmd.reason == "slowing down: decide: no disparity"
    messages.encode_cmd_vel(cmd)


def test_final_is_a_stale_zero() -> None:
    loop = DriveLoop("r", VelocityParams())
    loop.on_direction(direction("forward"), 0.0, NOW)
    loop.tick(0.05, 1)
    last = loop.final(7)
    assert (last.seq, last.linear_x_mps, last.stale, last.reason) == (1, 0.0, True, EXIT_REASON)
    assert loop.zeros == 1


# ------------------------------------------------------------------ old data never steers

def refused(loop: DriveLoop, d: Direction, now_s: float, wall_ns: int = NOW) -> str:
    try:
        loop.on_direction(d, now_s, wall_ns)
    except MessageError as exc:
        return exc.reason
    return ""


@pytest.mark.parametrize("age_ms, reason", [
    (0, ""), (499, ""), (501, "stale_stamp"), (2_000, "stale_stamp"),
    (3_600_000, "stale_stamp"), (-200, ""), (-251, "future_stamp"), (-3_600_000, "future_stamp"),
])
def test_a_direction_is_judged_by_its_stamp_not_its_arrival(age_ms: float, reason: str) -> None:
    loop = DriveLoop("r", VelocityParams())
    assert refused(loop, direction("forward", stamp_ns=NOW - int(age_ms * MS)), 0.0) == reason
    cmd = loop.tick(0.0005, NOW)       # the first period (499 ms old: 1 ms left to steer)
    if reason:                                            # no input: it never steers
        assert (cmd.linear_x_mps, cmd.angular_z_radps, cmd.stale) == (0.0, 0.0, True)
        assert cmd.reason == f"no direction yet (refused: {reason})"
    else:
        assert cmd.linear_x_mps == pytest.approx(0.125) and not cmd.stale   # 2.5 m/s^2 x 0.05 s


def test_an_old_direction_never_becomes_the_target_and_the_timeout_zeroes() -> None:
    loop = DriveLoop("r", VelocityParams())
    loop.on_direction(direction("forward", seq=10, stamp_ns=NOW - 30 * MS), 0.0, NOW)
    for i in range(1, 4):
        loop.tick(0.05 * i, NOW)
    # Wi-Fi delivers a left turn late: 2 s old, and one stamped 0, then one from the future
    assert refused(loop, direction("left", -30.0, seq=11, stamp_ns=NOW - 2000 * MS), 0.2,
                   NOW + 200 * MS) == "stale_stamp"
    assert refused(loop, direction("left", -30.0, seq=12, stamp_ns=0), 0.25) == "stale_stamp"
    assert refused(loop, direction("right", 30.0, seq=13, stamp_ns=NOW + 300 * MS), 0.3) \
        == "future_stamp"
    cmd = loop.tick(0.35, NOW)
    assert cmd.angular_z_radps == 0.0 and cmd.linear_x_mps == pytest.approx(0.3)  # forward
    # seq 10 (30 ms old when it came) steers until it is 500 ms old, then zero, saying why
    assert loop.tick(0.45, NOW).linear_x_mps == pytest.approx(0.3)
    cmd = loop.tick(0.48, NOW)
    assert (cmd.linear_x_mps, cmd.angular_z_radps, cmd.stale) == (0.0, 0.0, True)
    assert cmd.reason == "direction older than 500 ms (refused: future_stamp)"
    # nothing accepted for the timeout (1 s after seq 10 arrived): the timeout says so
    cmd = loop.tick(1.05, NOW)
    assert (cmd.linear_x_mps, cmd.stale) == (0.0, True)
    assert cmd.reason == "no direction for 1 s (refused: future_stamp)"
    # a fresh one is taken at once, and the reason clears
    loop.on_direction(direction("forward", seq=14, stamp_ns=NOW - 10 * MS), 1.1, NOW)
    cmd = loop.tick(1.15, NOW)
    assert cmd.linear_x_mps == pytest.approx(0.125) and cmd.reason == ""


def test_a_repeated_or_older_seq_is_refused_but_stops_always_zero() -> None:
    loop = DriveLoop("r", VelocityParams())
    s41 = NOW - 60 * MS
    loop.on_direction(direction("forward", seq=41, stamp_ns=s41), 0.0, NOW)
    assert refused(loop, direction("forward", seq=41, stamp_ns=s41), 0.05) == "old_seq"
    assert refused(loop, direction("left", -20.0, seq=40, stamp_ns=s41 - 100 * MS), 0.1) \
        == "old_seq"
    assert loop.tick(0.15, NOW).angular_z_radps == 0.0            # still seq 41's forward
    # decide's fail-safe stop repeats the last map's seq and stamp (old by design): taken,
    # zero at once, every time
    for i in range(3):
        stop = direction("stop", stale=True, seq=41, stamp_ns=s41)
        assert refused(loop, stop, 0.2 + 0.05 * i, NOW + 2000 * MS) == ""
        cmd = loop.tick(0.2 + 0.05 * i, NOW + 2000 * MS)
        assert (cmd.linear_x_mps, cmd.stale, cmd.reason) == (0.0, True, "decide: no disparity")
    # ... and does not reset the seq: replaying seq 41 is still refused
    assert refused(loop, direction("forward", seq=41, stamp_ns=s41), 0.4, NOW) == "old_seq"
    assert refused(loop, direction("forward", seq=42, stamp_ns=s41 + 50 * MS), 0.4, NOW) == ""
    assert loop.tick(0.45, NOW).linear_x_mps == pytest.approx(0.125)


def test_a_restarted_camera_seq_0_with_new_stamps_is_accepted_at_once() -> None:
    loop = DriveLoop("r", VelocityParams())
    loop.on_direction(direction("right", 20.0, seq=5000, stamp_ns=NOW - 300 * MS), 0.0, NOW)
    assert loop.tick(0.05, NOW).angular_z_radps < 0                  # right: REP 103
    assert refused(loop, direction("left", -20.0, seq=0, stamp_ns=NOW - 20 * MS), 0.1) == ""
    turns = [loop.tick(0.15 + 0.05 * i, NOW).angular_z_radps for i in range(3)]
    assert turns == pytest.approx([0.0, 0.16, 0.32])        # toward the new camera's left
    assert refused(loop, direction("left", -20.0, seq=0, stamp_ns=NOW - 20 * MS), 0.3) \
        == "old_seq"                                                 # but only once
    assert refused(loop, direction("left", -20.0, seq=1, stamp_ns=NOW - 10 * MS), 0.3) == ""


def test_the_freshness_limits_are_flags_checked_on_their_own() -> None:
    loop = DriveLoop("r", VelocityParams(), max_age_ms=2000, max_skew_ms=10)
    assert refused(loop, direction("forward", seq=1, stamp_ns=NOW - 1500 * MS), 0.0) == ""
    assert refused(loop, direction("forward", seq=2, stamp_ns=NOW + 11 * MS), 0.0) \
        == "future_stamp"
    with pytest.raises(PipelineError, match="--max-age-ms must be > 0"):
        DriveLoop("r", VelocityParams(), max_age_ms=0)
    with pytest.raises(PipelineError, match="--max-skew-ms must be >= 0"):
        DriveLoop("r", VelocityParams(), max_skew_ms=-1)


@pytest.mark.parametrize("age_ms, moving_until_s", [
    (0, 0.5), (40, 0.46), (400, 0.1), (499, 0.001),
    (-200, 0.5),                       # stamped ahead (within the skew): counted from 0
])
def test_a_direction_steers_only_until_it_is_max_age_old_by_its_stamp(
        age_ms: float, moving_until_s: float) -> None:
    loop = DriveLoop("r", VelocityParams())
    loop.on_direction(direction("forward", stamp_ns=NOW - int(age_ms * MS)), 10.0, NOW)
    moving = loop.tick(10.0 + moving_until_s - 0.0005, NOW)
    assert moving.linear_x_mps > 0 and not moving.stale
    cmd = loop.tick(10.0 + moving_until_s + 0.0005, NOW)
    assert (cmd.linear_x_mps, cmd.angular_z_radps, cmd.stale) == (0.0, 0.0, True)
    assert cmd.reason == "direction older than 500 ms"


def test_the_age_limit_follows_max_age_ms_and_each_fresh_direction_renews_it() -> None:
    loop = DriveLoop("r", VelocityParams(), max_age_ms=200)
    for i in range(10):                                 # 10 Hz, each 50 ms old on arrival
        loop.on_direction(direction("forward", seq=i, stamp_ns=NOW + (100 * i - 50) * MS),
                          0.1 * i, NOW + 100 * i * MS)
        assert loop.tick(0.1 * i + 0.05, NOW).linear_x_mps > 0
    assert loop.tick(0.9 + 0.149, NOW).linear_x_mps > 0
    cmd = loop.tick(0.9 + 0.151, NOW)                   # the last one is 200 ms old now
    assert cmd.stale and cmd.reason == "direction older than 200 ms"
