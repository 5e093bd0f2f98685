"""stereonav bus messages: Pair, Disparity, Direction, CmdVel, Scan, Odometry as versioned
msgpack maps.

The wire format is specified for every language in docs/messages.md; this module is the
Python implementation. Each message is one msgpack map with string keys, always carrying
``v`` (format version), ``robot``, ``seq`` and ``stamp_ns`` (capture time, ns since the Unix
epoch; ``seq`` and ``stamp_ns`` are carried unchanged from the pair to the decision). The
Zenoh key says which type a message is; there is no type field.

Payloads from the bus are untrusted: every ``decode_*`` validates fully and raises
:class:`MessageError` whose ``.reason`` is a short, stable counter key (see ``REASONS``).
Every ``encode_*`` runs the same validation, so we never publish what we would reject.
Unknown extra fields are ignored (forward compatibility); an unknown ``v`` is rejected.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np

from stereonav.common.wire import keys
from stereonav.common.wire.errors import MessageError as MessageError

VERSION = 1
ZENOH_ENCODING = "application/msgpack"

PAIR = "pair"
DISPARITY = "disparity"
DIRECTION = "direction"
CMD_VEL = "cmd_vel"
SCAN = "scan"
ODOM = "odom"
KINDS = (PAIR, DISPARITY, DIRECTION, CMD_VEL, SCAN, ODOM)
_SCHEMA_TYPES = {PAIR: "Pair", DISPARITY: "Disparity", DIRECTION: "Direction",
                 CMD_VEL: "CmdVel", SCAN: "Scan", ODOM: "Odometry"}

#: Pair encodings: raw 8-bit gray, raw 8-bit BGR (interleaved), or compressed file bytes.
ENCODINGS = ("mono8", "bgr8", "png", "jpeg")
RAW_CHANNELS = {"mono8": 1, "bgr8": 3}
#: Direction actions; ``stop`` is the fail-safe (``stale``) or an explicit stop.
ACTIONS = ("forward", "left", "right", "backward", "stop")

MAX_WIDTH = 4096
MAX_HEIGHT = 4096
#: the largest image the services accept unless ``--max-size`` says more: what a stereo
#: camera typically sends per eye (a larger camera needs ``--max-size``)
DEFAULT_MAX_WIDTH = 1920
DEFAULT_MAX_HEIGHT = 1200
#: Largest integer accepted for seq / stamp_ns (fits both int64 and uint64).
MAX_INT = 2**63 - 1
MAX_DISPARITY_LIMIT = 256        # data is uint8: values 0..255
MAX_REASON_LENGTH = 1024
MAX_TIMINGS = 64
MAX_NAME_LENGTH = 64             # timings_ms stage names
PAYLOAD_SLACK = 64 * 1024        # room for the non-image fields of a payload
DIRECTION_PAYLOAD_LIMIT = 64 * 1024
CMD_VEL_PAYLOAD_LIMIT = 64 * 1024
#: largest |linear_x_mps| / |angular_z_radps| a CmdVel may carry (a sanity bound, not a limit
#: of any robot: the drive service's own limits are far below)
MAX_CMD_VEL = 100.0
#: Scan: at most this many rays (one per image column of the largest image)
MAX_RANGES = 4096
SCAN_PAYLOAD_LIMIT = 4 * MAX_RANGES + PAYLOAD_SLACK
ODOM_PAYLOAD_LIMIT = 64 * 1024
#: largest range_max_m of a Scan, and |x_m|, |y_m| of an Odometry (sanity bounds, metres)
MAX_RANGE_M = 1000.0
MAX_POSITION_M = 1.0e7
#: longest Scan ``frame_id`` / Odometry ``source``
MAX_LABEL_LENGTH = 64
#: the frame of every Scan stereonav publishes (docs/messages.md, docs/ros2.md)
SCAN_FRAME = "stereonav_scan"
#: the camera block's mounting bounds: height (m), pitch (degrees), offsets (m)
MAX_MOUNT_HEIGHT_M = 100.0
MAX_MOUNT_OFFSET_M = 100.0
MAX_PITCH_DEG = 90.0

#: Every ``MessageError.reason`` (stable: services count rejections under these keys).
REASONS = (
    "not_msgpack",         # payload is not exactly one msgpack value
    "not_a_map",           # msgpack, but not a map
    "bad_version",         # ``v`` is not an integer this receiver understands
    "missing_field",       # a required field is absent (e.g. a Direction on the pair key)
    "bad_field",           # a field has the wrong type or is out of range
    "bad_encoding",        # Pair ``encoding`` unknown, or png/jpeg of an unsupported pixel type
    "size_mismatch",       # width x height x channels does not match the bytes / the image
    "pair_size_mismatch",  # left and right differ in size
    "too_large",           # beyond a size limit (checked before decoding or allocating)
    "decode_failed",       # png/jpeg bytes that cannot be decoded
)


@dataclass(frozen=True)
class Camera:
    """Calibration passed along with the images: focal length (pixels) and baseline (metres),
    and optionally the rig's mounting on the robot: ``height_m`` (optical centre above the
    ground), ``pitch_deg`` (positive = looking down: ROS pitch about y-left),
    ``mount_x_m``/``mount_y_m`` (the camera's position in ``base_link``: x forward, y left).
    None = not given (older publishers send only focal length and baseline)."""

    focal_px: float
    baseline_m: float
    height_m: float | None = None
    pitch_deg: float | None = None
    mount_x_m: float | None = None
    mount_y_m: float | None = None

    @property
    def mounted(self) -> bool:
        """True when the height is known (pitch and offsets default to 0): enough to find
        the ground plane."""
        return self.height_m is not None


@dataclass(frozen=True)
class View:
    """How well the camera sees (stereonav.common.method.blindness): the worst of the three
    windows' share of pixels with a gray-level gradient (``textured_pct``) and adjacent-
    pixel correlation (``correlation``, -1..1), and the windows' share of pixels passing
    the stereo's left-right check (``confident_pct``)."""

    textured_pct: float
    confident_pct: float
    correlation: float = 1.0


@dataclass(frozen=True)
class Pair:
    robot: str
    seq: int
    stamp_ns: int
    width: int
    height: int
    encoding: str
    #: decoded pairs hold read-only views into the payload (no copy), built ones bytes
    left: bytes | memoryview
    right: bytes | memoryview
    camera: Camera | None = None
    recorded_stamp_ns: int | None = None


@dataclass(frozen=True)
class Disparity:
    robot: str
    seq: int
    stamp_ns: int
    width: int
    height: int
    max_disparity: int
    data: bytes | memoryview   # a view into the payload when decoded (no copy)
    timings_ms: dict[str, float] = field(default_factory=dict)
    camera: Camera | None = None
    #: what the view gave the stereo (optional, version 1 readers pass it over): the worst
    #: window's shares of textured pixels and of confident matches; decide stops on a
    #: blind view (docs/messages.md section 3, stereonav.common.method.blindness)
    view: View | None = None


@dataclass(frozen=True)
class Direction:
    robot: str
    seq: int
    stamp_ns: int
    angle_deg: float
    backward: float
    action: str
    left_pct: float
    center_pct: float
    right_pct: float
    latency_ms: float
    stale: bool = False
    reason: str = ""
    #: optional velocity a planner asks for (REP 103; None: not given, the drive policy
    #: turns ``action``/``angle_deg`` into velocity as before)
    linear_mps: float | None = None
    angular_radps: float | None = None


@dataclass(frozen=True)
class CmdVel:
    """A velocity command for a differential-drive base (ROS REP 103: x forward, positive
    yaw turns left). ``seq`` counts the drive service's commands from 0, ``stamp_ns`` is
    when it was sent; ``stale`` marks a fail-safe zero (stale or missing decisions, or the
    service exiting), with its ``reason``."""

    robot: str
    seq: int
    stamp_ns: int
    linear_x_mps: float
    angular_z_radps: float
    stale: bool = False
    reason: str = ""


@dataclass(frozen=True, eq=False)
class Scan:
    """A planar range scan from one disparity map (the semantics of sensor_msgs/LaserScan):
    ray ``i`` points at ``angle_min_rad + i * angle_increment_rad`` (counter-clockwise, REP
    103: index 0 is the rightmost ray), ``ranges_m[i]`` is the horizontal range of the
    nearest obstacle on it, ``+inf`` seen free to ``range_max_m``, NaN unknown. ``seq`` and
    ``stamp_ns`` are the map's (the pair's capture time). ``ranges_m`` is a float32 array
    (read-only, a view of the payload, when decoded). Optional (None: not sent, as by
    older publishers): ``camera``, the map's camera block (focal length, baseline, the
    mounting: where in ``base_link`` the scan's origin is), and ``max_disparity``, the
    map's; with both a receiver knows the rig's nearest measurable range and its blind
    left band (the safety monitor takes them from here)."""

    robot: str
    seq: int
    stamp_ns: int
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray
    frame_id: str = SCAN_FRAME
    camera: Camera | None = None
    max_disparity: int | None = None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scan):
            return NotImplemented
        return (self.robot, self.seq, self.stamp_ns, self.angle_min_rad,
                self.angle_increment_rad, self.range_min_m, self.range_max_m,
                self.frame_id, self.camera, self.max_disparity) == (
                    other.robot, other.seq, other.stamp_ns, other.angle_min_rad,
                    other.angle_increment_rad, other.range_min_m, other.range_max_m,
                    other.frame_id, other.camera, other.max_disparity) \
            and np.array_equal(self.ranges_m, other.ranges_m, equal_nan=True)

    __hash__ = None  # type: ignore[assignment]


@dataclass(frozen=True)
class Odometry:
    """The robot's pose in its odometry frame (x forward at the start, y left, yaw
    counter-clockwise, REP 103) and its velocities, at ``stamp_ns``; ``seq`` counts the
    publisher's messages; ``source`` says who integrated it (``sim``, ``drive``,
    ``ros2`` ...)."""

    robot: str
    seq: int
    stamp_ns: int
    x_m: float
    y_m: float
    yaw_rad: float
    linear_mps: float
    angular_radps: float
    source: str = ""


Message = Pair | Disparity | Direction | CmdVel | Scan | Odometry
_CLASSES: dict[str, type] = {PAIR: Pair, DISPARITY: Disparity, DIRECTION: Direction,
                             CMD_VEL: CmdVel, SCAN: Scan, ODOM: Odometry}


# --------------------------------------------------------------------------- names

def _check_kind(kind: str) -> str:
    if kind not in _SCHEMA_TYPES:
        raise ValueError(f"unknown message kind {kind!r}: use one of {', '.join(KINDS)}")
    return kind


def schema_name(kind: str, version: int = VERSION) -> str:
    """Schema name of a message kind, e.g. ``schema_name("pair") == "stereonav.Pair.v1"``."""
    return f"{keys.PREFIX}.{_SCHEMA_TYPES[_check_kind(kind)]}.v{version}"


def encoding_string(kind: str) -> str:
    """The Zenoh encoding as a string, e.g. ``application/msgpack;stereonav.Pair.v1``."""
    return f"{ZENOH_ENCODING};{schema_name(kind)}"


def kind_of(msg: Message) -> str:
    """``"pair"``, ``"disparity"``, ``"direction"``, ``"cmd_vel"``, ``"scan"`` or ``"odom"``
    for a message object."""
    for kind, cls in _CLASSES.items():
        if isinstance(msg, cls):
            return kind
    raise TypeError(f"not a stereonav message: {type(msg).__name__}")


# --------------------------------------------------------------------------- field checks

def _fail(reason: str, detail: str) -> MessageError:
    return MessageError(reason, detail)


_MISSING = object()


def _field(m: Mapping[Any, Any], name: str, required: bool) -> Any:
    value = m.get(name, _MISSING)
    if value is _MISSING or value is None:
        if required:
            raise _fail("missing_field", f"missing field {name!r}")
        return _MISSING
    return value


def _int(m: Mapping[Any, Any], name: str, lo: int, hi: int, required: bool = True) -> int | None:
    value = _field(m, name, required)
    if value is _MISSING:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise _fail("bad_field", f"field {name!r} must be an integer, got {type(value).__name__}")
    value = int(value)
    if not lo <= value <= hi:
        raise _fail("bad_field", f"field {name!r} = {value} is outside {lo}..{hi}")
    return value


def _float(m: Mapping[Any, Any], name: str, lo: float = -math.inf, hi: float = math.inf,
           required: bool = True, lo_open: bool = False) -> float | None:
    value = _field(m, name, required)
    if value is _MISSING:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise _fail("bad_field", f"field {name!r} must be a number, got {type(value).__name__}")
    value = float(value)
    if not math.isfinite(value):
        raise _fail("bad_field", f"field {name!r} must be finite, got {value}")
    if value < lo or value > hi or (lo_open and value == lo):
        low = f"({lo}" if lo_open else f"[{lo}"
        raise _fail("bad_field", f"field {name!r} = {value} is outside {low}, {hi}]")
    return value


def _str(m: Mapping[Any, Any], name: str, required: bool = True,
         max_length: int = MAX_REASON_LENGTH) -> str | None:
    value = _field(m, name, required)
    if value is _MISSING:
        return None
    if not isinstance(value, str):
        raise _fail("bad_field", f"field {name!r} must be a string, got {type(value).__name__}")
    if len(value) > max_length:
        raise _fail("bad_field", f"field {name!r} is longer than {max_length} characters")
    return value


def _bool(m: Mapping[Any, Any], name: str, required: bool = True) -> bool | None:
    value = _field(m, name, required)
    if value is _MISSING:
        return None
    if not isinstance(value, bool | np.bool_):
        raise _fail("bad_field", f"field {name!r} must be a boolean, got {type(value).__name__}")
    return bool(value)


def _bytes(m: Mapping[Any, Any], name: str) -> bytes | bytearray | memoryview:
    value = _field(m, name, True)
    if not isinstance(value, bytes | bytearray | memoryview):
        raise _fail("bad_field", f"field {name!r} must be binary (msgpack bin), "
                                 f"got {type(value).__name__}")
    return value


def _map(m: Mapping[Any, Any], name: str, required: bool = True) -> Mapping[Any, Any] | None:
    value = _field(m, name, required)
    if value is _MISSING:
        return None
    if not isinstance(value, Mapping):
        raise _fail("bad_field", f"field {name!r} must be a map, got {type(value).__name__}")
    return value


def _robot(m: Mapping[Any, Any]) -> str:
    robot = _str(m, "robot", max_length=keys.MAX_ID_LENGTH)
    try:
        return keys.validate_robot(robot)  # type: ignore[arg-type]
    except ValueError as exc:
        raise _fail("bad_field", f"field 'robot': {exc}") from None


def _header(m: Any, kind: str) -> tuple[str, int, int]:
    if not isinstance(m, Mapping):
        raise _fail("not_a_map", f"{kind} payload must be a msgpack map, got {type(m).__name__}")
    if "v" not in m or m["v"] is None:
        raise _fail("missing_field", "missing field 'v' (format version)")
    v = m["v"]
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or int(v) != VERSION:
        raise _fail("bad_version", f"{kind} version v={v!r}, this receiver understands "
                                   f"v={VERSION} only")
    robot = _robot(m)
    seq = _int(m, "seq", 0, MAX_INT)
    stamp_ns = _int(m, "stamp_ns", 0, MAX_INT)
    return robot, seq, stamp_ns  # type: ignore[return-value]


def _camera(m: Mapping[Any, Any]) -> Camera | None:
    cam = _map(m, "camera", required=False)
    if cam is None:
        return None
    try:
        return Camera(
            focal_px=_float(cam, "focal_px", 0.0, lo_open=True),  # type: ignore[arg-type]
            baseline_m=_float(cam, "baseline_m", 0.0, lo_open=True),  # type: ignore[arg-type]
            height_m=_float(cam, "height_m", 0.0, MAX_MOUNT_HEIGHT_M, required=False,
                            lo_open=True),
            pitch_deg=_float(cam, "pitch_deg", -MAX_PITCH_DEG, MAX_PITCH_DEG, required=False),
            mount_x_m=_float(cam, "mount_x_m", -MAX_MOUNT_OFFSET_M, MAX_MOUNT_OFFSET_M,
                             required=False),
            mount_y_m=_float(cam, "mount_y_m", -MAX_MOUNT_OFFSET_M, MAX_MOUNT_OFFSET_M,
                             required=False),
        )
    except MessageError as exc:
        raise _fail(exc.reason, f"camera: {exc.detail}") from None


def _size(m: Mapping[Any, Any], max_width: int, max_height: int) -> tuple[int, int]:
    width = _int(m, "width", 1, MAX_INT)
    height = _int(m, "height", 1, MAX_INT)
    if width > max_width or height > max_height:  # type: ignore[operator]
        raise _fail("too_large", f"{width}x{height} exceeds the limit {max_width}x{max_height}")
    return width, height  # type: ignore[return-value]


# --------------------------------------------------------------------------- image headers

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# SOF markers that carry the frame size (not DHT C4, JPG C8, DAC CC).
_JPEG_SOF = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_JPEG_STANDALONE = frozenset([0x01, *range(0xD0, 0xD9)])


def image_size(data: bytes | bytearray | memoryview, encoding: str) -> tuple[int, int] | None:
    """(width, height) read from a png/jpeg header without decoding, or None if unreadable."""
    buf = memoryview(data)
    if encoding == "png":
        if len(buf) < 24 or bytes(buf[:8]) != _PNG_SIGNATURE or bytes(buf[12:16]) != b"IHDR":
            return None
        width, height = struct.unpack(">II", buf[16:24])
        return (width, height) if width and height else None
    if encoding == "jpeg":
        n = len(buf)
        if n < 4 or buf[0] != 0xFF or buf[1] != 0xD8:
            return None
        pos = 2
        while pos + 4 <= n:
            if buf[pos] != 0xFF:
                return None
            marker = buf[pos + 1]
            if marker == 0xFF:       # fill byte
                pos += 1
                continue
            if marker in _JPEG_STANDALONE:
                pos += 2
                continue
            if marker in (0xD9, 0xDA):   # end of image / start of scan before any frame header
                return None
            length = (buf[pos + 2] << 8) | buf[pos + 3]
            if length < 2:
                return None
            if marker in _JPEG_SOF:
                if pos + 9 > n or length < 7:
                    return None
                height = (buf[pos + 5] << 8) | buf[pos + 6]
                width = (buf[pos + 7] << 8) | buf[pos + 8]
                return (width, height) if width and height else None
            pos += 2 + length
        return None
    raise ValueError(f"no header to read for encoding {encoding!r}")


# --------------------------------------------------------------------------- payload

def pair_payload_limit(max_width: int = MAX_WIDTH, max_height: int = MAX_HEIGHT) -> int:
    """Largest Pair payload accepted: two bgr8 images of the maximum size, plus slack."""
    return 2 * 3 * max_width * max_height + PAYLOAD_SLACK


def disparity_payload_limit(max_width: int = MAX_WIDTH, max_height: int = MAX_HEIGHT) -> int:
    """Largest Disparity payload accepted: one uint8 map of the maximum size, plus slack."""
    return max_width * max_height + PAYLOAD_SLACK


def _as_buffer(payload: Any) -> bytes | bytearray | memoryview:
    if isinstance(payload, bytes | bytearray | memoryview):
        return payload
    to_bytes = getattr(payload, "to_bytes", None)   # zenoh.ZBytes
    if callable(to_bytes):
        data = to_bytes()
        if isinstance(data, bytes | bytearray | memoryview):
            return data
    raise TypeError(f"payload must be bytes-like or zenoh.ZBytes, got {type(payload).__name__}")


def _unpack(payload: Any, kind: str, limit: int) -> dict[Any, Any]:
    """The known fields of one payload as a dict (section 3 of docs/messages.md).

    Bounded: the payload size is checked first; then the top-level map (and the nested
    maps of ``kind``) is walked header by header, and only the fields of ``kind`` are
    built, and only when they hold a scalar, a string or a bin, whose cost is their bytes.
    Unknown fields, of any msgpack type (ext codes included), are passed over unread, and
    a container where a single value belongs is walked by msgpack without building
    anything (``Unpacker.skip``) and stands in as an :data:`_UNBUILT` value: whatever a
    payload holds, decoding it costs about its known fields' bytes.
    """
    buf = _as_buffer(payload)
    view = memoryview(buf).cast("B")
    size = view.nbytes
    if size > limit:
        raise _fail("too_large", f"{kind} payload of {size} bytes exceeds the limit {limit}")
    if size == 0:
        raise _fail("not_msgpack", f"empty {kind} payload")
    try:
        if _map_header(view, 0) is None:
            if _end_of(view, 0) != size:
                raise msgpack.exceptions.ExtraData(None, b"")
            raise _fail("not_a_map", f"{kind} payload must be a msgpack map, got "
                                     f"{_type_name(view[0])}")
        out, end = _read_map(view, 0, _FIELDS[kind])
        if end != size:
            raise msgpack.exceptions.ExtraData(None, b"")
        return out
    except MessageError:
        raise
    except (ValueError, TypeError, IndexError, msgpack.exceptions.UnpackException) as exc:
        # msgpack's FormatError / StackError carry no text: name what they mean
        detail = str(exc).strip() or _MSGPACK_ERRORS.get(type(exc).__name__,
                                                         type(exc).__name__)
        if isinstance(exc, msgpack.exceptions.ExtraData):
            detail = "extra data after the msgpack value"
        elif isinstance(exc, IndexError | msgpack.exceptions.OutOfData):
            detail = "truncated"
        raise _fail("not_msgpack", f"{kind} payload is not one msgpack value: {detail}") from None


#: per kind: field name -> None (a value) or the field names of a nested map (``_ANY``:
#: keep every entry, as in ``timings_ms``); fields not listed are passed over unread
_ANY = frozenset({"*"})
#: the camera block's fields, in the order stereonav writes them
CAMERA_FIELDS = ("focal_px", "baseline_m", "height_m", "pitch_deg", "mount_x_m", "mount_y_m")
_CAMERA = frozenset(CAMERA_FIELDS)
_HEADER: dict[str, frozenset[str] | None] = {"v": None, "robot": None, "seq": None,
                                             "stamp_ns": None}
_FIELDS: dict[str, dict[str, frozenset[str] | None]] = {
    PAIR: {**_HEADER, "width": None, "height": None, "encoding": None, "left": None,
           "right": None, "camera": _CAMERA, "recorded_stamp_ns": None},
    DISPARITY: {**_HEADER, "width": None, "height": None, "max_disparity": None,
                "data": None, "timings_ms": _ANY, "camera": _CAMERA,
                "view": frozenset({"textured_pct", "confident_pct", "correlation"})},
    DIRECTION: {**_HEADER, "angle_deg": None, "backward": None, "action": None,
                "inputs": frozenset({"left_pct", "center_pct", "right_pct"}),
                "latency_ms": None, "stale": None, "reason": None, "linear_mps": None,
                "angular_radps": None},
    CMD_VEL: {**_HEADER, "linear_x_mps": None, "angular_z_radps": None, "stale": None,
              "reason": None},
    SCAN: {**_HEADER, "angle_min_rad": None, "angle_increment_rad": None,
           "range_min_m": None, "range_max_m": None, "ranges_m": None, "frame_id": None,
           "camera": _CAMERA, "max_disparity": None},
    ODOM: {**_HEADER, "x_m": None, "y_m": None, "yaw_rad": None, "linear_mps": None,
           "angular_radps": None, "source": None},
}

# msgpack type bytes: total size of fixed-size values, and (length bytes, extra bytes) of
# the sized ones (str, bin, ext: the ext's type byte is the extra one)
_FIXED = {0xC0: 1, 0xC2: 1, 0xC3: 1, 0xCA: 5, 0xCB: 9, 0xCC: 2, 0xCD: 3, 0xCE: 5, 0xCF: 9,
          0xD0: 2, 0xD1: 3, 0xD2: 5, 0xD3: 9, 0xD4: 3, 0xD5: 4, 0xD6: 6, 0xD7: 10, 0xD8: 18}
_SIZED = {0xC4: (1, 0), 0xC5: (2, 0), 0xC6: (4, 0), 0xD9: (1, 0), 0xDA: (2, 0),
          0xDB: (4, 0), 0xC7: (1, 1), 0xC8: (2, 1), 0xC9: (4, 1)}


def _is_map(byte: int) -> bool:
    return 0x80 <= byte <= 0x8F or byte in (0xDE, 0xDF)


def _type_name(byte: int) -> str:
    """The Python type msgpack would give a value starting with ``byte``."""
    if byte <= 0x7F or byte >= 0xE0 or 0xCC <= byte <= 0xD3:
        return "int"
    if _is_map(byte):
        return "dict"
    if 0x90 <= byte <= 0x9F or byte in (0xDC, 0xDD):
        return "list"
    if 0xA0 <= byte <= 0xBF or 0xD9 <= byte <= 0xDB:
        return "str"
    if byte in (0xCA, 0xCB):
        return "float"
    if byte in (0xC2, 0xC3):
        return "bool"
    if 0xC4 <= byte <= 0xC6:
        return "bytes"
    return {0xC0: "NoneType"}.get(byte, "ExtType")


_KINDS = tuple(_type_name(byte) for byte in range(256))
#: stand-ins for values that are never built (a container or an ext where a field holds a
#: single value): the field checks reject them by their type name, as ``bad_field``
_UNBUILT = {name: type(name, (), {"__slots__": ()})() for name in ("list", "dict", "ExtType")}


class _Reader:
    """``read(n)`` over a memoryview from ``at``: msgpack's Unpacker reads through it in
    64 KiB steps, so skipping a container needs no copy of the whole payload."""

    def __init__(self, view: memoryview, at: int) -> None:
        self.view, self.at = view, at

    def read(self, n: int) -> bytes:
        chunk = bytes(self.view[self.at:self.at + n])
        self.at += len(chunk)
        return chunk


def _map_header(view: memoryview, at: int) -> tuple[int, int] | None:
    """(entries, position of the first key) of the map at ``at``, or None if no map."""
    byte = view[at]
    if 0x80 <= byte <= 0x8F:
        return byte & 0x0F, at + 1
    if byte in (0xDE, 0xDF):
        width = 2 if byte == 0xDE else 4
        if at + 1 + width > view.nbytes:
            raise msgpack.exceptions.OutOfData("truncated map header")
        return int.from_bytes(view[at + 1:at + 1 + width], "big"), at + 1 + width
    return None


def _end_of(view: memoryview, at: int) -> int:
    """Where the msgpack value at ``at`` ends, without building it."""
    byte = view[at]
    if byte <= 0x7F or byte >= 0xE0:
        end = at + 1
    elif 0xA0 <= byte <= 0xBF:
        end = at + 1 + (byte & 0x1F)
    elif byte in _FIXED:
        end = at + _FIXED[byte]
    elif byte in _SIZED:
        width, extra = _SIZED[byte]
        if at + 1 + width > view.nbytes:
            raise msgpack.exceptions.OutOfData("truncated")
        end = at + 1 + width + extra + int.from_bytes(view[at + 1:at + 1 + width], "big")
    elif byte == 0xC1:
        raise msgpack.exceptions.FormatError()
    else:   # an array or a map: let msgpack walk it
        unpacker = msgpack.Unpacker(_Reader(view, at), read_size=min(64 * 1024, view.nbytes),
                                    max_buffer_size=view.nbytes)
        unpacker.skip()
        end = at + unpacker.tell()
    if end > view.nbytes:
        raise msgpack.exceptions.OutOfData("truncated")
    return end


def _value(view: memoryview, at: int) -> tuple[Any, int]:
    """(the value at ``at``, its end): scalars, strings and bins built, other things
    replaced by their :data:`_UNBUILT` stand-in."""
    byte = view[at]
    if 0xA0 <= byte <= 0xBF:            # fixstr: every key stereonav writes
        end = at + 1 + (byte & 0x1F)
        if end > view.nbytes:
            raise msgpack.exceptions.OutOfData("truncated")
        return str(view[at + 1:end], "utf-8"), end
    if byte <= 0x7F:                    # positive fixint
        return byte, at + 1
    end = _end_of(view, at)
    kind = _KINDS[byte]
    if kind in _UNBUILT:
        return _UNBUILT[kind], end
    return msgpack.unpackb(view[at:end], raw=False, timestamp=0), end


def _read_map(view: memoryview, at: int,
              fields: dict[str, frozenset[str] | None] | frozenset[str]
              ) -> tuple[dict[Any, Any], int]:
    """(the entries of the map at ``at`` named in ``fields``, the map's end). Nested maps
    of ``fields`` are read the same way; every other entry is passed over unread."""
    header = _map_header(view, at)
    assert header is not None
    n, at = header
    out: dict[Any, Any] = {}
    keep_all = fields is _ANY
    for _ in range(n):
        key, at = _value(view, at)
        if not (keep_all or (isinstance(key, str) and key in fields)) or (
                keep_all and len(out) > MAX_TIMINGS):
            at = _end_of(view, at)   # unknown (or one entry more than a valid map holds)
            continue
        nested = fields.get(key) if isinstance(fields, dict) else None
        if nested is not None and _is_map(view[at]):
            out[key], at = _read_map(view, at, nested)
        elif key in _IMAGE_FIELDS and 0xC4 <= view[at] <= 0xC6:
            # an image's bin: a view of the payload, not a copy (the same bytes, checked
            # as any bin: _end_of has bounded it within the payload)
            end = _end_of(view, at)
            out[key], at = view[at + 1 + _SIZED[view[at]][0]:end], end
        else:
            out[key], at = _value(view, at)
    return out, at


#: fields whose msgpack bin is kept as a view of the payload (the images and the map)
_IMAGE_FIELDS = frozenset({"left", "right", "data", "ranges_m"})


_MSGPACK_ERRORS = {
    "FormatError": "invalid msgpack type byte",
    "StackError": "nested too deeply",
}


def _pack(m: dict[str, Any]) -> bytes:
    data: bytes = msgpack.packb(m, use_bin_type=True)
    return data


def _index(value: Any, name: str) -> int:
    if isinstance(value, bool):
        raise _fail("bad_field", f"field {name!r} must be an integer, got bool")
    try:
        return operator.index(value)
    except TypeError:
        raise _fail("bad_field", f"field {name!r} must be an integer, "
                                 f"got {type(value).__name__}") from None


def _number(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise _fail("bad_field", f"field {name!r} must be a number, got {type(value).__name__}")
    return float(value)


def _camera_map(camera: Camera | None) -> dict[str, float] | None:
    if camera is None:
        return None
    if not isinstance(camera, Camera):
        raise _fail("bad_field", f"camera must be a Camera, got {type(camera).__name__}")
    out = {}
    for name in CAMERA_FIELDS:       # optional mounting fields are omitted when not given
        value = getattr(camera, name)
        if value is not None:
            out[name] = _number(value, name)
    return out


# --------------------------------------------------------------------------- Pair

def _check_pair_bytes(width: int, height: int, encoding: str,
                      left: bytes | bytearray | memoryview,
                      right: bytes | bytearray | memoryview) -> None:
    n_left, n_right = memoryview(left).nbytes, memoryview(right).nbytes
    if encoding in RAW_CHANNELS:
        if n_left != n_right:
            raise _fail("pair_size_mismatch", f"left has {n_left} bytes, right {n_right}")
        expected = width * height * RAW_CHANNELS[encoding]
        if n_left != expected:
            raise _fail("size_mismatch", f"{encoding} {width}x{height} needs {expected} bytes "
                                         f"per image, got {n_left}")
        return
    size_left = image_size(left, encoding)
    size_right = image_size(right, encoding)
    for side, size, n in (("left", size_left, n_left), ("right", size_right, n_right)):
        if size is None:
            raise _fail("decode_failed", f"{side} is not a readable {encoding} "
                                         f"({n} bytes, bad header)")
    if size_left != size_right:
        raise _fail("pair_size_mismatch", f"left is {size_left[0]}x{size_left[1]}, "  # type: ignore[index]
                                          f"right {size_right[0]}x{size_right[1]}")  # type: ignore[index]
    if size_left != (width, height):
        raise _fail("size_mismatch", f"{encoding} images are {size_left[0]}x{size_left[1]}, "  # type: ignore[index]
                                     f"the message says {width}x{height}")


def _parse_pair(m: Any, max_width: int, max_height: int) -> Pair:
    robot, seq, stamp_ns = _header(m, PAIR)
    width, height = _size(m, max_width, max_height)
    encoding = _str(m, "encoding", max_length=16)
    if encoding not in ENCODINGS:
        raise _fail("bad_encoding", f"unknown pair encoding {encoding!r}: use one of "
                                    f"{', '.join(ENCODINGS)}")
    left = _bytes(m, "left")
    right = _bytes(m, "right")
    camera = _camera(m)
    recorded = _int(m, "recorded_stamp_ns", 0, MAX_INT, required=False)
    _check_pair_bytes(width, height, encoding, left, right)
    return Pair(robot=robot, seq=seq, stamp_ns=stamp_ns, width=width, height=height,
                encoding=encoding, left=left, right=right, camera=camera,  # type: ignore[arg-type]
                recorded_stamp_ns=recorded)


def _pair_map(p: Pair) -> dict[str, Any]:
    if not isinstance(p, Pair):
        raise TypeError(f"encode_pair needs a Pair, got {type(p).__name__}")
    m: dict[str, Any] = {
        "v": VERSION, "robot": p.robot, "seq": _index(p.seq, "seq"),
        "stamp_ns": _index(p.stamp_ns, "stamp_ns"),
        "width": _index(p.width, "width"), "height": _index(p.height, "height"),
        "encoding": p.encoding, "left": p.left, "right": p.right,
    }
    camera = _camera_map(p.camera)
    if camera is not None:
        m["camera"] = camera
    if p.recorded_stamp_ns is not None:
        m["recorded_stamp_ns"] = _index(p.recorded_stamp_ns, "recorded_stamp_ns")
    return m


def encode_pair(p: Pair) -> bytes:
    """The msgpack payload of a Pair (validated like ``decode_pair`` with default limits)."""
    m = _pair_map(p)
    _parse_pair(m, MAX_WIDTH, MAX_HEIGHT)
    return _pack(m)


def decode_pair(payload: Any, *, max_width: int = MAX_WIDTH, max_height: int = MAX_HEIGHT,
                max_payload: int | None = None) -> Pair:
    """Validate and decode a Pair payload (bytes-like or zenoh.ZBytes); MessageError if bad.

    png/jpeg sizes are checked from their headers here; the images are decoded (and checked
    again) by :func:`pair_images`.
    """
    limit = pair_payload_limit(max_width, max_height) if max_payload is None else max_payload
    return _parse_pair(_unpack(payload, PAIR, limit), max_width, max_height)


# --------------------------------------------------------------------------- Disparity

def _parse_disparity(m: Any, max_width: int, max_height: int) -> Disparity:
    robot, seq, stamp_ns = _header(m, DISPARITY)
    width, height = _size(m, max_width, max_height)
    max_disparity = _int(m, "max_disparity", 1, MAX_DISPARITY_LIMIT)
    data = _bytes(m, "data")
    raw = _map(m, "timings_ms", required=False) or {}
    if len(raw) > MAX_TIMINGS:
        raise _fail("bad_field", f"timings_ms has {len(raw)} entries, the limit is {MAX_TIMINGS}")
    timings: dict[str, float] = {}
    for name in raw:
        if not isinstance(name, str) or not 0 < len(name) <= MAX_NAME_LENGTH:
            raise _fail("bad_field", f"timings_ms key {name!r} must be a string of 1 to "
                                     f"{MAX_NAME_LENGTH} characters")
        timings[name] = _float(raw, name, 0.0)  # type: ignore[assignment]
    camera = _camera(m)
    view = _view(m)
    n = memoryview(data).nbytes
    if n != width * height:
        raise _fail("size_mismatch", f"disparity {width}x{height} needs {width * height} bytes, "
                                     f"got {n}")
    if max_disparity < 256:  # type: ignore[operator]
        top = int(np.frombuffer(data, np.uint8).max())
        if top >= max_disparity:  # type: ignore[operator]
            raise _fail("bad_field", f"disparity value {top} is not below "
                                     f"max_disparity={max_disparity}")
    return Disparity(robot=robot, seq=seq, stamp_ns=stamp_ns, width=width, height=height,
                     max_disparity=max_disparity, data=data, timings_ms=timings,  # type: ignore[arg-type]
                     camera=camera, view=view)


def _view(m: Mapping[Any, Any]) -> View | None:
    raw = _map(m, "view", required=False)
    if raw is None:
        return None
    try:
        return View(_float(raw, "textured_pct", 0.0, 100.0),  # type: ignore[arg-type]
                    _float(raw, "confident_pct", 0.0, 100.0),  # type: ignore[arg-type]
                    _float(raw, "correlation", -1.0, 1.0))  # type: ignore[arg-type]
    except MessageError as exc:
        raise _fail(exc.reason, f"view: {exc.detail}") from None


def _disparity_map(d: Disparity) -> dict[str, Any]:
    if not isinstance(d, Disparity):
        raise TypeError(f"encode_disparity needs a Disparity, got {type(d).__name__}")
    if not isinstance(d.timings_ms, Mapping):
        raise _fail("bad_field", "timings_ms must be a map of stage name -> milliseconds")
    m: dict[str, Any] = {
        "v": VERSION, "robot": d.robot, "seq": _index(d.seq, "seq"),
        "stamp_ns": _index(d.stamp_ns, "stamp_ns"),
        "width": _index(d.width, "width"), "height": _index(d.height, "height"),
        "max_disparity": _index(d.max_disparity, "max_disparity"), "data": d.data,
        "timings_ms": {k: _number(v, f"timings_ms.{k}") for k, v in d.timings_ms.items()},
    }
    camera = _camera_map(d.camera)
    if camera is not None:
        m["camera"] = camera
    if d.view is not None:
        m["view"] = {"textured_pct": _number(d.view.textured_pct, "view.textured_pct"),
                     "confident_pct": _number(d.view.confident_pct, "view.confident_pct"),
                     "correlation": _number(d.view.correlation, "view.correlation")}
    return m


def encode_disparity(d: Disparity) -> bytes:
    """The msgpack payload of a Disparity (validated like ``decode_disparity``)."""
    m = _disparity_map(d)
    _parse_disparity(m, MAX_WIDTH, MAX_HEIGHT)
    return _pack(m)


def decode_disparity(payload: Any, *, max_width: int = MAX_WIDTH, max_height: int = MAX_HEIGHT,
                     max_payload: int | None = None) -> Disparity:
    """Validate and decode a Disparity payload; MessageError if bad."""
    limit = (disparity_payload_limit(max_width, max_height) if max_payload is None
             else max_payload)
    return _parse_disparity(_unpack(payload, DISPARITY, limit), max_width, max_height)


# --------------------------------------------------------------------------- Direction

def _parse_direction(m: Any) -> Direction:
    robot, seq, stamp_ns = _header(m, DIRECTION)
    angle = _float(m, "angle_deg", -180.0, 180.0)
    backward = _float(m, "backward", 0.0, 1.0)
    action = _str(m, "action", max_length=16)
    if action not in ACTIONS:
        raise _fail("bad_field", f"unknown action {action!r}: use one of {', '.join(ACTIONS)}")
    inputs = _map(m, "inputs")
    try:
        pcts = [_float(inputs, name, 0.0, 100.0)  # type: ignore[arg-type]
                for name in ("left_pct", "center_pct", "right_pct")]
    except MessageError as exc:
        raise _fail(exc.reason, f"inputs: {exc.detail}") from None
    latency = _float(m, "latency_ms")
    stale = _bool(m, "stale", required=False) or False
    reason = _str(m, "reason", required=False) or ""
    if stale and action != "stop":
        raise _fail("bad_field", f"stale is true only on 'stop' messages, got action {action!r}")
    linear = _float(m, "linear_mps", -MAX_CMD_VEL, MAX_CMD_VEL, required=False)
    angular = _float(m, "angular_radps", -MAX_CMD_VEL, MAX_CMD_VEL, required=False)
    if (linear is None) != (angular is None):
        raise _fail("bad_field", "linear_mps and angular_radps come together")
    return Direction(robot=robot, seq=seq, stamp_ns=stamp_ns, angle_deg=angle,  # type: ignore[arg-type]
                     backward=backward, action=action, left_pct=pcts[0],  # type: ignore[arg-type]
                     center_pct=pcts[1], right_pct=pcts[2], latency_ms=latency,  # type: ignore[arg-type]
                     stale=stale, reason=reason, linear_mps=linear, angular_radps=angular)


def _direction_map(d: Direction) -> dict[str, Any]:
    if not isinstance(d, Direction):
        raise TypeError(f"encode_direction needs a Direction, got {type(d).__name__}")
    return {
        "v": VERSION, "robot": d.robot, "seq": _index(d.seq, "seq"),
        "stamp_ns": _index(d.stamp_ns, "stamp_ns"),
        "angle_deg": _number(d.angle_deg, "angle_deg"),
        "backward": _number(d.backward, "backward"), "action": d.action,
        "inputs": {"left_pct": _number(d.left_pct, "left_pct"),
                   "center_pct": _number(d.center_pct, "center_pct"),
                   "right_pct": _number(d.right_pct, "right_pct")},
        "latency_ms": _number(d.latency_ms, "latency_ms"),
        "stale": bool(d.stale), "reason": d.reason,
        **({} if d.linear_mps is None and d.angular_radps is None else {
            "linear_mps": _number(d.linear_mps, "linear_mps"),
            "angular_radps": _number(d.angular_radps, "angular_radps")}),
    }


def encode_direction(d: Direction) -> bytes:
    """The msgpack payload of a Direction (validated like ``decode_direction``)."""
    m = _direction_map(d)
    _parse_direction(m)
    return _pack(m)


def decode_direction(payload: Any, *, max_payload: int = DIRECTION_PAYLOAD_LIMIT) -> Direction:
    """Validate and decode a Direction payload; MessageError if bad."""
    return _parse_direction(_unpack(payload, DIRECTION, max_payload))


# --------------------------------------------------------------------------- CmdVel

def _parse_cmd_vel(m: Any) -> CmdVel:
    robot, seq, stamp_ns = _header(m, CMD_VEL)
    linear = _float(m, "linear_x_mps", -MAX_CMD_VEL, MAX_CMD_VEL)
    angular = _float(m, "angular_z_radps", -MAX_CMD_VEL, MAX_CMD_VEL)
    stale = _bool(m, "stale", required=False) or False
    reason = _str(m, "reason", required=False) or ""
    if stale and (linear != 0.0 or angular != 0.0):
        raise _fail("bad_field", f"stale is true only on zero commands, got linear_x_mps="
                                 f"{linear} angular_z_radps={angular}")
    return CmdVel(robot=robot, seq=seq, stamp_ns=stamp_ns, linear_x_mps=linear,  # type: ignore[arg-type]
                  angular_z_radps=angular, stale=stale, reason=reason)  # type: ignore[arg-type]


def _cmd_vel_map(c: CmdVel) -> dict[str, Any]:
    if not isinstance(c, CmdVel):
        raise TypeError(f"encode_cmd_vel needs a CmdVel, got {type(c).__name__}")
    return {
        "v": VERSION, "robot": c.robot, "seq": _index(c.seq, "seq"),
        "stamp_ns": _index(c.stamp_ns, "stamp_ns"),
        "linear_x_mps": _number(c.linear_x_mps, "linear_x_mps"),
        "angular_z_radps": _number(c.angular_z_radps, "angular_z_radps"),
        "stale": bool(c.stale), "reason": c.reason,
    }


def encode_cmd_vel(c: CmdVel) -> bytes:
    """The msgpack payload of a CmdVel (validated like ``decode_cmd_vel``)."""
    m = _cmd_vel_map(c)
    _parse_cmd_vel(m)
    return _pack(m)


def decode_cmd_vel(payload: Any, *, max_payload: int = CMD_VEL_PAYLOAD_LIMIT) -> CmdVel:
    """Validate and decode a CmdVel payload; MessageError if bad."""
    return _parse_cmd_vel(_unpack(payload, CMD_VEL, max_payload))


# --------------------------------------------------------------------------- Scan

def _ranges(value: Any, range_min: float, range_max: float) -> np.ndarray:
    """The float32 array of a ``ranges_m`` bin (little-endian IEEE 754), checked: 1 to
    :data:`MAX_RANGES` values, each NaN, +inf or within [range_min, range_max]."""
    n = memoryview(value).nbytes
    if n % 4:
        raise _fail("size_mismatch", f"ranges_m has {n} bytes, not a whole number of "
                                     "float32 values")
    if not 0 < n // 4 <= MAX_RANGES:
        raise _fail("bad_field", f"ranges_m has {n // 4} values: 1 to {MAX_RANGES} allowed")
    ranges = np.frombuffer(value, "<f4")
    finite = np.isfinite(ranges)
    bad = ~(np.isnan(ranges) | np.isposinf(ranges)
            | (finite & (ranges >= np.float32(range_min)) & (ranges <= np.float32(range_max))))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise _fail("bad_field", f"ranges_m[{i}] = {float(ranges[i])} is neither NaN, +inf "
                                 f"nor within range_min_m..range_max_m ({range_min}..{range_max})")
    return ranges


def _parse_scan(m: Any) -> Scan:
    robot, seq, stamp_ns = _header(m, SCAN)
    angle_min = _float(m, "angle_min_rad", -math.pi, math.pi)
    increment = _float(m, "angle_increment_rad", 0.0, 2.0 * math.pi, lo_open=True)
    range_min = _float(m, "range_min_m", 0.0, MAX_RANGE_M)
    range_max = _float(m, "range_max_m", 0.0, MAX_RANGE_M, lo_open=True)
    data = _bytes(m, "ranges_m")
    frame_id = _str(m, "frame_id", required=False, max_length=MAX_LABEL_LENGTH)
    camera = _camera(m)
    max_disparity = _int(m, "max_disparity", 1, MAX_DISPARITY_LIMIT, required=False)
    if not range_max > range_min:  # type: ignore[operator]
        raise _fail("bad_field", f"range_max_m = {range_max} is not above range_min_m = "
                                 f"{range_min}")
    ranges = _ranges(data, range_min, range_max)  # type: ignore[arg-type]
    last = angle_min + (ranges.size - 1) * increment  # type: ignore[operator]
    if last > math.pi + 1e-6:
        raise _fail("bad_field", f"the last ray's angle {last:.6f} rad is beyond pi "
                                 f"({ranges.size} rays from {angle_min} by {increment})")
    return Scan(robot=robot, seq=seq, stamp_ns=stamp_ns, angle_min_rad=angle_min,  # type: ignore[arg-type]
                angle_increment_rad=increment, range_min_m=range_min,  # type: ignore[arg-type]
                range_max_m=range_max, ranges_m=ranges,  # type: ignore[arg-type]
                frame_id=SCAN_FRAME if frame_id is None else frame_id, camera=camera,
                max_disparity=max_disparity)


def _scan_map(s: Scan) -> dict[str, Any]:
    if not isinstance(s, Scan):
        raise TypeError(f"encode_scan needs a Scan, got {type(s).__name__}")
    ranges = np.asarray(s.ranges_m)
    if ranges.ndim != 1 or ranges.dtype.kind != "f":
        raise _fail("bad_field", f"ranges_m must be a 1-D float array, got {ranges.dtype} "
                                 f"of shape {ranges.shape}")
    m = {
        "v": VERSION, "robot": s.robot, "seq": _index(s.seq, "seq"),
        "stamp_ns": _index(s.stamp_ns, "stamp_ns"),
        "angle_min_rad": _number(s.angle_min_rad, "angle_min_rad"),
        "angle_increment_rad": _number(s.angle_increment_rad, "angle_increment_rad"),
        "range_min_m": _number(s.range_min_m, "range_min_m"),
        "range_max_m": _number(s.range_max_m, "range_max_m"),
        "ranges_m": ranges.astype("<f4").tobytes(),
        "frame_id": s.frame_id,
    }
    camera = _camera_map(s.camera)        # the optional fields are omitted when not given
    if camera is not None:
        m["camera"] = camera
    if s.max_disparity is not None:
        m["max_disparity"] = _index(s.max_disparity, "max_disparity")
    return m


def encode_scan(s: Scan) -> bytes:
    """The msgpack payload of a Scan (validated like ``decode_scan``)."""
    m = _scan_map(s)
    _parse_scan(m)
    return _pack(m)


def decode_scan(payload: Any, *, max_payload: int = SCAN_PAYLOAD_LIMIT) -> Scan:
    """Validate and decode a Scan payload; MessageError if bad."""
    return _parse_scan(_unpack(payload, SCAN, max_payload))


# --------------------------------------------------------------------------- Odometry

def _parse_odom(m: Any) -> Odometry:
    robot, seq, stamp_ns = _header(m, ODOM)
    x = _float(m, "x_m", -MAX_POSITION_M, MAX_POSITION_M)
    y = _float(m, "y_m", -MAX_POSITION_M, MAX_POSITION_M)
    yaw = _float(m, "yaw_rad", -math.pi, math.pi)
    linear = _float(m, "linear_mps", -MAX_CMD_VEL, MAX_CMD_VEL)
    angular = _float(m, "angular_radps", -MAX_CMD_VEL, MAX_CMD_VEL)
    source = _str(m, "source", required=False, max_length=MAX_LABEL_LENGTH) or ""
    return Odometry(robot=robot, seq=seq, stamp_ns=stamp_ns, x_m=x, y_m=y,  # type: ignore[arg-type]
                    yaw_rad=yaw, linear_mps=linear, angular_radps=angular,  # type: ignore[arg-type]
                    source=source)


def _odom_map(o: Odometry) -> dict[str, Any]:
    if not isinstance(o, Odometry):
        raise TypeError(f"encode_odom needs an Odometry, got {type(o).__name__}")
    m: dict[str, Any] = {
        "v": VERSION, "robot": o.robot, "seq": _index(o.seq, "seq"),
        "stamp_ns": _index(o.stamp_ns, "stamp_ns"),
        "x_m": _number(o.x_m, "x_m"), "y_m": _number(o.y_m, "y_m"),
        "yaw_rad": _number(o.yaw_rad, "yaw_rad"),
        "linear_mps": _number(o.linear_mps, "linear_mps"),
        "angular_radps": _number(o.angular_radps, "angular_radps"),
    }
    if o.source:
        m["source"] = o.source
    return m


def encode_odom(o: Odometry) -> bytes:
    """The msgpack payload of an Odometry (validated like ``decode_odom``)."""
    m = _odom_map(o)
    _parse_odom(m)
    return _pack(m)


def decode_odom(payload: Any, *, max_payload: int = ODOM_PAYLOAD_LIMIT) -> Odometry:
    """Validate and decode an Odometry payload; MessageError if bad."""
    return _parse_odom(_unpack(payload, ODOM, max_payload))


# --------------------------------------------------------------------------- generic

def encode(msg: Message) -> bytes:
    """Encode any message (dispatch on its type)."""
    kind = kind_of(msg)
    if kind == PAIR:
        return encode_pair(msg)  # type: ignore[arg-type]
    if kind == DISPARITY:
        return encode_disparity(msg)  # type: ignore[arg-type]
    if kind == CMD_VEL:
        return encode_cmd_vel(msg)  # type: ignore[arg-type]
    if kind == SCAN:
        return encode_scan(msg)  # type: ignore[arg-type]
    if kind == ODOM:
        return encode_odom(msg)  # type: ignore[arg-type]
    return encode_direction(msg)  # type: ignore[arg-type]


def decode(kind: str, payload: Any, *, max_width: int = MAX_WIDTH,
           max_height: int = MAX_HEIGHT) -> Message:
    """Decode a payload of the given kind (``pair``, ``disparity``, ``direction``,
    ``cmd_vel``, ``scan``, ``odom``)."""
    _check_kind(kind)
    if kind == PAIR:
        return decode_pair(payload, max_width=max_width, max_height=max_height)
    if kind == DISPARITY:
        return decode_disparity(payload, max_width=max_width, max_height=max_height)
    if kind == CMD_VEL:
        return decode_cmd_vel(payload)
    if kind == SCAN:
        return decode_scan(payload)
    if kind == ODOM:
        return decode_odom(payload)
    return decode_direction(payload)


def decode_for_key(key: str, payload: Any, *, max_width: int = MAX_WIDTH,
                   max_height: int = MAX_HEIGHT) -> Message:
    """Decode a payload received on a stereonav key (the key's topic says the kind).

    ValueError if the key carries no messages (alive, status); MessageError if the payload
    is bad.
    """
    topic = keys.topic_of(key)
    if topic not in KINDS:
        raise ValueError(f"{key!r} does not carry messages (it is a {topic} key)")
    return decode(topic, payload, max_width=max_width, max_height=max_height)


def to_jsonable(msg: Message) -> dict[str, Any]:
    """The message as its wire map, ready for ``json.dumps``, with each bytes field replaced
    by ``<field>_len`` (its length in bytes). Absent optional fields are omitted."""
    kind = kind_of(msg)
    blobs: tuple[str, ...]
    if kind == PAIR:
        m = _pair_map(msg)  # type: ignore[arg-type]
        blobs = ("left", "right")
    elif kind == DISPARITY:
        m = _disparity_map(msg)  # type: ignore[arg-type]
        blobs = ("data",)
    elif kind == CMD_VEL:
        m = _cmd_vel_map(msg)  # type: ignore[arg-type]
        blobs = ()
    elif kind == SCAN:
        m = _scan_map(msg)  # type: ignore[arg-type]
        blobs = ("ranges_m",)
    elif kind == ODOM:
        m = _odom_map(msg)  # type: ignore[arg-type]
        blobs = ()
    else:
        m = _direction_map(msg)  # type: ignore[arg-type]
        blobs = ()
    out: dict[str, Any] = {}
    for name, value in m.items():
        if name in blobs:
            out[f"{name}_len"] = memoryview(value).nbytes
        elif isinstance(value, dict):
            out[name] = dict(value)
        else:
            out[name] = value
    return out
