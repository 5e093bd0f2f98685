"""Zenoh helpers (common/bus/): flags -> config, counters, status, freshest subscription."""

from __future__ import annotations

import argparse
import json
import logging
import os
import re
import signal
import socket
import threading
import time

import pytest
import zenoh

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_endpoint,
    check_robot,
    short_error,
    zenoh_config,
)
from stereonav.common.bus.errors import BusError
from stereonav.common.bus.session import (
    open_session,
    run_session,
    undeclare_all,
    wait_for_subscriber,
)
from stereonav.common.bus.shell import FreshestSubscriber, Publishers, ServiceShell
from stereonav.common.bus.status import declare_alive, declare_status, query_status, wait_alive
from stereonav.common.logic.counters import Counters
from stereonav.common.logic.stats import RateLimitedLog
from stereonav.common.wire import keys
from tests.support import free_port


def _args(*argv: str, wildcard: bool = False) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser, allow_wildcard_robot=wildcard)
    return parser.parse_args(list(argv))


def _conf(*argv: str, mode: str | None = None) -> zenoh.Config:
    """The config the shared flags ``argv`` make (as every main does)."""
    a = _args(*argv)
    return zenoh_config(mode or a.mode, a.connect, a.listen, a.config)


def _get(conf: zenoh.Config, key: str):
    return json.loads(conf.get_json(key))


# --------------------------------------------------------------------------- config

def test_connect_means_client_without_multicast_and_fast_retry():
    conf = _conf("--connect", "tcp/127.0.0.1:7447")
    assert _get(conf, "mode") == "client"
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert _get(conf, "scouting/multicast/enabled") is False
    assert _get(conf, "connect/timeout_ms") == -1
    assert _get(conf, "connect/exit_on_failure") is False
    retry = _get(conf, "connect/retry")
    assert retry["period_max_ms"] <= 250 and retry["period_init_ms"] <= 100


def test_lease_defaults_to_one_second_unless_the_file_sets_it(tmp_path):
    for argv in ((), ("--connect", "tcp/127.0.0.1:7447")):
        conf = _conf(*argv)
        assert _get(conf, "transport/link/tx/lease") == 1000
        assert _get(conf, "transport/link/tx/keep_alive") == 4
    assert _get(_conf("--listen", "tcp/127.0.0.1:7447", mode="router"),
                "transport/link/tx/lease") == 1000
    assert _get(zenoh.Config(), "transport/link/tx/lease") == 10000   # zenoh's own default
    path = tmp_path / "z.json5"
    path.write_text("{ transport: { link: { tx: { lease: 3000, keep_alive: 3 } } } }")
    conf = _conf("--config", str(path))
    assert _get(conf, "transport/link/tx/lease") == 3000
    assert _get(conf, "transport/link/tx/keep_alive") == 3


def test_no_connect_is_a_peer_with_zenoh_discovery():
    conf = _conf()
    assert _get(conf, "mode") == "peer"
    assert _get(conf, "scouting/multicast/enabled") is None  # zenoh's default (on)


def test_peer_on_loopback_listens_on_loopback_only():
    conf = _conf("--mode", "peer", "--connect", "tcp/127.0.0.1:7447")
    assert _get(conf, "mode") == "peer"
    assert _get(conf, "listen/endpoints") == ["tcp/127.0.0.1:0"]
    conf = _conf("--mode", "peer", "--connect", "tcp/127.0.0.1:7447",
                                  "--listen", "tcp/127.0.0.1:9000")
    assert _get(conf, "listen/endpoints") == ["tcp/127.0.0.1:9000"]


def test_router_mode_is_forced_by_the_caller():
    conf = _conf("--listen", "tcp/127.0.0.1:7447", mode="router")
    assert _get(conf, "mode") == "router"
    assert _get(conf, "listen/endpoints") == ["tcp/127.0.0.1:7447"]


def test_config_file_is_read_and_the_flags_override_it(tmp_path):
    path = tmp_path / "z.json5"
    path.write_text("""{
      // a JSON5 comment
      mode: "peer",
      connect: { endpoints: ["tcp/127.0.0.1:1111"], retry: { period_init_ms: 1000,
                 period_max_ms: 4000, period_increase_factor: 2 } },
      scouting: { multicast: { enabled: true } },
    }""")
    conf = _conf("--config", str(path))
    assert _get(conf, "mode") == "peer"                         # the file's mode stands
    assert _get(conf, "connect/retry")["period_max_ms"] == 4000  # the file's choice stands
    assert _get(conf, "scouting/multicast/enabled") is True
    conf = _conf("--config", str(path), "--mode", "client",
                                  "--connect", "tcp/127.0.0.1:2222")
    assert _get(conf, "mode") == "client"
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:2222"]


def test_bad_config_and_endpoints_are_clear_errors(tmp_path):
    with pytest.raises(BusError, match="no such file"):
        _conf("--config", str(tmp_path / "missing.json5"))
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(BusError, match="not a usable zenoh config"):
        _conf("--config", str(bad))
    with pytest.raises(BusError,
                       match="bad endpoint 'nonsense': expected PROTO/ADDRESS") as err:
        _conf("--connect", "nonsense")
    assert " at /" not in str(err.value)          # no Rust source location


def test_robot_flag_is_validated():
    assert check_robot("r-1") == "r-1"
    assert check_robot("robot") == "robot"
    with pytest.raises(BusError, match="bad robot id"):
        check_robot("*")
    assert check_robot("*", allow_wildcard=True) == "*"
    with pytest.raises(BusError):
        check_robot("a/b", allow_wildcard=True)


# --------------------------------------------------------------------------- counters

def test_counters_status_fields():
    c = Counters("disparity", "r1")
    c.on_received("r1")
    c.on_received("r2")
    c.on_dropped()
    c.on_rejected("not_msgpack", "payload is not msgpack")
    c.on_rejected("not_msgpack", "payload is not msgpack again")
    for _ in range(3):
        c.on_processed()
        time.sleep(0.01)
    s = c.status({"max_disparity": 64}, {"extra": 1})
    assert s["service"] == "disparity" and s["robot"] == "r1" and s["pid"] == os.getpid()
    assert s["host"] == socket.gethostname()
    assert (s["received"], s["processed"], s["dropped"]) == (2, 3, 1)
    assert s["rejected"] == {"not_msgpack": 2}
    assert s["last_error"] == "payload is not msgpack again"
    assert s["robots"] == ["r1", "r2"] and s["params"] == {"max_disparity": 64}
    assert s["fps"] > 10 and s["uptime_s"] >= 0 and s["extra"] == 1
    json.dumps(s)


class FakePublisher:
    def __init__(self, key: str) -> None:
        self.key_expr = key
        self.matching_status = type("Status", (), {"matching": False})()


def test_wait_for_subscriber_until_one_matches_or_timeout_or_stop():
    pubs = [FakePublisher("stereonav/r/pair"), FakePublisher("stereonav/r/direction")]
    stop = threading.Event()
    t = time.monotonic()
    assert wait_for_subscriber(pubs, stop, timeout=0.1) is False
    assert 0.1 <= time.monotonic() - t < 1.0
    threading.Timer(0.05, lambda: setattr(pubs[1].matching_status, "matching", True)).start()
    assert wait_for_subscriber(pubs, stop, timeout=5) is True
    pubs[1].matching_status.matching = False
    threading.Timer(0.05, stop.set).start()
    t = time.monotonic()
    assert wait_for_subscriber(pubs, stop) is False    # no timeout: until stopped
    assert time.monotonic() - t < 1.0


def test_open_session_gives_up_after_timeout_without_a_router():
    conf = _conf("--connect", f"tcp/127.0.0.1:{free_port()}")
    t0 = time.monotonic()
    assert open_session(conf, threading.Event(), timeout=0.3) is None
    assert time.monotonic() - t0 < 2


# --------------------------------------------------------------------------- live sessions

@pytest.fixture
def two_peers():
    port = free_port()
    a = zenoh.Config()
    a.insert_json5("mode", '"peer"')
    a.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    a.insert_json5("scouting/multicast/enabled", "false")
    b = _conf("--mode", "peer", "--connect", f"tcp/127.0.0.1:{port}")
    with zenoh.open(a) as sa, zenoh.open(b) as sb:
        time.sleep(0.3)
        yield sa, sb


@pytest.mark.slow
def test_freshest_subscriber_keeps_only_the_newest_per_robot(two_peers):
    sa, sb = two_peers
    counters = Counters("t", "*")
    sub = FreshestSubscriber(sa, keys.pair_key("*"), counters)
    try:
        time.sleep(0.3)
        for i in range(20):
            sb.put(keys.pair_key("r1"), f"r1-{i}".encode())
        sb.put(keys.pair_key("r2"), b"r2-0")
        deadline = time.monotonic() + 3
        while counters.received < 21 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert counters.received == 21
        assert counters.dropped == 19
        got = [sub.take(0.5) for _ in range(2)]
        assert [(r, p) for r, (p, _) in got] == [("r1", b"r1-19"), ("r2", b"r2-0")]
        assert sub.take(0.05) is None
        assert counters.status()["robots"] == ["r1", "r2"]
    finally:
        sub.close()


@pytest.mark.slow
def test_status_queryable_and_liveliness(two_peers):
    sa, sb = two_peers
    counters = Counters("decide", "r1")
    counters.on_rejected("bad_version", "v=2")
    q = declare_status(sa, keys.status_key("r1", "decide"), counters, {"stale_ms": 500},
                           extra=lambda: {"stale": ["r1"]})
    token = declare_alive(sa, "r1", "decide")
    try:
        time.sleep(0.3)
        (status,) = query_status(sb, "*", "*")
        assert status["service"] == "decide" and status["rejected"] == {"bad_version": 1}
        assert status["params"] == {"stale_ms": 500} and status["stale"] == ["r1"]
        assert wait_alive(sb, [keys.alive_key("r1", "decide")], timeout=3) == set()
        assert wait_alive(sb, [keys.alive_key("r1", "camera")], timeout=0.2) == {
            keys.alive_key("r1", "camera")}
    finally:
        undeclare_all(token, q)


@pytest.mark.slow
def test_publishers_declare_one_per_key(two_peers):
    sa, sb = two_peers
    got: list[str] = []
    sub = sa.declare_subscriber("stereonav/*/direction", lambda s: got.append(str(s.key_expr)))
    pubs = Publishers(sb, zenoh.Encoding("application/msgpack"), limit=2)
    try:
        time.sleep(0.3)
        for robot in ("a", "b", "c", "a"):
            pubs.put(keys.direction_key(robot), b"x")
        deadline = time.monotonic() + 2
        while len(got) < 4 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got == [keys.direction_key(r) for r in ("a", "b", "c", "a")]
        assert len(pubs._pubs) == 2
    finally:
        pubs.close()
        sub.undeclare()


@pytest.mark.slow
def test_service_shell_serves_the_freshest_and_is_alive_only_while_ready(two_peers):
    sa, sb = two_peers
    counters = Counters("disparity", "r1")
    got: list[tuple[str, bytes]] = []
    out = sb.declare_subscriber("stereonav/*/disparity",
                                lambda s: got.append((str(s.key_expr), s.payload.to_bytes())))
    stop = threading.Event()
    ticks: list[int] = []
    shell = ServiceShell(sa, "disparity", "r1", in_key=keys.pair_key,
                             out_key=keys.disparity_key,
                             encoding=zenoh.Encoding("application/msgpack"),
                             counters=counters, params={"p": 1})
    try:
        assert wait_alive(sb, [keys.alive_key("r1", "disparity")], timeout=0.3)
        shell.ready()
        assert wait_alive(sb, [keys.alive_key("r1", "disparity")], timeout=3) == set()

        def handle(robot: str, payload: bytes, recv_ns: int) -> None:
            assert recv_ns > 0
            shell.publish(robot, b"out:" + payload)

        loop = threading.Thread(target=shell.loop, args=(stop, handle),
                                kwargs={"tick": lambda: ticks.append(1), "timeout": 0.02})
        loop.start()
        sb.put(keys.pair_key("r1"), b"p0")
        deadline = time.monotonic() + 3
        while not got and time.monotonic() < deadline:
            time.sleep(0.01)
        assert got == [(keys.disparity_key("r1"), b"out:p0")]
        (status,) = query_status(sb, "r1", "disparity")
        assert status["received"] == 1 and status["params"] == {"p": 1}
        stop.set()
        loop.join(2)
        assert not loop.is_alive() and len(ticks) >= 2
    finally:
        stop.set()
        shell.close()
        out.undeclare()
    # The undeclarations reach the other peer asynchronously: wait for them to land.
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and not (
            wait_alive(sb, [keys.alive_key("r1", "disparity")], timeout=0)
            and query_status(sb, "r1", "disparity", timeout=0.3) == []):
        time.sleep(0.05)
    assert wait_alive(sb, [keys.alive_key("r1", "disparity")], timeout=0)
    assert query_status(sb, "r1", "disparity", timeout=0.3) == []


def test_run_session_runs_the_body_and_returns_its_code():
    old = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{free_port()}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    calls: list[str] = []
    try:
        def body(session: zenoh.Session, stop: threading.Event) -> int:
            calls.append(f"body {type(session).__name__} {stop.is_set()}")
            return 3

        assert run_session(conf, body, what="t",
                               before_open=lambda: calls.append("before")) == 3
        assert calls == ["before", "body Session False"]
        assert run_session(conf, lambda s, e: None, what="t") == 0
        stopped = threading.Event()
        stopped.set()                               # a signal came before the session
        assert run_session(conf, body, what="t", stop=stopped) == 0
        assert len(calls) == 2
        busy = _conf("--connect", f"tcp/127.0.0.1:{free_port()}")
        assert run_session(busy, body, what="t", timeout=0.3) == 0   # no router
        with socket.socket() as taken:                # a port already in use
            taken.bind(("127.0.0.1", 0))
            taken.listen()
            port = taken.getsockname()[1]
            bad = _conf("--listen", f"tcp/127.0.0.1:{port}", mode="router")
            bad.insert_json5("scouting/multicast/enabled", "false")
            with pytest.raises(BusError, match="cannot open a zenoh session") as err:
                run_session(bad, body, what="t")
            assert "Address already in use" in str(err.value)
            assert str(err.value).count("[") == str(err.value).count("]")
        assert len(calls) == 2
    finally:
        signal.signal(signal.SIGTERM, old[0])
        signal.signal(signal.SIGINT, old[1])


def test_reject_counts_by_reason_and_logs_one_line_a_second(caplog):
    from stereonav.common.wire.messages import MessageError

    counters = Counters("decide", "r1")
    limiter = RateLimitedLog(logging.getLogger("t.reject"), period_s=60)
    caplog.set_level(logging.WARNING, logger="t.reject")
    for _ in range(3):
        counters.reject(MessageError("bad_version", "v=2"), "disparity",
                        keys.disparity_key("r1"), limiter)
    assert counters.rejected == {"bad_version": 3} and counters.last_error == "v=2 [bad_version]"
    assert [r.getMessage() for r in caplog.records] == [
        "rejected disparity on stereonav/r1/disparity: v=2 [bad_version]"]


@pytest.mark.parametrize("endpoint", [
    "tcp/127.0.0.1:7447", "tcp/0.0.0.0:0", "udp/localhost:65535", "tcp/[::1]:7447",
    "tls/robot.local:7447#iface=eth0", "tcp/127.0.0.1:7447?prio=1-7", "quic/[fe80::1%eth0]:1",
    "unixsock-stream//tmp/zenoh.sock", "ws/127.0.0.1:8080",
])
def test_good_endpoints_pass(endpoint: str) -> None:
    assert check_endpoint(endpoint) == endpoint
    conf = _conf("--connect", endpoint)
    assert _get(conf, "connect/endpoints") == [endpoint]


@pytest.mark.parametrize("endpoint, why", [
    ("tcp/127.0.0.1:notaport", "port must be a number 0..65535"),
    ("tcp/127.0.0.1:65536", "port must be a number 0..65535"),
    ("tcp/127.0.0.1:-1", "port must be a number 0..65535"),
    ("tcp/127.0.0.1", "expected HOST:PORT"),
    ("tcp/:7447", "expected HOST:PORT"),
    ("tcp/::1:7447", "IPv6 addresses go in brackets"),
    ("tcp/[::g]:7447", "bad IPv6 address"),
    ("127.0.0.1:7447", "expected PROTO/ADDRESS"),
    ("tpc/127.0.0.1:7447", "unknown protocol 'tpc'"),
    ("tcp/", "no address"),
])
def test_bad_endpoints_are_bus_errors(endpoint: str, why: str) -> None:
    with pytest.raises(BusError, match=f"^bad endpoint '{re.escape(endpoint)}': "
                                           f".*{re.escape(why)}"):
        check_endpoint(endpoint)
    for flag in ("--connect", "--listen"):
        with pytest.raises(BusError, match=re.escape(why)):
            _conf(flag, "tcp/127.0.0.1:7447", flag, endpoint)


def test_short_error_drops_locations_and_leaves_brackets_balanced() -> None:
    raw = ("Can not create a new TCP listener bound to tcp/127.0.0.1:45163: [127.0.0.1:45163:"
           " Address already in use (os error 98) at /root/.cargo/git/zenoh-link-commons/src/"
           "tcp.rs:61.] at /root/.cargo/git/zenoh-link-tcp/src/unicast.rs:338.")
    assert short_error(RuntimeError(raw)) == (
        "Can not create a new TCP listener bound to tcp/127.0.0.1:45163: 127.0.0.1:45163:"
        " Address already in use (os error 98)")
    assert short_error(RuntimeError("a [b] c at /x.rs:1")) == "a [b] c"
