"""The progress line: :class:`ProgressBar` is the ``\\r``-rewritten line both replays
(``camera`` over a finite source, ``replay``) show on a terminal."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["ProgressBar", "format_progress"]


def format_progress(done: int, total: int | None, elapsed_s: float, *, unit: str = "/s",
                    width: int = 30) -> str:
    """One progress line: ``[#####.....]   120/300  40%   10.0 fps   12.0 s``.

    ``elapsed_s`` counts from the first item, so the rate is ``(done - 1) / elapsed_s``.
    Without a ``total`` (a loop, an incomplete recording): ``  120 sent   10.0 fps ...``.
    """
    rate = (done - 1) / elapsed_s if done > 1 and elapsed_s > 0 else 0.0
    tail = f"{rate:6.1f} {unit} {elapsed_s:6.1f} s"
    if total is not None and total > 0:
        frac = min(1.0, done / total)
        filled = round(frac * width)
        return (f"[{'#' * filled}{'.' * (width - filled)}] {done:>5}/{total} "
                f"{100 * frac:3.0f}% {tail}")
    return f"{done:>5} sent {tail}"


class ProgressBar:
    """:func:`format_progress` rewritten in place (``\\r``) on ``stream``, at most every
    ``period_s`` (and always for the last item); the clock starts at the first update, not
    during a wait for a subscriber before it."""

    def __init__(self, total: int | None, stream: TextIO, *, unit: str = "/s",
                 width: int = 30, period_s: float = 0.1,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.total, self.stream, self.unit, self.width = total, stream, unit, width
        self.period_s, self._clock = period_s, clock
        self.started: float | None = None
        self._last: float | None = None

    def update(self, done: int, force: bool = False) -> None:
        now = self._clock()
        if self.started is None:
            self.started = now
        last_item = self.total is not None and done >= self.total
        if (not force and not last_item and self._last is not None
                and now - self._last < self.period_s):
            return
        self._last = now
        self.stream.write("\r" + format_progress(done, self.total, now - self.started,
                                                 unit=self.unit, width=self.width))
        self.stream.flush()

    def finish(self, done: int) -> None:
        """The final line, then a newline."""
        self.update(done, force=True)
        self.stream.write("\n")
        self.stream.flush()
