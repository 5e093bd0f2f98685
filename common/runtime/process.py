"""Process setup every command shares, Zenoh or not: logging once, stop on SIGINT/SIGTERM,
errors to exit codes (:func:`run_main`), and the ``WIDTHxHEIGHT`` values of many flags.

Importing this module does not import Zenoh (about 0.25 s).
"""

from __future__ import annotations

import functools
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

from stereonav.common.errors import StereonavError, UsageError

log = logging.getLogger(__name__)

LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def setup_logging(verbose: int = 0, *, default: int = logging.INFO) -> None:
    """Configure logging once (stderr); ``verbose`` 1 = info, 2 = debug over ``default``.

    Zenoh's own log joins it when a session is opened
    (:func:`stereonav.common.bus.config.route_zenoh_log`).
    """
    level = default
    if verbose >= 2:
        level = logging.DEBUG
    elif verbose == 1:
        level = min(default, logging.INFO)
    logging.basicConfig(level=level, format=LOG_FORMAT)


#: the signals of a command that owns children: a closed terminal (SIGHUP) stops it cleanly
STOP_SIGNALS_WITH_HUP: tuple[int, ...] = (
    signal.SIGINT, signal.SIGTERM, *([signal.SIGHUP] if hasattr(signal, "SIGHUP") else []))


def install_stop_handlers(stop: threading.Event | None = None,
                          signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM),
                          ) -> threading.Event:
    """SIGINT/SIGTERM (or ``signals``) set the returned Event (a second one exits at once,
    code 130). A SIGHUP that is ignored (``nohup``) stays ignored.

    Only from the main thread (Python's rule); elsewhere the Event is returned unhooked.
    """
    stop = stop or threading.Event()
    if threading.current_thread() is not threading.main_thread():
        return stop

    def handler(signum: int, _frame: Any) -> None:
        if stop.is_set():
            os._exit(130)
        log.info("%s: stopping", signal.Signals(signum).name)
        stop.set()

    for sig in signals:
        if sig == getattr(signal, "SIGHUP", None) and signal.getsignal(sig) == signal.SIG_IGN:
            continue
        signal.signal(sig, handler)
    return stop


def run_until_signal(stop: threading.Event, tick: Callable[[], Any] | None = None,
                     period: float = 0.1) -> None:
    """Wait (calling ``tick`` every ``period`` s) until ``stop`` is set."""
    while not stop.wait(period):
        if tick is not None:
            tick()


def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``; UsageError for anything else."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise UsageError(f"size must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}") from None
    if w < 1 or h < 1:
        raise UsageError(f"size must be positive, got {text!r}")
    return w, h


def run_main(prog: str, body: Callable[[], int | None]) -> int:
    """Run a command's ``body`` and return its exit code (None: 0).

    This is the one place where stereonav's errors become what a person at the terminal
    sees: a :class:`~stereonav.common.errors.StereonavError` is one line on stderr,
    ``stereonav PROG: MESSAGE``, and the error's ``exit_code`` (2 for bad input, 1 for a
    failure); an OSError (a file that cannot be read or written, a full disk) is one line
    and 1; Ctrl-C is 130. Any other exception is a bug and propagates with its traceback.
    """
    try:
        code = body()
    except StereonavError as exc:
        _say(prog, str(exc))
        return exc.exit_code
    except OSError as exc:
        where = f" {exc.filename}" if exc.filename else ""
        _say(prog, f"cannot use{where}: {exc.strerror or exc}")
        return 1
    except KeyboardInterrupt:
        return 130
    return 0 if code is None else int(code)


def _say(prog: str, message: str) -> None:
    sys.stderr.write(f"stereonav {prog}: {message}\n")
    sys.stderr.flush()


# --------------------------------------------------------------------------- heap

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


@functools.cache
def _glibc() -> Any:
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        return libc if hasattr(libc, "mallopt") and hasattr(libc, "malloc_trim") else None
    except OSError:
        return None


#: buffers from this size on are mapped on their own by :func:`bound_heap`: above a
#: 640 x 480 pair payload (614 kB) and its images, so that the buffers a frame allocates
#: and frees (payload copy, gray and enhanced images, the map, its payload) are reused
#: from the heap frame after frame; mapped on their own they cost about 900 fresh pages
#: (minor faults) per 640 x 480 frame in the disparity service
MMAP_THRESHOLD = 4 << 20


def bound_heap(mmap_threshold: int = MMAP_THRESHOLD, trim_threshold: int = 8 << 20) -> bool:
    """Keep a service's memory where its work is (glibc; False elsewhere): every buffer of
    ``mmap_threshold`` bytes or more is mapped on its own and goes back to the system when
    freed, instead of glibc raising the threshold after the first big one and keeping ever
    larger ones in the heap; free heap above ``trim_threshold`` is returned at once, and
    :func:`trim_heap` (every few seconds) returns the free pages a burst leaves inside it.
    Smaller buffers, a frame's, are reused from the heap without fresh page faults."""
    libc = _glibc()
    if libc is None:
        return False
    return bool(libc.mallopt(_M_MMAP_THRESHOLD, mmap_threshold)
                and libc.mallopt(_M_TRIM_THRESHOLD, trim_threshold))


def trim_heap() -> None:
    """Give freed heap memory back to the system (glibc ``malloc_trim``; no-op elsewhere):
    services call it every few seconds, so a burst's leftovers do not stay resident."""
    libc = _glibc()
    if libc is not None:
        libc.malloc_trim(0)
