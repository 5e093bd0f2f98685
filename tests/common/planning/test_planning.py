"""The planning area on constructed scans: grid memory, VFH+, search, monitor, planner."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from stereonav.common.planning import (
    FootprintParams,
    FootprintPlanner,
    GridParams,
    MonitorParams,
    OccupancyGrid,
    PlanningError,
    Pose2D,
    SafetyMonitor,
    VfhPlus,
    cost_to_go,
    path_heading,
)
from stereonav.common.planning.grid import FREE, OCCUPIED, UNKNOWN


@dataclass(frozen=True)
class FakeScan:
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray


def wall_scan(distance_m: float, n: int = 61, fov_deg: float = 60.0) -> FakeScan:
    """A 60 degree scan of a wall across the heading at ``distance_m``."""
    half = math.radians(fov_deg / 2)
    inc = 2 * half / (n - 1)
    angles = -half + inc * np.arange(n)
    return FakeScan(-half, inc, 0.05, 5.0, (distance_m / np.cos(angles)).astype(np.float32))


def test_a_scan_marks_free_up_to_the_hit_occupied_at_it_and_leaves_the_rest_unknown() -> None:
    grid = OccupancyGrid(GridParams(size_m=8.0, cell_m=0.05))
    for k in range(3):
        grid.update(wall_scan(2.0), Pose2D(), 0.1 * k)
    state = grid.state()
    r, c = grid.cell_of(np.array([1.0, 2.0, -1.0, 0.5]), np.array([0.0, 0.0, 0.0, 2.0]))
    assert state[r[0], c[0]] == FREE            # between the robot and the wall
    assert state[r[1], c[1]] == OCCUPIED        # the wall
    assert state[r[2], c[2]] == UNKNOWN         # behind the robot: never seen
    assert state[r[3], c[3]] == UNKNOWN         # outside the 60 degree view


def test_memory_decays_to_unknown_never_to_free() -> None:
    grid = OccupancyGrid(GridParams(decay_s=2.0, occupied_decay_s=2.0))
    for k in range(3):
        grid.update(wall_scan(2.0), Pose2D(), 0.1 * k)
    r, c = grid.cell_of(2.0, 0.0)
    assert grid.state()[r, c] == OCCUPIED
    nan = FakeScan(-0.5, 0.1, 0.05, 5.0, np.full(11, np.nan, np.float32))
    grid.update(nan, Pose2D(), 3.0)              # 2.8 s later, seeing nothing: remembered
    assert grid.state()[r, c] == OCCUPIED
    grid.update(nan, Pose2D(), 20.0)
    assert grid.state()[r, c] == UNKNOWN


def test_the_grid_rolls_with_the_robot_keeping_what_it_saw() -> None:
    grid = OccupancyGrid(GridParams(size_m=4.0))
    for k in range(3):
        grid.update(wall_scan(1.52), Pose2D(), 0.1 * k)
    grid.recentre(Pose2D(1.2, 0.0, 0.0))
    r, c = grid.cell_of(1.52, 0.0)
    assert grid.origin[0] > -2.0 and grid.state()[r, c] == OCCUPIED


def test_vfh_keeps_the_target_when_free_and_steers_around_a_post_ahead() -> None:
    vfh = VfhPlus()
    assert vfh.choose(np.zeros((0, 2)), math.radians(30)) == pytest.approx(math.radians(30))
    post = np.array([[1.0, y] for y in np.linspace(-0.05, 0.05, 5)])
    heading = vfh.choose(post, 0.0)
    assert heading is not None
    # the disc (0.3 m with the margin) must pass the post at 1 m: more than 17 degrees off
    assert abs(heading) > math.asin(0.3 / 1.0)


def test_vfh_reports_boxed_in() -> None:
    ring = np.array([[0.28 * math.cos(a), 0.28 * math.sin(a)]
                     for a in np.linspace(-math.pi, math.pi, 90)])
    assert VfhPlus().choose(ring, 0.0) is None


def test_the_search_goes_around_a_wall_out_of_a_dead_end() -> None:
    cost = np.ones((20, 20))
    cost[5:15, 12] = np.inf                      # a wall between robot and goal
    seeds = np.full((20, 20), np.inf)
    seeds[10, 18] = 0.0
    dist = cost_to_go(cost, seeds)
    assert np.isfinite(dist[10, 5])
    assert dist[10, 5] > 13 + 1                  # longer than the straight line
    end = path_heading(dist, (10, 5), 4)
    assert end is not None and end[0] != 10      # heads up or down, around the wall
    blocked = cost.copy()
    blocked[:, 12] = np.inf
    assert path_heading(cost_to_go(blocked, seeds), (10, 5), 4) is None


def test_the_monitor_stops_slows_lets_turning_through_and_counts() -> None:
    mon = SafetyMonitor(MonitorParams(radius_m=0.25, stop_m=0.05, slow_m=0.25))
    mon.add_scan(wall_scan(0.38), 1.0, Pose2D())
    v = mon.check(0.3, 0.0, 1.05, Pose2D())    # 0.1 m on, 0.03 m from the footprint
    assert (v.action, v.linear_mps) == ("stop", 0.0)
    v = mon.check(0.0, 1.0, 1.05, Pose2D())
    assert (v.action, v.angular_radps) == ("pass", 1.0)    # turning in place is let through
    v = mon.check(-0.1, 0.0, 1.05, Pose2D())
    assert v.action == "pass"                              # backing away from it
    v = mon.check(0.3, 0.0, 5.0, Pose2D())
    assert v.action == "no_scan" and v.linear_mps == 0.0
    assert mon.counts["stop"] == 1 and mon.counts["no_scan"] == 1
    mon = SafetyMonitor(MonitorParams(radius_m=0.25, stop_m=0.05, slow_m=0.25))
    mon.add_scan(wall_scan(0.6), 1.1, Pose2D(0.6, 0.0, 0.0))
    v = mon.check(0.2, 0.0, 1.12, Pose2D(0.6, 0.0, 0.0))
    # 1 s (0.2 m) toward a wall 0.35 m from the disc leaves 0.15 m: slowed, not stopped
    # (0.1 m on it is 0.25 m away)
    assert (v.action, v.linear_mps) == ("slow", pytest.approx(0.08))


def test_the_monitor_remembers_what_left_the_view() -> None:
    mon = SafetyMonitor()
    mon.add_scan(wall_scan(0.3), 0.0, Pose2D())
    # the robot turned 90 degrees left: the wall is now on its right, out of a new
    # empty scan's view; driving right (turning) into it is stopped by memory
    empty = FakeScan(-0.5, 0.1, 0.05, 5.0, np.full(11, np.inf, np.float32))
    mon.add_scan(empty, 0.2, Pose2D(0.0, 0.0, math.pi / 2))
    v = mon.check(0.3, -1.5, 0.25, Pose2D(0.0, 0.0, math.pi / 2))
    assert v.action == "stop"


def test_the_planner_turns_in_place_toward_a_goal_behind_and_stops_before_a_wall() -> None:
    planner = FootprintPlanner(FootprintParams(goal=(-3.0, 0.0)))
    cmd = planner.step(wall_scan(3.0), Pose2D(), 0.0)
    assert cmd.linear_mps == 0.0 and abs(cmd.angular_radps) > 0.5
    planner = FootprintPlanner()
    speeds = []
    for k in range(5):
        cmd = planner.step(wall_scan(0.5), Pose2D(), 0.2 * k)
        speeds.append(cmd.linear_mps)
    assert max(speeds) == 0.0                    # 0.25 m gap: never forward into it
    far = FootprintPlanner()
    open_view = FakeScan(-0.5, 0.01, 0.05, 5.0, np.full(101, np.inf, np.float32))
    for k in range(3):
        cmd = far.step(open_view, Pose2D(), 0.2 * k)
    assert cmd.linear_mps == pytest.approx(0.3, abs=0.01) and cmd.action == "forward"


def test_bad_parameters_name_themselves() -> None:
    with pytest.raises(PlanningError, match="slow_ratio"):
        MonitorParams(slow_ratio=2.0)
    with pytest.raises(PlanningError, match="goal"):
        FootprintParams(goal=(math.inf, 0.0))
    with pytest.raises(PlanningError, match="cell_m"):
        GridParams(cell_m=0.0)
