"""Crafted MCAP files for the hardening tests: a decompression bomb (a few KB holding a
chunk of 1 GB of zeros, zstd) and a recording with an absurd gap between two messages."""

from __future__ import annotations

from pathlib import Path

import zstandard
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Schema

MAGIC = b"\x89MCAP0\r\n"


def zstd_zeros(size: int) -> bytes:
    """``size`` zero bytes, zstd-compressed, without ever holding them in memory."""
    comp = zstandard.ZstdCompressor(level=1).compressobj(size=size)
    block = bytes(1 << 24)
    out = [comp.compress(block[: min(len(block), size - i)]) for i in range(0, size, len(block))]
    out.append(comp.flush())
    return b"".join(out)


def write_bomb(path: Path, size: int = 1 << 30, *, declared: int | None = None) -> Path:
    """An MCAP (no summary: read front to back) with one stereonav pair channel and one
    zstd chunk of ``size`` zero bytes declaring ``declared`` (default: the truth)."""
    b = RecordBuilder()
    Header(profile="", library="bomb").write(b)
    Schema(id=1, data=b"", encoding="", name="stereonav.Pair.v1").write(b)
    Channel(id=1, topic="stereonav/robot/pair", message_encoding="msgpack",
            metadata={"robot": "robot", "kind": "pair"}, schema_id=1).write(b)
    Chunk(compression="zstd", data=zstd_zeros(size), message_start_time=0,
          message_end_time=0, uncompressed_size=size if declared is None else declared,
          uncompressed_crc=0).write(b)
    DataEnd(data_section_crc=0).write(b)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(b)
    path.write_bytes(MAGIC + b.end() + MAGIC)
    return path


def write_crafted(path: Path, entries: list[tuple[str, str, dict[str, str], bytes, int]]
                  ) -> Path:
    """An MCAP whose channels say what a crafted file may say: each entry is (topic,
    schema name, channel metadata, payload, log time ns); msgpack encoding throughout."""
    from mcap.writer import Writer

    with path.open("wb") as stream:
        writer = Writer(stream)
        writer.start(profile="", library="crafted")
        schemas: dict[str, int] = {}
        channels: dict[tuple[str, str, tuple[tuple[str, str], ...]], int] = {}
        for topic, schema, meta, payload, log_time in entries:
            if schema not in schemas:
                schemas[schema] = writer.register_schema(name=schema, encoding="", data=b"")
            ckey = (topic, schema, tuple(sorted(meta.items())))
            if ckey not in channels:
                channels[ckey] = writer.register_channel(
                    topic=topic, message_encoding="msgpack", schema_id=schemas[schema],
                    metadata=meta)
            writer.add_message(channels[ckey], log_time=log_time, data=payload,
                               publish_time=log_time)
        writer.finish()
    return path


def png_declaring(path: Path, width: int, height: int) -> Path:
    """A small, valid-looking PNG whose header declares ``width`` x ``height`` (8-bit
    gray): its IDAT holds a few rows only, so the file is tiny; a decoder would still
    allocate the declared size."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    idat = zlib.compress(bytes((width + 1) * 4))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat)
                     + chunk(b"IEND", b""))
    return path
