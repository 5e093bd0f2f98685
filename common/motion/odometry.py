"""Odometry by integrating velocities: the exact unicycle arc, and an integrator that
stamps and counts :class:`~stereonav.common.wire.messages.Odometry` messages.

Frame (REP 103): the odometry frame is where the robot started, x forward, y left; yaw
counter-clockwise, radians, kept in [-pi, pi). For a constant linear speed ``v`` and yaw
rate ``w`` over ``dt`` the robot moves exactly along an arc of radius ``v / w`` (a straight
line when ``w dt`` is tiny), so integrating one long step or many short ones at the same
velocities gives the same pose up to rounding: the error of dead reckoning comes from the
velocities, not from the integration. ``drive`` integrates its own commands when the base
reports nothing better; the simulator knows the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from stereonav.common.motion.errors import MotionError
from stereonav.common.wire import messages

__all__ = ["OdometryIntegrator", "Pose2D", "integrate", "wrap_angle"]

#: a turn this small (radians) is integrated as a straight line (the arc's limit)
STRAIGHT_TURN_RAD = 1e-9
#: the longest step integrated at once (s): a longer gap means the velocities are unknown
MAX_STEP_S = 3600.0


def wrap_angle(angle_rad: float) -> float:
    """``angle_rad`` in [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class Pose2D:
    """A planar pose in the odometry frame: metres and radians (counter-clockwise)."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0


def _finite(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not math.isfinite(value):
        raise MotionError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def integrate(pose: Pose2D, linear_mps: float, angular_radps: float, dt_s: float) -> Pose2D:
    """The pose after ``dt_s`` seconds at constant velocities (exact unicycle arc)."""
    v = _finite("linear_mps", linear_mps)
    w = _finite("angular_radps", angular_radps)
    dt = _finite("dt_s", dt_s)
    if not 0.0 <= dt <= MAX_STEP_S:
        raise MotionError(f"dt_s must be within 0 .. {MAX_STEP_S:g} s, got {dt}")
    yaw = pose.yaw_rad
    turn = w * dt
    if abs(turn) < STRAIGHT_TURN_RAD:
        # the arc's limit, to second order in the turn (exact as turn -> 0)
        mid = yaw + 0.5 * turn
        x = pose.x_m + v * dt * math.cos(mid)
        y = pose.y_m + v * dt * math.sin(mid)
    else:
        # chord of the arc: length 2 r sin(turn / 2), heading yaw + turn / 2 (no
        # cancellation for small turns, unlike r (sin(yaw + turn) - sin(yaw)))
        chord = 2.0 * (v / w) * math.sin(0.5 * turn)
        mid = yaw + 0.5 * turn
        x = pose.x_m + chord * math.cos(mid)
        y = pose.y_m + chord * math.sin(mid)
    return Pose2D(x, y, wrap_angle(yaw + turn))


class OdometryIntegrator:
    """Dead reckoning from velocity samples: each :meth:`update` integrates the
    velocities of the previous sample over the time since it (they held until now), then
    takes the new ones, and returns the Odometry message of the pose now (``seq`` counts
    from 0). ``max_gap_s``: a longer gap between samples is not integrated (the robot's
    velocities in between are unknown; the pose is kept and the gap counted in
    ``gaps``)."""

    def __init__(self, robot: str, *, source: str = "drive", pose: Pose2D | None = None,
                 max_gap_s: float = 1.0) -> None:
        self.robot = robot
        self.source = source
        self.pose = pose or Pose2D()
        self.max_gap_s = _finite("max_gap_s", max_gap_s)
        if not self.max_gap_s > 0.0:
            raise MotionError(f"max_gap_s must be > 0, got {max_gap_s}")
        self.seq = 0
        self.gaps = 0
        self._last: tuple[int, float, float] | None = None   # stamp_ns, v, w

    def update(self, linear_mps: float, angular_radps: float, stamp_ns: int
               ) -> messages.Odometry:
        v = _finite("linear_mps", linear_mps)
        w = _finite("angular_radps", angular_radps)
        if self._last is not None:
            last_ns, last_v, last_w = self._last
            if stamp_ns < last_ns:
                raise MotionError(f"time went backwards: {stamp_ns} < {last_ns} ns")
            dt = (stamp_ns - last_ns) * 1e-9
            if dt <= self.max_gap_s:
                self.pose = integrate(self.pose, last_v, last_w, dt)
            else:
                self.gaps += 1
        self._last = (int(stamp_ns), v, w)
        msg = messages.Odometry(robot=self.robot, seq=self.seq, stamp_ns=int(stamp_ns),
                                x_m=self.pose.x_m, y_m=self.pose.y_m,
                                yaw_rad=self.pose.yaw_rad, linear_mps=v, angular_radps=w,
                                source=self.source)
        self.seq += 1
        return msg
