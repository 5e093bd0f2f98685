"""Left and right ROS 2 images paired by header stamp, and the stereo calibration from the
two CameraInfo messages (what ``camera --source ros2:LEFT,RIGHT`` needs, without Zenoh).

Pairing: exact stamps by default, or the nearest within ``tolerance_ns``. Each side keeps
its last few unmatched images; when one side's image finds a partner, both are taken and
every older waiting image is dropped as unpaired (the newest pair wins, never a backlog).

Calibration (as ``stereo_image_proc`` does): focal length ``fx = P_left[0]``, baseline
``-P_right[3] / P_right[0]`` (P is the rectified 3x4 projection, ``P[3] = -fx * B`` for the
right camera).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from stereonav.common.ros2.cdr import RosCameraInfo, RosImage
from stereonav.common.ros2.errors import CdrError, Ros2UsageError
from stereonav.common.ros2.rmw_zenoh import qualified_topic
from stereonav.common.wire import limits

LEFT, RIGHT = "left", "right"
SIDES = (LEFT, RIGHT)
SPEC_PREFIX = "ros2:"


def is_ros2_spec(spec: object) -> bool:
    return isinstance(spec, str) and spec.startswith(SPEC_PREFIX)


def camera_info_topic(image_topic: str) -> str:
    """The CameraInfo beside an image topic (image_transport's convention):
    ``/stereo/left/image_rect`` -> ``/stereo/left/camera_info``."""
    head = qualified_topic(image_topic).rsplit("/", 1)[0]
    return f"{head}/camera_info"


def parse_source_spec(spec: str) -> tuple[tuple[str, str | None], tuple[str, str | None]]:
    """``ros2:LEFT,RIGHT`` -> ((left image, left camera_info), (right image, right
    camera_info)); a camera_info is None when both images live in one namespace (their
    sibling camera_info would be the same topic)."""
    if not is_ros2_spec(spec):
        raise Ros2UsageError(f"not a ROS 2 source {spec!r}: use ros2:LEFT_TOPIC,RIGHT_TOPIC")
    parts = [p.strip() for p in spec[len(SPEC_PREFIX):].split(",")]
    if len(parts) != 2 or not all(parts):
        raise Ros2UsageError(f"bad ROS 2 source {spec!r}: use ros2:LEFT_TOPIC,RIGHT_TOPIC, "
                             "e.g. ros2:/stereo/left/image_rect,/stereo/right/image_rect")
    left, right = (qualified_topic(p) for p in parts)
    if left == right:
        raise Ros2UsageError(f"bad ROS 2 source {spec!r}: left and right are one topic")
    infos: list[str | None] = [camera_info_topic(left), camera_info_topic(right)]
    if infos[0] == infos[1]:
        infos = [None, None]
    return (left, infos[0]), (right, infos[1])


@dataclass(frozen=True)
class StereoImages:
    left: RosImage
    right: RosImage

    @property
    def stamp_ns(self) -> int:
        return self.left.stamp_ns


def stereo_camera(left: RosCameraInfo | None, right: RosCameraInfo | None
                  ) -> tuple[float, float] | None:
    """(focal_px, baseline_m) from the two CameraInfos, or None when either is missing or
    does not describe a rectified stereo pair (fx <= 0, baseline <= 0)."""
    if left is None or right is None or not left.fx > 0.0 or not right.fx > 0.0:
        return None
    baseline = -right.p[3] / right.fx
    if not baseline > 0.0:
        return None
    return left.fx, baseline


def check_camera_info(side: str, info: RosCameraInfo,
                      max_size: tuple[int, int] | None = None) -> RosCameraInfo:
    """``info`` when what it implies is a usable camera, else CdrError ``bad_field`` naming
    it: image size within ``max_size``, focal lengths (P[0], P[5]) in
    ``limits.FOCAL_RANGE_PX``, the principal point (P[2], P[6]) inside the image, and on
    the right camera a baseline ``-P[3] / P[0]`` in ``limits.BASELINE_RANGE_M``. (A finite
    P such as fx = 1e-300, P[3] = -1e10 implies an infinite baseline.)"""
    w, h = info.width, info.height
    if max_size is not None and (w > max_size[0] or h > max_size[1]):
        raise CdrError("too_large", f"{side} CameraInfo {w}x{h} exceeds the limit "
                                    f"{max_size[0]}x{max_size[1]}")
    p = info.p
    for name, value in (("P[0] (fx)", p[0]), ("P[5] (fy)", p[5])):
        problem = limits.focal_problem(value)
        if problem:
            raise CdrError("bad_field", f"{side} CameraInfo {name} gives {problem}")
    if w > 0 and h > 0 and not (0.0 <= p[2] < w and 0.0 <= p[6] < h):
        raise CdrError("bad_field", f"{side} CameraInfo principal point ({p[2]:g}, {p[6]:g}) "
                                    f"is outside the {w}x{h} image")
    if side == RIGHT:
        problem = limits.baseline_problem(-p[3] / p[0])
        if problem:
            raise CdrError("bad_field", f"right CameraInfo P[3] / P[0] gives {problem}")
    return info


class StereoSync:
    """Thread-safe pairing of left/right images by stamp (Zenoh callbacks feed both sides).

    :meth:`add` returns the pair an image completes (or None); ``unpaired`` counts the
    images dropped without a partner. Raises CdrError ``pair_size_mismatch`` for a pair
    whose two images differ in size or channels (both are dropped).
    """

    def __init__(self, tolerance_ns: int = 0, keep: int = 4) -> None:
        if tolerance_ns < 0:
            raise ValueError(f"sync tolerance must be >= 0, got {tolerance_ns} ns")
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        self.tolerance_ns = tolerance_ns
        self.keep = keep
        self.unpaired = 0
        self._waiting: dict[str, list[RosImage]] = {LEFT: [], RIGHT: []}
        self._info: dict[str, RosCameraInfo | None] = {LEFT: None, RIGHT: None}
        self._lock = threading.Lock()

    def add(self, side: str, image: RosImage) -> StereoImages | None:
        other = RIGHT if side == LEFT else LEFT
        if side not in SIDES:
            raise ValueError(f"side must be {LEFT} or {RIGHT}, got {side!r}")
        with self._lock:
            waiting = self._waiting[other]
            best = None
            for i, candidate in enumerate(waiting):
                gap = abs(candidate.stamp_ns - image.stamp_ns)
                if gap <= self.tolerance_ns and (best is None or gap < best[1]):
                    best = (i, gap)
            if best is None:
                mine = self._waiting[side]
                mine.append(image)
                mine.sort(key=lambda im: im.stamp_ns)
                while len(mine) > self.keep:
                    mine.pop(0)
                    self.unpaired += 1
                return None
            partner = waiting[best[0]]
            older_mine = [im for im in self._waiting[side] if im.stamp_ns <= image.stamp_ns]
            self.unpaired += best[0] + len(older_mine)
            del waiting[:best[0] + 1]
            self._waiting[side] = [im for im in self._waiting[side]
                                   if im.stamp_ns > image.stamp_ns]
        left, right = (image, partner) if side == LEFT else (partner, image)
        if left.image.shape != right.image.shape:
            raise CdrError("pair_size_mismatch",
                           f"left {left.encoding} {left.image.shape} and right "
                           f"{right.encoding} {right.image.shape} at stamp {left.stamp_ns} "
                           "differ in size or channels")
        return StereoImages(left, right)

    def set_info(self, side: str, info: RosCameraInfo) -> None:
        if side not in SIDES:
            raise ValueError(f"side must be {LEFT} or {RIGHT}, got {side!r}")
        with self._lock:
            self._info[side] = info

    def camera(self) -> tuple[float, float] | None:
        """(focal_px, baseline_m) from the latest CameraInfos, or None."""
        with self._lock:
            return stereo_camera(self._info[LEFT], self._info[RIGHT])
