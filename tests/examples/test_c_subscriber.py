"""The C direction subscriber of examples/c (zenoh-pico): built, checked against the golden
vectors, against the Python decoder on thousands of mutated payloads, and live.

The build needs a C compiler, cmake, make, tar and the zenoh-pico source, found through
``ZENOH_PICO_SRC`` (the 1.9.0 archive or an extracted folder); without them every test here
skips saying so. It is built once per test session into examples/c/build/, where make keeps
it between runs.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
import random
import shutil
import struct
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgpack
import pytest

from stereonav.common.wire import keys, messages
from stereonav.common.wire.messages import MessageError
from stereonav.tools.inspect import echo
from tests.support import free_port
from tests.support.procs import ROOT, Cluster, Proc

EXAMPLE = ROOT / "examples" / "c"
VECTORS = ROOT / "tests" / "vectors"
HOW = ("set ZENOH_PICO_SRC=/path/to/zenoh-pico-1.9.0.tar.gz (or an extracted folder) to build "
       "the C example; needs cc and cmake")


@pytest.fixture(scope="session")
def direction_sub() -> Path:
    """examples/c/build/direction_sub, built (or found up to date) once per session."""
    src = os.environ.get("ZENOH_PICO_SRC", "")
    if not src:
        pytest.skip(HOW)
    if not Path(src).exists():
        pytest.skip(f"ZENOH_PICO_SRC={src} does not exist: {HOW}")
    missing = [tool for tool in (os.environ.get("CC", "cc"), "cmake", "make", "tar")
               if shutil.which(tool) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not found: {HOW}")
    build = EXAMPLE / "build"
    build.mkdir(exist_ok=True)
    # another test run in the same checkout may be building too: one make at a time
    with open(build / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        out = subprocess.run(["make", "-C", str(EXAMPLE), f"ZENOH_PICO_SRC={Path(src).resolve()}"],
                             capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, f"make failed:\n{out.stdout}\n{out.stderr}"
    binary = build / "direction_sub"
    assert os.access(binary, os.X_OK), out.stdout
    return binary


def run_batch(binary: Path, payloads: list[bytes]) -> list[dict[str, Any]]:
    """Every payload through one ``direction_sub -j -b`` run: one JSON object each."""
    stream = b"".join(struct.pack(">I", len(p)) + p for p in payloads)
    out = subprocess.run([str(binary), "-j", "-b"], input=stream, capture_output=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr.decode(errors="replace")
    lines = out.stdout.decode("utf-8").split("\n")[:-1]   # not splitlines: U+2028 is text
    assert len(lines) == len(payloads), out.stderr.decode(errors="replace")
    return [json.loads(line) for line in lines]


def python_result(payload: bytes) -> dict[str, Any]:
    """What stereonav's own decoder makes of a payload, in the C program's JSON terms."""
    try:
        decoded: dict[str, Any] = messages.to_jsonable(messages.decode_direction(payload))
    except MessageError as exc:
        return {"rejected": exc.reason}
    return decoded


#: Direction fields newer than the C example (optional, docs/messages.md 6): the C decoder is
#: an older reader, which passes over them, so it is compared on the fields it knows
NEWER_FIELDS = ("linear_mps", "angular_radps")


def same(c: dict[str, Any], py: dict[str, Any]) -> bool:
    if "rejected" in py or "rejected" in c:
        return c.get("rejected") == py.get("rejected")
    known = {k: v for k, v in py.items() if k not in NEWER_FIELDS}
    return c == known    # floats: the C prints the shortest text that reads back exactly


def older_reader_result(payload: bytes) -> dict[str, Any] | None:
    """Python's verdict on the payload without the newer fields (what an older reader is
    given to judge), or None when the payload is no map that names one."""
    try:
        raw = msgpack.unpackb(payload, raw=False, strict_map_key=False)
    except Exception:  # noqa: BLE001 -- any unpacking failure: not such a payload
        return None
    if not isinstance(raw, dict) or not any(k in raw for k in NEWER_FIELDS):
        return None
    return python_result(msgpack.packb({k: v for k, v in raw.items()
                                        if k not in NEWER_FIELDS}))


# --------------------------------------------------------------------------- golden vectors

def _vectors() -> list[tuple[dict[str, Any], bytes]]:
    return [(json.loads(p.read_text()), p.with_suffix(".msgpack").read_bytes())
            for p in sorted(VECTORS.glob("*.json")) if p.with_suffix(".msgpack").exists()]


def test_every_golden_vector_decodes_as_its_json_says(direction_sub: Path) -> None:
    vectors = _vectors()
    assert any(v["kind"] == "direction" and v["accept"] for v, _ in vectors)
    results = run_batch(direction_sub, [payload for _, payload in vectors])
    for (vec, payload), got in zip(vectors, results, strict=True):
        assert same(got, python_result(payload)), (vec["name"], got)
        if vec["kind"] != "direction":       # another message: rejected as Python rejects it
            assert "rejected" in got, vec["name"]
            continue
        if not vec["accept"]:
            assert got["rejected"] == vec["reason"], (vec["name"], got)
            continue
        message = vec["message"]
        expected = {name: message.get(name, default) for name, default in
                    [("v", None), ("robot", None), ("seq", None), ("stamp_ns", None),
                     ("angle_deg", None), ("backward", None), ("action", None),
                     ("inputs", None), ("latency_ms", None), ("stale", False), ("reason", "")]}
        expected["inputs"] = {k: message["inputs"][k]
                              for k in ("left_pct", "center_pct", "right_pct")}
        assert got == expected, vec["name"]
        assert isinstance(got["stamp_ns"], int) and got["stamp_ns"] > 2**53


def test_files_mode_prints_the_echo_line_and_exit_status(direction_sub: Path,
                                                         tmp_path: Path) -> None:
    good = [(v, p) for v, p in _vectors() if v["kind"] == "direction" and v["accept"]]
    paths = []
    for vec, payload in good:
        paths.append(tmp_path / f"{vec['name']}.msgpack")
        paths[-1].write_bytes(payload)
    out = subprocess.run([str(direction_sub), "-d", *map(str, paths)], capture_output=True,
                         text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == [
        echo.format_line(messages.decode_direction(payload)) for _, payload in good]

    bad = VECTORS / "reject_bad_version.msgpack"
    out = subprocess.run([str(direction_sub), "-d", str(paths[0]), str(bad)],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 1 and len(out.stdout.splitlines()) == 1
    assert out.stderr.strip().endswith("[bad_version]"), out.stderr
    out = subprocess.run([str(direction_sub), "-d", str(tmp_path / "absent.msgpack")],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2 and "absent.msgpack" in out.stderr
    out = subprocess.run([str(direction_sub), "-n", "0"], capture_output=True, text=True,
                         timeout=30)
    assert out.returncode == 2 and "-n COUNT must be an integer >= 1" in out.stderr


# --------------------------------------------------------------------------- differential

class Pairs(list):  # type: ignore[type-arg]
    """A msgpack map as (key, value) pairs: duplicates and any key type allowed."""


class Raw(bytes):
    """Bytes written into the payload as they are (an invalid string, an ext, ...)."""


class F32(float):
    """A float written as msgpack float32."""


def _pack(value: Any, rng: random.Random) -> bytes:
    """msgpack, choosing at random among the valid widths for each value."""
    if isinstance(value, Raw):
        return bytes(value)
    if value is None:
        return b"\xc0"
    if isinstance(value, bool):
        return b"\xc3" if value else b"\xc2"
    if isinstance(value, int):
        forms = []
        if 0 <= value <= 0x7F:
            forms.append(bytes([value]))
        if -32 <= value < 0:
            forms.append(struct.pack("b", value))
        for code, fmt, lo, hi in ((0xCC, ">B", 0, 2**8 - 1), (0xCD, ">H", 0, 2**16 - 1),
                                  (0xCE, ">I", 0, 2**32 - 1), (0xCF, ">Q", 0, 2**64 - 1),
                                  (0xD0, ">b", -(2**7), 2**7 - 1),
                                  (0xD1, ">h", -(2**15), 2**15 - 1),
                                  (0xD2, ">i", -(2**31), 2**31 - 1),
                                  (0xD3, ">q", -(2**63), 2**63 - 1)):
            if lo <= value <= hi:
                forms.append(bytes([code]) + struct.pack(fmt, value))
        return rng.choice(forms)
    if isinstance(value, F32):
        return b"\xca" + struct.pack(">f", value)
    if isinstance(value, float):
        return b"\xcb" + struct.pack(">d", value)
    if isinstance(value, str):
        data = value.encode("utf-8", "surrogatepass")
        return _sized(len(data), [(0xA0, 31, 0), (0xD9, 0xFF, 1), (0xDA, 0xFFFF, 2),
                                  (0xDB, 2**32 - 1, 4)], rng) + data
    if isinstance(value, bytes):
        return _sized(len(value), [(0xC4, 0xFF, 1), (0xC5, 0xFFFF, 2), (0xC6, 2**32 - 1, 4)],
                      rng) + value
    if isinstance(value, Pairs | dict):
        items = list(value.items()) if isinstance(value, dict) else list(value)
        head = _sized(len(items), [(0x80, 15, 0), (0xDE, 0xFFFF, 2), (0xDF, 2**32 - 1, 4)], rng)
        return head + b"".join(_pack(k, rng) + _pack(v, rng) for k, v in items)
    if isinstance(value, list):
        head = _sized(len(value), [(0x90, 15, 0), (0xDC, 0xFFFF, 2), (0xDD, 2**32 - 1, 4)], rng)
        return head + b"".join(_pack(v, rng) for v in value)
    raise TypeError(type(value))


def _sized(n: int, forms: list[tuple[int, int, int]], rng: random.Random) -> bytes:
    code, _, width = rng.choice([f for f in forms if n <= f[1]])
    return bytes([code + n]) if width == 0 else bytes([code]) + n.to_bytes(width, "big")


SPECIAL_VALUES: list[Any] = [
    None, True, False, 0, 1, -1, 2, 7, 2**53 + 1, 2**63 - 1, 2**63, 2**64 - 1, -(2**63),
    0.0, -0.0, 0.5, 1.0, 1.0000000001, 100.0, 100.00000000001, 180.0, 180.0000001, -180.0,
    -180.1, 1e300, -1e-300, 5e-324, math.nan, math.inf, -math.inf, F32(0.1), F32(99.5),
    F32(math.nan), F32(math.inf), "", "forward", "left", "right", "backward", "stop",
    "Stop", "stop ", "x" * 16, "x" * 17, "é" * 16, "é" * 17, "a" * 1024, "a" * 1025,
    "é" * 1024, "日" * 1025, "robot", "r" * 64, "r" * 65, "lab-bot_2", "bad id", "a/b", "*",
    "ロボット", "\x00", "\"quoted\\\"\n\t", "\u2028", "😀", b"", b"forward", b"robot1",
    [], [1, 2], {}, {"left_pct": 1.0}, Pairs([(1, 2)]),
    Raw(b"\xd4\x05\x00"), Raw(b"\xd6\xff\x00\x00\x00\x01"),            # ext 5, timestamp
    # not UTF-8: cut short, surrogates, overlong forms, above U+10FFFF, a stray byte
    Raw(b"\xa2\xed\xa0"), Raw(b"\xa3\xed\xa0\x80"), Raw(b"\xa3\xed\xbf\xbf"),
    Raw(b"\xa2\xc0\x80"), Raw(b"\xa3\xe0\x9f\xbf"), Raw(b"\xa4\xf0\x8f\xbf\xbf"),
    Raw(b"\xa4\xf4\x90\x80\x80"), Raw(b"\xa1\xff"), Raw(b"\xa3\xef\xbf\xbf"),  # last: ok
    Raw(b"\xd5\xff\x00\x00"), Raw(b"\xc7\x0c\xff" + b"\x3b\x9a\xca\x00" + bytes(8)),  # bad ts
    Raw(b"\xc7\x0c\xff" + b"\x3b\x9a\xc9\xff" + bytes(8)), Raw(b"\xd7\xff" + b"\xff" * 8),
    Raw(b"\xd4\xfe\x00"), Raw(b"\xc7\x00\x80"), Raw(b"\xd8\x7f" + bytes(16)),  # ext codes
    Raw(b"\xc1"),
]
#: values at and just beyond each field's limits
BOUNDARY: dict[str, list[Any]] = {
    "v": [1, 1.0, True, 2, 0, -1, "1", None, 2**64 - 1],
    "robot": ["r" * 64, "r" * 65, "ロ" * 64, "", "a b", "é", "A-z_9"],
    "seq": [0, -1, 2**63 - 1, 2**63, 1.0, True, None],
    "stamp_ns": [0, -1, 2**63 - 1, 2**63, 2**64 - 1, 1e18, False],
    "angle_deg": [-180, 180, 180.00000000001, -180.0000001, F32(180.0), 2**64 - 1, True],
    "backward": [0, 1, 1.0000000001, -0.0, F32(1.0), -1e-300, False],
    "action": [*messages.ACTIONS, "x" * 16, "x" * 17, "Forward", "ロ" * 16, "ロ" * 17],
    "left_pct": [0, 100, 100.00000000001, -0.0, F32(100.0), -1, None],
    "center_pct": [0, 100, 100.00000000001, F32(100.0), 2**63, "50"],
    "right_pct": [0, 100, 100.00000000001, F32(100.0), -(2**63), [50]],
    "latency_ms": [-1e308, 1e308, math.nan, math.inf, -math.inf, F32(math.inf), 2**64 - 1,
                   -(2**63), F32(-0.0), None],
    "stale": [True, False, None, 0, 1, "true"],
    "reason": ["a" * 1024, "a" * 1025, "é" * 1024, "😀" * 1024, "😀" * 1025, b"x", None],
    "inputs": [{}, [], None, Pairs([("left_pct", 1), ("left_pct", 2)])],
}

def _nils(n: int) -> Raw:
    """An array of ``n`` nils, written directly (array32)."""
    return Raw(b"\xdd" + n.to_bytes(4, "big") + b"\xc0" * n)


#: values an unknown field may hold, passed over unread by both decoders (issue 12: bounded
#: memory); where a field's value belongs, each is bad_field (bad_version for ``v``)
HOSTILE: list[Any] = [
    _nils(20_000),                                                          # a huge array
    Raw(b"\xde" + (10_000).to_bytes(2, "big") + b"\x01\xc0" * 10_000),       # a huge map
    Raw(b"\xc9" + (20_000).to_bytes(4, "big") + b"\x80" + bytes(20_000)),   # ext32, code -128
    Raw(b"\xc7\x03\xff" + b"abc"),                                         # ext -1: no timestamp
    Raw(b"\xd5\xfe\x00\x00"),                                               # ext -2
    Raw(b"\x91" * 1023 + b"\x90"),                                         # 1024 nested arrays
    Raw(b"\x81\xa1k" * 1023 + b"\x80"),                                   # 1024 nested maps
    # keys that are arrays, maps, ext and bad strings, and a bad string, inside an array
    Raw(b"\x91\x84\x91\x01\xa1\xff\x81\x80\xc0\x90\xd4\xfe\x00\xd4\xff\x00"
        b"\xda\x00\x02\xed\xa0\xc0"),
]
#: strings that are not UTF-8, fine in an unknown field, not_msgpack as a key or a field
BAD_STRINGS: list[Any] = [Raw(b"\xda" + (20_000).to_bytes(2, "big") + b"\xff" * 20_000),
                          Raw(b"\xa3\xed\xa0\x80"), Raw(b"\xd9\x02\xc0\x80")]

FIELDS = ["v", "robot", "seq", "stamp_ns", "angle_deg", "backward", "action", "inputs",
          "latency_ms", "stale", "reason"]
INPUTS = ["left_pct", "center_pct", "right_pct"]


def _random_value(rng: random.Random) -> Any:
    r = rng.random()
    if r < 0.6:
        return rng.choice(SPECIAL_VALUES)
    if r < 0.7:
        return rng.randint(-(2**63), 2**64 - 1)
    if r < 0.8:
        return rng.uniform(-300, 300)
    if r < 0.9:
        return "".join(rng.choice("abcXYZ09_-é/ ") for _ in range(rng.randint(0, 70)))
    return [rng.choice(SPECIAL_VALUES) for _ in range(rng.randint(0, 3))]


def _valid_direction(rng: random.Random) -> Pairs:
    stale = rng.random() < 0.2
    action = "stop" if stale else rng.choice(messages.ACTIONS)
    robot = "".join(rng.choice("abcXYZ0189_-") for _ in range(rng.randint(1, 64)))
    fields = Pairs([
        ("v", 1), ("robot", robot), ("seq", rng.randint(0, 2**63 - 1)),
        ("stamp_ns", rng.choice([rng.randint(0, 2**63 - 1), 1_765_630_000_123_456_789])),
        ("angle_deg", rng.choice([rng.uniform(-180, 180), rng.randint(-180, 180)])),
        ("backward", rng.choice([rng.random(), 0, 1, F32(0.5)])), ("action", action),
        ("inputs", Pairs([(k, rng.choice([rng.uniform(0, 100), rng.randint(0, 100),
                                          F32(rng.uniform(0, 100))])) for k in INPUTS])),
        ("latency_ms", rng.choice([rng.uniform(-1e3, 1e5), rng.randint(-5, 10**6)])),
        ("stale", stale), ("reason", rng.choice(["", "no disparity for 1.5 s", "é" * 1024])),
    ])
    for name in rng.sample(["stale", "reason"], rng.randint(0, 2)):   # optional fields
        fields = Pairs([(k, v) for k, v in fields if k != name])
    rng.shuffle(fields)                                               # order does not matter
    return fields


def _mutate_fields(m: Pairs, rng: random.Random) -> Pairs:
    m = Pairs(m)
    for _ in range(rng.randint(1, 3)):
        op = rng.randrange(12)
        inputs_at = next((i for i, (k, _) in enumerate(m) if k == "inputs"), None)
        if op == 0 and inputs_at is not None and isinstance(m[inputs_at][1], Pairs):
            inner = _mutate_fields(m[inputs_at][1], rng)          # something inside inputs
            m[inputs_at] = ("inputs", inner)
        elif op == 1 and m:                                        # a field's value
            i = rng.randrange(len(m))
            m[i] = (m[i][0], _random_value(rng))
        elif op == 2 and m:                                        # a field gone
            m.pop(rng.randrange(len(m)))
        elif op == 3 and len(m) > 1:                               # two values swapped
            i, j = rng.sample(range(len(m)), 2)
            m[i], m[j] = (m[i][0], m[j][1]), (m[j][0], m[i][1])
        elif op == 4:                                              # an unknown field
            key = rng.choice(["extra", "V", "Robot", "confidence", 1, None, 2.5, b"v",
                              Raw(b"\xd4\x01\x00"), Raw(b"\xd4\xff\x00"), "ü", [1], Pairs()])
            m.insert(rng.randint(0, len(m)), (key, _random_value(rng)))
        elif op == 5 and m:                                        # a duplicate key
            key = rng.choice(FIELDS + INPUTS)
            m.insert(rng.randint(0, len(m)), (key, _random_value(rng)))
        elif op == 6 and m:                                        # a field renamed
            i = rng.randrange(len(m))
            m[i] = (rng.choice(FIELDS + INPUTS + ["", "vv"]), m[i][1])
        elif op == 10:                                             # a big or odd unknown
            key = rng.choice(["extra", "junk", 7, Raw(b"\xd4\xfe\x00"), rng.choice(HOSTILE)])
            m.insert(rng.randint(0, len(m)), (key, rng.choice(HOSTILE + BAD_STRINGS)))
        elif op == 11 and m:                                       # a field holds a container
            i = rng.randrange(len(m))
            m[i] = (m[i][0], rng.choice(HOSTILE))
        elif m:                                                    # a value at a limit
            i = rng.randrange(len(m))
            key = m[i][0]
            if isinstance(key, str) and key in BOUNDARY:
                m[i] = (key, rng.choice(BOUNDARY[key]))
    return m


def _mutate_bytes(data: bytes, rng: random.Random) -> bytes:
    buf = bytearray(data)
    op = rng.randrange(4)
    if op == 0:
        for _ in range(rng.randint(1, 4)):
            buf[rng.randrange(len(buf))] = rng.randrange(256)
    elif op == 1:
        del buf[rng.randrange(len(buf)):]
    elif op == 2:
        buf += bytes(rng.randrange(256) for _ in range(rng.randint(1, 3)))
    else:
        at = rng.randrange(len(buf) + 1)
        buf[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 3)))
    return bytes(buf)


def mutated_payloads(seed: int, count: int) -> Iterator[bytes]:
    rng = random.Random(seed)
    bases = [msgpack.unpackb(p) for v, p in _vectors() if v["kind"] == "direction"]
    for n in range(count):
        base = rng.choice(bases) if n % 3 == 0 else _valid_direction(rng)
        fields = Pairs(base.items()) if isinstance(base, dict) else base
        fields = Pairs((k, Pairs(v.items()) if isinstance(v, dict) else v) for k, v in fields)
        kind = rng.random()
        if kind < 0.15:
            yield _pack(fields, rng)                                   # valid, any widths
        elif kind < 0.7:
            yield _pack(_mutate_fields(fields, rng), rng)
        elif kind < 0.9:
            yield _mutate_bytes(_pack(fields, rng), rng)
        else:
            yield _mutate_bytes(_pack(_mutate_fields(fields, rng), rng), rng)


def edge_payloads() -> list[bytes]:
    rng = random.Random(0)
    good = dict(msgpack.unpackb((VECTORS / "direction_forward.msgpack").read_bytes()))

    def with_extra(value: Any) -> bytes:
        return _pack(Pairs([*good.items(), ("extra", value)]), rng)

    def nested(depth: int, empty: bytes) -> Raw:     # `depth` containers, the last empty
        return Raw(b"\x91" * (depth - 1) + empty)

    out = [b"", b"\xc1", b"\x80", b"\x90", b"\xc0", msgpack.packb([good]),
           msgpack.packb(good) + b"\x00"]
    # msgpack-python allows 1024 nested containers (the payload's map is the first)
    for depth in (1022, 1023, 1024, 1025):
        out += [with_extra(nested(depth, b"\x90")), with_extra(nested(depth, b"\x80")),
                with_extra(nested(depth, b"\x91\x01"))]
    head = len(msgpack.packb({**good, "extra": b""})) - 2   # without the bin8 head
    for size in (65535, 65536, 65537):                     # the Direction payload limit
        out.append(msgpack.packb({**good, "extra": bytes(size - head - 3)}))  # bin16 head
    assert [len(p) for p in out[-3:]] == [65535, 65536, 65537]
    return out


def test_unknown_fields_of_any_type_are_passed_over_and_containers_in_fields_are_bad(
        direction_sub: Path) -> None:
    """Issue 12 (bounded memory): an unknown field holding anything (a huge array or map, an
    ext of any code, a string that is not UTF-8, arrays and maps as keys) beside valid fields
    is accepted by both decoders with the same values; an array, map or ext where a field's
    value belongs is bad_field; a bad string as a key or as a field's value is not_msgpack."""
    rng = random.Random(1)
    good = Pairs(msgpack.unpackb((VECTORS / "direction_forward.msgpack").read_bytes()).items())
    inputs = Pairs(dict(good)["inputs"].items())
    expected = python_result(_pack(good, rng))
    assert "rejected" not in expected

    def payload(top: Pairs, inner: Pairs = inputs) -> bytes:
        return _pack(Pairs((k, inner if k == "inputs" else v) for k, v in top), rng)

    accepted: list[bytes] = []
    for value in HOSTILE + BAD_STRINGS:
        accepted += [payload(Pairs([*good, ("extra", value)])),
                     payload(Pairs([("extra", value), *good])),
                     payload(good, Pairs([*inputs, ("extra", value)]))]
    for key in HOSTILE:
        accepted.append(payload(Pairs([*good, (key, "x")])))
    accepted.append(payload(Pairs([*good, *(("extra", v) for v in HOSTILE)])))
    assert all(len(p) <= messages.DIRECTION_PAYLOAD_LIMIT for p in accepted)

    refused: list[tuple[bytes, str]] = []
    for name in FIELDS + INPUTS:
        for value in HOSTILE:
            if name in INPUTS:
                p = payload(good, Pairs((k, value if k == name else v) for k, v in inputs))
            elif name == "inputs" and value[:1] in (b"\x81", b"\xde"):
                continue                  # a map there is read as inputs: missing_field
            else:
                p = _pack(Pairs((k, value if k == name else v) for k, v in good), rng)
            refused.append((p, "bad_version" if name == "v" else "bad_field"))
    for bad in BAD_STRINGS:
        refused += [(payload(Pairs([*good, (bad, 1)])), "not_msgpack"),
                    (payload(good, Pairs([*inputs, (bad, 1)])), "not_msgpack"),
                    (payload(Pairs((k, bad if k == "reason" else v) for k, v in good)),
                     "not_msgpack")]
    for inside in (Raw(b"\x91" * 1024 + b"\x90"), Raw(b"\x92\x01\xc1"), Raw(b"\xdd\xff\xff")):
        refused += [(payload(Pairs([*good, ("extra", inside)])), "not_msgpack"),
                    (payload(good, Pairs([*inputs, ("extra", inside)])), "not_msgpack")]

    results = run_batch(direction_sub, accepted + [p for p, _ in refused])
    for p, got in zip(accepted, results, strict=False):
        assert python_result(p) == expected, p[:80].hex()
        assert got == expected, p[:80].hex()
    for (p, reason), got in zip(refused, results[len(accepted):], strict=True):
        assert python_result(p) == {"rejected": reason}, (p[:80].hex(), python_result(p))
        assert got.get("rejected") == reason, (p[:80].hex(), got)


def test_c_and_python_decoders_agree_on_mutated_payloads(direction_sub: Path) -> None:
    payloads = edge_payloads() + list(mutated_payloads(seed=20260415, count=6000))
    results = run_batch(direction_sub, payloads)
    wrong = [(p, got, python_result(p)) for p, got in zip(payloads, results, strict=True)
             if not same(got, python_result(p))]
    # Python refuses a bad newer field (bad_field) that the C program, an older reader,
    # passes over: it must then judge the rest exactly as Python judges it without them
    older = [(p, c, py) for p, c, py in wrong if "rejected" in py
             and (alone := older_reader_result(p)) is not None and same(c, alone)]
    assert all(py["rejected"] == "bad_field" for _, _, py in older), older[:3]
    wrong = [w for w in wrong if w not in older]
    report = "\n".join(f"{p[:200].hex()} ({len(p)} B)\n  C:      {c}\n  Python: {py}"
                       for p, c, py in wrong[:5])
    assert not wrong, f"{len(wrong)} of {len(payloads)} differ, e.g.:\n{report}"
    # the mix exercises both sides: many accepted, and every reason a Direction can have
    reasons = {r["rejected"] for r in results if "rejected" in r}
    accepted = sum("rejected" not in r for r in results)
    assert reasons == {"too_large", "not_msgpack", "not_a_map", "bad_version",
                       "missing_field", "bad_field"}
    assert accepted > 600, accepted


# --------------------------------------------------------------------------- live

def _wait_matching(cluster: Cluster, key: str, timeout: float = 30.0) -> None:
    """Until a subscriber for ``key`` is known to the router."""
    pub = cluster.session.declare_publisher(key)
    try:
        deadline = time.monotonic() + timeout
        while not pub.matching_status.matching:
            assert time.monotonic() < deadline, f"no subscriber on {key}:\n{cluster.logs()}"
            time.sleep(0.02)
    finally:
        pub.undeclare()


def _json_lines(proc: Proc) -> list[dict[str, Any]]:
    return [json.loads(line) for line in proc.log().splitlines() if line.startswith("{")]


@pytest.mark.slow
def test_live_the_c_subscriber_receives_what_echo_receives(cluster: Cluster,
                                                             direction_sub: Path) -> None:
    n = 20
    cluster.start_router()
    # echo first: until the C subscriber exists, only echo subscribes to this key
    echo_proc = cluster.start("echo", "--json", "--count", str(n))
    _wait_matching(cluster, keys.direction_key("robot"))
    c_proc = Proc("direction_sub", [str(direction_sub), "-e", cluster.endpoint, "-j",
                                    "-n", str(n)], cluster.tmp_path / "direction_sub.log")
    cluster.procs.append(c_proc)                       # stopped with the cluster
    _wait_matching(cluster, keys.direction_key("probe"))   # only stereonav/*/direction matches
    cluster.start_service("disparity")
    cluster.start_service("decide", "--stale-ms", "600000")   # no fail-safe stops meanwhile
    camera = cluster.start("camera", "--source", "sample", "--fps", "10", "--count", str(n))
    assert camera.wait(120) == 0, cluster.logs()

    # every frame is decided unless a service had to drop one under load (freshest frame)
    maps = cluster.wait_status("robot", "disparity",
                               lambda s: s["processed"] + s["dropped"] >= n, timeout=30)
    decided = cluster.wait_status(
        "robot", "decide", lambda s: s["processed"] + s["dropped"] >= maps["processed"],
        timeout=30)["processed"]
    assert decided > 0, cluster.logs()
    deadline = time.monotonic() + 30
    while min(len(_json_lines(echo_proc)), len(_json_lines(c_proc))) < decided:
        assert time.monotonic() < deadline, cluster.logs()
        time.sleep(0.05)
    from_echo, from_c = _json_lines(echo_proc), _json_lines(c_proc)
    assert [d["seq"] for d in from_c] == [d["seq"] for d in from_echo]
    assert from_c == from_echo             # the same decisions, the same values
    assert len(from_c) == decided and {d["action"] for d in from_c} >= {"forward", "right"}
    if decided == n:                       # -n / --count reached: both end by themselves
        assert c_proc.wait(30) == 0, c_proc.log()
        assert echo_proc.wait(30) == 0, echo_proc.log()


@pytest.mark.slow
def test_live_a_direction_at_the_payload_limit_arrives(cluster: Cluster,
                                                      direction_sub: Path) -> None:
    """The Makefile's FRAG_MAX_SIZE lets the largest valid Direction through (zenoh-pico's
    default of 4096 would drop it silently); one byte more arrives and is too_large."""
    cluster.start_router()
    c_proc = Proc("direction_sub", [str(direction_sub), "-e", cluster.endpoint, "-j"],
                  cluster.tmp_path / "direction_sub.log")
    cluster.procs.append(c_proc)
    _wait_matching(cluster, keys.direction_key("robot1"))
    sizes = edge_payloads()[-3:]                      # 65535, 65536, 65537 bytes
    for payload in sizes:
        cluster.put(keys.direction_key("robot1"), payload)
    deadline = time.monotonic() + 30
    while len(_json_lines(c_proc)) < len(sizes):
        assert time.monotonic() < deadline, c_proc.log()
        time.sleep(0.05)
    got = _json_lines(c_proc)
    assert [g.get("rejected") for g in got] == [None, None, "too_large"], got
    assert got[1] == python_result(sizes[1])


@pytest.mark.slow
def test_live_without_a_router_is_exit_1(direction_sub: Path) -> None:
    out = subprocess.run([str(direction_sub), "-e", f"tcp/127.0.0.1:{free_port()}"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1 and "cannot open a session" in out.stderr

