"""The decide service's fail-safe: stale robots get ``stop`` 20 times a second."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from stereonav.common.logic.errors import PipelineError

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


class FailSafe:
    """Per-robot stale detection for the decide service.

    A robot is *stale* when no disparity arrived for ``stale_ms``, or when the liveliness
    token of the disparity service serving it disappeared (``lost``). While stale,
    :meth:`due` returns it every ``period_s`` (the caller publishes ``stop``). Input
    (:meth:`seen`) or the token coming back (:meth:`regained`) ends it.

    Robots are tracked once seen; ``watch(robot)`` tracks one from the start (a service
    with a fixed robot id says stop when nothing has ever arrived).
    """

    def __init__(self, stale_ms: float = DEFAULT_STALE_MS, period_s: float = STOP_PERIOD_S,
                 clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], int] = time.time_ns) -> None:
        if not stale_ms > 0:
            raise PipelineError(f"--stale-ms must be > 0, got {stale_ms}")
        self.stale_s = stale_ms / 1e3
        self.period_s = period_s
        self._clock = clock
        self._wall = wall
        self._robots: dict[str, _RobotState] = {}
        self._lock = threading.Lock()

    def watch(self, robot: str) -> None:
        with self._lock:
            self._robots.setdefault(robot, _RobotState(self._clock(), False))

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

    def regained(self, robots: Iterable[str] | None) -> None:
        with self._lock:
            names = list(self._robots) if robots is None else list(robots)
            for name in names:
                state = self._robots.get(name)
                if state is not None:
                    # still stale by the timer until a disparity actually arrives
                    state.lost_reason = ""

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


