"""The decide service's fail-safe: old data never steers, stale robots get ``stop`` 20
times a second."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from stereonav.common.logic.errors import PipelineError
from stereonav.common.logic.freshness import DEFAULT_MAX_SKEW_MS, Freshness

log = logging.getLogger(__name__)


#: how often the fail-safe repeats ``stop`` for a stale robot (20 a second)
STOP_PERIOD_S = 0.05
DEFAULT_STALE_MS = 500.0


# --------------------------------------------------------------------------- fail-safe

@dataclass
class _RobotState:
    last_input: float            # monotonic time of the last disparity (or of start)
    ever_input: bool
    seq: int = 0
    stamp_ns: int | None = None
    lost_reason: str = ""        # non-empty: its disparity service's token went away
    lost_wall_ns: int = 0        # when it went away (wall clock, as receive times)
    last_stop: float = -math.inf
    watched: bool = False        # never forgotten (a fixed --robot, the --robots list)


class FailSafe:
    """Per-robot stale detection for the decide service.

    A robot is *stale* when no disparity arrived for ``stale_ms``, or when the liveliness
    token of a disparity service serving it disappeared (``lost``). While stale,
    :meth:`due` returns it every ``period_s`` (the caller publishes ``stop``). Only input
    (:meth:`seen`) received after the loss ends it.

    Old data never steers (the rules of :mod:`~stereonav.common.logic.freshness`, which
    drive applies to directions): :meth:`check` refuses a map captured more than
    ``max_age_ms`` ago (default ``stale_ms``) or stamped more than ``max_skew_ms`` in the
    future, both by its ``stamp_ns`` against the wall clock, and a map whose ``seq`` is not
    above the robot's last accepted one unless its stamp is newer (a restarted camera
    counts from 0 again, with new stamps; a replay or a duplicate has the old stamp).

    Robots are tracked once seen; ``watch(robot)`` tracks one from the start (a service
    with a fixed robot id says stop when nothing has ever arrived) and for good; others are
    forgotten ``forget_s`` after their stop episode began (:meth:`forget_silent`).
    """

    def __init__(self, stale_ms: float = DEFAULT_STALE_MS, period_s: float = STOP_PERIOD_S,
                 clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], int] = time.time_ns, *, max_age_ms: float | None = None,
                 max_skew_ms: float = DEFAULT_MAX_SKEW_MS,
                 forget_s: float | None = None) -> None:
        if not stale_ms > 0:
            raise PipelineError(f"--stale-ms must be > 0, got {stale_ms}")
        self.stale_s = stale_ms / 1e3
        self.freshness = Freshness(stale_ms if max_age_ms is None else max_age_ms,
                                   max_skew_ms, what="map")
        self.forget_s = forget_s
        self.period_s = period_s
        self._clock = clock
        self._wall = wall
        self._robots: dict[str, _RobotState] = {}
        self._lock = threading.Lock()

    def watch(self, robot: str) -> None:
        with self._lock:
            self._robots.setdefault(robot, _RobotState(self._clock(), False)).watched = True

    def check(self, robot: str, seq: int, stamp_ns: int) -> None:
        """Refuse a map that must not steer: MessageError ``stale_stamp``, ``future_stamp``
        or ``old_seq`` (the caller counts it; the robot's fail-safe goes on as if nothing
        had arrived)."""
        with self._lock:
            state = self._robots.get(robot)
            last = ((state.seq, state.stamp_ns or 0)
                    if state is not None and state.ever_input else None)
        self.freshness.check(robot, seq, stamp_ns, self._wall(), last)

    def seen(self, robot: str, seq: int = 0, stamp_ns: int | None = None,
             received_ns: int | None = None) -> bool:
        """A disparity for ``robot`` arrived. True when this ended a stale period.

        A map received (``received_ns``, wall clock) before its service's token went away
        does not end a liveliness loss: only input that arrived after the loss does.
        """
        now = self._clock()
        with self._lock:
            state = self._robots.get(robot)
            if state is None:
                self._robots[robot] = _RobotState(now, True, seq, stamp_ns)
                return False
            was_stale = self._stale(state, now)
            state.last_input, state.ever_input = now, True
            state.seq, state.stamp_ns = seq, stamp_ns
            if (state.lost_reason and received_ns is not None
                    and received_ns <= state.lost_wall_ns):
                return False
            state.lost_reason = ""
            state.last_stop = -math.inf
            return was_stale

    def lost(self, robots: Iterable[str] | None, reason: str) -> list[str]:
        """The disparity service of ``robots`` (None = every tracked robot) went away.
        Returns the robots affected; they are due a stop at once."""
        with self._lock:
            names = list(self._robots) if robots is None else [r for r in robots
                                                               if r in self._robots]
            wall = self._wall()
            for name in names:
                self._robots[name].lost_reason = reason
                self._robots[name].lost_wall_ns = wall
                self._robots[name].last_stop = -math.inf
            return names

    def forget_silent(self) -> list[str]:
        """Forget the robots (not watched) whose last input is older than ``stale_ms`` +
        ``forget_s``: their stop episode has lasted ``forget_s``. Returns them."""
        if self.forget_s is None:
            return []
        limit = self._clock() - self.stale_s - self.forget_s
        with self._lock:
            gone = [r for r, st in self._robots.items()
                    if not st.watched and st.last_input < limit]
            for robot in gone:
                del self._robots[robot]
        return gone

    def forget(self, robot: str) -> None:
        with self._lock:
            state = self._robots.get(robot)
            if state is not None and not state.watched:
                del self._robots[robot]

    def _stale(self, state: _RobotState, now: float) -> bool:
        return bool(state.lost_reason) or now - state.last_input > self.stale_s

    def is_stale(self, robot: str) -> bool:
        with self._lock:
            state = self._robots.get(robot)
            return state is not None and self._stale(state, self._clock())

    def stale_robots(self) -> list[str]:
        now = self._clock()
        with self._lock:
            return sorted(r for r, s in self._robots.items() if self._stale(s, now))

    def robots(self) -> list[str]:
        with self._lock:
            return sorted(self._robots)

    def due(self) -> list[tuple[str, str, int, int | None]]:
        """Stale robots due a ``stop`` now: (robot, reason, last seq, last stamp_ns)."""
        now = self._clock()
        out = []
        with self._lock:
            for robot, state in self._robots.items():
                if not self._stale(state, now) or now - state.last_stop < self.period_s:
                    continue
                # keep a steady rhythm; resync when far behind (a long pause)
                state.last_stop = (state.last_stop + self.period_s
                                   if now - state.last_stop < 2 * self.period_s else now)
                if state.lost_reason:
                    reason = state.lost_reason
                else:
                    age_ms = (now - state.last_input) * 1e3
                    what = "no disparity" if state.ever_input else "no disparity yet"
                    reason = f"{what} for {age_ms:.0f} ms"
                out.append((robot, reason, state.seq, state.stamp_ns))
        return out

    def next_due_in(self) -> float:
        """Seconds until the earliest robot may become due (for the service's wait)."""
        now = self._clock()
        best = math.inf
        with self._lock:
            for state in self._robots.values():
                if self._stale(state, now):
                    wait = state.last_stop + self.period_s - now
                else:
                    wait = state.last_input + self.stale_s - now + 1e-3
                best = min(best, wait)
        return self.period_s if best == math.inf else max(0.0, best)


