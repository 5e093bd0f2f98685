"""Old data never steers: a message is judged by its ``stamp_ns`` against this machine's
clock, not by when it arrived, and by its ``seq``.

One set of rules for every service that acts on a stamped input: decide on disparity
maps (:class:`~stereonav.common.logic.failsafe.FailSafe`), drive on directions
(:class:`~stereonav.common.logic.drive.DriveLoop`). The caller keeps the last accepted
``(seq, stamp_ns)`` per robot and passes it in; a refusal is a MessageError whose reason
the caller counts in its status (docs/messages.md section 6b).
"""

from __future__ import annotations

from dataclasses import dataclass

from stereonav.common.logic.errors import PipelineError
from stereonav.common.wire.errors import MessageError

__all__ = ["DEFAULT_MAX_SKEW_MS", "FUTURE_STAMP", "OLD_SEQ", "STALE_STAMP", "Freshness"]

#: how far in the future (the sender's clock ahead of ours) a stamp may be: synchronised
#: clocks (chrony/NTP) agree to a few ms on a LAN; 250 ms leaves room for a Wi-Fi-synced
#: robot and still refuses a message from an unsynchronised one
DEFAULT_MAX_SKEW_MS = 250.0
#: reasons a well-formed message is refused (counted under ``rejected`` in the status)
STALE_STAMP = "stale_stamp"       # captured longer ago than --max-age-ms (or stamped 0)
FUTURE_STAMP = "future_stamp"     # stamped more than --max-skew-ms ahead of our clock
OLD_SEQ = "old_seq"               # seq not above the last accepted one, stamp not newer


@dataclass(frozen=True)
class Freshness:
    """The limits of ``--max-age-ms`` and ``--max-skew-ms`` (checked here: UsageError);
    ``what`` names the message in refusals ("map", "direction")."""

    max_age_ms: float
    max_skew_ms: float = DEFAULT_MAX_SKEW_MS
    what: str = "message"

    def __post_init__(self) -> None:
        if not self.max_age_ms > 0:
            raise PipelineError(f"--max-age-ms must be > 0, got {self.max_age_ms:g}")
        if not self.max_skew_ms >= 0:
            raise PipelineError(f"--max-skew-ms must be >= 0, got {self.max_skew_ms:g}")

    @property
    def max_age_ns(self) -> int:
        return int(self.max_age_ms * 1e6)

    @property
    def max_skew_ns(self) -> int:
        return int(self.max_skew_ms * 1e6)

    def check(self, robot: str, seq: int, stamp_ns: int, now_ns: int,
              last: tuple[int, int] | None = None) -> None:
        """Refuse a message that must not steer: MessageError ``stale_stamp`` (captured
        more than ``max_age_ms`` before ``now_ns``; stamp 0 is such a one),
        ``future_stamp`` (more than ``max_skew_ms`` after it) or ``old_seq`` (``seq`` not
        above ``last``'s and ``stamp_ns`` not later: a replay or a duplicate). A restarted
        sender counts from seq 0 again with new stamps, later than ``last``'s: accepted.
        ``last`` is the robot's last accepted ``(seq, stamp_ns)``, None when there is none.
        """
        age_ns = now_ns - stamp_ns
        if age_ns > self.max_age_ns:
            raise MessageError(STALE_STAMP, f"{self.what} seq {seq} of {robot} was captured "
                                            f"{age_ns / 1e6:.0f} ms ago (limit "
                                            f"{self.max_age_ms:g} ms)")
        if -age_ns > self.max_skew_ns:
            raise MessageError(FUTURE_STAMP, f"{self.what} seq {seq} of {robot} is stamped "
                                             f"{-age_ns / 1e6:.0f} ms in the future (clock "
                                             f"skew allowed {self.max_skew_ms:g} ms: are "
                                             "the clocks synchronised?)")
        if last is not None and seq <= last[0] and stamp_ns <= last[1]:
            raise MessageError(OLD_SEQ, f"{self.what} seq {seq} of {robot} is not newer than "
                               f"seq {last[0]} (a replay or a duplicate)")
