"""Odometry: the exact arc agrees with many small steps, and the integrator's messages."""

from __future__ import annotations

import math

import pytest

from stereonav.common.motion.errors import MotionError
from stereonav.common.motion.odometry import OdometryIntegrator, Pose2D, integrate, wrap_angle
from stereonav.common.wire import messages


def _euler(pose: Pose2D, v: float, w: float, dt: float, steps: int) -> Pose2D:
    """Midpoint steps: second order, so 10^5 of them are exact to ~1e-10."""
    x, y, yaw = pose.x_m, pose.y_m, pose.yaw_rad
    h = dt / steps
    for _ in range(steps):
        mid = yaw + 0.5 * w * h
        x += v * h * math.cos(mid)
        y += v * h * math.sin(mid)
        yaw += w * h
    return Pose2D(x, y, wrap_angle(yaw))


@pytest.mark.parametrize("v, w, dt", [
    (0.3, 0.0, 10.0), (0.3, 0.5, 4.0), (0.3, -1.2, 7.0), (0.0, 0.8, 3.0),
    (-0.2, 0.4, 5.0), (1.0, 1e-10, 2.0), (0.5, 2.0 * math.pi, 1.0),
])
def test_one_exact_step_equals_many_small_ones(v, w, dt):
    start = Pose2D(1.0, -2.0, 0.7)
    exact = integrate(start, v, w, dt)
    small = _euler(start, v, w, dt, 100_000)
    assert exact.x_m == pytest.approx(small.x_m, abs=1e-8)
    assert exact.y_m == pytest.approx(small.y_m, abs=1e-8)
    assert abs(wrap_angle(exact.yaw_rad - small.yaw_rad)) < 1e-9
    # and splitting the exact step changes nothing
    pose = start
    for _ in range(1000):
        pose = integrate(pose, v, w, dt / 1000)
    assert pose.x_m == pytest.approx(exact.x_m, abs=1e-9)
    assert pose.y_m == pytest.approx(exact.y_m, abs=1e-9)


def test_known_arcs():
    # a quarter circle of radius 1 to the left: from (0, 0) heading +x to (1, 1) heading +y
    quarter = integrate(Pose2D(), 1.0, 1.0, math.pi / 2)
    assert (quarter.x_m, quarter.y_m) == (pytest.approx(1.0), pytest.approx(1.0))
    assert quarter.yaw_rad == pytest.approx(math.pi / 2)
    # a full circle comes back
    full = integrate(Pose2D(3.0, 4.0, -1.0), 0.5, 0.25, 2 * math.pi / 0.25)
    assert (full.x_m, full.y_m) == (pytest.approx(3.0), pytest.approx(4.0))
    assert full.yaw_rad == pytest.approx(-1.0)
    # turning in place moves nothing; yaw wraps into [-pi, pi)
    spin = integrate(Pose2D(0.0, 0.0, 3.0), 0.0, 1.0, 1.0)
    assert (spin.x_m, spin.y_m) == (0.0, 0.0)
    assert spin.yaw_rad == pytest.approx(4.0 - 2 * math.pi)


@pytest.mark.parametrize("args", [(float("nan"), 0.0, 1.0), (0.0, float("inf"), 1.0),
                                  (0.1, 0.0, -1.0), (0.1, 0.0, 1e6), (True, 0.0, 1.0)])
def test_bad_steps_are_rejected(args):
    with pytest.raises(MotionError):
        integrate(Pose2D(), *args)


def test_the_integrator_holds_each_velocity_until_the_next_sample():
    odo = OdometryIntegrator("r1", source="drive")
    t0 = 1_765_630_000_000_000_000
    first = odo.update(0.5, 0.0, t0)
    assert (first.seq, first.x_m, first.y_m, first.yaw_rad) == (0, 0.0, 0.0, 0.0)
    # 20 Hz for 2 s at 0.5 m/s straight, then 2 s turning at 0.5 rad/s
    stamp = t0
    for i in range(1, 81):
        stamp = t0 + i * 50_000_000
        last = odo.update(0.5, 0.0 if i < 40 else 0.5, stamp)
    want = integrate(integrate(Pose2D(), 0.5, 0.0, 2.0), 0.5, 0.5, 2.0)
    assert last.x_m == pytest.approx(want.x_m, abs=1e-9)
    assert last.y_m == pytest.approx(want.y_m, abs=1e-9)
    assert last.yaw_rad == pytest.approx(want.yaw_rad, abs=1e-12)
    assert (last.seq, last.stamp_ns, last.source, last.robot) == (80, stamp, "drive", "r1")
    assert (last.linear_mps, last.angular_radps) == (0.5, 0.5)
    assert messages.decode_odom(messages.encode_odom(last)) == last


def test_a_long_gap_is_not_integrated_and_time_never_runs_back():
    odo = OdometryIntegrator("r1", max_gap_s=0.5)
    odo.update(1.0, 0.0, 0)
    odo.update(1.0, 0.0, 2_000_000_000)          # 2 s gap: velocities unknown in between
    assert (odo.pose.x_m, odo.gaps) == (0.0, 1)
    assert odo.update(0.0, 0.0, 2_100_000_000).x_m == pytest.approx(0.1)
    with pytest.raises(MotionError, match="backwards"):
        odo.update(0.0, 0.0, 1_000_000_000)
