"""The shipped deployment files: every Zenoh config loads and works, the systemd units are
valid and say what docs/deploy.md promises, deploy/tls/ is what ``stereonav certs`` makes."""

from __future__ import annotations

import configparser
import json
import shutil
import subprocess
import time
from pathlib import Path

import pytest
import zenoh

from stereonav.common.wire import messages
from tests.support import free_port

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
CONFIGS = sorted(DEPLOY.rglob("*.json5"))
PLAIN = sorted((DEPLOY / "zenoh").glob("*.json5"))
UNITS = sorted((DEPLOY / "systemd").glob("*.service"))


def _mode(conf: zenoh.Config) -> str:
    return str(json.loads(conf.get_json("mode")))


def test_there_is_something_to_test() -> None:
    assert {p.name for p in PLAIN} == {"router.json5", "router-local.json5", "robot.json5",
                                       "laptop.json5", "ros2-robot.json5"}
    assert {p.name for p in (DEPLOY / "tls").glob("*.json5")} == {
        "router.json5", "camera.json5", "disparity.json5", "decide.json5", "drive.json5",
        "laptop.json5"}
    assert {p.name for p in UNITS} == {f"stereonav-{s}.service" for s in
                                       ("router", "camera", "disparity", "decide", "drive")}


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: str(p.relative_to(DEPLOY)))
def test_every_config_loads(path: Path) -> None:
    conf = zenoh.Config.from_file(str(path))
    assert _mode(conf) in ("router", "client")
    # the fault-tolerance settings docs/deploy.md documents
    assert json.loads(conf.get_json("transport/link/tx/lease")) == 1000
    assert json.loads(conf.get_json("transport/link/tx/keep_alive")) == 4
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    # a 400 MB pair took disparity to 572 MB and the router to 505 MB under Zenoh's 1 GiB:
    # 16 MiB, and the largest pair the services accept by default still fits
    size = json.loads(conf.get_json("transport/link/rx/max_message_size"))
    assert size == 16 << 20 and size > messages.pair_payload_limit(
        messages.DEFAULT_MAX_WIDTH, messages.DEFAULT_MAX_HEIGHT)
    if _mode(conf) == "client":
        assert json.loads(conf.get_json("connect/timeout_ms")) == -1
        assert json.loads(conf.get_json("connect/exit_on_failure")) is False
        retry = json.loads(conf.get_json("connect/retry"))
        assert retry["period_max_ms"] <= 250
    else:
        assert json.loads(conf.get_json("scouting/delay")) == 0


def _on_port(conf: zenoh.Config, key: str, port: int, protocol: str = "tcp") -> zenoh.Config:
    conf.insert_json5(key, json.dumps([f"{protocol}/127.0.0.1:{port}"]))
    return conf


@pytest.mark.slow
@pytest.mark.parametrize("router", ["router.json5", "router-local.json5"])
def test_plain_router_and_clients_work_together(router: str) -> None:
    port = free_port()
    conf = _on_port(zenoh.Config.from_file(str(DEPLOY / "zenoh" / router)), "listen/endpoints",
                    port)
    with zenoh.open(conf):
        got: list[bytes] = []
        robot = _on_port(zenoh.Config.from_file(str(DEPLOY / "zenoh" / "robot.json5")),
                         "connect/endpoints", port)
        laptop = _on_port(zenoh.Config.from_file(str(DEPLOY / "zenoh" / "laptop.json5")),
                          "connect/endpoints", port)
        with zenoh.open(robot) as camera, zenoh.open(laptop) as decide:
            sub = decide.declare_subscriber("stereonav/*/pair",
                                            lambda s: got.append(s.payload.to_bytes()))
            deadline = time.monotonic() + 5
            while not got and time.monotonic() < deadline:
                camera.put("stereonav/robot/pair", b"hello")
                time.sleep(0.1)
            sub.undeclare()
        assert got and got[0] == b"hello"


def test_shipped_tls_configs_are_what_certs_writes() -> None:
    from stereonav.common.security.certs import shipped_configs

    for name, text in shipped_configs().items():
        shipped = (DEPLOY / "tls" / f"{name}.json5").read_text()
        assert shipped == text, (
            f"deploy/tls/{name}.json5 is out of date: python -c \"from "
            f"stereonav.common.security.certs import "
            f"write_shipped_configs; write_shipped_configs('deploy/tls')\"")


@pytest.mark.slow
def test_shipped_tls_configs_work_with_generated_certificates(tmp_path: Path) -> None:
    from stereonav.tools import cli

    certs = tmp_path / "certs"
    assert cli.main(["certs", str(certs)]) == 0
    port = free_port()

    def load(name: str) -> zenoh.Config:
        text = (DEPLOY / "tls" / f"{name}.json5").read_text()
        assert "/etc/stereonav/certs/" in text
        path = tmp_path / f"{name}.json5"
        path.write_text(text.replace("/etc/stereonav/certs/", f"{certs}/"))
        conf = zenoh.Config.from_file(str(path))
        if name == "router":
            return _on_port(conf, "listen/endpoints", port, "tls")
        return _on_port(conf, "connect/endpoints", port, "tls")

    with zenoh.open(load("router")):
        for name in ("camera", "disparity", "decide", "drive", "laptop"):
            with zenoh.open(load(name)) as session:
                assert len(session.info.routers_zid()) == 1, name


def _unit(path: Path) -> configparser.ConfigParser:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read(path)
    return parser


@pytest.mark.parametrize("path", UNITS, ids=lambda p: p.name)
def test_units_restart_on_failure_after_the_router(path: Path) -> None:
    unit = _unit(path)
    service = unit["Service"]
    assert service["Restart"] == "on-failure"
    assert service["RestartSec"] == "1"
    assert service["EnvironmentFile"] == "/etc/stereonav/stereonav.env"
    name = path.stem.removeprefix("stereonav-")
    exec_start = service["ExecStart"].split()
    assert exec_start[:2] == ["/opt/stereonav/venv/bin/stereonav", name]
    variable = f"STEREONAV_{name.upper()}_CONFIG"
    assert "--config" in exec_start and f"${{{variable}}}" in exec_start
    env = (DEPLOY / "systemd" / "stereonav.env").read_text()
    assert f"\n{variable}=" in env
    if name != "router":
        assert "stereonav-router.service" in unit["Unit"]["After"].split()
        assert "${STEREONAV_ROBOT}" in exec_start


def test_units_pass_systemd_analyze(tmp_path: Path) -> None:
    analyze = shutil.which("systemd-analyze")
    if analyze is None:
        pytest.skip("systemd-analyze not installed")
    env = tmp_path / "stereonav.env"
    shutil.copy(DEPLOY / "systemd" / "stereonav.env", env)
    stereonav = shutil.which("stereonav") or "/bin/true"
    units = []
    for path in [*UNITS, DEPLOY / "systemd" / "stereonav.target"]:
        text = path.read_text().replace("/opt/stereonav/venv/bin/stereonav", stereonav)
        text = text.replace("/etc/stereonav/stereonav.env", str(env))
        (tmp_path / path.name).write_text(text)
        units.append(str(tmp_path / path.name))
    result = subprocess.run([analyze, "verify", "--man=no", *units], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0 and not result.stderr.strip(), result.stderr


@pytest.mark.slow
def test_ros2_robot_client_meets_rmw_zenoh_peers() -> None:
    """ros2-robot.json5 and a session configured like rmw_zenoh's default (a peer of the
    router with gossip, listening on loopback) exchange data and liveliness both ways."""
    port = free_port()
    router = _on_port(zenoh.Config.from_file(str(DEPLOY / "zenoh" / "router.json5")),
                      "listen/endpoints", port)
    ros_node = zenoh.Config()
    ros_node.insert_json5("mode", '"peer"')
    ros_node.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    ros_node.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    ros_node.insert_json5("scouting/multicast/enabled", "false")
    ros_node.insert_json5("scouting/gossip/enabled", "true")
    ours = _on_port(zenoh.Config.from_file(str(DEPLOY / "zenoh" / "ros2-robot.json5")),
                    "connect/endpoints", port)
    with zenoh.open(router), zenoh.open(ros_node) as node, zenoh.open(ours) as drive:
        got: list[bytes] = []
        sub = node.declare_subscriber("0/cmd_vel/**", lambda s: got.append(s.payload.to_bytes()))
        token = drive.liveliness().declare_token("@ros2_lv/0/1f/0/0/NN/%/%/stereonav_drive")
        deadline = time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            drive.put("0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_x", b"twist")
            time.sleep(0.1)
        seen = {str(r.ok.key_expr) for r in node.liveliness().get("@ros2_lv/0/**", timeout=2)
                if r.ok is not None}
        sub.undeclare()
        token.undeclare()
    assert got and got[0] == b"twist"
    assert seen == {"@ros2_lv/0/1f/0/0/NN/%/%/stereonav_drive"}


@pytest.mark.slow
def test_the_shipped_configs_refuse_a_message_beyond_16_mib() -> None:
    """With Zenoh's 1 GiB default a 400 MB pair reached disparity (572 MB) through the
    router (505 MB). With the shipped configs a 20 MiB message does not arrive; a pair at
    the services' default limit does, and so do the messages after it."""
    port = free_port()
    conf = _on_port(zenoh.Config.from_file(str(DEPLOY / "zenoh" / "router.json5")),
                    "listen/endpoints", port)
    with zenoh.open(conf):
        got: list[int] = []
        robot = _on_port(zenoh.Config.from_file(str(DEPLOY / "zenoh" / "robot.json5")),
                         "connect/endpoints", port)
        laptop = _on_port(zenoh.Config.from_file(str(DEPLOY / "zenoh" / "laptop.json5")),
                          "connect/endpoints", port)
        with zenoh.open(laptop) as decide:
            sub = decide.declare_subscriber("stereonav/*/pair",
                                            lambda s: got.append(len(s.payload)))
            time.sleep(0.5)
            with zenoh.open(robot) as camera:
                time.sleep(0.5)
                camera.put("stereonav/r/pair", bytes(20 << 20),
                           congestion_control=zenoh.CongestionControl.BLOCK)
                time.sleep(1.0)
                largest = messages.pair_payload_limit(messages.DEFAULT_MAX_WIDTH,
                                                      messages.DEFAULT_MAX_HEIGHT)
                deadline = time.monotonic() + 10
                while largest not in got and time.monotonic() < deadline:
                    camera.put("stereonav/r/pair", bytes(largest),
                               congestion_control=zenoh.CongestionControl.BLOCK)
                    time.sleep(0.5)
            sub.undeclare()
    assert largest in got and (20 << 20) not in got, got
