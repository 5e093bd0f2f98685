"""Status queryables and liveliness tokens (common/bus/status.py)."""

from __future__ import annotations

import time

import pytest

from stereonav.common.bus.session import (
    undeclare_all,
)
from stereonav.common.bus.status import declare_alive, declare_status, query_status, wait_alive
from stereonav.common.logic.counters import Counters
from stereonav.common.wire import keys


@pytest.mark.slow
def test_status_queryable_and_liveliness(two_peers):
    sa, sb = two_peers
    counters = Counters("decide", "r1")
    counters.on_rejected("bad_version", "v=2")
    q = declare_status(sa, keys.status_key("r1", "decide"), counters, {"stale_ms": 500},
                           extra=lambda: {"stale": ["r1"]})
    token = declare_alive(sa, "r1", "decide")
    try:
        time.sleep(0.3)
        (status,) = query_status(sb, "*", "*")
        assert status["service"] == "decide" and status["rejected"] == {"bad_version": 1}
        assert status["params"] == {"stale_ms": 500} and status["stale"] == ["r1"]
        assert wait_alive(sb, [keys.alive_key("r1", "decide")], timeout=3) == set()
        assert wait_alive(sb, [keys.alive_key("r1", "camera")], timeout=0.2) == {
            keys.alive_key("r1", "camera")}
    finally:
        undeclare_all(token, q)
