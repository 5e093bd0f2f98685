"""Shared fixtures: a free loopback port, the bundled test data, a router cluster.

Helpers live in :mod:`tests.support`; processes on a router in :mod:`tests.support.procs`.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from stereonav.common.bus.config import keep_zenoh_log_off
from tests.support import DATA, free_port

# Zenoh's own log (Rust, straight to fd 1) stays off in the test process: pytest hands fd 1
# back to the terminal between tests, and an in-process router's "ERROR ... Unknown token
# id=2" (a client that left mid-declaration) would land among the results. The routers,
# services and tools a test starts keep theirs, in their log files. RUST_LOG=... shows it.
keep_zenoh_log_off()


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
