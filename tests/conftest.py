"""Shared fixtures: a free loopback port, the bundled test data, a router cluster.

Helpers live in :mod:`tests.support`; processes on a router in :mod:`tests.support.procs`.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support import DATA, free_port


@pytest.fixture
def port() -> int:
    return free_port()


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture
def cluster(tmp_path: Path) -> Iterator[object]:
    """A router on a free loopback port + the processes a test starts against it
    (tests/support/procs.py); everything is stopped at the end of the test."""
    from tests.support.procs import Cluster

    with Cluster(tmp_path) as c:
        yield c
