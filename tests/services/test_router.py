"""``stereonav router``, and how fast services find it (common/bus.py defaults)."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import pytest

from services import router

pytestmark = pytest.mark.slow


def test_router_prints_its_endpoint_and_stops_on_sigterm(cluster):
    proc = cluster.start_router()
    assert f"listening on {cluster.endpoint}" in proc.log()
    t0 = time.monotonic()
    assert proc.stop(timeout=5) == 0
    assert time.monotonic() - t0 < 2.0


def test_bad_listen_endpoint_is_a_usage_error():
    out = subprocess.run([sys.executable, "-m", "tools.cli", "router", "--listen", "bogus"],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    assert "Endpoints must be of the form" in out.stderr and "Traceback" not in out.stderr


def test_port_in_use_is_a_clear_failure(cluster):
    cluster.start_router()
    out = subprocess.run([sys.executable, "-m", "tools.cli", "router", "--listen",
                          cluster.endpoint], capture_output=True, text=True, timeout=30)
    assert out.returncode == 1
    assert "cannot open a zenoh session" in out.stderr and "Traceback" not in out.stderr


def _listening_at(port: int, timeout: float = 20.0) -> float:
    """The moment a TCP connect to the port first succeeds (the router listens)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as sock:
            sock.settimeout(0.2)
            if sock.connect_ex(("127.0.0.1", port)) == 0:
                return time.monotonic()
        time.sleep(0.005)
    raise AssertionError("router never listened")


def _wait_alive(cluster, service: str, timeout: float) -> float:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if f"stereonav/robot/alive/{service}" in cluster.alive("robot", service):
            return time.monotonic()
        time.sleep(0.02)
    raise AssertionError(f"{service} did not connect:\n{cluster.logs()}")


def test_service_started_before_the_router_connects_fast_and_after_a_restart(cluster):
    decide = cluster.start("decide", "--robot", "robot")
    time.sleep(2.0)                      # it is up and waiting for the router
    assert decide.alive()
    first = cluster.start("router", "--listen", cluster.endpoint, connect=False)
    up = _listening_at(cluster.port)
    seen = _wait_alive(cluster, "decide", 10)
    print(f"connected {seen - up:.3f} s after the router listened")
    assert seen - up < 0.5, "connected within 0.5 s of the router listening"

    assert first.stop() == 0
    time.sleep(0.5)                      # every session has noticed the router is gone
    second = cluster.start("router", "--listen", cluster.endpoint, connect=False)
    up = _listening_at(cluster.port)
    seen = _wait_alive(cluster, "decide", 10)
    print(f"reconnected {seen - up:.3f} s after the router restarted")
    assert seen - up < 0.5 + 0.25, "reconnected after the router restart"
    assert decide.alive() and second.alive()


def test_parser_defaults():
    args = router.build_parser().parse_args([])
    assert args.listen == [] and args.connect == []
    assert router.DEFAULT_LISTEN == "tcp/0.0.0.0:7447"
