"""Golden vectors (tests/vectors): committed, stable, and read alike by Python and Node."""

from __future__ import annotations

import base64
import importlib.util
import json
import math
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from stereonav.common.wire import images, keys, messages

VECTORS = Path(__file__).resolve().parents[2] / "vectors"
REQUIRED = {"pair_mono8_camera", "pair_png_replayed", "disparity", "direction_forward",
            "direction_stale_stop", "direction_unknown_fields", "direction_velocity",
            "cmd_vel_left",
            "cmd_vel_stale_zero"}


def load_generator() -> Any:
    spec = importlib.util.spec_from_file_location("make_vectors", VECTORS / "make_vectors.py")
    assert spec and spec.loader
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def committed() -> dict[str, tuple[dict[str, Any], bytes]]:
    out = {}
    for path in sorted(VECTORS.glob("*.msgpack")):
        doc = json.loads(path.with_suffix(".json").read_text())
        out[path.stem] = (doc, path.read_bytes())
    return out


def from_json_value(value: Any) -> Any:
    if isinstance(value, dict):
        if set(value) == {"base64"}:
            return base64.b64decode(value["base64"], validate=True)
        return {k: from_json_value(v) for k, v in value.items()}
    if isinstance(value, list):
        return [from_json_value(v) for v in value]
    return value


def same_typed(a: Any, b: Any) -> bool:
    """Equal, with int vs float vs bool told apart (the JSON states the msgpack type)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(same_typed(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(same_typed(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def test_required_vectors_exist():
    vectors = committed()
    assert REQUIRED <= set(vectors)
    assert any(not doc["accept"] for doc, _ in vectors.values())
    for name in vectors:
        assert (VECTORS / f"{name}.json").exists()


def test_committed_vectors_are_what_the_generator_builds():
    files = load_generator().build()
    on_disk = {p.name for p in [*VECTORS.glob("*.msgpack"), *VECTORS.glob("*.json")]
               if not p.name.startswith("package")}
    assert set(files) == on_disk, "run: python tests/vectors/make_vectors.py"
    for name, content in files.items():
        assert (VECTORS / name).read_bytes() == content, \
            f"{name} is stale: run python tests/vectors/make_vectors.py"


@pytest.mark.parametrize("name", sorted(committed()))
def test_vector_json_matches_bytes_with_types(name):
    doc, payload = committed()[name]
    raw = msgpack.unpackb(payload, raw=False)
    assert same_typed(raw, from_json_value(doc["message"]))
    assert doc["key"] == keys.pair_key(raw["robot"]).replace("/pair", f"/{doc['kind']}")
    assert doc["zenoh_encoding"] == messages.encoding_string(doc["kind"])
    # the big integers really are big (the point of comparing them exactly elsewhere)
    assert raw["stamp_ns"] > 2**53


@pytest.mark.parametrize("name", sorted(committed()))
def test_python_decoder_accepts_or_rejects_each_vector(name):
    doc, payload = committed()[name]
    if not doc["accept"]:
        with pytest.raises(messages.MessageError) as info:
            messages.decode(doc["kind"], payload)
        assert info.value.reason == doc["reason"]
        return
    msg = messages.decode_for_key(doc["key"], payload)
    wire = from_json_value(doc["message"])
    assert msg.robot == wire["robot"] and msg.seq == wire["seq"]
    assert msg.stamp_ns == wire["stamp_ns"]
    if name != "direction_unknown_fields":
        assert messages.encode(msg) == payload   # re-encoding gives the same bytes
    jsonable = messages.to_jsonable(msg)
    for field, value in wire.items():
        if isinstance(value, bytes):
            assert jsonable[f"{field}_len"] == len(value)
        elif field in ("future", "confidence"):
            assert field not in jsonable      # unknown fields are not kept
        elif field == "inputs":
            assert jsonable["inputs"] == {k: v for k, v in value.items() if k != "rear_pct"}
        else:
            assert jsonable[field] == value


def test_png_vector_decodes_to_its_pixels():
    gen = load_generator()
    doc, payload = committed()["pair_png_replayed"]
    left, right = images.pair_images(messages.decode_pair(payload))
    np.testing.assert_array_equal(left, np.array(gen.PNG_LEFT_PIXELS, np.uint8))
    np.testing.assert_array_equal(right, np.array(gen.PNG_RIGHT_PIXELS, np.uint8))
    assert messages.decode_pair(payload).recorded_stamp_ns == doc["message"]["recorded_stamp_ns"]


def test_unknown_fields_vector_decodes_like_a_plain_one():
    _, payload = committed()["direction_unknown_fields"]
    d = messages.decode_direction(payload)
    assert (d.action, d.angle_deg, d.center_pct) == ("left", -17.125, 89.62)
    assert not math.isnan(d.latency_ms) and d.stale is False


def test_vectors_decode_in_node():
    """A non-Python msgpack (Node, @msgpack/msgpack) decodes every vector to its JSON."""
    in_ci = os.environ.get("CI") == "true"
    node = shutil.which("node")
    problem = None
    if node is None:
        problem = "node is not installed"
    elif not (VECTORS / "node_modules" / "@msgpack" / "msgpack").is_dir():
        problem = "tests/vectors/node_modules is missing (run: cd tests/vectors && npm install)"
    if problem:
        if in_ci:
            pytest.fail(f"{problem}; CI must check the golden vectors with Node")
        pytest.skip(f"{problem}; skipping the Node check of the golden vectors")
    result = subprocess.run([node, "check.mjs"], cwd=VECTORS, capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    n = len(committed())
    assert f"{n}/{n} vectors match" in result.stdout
