"""``stereonav disparity`` as a real process: outputs, bad input, freshest frame, robots."""

from __future__ import annotations

import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest

from stereonav.common.wire import images, keys, messages
from stereonav.services import disparity
from tests.support import repack

ROBOT = "robot"


def _images(w: int = 320, h: int = 240, shift: int = 10, seed: int = 0):
    rng = np.random.default_rng(seed)
    wide = rng.integers(0, 256, (h, w + shift), dtype=np.uint8)
    return wide[:, :w].copy(), wide[:, shift:shift + w].copy()


def _pair_payload(robot: str = ROBOT, seq: int = 0, w: int = 320, h: int = 240,
                  **fields) -> bytes:
    left, right = _images(w, h, seed=seq)
    pair = images.pair_from_images(left, right, robot=robot, seq=seq,
                                     stamp_ns=time.time_ns())
    return repack(messages.encode_pair(pair), **fields)


def test_parser_flags_reach_the_stereo_parameters():
    args = disparity.build_parser().parse_args(
        ["--max-disparity", "32", "--window", "9", "--no-enhance", "--robot", "*"])
    assert (args.max_disparity, args.window, args.no_enhance, args.robot) == (32, 9, True, "*")
    assert args.precision == "exact"
    assert disparity.build_parser().parse_args(["--precision", "fast"]).precision == "fast"


@pytest.mark.parametrize("argv, words", [
    (["--window", "4"], "window must be an odd integer"),
    (["--max-disparity", "0"], "max_disparity must be between"),
    (["--max-size", "huge"], "WIDTHxHEIGHT"),
    (["--scale", "0.3"], "--scale must be one of 1, 0.5, 0.25, got 0.3"),
    (["--precision", "quick"], "argument --precision: invalid choice: 'quick'"),
    (["--robot", "bad robot"], "bad robot id"),
    (["--connect", "tcp/127.0.0.1:notaport"],      # zenoh would wait for it forever
     "bad endpoint 'tcp/127.0.0.1:notaport': port must be a number 0..65535"),
])
def test_bad_flags_are_exit_2(argv, words):
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "disparity", *argv],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_each_bad_payload_is_rejected_counted_and_the_next_good_one_served(cluster):
    cluster.start_router()
    proc = cluster.start_service("disparity", "--max-size", "320x240")
    out = cluster.collect(keys.disparity_key(ROBOT), messages.decode_disparity)
    _left, right = _images()
    bad = {
        "not_msgpack": b"\xc1\xc1 not msgpack",
        "not_a_map": msgpack.packb([1, 2, 3]),
        "bad_version": _pair_payload(v=2),
        "missing_field": _pair_payload(left=None),
        "bad_field": _pair_payload(stamp_ns="soon"),
        "size_mismatch": _pair_payload(width=300),
        "too_large": _pair_payload(w=400, h=300),
        "pair_size_mismatch": _pair_payload(right=right[:200].tobytes()),
        "bad_encoding": _pair_payload(encoding="yuv422"),
    }
    for i, payload in enumerate(bad.values()):       # one at a time: none overwritten
        cluster.put(keys.pair_key(ROBOT), payload)   # no zenoh encoding set, on purpose
        cluster.wait_status(ROBOT, "disparity", lambda s, n=i: sum(s["rejected"].values()) > n)
    cluster.put(keys.pair_key(ROBOT), _pair_payload(seq=42))
    assert out.wait_for(lambda v: len(v) >= 1, 10), cluster.logs()
    (d,) = out.values()
    assert (d.robot, d.seq, d.width, d.height, d.max_disparity) == (ROBOT, 42, 320, 240, 64)
    assert {"transit", "wait", "decode", "stereo", "total"} <= set(d.timings_ms)
    arr = images.disparity_array(d)
    assert np.median(arr[30:-30, 90:-30]) == 10
    status = cluster.status(ROBOT, "disparity")
    assert status["rejected"] == {reason: 1 for reason in bad}
    assert status["received"] == len(bad) + 1 and status["processed"] == 1
    assert status["params"]["max_size"] == [320, 240] and status["last_error"]
    assert proc.alive()
    log = proc.log()
    for reason in bad:
        assert log.count(f"[{reason}]") == 1, reason


@pytest.mark.slow
def test_a_slow_consumer_drops_old_pairs_and_serves_the_newest(cluster):
    cluster.start_router()
    cluster.start_service("disparity", "--max-disparity", "128")
    out = cluster.collect(keys.disparity_key(ROBOT), messages.decode_disparity)
    payloads = [_pair_payload(seq=i, w=640, h=480) for i in range(12)]
    for p in payloads:
        cluster.put(keys.pair_key(ROBOT), p)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        s = cluster.status(ROBOT, "disparity")
        if s["received"] == 12 and s["processed"] + s["dropped"] == 12:
            break
        time.sleep(0.1)
    assert s["received"] == 12 and s["processed"] + s["dropped"] == 12, s
    assert s["dropped"] >= 5, "a burst is not queued"
    assert out.wait_for(lambda v: v and v[-1].seq == 11, 5), "the newest is always served"
    seqs = [d.seq for d in out.values()]
    assert seqs == sorted(seqs) and len(seqs) == s["processed"]
    assert s["compute_ms"]["n"] == s["processed"] and s["compute_ms"]["p50"] > 0
    # each published map's encode + put, apart from the compute (bench --pipeline's hop split)
    assert s["publish_ms"]["n"] == s["processed"] and s["publish_ms"]["p50"] > 0
    # from arrival to handling: a pair of the burst waits for the stereo before it
    assert s["wait_ms"]["n"] == s["processed"] and s["wait_ms"]["max"] > 0


@pytest.mark.slow
def test_many_robots_each_get_their_own_maps(cluster):
    cluster.start_router()
    proc = cluster.start("disparity", "--robot", "*")
    cluster.wait_alive("*", "disparity", proc=proc)
    out = cluster.collect(keys.disparity_key("*"), messages.decode_disparity)
    for seq in range(3):
        for robot in ("r1", "r2"):
            cluster.put(keys.pair_key(robot), _pair_payload(robot=robot, seq=seq))
        time.sleep(0.3)
    assert out.wait_for(lambda v: len(v) >= 6, 10), cluster.logs()
    by_key = {}
    for _, key, d in out.items:
        assert keys.robot_of(key) == d.robot
        by_key.setdefault(d.robot, []).append(d.seq)
    assert by_key == {"r1": [0, 1, 2], "r2": [0, 1, 2]}
    # a pair whose robot field is not its key's robot is refused
    cluster.put(keys.pair_key("r1"), _pair_payload(robot="r2", seq=9))
    time.sleep(0.5)
    status = cluster.status("r1", "disparity")   # the '*' service answers for any robot
    assert status["robot"] == "*" and status["rejected"] == {"bad_field": 1}
    assert status["robots"] == ["r1", "r2"]


@pytest.mark.slow
def test_sigterm_exits_within_2_s(cluster):
    cluster.start_router()
    proc = cluster.start_service("disparity")
    t0 = time.monotonic()
    assert proc.stop() == 0
    assert time.monotonic() - t0 < 2.0
