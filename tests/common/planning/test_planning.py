"""The planning area on constructed scans: grid memory, VFH+, search, monitor, planner."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereonav.common.perception.scan import Scan
from stereonav.common.planning import (
    Command,
    FootprintParams,
    FootprintPlanner,
    GridParams,
    MonitorParams,
    OccupancyGrid,
    PlanningError,
    Pose2D,
    SafetyMonitor,
    VfhParams,
    VfhPlus,
    cost_to_go,
    path_heading,
)
from stereonav.common.planning.grid import FREE, OCCUPIED, UNKNOWN
from stereonav.common.planning.search import dilate, wavefront
from tests.support.maps import known_map


def wall_scan(distance_m: float, n: int = 61, fov_deg: float = 60.0) -> Scan:
    """A 60 degree scan of a wall across the heading at ``distance_m``."""
    half = math.radians(fov_deg / 2)
    inc = 2 * half / (n - 1)
    angles = -half + inc * np.arange(n)
    return Scan(-half, inc, 0.05, 5.0, (distance_m / np.cos(angles)).astype(np.float32))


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
    nan = Scan(-0.5, 0.1, 0.05, 5.0, np.full(11, np.nan, np.float32))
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
    empty = Scan(-0.5, 0.1, 0.05, 5.0, np.full(11, np.inf, np.float32))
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
    # (a robot that never turns never sees its flanks: without the look before the flank
    # passes, test_the_vfh_planner_looks_before_its_flank_passes_ground_never_seen)
    far = FootprintPlanner(FootprintParams(look=False))
    open_view = Scan(-0.5, 0.01, 0.05, 5.0, np.full(101, np.inf, np.float32))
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


def _shift_or_dilate(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """The definition: every cell within ``radius_cells`` (centre to centre) of a True."""
    h, w = mask.shape
    rows, cols = np.nonzero(mask)
    rr, cc = np.mgrid[0:h, 0:w]
    out = np.zeros_like(mask)
    for r, c in zip(rows, cols, strict=True):
        out |= (rr - r) ** 2 + (cc - c) ** 2 <= radius_cells * radius_cells
    return out


def test_dilate_grows_by_exactly_the_disc_and_nothing_from_beyond_the_edge() -> None:
    rng = np.random.default_rng(3)
    for radius in (0.5, 1.0, 2.5, 0.3 / 0.05, 0.25 / 0.05, 6.0):
        mask = rng.random((40, 37)) < 0.02
        mask[0, 5] = mask[39, 36] = True            # at the edges
        assert np.array_equal(dilate(mask, radius), _shift_or_dilate(mask, radius)), radius
    one = np.zeros((15, 15), bool)
    one[7, 7] = True
    # 0.3 / 0.05 is 5.999...: (6, 0) is not within it, (5, 3) is not either (34 > 35.99?)
    grown = dilate(one, 0.3 / 0.05)
    assert not grown[7, 13] and grown[7, 12] and grown[12, 10] and not grown[13, 9]


def test_the_search_kernel_gives_the_wavefronts_numbers_to_the_bit() -> None:
    rng = np.random.default_rng(5)
    for trial in range(40):
        n = int(rng.integers(10, 81))
        cost = np.where(rng.random((n, n)) < 0.5, 3.0, 1.0)
        cost[rng.random((n, n)) < 0.3] = np.inf
        seeds = np.full((n, n), np.inf)
        if trial % 2:
            r, c = int(rng.integers(n)), int(rng.integers(n))
            seeds[r, c], cost[r, c] = 0.0, 1.0
        else:
            seeds[0, :] = rng.random(n) * 20
            seeds[:, -1] = rng.random(n) * 20
        fast = cost_to_go(cost, seeds)
        assert np.array_equal(fast, wavefront(cost, seeds))
        assert np.isfinite(fast).sum() > n      # the seeds and more were reached


def test_the_search_keeps_the_side_it_chose_until_that_side_closes() -> None:
    """A box across the heading with two equal ways round; each frame a patch of unseen
    cells beyond it makes the other way a little dearer. The target must not flip with it
    (it did: the robot turned back and forth in front of the box), but must change sides
    when its own side is closed."""
    planner = FootprintPlanner(FootprintParams(path_hysteresis=0.25))
    box = (1.4, 1.7, -0.6, 0.61)
    sides = []
    for k in range(12):
        side = 1.0 if k % 2 else -1.0
        y0, y1 = sorted((side * 0.5, side * 1.2))
        known_map(planner, [box], [(2.0, 2.3, y0, y1)])
        planner.step(None, Pose2D(0.02 * k, 0.0, 0.0), 0.2 * k)
        assert planner.last_target is not None
        sides.append(math.copysign(1.0, planner.last_target))
    assert len(set(sides)) == 1 and planner.path_kept >= 10
    chosen = sides[0]
    y0, y1 = sorted((chosen * 0.6, chosen * 3.0))
    known_map(planner, [box, (1.4, 1.7, y0, y1)], [])      # its side walled off
    planner.step(None, Pose2D(0.24, 0.0, 0.0), 2.4)
    assert planner.last_target is not None
    assert math.copysign(1.0, planner.last_target) == -chosen


def test_a_robot_held_where_the_search_sees_a_way_gets_another_way() -> None:
    """Open ground ahead but the robot does not move (held by the monitor, a wheel, a gap
    the arc check refuses): after ``stall_s`` the way ahead is a wall to the search for a
    while, so the target turns away instead of the robot waiting out the run."""
    planner = FootprintPlanner(FootprintParams(unstick=True, path_hysteresis=0.25, stall_s=3.0,
                                               blocked_s=10.0))
    targets = []
    for k in range(25):                          # 5 s at 5 fps, never moving
        known_map(planner, [(1.4, 1.7, -0.6, 0.61)], [])
        planner.step(None, Pose2D(), 0.2 * k)
        assert planner.last_target is not None
        targets.append(planner.last_target)
    assert len(planner.stalls) == 1
    # before: round the box on one side (40 degrees off); after: round the other
    assert abs(targets[14]) > math.radians(20)
    assert targets[-1] * targets[14] < 0 and abs(targets[-1]) > math.radians(20)


def test_vfh_hysteresis_turns_with_the_robot() -> None:
    """An obstacle seen strongly 30 degrees left, then, after the robot turned 30 degrees
    left, weakly (inside the hysteresis band) straight ahead: its sectors must stay
    blocked. Kept in the robot frame they were the old, free ones, and VFH+ steered
    straight into it."""
    def at(angle_deg: float, count: int) -> np.ndarray:
        a = math.radians(angle_deg)
        return np.array([[1.5 * math.cos(a), 1.5 * math.sin(a)]] * count)

    vfh = VfhPlus(VfhParams(turn_states=True))
    assert vfh.choose(at(30.0, 5), math.radians(30.0)) is not None
    assert not vfh.is_free(math.radians(30.0))
    weak = at(0.0, 3)
    assert vfh.params.tau_low < vfh.polar(weak)[0] < vfh.params.tau_high
    heading = vfh.choose(weak, 0.0, turned=math.radians(30.0))
    assert heading is not None and abs(heading) > math.radians(10.0)
    assert not vfh.is_free(0.0)


def test_in_a_room_seen_all_round_the_search_still_finds_the_way_around() -> None:
    """Walls seen on every side (no way to the grid's edge, where the heading's goal
    lies): the search goes for the reachable cell furthest along the heading, round the
    box ahead, instead of giving up and aiming straight at the box."""
    planner = FootprintPlanner(FootprintParams(enclosed_goal=True, path_hysteresis=0.25))
    walls = [(-1.0, 3.0, 1.5, 1.6), (-1.0, 3.0, -1.6, -1.5),    # left and right
             (-1.1, -1.0, -1.6, 1.6), (3.0, 3.1, -1.6, 1.6),    # behind and ahead
             (1.0, 1.3, -0.5, 0.51)]                             # the box ahead
    known_map(planner, walls, [])
    cmd = planner.step(None, Pose2D(), 0.0)
    assert planner.path is not None and planner.last_target is not None
    assert abs(planner.last_target) > math.radians(15)          # round the box
    assert planner.path[-1][0] > 2.0                            # to the room's far end
    assert cmd.heading_rad is not None


def test_a_turn_cost_keeps_the_way_round_the_robot_already_faces() -> None:
    """A box across the heading, a little longer on the right: the search alone sends a
    robot facing 14 degrees right of the heading round the left (a turn of 50+ degrees in
    place); with ``turn_cost`` the target is a straight line on the side it faces, open in
    the walls and clear of the box, unless the other side is clearly cheaper."""
    box = (1.4, 1.7, -0.75, 0.7)
    targets = {}
    for turn_cost in (0.0, 10.0):
        for yaw in (0.25, -0.25):
            planner = FootprintPlanner(FootprintParams(turn_cost=turn_cost))
            known_map(planner, [box], [])
            planner.goal_heading = 0.0
            cmd = planner.step(None, Pose2D(0.0, 0.0, yaw), 0.0)
            assert planner.last_target is not None and cmd.heading_rad is not None
            targets[turn_cost, yaw] = planner.last_target + yaw       # odometry frame
            assert planner.ring_used == (turn_cost > 0)
    assert targets[0.0, 0.25] > 0 and targets[0.0, -0.25] > 0        # both round the left
    assert targets[10.0, 0.25] > 0 > targets[10.0, -0.25]            # each its own side
    for yaw in (0.25, -0.25):
        assert abs(targets[10.0, yaw] - yaw) < math.radians(15)       # little to turn


def test_with_the_way_ahead_walled_the_ahead_goal_does_not_lead_home() -> None:
    """Past a door: the room's far wall seen 1.2 m ahead and its side walls 1.5 m either
    side, open behind, everything seen free: the only border cells the search can reach are
    behind, so the plain search turns the robot round toward home (the U-turn after a
    door, truth doorway 538); with ``ahead_goal`` it seeds the border ahead only, finds
    none reachable and heads for the reachable cell farthest along the heading, nearest
    the robot: the wall's face straight ahead."""
    walls = [(1.2, 1.5, -1.6, 1.6), (-4.5, 1.5, 1.5, 1.6), (-4.5, 1.5, -1.6, -1.5)]
    targets = {}
    for ahead in (False, True):
        planner = FootprintPlanner(FootprintParams(ahead_goal=ahead))
        known_map(planner, walls, [])
        planner.goal_heading = 0.0
        planner.step(None, Pose2D(), 0.0)
        assert planner.last_target is not None
        targets[ahead] = planner.last_target
    assert abs(targets[False]) > math.radians(120)     # back toward the start's border
    assert abs(targets[True]) < math.radians(45)       # on toward the wall ahead


def test_a_valley_far_from_the_search_s_way_gives_way_to_it_with_vfh_max_deg() -> None:
    """The search's way is not in a straight line's sight and VFH+ offers only a valley
    far from it (random 605: the way along a wall, VFH+'s 2 m sectors closed toward it,
    the valley 105 degrees off; the robot turned there, the way came back in sight, it
    turned back: 10 s spent turning in place). With ``vfh_max_deg`` the search's
    direction is the heading whenever VFH+'s choice is further off than that."""
    headings = {}
    for limit in (180.0, 90.0):
        planner = FootprintPlanner(FootprintParams(vfh_max_deg=limit, sight_target=False))
        known_map(planner, [(1.2, 1.5, -0.4, 0.41)], [])
        planner.goal_heading = 0.0
        planner.vfh.choose = lambda *a, **k: -1.5         # type: ignore[method-assign]
        cmd = planner.step(None, Pose2D(), 0.0)
        assert planner.last_target is not None and not planner.in_sight
        assert abs(planner.last_target) < math.radians(60)
        headings[limit] = (cmd.heading_rad, planner.last_target)
    assert headings[180.0][0] == -1.5                         # VFH+'s valley, plainly
    assert headings[90.0][0] == headings[90.0][1]             # the search's direction


def test_the_grid_knows_how_far_the_robot_drove_since_each_cell_was_hit() -> None:
    """A wall seen 2 m ahead, then 1.5 m driven blind (NaN rays: nothing seen): its cells'
    expected odometry error is 2 % of 1.5 m; hit again, none."""
    grid = OccupancyGrid(GridParams(drift_m_per_m=0.02))
    grid.update(wall_scan(2.0), Pose2D(), 0.0)
    nan = Scan(-0.5, 0.1, 0.05, 5.0, np.full(11, np.nan, np.float32))
    for k in range(1, 4):
        grid.update(nan, Pose2D(0.5 * k, 0.0, 0.0), 0.1 * k)
    r, c = grid.cell_of(2.0, 0.0)
    assert grid.state()[r, c] == OCCUPIED
    assert grid.drift_m()[r, c] == pytest.approx(0.03)
    grid.update(wall_scan(0.5), Pose2D(1.5, 0.0, 0.0), 0.4)
    assert grid.drift_m()[r, c] == pytest.approx(0.0)
    # rolled with the robot, the count stays with the cell
    grid.update(nan, Pose2D(3.0, 0.0, 0.0), 0.5)
    r, c = grid.cell_of(2.0, 0.0)
    assert grid.drift_m()[r, c] == pytest.approx(0.03)
    with pytest.raises(PlanningError, match="drift_m_per_m"):
        GridParams(drift_m_per_m=-0.01)


def _drive(planner: FootprintPlanner, scan: Scan | None, pose: Pose2D, t: float
           ) -> tuple[Command, Pose2D]:
    cmd = planner.step(scan, pose, t)
    yaw = pose.yaw + cmd.angular_radps * 0.2
    return cmd, Pose2D(pose.x + cmd.linear_mps * 0.2 * math.cos(yaw),
                       pose.y + cmd.linear_mps * 0.2 * math.sin(yaw), yaw)


def test_the_vfh_planner_looks_before_its_flank_passes_ground_never_seen() -> None:
    """Everything seen free but a box 0.6 m left (its face seen) and a patch 0.25-0.4 m
    ahead, 0.2-0.3 m left, never seen: under the left flank of a straight drive, outside
    the 60 degree view, 0.3 m from the box (random 727: a box corner never in view,
    touched by the flank of a robot curving round it). The planner turns left to look
    first. The same patch 1.5 m ahead (in view), beside the disc's path, or with no
    obstacle within ``look_near_m`` (0.6 m) is no reason to (``look_near_m=0``: every
    unknown cell is); with ``look=False`` it drives."""
    box = (0.3, 0.5, 0.6, 0.75)

    def first(params: FootprintParams, patch: tuple[float, float, float, float],
              boxes: tuple[tuple[float, float, float, float], ...] = (box,)) -> Command:
        planner = FootprintPlanner(params)
        known_map(planner, list(boxes), [patch])
        return planner.step(None, Pose2D(), 0.0)

    cmd = first(FootprintParams(), (0.25, 0.4, 0.2, 0.3))
    assert cmd.linear_mps == 0.0 and cmd.angular_radps == pytest.approx(1.0)
    assert cmd.reason == "looking before the flank passes"
    assert first(FootprintParams(look=False), (0.25, 0.4, 0.2, 0.3)).linear_mps > 0.2
    assert first(FootprintParams(), (0.25, 0.4, 0.2, 0.3), ()).linear_mps > 0.2
    assert first(FootprintParams(look_near_m=0), (0.25, 0.4, 0.2, 0.3),
                 ()).linear_mps == 0.0
    far_box = (1.5, 1.7, 0.6, 0.75)
    assert first(FootprintParams(), (1.5, 1.65, 0.2, 0.3), (far_box,)).linear_mps > 0.2
    assert first(FootprintParams(), (0.25, 0.4, 0.3, 0.35)).linear_mps > 0.2


def test_the_look_does_not_hold_the_start_of_an_open_field() -> None:
    """At the start nothing beside the robot was ever seen. Near no seen obstacle that is
    no reason to look: it drives at once. Counting every unknown cell (``look_near_m=0``)
    it looks to either side and drives within a second."""
    open_view = Scan(-math.radians(30), math.radians(1), 0.05, 5.0,
                     np.full(61, np.inf, np.float32))
    for params, first_speed in [(FootprintParams(), 0.3),
                                (FootprintParams(look_near_m=0), 0.0)]:
        planner = FootprintPlanner(params)
        pose, speeds = Pose2D(), []
        for k in range(20):
            cmd, pose = _drive(planner, open_view, pose, 0.2 * k)
            speeds.append(cmd.linear_mps)
        assert speeds[0] == pytest.approx(first_speed, abs=0.01)
        assert min(speeds[5:]) > 0.25
        assert pose.x > 0.9 and abs(pose.y) < 0.1


def test_rays_past_an_obstacle_nearer_than_the_stereo_sees_do_not_clear_it() -> None:
    """A box remembered 0.4 m ahead, then a scan reading nothing (+inf) through it, as
    a stereo rig does for a face nearer than its nearest depth (0.52 m for the
    simulator's): the box stays occupied with the opt-in ``min_free_m`` 0.55; from the
    sensor on (``min_free_m=0``, the default) it is cleared in seven frames (random 727
    under drift: the robot turned to look at box 3's corner from 0.3 m, saw through it
    and drove in)."""
    for min_free, kept in [(0.55, True), (0.0, False)]:
        grid = OccupancyGrid(GridParams(min_free_m=min_free))
        for k in range(3):
            grid.update(wall_scan(0.4), Pose2D(), 0.1 * k)
        open_view = Scan(-math.radians(30), math.radians(1), 0.05, 5.0,
                         np.full(61, np.inf, np.float32))
        for k in range(3, 12):
            grid.update(open_view, Pose2D(), 0.1 * k)
        r, c = grid.cell_of(0.4, 0.0)
        assert (grid.state()[r, c] == OCCUPIED) == kept
        r, c = grid.cell_of(1.0, 0.0)
        assert grid.state()[r, c] == FREE             # farther: seen free either way
