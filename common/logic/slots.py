"""Freshest-item mailboxes: a slow consumer never builds a backlog."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

from stereonav.common.logic.errors import PipelineError
from stereonav.common.wire import keys

log = logging.getLogger(__name__)
T = TypeVar("T")


# --------------------------------------------------------------------------- freshest frame

class LatestSlots(Generic[T]):
    """Freshest-item mailboxes, one per key (robot): ``put`` overwrites, never queues.

    ``take`` hands out the pending item that has waited longest (fair across robots).
    With ``max_bytes``, the pending items together hold at most that many bytes (each
    ``put`` says its size): a new item first pushes out the longest-waiting other ones.
    Thread-safe: producers are Zenoh callback threads, the consumer is the service loop.
    """

    def __init__(self, max_bytes: int | None = None) -> None:
        self._cond = threading.Condition()
        self._items: dict[str, tuple[int, T, int]] = {}
        self._order = 0
        self._bytes = 0
        self.max_bytes = max_bytes
        self._closed = False
        self._woken = False

    def put(self, key: str, item: T, nbytes: int = 0) -> int:
        """Store ``item`` (of ``nbytes``) for ``key``; returns how many items never taken
        it pushed out: its own overwritten one, and others over ``max_bytes``."""
        with self._cond:
            old = self._items.pop(key, None)
            dropped = 0
            if old is not None:
                dropped, self._bytes = 1, self._bytes - old[2]
            if self.max_bytes is not None:
                while self._items and self._bytes + nbytes > self.max_bytes:
                    oldest = min(self._items, key=lambda k: self._items[k][0])
                    self._bytes -= self._items.pop(oldest)[2]
                    dropped += 1
            self._order += 1
            # an overwritten item keeps its place in line (its robot has waited that long)
            order = old[0] if old is not None else self._order
            self._items[key] = (order, item, nbytes)
            self._bytes += nbytes
            self._cond.notify()
            return dropped

    def take(self, timeout: float | None = None) -> tuple[str, T] | None:
        """The longest-waiting pending (key, item), or None after ``timeout`` / ``close``."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self._items and not self._closed and not self._woken:
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(remaining)
            self._woken = False
            if not self._items:
                return None
            key = min(self._items, key=lambda k: self._items[k][0])
            _, item, nbytes = self._items.pop(key)
            self._bytes -= nbytes
            return key, item

    def discard(self, key: str) -> None:
        """Drop ``key``'s pending item, if any (a forgotten robot)."""
        with self._cond:
            old = self._items.pop(key, None)
            if old is not None:
                self._bytes -= old[2]

    @property
    def pending_bytes(self) -> int:
        with self._cond:
            return self._bytes

    def wake(self) -> None:
        """Make a waiting (or the next) ``take`` return at once, with None if nothing waits."""
        with self._cond:
            self._woken = True
            self._cond.notify_all()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)


# --------------------------------------------------------------------------- many robots

DEFAULT_MAX_ROBOTS = 64
#: seconds a robot of a many-robot service may be silent before it is forgotten (decide
#: counts them after its stale time: that many seconds of stops)
DEFAULT_FORGET_S = 10.0


class RobotGate:
    """Which robots a many-robot service (``--robot '*'``) serves: at most ``max_robots``
    at a time, only those of ``allow`` when given; one silent for ``forget_s`` seconds
    (None: never) is forgotten, which frees its place. ``keep`` robots are always admitted
    and never forgotten (a fixed ``--robot``, the ``--robots`` list).

    :meth:`admit` is called for every sample, from Zenoh callback threads, before its
    payload is copied: a refused robot costs nothing more. Refusal reasons are counted by
    the services under ``rejected``: ``robot_not_allowed``, ``too_many_robots``.
    """

    def __init__(self, max_robots: int = DEFAULT_MAX_ROBOTS,
                 allow: frozenset[str] | None = None, forget_s: float | None = DEFAULT_FORGET_S,
                 keep: frozenset[str] = frozenset(),
                 clock: Callable[[], float] = time.monotonic) -> None:
        if max_robots < 1:
            raise PipelineError(f"--max-robots must be >= 1, got {max_robots}")
        if forget_s is not None and not forget_s > 0:
            raise PipelineError(f"--forget-s must be > 0, got {forget_s:g}")
        self.max_robots = max_robots
        self.allow = allow
        self.forget_s = forget_s
        self.keep = keep
        self._clock = clock
        self._seen: dict[str, float] = {r: clock() for r in keep}
        self._lock = threading.Lock()

    def admit(self, robot: str) -> str:
        """"" when ``robot`` is served (its last-seen time updated), else the reason."""
        now = self._clock()
        with self._lock:
            if robot in self._seen:
                self._seen[robot] = now
                return ""
            if self.allow is not None and robot not in self.allow:
                return "robot_not_allowed"
            if len(self._seen) >= self.max_robots:
                return "too_many_robots"
            self._seen[robot] = now
            return ""

    def forget(self, robot: str) -> None:
        with self._lock:
            if robot not in self.keep:
                self._seen.pop(robot, None)

    def forget_silent(self) -> list[str]:
        """Forget the robots silent for ``forget_s``; returns them."""
        if self.forget_s is None:
            return []
        limit = self._clock() - self.forget_s
        with self._lock:
            gone = [r for r, t in self._seen.items() if t < limit and r not in self.keep]
            for robot in gone:
                del self._seen[robot]
        return gone

    def robots(self) -> list[str]:
        with self._lock:
            return sorted(self._seen)


def parse_robots(text: str | None, robot: str) -> frozenset[str] | None:
    """``--robots r1,r2`` -> the allow-list (None when not given); only with ``--robot '*'``."""
    if text is None:
        return None
    if robot != keys.WILDCARD:
        raise PipelineError("--robots is for a many-robot service: give it with --robot '*'")
    names = [name.strip() for name in text.split(",") if name.strip()]
    if not names:
        raise PipelineError(f"--robots needs robot ids separated by commas, got {text!r}")
    return frozenset(keys.validate_robot(name) for name in names)
