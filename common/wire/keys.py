"""Zenoh key expressions of stereonav (the spec for other languages is docs/messages.md).

Every key is ``stereonav/<robot>/<topic>[/<service>]``:

- ``stereonav/<robot>/pair``                stereo pairs (camera or replay -> disparity)
- ``stereonav/<robot>/disparity``           disparity maps (disparity -> decide)
- ``stereonav/<robot>/direction``           decisions (decide -> drive, or the robot)
- ``stereonav/<robot>/cmd_vel``             velocity commands (drive -> the robot's base)
- ``stereonav/<robot>/scan``                planar range scans (from disparity maps)
- ``stereonav/<robot>/odom``                odometry (the robot's pose and velocities)
- ``stereonav/<robot>/alive/<service>/<instance>``  liveliness token of a running service
  (``<instance>``: its Zenoh session id, so two processes never share a token key)
- ``stereonav/<robot>/status/<service>``    queryable answering the service's JSON status

A robot id (and a service name) is one key chunk: 1 to 64 characters of ``A-Z a-z 0-9 _ -``.
Subscribers (and only they) may pass ``*`` as robot to match every robot.
"""

from __future__ import annotations

import re

from stereonav.common.wire.errors import KeyExprError as KeyExprError

PREFIX = "stereonav"
WILDCARD = "*"
#: the robot id every command uses when no ``--robot`` is given
DEFAULT_ROBOT = "robot"
MAX_ID_LENGTH = 64

PAIR = "pair"
DISPARITY = "disparity"
DIRECTION = "direction"
CMD_VEL = "cmd_vel"
SCAN = "scan"
ODOM = "odom"
ALIVE = "alive"
STATUS = "status"
TOPICS = (PAIR, DISPARITY, DIRECTION, CMD_VEL, SCAN, ODOM)

_ID = re.compile(rf"[A-Za-z0-9_-]{{1,{MAX_ID_LENGTH}}}")


def validate_robot(robot: str, allow_wildcard: bool = False) -> str:
    """``robot`` if it is a valid robot id (or ``*`` when allowed), else KeyExprError."""
    if allow_wildcard and robot == WILDCARD:
        return robot
    if not isinstance(robot, str) or not _ID.fullmatch(robot):
        allowed = " (or '*' to match every robot)" if allow_wildcard else ""
        raise KeyExprError(
            f"bad robot id {robot!r}: use 1 to {MAX_ID_LENGTH} characters of "
            f"A-Z a-z 0-9 _ -{allowed}"
        )
    return robot


def validate_service(service: str, allow_wildcard: bool = False) -> str:
    """Return ``service`` if it is a valid service name (one key chunk), else raise KeyExprError."""
    if allow_wildcard and service == WILDCARD:
        return service
    if not isinstance(service, str) or not _ID.fullmatch(service):
        raise KeyExprError(
            f"bad service name {service!r}: use 1 to {MAX_ID_LENGTH} characters of "
            "A-Z a-z 0-9 _ -"
        )
    return service


def topic_key(robot: str, topic: str) -> str:
    """``stereonav/<robot>/<topic>`` for a data topic (``pair``, ``disparity``,
    ``direction``, ``cmd_vel``, ``scan``, ``odom``); ``robot`` may be ``*`` (subscribers)."""
    if topic not in TOPICS:
        raise KeyExprError(f"unknown topic {topic!r}: use one of {', '.join(TOPICS)}")
    return f"{PREFIX}/{validate_robot(robot, allow_wildcard=True)}/{topic}"


def pair_key(robot: str) -> str:
    """``stereonav/<robot>/pair``; ``robot`` may be ``*`` (subscribers)."""
    return topic_key(robot, PAIR)


def disparity_key(robot: str) -> str:
    """``stereonav/<robot>/disparity``; ``robot`` may be ``*`` (subscribers)."""
    return topic_key(robot, DISPARITY)


def direction_key(robot: str) -> str:
    """``stereonav/<robot>/direction``; ``robot`` may be ``*`` (subscribers)."""
    return topic_key(robot, DIRECTION)


def cmd_vel_key(robot: str) -> str:
    """``stereonav/<robot>/cmd_vel``; ``robot`` may be ``*`` (subscribers)."""
    return topic_key(robot, CMD_VEL)


def scan_key(robot: str) -> str:
    """``stereonav/<robot>/scan``; ``robot`` may be ``*`` (subscribers)."""
    return topic_key(robot, SCAN)


def odom_key(robot: str) -> str:
    """``stereonav/<robot>/odom``; ``robot`` may be ``*`` (subscribers)."""
    return topic_key(robot, ODOM)


def alive_key(robot: str, service: str, instance: str | None = None) -> str:
    """``stereonav/<robot>/alive/<service>`` (either may be ``*``), or with ``instance`` the
    token key of one process: ``stereonav/<robot>/alive/<service>/<instance>``. Liveliness
    subscribers and queriers use :func:`alive_pattern`, which matches both."""
    key = (f"{PREFIX}/{validate_robot(robot, allow_wildcard=True)}/{ALIVE}/"
           f"{validate_service(service, allow_wildcard=True)}")
    if instance is None:
        return key
    if not isinstance(instance, str) or not _ID.fullmatch(instance):
        raise KeyExprError(f"bad instance id {instance!r}: use 1 to {MAX_ID_LENGTH} "
                           "characters of A-Z a-z 0-9 _ -")
    return f"{key}/{instance}"


def alive_pattern(robot: str = WILDCARD, service: str = WILDCARD) -> str:
    """``stereonav/<robot>/alive/<service>/**``: every token of that service, each
    instance's (and a token without an instance, as older versions declared)."""
    return f"{alive_key(robot, service)}/**"


def service_token(key: str) -> str:
    """The alive key without its instance: ``stereonav/<robot>/alive/<service>``."""
    parts = _parts(key)
    if parts[2] != ALIVE:
        raise KeyExprError(f"not an alive key: {key!r}")
    return "/".join(parts[:4])


def status_key(robot: str, service: str) -> str:
    """``stereonav/<robot>/status/<service>``; either may be ``*`` (queriers)."""
    return (f"{PREFIX}/{validate_robot(robot, allow_wildcard=True)}/{STATUS}/"
            f"{validate_service(service, allow_wildcard=True)}")


def _parts(key: str) -> list[str]:
    parts = str(key).split("/")
    ok = (
        len(parts) >= 3 and parts[0] == PREFIX
        and ((len(parts) == 3 and parts[2] in TOPICS)
             or (len(parts) == 4 and parts[2] in (ALIVE, STATUS) and parts[3] != "")
             or (len(parts) == 5 and parts[2] == ALIVE and "" not in parts[3:]))
    )
    if not ok:
        raise KeyExprError(f"not a stereonav key: {key!r} (expected {PREFIX}/<robot>/<topic>)")
    return parts


def robot_of(key: str, allow_wildcard: bool = False) -> str:
    """The ``<robot>`` chunk of any stereonav key (KeyExprError if ``key`` is not one; ``*``
    only with ``allow_wildcard``, as a liveliness token of a many-robot service has it)."""
    return validate_robot(_parts(key)[1], allow_wildcard)


def topic_of(key: str) -> str:
    """``pair``, ``disparity``, ``direction``, ``cmd_vel``, ``scan``, ``odom``, ``alive`` or
    ``status`` (ValueError if not ours)."""
    return _parts(key)[2]


def service_of(key: str) -> str:
    """The ``<service>`` chunk of an alive or status key (ValueError for other keys)."""
    parts = _parts(key)
    if len(parts) < 4:
        raise KeyExprError(f"not an alive/status key: {key!r}")
    return validate_service(parts[3])
