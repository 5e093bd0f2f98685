"""Rate-limited logging and latency percentiles (common/logic/stats.py)."""

from __future__ import annotations

import pytest

from stereonav.common.logic.stats import RateLimitedLog, RecentTimes, percentiles
from tests.support import FakeClock


def test_rate_limited_log_holds_back_a_flood(caplog):
    import logging

    clock = FakeClock()
    limited = RateLimitedLog(logging.getLogger("t"), period_s=1.0, clock=clock)
    with caplog.at_level(logging.WARNING, "t"):
        assert limited.warning("a", "bad %d", 1)
        assert not limited.warning("a", "bad %d", 2)
        assert limited.warning("b", "other")
        clock.t += 1.5
        assert limited.warning("a", "bad %d", 3)
    assert [r.getMessage() for r in caplog.records] == [
        "bad 1", "other", "bad 3 (1 more like it not logged)"]


def test_percentiles_and_recent_times():
    p = percentiles(range(1, 101))
    assert p["p50"] == pytest.approx(50.5) and p["max"] == 100
    rt = RecentTimes(n=3)
    assert rt.summary()["p50"] is None
    for v in (1, 2, 3, 100):
        rt.add(v)
    s = rt.summary()
    assert s["n"] == 3 and s["last"] == 100 and s["p50"] == 3
