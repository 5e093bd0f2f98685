"""MCAP writing/reading, Foxglove channels and the recorded-pair source."""

from __future__ import annotations

import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader

from stereonav.common.media import recording, render, sources
from stereonav.common.media.errors import SourceError, SourceReadError
from stereonav.common.media.recording import Recorder, Recording, RecordingError
from stereonav.common.media.sources.mcap import McapSource
from stereonav.common.wire import images, keys, messages
from tests.support import chunk_spans, damage_a_chunk, flip_middle_of_a_chunk
from tests.support.foxglove import decode_compressed_image

T0 = 1_700_000_000_000_000_000
PERIOD = 100_000_000          # 10 fps


def _images(i: int, w: int = 96, h: int = 72) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(i)
    left = rng.integers(0, 256, (h, w), dtype=np.uint8)
    return left, np.roll(left, -3, axis=1)


def _disp(i: int, w: int = 96, h: int = 72) -> np.ndarray:
    d = np.zeros((h, w), np.uint8)
    d[:, w // 3: 2 * w // 3] = 10 + i % 20
    return d


def _direction(robot: str, i: int) -> messages.Direction:
    return messages.Direction(robot=robot, seq=i, stamp_ns=T0 + i * PERIOD,
                              angle_deg=-17.5 + i, backward=0.5,
                              action="left" if i % 2 else "forward",
                              left_pct=5.0, center_pct=80.0, right_pct=40.0 + i,
                              latency_ms=30.0 + i)


def body_seq(message: object) -> int:
    return int((message.publish_time - T0) // PERIOD)  # type: ignore[attr-defined]


def write_run(path: Path, n: int = 6, robots: tuple[str, ...] = ("r1",),
              foxglove: bool = True, encoding: str = "mono8", chunk_size: int = 1 << 20) -> None:
    """A synthetic run: per frame a pair, a disparity (+1 ms) and a direction (+2 ms)."""
    with Recorder(path, foxglove=foxglove, chunk_size=chunk_size) as rec:
        for i in range(n):
            for robot in robots:
                stamp = T0 + i * PERIOD
                left, right = _images(i)
                pair = images.pair_from_images(left, right, robot=robot, seq=i,
                                                 stamp_ns=stamp, encoding=encoding)
                rec.write_message(pair, log_time_ns=stamp + 500_000)
                disp = images.disparity_from_array(_disp(i), robot=robot, seq=i,
                                                     stamp_ns=stamp, max_disparity=64)
                rec.write_message(disp, log_time_ns=stamp + 1_000_000)
                rec.write_message(_direction(robot, i), log_time_ns=stamp + 2_000_000)


def test_round_trip_keeps_payloads_times_and_channels(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=5)
    with Recording(path) as run:
        assert run.complete
        infos = {c.topic: c for c in run.channels}
        assert infos[keys.pair_key("r1")].schema_name == "stereonav.Pair.v1"
        assert infos[keys.disparity_key("r1")].schema_name == "stereonav.Disparity.v1"
        assert infos[keys.direction_key("r1")].schema_name == "stereonav.Direction.v1"
        assert "cmd_vel" in recording.KINDS          # recorded too, when on the bus
        for kind in ("pair", "disparity", "direction"):
            info = infos[f"stereonav/r1/{kind}"]
            assert (info.kind, info.robot, info.count) == (kind, "r1", 5)
            assert info.message_encoding == "msgpack" and info.schema_encoding == ""
        assert run.robots() == ["r1"]
        assert run.count("pair") == 5
        msgs = list(run.messages())
        assert [m.kind for m in msgs[:3]] == ["pair", "disparity", "direction"]
        assert len(msgs) == 15
        logs = [m.log_time_ns for m in msgs]
        assert logs == sorted(logs)
        pairs = [m for m in msgs if m.kind == "pair"]
        assert [p.publish_time_ns for p in pairs] == [T0 + i * PERIOD for i in range(5)]
        assert pairs[2].log_time_ns == T0 + 2 * PERIOD + 500_000
        left, _right = images.pair_images(pairs[2].decode())
        np.testing.assert_array_equal(left, _images(2)[0])
        dirs = list(run.decoded(["direction"]))
        assert dirs == [_direction("r1", i) for i in range(5)]


def test_file_is_plain_mcap_readable_by_the_mcap_library(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=3)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 3 * 3 + 3 * 3
        topics = sorted({ch.topic for ch in summary.channels.values()})
        assert topics == ["foxglove/r1/direction", "foxglove/r1/disparity", "foxglove/r1/left",
                          "stereonav/r1/direction", "stereonav/r1/disparity",
                          "stereonav/r1/pair"]
        encodings = {ch.topic: ch.message_encoding for ch in summary.channels.values()}
        assert encodings["stereonav/r1/pair"] == "msgpack"
        assert encodings["foxglove/r1/left"] == "protobuf"
        assert encodings["foxglove/r1/direction"] == "json"


def test_foxglove_channels_have_schemas_and_images_decode(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=3)
    with open(path, "rb") as f:
        seen: dict[str, int] = {}
        for schema, channel, message in make_reader(f).iter_messages():
            if not channel.topic.startswith("foxglove/"):
                continue
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            assert schema is not None
            if channel.topic.endswith(("/left", "/disparity")):
                assert schema.name == "foxglove.CompressedImage"
                assert (schema.encoding, channel.message_encoding) == ("protobuf", "protobuf")
                body = decode_compressed_image(message.data)
                assert body["format"] in ("jpeg", "png")
                image = cv2.imdecode(np.frombuffer(body["data"], np.uint8), cv2.IMREAD_COLOR)
                assert image is not None and image.shape[:2] == (72, 96)
                assert message.publish_time == body["timestamp"]["sec"] * 10**9 + \
                    body["timestamp"]["nsec"]
                if channel.topic.endswith("/disparity"):
                    # lossless colour map of the recorded disparity; the 20 px frame dimmed
                    expected = render.disparity_colormap(_disp(body_seq(message)), 64)
                    np.testing.assert_array_equal(image[36, 44:54], expected[36, 44:54])
                    assert image[5, 5].sum() < expected[5, 5].sum()
                continue
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            spec = json.loads(schema.data)
            body = json.loads(message.data)
            for name in spec["required"]:
                assert name in body, (channel.topic, name)
            assert schema.name == "stereonav.Direction.v1"
            assert body["action"] in ("left", "forward")
            assert body["angle_deg"] == pytest.approx(-17.5 + body["seq"])
        assert seen == {"foxglove/r1/left": 3, "foxglove/r1/disparity": 3,
                        "foxglove/r1/direction": 3}


def test_no_foxglove_and_jpeg_pairs(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=2, foxglove=False, encoding="jpeg")
    with Recording(path) as run:
        assert sorted(c.topic for c in run.channels) == [
            "stereonav/r1/direction", "stereonav/r1/disparity", "stereonav/r1/pair"]
        assert run.count("pair") == 2


def test_bad_payload_is_rejected_counted_and_not_written(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path) as rec:
        with pytest.raises(messages.MessageError):
            rec.write(keys.pair_key("r1"), b"\xc1 not msgpack")
        with pytest.raises(messages.MessageError):
            rec.write(keys.direction_key("r1"), messages.encode_disparity(
                images.disparity_from_array(_disp(0), robot="r1", seq=0, stamp_ns=T0,
                                              max_disparity=64)))
        with pytest.raises(RecordingError):
            rec.write("stereonav/r1/alive/camera", b"")
        rec.write_message(_direction("r1", 0))
        assert rec.stats.rejected == {"not_msgpack": 1, "missing_field": 1}
        assert rec.stats.messages == 1
    with Recording(path) as run:
        assert [m.kind for m in run.messages()] == ["direction"]


def test_robot_filter_and_wildcard(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=3, robots=("a", "b"))
    with Recording(path) as run:
        assert run.robots() == ["a", "b"]
        assert {m.robot for m in run.messages(robot="b")} == {"b"}
        assert len(list(run.messages(robot="*"))) == 18
        assert len(list(run.messages(["direction"], robot="a"))) == 3
    with pytest.raises(RecordingError, match="several robots"):
        McapSource(path)
    with McapSource(path, robot="b") as src:
        assert len(src) == 3


def test_choose_robot(tmp_path: Path) -> None:
    two, one = tmp_path / "two.mcap", tmp_path / "one.mcap"
    write_run(two, n=1, robots=("a", "b"))
    with Recorder(one) as rec:
        rec.write_message(_direction("solo", 0), log_time_ns=T0)
    with Recording(two) as run:
        assert run.choose_robot("b") == "b" and run.choose_robot("a", "direction") == "a"
        for unset in (None, "*", "robot"):
            with pytest.raises(RecordingError,
                               match=r"stereonav messages of robots \['a', 'b'\]: choose one"):
                run.choose_robot(unset)
        with pytest.raises(RecordingError, match=re.escape(
                f"{two} has no recorded directions of robot 'c' (it has: a, b)")):
            run.choose_robot("c", "direction")
        with pytest.raises(RecordingError, match=r"no stereonav messages of robot 'c' \(it has"):
            run.choose_robot("c")
    with Recording(one) as run:
        assert run.robots() == ["solo"] and run.robots("pair") == []
        assert [run.choose_robot(r, "direction") for r in (None, "*", "robot")] == ["solo"] * 3
        with pytest.raises(RecordingError, match=re.escape(      # named but not recorded
                f"{one} has no recorded directions of robot 'other' (it has: solo)")):
            run.choose_robot("other", "direction")
        with pytest.raises(RecordingError, match="holds no recorded pairs"):
            run.choose_robot(None, "pair")


def test_incomplete_file_is_read_up_to_the_last_chunk(tmp_path: Path,
                                                      caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=20, foxglove=False, chunk_size=20_000)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    # a writer killed before finish(): no summary, no footer
    with Recording(path) as run:
        full = len(list(run.messages()))
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with Recording(cut) as run:
        assert not run.complete
        got = list(run.messages())
        assert full * 0.4 < len(got) < full * 0.7
        assert [m.kind for m in got[:3]] == ["pair", "disparity", "direction"]
        assert run.count("pair") == len([m for m in got if m.kind == "pair"])
    # said in the user's words, not the mcap reader's ("opcode 200 ... exceeds limit")
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert warnings == [
        f"{cut} is incomplete (it has no index at its end: the recorder was stopped before "
        "finishing it, or the copy is cut short): reading what it holds up to its last "
        "complete chunk"]


def test_not_an_mcap_file(tmp_path: Path) -> None:
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"hello world, not mcap" * 10)
    with pytest.raises(RecordingError, match="not an MCAP"):
        Recording(bad)
    with pytest.raises(RecordingError, match="no such recording"):
        Recording(tmp_path / "missing.mcap")


def test_a_damaged_chunk_is_a_recording_error(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=8, chunk_size=20_000)
    bad = tmp_path / "bad.mcap"
    damage_a_chunk(path, bad)
    with Recording(bad) as run:                 # the summary is intact: it opens
        assert run.complete
        with pytest.raises(RecordingError, match="corrupt or truncated"):
            list(run.messages())
    with McapSource(bad) as src, pytest.raises(SourceReadError, match=r"bad\.mcap"):
        list(src)


def test_chunk_crcs_are_checked(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=12, foxglove=False, chunk_size=20_000)
    assert len(chunk_spans(path.read_bytes())) >= 4
    with McapSource(path) as src:                   # the undamaged file reads whole
        assert len(list(src)) == 12
    bad = tmp_path / "bad.mcap"
    flip_middle_of_a_chunk(path, bad, 1)
    with Recording(bad) as run:
        assert run.complete
        with pytest.raises(RecordingError, match=r"bad\.mcap is corrupt or truncated"):
            list(run.messages())
    with McapSource(bad) as src, pytest.raises(SourceReadError, match="corrupt or truncated"):
        list(src)
    # without a summary (a writer killed mid-run) a damaged whole chunk is still an error...
    data = bad.read_bytes()
    cut_bad = tmp_path / "cut_bad.mcap"
    cut_bad.write_bytes(data[: chunk_spans(data)[-1][0] + 10])
    with Recording(cut_bad) as run:
        assert not run.complete
        with pytest.raises(RecordingError, match="corrupt or truncated"):
            list(run.messages())
    # ...while a cut-off last chunk is the end of the recording, as before
    data = path.read_bytes()
    spans = chunk_spans(data)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: (spans[2][0] + spans[2][1]) // 2])
    with McapSource(cut) as src:
        n = len(list(src))
    with Recording(path) as run:
        whole = [m for m in run.messages(["pair"])]
    assert 0 < n < len(whole)


def test_damaged_or_cut_files_raise_only_recording_errors(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=6, chunk_size=20_000)
    data = path.read_bytes()
    rng = np.random.default_rng(7)
    blobs = [b"", data[:8], data[:8] + b"\xff" * 300]
    blobs += [data[: int(len(data) * f)] for f in (0.05, 0.3, 0.5, 0.77, 0.95, 0.999)]
    for _ in range(20):
        b = bytearray(data)
        at = int(rng.integers(8, len(b) - 100))
        b[at: at + 60] = rng.integers(0, 256, 60, dtype=np.uint8).tobytes()
        blobs.append(bytes(b))
    outcomes = {"ok": 0, "error": 0}
    for i, blob in enumerate(blobs):
        f = tmp_path / f"x{i}.mcap"
        f.write_bytes(blob)
        try:
            with McapSource(f) as src:
                n = sum(1 for _ in src)
            assert 0 <= n <= 6
            outcomes["ok"] += 1
        except (RecordingError, SourceError):   # never struct.error, KeyError, ZstdError...
            outcomes["error"] += 1
    assert outcomes["error"] >= 3 and outcomes["ok"] >= 3, outcomes


def test_pair_source_yields_recorded_frames_and_stamps(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=5)
    with McapSource(path) as src:
        assert len(src) == 5
        frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2, 3, 4]
    assert [f.recorded_stamp_ns for f in frames] == [T0 + i * PERIOD for i in range(5)]
    np.testing.assert_array_equal(frames[3].left, _images(3)[0])
    np.testing.assert_array_equal(frames[3].right, _images(3)[1])


def test_pair_source_from_seconds_and_loop(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    write_run(path, n=10)
    # messages start at T0 + 0.5 ms; --from 0.3 s skips the pairs logged before T0 + 300.5 ms
    with McapSource(path, start_s=0.3) as src:
        assert len(src) == 7
        stamps = [f.recorded_stamp_ns for f in src]
    assert stamps[0] == T0 + 3 * PERIOD and len(stamps) == 7
    with McapSource(path, loop=True, start_s=0.75) as src:
        frames = [next(src) for _ in range(5)]
    assert [(f.recorded_stamp_ns - T0) // PERIOD for f in frames] == [8, 9, 8, 9, 8]
    # as for every source, a loop starts over: the index is the position after --from
    assert [f.index for f in frames] == [0, 1, 0, 1, 0]


def test_pair_source_from_past_the_last_pair_says_where_the_pairs_are(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path, foxglove=False) as rec:
        rec.write_message(_direction("r1", 0), log_time_ns=T0)     # the recording starts here
        for i in range(11):                                         # pairs at 1.4 .. 3.4 s
            left, right = _images(i)
            stamp = T0 + 1_400_000_000 + i * 200_000_000
            rec.write_message(images.pair_from_images(left, right, robot="r1", seq=i,
                                                        stamp_ns=stamp), log_time_ns=stamp)
    with McapSource(path, start_s=3.4) as src:                  # the last pair is kept
        assert len(src) == 1
    for start in (3.5, 10):
        with pytest.raises(RecordingError, match=re.escape(
                f"{path}: no pairs at or after {start:g} s (its pairs span 1.4-3.4 s)")):
            McapSource(path, start_s=start)
    with pytest.raises(sources.SourceError, match=r"no pairs at or after 10 s"):
        sources.open_source(str(path), start_s=10.0)

def test_pair_source_reads_unpaced_and_its_stamps_pace_the_camera(tmp_path: Path) -> None:
    """The source reads as fast as it is iterated; its recorded stamps, through the
    camera's StampPacer, give the recorded pace times the rate."""
    path = tmp_path / "run.mcap"
    write_run(path, n=6, foxglove=False)      # 6 frames, 0.5 s from first to last
    import time

    from stereonav.common.logic.pacing import StampPacer

    with McapSource(path) as src:
        t = time.monotonic()
        frames = list(src)
        assert len(frames) == 6 and time.monotonic() - t < 0.2
    for rate, expected in ((2.0, 0.25), (4.0, 0.125)):
        pacer = StampPacer(rate)
        t = time.monotonic()
        for frame in frames:
            assert pacer.wait(frame.recorded_stamp_ns)
        elapsed = time.monotonic() - t
        assert expected * 0.9 < elapsed < expected + 0.25, (rate, elapsed)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_every_chunk_compression_reads_back_through_the_bounded_reader(
        tmp_path: Path, compression: str) -> None:
    path = tmp_path / f"{compression}.mcap"
    with Recorder(path, foxglove=False, compression=compression, chunk_size=4096) as rec:
        for i in range(20):
            rec.write_message(images.disparity_from_array(
                np.full((40, 60), i, np.uint8), robot="r1", seq=i, stamp_ns=10**18 + i,
                max_disparity=64), log_time_ns=10**18 + i)
    with Recording(path) as run:
        assert [m.seq for m in run.decoded(["disparity"])] == list(range(20))
    with Recording(path, max_chunk_bytes=1000) as run, pytest.raises(
            RecordingError, match="beyond the limit of 0 MiB"):
        list(run.messages())


def test_scans_and_odometry_are_recorded_with_their_foxglove_channels(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    ranges = np.array([np.inf, 1.5, np.nan], np.float32)
    scans = [messages.Scan("r1", i, T0 + i * PERIOD, -0.2, 0.2, 0.2, 3.0, ranges)
             for i in range(3)]
    odoms = [messages.Odometry("r1", i, T0 + i * PERIOD, 0.1 * i, 0.0, 0.0, 0.3, 0.0, "sim")
             for i in range(3)]
    with Recorder(path) as rec:
        for scan, odom in zip(scans, odoms, strict=True):
            rec.write_message(scan, log_time_ns=scan.stamp_ns + 1000)
            rec.write_message(odom, log_time_ns=odom.stamp_ns + 2000)
    with Recording(path) as run:
        infos = {c.topic: c for c in run.channels}
        assert infos[keys.scan_key("r1")].schema_name == "stereonav.Scan.v1"
        assert infos[keys.odom_key("r1")].schema_name == "stereonav.Odometry.v1"
        assert list(run.decoded(["scan"])) == scans
        assert list(run.decoded(["odom"])) == odoms
    with open(path, "rb") as f:
        fox = {c.topic: c for c in make_reader(f).get_summary().channels.values()
               if c.topic.startswith("foxglove/")}
    assert {"foxglove/r1/scan", "foxglove/r1/odom"} <= set(fox)
