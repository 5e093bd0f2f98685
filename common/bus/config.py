"""The shared Zenoh flags and the config they make (tuned for fast reconnection)."""


from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import os
import re
import sys
from collections.abc import Sequence
from typing import Any

import zenoh

from stereonav.common.bus.errors import BusConfigError
from stereonav.common.wire import keys, messages

log = logging.getLogger(__name__)

MODES = ("peer", "client")
DEFAULT_ROBOT = keys.DEFAULT_ROBOT
#: connect retry: first retry after 50 ms, then x1.5, capped at 250 ms
CONNECT_RETRY = {"period_init_ms": 50, "period_max_ms": 250, "period_increase_factor": 1.5}
#: how long one connection attempt (TCP + zenoh handshake) may take before the next retry
OPEN_TIMEOUT_MS = 2000
#: a session silent for this long is dropped by the other side (its liveliness tokens
#: disappear): a hung or unplugged service is noticed within ~1 s (zenoh's default: 10 s)
LEASE_MS = 1000
#: keep-alives per lease period when there is no data (every 1000/4 = 250 ms)
KEEP_ALIVE = 4
#: where the tools that watch the bus (status, echo, record) look when told nothing else:
#: ``stereonav router`` on this machine, at its default port
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
#: how long such a tool tries the default router before saying that none answers there
DEFAULT_ROUTER_WAIT_S = 3.0
#: the largest message a session takes in (``transport/link/rx/max_message_size``) when
#: the config file leaves it unset: 16 MiB, as the shipped configs (the largest pair the
#: services accept by default, 1920 x 1200 bgr8, is 13.9 MB); Zenoh's own is 1 GiB, which
#: it would assemble in memory before any payload check of ours could refuse it
DEFAULT_MAX_MESSAGE_BYTES = 16 * 1024 * 1024


# --------------------------------------------------------------------------- flags

def add_zenoh_arguments(parser: argparse.ArgumentParser, *, allow_wildcard_robot: bool = False,
                        robot: bool = True, mode: bool = True) -> None:
    """The shared Zenoh flags. ``robot=False`` / ``mode=False`` leave those out (router)."""
    group = parser.add_argument_group("zenoh")
    if robot:
        extra = " ('*' = every robot)" if allow_wildcard_robot else ""
        group.add_argument("--robot", default=DEFAULT_ROBOT, metavar="ID",
                           help=f"robot id, the <robot> chunk of every key{extra} "
                                f"(default: {DEFAULT_ROBOT})")
    if mode:
        group.add_argument("--mode", choices=MODES, default=None,
                           help="zenoh mode (default: client when --connect is given, "
                                "else peer)")
    group.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                       help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)")
    group.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                       help="endpoint to listen on, e.g. tcp/0.0.0.0:7448 (repeatable)")
    group.add_argument("--config", metavar="FILE.json5",
                       help="zenoh config file (JSON5); the flags above override it")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output (-v info, -vv debug)")


def check_robot(robot: str, *, allow_wildcard: bool = False) -> str:
    """The validated ``--robot`` value (BusConfigError with a clear message if bad)."""
    try:
        return keys.validate_robot(robot, allow_wildcard=allow_wildcard)
    except ValueError as exc:
        raise BusConfigError(f"--robot: {exc}") from None


def _is_loopback_endpoint(endpoint: str) -> bool:
    try:
        _, rest = endpoint.split("/", 1)
        host = rest.split("#", 1)[0].split("?", 1)[0].rsplit(":", 1)[0].strip("[]")
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def short_error(exc: BaseException) -> str:
    """A zenoh error without its Rust source location and JSON5 wrapping."""
    text = str(exc).split(" at /", 1)[0]
    if 'msg: "' in text:
        text = text.split('msg: "', 1)[1].split('", location', 1)[0]
    # cutting the location off can leave the "[" of a nested error open: drop such brackets
    kept: list[str] = []
    opened: list[int] = []
    for ch in text:
        if ch == "[":
            opened.append(len(kept))
        elif ch == "]" and opened:
            opened.pop()
        kept.append(ch)
    for at in reversed(opened):
        del kept[at]
    return "".join(kept).strip()


#: zenoh's link protocols (``proto/address``)
ENDPOINT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "unixpipe",
                      "serial", "vsock")
#: the protocols whose address is ``host:port``
_HOST_PORT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_HOST = re.compile(r"\[[0-9A-Fa-f:.%A-Za-z]+\]|[A-Za-z0-9_.\-]+")


def check_endpoint(endpoint: str) -> str:
    """``endpoint`` when it is a zenoh endpoint ``proto/address[?metadata][#config]``
    (``host:port`` with port 0..65535 for tcp/udp/tls/quic/ws; IPv6 as ``[::1]:7447``),
    else BusError saying what is wrong (zenoh itself would retry a bad one forever)."""
    def bad(why: str) -> BusConfigError:
        return BusConfigError(f"bad endpoint {endpoint!r}: {why}")

    proto, sep, rest = endpoint.partition("/")
    if not sep or not proto:
        raise bad("expected PROTO/ADDRESS, e.g. tcp/127.0.0.1:7447")
    if proto not in ENDPOINT_PROTOCOLS:
        raise bad(f"unknown protocol {proto!r} (one of {', '.join(ENDPOINT_PROTOCOLS)})")
    address = re.split(r"[?#]", rest, maxsplit=1)[0]
    if not address:
        raise bad("no address after the protocol")
    if proto in _HOST_PORT_PROTOCOLS:
        host, colon, port = address.rpartition(":")
        if not colon or not host:
            raise bad("expected HOST:PORT after the protocol, e.g. tcp/127.0.0.1:7447")
        if not _HOST.fullmatch(host):
            raise bad(f"bad host {host!r} (IPv6 addresses go in brackets: [::1]:7447)")
        if host.startswith("["):
            try:
                ipaddress.IPv6Address(host[1:-1].split("%", 1)[0])
            except ValueError:
                raise bad(f"bad IPv6 address {host!r}") from None
        if not (port.isascii() and port.isdigit()) or int(port) > 65535:
            raise bad("port must be a number 0..65535")
    return endpoint


def _json(value: Any) -> str:
    return json.dumps(value)


def _unset(conf: zenoh.Config, key: str, default: zenoh.Config) -> bool:
    """True when ``key`` still has the built-in value (the config file did not set it)."""
    return conf.get_json(key) == default.get_json(key)


#: the file settings of Zenoh's TLS link (``transport/link/tls/<name>``)
TLS_FILE_SETTINGS = ("root_ca_certificate", "listen_certificate", "listen_private_key",
                     "connect_certificate", "connect_private_key")


def _check_tls_files(conf: zenoh.Config, path: str) -> None:
    """BusConfigError naming the first certificate or key file the config names that is
    not there (Zenoh would otherwise retry the TLS link forever without a word)."""
    for name in TLS_FILE_SETTINGS:
        value = json.loads(conf.get_json(f"transport/link/tls/{name}") or "null")
        if isinstance(value, str) and value and not os.path.isfile(value):
            raise BusConfigError(
                f"--config {path}: no such file {value} (transport/link/tls/{name}): copy "
                "the files `stereonav certs` made there, or fix the path")


def zenoh_config(mode: str | None = None, connect: Sequence[str] = (),
                 listen: Sequence[str] = (), config_file: str | None = None, *,
                 max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES) -> zenoh.Config:
    """A ``zenoh.Config`` from the shared flags' values (``--mode``, ``--connect``,
    ``--listen``, ``--config``): the config file first, the flags over it.

    Tuned defaults (each only where the file leaves the key unset, i.e. at Zenoh's
    built-in value): connect retry every <= 250 ms forever (``connect/timeout_ms: -1``,
    ``exit_on_failure: false``), 2 s per attempt, lease 1000 ms with 4 keep-alives per
    lease (``transport/link/tx/lease``, ``.../keep_alive``), messages of at most
    ``max_message_bytes`` taken in (``transport/link/rx/max_message_size``; a service
    that accepts larger pairs with ``--max-size`` passes their size), and multicast scouting off
    when there is something to connect to, and for a router that listens on loopback only.
    ``mode`` forces a mode (the router passes ``"router"``). Raises BusConfigError, also for a
    ``--connect`` / ``--listen`` endpoint that is not well formed (:func:`check_endpoint`)
    and for a certificate or key file the config names that does not exist.
    """
    default = zenoh.Config()
    path = config_file
    if path:
        if not os.path.isfile(path):
            raise BusConfigError(f"--config {path}: no such file")
        try:
            conf = zenoh.Config.from_file(path)
        except zenoh.ZError as exc:
            raise BusConfigError(f"--config {path}: not a usable zenoh config: "
                           f"{short_error(exc)}") from None
        _check_tls_files(conf, path)
    else:
        conf = zenoh.Config()

    def put(key: str, value: Any) -> None:
        try:
            conf.insert_json5(key, _json(value))
        except zenoh.ZError as exc:
            raise BusConfigError(f"bad zenoh setting {key} = {value!r}: "
                                 f"{short_error(exc)}") from None

    connect = [check_endpoint(e) for e in connect]
    listen = [check_endpoint(e) for e in listen]
    if connect:
        put("connect/endpoints", connect)
    if listen:
        put("listen/endpoints", listen)
    file_connect = conf.get_json("connect/endpoints")
    endpoints = json.loads(file_connect) if file_connect else []
    has_connect = bool(endpoints)

    chosen = mode
    if chosen is None and json.loads(conf.get_json("mode") or "null") is None:
        chosen = "client" if has_connect else "peer"   # else the file's mode stands
    if chosen is not None:
        put("mode", chosen)

    if _unset(conf, "connect/timeout_ms", default):
        put("connect/timeout_ms", -1)
    if _unset(conf, "connect/exit_on_failure", default):
        put("connect/exit_on_failure", False)
    if _unset(conf, "connect/retry", default):
        put("connect/retry", CONNECT_RETRY)
    if _unset(conf, "transport/unicast/open_timeout", default):
        put("transport/unicast/open_timeout", OPEN_TIMEOUT_MS)
    if _unset(conf, "transport/link/tx/lease", default):
        put("transport/link/tx/lease", LEASE_MS)
    if _unset(conf, "transport/link/tx/keep_alive", default):
        put("transport/link/tx/keep_alive", KEEP_ALIVE)
    if _unset(conf, "transport/link/rx/max_message_size", default):
        put("transport/link/rx/max_message_size", int(max_message_bytes))
    effective = json.loads(conf.get_json("mode") or "null")
    listening = json.loads(conf.get_json("listen/endpoints") or "[]")
    if isinstance(listening, dict):
        listening = listening.get("router", [])
    loopback_router = (effective == "router" and isinstance(listening, list) and listening
                       and all(isinstance(e, str) and _is_loopback_endpoint(e)
                               for e in listening))
    if (has_connect or loopback_router) and _unset(conf, "scouting/multicast/enabled", default):
        # nothing to discover; a loopback-only router also opens no UDP socket on 0.0.0.0
        # and joins no multicast group on the other interfaces
        put("scouting/multicast/enabled", False)
    if (effective == "peer" and has_connect and not listen
            and _unset(conf, "listen/endpoints", default)
            and all(_is_loopback_endpoint(e) for e in endpoints if isinstance(e, str))):
        # a peer on loopback stays on loopback (zenoh's default listens on every interface)
        put("listen/endpoints", ["tcp/127.0.0.1:0"])
    return conf


def tool_config(mode: str | None = None, connect: Sequence[str] = (),
                listen: Sequence[str] = (), config_file: str | None = None,
                wait_s: float = DEFAULT_ROUTER_WAIT_S) -> tuple[zenoh.Config, str]:
    """:func:`zenoh_config` for a tool that watches the bus, and the hint to add to a
    "cannot reach" error. Given none of ``--mode --connect --listen --config``, the tool is
    a client of :data:`DEFAULT_ROUTER` that gives up after ``wait_s`` seconds (the hint then
    says where it looked and how to point it elsewhere; else the hint is empty)."""
    if mode or connect or listen or config_file:
        return zenoh_config(mode, connect, listen, config_file), ""
    conf = zenoh_config("client", [DEFAULT_ROUTER])
    conf.insert_json5("connect/timeout_ms", str(max(1, int(wait_s * 1000))))
    conf.insert_json5("connect/exit_on_failure", "true")
    return conf, (f" ({DEFAULT_ROUTER} is where the tools look by default; for a router "
                  "elsewhere pass --connect tcp/HOST:7447, or --mode peer to find the "
                  "services by multicast scouting)")


def describe(conf: zenoh.Config) -> str:
    """``mode=client connect=[...]`` for the startup log line."""
    mode = json.loads(conf.get_json("mode") or "null") or "peer"
    if mode == "router":
        listen = json.loads(conf.get_json("listen/endpoints") or "[]")
        return f"mode=router listen={listen}"
    connect = json.loads(conf.get_json("connect/endpoints") or "[]")
    return f"mode={mode} connect={connect or '(scouting)'}"


def zenoh_encoding(kind: str) -> zenoh.Encoding:
    """The ``zenoh.Encoding`` to publish message ``kind`` with (``application/msgpack`` +
    schema), e.g. ``application/msgpack;stereonav.Pair.v1``.

    zenoh-python 1.x has no predefined msgpack constant; ``Encoding("application/msgpack")
    .with_schema(...)`` prints like every other zenoh binding does for that string.
    Receivers do not need it: the payload decides.
    """
    return zenoh.Encoding(messages.ZENOH_ENCODING).with_schema(messages.schema_name(kind))


_zenoh_log_routed = False


def route_zenoh_log() -> None:
    """Switch Zenoh's own log on (``RUST_LOG``, else errors only), once per process (every
    command that opens a session does it before opening). Zenoh writes it from its own
    threads straight to file descriptor 1, not through Python's logging: a service's
    output file gets both."""
    global _zenoh_log_routed
    if not _zenoh_log_routed:
        zenoh.init_log_from_env_or("error")
        _zenoh_log_routed = True


def keep_zenoh_log_off() -> None:
    """Make :func:`route_zenoh_log` do nothing in this process from now on (unless
    ``RUST_LOG`` asks for the log): for a host process such as the test runner, whose
    in-process routers and sessions would otherwise write Zenoh's lines between its own.
    Our own errors go through Python's logging and are not affected."""
    global _zenoh_log_routed
    if "RUST_LOG" not in os.environ:
        _zenoh_log_routed = True


_stdout_kept_for_data = False


def zenoh_log_to_stderr() -> None:
    """For a command whose standard output is data that others parse (``echo``,
    ``status --json``): Zenoh writes its own log from its threads straight to file
    descriptor 1, where a line would land between two JSON objects. After this, file
    descriptor 1 is the standard error (where Zenoh's lines then go) and Python's
    ``sys.stdout`` writes to where descriptor 1 was. Once per process, and only when
    ``sys.stdout`` is the process's own (not a test's capture)."""
    global _stdout_kept_for_data
    out = sys.stdout
    if _stdout_kept_for_data or out is not sys.__stdout__:
        return
    if out is None:
        return
    try:
        if out.fileno() != 1:
            return
        out.flush()
        kept = os.dup(1)
        os.dup2(2, 1)
    except (OSError, ValueError):
        return
    sys.stdout = os.fdopen(kept, "w", buffering=1, encoding="utf-8", errors="backslashreplace")
    _stdout_kept_for_data = True
