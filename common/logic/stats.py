"""Rate-limited logging and latency percentiles for services and benchmarks."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

log = logging.getLogger(__name__)


class RateLimitedLog:
    """At most one log line per reason and ``period_s``; the next one says how many were
    held back (a flood of bad payloads must not flood the log)."""

    def __init__(self, logger: logging.Logger, period_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._log, self._period, self._clock = logger, period_s, clock
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}
        self._lock = threading.Lock()

    def warning(self, reason: str, msg: str, *args: Any) -> bool:
        now = self._clock()
        with self._lock:
            if now - self._last.get(reason, -math.inf) < self._period:
                self._held[reason] = self._held.get(reason, 0) + 1
                return False
            self._last[reason] = now
            held = self._held.pop(reason, 0)
        if held:
            msg += f" ({held} more like it not logged)"
        self._log.warning(msg, *args)
        return True


# --------------------------------------------------------------------------- statistics

def percentiles(values: Iterable[float], qs: Iterable[float] = (50, 99)) -> dict[str, float]:
    """``{"p50": ..., "p99": ..., "max": ...}`` of ``values`` (NaN when empty)."""
    arr = np.asarray(list(values), dtype=np.float64)
    out: dict[str, float] = {}
    for q in qs:
        out[f"p{q:g}"] = float(np.percentile(arr, q)) if arr.size else math.nan
    out["max"] = float(arr.max()) if arr.size else math.nan
    return out


class RecentTimes:
    """The last ``n`` durations (ms) of a stage, for the status queryable's percentiles."""

    def __init__(self, n: int = 256) -> None:
        self._values: deque[float] = deque(maxlen=n)
        self._lock = threading.Lock()

    def add(self, ms: float) -> None:
        with self._lock:
            self._values.append(float(ms))

    def summary(self) -> dict[str, float]:
        with self._lock:
            values = list(self._values)
        out = percentiles(values)
        out["last"] = values[-1] if values else math.nan
        out["n"] = len(values)
        return {k: (None if isinstance(v, float) and math.isnan(v) else v)  # type: ignore[misc]
                for k, v in out.items()}
