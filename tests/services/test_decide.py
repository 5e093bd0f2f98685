"""``stereonav decide`` as a real process: decisions, fail-safe stop, robots, bad input."""

from __future__ import annotations

import logging
import signal
import subprocess
import sys
import threading
import time

import msgpack
import numpy as np
import pytest

from stereonav.common.logic.decide import DecideParams
from stereonav.common.wire import images, keys, messages
from stereonav.services import decide
from tests.support import repack

ROBOT = "robot"


def _disp_payload(robot: str = ROBOT, seq: int = 0, value: int = 0, region=None,
                  camera: messages.Camera | None = None, w: int = 320, h: int = 240,
                  **fields) -> bytes:
    arr = np.zeros((h, w), np.uint8)
    if region is None:
        arr[:] = value
    else:
        arr[:, region[0]:region[1]] = value
    d = images.disparity_from_array(arr, robot=robot, seq=seq, stamp_ns=time.time_ns(),
                                      max_disparity=64, camera=camera)
    return repack(messages.encode_disparity(d), **fields)


class Feeder:
    """Publishes a disparity map per robot at ``hz`` from a thread until stopped."""

    def __init__(self, cluster, robots: list[str], hz: float = 20.0) -> None:
        self.cluster, self.robots, self.period = cluster, list(robots), 1.0 / hz
        self.seq = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            for robot in list(self.robots):
                self.cluster.put(keys.disparity_key(robot), _disp_payload(robot, self.seq))
            self.seq += 1

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2)


@pytest.mark.parametrize("argv, words", [
    (["--threshold", "100", "--near-m", "1"], "only one"),
    (["--focal-px", "300"], "together"),
    (["--stale-ms", "0"], "--stale-ms must be > 0"),
    (["--backward-threshold", "3"], "0..1"),
    (["--planner", "footprint", "--goal", "1"], "--goal must be X,Y"),
    (["--goal", "1,2"], "--goal needs --planner footprint"),
    (["--follow"], "--follow needs --planner footprint"),
    (["--planner", "footprint", "--robot", "*"], "serve one robot"),
    (["--camera-height-m", "-1"], "--camera-height-m must be > 0"),
])
def test_bad_flags_are_exit_2(argv, words):
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "decide", *argv],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr


def test_parser_defaults():
    args = decide.build_parser().parse_args([])
    assert args.stale_ms == 500 and args.border == 20 and args.backward_threshold == 0.65
    assert args.follow is False


def test_follow_gives_the_footprint_planner_a_path_follower():
    plain = decide.DecideService(None, ROBOT, DecideParams(), 300, (4096, 4096),
                                 threading.Event(), planner="footprint")
    assert plain.footprint is not None and plain.footprint.planner.follower is None
    svc = decide.DecideService(None, ROBOT, DecideParams(), 300, (4096, 4096),
                               threading.Event(), planner="footprint", follow=True)
    assert svc.footprint is not None and svc.footprint.planner.follower is not None


class _Pubs:
    """Stands in for Publishers: records what would be published."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, bytes]] = []

    def put(self, key: str, payload: bytes) -> None:
        self.sent.append((key, payload))


def test_the_first_stop_of_each_stale_episode_is_logged_and_the_resumption(caplog):
    svc = decide.DecideService(None, ROBOT, DecideParams(), 300, (4096, 4096),
                               threading.Event())
    pubs = _Pubs()
    caplog.set_level(logging.INFO, logger=decide.log.name)

    def lines(level: int, text: str) -> list[str]:
        return [r.getMessage() for r in caplog.records
                if r.levelno == level and text in r.getMessage()]

    for i in range(25):
        svc.publish_stop(pubs, ROBOT, f"no disparity for {300 + 50 * i} ms", 0, None)
    assert len(pubs.sent) == 25 and svc.stops_sent == 25
    warned = lines(logging.WARNING, "stop for robot")
    assert warned == ["stop for robot: no disparity for 300 ms (repeated every 50 ms until "
                      "input resumes)"]
    svc.handle(pubs, ROBOT, _disp_payload(seq=7))
    assert lines(logging.INFO, "resumed") == ["input for robot resumed (seq 7) after 25 stops"]
    svc.handle(pubs, ROBOT, _disp_payload(seq=8))            # not stale: nothing more
    assert len(lines(logging.INFO, "resumed")) == 1
    svc.publish_stop(pubs, ROBOT, "disparity service lost (liveliness)", 8, None)
    svc.publish_stop(pubs, ROBOT, "disparity service lost (liveliness)", 8, None)
    assert len(lines(logging.WARNING, "stop for robot")) == 2    # a new episode


@pytest.mark.slow
def test_decisions_carry_seq_stamp_and_latency(cluster):
    cluster.start_router()
    cluster.start_service("decide")
    out = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    payloads = [_disp_payload(seq=5), _disp_payload(seq=6, value=50, region=(0, 180)),
                _disp_payload(seq=7, value=50)]
    for p in payloads:
        cluster.put(keys.disparity_key(ROBOT), p)
        time.sleep(0.1)
    assert out.wait_for(lambda v: len([d for d in v if not d.stale]) >= 3, 10), cluster.logs()
    got = [d for d in out.values() if not d.stale]
    assert [(d.seq, d.action) for d in got] == [(5, "forward"), (6, "right"), (7, "backward")]
    sent = [msgpack.unpackb(p)["stamp_ns"] for p in payloads]
    assert [d.stamp_ns for d in got] == sent
    assert all(0 < d.latency_ms < 1000 for d in got)
    assert got[1].left_pct == 100.0 and got[1].right_pct == 0.0
    # each map's hand-over from Zenoh's callback to the loop, apart from its compute
    status = cluster.status(ROBOT, "decide")
    assert status["wait_ms"]["n"] == status["compute_ms"]["n"] == 3
    assert 0 <= status["wait_ms"]["p50"] < min(d.latency_ms for d in got)


@pytest.mark.slow
def test_stale_input_means_stop_ten_times_a_second_until_it_resumes(cluster):
    cluster.start_router()
    cluster.start_service("decide", "--stale-ms", "300")
    out = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    feeder = Feeder(cluster, [ROBOT])
    assert out.wait_for(lambda v: len(v) >= 5 and not v[-1].stale, 10), cluster.logs()
    feeder.stop()
    stopped_at = time.monotonic()
    assert out.wait_for(lambda v: v[-1].stale, 3)
    first = next(t for t, _, d in out.items if d.stale and t >= stopped_at)
    assert first - stopped_at < (300 + 200) / 1e3
    time.sleep(1.2)
    stops = [(t, d) for t, _, d in out.items if d.stale and first <= t < first + 1.0]
    assert len(stops) >= 10
    d = stops[-1][1]
    assert d.action == "stop" and d.reason.startswith("no disparity for ")
    assert d.seq == feeder.seq - 1, "the stop names the last input"
    status = cluster.status(ROBOT, "decide")
    assert status["stale"] == [ROBOT] and status["stops_sent"] >= 10
    resumed = time.monotonic()
    cluster.put(keys.disparity_key(ROBOT), _disp_payload(seq=100))
    assert out.wait_for(lambda v: any(not d.stale and d.seq == 100 for d in v), 5)
    time.sleep(0.2)
    late = [t for t, _, d in out.items if d.stale and t > resumed + 0.1]
    assert not late, "no stop right after input resumed"


@pytest.mark.slow
@pytest.mark.parametrize("token_robot", [ROBOT, "*"])   # its own or a many-robot service
def test_disparity_liveliness_loss_means_stop_at_once(cluster, token_robot):
    cluster.start_router()
    cluster.start_service("decide", "--stale-ms", "5000")
    out = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    token = cluster.session.liveliness().declare_token(
        keys.alive_key(token_robot, "disparity"))
    feeder = Feeder(cluster, [ROBOT])
    try:
        assert out.wait_for(lambda v: len(v) >= 3, 10), cluster.logs()
        feeder.stop()
        # the last map decided (and counted as input) first: a map handled after the
        # token's loss is fresh input, rightly answered with a decision, not a stop
        assert out.wait_for(lambda v: v[-1].seq == feeder.seq - 1, 3), cluster.logs()
        time.sleep(0.1)
        lost_at = time.monotonic()
        token.undeclare()
        assert out.wait_for(lambda v: v[-1].stale, 3), cluster.logs()
        first = next(t for t, _, d in out.items if d.stale)
        assert first - lost_at < 0.2, "long before --stale-ms"
        assert out.values()[-1].reason == "disparity service lost (liveliness)"
    finally:
        feeder.stop()


@pytest.mark.slow
def test_many_robots_each_have_their_own_decisions_and_fail_safe(cluster):
    cluster.start_router()
    proc = cluster.start("decide", "--robot", "*", "--stale-ms", "300")
    cluster.wait_alive("*", "decide", proc=proc)
    out = cluster.collect(keys.direction_key("*"), messages.decode_direction)
    feeder = Feeder(cluster, ["r1", "r2"])
    try:
        assert out.wait_for(lambda v: {d.robot for d in v if not d.stale} == {"r1", "r2"}, 10)
        feeder.robots.remove("r2")                 # r2 goes silent, r1 carries on
        silent_at = time.monotonic()
        assert out.wait_for(lambda v: any(d.stale and d.robot == "r2" for d in v), 3)
        time.sleep(0.6)
        after = [(key, d) for t, key, d in out.items if t > silent_at + 0.5]
        assert after
        for key, d in after:
            assert keys.robot_of(key) == d.robot, "each robot on its own key"
        assert all(d.stale for _, d in after if d.robot == "r2")
        assert all(not d.stale for _, d in after if d.robot == "r1")
        assert any(d.robot == "r1" for _, d in after)
        status = cluster.status("r1", "decide")
        assert status["stale"] == ["r2"] and status["robots"] == ["r1", "r2"]
    finally:
        feeder.stop()


@pytest.mark.slow
def test_each_bad_payload_is_rejected_counted_and_the_next_good_one_served(cluster):
    cluster.start_router()
    proc = cluster.start_service("decide", "--max-size", "320x240", "--near-m", "1.0")
    out = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    bad = {
        "not_msgpack": b"\x92\xc1",
        "not_a_map": msgpack.packb("hello"),
        "bad_version": _disp_payload(v=99),
        "missing_field": _disp_payload(),             # no camera: --near-m cannot work
        "bad_field": _disp_payload(max_disparity="64"),
        "size_mismatch": _disp_payload(height=100),
        "too_large": _disp_payload(w=400, h=300),
    }
    for i, payload in enumerate(bad.values()):       # one at a time: none overwritten
        cluster.put(keys.disparity_key(ROBOT), payload)
        cluster.wait_status(ROBOT, "decide", lambda s, n=i: sum(s["rejected"].values()) > n)
    good = _disp_payload(seq=3, value=60, camera=messages.Camera(277.0, 0.12))
    cluster.put(keys.disparity_key(ROBOT), good)
    assert out.wait_for(lambda v: any(not d.stale for d in v), 10), cluster.logs()
    (d,) = [d for d in out.values() if not d.stale]
    assert d.seq == 3 and d.action == "backward"    # 60 px at f B = 33.2 is 0.55 m: near
    status = cluster.status(ROBOT, "decide")
    assert status["rejected"] == {reason: 1 for reason in bad}
    assert status["processed"] == 1 and proc.alive()
    assert status["params"]["near_m"] == 1.0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_exit_cleanly_within_2_s_even_while_waiting_for_the_router(cluster, sig):
    waiting = cluster.start("decide")            # no router yet: it waits inside zenoh.open
    # until it says so (2 s into the open): a fixed sleep could end while a loaded host
    # was still importing decide, before its signal handlers existed
    deadline = time.monotonic() + 30.0
    while "still trying" not in waiting.log() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "still trying" in waiting.log(), waiting.log()
    t0 = time.monotonic()
    waiting.popen.send_signal(sig)
    assert waiting.wait(5) == 0
    assert time.monotonic() - t0 < 2.0
    cluster.start_router()
    running = cluster.start_service("decide")
    t0 = time.monotonic()
    running.popen.send_signal(sig)
    assert running.wait(5) == 0, running.log()
    assert time.monotonic() - t0 < 2.0


# --------------------------------------------------------------------------- old data (issue 12)

def _stamped(stamp_ns: int, seq: int = 1, robot: str = ROBOT) -> bytes:
    d = images.disparity_from_array(np.zeros((240, 320), np.uint8), robot=robot, seq=seq,
                                      stamp_ns=stamp_ns, max_disparity=64)
    return messages.encode_disparity(d)


HOUR_NS = 3600 * 10**9


@pytest.mark.slow
def test_old_or_replayed_maps_never_steer_and_are_counted_by_reason(cluster):
    """Measured before: with the disparity service gone (decide said stop), a map replayed
    onto the bus -- 2 s, 10 s, 18 s, 1 hour old, stamped 0, stamped 1 hour ahead, the same
    seq again and again -- was decided as a fresh direction every time, 10 times a second.
    Now each is refused by its stamp or seq, counted, and the stops go on at >= 10/s; a
    restarted camera (seq 0 again, new stamps) is served at once."""
    cluster.start_router()
    cluster.start_service("decide", "--stale-ms", "500")
    out = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    token = cluster.session.liveliness().declare_token(
        keys.alive_key(ROBOT, "disparity", "test"))
    cluster.put(keys.disparity_key(ROBOT), _stamped(time.time_ns(), seq=100))
    assert out.wait_for(lambda v: any(d.seq == 100 and not d.stale for d in v), 10), \
        cluster.logs()
    token.undeclare()                                      # the disparity service is gone
    assert out.wait_for(lambda v: v[-1].stale, 3), cluster.logs()
    now = time.time_ns
    cases = {
        "stale_stamp": [lambda: now() - 2 * 10**9, lambda: now() - 10 * 10**9,
                        lambda: now() - 18 * 10**9, lambda: now() - HOUR_NS, lambda: 0],
        "future_stamp": [lambda: now() + HOUR_NS, lambda: now() + 2 * 10**9],
    }
    t0 = time.monotonic()
    sent = 0
    for stamps in cases.values():
        for stamp in stamps:
            for _ in range(10):                            # 10 a second, for a second
                cluster.put(keys.disparity_key(ROBOT), _stamped(stamp(), seq=200 + sent))
                sent += 1
                time.sleep(0.1)
    status = cluster.wait_status(ROBOT, "decide", lambda s: sum(
        s["rejected"].get(r, 0) for r in cases) >= sent)
    elapsed = time.monotonic() - t0
    assert status["rejected"] == {"stale_stamp": 50, "future_stamp": 20}, status
    after = [(t, d) for t, _, d in out.items if t >= t0]
    assert after and all(d.stale and d.action == "stop" for _, d in after), \
        "an old map steered"
    assert len(after) >= 10 * elapsed * 0.9, f"{len(after)} stops in {elapsed:.1f} s"
    # the same seq again and again (within the age limit): one decision, then refused
    payload = _stamped(time.time_ns(), seq=300)
    for _ in range(6):
        cluster.put(keys.disparity_key(ROBOT), payload)
        time.sleep(0.03)
    status = cluster.wait_status(ROBOT, "decide", lambda s: s["rejected"].get("old_seq") == 5)
    assert status["rejected"].get("old_seq") == 5, status
    assert sum(1 for d in out.values() if d.seq == 300 and not d.stale) == 1
    # a restarted camera: seq 0, a new stamp: decided
    cluster.put(keys.disparity_key(ROBOT), _stamped(time.time_ns(), seq=0))
    assert out.wait_for(lambda v: any(d.seq == 0 and not d.stale for d in v), 5), \
        cluster.logs()
    print(f"\nold maps: {sent} replayed over {elapsed:.1f} s, all refused "
          f"({status['rejected']}); {len(after)} stops meanwhile")


@pytest.mark.slow
def test_the_real_robot_keeps_its_rate_while_2000_made_up_ids_are_announced(cluster):
    """Measured before: one valid map on each of 2,000 made-up robot ids put decide
    --robot '*' at 100 % CPU sending 20 stops/s to each of them forever; the real robot
    got 0 decisions and the status query went unanswered."""
    cluster.start_router()
    proc = cluster.start("decide", "--robot", "*", "--stale-ms", "300", "--forget-s", "1")
    cluster.wait_alive("*", "decide", proc=proc)
    out = cluster.collect(keys.direction_key("real"), messages.decode_direction)
    feeder = Feeder(cluster, ["real"], hz=20)
    try:
        assert out.wait_for(lambda v: len(v) >= 5, 10), cluster.logs()

        def rate(seconds: float) -> float:
            """Decisions for the real robot per map the feeder sent, over ``seconds``: the
            feeder's own pace on this host at this moment is the baseline."""
            t0, sent0 = time.monotonic(), feeder.seq
            time.sleep(seconds)
            decided = sum(1 for t, _, d in out.items if t0 <= t and not d.stale)
            return decided / max(feeder.seq - sent0, 1)

        before = rate(3)
        flood_at = time.time_ns()
        for i in range(2000):
            cluster.put(keys.disparity_key(f"made-up-{i}"),
                        _stamped(flood_at, robot=f"made-up-{i}"))
        during = rate(3)
        t_ask = time.monotonic()
        status = cluster.status("real", "decide")
        answered_s = time.monotonic() - t_ask
        refused = status["rejected"].get("too_many_robots", 0)
        print(f"\n2000 made-up ids: the real robot got {before:.0%} of its maps decided "
              f"before, {during:.0%} during; status answered in {answered_s * 1e3:.0f} ms; "
              f"{refused} refused (too_many_robots), {len(status['robots'])} robots held")
        assert during >= 0.8 * before and before >= 0.75, (before, during)
        assert len(status["robots"]) <= 64
        assert refused >= 2000 - 63         # all put reliably; at most 63 held beside "real"
        assert all(not d.stale for t, _, d in out.items if t > t_ask - 3)
        # the made-up robots are forgotten after their stops: 0.3 s + 1 s (+ housekeeping)
        status = cluster.wait_status("real", "decide", lambda s: s["robots"] == ["real"], 10)
        assert status["robots"] == ["real"] and status["stale"] == [], status
    finally:
        feeder.stop()


@pytest.mark.slow
def test_another_token_cannot_mask_the_death_of_the_disparity_service(cluster):
    """Measured before: a second process holding stereonav/robot/alive/disparity masked
    the death of the real service (Zenoh merges tokens on one key): the stop came from the
    stale timer. Each instance's token is now its own: the stop comes at once."""
    cluster.start_router()
    cluster.start_service("camera", "--source", "sample", "--loop", "--fps", "10",
                          "--no-wait")
    disparity = cluster.start_service("disparity", timeout=60)
    cluster.start_service("decide", "--stale-ms", "5000", timeout=60)
    masks = [cluster.session.liveliness().declare_token(key) for key in (
        keys.alive_key(ROBOT, "disparity"), keys.alive_key(ROBOT, "disparity", "impostor"))]
    out = cluster.collect(keys.direction_key(ROBOT), messages.decode_direction)
    try:
        assert out.wait_for(lambda v: sum(not d.stale for d in v) >= 3, 60), cluster.logs()
        killed = time.monotonic()
        disparity.kill9()
        assert out.wait_for(lambda v: v[-1].stale, 8), cluster.logs()
        first = next(t for t, _, d in out.items if d.stale and t > killed)
        print(f"\ndisparity killed beside 2 other tokens: stop after {first - killed:.3f} s "
              f"(--stale-ms 5000)")
        assert first - killed < 1.5
        assert next(d.reason for d in out.values() if d.stale) == \
            "disparity service lost (liveliness)"
    finally:
        for token in masks:
            token.undeclare()
