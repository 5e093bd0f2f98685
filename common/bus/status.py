"""A service's status queryable and liveliness token, and asking for both."""


from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import zenoh

from stereonav.common.bus.config import zenoh_config
from stereonav.common.bus.errors import BusError
from stereonav.common.bus.session import open_session
from stereonav.common.logic.counters import Counters
from stereonav.common.wire import keys

log = logging.getLogger(__name__)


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


def instance_id(session: zenoh.Session) -> str:
    """This process's instance id in its token keys: its Zenoh session id (hex)."""
    return str(session.info.zid())


def declare_alive(session: zenoh.Session, robot: str, service: str) -> zenoh.LivelinessToken:
    """The liveliness token ``stereonav/<robot>/alive/<service>/<instance>`` (``robot``
    may be ``*``): a key of its own, so a watcher sees this process go away whatever else
    declares a token for the same service (Zenoh merges tokens of one key)."""
    return session.liveliness().declare_token(
        keys.alive_key(robot, service, instance_id(session)))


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
    """Wait until every liveliness key in ``tokens`` (``stereonav/<robot>/alive/<service>``)
    is alive, by any instance; returns those still missing after ``timeout`` (empty set:
    all up). A token with ``*`` for robot counts for any."""
    wanted = set(tokens)
    deadline = time.monotonic() + timeout
    while True:
        alive = {keys.service_token(str(r.ok.key_expr)) for r in session.liveliness().get(
            keys.alive_pattern(), timeout=1.0) if r.ok is not None}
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




def live_robots(session: zenoh.Session, timeout: float = 1.0) -> dict[str, list[str]]:
    """robot -> its live services (sorted), from the liveliness tokens on the bus; a
    many-robot service (token robot ``*``) is listed under ``*``."""
    robots: dict[str, set[str]] = {}
    for reply in session.liveliness().get(keys.alive_pattern(), timeout=timeout):
        if reply.ok is None:
            continue
        parts = str(reply.ok.key_expr).split("/")
        if len(parts) >= 4 and parts[0] == keys.PREFIX and parts[2] == keys.ALIVE:
            robots.setdefault(parts[1], set()).add(parts[3])
    return {robot: sorted(services) for robot, services in sorted(robots.items())}


def describe_robots(robots: dict[str, list[str]]) -> str:
    """``"live robots here: r1 (camera, decide), r2 (drive)"``, or that there is none."""
    if not robots:
        return "no robot is live here (no stereonav service has a liveliness token)"
    return "live robots here: " + ", ".join(f"{robot} ({', '.join(services)})"
                                            for robot, services in robots.items())


class AliveWatcher:
    """The launcher's readiness check (:class:`stereonav.common.runtime.launch.Watcher`): a
    client session of its own to ``endpoints`` (``config_file``: e.g. the pipeline's TLS
    identity), asking which services' tokens are missing. BusError when the router cannot
    be reached within ``timeout``."""

    def __init__(self, endpoints: Sequence[str], config_file: str | None = None, *,
                 stop: threading.Event | None = None, timeout: float = 20.0) -> None:
        self._owned = True
        conf = zenoh_config("client", list(endpoints), (), config_file)
        session = open_session(conf, stop, what="launcher", timeout=timeout)
        if session is None and not (stop is not None and stop.is_set()):
            raise BusError(f"launcher: no router answers at {', '.join(endpoints)}")
        self.session = session

    @classmethod
    def on(cls, session: zenoh.Session | None) -> AliveWatcher:
        """A watcher on a session the caller already has (and keeps: close() leaves it);
        with None, every service counts as missing."""
        watcher = cls.__new__(cls)
        watcher.session, watcher._owned = session, False
        return watcher

    def missing(self, wanted: Sequence[tuple[str, str]], timeout: float,
                stop: threading.Event) -> set[tuple[str, str]]:
        if self.session is None:
            return set(wanted)
        tokens = {keys.alive_key(robot, service): (robot, service) for robot, service in wanted}
        return {tokens[t] for t in wait_alive(self.session, tokens, timeout, stop)}

    def close(self) -> None:
        if self.session is not None and self._owned:
            self.session.close()
        self.session = None
