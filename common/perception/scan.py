"""A planar range scan from one disparity map: the nearest obstacle per direction, in metres.

What a LaserScan from a stereo camera should say, as depthimage_to_laserscan makes one from
a depth image, with the ground taken out and unknown kept apart from free:

1. Every pixel with a usable disparity (``d >= 1``; ``d = 0`` is the method's "nothing
   matched", sky or a blank wall; the left band ``x < d``, whose match would lie outside
   the right image; the pixels of an optional ``unknown`` mask, e.g. the left-right check
   of :func:`stereonav.common.method.confidence.unknown_mask`) becomes a point: depth
   ``Z = f B / d``, then through the rig's mounting (``height_m``, ``pitch_deg`` of the
   camera block) its height above the ground plane and its horizontal range and bearing
   from the camera's ground point (REP 103: x forward, y left, angles counter-clockwise).
2. A point more than ``min_height_m`` above the ground and at most ``max_height_m`` up,
   at a horizontal range within ``range_min_m .. range_max_m`` (depthimage_to_laserscan's
   ``use_point`` range check), is an **obstacle** point of the ray its bearing falls in.
3. A ray's obstacle is a **cluster**: points within :data:`CLUSTER_PX` pixels of
   disparity of each other (of their horizontal range's disparity ``f B / r``), at least
   ``min_support`` of them, and at least as many per column of the ray as the rows a
   vertical surface ``min_extent_m`` tall shows at that range (``f * min_extent_m / r``:
   28 rows at 1 m, 55 at 0.5 m for the default 0.1 m; at most the rows that see heights
   within ``min_height_m .. max_height_m`` there). The ray's range is that of its nearest
   such cluster: the mean of the points within one pixel of disparity of the cluster's
   median. A real obstacle's face fills its column with one disparity; the method's
   mismatches (low texture, occlusions at the image edges: the 19 x 19 window matches
   something at random) scatter pixels of large and differing disparities over the
   column, which made rays at 0.3-0.8 m where nothing is (measured below).
4. A ray with no supported obstacle is ``+inf`` (REP 117: nothing within ``range_max_m``)
   only when at least ``min_free_support`` confident points show free space reaching
   ``free_reach_m`` or farther along lines of sight going down (the ground seen within
   the margin, or anything beyond ``range_max_m`` below the camera: a far wall seen above
   an obstacle the stereo could not match says nothing of the obstacle), and
   :data:`FREE_DOMINANCE` times more than the ray's stray obstacle points and points
   below the ground (which only mismatches give), and with nearly all
   (:data:`FREE_UNSEEN_FRACTION`) of its sight lines that meet the ground before
   ``free_reach_m`` matched: a low obstacle the stereo cannot see (in the band only the
   left camera sees) hides under the sight lines that pass over it to the far ground.
   Otherwise it is **NaN**: unknown, not free. A blank map or an untextured wall (the
   method matches nothing there: disparity 0; with sensor noise, at random) is NaN or
   blocked, never free: a ray whose nearest cluster has more than :data:`CLUSTER_SCATTER`
   times its own points scattered in front of it is NaN too (a mismatched column, whose
   cluster is as likely a random one behind the surface as the surface).
5. **Edges** (:func:`erode_edges`): the last ``edge_left_rays`` finite rays before a jump
   of more than ``edge_jump_m`` to a farther (or free) ray on their left, across up to
   :data:`EDGE_GAP_RAYS` unknown rays, and ``edge_right_rays`` on their right, are NaN:
   the window carries a near surface's range 2-6 rays past its left edge (median 3,
   measured against the exact scan on doorway frames; docs/planner.md section 4,
   "Doorways"), 0-1 past its right one. Not for ``exact`` maps. **Off by default**
   (0, 0; opt-in ``edge_left_rays=3, edge_right_rays=1``): eroding an edge takes a real
   corner out of the scan too, and the planner and the monitor then swept the robot's
   flank over it (random 727 of the 700-749 table touched box 3's corner; with the edges
   kept it passes 0.089 m from it).

Measured (2026-12-19, the simulator's 320 x 240 rig with sensor noise 1.5, the method's
stereo against the scan of the renderer's exact disparity at the same pose): 500 frames,
every second frame of 10 footprint + monitor runs (random 0-5, posts 0-2, doorway 0;
driven on exact disparity but for random 2 and 4, so they approach obstacles). Rays
nearer than 1 m where the exact scan has nothing within max(0.25 m, 25 %) of them: 2734
with the 6th-nearest rule (5.5 per frame, in 324 of the 500 frames), 83 now (in 28;
58 of them within 12 rays of a real obstacle, the window's foreground fattening, 18 at
the right image edge where the right camera sees a near object the left does not). Real
obstacles within 2.5 m: read free on 1 ray before, 2 now (one box entirely in the left
band, where only the left camera sees it: no rule on the map alone can see it); read
farther by 25 % 1 and 2; unknown on 9 and 98 rays (columns the method mismatched in front
of them, most at the image's right edge). Untextured faces (27 frames of random, posts,
doorway 0-2 at 0, 0.8 and 1.6 m in, 3588 rays the exact scan blocks): before, 2672 read
far too near (blocked, uselessly) and 31 behind the surface; now 128 too near, 31 behind
(400 without the scatter rule), 2616 unknown, 12 free (at the left edge, both rules). The
closed loop: planner.md section 4.

Not seen: a surface nearer than the method's search range (``f B / (max_disparity - 1)``,
0.53 m for 64 disparities on this rig) gets scattered garbage disparities, as a
mismatch does. The 6th-nearest rule read such a wall, box or post at about 0.53 m by the
same accident that made the phantoms; now its rays are unknown (NaN: the grid keeps what
it saw from farther), on a few a random farther cluster (a wall at 0.3 m: 14 of 193
rays; at 0.5 m: 3 of 236), never free. A robot that must see that near needs a larger
``--max-disparity``.

Rays are uniform in angle between the bearings of the outermost columns at the principal
point's row (index 0 = ``angle_min_rad`` = the rightmost ray); by default there are as
many as the image's columns are wide at its centre (``focal_px`` times the field of view:
one column per ray there, a little more than one towards the edges), so no ray falls
between columns. The principal point is the image centre, ``((W-1)/2, (H-1)/2)`` (a
rectified pair, as the simulator renders it).

The per-pixel geometry (height per metre of depth of each row, horizontal range per
metre and ray of each pixel) is computed once per image size and rig. Each map then
costs one pass of a numba kernel (:mod:`._kernels`) or, without numba, a vectorised
numpy path (the same classification and cluster bins). CPU time per 640 x 480 map, measured
on the shared 2-core development machine under load (before the cluster rule): 2 to 3.4
ms for a rendered scene, 5.5 ms for a map of random disparities (every pixel a point: the
worst case); the numpy path 6 and 17 ms. The cluster rule added 0.34 ms per 320 x 240
stereo map of the simulator (0.63 -> 0.97 ms CPU, 90 maps, the same sitting).
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from stereonav.common.method.numba_import import import_kernels
from stereonav.common.perception.errors import ScanError
from stereonav.common.wire import messages
from stereonav.common.wire.images import disparity_array

__all__ = ["CLUSTER_PX", "CLUSTER_SCATTER", "Scan", "ScanParams", "describe",
           "scan_from_disparity", "scan_from_pair", "scan_message"]

log = logging.getLogger(__name__)

#: a ray is free only with this many times more free points than (unsupported) obstacle
#: points and points below the ground: where the stereo matches at random (a blank wall
#: with sensor noise) all kinds turn up, and that is unknown, not free
FREE_DOMINANCE = 4
#: a ray is free only if at most this share of its sight lines that meet the ground
#: before ``free_reach_m`` are unmatched: an obstacle the stereo cannot match (in the band
#: only the left camera sees) hides there, under sight lines that pass over it
FREE_UNSEEN_FRACTION = 0.1
#: a ray's obstacle is a cluster of points within this many pixels of disparity (of their
#: horizontal range, ``f B / r``) of each other: one surface, not scattered mismatches
CLUSTER_PX = 2
#: the cluster histogram's bins per pixel of disparity
CLUSTER_BINS_PER_PX = 4
CLUSTER_BINS = CLUSTER_PX * CLUSTER_BINS_PER_PX
#: a ray whose nearest cluster has more than this many times its own points scattered
#: nearer is unknown (NaN): its column is mismatched (an untextured face, where the method
#: matches sensor noise), and a cluster among random disparities is as likely behind the
#: surface as on it
CLUSTER_SCATTER = 2
#: :func:`erode_edges` looks across up to this many unknown rays for the far side of an edge
EDGE_GAP_RAYS = 20


@dataclass(frozen=True)
class ScanParams:
    """How a disparity map becomes a scan (units in the names).

    ``min_height_m``: margin above the ground plane; lower points are ground (free).
    ``max_height_m``: higher points are overhead, not obstacles (a robot passes under).
    ``range_min_m``, ``range_max_m``: horizontal ranges outside are not obstacles (as a
    LaserScan's limits). ``min_support``: obstacle pixels a ray needs (its range is the
    ``min_support``-th nearest). ``min_free_support``: free pixels a ray needs to be
    ``+inf`` (default twice ``min_support``).
    ``free_reach_m``: how far free evidence must reach for ``+inf`` (default three quarters
    of ``range_max_m``). ``bins``: number of rays (None: one per image column at the
    centre). ``left_right_tolerance_px``: the left-right check's tolerance when a scan is
    made from a pair (:func:`stereonav.common.method.confidence.unknown_mask`).
    ``ground_tolerance_px``: a point below the camera is an obstacle only if it is above
    the margin even with its disparity this much smaller (farther): the method's 19 x 19
    window overestimates the ground's disparity by a pixel or more where it changes fast.
    ``min_extent_m``: the smallest vertical extent (metres) of a surface a ray's cluster
    must show, as rows per column at its range (0: ``min_support`` alone).
    """

    min_height_m: float = 0.10
    max_height_m: float = 2.0
    range_min_m: float = 0.2
    range_max_m: float = 3.0
    min_support: int = 6
    min_free_support: int | None = None
    free_reach_m: float | None = None
    bins: int | None = None
    left_right_tolerance_px: int = 1
    ground_tolerance_px: float = 1.0
    min_extent_m: float = 0.1
    edge_left_rays: int = 0
    edge_right_rays: int = 0
    edge_jump_m: float = 0.3

    def __post_init__(self) -> None:
        for name in ("min_height_m", "max_height_m", "range_min_m", "range_max_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value):
                raise ScanError(f"{name} must be a finite number, got {value!r}")
        if not self.min_height_m >= 0.0:
            raise ScanError(f"min_height_m must be >= 0, got {self.min_height_m}")
        if not self.max_height_m > self.min_height_m:
            raise ScanError(f"max_height_m ({self.max_height_m}) must be above min_height_m "
                            f"({self.min_height_m})")
        if not 0.0 < self.range_min_m < self.range_max_m <= messages.MAX_RANGE_M:
            raise ScanError(f"need 0 < range_min_m < range_max_m <= {messages.MAX_RANGE_M:g}, "
                            f"got {self.range_min_m} and {self.range_max_m}")
        if self.min_free_support is not None and (
                isinstance(self.min_free_support, bool)
                or not isinstance(self.min_free_support, int) or self.min_free_support < 1):
            raise ScanError(f"min_free_support must be None or an integer >= 1, got "
                            f"{self.min_free_support!r}")
        for name, lo in (("min_support", 1), ("left_right_tolerance_px", 0),
                         ("edge_left_rays", 0), ("edge_right_rays", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < lo:
                raise ScanError(f"{name} must be an integer >= {lo}, got {value!r}")
        if self.bins is not None and (isinstance(self.bins, bool)
                                      or not isinstance(self.bins, int)
                                      or not 2 <= self.bins <= messages.MAX_RANGES):
            raise ScanError(f"bins must be None (one per column) or 2 .. "
                            f"{messages.MAX_RANGES}, got {self.bins!r}")
        ext = self.min_extent_m
        if isinstance(ext, bool) or not isinstance(ext, int | float) or not 0.0 <= ext <= 1.0:
            raise ScanError(f"min_extent_m must be within 0 .. 1, got {ext!r}")
        tol = self.ground_tolerance_px
        if isinstance(tol, bool) or not isinstance(tol, int | float) or not 0.0 <= tol <= 16.0:
            raise ScanError(f"ground_tolerance_px must be within 0 .. 16, got {tol!r}")
        jump = self.edge_jump_m
        if isinstance(jump, bool) or not isinstance(jump, int | float) or not 0.0 < jump <= 10.0:
            raise ScanError(f"edge_jump_m must be within 0 .. 10 (exclusive of 0), got {jump!r}")
        reach = self.free_reach_m
        if reach is not None and not (isinstance(reach, int | float) and not isinstance(
                reach, bool) and self.range_min_m <= reach <= self.range_max_m):
            raise ScanError(f"free_reach_m must be within range_min_m .. range_max_m, got "
                            f"{reach!r}")

    @property
    def free_support(self) -> int:
        """``min_free_support``, or its default: twice ``min_support`` (a ray wrongly free
        is worse than one wrongly blocked)."""
        return 2 * self.min_support if self.min_free_support is None \
            else self.min_free_support

    @property
    def reach_m(self) -> float:
        """``free_reach_m``, or its default: three quarters of ``range_max_m``."""
        if self.free_reach_m is not None:
            return float(self.free_reach_m)
        return max(self.range_min_m, 0.75 * self.range_max_m)


@dataclass(frozen=True, eq=False)
class Scan:
    """Rays ``i = 0 .. n-1`` at ``angle_min_rad + i * angle_increment_rad`` (radians,
    counter-clockwise from straight ahead, REP 103: index 0 is the rightmost ray);
    ``ranges_m[i]`` (float32) is the horizontal range from the camera's ground point to
    the nearest obstacle, ``+inf`` seen free to ``range_max_m``, NaN unknown."""

    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray

    @property
    def angle_max_rad(self) -> float:
        return self.angle_min_rad + (self.ranges_m.size - 1) * self.angle_increment_rad

    def angles_rad(self) -> np.ndarray:
        """The angle of every ray (float64)."""
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.ranges_m.size)

    def to_message(self, robot: str, seq: int, stamp_ns: int, *,
                   camera: messages.Camera | None = None,
                   max_disparity: int | None = None) -> messages.Scan:
        """The wire message (frame ``stereonav_scan``) of this scan; ``camera`` and
        ``max_disparity``: the rig it was measured with (optional fields)."""
        return messages.Scan(robot=robot, seq=seq, stamp_ns=stamp_ns,
                             angle_min_rad=self.angle_min_rad,
                             angle_increment_rad=self.angle_increment_rad,
                             range_min_m=self.range_min_m, range_max_m=self.range_max_m,
                             ranges_m=self.ranges_m, camera=camera,
                             max_disparity=max_disparity)

    @classmethod
    def from_message(cls, msg: messages.Scan) -> Scan:
        return cls(msg.angle_min_rad, msg.angle_increment_rad, msg.range_min_m,
                   msg.range_max_m, np.asarray(msg.ranges_m, np.float32))


@dataclass(frozen=True)
class _Geometry:
    """Per image size and rig: what every map of that size shares."""

    angle_min: float
    increment: float
    bins: int
    up: np.ndarray       # (H, 1) float32: height above the camera per metre of depth
    reach: np.ndarray    # (H, W) float32: horizontal range per metre of depth
    ray: np.ndarray      # (H, W) int32: the ray of each pixel's bearing, -1 outside
    columns: np.ndarray  # (bins,) int64: columns of each ray at the principal point's row
    column: np.ndarray   # (1, W) uint8-comparable: x, for the band x < d


def _bins_for(width: int, focal_px: float, cx: float) -> int:
    half_right = math.atan((width - 1 - cx) / focal_px)
    half_left = math.atan(cx / focal_px)
    return max(2, min(messages.MAX_RANGES,
                      math.floor((half_left + half_right) * focal_px) + 1))


@lru_cache(maxsize=8)
def _geometry(height: int, width: int, focal_px: float, pitch_deg: float,
              bins: int | None) -> _Geometry:
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    a = (np.arange(width, dtype=np.float64) - cx) / focal_px      # X / Z (right)
    b = (np.arange(height, dtype=np.float64) - cy) / focal_px     # Y / Z (down)
    pitch = math.radians(pitch_deg)
    forward = math.cos(pitch) - b * math.sin(pitch)               # per metre of Z
    up = -(math.sin(pitch) + b * math.cos(pitch))
    left = -a
    angle_min = -math.atan((width - 1 - cx) / focal_px)
    angle_max = math.atan(cx / focal_px)
    n = _bins_for(width, focal_px, cx) if bins is None else bins
    increment = (angle_max - angle_min) / (n - 1)
    fwd = forward[:, None]
    bearing = np.arctan2(np.broadcast_to(left[None, :], (height, width)), fwd)
    ray = np.rint((bearing - angle_min) / increment)
    # behind the camera (a pitch past the vertical field of view) or outside the rays
    ray[(fwd <= 0.0).repeat(width, axis=1) | (ray < 0) | (ray > n - 1)] = -1
    centre_row = ray[min(height - 1, round(cy))]
    columns = np.maximum(np.bincount(centre_row[centre_row >= 0].astype(np.int64),
                                     minlength=n), 1)
    arrays = (up[:, None].astype(np.float32), np.hypot(fwd, left[None, :]).astype(np.float32),
              ray.astype(np.int32), columns, np.arange(width, dtype=np.int32)[None, :])
    for arr in arrays:
        arr.flags.writeable = False
    return _Geometry(angle_min, increment, n, *arrays)


_KERNELS: Any = None
_KERNELS_TRIED = False


def _kernels() -> Any:  # the module, or None
    """The numba kernel (compiled, or loaded from numba's cache, on first use; an
    unwritable cache moves to a per-user temporary directory, as the stereo's); None
    without numba: the numpy path runs instead."""
    global _KERNELS, _KERNELS_TRIED
    if not _KERNELS_TRIED:
        _KERNELS_TRIED = True
        _KERNELS = import_kernels("stereonav.common.perception._kernels",
                                  "scans take the numpy path")
    return _KERNELS


def _left_band(d: np.ndarray) -> np.ndarray:
    """True where a pixel may lie in the band the right image does not see: ``x`` below
    the disparity of some pixel at most ``max(d)`` columns to its right on the same row (a
    near surface at the left edge continues into the band, where the method can only
    return disparities up to ``x``, wrong ones)."""
    width = d.shape[1]
    span = min(width, int(d.max()) + 1)
    band = np.zeros(d.shape, bool)
    if span <= 1:
        return band
    # running maximum over the `span` columns x .. x + span - 1, by doubling shifts: the
    # maximum over the largest power-of-two length within span, then two such windows
    head = d[:, :min(width, 2 * span)].copy()
    step = 1
    while 2 * step <= span:
        shifted = np.zeros_like(head)
        shifted[:, :-step] = head[:, step:]
        np.maximum(head, shifted, out=head)
        step *= 2
    if step < span:
        shifted = np.zeros_like(head)
        shifted[:, :-(span - step)] = head[:, span - step:]
        np.maximum(head, shifted, out=head)
    columns = np.arange(span, dtype=np.int32)[None, :]
    band[:, :span] = columns < head[:, :span]
    return band


@lru_cache(maxsize=16)
def _need(height: int, focal_px: float, baseline_m: float, height_m: float,
          pitch_deg: float, params: ScanParams) -> np.ndarray:
    """Per cluster bin (``j``: horizontal range ``r = f B / ((j + 0.5) / CLUSTER_BINS_PER_PX)``)
    the points a ray's cluster needs: ``min_support``, or more, the rows a vertical surface
    ``min_extent_m`` tall shows at ``r`` (``f * min_extent_m / r``), at most the rows that
    see heights within ``min_height_m .. max_height_m`` at ``r`` at all."""
    focal_baseline = focal_px * baseline_m
    bins = math.ceil(focal_baseline / params.range_min_m * CLUSTER_BINS_PER_PX) + 1
    dh = (np.arange(bins, dtype=np.float64) + 0.5) / CLUSTER_BINS_PER_PX
    r = focal_baseline / dh
    cy = (height - 1) / 2.0
    b = (np.arange(height, dtype=np.float64) - cy) / focal_px
    pitch = math.radians(pitch_deg)
    forward = math.cos(pitch) - b * math.sin(pitch)
    up = -(math.sin(pitch) + b * math.cos(pitch))
    ahead = forward > 0.0
    # the height each row sees at horizontal range r (straight ahead)
    h = height_m + r[:, None] * (up[ahead] / forward[ahead])[None, :]
    visible = ((h > params.min_height_m) & (h <= params.max_height_m)).sum(axis=1)
    extent = np.ceil(focal_px * params.min_extent_m / r - 1e-9)
    need = np.maximum(params.min_support, np.minimum(extent, visible)).astype(np.int64)
    need.flags.writeable = False
    return need


def _camera_geometry(camera: messages.Camera | None) -> tuple[float, float, float, float]:
    if camera is None:
        raise ScanError("a scan needs the camera block (focal length, baseline and mounting "
                        "height): start the camera with --focal-px, --baseline-m and "
                        "--height-m")
    if camera.height_m is None:
        raise ScanError("the camera block has no mounting height, so the ground plane is "
                        "unknown: start the camera with --height-m H (and --pitch-deg P), "
                        "or put height_m in its calibration file")
    pitch = 0.0 if camera.pitch_deg is None else float(camera.pitch_deg)
    return float(camera.focal_px), float(camera.baseline_m), float(camera.height_m), pitch


def _ranges_numpy(d: np.ndarray, band: np.ndarray, geo: _Geometry, depth_of: np.ndarray,
                  depth_far: np.ndarray, height_m: float, focal_baseline: float,
                  params: ScanParams, unknown: np.ndarray | None,
                  need: np.ndarray) -> np.ndarray:
    """The ranges without numba: the same classification and cluster bins, vectorised."""
    z = depth_of[d]
    valid = (d > 0) & ~band & (geo.ray >= 0)
    if unknown is not None:
        valid &= ~np.asarray(unknown, bool)
    h = z * geo.up
    h += np.float32(height_m)                             # height above the ground plane
    r = z * geo.reach                                     # horizontal range
    lo, hi = np.float32(params.min_height_m), np.float32(params.max_height_m)
    # above the margin even if the point were farther (below the camera, a larger depth
    # means a lower point; above the camera every point is above the margin)
    with np.errstate(invalid="ignore"):
        above = (depth_far[d] * geo.up + np.float32(height_m)) > lo
    obstacle = valid & above & (h <= hi) & (r >= np.float32(params.range_min_m)) \
        & (r <= np.float32(params.range_max_m))
    # free evidence: a line of sight going down (it sweeps the space the robot drives
    # through) that ends on the ground or beyond range_max, far enough
    free = valid & (geo.up <= 0.0) & (h >= -lo) \
        & (~above | (r > np.float32(params.range_max_m))) & (r >= np.float32(params.reach_m))
    n, k = geo.bins, params.min_support
    free_count = np.bincount(geo.ray[free], minlength=n)
    obstacle_rays = geo.ray[obstacle]
    against = np.bincount(obstacle_rays, minlength=n) + np.bincount(
        geo.ray[valid & (h < -lo)], minlength=n)          # obstacles, points below the ground
    seen_free = (free_count >= params.free_support) & (free_count >= FREE_DOMINANCE * against)
    # the sight lines meeting the ground before free_reach must be matched (all but a few)
    with np.errstate(divide="ignore"):
        ground_z = np.where(geo.up < 0.0, np.float32(height_m) / -geo.up, np.float32(np.inf))
    low = (ground_z * geo.reach < np.float32(params.reach_m)) & (geo.ray >= 0)
    low_count = np.bincount(geo.ray[low], minlength=n)
    unseen_count = np.bincount(geo.ray[low & ~valid], minlength=n)
    seen_free &= unseen_count <= FREE_UNSEEN_FRACTION * low_count
    ranges = np.where(seen_free, np.float32(np.inf), np.float32(np.nan)).astype(np.float32)
    if obstacle_rays.size >= k:
        bins_dh = need.size
        j = np.minimum((focal_baseline * CLUSTER_BINS_PER_PX / r[obstacle].astype(np.float64))
                       .astype(np.int64), bins_dh - 1)
        flat = obstacle_rays.astype(np.int64) * bins_dh + j
        counts = np.bincount(flat, minlength=n * bins_dh).reshape(n, bins_dh)
        sums = np.bincount(flat, weights=r[obstacle].astype(np.float64),
                           minlength=n * bins_dh).reshape(n, bins_dh)
        w = CLUSTER_BINS
        ccount = np.concatenate([np.zeros((n, w), np.int64), counts.cumsum(axis=1)], axis=1)
        csum = np.concatenate([np.zeros((n, w)), sums.cumsum(axis=1)], axis=1)
        # the window of CLUSTER_BINS bins ending at (nearer side) bin j: j-w+1 .. j
        window = ccount[:, w:] - ccount[:, :-w]
        ok = window >= need[None, :] * geo.columns[:, None]
        supported = np.flatnonzero(ok.any(axis=1))
        top = bins_dh - 1 - np.argmax(ok[supported, ::-1], axis=1)   # the nearest such window
        # the range: the mean within one pixel of disparity of the median of the points
        # up to two windows farther (a cluster found by its near tail is not cut there)
        lo = np.maximum(top - 2 * w + 1, 0)
        span = lo[:, None] + np.arange(2 * w)[None, :]
        inside = span <= top[:, None]
        cum = np.where(inside, counts[supported[:, None], np.minimum(span, bins_dh - 1)],
                       0).cumsum(axis=1)
        mid = lo + np.argmax(2 * cum >= cum[:, -1:], axis=1)
        a = np.maximum(mid - w // 2, 0) - 1 + w             # exclusive lower, padded index
        b = np.minimum(mid + w // 2 - 1, bins_dh - 1) + w
        ranges[supported] = np.clip((csum[supported, b] - csum[supported, a])
                                    / (ccount[supported, b] - ccount[supported, a]),
                                    params.range_min_m, params.range_max_m)
        # more points scattered in front of the cluster than CLUSTER_SCATTER times its
        # own: the column is mismatched (a blank face), its cluster one of the random ones
        nearer = ccount[supported, -1] - ccount[supported, top + w]
        ranges[supported[nearer > CLUSTER_SCATTER * window[supported, top]]] = np.nan
    return ranges


def scan_from_disparity(disparity: np.ndarray, camera: messages.Camera | None,
                        params: ScanParams | None = None, *,
                        unknown: np.ndarray | None = None, exact: bool = False) -> Scan:
    """The scan of one disparity map (H x W, integer disparities of the left view, as the
    Disparity message carries them) seen by ``camera`` (focal length, baseline, and the
    mounting: ``height_m`` required, ``pitch_deg`` default 0). ``unknown``: an optional
    H x W boolean mask of pixels to leave out (e.g. failing the left-right check).
    ``exact``: the map is right everywhere (the simulator's rendered disparity), so the
    band at the left edge is kept."""
    params = params or ScanParams()
    focal, baseline, height_m, pitch = _camera_geometry(camera)
    d = np.asarray(disparity)
    if d.ndim != 2 or d.size == 0 or d.dtype.kind not in "ui":
        raise ScanError(f"a disparity map is a non-empty H x W integer array, got "
                        f"{d.dtype} of shape {d.shape}")
    if d.dtype != np.uint8:
        if d.min() < 0 or d.max() > 255:
            raise ScanError("disparities must be within 0 .. 255 (the Disparity message's "
                            "uint8)")
        d = d.astype(np.uint8)
    if unknown is not None and np.shape(unknown) != d.shape:
        raise ScanError(f"the unknown mask is {np.shape(unknown)}, the map {d.shape}")
    geo = _geometry(d.shape[0], d.shape[1], focal, pitch, params.bins)
    depth_of = np.empty(256, np.float32)                 # Z = f B / d; d = 0: no depth
    depth_of[0] = np.inf
    depth_of[1:] = focal * baseline / np.arange(1, 256, dtype=np.float64)
    with np.errstate(divide="ignore"):
        farther = np.arange(256, dtype=np.float64) - params.ground_tolerance_px
        depth_far = np.where(farther > 0, focal * baseline / farther, np.inf).astype(
            np.float32)
    need = _need(d.shape[0], focal, baseline, height_m, pitch, params)
    kernels = _kernels()
    d = np.ascontiguousarray(d)
    if exact:
        band = np.zeros(d.shape, bool)
    else:
        band = kernels.left_band(d) if kernels is not None else _left_band(d)
    if kernels is not None:
        mask = (np.zeros((1, 1), bool) if unknown is None
                else np.ascontiguousarray(unknown, dtype=bool))
        ranges = kernels.scan(d, band, mask, unknown is not None,
                              geo.up[:, 0], geo.reach, geo.ray, depth_of, depth_far,
                              height_m, params.min_height_m, params.max_height_m,
                              params.range_min_m, params.range_max_m, params.reach_m,
                              need, geo.columns, CLUSTER_BINS, CLUSTER_BINS_PER_PX,
                              CLUSTER_SCATTER,
                              params.free_support, geo.bins,
                              focal * baseline, FREE_DOMINANCE, FREE_UNSEEN_FRACTION)
    else:
        ranges = _ranges_numpy(d, band, geo, depth_of, depth_far, height_m,
                               focal * baseline, params, unknown, need)
    if not exact and (params.edge_left_rays or params.edge_right_rays):
        ranges = erode_edges(ranges, params.edge_left_rays, params.edge_right_rays,
                             params.edge_jump_m)
    return Scan(geo.angle_min, geo.increment, float(params.range_min_m),
                float(params.range_max_m), ranges)


def erode_edges(ranges: np.ndarray, left: int, right: int, jump_m: float,
                gap: int = EDGE_GAP_RAYS) -> np.ndarray:
    """``ranges`` with the rays at the edges of near surfaces made unknown (NaN): the last
    ``left`` finite rays before a jump, to the left (higher index), to a ray farther by
    more than ``jump_m`` (or ``+inf``), across up to ``gap`` unknown rays between them;
    ``right`` the same to the right. The stereo's window carries a near surface's
    disparity past its edge, most on its left side in the image (where the left camera
    sees background the right one does not; unknown rays often follow): a jamb read that
    way made a door narrower than it is (planner.md section 4)."""
    r = np.asarray(ranges, np.float64)
    edge = _edge_rays(r, left, jump_m, gap)
    if right:
        edge |= _edge_rays(r[::-1], right, jump_m, gap)[::-1]
    out = r.copy()
    out[edge] = np.nan
    return out.astype(np.asarray(ranges).dtype, copy=False)


def _edge_rays(r: np.ndarray, count: int, jump_m: float, gap: int) -> np.ndarray:
    """The last ``count`` finite rays before each jump toward higher indices (see
    :func:`erode_edges`)."""
    n = r.size
    edge = np.zeros(n, bool)
    if count <= 0:
        return edge
    known = np.nonzero(~np.isnan(r))[0]
    for a, b in itertools.pairwise(known):
        # a: a known ray, b the next known one to its left, NaN between
        if b - a - 1 > gap or not math.isfinite(r[a]) or not r[b] > r[a] + jump_m:
            continue
        near = r[a]
        k, i = 0, a
        while i >= 0 and k < count:
            if math.isfinite(r[i]) and abs(r[i] - near) <= jump_m:
                edge[i] = True
                k += 1
            elif not math.isnan(r[i]):
                break
            i -= 1
    return edge


def scan_message(disparity: messages.Disparity, params: ScanParams | None = None, *,
                 camera: messages.Camera | None = None,
                 unknown: np.ndarray | None = None) -> messages.Scan:
    """The Scan message of a Disparity message (its robot, seq and stamp_ns), with the
    map's own camera block unless ``camera`` is given."""
    camera = camera or disparity.camera
    scan = scan_from_disparity(disparity_array(disparity), camera, params, unknown=unknown)
    return scan.to_message(disparity.robot, disparity.seq, disparity.stamp_ns, camera=camera,
                           max_disparity=disparity.max_disparity)


def scan_from_pair(left: np.ndarray, right: np.ndarray, disparity: np.ndarray,
                   camera: messages.Camera | None, params: ScanParams | None = None,
                   stereo_params: Any = None) -> Scan:
    """The scan of a map with the pair it came from: the left-right check
    (:func:`stereonav.common.method.confidence.unknown_mask`, tolerance
    ``params.left_right_tolerance_px``) leaves out the pixels that fail it. It costs a
    second stereo computation, and removes most false obstacles of the method's
    mismatches (on the simulator's open ground at 3 m: 21 false rays of 2320 without it, 1
    with it)."""
    from stereonav.common.method.confidence import unknown_mask
    from stereonav.common.method.stereo import StereoParams

    params = params or ScanParams()
    sp = stereo_params or StereoParams()
    mask = unknown_mask(left, right, sp, disparity=np.asarray(disparity),
                        tolerance=params.left_right_tolerance_px)
    return scan_from_disparity(disparity, camera, params, unknown=mask)


def describe(scan: Scan | messages.Scan) -> dict[str, Any]:
    """A short summary for logs and status: rays, nearest range and its bearing (degrees),
    and the share of free and unknown rays."""
    ranges = np.asarray(scan.ranges_m, np.float32)
    finite = np.isfinite(ranges)
    out: dict[str, Any] = {"rays": int(ranges.size),
                           "free_pct": round(100.0 * float(np.isposinf(ranges).mean()), 1),
                           "unknown_pct": round(100.0 * float(np.isnan(ranges).mean()), 1)}
    if finite.any():
        i = int(np.argmin(np.where(finite, ranges, np.inf)))
        out["nearest_m"] = round(float(ranges[i]), 3)
        out["nearest_deg"] = round(math.degrees(scan.angle_min_rad
                                                + i * scan.angle_increment_rad), 1)
    return out
