"""Unicycle integration and collisions of the robot's disc."""

from __future__ import annotations

import math

import pytest

from stereonav.common.sim.robot import integrate, move
from stereonav.common.sim.world import Arena, Cylinder, Pose, RobotStart, World


def test_integrate_follows_the_arc() -> None:
    straight = integrate(Pose(1.0, 2.0, 90.0), 0.5, 0.0, 2.0)
    assert (straight.x, straight.y) == (pytest.approx(1.0), pytest.approx(3.0))
    quarter = integrate(Pose(0.0, 0.0, 0.0), 1.0, 1.0, math.pi / 2)   # radius 1, left turn
    assert (quarter.x, quarter.y, quarter.yaw_deg) == (
        pytest.approx(1.0), pytest.approx(1.0), pytest.approx(90.0))
    spin = integrate(Pose(0.0, 0.0, 170.0), 0.0, math.radians(20), 1.0)
    assert spin.yaw_deg == pytest.approx(-170.0) and (spin.x, spin.y) == (0.0, 0.0)


def test_move_stops_at_the_wall_and_reports_it() -> None:
    world = World(Arena(-5, 1.0, -5, 5), robot=RobotStart(radius=0.25))
    m = move(world, Pose(0.0, 0.0, 0.0), 0.5, 0.0, 4.0)
    assert m.collided and m.hit is None
    assert 0.74 <= m.pose.x <= 0.76
    assert m.clearance_m <= 0.0 < m.clearance_m + 0.011


def test_move_hits_a_cylinder_and_tracks_the_smallest_gap() -> None:
    world = World(Arena(-9, 9, -9, 9), (Cylinder(2.0, 0.6, 0.3, 1.0),))
    passing = move(world, Pose(0.0, 0.0, 0.0), 1.0, 0.0, 4.0)     # passes 0.05 m from it
    assert not passing.collided
    assert passing.min_clearance_m == pytest.approx(0.6 - 0.3 - 0.25, abs=1e-3)
    hit = move(world, Pose(0.0, 0.6, 0.0), 1.0, 0.0, 4.0)
    assert hit.collided and hit.hit == 0
    assert hit.pose.x == pytest.approx(2.0 - 0.55, abs=0.011)
