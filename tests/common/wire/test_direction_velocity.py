"""Direction's optional velocity fields: round trip, both or none, bounded; old payloads."""

from __future__ import annotations

import dataclasses

import msgpack
import pytest

from stereonav.common.logic.velocity import VelocityParams, target_velocity
from stereonav.common.wire import messages

BASE = messages.Direction(robot="r", seq=3, stamp_ns=10**18, angle_deg=-45.0, backward=0.0,
                          action="left", left_pct=1.0, center_pct=2.0, right_pct=3.0,
                          latency_ms=5.0)


def test_the_fields_round_trip_and_are_absent_when_not_given() -> None:
    d = dataclasses.replace(BASE, linear_mps=0.0, angular_radps=1.0)
    assert messages.decode_direction(messages.encode_direction(d)) == d
    plain = msgpack.unpackb(messages.encode_direction(BASE))
    assert "linear_mps" not in plain and "angular_radps" not in plain
    assert messages.decode_direction(messages.encode_direction(BASE)).linear_mps is None


def test_one_without_the_other_or_an_absurd_value_is_rejected() -> None:
    m = msgpack.unpackb(messages.encode_direction(BASE))
    with pytest.raises(messages.MessageError, match="come together"):
        messages.decode_direction(msgpack.packb({**m, "linear_mps": 0.2}))
    with pytest.raises(messages.MessageError) as info:
        messages.decode_direction(msgpack.packb({**m, "linear_mps": 1e6,
                                                 "angular_radps": 0.0}))
    assert info.value.reason == "bad_field"


def test_the_drive_policy_honours_them_within_its_limits_and_can_turn_in_place() -> None:
    p = VelocityParams()
    assert target_velocity(dataclasses.replace(BASE, linear_mps=0.0, angular_radps=1.0),
                           p) == (0.0, 1.0)
    assert target_velocity(dataclasses.replace(BASE, linear_mps=3.0, angular_radps=-9.0),
                           p) == (p.max_linear_mps, -p.max_angular_radps)
    # without them the paper's policy: forward at reduced speed, turning left
    linear, angular = target_velocity(BASE, p)
    assert linear == pytest.approx(0.15) and angular > 0
    stop = dataclasses.replace(BASE, action="stop", linear_mps=0.3, angular_radps=0.0)
    assert target_velocity(stop, p) == (0.0, 0.0)
