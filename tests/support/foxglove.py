"""Reading Foxglove's protobuf messages in tests without foxglove-sdk (which only encodes)."""

from __future__ import annotations


def _fields(buf: bytes) -> dict[int, object]:
    """Every field of a protobuf message (varint, 64-bit, length-delimited, 32-bit)."""
    def varint(at: int) -> tuple[int, int]:
        value = shift = 0
        while True:
            b = buf[at]
            value |= (b & 0x7F) << shift
            at, shift = at + 1, shift + 7
            if not b & 0x80:
                return value, at

    out: dict[int, object] = {}
    at = 0
    while at < len(buf):
        tag, at = varint(at)
        kind = tag & 7
        if kind == 0:
            out[tag >> 3], at = varint(at)
        elif kind == 1:
            out[tag >> 3], at = buf[at:at + 8], at + 8
        elif kind == 5:
            out[tag >> 3], at = buf[at:at + 4], at + 4
        else:
            n, at = varint(at)
            out[tag >> 3], at = buf[at:at + n], at + n
    return out


def decode_compressed_image(data: bytes) -> dict:
    """A protobuf foxglove.CompressedImage by hand (the wire format, not foxglove-sdk):
    field 1 timestamp {1 sec, 2 nsec}, 4 frame_id, 2 data, 3 format."""
    f = _fields(data)
    stamp = _fields(f.get(1, b""))  # type: ignore[arg-type]
    return {"timestamp": {"sec": stamp.get(1, 0), "nsec": stamp.get(2, 0)},
            "frame_id": f.get(4, b"").decode(), "data": f.get(2, b""),  # type: ignore[union-attr]
            "format": f.get(3, b"").decode()}  # type: ignore[union-attr]


def decode_laser_scan(data: bytes) -> dict:
    """A protobuf foxglove.LaserScan by hand: 1 timestamp, 2 frame_id, 3 pose, 4 start_angle
    and 5 end_angle (double), 6 ranges (packed doubles), 7 intensities."""
    import struct

    f = _fields(data)
    stamp = _fields(f.get(1, b""))  # type: ignore[arg-type]
    packed = f.get(6, b"")
    return {"timestamp": {"sec": stamp.get(1, 0), "nsec": stamp.get(2, 0)},
            "frame_id": f.get(2, b"").decode(),  # type: ignore[union-attr]
            "start_angle": struct.unpack("<d", f.get(4, bytes(8)))[0],  # type: ignore[arg-type]
            "end_angle": struct.unpack("<d", f.get(5, bytes(8)))[0],  # type: ignore[arg-type]
            "ranges": list(struct.unpack(f"<{len(packed) // 8}d", packed))}  # type: ignore[arg-type]
