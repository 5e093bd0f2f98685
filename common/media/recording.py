"""MCAP recordings of the stereonav bus: the writer (:class:`Recorder`) and the reader
(:class:`Recording`).

File layout (what other tools and languages can rely on):

* One channel per bus key (``stereonav/<robot>/pair``, ``.../disparity``, ``.../direction``),
  ``message_encoding = "msgpack"``; the message data is the bus payload exactly as received
  (spec: docs/messages.md). Each channel's schema is self-describing (schema encoding ``""``,
  empty data) and named after the message type and version: ``stereonav.Pair.v1``,
  ``stereonav.Disparity.v1``, ``stereonav.Direction.v1``. Channel metadata holds ``robot``
  and ``kind``.
* Log time = the time the recorder received the message (ns since the epoch); publish
  time = the message's own ``stamp_ns``.
* Optional Foxglove channels (``foxglove=True``; by default when the foxglove extra is
  installed), so a recording opens in Foxglove as it is:
  ``foxglove/<robot>/left``, ``.../disparity`` (``foxglove.CompressedImage``, protobuf) and
  ``.../direction``, ``.../cmd_vel`` (JSON), made by :mod:`stereonav.common.media.foxglove`.

Replay: ``stereonav replay`` republishes a recording; ``camera --source RUN.mcap`` reads its
pairs as frames through :mod:`stereonav.common.media.sources.mcap`.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import struct
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import CRCValidationError
from mcap.writer import CompressionType, Writer

from stereonav.common.media import foxglove
from stereonav.common.media.errors import CorruptRecordingError, RecordingError
from stereonav.common.media.foxglove import available as foxglove_available
from stereonav.common.wire import keys, messages

log = logging.getLogger(__name__)

#: every message kind is recorded: pair, disparity, direction, cmd_vel
KINDS: tuple[str, ...] = messages.KINDS
MESSAGE_ENCODING = "msgpack"
LIBRARY = "stereonav"



def _decompression_errors() -> tuple[type[Exception], ...]:
    try:
        import zstandard
    except ImportError:  # pragma: no cover - mcap's zstd support is optional
        return ()
    return (zstandard.ZstdError,)


#: what the mcap library (and its decompressors) raise on damaged bytes: a bad record
#: length or opcode, a short read, a CRC mismatch, a chunk that does not decompress
#: (lz4 raises RuntimeError), an index naming a channel that is not there
_CORRUPT: tuple[type[Exception], ...] = (
    McapError, ValueError, EOFError, struct.error, KeyError, IndexError, OverflowError,
    RuntimeError, *_decompression_errors())
#: a file that cannot be opened as MCAP at all (damage, or not readable)
_UNOPENABLE: tuple[type[Exception], ...] = (*_CORRUPT, OSError)
#: a whole chunk whose bytes changed
_CHUNK_DAMAGE: tuple[type[Exception], ...] = (CRCValidationError, *_decompression_errors())


def _corrupt(path: Path, exc: BaseException) -> CorruptRecordingError:
    detail = str(exc).splitlines()[0][:200] if str(exc) else type(exc).__name__
    return CorruptRecordingError(f"{path} is corrupt or truncated: {detail}")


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
        foxglove: bool | None = None,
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
        # None: the Foxglove channels when foxglove-sdk (the foxglove extra) is installed
        self.foxglove = foxglove_available() if foxglove is None else foxglove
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
            raise RecordingError(f"not a stereonav data key ({', '.join(KINDS)}): {key!r}")
        log_time_ns = time.time_ns() if log_time_ns is None else int(log_time_ns)
        try:
            msg = messages.decode(kind, payload)
        except messages.MessageError as exc:
            with self._lock:
                self.stats.rejected[exc.reason] = self.stats.rejected.get(exc.reason, 0) + 1
            raise
        extras = foxglove.companions(kind, msg, self.jpeg_quality) if self.foxglove else []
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
            for extra in extras:
                fox_schema = self._schema(extra.schema_name, extra.schema_encoding,
                                          extra.schema_data)
                fox_channel = self._channel(extra.topic, extra.message_encoding, fox_schema,
                                            {"robot": robot})
                self._add(fox_channel, log_time_ns, extra.data, msg.stamp_ns)
                self.stats.foxglove_messages += 1
        return msg

    def write_message(self, msg: Any, *, key: str | None = None,
                      log_time_ns: int | None = None) -> None:
        """Encode a Pair/Disparity/Direction and write it (on its robot's key by default)."""
        try:
            kind = messages.kind_of(msg)
        except TypeError:
            raise RecordingError(f"cannot record a {type(msg).__name__}") from None
        if key is None:
            key = keys.topic_key(msg.robot, kind)
        self.write(key, messages.encode(msg), log_time_ns=log_time_ns)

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
        return messages.decode(self.kind, self.data)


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
        except _UNOPENABLE as exc:
            # McapError covers a bad magic: first check the file is MCAP at all.
            self._stream.seek(0)
            if self._stream.read(8) != b"\x89MCAP0\r\n":
                self._stream.close()
                raise RecordingError(f"{self.path} is not an MCAP file") from exc
            log.warning("%s is incomplete (it has no index at its end: the recorder was "
                        "stopped before finishing it, or the copy is cut short): reading what "
                        "it holds up to its last complete chunk", self.path)
            log.debug("%s: %s", self.path, exc)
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

    def robots(self, kind: str | None = None) -> list[str]:
        """The robots of the stereonav channels (of ``kind`` only, when given), sorted."""
        return sorted({c.robot for c in self.channels
                       if c.kind is not None and kind in (None, c.kind)})

    def choose_robot(self, robot: str | None, kind: str | None = None) -> str:
        """The robot to read (``--robot``): ``robot`` when it was recorded (with ``kind``
        channels, when given), else the only recorded one when ``robot`` is unset (None,
        ``*`` or the default id); RecordingError otherwise, saying what to choose (a named
        robot that is not in the file: which robots it has)."""
        what = f"recorded {kind}s" if kind else "stereonav messages"
        robots = self.robots(kind)
        if not robots:
            raise RecordingError(f"{self.path} holds no {what}")
        if robot in robots:
            return robot
        unset = robot in (None, keys.WILDCARD, keys.DEFAULT_ROBOT)
        if unset and len(robots) == 1:
            return robots[0]
        if not unset:
            raise RecordingError(f"{self.path} has no {what} of robot {robot!r} "
                                 f"(it has: {', '.join(robots)})")
        raise RecordingError(f"{self.path} holds {what} of robots {robots}: choose one with "
                             "--robot")

    def metadata(self) -> dict[str, str]:
        """The ``stereonav`` metadata record the recorder wrote (``Recorder(metadata=...)``:
        robot, topics; the simulator's world and fps), empty if none or the file is
        incomplete."""
        if self._summary is None:
            return {}
        try:
            for record in self._reader.iter_metadata():
                if record.name == "stereonav":
                    return {str(k): str(v) for k, v in record.metadata.items()}
        except _UNOPENABLE as exc:
            log.warning("%s: unreadable metadata: %s", self.path, exc)
        return {}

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
                reader = SeekingReader(self._stream, validate_crcs=True)
                yield from reader.iter_messages(
                    topics=topics, starting_at=start_ns, ending_before=end_ns,
                    log_time_order=ordered,
                )
            except RecordingError:
                raise
            except _CORRUPT as exc:
                raise _corrupt(self.path, exc) from exc
            return
        self._stream.seek(0)
        # validate_crcs checks each complete chunk; a partial last record still ends the read
        stream = NonSeekingReader(self._stream, validate_crcs=True)
        try:
            yield from stream.iter_messages(
                topics=topics, starting_at=start_ns, ending_before=end_ns,
                log_time_order=False,
            )
        except RecordingError:
            raise
        except _CHUNK_DAMAGE as exc:
            # a whole chunk whose bytes changed: damage, not the end of an unfinished file
            raise _corrupt(self.path, exc) from exc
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
