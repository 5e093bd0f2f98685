"""``stereonav echo``: one line (or one JSON object) per decision."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest
import zenoh

from stereonav.common.wire import keys, messages
from stereonav.tools.inspect import echo


def _direction(seq: int, stale: bool = False) -> messages.Direction:
    if stale:
        return messages.Direction("r1", seq, 10**18, 0.0, 0.0, "stop", 0.0, 0.0, 0.0, 612.0,
                                  stale=True, reason="no disparity for 612 ms")
    return messages.Direction("r1", seq, 10**18, -17.1, 0.5, "left", 8.75, 89.62, 44.53, 12.5)


def test_line_format():
    assert echo.format_line(_direction(7)) == (
        "r1                7 left      -17.1 deg back 0.50    12.5 ms")
    assert echo.format_line(_direction(8, stale=True)).endswith(
        "STALE no disparity for 612 ms")
    blind = messages.Direction("r1", 9, 10**18, 0.0, 0.0, "stop", 0.0, 0.0, 0.0, 20.0,
                               reason="blind: a window has 0.0 % textured pixels (< 10 %)")
    assert echo.format_line(blind).endswith(
        "stop       +0.0 deg back 0.00    20.0 ms  blind: a window has 0.0 % textured "
        "pixels (< 10 %)")


def test_cmd_vel_line_format_keeps_rep_103_signs():
    left = messages.CmdVel("r1", 12, 10**18, 0.3, 0.5)
    assert echo.format_cmd_vel(left) == "r1               12 linear  +0.30 m/s angular  +0.50 rad/s"
    stop = messages.CmdVel("r1", 13, 10**18, 0.0, 0.0, stale=True, reason="no direction yet")
    assert echo.format_cmd_vel(stop).endswith("+0.00 rad/s  STALE no direction yet")


def test_json_format_is_the_wire_map():
    obj = json.loads(echo.format_json(_direction(7)))
    assert obj["seq"] == 7 and obj["action"] == "left" and obj["inputs"]["center_pct"] == 89.62


def _scan(seq: int) -> messages.Scan:
    import numpy as np

    ranges = np.array([np.inf, 2.5, 1.25, np.nan], np.float32)   # right to left
    return messages.Scan("r1", seq, 10**18, -0.3, 0.2, 0.2, 3.0, ranges)


def test_scan_and_odom_lines():
    line = echo.format_scan_line(_scan(4))
    assert line.startswith("r1                4 scan    4 rays")
    assert "nearest  1.25 m at   +5.7 deg" in line            # ray 2: -0.3 + 0.4 rad
    assert "free  25.0 %" in line and "unknown  25.0 %" in line
    odom = messages.Odometry("r1", 9, 10**18, 1.5, -0.25, 0.5, 0.3, -0.1, "drive")
    assert echo.format_odom_line(odom) == (
        "r1                9 odom x   +1.500 m  y   -0.250 m  yaw   +28.6 deg  "
        "v +0.30 m/s  w -0.10 rad/s  drive")
    assert json.loads(echo.format_json(_scan(4)))["ranges_m_len"] == 16


def test_bad_flags_are_exit_2():
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "echo", "--count", "0"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--count must be >= 1" in out.stderr


@pytest.mark.slow
def test_echo_prints_each_decision_and_exits_after_count(cluster):
    cluster.start_router()
    proc = cluster.start("echo", "--robot", "*", "--json", "--count", "3")
    time.sleep(1.5)   # its subscription is in place (it has no liveliness token)
    for seq in range(5):
        cluster.put(keys.direction_key("r1"), messages.encode_direction(
            _direction(seq, stale=seq == 1)))
        cluster.put(keys.direction_key("r1"), b"not a direction")
        time.sleep(0.05)
    assert proc.wait(20) == 0, proc.log()
    lines = [ln for ln in proc.log().splitlines() if ln.startswith("{")]
    assert [json.loads(ln)["seq"] for ln in lines] == [0, 1, 2]
    assert json.loads(lines[1])["stale"] is True
    assert "bad direction" in proc.log()


@pytest.mark.slow
def test_echo_cmd_vel_prints_drives_commands(cluster):
    cluster.start_router()
    cluster.start_service("drive")             # no direction yet: zeros, marked stale
    proc = cluster.start("echo", "--cmd-vel", "--count", "3")
    assert proc.wait(30) == 0, cluster.logs()
    lines = [ln for ln in proc.log().splitlines() if ln.startswith("robot")]
    assert len(lines) == 3, proc.log()
    assert all("linear  +0.00 m/s angular  +0.00 rad/s  STALE" in ln for ln in lines), lines


def test_a_silent_robot_is_told_with_the_live_ones(capsys, monkeypatch):
    """`echo --robot robto` (a typo) says which robots are live instead of only "no
    decision"; without --connect it looks at the local router."""
    from stereonav.common.bus import config
    from stereonav.common.bus.status import declare_alive
    from tests.support import free_port

    port = free_port()
    monkeypatch.setattr(config, "DEFAULT_ROUTER", f"tcp/127.0.0.1:{port}")
    router = zenoh.Config.from_json5(json.dumps({
        "mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "scouting": {"multicast": {"enabled": False}}}))
    with zenoh.open(router) as session:
        token = declare_alive(session, "robot", "decide")
        assert echo.main(["--robot", "robto", "--timeout", "1"]) == 1
        token.undeclare()
    assert capsys.readouterr().err == (
        "stereonav echo: no decision for robot 'robto' within 1 s; live robots here: "
        "robot (decide)\n")


def test_echo_prints_scans(cluster):
    cluster.start_router()
    proc = cluster.start("echo", "--robot", "r1", "--topic", "scan", "--count", "2")
    deadline = time.monotonic() + 30
    seq = 0
    while proc.alive() and time.monotonic() < deadline:   # until its subscription is up
        cluster.put(keys.scan_key("r1"), messages.encode_scan(_scan(seq)))
        seq += 1
        time.sleep(0.2)
    assert proc.wait(20) == 0, proc.log()
    lines = [ln for ln in proc.log().splitlines() if " scan " in ln]
    assert len(lines) == 2 and "nearest  1.25 m" in lines[0]


@pytest.mark.slow
def test_echo_timeout_without_decisions_is_exit_1(cluster):
    cluster.start_router()
    proc = cluster.start("echo", "--timeout", "0.5")
    assert proc.wait(20) == 1
    assert "no decision for robot 'robot' within 0.5 s; no robot is live here" in proc.log()


@pytest.mark.slow
def test_echo_without_a_router_says_it_waits_and_why() -> None:
    """It used to wait in silence (the services logged "waiting for the router")."""
    from tests.support import free_port

    port = free_port()
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "echo", "--connect",
                          f"tcp/127.0.0.1:{port}", "--timeout", "4"],
                         capture_output=True, text=True, timeout=60)
    cause = (f"the router at tcp/127.0.0.1:{port}: nothing listens on 127.0.0.1:{port} (is "
             "`stereonav router` running there, on that port?)")
    assert out.returncode == 1
    lines = out.stderr.splitlines()
    assert lines[0].endswith(f"WARNING stereonav.common.bus.session: echo: waiting for "
                             f"{cause}; still trying"), out.stderr
    assert lines[-1] == f"stereonav echo: cannot reach {cause} (gave up after 4 s)"
