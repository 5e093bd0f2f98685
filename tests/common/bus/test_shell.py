"""The Zenoh shell of a pipeline service: freshest subscriber, publishers, token."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh

from stereonav.common.bus.shell import FreshestSubscriber, Publishers, ServiceShell
from stereonav.common.bus.status import query_status, wait_alive
from stereonav.common.logic.counters import Counters
from stereonav.common.wire import keys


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
