"""``stereonav drive`` as a real process over a router: CmdVel and ROS 2 Twist out, with
rmw_zenoh's key, attachment and liveliness tokens, REP 103 signs, zero on a fail-safe stop
within one period, a last zero on exit, bad input counted, old directions never steer."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import threading
import time
from typing import Any

import pytest
import zenoh

from stereonav.common.ros2 import cdr
from stereonav.common.ros2 import rmw_zenoh as rz
from stereonav.common.wire import keys, messages
from stereonav.common.wire.messages import Direction

ROBOT = "robot"
TWIST_KEY = f"0/cmd_vel/{cdr.TWIST.dds_name}/{cdr.TWIST.type_hash}"


def direction(action: str, angle: float = 0.0, stale: bool = False) -> bytes:
    return messages.encode_direction(Direction(
        robot=ROBOT, seq=1, stamp_ns=time.time_ns(), angle_deg=angle,
        backward=0.9 if action == "backward" else 0.4, action=action, left_pct=0.0,
        center_pct=0.0, right_pct=0.0, latency_ms=1.0, stale=stale,
        reason="no disparity for 500 ms" if stale else ""))


class Decider:
    """Publishes the current decision at 20 Hz, like the decide service: one per map, so
    each with the next seq and a new stamp; a stale stop is repeated as it is (decide's
    fail-safe repeats the last seq and stamp). ``last`` is the last payload sent."""

    def __init__(self, cluster: Any) -> None:
        self.cluster = cluster
        self.payload: bytes | None = None
        self.last: bytes | None = None
        self._seq = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _send(self) -> None:
        with self._lock:
            if self.payload is None:
                return
            out = messages.decode_direction(self.payload)
            if not out.stale:
                self._seq += 1
                out = dataclasses.replace(out, seq=self._seq, stamp_ns=time.time_ns())
            self.last = messages.encode_direction(out)
            self.cluster.put(keys.direction_key(ROBOT), self.last)

    def say(self, payload: bytes) -> float:
        self.payload = payload
        self._send()
        return time.monotonic()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            self._send()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)


class Samples:
    """Every sample on a key expression with its key, payload, attachment, receive time."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.items: list[tuple[float, str, bytes, bytes | None]] = []
        self._cond = threading.Condition()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        with self._cond:
            self.items.append((time.monotonic(), str(sample.key_expr),
                               sample.payload.to_bytes(), att))
            self._cond.notify_all()

    def wait(self, predicate: Any, timeout: float = 20.0, since: float = 0.0) -> list[Any]:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                recent = [i for i in self.items if i[0] >= since]
                if predicate(recent):
                    return recent
                if time.monotonic() > deadline:
                    raise AssertionError(f"condition not met; last samples: {recent[-3:]}")
                self._cond.wait(0.1)

    def close(self) -> None:
        self._sub.undeclare()


def twists(items: list[Any]) -> list[tuple[float, float]]:
    return [cdr.decode_twist(payload)[:2] for _, _, payload, _ in items]


@pytest.mark.parametrize("argv, words", [
    (["--max-linear", "-1"], "--max-linear must be > 0"),
    (["--forward-speed", "0.9"], "--forward-speed must be in 0..--max-linear"),
    (["--ros2", "rmw-zenoh", "--topic", "bad topic"], "bad ROS 2 topic name"),
    (["--domain", "300"], "ROS_DOMAIN_ID"),
    (["--depth", "0"], "depth"),
    (["--ros2", "rmw-zenoh", "--node-name", "9x"], "node name"),
    (["--max-age-ms", "0"], "--max-age-ms must be > 0"),
    (["--max-skew-ms", "-1"], "--max-skew-ms must be >= 0"),
    (["--monitor", "--slow-ratio", "2"], "--slow-ratio must be in 0..1"),
    (["--monitor", "--stop-zone", "0.5", "--slow-zone", "0.2"],
     "--slow-zone must be >= --stop-zone"),
    # the repro: 100 m/s reached the base, then an exception skipped the last zero
    (["--max-linear", "150", "--forward-speed", "120", "--max-accel", "1000"],
     "--max-linear must be at most 10 m/s"),
    (["--max-accel", "1000"], "--max-accel must be at most 50 m/s^2"),
    (["--rate", "1e6"], "--rate must be at most 1000 Hz"),
    (["--monitor", "--mount-y-m", "nan"], "--mount-x-m/--mount-y-m: mount_y_m = nan is outside"),
    (["--monitor", "--focal-px", "277", "--baseline-m", "0.12", "--max-disparity", "0"],
     "--max-disparity must be > 0"),
    (["--monitor", "--focal-px", "nan", "--baseline-m", "0.12", "--max-disparity", "64"],
     "--focal-px must be > 0"),
    (["--monitor", "--focal-px", "554"], "give --focal-px, --baseline-m and --max-disparity"),
])
def test_bad_flags_are_exit_2(argv: list[str], words: str) -> None:
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "drive", *argv],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and words in out.stderr and "Traceback" not in out.stderr


@pytest.mark.slow
def test_drive_publishes_twist_a_ros2_node_accepts(cluster: Any) -> None:
    cluster.start_router()
    s = cluster.session
    ros = Samples(s, "0/cmd_vel/**")
    ours = cluster.collect(keys.cmd_vel_key(ROBOT), messages.decode_cmd_vel)
    proc = cluster.start_service("drive", "--ros2", "rmw-zenoh")
    decider = Decider(cluster)
    try:
        # nothing decided yet: zeros at the rate, stale
        ros.wait(lambda items: len(items) >= 3)
        assert all(t == (0.0, 0.0) for t in twists(ros.items))
        assert ours.wait_for(lambda v: v and v[-1].stale and v[-1].reason == "no direction yet",
                             10)

        # the key, tokens and attachment rmw_zenoh expects
        keys_seen = {k for _, k, _, _ in ros.items}
        assert keys_seen == {TWIST_KEY}
        tokens = {str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/0/**", timeout=3)
                  if r.ok is not None}
        node = [t for t in tokens if t.endswith("/NN/%/%/stereonav_drive")]
        assert len(node) == 1
        zid = node[0].split("/")[2]
        pub_token = (f"@ros2_lv/0/{zid}/0/1/MP/%/%/stereonav_drive/%cmd_vel/"
                     f"{cdr.TWIST.dds_name}/{cdr.TWIST.type_hash}/::,10:,:,:,,")
        assert pub_token in tokens
        atts = [rz.decode_attachment(a) for _, _, _, a in ros.items]
        assert all(fmt == rz.POSITIONAL for _, fmt in atts)
        seqs = [a.sequence_number for a, _ in atts]
        assert seqs[0] >= 1 and seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        assert all(a.gid == rz.gid_of(pub_token) for a, _ in atts)
        stamps = [a.source_timestamp_ns for a, _ in atts]
        assert stamps == sorted(stamps) and abs(stamps[-1] - time.time_ns()) < 10e9

        # REP 103 signs: left turns left (angular > 0), right turns right, backward reverses
        since = decider.say(direction("left", -25.0))
        got = ros.wait(lambda items: any(a > 0.5 for _, a in twists(items)), since=since)
        assert all(lin >= 0.0 and ang >= 0.0 for lin, ang in twists(got))
        assert max(lin for lin, _ in twists(got)) > 0.1
        since = decider.say(direction("right", 25.0))
        ros.wait(lambda items: any(a < -0.5 for _, a in twists(items)), since=since)
        since = decider.say(direction("backward"))
        got = ros.wait(lambda items: any(t == pytest.approx((-0.1, 0.0)) for t in twists(items)),
                       since=since)
        assert min(lin for lin, _ in twists(got)) == pytest.approx(-0.1)   # the reverse limit

        # a fail-safe stop: zero within one output period (at most the command in flight
        # and the one ticked before the stop arrived are not zero), then zeros at 20 Hz
        decider.say(direction("forward"))
        ros.wait(lambda items: any(lin > 0.25 for lin, _ in twists(items)), since=since)
        since = decider.say(direction("stop", stale=True))
        got = ros.wait(lambda items: len(items) >= 10, since=since)
        moving = [t for t in twists(got) if t != (0.0, 0.0)]
        assert len(moving) <= 2 and twists(got)[2:] == [(0.0, 0.0)] * (len(got) - 2)
        rate = (len(got) - 1) / (got[-1][0] - got[0][0])
        assert 10 < rate < 30
        assert ours.wait_for(lambda v: v[-1].stale and v[-1].reason.startswith("decide:"), 5)

        # bad input is counted and the service carries on
        cluster.put(keys.direction_key(ROBOT), b"\xc1garbage")
        cluster.put(keys.direction_key("robot"), messages.encode_direction(Direction(
            robot="other", seq=1, stamp_ns=1, angle_deg=0.0, backward=0.0, action="forward",
            left_pct=0.0, center_pct=0.0, right_pct=0.0, latency_ms=0.0)))
        status = cluster.wait_status(ROBOT, "drive", lambda st: st["rejected"].get(
            "not_msgpack", 0) >= 1 and st["rejected"].get("bad_field", 0) >= 1)
        assert status["rejected"]["not_msgpack"] >= 1, status
        assert status["rejected"]["bad_field"] >= 1, status   # another robot's direction
        assert status["ros2"]["key"] == TWIST_KEY and status["zeros_sent"] >= 10
        n = len(ros.items)
        ros.wait(lambda items: len(items) >= n + 5)
    finally:
        decider.close()

    # exit: one last zero, marked as such
    decider.say(direction("forward"))
    ros.wait(lambda items: any(lin > 0.25 for lin, _ in twists(items[-3:])))
    proc.stop()
    assert proc.popen.returncode == 0, proc.log()
    assert ours.wait_for(lambda v: v[-1].reason == "drive service exiting", 5)
    assert ours.values()[-1].linear_x_mps == 0.0 and ours.values()[-1].stale
    assert twists(ros.items)[-1] == (0.0, 0.0)
    ros.close()


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["bridge", "labelled-stamped"])
def test_bridge_key_and_older_attachment(cluster: Any, mode: str) -> None:
    cluster.start_router()
    s = cluster.session
    if mode == "bridge":
        args = ["--ros2", "bridge", "--namespace", "robot1"]
        samples = Samples(s, "robot1/cmd_vel")
    else:
        args = ["--ros2", "rmw-zenoh", "--attachment", "labelled", "--stamped", "--domain",
                "3", "--topic", "cmd_vel_nav", "--reliability", "best_effort"]
        samples = Samples(s, "3/cmd_vel_nav/**")
    cluster.start_service("drive", *args)
    decider = Decider(cluster)
    try:
        since = decider.say(direction("left", -20.0))
        got = samples.wait(lambda items: len(items) >= 3, since=since)
    finally:
        decider.close()
    _, key, payload, att = got[-1]
    if mode == "bridge":
        assert key == "robot1/cmd_vel" and att is None
        assert cdr.decode_twist(payload)[0] >= 0.0
        assert not {str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/**", timeout=2)
                    if r.ok is not None}
    else:
        assert key == (f"3/cmd_vel_nav/{cdr.TWIST_STAMPED.dds_name}/"
                       f"{cdr.TWIST_STAMPED.type_hash}")
        attachment, fmt = rz.decode_attachment(att)
        assert fmt == rz.LABELLED and attachment.sequence_number >= 1
        linear, angular, stamp = cdr.decode_twist(payload, stamped=True)
        assert linear > 0.0 and angular > 0.0                      # left: REP 103
        assert stamp is not None and abs(stamp - time.time_ns()) < 10e9
        tokens = {str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/3/**", timeout=3)
                  if r.ok is not None}
        assert any(t.endswith(f"/MP/%/%/stereonav_drive/%cmd_vel_nav/"
                              f"{cdr.TWIST_STAMPED.dds_name}/{cdr.TWIST_STAMPED.type_hash}/"
                              "2::,10:,:,:,,") for t in tokens), tokens
    samples.close()


@pytest.mark.slow
def test_pipeline_on_the_sample_drives_right_left_back_then_stops(cluster: Any) -> None:
    """camera (sample) -> disparity -> decide -> drive --ros2 rmw-zenoh: the sample's
    right, left and backward segments come out as Twists in that order, then zeros."""
    cluster.start_router()
    ros = Samples(cluster.session, "0/cmd_vel/**")
    cluster.start_service("disparity")
    cluster.start_service("decide")
    cluster.start_service("drive", "--ros2", "rmw-zenoh")
    camera = cluster.start("camera", "--source", "sample", "--fps", "10", "--robot", ROBOT)
    assert camera.wait(60) == 0, cluster.logs()
    got = ros.wait(lambda items: len(items) > 10 and all(
        t == (0.0, 0.0) for t in twists(items[-10:])) and any(
        lin < 0 for lin, _ in twists(items)), timeout=20)
    ts = twists(got)
    first_right = next(i for i, (_, a) in enumerate(ts) if a < -0.3)
    first_left = next(i for i, (_, a) in enumerate(ts) if a > 0.3)
    first_back = next(i for i, (lin, _) in enumerate(ts) if lin < -0.09)
    assert first_right < first_left < first_back, cluster.logs()
    assert max(lin for lin, _ in ts) == pytest.approx(0.3)
    ros.close()


@pytest.mark.slow
def test_a_replayed_old_direction_gives_zero_not_motion(cluster: Any) -> None:
    """Before, drive judged a direction by its arrival: with decide gone, a direction
    replayed onto the bus (the last one again, 2 s or 1 hour old, stamped 0, stamped ahead)
    kept the robot moving, every replay renewing drive's timeout. Now each is refused by its
    stamp or seq and counted by reason, and the timeout from the last direction taken gives
    zero, at the rate, for as long as the replay goes on."""
    cluster.start_router()
    ours = cluster.collect(keys.cmd_vel_key(ROBOT), messages.decode_cmd_vel)
    cluster.start_service("drive")
    decider = Decider(cluster)
    try:
        decider.say(direction("forward"))
        assert ours.wait_for(lambda v: any(c.linear_x_mps > 0.25 for c in v), 10), \
            cluster.logs()
    finally:
        decider.close()                                    # decide is gone
    t_gone = time.monotonic()
    last = decider.last
    assert last is not None
    base = messages.decode_direction(last)
    moving = Direction(robot=ROBOT, seq=base.seq, stamp_ns=0, angle_deg=0.0, backward=0.4,
                       action="forward", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                       latency_ms=1.0)
    now = time.time_ns
    replays = [lambda: last,                               # the same direction again
               lambda: messages.encode_direction(dataclasses.replace(
                   moving, seq=base.seq + 100, stamp_ns=now() - 2 * 10**9)),
               lambda: messages.encode_direction(dataclasses.replace(
                   moving, seq=base.seq + 200, stamp_ns=now() - 3600 * 10**9)),
               lambda: messages.encode_direction(dataclasses.replace(
                   moving, seq=base.seq + 300, stamp_ns=0)),
               lambda: messages.encode_direction(dataclasses.replace(
                   moving, seq=base.seq + 400, stamp_ns=now() + 2 * 10**9))]
    sent = 0
    while time.monotonic() - t_gone < 3.0:                 # 20 a second for 3 s
        cluster.put(keys.direction_key(ROBOT), replays[sent % len(replays)]())
        sent += 1
        time.sleep(0.05)
    reasons = ("stale_stamp", "future_stamp", "old_seq")
    status = cluster.wait_status(ROBOT, "drive", lambda st: sum(
        st["rejected"].get(r, 0) for r in reasons) >= sent)
    assert sum(status["rejected"].get(r, 0) for r in reasons) == sent, status
    assert all(status["rejected"].get(r, 0) >= 1 for r in reasons), status
    assert status["params"]["max_age_ms"] == 500 and status["params"]["max_skew_ms"] == 250
    # the timeout runs from the last direction taken (before t_gone): 1 s, one period and
    # some slack later every command is zero, for the rest of the replay
    later = [c for t, _, c in ours.items if t >= t_gone + 1.3]
    assert len(later) >= 20, f"{len(later)} commands"
    assert all((c.linear_x_mps, c.angular_z_radps) == (0.0, 0.0) for c in later), \
        "a replayed direction steered"
    assert all(c.stale and "refused:" in c.reason for c in later), later[-1]
    first_zero = next(t for t, _, c in ours.items if t >= t_gone and c.linear_x_mps == 0.0)
    print(f"\nreplayed directions: {sent} over 3 s, all refused "
          f"({ {r: status['rejected'].get(r, 0) for r in reasons} }); zero "
          f"{(first_zero - t_gone) * 1e3:.0f} ms after decide went, {len(later)} zeros after")


def test_an_exception_in_the_output_loop_still_ends_on_zero() -> None:
    """Whatever ends the loop, the base's last command is zero: here the 6th put raises
    (as a lost session or a bad command would) after the robot was driving forward."""
    from unittest import mock

    from stereonav.services.drive import DriveService, build_parser, velocity_params

    args = build_parser().parse_args(["--max-accel", "50", "--rate", "100"])
    sent: list[messages.CmdVel] = []

    def put(payload: bytes) -> None:
        sent.append(messages.decode_cmd_vel(payload))
        if len(sent) == 6:
            raise RuntimeError("session closed")

    session = mock.MagicMock()
    session.info.zid.return_value = "abc123"
    session.declare_publisher.return_value.put.side_effect = put
    service = DriveService(session, ROBOT, velocity_params(args), args, threading.Event())
    service.loop.on_direction(messages.decode_direction(direction("forward")),
                              time.monotonic(), time.time_ns())
    with pytest.raises(RuntimeError, match="session closed"):
        service.run()
    assert max(c.linear_x_mps for c in sent[:6]) > 0.0       # it was driving
    assert len(sent) == 7
    assert sent[-1].linear_x_mps == 0.0 and sent[-1].angular_z_radps == 0.0 and sent[-1].stale


def test_the_scan_mount_flags_reach_the_monitor() -> None:
    from stereonav.services import drive

    args = drive.build_parser().parse_args(["--monitor", "--mount-x-m", "0.1",
                                            "--mount-y-m", "0.06"])
    assert drive.scan_mount(args) == (0.1, 0.06)
    only_x = drive.build_parser().parse_args(["--monitor", "--mount-x-m", "0.1"])
    assert drive.scan_mount(only_x) == (0.1, 0.0)
    # without either flag each scan's camera block places it
    assert drive.scan_mount(drive.build_parser().parse_args([])) is None


def test_the_monitors_rig_flags_set_where_the_stereo_sees_free() -> None:
    from stereonav.services.drive import build_parser, monitor_params

    # without the flags: the simulator's rig, for scans that carry none of their own
    default = monitor_params(build_parser().parse_args(["--monitor"]))
    assert default is not None and (default.focal_px, default.min_free_m) == (277.0, 0.55)
    # a 640 px rig (focal 554) with a 0.12 m baseline and 128 disparities
    wide = monitor_params(build_parser().parse_args(
        ["--monitor", "--focal-px", "554", "--baseline-m", "0.12", "--max-disparity", "128"]))
    assert wide is not None and (wide.focal_px, wide.max_disparity_px) == (554.0, 128.0)
    assert wide.min_free_m == pytest.approx(0.55)
