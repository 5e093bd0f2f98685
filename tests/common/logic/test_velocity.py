"""The velocity policy and smoother: REP 103 signs, limits, Nav2-style acceleration, timeout."""

from __future__ import annotations

import itertools
import math

import pytest

from stereonav.common.errors import UsageError
from stereonav.common.logic.velocity import (
    VelocityError,
    VelocityParams,
    VelocitySmoother,
    target_velocity,
)
from stereonav.common.wire.messages import Direction

P = VelocityParams()


def direction(action: str, angle_deg: float = 0.0, stale: bool = False) -> Direction:
    return Direction(robot="r", seq=1, stamp_ns=1, angle_deg=angle_deg,
                     backward=0.9 if action == "backward" else 0.0, action=action,
                     left_pct=0.0, center_pct=0.0, right_pct=0.0, latency_ms=1.0,
                     stale=stale, reason="no input" if stale else "")


def test_defaults_are_nav2_bringup() -> None:
    assert (P.max_linear_mps, P.min_linear_mps, P.max_angular_radps) == (0.5, -0.5, 2.0)
    assert (P.max_accel_mps2, P.max_decel_mps2) == (2.5, 2.5)
    assert (P.max_accel_radps2, P.max_decel_radps2) == (3.2, 3.2)
    assert (P.rate_hz, P.timeout_s, P.period_s) == (20.0, 1.0, 0.05)


def test_left_turns_left_with_positive_yaw() -> None:
    linear, angular = target_velocity(direction("left", -30.0), P)
    assert angular == pytest.approx(2.0 * math.radians(30.0))     # 1.047 rad/s
    assert linear == pytest.approx(0.3 * 0.5)                      # half speed at a full turn


def test_right_turns_right_with_negative_yaw() -> None:
    linear, angular = target_velocity(direction("right", 15.0), P)
    assert angular == pytest.approx(-2.0 * math.radians(15.0))
    assert linear == pytest.approx(0.3 * (1 - 0.5 * 0.5))


def test_forward_backward_stop_stale() -> None:
    assert target_velocity(direction("forward", 0.0), P) == (0.3, 0.0)
    assert target_velocity(direction("backward"), P) == (-0.1, 0.0)
    assert target_velocity(direction("stop"), P) == (0.0, 0.0)
    assert target_velocity(direction("stop", stale=True), P) == (0.0, 0.0)


def test_target_is_clipped_to_the_limits() -> None:
    params = VelocityParams(max_angular_radps=0.5, turn_gain_per_s=10.0)
    assert target_velocity(direction("left", -30.0), params)[1] == 0.5
    assert target_velocity(direction("right", 30.0), params)[1] == -0.5


def test_smoother_accelerates_at_the_limit_per_period() -> None:
    s = VelocitySmoother(P)
    s.update(direction("forward"), 0.0)
    outs = [s.step(0.05 * i)[0] for i in range(1, 5)]
    # 2.5 m/s^2 at 20 Hz: 0.125 m/s per period, then held at the 0.3 m/s target
    assert outs == pytest.approx([0.125, 0.25, 0.3, 0.3])


def test_smoother_angular_accel_and_decel() -> None:
    s = VelocitySmoother(VelocityParams(turn_gain_per_s=4.0, hard_stop=False))
    s.update(direction("left", -30.0), 0.0)                        # target 2.0 (clipped)
    outs = [s.step(0.05 * i)[1] for i in range(1, 15)]
    assert outs[0] == pytest.approx(0.16)                          # 3.2 rad/s^2 * 0.05 s
    assert outs[-1] == pytest.approx(2.0) and max(outs) == pytest.approx(2.0)
    s.update(direction("right", 30.0), 1.0)                        # target -2.0
    assert s.step(1.05)[1] == pytest.approx(2.0 - 0.16)            # crossing zero: decel


def test_reversal_decelerates_through_zero() -> None:
    s = VelocitySmoother(VelocityParams(max_decel_mps2=1.0))
    s.update(direction("forward"), 0.0)
    for i in range(1, 10):
        s.step(0.05 * i)
    s.update(direction("backward"), 0.5)
    outs = [s.step(0.5 + 0.05 * i)[0] for i in range(1, 10)]
    assert outs[0] == pytest.approx(0.25)                          # 1.0 m/s^2 * 0.05 s
    assert outs[-1] == pytest.approx(-0.1)
    assert all(b <= a for a, b in itertools.pairwise(outs))


def test_stop_is_zero_within_one_period() -> None:
    s = VelocitySmoother(P)
    s.update(direction("left", -20.0), 0.0)
    for i in range(1, 10):
        s.step(0.05 * i)
    assert s.command[0] > 0.1 and s.command[1] > 0.5
    s.update(direction("stop", stale=True), 0.5)
    assert s.step(0.55) == (0.0, 0.0)


def test_soft_stop_decelerates() -> None:
    s = VelocitySmoother(VelocityParams(hard_stop=False))
    s.update(direction("forward"), 0.0)
    for i in range(1, 10):
        s.step(0.05 * i)
    s.update(direction("stop"), 0.5)
    assert [s.step(0.5 + 0.05 * i)[0] for i in (1, 2, 3)] == pytest.approx([0.175, 0.05, 0.0])


def test_timeout_zeroes_the_target() -> None:
    s = VelocitySmoother(P)
    assert s.step(0.0) == (0.0, 0.0)                               # nothing received yet
    s.update(direction("forward"), 0.0)
    for i in range(1, 20):
        s.step(0.05 * i)
    assert s.command == (0.3, 0.0) and not s.timed_out(1.0)
    assert s.timed_out(1.01)
    assert s.step(1.01) == (0.0, 0.0)


def test_valid_until_ends_the_target_before_the_timeout_and_the_next_update_renews_it() -> None:
    s = VelocitySmoother(P)
    s.update(direction("left", -30.0), 0.0, valid_until_s=0.3)
    for i in range(1, 6):
        s.step(0.05 * i)
    assert s.command[0] > 0 and s.command[1] > 0 and not s.expired(0.3)
    assert s.expired(0.301) and not s.timed_out(0.301)
    assert s.step(0.35) == (0.0, 0.0)                     # hard stop: zero at once
    s.update(direction("forward"), 0.4)                   # no limit given: the timeout only
    assert not s.expired(1.3) and s.step(0.45) == (0.125, 0.0)


def test_no_negative_zero() -> None:
    s = VelocitySmoother(P)
    s.update(direction("forward", 0.0), 0.0)
    linear, angular = s.step(0.05)
    assert linear == 0.125 and math.copysign(1.0, angular) == 1.0


@pytest.mark.parametrize("field, value", [
    ("max_linear_mps", 0.0), ("min_linear_mps", 0.1), ("max_angular_radps", -1.0),
    ("max_accel_mps2", 0.0), ("max_decel_radps2", math.nan), ("rate_hz", 0.0),
    ("timeout_s", -1.0), ("forward_mps", 0.6), ("backward_mps", 0.6),
    ("turn_gain_per_s", -1.0), ("turn_slowdown", 1.5), ("full_turn_deg", 0.0),
    ("hard_stop", "yes"), ("forward_mps", True),
])
def test_bad_params_name_the_field(field: str, value: object) -> None:
    with pytest.raises(VelocityError, match=field) as err:
        VelocityParams(**{field: value})  # type: ignore[arg-type]
    assert isinstance(err.value, UsageError)
