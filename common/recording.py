"""MCAP recordings of the stereonav bus: writing, reading, pacing, and a pair source.

File layout (what other tools and languages can rely on):

* One channel per bus key (``stereonav/<robot>/pair``, ``.../disparity``, ``.../direction``),
  ``message_encoding = "msgpack"``; the message data is the bus payload exactly as received
  (spec: docs/messages.md). Each channel's schema is self-describing (schema encoding ``""``,
  empty data) and named after the message type and version: ``stereonav.Pair.v1``,
  ``stereonav.Disparity.v1``, ``stereonav.Direction.v1``. Channel metadata holds ``robot``
  and ``kind``.
* Log time = the time the recorder received the message (ns since the epoch); publish
  time = the message's own ``stamp_ns``.
* Optional Foxglove channels (``foxglove=True``), so a recording opens in Foxglove as it is:
  ``foxglove/<robot>/left`` and ``foxglove/<robot>/disparity`` carry ``foxglove.CompressedImage``
  (JSON encoding, JSON-schema, ``data`` base64 as Foxglove's JSON encoding expects; the left
  image as JPEG, the disparity map as a PNG colour map with the excluded frame and the three
  windows drawn), and ``foxglove/<robot>/direction`` carries the direction as JSON
  (schema ``stereonav.Direction.v1``, JSON-schema), plottable field by field.

Replay: :class:`McapPairSource` yields the recorded pairs as frames (for
``stereonav camera --source RUN.mcap``) and :class:`Pacer` reproduces recorded timing at a
rate.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import logging
import os
import struct
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import cv2
import numpy as np
from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.writer import CompressionType, Writer

from common import keys, messages

log = logging.getLogger(__name__)

KINDS: tuple[str, ...] = ("pair", "disparity", "direction")
MESSAGE_ENCODING = "msgpack"
FOXGLOVE_PREFIX = "foxglove"
LIBRARY = "stereonav"

_DECODERS: dict[str, Callable[[bytes], Any]] = {
    "pair": messages.decode_pair,
    "disparity": messages.decode_disparity,
    "direction": messages.decode_direction,
}
_ENCODERS: dict[type, tuple[str, Callable[[Any], bytes]]] = {
    messages.Pair: ("pair", messages.encode_pair),
    messages.Disparity: ("disparity", messages.encode_disparity),
    messages.Direction: ("direction", messages.encode_direction),
}


class RecordingError(ValueError):
    """A recording cannot be written or read (missing, not MCAP, corrupt or truncated, no
    stereonav channels...)."""


def _decompression_errors() -> tuple[type[BaseException], ...]:
    try:
        import zstandard
    except ImportError:  # pragma: no cover - mcap's zstd support is optional
        return ()
    return (zstandard.ZstdError,)


#: what the mcap library (and its decompressors) raise on damaged bytes: a bad record
#: length or opcode, a short read, a CRC mismatch, a chunk that does not decompress
#: (lz4 raises RuntimeError), an index naming a channel that is not there
_CORRUPT: tuple[type[BaseException], ...] = (
    McapError, ValueError, EOFError, struct.error, KeyError, IndexError, OverflowError,
    RuntimeError, *_decompression_errors())


def _corrupt(path: Path, exc: BaseException) -> RecordingError:
    detail = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
    return RecordingError(f"{path} is corrupt or truncated: {detail}")


# --------------------------------------------------------------------------- Foxglove schemas

_TIME_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}

#: JSON schema of foxglove.CompressedImage (the fields Foxglove reads).
FOXGLOVE_COMPRESSED_IMAGE_SCHEMA: dict[str, Any] = {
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


def foxglove_topic(robot: str, what: str) -> str:
    """``foxglove/<robot>/<what>`` with what in left, disparity, direction."""
    return f"{FOXGLOVE_PREFIX}/{robot}/{what}"


def _foxglove_time(stamp_ns: int) -> dict[str, int]:
    stamp_ns = max(0, int(stamp_ns))
    return {"sec": stamp_ns // 1_000_000_000, "nsec": stamp_ns % 1_000_000_000}


def compressed_image_json(image: bytes, fmt: str, stamp_ns: int, frame_id: str) -> bytes:
    """A foxglove.CompressedImage message in Foxglove's JSON encoding (data in base64)."""
    return json.dumps(
        {
            "timestamp": _foxglove_time(stamp_ns),
            "frame_id": frame_id,
            "data": base64.b64encode(image).decode("ascii"),
            "format": fmt,
        },
        separators=(",", ":"),
    ).encode()


def direction_json(direction: messages.Direction) -> bytes:
    """The direction as flat JSON (``DIRECTION_JSON_SCHEMA``), for Foxglove's plot panels."""
    body = {"timestamp": _foxglove_time(direction.stamp_ns), **dataclasses.asdict(direction)}
    return json.dumps(body, separators=(",", ":")).encode()


# --------------------------------------------------------------------------------- writing


def kind_of_key(key: str) -> str | None:
    """The message kind a bus key carries (``pair``, ``disparity``, ``direction``) or None."""
    last = key.rstrip("/").rsplit("/", 1)[-1]
    return last if last in KINDS else None


@dataclass
class RecorderStats:
    messages: int = 0
    bytes: int = 0
    per_kind: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    foxglove_messages: int = 0


class Recorder:
    """Writes stereonav bus messages into an MCAP file (one channel per key).

    Thread-safe: :meth:`write` may be called from several threads. :meth:`close` finishes the
    file (last chunk, summary, indexes); until then the file is not complete.
    """

    def __init__(
        self,
        output: str | os.PathLike[str] | IO[bytes],
        *,
        foxglove: bool = True,
        chunk_size: int = 1 << 20,
        compression: str = "zstd",
        metadata: dict[str, str] | None = None,
        jpeg_quality: int = 85,
    ) -> None:
        compressions = {
            "zstd": CompressionType.ZSTD,
            "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE,
        }
        if compression not in compressions:
            raise RecordingError(f"compression must be one of {sorted(compressions)}")
        if isinstance(output, (str, os.PathLike)):
            try:
                self._stream: IO[bytes] = open(output, "wb")
            except OSError as exc:
                raise RecordingError(f"cannot write {output}: {exc.strerror}") from exc
            self._owns_stream = True
        else:
            self._stream = output
            self._owns_stream = False
        self.foxglove = foxglove
        self.jpeg_quality = int(jpeg_quality)
        self._writer = Writer(self._stream, chunk_size=chunk_size,
                              compression=compressions[compression])
        self._writer.start(profile="", library=LIBRARY)
        if metadata:
            self._writer.add_metadata("stereonav", {str(k): str(v) for k, v in metadata.items()})
        self._lock = threading.Lock()
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._closed = False
        self.stats = RecorderStats()

    # ---------------------------------------------------------------- registration helpers
    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        if (name, encoding) not in self._schemas:
            self._schemas[name, encoding] = self._writer.register_schema(name, encoding, data)
        return self._schemas[name, encoding]

    def _channel(self, topic: str, encoding: str, schema_id: int, meta: dict[str, str]) -> int:
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic=topic, message_encoding=encoding, schema_id=schema_id, metadata=meta
            )
        return self._channels[topic]

    def _add(self, channel_id: int, log_time_ns: int, data: bytes, publish_ns: int) -> None:
        seq = self._sequence.get(channel_id, 0)
        self._sequence[channel_id] = seq + 1
        self._writer.add_message(
            channel_id=channel_id,
            log_time=int(log_time_ns),
            data=data,
            publish_time=max(0, int(publish_ns)),
            sequence=seq & 0xFFFFFFFF,
        )

    # ---------------------------------------------------------------------------- writing
    def write(self, key: str, payload: bytes, *, log_time_ns: int | None = None) -> Any:
        """Validate one bus payload received on ``key`` and write it.

        Returns the decoded message. Raises :class:`messages.MessageError` for a payload that
        does not decode (nothing is written; the reason is counted in ``stats.rejected``) and
        :class:`RecordingError` for a key that carries no stereonav message.
        """
        kind = kind_of_key(key)
        if kind is None:
            raise RecordingError(f"not a pair/disparity/direction key: {key!r}")
        log_time_ns = time.time_ns() if log_time_ns is None else int(log_time_ns)
        try:
            msg = _DECODERS[kind](payload)
        except messages.MessageError as exc:
            with self._lock:
                self.stats.rejected[exc.reason] = self.stats.rejected.get(exc.reason, 0) + 1
            raise
        extras = self._foxglove_messages(kind, msg) if self.foxglove else []
        with self._lock:
            if self._closed:
                raise RecordingError("recorder is closed")
            schema_id = self._schema(messages.schema_name(kind), "", b"")
            robot = keys.robot_of(key)
            channel_id = self._channel(
                key, MESSAGE_ENCODING, schema_id, {"robot": robot, "kind": kind}
            )
            self._add(channel_id, log_time_ns, bytes(payload), msg.stamp_ns)
            self.stats.messages += 1
            self.stats.bytes += len(payload)
            self.stats.per_kind[kind] = self.stats.per_kind.get(kind, 0) + 1
            for topic, schema, data in extras:
                fox_schema = self._schema(schema["title"], "jsonschema",
                                          json.dumps(schema).encode())
                fox_channel = self._channel(topic, "json", fox_schema, {"robot": robot})
                self._add(fox_channel, log_time_ns, data, msg.stamp_ns)
                self.stats.foxglove_messages += 1
        return msg

    def write_message(self, msg: Any, *, key: str | None = None,
                      log_time_ns: int | None = None) -> None:
        """Encode a Pair/Disparity/Direction and write it (on its robot's key by default)."""
        try:
            kind, encode = _ENCODERS[type(msg)]
        except KeyError:
            raise RecordingError(f"cannot record a {type(msg).__name__}") from None
        if key is None:
            key = {"pair": keys.pair_key, "disparity": keys.disparity_key,
                   "direction": keys.direction_key}[kind](msg.robot)
        self.write(key, encode(msg), log_time_ns=log_time_ns)

    def _foxglove_messages(self, kind: str, msg: Any) -> list[tuple[str, dict[str, Any], bytes]]:
        """The Foxglove-readable companions of one message (may be empty)."""
        try:
            if kind == "pair":
                data, fmt = _left_image_bytes(msg, self.jpeg_quality)
                return [(foxglove_topic(msg.robot, "left"), FOXGLOVE_COMPRESSED_IMAGE_SCHEMA,
                         compressed_image_json(data, fmt, msg.stamp_ns, f"{msg.robot}/left"))]
            if kind == "disparity":
                from common import render

                colour = render.disparity_colormap(messages.disparity_array(msg),
                                                   msg.max_disparity)
                render.draw_windows(colour, None)
                ok, png = cv2.imencode(".png", colour)
                if not ok:
                    return []
                return [(foxglove_topic(msg.robot, "disparity"),
                         FOXGLOVE_COMPRESSED_IMAGE_SCHEMA,
                         compressed_image_json(png.tobytes(), "png", msg.stamp_ns,
                                               f"{msg.robot}/left"))]
            if kind == "direction":
                return [(foxglove_topic(msg.robot, "direction"), DIRECTION_JSON_SCHEMA,
                         direction_json(msg))]
        except (messages.MessageError, ValueError, cv2.error) as exc:
            log.warning("no Foxglove image for %s seq %s: %s", kind, msg.seq, exc)
        return []

    def close(self) -> None:
        """Finish the file (last chunk, summary, indexes) and close it. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._writer.finish()
            self._stream.flush()
            if self._owns_stream:
                self._stream.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _left_image_bytes(pair: messages.Pair, jpeg_quality: int) -> tuple[bytes, str]:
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


# --------------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    kind: str | None            # pair|disparity|direction for stereonav channels, else None
    robot: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    count: int | None           # from the summary; None when the file has none


@dataclass(frozen=True)
class RecordedMessage:
    """One stereonav bus message as recorded (payload untouched)."""

    topic: str
    kind: str
    robot: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes

    def decode(self) -> Any:
        """The decoded Pair / Disparity / Direction (raises messages.MessageError)."""
        return _DECODERS[self.kind](self.data)


_SCHEMA_KINDS = {messages.schema_name(kind): kind for kind in KINDS}


def _channel_kind(channel: Channel, schema: Schema | None) -> str | None:
    if channel.message_encoding != MESSAGE_ENCODING:
        return None
    if schema is not None and schema.name in _SCHEMA_KINDS:
        return _SCHEMA_KINDS[schema.name]
    kind = channel.metadata.get("kind") or kind_of_key(channel.topic)
    return kind if kind in KINDS else None


def _channel_robot(channel: Channel) -> str:
    robot = channel.metadata.get("robot")
    if robot:
        return robot
    try:
        return keys.robot_of(channel.topic)
    except ValueError:
        return ""


class Recording:
    """A recorded MCAP file opened for reading.

    Files whose writer was killed before finishing (no summary) are read sequentially up to
    the last complete chunk, with a warning.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise RecordingError(f"no such recording: {self.path}")
        try:
            self._stream = open(self.path, "rb")
        except OSError as exc:
            raise RecordingError(f"cannot read {self.path}: {exc.strerror}") from exc
        self.complete = True
        self._summary = None
        self._scanned: list[ChannelInfo] | None = None     # channels of an incomplete file
        try:
            self._reader = SeekingReader(self._stream)
            self._summary = self._reader.get_summary()
        except (*_CORRUPT, OSError) as exc:
            # McapError covers a bad magic: first check the file is MCAP at all.
            self._stream.seek(0)
            if self._stream.read(8) != b"\x89MCAP0\r\n":
                self._stream.close()
                raise RecordingError(f"{self.path} is not an MCAP file") from exc
            log.warning("%s is incomplete (%s): reading it sequentially", self.path, exc)
            self.complete = False
        if self._summary is None:
            self.complete = False

    # ------------------------------------------------------------------------ description
    @property
    def channels(self) -> list[ChannelInfo]:
        if self._summary is not None:
            counts = (self._summary.statistics.channel_message_counts
                      if self._summary.statistics else {})
            out = []
            for cid, channel in self._summary.channels.items():
                schema = self._summary.schemas.get(channel.schema_id)
                out.append(self._info(channel, schema, counts.get(cid)))
            return out
        if self._scanned is not None:
            return self._scanned
        seen: dict[str, ChannelInfo] = {}
        counts2: dict[str, int] = {}
        for schema, channel, _ in self._raw(None, None, None, ordered=False):
            counts2[channel.topic] = counts2.get(channel.topic, 0) + 1
            if channel.topic not in seen:
                seen[channel.topic] = self._info(channel, schema, None)
        self._scanned = [
            dataclasses.replace(info, count=counts2[topic]) for topic, info in seen.items()
        ]
        return self._scanned

    @staticmethod
    def _info(channel: Channel, schema: Schema | None, count: int | None) -> ChannelInfo:
        return ChannelInfo(
            topic=channel.topic,
            kind=_channel_kind(channel, schema),
            robot=_channel_robot(channel),
            message_encoding=channel.message_encoding,
            schema_name=schema.name if schema else "",
            schema_encoding=schema.encoding if schema else "",
            count=count,
        )

    def count(self, kind: str, robot: str | None = None) -> int:
        """Number of recorded messages of a kind (for one robot, or all)."""
        return sum(
            c.count or 0
            for c in self.channels
            if c.kind == kind and (robot in (None, "*") or c.robot == robot)
        )

    def robots(self) -> list[str]:
        return sorted({c.robot for c in self.channels if c.kind is not None})

    @property
    def start_ns(self) -> int | None:
        stats = self._summary.statistics if self._summary else None
        return stats.message_start_time if stats and stats.message_count else None

    @property
    def end_ns(self) -> int | None:
        stats = self._summary.statistics if self._summary else None
        return stats.message_end_time if stats and stats.message_count else None

    # --------------------------------------------------------------------------- iterating
    def _raw(
        self, topics: list[str] | None, start_ns: int | None, end_ns: int | None,
        ordered: bool = True,
    ) -> Iterator[tuple[Schema | None, Channel, Message]]:
        if self.complete:
            self._stream.seek(0)
            try:
                yield from SeekingReader(self._stream).iter_messages(
                    topics=topics, starting_at=start_ns, ending_before=end_ns,
                    log_time_order=ordered,
                )
            except RecordingError:
                raise
            except _CORRUPT as exc:
                raise _corrupt(self.path, exc) from exc
            return
        self._stream.seek(0)
        reader = NonSeekingReader(self._stream)
        try:
            yield from reader.iter_messages(
                topics=topics, starting_at=start_ns, ending_before=end_ns,
                log_time_order=False,
            )
        except RecordingError:
            raise
        except _CORRUPT as exc:
            # an unfinished file ends in a partial record: everything before it is read
            log.debug("end of incomplete recording %s: %s", self.path, exc)

    def messages(
        self,
        kinds: Iterable[str] | None = None,
        *,
        robot: str | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[RecordedMessage]:
        """The stereonav messages in log-time order, filtered by kind, robot and log time."""
        wanted = set(KINDS if kinds is None else kinds)
        unknown = wanted - set(KINDS)
        if unknown:
            raise RecordingError(f"unknown kinds {sorted(unknown)}; choose from {KINDS}")
        topics = None
        if self._summary is not None:
            topics = [
                c.topic for c in self.channels
                if c.kind in wanted and (robot in (None, "*") or c.robot == robot)
            ]
            if not topics:
                return
        for schema, channel, message in self._raw(topics, start_ns, end_ns):
            kind = _channel_kind(channel, schema)
            if kind not in wanted:
                continue
            chan_robot = _channel_robot(channel)
            if robot not in (None, "*") and chan_robot != robot:
                continue
            yield RecordedMessage(
                topic=channel.topic,
                kind=kind,
                robot=chan_robot,
                log_time_ns=message.log_time,
                publish_time_ns=message.publish_time,
                data=bytes(message.data),
            )

    def decoded(self, kinds: Iterable[str] | None = None, **filters: Any) -> Iterator[Any]:
        """Like :meth:`messages` but decoded; payloads that do not decode are skipped (logged)."""
        for rec in self.messages(kinds, **filters):
            try:
                yield rec.decode()
            except messages.MessageError as exc:
                log.warning("skipping bad %s in %s: %s", rec.kind, self.path, exc)

    def close(self) -> None:
        self._stream.close()

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_recording(path: str | os.PathLike[str]) -> Recording:
    return Recording(path)


# ---------------------------------------------------------------------------------- pacing


def parse_rate(text: str | float | None) -> float | None:
    """``"max"`` (or None) -> None (as fast as possible); else a positive speed factor."""
    if text is None:
        return None
    if isinstance(text, str):
        if text.strip().lower() in ("max", "inf", "0"):
            return None
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"rate must be a number > 0 or 'max', not {text!r}") from None
    else:
        value = float(text)
    if not np.isfinite(value):
        return None
    if value <= 0:
        raise ValueError(f"rate must be > 0 or 'max', not {text!r}")
    return value


class Pacer:
    """Reproduces recorded timing: :meth:`wait` sleeps until a recorded stamp is due.

    Frame k is due at ``t0 + (stamp_k - stamp_0) / rate`` (no drift: a late frame is sent at
    once and the next ones catch up). A stamp earlier than the previous one (a loop restart)
    or more than ``max_lag_s`` of lateness re-anchors the clock. ``rate=None``: no waiting.
    """

    def __init__(
        self,
        rate: float | None = 1.0,
        *,
        stop: threading.Event | None = None,
        max_lag_s: float = 1.0,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.rate = rate
        self.stop = stop or threading.Event()
        self.max_lag_ns = int(max_lag_s * 1e9)
        self._clock = clock
        self._anchor: tuple[int, int] | None = None     # (stamp, wall)
        self._last_stamp: int | None = None
        self._last_delta = 0

    def due_ns(self, stamp_ns: int) -> int:
        """Wall-clock time (of ``clock``) when ``stamp_ns`` is due; anchors when needed."""
        now = self._clock()
        if self._anchor is None or self._last_stamp is None or stamp_ns < self._last_stamp:
            gap = self._last_delta if self._anchor is not None else 0
            self._anchor = (stamp_ns, now + int(gap / (self.rate or 1.0)))
        else:
            self._last_delta = stamp_ns - self._last_stamp
        self._last_stamp = stamp_ns
        anchor_stamp, anchor_wall = self._anchor
        due = anchor_wall + int((stamp_ns - anchor_stamp) / (self.rate or 1.0))
        if now - due > self.max_lag_ns:             # stalled: do not burst to catch up
            self._anchor = (stamp_ns, now)
            due = now
        return due

    def wait(self, stamp_ns: int | None) -> bool:
        """Sleep until ``stamp_ns`` is due. False if ``stop`` was set meanwhile."""
        if self.rate is None or stamp_ns is None:
            return not self.stop.is_set()
        due = self.due_ns(int(stamp_ns))
        delay = (due - self._clock()) / 1e9
        if delay > 0:
            return not self.stop.wait(delay)
        return not self.stop.is_set()


def format_progress(done: int, total: int | None, elapsed_s: float, width: int = 30) -> str:
    """One-line progress bar: ``[#####.....]  120/300  40%  12.0 s``."""
    if total:
        frac = min(1.0, done / total)
        filled = round(frac * width)
        return (f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} "
                f"{100 * frac:3.0f}%  {elapsed_s:6.1f} s")
    return f"{done} sent  {elapsed_s:6.1f} s"


# ------------------------------------------------------------------------------ pair source


class McapPairSource:
    """Recorded stereo pairs as frames, for ``stereonav camera --source RUN.mcap``.

    Iterating yields ``common.sources.Frame(left, right, index, recorded_stamp_ns)`` in
    recorded order; ``index`` counts from 0 over the pairs yielded. With ``rate`` set
    (1.0 = recorded pace, 2.0 = twice as fast, None = as fast as possible) the iterator
    itself sleeps so that frames come out at their recorded pace (see :class:`Pacer`);
    callers then must not add their own frame-rate throttle. ``start_s`` skips the first
    seconds of the recording (measured from its first pair); ``loop`` starts over at the end.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        robot: str | None = None,
        loop: bool = False,
        start_s: float = 0.0,
        rate: float | str | None = None,
        stop: threading.Event | None = None,
        **_ignored: Any,
    ) -> None:
        self.recording = Recording(path)
        robots = [c.robot for c in self.recording.channels if c.kind == "pair"]
        if not robots:
            self.recording.close()
            raise RecordingError(f"{path} holds no recorded pairs")
        if robot in (None, "*"):
            if len(set(robots)) > 1:
                self.recording.close()
                raise RecordingError(
                    f"{path} holds pairs of several robots {sorted(set(robots))}: choose one"
                )
            robot = robots[0]
        elif robot not in robots:
            self.recording.close()
            raise RecordingError(f"{path} holds no pairs of robot {robot!r} (has {robots})")
        if start_s < 0:
            raise RecordingError("start must be >= 0 seconds")
        self.robot = robot
        self.loop = bool(loop)
        self.start_s = float(start_s)
        self.rate = parse_rate(rate) if isinstance(rate, str) else rate
        self._own_stop = stop is None
        self.pacer = Pacer(self.rate, stop=stop) if self.rate is not None else None
        self.camera: messages.Camera | None = None
        self._total = self.recording.count("pair", robot) if self.recording.complete else None
        try:
            self._skipped = self._count_skipped() if self.start_s > 0 else 0
        except RecordingError:
            self.recording.close()
            raise
        self._iter: Iterator[Any] | None = None
        self.index = 0

    def _start_ns(self) -> int | None:
        """Log time ``start_s`` after the first recorded message."""
        origin = self.recording.start_ns
        if origin is None:
            first = next(self.recording.messages(), None)
            if first is None:
                return None
            origin = first.log_time_ns
        return origin + int(self.start_s * 1e9)

    def _count_skipped(self) -> int:
        start = self._start_ns()
        if start is None:
            return 0
        return sum(1 for m in self.recording.messages(["pair"], robot=self.robot)
                   if m.log_time_ns < start)

    def __len__(self) -> int:
        """Pairs one pass yields (after ``start_s``); 0 if unknown (incomplete file)."""
        return max(0, (self._total or 0) - self._skipped)

    @property
    def total(self) -> int | None:
        return None if self._total is None else len(self)

    def _frames(self) -> Iterator[Any]:
        from common.sources import Frame

        while True:
            start = self._start_ns() if self.start_s > 0 else None
            produced = 0
            for rec in self.recording.messages(["pair"], robot=self.robot, start_ns=start):
                try:
                    pair = rec.decode()
                    left, right = messages.pair_images(pair)
                except messages.MessageError as exc:
                    log.warning("skipping recorded pair: %s", exc)
                    continue
                self.camera = pair.camera or self.camera
                if self.pacer is not None and not self.pacer.wait(pair.stamp_ns):
                    return
                yield Frame(left, right, self.index, pair.stamp_ns)
                self.index += 1
                produced += 1
            if not self.loop or produced == 0:
                return

    def __iter__(self) -> Iterator[Any]:
        return self

    def __next__(self) -> Any:
        if self._iter is None:
            self._iter = self._frames()
        return next(self._iter)

    def close(self) -> None:
        if self.pacer is not None and self._own_stop:
            self.pacer.stop.set()           # wakes a pacing sleep in another thread
        self.recording.close()

    def __enter__(self) -> McapPairSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

