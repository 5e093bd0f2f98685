"""The drive loop: numbered commands, stale zeros with reasons, the last zero on exit."""

from __future__ import annotations

import pytest

from stereonav.common.logic.drive import EXIT_REASON, DriveLoop
from stereonav.common.logic.velocity import VelocityParams
from stereonav.common.wire import messages
from stereonav.common.wire.messages import Direction


def direction(action: str, angle: float = 0.0, stale: bool = False) -> Direction:
    return Direction(robot="r", seq=3, stamp_ns=5, angle_deg=angle, backward=0.0,
                     action=action, left_pct=0.0, center_pct=0.0, right_pct=0.0,
                     latency_ms=1.0, stale=stale, reason="no disparity" if stale else "")


def test_commands_count_and_carry_stale_reasons() -> None:
    loop = DriveLoop("r", VelocityParams())
    first = loop.tick(0.0, 1000)
    assert (first.seq, first.stale, first.reason) == (0, True, "no direction yet")
    loop.on_direction(direction("left", -20.0), 0.0)
    moving = loop.tick(0.05, 2000)
    assert moving.seq == 1 and not moving.stale and moving.angular_z_radps > 0
    loop.on_direction(direction("stop", stale=True), 0.1)
    stop = loop.tick(0.1, 3000)
    assert (stop.linear_x_mps, stop.angular_z_radps, stop.stale) == (0.0, 0.0, True)
    assert stop.reason == "decide: no disparity"
    messages.encode_cmd_vel(stop)                      # valid on the wire


def test_explicit_stop_is_zero_not_stale_and_timeout_is_stale() -> None:
    loop = DriveLoop("r", VelocityParams())
    loop.on_direction(direction("stop"), 0.0)
    cmd = loop.tick(0.05, 1)
    assert (cmd.linear_x_mps, cmd.stale, cmd.reason) == (0.0, False, "stop decision")
    cmd = loop.tick(1.5, 2)
    assert cmd.stale and cmd.reason == "no direction for 1 s"


def test_soft_stop_says_it_is_slowing_down() -> None:
    loop = DriveLoop("r", VelocityParams(hard_stop=False))
    loop.on_direction(direction("forward"), 0.0)
    for i in range(1, 6):
        loop.tick(0.05 * i, i)
    loop.on_direction(direction("stop", stale=True), 0.3)
    cmd = loop.tick(0.35, 9)
    assert cmd.linear_x_mps == pytest.approx(0.175) and not cmd.stale
    assert cmd.reason == "slowing down: decide: no disparity"
    messages.encode_cmd_vel(cmd)


def test_final_is_a_stale_zero() -> None:
    loop = DriveLoop("r", VelocityParams())
    loop.on_direction(direction("forward"), 0.0)
    loop.tick(0.05, 1)
    last = loop.final(7)
    assert (last.seq, last.linear_x_mps, last.stale, last.reason) == (1, 0.0, True, EXIT_REASON)
    assert loop.zeros == 1
