"""The path follower (planning/follow.py) on constructed maps: the far goal, commitment to
a way round, pure pursuit and the look before the flank passes unseen ground."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereonav.common.perception.scan import Scan
from stereonav.common.planning import FootprintParams, FootprintPlanner, PlanningError, Pose2D
from stereonav.common.planning.follow import FollowParams, PathFollower, Steer
from stereonav.common.planning.grid import FREE, OCCUPIED, UNKNOWN
from stereonav.common.planning.search import cost_to_go

CELL = 0.1
ORIGIN = (-4.0, -4.0)


def centre(row: int, col: int) -> tuple[float, float]:
    return ORIGIN[0] + (col + 0.5) * CELL, ORIGIN[1] + (row + 0.5) * CELL


def test_the_goal_is_every_cell_far_enough_from_the_start_the_way_ahead_cheapest() -> None:
    f = PathFollower(FollowParams(goal_m=3.5, side_cost=10.0))
    seeds = f.seeds(Pose2D(0.0, 0.0, 0.0), (80, 80), CELL, ORIGIN)
    ahead = seeds[40, 40 + 36]          # 3.65 m along +x
    behind = seeds[40, 40 - 37]         # 3.65 m along -x
    left = seeds[40 + 36, 40]           # 3.65 m along +y
    near = seeds[40, 40 + 30]           # 3.05 m: not a goal
    assert ahead == pytest.approx(0.0, abs=0.05)
    assert left == pytest.approx(10.0, abs=0.2)
    assert behind == pytest.approx(20.0, abs=0.05)
    assert math.isinf(near)


def test_the_ring_stays_put_until_the_robot_nears_it_then_keeps_beyond_it() -> None:
    f = PathFollower(FollowParams(goal_m=3.5, beyond_m=0.5))
    f.seeds(Pose2D(0.0, 0.0, 0.0), (80, 80), CELL, ORIGIN)
    at_2m = f.seeds(Pose2D(2.0, 0.0, 0.0), (80, 80), CELL, ORIGIN)
    assert np.isfinite(at_2m[40, 40 + 36]) and math.isinf(at_2m[40, 40 + 34])
    # 3.2 m out: the ring is 0.5 m beyond the robot, 3.7 m from the start
    at_3m = f.seeds(Pose2D(3.2, 0.0, 0.0), (80, 80), CELL, ORIGIN)
    assert math.isinf(at_3m[40, 40 + 36])              # x 3.65 m
    assert at_3m[40, 40 + 37] == pytest.approx(0.0, abs=0.05)   # x 3.75 m


def two_ways(left_extra: float) -> tuple[np.ndarray, np.ndarray]:
    """An 80 x 80 cost grid (10 cm) with a wall block 1-2 m ahead of the robot at the
    centre, the goal the column 3 m ahead; ``left_extra`` added to the cells left of it."""
    cost = np.ones((80, 80))
    cost[34:47, 50:60] = np.inf                  # the block: y -0.6..0.7 m, x 1..2 m
    cost[47:, 45:65] += left_extra               # the way round on the left (y > 0.7)
    seeds = np.full(cost.shape, np.inf)
    seeds[:, 70] = 0.0
    return cost, cost_to_go(cost, seeds)


def test_the_way_round_is_kept_until_the_other_is_clearly_cheaper() -> None:
    f = PathFollower(FollowParams(switch_margin=0.3))
    pose = Pose2D(0.0, 0.05, 0.0)
    cost, dist = two_ways(0.0)
    first = f.choose(pose, cost, dist, CELL, ORIGIN)
    assert first is not None
    side = np.sign(first[np.argmin(np.abs(first[:, 0] - 1.5)), 1])
    # the side first taken becomes a little dearer: kept
    if side > 0:
        cost2, dist2 = two_ways(0.3)
    else:
        cost2 = np.ones((80, 80))
        cost2[34:47, 50:60] = np.inf
        cost2[:34, 45:65] += 0.3
        seeds = np.full(cost2.shape, np.inf)
        seeds[:, 70] = 0.0
        dist2 = cost_to_go(cost2, seeds)
    again = f.choose(pose, cost2, dist2, CELL, ORIGIN)
    assert again is not None and f.kept == 1
    assert np.sign(again[np.argmin(np.abs(again[:, 0] - 1.5)), 1]) == side
    # much dearer (3 x on the 2 m beside the block): the other way
    if side > 0:
        cost3, dist3 = two_ways(2.0)
    else:
        cost3 = np.ones((80, 80))
        cost3[34:47, 50:60] = np.inf
        cost3[:34, 45:65] += 2.0
        seeds = np.full(cost3.shape, np.inf)
        seeds[:, 70] = 0.0
        dist3 = cost_to_go(cost3, seeds)
    other = f.choose(pose, cost3, dist3, CELL, ORIGIN)
    assert other is not None and f.switched == 1
    assert np.sign(other[np.argmin(np.abs(other[:, 0] - 1.5)), 1]) == -side


def test_a_closed_way_is_dropped_at_once() -> None:
    f = PathFollower(FollowParams(switch_margin=10.0))
    pose = Pose2D(0.0, 0.05, 0.0)
    cost, dist = two_ways(0.0)
    first = f.choose(pose, cost, dist, CELL, ORIGIN)
    assert first is not None
    side = np.sign(first[np.argmin(np.abs(first[:, 0] - 1.5)), 1])
    closed = cost.copy()
    if side > 0:
        closed[47:, 50:60] = np.inf
    else:
        closed[:34, 50:60] = np.inf
    seeds = np.full(cost.shape, np.inf)
    seeds[:, 70] = 0.0
    dist2 = cost_to_go(closed, seeds)
    again = f.choose(pose, closed, dist2, CELL, ORIGIN)
    assert again is not None and f.switched == 1
    assert np.sign(again[np.argmin(np.abs(again[:, 0] - 1.5)), 1]) == -side


def straight_path(heading: float = 0.0, length: float = 3.0) -> np.ndarray:
    s = np.arange(0.0, length, 0.1)
    return np.stack([s * math.cos(heading), s * math.sin(heading)], axis=1)


def command(f: PathFollower, path: np.ndarray, solid: np.ndarray,
            state: np.ndarray | None = None) -> Steer:
    grid = np.full((160, 160), FREE, np.int8) if state is None else state
    return f.command(Pose2D(), path, solid, grid, (-4.0, -4.0), 0.05, radius_m=0.25,
                     clear_m=0.30, sweep_margin_m=0.08, max_linear_mps=0.3,
                     max_angular_radps=1.0)


def test_a_clear_straight_path_is_driven_at_full_speed() -> None:
    s = command(PathFollower(), straight_path(), np.zeros((0, 2)))
    assert s.linear_mps == pytest.approx(0.3)
    assert s.angular_radps == pytest.approx(0.0, abs=1e-9)


def test_a_path_to_the_side_is_turned_to_in_place_and_a_gentle_curve_driven() -> None:
    f = PathFollower(FollowParams(turn_in_place_deg=60.0))
    s = command(f, straight_path(math.radians(90.0)), np.zeros((0, 2)))
    assert s.linear_mps == 0.0 and s.angular_radps == pytest.approx(1.0)
    s = command(f, straight_path(math.radians(-30.0)), np.zeros((0, 2)))
    # pure pursuit: curvature 2 sin(alpha) / L, capped turn rate
    assert 0.1 < s.linear_mps <= 0.3
    assert s.angular_radps == pytest.approx(s.linear_mps * 2 * math.sin(math.radians(-30))
                                            / 0.6, rel=1e-6)


def test_an_obstacle_beside_the_arc_slows_it_and_one_on_it_stops_it() -> None:
    f = PathFollower()
    # a post 0.295 m to the left, 0.4 m ahead: full speed's clearance (0.30 m) not
    # kept over the arc, a slow pass's (0.28 m) is
    post = np.array([[0.4, 0.295]])
    s = command(f, straight_path(), post)
    assert 0.02 < s.linear_mps < 0.3
    on = np.array([[0.3, 0.0]])
    s = command(f, straight_path(), on)
    assert s.linear_mps == 0.0


def test_the_robot_looks_before_its_flank_passes_unseen_ground() -> None:
    f = PathFollower()
    state = np.full((160, 160), FREE, np.int8)
    # unknown ground beside the left flank 0.3 m ahead (outside the 28 degree half view)
    # row = (y + 4) / 0.05, col = (x + 4) / 0.05: y 0.2..0.3 m, x 0.25..0.4 m
    state[84:86, 85:88] = UNKNOWN
    state[89, 87] = OCCUPIED            # a seen obstacle 0.2 m beyond them (look_near_m)
    s = command(f, straight_path(), np.zeros((0, 2)), state)
    assert s.linear_mps == 0.0 and s.angular_radps > 0
    assert s.reason.startswith("looking")
    # the same unknown cells 1.5 m ahead lie in the view: not a reason to stop
    state = np.full((160, 160), FREE, np.int8)
    state[84:86, 110:113] = UNKNOWN
    s = command(f, straight_path(), np.zeros((0, 2)), state)
    assert s.linear_mps == pytest.approx(0.3)


def test_follow_params_are_checked() -> None:
    with pytest.raises(PlanningError):
        FollowParams(lookahead_m=0.0)
    with pytest.raises(PlanningError):
        FollowParams(switch_margin=-1.0)


def test_the_footprint_planner_with_follow_drives_round_a_wall_it_sees() -> None:
    n = 61
    half = math.radians(30.0)
    inc = 2 * half / (n - 1)
    angles = -half + inc * np.arange(n)
    # a 1 m wide wall 1.2 m ahead, right of the heading; open on the left
    ranges = np.where(angles < math.radians(5.0), 1.2 / np.cos(angles), np.inf)
    scan = Scan(-half, inc, 0.05, 5.0, ranges.astype(np.float32))
    planner = FootprintPlanner(FootprintParams(follow=FollowParams()))
    cmd = None
    for k in range(5):
        cmd = planner.step(scan, Pose2D(), 0.2 * k)
    assert cmd is not None and planner.follower is not None
    assert planner.follower.path is not None
    assert cmd.angular_radps > 0                     # round the wall's open (left) end


def test_with_a_goal_the_follower_heads_for_it_not_for_its_own_ring() -> None:
    """--goal X,Y is the search's goal with the follower too: a goal 3 m to the left makes
    the robot's path end at it and the robot turn left in place, where the ring's path (any
    way 3.5 m out, the start heading cheapest) runs straight on."""
    n = 61
    half = math.radians(30.0)
    inc = 2 * half / (n - 1)
    open_view = Scan(-half, inc, 0.05, 5.0, np.full(n, np.inf, np.float32))
    ring = FootprintPlanner(FootprintParams(follow=FollowParams()))
    to_goal = FootprintPlanner(FootprintParams(follow=FollowParams(), goal=(0.0, 3.0)))
    for k in range(3):
        ring.step(open_view, Pose2D(), 0.2 * k)
        left = to_goal.step(open_view, Pose2D(), 0.2 * k)
    assert ring.path is not None and ring.path[-1][0] > 3.0 and abs(ring.path[-1][1]) < 0.5
    assert to_goal.path is not None and to_goal.path[-1][1] > 2.5
    assert abs(to_goal.path[-1][0]) < 0.5
    assert left.linear_mps == 0.0 and left.angular_radps > 0.5


def test_unknown_ground_on_a_blind_ray_is_looked_at_first() -> None:
    """The stereo's left border (or a textureless face) gives NaN rays: the cone alone
    would count unknown cells there as in view; the scan says they were not seen."""
    f = PathFollower()
    state = np.full((160, 160), FREE, np.int8)
    # unknown ground 0.6 m ahead, 0.2-0.3 m left: 18-27 degrees, inside the 28 degree cone
    state[84:86, 91:93] = UNKNOWN
    state[90, 92] = OCCUPIED            # a seen obstacle 0.2 m beyond them (look_near_m)
    path = straight_path()
    n = 61
    half = math.radians(30.0)
    inc = 2 * half / (n - 1)
    angles = -half + inc * np.arange(n)
    seeing = Scan(-half, inc, 0.05, 5.0, np.full(n, np.inf, np.float32))
    blind = Scan(-half, inc, 0.05, 5.0,
                 np.where(angles > math.radians(15.0), np.nan, np.inf).astype(np.float32))
    grid = (-4.0, -4.0)
    kw = dict(radius_m=0.25, clear_m=0.30, sweep_margin_m=0.08, max_linear_mps=0.3,
              max_angular_radps=1.0)
    s = f.command(Pose2D(), path, np.zeros((0, 2)), state, grid, 0.05, scan=seeing, **kw)
    assert s.linear_mps == pytest.approx(0.3)
    s = f.command(Pose2D(), path, np.zeros((0, 2)), state, grid, 0.05, scan=blind, **kw)
    assert s.linear_mps == 0.0 and s.angular_radps > 0


def test_a_gap_closed_only_by_an_unseen_flank_is_looked_at_not_crept_through() -> None:
    """Solid points beside the disc that are unknown cells (the shadow behind a face seen
    obliquely) and outside the view: the robot turns toward them to see them; the same
    points seen (occupied) leave it to the slow arc or the turn toward the way."""
    f = PathFollower()
    # points 0.27 m either side along the first 0.3 m: no arc keeps 0.28 m
    solid = np.array([[x, 0.27] for x in (0.0, 0.1, 0.2, 0.3)]
                     + [[x, -0.27] for x in (0.0, 0.1, 0.2, 0.3)])
    state = np.full((160, 160), FREE, np.int8)
    # row = (y + 4) / 0.05, col = (x + 4) / 0.05: the left points' cells unknown
    for x in (0.0, 0.1, 0.2, 0.3):
        state[int((0.27 + 4) / 0.05), int((x + 4) / 0.05)] = UNKNOWN
    s = command(f, straight_path(), solid, state)
    assert s.reason == "looking at an unseen flank" and s.angular_radps > 0
    s = command(f, straight_path(), solid, np.full((160, 160), FREE, np.int8))
    assert s.reason.startswith("arc blocked")


def unknown_at(points: list[tuple[float, float]], yaw: float = 0.0,
               at: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """A seen-free 8 m grid (5 cm cells, origin -4, -4) with the cells holding the
    robot-frame ``points`` (the robot at ``at``, heading ``yaw``) unknown."""
    state = np.full((160, 160), FREE, np.int8)
    c, s = math.cos(yaw), math.sin(yaw)
    for x, y in points:
        wx, wy = at[0] + c * x - s * y, at[1] + s * x + c * y
        state[int((wy + 4) / 0.05), int((wx + 4) / 0.05)] = UNKNOWN
    return state


def look(f: PathFollower, state: np.ndarray, yaw: float = 0.0,
         at: tuple[float, float] = (0.0, 0.0)) -> Steer:
    """One command of ``f`` at ``at`` heading ``yaw``, the path straight on along it, a
    blind scan (every ray NaN: nothing counts as in view)."""
    n = 61
    half = math.radians(30.0)
    blind = Scan(-half, 2 * half / (n - 1), 0.05, 5.0, np.full(n, np.nan, np.float32))
    path = straight_path(yaw) + np.array(at)
    return f.command(Pose2D(at[0], at[1], yaw), path, np.zeros((0, 2)), state, (-4.0, -4.0),
                     0.05, radius_m=0.25, clear_m=0.30, sweep_margin_m=0.08,
                     max_linear_mps=0.3, max_angular_radps=1.0, scan=blind)


# unknown ground beside the flanks, 0.33-0.42 m from the centre: swept in the first 0.2 m
LEFT = [(0.25, 0.22), (0.3, 0.22), (0.35, 0.22)]
RIGHT = [(0.25, -0.22), (0.3, -0.22), (0.35, -0.22)]


def test_a_look_keeps_its_side_until_that_side_is_seen() -> None:
    """Unknown ground on both flanks of a robot that has not moved: turning toward their
    mean bearing flipped the side every few degrees and the robot shook on the spot for
    20 s (corridor 709, doorway 701 of the 700-749 table). The side is kept while any
    unknown cell is on it (open ground counts here: ``look_near_m`` 0)."""
    f = PathFollower(FollowParams(look_near_m=0.0))
    s = look(f, unknown_at(RIGHT + LEFT[:1]))          # more on the right: look right
    assert s.linear_mps == 0.0 and s.angular_radps == pytest.approx(-1.0)
    s = look(f, unknown_at(RIGHT[:1] + LEFT), -0.1)     # now more on the left: still right
    assert s.linear_mps == 0.0 and s.angular_radps == pytest.approx(-1.0)
    assert f.look_side == -1
    s = look(f, unknown_at(LEFT, -0.2), -0.2)           # the right seen: the left now
    assert s.linear_mps == 0.0 and s.angular_radps == pytest.approx(1.0)
    s = look(f, unknown_at([], -0.2), -0.2)             # both seen: drive
    assert s.linear_mps == pytest.approx(0.3) and f.look_side == 0
    # without the kept side the second frame would have turned left
    assert PathFollower(FollowParams(look_near_m=0.0)).unseen_bearing(
        Pose2D(0.0, 0.0, -0.1), unknown_at(RIGHT[:1] + LEFT), (-4.0, -4.0), 0.05,
        0.3, 0.0, 0.25) > 0


def test_a_look_that_turned_look_max_deg_gives_up_until_the_robot_has_moved() -> None:
    f = PathFollower(FollowParams(look_max_deg=30.0, look_again_m=0.1, look_near_m=0.0))
    yaws = [0.0, 0.2, 0.4]                    # 0.4 rad = 23 degrees turned: still looking
    for yaw in yaws:
        s = look(f, unknown_at(LEFT, yaw), yaw)
        assert s.linear_mps == 0.0 and s.angular_radps > 0
    s = look(f, unknown_at(LEFT, 0.6), 0.6)    # 34 degrees: given up, it drives
    assert s.linear_mps == pytest.approx(0.3) and f.looks_given_up == 1
    s = look(f, unknown_at(LEFT, 0.6, (0.05, 0.0)), 0.6, at=(0.05, 0.0))   # 5 cm on: not yet
    assert s.linear_mps == pytest.approx(0.3)
    s = look(f, unknown_at(LEFT, 0.6, (0.12, 0.0)), 0.6, at=(0.12, 0.0))   # 12 cm: again
    assert s.linear_mps == 0.0 and s.angular_radps > 0


def test_walled_in_the_follower_heads_for_the_reachable_cell_nearest_its_goal() -> None:
    """No goal cell reachable (the ways out seen closed, in the 700-749 table's corridors by
    one false point in the mouth): the path leads to the reachable cell nearest the ring
    along the start heading, so the robot drives on and sees the closure from nearer;
    before, there was no path and VFH+ steered."""
    planner = FootprintPlanner(FootprintParams(follow=FollowParams()))
    g = planner.grid
    g.recentre(Pose2D())
    cell = g.params.cell_m
    xs = g.origin[0] + (np.arange(g.params.cells) + 0.5) * cell
    gx, gy = np.meshgrid(xs, xs)
    r = np.hypot(gx, gy)
    g.mark(gx[r < 1.45], gy[r < 1.45], -g.params.limit)                 # seen free inside
    ring = (r >= 1.45) & (r < 1.6)
    g.mark(gx[ring], gy[ring], g.params.limit)                           # walled all round
    planner.step(None, Pose2D(0.0, 0.3, math.radians(30.0)), 0.0)
    assert planner.follower is not None and planner.path is not None
    end = planner.path[-1]
    # the cell nearest the ring, along the start heading (30 degrees left), at the wall
    assert math.hypot(end[0], end[1]) > 0.9
    assert abs(math.degrees(math.atan2(end[1], end[0])) - 30.0) < 15.0
    f = PathFollower()
    reach = np.zeros((80, 80), bool)
    reach[30:50, 30:50] = True                                            # 2 m square
    seeds = f.nearest_seeds(Pose2D(), reach, CELL, ORIGIN)
    rows, cols = np.nonzero(np.isfinite(seeds))
    assert len(rows) == 1 and cols[0] == 49 and rows[0] in (39, 40)       # ahead, centred


def test_with_look_near_m_only_unknown_ground_near_a_seen_obstacle_is_looked_at() -> None:
    """Unknown ground beside the flank in the open (the crescent beside a robot that has
    just started or turned in place, never in the 60 degree view) is not looked at with
    ``look_near_m``; the same ground within ``look_near_m`` of a seen obstacle (the unseen
    flank of a face: a box corner) is. Looking at open ground turned the robot from side
    to side before every corridor mouth of the 700-749 table it missed."""
    f = PathFollower(FollowParams(look_near_m=0.5))
    open_ground = unknown_at(LEFT)
    s = look(f, open_ground)
    assert s.linear_mps == pytest.approx(0.3) and s.reason == ""
    beside_a_box = open_ground.copy()
    beside_a_box[int((0.6 + 4) / 0.05), int((0.3 + 4) / 0.05)] = OCCUPIED   # 0.38 m off
    s = look(f, beside_a_box)
    assert s.linear_mps == 0.0 and s.angular_radps > 0
    far_box = open_ground.copy()
    far_box[int((1.0 + 4) / 0.05), int((0.3 + 4) / 0.05)] = OCCUPIED       # 0.78 m off
    assert look(PathFollower(FollowParams(look_near_m=0.5)), far_box).linear_mps > 0
    # without it (0) every unknown cell swept counts
    assert look(PathFollower(FollowParams(look_near_m=0.0)), open_ground).linear_mps == 0.0
