"""stereonav's perception as ROS 2 messages (CDR through rosbags), built from plain values:
``sensor_msgs/msg/LaserScan`` as depthimage_to_laserscan publishes it,
``stereo_msgs/msg/DisparityImage`` as stereo_image_proc's disparity node publishes it,
``tf2_msgs/msg/TFMessage`` with the camera's mounting for ``/tf_static``, and
``nav_msgs/msg/Odometry`` decoded (bounded, validated) to the few numbers a planner uses.

Frames (REP 103 / REP 105): ``base_link`` (the robot, x forward, z up) ->
:data:`CAMERA_FRAME` (the rig: at ``mount_x_m, mount_y_m, height_m``, pitched down by
``pitch_deg``) -> :data:`OPTICAL_FRAME` (x right, y down, z forward; the disparity image's
frame, as a camera driver's ``*_optical_frame``); ``base_link`` -> :data:`SCAN_FRAME` (level,
at the camera's position: the scan's ranges are horizontal distances from it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stereonav.common.ros2.cdr import (
    RosType,
    _deserialize,
    _header,
    _serialize,
    _stamp_ns,
    typestore,
)
from stereonav.common.ros2.errors import CdrError
from stereonav.common.wire import messages

__all__ = ["BASE_FRAME", "CAMERA_FRAME", "DISPARITY_IMAGE", "LASER_SCAN", "ODOMETRY",
           "OPTICAL_FRAME", "PERCEPTION_TYPES", "POINT_CLOUD2", "SCAN_FRAME", "TF_MESSAGE",
           "Mounting", "Odom", "decode_disparity_image", "decode_laser_scan", "decode_odometry",
           "decode_point_cloud2", "decode_tf", "disparity_points", "encode_disparity_image",
           "encode_laser_scan", "encode_odometry", "encode_point_cloud2", "encode_scan",
           "encode_tf_static", "mounting_of", "odometry_message", "scan_ranges",
           "tf_static_transforms"]

LASER_SCAN = RosType("sensor_msgs/msg/LaserScan",
                     "RIHS01_64c191398013af96509d518dac71d5164f9382553fce5c1f8cca5be7924bd828")
DISPARITY_IMAGE = RosType(
    "stereo_msgs/msg/DisparityImage",
    "RIHS01_1ec1ff6b5bace919e4544a37f2d96ead9f81783701b7b7a4d97a09325ecf2711")
ODOMETRY = RosType("nav_msgs/msg/Odometry",
                   "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0")
POINT_CLOUD2 = RosType("sensor_msgs/msg/PointCloud2",
                       "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5")
TF_MESSAGE = RosType("tf2_msgs/msg/TFMessage",
                     "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087")
PERCEPTION_TYPES = (LASER_SCAN, DISPARITY_IMAGE, ODOMETRY, TF_MESSAGE, POINT_CLOUD2)

BASE_FRAME = "base_link"
CAMERA_FRAME = "stereonav_camera"
OPTICAL_FRAME = "stereonav_camera_optical"
SCAN_FRAME = messages.SCAN_FRAME      # "stereonav_scan", the wire Scan's frame

#: bounds of what is accepted or built (a scan of one range per image column, an odometry)
MAX_SCAN_RANGES = 8192
ODOMETRY_PAYLOAD_LIMIT = 16 * 1024
SCAN_PAYLOAD_LIMIT = 4 * MAX_SCAN_RANGES * 2 + 4096
#: |x|, |y| (m) and |v| (m/s), |w| (rad/s) an Odometry may carry (sanity, not robot, limits)
MAX_ODOM_POSITION_M = 1e6
MAX_ODOM_SPEED = 100.0
#: camera -> optical: x right, y down, z forward (roll -90, yaw -90 degrees), as every
#: ROS camera driver's ``*_optical_frame``
OPTICAL_ROTATION = (-0.5, 0.5, -0.5, 0.5)


# --------------------------------------------------------------------------- LaserScan

def scan_ranges(ranges_m: Any, range_min_m: float, range_max_m: float) -> np.ndarray:
    """The ``ranges`` a LaserScan carries, float32, with depthimage_to_laserscan's rules: a
    range within ``[range_min_m, range_max_m]`` stays; ``+inf`` (looked, nothing within
    range: REP 117's "no return", what a depth image's +inf becomes) stays; NaN (not
    measured: the value every bin starts with) stays; anything else (closer than
    ``range_min_m``, farther than ``range_max_m``, ``-inf``) is dropped to NaN, as its
    ``use_point`` refuses it."""
    arr = np.asarray(ranges_m, dtype=np.float64)
    if arr.ndim != 1 or not 1 <= arr.size <= MAX_SCAN_RANGES:
        raise ValueError(f"ranges_m must be 1 to {MAX_SCAN_RANGES} values, got shape "
                         f"{arr.shape}")
    if not (math.isfinite(range_min_m) and math.isfinite(range_max_m)
            and 0.0 <= range_min_m < range_max_m):
        raise ValueError(f"need 0 <= range_min_m < range_max_m, finite, got {range_min_m}, "
                         f"{range_max_m}")
    out = arr.astype(np.float32)
    lo, hi = np.float32(range_min_m), np.float32(range_max_m)
    with np.errstate(invalid="ignore"):
        keep = ((out >= lo) & (out <= hi)) | np.isposinf(out) | np.isnan(out)
    out[~keep] = np.nan
    return out


def encode_laser_scan(ranges_m: Any, *, angle_min_rad: float, angle_increment_rad: float,
                      range_min_m: float, range_max_m: float, stamp_ns: int,
                      frame_id: str = SCAN_FRAME, scan_time_s: float = 0.0) -> bytes:
    """CDR of a LaserScan: ``ranges[i]`` at ``angle_min + i * angle_increment`` (counter-
    clockwise from x forward, REP 103: index 0 is the rightmost), ``angle_max`` the last
    bin's angle, ``time_increment`` 0 (all ranges from one exposure), no intensities, as
    depthimage_to_laserscan fills it; ranges through :func:`scan_ranges`."""
    ranges = scan_ranges(ranges_m, range_min_m, range_max_m)
    for name, value in (("angle_min_rad", angle_min_rad),
                        ("angle_increment_rad", angle_increment_rad),
                        ("scan_time_s", scan_time_s)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")
    if not angle_increment_rad > 0.0 or scan_time_s < 0.0:
        raise ValueError(f"angle_increment_rad must be > 0 and scan_time_s >= 0, got "
                         f"{angle_increment_rad}, {scan_time_s}")
    angle_max = angle_min_rad + (ranges.size - 1) * angle_increment_rad
    msg = typestore().types[LASER_SCAN.ros_name](
        header=_header(stamp_ns, frame_id), angle_min=float(angle_min_rad),
        angle_max=float(angle_max), angle_increment=float(angle_increment_rad),
        time_increment=0.0, scan_time=float(scan_time_s), range_min=float(range_min_m),
        range_max=float(range_max_m), ranges=ranges, intensities=np.zeros(0, np.float32))
    return _serialize(msg, LASER_SCAN)


def encode_scan(scan: messages.Scan, *, scan_time_s: float = 0.0) -> bytes:
    """The LaserScan of a stereonav ``Scan`` message (its stamp, angles, limits and
    ranges; frame :data:`SCAN_FRAME`, the scan's own ``frame_id`` when it names one)."""
    return encode_laser_scan(scan.ranges_m, angle_min_rad=scan.angle_min_rad,
                             angle_increment_rad=scan.angle_increment_rad,
                             range_min_m=scan.range_min_m, range_max_m=scan.range_max_m,
                             stamp_ns=scan.stamp_ns, frame_id=scan.frame_id or SCAN_FRAME,
                             scan_time_s=scan_time_s)


def decode_laser_scan(payload: Any) -> Any:
    """A LaserScan as rosbags' message object (tests, tools); CdrError when unusable."""
    return _deserialize(payload, LASER_SCAN, SCAN_PAYLOAD_LIMIT)


# --------------------------------------------------------------------------- DisparityImage

def encode_disparity_image(disparity: np.ndarray, *, focal_px: float, baseline_m: float,
                           max_disparity: int, window: int, stamp_ns: int,
                           unknown: np.ndarray | None = None,
                           frame_id: str = OPTICAL_FRAME) -> bytes:
    """CDR of a DisparityImage as stereo_image_proc's disparity node fills it: ``f`` the
    (rectified) focal length in pixels, ``t`` the baseline in metres, the search range
    ``min_disparity`` 0 to ``max_disparity`` = ``max_disparity - 1`` (the method searches
    0..D-1), ``delta_d`` 1 (integer winner-take-all, no sub-pixel step), a 32FC1 image of
    disparities in pixels, ``valid_window`` computed as that node does (``border`` =
    ``window // 2``), the same header on the message and its image. Pixels of ``unknown``
    (the left-right check) get ``min_disparity - 1`` = -1, the value OpenCV's matchers and
    so stereo_image_proc give a pixel without a match."""
    disp = np.asarray(disparity)
    if disp.ndim != 2 or disp.size == 0:
        raise ValueError(f"disparity must be a non-empty H x W map, got shape {disp.shape}")
    if not (math.isfinite(focal_px) and focal_px > 0 and math.isfinite(baseline_m)
            and baseline_m > 0):
        raise ValueError(f"focal_px and baseline_m must be > 0, got {focal_px}, {baseline_m}")
    if not 1 <= max_disparity <= 4096 or not 1 <= window <= 255:
        raise ValueError(f"bad max_disparity {max_disparity} or window {window}")
    height, width = (int(n) for n in disp.shape)
    image = disp.astype("<f4")
    if unknown is not None:
        mask = np.asarray(unknown, dtype=bool)
        if mask.shape != disp.shape:
            raise ValueError(f"unknown mask {mask.shape} does not match the map {disp.shape}")
        image[mask] = -1.0
    types = typestore().types
    min_d, max_d = 0, max_disparity - 1
    border = window // 2
    left = max_disparity + min_d + border - 1
    right = width - 1 - (border + min_d)
    top, bottom = border, height - 1 - border
    roi = types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=max(0, left), y_offset=top, width=max(0, right - left),
        height=max(0, bottom - top), do_rectify=False)
    img = types["sensor_msgs/msg/Image"](
        header=_header(stamp_ns, frame_id), height=height, width=width, encoding="32FC1",
        is_bigendian=0, step=width * 4, data=np.frombuffer(image.tobytes(), np.uint8))
    msg = types[DISPARITY_IMAGE.ros_name](
        header=_header(stamp_ns, frame_id), image=img, f=float(focal_px),
        t=float(baseline_m), valid_window=roi, min_disparity=float(min_d),
        max_disparity=float(max_d), delta_d=1.0)
    return _serialize(msg, DISPARITY_IMAGE)


def decode_disparity_image(payload: Any, *, max_pixels: int = 4096 * 4096) -> Any:
    """A DisparityImage as rosbags' message object, its ``image.data`` viewed as float32
    (``.disparity``, H x W) for tests and tools; CdrError when unusable."""
    msg = _deserialize(payload, DISPARITY_IMAGE, 4 * max_pixels + 64 * 1024)
    img = msg.image
    if img.encoding != "32FC1" or img.step != img.width * 4 \
            or len(img.data) != img.step * img.height:
        raise CdrError("size_mismatch", f"DisparityImage image {img.encoding} "
                                        f"{img.width}x{img.height} step {img.step}")
    return msg


def disparity_points(disparity: np.ndarray, *, focal_px: float, baseline_m: float,
                     unknown: np.ndarray | None = None) -> np.ndarray:
    """H x W x 3 float32 points (x right, y down, z forward, metres, the optical frame) of a
    disparity map, as stereo_image_proc's point cloud projects it with the principal point
    in the image centre: ``z = f * T / d``, ``x = (u - cx) * z / f``, ``y = (v - cy) * z / f``;
    a pixel with no finite point (disparity 0, unknown) is NaN."""
    disp = np.asarray(disparity, np.float32)
    if disp.ndim != 2 or not (focal_px > 0 and baseline_m > 0):
        raise ValueError("need an H x W disparity map and focal_px, baseline_m > 0")
    height, width = disp.shape
    bad = disp <= 0
    if unknown is not None:
        bad |= np.asarray(unknown, bool)
    with np.errstate(divide="ignore"):
        z = np.float32(focal_px * baseline_m) / disp
    z[bad] = np.nan
    scale = z / np.float32(focal_px)
    u = np.arange(width, dtype=np.float32) - np.float32((width - 1) / 2.0)
    v = np.arange(height, dtype=np.float32) - np.float32((height - 1) / 2.0)
    out = np.empty((height, width, 3), np.float32)
    out[..., 0] = u[None, :] * scale
    out[..., 1] = v[:, None] * scale
    out[..., 2] = z
    return out


def encode_point_cloud2(points: np.ndarray, stamp_ns: int,
                        frame_id: str = OPTICAL_FRAME) -> bytes:
    """CDR of an organised ``sensor_msgs/msg/PointCloud2`` (height x width as the image,
    fields x, y, z float32, point_step 12, NaN for no point, ``is_dense`` false) from
    :func:`disparity_points`."""
    pts = np.ascontiguousarray(points, "<f4")
    if pts.ndim != 3 or pts.shape[2] != 3:
        raise ValueError(f"points must be H x W x 3, got {pts.shape}")
    height, width = int(pts.shape[0]), int(pts.shape[1])
    types = typestore().types
    field = types["sensor_msgs/msg/PointField"]
    fields = [field(name=name, offset=4 * i, datatype=7, count=1)   # 7 = FLOAT32
              for i, name in enumerate("xyz")]
    msg = types[POINT_CLOUD2.ros_name](
        header=_header(stamp_ns, frame_id), height=height, width=width, fields=fields,
        is_bigendian=False, point_step=12, row_step=12 * width,
        data=np.frombuffer(pts.tobytes(), np.uint8), is_dense=False)
    return _serialize(msg, POINT_CLOUD2)


def decode_point_cloud2(payload: Any, *, max_points: int = 4096 * 4096) -> Any:
    """A PointCloud2 as rosbags' message object (tests, tools); CdrError when unusable."""
    return _deserialize(payload, POINT_CLOUD2, 16 * max_points + 64 * 1024)


# --------------------------------------------------------------------------- TF

@dataclass(frozen=True)
class Mounting:
    """Where the camera sits on the robot: ``height_m`` above the ground (``base_link`` is
    taken on the ground plane), ``pitch_deg`` positive looking down, ``mount_x_m`` forward
    of and ``mount_y_m`` left of ``base_link``'s origin."""

    height_m: float
    pitch_deg: float = 0.0
    mount_x_m: float = 0.0
    mount_y_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("height_m", "pitch_deg", "mount_x_m", "mount_y_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if not 0.0 < self.height_m <= 10.0 or not -90.0 < self.pitch_deg < 90.0 \
                or abs(self.mount_x_m) > 10.0 or abs(self.mount_y_m) > 10.0:
            raise ValueError(f"implausible mounting {self}: height 0-10 m, pitch -90..90 deg, "
                             "offsets within 10 m")


def mounting_of(camera: Any, fallback: Mounting | None = None) -> Mounting | None:
    """The mounting a camera block carries (``height_m``, ``pitch_deg``, ``mount_x_m``,
    ``mount_y_m``; a value it leaves out is taken from ``fallback``, else 0), or
    ``fallback`` when it carries no height; ValueError for an implausible one."""
    height = getattr(camera, "height_m", None)
    if height is None:
        return fallback

    def pick(name: str) -> float:
        value = getattr(camera, name, None)
        if value is None:
            value = getattr(fallback, name, 0.0) if fallback is not None else 0.0
        return float(value)

    return Mounting(float(height), pick("pitch_deg"), pick("mount_x_m"), pick("mount_y_m"))


def _transform(parent: str, child: str, stamp_ns: int, xyz: tuple[float, ...],
               quat: tuple[float, ...]) -> Any:
    types = typestore().types
    vec = types["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]),
                                             z=float(xyz[2]))
    rot = types["geometry_msgs/msg/Quaternion"](x=float(quat[0]), y=float(quat[1]),
                                                z=float(quat[2]), w=float(quat[3]))
    return types["geometry_msgs/msg/TransformStamped"](
        header=_header(stamp_ns, parent), child_frame_id=child,
        transform=types["geometry_msgs/msg/Transform"](translation=vec, rotation=rot))


Transform = tuple[str, str, tuple[float, ...], tuple[float, ...]]


def tf_static_transforms(mounting: Mounting) -> list[Transform]:
    """(parent, child, xyz, quaternion xyzw) of the three static transforms."""
    half = math.radians(mounting.pitch_deg) / 2.0
    xyz = (mounting.mount_x_m, mounting.mount_y_m, mounting.height_m)
    return [
        (BASE_FRAME, CAMERA_FRAME, xyz, (0.0, math.sin(half), 0.0, math.cos(half))),
        (CAMERA_FRAME, OPTICAL_FRAME, (0.0, 0.0, 0.0), OPTICAL_ROTATION),
        (BASE_FRAME, SCAN_FRAME, xyz, (0.0, 0.0, 0.0, 1.0)),
    ]


def encode_tf_static(mounting: Mounting, stamp_ns: int) -> bytes:
    """CDR of the TFMessage for ``/tf_static``: ``base_link -> stereonav_camera`` (the
    mounting; a positive pitch about y turns x down), ``stereonav_camera ->
    stereonav_camera_optical`` and ``base_link -> stereonav_scan`` (level)."""
    transforms = [_transform(p, c, stamp_ns, xyz, q)
                  for p, c, xyz, q in tf_static_transforms(mounting)]
    msg = typestore().types[TF_MESSAGE.ros_name](transforms=transforms)
    return _serialize(msg, TF_MESSAGE)


def decode_tf(payload: Any) -> list[Transform]:
    """(parent, child, xyz, quaternion xyzw) of each transform of a TFMessage."""
    msg = _deserialize(payload, TF_MESSAGE, 64 * 1024)
    out: list[Transform] = []
    for t in msg.transforms:
        tr, q = t.transform.translation, t.transform.rotation
        out.append((str(t.header.frame_id), str(t.child_frame_id),
                    (float(tr.x), float(tr.y), float(tr.z)),
                    (float(q.x), float(q.y), float(q.z), float(q.w))))
    return out


# --------------------------------------------------------------------------- Odometry in

@dataclass(frozen=True)
class Odom:
    """What a planner takes from a ``nav_msgs/msg/Odometry``: the pose in the odometry frame
    (``x_m``, ``y_m``, ``yaw_rad`` counter-clockwise), the body velocities (``v_mps``
    forward, ``w_radps`` counter-clockwise) and the header stamp."""

    stamp_ns: int
    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float
    w_radps: float
    frame_id: str
    child_frame_id: str


def decode_odometry(payload: Any) -> Odom:
    """Validate and decode an Odometry; CdrError ``too_large``, ``bad_cdr`` or ``bad_field``
    (a non-finite or implausible value, a quaternion far from unit length)."""
    msg = _deserialize(payload, ODOMETRY, ODOMETRY_PAYLOAD_LIMIT)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    tw = msg.twist.twist
    values = {"position.x": p.x, "position.y": p.y, "position.z": p.z,
              "orientation.x": q.x, "orientation.y": q.y, "orientation.z": q.z,
              "orientation.w": q.w, "linear.x": tw.linear.x, "angular.z": tw.angular.z}
    for name, value in values.items():
        if not math.isfinite(value):
            raise CdrError("bad_field", f"Odometry {name} is {value}")
    if max(abs(p.x), abs(p.y)) > MAX_ODOM_POSITION_M \
            or max(abs(tw.linear.x), abs(tw.angular.z)) > MAX_ODOM_SPEED:
        raise CdrError("bad_field", f"Odometry out of bounds: position ({p.x:g}, {p.y:g}), "
                                    f"v {tw.linear.x:g}, w {tw.angular.z:g}")
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if not 0.9 <= norm <= 1.1:
        raise CdrError("bad_field", f"Odometry orientation is not a unit quaternion "
                                    f"(norm {norm:.3g})")
    x, y, z, w = q.x / norm, q.y / norm, q.z / norm, q.w / norm
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return Odom(stamp_ns=_stamp_ns(msg.header), x_m=float(p.x), y_m=float(p.y),
                yaw_rad=yaw, v_mps=float(tw.linear.x), w_radps=float(tw.angular.z),
                frame_id=str(msg.header.frame_id), child_frame_id=str(msg.child_frame_id))


def odometry_message(odom: Odom, *, robot: str, seq: int) -> messages.Odometry:
    """A ROS 2 odometry as stereonav's ``Odometry`` message (``source`` ``ros2``), to go
    through the same freshness and bounds checks as one from the bus."""
    return messages.Odometry(robot=robot, seq=seq, stamp_ns=odom.stamp_ns, x_m=odom.x_m,
                             y_m=odom.y_m, yaw_rad=odom.yaw_rad, linear_mps=odom.v_mps,
                             angular_radps=odom.w_radps, source="ros2")


def encode_odometry(x_m: float, y_m: float, yaw_rad: float, v_mps: float, w_radps: float,
                    stamp_ns: int, *, frame_id: str = "odom",
                    child_frame_id: str = BASE_FRAME) -> bytes:
    """CDR of an Odometry (planar pose and body velocities, zero covariances): what a
    robot's base publishes on ``/odom`` (tests, the simulator's ROS side)."""
    types = typestore().types
    vec = types["geometry_msgs/msg/Vector3"]
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(x_m), y=float(y_m), z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw_rad / 2.0), w=math.cos(yaw_rad / 2.0)))
    twist = types["geometry_msgs/msg/Twist"](linear=vec(x=float(v_mps), y=0.0, z=0.0),
                                             angular=vec(x=0.0, y=0.0, z=float(w_radps)))
    msg = types[ODOMETRY.ros_name](
        header=_header(stamp_ns, frame_id), child_frame_id=child_frame_id,
        pose=types["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                           covariance=np.zeros(36)),
        twist=types["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                             covariance=np.zeros(36)))
    return _serialize(msg, ODOMETRY)
