"""The shared Zenoh flags and the config they make (common/bus/config.py)."""

from __future__ import annotations

import argparse
import json
import re
import threading
import time

import pytest
import zenoh

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_endpoint,
    check_robot,
    short_error,
    tool_config,
    zenoh_config,
)
from stereonav.common.bus.errors import BusError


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


def test_a_loopback_only_router_does_no_multicast_scouting(tmp_path):
    conf = _conf("--listen", "tcp/127.0.0.1:7447", "--listen", "tcp/[::1]:7447", mode="router")
    assert _get(conf, "scouting/multicast/enabled") is False
    for listen in ("tcp/0.0.0.0:7447", "tcp/192.168.1.2:7447"):
        conf = _conf("--listen", "tcp/127.0.0.1:7448", "--listen", listen, mode="router")
        assert _get(conf, "scouting/multicast/enabled") is None    # zenoh's default (on)
    path = tmp_path / "r.json5"
    path.write_text('{ scouting: { multicast: { enabled: true } } }')
    conf = _conf("--config", str(path), "--listen", "tcp/127.0.0.1:7447", mode="router")
    assert _get(conf, "scouting/multicast/enabled") is True        # the file's choice stands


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


def test_missing_certificate_file_is_an_error_naming_it(tmp_path):
    ca, cert = tmp_path / "ca.pem", tmp_path / "camera.pem"
    ca.write_text("x")
    path = tmp_path / "camera.json5"
    path.write_text(json.dumps({"mode": "client", "transport": {"link": {"tls": {
        "root_ca_certificate": str(ca), "connect_certificate": str(cert),
        "connect_private_key": str(tmp_path / "camera.key")}}}}))
    with pytest.raises(BusError) as err:
        _conf("--config", str(path))
    assert str(err.value) == (
        f"--config {path}: no such file {cert} (transport/link/tls/connect_certificate): "
        "copy the files `stereonav certs` made there, or fix the path")
    assert err.value.exit_code == 2
    cert.write_text("x")
    (tmp_path / "camera.key").write_text("x")
    assert _get(_conf("--config", str(path)), "mode") == "client"


def test_robot_flag_is_validated():
    assert check_robot("r-1") == "r-1"
    assert check_robot("robot") == "robot"
    with pytest.raises(BusError, match="bad robot id"):
        check_robot("*")
    assert check_robot("*", allow_wildcard=True) == "*"
    with pytest.raises(BusError):
        check_robot("a/b", allow_wildcard=True)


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


def test_a_tool_told_nothing_is_a_client_of_the_local_router_that_gives_up():
    conf, hint = tool_config(wait_s=2.5)
    assert _get(conf, "mode") == "client"
    assert _get(conf, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    assert _get(conf, "connect/timeout_ms") == 2500
    assert _get(conf, "connect/exit_on_failure") is True
    assert _get(conf, "scouting/multicast/enabled") is False
    assert hint == (" (tcp/127.0.0.1:7447 is where the tools look by default; for a router "
                    "elsewhere pass --connect tcp/HOST:7447, or --mode peer to find the "
                    "services by multicast scouting)")


@pytest.mark.parametrize("argv", [["--connect", "tcp/10.0.0.2:7447"], ["--mode", "peer"],
                                  ["--listen", "tcp/127.0.0.1:0"]])
def test_a_tool_told_where_goes_there_and_waits_as_before(argv: list[str]) -> None:
    a = _args(*argv)
    conf, hint = tool_config(a.mode, a.connect, a.listen, a.config)
    assert hint == ""
    assert conf.get_json("connect/endpoints") == _conf(*argv).get_json("connect/endpoints")
    assert _get(conf, "connect/timeout_ms") == -1


def test_a_session_takes_in_16_mib_at_most_unless_told_more(tmp_path):
    from stereonav.common.bus.config import DEFAULT_MAX_MESSAGE_BYTES

    assert DEFAULT_MAX_MESSAGE_BYTES == 16 * 1024 * 1024
    assert _get(zenoh.Config(), "transport/link/rx/max_message_size") == 1 << 30   # zenoh's
    for conf in (_conf(), _conf("--connect", "tcp/127.0.0.1:7447"),
                 _conf("--listen", "tcp/127.0.0.1:7447", mode="router"), tool_config()[0]):
        assert _get(conf, "transport/link/rx/max_message_size") == DEFAULT_MAX_MESSAGE_BYTES
    big = zenoh_config("peer", max_message_bytes=100_728_832)    # disparity --max-size 4096x4096
    assert _get(big, "transport/link/rx/max_message_size") == 100_728_832
    path = tmp_path / "z.json5"
    path.write_text("{ transport: { link: { rx: { max_message_size: 4096 } } } }")
    assert _get(_conf("--config", str(path)), "transport/link/rx/max_message_size") == 4096


def test_a_message_above_the_limit_never_reaches_the_subscriber(two_peers):
    a, b = two_peers                     # b is configured by zenoh_config: 16 MiB at most
    got: list[int] = []
    arrived = threading.Event()

    def on(sample: zenoh.Sample) -> None:
        got.append(len(sample.payload.to_bytes()))
        arrived.set()

    with b.declare_subscriber("t/big", on):
        deadline = time.monotonic() + 20.0   # until the subscription has reached a
        while not arrived.is_set() and time.monotonic() < deadline:
            a.put("t/big", bytes(17 * 1024 * 1024))
            a.put("t/big", bytes(1024 * 1024))
            arrived.wait(0.5)
        time.sleep(0.5)
    assert got and set(got) == {1024 * 1024}


def test_zenoh_log_to_stderr_leaves_stdout_to_the_data(tmp_path):
    """What Zenoh's threads write to descriptor 1 goes to stderr; print() still to stdout."""
    import subprocess
    import sys

    code = ("import os; from stereonav.common.bus.config import zenoh_log_to_stderr; "
            "zenoh_log_to_stderr(); zenoh_log_to_stderr(); "
            "os.write(1, b'zenoh line\\n'); print('{\"data\": 1}')")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60, check=True)
    assert done.stdout == '{"data": 1}\n'
    assert done.stderr == "zenoh line\n"
