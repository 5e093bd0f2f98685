"""``stereonav router``, and how fast services find it (common/bus/ defaults)."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from stereonav.services import router
from tests.support import free_port

pytestmark = pytest.mark.slow


def test_router_prints_its_endpoint_and_stops_on_sigterm(cluster):
    proc = cluster.start_router()
    assert f"listening on {cluster.endpoint}" in proc.log()
    t0 = time.monotonic()
    assert proc.stop(timeout=5) == 0
    assert time.monotonic() - t0 < 2.0


def test_bad_listen_endpoint_is_a_usage_error():
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "router", "--listen",
                          "bogus"],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    assert "bad endpoint 'bogus': expected PROTO/ADDRESS" in out.stderr
    assert "Traceback" not in out.stderr


def test_port_in_use_is_a_clear_failure(cluster):
    cluster.start_router()
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "router", "--listen",
                          cluster.endpoint], capture_output=True, text=True, timeout=30)
    assert out.returncode == 1
    assert "cannot open a zenoh session" in out.stderr and "Traceback" not in out.stderr
    assert "Address already in use" in out.stderr
    assert out.stderr.count("[") == out.stderr.count("]")    # no bracket left open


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


def _router_args(*argv: str):
    return router.build_parser().parse_args(list(argv))


def test_scouting_delay_is_zero_unless_the_config_sets_it(tmp_path):
    conf = router.router_config(_router_args("--listen", "tcp/127.0.0.1:7447"))
    assert json.loads(conf.get_json("scouting/delay")) == 0
    path = tmp_path / "r.json5"
    path.write_text('{ mode: "router", scouting: { delay: 300 } }')
    conf = router.router_config(_router_args("--config", str(path)))
    assert json.loads(conf.get_json("scouting/delay")) == 300


def test_router_session_opens_without_the_500_ms_scouting_wait():
    conf = router.router_config(_router_args("--listen", f"tcp/127.0.0.1:{free_port()}"))
    t0 = time.monotonic()
    with zenoh.open(conf):
        opened = time.monotonic() - t0
    # zenoh's default scouting/delay makes zenoh.open of a router take >= 0.5 s
    assert opened < 0.45


def test_configured_endpoints_list_or_per_mode_map():
    conf = zenoh.Config()
    assert router.configured_endpoints(conf) == ["tcp/[::]:7447"]      # zenoh's default
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:1", "udp/127.0.0.1:2"]')
    assert router.configured_endpoints(conf) == ["tcp/127.0.0.1:1", "udp/127.0.0.1:2"]


def test_router_with_a_config_file_prints_the_files_endpoints(tmp_path, cluster):
    path = tmp_path / "router.json5"
    path.write_text('{ mode: "router", listen: { endpoints: [' + json.dumps(cluster.endpoint)
                    + '] }, scouting: { multicast: { enabled: false } } }')
    proc = cluster.start("router", "--config", str(path), connect=False)
    deadline = time.monotonic() + 20
    while "listening on" not in proc.log():
        assert proc.alive() and time.monotonic() < deadline, proc.log()
        time.sleep(0.02)
    time.sleep(0.1)
    assert [line for line in proc.log().splitlines() if line.startswith("listening on")] == [
        f"listening on {cluster.endpoint}"]
    # and it is a working router: the test session connects through it
    assert cluster.alive() == set()
    assert proc.stop() == 0


def _udp_sockets(pid: int) -> list[str]:
    """``ADDRESS:PORT`` (hex, as /proc/net/udp* shows them) of every UDP socket of ``pid``."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = []
    for table in ("udp", "udp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                found.append(fields[1])
    return found


@pytest.mark.skipif(not Path("/proc/self/net/udp").exists(), reason="needs Linux /proc")
def test_a_loopback_router_opens_no_udp_socket_for_scouting(cluster):
    """Zenoh's multicast scouting binds UDP on 0.0.0.0 and joins 224.0.0.224 on the
    machine's interfaces: a router told to listen on 127.0.0.1 only must do neither."""
    proc = cluster.start_router()
    assert f"listening on {cluster.endpoint}" in proc.log()
    assert _udp_sockets(proc.pid) == []
    # the check sees UDP sockets where there are some (ours, on loopback)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        assert f"0100007F:{port:04X}" in _udp_sockets(os.getpid())
