"""Helpers the tests share: payload surgery, a hand-moved clock, damaged recordings, and
(in :mod:`tests.support.procs`) real processes on a loopback router."""

from __future__ import annotations

import signal
from pathlib import Path

from stereonav.common.runtime.children import free_port

__all__ = ["DATA", "FakeClock", "chunk_spans", "damage_a_chunk", "default_sighup",
           "flip_middle_of_a_chunk", "free_port", "repack"]

TESTS = Path(__file__).resolve().parents[1]
DATA = TESTS / "data"


def default_sighup() -> None:
    """A ``preexec_fn`` for a command whose SIGHUP handling is tested: SIGHUP as a terminal
    gives it, also when the tests themselves run under ``nohup`` (an ignored SIGHUP is
    inherited, and stereonav rightly keeps it ignored)."""
    signal.signal(signal.SIGHUP, signal.SIG_DFL)


def repack(payload: bytes, **fields: object) -> bytes:
    """A msgpack map with ``fields`` set (a value of None removes the field): the tests'
    way to make a payload wrong in exactly one respect."""
    import msgpack

    m = msgpack.unpackb(payload)
    for key, value in fields.items():
        if value is None:
            m.pop(key, None)
        else:
            m[key] = value
    return msgpack.packb(m)


class FakeClock:
    """A clock a test moves by hand (``clock.t += 0.5``); calling it returns ``t``."""

    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def damage_a_chunk(src: Path, dst: Path) -> None:
    """Zero 64 bytes of the second zstd frame (a chunk's compressed data) of the MCAP file
    ``src`` into ``dst``: readable up to there, then corrupt."""
    zstd_magic = b"\x28\xb5\x2f\xfd"
    data = bytearray(src.read_bytes())
    second = data.index(zstd_magic, data.index(zstd_magic) + 1)
    data[second + 4: second + 68] = bytes(64)
    dst.write_bytes(bytes(data))


def chunk_spans(data: bytes) -> list[tuple[int, int]]:
    """(start, end) of each Chunk record's compressed data in an MCAP file."""
    spans: list[tuple[int, int]] = []
    at = 8
    while at + 9 <= len(data):
        opcode, length = data[at], int.from_bytes(data[at + 1: at + 9], "little")
        body = at + 9
        if opcode == 0x06:                              # Chunk
            comp_len = int.from_bytes(data[body + 28: body + 32], "little")
            records = body + 32 + comp_len + 8           # after the records' u64 length
            spans.append((records, body + length))
        if opcode == 0x02:                              # Footer
            break
        at = body + length
    return spans


def flip_middle_of_a_chunk(src: Path, dst: Path, which: int = 1) -> None:
    """Invert 64 bytes in the middle of chunk ``which``'s compressed data (the frame header
    stays intact, so zstd itself may decode garbage without noticing)."""
    data = bytearray(src.read_bytes())
    start, end = chunk_spans(bytes(data))[which]
    mid = (start + end) // 2
    data[mid - 32: mid + 32] = bytes(b ^ 0xFF for b in data[mid - 32: mid + 32])
    dst.write_bytes(bytes(data))
