"""Pacing publication (fixed rate, recorded stamps)."""

from __future__ import annotations

import threading
import time

import pytest

from stereonav.common.logic import pacing
from stereonav.common.logic.pacing import (
    PacingError,
    RatePacer,
    StampPacer,
)
from tests.support import FakeClock

# --------------------------------------------------------------------------- RatePacer

def test_rate_pacer_ticks_on_an_absolute_schedule():
    clock = FakeClock()
    sleeps = []

    def sleep(s):
        sleeps.append(s)
        clock.t += s

    pacer = RatePacer(10, clock=clock, sleep=sleep)
    for _ in range(5):
        pacer.wait()
        clock.t += 0.03                     # work between ticks
    assert sleeps == pytest.approx([0.07] * 4)


def test_rate_pacer_resyncs_after_a_long_stall_and_zero_means_no_wait():
    clock = FakeClock()
    sleeps = []
    pacer = RatePacer(10, clock=clock, sleep=lambda s: (sleeps.append(s),
                                                        setattr(clock, "t", clock.t + s)))
    pacer.wait()
    clock.t += 1.0                          # ten periods late: no burst of catch-up ticks
    pacer.wait()
    pacer.wait()
    assert sleeps == pytest.approx([0.1])
    free = RatePacer(0, clock=clock, sleep=lambda s: pytest.fail("slept"))
    assert all(free.wait() for _ in range(3))
    stop = threading.Event()
    stop.set()
    assert RatePacer(10).wait(stop) is False


@pytest.mark.parametrize("fps", [-1, float("nan"), float("inf")])
def test_rate_pacer_rejects_a_bad_fps(fps):
    with pytest.raises(PacingError, match="--fps must be >= 0"):
        RatePacer(fps)


# --------------------------------------------------------------------------- StampPacer

def test_stamp_pacer_due_times_rate_loop_and_stall() -> None:
    clock = FakeClock(0)                    # nanoseconds
    pacer = StampPacer(2.0, clock=clock)
    assert pacer.due_ns(1_000) == 0
    assert pacer.due_ns(1_000 + 100_000_000) == 50_000_000      # 100 ms recorded at 2x
    clock.t = 50_000_000
    assert pacer.due_ns(1_000 + 300_000_000) == 150_000_000
    # loop restart: the stamp goes back; the next frame comes one interval later
    clock.t = 150_000_000
    assert pacer.due_ns(1_000) == 150_000_000 + 100_000_000
    # a stall of more than max_lag re-anchors instead of bursting
    clock.t = 10_000_000_000
    assert pacer.due_ns(1_000 + 100_000_000) == 10_000_000_000
    assert pacer.due_ns(1_000 + 200_000_000) == 10_000_000_000 + 50_000_000


def test_an_absurd_gap_is_waited_as_max_gap_not_three_years() -> None:
    """A recording with 10^17 ns between two messages made replay wait about 3 years."""
    clock = FakeClock(0)
    pacer = StampPacer(1.0, clock=clock, max_gap_s=10.0)
    assert pacer.due_ns(5) == 0
    assert pacer.due_ns(5 + 10**17) == 10_000_000_000 and pacer.gaps_capped == 1
    assert pacer.due_ns(5 + 10**17 + 100_000_000) == 10_100_000_000    # pace resumes
    assert StampPacer(2.0, clock=FakeClock(0), max_gap_s=4.0).due_ns(0) == 0
    with pytest.raises(PacingError, match="--max-gap must be > 0"):
        StampPacer(1.0, max_gap_s=0.0)


def test_stamp_pacer_max_rate_never_waits_and_stop_interrupts() -> None:
    assert StampPacer(None).wait(123) is True
    stop = threading.Event()
    pacer = StampPacer(1.0, stop=stop)
    assert pacer.wait(0)
    threading.Timer(0.05, stop.set).start()
    t = time.monotonic()
    assert pacer.wait(5_000_000_000) is False
    assert time.monotonic() - t < 1.0


@pytest.mark.parametrize(("text", "value"), [("1", 1.0), ("0.5", 0.5), ("2", 2.0),
                                             ("max", None), ("MAX", None), (None, None),
                                             (3.0, 3.0), (float("inf"), None)])
def test_parse_rate(text: str | float | None, value: float | None) -> None:
    assert pacing.parse_rate(text) == value


@pytest.mark.parametrize("text", ["-1", "fast", "nan1", -2.0, "0", "0.0", 0, "-0", "nan",
                                  float("nan"), "-inf"])
def test_parse_rate_rejects(text: str | float) -> None:
    with pytest.raises(PacingError, match=r"--rate must be .*> 0.* or 'max'"):
        pacing.parse_rate(text)
