"""Shared test fixtures: free loopback ports, paths to bundled data."""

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
