"""Foxglove companions of stereonav messages, written next to them in MCAP recordings.

``foxglove/<robot>/left`` and ``foxglove/<robot>/disparity`` carry ``foxglove.CompressedImage``
(JSON encoding, JSON-schema, ``data`` base64 as Foxglove's JSON encoding expects; the left
image as JPEG, the disparity map as a PNG colour map with the excluded frame and the three
windows drawn); ``foxglove/<robot>/direction`` carries the direction as flat JSON (schema
``stereonav.Direction.v1``, JSON-schema), plottable field by field. Used by
:class:`stereonav.common.media.recording.Recorder` (``foxglove=True``).
"""

from __future__ import annotations

import base64
import dataclasses
import json
import logging
from typing import Any

import cv2

from stereonav.common.media import render
from stereonav.common.wire import messages

log = logging.getLogger(__name__)

PREFIX = "foxglove"

#: (topic, JSON schema, JSON message data) of one Foxglove message
Companion = tuple[str, dict[str, Any], bytes]

_TIME_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}

#: JSON schema of foxglove.CompressedImage (the fields Foxglove reads).
COMPRESSED_IMAGE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.CompressedImage",
    "description": "A compressed image",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "Timestamp of image"},
        "frame_id": {"type": "string", "description": "Frame of reference for the image"},
        "data": {
            "type": "string",
            "contentEncoding": "base64",
            "description": "Compressed image data",
        },
        "format": {"type": "string", "description": "Image format: jpeg, png, webp, avif"},
    },
    "required": ["timestamp", "frame_id", "data", "format"],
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


def topic(robot: str, what: str) -> str:
    """``foxglove/<robot>/<what>`` with what in left, disparity, direction."""
    return f"{PREFIX}/{robot}/{what}"


def stamp_time(stamp_ns: int) -> dict[str, int]:
    """Foxglove's ``time`` ({sec, nsec}) of a stamp in ns since the epoch (clamped at 0)."""
    stamp_ns = max(0, int(stamp_ns))
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def compressed_image_json(image: bytes, fmt: str, stamp_ns: int, frame_id: str) -> bytes:
    """A foxglove.CompressedImage message in Foxglove's JSON encoding (data in base64)."""
    return json.dumps(
        {
            "timestamp": stamp_time(stamp_ns),
            "frame_id": frame_id,
            "data": base64.b64encode(image).decode("ascii"),
            "format": fmt,
        },
        separators=(",", ":"),
    ).encode()


def direction_json(direction: messages.Direction) -> bytes:
    """The direction as flat JSON (``DIRECTION_JSON_SCHEMA``), for Foxglove's plot panels."""
    body = {"timestamp": stamp_time(direction.stamp_ns), **dataclasses.asdict(direction)}
    return json.dumps(body, separators=(",", ":")).encode()


def left_image_bytes(pair: messages.Pair, jpeg_quality: int) -> tuple[bytes, str]:
    """The left image as JPEG (or PNG) bytes, without re-encoding when already compressed."""
    if pair.encoding in ("jpeg", "jpg"):
        return bytes(pair.left), "jpeg"
    if pair.encoding == "png":
        return bytes(pair.left), "png"
    left, _ = messages.pair_images(pair)
    ok, buf = cv2.imencode(".jpg", left, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
    if not ok:
        raise ValueError("JPEG encoding of the left image failed")
    return buf.tobytes(), "jpeg"


def disparity_png(disp: messages.Disparity) -> bytes:
    """The disparity map as a PNG colour map, the excluded frame and the three windows drawn
    (as in ``stereonav view``); ValueError if it cannot be encoded."""
    colour = render.disparity_colormap(messages.disparity_array(disp), disp.max_disparity)
    render.draw_windows(colour, None)
    ok, png = cv2.imencode(".png", colour)
    if not ok:
        raise ValueError("PNG encoding of the disparity colour map failed")
    return png.tobytes()


def companions(kind: str, msg: Any, jpeg_quality: int = 85) -> list[Companion]:
    """The Foxglove-readable companions of one decoded bus message, as (topic, JSON schema,
    JSON data); empty (and one warning) when the message's image cannot be converted."""
    try:
        if kind == "pair":
            data, fmt = left_image_bytes(msg, jpeg_quality)
            return [(topic(msg.robot, "left"), COMPRESSED_IMAGE_SCHEMA,
                     compressed_image_json(data, fmt, msg.stamp_ns, f"{msg.robot}/left"))]
        if kind == "disparity":
            return [(topic(msg.robot, "disparity"), COMPRESSED_IMAGE_SCHEMA,
                     compressed_image_json(disparity_png(msg), "png", msg.stamp_ns,
                                           f"{msg.robot}/left"))]
        if kind == "direction":
            return [(topic(msg.robot, "direction"), DIRECTION_JSON_SCHEMA,
                     direction_json(msg))]
    except (messages.MessageError, ValueError, cv2.error) as exc:
        log.warning("no Foxglove image for %s seq %s: %s", kind, msg.seq, exc)
    return []
