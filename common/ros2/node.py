"""ROS 2 over Zenoh, the session side: a publisher a ROS 2 node using rmw_zenoh receives
like any ROS publisher, and the stereo image subscription behind
``camera --source ros2:LEFT,RIGHT``. The formats are the pure modules beside this one
(rmw_zenoh's design document, docs/design.md of github.com/ros2/rmw_zenoh); the Zenoh
entities are the bus's generic ones (:mod:`stereonav.common.bus.entities`).
"""

from __future__ import annotations

import argparse
import functools
import logging
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

from stereonav.common.bus.entities import (
    Publisher,
    Session,
    declare_subscriber,
    declare_token,
    session_id,
)
from stereonav.common.bus.session import undeclare_all
from stereonav.common.logic.counters import Counters
from stereonav.common.logic.stats import RateLimitedLog
from stereonav.common.ros2 import cdr
from stereonav.common.ros2 import perception as P
from stereonav.common.ros2 import rmw_zenoh as rz
from stereonav.common.ros2.errors import CdrError, Ros2UsageError
from stereonav.common.ros2.sync import (
    LEFT,
    RIGHT,
    StereoSync,
    check_camera_info,
    is_ros2_spec,
    parse_source_spec,
)
from stereonav.common.wire import messages
from stereonav.common.wire.messages import DEFAULT_MAX_HEIGHT, DEFAULT_MAX_WIDTH

__all__ = [
    "BRIDGE",
    "MODES",
    "RMW_ZENOH",
    "DecideRos2",
    "Ros2Node",
    "Ros2Publisher",
    "Ros2StereoSource",
    "Ros2Subscription",
    "add_ros2_output_arguments",
    "add_ros2_source_arguments",
    "check_ros2_output_arguments",
    "is_ros2_spec",
    "open_ros2_node",
]

log = logging.getLogger(__name__)

RMW_ZENOH, BRIDGE = "rmw-zenoh", "bridge"
MODES = (RMW_ZENOH, BRIDGE)
#: entity ids of our node's entities (the node is 0); any distinct numbers serve
PUBLISHER_ID = 1
#: sample-miss heartbeat of a reliable transient-local publisher (seconds)
HEARTBEAT_S = 1.0
SUBSCRIPTION_IDS = {f"{LEFT}/image": 11, f"{RIGHT}/image": 12, f"{LEFT}/info": 13,
                    f"{RIGHT}/info": 14}


# --------------------------------------------------------------------------- publisher

class Ros2Publisher:
    """Publish CDR payloads of one ROS 2 type on one topic.

    ``rmw-zenoh``: on ``<domain>/<topic>/<dds type>/<type hash>``, each sample with the
    attachment rmw_zenoh requires (sequence number from 1, source timestamp, GID), after
    declaring the node (``NN``) and publisher (``MP``) liveliness tokens, so that
    ``ros2 topic list`` / ``ros2 topic info`` show it. ``bridge``: plain CDR on
    ``<namespace>/<topic>`` for zenoh-bridge-ros2dds (which announces it to ROS itself).

    Several publishers of one node: pass the :class:`Ros2Node`'s ``node`` and a distinct
    ``entity_id`` (the node's token is then the node's to declare, not the publisher's).
    A ``transient_local`` QoS (``/tf_static``) is declared as rmw_zenoh declares it: a
    zenoh-ext advanced publisher with a cache of ``depth`` samples and publisher detection
    (and sample-miss heartbeats when reliable), so a subscriber joining later gets the
    last samples from the cache.
    """

    def __init__(self, session: Session, rtype: cdr.RosType, *, mode: str = RMW_ZENOH,
                 topic: str = "cmd_vel", domain: int = 0, namespace: str = "/",
                 node_name: str = "stereonav_drive", qos: rz.Qos | None = None,
                 attachment_format: str = rz.POSITIONAL,
                 clock: Callable[[], int] = time.time_ns, node: rz.Node | None = None,
                 entity_id: int = PUBLISHER_ID) -> None:
        if mode not in MODES:
            raise Ros2UsageError(f"ROS 2 mode must be one of {', '.join(MODES)}, got {mode!r}")
        if attachment_format not in rz.ATTACHMENT_FORMATS:
            raise Ros2UsageError(f"attachment format must be one of "
                                 f"{', '.join(rz.ATTACHMENT_FORMATS)}, got {attachment_format!r}")
        self.mode, self.rtype, self.qos = mode, rtype, qos or rz.Qos()
        self.attachment_format = attachment_format
        self._clock = clock
        self.seq = 0
        self.tokens: list[str] = []
        self._owned: list[Any] = []
        if mode == BRIDGE:
            self.topic = rz.qualified_topic(topic, namespace)
            self.key = rz.bridge_key(topic, namespace)
            self.gid = b""
        else:
            own_node = node is None
            self.node = node or rz.Node(domain, session_id(session), node_name, namespace)
            self.topic = self.node.topic(topic)
            self.key = rz.data_key(self.node.domain, self.topic, rtype.dds_name,
                                   rtype.type_hash)
            pub_token = rz.entity_token(self.node, entity_id, rz.PUBLISHER, topic,
                                        rtype.dds_name, rtype.type_hash, self.qos)
            self.tokens = [self.node.token(), pub_token] if own_node else [pub_token]
            self.gid = rz.gid_of(pub_token)
        cache = self.qos.depth if self.qos.transient_local and mode == RMW_ZENOH else None
        self._pub = Publisher(session, self.key, express=True, drop=True,
                              reliable=self.qos.reliability != "best_effort",
                              cache_depth=cache, heartbeat_s=HEARTBEAT_S)
        self._owned.append(self._pub)
        for token in self.tokens:
            self._owned.append(declare_token(session, token))

    def put(self, payload: bytes) -> int:
        """Publish one CDR payload; returns its sequence number (1, 2, ...)."""
        self.seq += 1
        if self.mode == BRIDGE:
            self._pub.put(payload)
        else:
            att = rz.Attachment(self.seq, self._clock(), self.gid)
            self._pub.put(payload, attachment=rz.encode_attachment(att, self.attachment_format))
        return self.seq

    def describe(self) -> dict[str, Any]:
        return {"mode": self.mode, "topic": self.topic, "type": self.rtype.ros_name,
                "key": self.key, "qos": self.qos.keyexpr(), "tokens": list(self.tokens),
                "gid": self.gid.hex() or None,
                "attachment": self.attachment_format if self.mode == RMW_ZENOH else None,
                "published": self.seq}

    def close(self) -> None:
        undeclare_all(*reversed(self._owned))
        self._owned.clear()


class Ros2Node:
    """One ROS 2 node over rmw_zenoh with several publishers: the node's ``NN`` token once,
    each publisher its own entity id (1, 2, ...), ``MP`` token and GID. Close it (or use it
    in a ``with`` block) to undeclare everything."""

    def __init__(self, session: Session, node_name: str, *, mode: str = RMW_ZENOH,
                 domain: int = 0, namespace: str = "/",
                 attachment_format: str = rz.POSITIONAL) -> None:
        if mode not in MODES:
            raise Ros2UsageError(f"ROS 2 mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.session, self.mode, self.namespace = session, mode, namespace
        self.node = rz.Node(domain, session_id(session), node_name, namespace)
        self.attachment_format = attachment_format
        self.publishers: list[Ros2Publisher] = []
        self.subscriptions: list[Ros2Subscription] = []
        self._entities = 0              # the node is entity 0, its publishers 1, 2, ...
        self._token = declare_token(session, self.node.token()) if mode == RMW_ZENOH else None

    def publisher(self, rtype: cdr.RosType, topic: str, qos: rz.Qos | None = None
                  ) -> Ros2Publisher:
        pub = Ros2Publisher(self.session, rtype, mode=self.mode, topic=topic, qos=qos,
                            namespace=self.namespace, node=self.node,
                            entity_id=self._next_entity_id(),
                            attachment_format=self.attachment_format)
        self.publishers.append(pub)
        return pub

    def _next_entity_id(self) -> int:
        self._entities += 1
        return self._entities

    def subscription(self, rtype: cdr.RosType, topic: str, decode: Callable[[bytes], Any],
                     on_value: Callable[[Any], None], *, counters: Counters | None = None,
                     qos: rz.Qos | None = None,
                     max_payload: int = 1 << 20) -> Ros2Subscription:
        """Subscribe to a ROS 2 topic (any type hash: Humble says TypeHashNotSupported) and
        announce it with an ``MS`` token; ``decode`` (a CdrError for a bad payload, counted
        by reason and logged at most once a second) turns each payload into what
        ``on_value`` gets. Bridge mode: the plain key zenoh-bridge-ros2dds routes to."""
        sub = Ros2Subscription(self, rtype, topic, decode, on_value, counters=counters,
                               qos=qos or rz.Qos("best_effort", 1),
                               entity_id=self._next_entity_id(),
                               max_payload=max_payload)
        self.subscriptions.append(sub)
        return sub

    def describe(self) -> dict[str, Any]:
        return {"node": self.node.token() if self.mode == RMW_ZENOH else None,
                "publishers": [p.describe() for p in self.publishers],
                "subscriptions": [s.describe() for s in self.subscriptions]}

    def close(self) -> None:
        undeclare_all(*reversed(self.subscriptions), *reversed(self.publishers), self._token)
        self.publishers.clear()
        self.subscriptions.clear()

    def __enter__(self) -> Ros2Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Ros2Subscription:
    """One ROS 2 topic in, decoded and validated (see :meth:`Ros2Node.subscription`)."""

    def __init__(self, node: Ros2Node, rtype: cdr.RosType, topic: str,
                 decode: Callable[[bytes], Any], on_value: Callable[[Any], None], *,
                 counters: Counters | None, qos: rz.Qos, entity_id: int,
                 max_payload: int) -> None:
        self.rtype, self.decode, self.on_value = rtype, decode, on_value
        self.counters, self.max_payload = counters, max_payload
        self.received = 0
        self.rejected = 0
        self._rejects = RateLimitedLog(log)
        self._owned: list[Any] = []
        session = node.session
        if node.mode == BRIDGE:
            self.topic = rz.qualified_topic(topic, node.namespace)
            self.key = rz.bridge_key(topic, node.namespace)
        else:
            self.topic = node.node.topic(topic)
            self.key = rz.data_key_any_hash(node.node.domain, self.topic, rtype.dds_name)
            token = rz.entity_token(node.node, entity_id, rz.SUBSCRIPTION, topic,
                                    rtype.dds_name, rtype.type_hash, qos)
            self._owned.append(declare_token(session, token))
        self._owned.insert(0, declare_subscriber(session, self.key, self._on_sample))

    def _on_sample(self, key: str, payload: bytes) -> None:
        try:
            if len(payload) > self.max_payload:
                raise CdrError("too_large", f"{self.rtype.ros_name} payload of "
                                            f"{len(payload)} bytes exceeds {self.max_payload}")
            value = self.decode(payload)
        except CdrError as exc:
            self.rejected += 1
            if self.counters is not None:
                self.counters.on_rejected(exc.reason, f"{self.topic}: {exc}")
            self._rejects.warning(exc.reason, "rejected %s on %s: %s", self.rtype.ros_name,
                                  self.topic, exc)
            return
        self.received += 1
        self.on_value(value)

    def describe(self) -> dict[str, Any]:
        return {"topic": self.topic, "type": self.rtype.ros_name, "key": self.key,
                "received": self.received, "rejected": self.rejected}

    def close(self) -> None:
        undeclare_all(*reversed(self._owned))
        self._owned.clear()


class DecideRos2:
    """The ROS 2 side of decide: the scan it plans on as a ``sensor_msgs/msg/LaserScan``
    (best effort, depth 5: the sensor-data QoS Nav2's costmaps subscribe with), the
    mounting of the maps' camera block on ``/tf_static`` (the same transforms the disparity
    service publishes, so either alone gives the tree), and ``nav_msgs/msg/Odometry`` in,
    handed on as stereonav ``Odometry`` payloads (``take(payload, now_ns)``, decide's own
    freshness checks). ``scan_topic``/``odom_topic``: None leaves that side out."""

    def __init__(self, session: Session, args: argparse.Namespace, robot: str, *,
                 take_odometry: Callable[[bytes, int], None] | None = None) -> None:
        self.robot = robot
        self.node = open_ros2_node(session, args)
        self.scan = (None if getattr(args, "scan_topic", None) is None else
                     self.node.publisher(P.LASER_SCAN, args.scan_topic,
                                         rz.Qos("best_effort", 5)))
        self.tf = self.node.publisher(P.TF_MESSAGE, "/tf_static",
                                      rz.Qos("reliable", 1, "transient_local"))
        self.mounting: Any = None
        self._take = take_odometry
        self._odom_seq = 0
        self.odom = None
        if take_odometry is not None and getattr(args, "odom_topic", None) is not None:
            self.odom = self.node.subscription(P.ODOMETRY, args.odom_topic, P.decode_odometry,
                                               self._on_odometry,
                                               max_payload=P.ODOMETRY_PAYLOAD_LIMIT)
        P.encode_laser_scan([1.0], angle_min_rad=0.0, angle_increment_rad=1.0,
                            range_min_m=0.1, range_max_m=2.0, stamp_ns=0)  # warm rosbags up

    def _on_odometry(self, odom: Any) -> None:
        assert self._take is not None
        self._odom_seq += 1
        self._take(messages.encode_odom(P.odometry_message(odom, robot=self.robot,
                                                            seq=self._odom_seq)),
                   time.time_ns())

    def publish(self, scan: Any, camera: Any = None) -> None:
        """One map's scan (a stereonav ``Scan`` message, or None) and its camera block."""
        try:
            mounting = P.mounting_of(camera)
        except ValueError:
            mounting = None
        if mounting is not None and mounting != self.mounting:
            self.tf.put(P.encode_tf_static(mounting, time.time_ns()))
            self.mounting = mounting
        if scan is not None and self.scan is not None:
            self.scan.put(P.encode_scan(scan))

    def describe(self) -> dict[str, Any]:
        return self.node.describe()

    def close(self) -> None:
        self.node.close()


def add_ros2_output_arguments(parser: argparse.ArgumentParser, node_name: str,
                              topics: dict[str, tuple[str, str]]) -> None:
    """The flags of a service's ROS 2 outputs: ``--ros2 rmw-zenoh|bridge``, ``--domain``,
    ``--namespace``, ``--node-name``, ``--attachment`` and one ``--<what>-topic`` per entry
    of ``topics`` (flag -> (default topic, what it carries))."""
    group = parser.add_argument_group("ROS 2 output (docs/ros2.md)")
    group.add_argument("--ros2", choices=MODES, default=None,
                       help="also publish ROS 2 messages: rmw-zenoh (ROS 2 nodes with "
                            "rmw_zenoh on this Zenoh network) or bridge (zenoh-bridge-ros2dds)")
    for flag, (default, what) in topics.items():
        group.add_argument(flag, default=default, metavar="TOPIC",
                           help=f"ROS 2 topic of the {what}; relative names go under "
                                f"--namespace (default {default})")
    group.add_argument("--domain", type=int, default=0, metavar="N",
                       help="ROS_DOMAIN_ID (default 0)")
    group.add_argument("--namespace", default="", metavar="NS",
                       help="ROS 2 namespace of the node (relative topics go under it)")
    group.add_argument("--node-name", default=node_name, metavar="NAME",
                       help="ROS 2 node name (default %(default)s)")
    group.add_argument("--attachment", choices=rz.ATTACHMENT_FORMATS, default=rz.POSITIONAL,
                       help="rmw_zenoh attachment format: positional (current releases, the "
                            "default) or labelled (older ones)")


def check_ros2_output_arguments(args: argparse.Namespace, topic_flags: tuple[str, ...]) -> None:
    """The ROS 2 flags' checks, before Zenoh (a bad one is a usage error, exit 2)."""
    rz.domain_id(args.domain)
    rz.node_name(args.node_name)
    for dest in topic_flags:
        rz.qualified_topic(getattr(args, dest), args.namespace or "/")


def open_ros2_node(session: Session, args: argparse.Namespace) -> Ros2Node:
    """The :class:`Ros2Node` the flags of :func:`add_ros2_output_arguments` describe."""
    return Ros2Node(session, args.node_name, mode=args.ros2, domain=args.domain,
                    namespace=args.namespace or "/", attachment_format=args.attachment)


# --------------------------------------------------------------------------- images in

def add_ros2_source_arguments(parser: argparse.ArgumentParser) -> None:
    """The flags of ``--source ros2:LEFT,RIGHT`` (camera)."""
    group = parser.add_argument_group("ROS 2 images (--source ros2:LEFT_TOPIC,RIGHT_TOPIC)")
    group.add_argument("--ros2-domain", type=int, default=0, metavar="N",
                       help="ROS_DOMAIN_ID of the image topics (default 0)")
    group.add_argument("--sync-tolerance-ms", type=float, default=0.0, metavar="MS",
                       help="pair left and right images whose header stamps differ by at "
                            "most MS (default 0: exact stamps, as hardware-synced drivers "
                            "give)")


class Ros2StereoSource:
    """Stereo pairs from two ROS 2 ``sensor_msgs/msg/Image`` topics over rmw_zenoh, paired
    by header stamp, with focal length and baseline from the sibling ``camera_info``
    topics when they are published. A live source (``kind`` = ``device``): iterating
    yields the freshest pair, waiting for the next one; an older pair not yet taken is
    dropped (counted). Undecodable or unpaired images are counted (the camera's status
    ``rejected``, ``dropped``) and logged at most once a second per reason.

    Construct it from the spec, then :meth:`attach` a session (and the service's
    counters) before iterating.
    """

    kind = "device"
    count = None

    def __init__(self, spec: str, *, domain: int = 0, tolerance_ms: float = 0.0,
                 max_size: tuple[int, int] = (DEFAULT_MAX_WIDTH, DEFAULT_MAX_HEIGHT)) -> None:
        self.spec = spec
        self.topics = parse_source_spec(spec)
        self.domain = rz.domain_id(domain)
        if not tolerance_ms >= 0.0:
            raise Ros2UsageError(f"--sync-tolerance-ms must be >= 0, got {tolerance_ms:g}")
        self.sync = StereoSync(round(tolerance_ms * 1e6))
        self.max_size = max_size
        self.counters: Counters | None = None
        self._rejects = RateLimitedLog(log)
        self._cond = threading.Condition()
        self._latest: Any = None
        self._closed = False
        self._owned: list[Any] = []
        self._index = 0
        self._stop: threading.Event | None = None

    def keys(self) -> dict[str, str]:
        """Subscription key per input (``left/image``, ``left/info``, ...)."""
        out = {}
        for name, topic in self._topics().items():
            rtype = cdr.IMAGE if name.endswith("/image") else cdr.CAMERA_INFO
            out[name] = rz.data_key_any_hash(self.domain, topic, rtype.dds_name)
        return out

    def _topics(self) -> dict[str, str]:
        out = {}
        for side, (image_topic, info_topic) in zip((LEFT, RIGHT), self.topics, strict=True):
            out[f"{side}/image"] = image_topic
            if info_topic is not None:
                out[f"{side}/info"] = info_topic
        return out

    def attach(self, session: Session, counters: Counters | None = None,
               stop: threading.Event | None = None,
               node_name: str = "stereonav_camera") -> None:
        """Subscribe (and announce the subscriptions to the ROS graph); iterating ends when
        ``stop`` is set or the source is closed."""
        self.counters = counters
        self._stop = stop
        node = rz.Node(self.domain, session_id(session), node_name)
        topics = self._topics()
        tokens = [node.token()]
        for name, key in self.keys().items():
            side, what = name.split("/")
            handler = self._on_image if what == "image" else self._on_info
            limit = (cdr.image_payload_limit(*self.max_size) if what == "image"
                     else cdr.CAMERA_INFO_PAYLOAD_LIMIT)
            self._owned.append(declare_subscriber(
                session, key, functools.partial(handler, side), max_payload=limit,
                on_too_large=functools.partial(self._too_large, f"{side} {what}")))
            rtype = cdr.IMAGE if what == "image" else cdr.CAMERA_INFO
            tokens.append(rz.entity_token(node, SUBSCRIPTION_IDS[name], rz.SUBSCRIPTION,
                                          topics[name], rtype.dds_name, rtype.type_hash,
                                          rz.Qos("best_effort", 5)))
        for token in tokens:
            self._owned.append(declare_token(session, token))
        log.info("ROS 2 images: %s", ", ".join(self.keys().values()))

    def _reject(self, exc: CdrError, what: str) -> None:
        if self.counters is not None:
            self.counters.on_rejected(exc.reason, f"{what}: {exc}")
        self._rejects.warning(exc.reason, "rejected %s: %s", what, exc)

    def _too_large(self, what: str, key: str, size: int, limit: int) -> None:
        self._reject(CdrError("too_large", f"payload of {size} bytes exceeds the limit {limit} "
                                           "(refused before it was copied)"), f"{what} on {key}")

    def _on_image(self, side: str, key: str, payload: bytes) -> None:
        before = self.sync.unpaired
        try:
            image = cdr.decode_image(payload, max_width=self.max_size[0],
                                     max_height=self.max_size[1])
            pair = self.sync.add(side, image)
        except CdrError as exc:
            self._reject(exc, f"{side} image on {key}")
            return
        unpaired = self.sync.unpaired - before
        if unpaired:
            detail = (f"{unpaired} image(s) without a partner within "
                      f"{self.sync.tolerance_ns / 1e6:g} ms")
            if self.counters is not None:
                self.counters.on_rejected("unpaired", detail)
            self._rejects.warning("unpaired", "unpaired ROS 2 images: %s", detail)
        if pair is None:
            return
        with self._cond:
            if self._latest is not None and self.counters is not None:
                self.counters.on_dropped()
            self._latest = pair
            self._cond.notify_all()

    def _on_info(self, side: str, key: str, payload: bytes) -> None:
        try:   # a bad one is refused: the camera block keeps the latest valid one
            self.sync.set_info(side, check_camera_info(side, cdr.decode_camera_info(payload),
                                                       self.max_size))
        except CdrError as exc:
            self._reject(exc, f"{side} camera_info on {key}")

    @property
    def camera(self) -> Any:
        """A :class:`~stereonav.common.wire.messages.Camera` from the CameraInfos, or None."""
        from stereonav.common.wire.messages import Camera

        got = self.sync.camera()
        return None if got is None else Camera(*got)

    def __iter__(self) -> Iterator[Any]:
        from stereonav.common.media.sources import Frame

        while True:
            with self._cond:
                while self._latest is None and not self._done():
                    self._cond.wait(0.1)
                if self._done():
                    return
                pair, self._latest = self._latest, None
            frame = Frame(pair.left.image, pair.right.image, self._index,
                          recorded_stamp_ns=pair.stamp_ns)
            self._index += 1
            yield frame

    def _done(self) -> bool:
        return self._closed or (self._stop is not None and self._stop.is_set())

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        undeclare_all(*reversed(self._owned))
        self._owned.clear()

    def __enter__(self) -> Ros2StereoSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def description(self) -> str:
        return f"ROS 2 images {self.topics[0][0]} + {self.topics[1][0]} (domain {self.domain})"

    def __repr__(self) -> str:
        return self.description
