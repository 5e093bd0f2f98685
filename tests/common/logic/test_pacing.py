"""Pacing publication (fixed rate, recorded stamps) and the progress line."""

from __future__ import annotations

import io
import threading
import time

import pytest

from stereonav.common.logic import pacing
from stereonav.common.logic.pacing import (
    PacingError,
    ProgressBar,
    RatePacer,
    StampPacer,
    format_progress,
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


# --------------------------------------------------------------------------- progress

def test_format_progress_with_and_without_a_total() -> None:
    assert format_progress(5, 10, 2.0, unit="fps", width=10) == \
        "[#####.....]     5/10  50%    2.0 fps    2.0 s"
    assert format_progress(1, 4, 0.0, width=4) == "[#...]     1/4  25%    0.0 /s    0.0 s"
    assert format_progress(30, None, 2.9, unit="msg/s") == \
        "   30 sent   10.0 msg/s    2.9 s"
    assert format_progress(12, 10, 1.0, width=4).startswith("[####]    12/10 100%")


def test_progress_bar_throttles_and_finishes_with_the_last_item() -> None:
    clock = FakeClock()
    buf = io.StringIO()
    bar = ProgressBar(4, buf, unit="fps", width=8, clock=clock)
    bar.update(1)                           # the clock starts here
    clock.t += 0.05
    bar.update(2)                           # too soon: not shown
    clock.t += 0.1
    bar.update(3, force=True)
    clock.t += 0.01
    bar.update(4)                           # the last item is always shown
    bar.finish(4)
    lines = buf.getvalue().split("\r")[1:]
    assert [line[:18] for line in lines] == ["[##......]     1/4", "[######..]     3/4",
                                             "[########]     4/4", "[########]     4/4"]
    assert "18.8 fps" in lines[-1] and lines[-1].endswith("0.2 s\n")    # 3 more in 0.16 s


def test_progress_bar_without_a_total_counts() -> None:
    clock = FakeClock()
    buf = io.StringIO()
    bar = ProgressBar(None, buf, unit="msg/s", clock=clock)
    for i in range(1, 11):
        clock.t += 0.125 if i > 1 else 0.0
        bar.update(i)
    bar.finish(10)
    text = buf.getvalue()
    assert text.count("\r") == 11          # each update 0.125 s apart, and the final one
    assert text.startswith("\r    1 sent    0.0 msg/s    0.0 s\r    2 sent")
    assert text.endswith("\r   10 sent    8.0 msg/s    1.1 s\n")
