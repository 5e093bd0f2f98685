"""Zenoh helpers shared by every service and tool that opens a session.

- :func:`add_zenoh_arguments` / :func:`zenoh_config`: the shared flags (``--robot``,
  ``--mode``, ``--connect``, ``--listen``, ``--config``, ``-v``) and a config tuned for
  fast (re)connection: a service started before its router waits for it and connects
  within a retry period (250 ms at most) of the router listening, and reconnects after a
  router restart; and a 1 s lease, so a hung or unplugged process loses its liveliness
  token within about 1 s.
- :func:`open_session`: ``zenoh.open`` that a signal can interrupt (a client waits for
  its router inside ``zenoh.open``); :func:`run_session`: signals + session + body, the
  tail of every ``main``, as an exit code.
- :func:`setup_logging`, :func:`install_stop_handlers` (SIGINT/SIGTERM -> an Event),
  :func:`run_until_signal`: from :mod:`common.process` (no Zenoh), here for convenience.
- :class:`Counters` + :func:`declare_status`: the JSON status queryable of a service.
- :class:`FreshestSubscriber`: a subscriber that keeps only the newest sample per robot
  (a slow consumer never builds a queue; overwritten samples count as ``dropped``).
- :func:`declare_alive`: the liveliness token ``stereonav/<robot>/alive/<service>``.
- :class:`ServiceShell`: status + freshest subscriber + publishers + token + loop, the
  Zenoh part of a pipeline service.

Mode default: ``client`` when ``--connect`` is given (every message goes through the
router, multicast scouting off, nothing but the given endpoints is contacted), else
``peer`` (zenoh's own discovery: multicast scouting on the local network).
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import logging
import math
import os
import re
import socket
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from contextlib import suppress
from typing import Any

import zenoh

from common import keys
from common.messages import MessageError
from common.pipeline import LatestSlots, RateLimitedLog
from common.process import install_stop_handlers
from common.process import run_until_signal as run_until_signal
from common.process import setup_logging as setup_logging

log = logging.getLogger(__name__)
_HOSTNAME = socket.gethostname()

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


class BusError(RuntimeError):
    """A Zenoh configuration or session that cannot be used (message says what to change)."""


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
    parser.set_defaults(_allow_wildcard_robot=allow_wildcard_robot)


def check_robot(args: argparse.Namespace) -> str:
    """The validated ``--robot`` (BusError with a clear message if bad)."""
    try:
        return keys.validate_robot(args.robot, allow_wildcard=getattr(
            args, "_allow_wildcard_robot", False))
    except ValueError as exc:
        raise BusError(f"--robot: {exc}") from None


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
    def bad(why: str) -> BusError:
        return BusError(f"bad endpoint {endpoint!r}: {why}")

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


def zenoh_config(args: argparse.Namespace, *, mode: str | None = None) -> zenoh.Config:
    """A ``zenoh.Config`` from the shared flags (``--config`` file first, flags over it).

    Tuned defaults (each only where the file leaves the key unset, i.e. at Zenoh's
    built-in value): connect retry every <= 250 ms forever (``connect/timeout_ms: -1``,
    ``exit_on_failure: false``), 2 s per attempt, lease 1000 ms with 4 keep-alives per
    lease (``transport/link/tx/lease``, ``.../keep_alive``), and multicast scouting off
    when there is something to connect to.
    ``mode`` forces a mode (the router passes ``"router"``). Raises BusError, also for a
    ``--connect`` / ``--listen`` endpoint that is not well formed (:func:`check_endpoint`).
    """
    default = zenoh.Config()
    path = getattr(args, "config", None)
    if path:
        if not os.path.isfile(path):
            raise BusError(f"--config {path}: no such file")
        try:
            conf = zenoh.Config.from_file(path)
        except zenoh.ZError as exc:
            raise BusError(f"--config {path}: not a usable zenoh config: "
                           f"{short_error(exc)}") from None
    else:
        conf = zenoh.Config()

    def put(key: str, value: Any) -> None:
        try:
            conf.insert_json5(key, _json(value))
        except zenoh.ZError as exc:
            raise BusError(f"bad zenoh setting {key} = {value!r}: {short_error(exc)}") from None

    connect = [check_endpoint(e) for e in getattr(args, "connect", None) or []]
    listen = [check_endpoint(e) for e in getattr(args, "listen", None) or []]
    if connect:
        put("connect/endpoints", connect)
    if listen:
        put("listen/endpoints", listen)
    file_connect = conf.get_json("connect/endpoints")
    endpoints = json.loads(file_connect) if file_connect else []
    has_connect = bool(endpoints)

    chosen = mode or getattr(args, "mode", None)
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
    if has_connect and _unset(conf, "scouting/multicast/enabled", default):
        put("scouting/multicast/enabled", False)
    effective = json.loads(conf.get_json("mode") or "null")
    if (effective == "peer" and has_connect and not listen
            and _unset(conf, "listen/endpoints", default)
            and all(_is_loopback_endpoint(e) for e in endpoints if isinstance(e, str))):
        # a peer on loopback stays on loopback (zenoh's default listens on every interface)
        put("listen/endpoints", ["tcp/127.0.0.1:0"])
    return conf


def describe(conf: zenoh.Config) -> str:
    """``mode=client connect=[...]`` for the startup log line."""
    mode = json.loads(conf.get_json("mode") or "null") or "peer"
    if mode == "router":
        listen = json.loads(conf.get_json("listen/endpoints") or "[]")
        return f"mode=router listen={listen}"
    connect = json.loads(conf.get_json("connect/endpoints") or "[]")
    return f"mode={mode} connect={connect or '(scouting)'}"


# --------------------------------------------------------------------------- session

def open_session(conf: zenoh.Config, stop: threading.Event | None = None, *,
                 what: str = "zenoh", timeout: float | None = None) -> zenoh.Session | None:
    """``zenoh.open(conf)`` in a helper thread, so SIGINT/SIGTERM still work while a client
    waits for its router. None when ``stop`` was set first or after ``timeout`` seconds;
    BusError if opening fails."""
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["session"] = zenoh.open(conf)
        except zenoh.ZError as exc:
            box["error"] = exc

    thread = threading.Thread(target=target, name="zenoh-open", daemon=True)
    started = time.monotonic()
    thread.start()
    told = False
    while thread.is_alive():
        thread.join(0.05)
        if stop is not None and stop.is_set() and thread.is_alive():
            return None
        if timeout is not None and time.monotonic() - started > timeout and thread.is_alive():
            return None
        if not told and time.monotonic() - started > 2.0 and thread.is_alive():
            log.info("%s: waiting for the router (%s)", what, describe(conf))
            told = True
    if "error" in box:
        raise BusError(f"cannot open a zenoh session ({describe(conf)}): "
                       f"{short_error(box['error'])}")
    session = box["session"]
    if stop is not None and stop.is_set():
        session.close()
        return None
    return session


def run_session(conf: zenoh.Config, body: Callable[[zenoh.Session, threading.Event], int | None],
                *, what: str, stop: threading.Event | None = None,
                before_open: Callable[[], Any] | None = None,
                timeout: float | None = None) -> int:
    """The tail of every ``main`` that opens a session, as an exit code.

    Installs the SIGINT/SIGTERM handlers (on ``stop``), runs ``before_open()`` (e.g. a
    warm-up), opens the session (interruptible while waiting for the router, see
    :func:`open_session`) and runs ``body(session, stop)`` inside ``with session``:
    returns its exit code (None: 0); 0 when stopped before the session was open (or after
    ``timeout``). Raises BusError when the session cannot be opened: the CLI prints it
    as its one-line error and exits 1.
    """
    stop = install_stop_handlers(stop)
    if before_open is not None:
        before_open()
    session = open_session(conf, stop, what=what, timeout=timeout)
    if session is None:
        return 0
    with session:
        code = body(session, stop)
    return 0 if code is None else int(code)


def wait_for_subscriber(publishers: Sequence[zenoh.Publisher], stop: threading.Event,
                        timeout: float | None = None) -> bool:
    """Wait until one of ``publishers`` has a matching subscriber (a replay then loses no
    message at start). False on ``timeout`` seconds or when ``stop`` is set."""
    deadline = None if timeout is None else time.monotonic() + timeout
    told = False
    started = time.monotonic()
    while not any(p.matching_status.matching for p in publishers):
        if stop.wait(0.01):
            return False
        if deadline is not None and time.monotonic() >= deadline:
            return False
        if not told and time.monotonic() - started > 1.0:
            log.info("waiting for a subscriber on %s",
                     ", ".join(str(p.key_expr) for p in publishers))
            told = True
    return True


# --------------------------------------------------------------------------- counters

class Counters:
    """A service's counters, safe to update from Zenoh callback threads.

    ``status()`` is the JSON object its status queryable answers.
    """

    def __init__(self, service: str, robot: str, fps_window_s: float = 5.0) -> None:
        self.service = service
        self.robot = robot
        self.received = 0
        self.processed = 0
        self.dropped = 0
        self.published = 0
        self.rejected: dict[str, int] = {}
        self.last_error = ""
        self.robots: dict[str, int] = {}          # robot -> messages received
        self.started = time.monotonic()
        self._window = fps_window_s
        self._done: deque[float] = deque()
        self._lock = threading.Lock()

    def on_received(self, robot: str | None = None) -> None:
        with self._lock:
            self.received += 1
            if robot is not None:
                self.robots[robot] = self.robots.get(robot, 0) + 1

    def on_dropped(self, n: int = 1) -> None:
        with self._lock:
            self.dropped += n

    def on_rejected(self, reason: str, detail: str) -> None:
        with self._lock:
            self.rejected[reason] = self.rejected.get(reason, 0) + 1
            self.last_error = detail

    def reject(self, exc: MessageError, what: str, key: str, limiter: RateLimitedLog) -> None:
        """Count a rejected payload under its reason and log one line about it (at most
        one a second per reason, through ``limiter``)."""
        self.on_rejected(exc.reason, str(exc))
        limiter.warning(exc.reason, "rejected %s on %s: %s", what, key, exc)

    def on_error(self, detail: str) -> None:
        with self._lock:
            self.last_error = detail

    def on_processed(self) -> None:
        now = time.monotonic()
        with self._lock:
            self.processed += 1
            self._done.append(now)
            while self._done and now - self._done[0] > self._window:
                self._done.popleft()

    def on_published(self, n: int = 1) -> None:
        with self._lock:
            self.published += n

    def fps(self) -> float:
        now = time.monotonic()
        with self._lock:
            while self._done and now - self._done[0] > self._window:
                self._done.popleft()
            if len(self._done) < 2:
                return 0.0
            span = max(now - self._done[0], 1e-9)
            return (len(self._done) - 1) / span if span <= self._window else 0.0

    def status(self, params: dict[str, Any] | None = None,
               extra: dict[str, Any] | None = None) -> dict[str, Any]:
        fps = self.fps()
        with self._lock:
            out: dict[str, Any] = {
                "service": self.service, "robot": self.robot, "host": _HOSTNAME,
                "pid": os.getpid(),
                "uptime_s": round(time.monotonic() - self.started, 3),
                "received": self.received, "processed": self.processed,
                "dropped": self.dropped, "published": self.published,
                "rejected": dict(self.rejected), "fps": round(fps, 2),
                "last_error": self.last_error, "robots": sorted(self.robots),
                "params": params or {},
            }
        if extra:
            out.update(extra)
        return out


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def declare_status(session: zenoh.Session, key: str, counters: Counters,
                   params: dict[str, Any] | None = None,
                   extra: Callable[[], dict[str, Any]] | None = None) -> zenoh.Queryable:
    """The status queryable: answers every query on ``key`` with ``counters.status()`` as
    JSON (``application/json``), replying on ``key`` itself."""

    def on_query(query: zenoh.Query) -> None:
        try:
            body = counters.status(params, extra() if extra else None)
            query.reply(key, json.dumps(_jsonable(body)).encode(),
                        encoding=zenoh.Encoding.APPLICATION_JSON)
        except (zenoh.ZError, TypeError, ValueError) as exc:
            log.warning("status query on %s failed: %s", key, exc)

    return session.declare_queryable(key, on_query)


def declare_alive(session: zenoh.Session, robot: str, service: str) -> zenoh.LivelinessToken:
    """The liveliness token ``stereonav/<robot>/alive/<service>`` (``robot`` may be ``*``)."""
    return session.liveliness().declare_token(keys.alive_key(robot, service))


def query_status(session: zenoh.Session, robot: str = "*", service: str = "*",
                 timeout: float = 2.0) -> list[dict[str, Any]]:
    """Every status answering ``stereonav/<robot>/status/<service>`` (JSON objects)."""
    out = []
    for reply in session.get(keys.status_key(robot, service), timeout=timeout):
        if reply.ok is None:
            continue
        try:
            out.append(json.loads(reply.ok.payload.to_bytes()))
        except ValueError as exc:
            log.warning("bad status reply on %s: %s", reply.ok.key_expr, exc)
    return out


def wait_alive(session: zenoh.Session, tokens: Iterable[str], timeout: float = 10.0,
               stop: threading.Event | None = None) -> set[str]:
    """Wait until every liveliness key in ``tokens`` is alive; returns those still missing
    after ``timeout`` (empty set: all up). A token with ``*`` for robot counts for any."""
    wanted = set(tokens)
    deadline = time.monotonic() + timeout
    while True:
        alive = {str(r.ok.key_expr) for r in session.liveliness().get(
            f"{keys.PREFIX}/*/{keys.ALIVE}/*", timeout=1.0) if r.ok is not None}
        missing = {t for t in wanted if t not in alive and not _covered(t, alive)}
        if not missing or time.monotonic() >= deadline:
            return missing
        if stop is not None and stop.wait(0.05):
            return missing
        if stop is None:
            time.sleep(0.05)


def _covered(token: str, alive: set[str]) -> bool:
    parts = token.split("/")
    return len(parts) == 4 and f"{parts[0]}/*/{parts[2]}/{parts[3]}" in alive


# --------------------------------------------------------------------------- subscriptions

class FreshestSubscriber:
    """Subscribe to ``key`` keeping only the newest payload per robot.

    The Zenoh callback copies the payload out and overwrites that robot's slot (counting
    an overwritten, never-taken one as ``dropped``); the service loop calls :meth:`take`.
    ``undeclare()`` before closing the session (``close`` does it too).
    """

    def __init__(self, session: zenoh.Session, key: str, counters: Counters) -> None:
        self.slots: LatestSlots[tuple[bytes, int]] = LatestSlots()
        self._counters = counters
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            robot = keys.robot_of(key)
        except ValueError:
            self._counters.on_rejected("bad_key", f"sample on unexpected key {key!r}")
            return
        self._counters.on_received(robot)
        if self.slots.put(robot, (sample.payload.to_bytes(), time.time_ns())):
            self._counters.on_dropped()

    def take(self, timeout: float | None = None) -> tuple[str, tuple[bytes, int]] | None:
        """(robot, (payload, receive time ns)) of the longest-waiting robot, or None."""
        return self.slots.take(timeout)

    def close(self) -> None:
        self.slots.close()
        with suppress(zenoh.ZError):
            self._sub.undeclare()


class Publishers:
    """One declared (express) publisher per key, made on first use (many robots)."""

    def __init__(self, session: zenoh.Session, encoding: zenoh.Encoding,
                 limit: int = 1024, priority: zenoh.Priority | None = None) -> None:
        self._session = session
        self._encoding = encoding
        self._limit = limit
        self._priority = priority
        self._pubs: dict[str, zenoh.Publisher] = {}

    def declare(self, key: str) -> zenoh.Publisher:
        """The publisher of ``key`` (declared now if new: do it at startup for a known key)."""
        pub = self._pubs.get(key)
        if pub is None:
            if len(self._pubs) >= self._limit:
                oldest = next(iter(self._pubs))
                with suppress(zenoh.ZError):
                    self._pubs.pop(oldest).undeclare()
            pub = self._session.declare_publisher(key, encoding=self._encoding, express=True,
                                                  priority=self._priority)
            self._pubs[key] = pub
        return pub

    def put(self, key: str, payload: bytes) -> None:
        self.declare(key).put(payload)

    def close(self) -> None:
        for pub in self._pubs.values():
            with suppress(zenoh.ZError):
                pub.undeclare()
        self._pubs.clear()


class ServiceShell:
    """The Zenoh entities every pipeline service (disparity, decide) declares, in order.

    On construction: the status queryable ``stereonav/<robot>/status/<service>``, a
    :class:`FreshestSubscriber` on ``in_key(robot)`` and per-robot :class:`Publishers`
    (``out_key(robot)`` declared at once for a fixed robot, so it is matched before the
    first frame). :meth:`own` adds entities of the service's own to undeclare at the end;
    :meth:`ready` declares the liveliness token last (alive means ready); :meth:`loop`
    serves the freshest samples until ``stop``. A context manager: everything is
    undeclared on exit.
    """

    def __init__(self, session: zenoh.Session, service: str, robot: str, *,
                 in_key: Callable[[str], str], out_key: Callable[[str], str],
                 encoding: zenoh.Encoding, counters: Counters,
                 params: dict[str, Any] | None = None,
                 extra: Callable[[], dict[str, Any]] | None = None,
                 priority: zenoh.Priority | None = None) -> None:
        self.session, self.service, self.robot = session, service, robot
        self.out_key = out_key
        self.pubs = Publishers(session, encoding, priority=priority)
        self._owned: list[Any] = [declare_status(session, keys.status_key(robot, service),
                                                 counters, params, extra=extra)]
        self.sub = FreshestSubscriber(session, in_key(robot), counters)
        self._owned.append(self.sub)
        if robot != keys.WILDCARD:
            self.pubs.declare(out_key(robot))

    def own(self, entity: Any) -> Any:
        """Undeclare ``entity`` with the rest at exit; returns it."""
        self._owned.append(entity)
        return entity

    def ready(self) -> None:
        """Declare the liveliness token ``stereonav/<robot>/alive/<service>``."""
        self._owned.append(declare_alive(self.session, self.robot, self.service))

    def publish(self, robot: str, payload: bytes) -> None:
        self.pubs.put(self.out_key(robot), payload)

    def loop(self, stop: threading.Event, handle: Callable[[str, bytes, int], Any], *,
             tick: Callable[[], Any] | None = None,
             timeout: Callable[[], float] | float = 0.1) -> None:
        """Until ``stop``: ``tick()``, then wait up to ``timeout`` (seconds, or a function
        giving them) for the freshest sample and ``handle(robot, payload, receive_ns)``."""
        while not stop.is_set():
            if tick is not None:
                tick()
            got = self.sub.take(timeout=timeout() if callable(timeout) else timeout)
            if got is not None:
                robot, (payload, recv_ns) = got
                handle(robot, payload, recv_ns)

    def close(self) -> None:
        undeclare_all(*reversed(self._owned))
        self._owned.clear()
        self.pubs.close()

    def __enter__(self) -> ServiceShell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def undeclare_all(*entities: Any) -> None:
    """Undeclare Zenoh entities (or close our wrappers), ignoring those already gone."""
    for entity in entities:
        if entity is None:
            continue
        with suppress(zenoh.ZError):
            if hasattr(entity, "close") and not hasattr(entity, "undeclare"):
                entity.close()
            else:
                entity.undeclare()
