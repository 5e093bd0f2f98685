"""Freshest-item mailboxes: a slow consumer never builds a backlog."""

from __future__ import annotations

import logging
import threading
import time
from typing import Generic, TypeVar

log = logging.getLogger(__name__)
T = TypeVar("T")


# --------------------------------------------------------------------------- freshest frame

class LatestSlots(Generic[T]):
    """Freshest-item mailboxes, one per key (robot): ``put`` overwrites, never queues.

    ``take`` hands out the pending item that has waited longest (fair across robots).
    Thread-safe: producers are Zenoh callback threads, the consumer is the service loop.
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._items: dict[str, tuple[int, T]] = {}
        self._order = 0
        self._closed = False
        self._woken = False

    def put(self, key: str, item: T) -> bool:
        """Store ``item`` for ``key``; True when it overwrote one never taken (a drop)."""
        with self._cond:
            dropped = key in self._items
            self._order += 1
            # an overwritten item keeps its place in line (its robot has waited that long)
            order = self._items[key][0] if dropped else self._order
            self._items[key] = (order, item)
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
            return key, self._items.pop(key)[1]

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


