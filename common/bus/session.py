"""Opening a Zenoh session that signals can interrupt, and undeclaring what it declared."""


from __future__ import annotations

import json
import logging
import socket
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import suppress
from typing import Any

import zenoh

from stereonav.common.bus.config import describe, route_zenoh_log, short_error
from stereonav.common.bus.errors import BusError
from stereonav.common.runtime.process import install_stop_handlers

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- diagnosis
# One wording for every "no router" problem: "the router at ENDPOINT: CAUSE", where CAUSE
# comes from a TCP probe of the endpoint (services log it while waiting, tools end on it).

#: bytes no Zenoh or TLS peer accepts: a TLS listener answers them with an alert record
_PROBE = b"stereonav-probe\r\n"
_TLS_ALERT = 0x15


def _host_port(endpoint: str) -> tuple[str, str, int] | None:
    proto, _, rest = endpoint.partition("/")
    address = rest.split("?", 1)[0].split("#", 1)[0]
    host, colon, port = address.rpartition(":")
    if proto not in ("tcp", "tls") or not colon or not port.isdigit():
        return None
    return proto, host.strip("[]"), int(port)


def endpoint_problem(endpoint: str, timeout: float = 0.5) -> str:
    """Why no Zenoh session opens to ``endpoint``, as far as a TCP probe can tell:
    ``"the router at tcp/H:P: nothing listens on H:P (...)"`` and the like."""
    parsed = _host_port(endpoint)
    head = f"the router at {endpoint}"
    if parsed is None:
        return f"{head}: it does not answer"
    proto, host, port = parsed
    where = f"{host}:{port}"
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.settimeout(timeout)
            try:
                sock.sendall(_PROBE)
                answer = sock.recv(8)
            except OSError:            # a timeout: a plain Zenoh peer waits for its hello
                answer = b""
    except socket.gaierror:
        return f"{head}: the name {host} does not resolve (a typo, or no DNS/mDNS entry)"
    except ConnectionRefusedError:
        return (f"{head}: nothing listens on {where} (is `stereonav router` running there, "
                "on that port?)")
    except OSError:
        return (f"{head}: {where} does not answer (wrong address, a firewall, or the "
                "machine is off or on another network)")
    tls = answer[:1] == bytes([_TLS_ALERT])
    if proto == "tcp" and tls:
        return (f"{head}: a TLS router listens on {where}; connect with tls/{where} and "
                "your identity's config (--config DIR/<name>.json5 of stereonav certs)")
    if proto == "tls" and not tls:
        return (f"{head}: {where} does not speak TLS (a plain router? connect with "
                f"tcp/{where})")
    if proto == "tls":
        return (f"{head}: the TLS session was refused (the router's certificate must name "
                f"{host}: stereonav certs --hosts; both certificates must be of one CA; "
                "run the router with -v to see why)")
    return (f"{head}: {where} accepts connections but no Zenoh session opened (another "
            "program on that port, or a router still starting)")


def router_problem(conf: zenoh.Config) -> str:
    """:func:`endpoint_problem` of each endpoint ``conf`` connects to ("; "-joined), or
    what to pass when it connects nowhere (scouting found no router)."""
    raw = json.loads(conf.get_json("connect/endpoints") or "[]")
    if isinstance(raw, dict):
        raw = [e for v in raw.values() if isinstance(v, list) for e in v]
    endpoints = [str(e) for e in raw] if isinstance(raw, list) else []
    if not endpoints:
        return ("the router: none found by scouting on this network (pass --connect "
                "tcp/ROBOT:7447)")
    return "; ".join(endpoint_problem(e) for e in endpoints[:4])


def _is_connect_failure(exc: BaseException) -> bool:
    return "Unable to connect" in str(exc)


# --------------------------------------------------------------------------- session

def open_session(conf: zenoh.Config, stop: threading.Event | None = None, *,
                 what: str = "zenoh", timeout: float | None = None,
                 hint: str = "") -> zenoh.Session | None:
    """``zenoh.open(conf)`` in a helper thread, so SIGINT/SIGTERM still work while a client
    waits for its router. None when ``stop`` was set first or after ``timeout`` seconds;
    BusError if opening fails ("cannot reach the router at ENDPOINT: CAUSE" when Zenoh
    gave up connecting). Still waiting after 2 s, it logs a warning once: "WHAT: waiting
    for the router at ENDPOINT: CAUSE" (:func:`router_problem`). ``hint`` ends the "cannot
    reach" error (a tool's default router: where it looked, how to point it elsewhere)."""
    route_zenoh_log()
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
            threading.Thread(target=_tell_waiting, args=(conf, what, thread), daemon=True,
                             name="zenoh-diagnose").start()
            told = True
    if "error" in box:
        if _is_connect_failure(box["error"]):
            raise BusError(f"cannot reach {router_problem(conf)}{hint}")
        raise BusError(f"cannot open a zenoh session ({describe(conf)}): "
                       f"{short_error(box['error'])}")
    session = box["session"]
    if stop is not None and stop.is_set():
        session.close()
        return None
    return session


def _tell_waiting(conf: zenoh.Config, what: str, opening: threading.Thread) -> None:
    """The waiting warning, from a probe off the waiting loop (it may take a second)."""
    problem = router_problem(conf)
    if opening.is_alive():
        log.warning("%s: waiting for %s; still trying", what, problem)


def run_session(conf: zenoh.Config, body: Callable[[zenoh.Session, threading.Event], int | None],
                *, what: str, stop: threading.Event | None = None,
                before_open: Callable[[], Any] | None = None,
                timeout: float | None = None, hint: str = "") -> int:
    """The tail of every ``main`` that opens a session, as an exit code.

    Installs the SIGINT/SIGTERM handlers (on ``stop``), runs ``before_open()`` (e.g. a
    warm-up), opens the session (interruptible while waiting for the router, see
    :func:`open_session`) and runs ``body(session, stop)`` inside ``with session``:
    returns its exit code (None: 0); 0 when stopped before the session was open (or after
    ``timeout``). Raises BusError when the session cannot be opened: the CLI prints it
    as its one-line error and exits 1 (``hint`` ends a "cannot reach" one).
    """
    stop = install_stop_handlers(stop)
    if before_open is not None:
        before_open()
    session = open_session(conf, stop, what=what, timeout=timeout, hint=hint)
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
    # zenoh's stub says bool; at run time it is a MatchingStatus with .matching
    while not any(p.matching_status.matching for p in publishers):  # type: ignore[attr-defined]
        if stop.wait(0.01):
            return False
        if deadline is not None and time.monotonic() >= deadline:
            return False
        if not told and time.monotonic() - started > 1.0:
            log.info("waiting for a subscriber on %s",
                     ", ".join(str(p.key_expr) for p in publishers))
            told = True
    return True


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
