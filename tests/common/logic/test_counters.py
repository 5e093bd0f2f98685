"""A service's counters (common/logic/counters.py)."""

from __future__ import annotations

import json
import logging
import os
import socket
import time

from stereonav.common.logic.counters import Counters
from stereonav.common.logic.stats import RateLimitedLog
from stereonav.common.wire import keys


def test_counters_status_fields():
    c = Counters("disparity", "r1")
    c.on_received("r1")
    c.on_received("r2")
    c.on_dropped()
    c.on_rejected("not_msgpack", "payload is not msgpack")
    c.on_rejected("not_msgpack", "payload is not msgpack again")
    for _ in range(3):
        c.on_processed()
        time.sleep(0.01)
    s = c.status({"max_disparity": 64}, {"extra": 1})
    assert s["service"] == "disparity" and s["robot"] == "r1" and s["pid"] == os.getpid()
    assert s["host"] == socket.gethostname()
    assert (s["received"], s["processed"], s["dropped"]) == (2, 3, 1)
    assert s["rejected"] == {"not_msgpack": 2}
    assert s["last_error"] == "payload is not msgpack again"
    assert s["robots"] == ["r1", "r2"] and s["params"] == {"max_disparity": 64}
    assert s["fps"] > 10 and s["uptime_s"] >= 0 and s["extra"] == 1
    json.dumps(s)


def test_reject_counts_by_reason_and_logs_one_line_a_second(caplog):
    from stereonav.common.wire.messages import MessageError

    counters = Counters("decide", "r1")
    limiter = RateLimitedLog(logging.getLogger("t.reject"), period_s=60)
    caplog.set_level(logging.WARNING, logger="t.reject")
    for _ in range(3):
        counters.reject(MessageError("bad_version", "v=2"), "disparity",
                        keys.disparity_key("r1"), limiter)
    assert counters.rejected == {"bad_version": 3} and counters.last_error == "v=2 [bad_version]"
    assert [r.getMessage() for r in caplog.records] == [
        "rejected disparity on stereonav/r1/disparity: v=2 [bad_version]"]
