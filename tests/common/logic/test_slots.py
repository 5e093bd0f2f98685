"""Freshest-item mailboxes (common/logic/slots.py)."""

from __future__ import annotations

import threading
import time

from stereonav.common.logic.slots import LatestSlots


def test_latest_slots_keep_only_the_newest_and_count_overwrites():
    slots: LatestSlots[int] = LatestSlots()
    assert slots.put("a", 1) is False
    assert slots.put("a", 2) is True
    assert slots.put("a", 3) is True
    assert slots.take(0) == ("a", 3)
    assert slots.take(0.01) is None


def test_latest_slots_are_fair_across_robots():
    slots: LatestSlots[int] = LatestSlots()
    slots.put("a", 1)
    slots.put("b", 1)
    slots.put("a", 2)          # a keeps its place in line: it has waited longest
    assert [slots.take(0)[0] for _ in range(2)] == ["a", "b"]


def test_latest_slots_wake_and_close_release_a_waiting_take():
    slots: LatestSlots[int] = LatestSlots()
    results = []
    t = threading.Thread(target=lambda: results.append(slots.take(5)))
    t.start()
    time.sleep(0.05)
    slots.wake()
    t.join(1)
    assert results == [None]
    slots.close()
    t0 = time.monotonic()
    assert slots.take(5) is None
    assert time.monotonic() - t0 < 1
