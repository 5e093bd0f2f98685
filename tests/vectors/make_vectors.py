"""Golden vectors of the stereonav wire format: ``<name>.msgpack`` + ``<name>.json``.

Run from the repository root to (re)write them: ``python tests/vectors/make_vectors.py``.
tests/common/test_vectors.py checks that the committed files equal what this script builds,
that stereonav's Python decoders accept (or reject) each one as stated, and that a
non-Python msgpack implementation (Node, tests/vectors/check.mjs) decodes each ``.msgpack``
to exactly the ``message`` of its ``.json``.

JSON convention (docs/messages.md, "Golden vectors"): ``message`` is the msgpack map as
JSON, with a msgpack ``bin`` written as ``{"base64": "<standard base64, padded>"}``,
msgpack integers as JSON integers (exact, some exceed 2^53: parse them as 64-bit integers)
and msgpack floats (always float64 on the wire) as JSON numbers with a '.' or an exponent.

Every image here is a literal constant (the png bytes too), so the vectors do not depend on
the OpenCV/zlib version that happens to be installed.
"""

from __future__ import annotations

import base64
import json
import math
import struct
import sys
from pathlib import Path
from typing import Any

import msgpack
import numpy as np

from stereonav.common.wire import keys, messages

HERE = Path(__file__).resolve().parent

STAMP = 1_765_630_000_123_456_789           # 2025-12-13T12:46:40.123456789Z (> 2^53)
BIG_STAMP = 2**62 + 987_654_321              # far in the future; still int64 and uint64
CAMERA = {"focal_px": 277.13, "baseline_m": 0.12}

# 4x3 gray: left = [[0,40,80,120],[20,60,100,140],[40,80,120,160]], right = left shifted
# one column left (wrapping), written by cv2.imencode(".png", img, [IMWRITE_PNG_COMPRESSION, 9]).
PNG_LEFT = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAQAAAADCAAAAACRn/EaAAAAEklEQVQI12Nk0NDQYBIBAjABAAj8AR5cjitGAAAAAElFTkSuQmCC")
PNG_RIGHT = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAQAAAADCAAAAACRn/EaAAAAEklEQVQI12PQCKhgYBIBAjABAA8tAZU8HO4dAAAAAElFTkSuQmCC")
PNG_LEFT_PIXELS = [[0, 40, 80, 120], [20, 60, 100, 140], [40, 80, 120, 160]]
PNG_RIGHT_PIXELS = [[40, 80, 120, 0], [60, 100, 140, 20], [80, 120, 160, 40]]


def vectors() -> list[dict[str, Any]]:
    """Every vector: name, kind, description, wire map, and what a v1 receiver must do."""
    out: list[dict[str, Any]] = []

    def add(name: str, kind: str, description: str, message: dict[str, Any],
            obj: messages.Message | None = None, reject: str | None = None) -> None:
        out.append({"name": name, "kind": kind, "description": description,
                    "message": message, "object": obj, "reject": reject})

    left = bytes(range(0, 240, 20))           # 12 bytes: 4x3 mono8, row-major
    right = bytes(range(5, 245, 20))
    add("pair_mono8_camera", "pair",
        "4x3 mono8 pair with camera calibration, seq 0, a real capture time",
        {"v": 1, "robot": "robot1", "seq": 0, "stamp_ns": STAMP, "width": 4, "height": 3,
         "encoding": "mono8", "left": left, "right": right, "camera": dict(CAMERA)},
        messages.Pair(robot="robot1", seq=0, stamp_ns=STAMP, width=4, height=3,
                      encoding="mono8", left=left, right=right,
                      camera=messages.Camera(**CAMERA)))

    add("pair_png_replayed", "pair",
        "4x3 gray png pair without camera, replayed from a recording (recorded_stamp_ns), "
        "large seq and a stamp above 2^62",
        {"v": 1, "robot": "lab-bot_2", "seq": 2**40 + 7, "stamp_ns": BIG_STAMP, "width": 4,
         "height": 3, "encoding": "png", "left": PNG_LEFT, "right": PNG_RIGHT,
         "recorded_stamp_ns": STAMP},
        messages.Pair(robot="lab-bot_2", seq=2**40 + 7, stamp_ns=BIG_STAMP, width=4,
                      height=3, encoding="png", left=PNG_LEFT, right=PNG_RIGHT,
                      recorded_stamp_ns=STAMP))

    data = bytes((x * 7 + y * 13) % 64 for y in range(4) for x in range(6))
    timings = {"decode": 0.25, "stereo": 18.5, "encode": 0.125}
    add("disparity", "disparity",
        "6x4 disparity map, max_disparity 64, with per-stage timings and camera",
        {"v": 1, "robot": "robot1", "seq": 1234, "stamp_ns": STAMP, "width": 6, "height": 4,
         "max_disparity": 64, "data": data, "timings_ms": dict(timings),
         "camera": dict(CAMERA)},
        messages.Disparity(robot="robot1", seq=1234, stamp_ns=STAMP, width=6, height=4,
                           max_disparity=64, data=data, timings_ms=dict(timings),
                           camera=messages.Camera(**CAMERA)))

    add("direction_forward", "direction",
        "a forward decision (paper scene 5(f): open everywhere)",
        {"v": 1, "robot": "robot1", "seq": 1234, "stamp_ns": STAMP, "angle_deg": 0.0,
         "backward": 0.5, "action": "forward",
         "inputs": {"left_pct": 5.2, "center_pct": 8.16, "right_pct": 9.34},
         "latency_ms": 35.75, "stale": False, "reason": ""},
        messages.Direction(robot="robot1", seq=1234, stamp_ns=STAMP, angle_deg=0.0,
                           backward=0.5, action="forward", left_pct=5.2, center_pct=8.16,
                           right_pct=9.34, latency_ms=35.75))

    add("direction_stale_stop", "direction",
        "the fail-safe stop: no fresh disparity, stale true, a reason for the log",
        {"v": 1, "robot": "robot1", "seq": 1234, "stamp_ns": STAMP, "angle_deg": 0.0,
         "backward": 0.0, "action": "stop",
         "inputs": {"left_pct": 0.0, "center_pct": 0.0, "right_pct": 0.0},
         "latency_ms": 1500.5, "stale": True, "reason": "no disparity for 1.5 s"},
        messages.Direction(robot="robot1", seq=1234, stamp_ns=STAMP, angle_deg=0.0,
                           backward=0.0, action="stop", left_pct=0.0, center_pct=0.0,
                           right_pct=0.0, latency_ms=1500.5, stale=True,
                           reason="no disparity for 1.5 s"))

    add("direction_unknown_fields", "direction",
        "a left turn from a newer publisher with fields v1 does not know (top level and "
        "inside inputs): a v1 receiver ignores them and decodes the rest",
        {"v": 1, "robot": "robot1", "seq": 99, "stamp_ns": STAMP, "angle_deg": -17.125,
         "backward": 0.5, "action": "left",
         "inputs": {"left_pct": 8.75, "center_pct": 89.62, "right_pct": 44.53,
                    "rear_pct": 12.5},
         "latency_ms": 41.0, "stale": False, "reason": "",
         "confidence": 0.875, "future": {"note": "ignored by v1", "list": [1, -2, 3.5, None]}},
        messages.Direction(robot="robot1", seq=99, stamp_ns=STAMP, angle_deg=-17.125,
                           backward=0.5, action="left", left_pct=8.75, center_pct=89.62,
                           right_pct=44.53, latency_ms=41.0))

    add("direction_velocity", "direction",
        "a planner's decision with the optional velocity fields (decide --planner "
        "footprint): turning in place to the left; readers that do not know "
        "linear_mps / angular_radps ignore them and see action left",
        {"v": 1, "robot": "robot1", "seq": 1234, "stamp_ns": STAMP, "angle_deg": -45.0,
         "backward": 0.0, "action": "left",
         "inputs": {"left_pct": 62.5, "center_pct": 20.25, "right_pct": 71.0},
         "latency_ms": 38.5, "stale": False, "reason": "turning in place",
         "linear_mps": 0.0, "angular_radps": 1.0},
        messages.Direction(robot="robot1", seq=1234, stamp_ns=STAMP, angle_deg=-45.0,
                           backward=0.0, action="left", left_pct=62.5, center_pct=20.25,
                           right_pct=71.0, latency_ms=38.5, reason="turning in place",
                           linear_mps=0.0, angular_radps=1.0))

    add("cmd_vel_left", "cmd_vel",
        "a velocity command turning left (REP 103: angular_z > 0) while driving forward",
        {"v": 1, "robot": "robot1", "seq": 41, "stamp_ns": STAMP, "linear_x_mps": 0.25,
         "angular_z_radps": 0.625, "stale": False, "reason": ""},
        messages.CmdVel(robot="robot1", seq=41, stamp_ns=STAMP, linear_x_mps=0.25,
                        angular_z_radps=0.625))

    add("cmd_vel_stale_zero", "cmd_vel",
        "the fail-safe zero: the decisions went stale, stale true, a reason for the log",
        {"v": 1, "robot": "robot1", "seq": 42, "stamp_ns": STAMP, "linear_x_mps": 0.0,
         "angular_z_radps": 0.0, "stale": True, "reason": "no direction for 1 s"},
        messages.CmdVel(robot="robot1", seq=42, stamp_ns=STAMP, linear_x_mps=0.0,
                        angular_z_radps=0.0, stale=True, reason="no direction for 1 s"))

    add("reject_stale_moving", "cmd_vel",
        "stale true on a non-zero command: rejected (reason bad_field)",
        {"v": 1, "robot": "robot1", "seq": 43, "stamp_ns": STAMP, "linear_x_mps": 0.5,
         "angular_z_radps": 0.0, "stale": True, "reason": "no direction for 1 s"},
        reject="bad_field")

    add("reject_bad_version", "direction",
        "v = 2: a v1 receiver rejects it (reason bad_version)",
        {"v": 2, "robot": "robot1", "seq": 1, "stamp_ns": STAMP, "angle_deg": 0.0,
         "backward": 0.5, "action": "forward",
         "inputs": {"left_pct": 0.0, "center_pct": 0.0, "right_pct": 0.0},
         "latency_ms": 30.0, "stale": False, "reason": ""},
        reject="bad_version")

    mounted = {**CAMERA, "height_m": 0.6, "pitch_deg": 10.0, "mount_x_m": 0.15,
               "mount_y_m": 0.0}
    add("disparity_mounted", "disparity",
        "6x4 disparity map whose camera block carries the rig's mounting (height_m, "
        "pitch_deg looking down, mount_x_m, mount_y_m in base_link): optional fields a "
        "receiver that predates them ignores",
        {"v": 1, "robot": "robot1", "seq": 1235, "stamp_ns": STAMP, "width": 6, "height": 4,
         "max_disparity": 64, "data": data, "timings_ms": dict(timings),
         "camera": dict(mounted)},
        messages.Disparity(robot="robot1", seq=1235, stamp_ns=STAMP, width=6, height=4,
                           max_disparity=64, data=data, timings_ms=dict(timings),
                           camera=messages.Camera(**mounted)))

    add("disparity_blind_view", "disparity",
        "6x4 disparity map of a blind view (a black frame matches at 0 everywhere), with "
        "the optional view measures decide stops on: 0 % textured (reason 'blind'); a "
        "receiver that predates them ignores them",
        {"v": 1, "robot": "robot1", "seq": 1236, "stamp_ns": STAMP, "width": 6, "height": 4,
         "max_disparity": 64, "data": bytes(24), "timings_ms": dict(timings),
         "view": {"textured_pct": 0.0, "confident_pct": 100.0, "correlation": 1.0}},
        messages.Disparity(robot="robot1", seq=1236, stamp_ns=STAMP, width=6, height=4,
                           max_disparity=64, data=bytes(24), timings_ms=dict(timings),
                           view=messages.View(0.0, 100.0, 1.0)))

    # 7 rays from -0.5 rad (rightmost) by 1/6 rad: an obstacle at 1.25 m, free (+inf),
    # unknown (NaN, the quiet NaN 0x7fc00000), range_min and range_max themselves
    ranges = [1.25, math.inf, math.inf, math.nan, 0.25, 3.0, 2.5]
    ranges_bytes = struct.pack("<7f", *ranges)
    add("scan", "scan",
        "a 7-ray scan (little-endian float32 ranges_m): an obstacle, +inf seen free, NaN "
        "unknown, values at range_min_m and range_max_m",
        {"v": 1, "robot": "robot1", "seq": 1234, "stamp_ns": STAMP, "angle_min_rad": -0.5,
         "angle_increment_rad": 1 / 6, "range_min_m": 0.25, "range_max_m": 3.0,
         "ranges_m": ranges_bytes, "frame_id": "stereonav_scan"},
        messages.Scan(robot="robot1", seq=1234, stamp_ns=STAMP, angle_min_rad=-0.5,
                      angle_increment_rad=1 / 6, range_min_m=0.25, range_max_m=3.0,
                      ranges_m=np.array(ranges, np.float32)))

    rig = {**CAMERA, "height_m": 0.3, "pitch_deg": 0.0, "mount_x_m": 0.15,
           "mount_y_m": 0.06}
    add("scan_with_rig", "scan",
        "the same scan with the optional camera block and max_disparity of the map it came "
        "from (the mounting places it in base_link; with the focal length and baseline the "
        "rig's nearest measurable range): fields a receiver that predates them ignores",
        {"v": 1, "robot": "robot1", "seq": 1234, "stamp_ns": STAMP, "angle_min_rad": -0.5,
         "angle_increment_rad": 1 / 6, "range_min_m": 0.25, "range_max_m": 3.0,
         "ranges_m": ranges_bytes, "frame_id": "stereonav_scan", "camera": dict(rig),
         "max_disparity": 64},
        messages.Scan(robot="robot1", seq=1234, stamp_ns=STAMP, angle_min_rad=-0.5,
                      angle_increment_rad=1 / 6, range_min_m=0.25, range_max_m=3.0,
                      ranges_m=np.array(ranges, np.float32), camera=messages.Camera(**rig),
                      max_disparity=64))

    add("odom", "odom",
        "odometry integrated by drive from its commands: pose, yaw counter-clockwise, "
        "velocities",
        {"v": 1, "robot": "robot1", "seq": 77, "stamp_ns": STAMP, "x_m": 1.5, "y_m": -0.25,
         "yaw_rad": 0.375, "linear_mps": 0.3, "angular_radps": -0.125, "source": "drive"},
        messages.Odometry(robot="robot1", seq=77, stamp_ns=STAMP, x_m=1.5, y_m=-0.25,
                          yaw_rad=0.375, linear_mps=0.3, angular_radps=-0.125,
                          source="drive"))

    add("reject_scan_beyond_range_max", "scan",
        "a range above range_max_m is no LaserScan value (+inf says nothing seen): "
        "rejected (reason bad_field)",
        {"v": 1, "robot": "robot1", "seq": 1, "stamp_ns": STAMP, "angle_min_rad": -0.5,
         "angle_increment_rad": 0.5, "range_min_m": 0.25, "range_max_m": 3.0,
         "ranges_m": struct.pack("<3f", 1.0, 3.5, 2.0)},
        reject="bad_field")

    add("reject_size_mismatch", "pair",
        "mono8 4x3 needs 12 bytes per image, these have 11 (reason size_mismatch)",
        {"v": 1, "robot": "robot1", "seq": 1, "stamp_ns": STAMP, "width": 4, "height": 3,
         "encoding": "mono8", "left": left[:11], "right": right[:11]},
        reject="size_mismatch")
    return out


def to_json_value(value: Any) -> Any:
    """msgpack value -> JSON value, bytes as {"base64": ...} (the vector convention)."""
    if isinstance(value, bytes):
        return {"base64": base64.b64encode(value).decode("ascii")}
    if isinstance(value, dict):
        return {k: to_json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_json_value(v) for v in value]
    return value


def build() -> dict[str, bytes]:
    """File name -> content of every vector file (checks our encoder produces the bytes)."""
    files: dict[str, bytes] = {}
    for vec in vectors():
        payload = msgpack.packb(vec["message"], use_bin_type=True)
        if vec["object"] is not None and vec["name"] != "direction_unknown_fields":
            encoded = messages.encode(vec["object"])
            if encoded != payload:
                raise AssertionError(f"{vec['name']}: stereonav's encoder differs from the "
                                     "vector's wire map")
        doc = {
            "name": vec["name"],
            "kind": vec["kind"],
            "description": vec["description"],
            "key": f"{keys.PREFIX}/{vec['message']['robot']}/{vec['kind']}",
            "zenoh_encoding": messages.encoding_string(vec["kind"]),
            "accept": vec["reject"] is None,
        }
        if vec["reject"] is not None:
            doc["reason"] = vec["reject"]
        doc["message"] = to_json_value(vec["message"])
        files[f"{vec['name']}.msgpack"] = payload
        files[f"{vec['name']}.json"] = (json.dumps(doc, indent=2, allow_nan=False)
                                        + "\n").encode("utf-8")
    return files


def main() -> int:
    files = build()
    for old in [*HERE.glob("*.msgpack"), *HERE.glob("*.json")]:
        if old.name not in files and old.name not in ("package.json", "package-lock.json"):
            old.unlink()
    for name, content in files.items():
        (HERE / name).write_bytes(content)
    sys.stderr.write(f"wrote {len(files)} files to {HERE}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
