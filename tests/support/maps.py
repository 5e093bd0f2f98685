"""Constructed maps for the planner tests."""

from __future__ import annotations

import numpy as np

from stereonav.common.planning import FootprintPlanner, Pose2D

Box = tuple[float, float, float, float]


def known_map(planner: FootprintPlanner, boxes: list[Box], unknown: list[Box]) -> None:
    """Write a map in: everything seen free, ``boxes`` (x0, x1, y0, y1) occupied, the
    ``unknown`` ones never seen."""
    g = planner.grid
    g.recentre(Pose2D())
    g.logodds[:] = -g.params.limit
    for (x0, x1, y0, y1), value in [(b, g.params.limit) for b in boxes] + [
            (u, 0.0) for u in unknown]:
        xs, ys = np.meshgrid(np.arange(x0, x1, 0.05), np.arange(y0, y1, 0.05))
        g.mark(xs.ravel(), ys.ravel(), value)
