"""The footprint planner: scans and odometry in, a velocity command out, each frame.

1. The scan goes into the :class:`~stereonav.common.planning.grid.OccupancyGrid` (memory
   that decays; unknown is not free).
2. A search on a coarse copy of the grid (:func:`~stereonav.common.planning.search.
   cost_to_go`; occupied cells grown by the robot's radius plus ``margin_m`` are walls,
   unknown cells cost ``unknown_cost`` times a seen-free one, cells near obstacles up to
   ``inflation_cost`` more) gives the cost to go to the goal -- a point (``goal``,
   odometry frame) or, without one, the start heading -- and the direction to the
   farthest point of the way a straight line reaches with the disc plus margin clear
   (``sight_target``; else, or none in sight, the way's direction ``lookahead_m`` ahead):
   the way out of a dead end, and through a door.
3. In sight, that direction is the heading; otherwise VFH+
   (:class:`~stereonav.common.planning.vfh.VfhPlus`) picks the heading nearest it among
   the free valleys of the remembered obstacle points.
4. The command: turn in place while the heading is more than ``turn_in_place_deg`` off;
   otherwise drive at up to ``max_linear_mps``, slowed as the seen-free distance ahead
   (disc plus margin clear of occupied cells, centre line through seen-free cells) falls
   from ``slow_m`` to ``stop_m``, and slower still until the arc it drives for
   ``arc_horizon_s`` keeps the disc plus margin plus up to ``sweep_margin_m`` (growing with
   the turn rate to its full value at 0.5 rad/s: the scan's ranges of a round obstacle
   seen obliquely run long by a cell or two) clear of every
   remembered point and of the
   unseen cells within ``shadow_m`` of one (the flank behind the face the camera saw,
   where a passing disc scrapes what the 60 degree view never showed); back up
   only when the disc is already too close and the space behind was seen free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from stereonav.common.planning.errors import PlanningError
from stereonav.common.planning.follow import FollowParams, PathFollower
from stereonav.common.planning.geometry import (
    Pose2D,
    ScanLike,
    point_along,
    to_frame,
    wrap,
)
from stereonav.common.planning.grid import FREE, OCCUPIED, UNKNOWN, GridParams, OccupancyGrid
from stereonav.common.planning.monitor import sweep_gap
from stereonav.common.planning.search import (
    clearance,
    coarse_walls,
    cost_to_go,
    descend,
    dilate,
    farthest_in_sight,
    inflation,
)
from stereonav.common.planning.vfh import VfhParams, VfhPlus

__all__ = ["Command", "FootprintParams", "FootprintPlanner"]


@dataclass(frozen=True)
class FootprintParams:
    radius_m: float = 0.25
    margin_m: float = 0.05
    max_linear_mps: float = 0.3
    backward_mps: float = 0.1
    max_angular_radps: float = 1.0
    turn_gain: float = 1.5
    turn_in_place_deg: float = 35.0
    slow_m: float = 0.9
    stop_m: float = 0.15
    back_m: float = 0.3
    lookahead_m: float = 0.8
    path_m: float = 3.0
    path_hysteresis: float = 0.0
    centre_walls: bool = True
    sight_target: bool = True
    sight_clear_m: float = 0.05
    sight_along: bool = False
    sight_solid: bool = True
    margin_cost: float = 10.0
    follow_margin_cost: float = math.inf
    beyond_unknown: bool = True
    path_tolerance_m: float = 0.35
    unstick: bool = False
    enclosed_goal: bool = False
    ahead_goal: bool = True
    vfh_max_deg: float = 180.0
    blocked_s: float = 1.6
    stall_s: float = 5.0
    stall_m: float = 0.1
    stall_memory_s: float = 8.0
    arc_horizon_s: float = 1.5
    shadow_m: float = 0.25
    sweep_margin_m: float = 0.08
    unknown_cost: float = 3.0
    turn_cost: float = 0.0
    ring_deg: float = 5.0
    inflation_m: float = 0.6
    inflation_cost: float = 2.0
    coarse: int = 2
    goal: tuple[float, float] | None = None
    goal_tolerance_m: float = 0.2
    grid: GridParams = field(default_factory=GridParams)
    vfh: VfhParams = field(default_factory=VfhParams)
    #: opt-in: follow the search's path (pure pursuit, commitment, the far goal; follow.py)
    follow: FollowParams | None = None
    #: VFH+ mode: look before the flank passes (the follower's rule, its parameters)
    look: bool = True
    #: ... counting only unknown cells within this of an occupied one (the unseen flank
    #: or corner of an obstacle whose face was seen); 0: every unknown cell. The rest of
    #: the look's numbers are FollowParams' (look_m, view_half_deg, view_range_m)
    look_near_m: float = 0.6

    def __post_init__(self) -> None:
        for name in ("radius_m", "max_linear_mps", "max_angular_radps", "turn_gain",
                     "slow_m", "lookahead_m", "unknown_cost", "goal_tolerance_m",
                     "blocked_s", "stall_s", "stall_memory_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise PlanningError(f"planner {name} must be > 0, got {value}")
        for name in ("margin_m", "backward_mps", "stop_m", "back_m", "shadow_m",
                     "sweep_margin_m", "inflation_m", "inflation_cost", "look_near_m",
                     "path_m", "path_hysteresis", "sight_clear_m",
                     "path_tolerance_m", "stall_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise PlanningError(f"planner {name} must be >= 0, got {value}")
        for name in ("margin_cost", "follow_margin_cost"):   # inf allowed
            if not getattr(self, name) > 0:
                raise PlanningError(f"planner {name} must be > 0, got {getattr(self, name)}")
        if not self.stop_m < self.slow_m:
            raise PlanningError("planner: stop_m must be below slow_m")
        if not 0 < self.turn_in_place_deg <= 180:
            raise PlanningError("planner turn_in_place_deg must be in (0, 180]")
        if not 0 < self.vfh_max_deg <= 180:
            raise PlanningError("planner vfh_max_deg must be in (0, 180]")
        if self.coarse < 1 or self.grid.cells % self.coarse:
            raise PlanningError("planner coarse must divide the grid's cells")
        if self.goal is not None and not all(math.isfinite(v) for v in self.goal):
            raise PlanningError(f"--goal must be finite, got {self.goal}")


@dataclass(frozen=True)
class Command:
    """What the planner asks: velocities (REP 103), the heading it chose (robot frame,
    radians CCW; None when boxed in), an action name for older readers and why."""

    linear_mps: float
    angular_radps: float
    heading_rad: float | None
    action: str
    reason: str = ""

    @property
    def angle_deg(self) -> float:
        """The chosen heading in stereonav's convention (negative = left), within +-90."""
        if self.heading_rad is None:
            return 0.0
        return float(max(-90.0, min(90.0, -math.degrees(self.heading_rad))))


class FootprintPlanner:
    def __init__(self, params: FootprintParams = FootprintParams()) -> None:
        self.params = params
        self.grid = OccupancyGrid(params.grid)
        self.vfh = VfhPlus(params.vfh)
        self.goal_heading: float | None = None
        self.previous_odom: float | None = None
        self.last_target: float | None = None
        #: the target is a point of the search's way a straight line reaches with the
        #: disc plus margin clear (``sight_target``): then it is the heading, not VFH+'s
        self.in_sight = False
        #: the path the target was taken from (odometry-frame points, robot end first):
        #: kept while it stays open and not clearly dearer than the best one (hysteresis)
        self.path: np.ndarray | None = None
        self.path_kept = 0
        #: where the robot got stuck following its path (odometry x, y, until when):
        #: the search treats those places as walls for ``stall_memory_s``
        self.stalls: list[tuple[float, float, float]] = []
        self._since: tuple[float, float, float] | None = None
        self._blocked_since: float | None = None
        self.now_s = 0.0
        self._vfh_yaw: float | None = None
        #: the search's target point (odometry x, y), None when there is no path
        self.target_point: tuple[float, float] | None = None
        self.ring_used = False
        self._solid_pts = np.zeros((0, 2))
        self.follower = None if params.follow is None else PathFollower(params.follow)
        # VFH+ mode's look before the flank passes: the follower's rule
        self._looker = PathFollower(replace(params.follow or FollowParams(),
                                            look_near_m=params.look_near_m))

    # ------------------------------------------------------------------ pieces
    def _robot_cell(self, pose: Pose2D) -> tuple[int, int]:
        row, col = self.grid.cell_of(pose.x, pose.y)
        return int(row), int(col)

    def _seeds(self, pose: Pose2D, shape: tuple[int, int], cell: float,
               origin: tuple[float, float]) -> np.ndarray:
        h, w = shape
        xs = origin[0] + (np.arange(w) + 0.5) * cell
        ys = origin[1] + (np.arange(h) + 0.5) * cell
        gx, gy = np.meshgrid(xs, ys)
        border = np.zeros(shape, bool)
        border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
        seeds = np.full(shape, np.inf)
        goal = self.params.goal
        if goal is not None:
            col = math.floor((goal[0] - origin[0]) / cell)
            row = math.floor((goal[1] - origin[1]) / cell)
            if 0 <= row < h and 0 <= col < w:
                seeds[row, col] = 0.0
                return seeds
            seeds[border] = (np.hypot(gx - goal[0], gy - goal[1]) / cell)[border]
            return seeds
        heading = self.goal_heading if self.goal_heading is not None else pose.yaw
        proj = (gx * math.cos(heading) + gy * math.sin(heading)) / cell
        if self.params.ahead_goal:
            # only the border ahead of the robot along the heading: with the way ahead
            # walled (a room's far wall seen), the border behind would lead it home
            here = (pose.x * math.cos(heading) + pose.y * math.sin(heading)) / cell
            border &= proj >= here
        beyond = proj.max() - proj
        if self.params.beyond_unknown:
            # the rest of the way, beyond the grid, is ground never seen: charged as
            # unknown cells are, or a way out to the grid's side through the unseen
            # (beyond a room's side walls) cost no more than one through a door ahead
            beyond = beyond * self.params.unknown_cost
        seeds[border] = beyond[border]
        return seeds

    def _target(self, pose: Pose2D, state: np.ndarray) -> float:
        """The search's direction (robot frame) toward the goal, or straight to it."""
        p = self.params
        self.in_sight = False
        g = self.grid.params
        k = p.coarse
        n = g.cells // k
        occ = state == OCCUPIED
        # a coarse cell is a wall when the disc plus margin centred on it (where the path
        # puts the robot) reaches an occupied cell: narrow doors stay open
        if p.centre_walls:
            blocked_c = coarse_walls(occ, (p.radius_m + p.margin_m) / g.cell_m, k)
            touching_c = coarse_walls(occ, p.radius_m / g.cell_m, k)
        else:
            walls = dilate(occ, (p.radius_m + p.margin_m) / g.cell_m)
            touching = dilate(occ, p.radius_m / g.cell_m)
            blocked_c = np.asarray(walls.reshape(n, k, n, k).any(axis=(1, 3)))
            touching_c = np.asarray(touching.reshape(n, k, n, k).any(axis=(1, 3)))
        unknown_c = (state == UNKNOWN).reshape(n, k, n, k).all(axis=(1, 3))
        cost = np.where(unknown_c, p.unknown_cost, 1.0)
        if p.inflation_cost > 0 and p.inflation_m > p.radius_m + p.margin_m:
            # dearer near obstacles, falling to nothing at ``inflation_m``: the way
            # keeps off corners and goes through the middle of a door
            cost = cost + p.inflation_cost * inflation(
                occ, k, (p.radius_m + p.margin_m) / g.cell_m, p.inflation_m / g.cell_m)
        band = p.margin_cost if self.follower is None else p.follow_margin_cost
        if math.isfinite(band):
            # within the margin but clear of the disc: dear, not a wall (a jamb's edge
            # spread by the stereo into a door closed it for the search). Not for the
            # follower by default: its pursuit passes 3 cm from what it sees, and through
            # the gaps the band opened the monitor held it (random 101)
            cost = np.where(touching_c, np.inf, np.where(blocked_c, cost + band, cost))
        else:
            cost = np.where(blocked_c, np.inf, cost)
        cell = g.cell_m * k
        if self.stalls:
            xs = self.grid.origin[0] + (np.arange(n) + 0.5) * cell
            ys = self.grid.origin[1] + (np.arange(n) + 0.5) * cell
            for sx, sy, _ in self.stalls:
                near_stall = (xs[None, :] - sx) ** 2 + (ys[:, None] - sy) ** 2 < p.radius_m ** 2
                cost[near_stall] = np.inf
        r0, c0 = self._robot_cell(pose)
        r0, c0 = r0 // k, c0 // k
        # the robot may already be inside the margin: let it leave through cells it fits
        near = math.ceil((p.radius_m + p.margin_m) / (g.cell_m * k))
        rs, cs = slice(max(0, r0 - near), r0 + near + 1), slice(max(0, c0 - near), c0 + near + 1)
        local = cost[rs, cs]
        local[~np.isfinite(local) & ~touching_c[rs, cs]] = 4.0
        if self.follower is not None and p.goal is None:
            # the follower's own goal (any way goal_m from the start); a --goal is the
            # search's, as without the follower
            seeds = self.follower.seeds(pose, (n, n), cell, self.grid.origin,
                                        self.goal_heading)
        else:
            seeds = self._seeds(pose, (n, n), g.cell_m * k, self.grid.origin)
        dist = cost_to_go(cost, seeds)
        if self.follower is not None:
            if 0 <= r0 < n and 0 <= c0 < n and not np.isfinite(dist[r0, c0]):
                # no goal reachable: the reachable cell nearest to one (with --goal, the
                # nearest to it), so the robot drives on and sees the closure from nearer
                if p.goal is None:
                    start = np.full(cost.shape, np.inf)
                    start[r0, c0] = 0.0
                    reach = np.isfinite(cost_to_go(cost, start))
                    dist = cost_to_go(cost, self.follower.nearest_seeds(
                        pose, reach, cell, self.grid.origin))
                else:
                    dist = self._enclosed(pose, cost, (r0, c0), cell)
            self.path = self.follower.choose(pose, cost, dist, cell, self.grid.origin)
            return self._goal_direction(pose) if self.path is None else 0.0
        if (p.enclosed_goal or p.ahead_goal) and 0 <= r0 < n and 0 <= c0 < n \
                and not np.isfinite(dist[r0, c0]):
            dist = self._enclosed(pose, cost, (r0, c0), cell)
        steps = max(1, round(p.lookahead_m / cell))
        if p.turn_cost > 0 and 0 <= r0 < n and 0 <= c0 < n:
            ring = self._ring_target(pose, cost, dist, cell)
            if ring is not None:
                return ring
        if p.path_hysteresis <= 0:
            if not p.sight_target:
                # the target is the cell ``steps`` down the slope, each frame
                cells = descend(dist, (r0, c0), steps)
                self.path = self._centres(cells, cell) if len(cells) > 1 else None
                if len(cells) < 2:
                    return self._goal_direction(pose)
            else:
                # the farthest cell of the way down the slope (up to ``path_m``) that a
                # straight line reaches with the disc plus margin clear
                # (search.farthest_in_sight); none in sight: the cell ``steps`` on
                cells = descend(dist, (r0, c0), max(steps, round(p.path_m / cell)))
                if len(cells) < 2:
                    self.path = None
                    return self._goal_direction(pose)
                here = ((pose.y - self.grid.origin[1]) / cell,
                        (pose.x - self.grid.origin[0]) / cell)
                fine = dilate(occ, (p.radius_m + p.margin_m) / g.cell_m)
                if p.sight_solid:
                    # as far as the arc check looks ahead (the top speed for
                    # ``arc_horizon_s``), the line must clear what it judges the drive by:
                    # the seen points and their unseen flanks (``solid_state``), or the
                    # robot heads where it then may not drive (leaving a door, beside the
                    # far side of a jamb it never saw). Farther on, the plain points: the
                    # unseen cells inside a door ahead are not yet a flank to pass
                    fine = fine | self._near_flanks(pose, state)
                seen = farthest_in_sight(cost, dist, here, cells, walls=fine, k=k,
                                         along=p.sight_along)
                if p.sight_clear_m > 0 and seen:
                    seen = self._clear_sight(pose, occ, cost, dist, here, cells, fine, seen)
                self.in_sight = seen > 0
                cells = cells[:seen + 1] if seen else cells[:steps + 1]
                self.path = self._centres(cells, cell)
            x = self.grid.origin[0] + (cells[-1][1] + 0.5) * cell
            y = self.grid.origin[1] + (cells[-1][0] + 0.5) * cell
            self.target_point = (float(x), float(y))
            return float(wrap(math.atan2(y - pose.y, x - pose.x) - pose.yaw))
        best = descend(dist, (r0, c0), max(steps, round(p.path_m / cell)))
        if len(best) < 2:
            self.path = None
            return self._goal_direction(pose)
        path = self._centres(best, cell)
        kept = self._kept_path(pose, cost, dist, cell, float(dist[r0, c0]))
        if kept is not None:
            path = kept
            self.path_kept += 1
        self.path = path
        end = point_along(path, np.array([pose.x, pose.y]), p.lookahead_m)
        self.target_point = (float(end[0]), float(end[1]))
        return float(wrap(math.atan2(end[1] - pose.y, end[0] - pose.x) - pose.yaw))

    def _near_flanks(self, pose: Pose2D, state: np.ndarray) -> np.ndarray:
        """The fine cells within the disc plus margin (and half a cell) of a seen point or
        its unseen flank (``solid_state``), kept only within the arc check's reach of the
        robot (the top speed times ``arc_horizon_s``, plus the disc plus margin)."""
        p = self.params
        g = self.grid.params
        # half a cell more: the mask is judged at cell centres, the arc at the points
        # themselves (a line 0.28 m off a point passed the 0.30 m mask, the arc refused)
        solid = dilate(self.solid_state(state) == OCCUPIED,
                       (p.radius_m + p.margin_m) / g.cell_m + 0.5)
        reach = p.max_linear_mps * p.arc_horizon_s + p.radius_m + p.margin_m
        n = g.cells
        xs = self.grid.origin[0] + (np.arange(n) + 0.5) * g.cell_m
        ys = self.grid.origin[1] + (np.arange(n) + 0.5) * g.cell_m
        near = (xs[None, :] - pose.x) ** 2 + (ys[:, None] - pose.y) ** 2 <= reach * reach
        return solid & near

    def _clear_sight(self, pose: Pose2D, occ: np.ndarray, cost: np.ndarray, dist: np.ndarray,
                     here: tuple[float, float], cells: list[tuple[int, int]],
                     fine: np.ndarray, seen: int) -> int:
        """The farthest cell of the way in a straight line's sight that keeps
        ``sight_clear_m`` more than the disc plus margin from every obstacle (or, inside
        that already, the robot's own clearance: the line may not close in), when it lies
        at least ``lookahead_m`` away; else ``seen`` (the plain line of sight). A line
        grazing a jamb corner at the bare margin led the robot into a door's mouth off its
        axis, where the arc check (up to ``sweep_margin_m`` more) refused the entry."""
        p = self.params
        g = self.grid.params
        k = p.coarse
        rows, cols = np.nonzero(occ)
        if rows.size == 0:
            return seen
        ox = self.grid.origin[0] + (cols + 0.5) * g.cell_m
        oy = self.grid.origin[1] + (rows + 0.5) * g.cell_m
        own = float(np.min(np.hypot(ox - pose.x, oy - pose.y))) / g.cell_m
        plain = (p.radius_m + p.margin_m) / g.cell_m
        need = min(plain + p.sight_clear_m / g.cell_m, max(plain, own))
        strict = farthest_in_sight(cost, dist, here, cells, walls=fine, k=k,
                                   clear=clearance(occ), need=need, along=p.sight_along)
        if not strict:
            return seen
        cell = g.cell_m * k
        r, c = cells[strict]
        x = self.grid.origin[0] + (c + 0.5) * cell
        y = self.grid.origin[1] + (r + 0.5) * cell
        return strict if math.hypot(x - pose.x, y - pose.y) >= p.lookahead_m else seen

    def _ring_target(self, pose: Pose2D, cost: np.ndarray, dist: np.ndarray,
                     cell: float) -> float | None:
        """The direction (robot frame) to the point ``lookahead_m`` away, on a straight line
        the search's walls leave open, that minimises the cost of the straight stretch plus
        the cost to go from its end plus ``turn_cost`` cells per radian of turn from the
        current heading (turning in place costs time as driving does: the way round an
        obstacle the robot already faces wins unless the other is clearly cheaper); None
        when no such line exists."""
        p = self.params
        n = cost.shape[0]
        angles = np.radians(np.arange(-180.0, 180.0, p.ring_deg))
        m = max(2, math.ceil(p.lookahead_m / (0.5 * cell)))
        t = (np.arange(1, m + 1) / m) * p.lookahead_m
        world = pose.yaw + angles
        xs = pose.x + np.cos(world)[:, None] * t[None, :]
        ys = pose.y + np.sin(world)[:, None] * t[None, :]
        cols = np.floor((xs - self.grid.origin[0]) / cell).astype(np.int64)
        rows = np.floor((ys - self.grid.origin[1]) / cell).astype(np.int64)
        inside = ((rows >= 0) & (rows < n) & (cols >= 0) & (cols < n)).all(axis=1)
        rows = np.clip(rows, 0, n - 1)
        cols = np.clip(cols, 0, n - 1)
        own = cost[rows, cols]
        step_cells = p.lookahead_m / m / cell
        stretch = own.sum(axis=1) * step_cells
        end = dist[rows[:, -1], cols[:, -1]]
        score = stretch + end + p.turn_cost * np.abs(angles)
        ok = inside & np.isfinite(score)
        clear = p.radius_m + p.margin_m
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        for k in np.argsort(np.where(ok, score, np.inf), kind="stable"):
            if not ok[k]:
                return None
            dx, dy = xs[k, -1] - pose.x, ys[k, -1] - pose.y
            end = np.array([c * dx + s * dy, -s * dx + c * dy])
            # the straight drive keeps the disc plus margin off what was seen and off its
            # unseen flank (the walls near the robot are relaxed so it can leave them)
            if _segment_gap(self._solid_pts, end) >= clear:
                break
        else:
            return None
        k = int(k)
        self.target_point = (float(xs[k, -1]), float(ys[k, -1]))
        self.ring_used = True
        return float(angles[k])

    def _stall_check(self, pose: Pose2D, cmd: Command) -> None:
        """Stuck where the search sees a way: the arc check or the free distance has held
        the robot for ``blocked_s`` (every command a blocked one), or it moved less than
        ``stall_m`` in ``stall_s``. The place half a metre along the path is then a wall
        to the search for ``stall_memory_s`` and the path is dropped: it takes another."""
        p = self.params
        t = self.now_s
        self.stalls = [s for s in self.stalls if s[2] > t]
        stuck = False
        if cmd.reason.startswith(("arc blocked", "blocked ahead", "boxed in")):
            if self._blocked_since is None:
                self._blocked_since = t
            stuck = t - self._blocked_since >= p.blocked_s
        else:
            self._blocked_since = None
        if self._since is None or math.hypot(pose.x - self._since[0],
                                             pose.y - self._since[1]) > p.stall_m:
            self._since = (pose.x, pose.y, t)
        elif t - self._since[2] >= p.stall_s:
            stuck = True
        if not stuck or self.path is None or not p.unstick:
            return
        mark = point_along(self.path, np.array([pose.x, pose.y]), 0.5)
        self.stalls.append((float(mark[0]), float(mark[1]), t + p.stall_memory_s))
        self.path = None
        self._since = (pose.x, pose.y, t)
        self._blocked_since = None

    def _centres(self, cells: list[tuple[int, int]], cell: float) -> np.ndarray:
        rc = np.array(cells, np.float64)
        return np.stack([self.grid.origin[0] + (rc[:, 1] + 0.5) * cell,
                         self.grid.origin[1] + (rc[:, 0] + 0.5) * cell], axis=1)

    def _enclosed(self, pose: Pose2D, cost: np.ndarray, start: tuple[int, int],
                  cell: float) -> np.ndarray:
        """No way to the grid's edge (walls seen all round, a room): the cost to go to the
        reachable cell nearest the goal, or furthest along the start heading, instead."""
        n = cost.shape[0]
        here = np.full(cost.shape, np.inf)
        here[start] = 0.0
        reach = np.isfinite(cost_to_go(cost, here))
        xs = self.grid.origin[0] + (np.arange(n) + 0.5) * cell
        ys = self.grid.origin[1] + (np.arange(n) + 0.5) * cell
        gx, gy = np.meshgrid(xs, ys)
        goal = self.params.goal
        if goal is not None:
            score = -np.hypot(gx - goal[0], gy - goal[1])
        else:
            heading = self.goal_heading if self.goal_heading is not None else pose.yaw
            # farthest along the heading; of cells as far, the nearest to the robot (not
            # the first in the raster: a wall's face ahead is reached straight on)
            score = gx * math.cos(heading) + gy * math.sin(heading) \
                - 1e-3 * np.hypot(gx - pose.x, gy - pose.y)
        score = np.where(reach, score, -np.inf)
        seeds = np.full(cost.shape, np.inf)
        seeds[np.unravel_index(int(np.argmax(score)), score.shape)] = 0.0
        return cost_to_go(cost, seeds)

    def _kept_path(self, pose: Pose2D, cost: np.ndarray, dist: np.ndarray, cell: float,
                   best_cost: float) -> np.ndarray | None:
        """The previous path from the point nearest the robot on, extended down the new
        cost to ``path_m``, if it is still open (no blocked cell on it), the robot is within
        ``path_tolerance_m`` of it and it costs at most ``path_hysteresis`` more than the
        best path now: the side of an obstacle the robot committed to is kept until the
        other is clearly better or this one closes."""
        p = self.params
        prev = self.path
        if prev is None or not math.isfinite(best_cost):
            return None
        here = np.array([pose.x, pose.y])
        gaps = np.hypot(prev[:, 0] - here[0], prev[:, 1] - here[1])
        near = int(np.argmin(gaps))
        if gaps[near] > p.path_tolerance_m or near == len(prev) - 1:
            return None
        rest = np.vstack([here, prev[near + 1:]])
        # every stretch of it sampled at half a cell: no blocked cell on the way
        seg = np.diff(rest, axis=0)
        length = np.hypot(seg[:, 0], seg[:, 1])
        counts = np.maximum(1, np.ceil(length / (0.5 * cell))).astype(int)
        t = np.concatenate([np.arange(m) / m for m in counts])
        i = np.repeat(np.arange(len(seg)), counts)
        samples = rest[i] + seg[i] * t[:, None]
        cols = np.floor((samples[:, 0] - self.grid.origin[0]) / cell).astype(int)
        rows = np.floor((samples[:, 1] - self.grid.origin[1]) / cell).astype(int)
        n = cost.shape[0]
        if np.any((rows < 0) | (rows >= n) | (cols < 0) | (cols >= n)):
            return None
        own = cost[rows, cols]
        if not np.all(np.isfinite(own)):
            return None
        end = np.floor((rest[-1] - self.grid.origin) / cell).astype(int)
        last = (int(end[1]), int(end[0]))
        if not (0 <= last[0] < n and 0 <= last[1] < n) or not np.isfinite(dist[last]):
            return None
        # the cost as the search counts it: length in cells times the cost left behind
        paid = float(np.sum(own * np.repeat(length / counts, counts)) / cell)
        if paid + float(dist[last]) > best_cost * (1.0 + p.path_hysteresis):
            return None
        more = round(p.path_m / cell) - (len(rest) - 1)
        if more > 0:
            tail = descend(dist, last, more)
            if len(tail) > 1:
                rest = np.vstack([rest, self._centres(tail[1:], cell)])
        return rest

    def _goal_direction(self, pose: Pose2D) -> float:
        goal = self.params.goal
        if goal is not None:
            return float(wrap(math.atan2(goal[1] - pose.y, goal[0] - pose.x) - pose.yaw))
        heading = self.goal_heading if self.goal_heading is not None else pose.yaw
        return float(wrap(heading - pose.yaw))

    def free_distance(self, pose: Pose2D, state: np.ndarray, direction: float,
                      reach_m: float) -> float:
        """How far the disc (radius + margin) can go along ``direction`` (robot frame)
        without touching an occupied cell, its centre line on seen-free cells."""
        p = self.params
        g = self.grid.params
        n = g.cells
        occ = state == OCCUPIED
        rr, cc = np.nonzero(occ)
        ox = self.grid.origin[0] + (cc + 0.5) * g.cell_m
        oy = self.grid.origin[1] + (rr + 0.5) * g.cell_m
        heading = pose.yaw + direction
        ux, uy = math.cos(heading), math.sin(heading)
        step = g.cell_m
        clear = p.radius_m + p.margin_m
        for i in range(1, int(reach_m / step) + 1):
            d = i * step
            x, y = pose.x + d * ux, pose.y + d * uy
            if ox.size and np.min((ox - x) ** 2 + (oy - y) ** 2) < clear * clear:
                return d - step
            if d > p.radius_m:               # the centre line ahead of the disc's front
                fx, fy = pose.x + (d + p.radius_m) * ux, pose.y + (d + p.radius_m) * uy
                r, c = self.grid.cell_of(fx, fy)
                if 0 <= r < n and 0 <= c < n and state[r, c] == UNKNOWN \
                        and d + p.radius_m < g.free_range_m:
                    return d - step
        return reach_m

    def _behind_free(self, pose: Pose2D, state: np.ndarray) -> bool:
        p = self.params
        g = self.grid.params
        n = g.cells
        ux, uy = -math.cos(pose.yaw), -math.sin(pose.yaw)
        if self.free_distance(Pose2D(pose.x, pose.y, pose.yaw), state, math.pi,
                              p.back_m) < p.back_m:
            return False
        for d in np.arange(g.cell_m, p.back_m + p.radius_m, g.cell_m):
            r, c = self.grid.cell_of(pose.x + d * ux, pose.y + d * uy)
            if not (0 <= r < n and 0 <= c < n) or state[r, c] != FREE:
                return False
        return True

    def _points(self, state: np.ndarray, pose: Pose2D) -> np.ndarray:
        """Robot-frame centres of the cells ``state`` marks OCCUPIED."""
        g = self.grid.params
        rows, cols = np.nonzero(state == OCCUPIED)
        if rows.size == 0:
            return np.zeros((0, 2))
        pts = np.stack([self.grid.origin[0] + (cols + 0.5) * g.cell_m,
                        self.grid.origin[1] + (rows + 0.5) * g.cell_m], axis=1)
        return to_frame(pts, pose)

    def _drift_of(self, solid: np.ndarray, pose: Pose2D, state: np.ndarray,
                  within_m: float = 1.5) -> np.ndarray:
        """Per robot-frame point of ``solid`` within ``within_m`` (what the arc check can
        reach; ``state`` the grid's), the odometry's expected error since it was seen
        (:meth:`OccupancyGrid.drift_m`): an occupied cell's own; an unseen flank's, that
        of the nearest occupied cell. Farther points: 0."""
        grow = np.zeros(len(solid))
        g = self.grid
        if solid.size == 0 or g.params.drift_m_per_m == 0:
            return grow
        near = np.nonzero(np.hypot(solid[:, 0], solid[:, 1]) <= within_m)[0]
        if near.size == 0:
            return grow
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        wx = pose.x + c * solid[near, 0] - s * solid[near, 1]
        wy = pose.y + s * solid[near, 0] + c * solid[near, 1]
        rows, cols = g.cell_of(wx, wy)
        drift = g.drift_m()
        occ = state == OCCUPIED
        own = occ[rows, cols]
        grow[near[own]] = drift[rows[own], cols[own]]
        if (~own).any():
            # the flank behind a seen face drifts with the face: the nearest occupied
            # cell's (within the shadow's reach of the flank's cell)
            fr, fc = rows[~own], cols[~own]
            reach = math.ceil(self.params.shadow_m / g.params.cell_m) + 1
            r0, c0 = max(0, int(fr.min()) - reach), max(0, int(fc.min()) - reach)
            box = occ[r0:int(fr.max()) + reach + 1, c0:int(fc.max()) + reach + 1]
            orows, ocols = np.nonzero(box)
            if orows.size:
                orows, ocols = orows + r0, ocols + c0
                d2 = (orows[:, None] - fr[None, :]) ** 2 + (ocols[:, None] - fc[None, :]) ** 2
                nearest = np.argmin(d2, axis=0)
                grow[near[~own]] = drift[orows[nearest], ocols[nearest]]
        return grow

    def solid_state(self, state: np.ndarray | None = None) -> np.ndarray:
        """The grid's state (or ``state``, not changed) with the unseen cells next to an
        obstacle counted as obstacle: the camera saw a face, the flank behind it (in its
        shadow, unknown) is where a passing disc would scrape it."""
        state = self.grid.state() if state is None else state.copy()
        p = self.params
        occ = state == OCCUPIED
        if p.shadow_m > 0 and occ.any():
            grown = dilate(occ, p.shadow_m / self.grid.params.cell_m)
            state[grown & (state == UNKNOWN)] = OCCUPIED
        return state

    # ------------------------------------------------------------------ the step
    def step(self, scan: ScanLike | None, pose: Pose2D, stamp_s: float, *,
             mount_x_m: float = 0.0, mount_y_m: float = 0.0) -> Command:
        """One frame: take the scan (None: no new one) taken at ``pose``; the command."""
        self.now_s = stamp_s
        cmd = self._step(scan, pose, stamp_s, mount_x_m, mount_y_m)
        self._stall_check(pose, cmd)
        return cmd

    def _step(self, scan: ScanLike | None, pose: Pose2D, stamp_s: float, mount_x_m: float,
              mount_y_m: float) -> Command:
        p = self.params
        if self.goal_heading is None:
            self.goal_heading = pose.yaw
        if scan is not None:
            self.grid.update(scan, pose, stamp_s, mount_x_m=mount_x_m, mount_y_m=mount_y_m)
        else:
            self.grid.recentre(pose)
        if p.goal is not None and math.hypot(p.goal[0] - pose.x,
                                             p.goal[1] - pose.y) < p.goal_tolerance_m:
            return Command(0.0, 0.0, 0.0, "stop", "goal reached")
        state = self.grid.state()
        solid_state = self.solid_state(state)
        self.target_point = None
        self.ring_used = False
        pts = self._points(state, pose)
        solid = self._points(solid_state, pose)
        self._solid_pts = solid
        grow = self._drift_of(solid, pose, state)
        target = self._target(pose, state)
        self.last_target = target
        if self.follower is not None and self.path is not None:
            s = self.follower.command(
                pose, self.path, solid, state, self.grid.origin, self.grid.params.cell_m,
                radius_m=p.radius_m, clear_m=p.radius_m + p.margin_m,
                sweep_margin_m=p.sweep_margin_m, max_linear_mps=p.max_linear_mps,
                max_angular_radps=p.max_angular_radps, scan=scan)
            self.last_target = s.heading_rad
            action = ("forward" if s.linear_mps > 0 and abs(s.angular_radps) < 0.15
                      else "left" if s.angular_radps > 0 else "right")
            return Command(s.linear_mps, s.angular_radps, s.heading_rad, action, s.reason)
        previous = None if self.previous_odom is None else float(wrap(self.previous_odom
                                                                      - pose.yaw))
        turned = 0.0 if self._vfh_yaw is None else float(wrap(pose.yaw - self._vfh_yaw))
        self._vfh_yaw = pose.yaw
        heading = self.vfh.choose(pts, target, 0.0, previous, turned=turned)
        if self.ring_used:
            # the ring's line is open in the search's walls and clear of the seen points
            # and their flanks: steer along it (VFH+'s 2 m valleys close in clutter)
            heading = target
        elif self.in_sight or (heading is not None and self.target_point is not None
                               and abs(wrap(heading - target)) > math.radians(p.vfh_max_deg)):
            # the search's way is in a straight line's sight with the disc plus margin
            # clear, or VFH+'s valley lies more than ``vfh_max_deg`` off it (turning there,
            # the robot turned back as soon as the way came back in sight): head there.
            # VFH+'s sectors close a 0.8 m door from 1 m off (a jamb cell's enlargement,
            # or what lies within 2 m beyond the door, blocks them)
            heading = target
        ahead = self.free_distance(pose, state, 0.0, p.slow_m)
        if heading is None:
            self.previous_odom = None
            if ahead < p.stop_m and self._behind_free(pose, state):
                return Command(-p.backward_mps, 0.0, None, "backward", "boxed in: backing")
            turn = math.copysign(p.max_angular_radps, target)
            return Command(0.0, turn, None, "left" if turn > 0 else "right",
                           "boxed in: turning")
        self.previous_odom = pose.yaw + heading
        angular = max(-p.max_angular_radps, min(p.max_angular_radps, p.turn_gain * heading))
        if abs(heading) > math.radians(p.turn_in_place_deg):
            angular = math.copysign(p.max_angular_radps, heading)
            return Command(0.0, angular, heading, "left" if heading > 0 else "right",
                           "turning in place")
        if ahead <= p.stop_m:
            if ahead < p.stop_m * 0.5 and self._behind_free(pose, state):
                return Command(-p.backward_mps, 0.0, heading, "backward", "too close: backing")
            if abs(heading) < math.radians(5.0):
                # the way ahead is not clear though the heading is free: look around
                angular = math.copysign(p.max_angular_radps * 0.5, target or 1.0)
            return Command(0.0, angular, heading, "left" if angular > 0 else "right",
                           "blocked ahead: turning")
        scale = min(1.0, (ahead - p.stop_m) / (p.slow_m - p.stop_m))
        linear = p.max_linear_mps * scale * max(0.0, math.cos(heading))
        # the arc actually driven must clear the remembered points too (a turn while
        # moving swings the disc toward what is beside it): slow until it does
        # the extra margin grows with the turn: a straight pass along a corridor wall
        # keeps the plain margin, a turn toward an obstacle's flank the full extra
        extra = p.sweep_margin_m * min(1.0, abs(angular) / 0.5)
        while linear > 0.02 and sweep_gap(solid, linear, angular, max(
                linear * p.arc_horizon_s, 0.1), grow) < p.radius_m + p.margin_m + extra:
            linear *= 0.5
        if linear <= 0.02:
            linear = 0.0
        if p.look and linear > 0:
            unseen = self._looker.unseen_bearing(pose, state, self.grid.origin,
                                                 self.grid.params.cell_m, linear, angular,
                                                 p.radius_m, scan)
            if unseen is not None:
                turn = math.copysign(p.max_angular_radps, unseen)
                return Command(0.0, turn, heading, "left" if turn > 0 else "right",
                               "looking before the flank passes")
        action = ("forward" if abs(heading) < math.radians(8.0)
                  else "left" if heading > 0 else "right")
        return Command(linear, angular, heading, action, "")



def _segment_gap(pts: np.ndarray, end: np.ndarray) -> float:
    """Smallest distance from the robot-frame points the straight drive from the origin to
    ``end`` approaches (as :func:`sweep_gap`: what it moves away from does not count) to
    that segment; inf when there is none."""
    if pts.size == 0:
        return math.inf
    length2 = float(end @ end)
    if length2 <= 0.0:
        return math.inf
    t = np.clip(pts @ end / length2, 0.0, 1.0)
    d = np.hypot(pts[:, 0] - t * end[0], pts[:, 1] - t * end[1])
    closing = d < np.hypot(pts[:, 0], pts[:, 1]) - 1e-3
    return float(d[closing].min()) if closing.any() else math.inf
