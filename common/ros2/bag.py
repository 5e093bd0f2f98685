"""A rosbag2 folder (MCAP storage, ``metadata.yaml``) of stereonav's messages as ROS 2 CDR,
written with rosbags' rosbag2 writer: what ``ros2 bag play`` / ``ros2 bag info`` take.

Topics (each message at the recording's receive time, its header stamp the message's own
``stamp_ns``): :data:`LEFT_IMAGE` / :data:`RIGHT_IMAGE` (``sensor_msgs/msg/Image``, mono8
or bgr8, frame :data:`~stereonav.common.ros2.perception.OPTICAL_FRAME`) and their
``camera_info`` when the pair carries a camera block, :data:`DISPARITY`
(``stereo_msgs/msg/DisparityImage``, maps with a camera block), :data:`SCAN`
(``sensor_msgs/msg/LaserScan``), :data:`CMD_VEL` (``geometry_msgs/msg/Twist``),
:data:`ODOM` (``nav_msgs/msg/Odometry``, frames ``odom`` -> ``base_link``) and
:data:`TF_STATIC` (the mounting, once, transient-local) when a mounting is known.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

from stereonav.common.errors import import_extra
from stereonav.common.ros2 import cdr
from stereonav.common.ros2 import perception as P
from stereonav.common.ros2.errors import Ros2Error
from stereonav.common.wire import images
from stereonav.common.wire.messages import (
    CmdVel,
    Disparity,
    MessageError,
    Odometry,
    Pair,
    Scan,
)

__all__ = ["BAG_VERSION", "CMD_VEL", "DISPARITY", "LEFT_IMAGE", "ODOM", "RIGHT_IMAGE", "SCAN",
           "TF_STATIC", "BagError", "BagWriter", "read_bag"]

LEFT_IMAGE = "/stereonav/left/image_rect"
RIGHT_IMAGE = "/stereonav/right/image_rect"
LEFT_INFO = "/stereonav/left/camera_info"
RIGHT_INFO = "/stereonav/right/camera_info"
DISPARITY = "/stereonav/disparity"
SCAN = "/scan"
CMD_VEL = "/cmd_vel"
ODOM = "/odom"
TF_STATIC = "/tf_static"
#: rosbag2 metadata version 9 (Jazzy and later read it)
BAG_VERSION: Final = 9
#: the stereo window a recording's maps were made with, for valid_window (the default)
DEFAULT_WINDOW = 19

_TYPES = {LEFT_IMAGE: cdr.IMAGE, RIGHT_IMAGE: cdr.IMAGE, LEFT_INFO: cdr.CAMERA_INFO,
          RIGHT_INFO: cdr.CAMERA_INFO, DISPARITY: P.DISPARITY_IMAGE, SCAN: P.LASER_SCAN,
          CMD_VEL: cdr.TWIST, ODOM: P.ODOMETRY, TF_STATIC: P.TF_MESSAGE}


class BagError(Ros2Error):
    """A bag that cannot be written (the folder exists) or read back."""


def _qos(transient_local: bool) -> Any:
    q = import_extra("rosbags.interfaces", "ros2", "ROS 2 bags")
    infinite = q.QosTime(sec=2147483647, nsec=4294967295)
    return q.Qos(history=q.QosHistory.KEEP_LAST, depth=1,
                 reliability=q.QosReliability.RELIABLE,
                 durability=(q.QosDurability.TRANSIENT_LOCAL if transient_local
                             else q.QosDurability.VOLATILE),
                 deadline=infinite, lifespan=infinite, liveliness=q.QosLiveliness.AUTOMATIC,
                 liveliness_lease_duration=infinite, avoid_ros_namespace_conventions=False)


class BagWriter:
    """Write stereonav messages (decoded :class:`Pair`, :class:`Disparity`, :class:`CmdVel`
    and scans) into a new rosbag2 folder; :attr:`counts` says what went in per topic and
    :attr:`skipped` what could not (a map without a camera block, an undecodable pair)."""

    def __init__(self, path: str | Path, *, mounting: P.Mounting | None = None,
                 window: int = DEFAULT_WINDOW) -> None:
        rosbag2 = import_extra("rosbags.rosbag2", "ros2", "ROS 2 bags")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists: rosbag2 writes a new folder")
        self.mounting_fallback = mounting
        self.window = window
        self.counts: Counter[str] = Counter()
        self.skipped: Counter[str] = Counter()
        self._mounting: P.Mounting | None = None
        self._writer = rosbag2.Writer(self.path, version=BAG_VERSION,
                                      storage_plugin=rosbag2.StoragePlugin.MCAP)
        try:
            self._writer.open()
        except rosbag2.WriterError as exc:
            raise BagError(f"cannot write {self.path}: {exc}") from None
        self._connections: dict[str, Any] = {}

    def _put(self, topic: str, log_time_ns: int, data: bytes) -> None:
        conn = self._connections.get(topic)
        if conn is None:
            rtype = _TYPES[topic]
            conn = self._writer.add_connection(
                topic, rtype.ros_name, typestore=cdr.typestore(),
                offered_qos_profiles=[_qos(topic == TF_STATIC)])
            self._connections[topic] = conn
        self._writer.write(conn, log_time_ns, data)
        self.counts[topic] += 1

    def _tf(self, camera: Any, stamp_ns: int, log_time_ns: int) -> None:
        try:
            mounting = P.mounting_of(camera, self.mounting_fallback)
        except ValueError:
            self.skipped["implausible mounting"] += 1
            mounting = None
        if mounting is not None and self._mounting is None:
            self._put(TF_STATIC, log_time_ns, P.encode_tf_static(mounting, stamp_ns))
            self._mounting = mounting

    def add(self, msg: Any, log_time_ns: int) -> None:
        """One decoded stereonav message, received at ``log_time_ns``."""
        if isinstance(msg, Pair):
            self._pair(msg, log_time_ns)
        elif isinstance(msg, Disparity):
            self._disparity(msg, log_time_ns)
        elif isinstance(msg, CmdVel):
            self._put(CMD_VEL, log_time_ns,
                      cdr.encode_twist(msg.linear_x_mps, msg.angular_z_radps))
        elif isinstance(msg, Scan):
            self._scan(msg, log_time_ns)
        elif isinstance(msg, Odometry):
            self._put(ODOM, log_time_ns, P.encode_odometry(
                msg.x_m, msg.y_m, msg.yaw_rad, msg.linear_mps, msg.angular_radps, msg.stamp_ns))
        else:
            self.skipped[type(msg).__name__] += 1

    def _pair(self, pair: Pair, log_time_ns: int) -> None:
        try:
            left, right = images.pair_images(pair)
        except MessageError:
            self.skipped["pair"] += 1
            return
        self._tf(pair.camera, pair.stamp_ns, log_time_ns)
        for topic, img in ((LEFT_IMAGE, left), (RIGHT_IMAGE, right)):
            self._put(topic, log_time_ns,
                      cdr.encode_image(img, pair.stamp_ns, frame_id=P.OPTICAL_FRAME))
        if pair.camera is not None:
            fx, baseline = pair.camera.focal_px, pair.camera.baseline_m
            for topic, tx in ((LEFT_INFO, 0.0), (RIGHT_INFO, -fx * baseline)):
                self._put(topic, log_time_ns, cdr.encode_camera_info(
                    pair.width, pair.height, fx, pair.stamp_ns, tx=tx,
                    frame_id=P.OPTICAL_FRAME))

    def _disparity(self, d: Disparity, log_time_ns: int) -> None:
        if d.camera is None:
            self.skipped["disparity without camera"] += 1
            return
        self._tf(d.camera, d.stamp_ns, log_time_ns)
        self._put(DISPARITY, log_time_ns, P.encode_disparity_image(
            images.disparity_array(d), focal_px=d.camera.focal_px,
            baseline_m=d.camera.baseline_m, max_disparity=d.max_disparity,
            window=self.window, stamp_ns=d.stamp_ns))

    def _scan(self, scan: Scan, log_time_ns: int) -> None:
        try:
            data = P.encode_scan(scan)
        except ValueError:
            self.skipped["scan"] += 1
            return
        self._put(SCAN, log_time_ns, data)

    def close(self) -> None:
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_bag(path: str | Path) -> Iterator[tuple[str, str, int, Any]]:
    """(topic, ROS type, timestamp ns, message decoded by rosbags) of every message of a
    rosbag2 folder, in time order; BagError when it cannot be read."""
    rosbag2 = import_extra("rosbags.rosbag2", "ros2", "ROS 2 bags")
    try:
        with rosbag2.Reader(Path(path)) as reader:
            for conn, timestamp, raw in reader.messages():
                msg = cdr.typestore().deserialize_cdr(raw, conn.msgtype)
                yield conn.topic, conn.msgtype, int(timestamp), msg
    except rosbag2.ReaderError as exc:
        raise BagError(f"cannot read bag {path}: {exc}") from None

