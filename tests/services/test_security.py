"""TLS, mutual TLS and access control, with certificates made by ``stereonav certs``.

A router session opened from the generated ``router.json5`` (its listen endpoint moved to a
free loopback port) and client sessions opened from the generated ``<service>.json5``:
who can connect, and who can publish where.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from stereonav.common.security import certs
from stereonav.tools import cli
from tests.support import free_port

pytestmark = pytest.mark.slow

IDENTITIES = ("camera", "disparity", "decide", "drive", "laptop")

#: who may publish on which topic of a robot, as docs/services.md says (written out here,
#: not taken from certs.PUBLISHERS, the table under test): each topic by its one service
PUBLISHERS = {"pair": "camera", "disparity": "disparity", "direction": "decide",
              "cmd_vel": "drive"}


def test_the_router_guards_exactly_these_topics() -> None:
    """A topic certs starts guarding (or stops guarding) is added to the table above, so
    the tests below try it from every identity."""
    assert certs.PUBLISHERS == PUBLISHERS


def _certs(out: Path, *extra: str) -> Path:
    assert cli.main(["certs", str(out), "--hosts", "localhost,127.0.0.1", *extra]) == 0
    return out


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = _certs(tmp_path_factory.mktemp("pki") / "certs")
    # an identity unknown to the router's access control, signed by the same CA
    assert cli.main(["certs", str(out), "--services", "intruder", "--ca-dir", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def other_pki(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _certs(tmp_path_factory.mktemp("other") / "certs")


@pytest.fixture(scope="module")
def router(pki: Path) -> Iterator[int]:
    port = free_port()
    conf = zenoh.Config.from_file(str(pki / "router.json5"))
    conf.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    with zenoh.open(conf):
        yield port


def client_conf(pki: Path, name: str, port: int, *, wait: bool = False,
                protocol: str = "tls") -> zenoh.Config:
    """The generated config of ``name``, pointed at the test router. Without ``wait`` the
    session fails at once if the router refuses it (instead of retrying forever)."""
    conf = zenoh.Config.from_file(str(pki / f"{name}.json5"))
    conf.insert_json5("connect/endpoints", json.dumps([f"{protocol}/127.0.0.1:{port}"]))
    if not wait:
        conf.insert_json5("connect/timeout_ms", "0")
        conf.insert_json5("connect/exit_on_failure", "true")
    return conf


def assert_refused(conf: zenoh.Config) -> None:
    start = time.monotonic()
    with pytest.raises(zenoh.ZError, match="Unable to connect"):
        with zenoh.open(conf):
            pass
    assert time.monotonic() - start < 5


def test_the_generated_identities_connect(pki: Path, router: int) -> None:
    for name in IDENTITIES:
        with zenoh.open(client_conf(pki, name, router)) as session:
            assert len(session.info.routers_zid()) == 1, name


def test_client_without_the_ca_is_refused(pki: Path, router: int) -> None:
    conf = client_conf(pki, "decide", router)
    conf.insert_json5("transport/link/tls/root_ca_certificate", "null")
    assert_refused(conf)


def test_client_without_a_certificate_is_refused(pki: Path, router: int) -> None:
    conf = client_conf(pki, "decide", router)
    conf.insert_json5("transport/link/tls/enable_mtls", "false")
    conf.insert_json5("transport/link/tls/connect_certificate", "null")
    conf.insert_json5("transport/link/tls/connect_private_key", "null")
    assert_refused(conf)


def test_certificate_from_another_ca_is_refused(pki: Path, other_pki: Path,
                                                router: int) -> None:
    # it even trusts our router (our CA as root): only the router's check can refuse it
    conf = client_conf(other_pki, "decide", router)
    conf.insert_json5("transport/link/tls/root_ca_certificate",
                      json.dumps(str(pki / "ca.pem")))
    assert_refused(conf)
    # and a router of another CA is not trusted by our client
    assert_refused(client_conf(other_pki, "decide", router))


def test_plain_tcp_to_the_tls_port_is_refused(router: int) -> None:
    conf = zenoh.Config.from_json5(json.dumps({
        "mode": "client",
        "connect": {"endpoints": [f"tcp/127.0.0.1:{router}"], "timeout_ms": 0,
                    "exit_on_failure": True},
        "scouting": {"multicast": {"enabled": False}},
    }))
    assert_refused(conf)


def test_plain_tcp_to_the_tls_router_says_so(router: int,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    where = f"127.0.0.1:{router}"
    assert cli.main(["status", "--connect", f"tcp/{where}", "--timeout", "1"]) == 1
    assert capsys.readouterr().err == (
        f"stereonav status: cannot reach the router at tcp/{where}: a TLS router listens on "
        f"{where}; connect with tls/{where} and your identity's config (--config "
        "DIR/<name>.json5 of stereonav certs)\n")


def test_tls_to_a_plain_router_and_a_refused_certificate_say_so(pki: Path, other_pki: Path,
                                                               router: int) -> None:
    from stereonav.common.bus.session import endpoint_problem, router_problem

    port = free_port()
    plain = zenoh.Config.from_json5(json.dumps({
        "mode": "router", "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
        "scouting": {"multicast": {"enabled": False}}}))
    with zenoh.open(plain):
        assert endpoint_problem(f"tls/127.0.0.1:{port}") == (
            f"the router at tls/127.0.0.1:{port}: 127.0.0.1:{port} does not speak TLS (a "
            f"plain router? connect with tcp/127.0.0.1:{port})")
    # a certificate of another CA, at the TLS router
    assert router_problem(client_conf(other_pki, "decide", router)) == (
        f"the router at tls/127.0.0.1:{router}: the TLS session was refused (the router's "
        "certificate must name 127.0.0.1: stereonav certs --hosts; both certificates must be "
        "of one CA; run the router with -v to see why)")


class Inbox:
    def __init__(self) -> None:
        self.payloads: list[bytes] = []
        self.arrived = threading.Event()

    def __call__(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        self.payloads.append(data)
        if data.startswith(b"allowed"):
            self.arrived.set()


@pytest.mark.parametrize("topic", list(PUBLISHERS))
def test_only_the_owner_publishes_on_its_topic(pki: Path, router: int, topic: str) -> None:
    owner = PUBLISHERS[topic]
    key = f"stereonav/r1/{topic}"
    inbox = Inbox()
    with zenoh.open(client_conf(pki, "laptop", router)) as reader:
        sub = reader.declare_subscriber(f"stereonav/*/{topic}", inbox)
        sessions = {name: zenoh.open(client_conf(pki, name, router))
                    for name in (*IDENTITIES, "intruder")}
        try:
            time.sleep(0.3)  # the subscription reaches the router
            for _ in range(3):
                for name, session in sessions.items():
                    if name != owner:
                        session.put(key, f"denied from {name}".encode())
            time.sleep(0.2)
            sessions[owner].put(key, f"allowed from {owner}".encode())
            assert inbox.arrived.wait(3), f"{owner}'s put on {topic} never arrived"
            time.sleep(0.3)
        finally:
            for session in sessions.values():
                session.close()
        sub.undeclare()
    assert inbox.payloads == [f"allowed from {owner}".encode()]


def test_unknown_identity_receives_nothing(pki: Path, router: int) -> None:
    inbox = Inbox()
    with zenoh.open(client_conf(pki, "intruder", router)) as intruder, \
            zenoh.open(client_conf(pki, "decide", router)) as decide:
        intruder.declare_subscriber("stereonav/**", inbox)
        control = Inbox()
        with zenoh.open(client_conf(pki, "laptop", router)) as laptop:
            laptop.declare_subscriber("stereonav/**", control)
            time.sleep(0.3)
            decide.put("stereonav/r1/direction", b"allowed")
            assert control.arrived.wait(3)
            time.sleep(0.3)
    assert inbox.payloads == []


def test_the_pipeline_runs_over_mutual_tls_with_one_flag_each(
        pki: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Router, camera, disparity and decide as processes, each given its own generated
    config (plus the test port): directions flow, and `stereonav status` (laptop identity)
    lists the three services."""
    from stereonav.common.wire import messages
    from tests.support.procs import Cluster

    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    with Cluster(tmp_path, port) as c:
        router = c.start("router", "--config", str(pki / "router.json5"), "--listen",
                         endpoint, connect=False)
        deadline = time.monotonic() + 20
        while "listening on" not in router.log():
            assert router.alive() and time.monotonic() < deadline, router.log()
            time.sleep(0.02)
        for name, extra in (("camera", ["--source", "sample", "--loop", "--fps", "10",
                                        "--no-wait"]),
                            ("disparity", []), ("decide", [])):
            c.start(name, "--config", str(pki / f"{name}.json5"), "--connect", endpoint,
                    *extra, connect=False)
        got = threading.Event()

        def on_direction(sample: zenoh.Sample) -> None:
            if not messages.decode_direction(sample.payload.to_bytes()).stale:
                got.set()

        with zenoh.open(client_conf(pki, "laptop", port, wait=True)) as session:
            sub = session.declare_subscriber("stereonav/*/direction", on_direction)
            assert got.wait(90), c.logs()
            sub.undeclare()
        code = cli.main(["status", "--config", str(pki / "laptop.json5"), "--connect",
                         endpoint, "--json", "--timeout", "5"])
        assert code == 0
        rows = json.loads(capsys.readouterr().out)
        assert {r["service"] for r in rows if r["alive"] and r["answered"]} == {
            "camera", "disparity", "decide"}


def test_identities_made_later_with_the_same_ca_work(tmp_path: Path) -> None:
    """The documented split: the robot's set first, the laptop's later with --ca-dir."""
    robot = _certs(tmp_path / "robot", "--services", "router,camera,disparity")
    laptop = tmp_path / "laptop"
    assert cli.main(["certs", str(laptop), "--services", "decide,laptop", "--ca-dir",
                     str(robot)]) == 0
    port = free_port()
    conf = zenoh.Config.from_file(str(robot / "router.json5"))
    conf.insert_json5("listen/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    inbox = Inbox()
    with zenoh.open(conf), zenoh.open(client_conf(laptop, "laptop", port)) as reader, \
            zenoh.open(client_conf(laptop, "decide", port)) as decide:
        reader.declare_subscriber("stereonav/*/direction", inbox)
        time.sleep(0.3)
        decide.put("stereonav/r1/direction", b"allowed from decide")
        assert inbox.arrived.wait(3)


# --------------------------------------------------------------------------- identity x kind
# Which identity may declare a liveliness token on, answer queries on (a status queryable),
# and send replies for stereonav/<robot>/{alive,status}/<service>: only <service> itself.

OWNERS = ("camera", "decide", "disparity", "drive")   # the services with a status
MATRIX = (*IDENTITIES, "intruder")


@pytest.fixture(scope="module")
def sessions(pki: Path, router: int) -> Iterator[dict[str, zenoh.Session]]:
    """One session per identity, plus ``observer`` (a second laptop) that looks."""
    opened = {name: zenoh.open(client_conf(pki, name, router)) for name in MATRIX}
    opened["observer"] = zenoh.open(client_conf(pki, "laptop", router))
    try:
        yield opened
    finally:
        for session in opened.values():
            session.close()


def _eventually(check: Callable[[], bool], timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while not check():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def _tokens(observer: zenoh.Session, selector: str) -> set[str]:
    return {str(r.ok.key_expr) for r in observer.liveliness().get(selector, timeout=1.0)
            if r.ok is not None}


def _answers(observer: zenoh.Session, selector: str) -> set[tuple[str, str]]:
    """(reply key, payload) of every reply, from every queryable, none merged."""
    return {(str(r.ok.key_expr), r.ok.payload.to_bytes().decode())
            for r in observer.get(selector, target=zenoh.QueryTarget.ALL,
                                  consolidation=zenoh.ConsolidationMode.NONE, timeout=1.0)
            if r.ok is not None}


SETTLE_S = 0.5  # after the positive control arrived, a refused declaration had time too


@pytest.mark.parametrize("service", OWNERS)
@pytest.mark.parametrize("identity", MATRIX)
def test_liveliness_token_only_by_its_service(sessions: dict[str, zenoh.Session],
                                              identity: str, service: str) -> None:
    robot = f"token-{identity}-{service}"
    key = f"stereonav/{robot}/alive/{service}"
    observer = sessions["observer"]
    token = sessions[identity].liveliness().declare_token(key)
    # the service's own token on a key below: proves the router passes tokens here
    control = sessions[service].liveliness().declare_token(f"{key}/control")
    try:
        assert _eventually(lambda: f"{key}/control" in _tokens(observer, f"{key}/**"))
        if identity == service:
            assert _eventually(lambda: key in _tokens(observer, f"{key}/**"))
        else:
            time.sleep(SETTLE_S)
            assert _tokens(observer, f"{key}/**") == {f"{key}/control"}, identity
    finally:
        token.undeclare()
        control.undeclare()


@pytest.mark.parametrize("service", OWNERS)
@pytest.mark.parametrize("identity", MATRIX)
def test_status_queryable_only_by_its_service(sessions: dict[str, zenoh.Session],
                                              identity: str, service: str) -> None:
    key = f"stereonav/query-{identity}-{service}/status/{service}"
    observer = sessions["observer"]
    queryables = [sessions[identity].declare_queryable(
        key, lambda q: q.reply(key, identity.encode()))]
    if identity != service:   # the real service answers too: the positive control
        queryables.append(sessions[service].declare_queryable(
            key, lambda q: q.reply(key, b"control")))
    expected = {(key, identity if identity == service else "control")}
    try:
        assert _eventually(lambda: expected <= _answers(observer, key))
        time.sleep(SETTLE_S)
        assert _answers(observer, key) == expected, identity
    finally:
        for queryable in queryables:
            queryable.undeclare()


@pytest.mark.parametrize("service", OWNERS)
@pytest.mark.parametrize("identity", OWNERS)
def test_replies_only_for_its_own_status(sessions: dict[str, zenoh.Session],
                                         identity: str, service: str) -> None:
    """A service's own status queryable answers a ``status/*`` query once for itself and
    once claiming to be ``service``: the router lets the second through only when it is
    true. (The laptop and unknown identities may declare no queryable at all, so no query
    reaches them to answer.)"""
    robot = f"reply-{identity}-{service}"
    own, claimed = f"stereonav/{robot}/status/{identity}", f"stereonav/{robot}/status/{service}"

    def on_query(query: zenoh.Query) -> None:
        query.reply(own, b"own")
        if claimed != own:
            query.reply(claimed, b"claimed")

    queryable = sessions[identity].declare_queryable(own, on_query)
    try:
        observer = sessions["observer"]
        selector = f"stereonav/{robot}/status/*"
        assert _eventually(lambda: (own, "own") in _answers(observer, selector))
        # when identity == service the claim is its own key: one reply either way
        assert _answers(observer, selector) == {(own, "own")}
    finally:
        queryable.undeclare()


@pytest.mark.parametrize(("identity", "pattern"), [
    ("laptop", "stereonav/**"), ("laptop", "stereonav/*/alive/*"),
    ("camera", "stereonav/*/alive/*"), ("camera", "stereonav/*/alive/disparity"),
    ("decide", "stereonav/**"),
])
def test_wildcard_tokens_and_queryables_are_refused(sessions: dict[str, zenoh.Session],
                                                    identity: str, pattern: str) -> None:
    """A token or queryable on a wildcard covering another service's key is refused as a
    whole (the router admits a declaration only inside the identity's own keys)."""
    robot = f"wild-{identity}-{len(pattern)}"
    key = f"stereonav/{robot}/alive/disparity"
    status = f"stereonav/{robot}/status/disparity"
    observer = sessions["observer"]
    token = sessions[identity].liveliness().declare_token(pattern)
    queryable = sessions[identity].declare_queryable(
        pattern.replace("alive", "status"), lambda q: q.reply(status, b"forged"))
    control = sessions["disparity"].liveliness().declare_token(f"{key}/control")
    real = sessions["disparity"].declare_queryable(status, lambda q: q.reply(status, b"real"))
    try:
        assert _eventually(lambda: f"{key}/control" in _tokens(observer, f"{key}/**"))
        assert _eventually(lambda: (status, "real") in _answers(observer, status))
        time.sleep(SETTLE_S)
        assert _tokens(observer, f"{key}/**") == {f"{key}/control"}
        assert _answers(observer, status) == {(status, "real")}
    finally:
        for entity in (token, queryable, control, real):
            entity.undeclare()
