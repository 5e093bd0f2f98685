"""What travels on the bus: key expressions, versioned msgpack messages, image payloads.

The codec's face, for Python users of the wire format (the spec for every language is
docs/messages.md)::

    from stereonav.common.wire import Direction, decode_direction, MessageError

    try:
        d = decode_direction(payload)          # bounded, validated decoding
    except MessageError as exc:                # exc.reason: one of REASONS
        ...

Key expressions are in :mod:`stereonav.common.wire.keys` (``direction_key(robot)`` ...).
"""

from __future__ import annotations

from stereonav.common.wire.errors import KeyExprError, MessageError
from stereonav.common.wire.images import (
    disparity_array,
    disparity_from_array,
    pair_from_images,
    pair_images,
)
from stereonav.common.wire.messages import (
    ACTIONS,
    ENCODINGS,
    KINDS,
    REASONS,
    VERSION,
    Camera,
    CmdVel,
    Direction,
    Disparity,
    Odometry,
    Pair,
    Scan,
    View,
    decode,
    decode_cmd_vel,
    decode_direction,
    decode_disparity,
    decode_for_key,
    decode_odom,
    decode_pair,
    decode_scan,
    encode,
    encode_cmd_vel,
    encode_direction,
    encode_disparity,
    encode_odom,
    encode_pair,
    encode_scan,
    to_jsonable,
)

__all__ = [
    "ACTIONS",
    "ENCODINGS",
    "KINDS",
    "REASONS",
    "VERSION",
    "Camera",
    "CmdVel",
    "Direction",
    "Disparity",
    "KeyExprError",
    "MessageError",
    "Odometry",
    "Pair",
    "Scan",
    "View",
    "decode",
    "decode_cmd_vel",
    "decode_direction",
    "decode_disparity",
    "decode_for_key",
    "decode_odom",
    "decode_pair",
    "decode_scan",
    "disparity_array",
    "disparity_from_array",
    "encode",
    "encode_cmd_vel",
    "encode_direction",
    "encode_disparity",
    "encode_odom",
    "encode_pair",
    "encode_scan",
    "pair_from_images",
    "pair_images",
    "to_jsonable",
]
