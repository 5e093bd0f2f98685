"""ROS 2 messages as CDR bytes, through rosbags (no ROS installation): the types stereonav
speaks, their pinned RIHS01 type hashes, encoders for Twist/TwistStamped (out) and
Image/CameraInfo (in, validated like every payload from the bus).

CDR here is what rmw_zenoh and DDS put on the wire: a 4-byte encapsulation header
(``00 01 00 00``: plain CDR, little-endian) and the fields aligned from there. The type
hashes (REP 2016, ``RIHS01_`` + SHA-256 of the type description) are pinned below so that
a changed rosbags cannot silently move stereonav to other keys; a test recomputes them
with rosbags.
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from stereonav.common.errors import import_extra
from stereonav.common.ros2.errors import CdrError

CDR_LE_HEADER = b"\x00\x01\x00\x00"
#: every message stereonav reads came through rmw_zenoh as CDR; the largest image a
#: service accepts is checked before decoding, this bounds the payload itself
MAX_WIDTH = 4096
MAX_HEIGHT = 4096
IMAGE_ENCODINGS = {"mono8": 1, "bgr8": 3, "rgb8": 3}
CAMERA_INFO_PAYLOAD_LIMIT = 64 * 1024


@dataclass(frozen=True)
class RosType:
    """A ROS 2 message type: ``ros_name`` (``geometry_msgs/msg/Twist``), ``dds_name``
    (``geometry_msgs::msg::dds_::Twist_``, the key chunk rmw_zenoh uses) and the pinned
    RIHS01 hash (Jazzy, Kilted and Rolling agree on these four)."""

    ros_name: str
    type_hash: str

    @property
    def dds_name(self) -> str:
        package, kind, name = self.ros_name.split("/")
        return f"{package}::{kind}::dds_::{name}_"


TWIST = RosType("geometry_msgs/msg/Twist",
                "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a")
TWIST_STAMPED = RosType("geometry_msgs/msg/TwistStamped",
                        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64")
IMAGE = RosType("sensor_msgs/msg/Image",
                "RIHS01_d31d41a9a4c4bc8eae9be757b0beed306564f7526c88ea6a4588fb9582527d47")
CAMERA_INFO = RosType("sensor_msgs/msg/CameraInfo",
                      "RIHS01_b3dfd68ff46c9d56c80fd3bd4ed22c7a4ddce8c8348f2f59c299e73118e7e275")
PINNED = (TWIST, TWIST_STAMPED, IMAGE, CAMERA_INFO)


@functools.cache
def typestore() -> Any:
    """rosbags' ROS 2 Jazzy type store (built once; the import costs ~0.1 s).
    MissingExtraError without the ros2 extra."""
    typesys = import_extra("rosbags.typesys", "ros2", "ROS 2 messages (CDR)")
    return typesys.get_typestore(typesys.Stores.ROS2_JAZZY)


def _decode_errors() -> tuple[type[BaseException], ...]:
    serde = import_extra("rosbags.serde", "ros2", "ROS 2 messages (CDR)")
    return (serde.SerdeError, ValueError, IndexError, KeyError, TypeError, struct.error,
            UnicodeDecodeError, OverflowError)


def _stamp(stamp_ns: int) -> Any:
    if isinstance(stamp_ns, bool) or not isinstance(stamp_ns, int) or stamp_ns < 0:
        raise ValueError(f"stamp_ns must be a non-negative integer, got {stamp_ns!r}")
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    if sec >= 2**31:
        raise ValueError(f"stamp_ns {stamp_ns} is beyond a ROS 2 Time (int32 seconds)")
    return typestore().types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame_id: str) -> Any:
    return typestore().types["std_msgs/msg/Header"](stamp=_stamp(stamp_ns), frame_id=frame_id)


def _serialize(msg: Any, rtype: RosType) -> bytes:
    return bytes(typestore().serialize_cdr(msg, rtype.ros_name))


# --------------------------------------------------------------------------- Twist out

def _twist(linear_x: float, angular_z: float) -> Any:
    types = typestore().types
    for name, value in (("linear_x", linear_x), ("angular_z", angular_z)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")
    vec = types["geometry_msgs/msg/Vector3"]
    return types[TWIST.ros_name](linear=vec(x=float(linear_x), y=0.0, z=0.0),
                                 angular=vec(x=0.0, y=0.0, z=float(angular_z)))


def encode_twist(linear_x_mps: float, angular_z_radps: float) -> bytes:
    """CDR of a ``geometry_msgs/msg/Twist`` (52 bytes)."""
    return _serialize(_twist(linear_x_mps, angular_z_radps), TWIST)


def encode_twist_stamped(linear_x_mps: float, angular_z_radps: float, stamp_ns: int,
                         frame_id: str = "base_link") -> bytes:
    """CDR of a ``geometry_msgs/msg/TwistStamped``."""
    msg = typestore().types[TWIST_STAMPED.ros_name](
        header=_header(stamp_ns, frame_id), twist=_twist(linear_x_mps, angular_z_radps))
    return _serialize(msg, TWIST_STAMPED)


def decode_twist(payload: bytes, stamped: bool = False) -> tuple[float, float, int | None]:
    """(linear.x, angular.z, stamp_ns or None) of a Twist / TwistStamped (tests, tools)."""
    rtype = TWIST_STAMPED if stamped else TWIST
    msg = _deserialize(payload, rtype, CAMERA_INFO_PAYLOAD_LIMIT)
    if stamped:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        return float(msg.twist.linear.x), float(msg.twist.angular.z), int(stamp)
    return float(msg.linear.x), float(msg.angular.z), None


# --------------------------------------------------------------------------- images in

@dataclass(frozen=True)
class RosImage:
    """A decoded ``sensor_msgs/msg/Image``: ``image`` is uint8 HxW (mono8) or HxWx3 BGR
    (bgr8, and rgb8 converted)."""

    stamp_ns: int
    frame_id: str
    encoding: str
    image: np.ndarray

    @property
    def size(self) -> tuple[int, int]:
        return int(self.image.shape[1]), int(self.image.shape[0])


@dataclass(frozen=True)
class RosCameraInfo:
    """The parts of a ``sensor_msgs/msg/CameraInfo`` stereonav uses: size and P (3x4,
    row-major): fx = P[0], and for the right camera of a stereo pair P[3] = -fx * baseline."""

    stamp_ns: int
    frame_id: str
    width: int
    height: int
    p: tuple[float, ...]

    @property
    def fx(self) -> float:
        return self.p[0]


def image_payload_limit(max_width: int = MAX_WIDTH, max_height: int = MAX_HEIGHT) -> int:
    """Largest Image payload accepted: a 3-channel image at the size limit, plus slack."""
    return 3 * max_width * max_height + 64 * 1024


def _deserialize(payload: Any, rtype: RosType, limit: int) -> Any:
    buf = payload if isinstance(payload, bytes) else bytes(payload)
    size = len(buf)
    if size > limit:
        raise CdrError("too_large", f"{rtype.ros_name} payload of {size} bytes exceeds the "
                                    f"limit {limit}")
    if size < 4 or bytes(buf[:2]) not in (b"\x00\x00", b"\x00\x01"):
        raise CdrError("bad_cdr", f"{rtype.ros_name}: not CDR (encapsulation "
                                  f"{bytes(buf[:4]).hex() or 'missing'})")
    try:
        return typestore().deserialize_cdr(buf, rtype.ros_name)
    except _decode_errors() as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise CdrError("bad_cdr", f"{rtype.ros_name}: {detail}") from None


def _stamp_ns(header: Any) -> int:
    sec, nanosec = int(header.stamp.sec), int(header.stamp.nanosec)
    if sec < 0 or not 0 <= nanosec < 1_000_000_000:
        raise CdrError("bad_field", f"header stamp {sec}.{nanosec:09d} is not a valid time")
    return sec * 1_000_000_000 + nanosec


def decode_image(payload: Any, *, max_width: int = MAX_WIDTH,
                 max_height: int = MAX_HEIGHT) -> RosImage:
    """Validate and decode an Image (mono8, bgr8 or rgb8, any row ``step``); CdrError with
    reason too_large, bad_cdr, bad_encoding, bad_field or size_mismatch."""
    msg = _deserialize(payload, IMAGE, image_payload_limit(max_width, max_height))
    width, height, step = int(msg.width), int(msg.height), int(msg.step)
    if width <= 0 or height <= 0:
        raise CdrError("bad_field", f"image size {width}x{height}")
    if width > max_width or height > max_height:
        raise CdrError("too_large", f"{width}x{height} exceeds the limit "
                                    f"{max_width}x{max_height}")
    channels = IMAGE_ENCODINGS.get(msg.encoding)
    if channels is None:
        raise CdrError("bad_encoding", f"image encoding {msg.encoding!r}: use one of "
                                       f"{', '.join(IMAGE_ENCODINGS)}")
    data = np.asarray(msg.data, np.uint8)
    if step < width * channels or data.size != step * height:
        raise CdrError("size_mismatch", f"{msg.encoding} {width}x{height} with step {step} "
                                        f"needs {step * height} bytes (step >= "
                                        f"{width * channels}), got {data.size}")
    rows = data.reshape(height, step)[:, :width * channels]
    image = rows.reshape(height, width) if channels == 1 else rows.reshape(height, width, 3)
    if msg.encoding == "rgb8":
        image = image[:, :, ::-1]
    return RosImage(stamp_ns=_stamp_ns(msg.header), frame_id=str(msg.header.frame_id),
                    encoding=str(msg.encoding), image=np.ascontiguousarray(image))


def decode_camera_info(payload: Any) -> RosCameraInfo:
    """Validate and decode a CameraInfo; CdrError (bad_cdr, bad_field, too_large)."""
    msg = _deserialize(payload, CAMERA_INFO, CAMERA_INFO_PAYLOAD_LIMIT)
    p = tuple(float(v) for v in np.asarray(msg.p, np.float64).ravel())
    if len(p) != 12 or not all(math.isfinite(v) for v in p):
        raise CdrError("bad_field", f"CameraInfo P must be 12 finite numbers, got {p}")
    return RosCameraInfo(stamp_ns=_stamp_ns(msg.header), frame_id=str(msg.header.frame_id),
                         width=int(msg.width), height=int(msg.height), p=p)


def encode_image(image: np.ndarray, stamp_ns: int, *, encoding: str | None = None,
                 frame_id: str = "camera", step: int | None = None) -> bytes:
    """CDR of an Image from uint8 HxW (mono8) or HxWx3 (``bgr8``, or ``rgb8``: the array's
    channels are written as they are). ``step`` may pad rows (default: no padding)."""
    arr = np.ascontiguousarray(image, np.uint8)
    channels = 1 if arr.ndim == 2 else int(arr.shape[2])
    encoding = encoding or ("mono8" if channels == 1 else "bgr8")
    height, width = int(arr.shape[0]), int(arr.shape[1])
    row = width * channels
    step = row if step is None else step
    data = np.zeros((height, step), np.uint8)
    data[:, :row] = arr.reshape(height, row)
    msg = typestore().types[IMAGE.ros_name](
        header=_header(stamp_ns, frame_id), height=height, width=width, encoding=encoding,
        is_bigendian=0, step=step, data=data.ravel())
    return _serialize(msg, IMAGE)


def encode_camera_info(width: int, height: int, fx: float, stamp_ns: int, *,
                       tx: float = 0.0, frame_id: str = "camera") -> bytes:
    """CDR of a rectified CameraInfo: K and P from ``fx`` (fy = fx, centre in the middle),
    ``P[3] = tx`` (for a right camera ``-fx * baseline``)."""
    types = typestore().types
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    k = np.array([fx, 0, cx, 0, fx, cy, 0, 0, 1], np.float64)
    p = np.array([fx, 0, cx, tx, 0, fx, cy, 0, 0, 0, 1, 0], np.float64)
    roi = types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0,
                                                     width=0, do_rectify=False)
    msg = types[CAMERA_INFO.ros_name](
        header=_header(stamp_ns, frame_id), height=height, width=width,
        distortion_model="plumb_bob", d=np.zeros(5, np.float64), k=k,
        r=np.eye(3, dtype=np.float64).ravel(), p=p, binning_x=0, binning_y=0, roi=roi)
    return _serialize(msg, CAMERA_INFO)
