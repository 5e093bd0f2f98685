"""VFH+ heading choice (Ulrich and Borenstein, "VFH+: Reliable Obstacle Avoidance for Fast
Mobile Robots", ICRA 1998), for a disc robot that can turn in place.

1. Primary polar histogram: every obstacle point within ``window_m`` adds
   ``a - b d^2`` (VFH+'s magnitude with certainty 1) to each sector within its
   enlargement angle ``asin((radius + safety) / d)`` (the robot's radius plus a safety
   distance, VFH+'s r_r+s); points closer than that block every sector toward them
   within 90 degrees.
2. Binary histogram with hysteresis: a sector is blocked above ``tau_high``, free below
   ``tau_low`` and keeps its previous state in between (no flicker).
3. No masked histogram: the robot turns in place, so every free sector is reachable.
4. Candidate valleys: runs of free sectors; a narrow one (<= ``s_max`` sectors) offers
   its middle, a wide one its two sides ``s_max / 2`` in from the edges and the target
   if it lies within.
5. Cost ``mu_goal * d(c, target) + mu_heading * d(c, heading) + mu_previous *
   d(c, previous)`` (sector differences), VFH+'s 5 / 2 / 2 for a goal-oriented robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stereonav.common.planning.errors import PlanningError

__all__ = ["VfhParams", "VfhPlus"]


@dataclass(frozen=True)
class VfhParams:
    sector_deg: float = 5.0
    window_m: float = 2.0
    radius_m: float = 0.25
    safety_m: float = 0.05
    tau_low: float = 0.8
    tau_high: float = 1.6
    s_max: int = 16
    mu_goal: float = 5.0
    mu_heading: float = 2.0
    mu_previous: float = 2.0
    turn_states: bool = False

    def __post_init__(self) -> None:
        if not 0.5 <= self.sector_deg <= 45 or 360 % self.sector_deg > 1e-9:
            raise PlanningError(f"vfh sector_deg must divide 360 (0.5..45), got {self.sector_deg}")
        for name in ("window_m", "radius_m"):
            if not getattr(self, name) > 0:
                raise PlanningError(f"vfh {name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.tau_low <= self.tau_high:
            raise PlanningError("vfh: need 0 <= tau_low <= tau_high")
        if self.s_max < 1:
            raise PlanningError(f"vfh s_max must be >= 1, got {self.s_max}")

    @property
    def sectors(self) -> int:
        return round(360.0 / self.sector_deg)


class VfhPlus:
    """Keeps the binary histogram and the previous choice between calls."""

    def __init__(self, params: VfhParams = VfhParams()) -> None:
        self.params = params
        self.blocked = np.zeros(params.sectors, bool)
        self.histogram = np.zeros(params.sectors)
        self._turned = 0.0          # turned since the states were last rolled (< a sector)

    def _sector(self, angle: float) -> int:
        n = self.params.sectors
        return round(angle / math.radians(self.params.sector_deg)) % n

    def polar(self, points: np.ndarray) -> np.ndarray:
        """The primary polar histogram of robot-frame points (N x 2), sector 0 = ahead,
        counter-clockwise."""
        p = self.params
        n = p.sectors
        hist = np.zeros(n)
        if points.size == 0:
            return hist
        d = np.hypot(points[:, 0], points[:, 1])
        keep = (d < p.window_m) & (d > 1e-6)
        d = d[keep]
        beta = np.arctan2(points[keep, 1], points[keep, 0])
        rs = p.radius_m + p.safety_m
        b = 1.0 / (p.window_m ** 2)
        mag = 1.0 - b * d ** 2 + np.where(d <= rs, 10.0, 0.0)
        gamma = np.where(d > rs, np.arcsin(np.minimum(1.0, rs / np.maximum(d, rs))),
                         math.pi / 2.0)
        centres = np.arange(n) * math.radians(p.sector_deg)
        diff = np.abs((centres[None, :] - beta[:, None] + math.pi) % (2 * math.pi) - math.pi)
        inside = diff <= gamma[:, None]
        hist = (inside * mag[:, None]).sum(axis=0)
        return hist

    def choose(self, points: np.ndarray, target: float, heading: float = 0.0,
               previous: float | None = None, *, turned: float = 0.0) -> float | None:
        """The direction (robot frame, radians, CCW) to steer toward ``target`` around the
        points, given the ``previous`` choice (robot frame; the caller turns it with the
        robot); None when every sector is blocked. ``turned``: how far the robot turned
        (radians, CCW) since the last call; the hysteresis's sector states turn with it
        (kept in the robot frame of a robot turning in place, a narrow valley's edges
        would stay where the robot last saw them and close it)."""
        p = self.params
        n = p.sectors
        self._turned += turned if p.turn_states else 0.0
        shift = round(self._turned / math.radians(p.sector_deg))
        if shift:
            self.blocked = np.roll(self.blocked, -shift)
            self._turned -= shift * math.radians(p.sector_deg)
        h = self.polar(points)
        self.histogram = h
        self.blocked = np.where(h > p.tau_high, True, np.where(h < p.tau_low, False,
                                                                self.blocked))
        free = ~self.blocked
        if not free.any():
            return None
        kt = self._sector(target)
        kh = self._sector(heading)
        kp = kh if previous is None else self._sector(previous)
        candidates: list[int] = []
        if free.all():
            candidates = [kt]
        else:
            start = int(np.argmin(free))          # a blocked sector: valleys follow it
            k = 0
            while k < n:
                idx = (start + k) % n
                if free[idx]:
                    run = 0
                    while k + run < n and free[(start + k + run) % n]:
                        run += 1
                    right = idx                    # the clockwise-most free sector
                    left = (idx + run - 1) % n
                    if run <= p.s_max:
                        candidates.append((right + run // 2) % n)
                    else:
                        candidates.append((right + p.s_max // 2) % n)
                        candidates.append((left - p.s_max // 2) % n)
                        if _within(kt, right, run, n):
                            candidates.append(kt)
                    k += run
                else:
                    k += 1

        def dist(a: int, b: int) -> int:
            return min(abs(a - b), n - abs(a - b))

        best = min(candidates, key=lambda c: (p.mu_goal * dist(c, kt) + p.mu_heading
                                              * dist(c, kh) + p.mu_previous * dist(c, kp), c))
        return (best * math.radians(p.sector_deg) + math.pi) % (2 * math.pi) - math.pi

    def is_free(self, angle: float) -> bool:
        return not bool(self.blocked[self._sector(angle)])


def _within(k: int, start: int, run: int, n: int) -> bool:
    return (k - start) % n < run
