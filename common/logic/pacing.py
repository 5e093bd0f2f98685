"""Pacing publication.

Two pacers, one per way of knowing when the next message is due:

* :class:`RatePacer` ticks at a fixed frame rate (``stereonav camera --fps``, the pipeline
  bench): an absolute schedule, restarted rather than bursting after a stall.
* :class:`StampPacer` reproduces recorded timing from the messages' own stamps at a speed
  factor (``stereonav replay --rate``, ``stereonav camera --source RUN.mcap``): re-anchored
  on a loop restart or a stall.

The progress line shown meanwhile is :mod:`stereonav.common.runtime.progress`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

from stereonav.common.logic.errors import PacingError


def parse_rate(text: str | float | None) -> float | None:
    """``"max"`` (or None, or infinity) -> None (as fast as possible); else a speed factor
    > 0 (1 = recorded pace). 0, negatives and NaN are a PacingError."""
    if text is None:
        return None
    if isinstance(text, str):
        if text.strip().lower() in ("max", "inf"):
            return None
        try:
            value = float(text)
        except ValueError:
            raise PacingError(f"--rate must be a number > 0 (1 = recorded pace) or 'max', "
                              f"not {text!r}") from None
    else:
        value = float(text)
    if math.isnan(value) or value <= 0:
        raise PacingError(f"--rate must be > 0 (1 = recorded pace) or 'max' (as fast as "
                          f"possible), not {text!r}")
    return None if math.isinf(value) else value


class RatePacer:
    """Ticks at ``fps`` on an absolute schedule (no drift); ``fps <= 0``: no waiting.

    When a tick is more than one period late (a slow source), the schedule restarts from
    now rather than bursting to catch up.
    """

    def __init__(self, fps: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], Any] = time.sleep) -> None:
        if fps < 0 or not math.isfinite(fps):
            raise PacingError(f"--fps must be >= 0 (0 = as fast as possible), got {fps}")
        self.period = 1.0 / fps if fps > 0 else 0.0
        self._clock, self._sleep = clock, sleep
        self._next: float | None = None

    def wait(self, stop: threading.Event | None = None) -> bool:
        """Block until the next tick. False when ``stop`` was set while waiting."""
        if self.period == 0.0:
            return not (stop is not None and stop.is_set())
        now = self._clock()
        if self._next is None or now - self._next > self.period:
            self._next = now
        delay = self._next - now
        if delay > 0:
            if stop is not None:
                if stop.wait(delay):
                    return False
            else:
                self._sleep(delay)
        self._next += self.period
        return not (stop is not None and stop.is_set())


#: the longest pause between two recorded messages a replay waits out (``--max-gap``)
DEFAULT_MAX_GAP_S = 10.0


class StampPacer:
    """Reproduces recorded timing: :meth:`wait` sleeps until a recorded stamp is due.

    Frame k is due at ``t0 + (stamp_k - stamp_0) / rate`` (no drift: a late frame is sent at
    once and the next ones catch up). A stamp earlier than the previous one (a loop restart)
    or more than ``max_lag_s`` of lateness re-anchors the clock. A gap between two stamps
    longer than ``max_gap_s`` (a crafted or broken recording: 10^17 ns is three years) is
    waited as ``max_gap_s`` and counted in :attr:`gaps_capped`. ``rate=None``: no waiting.
    ``stop`` (set from another thread) interrupts a wait.
    """

    def __init__(
        self,
        rate: float | None = 1.0,
        *,
        stop: threading.Event | None = None,
        max_lag_s: float = 1.0,
        max_gap_s: float = DEFAULT_MAX_GAP_S,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not max_gap_s > 0:
            raise PacingError(f"--max-gap must be > 0 seconds, got {max_gap_s:g}")
        self.max_gap_ns = int(max_gap_s * 1e9)
        self.gaps_capped = 0
        self.rate = rate
        self.stop = stop or threading.Event()
        self.max_lag_ns = int(max_lag_s * 1e9)
        self._clock = clock
        self._anchor: tuple[int, int] | None = None     # (stamp, wall)
        self._last_stamp: int | None = None
        self._last_delta = 0

    def due_ns(self, stamp_ns: int) -> int:
        """Wall-clock time (of ``clock``) when ``stamp_ns`` is due; anchors when needed."""
        now = self._clock()
        if self._anchor is None or self._last_stamp is None or stamp_ns < self._last_stamp:
            gap = self._last_delta if self._anchor is not None else 0
            self._anchor = (stamp_ns, now + int(gap / (self.rate or 1.0)))
        elif stamp_ns - self._last_stamp > self.max_gap_ns:     # wait max_gap_s, not years
            self.gaps_capped += 1
            previous = self._anchor[1] + int((self._last_stamp - self._anchor[0])
                                             / (self.rate or 1.0))
            self._anchor = (stamp_ns, previous + int(self.max_gap_ns / (self.rate or 1.0)))
            self._last_delta = self.max_gap_ns
        else:
            self._last_delta = stamp_ns - self._last_stamp
        self._last_stamp = stamp_ns
        anchor_stamp, anchor_wall = self._anchor
        due = anchor_wall + int((stamp_ns - anchor_stamp) / (self.rate or 1.0))
        if now - due > self.max_lag_ns:             # stalled: do not burst to catch up
            self._anchor = (stamp_ns, now)
            due = now
        return due

    def wait(self, stamp_ns: int | None) -> bool:
        """Sleep until ``stamp_ns`` is due. False if ``stop`` was set meanwhile."""
        if self.rate is None or stamp_ns is None:
            return not self.stop.is_set()
        due = self.due_ns(int(stamp_ns))
        delay = (due - self._clock()) / 1e9
        if delay > 0:
            return not self.stop.wait(delay)
        return not self.stop.is_set()
