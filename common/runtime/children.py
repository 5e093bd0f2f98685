"""Child processes of a command (demo, laptop, benchmarks, tests): start, log, stop.

A :class:`Child` runs with its output in a log file; :func:`stop_all` stops a group,
SIGTERM first and SIGKILL after a grace period. :func:`free_port` finds a free loopback
port for a router.

Children that must not outlive their parent (``die_with_parent``: those of ``stereonav
laptop`` and ``stereonav demo``) get a parent-death signal, Linux's
``prctl(PR_SET_PDEATHSIG, SIGTERM)``: when the parent dies by any signal, SIGKILL
included, the kernel sends each child SIGTERM and it stops as on Ctrl-C. Elsewhere the
option does nothing (the parent still stops its children on every signal it can catch).
"""

from __future__ import annotations

import collections
import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, TextIO

__all__ = ["Child", "free_port", "parent_death_hook", "port_is_free", "stop_all"]

log = logging.getLogger(__name__)

#: prctl(2) option: the signal this process gets when its parent thread dies
PR_SET_PDEATHSIG = 1


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def port_is_free(port: int) -> bool:
    """Nothing listens on 127.0.0.1:``port`` (a port left in TIME_WAIT counts as free)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def parent_death_hook(sig: int = signal.SIGTERM) -> Callable[[], None] | None:
    """A ``preexec_fn`` that asks Linux to send ``sig`` to the child when its parent dies;
    None where there is no ``prctl`` (not Linux).

    libc is looked up here, in the parent, so that the child between fork and exec only
    makes the system call. If the parent is already gone by then, the child signals
    itself. The kernel watches the *thread* that started the child: start such children
    from a thread that lives as long as the parent (the main thread).
    """
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    prctl.argtypes = [ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong,
                      ctypes.c_ulong]
    prctl.restype = ctypes.c_int
    parent = os.getpid()

    def hook() -> None:
        prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0)
        if os.getppid() != parent:
            os.kill(os.getpid(), sig)

    return hook


class Child:
    """A child process, started at once.

    By default ``python -m stereonav.tools.cli NAME ARGS``; ``argv`` gives any other
    command. Its output (stdout + stderr) goes to ``log_path``, or ``log_dir/NAME.log``, or,
    with neither, to this process's own stdout and stderr. ``new_group``: the child gets a
    process group of its own, so a terminal's Ctrl-C reaches only the parent, which then
    stops each child exactly once. ``die_with_parent``: the child gets SIGTERM when this
    process dies, however (:func:`parent_death_hook`; Linux). ``echo``: each line of the
    output is also written to that stream, after ``prefix`` (the launcher's
    ``camera    | ...``), by a thread of this process; the log file, if any, still gets it all.
    """

    #: lines of output kept in memory for :meth:`text` when echoing without a log file
    TAIL_LINES = 2000

    def __init__(self, name: str, args: Sequence[str] = (), log_dir: Path | None = None, *,
                 argv: Sequence[str] | None = None, log_path: Path | None = None,
                 env: dict[str, str] | None = None, cwd: Path | None = None,
                 new_group: bool = False, die_with_parent: bool = False,
                 echo: TextIO | None = None, prefix: str = "") -> None:
        self.name = name
        self.argv = (list(argv) if argv is not None
                     else [sys.executable, "-m", "stereonav.tools.cli", name, *args])
        if log_path is None and log_dir is not None:
            log_path = log_dir / f"{name}.log"
        self.log_path = log_path
        self._log = open(log_path, "wb") if log_path is not None else None  # closed in stop()
        self._tail: collections.deque[str] = collections.deque(maxlen=self.TAIL_LINES)
        self._reader: threading.Thread | None = None
        if env is None:
            env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        out: int | IO[bytes] | None = self._log
        if echo is not None:
            out = subprocess.PIPE
        self.popen = subprocess.Popen(
            self.argv, stdout=out,
            stderr=subprocess.STDOUT if out is not None else None,
            env=env, cwd=cwd, stdin=subprocess.DEVNULL, process_group=0 if new_group else None,
            preexec_fn=parent_death_hook() if die_with_parent else None)
        if echo is not None:
            self._reader = threading.Thread(target=self._pump, args=(echo, prefix),
                                            name=f"echo-{name}", daemon=True)
            self._reader.start()

    def _pump(self, echo: TextIO, prefix: str) -> None:
        """Copy the child's output, line by line, to the log file and to ``echo``."""
        assert self.popen.stdout is not None
        for raw in iter(self.popen.stdout.readline, b""):
            if self._log is not None and not self._log.closed:
                self._log.write(raw)
                self._log.flush()
            line = raw.decode(errors="replace").rstrip("\n")
            if self._log is None:
                self._tail.append(line)
            try:
                echo.write(f"{prefix}{line}\n")
                echo.flush()
            except (OSError, ValueError):     # a closed terminal or pipe: keep the log only
                pass
        self.popen.stdout.close()

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def text(self) -> str:
        """The output so far (``\r`` kept, e.g. of a progress bar); without a log file the
        last echoed lines, or empty when the child writes to our own output."""
        if self._log is None or self.log_path is None:
            return "".join(f"{line}\n" for line in list(self._tail))
        if not self._log.closed:
            self._log.flush()
        try:
            return self.log_path.read_bytes().decode(errors="replace")
        except OSError:
            return ""

    def wait(self, timeout: float) -> int:
        return self.popen.wait(timeout)

    def terminate(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)

    def stop(self, timeout: float = 3.0) -> int:
        """SIGTERM, wait ``timeout``, then SIGKILL. Returns the exit code."""
        self.terminate()
        try:
            self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            log.warning("%s (pid %d) did not stop in %.0f s: killing it", self.name, self.pid,
                        timeout)
            self.popen.kill()
            self.popen.wait(5)
        if self._reader is not None:
            self._reader.join(2.0)   # the rest of its output, unless a grandchild holds it
        if self._log is not None:
            self._log.close()
        return self.popen.returncode

    def kill9(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGKILL)
            self.popen.wait(5)


def stop_all(children: Sequence[Child], grace: float = 3.0) -> None:
    """SIGTERM to every child at once, then wait for each (the last started first) and
    SIGKILL those still running after ``grace`` seconds."""
    for child in children:
        child.terminate()
    for child in reversed(children):
        child.stop(grace)
