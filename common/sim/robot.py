"""The simulated robot: a unicycle (differential drive) with a disc footprint.

Motion is integrated exactly along the arc for a constant (linear_x, angular_z) command
(REP 103: angular_z > 0 turns left). Collisions are checked on the way, at most
``max_step_m`` apart, against the arena walls and every obstacle's footprint (the robot
collides with an obstacle whatever its height); the robot stops at the first pose where
its disc touches something.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from stereonav.common.sim.world import Pose, World

__all__ = ["Motion", "integrate", "move"]

log = logging.getLogger(__name__)


def integrate(pose: Pose, linear_x_mps: float, angular_z_radps: float, dt_s: float) -> Pose:
    """The pose after ``dt_s`` seconds at a constant command (exact unicycle arc)."""
    yaw = math.radians(pose.yaw_deg)
    turn = angular_z_radps * dt_s
    if abs(turn) < 1e-12:
        x = pose.x + linear_x_mps * dt_s * math.cos(yaw)
        y = pose.y + linear_x_mps * dt_s * math.sin(yaw)
    else:
        r = linear_x_mps / angular_z_radps
        x = pose.x + r * (math.sin(yaw + turn) - math.sin(yaw))
        y = pose.y - r * (math.cos(yaw + turn) - math.cos(yaw))
    yaw_deg = math.degrees(yaw + turn)
    yaw_deg = (yaw_deg + 180.0) % 360.0 - 180.0
    return Pose(x, y, yaw_deg)


@dataclass(frozen=True)
class Motion:
    """Where one command took the robot: the end pose (the pose of contact after a
    collision), the gap to the nearest wall or obstacle there, the smallest gap on the way,
    whether it collided and with what (an obstacle index, or None for a wall)."""

    pose: Pose
    clearance_m: float
    min_clearance_m: float
    collided: bool
    hit: int | None = None


def move(world: World, pose: Pose, linear_x_mps: float, angular_z_radps: float, dt_s: float,
         *, radius_m: float | None = None, max_step_m: float = 0.01) -> Motion:
    """Drive from ``pose`` for ``dt_s`` at a constant command, checking the disc
    (``radius_m``, default the world's robot radius) every ``max_step_m`` of travel."""
    radius = world.robot.radius if radius_m is None else radius_m
    steps = max(1, math.ceil(abs(linear_x_mps) * dt_s / max_step_m))
    sub = dt_s / steps
    smallest = math.inf
    clearance = math.inf
    for _ in range(steps):
        pose = integrate(pose, linear_x_mps, angular_z_radps, sub)
        clearance, what = world.clearance(pose.x, pose.y, radius)
        smallest = min(smallest, clearance)
        if clearance <= 0.0:
            return Motion(pose, clearance, smallest, True, what)
    return Motion(pose, clearance, smallest, False)
