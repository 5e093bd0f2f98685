"""Two Zenoh peers on loopback for the bus tests."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator

import pytest
import zenoh

from stereonav.common.bus.config import (
    zenoh_config,
)
from tests.support import free_port


@pytest.fixture
def two_peers() -> Iterator[tuple[zenoh.Session, zenoh.Session]]:
    """Two peer sessions linked on a free loopback port (the second one configured the way
    stereonav configures peers)."""
    port = free_port()
    a = zenoh.Config()
    a.insert_json5("mode", '"peer"')
    a.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    a.insert_json5("scouting/multicast/enabled", "false")
    b = zenoh_config("peer", [f"tcp/127.0.0.1:{port}"])
    with zenoh.open(a) as sa, zenoh.open(b) as sb:
        time.sleep(0.3)
        yield sa, sb
