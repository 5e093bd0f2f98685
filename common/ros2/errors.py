"""Errors of the ROS 2 area."""

from __future__ import annotations

from stereonav.common.errors import StereonavError, UsageError

__all__ = ["CdrError", "Ros2Error", "Ros2UsageError"]


class Ros2Error(StereonavError):
    """Anything the ROS 2 area refuses."""


class Ros2UsageError(Ros2Error, UsageError):
    """A bad ROS 2 name, domain, QoS or source spec given on the command line."""


class CdrError(Ros2Error, ValueError):
    """A ROS 2 payload (CDR message or rmw_zenoh attachment) that cannot be used; ``reason``
    is a short, stable counter key (one of ``REASONS``), like the bus messages' reasons."""

    REASONS = (
        "too_large",       # payload above the limit, or an image above the size limit
        "bad_cdr",         # not a CDR message of the expected type (header, truncated, ...)
        "bad_encoding",    # an Image encoding other than mono8, bgr8, rgb8
        "size_mismatch",   # Image data length does not match height x step / width
        "pair_size_mismatch",  # a left and a right image of one stamp differ in size
        "bad_field",       # a field out of range (zero size, bad calibration)
        "bad_attachment",  # an rmw_zenoh attachment in neither known format
    )

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{detail} [{reason}]")
        self.reason = reason
        self.detail = detail

    def __reduce__(self) -> tuple[type[CdrError], tuple[str, str]]:
        return (type(self), (self.reason, self.detail))
