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
  ``foxglove/<robot>/left``, ``.../disparity`` (``foxglove.CompressedImage``, protobuf),
  ``.../scan`` (``foxglove.LaserScan``) and ``.../direction``, ``.../cmd_vel``, ``.../odom``
  (JSON), made by :mod:`stereonav.common.media.foxglove`.

Replay: ``stereonav replay`` republishes a recording; ``camera --source RUN.mcap`` reads its
pairs as frames through :mod:`stereonav.common.media.sources.mcap`.
"""

from __future__ import annotations

import dataclasses
import heapq
import logging
import os
import struct
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk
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
#: the largest chunk (and top-level record) a recording may hold, decompressed: four times
#: the largest pair the services accept by default (1920 x 1200 bgr8, 13.8 MB); a bigger
#: one is refused before it is decompressed (``--max-chunk-mb`` raises it)
DEFAULT_MAX_CHUNK_BYTES = 64 << 20
#: the most channels an unindexed recording may declare
MAX_CHANNELS = 4096


def chunk_limit(mb: float) -> int:
    """``--max-chunk-mb`` in bytes (RecordingError unless in 1..4096 MiB)."""
    if not 1 <= mb <= 4096:
        raise RecordingError(f"--max-chunk-mb must be in 1..4096 (MiB), got {mb:g}")
    return int(mb * 2**20)


def add_chunk_argument(parser: Any) -> None:
    """The shared ``--max-chunk-mb`` flag of the commands that read recordings."""
    parser.add_argument("--max-chunk-mb", type=float, default=DEFAULT_MAX_CHUNK_BYTES / 2**20,
                        metavar="MB", help="refuse a recording chunk larger than MB MiB "
                                           "decompressed, before decompressing it "
                                           "(default %(default)g)")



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

    def __init__(self, path: str | os.PathLike[str], *,
                 max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES) -> None:
        self.path = Path(path)
        self.max_chunk_bytes = int(max_chunk_bytes)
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
        """Every message record, each chunk checked against :attr:`max_chunk_bytes` before
        it is decompressed (its declared size, then the bytes as they come out: a
        decompression bomb stops at the limit); a complete file through its chunk index,
        in log-time order, an incomplete one front to back up to its last complete chunk."""
        self._stream.seek(0)
        if self.complete and self._summary is not None and self._summary.chunk_indexes:
            try:
                yield from self._indexed(topics, start_ns, end_ns, ordered)
            except RecordingError:
                raise
            except _CORRUPT as exc:
                raise _corrupt(self.path, exc) from exc
            return
        try:
            yield from self._streamed(topics, start_ns, end_ns)
        except RecordingError:
            raise
        except _CHUNK_DAMAGE as exc:
            # a whole chunk whose bytes changed: damage, not the end of an unfinished file
            raise _corrupt(self.path, exc) from exc
        except _CORRUPT as exc:
            if self.complete:
                raise _corrupt(self.path, exc) from exc
            # an unfinished file ends in a partial record: everything before it is read
            log.debug("end of incomplete recording %s: %s", self.path, exc)

    def _wanted(self, channel: Channel, message: Message, topics: list[str] | None,
                start_ns: int | None, end_ns: int | None) -> bool:
        return ((topics is None or channel.topic in topics)
                and (start_ns is None or message.log_time >= start_ns)
                and (end_ns is None or message.log_time < end_ns))

    def _indexed(self, topics: list[str] | None, start_ns: int | None, end_ns: int | None,
                 ordered: bool) -> Iterator[tuple[Schema | None, Channel, Message]]:
        summary = self._summary
        assert summary is not None
        wanted_ids = None if topics is None else {
            cid for cid, c in summary.channels.items() if c.topic in topics}
        indexes = [ci for ci in summary.chunk_indexes
                   if (start_ns is None or ci.message_end_time >= start_ns)
                   and (end_ns is None or ci.message_start_time < end_ns)
                   and (wanted_ids is None or not ci.message_index_offsets
                        or wanted_ids & set(ci.message_index_offsets))]
        if ordered:
            indexes.sort(key=lambda ci: (ci.message_start_time, ci.chunk_start_offset))
        pending: list[tuple[int, int, Message]] = []     # (log_time, order, message) heap
        order = 0
        for ci in indexes:
            self.check_chunk_size(ci.uncompressed_size, ci.compressed_size)
            while ordered and pending and pending[0][0] < ci.message_start_time:
                yield self._resolve(heapq.heappop(pending)[2])
            self._stream.seek(ci.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(self._stream))
            for record in self._records(chunk):
                if not isinstance(record, Message):
                    continue
                channel = summary.channels.get(record.channel_id)
                if channel is None:
                    raise RecordingError(f"{self.path} is corrupt: a message of channel "
                                         f"{record.channel_id}, which it does not declare")
                if not self._wanted(channel, record, topics, start_ns, end_ns):
                    continue
                if ordered:
                    heapq.heappush(pending, (record.log_time, order, record))
                    order += 1
                else:
                    yield self._resolve(record)
        while pending:
            yield self._resolve(heapq.heappop(pending)[2])

    def _resolve(self, message: Message) -> tuple[Schema | None, Channel, Message]:
        assert self._summary is not None
        channel = self._summary.channels[message.channel_id]
        return self._summary.schemas.get(channel.schema_id), channel, message

    def _streamed(self, topics: list[str] | None, start_ns: int | None, end_ns: int | None
                  ) -> Iterator[tuple[Schema | None, Channel, Message]]:
        reader = StreamReader(self._stream, emit_chunks=True, validate_crcs=True,
                              record_size_limit=self.max_chunk_bytes)
        schemas: dict[int, Schema] = {}
        channels: dict[int, Channel] = {}

        def inner(records: Iterable[Any]) -> Iterator[tuple[Schema | None, Channel, Message]]:
            for record in records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    if len(channels) >= MAX_CHANNELS and record.id not in channels:
                        raise RecordingError(f"{self.path} declares more than {MAX_CHANNELS} "
                                             "channels")
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels.get(record.channel_id)
                    if channel is None or not self._wanted(channel, record, topics,
                                                           start_ns, end_ns):
                        continue
                    yield schemas.get(channel.schema_id), channel, record

        for record in reader.records:
            if isinstance(record, Chunk):
                self.check_chunk_size(record.uncompressed_size, len(record.data))
                yield from inner(self._records(record))
            else:
                yield from inner([record])

    def check_chunk_size(self, uncompressed: int, compressed: int) -> None:
        """RecordingError naming the limit when a chunk declares more than
        :attr:`max_chunk_bytes` (before anything is decompressed)."""
        size = max(uncompressed, compressed)
        if size > self.max_chunk_bytes:
            raise RecordingError(
                f"{self.path}: a chunk of {size / 2**20:.0f} MiB is beyond the limit of "
                f"{self.max_chunk_bytes / 2**20:.0f} MiB (--max-chunk-mb to raise it)")

    def _records(self, chunk: Chunk) -> list[Any]:
        """The records of ``chunk``, decompressed at most to :attr:`max_chunk_bytes` (a
        frame declaring more, or bytes beyond it, stop there: a bomb costs the limit)."""
        limit = self.max_chunk_bytes
        if chunk.compression not in ("", "zstd", "lz4"):
            raise RecordingError(f"{self.path}: unknown chunk compression "
                                 f"{chunk.compression[:32]!r}")
        try:
            data = _decompress(chunk, limit + 1)
        except ImportError as exc:
            raise RecordingError(f"{self.path}: its chunks are {chunk.compression}-compressed "
                                 f"and {exc.name} is not installed (pip install "
                                 f"{exc.name})") from None
        if len(data) > limit:
            raise RecordingError(
                f"{self.path}: a chunk decompresses to more than the limit of "
                f"{limit / 2**20:.0f} MiB (--max-chunk-mb to raise it)")
        if len(data) != chunk.uncompressed_size:
            raise CorruptRecordingError(
                f"{self.path} is corrupt or truncated: a chunk declares "
                f"{chunk.uncompressed_size} bytes and holds {len(data)}")
        plain = dataclasses.replace(chunk, compression="", data=data)
        return breakup_chunk(plain, validate_crc=True)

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


def _decompress(chunk: Chunk, at_most: int) -> bytes:
    """At most ``at_most`` bytes of a chunk's content (compression "", zstd or lz4),
    however much it holds or declares."""
    if chunk.compression == "zstd":
        import zstandard

        out: bytes = zstandard.ZstdDecompressor().stream_reader(chunk.data).read(at_most)
        return out
    if chunk.compression == "lz4":
        import lz4.frame

        return bytes(lz4.frame.LZ4FrameDecompressor().decompress(chunk.data,
                                                                 max_length=at_most))
    return bytes(chunk.data)


def open_recording(path: str | os.PathLike[str]) -> Recording:
    return Recording(path)
