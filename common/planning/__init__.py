"""Local planning for a disc robot: grid memory, VFH+, grid search, a safety monitor."""

from __future__ import annotations

from stereonav.common.planning.errors import PlanningError
from stereonav.common.planning.footprint import Command, FootprintParams, FootprintPlanner
from stereonav.common.planning.geometry import Pose2D, ScanLike, scan_points
from stereonav.common.planning.grid import GridParams, OccupancyGrid
from stereonav.common.planning.monitor import MonitorParams, SafetyMonitor, Verdict
from stereonav.common.planning.search import cost_to_go, path_heading
from stereonav.common.planning.vfh import VfhParams, VfhPlus

__all__ = [
           "Command",
           "FootprintParams",
           "FootprintPlanner",
           "GridParams",
           "MonitorParams",
           "OccupancyGrid",
           "PlanningError",
           "Pose2D",
           "SafetyMonitor",
           "ScanLike",
           "Verdict",
           "VfhParams",
           "VfhPlus",
           "cost_to_go",
           "path_heading",
           "scan_points",
]
