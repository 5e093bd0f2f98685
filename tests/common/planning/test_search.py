"""The search's coarse grid and narrow passages: a 0.8 m door for the 0.25 m disc plus its
0.05 m margin leaves 0.2 m for the disc's centre, two to four 5 cm cells; the search runs
on 10 cm cells, and must see the door wherever its jambs fall on the grid."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereonav.common.perception.scan import Scan
from stereonav.common.planning import (
    FootprintParams,
    FootprintPlanner,
    GridParams,
    OccupancyGrid,
    PlanningError,
    Pose2D,
)
from stereonav.common.planning.grid import OCCUPIED, UNKNOWN
from stereonav.common.planning.search import (
    clearance,
    coarse_walls,
    cost_to_go,
    descend,
    farthest_in_sight,
)
from tests.support.maps import known_map


def door_scan(pose: Pose2D, wall_x: float, door_y: float, width: float, *,
              thick: float = 0.2, rays: int = 320, range_max_m: float = 3.0) -> Scan:
    """A 60 degree scan (one ray per column of a 320 px camera) from ``pose`` of a wall
    across x = ``wall_x`` (``thick`` deep) with a door ``width`` wide centred on
    ``door_y``: the rays hit the wall's face or a jamb's side, or pass through the door
    (+inf)."""
    half = math.radians(30.0)
    inc = 2 * half / (rays - 1)
    ranges = np.full(rays, np.inf)
    lo, hi = door_y - width / 2, door_y + width / 2
    for i in range(rays):
        a = pose.yaw - half + inc * i
        c, s = math.cos(a), math.sin(a)
        best = math.inf
        if c > 1e-9:
            t = (wall_x - pose.x) / c
            if t > 0 and not lo < pose.y + t * s < hi:
                best = t
        if abs(s) > 1e-9:
            for jamb in (lo, hi):
                t = (jamb - pose.y) / s
                if t > 0 and wall_x <= pose.x + t * c <= wall_x + thick:
                    best = min(best, t)
        if best <= range_max_m:
            ranges[i] = best
    return Scan(-half, inc, 0.2, range_max_m, ranges.astype(np.float32))


#: the narrow-passage options (section 1 of docs/planner.md)
NARROW = FootprintParams(centre_walls=True, sight_target=True, inflation_cost=2.0)


def looked_around(wall_x: float, door_y: float, width: float = 0.8,
                  params: FootprintParams = NARROW) -> FootprintPlanner:
    """A planner at the origin that turned its head from -60 to +60 degrees in front of
    the wall (13 scans), then looked ahead again."""
    planner = FootprintPlanner(params)
    for k, deg in enumerate([*range(-60, 61, 10), 0]):
        pose = Pose2D(0.0, 0.0, math.radians(deg))
        planner.grid.update(door_scan(pose, wall_x, door_y, width), pose, 0.2 * k)
    return planner


def _brute(mask: np.ndarray, radius: float, k: int) -> np.ndarray:
    rows, cols = np.nonzero(mask)
    n, m = mask.shape[0] // k, mask.shape[1] // k
    out = np.zeros((n, m), bool)
    for i in range(n):
        for j in range(m):
            y, x = (i + 0.5) * k, (j + 0.5) * k        # the coarse centre, in fine cells
            out[i, j] = bool(rows.size) and bool(
                np.min((rows + 0.5 - y) ** 2 + (cols + 0.5 - x) ** 2) <= radius * radius)
    return out


def test_coarse_walls_are_the_coarse_centres_within_the_radius_of_an_occupied_centre() -> None:
    rng = np.random.default_rng(11)
    for trial in range(120):
        k = int(rng.integers(1, 5))
        mask = rng.random((10 * k, 12 * k)) < 0.03
        mask[0, 0] = True                                   # at the edge
        radius = float(rng.choice([1.0, 2.5, 0.3 / 0.05, 0.25 / 0.05, 6.0, 4.2]))
        assert np.array_equal(coarse_walls(mask, radius, k), _brute(mask, radius, k)), (
            trial, k, radius)
    assert not coarse_walls(np.zeros((8, 8), bool), 3.0, 2).any()
    with pytest.raises(ValueError):
        coarse_walls(np.zeros((9, 8), bool), 3.0, 2)


def _search_path(planner: FootprintPlanner) -> np.ndarray:
    """The search's way from the robot toward +x (the planner's walls and costs: the
    disc plus margin, unknown 3 times dearer), as odometry points."""
    p, g = planner.params, planner.grid
    k = p.coarse
    n = g.params.cells // k
    state = g.state()
    blocked = coarse_walls(state == OCCUPIED, (p.radius_m + p.margin_m) / g.params.cell_m, k)
    unknown = (state == UNKNOWN).reshape(n, k, n, k).all(axis=(1, 3))
    cost = np.where(blocked, np.inf, np.where(unknown, p.unknown_cost, 1.0))
    seeds = np.full((n, n), np.inf)
    seeds[:, -1] = 0.0                                      # the border ahead
    row, col = g.cell_of(0.0, 0.0)
    cells = descend(cost_to_go(cost, seeds), (int(row) // k, int(col) // k), 4 * n)
    cell = g.params.cell_m * k
    return np.array([(g.origin[0] + (c + 0.5) * cell, g.origin[1] + (r + 0.5) * cell)
                     for r, c in cells])


@pytest.mark.parametrize("wall_x", [1.5, 2.0, 2.5])
@pytest.mark.parametrize("door_y", [0.0, 0.5, 1.0, -1.5])
def test_the_search_goes_through_a_door_0_8_m_wide_wherever_its_jambs_fall(
        wall_x: float, door_y: float) -> None:
    """Shifted by 0-4 cm (every place the jambs can fall on the 5 cm grid), the door is a
    way for the search, and the best one: the path crosses the wall in the door, between
    the jambs with the disc's radius to spare."""
    for shift in (0.0, 0.01, 0.02, 0.03, 0.04):
        y = door_y + shift
        path = _search_path(looked_around(wall_x, y))
        assert len(path) > 1, shift
        beyond = np.nonzero(path[:, 0] > wall_x + 0.1)[0]
        assert beyond.size, shift                           # it got past the wall
        crossing = path[beyond[0]]
        assert abs(crossing[1] - y) <= 0.4 - 0.25 + 0.05, (shift, crossing)


@pytest.mark.parametrize("wall_x", [1.5, 2.0, 2.5])
def test_the_planner_heads_for_a_door_to_the_side(wall_x: float) -> None:
    """A door 0.5-1.5 m to the left or right of the way ahead: the planner's target points
    at the door's approach (0.5 m before the wall, within 0.3 m of the door's axis: the
    way then goes through it square), whatever the grid phase. Read 0.8 m down the
    8-neighbour path the target pointed up to 28 degrees off, at the wall beside it."""
    for door_y in (0.5, 1.0, 1.5, -1.0, -1.5):
        for shift in (0.0, 0.01, 0.02, 0.03, 0.04):
            y = door_y + shift
            planner = looked_around(wall_x, y)
            planner.step(None, Pose2D(), 3.0)
            assert planner.last_target is not None
            at = (wall_x - 0.5) * math.tan(planner.last_target)
            assert abs(at - y) < 0.3, (door_y, shift, math.degrees(planner.last_target))


def test_a_far_hit_needs_a_second_frame_with_confirm_beyond() -> None:
    """``GridParams(confirm_beyond_m=2)``: a ray's hit beyond 2 m adds half the evidence
    (one stereo mismatch seen through a door does not close it for 20 s), a second frame
    makes it occupied; nearer, one frame does, as without the option."""
    grid = OccupancyGrid(GridParams(confirm_beyond_m=2.0))
    ranges = np.array([1.5, 2.8], np.float32)
    scan = Scan(0.0, math.radians(20.0), 0.2, 3.0, ranges)
    grid.update(scan, Pose2D(), 0.0)
    near = grid.cell_of(1.5, 0.0)
    far = grid.cell_of(2.8 * math.cos(math.radians(20.0)), 2.8 * math.sin(math.radians(20.0)))
    assert grid.state()[near] == OCCUPIED and grid.state()[far] == UNKNOWN
    grid.update(scan, Pose2D(), 0.2)
    assert grid.state()[far] == OCCUPIED
    plain = OccupancyGrid(GridParams())
    plain.update(scan, Pose2D(), 0.0)
    assert plain.state()[far] == OCCUPIED
    with pytest.raises(PlanningError):
        GridParams(confirm_beyond_m=0.0)


def _row_way(cost: np.ndarray, row: int, first: int, last: int) -> tuple[np.ndarray, list]:
    """The cost to go to column ``last`` along ``row`` and the way down it from ``first``."""
    seeds = np.full(cost.shape, np.inf)
    seeds[row, last] = 0.0
    dist = cost_to_go(cost, seeds)
    cells = descend(dist, (row, first), last - first)
    assert cells == [(row, c) for c in range(first, last + 1)]
    return dist, cells


def test_the_line_of_sight_starts_at_the_robot_not_its_cell_centre() -> None:
    """A robot 0.4 cells behind its cell's centre on a straight way sees down it: the
    line from the robot is longer than the way counted from the centre, by the stretch
    robot -> centre, which the budget now includes (without it nothing was in sight and
    VFH+ turned the robot from a door it faced: doorway 109, 122)."""
    cost = np.ones((11, 20))
    dist, cells = _row_way(cost, 5, 2, 15)
    assert farthest_in_sight(cost, dist, (5.5, 2.1), cells) == len(cells) - 1
    # a way that bends is still not cut through a wall
    cost[4:7, 9] = np.inf
    cost[5, 9] = 1.0
    cost[5, 10] = np.inf
    seeds = np.full(cost.shape, np.inf)
    seeds[5, 15] = 0.0
    dist = cost_to_go(cost, seeds)
    cells = descend(dist, (5, 2), 30)
    seen = farthest_in_sight(cost, dist, (5.5, 2.1), cells)
    assert cells[seen][1] <= 9


def test_along_the_way_a_rising_cost_does_not_hide_the_way_ahead() -> None:
    """Toward a door the inflation rises cell by cell; ``dist`` charges each step the
    cell it leaves, the sampled line half of the one it ends in, so the straight line
    down a straight way cost more than the way and nothing was in sight. ``along``
    measures the way as the line is measured."""
    cost = np.ones((11, 20)) + 0.15 * np.arange(20)[None, :]
    dist, cells = _row_way(cost, 5, 2, 15)
    assert farthest_in_sight(cost, dist, (5.5, 2.5), cells) == 0
    assert farthest_in_sight(cost, dist, (5.5, 2.5), cells, along=True) == len(cells) - 1
    # a dear stretch (unknown) the line would cross to cut a corner is still refused
    cost = np.ones((11, 20))
    cost[3:5, 3:12] = 3.0
    seeds = np.full(cost.shape, np.inf)
    seeds[2, 12] = 0.0
    dist = cost_to_go(cost, seeds)
    cells = descend(dist, (5, 2), 30)
    seen = farthest_in_sight(cost, dist, (5.5, 2.5), cells, along=True)
    assert cells[seen] != (2, 12)


def test_the_clear_line_of_sight_keeps_its_clearance() -> None:
    """``clear``/``need``: a line passing within ``need`` cells of an obstacle is not in
    sight, a parallel one farther out is."""
    cost = np.ones((11, 20))
    dist, cells = _row_way(cost, 5, 2, 15)
    occ = np.zeros((22, 40), bool)                         # the fine grid, k = 2
    occ[16, 20] = True                                     # 2.5 fine cells beside the way
    clear = clearance(occ)
    assert clear[11, 20] == pytest.approx(5.0)
    plain = farthest_in_sight(cost, dist, (5.5, 2.5), cells, k=2)
    assert plain == len(cells) - 1
    assert farthest_in_sight(cost, dist, (5.5, 2.5), cells, k=2, clear=clear,
                             need=5.0) == len(cells) - 1
    held = farthest_in_sight(cost, dist, (5.5, 2.5), cells, k=2, clear=clear, need=6.0)
    assert cells[held][1] < 10


def test_leaving_a_door_the_line_of_sight_keeps_off_the_jamb_s_unseen_side() -> None:
    """Just through a door (its wall 0.2 m deep, the robot's centre 6 cm past it, 0.37 m
    above the lower jamb, facing 24 degrees down toward a goal down-right), the lower
    jamb's far side never seen: the straight line to the goal passes the seen jamb with
    the disc plus margin clear, but not its unseen flank, which the arc check counts as
    obstacle (doorway 716: the robot stood there for the last 6 s, heading 0, the arc
    refused). The line of sight judges the same obstacles as the arc check
    as far as the arc check looks ahead (``sight_solid``): the target is a point out of
    the door first, and the robot drives twice as fast (the arc halved once for the turn,
    not twice)."""
    jambs = [(-0.2, 0.0, -3.0, -0.4), (-0.2, 0.0, 0.43, 3.0)]
    unseen = [(0.0, 0.6, -1.5, -0.4)]
    pose = Pose2D(0.06, -0.03, math.radians(-24.0))
    runs = {}
    for solid in (False, True):
        planner = FootprintPlanner(FootprintParams(sight_solid=solid, goal=(2.0, -1.2)))
        known_map(planner, jambs, unseen)
        cmd = planner.step(None, pose, 0.0)
        assert planner.in_sight and planner.target_point is not None
        runs[solid] = (cmd, planner.target_point)
    (plain, plain_at), (solid_cmd, solid_at) = runs[False], runs[True]
    assert plain_at[0] > 1.5 and plain_at[1] < -1.0           # straight at the goal
    assert plain.linear_mps < 0.1                              # the arc check holds it back
    assert solid_at[0] < 1.0 and solid_at[1] > -0.4            # out of the door first
    assert solid_cmd.linear_mps > 0.14 and solid_cmd.linear_mps > 1.9 * plain.linear_mps


def _crossing(monkeypatch: pytest.MonkeyPatch, params: FootprintParams, wall_x: float,
              door_y: float, width: float) -> float:
    """Where (y) the search's way from the origin crosses a wall 0.2 m deep at
    ``wall_x`` (seen from y -2.5 to 2.5, the robot's side of it seen free from -2 to 2,
    everything else never seen) with a door ``width`` wide at ``door_y``."""
    import stereonav.common.planning.footprint as footprint

    kept: dict[str, np.ndarray] = {}
    plain = footprint.cost_to_go

    def keep(cost: np.ndarray, seeds: np.ndarray, **kw: int) -> np.ndarray:
        kept["dist"] = plain(cost, seeds, **kw)
        return kept["dist"]

    monkeypatch.setattr(footprint, "cost_to_go", keep)
    planner = FootprintPlanner(params)
    g = planner.grid
    g.recentre(Pose2D())
    g.logodds[:] = 0.0
    boxes = [(wall_x, wall_x + 0.2, -2.5, door_y - width / 2),
             (wall_x, wall_x + 0.2, door_y + width / 2, 2.5)]
    for (x0, x1, y0, y1), value in [((-0.5, wall_x, -2.0, 2.0), -g.params.limit)] + [
            (b, g.params.limit) for b in boxes]:
        xs, ys = np.meshgrid(np.arange(x0, x1, 0.05), np.arange(y0, y1, 0.05))
        g.mark(xs.ravel(), ys.ravel(), value)
    planner.goal_heading = 0.0
    planner.step(None, Pose2D(), 0.0)
    k = params.coarse
    cell = g.params.cell_m * k
    row, col = g.cell_of(0.0, 0.0)
    for r, c in descend(kept["dist"], (int(row) // k, int(col) // k), 400):
        if abs(g.origin[0] + (c + 0.5) * cell - (wall_x + 0.1)) < cell / 2:
            return float(g.origin[1] + (r + 0.5) * cell)
    return math.nan


def test_the_heading_s_border_beyond_the_grid_is_charged_as_unseen_ground(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A wall 1 m ahead, its door 0.8 m wide 1.5 m to the left, the wall seen 2.5 m either
    side: the border ahead seeds the cost to go with the distance still to go along the
    heading, at the seen-free rate, so a way out to the grid's side through the unseen,
    round the wall's end, cost no more than the door (doorway 740, 748: the robot
    turned from the door toward the arena's side walls it had not seen). Charged as
    unknown ground (``beyond_unknown``), the rest of the way makes the door the way."""
    plain = _crossing(monkeypatch, FootprintParams(beyond_unknown=False), 1.0, 1.5, 0.8)
    charged = _crossing(monkeypatch, FootprintParams(), 1.0, 1.5, 0.8)    # the default
    assert abs(plain - 1.5) > 1.0                       # round the wall's end
    assert abs(charged - 1.5) < 0.15                    # through the door


def test_with_a_margin_cost_a_door_narrowed_by_a_jamb_s_edge_stays_a_way(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A door that reads 0.55 m (0.8 m, one jamb's edge carried 0.25 m into it by the
    stereo): within the disc plus margin everywhere, it is a wall to the plain search;
    with ``margin_cost`` the cells clear of the disc itself are dear, not walls, and the
    way goes through it; a door narrower than the disc stays shut."""
    def params(cost: float) -> FootprintParams:       # the wall's ends not cheaper anyway
        return FootprintParams(margin_cost=cost, beyond_unknown=True)

    plain = _crossing(monkeypatch, params(math.inf), 1.5, 0.5, 0.55)
    dear = _crossing(monkeypatch, params(5.0), 1.5, 0.5, 0.55)
    shut = _crossing(monkeypatch, params(5.0), 1.5, 0.5, 0.45)
    assert abs(plain - 0.5) > 1.0
    assert abs(dear - 0.5) < 0.1
    assert abs(shut - 0.5) > 1.0
    for name in ("margin_cost", "follow_margin_cost"):
        with pytest.raises(PlanningError, match=name):
            FootprintParams(**{name: 0.0})
