"""Shared test fixtures: free loopback ports, paths to bundled data, a hand-moved clock, a
damaged recording."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
DATA = TESTS / "data"


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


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


@pytest.fixture
def port() -> int:
    return free_port()


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture
def cluster(tmp_path: Path):
    """A router on a free loopback port + the processes a test starts against it
    (tests/procs.py); everything is stopped at the end of the test."""
    from procs import Cluster

    with Cluster(tmp_path) as c:
        yield c
