"""Foxglove companions of stereonav messages: what Foxglove shows of each bus message, in
recordings (:class:`stereonav.common.media.recording.Recorder`, ``foxglove=True``) and live
(``stereonav foxglove``, tools/inspect/foxglove_live.py).

- ``foxglove/<robot>/left``: ``foxglove.CompressedImage`` (Foxglove's own protobuf schema,
  from the foxglove-sdk package), the left image as JPEG (a PNG or JPEG pair passes through
  unchanged);
- ``foxglove/<robot>/disparity``: ``foxglove.CompressedImage``, the disparity colour map as
  PNG with the excluded frame and the three windows drawn;
- ``foxglove/<robot>/direction``: the direction as flat JSON (schema
  ``stereonav.Direction.v1``, JSON schema), which Foxglove plots field by field;
- ``foxglove/<robot>/cmd_vel``: the velocity command as flat JSON (``stereonav.CmdVel.v1``);
- ``foxglove/<robot>/scan``: ``foxglove.LaserScan`` (protobuf), the scan in its frame
  ``stereonav_scan`` (start and end angles counter-clockwise, +inf free, NaN unknown);
- ``foxglove/<robot>/odom``: the odometry as flat JSON (``stereonav.Odometry.v1``).

Protobuf rather than Foxglove's JSON encoding for the images: no base64, so the companion
channels are 25 % smaller and encode 4 x faster (docs/benchmarks.md, "Recordings").
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import logging
from typing import Any, NamedTuple

import cv2

from stereonav.common.errors import import_extra
from stereonav.common.media import render
from stereonav.common.wire import images, messages

log = logging.getLogger(__name__)

PREFIX = "foxglove"
#: stereonav message kind -> the last chunk of its Foxglove topic
WHAT = {"pair": "left", "disparity": "disparity", "direction": "direction",
        "cmd_vel": "cmd_vel", "scan": "scan", "odom": "odom"}


class Companion(NamedTuple):
    """One Foxglove message: its topic, schema (name, encoding, bytes) and data."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str
    data: bytes


class ChannelSpec(NamedTuple):
    """What a Foxglove channel of one kind is declared with (see :func:`channel_spec`)."""

    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str


_TIME_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}

#: JSON schema of the direction as written for Foxglove (stereonav.Direction.v1 as JSON).
DIRECTION_JSON_SCHEMA: dict[str, Any] = {
    "title": "stereonav.Direction.v1",
    "description": "Steering decision of the decide service for one frame",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "stamp_ns of the decided frame"},
        "robot": {"type": "string"},
        "seq": {"type": "integer", "minimum": 0},
        "stamp_ns": {"type": "integer"},
        "angle_deg": {"type": "number", "description": "-30 (left) .. +30 (right)"},
        "backward": {"type": "number", "description": "move-backwards indicator 0..1"},
        "action": {"type": "string", "enum": list(messages.ACTIONS)},
        "left_pct": {"type": "number"},
        "center_pct": {"type": "number"},
        "right_pct": {"type": "number"},
        "latency_ms": {"type": "number"},
        "stale": {"type": "boolean", "description": "fail-safe stop (no fresh input)"},
        "reason": {"type": "string"},
    },
    "required": [
        "timestamp", "robot", "seq", "stamp_ns", "angle_deg", "backward", "action",
        "left_pct", "center_pct", "right_pct", "latency_ms", "stale",
    ],
}

#: JSON schema of the velocity command as written for Foxglove (stereonav.CmdVel.v1).
CMD_VEL_JSON_SCHEMA: dict[str, Any] = {
    "title": "stereonav.CmdVel.v1",
    "description": "Velocity command of the drive service (REP 103: x forward, +yaw left)",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "stamp_ns of the command"},
        "robot": {"type": "string"},
        "seq": {"type": "integer", "minimum": 0},
        "stamp_ns": {"type": "integer"},
        "linear_x_mps": {"type": "number"},
        "angular_z_radps": {"type": "number"},
        "stale": {"type": "boolean", "description": "fail-safe zero"},
        "reason": {"type": "string"},
    },
    "required": ["timestamp", "robot", "seq", "stamp_ns", "linear_x_mps", "angular_z_radps",
                 "stale"],
}

#: JSON schema of the odometry as written for Foxglove (stereonav.Odometry.v1).
ODOM_JSON_SCHEMA: dict[str, Any] = {
    "title": "stereonav.Odometry.v1",
    "description": "The robot's pose in its odometry frame and its velocities (REP 103)",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "stamp_ns of the pose"},
        "robot": {"type": "string"},
        "seq": {"type": "integer", "minimum": 0},
        "stamp_ns": {"type": "integer"},
        "x_m": {"type": "number"},
        "y_m": {"type": "number"},
        "yaw_rad": {"type": "number", "description": "counter-clockwise"},
        "linear_mps": {"type": "number"},
        "angular_radps": {"type": "number", "description": "positive = turning left"},
        "source": {"type": "string"},
    },
    "required": ["timestamp", "robot", "seq", "stamp_ns", "x_m", "y_m", "yaw_rad",
                 "linear_mps", "angular_radps"],
}

_JSON_SCHEMAS = {"direction": DIRECTION_JSON_SCHEMA, "cmd_vel": CMD_VEL_JSON_SCHEMA,
                 "odom": ODOM_JSON_SCHEMA}


def topic(robot: str, what: str) -> str:
    """``foxglove/<robot>/<what>`` with what in left, disparity, direction, cmd_vel, scan,
    odom."""
    return f"{PREFIX}/{robot}/{what}"


def topic_for(kind: str, robot: str) -> str | None:
    """The Foxglove topic of a stereonav message kind (None: no companion)."""
    what = WHAT.get(kind)
    return None if what is None else topic(robot, what)


def available() -> bool:
    """Whether foxglove-sdk (the foxglove extra) is installed: Foxglove's image channels
    are made with its messages."""
    return importlib.util.find_spec("foxglove") is not None


def _messages() -> Any:
    return import_extra("foxglove.messages", "foxglove", "Foxglove image channels")


def stamp_time(stamp_ns: int) -> dict[str, int]:
    """Foxglove's ``time`` ({sec, nsec}) of a stamp in ns since the epoch (clamped at 0)."""
    stamp_ns = max(0, int(stamp_ns))
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def channel_spec(kind: str) -> ChannelSpec | None:
    """Schema and message encoding of the Foxglove channel of ``kind`` (None: none)."""
    if kind in ("pair", "disparity"):
        schema = _messages().CompressedImage.get_schema()
        return ChannelSpec(schema.name, schema.encoding, bytes(schema.data), "protobuf")
    if kind == "scan":
        schema = _messages().LaserScan.get_schema()
        return ChannelSpec(schema.name, schema.encoding, bytes(schema.data), "protobuf")
    if kind in _JSON_SCHEMAS:
        spec = _JSON_SCHEMAS[kind]
        return ChannelSpec(spec["title"], "jsonschema", json.dumps(spec).encode(), "json")
    return None


def compressed_image(image: bytes, fmt: str, stamp_ns: int, frame_id: str) -> bytes:
    """A foxglove.CompressedImage message, protobuf-encoded (Foxglove's own schema)."""
    fm = _messages()
    t = stamp_time(stamp_ns)
    return bytes(fm.CompressedImage(timestamp=fm.Timestamp(t["sec"], t["nsec"]),
                                    frame_id=frame_id, data=image, format=fmt).encode())


def laser_scan(scan: messages.Scan) -> bytes:
    """A foxglove.LaserScan message, protobuf-encoded: the rays from ``start_angle`` to
    ``end_angle`` (counter-clockwise, as the Scan's), in the Scan's frame."""
    fm = _messages()
    t = stamp_time(scan.stamp_ns)
    end = scan.angle_min_rad + (scan.ranges_m.size - 1) * scan.angle_increment_rad
    return bytes(fm.LaserScan(timestamp=fm.Timestamp(t["sec"], t["nsec"]),
                              frame_id=scan.frame_id, start_angle=scan.angle_min_rad,
                              end_angle=end, ranges=[float(r) for r in scan.ranges_m],
                              intensities=[]).encode())


def flat_json(msg: messages.Direction | messages.CmdVel | messages.Odometry) -> bytes:
    """A direction, velocity command or odometry as flat JSON with a Foxglove
    ``timestamp``."""
    body = {"timestamp": stamp_time(msg.stamp_ns), **dataclasses.asdict(msg)}
    return json.dumps(body, separators=(",", ":")).encode()


def left_image_bytes(pair: messages.Pair, jpeg_quality: int) -> tuple[bytes, str]:
    """The left image as JPEG (or PNG) bytes, without re-encoding when already compressed."""
    if pair.encoding in ("jpeg", "jpg"):
        return bytes(pair.left), "jpeg"
    if pair.encoding == "png":
        return bytes(pair.left), "png"
    left, _ = images.pair_images(pair)
    ok, buf = cv2.imencode(".jpg", left, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    if not ok:
        raise ValueError("JPEG encoding of the left image failed")
    return buf.tobytes(), "jpeg"


def disparity_png(disp: messages.Disparity) -> bytes:
    """The disparity map as a PNG colour map, the excluded frame and the three windows drawn
    (as in ``stereonav view``); ValueError if it cannot be encoded."""
    colour = render.disparity_colormap(images.disparity_array(disp), disp.max_disparity)
    render.draw_windows(colour, None)
    ok, png = cv2.imencode(".png", colour)
    if not ok:
        raise ValueError("PNG encoding of the disparity colour map failed")
    return png.tobytes()


def message_data(kind: str, msg: Any, jpeg_quality: int = 85) -> bytes:
    """The Foxglove message of one decoded bus message (ValueError / MessageError if its
    image cannot be converted; KeyError for a kind without a companion)."""
    if kind == "pair":
        data, fmt = left_image_bytes(msg, jpeg_quality)
        return compressed_image(data, fmt, msg.stamp_ns, f"{msg.robot}/left")
    if kind == "disparity":
        return compressed_image(disparity_png(msg), "png", msg.stamp_ns, f"{msg.robot}/left")
    if kind == "scan":
        return laser_scan(msg)
    if kind in _JSON_SCHEMAS:
        return flat_json(msg)
    raise KeyError(kind)


def companions(kind: str, msg: Any, jpeg_quality: int = 85) -> list[Companion]:
    """The Foxglove-readable companions of one decoded bus message; empty (and one warning)
    when the message's image cannot be converted."""
    spec = channel_spec(kind)
    name = topic_for(kind, getattr(msg, "robot", ""))
    if spec is None or name is None:
        return []
    try:
        data = message_data(kind, msg, jpeg_quality)
    except (messages.MessageError, ValueError, cv2.error) as exc:
        log.warning("no Foxglove image for %s seq %s: %s", kind, msg.seq, exc)
        return []
    return [Companion(name, *spec, data)]
