"""``stereonav record``: a real process subscribed to a real bus, stopped by SIGINT/SIGTERM."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
import zenoh
from mcap.reader import make_reader

from stereonav.common.bus.config import zenoh_encoding
from stereonav.common.media.recording import Recording
from stereonav.common.wire import images, keys, messages
from stereonav.tools.record import record
from tests.support import free_port
from tests.support.foxglove import decode_compressed_image

ROOT = Path(__file__).resolve().parents[3]


def router_config(port: int) -> zenoh.Config:
    return zenoh.Config.from_json5(json.dumps({
        "mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False},
                     "delay": 0}}))


@pytest.fixture
def router() -> Iterator[tuple[zenoh.Session, int]]:
    """An in-process Zenoh router on a free loopback port (it also publishes the test data)."""
    port = free_port()
    with zenoh.open(router_config(port)) as session:
        yield session, port


def start_cli(*args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "stereonav.tools.cli", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_matching(publisher: zenoh.Publisher, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while not publisher.matching_status.matching:
        if time.monotonic() > deadline:
            raise AssertionError(f"nobody subscribed to {publisher.key_expr} in {timeout} s")
        time.sleep(0.02)


def frame_messages(robot: str, i: int, stamp: int) -> dict[str, bytes]:
    rng = np.random.default_rng(i)
    left = rng.integers(0, 256, (60, 80), dtype=np.uint8)
    disp = np.zeros((60, 80), np.uint8)
    disp[:, 40:] = 30
    return {
        "pair": messages.encode_pair(images.pair_from_images(
            left, np.roll(left, -2, axis=1), robot=robot, seq=i, stamp_ns=stamp)),
        "disparity": messages.encode_disparity(images.disparity_from_array(
            disp, robot=robot, seq=i, stamp_ns=stamp, max_disparity=64)),
        "direction": messages.encode_direction(messages.Direction(
            robot=robot, seq=i, stamp_ns=stamp, angle_deg=18.6, backward=0.5, action="right",
            left_pct=81.0, center_pct=66.0, right_pct=7.6, latency_ms=12.5)),
    }


def publish_run(session: zenoh.Session, robots: tuple[str, ...], n: int, period: float,
                kinds: tuple[str, ...] = ("pair", "disparity", "direction")) -> list[int]:
    pubs = {(r, k): session.declare_publisher(f"stereonav/{r}/{k}",
                                              encoding=zenoh_encoding(k))
            for r in robots for k in kinds}
    for pub in pubs.values():
        wait_matching(pub)
    time.sleep(0.2)               # subscriber declarations settle on the recorder's side
    stamps = []
    for i in range(n):
        stamp = time.time_ns()
        stamps.append(stamp)
        for r in robots:
            payloads = frame_messages(r, i, stamp)
            for k in kinds:
                pubs[r, k].put(payloads[k])
        time.sleep(period)
    for pub in pubs.values():
        pub.undeclare()
    return stamps


def stop_and_wait(proc: subprocess.Popen[str], sig: int, out: Path) -> tuple[float, str]:
    """Send ``sig``; return (seconds until the file was complete, stderr)."""
    t = time.monotonic()
    proc.send_signal(sig)
    complete_after = None
    while time.monotonic() - t < 5:
        if complete_after is None and out.exists():
            try:
                with Recording(out) as run:
                    if run.complete:
                        complete_after = time.monotonic() - t
            except ValueError:
                pass
        if proc.poll() is not None and complete_after is not None:
            break
        time.sleep(0.02)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        raise AssertionError(f"record did not exit after {sig}: {err}") from None
    assert proc.returncode == 0, err
    assert complete_after is not None, err
    return complete_after, err


@pytest.mark.slow
def test_record_every_robot_until_sigint(router: tuple[zenoh.Session, int],
                                         tmp_path: Path) -> None:
    session, port = router
    out = tmp_path / "run.mcap"
    proc = start_cli("record", str(out), "--robot", "*", "--connect",
                     f"tcp/127.0.0.1:{port}")
    try:
        stamps = publish_run(session, ("r1", "r2"), n=12, period=0.1)
        session.put("stereonav/r1/direction", b"\xc1garbage")      # rejected, not recorded
        time.sleep(0.3)
        took, err = stop_and_wait(proc, signal.SIGINT, out)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert took < 2.0
    assert f"recording {out}: " in err                          # the live count (~1/s)
    assert "rejected {'not_msgpack': 1}" in err
    with Recording(out) as run:
        assert run.robots() == ["r1", "r2"]
        for robot in ("r1", "r2"):
            for kind in ("pair", "disparity", "direction"):
                assert run.count(kind, robot) == 12, (robot, kind)
        pairs = list(run.messages(["pair"], robot="r2"))
        assert [m.publish_time_ns for m in pairs] == stamps          # publish time = stamp_ns
        for m in pairs:                                               # log time = receive time
            assert 0 <= m.log_time_ns - m.publish_time_ns < 2_000_000_000
        assert [d.seq for d in run.decoded(["direction"], robot="r1")] == list(range(12))
        assert pairs[5].data == frame_messages("r2", 5, stamps[5])["pair"]   # bytes as sent
    # Foxglove channels: schemas and decodable images
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        by_topic = {c.topic: c for c in summary.channels.values()}
        left = by_topic["foxglove/r1/left"]
        assert left.message_encoding == "protobuf"
        schema = summary.schemas[left.schema_id]
        assert (schema.name, schema.encoding) == ("foxglove.CompressedImage", "protobuf")
        _, _, msg = next(reader.iter_messages(topics=["foxglove/r1/disparity"]))
        body = decode_compressed_image(msg.data)
        img = cv2.imdecode(np.frombuffer(body["data"], np.uint8), cv2.IMREAD_COLOR)
        assert img.shape == (60, 80, 3)


@pytest.mark.slow
def test_record_one_topic_until_sigterm_without_foxglove(router: tuple[zenoh.Session, int],
                                                         tmp_path: Path) -> None:
    session, port = router
    out = tmp_path / "dirs.mcap"
    proc = start_cli("record", str(out), "--robot", "r1", "--topics", "direction",
                     "--no-foxglove", "-q", "--connect", f"tcp/127.0.0.1:{port}")
    try:
        publish_run(session, ("r1",), n=5, period=0.02, kinds=("direction",))
        session.put(keys.direction_key("other"), frame_messages("other", 0, 1)["direction"])
        session.put(keys.pair_key("r1"), frame_messages("r1", 0, 1)["pair"])
        time.sleep(0.3)
        took, err = stop_and_wait(proc, signal.SIGTERM, out)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert took < 2.0
    assert f"wrote {out}: 5 messages" in err and f"recording {out}: " not in err
    # the payload bytes and the file size, each labelled as what it is
    assert re.search(r"\), [\d.]+ k?B of payloads, [\d.]+ s; the file is ", err), err
    assert err.rstrip().endswith(f"; the file is {out.stat().st_size / 1e3:.1f} kB")
    with Recording(out) as run:
        assert [c.topic for c in run.channels] == ["stereonav/r1/direction"]
        assert run.count("direction") == 5


@pytest.mark.slow
def test_record_stops_after_duration(router: tuple[zenoh.Session, int], tmp_path: Path) -> None:
    _, port = router
    out = tmp_path / "empty.mcap"
    t = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "record", str(out),
                           "--duration", "0.5", "--connect", f"tcp/127.0.0.1:{port}"],
                          cwd=ROOT, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 0, proc.stderr
    assert time.monotonic() - t < 15
    assert "0 messages" in proc.stderr
    assert proc.stderr.splitlines()[-1] == (
        "stereonav record: nothing arrived from robot 'robot'; no robot is live here (no "
        "stereonav service has a liveliness token)")
    with Recording(out) as run:
        assert run.complete and run.channels == []


def test_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    existing = tmp_path / "x.mcap"
    existing.write_bytes(b"keep me")
    assert record.main([str(existing)]) == 2
    assert "exists (use --force" in capsys.readouterr().err
    assert existing.read_bytes() == b"keep me"
    assert record.main([str(tmp_path / "y.mcap"), "--topics", "pair,images"]) == 2
    assert "--topics" in capsys.readouterr().err
    assert record.main([str(tmp_path / "no" / "y.mcap")]) == 2
    assert "no folder" in capsys.readouterr().err
    assert record.main([str(tmp_path / "y.mcap"), "--robot", "a/b"]) == 2
    assert "--robot" in capsys.readouterr().err
    assert record.main([str(tmp_path / "y.mcap"), "--duration", "-1"]) == 2
    assert not (tmp_path / "y.mcap").exists()


def test_help_names_every_topic_it_records() -> None:
    from stereonav.common.wire import messages
    from stereonav.tools.record import record

    text = record.build_parser().format_help()
    assert f"comma list of {','.join(messages.KINDS)}" in " ".join(text.split())
    assert f"(default: all {len(messages.KINDS)})" in " ".join(text.split())
    assert "all three" not in text


def test_parse_topics() -> None:
    assert record.parse_topics("direction, pair,direction") == ["direction", "pair"]
    with pytest.raises(ValueError):
        record.parse_topics("")
