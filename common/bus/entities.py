"""Generic Zenoh entities for the areas above the bus (``common/ros2``): a publisher whose
samples may carry an attachment, a liveliness token, a subscriber that hands its callback
the key and the payload bytes, and the session's id. With them only the bus imports zenoh.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext

from stereonav.common.bus.status import instance_id

__all__ = ["Publisher", "Session", "declare_subscriber", "declare_token", "session_id"]

#: the session type, for the hints of code above the bus
Session = zenoh.Session


def session_id(session: zenoh.Session) -> str:
    """The session's Zenoh id (hex), as liveliness token keys carry it."""
    return instance_id(session)


class Publisher:
    """One key's publisher: ``reliable`` (else best effort), ``express`` (no batching),
    ``drop`` (drop under congestion rather than block the caller).

    ``cache_depth``: a zenoh-ext advanced publisher keeping the last ``cache_depth``
    samples for subscribers that join later (their history query), detectable through
    liveliness, and, when reliable, announcing its last sequence number every
    ``heartbeat_s`` when it changed (sample-miss detection): what rmw_zenoh declares for
    a transient-local ROS 2 publisher (``/tf_static``)."""

    def __init__(self, session: zenoh.Session, key: str, *, reliable: bool = True,
                 express: bool = True, drop: bool = True, cache_depth: int | None = None,
                 heartbeat_s: float = 1.0) -> None:
        self.key = key
        congestion = zenoh.CongestionControl.DROP if drop else zenoh.CongestionControl.BLOCK
        reliability = zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT
        self._pub: Any
        if cache_depth is None:
            self._pub = session.declare_publisher(key, express=express,
                                                  congestion_control=congestion,
                                                  reliability=reliability)
            return
        miss = (zenoh.ext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=heartbeat_s)
                if reliable else None)
        self._pub = zenoh.ext.declare_advanced_publisher(
            session, key, express=express, congestion_control=congestion,
            reliability=reliability, cache=zenoh.ext.CacheConfig(cache_depth),
            sample_miss_detection=miss, publisher_detection=True)

    def put(self, payload: bytes, attachment: bytes | None = None) -> None:
        if attachment is None:
            self._pub.put(payload)
        else:
            self._pub.put(payload, attachment=attachment)

    def undeclare(self) -> None:
        self._pub.undeclare()


def declare_token(session: zenoh.Session, key: str) -> zenoh.LivelinessToken:
    """A liveliness token on ``key`` (undeclare it, or let the session close, to retire it)."""
    return session.liveliness().declare_token(key)


def declare_subscriber(session: zenoh.Session, key: str,
                       callback: Callable[[str, bytes], Any], *,
                       max_payload: int | None = None,
                       on_too_large: Callable[[str, int, int], Any] | None = None
                       ) -> zenoh.Subscriber[None]:
    """Subscribe to ``key``; ``callback(key_of_the_sample, payload)`` runs on Zenoh's thread.
    A payload above ``max_payload`` bytes is never copied off the bus: it goes to
    ``on_too_large(key, size, limit)`` instead (or is dropped)."""

    def on_sample(sample: zenoh.Sample) -> None:
        if max_payload is not None:
            size = len(sample.payload)
            if size > max_payload:
                if on_too_large is not None:
                    on_too_large(str(sample.key_expr), size, max_payload)
                return
        callback(str(sample.key_expr), sample.payload.to_bytes())

    return session.declare_subscriber(key, on_sample)
