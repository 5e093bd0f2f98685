"""Following the search's path through clutter (``FootprintParams(follow=FollowParams())``).

The footprint planner's default steers by VFH+ toward a point of the search's way: in a
16-obstacle arena VFH+'s valleys (a straight 2 m line clear by 0.3 m) close where the
search's curved way is open, and the robot turns in place between the two (section 4 of
docs/planner.md, "Dense worlds"). This module holds the other way to drive the same
search, used only when its parameters are given:

- **the goal** (:meth:`PathFollower.seeds`): without ``--goal``, every cell at least
  ``goal_m`` from where the robot started (and at least ``beyond_m`` further from it than
  the robot is now) is a goal, dearer by ``side_cost`` cells per unit of
  ``1 - cos`` of its bearing off the start heading: "get away from the start", any way
  round, the way ahead preferred;
- **commitment** (:meth:`PathFollower.choose`): the path followed is kept (from its point
  nearest the robot on, extended down the new cost) while it is open and costs no more
  than ``1 + switch_margin`` times the best one now: a newly seen obstacle does not flip
  the way round unless the other way is clearly cheaper or this one is closed;
- **pure pursuit** (:meth:`PathFollower.command`): the arc to the path's point
  ``lookahead_m`` on, at up to the top speed, slower on a tight curve (the turn rate
  capped) and halved until the arc driven for ``horizon_s`` keeps the disc plus margin
  (plus ``sweep_margin_m`` on a turn) off every seen point and its unseen flank; a turn in
  place only beyond ``turn_in_place_deg``;
- **look before the flank passes** (:meth:`PathFollower.unseen_bearing`): the disc swept
  along that arc must not cover cells never seen (unknown in the grid) that lie outside
  the camera's view now; when it does, the robot turns toward them first (a box corner
  35-80 degrees off the heading, never in the 60 degree view, was touched by the flank of
  a robot curving round it). Cells under the disc where it stands, and unknown cells the
  view covers now (occluded or blind: what occludes them is a seen point), do not count.

Pure numpy; the planner (:mod:`~stereonav.common.planning.footprint`) builds the cost
and the cost to go and calls in here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stereonav.common.planning.errors import PlanningError
from stereonav.common.planning.geometry import Pose2D, ScanLike, point_along, to_frame, wrap
from stereonav.common.planning.grid import OCCUPIED, UNKNOWN
from stereonav.common.planning.monitor import sweep_gap
from stereonav.common.planning.search import descend

__all__ = ["FollowParams", "PathFollower", "Steer"]


@dataclass(frozen=True)
class FollowParams:
    """The path follower's parameters (metres, seconds, radians per second, degrees;
    costs in cells of seen-free ground)."""

    goal_m: float = 3.5
    beyond_m: float = 0.5
    side_cost: float = 30.0
    switch_margin: float = 0.3
    lookahead_m: float = 0.6
    path_m: float = 3.0
    tolerance_m: float = 0.35
    turn_in_place_deg: float = 60.0
    max_curve_radps: float = 0.9
    horizon_s: float = 1.5
    min_check_m: float = 0.25
    touch_m: float = 0.03
    slow_mps: float = 0.08
    look: bool = True
    look_m: float = 0.6
    look_max_deg: float = 360.0
    look_again_m: float = 0.1
    look_near_m: float = 0.5
    view_half_deg: float = 28.0
    view_range_m: float = 2.0

    def __post_init__(self) -> None:
        for name in ("goal_m", "lookahead_m", "path_m", "max_curve_radps", "horizon_s",
                     "min_check_m", "touch_m", "slow_mps", "look_m", "view_half_deg",
                     "view_range_m", "look_max_deg", "look_again_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise PlanningError(f"follow {name} must be > 0, got {value}")
        for name in ("beyond_m", "side_cost", "switch_margin", "tolerance_m", "look_near_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise PlanningError(f"follow {name} must be >= 0, got {value}")
        if not 0 < self.turn_in_place_deg <= 180:
            raise PlanningError("follow turn_in_place_deg must be in (0, 180]")


@dataclass(frozen=True)
class Steer:
    """What the follower asks: velocities, the heading of its lookahead point (robot
    frame, radians CCW) and why (empty when simply following)."""

    linear_mps: float
    angular_radps: float
    heading_rad: float
    reason: str = ""


class PathFollower:
    """The state of following: where the robot started and the path it committed to."""

    def __init__(self, params: FollowParams = FollowParams()) -> None:
        self.params = params
        self.start: tuple[float, float, float] | None = None
        #: the path followed (odometry-frame points, the robot's end first) or None
        self.path: np.ndarray | None = None
        self.kept = 0
        self.switched = 0
        #: the side the robot is turning to look (+1 left, -1 right; 0: not looking),
        #: how far it has turned looking (radians) and its yaw at the last look
        self.look_side = 0
        self.look_turned = 0.0
        self._look_yaw: float | None = None
        #: where a look gave up (odometry x, y): no look until the robot is
        #: ``look_again_m`` from there
        self.look_gave_up: tuple[float, float] | None = None
        self.looks_given_up = 0

    # ---------------------------------------------------------------- the goal
    def seeds(self, pose: Pose2D, shape: tuple[int, int], cell: float,
              origin: tuple[float, float], heading: float | None = None) -> np.ndarray:
        """The search's goal cells and their start costs (inf: not a goal): every cell at
        least ``goal_m`` from the start and ``beyond_m`` further from it than the robot,
        ``side_cost`` cells dearer per unit of ``1 - cos`` of its bearing from the start
        off ``heading`` (the start heading; the robot's yaw when first called)."""
        p = self.params
        if self.start is None:
            self.start = (pose.x, pose.y, pose.yaw if heading is None else heading)
        sx, sy, yaw = self.start
        h, w = shape
        xs = origin[0] + (np.arange(w) + 0.5) * cell
        ys = origin[1] + (np.arange(h) + 0.5) * cell
        gx, gy = np.meshgrid(xs, ys)
        far = np.hypot(gx - sx, gy - sy)
        # a fixed ring until the robot is near it (a ring moving with the robot moved
        # the cheapest way round from frame to frame), then ``beyond_m`` past the robot
        # (continuous: a ring jumping out turned a robot 3 m out back)
        out = math.hypot(pose.x - sx, pose.y - sy)
        reach = max(p.goal_m, out + p.beyond_m)
        goal = far >= reach
        if not goal.any():                      # the grid is smaller than the ring
            goal = far >= far.max() - cell
        side = 1.0 - np.cos(np.arctan2(gy - sy, gx - sx) - yaw)
        return np.where(goal, p.side_cost * side, np.inf)

    def nearest_seeds(self, pose: Pose2D, reach: np.ndarray, cell: float,
                      origin: tuple[float, float]) -> np.ndarray:
        """No goal cell reachable (the ways out seen closed, often by a few false
        points far off): the goal is the one cell of ``reach`` (the cells the robot can
        reach) that is most like one, short of the ring by the least (in cells) plus the
        side cost, of those the nearest to the robot. Driving there it sees the closure
        from nearer; without it the follower left the search to VFH+."""
        p = self.params
        if self.start is None:
            self.start = (pose.x, pose.y, pose.yaw)
        sx, sy, yaw = self.start
        h, w = reach.shape
        xs = origin[0] + (np.arange(w) + 0.5) * cell
        ys = origin[1] + (np.arange(h) + 0.5) * cell
        gx, gy = np.meshgrid(xs, ys)
        far = np.hypot(gx - sx, gy - sy)
        out = math.hypot(pose.x - sx, pose.y - sy)
        short = np.maximum(0.0, max(p.goal_m, out + p.beyond_m) - far) / cell
        score = short + p.side_cost * (1.0 - np.cos(np.arctan2(gy - sy, gx - sx) - yaw)) \
            + 1e-3 * np.hypot(gx - pose.x, gy - pose.y) / cell
        score = np.where(reach, score, np.inf)
        seeds = np.full(reach.shape, np.inf)
        if np.isfinite(score).any():
            seeds[np.unravel_index(int(np.argmin(score)), score.shape)] = 0.0
        return seeds

    # ---------------------------------------------------------------- the path
    def choose(self, pose: Pose2D, cost: np.ndarray, dist: np.ndarray, cell: float,
               origin: tuple[float, float]) -> np.ndarray | None:
        """The path to follow (odometry-frame points, the robot's position first): the
        committed one while it is open, the robot within ``tolerance_m`` of it and it costs
        at most ``1 + switch_margin`` times the best path now; else the best path (down
        ``dist`` from the robot's cell, ``path_m`` long). None when no goal is reachable."""
        p = self.params
        n = cost.shape[0]
        r0 = math.floor((pose.y - origin[1]) / cell)
        c0 = math.floor((pose.x - origin[0]) / cell)
        steps = max(2, round(p.path_m / cell))
        cells = descend(dist, (r0, c0), steps)
        if len(cells) < 2:
            self.path = None
            return None
        here = np.array([[pose.x, pose.y]])
        best = _centres(cells[1:], cell, origin)        # the robot's own cell left out
        best_cost = _paid(np.vstack([here, best]), cost, dist, cell, origin)
        if best_cost is None:
            best_cost = float(dist[r0, c0])
        kept = self._kept(pose, cost, dist, cell, origin, n)
        #: (the committed path's cost or None when closed or left, the best one's)
        self.costs = (None if kept is None else kept[1], best_cost)
        if kept is not None:
            path, paid = kept
            if paid <= best_cost * (1.0 + p.switch_margin) + 1e-9:
                self.path = path
                self.kept += 1
                return np.vstack([here, path])
        if self.path is not None:
            self.switched += 1
        self.path = best
        return np.vstack([here, best])

    def _kept(self, pose: Pose2D, cost: np.ndarray, dist: np.ndarray, cell: float,
              origin: tuple[float, float], n: int) -> tuple[np.ndarray, float] | None:
        """The committed path from its point nearest the robot on, extended down ``dist``
        to ``path_m``, and what it costs as the search counts (cells on it times their
        cost, plus the cost to go from its end); None when it is closed or left."""
        p = self.params
        prev = self.path
        if prev is None or len(prev) < 2:
            return None
        here = np.array([pose.x, pose.y])
        # the robot's place along it: the stretch whose nearest point is nearest (the
        # last of equals), and the path on from that stretch's end; before its first
        # point (not yet on it), all of it
        a, b = prev[:-1], prev[1:]
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", here - a, ab)
                    / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
        gaps = np.hypot(*(a + t[:, None] * ab - here).T)
        near = len(gaps) - 1 - int(np.argmin(gaps[::-1]))
        if gaps[near] > p.tolerance_m:
            return None
        first = 0 if near == 0 and t[0] <= 0.0 else near + 1
        rest = np.vstack([here, prev[first:]])
        paid = _paid(rest, cost, dist, cell, origin)
        if paid is None:
            return None
        er = math.floor((rest[-1, 1] - origin[1]) / cell)
        ec = math.floor((rest[-1, 0] - origin[0]) / cell)
        more = round(p.path_m / cell) - (len(rest) - 1)
        if more > 0:
            tail = descend(dist, (er, ec), more)
            if len(tail) > 1:
                rest = np.vstack([rest, _centres(tail[1:], cell, origin)])
        return rest[1:], paid

    # ---------------------------------------------------------------- the command
    def command(self, pose: Pose2D, path: np.ndarray, solid: np.ndarray, state: np.ndarray,
                origin: tuple[float, float], cell_m: float, *, radius_m: float,
                clear_m: float, sweep_margin_m: float, max_linear_mps: float,
                max_angular_radps: float, scan: ScanLike | None = None) -> Steer:
        """Pure pursuit of ``path`` (odometry frame): ``solid`` the robot-frame points to
        keep ``clear_m`` (disc plus margin) from, ``state`` the fine grid (origin, cell)
        for the look-before-the-flank rule, ``scan`` this frame's (what the view covers
        now; None: the ``view_half_deg`` cone)."""
        p = self.params
        here = np.array([pose.x, pose.y])
        end = point_along(path, here, p.lookahead_m)
        local = to_frame(end[None, :], pose)[0]
        dist = float(math.hypot(local[0], local[1]))
        alpha = math.atan2(local[1], local[0]) if dist > 1e-6 else 0.0
        if abs(alpha) > math.radians(p.turn_in_place_deg):
            return Steer(0.0, math.copysign(max_angular_radps, alpha), alpha,
                         "turning in place")
        curvature = 2.0 * math.sin(alpha) / max(dist, 0.1)
        linear = max_linear_mps * max(0.0, math.cos(alpha)) ** 0.5
        if abs(curvature) > 1e-9:
            linear = min(linear, p.max_curve_radps / abs(curvature))
        extra = sweep_margin_m * min(1.0, abs(linear * curvature) / 0.5)
        # already inside the margin (a corner the pursuit cut): the arc may keep the
        # clearance it has, not lose more, and never come within ``touch_m`` of contact
        now = float(np.hypot(solid[:, 0], solid[:, 1]).min()) if solid.size else math.inf
        least = radius_m + p.touch_m
        while linear > 0.02:
            # the clearance asked falls with the speed: a gap that leaves the disc only
            # a few centimetres is passed slowly, not refused (the search goes through it)
            want = least + (clear_m + extra - least) * min(1.0, linear / max_linear_mps)
            need = max(least, min(want, now - 0.005))
            angular = linear * curvature
            reach = max(linear * p.horizon_s, p.min_check_m)
            if sweep_gap(solid, linear, angular, reach) >= need:
                break
            linear *= 0.5
        if linear <= 0.02:
            # the pursuit's arc does not clear what is beside it. When what is near is
            # only the unseen flank of a seen face (unknown cells counted as obstacle)
            # out of the view, turn to look at it: seen free, the gap opens (dense 115,
            # the gap between two boxes closed by the shadow of one seen obliquely)
            if self._may_look(pose):
                shadow = self._shadow_bearings(pose, solid, state, origin, cell_m,
                                               least + 0.05, scan)
                look = self._look(pose, shadow, alpha, max_angular_radps,
                                  "looking at an unseen flank")
                if look is not None:
                    return look
            # the slow arc that does clear and ends nearest the lookahead point; none:
            # turn toward the way
            self._stop_looking()
            arc = self._slow_arc(solid, local, least, now, max_angular_radps)
            if arc is None:
                return Steer(0.0, math.copysign(0.5 * max_angular_radps, alpha or 1.0),
                             alpha, "arc blocked: turning")
            return Steer(arc[0], arc[1], alpha, "arc blocked: slow arc")
        angular = max(-max_angular_radps, min(max_angular_radps, linear * curvature))
        if self._may_look(pose):
            unseen = self._unseen_bearings(pose, state, origin, cell_m, linear, angular,
                                           radius_m, scan)
            look = self._look(pose, unseen, alpha, max_angular_radps,
                              "looking before the flank passes")
            if look is not None:
                return look
        self._stop_looking()
        return Steer(float(linear), float(angular), alpha, "")

    # ---------------------------------------------------------------- the look
    def _may_look(self, pose: Pose2D) -> bool:
        """Whether the look rules apply: on, and not within ``look_again_m`` of where a
        look gave up."""
        if not self.params.look:
            return False
        if self.look_gave_up is not None:
            if math.hypot(pose.x - self.look_gave_up[0],
                          pose.y - self.look_gave_up[1]) < self.params.look_again_m:
                return False
            self.look_gave_up = None
        return True

    def _stop_looking(self) -> None:
        self.look_side = 0
        self.look_turned = 0.0
        self._look_yaw = None

    def _look(self, pose: Pose2D, bearings: np.ndarray | None, alpha: float,
              max_angular_radps: float, reason: str) -> Steer | None:
        """The turn in place toward the unseen cells at ``bearings`` (robot frame), or
        None (none; or the look gave up). The side is kept while any of them lies on it:
        turning toward the mean bearing of cells on both flanks (the ground beside a robot
        that has not moved yet) flipped its sign with every few degrees turned, and the
        robot shook on the spot for 20 s (corridor 709, doorway 701). A look that has
        turned ``look_max_deg`` without seeing them gives up until the robot has moved
        ``look_again_m``: what that does not show, looking does not."""
        if bearings is None or bearings.size == 0:
            self._stop_looking()
            return None
        p = self.params
        if self._look_yaw is not None:
            self.look_turned += abs(float(wrap(pose.yaw - self._look_yaw)))
        self._look_yaw = pose.yaw
        if self.look_turned > math.radians(p.look_max_deg):
            self._stop_looking()
            self.look_gave_up = (pose.x, pose.y)
            self.looks_given_up += 1
            return None
        if self.look_side == 0 or not np.any(np.sign(bearings) == self.look_side):
            mean = math.atan2(float(np.sin(bearings).mean()), float(np.cos(bearings).mean()))
            self.look_side = 1 if mean >= 0 else -1
        return Steer(0.0, self.look_side * max_angular_radps, alpha, reason)

    def _shadow_bearings(self, pose: Pose2D, solid: np.ndarray, state: np.ndarray,
                         origin: tuple[float, float], cell_m: float, within_m: float,
                         scan: ScanLike | None) -> np.ndarray | None:
        """The bearings (robot frame) of the points of ``solid`` within ``within_m``
        that are unknown cells (a seen face's unseen flank, not a seen point) outside
        the view (the ``view_half_deg`` cone; with ``scan``, not on a ray that saw
        something); None when there are none."""
        p = self.params
        if solid.size == 0:
            return None
        d = np.hypot(solid[:, 0], solid[:, 1])
        near = solid[d <= within_m]
        if near.size == 0:
            return None
        c, si = math.cos(pose.yaw), math.sin(pose.yaw)
        wx = pose.x + c * near[:, 0] - si * near[:, 1]
        wy = pose.y + si * near[:, 0] + c * near[:, 1]
        n = state.shape[0]
        col = np.floor((wx - origin[0]) / cell_m).astype(np.int64)
        row = np.floor((wy - origin[1]) / cell_m).astype(np.int64)
        inside = (row >= 0) & (row < n) & (col >= 0) & (col < n)
        unknown = np.zeros(len(near), bool)
        unknown[inside] = state[row[inside], col[inside]] == UNKNOWN
        bearing = np.arctan2(near[:, 1], near[:, 0])
        out = np.abs(bearing) > math.radians(p.view_half_deg)
        if scan is not None and len(scan.ranges_m) > 1:
            r = np.asarray(scan.ranges_m, dtype=np.float64)
            i = np.rint((bearing - scan.angle_min_rad) / scan.angle_increment_rad)
            ok = (i >= 0) & (i < len(r))
            out |= ~ok | np.isnan(r[np.clip(i, 0, len(r) - 1).astype(np.int64)])
        pick = unknown & out
        if not pick.any():
            return None
        return bearing[pick]

    def _slow_arc(self, solid: np.ndarray, local: np.ndarray, least: float, now: float,
                  max_angular_radps: float) -> tuple[float, float] | None:
        """(linear, angular) of the slow arc (``slow_mps``, curvatures up to
        ``max_angular_radps / slow_mps``) that keeps ``least`` (or the clearance ``now``,
        when less is left) off ``solid`` for ``min_check_m`` and ends nearest ``local``
        (the robot-frame lookahead point); None when none does."""
        p = self.params
        v = p.slow_mps
        need = max(least, min(least, now - 0.005)) if now < least else least
        best: tuple[float, float] | None = None
        best_d = math.inf
        for w in np.linspace(-max_angular_radps, max_angular_radps, 21):
            if sweep_gap(solid, v, float(w), p.min_check_m) < need:
                continue
            k = float(w) / v
            s = p.min_check_m
            ex, ey = (s, 0.0) if abs(k) < 1e-9 else (math.sin(k * s) / k,
                                                      (1.0 - math.cos(k * s)) / k)
            d = math.hypot(local[0] - ex, local[1] - ey)
            if d < best_d:
                best, best_d = (v, float(w)), d
        return best

    def unseen_bearing(self, pose: Pose2D, state: np.ndarray, origin: tuple[float, float],
                       cell_m: float, linear: float, angular: float, radius_m: float,
                       scan: ScanLike | None = None) -> float | None:
        """The mean bearing (robot frame) of the unknown cells the disc would cover
        driving (linear, angular) for ``look_m`` that lie outside the camera's view now
        (``view_half_deg`` either side, within ``view_range_m``, and with ``scan`` on one
        of its rays that saw something at or beyond the cell) and outside the disc where
        it stands; None when there are none."""
        b = self._unseen_bearings(pose, state, origin, cell_m, linear, angular, radius_m,
                                  scan)
        if b is None:
            return None
        return float(math.atan2(np.sin(b).mean(), np.cos(b).mean()))

    def _unseen_bearings(self, pose: Pose2D, state: np.ndarray, origin: tuple[float, float],
                         cell_m: float, linear: float, angular: float, radius_m: float,
                         scan: ScanLike | None = None) -> np.ndarray | None:
        """The bearings of the cells :meth:`unseen_bearing` averages; None: none."""
        p = self.params
        n = state.shape[0]
        steps = max(2, math.ceil(p.look_m / 0.05) + 1)
        s = np.linspace(0.0, p.look_m, steps)
        k = angular / linear if linear > 0 else 0.0
        if abs(k) < 1e-9:
            ax, ay = s, np.zeros_like(s)
        else:
            ax, ay = np.sin(k * s) / k, (1.0 - np.cos(k * s)) / k
        # the robot-frame cells near the arc: a box around it, on the fine grid
        span = radius_m + cell_m
        c, si = math.cos(pose.yaw), math.sin(pose.yaw)
        lo_x, hi_x = float(ax.min()) - span, float(ax.max()) + span
        lo_y, hi_y = float(ay.min()) - span, float(ay.max()) + span
        gx, gy = np.meshgrid(np.arange(lo_x, hi_x + cell_m, cell_m),
                             np.arange(lo_y, hi_y + cell_m, cell_m))
        gx, gy = gx.ravel(), gy.ravel()
        d2 = (gx[:, None] - ax[None, :]) ** 2 + (gy[:, None] - ay[None, :]) ** 2
        swept = d2.min(axis=1) <= radius_m ** 2
        own = gx ** 2 + gy ** 2 <= (radius_m + cell_m) ** 2
        bearing = np.arctan2(gy, gx)
        rng = np.hypot(gx, gy)
        in_view = (np.abs(bearing) <= math.radians(p.view_half_deg)) & (rng <= p.view_range_m)
        if scan is not None and len(scan.ranges_m) > 1:
            # in view: on a ray of this frame's scan that saw something (not NaN: the
            # stereo's blind left border, a textureless face) at or beyond the cell
            r = np.asarray(scan.ranges_m, dtype=np.float64)
            i = np.rint((bearing - scan.angle_min_rad) / scan.angle_increment_rad)
            ok = (i >= 0) & (i < len(r))
            ray = r[np.clip(i, 0, len(r) - 1).astype(np.int64)]
            in_view &= ok & ~np.isnan(ray) & (ray >= rng - cell_m)
        cand = swept & ~own & ~in_view
        if not cand.any():
            return None
        wx = pose.x + c * gx[cand] - si * gy[cand]
        wy = pose.y + si * gx[cand] + c * gy[cand]
        col = np.floor((wx - origin[0]) / cell_m).astype(np.int64)
        row = np.floor((wy - origin[1]) / cell_m).astype(np.int64)
        inside = (row >= 0) & (row < n) & (col >= 0) & (col < n)
        unknown = np.zeros(row.shape, bool)
        unknown[inside] = state[row[inside], col[inside]] == UNKNOWN
        if unknown.any() and p.look_near_m > 0:
            # only unknown ground near a seen obstacle (the unseen flank of a face)
            orow, ocol = np.nonzero(state == OCCUPIED)
            if orow.size == 0:
                return None
            ox = origin[0] + (ocol + 0.5) * cell_m
            oy = origin[1] + (orow + 0.5) * cell_m
            ux, uy = wx[unknown], wy[unknown]
            d2 = (ux[:, None] - ox[None, :]) ** 2 + (uy[:, None] - oy[None, :]) ** 2
            near = np.zeros_like(unknown)
            near[np.flatnonzero(unknown)] = d2.min(axis=1) <= p.look_near_m ** 2
            unknown &= near
        if not unknown.any():
            return None
        return bearing[cand][unknown]


def _paid(rest: np.ndarray, cost: np.ndarray, dist: np.ndarray, cell: float,
          origin: tuple[float, float]) -> float | None:
    """What the polyline ``rest`` (odometry frame, the robot's position first) costs as
    the search counts (its length in cells times the cost of the cells it crosses,
    sampled every half cell, plus the cost to go from its end); None when it crosses a
    wall beyond the robot's own cell or leaves the grid. The committed path and the best
    one are both judged so: the same sampling, no bias for the one or the other."""
    n = cost.shape[0]
    here = rest[0]
    seg = np.diff(rest, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    counts = np.maximum(1, np.ceil(length / (0.5 * cell))).astype(int)
    t = np.concatenate([(np.arange(m) + 0.5) / m for m in counts])
    i = np.repeat(np.arange(len(seg)), counts)
    samples = rest[i] + seg[i] * t[:, None]
    cols = np.floor((samples[:, 0] - origin[0]) / cell).astype(int)
    rows = np.floor((samples[:, 1] - origin[1]) / cell).astype(int)
    if np.any((rows < 0) | (rows >= n) | (cols < 0) | (cols >= n)):
        return None
    own = cost[rows, cols]
    # the robot may stand inside the margin (walls where it is): judge from a cell on
    walk = np.hypot(samples[:, 0] - here[0], samples[:, 1] - here[1]) > cell
    if not np.all(np.isfinite(own[walk])):
        return None
    own = np.where(np.isfinite(own), own, 4.0)
    er = math.floor((rest[-1, 1] - origin[1]) / cell)
    ec = math.floor((rest[-1, 0] - origin[0]) / cell)
    if not (0 <= er < n and 0 <= ec < n) or not math.isfinite(float(dist[er, ec])):
        return None
    return float(np.sum(own * np.repeat(length / counts, counts)) / cell) + float(dist[er, ec])


def _centres(cells: list[tuple[int, int]], cell: float, origin: tuple[float, float]
             ) -> np.ndarray:
    rc = np.array(cells, np.float64)
    return np.stack([origin[0] + (rc[:, 1] + 0.5) * cell,
                     origin[1] + (rc[:, 0] + 0.5) * cell], axis=1)

