"""``stereonav status``: rows merged from liveliness + status queryables, on a real bus."""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest
import zenoh

from stereonav.common.bus.status import declare_alive, declare_status
from stereonav.common.logic.counters import Counters
from stereonav.common.wire import keys
from stereonav.tools.inspect import status
from tests.support import free_port


def test_rows_merge_tokens_and_statuses() -> None:
    rows = status.rows_from(
        ["stereonav/r1/alive/camera", "stereonav/r1/alive/decide", "stereonav/r2/alive/camera",
         "not/ours/at/all"],
        [("stereonav/r1/status/camera", {"service": "camera", "robot": "r1", "received": 0,
                                         "processed": 100, "dropped": 0, "rejected": {},
                                         "fps": 29.94, "last_error": ""}),
         ("stereonav/r1/status/disparity", {"service": "disparity", "robot": "r1",
                                            "received": 50, "processed": 40, "dropped": 10,
                                            "rejected": {"bad_version": 2, "too_large": 5},
                                            "fps": 12.0, "last_error": "payload too big"}),
         ("stereonav/r2/status/decide", None)],
    )
    assert [(r.robot, r.service, r.alive, r.answered) for r in rows] == [
        ("r1", "camera", True, True), ("r1", "decide", True, False),
        ("r1", "disparity", False, True), ("r2", "camera", True, False),
        ("r2", "decide", False, True)]
    disp = rows[2]
    assert (disp.received, disp.processed, disp.dropped, disp.rejected, disp.top_reason,
            disp.fps) == (50, 40, 10, 7, "too_large", 12.0)
    assert "not a JSON object" in rows[4].last_error
    table = status.format_table(rows).splitlines()
    assert table[0].split()[:4] == ["ROBOT", "SERVICE", "ALIVE", "RECEIVED"]
    assert table[3].split()[:9] == ["r1", "disparity", "no", "50", "40", "10", "7",
                                    "too_large", "12.0"]
    assert "(no status reply)" in table[2]
    assert table[3].split()[9:] == ["-", "payload", "too", "big"]


def test_safety_interventions_are_shown_per_row() -> None:
    rows = status.rows_from(
        ["stereonav/r1/alive/decide", "stereonav/r1/alive/drive"],
        [("stereonav/r1/status/decide", {"service": "decide", "robot": "r1", "stops_sent": 12,
                                         "blind_stops": {"r1": 3, "r2": 40}}),
         ("stereonav/r1/status/drive", {"service": "drive", "robot": "r1",
                                        "monitor": {"stop": 4, "slow": 20, "no_scan": 0}}),
         ("stereonav/r2/status/drive", {"service": "drive", "robot": "r2", "monitor": None,
                                        "stops_sent": True})])
    assert [r.safety for r in rows] == ["blind 3 stale 12", "monitor slow 20 stop 4", ""]
    table = status.format_table(rows).splitlines()
    assert table[0].split()[-3:] == ["SAFETY", "LAST", "ERROR"]
    assert "blind 3 stale 12" in table[1] and "monitor slow 20 stop 4" in table[2]


def test_two_processes_serving_one_robot_are_two_rows() -> None:
    def decide(host: str, pid: int, processed: int) -> tuple[str, dict[str, object]]:
        return ("stereonav/r1/status/decide", {"service": "decide", "robot": "r1",
                                               "host": host, "pid": pid,
                                               "processed": processed, "rejected": {}})

    rows = status.rows_from(
        ["stereonav/r1/alive/decide", "stereonav/r1/alive/camera"],
        [decide("laptop", 4242, 7), decide("robot", 17, 90),
         ("stereonav/r1/status/camera", {"service": "camera", "robot": "r1", "host": "robot",
                                         "pid": 12, "processed": 100})])
    assert [(r.service, r.host, r.pid, r.processed, r.alive) for r in rows] == [
        ("camera", "robot", 12, 100, True), ("decide", "laptop", 4242, 7, True),
        ("decide", "robot", 17, 90, True)]
    table = status.format_table(rows).splitlines()
    assert [line.split()[1] for line in table[1:]] == [
        "camera", "decide@laptop:4242", "decide@robot:17"]


def test_bad_options_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert status.main(["--robot", "bad/robot"]) == 2
    assert "--robot" in capsys.readouterr().err
    assert status.main(["--timeout", "0"]) == 2
    assert "--timeout" in capsys.readouterr().err


@pytest.fixture
def router() -> Iterator[int]:
    port = free_port()
    conf = zenoh.Config.from_json5(json.dumps({
        "mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "scouting": {"multicast": {"enabled": False}, "delay": 0}}))
    with zenoh.open(conf):
        yield port


def _client(port: int) -> zenoh.Config:
    return zenoh.Config.from_json5(json.dumps({
        "mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "scouting": {"multicast": {"enabled": False}}}))


@pytest.mark.slow
def test_status_lists_live_services_and_counters(router: int,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    with zenoh.open(_client(router)) as session:
        entities = []
        for robot, service, processed in (("r1", "camera", 30), ("r1", "disparity", 20),
                                          ("r2", "camera", 7)):
            counters = Counters(service, robot)
            for _ in range(processed):
                counters.on_received(robot)
                counters.on_processed()
            counters.on_dropped(3)
            counters.on_rejected("bad_version", "v=9 is not supported")
            counters.on_rejected("bad_version", "v=9 is not supported")
            counters.on_rejected("not_msgpack", "garbage")
            entities.append(declare_status(session, keys.status_key(robot, service),
                                               counters, {"max_disparity": 64}))
            entities.append(declare_alive(session, robot, service))
        # a token without a status queryable (a service still starting, or a foreign one)
        entities.append(session.liveliness().declare_token("stereonav/r1/alive/decide"))

        endpoint = f"tcp/127.0.0.1:{router}"
        assert status.main(["--connect", endpoint, "--json", "--timeout", "3"]) == 0
        rows = json.loads(capsys.readouterr().out)
        assert [(r["robot"], r["service"], r["alive"], r["answered"]) for r in rows] == [
            ("r1", "camera", True, True), ("r1", "decide", True, False),
            ("r1", "disparity", True, True), ("r2", "camera", True, True)]
        cam = rows[0]
        assert (cam["received"], cam["processed"], cam["dropped"], cam["rejected"],
                cam["top_reason"], cam["last_error"]) == (30, 30, 3, 3, "bad_version", "garbage")
        assert cam["status"]["params"] == {"max_disparity": 64}

        assert status.main(["--connect", endpoint, "--robot", "r2"]) == 0
        lines = capsys.readouterr().out.splitlines()
        assert len(lines) == 2 and lines[1].split()[:8] == [
            "r2", "camera", "yes", "7", "7", "3", "3", "bad_version"]

        assert status.main(["--connect", endpoint, "--robot", "r9", "--timeout", "1"]) == 1
        assert "no stereonav service answered" in capsys.readouterr().err
        for entity in entities:
            entity.undeclare()


@pytest.mark.slow
def test_status_without_a_router_fails_in_time(capsys: pytest.CaptureFixture[str]) -> None:
    import time

    start = time.monotonic()
    port = free_port()
    code = status.main(["--connect", f"tcp/127.0.0.1:{port}", "--timeout", "1"])
    assert code == 1 and time.monotonic() - start < 4
    # the endpoint and the likely cause, not Zenoh's raw "Unable to connect ... Timeout!"
    assert capsys.readouterr().err == (
        f"stereonav status: cannot reach the router at tcp/127.0.0.1:{port}: nothing listens "
        f"on 127.0.0.1:{port} (is `stereonav router` running there, on that port?)\n")


def test_without_flags_it_asks_the_local_router_and_says_so(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """`stereonav status` alone looks at tcp/127.0.0.1:7447 (here a free port, as tests use
    no fixed one) and, with no router there, says where it looked and how to point it."""
    from stereonav.common.bus import config

    port = free_port()
    monkeypatch.setattr(config, "DEFAULT_ROUTER", f"tcp/127.0.0.1:{port}")
    assert status.main(["--timeout", "1"]) == 1
    assert capsys.readouterr().err == (
        f"stereonav status: cannot reach the router at tcp/127.0.0.1:{port}: nothing listens "
        f"on 127.0.0.1:{port} (is `stereonav router` running there, on that port?) "
        f"(tcp/127.0.0.1:{port} is where the tools look by default; for a router elsewhere "
        "pass --connect tcp/HOST:7447, or --mode peer to find the services by multicast "
        "scouting)\n")


def test_without_flags_it_finds_the_local_router(
        router: int, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from stereonav.common.bus import config

    monkeypatch.setattr(config, "DEFAULT_ROUTER", f"tcp/127.0.0.1:{router}")
    with zenoh.open(_client(router)) as session:
        token = declare_alive(session, "r1", "camera")
        assert status.main(["--timeout", "2"]) == 0
        token.undeclare()
    assert capsys.readouterr().out.splitlines()[1].split()[:3] == ["r1", "camera", "yes"]


def test_a_silent_robot_is_told_with_the_live_ones(router: int,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    endpoint = f"tcp/127.0.0.1:{router}"
    with zenoh.open(_client(router)) as session:
        tokens = [declare_alive(session, "robot", "camera"),
                  declare_alive(session, "robot", "decide"),
                  declare_alive(session, "r2", "drive")]
        assert status.main(["--connect", endpoint, "--robot", "robto", "--timeout", "1"]) == 1
        for token in tokens:
            token.undeclare()
    assert capsys.readouterr().err == (
        f"stereonav status: no stereonav service answered for robot 'robto' (mode=client "
        f"connect=['{endpoint}']); live robots here: r2 (drive), robot (camera, decide)\n")
    with zenoh.open(_client(router)):
        assert status.main(["--connect", endpoint, "--robot", "robto", "--timeout", "1"]) == 1
    assert capsys.readouterr().err.endswith(
        "; no robot is live here (no stereonav service has a liveliness token)\n")
