"""Generic Zenoh entities for the areas above the bus (``common/ros2``): a publisher whose
samples may carry an attachment, a liveliness token, a subscriber that hands its callback
the key and the payload bytes, and the session's id. With them only the bus imports zenoh.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh

from stereonav.common.bus.status import instance_id

__all__ = ["Publisher", "Session", "declare_subscriber", "declare_token", "session_id"]

#: the session type, for the hints of code above the bus
Session = zenoh.Session


def session_id(session: zenoh.Session) -> str:
    """The session's Zenoh id (hex), as liveliness token keys carry it."""
    return instance_id(session)


class Publisher:
    """One key's publisher: ``reliable`` (else best effort), ``express`` (no batching),
    ``drop`` (drop under congestion rather than block the caller)."""

    def __init__(self, session: zenoh.Session, key: str, *, reliable: bool = True,
                 express: bool = True, drop: bool = True) -> None:
        self.key = key
        self._pub = session.declare_publisher(
            key, express=express,
            congestion_control=(zenoh.CongestionControl.DROP if drop
                                else zenoh.CongestionControl.BLOCK),
            reliability=(zenoh.Reliability.RELIABLE if reliable
                         else zenoh.Reliability.BEST_EFFORT))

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
