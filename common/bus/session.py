"""Opening a Zenoh session that signals can interrupt, and undeclaring what it declared."""


from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import suppress
from typing import Any

import zenoh

from stereonav.common.bus.config import describe, route_zenoh_log, short_error
from stereonav.common.bus.errors import BusError
from stereonav.common.logic.process import install_stop_handlers

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- session

def open_session(conf: zenoh.Config, stop: threading.Event | None = None, *,
                 what: str = "zenoh", timeout: float | None = None) -> zenoh.Session | None:
    """``zenoh.open(conf)`` in a helper thread, so SIGINT/SIGTERM still work while a client
    waits for its router. None when ``stop`` was set first or after ``timeout`` seconds;
    BusError if opening fails."""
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
