"""Faithful replay: ``camera --source RUN.mcap`` into a fresh pipeline, and ``stereonav replay``."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import numpy as np
import pytest

from stereonav.common.media.recording import Recorder, Recording
from stereonav.common.wire import images, keys, messages
from stereonav.tools.bench import eval_run
from stereonav.tools.inspect import plot, view
from stereonav.tools.record import replay
from tests.support import chunk_spans, flip_middle_of_a_chunk

ROBOT = "robot"
N = 30                 # sample frames recorded (of 60): forward, right, left


def _decisions(values: list[messages.Direction]) -> list[messages.Direction]:
    return [d for d in values if not d.stale]


def _wait_log(proc, text: str, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while text not in proc.log():
        if not proc.alive() or time.monotonic() > deadline:
            raise AssertionError(f"{proc.name}: no {text!r}:\n{proc.log()}")
        time.sleep(0.02)


@pytest.mark.slow
def test_recorded_run_replayed_into_a_fresh_pipeline_decides_the_same(cluster,
                                                                       tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    cluster.start_router()
    disparity = cluster.start_service("disparity")
    decide = cluster.start_service("decide")
    recorder = cluster.start("record", str(run), "--robot", ROBOT, "-q")
    _wait_log(recorder, "recording ")
    live = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    camera = cluster.start("camera", "--source", "sample", "--count", str(N), "--fps", "10",
                           "--robot", ROBOT)
    assert camera.wait(60) == 0, cluster.logs()
    # the last frame is always decided (freshest frame); earlier ones may be dropped when
    # the shared machine is slow, so the comparison below is frame by frame on those decided
    assert live.wait_for(lambda v: any(d.seq == N - 1 for d in _decisions(v)), 20), \
        cluster.logs()
    time.sleep(0.3)
    assert recorder.stop() == 0, recorder.log()
    live.close()

    with Recording(run) as rec:
        pairs = list(rec.decoded(["pair"]))
        recorded = {d.seq: d for d in _decisions(list(rec.decoded(["direction"])))}
    assert [p.seq for p in pairs] == list(range(N))
    assert N - 1 in recorded, sorted(recorded)
    # the tools on the real recording: every decided sample frame is right, video, plot
    score = eval_run.evaluate(str(run), None, None)
    assert score.decisions == len(recorded) and score.accuracy == 1.0, score.to_json()
    with Recording(run) as rec:
        maps = rec.count("disparity")
    assert view.render_run(str(run), str(tmp_path / "run.mp4")) == maps >= len(recorded)
    assert plot.main([str(run), "-o", str(tmp_path / "run.png")]) == 0

    # a fresh pipeline: new disparity and decide processes, pairs from the recording
    disparity.stop()
    decide.stop()
    assert cluster.wait_gone(ROBOT, "disparity") and cluster.wait_gone(ROBOT, "decide")
    cluster.start_service("disparity")
    cluster.start_service("decide")
    replayed_pairs = cluster.collect(keys.pair_key(ROBOT), messages.decode_pair)
    replayed = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    started_ns = time.time_ns()
    camera = cluster.start("camera", "--source", str(run), "--rate", "1", "--robot", ROBOT)
    assert camera.wait(60) == 0, cluster.logs()
    assert replayed.wait_for(lambda v: any(d.seq == N - 1 for d in _decisions(v)), 20), \
        cluster.logs()

    got = replayed_pairs.values()
    assert [p.seq for p in got] == list(range(N))                 # seq from 0, as live
    assert [p.recorded_stamp_ns for p in got] == [p.stamp_ns for p in pairs]
    assert all(p.stamp_ns > started_ns for p in got)              # fresh stamps
    for p, q in zip(got, pairs, strict=True):
        np.testing.assert_array_equal(images.pair_images(p)[0], images.pair_images(q)[0])
    # recorded pace: 29 recorded intervals (0.1 s at --fps 10) take about 2.9 s
    recorded_span = (pairs[-1].stamp_ns - pairs[0].stamp_ns) / 1e9
    times = [t for t, _, _ in replayed_pairs.items]
    assert recorded_span * 0.8 < times[-1] - times[0] < recorded_span + 1.0

    decisions = {d.seq: d for d in _decisions(replayed.values())}
    common = [seq for seq in decisions if pairs[seq].seq in recorded]
    # normally every frame; on a loaded machine the disparity service drops some (freshest
    # frame), and the last frame is decided in both runs whatever happens
    assert N - 1 in common, (sorted(decisions), sorted(recorded))
    for seq in common:
        d, original = decisions[seq], recorded[pairs[seq].seq]
        assert (d.action, d.left_pct, d.center_pct, d.right_pct) == (
            original.action, original.left_pct, original.center_pct, original.right_pct), seq
        assert d.angle_deg == pytest.approx(original.angle_deg, abs=1e-9)
        assert d.backward == pytest.approx(original.backward, abs=1e-9)


T0 = 1_700_000_000_000_000_000


def write_run(path: Path, n: int = 10, period_ns: int = 100_000_000, *,
              noise_seed: int | None = None, chunk_size: int | None = None) -> None:
    """n frames ``period_ns`` apart, robot r1: pair, disparity and direction each. Flat
    images whose value is the frame number, or noisy ones from ``noise_seed``; a small
    ``chunk_size`` spreads the frames over several chunks."""
    rng = None if noise_seed is None else np.random.default_rng(noise_seed)
    options = {} if chunk_size is None else {"chunk_size": chunk_size}
    with Recorder(path, foxglove=False, **options) as rec:
        for i in range(n):
            stamp = T0 + i * period_ns
            if rng is None:
                img = disp = np.full((40, 60), i, np.uint8)
            else:
                img = rng.integers(0, 256, (40, 60), dtype=np.uint8)
                disp = img // 4
            rec.write_message(images.pair_from_images(img, img, robot="r1", seq=i,
                                                        stamp_ns=stamp), log_time_ns=stamp)
            rec.write_message(images.disparity_from_array(disp, robot="r1", seq=i,
                                                            stamp_ns=stamp, max_disparity=64),
                              log_time_ns=stamp + 1_000_000)
            rec.write_message(messages.Direction(
                robot="r1", seq=i, stamp_ns=stamp, angle_deg=float(i), backward=0.5,
                action="forward", left_pct=1.0, center_pct=2.0, right_pct=3.0,
                latency_ms=4.0), log_time_ns=stamp + 2_000_000)


@pytest.mark.slow
def test_replay_republishes_every_topic_as_recorded(cluster, tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    write_run(run)
    cluster.start_router()
    got = cluster.collect("stereonav/*/*")
    proc = cluster.start("replay", str(run), "--rate", "1", "--progress")
    assert proc.wait(30) == 0, proc.log()
    assert "replayed 30 messages" in proc.log()
    assert "\r[" in proc.log() and "   30/30 100%" in proc.log()    # the progress line
    assert got.wait_for(lambda v: len(v) >= 30, 5), [
        (k, messages.decode_for_key(k, v).seq) for _, k, v in got.items]
    time.sleep(0.1)
    with Recording(run) as rec:
        recorded = [(m.topic, m.data) for m in rec.messages()]
    for key in ("stereonav/r1/pair", "stereonav/r1/disparity", "stereonav/r1/direction"):
        # same bytes, in the same order, on each key (Zenoh orders per key, not across keys)
        assert [v for _, k, v in got.items if k == key] == [v for k, v in recorded if k == key]
    assert len(got.items) == len(recorded) == 30
    times = [t for t, _, _ in got.items]
    assert 0.6 < times[-1] - times[0] < 1.6                       # 0.902 s recorded


@pytest.mark.slow
def test_replay_robot_as_from_and_topics(cluster, tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    write_run(run)
    cluster.start_router()
    got = cluster.collect("stereonav/*/*")
    proc = cluster.start("replay", str(run), "--rate", "max", "--robot-as", "r9",
                         "--from", "0.5", "--topics", "direction,pair")
    assert proc.wait(30) == 0, proc.log()
    assert got.wait_for(lambda v: len(v) >= 10, 5), got.items
    time.sleep(0.1)
    keys_seen = [k for _, k, _ in got.items]
    assert set(keys_seen) == {"stereonav/r9/pair", "stereonav/r9/direction"}
    dirs = [messages.decode_direction(v) for _, k, v in got.items if k.endswith("direction")]
    # --from 0.5 s: frames logged from T0 + 0.5 s on (5..9)
    assert [d.seq for d in dirs] == [5, 6, 7, 8, 9]
    assert {d.robot for d in dirs} == {"r9"} and dirs[0].angle_deg == 5.0


@pytest.mark.slow
def test_replay_loop_until_sigint(cluster, tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, n=5)
    cluster.start_router()
    got = cluster.collect(keys.direction_key("r1"), messages.decode_direction)
    proc = cluster.start("replay", str(run), "--rate", "4", "--loop", "--topics", "direction",
                         "--progress")
    assert got.wait_for(lambda v: len(v) >= 12, 20), proc.log()
    proc.popen.send_signal(signal.SIGINT)
    assert proc.wait(5) == 0
    assert "\r    1 sent" in proc.log() and "msg/s" in proc.log()   # looping: no total
    seqs = [d.seq for d in got.values()]
    assert seqs[:12] == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0, 1]


@pytest.mark.slow
def test_replay_refuses_to_double_what_live_services_publish(cluster, tmp_path: Path) -> None:
    """A replay into a running pipeline published every decision a second time, 57 s late,
    without a word: it now refuses, naming the live service, unless told how to share."""
    run = tmp_path / "run.mcap"
    write_run(run, n=5)
    cluster.start_router()
    cluster.start_service("decide", robot="r1")
    with Recording(run) as rec:
        recorded = {m.data for m in rec.messages(["direction"])}
    got = cluster.collect(keys.direction_key("*"))
    proc = cluster.start("replay", str(run), "--rate", "max", "--no-wait")
    assert proc.wait(30) == 2, proc.log()
    assert proc.log().strip().splitlines()[-1] == (
        "stereonav replay: live services already publish what this replay would: decide on "
        "stereonav/r1/direction; every such message would arrive twice, the recorded one "
        "late. Use --topics pair,disparity (only what nothing live publishes), or --robot-as "
        "ID (another robot id), or --force (publish beside them)")
    # what nothing live publishes, or under another id, goes out; --force warns and doubles
    for extra in (["--topics", "pair,disparity"], ["--robot-as", "r9"], ["--force"]):
        proc = cluster.start("replay", str(run), "--rate", "max", "--no-wait", *extra)
        assert proc.wait(30) == 0, proc.log()
        assert ("replaying beside live decide on stereonav/r1/direction" in proc.log()) == (
            extra == ["--force"])
    assert got.wait_for(lambda v: recorded <= set(v), 5)
    assert {k for _, k, v in got.items if v in recorded} == {
        "stereonav/r1/direction"}             # from --force only (r9's are rewritten)


def test_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, n=2)
    assert replay.main([str(run), "--rate", "fast"]) == 2
    assert "rate" in capsys.readouterr().err
    for rate in ("0", "-1"):                        # not "as fast as possible": an error
        assert replay.main([str(run), "--rate", rate]) == 2
        assert capsys.readouterr().err.strip() == (
            f"stereonav replay: --rate must be > 0 (1 = recorded pace) or 'max' (as fast as "
            f"possible), not '{rate}'")
    assert replay.main([str(run), "--topics", "images"]) == 2
    assert replay.main([str(tmp_path / "none.mcap")]) == 2
    assert "no such recording" in capsys.readouterr().err
    assert replay.main([str(run), "--robot", "r2"]) == 2
    assert "of robot r2" in capsys.readouterr().err
    assert replay.main([str(run), "--robot-as", "a/b"]) == 2
    assert replay.main([str(run), "--from", "-1"]) == 2
    capsys.readouterr()
    assert replay.main([str(run), "--from", "5"]) == 2            # it spans 0.102 s
    assert capsys.readouterr().err.strip() == (
        f"stereonav replay: --from 5 s is past the end of {run} (it spans 0.1 s)")


@pytest.mark.slow
def test_replay_from_after_the_last_message_of_its_topics_is_exit_2(
        cluster, tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, n=2)                   # pairs at 0 and 0.1 s, the last direction at 0.102
    cluster.start_router()
    proc = cluster.start("replay", str(run), "--from", "0.101", "--topics", "pair",
                         "--no-wait")
    assert proc.wait(30) == 2, proc.log()
    assert "no pair messages at or after --from 0.101 s" in proc.log()


def test_retarget_rewrites_the_robot_field() -> None:
    d = messages.Direction(robot="a", seq=3, stamp_ns=5, angle_deg=1.0, backward=0.5,
                           action="forward", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                           latency_ms=1.0)
    out = messages.decode_direction(replay.retarget("direction", messages.encode_direction(d),
                                                    "b"))
    assert out.robot == "b" and out.seq == 3 and out.angle_deg == 1.0


def test_camera_rate_and_from_are_for_recordings_only(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from stereonav.services import camera

    assert camera.main(["--source", "sample", "--rate", "2"]) == 2
    assert "--rate and --from apply to RUN.mcap sources only" in capsys.readouterr().err
    run = tmp_path / "run.mcap"
    write_run(run, n=2)
    assert camera.main(["--source", str(run), "--rate", "fast"]) == 2
    assert "rate must be" in capsys.readouterr().err
    assert camera.main(["--source", str(run), "--rate", "0"]) == 2
    assert "--rate must be > 0" in capsys.readouterr().err
    assert camera.main(["--source", str(run), "--from", "-2"]) == 2
    assert "--from must be >= 0" in capsys.readouterr().err


def _noisy_run(path: Path, n: int = 12) -> None:
    """n noisy pairs + disparities + directions of robot r1 in small chunks (several)."""
    write_run(path, n, noise_seed=3, chunk_size=8000)


def test_view_of_a_chunk_with_flipped_bytes_is_exit_1(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good, bad = tmp_path / "good.mcap", tmp_path / "bad.mcap"
    _noisy_run(good)
    assert len(chunk_spans(good.read_bytes())) >= 4
    flip_middle_of_a_chunk(good, bad, 2)
    assert view.main([str(good), "-o", str(tmp_path / "good")]) == 0
    capsys.readouterr()
    assert view.main([str(bad), "-o", str(tmp_path / "bad")]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"stereonav view: {bad} is corrupt or truncated: crc validation")
    assert len(err.splitlines()) == 1


@pytest.mark.slow
def test_replay_of_a_chunk_with_flipped_bytes_is_exit_1(cluster, tmp_path: Path) -> None:
    good, bad = tmp_path / "good.mcap", tmp_path / "bad.mcap"
    _noisy_run(good)
    flip_middle_of_a_chunk(good, bad, 2)
    cluster.start_router()
    proc = cluster.start("replay", str(bad), "--rate", "max", "--no-wait")
    assert proc.wait(30) == 1, proc.log()
    log = proc.log()
    assert f"stereonav replay: {bad} is corrupt or truncated" in log
    assert "Traceback" not in log


# --------------------------------------------------------------------------- crafted files

def _direction(robot: str, seq: int = 1, action: str = "forward") -> bytes:
    return messages.encode_direction(messages.Direction(
        robot=robot, seq=seq, stamp_ns=T0 + seq, angle_deg=0.0, backward=0.1, action=action,
        left_pct=0.0, center_pct=0.0, right_pct=0.0, latency_ms=1.0))


def _cmd_vel(robot: str) -> bytes:
    return messages.encode_cmd_vel(messages.CmdVel(robot=robot, seq=0, stamp_ns=T0,
                                                   linear_x_mps=0.5, angular_z_radps=1.0))


@pytest.mark.slow
def test_replay_publishes_only_validated_stereonav_messages_on_their_robots_keys(
        cluster, tmp_path: Path) -> None:
    """A crafted file put Twist CDR (0.5 m/s, 1 rad/s) on ``cmd_vel`` and on the rmw_zenoh
    Twist key. Now a message goes out only decoded, on the key of the robot it names;
    recorded velocity commands only with --allow-cmd-vel."""
    from stereonav.common.ros2 import cdr
    from tests.support.bombs import write_crafted

    twist = cdr.encode_twist(0.5, 1.0)
    twist_key = f"0/cmd_vel/{cdr.TWIST.dds_name}/{cdr.TWIST.type_hash}"
    run = write_crafted(tmp_path / "crafted.mcap", [
        ("cmd_vel", "stereonav.Direction.v1", {"kind": "direction"}, _direction("r1", 1), T0),
        (twist_key, "stereonav.Direction.v1", {"robot": "r1"}, twist, T0 + 1),
        ("cmd_vel", "stereonav.CmdVel.v1", {"robot": "r1"}, twist, T0 + 2),
        ("stereonav/r1/cmd_vel", "stereonav.CmdVel.v1", {"robot": "r1"}, _cmd_vel("r1"),
         T0 + 3),
        ("stereonav/r1/direction", "stereonav.Direction.v1", {"robot": "r1"},
         _direction("r1", 2), T0 + 4),
    ])
    cluster.start_router()
    everything = cluster.collect("**")
    proc = cluster.start("replay", str(run), "--rate", "max", "--no-wait")
    assert proc.wait(30) == 0, proc.log()
    assert "replayed 2 messages" in proc.log() and "1 not_msgpack" in proc.log()
    time.sleep(0.3)
    got = [(k, v) for _, k, v in everything.items if k.startswith(("stereonav/r1/", "0/",
                                                                      "cmd_vel"))]
    assert got == [("stereonav/r1/direction", _direction("r1", 1)),
                   ("stereonav/r1/direction", _direction("r1", 2))]
    proc = cluster.start("replay", str(run), "--rate", "max", "--no-wait", "--topics",
                         "cmd_vel")
    assert proc.wait(30) == 2 and "add --allow-cmd-vel to mean it" in proc.log()
    cmd = cluster.collect(keys.cmd_vel_key("r1"))
    proc = cluster.start("replay", str(run), "--rate", "max", "--no-wait", "--allow-cmd-vel",
                         "--topics", "cmd_vel")
    assert proc.wait(30) == 0, proc.log()
    assert cmd.wait_for(lambda v: v == [_cmd_vel("r1")], 5), cmd.items   # the Twist: skipped
    assert not any(k.startswith(("0/", "cmd_vel")) for _, k, _ in everything.items)


@pytest.mark.slow
def test_the_live_check_looks_at_the_keys_replay_publishes_not_the_metadata(
        cluster, tmp_path: Path) -> None:
    """With decide live for ``victim``, a file whose channel says ``decoy`` but whose
    directions name ``victim`` replayed onto stereonav/victim/direction. Now refused."""
    from tests.support.bombs import write_crafted

    run = write_crafted(tmp_path / "decoy.mcap", [
        ("stereonav/decoy/direction", "stereonav.Direction.v1",
         {"robot": "decoy", "kind": "direction"}, _direction("victim", i), T0 + i)
        for i in range(1, 4)])
    cluster.start_router()
    cluster.start_service("decide", robot="victim")
    victim = cluster.collect(keys.direction_key("victim"), messages.decode_direction)
    proc = cluster.start("replay", str(run), "--rate", "max", "--no-wait")
    assert proc.wait(30) == 2, proc.log()
    assert "decide on stereonav/victim/direction" in proc.log().strip().splitlines()[-1]
    time.sleep(0.3)
    assert [d for d in victim.values() if not d.stale and d.seq in (1, 2, 3)
            and d.action == "forward"] == []
    # the robot asked for, and only its messages: --robot decoy finds none of decoy's
    proc = cluster.start("replay", str(run), "--rate", "max", "--no-wait", "--robot", "decoy")
    assert proc.wait(30) == 0 and "3 other_robot" in proc.log(), proc.log()


def test_a_decompression_bomb_is_one_line_naming_the_limit(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """31 KB holding a 1 GB zstd chunk took camera, replay and view to ~2 GB. Now refused
    before decompression when the chunk declares its size, and cut at the limit when it
    lies; --max-chunk-mb raises the limit."""
    import resource

    from tests.support.bombs import write_bomb

    bomb = write_bomb(tmp_path / "bomb.mcap")
    liar = write_bomb(tmp_path / "liar.mcap", 256 << 20, declared=1000)
    assert bomb.stat().st_size < 64_000
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert replay.main([str(bomb)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"stereonav replay: {bomb}: a chunk of 1024 MiB is beyond the limit of 64 MiB "
        "(--max-chunk-mb to raise it)")
    assert replay.main([str(liar), "--max-chunk-mb", "32"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"stereonav replay: {liar}: a chunk decompresses to more than the limit of 32 MiB "
        "(--max-chunk-mb to raise it)")
    assert view.main([str(bomb), "-o", str(tmp_path / "out/")]) == 2
    assert "beyond the limit of 64 MiB" in capsys.readouterr().err
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 200, grown_mb
    assert replay.main([str(bomb), "--max-chunk-mb", "0"]) == 2
    assert "--max-chunk-mb must be in 1..4096" in capsys.readouterr().err


@pytest.mark.slow
def test_an_absurd_gap_is_waited_as_max_gap(cluster, tmp_path: Path) -> None:
    """10^17 ns between two messages made replay wait about 3 years."""
    from tests.support.bombs import write_crafted

    run = write_crafted(tmp_path / "gap.mcap", [
        ("stereonav/r1/direction", "stereonav.Direction.v1", {"robot": "r1"},
         _direction("r1", 1), T0),
        ("stereonav/r1/direction", "stereonav.Direction.v1", {"robot": "r1"},
         _direction("r1", 2), T0 + 10**17)])
    cluster.start_router()
    t0 = time.monotonic()
    proc = cluster.start("replay", str(run), "--no-wait", "--max-gap", "0.5")
    assert proc.wait(30) == 0, proc.log()
    assert time.monotonic() - t0 < 15
    assert "replayed 2 messages" in proc.log() and "1 gaps longer than 0.5 s shortened" \
        in proc.log()
