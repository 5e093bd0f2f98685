"""Shared fixtures: a free loopback port, the bundled test data, a router cluster, two
linked Zenoh peers (the bus and ROS 2 tests).

Helpers live in :mod:`tests.support`; processes on a router in :mod:`tests.support.procs`.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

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


@pytest.fixture
def two_peers() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """Two peer sessions linked on a free loopback port (the second one configured the way
    stereonav configures peers)."""
    from stereonav.common.bus.config import zenoh_config

    port = free_port()
    a = zenoh.Config()
    a.insert_json5("mode", '"peer"')
    a.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    a.insert_json5("scouting/multicast/enabled", "false")
    b = zenoh_config("peer", [f"tcp/127.0.0.1:{port}"])
    with zenoh.open(a) as sa, zenoh.open(b) as sb:
        time.sleep(0.3)
        yield sa, sb
