"""Opening sessions that signals can interrupt (common/bus/session.py)."""

from __future__ import annotations

import json
import signal
import socket
import threading
import time

import pytest
import zenoh

from stereonav.common.bus.config import (
    zenoh_config,
)
from stereonav.common.bus.errors import BusError
from stereonav.common.bus.session import (
    open_session,
    run_session,
    wait_for_subscriber,
)
from tests.support import free_port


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
    conf = zenoh_config(connect=[f"tcp/127.0.0.1:{free_port()}"])
    t0 = time.monotonic()
    assert open_session(conf, threading.Event(), timeout=0.3) is None
    assert time.monotonic() - t0 < 2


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
        busy = zenoh_config(connect=[f"tcp/127.0.0.1:{free_port()}"])
        assert run_session(busy, body, what="t", timeout=0.3) == 0   # no router
        with socket.socket() as taken:                # a port already in use
            taken.bind(("127.0.0.1", 0))
            taken.listen()
            port = taken.getsockname()[1]
            bad = zenoh_config("router", listen=[f"tcp/127.0.0.1:{port}"])
            bad.insert_json5("scouting/multicast/enabled", "false")
            with pytest.raises(BusError, match="cannot open a zenoh session") as err:
                run_session(bad, body, what="t")
            assert "Address already in use" in str(err.value)
            assert str(err.value).count("[") == str(err.value).count("]")
        assert len(calls) == 2
    finally:
        signal.signal(signal.SIGTERM, old[0])
        signal.signal(signal.SIGINT, old[1])


def test_the_router_problem_names_the_endpoint_and_the_likely_cause():
    from stereonav.common.bus.session import endpoint_problem, router_problem

    port = free_port()
    assert endpoint_problem(f"tcp/127.0.0.1:{port}") == (
        f"the router at tcp/127.0.0.1:{port}: nothing listens on 127.0.0.1:{port} (is "
        "`stereonav router` running there, on that port?)")
    with socket.socket() as other:                 # some other program on the port
        other.bind(("127.0.0.1", 0))
        other.listen()
        busy = other.getsockname()[1]
        assert endpoint_problem(f"tcp/127.0.0.1:{busy}") == (
            f"the router at tcp/127.0.0.1:{busy}: 127.0.0.1:{busy} accepts connections but "
            "no Zenoh session opened (another program on that port, or a router still "
            "starting)")
    assert router_problem(zenoh_config()) == (
        "the router: none found by scouting on this network (pass --connect tcp/ROBOT:7447)")
    both = zenoh_config(connect=[f"tcp/127.0.0.1:{port}", f"tcp/[::1]:{port}"])
    assert router_problem(both).count("; the router at ") == 1
