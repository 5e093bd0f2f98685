"""Freshest-item mailboxes (common/logic/slots.py)."""

from __future__ import annotations

import threading
import time

import pytest

from stereonav.common.errors import UsageError
from stereonav.common.logic.slots import LatestSlots, RobotGate, parse_robots
from tests.support import FakeClock


def test_latest_slots_keep_only_the_newest_and_count_overwrites():
    slots: LatestSlots[int] = LatestSlots()
    assert slots.put("a", 1) == 0
    assert slots.put("a", 2) == 1
    assert slots.put("a", 3) == 1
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


def test_pending_items_are_bounded_in_bytes():
    """Measured before: 16 robot keys x 60 MB pairs took disparity --robot '*' from 266 MB
    to 1.49 GB, one pending payload per robot. Now the pending bytes are bounded: the
    longest-waiting items make room (counted as drops)."""
    slots: LatestSlots[str] = LatestSlots(max_bytes=120)
    dropped = sum(slots.put(f"r{i}", f"pair {i}", 60) for i in range(16))
    assert dropped == 14 and len(slots) == 2 and slots.pending_bytes == 120
    assert [slots.take(0)[0] for _ in range(2)] == ["r14", "r15"]
    assert slots.pending_bytes == 0
    assert slots.put("a", "x", 200) == 0 and len(slots) == 1     # one item always fits
    slots.discard("a")
    assert len(slots) == 0 and slots.pending_bytes == 0


def test_robot_gate_bounds_the_robots_and_forgets_silent_ones():
    clock = FakeClock()
    gate = RobotGate(max_robots=3, forget_s=10, keep=frozenset({"mine"}), clock=clock)
    assert [gate.admit(r) for r in ("mine", "a", "b", "c")] == ["", "", "", "too_many_robots"]
    clock.t += 5
    assert gate.admit("a") == ""                     # a keeps talking
    clock.t += 6
    assert gate.forget_silent() == ["b"]             # b silent for 11 s; mine is kept
    assert gate.admit("c") == "" and gate.robots() == ["a", "c", "mine"]
    allow = RobotGate(max_robots=64, allow=frozenset({"r1"}), clock=clock)
    assert (allow.admit("r1"), allow.admit("r2")) == ("", "robot_not_allowed")
    with pytest.raises(UsageError, match="max-robots"):
        RobotGate(0)


def test_parse_robots():
    assert parse_robots(None, "*") is None
    assert parse_robots("r1, r2", "*") == frozenset({"r1", "r2"})
    for text, robot, words in (("r1", "robot", "--robot '*'"), (",", "*", "commas"),
                               ("r1,bad id", "*", "bad robot id")):
        with pytest.raises(UsageError, match=words):
            parse_robots(text, robot)
