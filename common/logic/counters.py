"""A service's counters (received, dropped, rejected by reason, fps), thread-safe."""


from __future__ import annotations

import os
import socket
import threading
import time
from collections import deque
from typing import Any

from stereonav.common.logic.stats import RateLimitedLog
from stereonav.common.wire.messages import MessageError

_HOSTNAME = socket.gethostname()


# --------------------------------------------------------------------------- counters

class Counters:
    """A service's counters, safe to update from Zenoh callback threads.

    ``status()`` is the JSON object its status queryable answers.
    """

    def __init__(self, service: str, robot: str, fps_window_s: float = 5.0) -> None:
        self.service = service
        self.robot = robot
        self.received = 0
        self.processed = 0
        self.dropped = 0
        self.published = 0
        self.rejected: dict[str, int] = {}
        self.last_error = ""
        self.robots: dict[str, int] = {}          # robot -> messages received
        self.started = time.monotonic()
        self._window = fps_window_s
        self._done: deque[float] = deque()
        self._lock = threading.Lock()

    def on_received(self, robot: str | None = None) -> None:
        with self._lock:
            self.received += 1
            if robot is not None:
                self.robots[robot] = self.robots.get(robot, 0) + 1

    def forget(self, robot: str) -> None:
        """A many-robot service forgot ``robot``: it leaves ``robots``."""
        with self._lock:
            self.robots.pop(robot, None)

    def on_dropped(self, n: int = 1) -> None:
        with self._lock:
            self.dropped += n

    def on_rejected(self, reason: str, detail: str) -> None:
        with self._lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            self.last_error = detail

    def reject(self, exc: MessageError, what: str, key: str, limiter: RateLimitedLog) -> None:
        """Count a rejected payload under its reason and log one line about it (at most
        one a second per reason, through ``limiter``)."""
        self.on_rejected(exc.reason, str(exc))
        limiter.warning(exc.reason, "rejected %s on %s: %s", what, key, exc)

    def on_error(self, detail: str) -> None:
        with self._lock:
            self.last_error = detail

    def on_processed(self) -> None:
        now = time.monotonic()
        with self._lock:
            self.processed += 1
            self._done.append(now)
            while self._done and now - self._done[0] > self._window:
                self._done.popleft()

    def on_published(self, n: int = 1) -> None:
        with self._lock:
            self.published += n

    def fps(self) -> float:
        now = time.monotonic()
        with self._lock:
            while self._done and now - self._done[0] > self._window:
                self._done.popleft()
            if len(self._done) < 2:
                return 0.0
            span = max(now - self._done[0], 1e-9)
            return (len(self._done) - 1) / span if span <= self._window else 0.0

    def status(self, params: dict[str, Any] | None = None,
               extra: dict[str, Any] | None = None) -> dict[str, Any]:
        fps = self.fps()
        with self._lock:
            out: dict[str, Any] = {
                "service": self.service, "robot": self.robot, "host": _HOSTNAME,
                "pid": os.getpid(),
                "uptime_s": round(time.monotonic() - self.started, 3),
                "received": self.received, "processed": self.processed,
                "dropped": self.dropped, "published": self.published,
                "rejected": dict(self.rejected), "fps": round(fps, 2),
                "last_error": self.last_error, "robots": sorted(self.robots),
                "params": params or {},
            }
        if extra:
            out.update(extra)
        return out


