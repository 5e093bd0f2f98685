"""The Zenoh shell of a pipeline service: freshest subscriber, publishers, status, token."""


from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from contextlib import suppress
from typing import Any

import zenoh

from stereonav.common.bus.session import undeclare_all
from stereonav.common.bus.status import declare_alive, declare_status
from stereonav.common.logic.counters import Counters
from stereonav.common.logic.slots import LatestSlots, RobotGate
from stereonav.common.logic.stats import RateLimitedLog
from stereonav.common.runtime.process import trim_heap
from stereonav.common.wire import keys

log = logging.getLogger(__name__)

#: how often a service loop returns freed heap memory to the system (bounded memory)
TRIM_PERIOD_S = 5.0


# --------------------------------------------------------------------------- subscriptions

class FreshestSubscriber:
    """Subscribe to ``key`` keeping only the newest payload per robot.

    The Zenoh callback copies the payload out and overwrites that robot's slot (counting
    an overwritten, never-taken one as ``dropped``); the service loop calls :meth:`take`.
    Before anything is copied, a robot the ``gate`` refuses (too many robots, not on the
    allow-list) and a payload above ``max_payload`` bytes are rejected and counted
    (``too_many_robots``, ``robot_not_allowed``, ``too_large``); the pending payloads hold
    at most ``max_pending_bytes`` together (the longest-waiting ones make room, as drops).
    ``undeclare()`` before closing the session (``close`` does it too).
    """

    def __init__(self, session: zenoh.Session, key: str, counters: Counters, *,
                 gate: RobotGate | None = None, max_payload: int | None = None,
                 max_pending_bytes: int | None = None) -> None:
        self.slots: LatestSlots[tuple[bytes, int]] = LatestSlots(max_pending_bytes)
        self._counters = counters
        self._gate = gate
        self._max_payload = max_payload
        self._rejects = RateLimitedLog(log)
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _refuse(self, reason: str, detail: str) -> None:
        self._counters.on_rejected(reason, f"{detail} [{reason}]")
        self._rejects.warning(reason, "rejected: %s [%s]", detail, reason)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            robot = keys.robot_of(key)
        except ValueError:
            self._counters.on_rejected("bad_key", f"sample on unexpected key {key!r}")
            return
        if self._gate is not None:
            why = self._gate.admit(robot)
            if why:
                self._counters.on_received()
                self._refuse(why, f"sample on {key}: robot {robot!r} is not served "
                                  f"(--max-robots {self._gate.max_robots}, --robots)")
                return
        self._counters.on_received(robot)
        size = len(sample.payload)
        if self._max_payload is not None and size > self._max_payload:
            self._refuse("too_large", f"payload of {size} bytes on {key} exceeds the limit "
                                      f"{self._max_payload}")
            return
        dropped = self.slots.put(robot, (sample.payload.to_bytes(), time.time_ns()), size)
        if dropped:
            self._counters.on_dropped(dropped)

    def take(self, timeout: float | None = None) -> tuple[str, tuple[bytes, int]] | None:
        """(robot, (payload, receive time ns)) of the longest-waiting robot, or None."""
        return self.slots.take(timeout)

    def close(self) -> None:
        self.slots.close()
        with suppress(zenoh.ZError):
            self._sub.undeclare()


class Publishers:
    """One declared (express) publisher per key, made on first use (many robots)."""

    def __init__(self, session: zenoh.Session, encoding: zenoh.Encoding,
                 limit: int = 1024, priority: zenoh.Priority | None = None) -> None:
        self._session = session
        self._encoding = encoding
        self._limit = limit
        self._priority = priority
        self._pubs: dict[str, zenoh.Publisher] = {}

    def declare(self, key: str) -> zenoh.Publisher:
        """The publisher of ``key`` (declared now if new: do it at startup for a known key)."""
        pub = self._pubs.get(key)
        if pub is None:
            if len(self._pubs) >= self._limit:
                oldest = next(iter(self._pubs))
                with suppress(zenoh.ZError):
                    self._pubs.pop(oldest).undeclare()
            pub = self._session.declare_publisher(key, encoding=self._encoding, express=True,
                                                  priority=self._priority)
            self._pubs[key] = pub
        return pub

    def put(self, key: str, payload: bytes) -> None:
        self.declare(key).put(payload)

    def forget(self, key: str) -> None:
        """Undeclare ``key``'s publisher, if declared (a forgotten robot)."""
        pub = self._pubs.pop(key, None)
        if pub is not None:
            with suppress(zenoh.ZError):
                pub.undeclare()

    def close(self) -> None:
        for pub in self._pubs.values():
            with suppress(zenoh.ZError):
                pub.undeclare()
        self._pubs.clear()


class ServiceShell:
    """The Zenoh entities every pipeline service (disparity, decide) declares, in order.

    On construction: the status queryable ``stereonav/<robot>/status/<service>``, a
    :class:`FreshestSubscriber` on ``in_key(robot)`` and per-robot :class:`Publishers`
    (``out_key(robot)`` declared at once for a fixed robot, so it is matched before the
    first frame). :meth:`own` adds entities of the service's own to undeclare at the end;
    :meth:`ready` declares the liveliness token last (alive means ready); :meth:`loop`
    serves the freshest samples until ``stop``. A context manager: everything is
    undeclared on exit.
    """

    def __init__(self, session: zenoh.Session, service: str, robot: str, *,
                 in_key: Callable[[str], str], out_key: Callable[[str], str],
                 encoding: zenoh.Encoding, counters: Counters,
                 params: dict[str, Any] | None = None,
                 extra: Callable[[], dict[str, Any]] | None = None,
                 priority: zenoh.Priority | None = None, gate: RobotGate | None = None,
                 max_payload: int | None = None,
                 max_pending_bytes: int | None = None) -> None:
        self.session, self.service, self.robot = session, service, robot
        self.out_key = out_key
        limit = 1024 if gate is None else gate.max_robots + len(gate.keep)
        self.pubs = Publishers(session, encoding, limit=limit, priority=priority)
        self._owned: list[Any] = [declare_status(session, keys.status_key(robot, service),
                                                 counters, params, extra=extra)]
        self.sub = FreshestSubscriber(session, in_key(robot), counters, gate=gate,
                                      max_payload=max_payload,
                                      max_pending_bytes=max_pending_bytes)
        self._owned.append(self.sub)
        if robot != keys.WILDCARD:
            self.pubs.declare(out_key(robot))

    def own(self, entity: Any) -> Any:
        """Undeclare ``entity`` with the rest at exit; returns it."""
        self._owned.append(entity)
        return entity

    def ready(self) -> None:
        """Declare the liveliness token ``stereonav/<robot>/alive/<service>/<instance>``."""
        self._owned.append(declare_alive(self.session, self.robot, self.service))

    def publish(self, robot: str, payload: bytes) -> None:
        self.pubs.put(self.out_key(robot), payload)

    def forget(self, robot: str) -> None:
        """A forgotten robot: its pending input and its publisher go."""
        self.sub.slots.discard(robot)
        self.pubs.forget(self.out_key(robot))

    def loop(self, stop: threading.Event, handle: Callable[[str, bytes, int], Any], *,
             tick: Callable[[], Any] | None = None,
             timeout: Callable[[], float] | float = 0.1) -> None:
        """Until ``stop``: ``tick()``, then wait up to ``timeout`` (seconds, or a function
        giving them) for the freshest sample and ``handle(robot, payload, receive_ns)``.
        Every ``TRIM_PERIOD_S`` the freed heap goes back to the system."""
        trimmed = time.monotonic()
        while not stop.is_set():
            if tick is not None:
                tick()
            if time.monotonic() - trimmed > TRIM_PERIOD_S:
                trim_heap()
                trimmed = time.monotonic()
            got = self.sub.take(timeout=timeout() if callable(timeout) else timeout)
            if got is not None:
                robot, (payload, recv_ns) = got
                handle(robot, payload, recv_ns)

    def close(self) -> None:
        undeclare_all(*reversed(self._owned))
        self._owned.clear()
        self.pubs.close()

    def __enter__(self) -> ServiceShell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


