"""One launcher: a pipeline described in a TOML file, started, watched and stopped.

A pipeline file says which services run, where they connect and with which flags
(docs/deploy.md, "Pipelines"; ``deploy/pipelines/`` ships the robot's and the laptop's)::

    [pipeline]
    robot = "robot"                    # --robot of every service (default "robot")
    # connect = ["tcp/robot.local:7447"]   default: the router below, on loopback
    # config = "../zenoh/robot.json5"      --config of every service (relative to this file)
    # mode = "client"                      --mode of every service
    ready_timeout_s = 120              # how long services may take to declare their token
    stop_grace_s = 5                   # SIGTERM, then SIGKILL after this long

    [router]                           # leave it out to use a router that already runs
    listen = ["tcp/0.0.0.0:7447"]      # port 0: a free one

    [services.disparity]               # the table's name: the instance (log prefix)
    flags = { max-disparity = 64 }     # --max-disparity 64; true: the bare flag
    [services.decide]
    [services.camera]
    after = ["disparity", "decide"]    # started once those are alive
    flags = { source = "sample", fps = 10 }
    on_exit = "stop"                   # its end ends the pipeline (default; or "ignore")

Each service is ``stereonav COMMAND`` (``command``, default the table's name) with
``--robot``, ``--connect``, ``--mode``, ``--config`` from the pipeline (or its own keys of
the same names), then its ``flags`` (``--name value``; a list repeats the flag), then
``args`` verbatim. ``ready``: ``"alive"`` (wait for its liveliness token; the default for
camera, disparity, decide and drive) or ``"started"``. ``env``: extra environment.

:func:`load_pipeline` reads a file with bounds (its size, the number of services, the
length of every value); a bad file is one :class:`PipelineError` naming the file and key.
:class:`Launch` starts the router (and waits for its port), then the services in file
order (each after those its ``after`` names are ready), waits for every ``alive`` token
through a :class:`Watcher` the caller gives (the library's Zenoh side is the bus:
``stereonav.common.bus.status.AliveWatcher``), streams each child's output prefixed by its
name, supervises them and stops them in reverse order, the router last. Children get a
process group of their own and a parent-death signal (:mod:`.children`): they stop when
the launcher dies, SIGKILL included (Linux).
"""

from __future__ import annotations

import logging
import math
import os
import re
import socket
import sys
import threading
import time
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, TextIO

from stereonav.common.runtime.children import Child, free_port, port_is_free
from stereonav.common.runtime.errors import LaunchError, PipelineError

__all__ = ["LIVE_SERVICES", "Launch", "Pipeline", "Router", "Service", "Watcher",
           "connect_endpoints", "load_pipeline", "parse_pipeline", "pipeline_from_dict"]

log = logging.getLogger(__name__)

#: the services that declare a liveliness token (``ready = "alive"`` by default)
LIVE_SERVICES = frozenset({"camera", "disparity", "decide", "drive"})
READY = ("alive", "started")
ON_EXIT = ("stop", "ignore")
#: bounds of a pipeline file
MAX_FILE_BYTES = 64 * 1024
MAX_SERVICES = 32
MAX_ITEMS = 64
MAX_TEXT = 4096
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_-]{0,63}")
_FLAG = re.compile(r"[a-z0-9][a-z0-9-]{0,63}")
_ENV = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,127}")


@dataclass(frozen=True)
class Router:
    """The pipeline's router: ``stereonav router --listen ...`` (``config``, ``args``)."""

    listen: tuple[str, ...] = ("tcp/127.0.0.1:7447",)
    config: str | None = None
    args: tuple[str, ...] = ()


@dataclass(frozen=True)
class Service:
    """One child: ``stereonav COMMAND`` with its flags (see the module docstring)."""

    name: str
    command: str = ""
    flags: tuple[tuple[str, Any], ...] = ()
    args: tuple[str, ...] = ()
    robot: str | None = None
    connect: tuple[str, ...] | None = None
    mode: str | None = None
    config: str | None = None
    after: tuple[str, ...] = ()
    ready: str = ""
    on_exit: str = "stop"
    env: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if not self.command:
            object.__setattr__(self, "command", self.name)
        if not self.ready:
            object.__setattr__(self, "ready",
                               "alive" if self.command in LIVE_SERVICES else "started")


@dataclass(frozen=True)
class Pipeline:
    """A router (or none) and services, in start order."""

    services: tuple[Service, ...]
    router: Router | None = None
    robot: str = "robot"
    connect: tuple[str, ...] = ()
    mode: str | None = None
    config: str | None = None
    ready_timeout_s: float = 120.0
    stop_grace_s: float = 5.0
    name: str = "pipeline"

    def service(self, name: str) -> Service:
        for s in self.services:
            if s.name == name:
                return s
        raise KeyError(name)

    def argv(self, service: Service, connect: Sequence[str]) -> list[str]:
        """The command line after ``stereonav``: ``COMMAND --robot .. --connect .. ARGS``."""
        out = [service.command]
        robot = service.robot if service.robot is not None else self.robot
        if robot:
            out += ["--robot", robot]
        for endpoint in service.connect if service.connect is not None else connect:
            out += ["--connect", endpoint]
        mode = service.mode or self.mode
        if mode:
            out += ["--mode", mode]
        config = service.config or self.config
        if config:
            out += ["--config", config]
        for name, value in service.flags:
            out += _flag_args(name, value)
        return out + list(service.args)


def _flag_args(name: str, value: Any) -> list[str]:
    if value is True:
        return [f"--{name}"]
    if value is False:
        return []
    if isinstance(value, list | tuple):
        return [a for v in value for a in _flag_args(name, v)]
    if isinstance(value, float):
        return [f"--{name}", f"{value:g}"]
    return [f"--{name}", str(value)]


def connect_endpoints(listen: Iterable[str]) -> list[str]:
    """Where a local process reaches a router listening on ``listen``: ``0.0.0.0`` and
    ``[::]`` become loopback, interface suffixes (``#iface=``) go."""
    out = []
    for endpoint in listen:
        endpoint = endpoint.split("#", 1)[0]
        proto, _, address = endpoint.partition("/")
        host, sep, port = address.rpartition(":")
        if sep and host in ("0.0.0.0", "[::]", ""):
            host = "127.0.0.1" if host != "[::]" else "[::1]"
        out.append(f"{proto}/{host}:{port}" if sep else endpoint)
    return out


# ------------------------------------------------------------------------------ parsing


def load_pipeline(path: str | os.PathLike[str]) -> Pipeline:
    """Read and check a pipeline file (PipelineError, one line, naming file and key)."""
    path = Path(path)
    where = str(path)
    try:
        size = path.stat().st_size
        if size > MAX_FILE_BYTES:
            raise PipelineError(f"{where}: {size} bytes; a pipeline file is at most "
                                f"{MAX_FILE_BYTES // 1024} KiB")
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise PipelineError(f"no pipeline file {where}") from None
    except IsADirectoryError:
        raise PipelineError(f"{where} is a folder, not a pipeline file") from None
    except UnicodeDecodeError:
        raise PipelineError(f"{where}: not UTF-8 text") from None
    except OSError as exc:
        raise PipelineError(f"cannot read {where}: {exc.strerror}") from None
    return parse_pipeline(text, where, base=path.parent)


def parse_pipeline(text: str, where: str = "<pipeline>", *, base: Path | None = None
                   ) -> Pipeline:
    """A pipeline from TOML text; relative ``config`` paths are taken from ``base``."""
    if len(text) > MAX_FILE_BYTES:
        raise PipelineError(f"{where}: longer than {MAX_FILE_BYTES // 1024} KiB")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise PipelineError(f"{where}: not valid TOML: {exc}") from None
    return pipeline_from_dict(data, where, base=base)


class _Keys:
    """Typed reads from one table, each error naming ``file: dotted.key``."""

    def __init__(self, table: Any, where: str, path: str) -> None:
        self.where, self.path = where, path
        if not isinstance(table, dict):
            self.fail("", "must be a table")
        self.table: dict[str, Any] = table

    def fail(self, key: str, message: str) -> None:
        dotted = ".".join(p for p in (self.path, key) if p)
        raise PipelineError(f"{self.where}: {dotted or 'the file'}: {message}")

    def only(self, allowed: Iterable[str]) -> None:
        unknown = sorted(set(self.table) - set(allowed))
        if unknown:
            self.fail(unknown[0], f"unknown key (known: {', '.join(sorted(allowed))})")

    def text(self, key: str, default: str | None = None, *,
             choices: Sequence[str] = ()) -> str | None:
        value = self.table.get(key, default)
        if value is None:
            return None
        if not isinstance(value, str) or not value or len(value) > MAX_TEXT:
            self.fail(key, f"must be a non-empty string of at most {MAX_TEXT} characters")
        if choices and value not in choices:
            self.fail(key, f"must be one of {', '.join(choices)}, got {value!r}")
        return value

    def texts(self, key: str) -> tuple[str, ...] | None:
        value = self.table.get(key)
        if value is None:
            return None
        if isinstance(value, str):
            value = [value]
        if (not isinstance(value, list) or len(value) > MAX_ITEMS
                or not all(isinstance(v, str) and 0 < len(v) <= MAX_TEXT for v in value)):
            self.fail(key, f"must be a list of at most {MAX_ITEMS} non-empty strings")
        return tuple(value)

    def number(self, key: str, default: float, low: float, high: float) -> float:
        value = self.table.get(key, default)
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not math.isfinite(value) or not low <= value <= high):
            self.fail(key, f"must be a number from {low:g} to {high:g}")
        return float(value)

    def name(self, key: str, value: str) -> str:
        if not _NAME.fullmatch(value):
            self.fail(key, "must be a name of letters, digits, '-' and '_' (a letter first)")
        return value

    def path_of(self, key: str, base: Path | None) -> str | None:
        value = self.text(key)
        if value is None or base is None:
            return value
        p = Path(value).expanduser()
        return str(p if p.is_absolute() else (base / p).resolve())


def _flags(keys: _Keys) -> tuple[tuple[str, Any], ...]:
    table = keys.table.get("flags", {})
    sub = _Keys(table, keys.where, f"{keys.path}.flags")
    if len(sub.table) > MAX_ITEMS:
        sub.fail("", f"at most {MAX_ITEMS} flags")
    out = []
    for name, value in sub.table.items():
        if not _FLAG.fullmatch(name):
            sub.fail(name, "a flag is written without its dashes, in lower case "
                           "(max-disparity = 64)")
        if name in ("robot", "connect", "mode", "config"):
            sub.fail(name, f"give {name} as a key of the service or of [pipeline], "
                           "not as a flag")
        items = value if isinstance(value, list) else [value]
        if len(items) > MAX_ITEMS or not all(
                (isinstance(v, str | bool | int) or (isinstance(v, float) and math.isfinite(v)))
                and len(str(v)) <= MAX_TEXT for v in items):
            sub.fail(name, "must be a string, number, boolean or a list of them")
        out.append((name, tuple(value) if isinstance(value, list) else value))
    return tuple(out)


def pipeline_from_dict(data: Mapping[str, Any], where: str = "<pipeline>", *,
                       base: Path | None = None) -> Pipeline:
    """A pipeline from parsed TOML (the file's tables), checked key by key."""
    top = _Keys(dict(data), where, "")
    top.only(("pipeline", "router", "services"))
    head = _Keys(top.table.get("pipeline", {}), where, "pipeline")
    head.only(("name", "robot", "connect", "mode", "config", "ready_timeout_s",
               "stop_grace_s"))
    router = None
    if "router" in top.table:
        r = _Keys(top.table["router"], where, "router")
        r.only(("listen", "config", "args"))
        router = Router(listen=r.texts("listen") or Router.listen,
                        config=r.path_of("config", base), args=r.texts("args") or ())
    services_table = _Keys(top.table.get("services", {}), where, "services")
    if not services_table.table:
        services_table.fail("", "a pipeline needs at least one service ([services.NAME])")
    if len(services_table.table) > MAX_SERVICES:
        services_table.fail("", f"at most {MAX_SERVICES} services")
    services: list[Service] = []
    for name, table in services_table.table.items():
        services_table.name(name, name)
        if name == "router":
            services_table.fail(name, "the router is the [router] table, not a service")
        s = _Keys(table, where, f"services.{name}")
        s.only(("command", "flags", "args", "robot", "connect", "mode", "config", "after",
                "ready", "on_exit", "env"))
        command = s.text("command", name) or name
        s.name("command", command)
        after = s.texts("after") or ()
        earlier = {x.name for x in services}
        for other in after:
            if other not in earlier:
                s.fail("after", f"{other!r} is not a service above this one "
                                f"(services start in file order)")
        env_table = _Keys(s.table.get("env", {}), where, f"services.{name}.env")
        for key, value in env_table.table.items():
            if not _ENV.fullmatch(key) or not isinstance(value, str) or len(value) > MAX_TEXT:
                env_table.fail(key, "must be NAME = \"text\"")
        services.append(Service(
            name=name, command=command, flags=_flags(s), args=s.texts("args") or (),
            robot=s.text("robot"), connect=s.texts("connect"),
            mode=s.text("mode", choices=("client", "peer")),
            config=s.path_of("config", base), after=after,
            ready=(s.text("ready", choices=READY) or "") if "ready" in s.table else "",
            on_exit=s.text("on_exit", "stop", choices=ON_EXIT) or "stop",
            env=tuple(env_table.table.items())))
    return Pipeline(
        services=tuple(services), router=router,
        robot=head.text("robot", "robot") or "robot",
        connect=head.texts("connect") or (),
        mode=head.text("mode", choices=("client", "peer")),
        config=head.path_of("config", base),
        ready_timeout_s=head.number("ready_timeout_s", 120.0, 1.0, 3600.0),
        stop_grace_s=head.number("stop_grace_s", 5.0, 0.1, 120.0),
        name=head.text("name", Path(where).stem) or "pipeline")


# ------------------------------------------------------------------------------ launching


class Watcher(Protocol):
    """Readiness through the bus: which of ``(robot, service)`` are not alive yet."""

    def missing(self, wanted: Sequence[tuple[str, str]], timeout: float,
                stop: threading.Event) -> set[tuple[str, str]]: ...

    def close(self) -> None: ...


@dataclass
class _Started:
    service: Service
    child: Child
    ready: bool = False


@dataclass
class Launch:
    """A running pipeline; a context manager that always tears it down.

    ``watch(endpoints)`` opens the :class:`Watcher` once the router is up (None: ``alive``
    services count as ready once started, a warning says so). ``echo``: the stream the
    children's output goes to, each line after ``name | ``; None keeps it in the log files
    only (``log_dir/NAME.log``; with neither, the children write to our own output).
    ``child_type``: the :class:`Child` class to make (tests add helpers to theirs).
    """

    pipeline: Pipeline
    watch: Any = None
    echo: TextIO | None = None
    log_dir: Path | None = None
    stop: threading.Event = field(default_factory=threading.Event)
    child_type: type[Child] = Child
    cwd: Path | None = None
    started: list[_Started] = field(default_factory=list, init=False)
    endpoints: list[str] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        self.router: Child | None = None
        self._watcher: Watcher | None = None
        self._width = max([6, *(len(s.name) for s in self.pipeline.services)])
        if self.pipeline.router is not None:
            listen = [self._free(e) for e in self.pipeline.router.listen]
            self.pipeline = replace(self.pipeline,
                                    router=replace(self.pipeline.router, listen=tuple(listen)))
        self.endpoints = list(self.pipeline.connect) or (
            connect_endpoints(self.pipeline.router.listen) if self.pipeline.router else [])

    @staticmethod
    def _free(endpoint: str) -> str:
        """``tcp/127.0.0.1:0`` -> a free port; a busy loopback port is a LaunchError."""
        proto, _, address = endpoint.partition("/")
        host, sep, port = address.split("#", 1)[0].rpartition(":")
        if not sep or not port.isdigit() or proto not in ("tcp", "tls", "quic", "udp", "ws"):
            return endpoint
        if int(port) == 0:
            return f"{proto}/{host}:{free_port()}"
        if host in ("127.0.0.1", "localhost", "0.0.0.0") and not port_is_free(int(port)):
            raise LaunchError(f"port {port} is in use: another router (or an old pipeline) "
                              f"listens there; stop it or choose another port in [router]")
        return endpoint

    # -- children
    def _spawn(self, name: str, argv: list[str], env: Mapping[str, str] | None = None
               ) -> Child:
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **dict(env or {})}
        prefix = f"{name:<{self._width}} | "
        return self.child_type(
            name, argv=[sys.executable, "-m", "stereonav.tools.cli", *argv],
            log_path=(self.log_dir / f"{name}.log") if self.log_dir else None,
            env=full_env, cwd=self.cwd, new_group=True, die_with_parent=True,
            echo=self.echo, prefix=prefix)

    def start_router(self, timeout: float = 20.0) -> None:
        """Start the router and wait until its TCP ports accept connections."""
        r = self.pipeline.router
        if r is None or self.router is not None:
            return
        argv = ["router"]
        for endpoint in r.listen:
            argv += ["--listen", endpoint]
        if r.config:
            argv += ["--config", r.config]
        self.router = self._spawn("router", argv + list(r.args))
        log.info("started router pid=%d: stereonav %s", self.router.pid, " ".join(argv))
        deadline = time.monotonic() + timeout
        for endpoint in connect_endpoints(r.listen):
            proto, _, address = endpoint.partition("/")
            host, _, port = address.rpartition(":")
            if proto not in ("tcp", "tls", "ws") or not port.isdigit():
                continue
            while not _accepts(host.strip("[]"), int(port)):
                if self.router.popen.poll() is not None:
                    code = self.router.popen.returncode
                    raise LaunchError(f"the router exited with code {code} before listening "
                                      f"on {endpoint}{self._tail(self.router)}")
                if self.stop.is_set():
                    return
                if time.monotonic() > deadline:
                    raise LaunchError(f"the router does not listen on {endpoint} after "
                                      f"{timeout:g} s{self._tail(self.router)}")
                time.sleep(0.02)

    def _tail(self, child: Child) -> str:
        if self.echo is not None:
            return " (its output is above)"
        text = child.text().strip()
        return f":\n{text[-3000:]}" if text else ""

    def add(self, service: Service) -> None:
        """Add a service to the pipeline (started by the next :meth:`start`)."""
        if any(s.name == service.name for s in self.pipeline.services):
            raise PipelineError(f"a service named {service.name!r} is already in the pipeline")
        self.pipeline = replace(self.pipeline, services=(*self.pipeline.services, service))
        self._width = max(self._width, len(service.name))

    def start(self, names: Iterable[str] | None = None, *, wait: bool = True,
              router: bool = True) -> None:
        """Start the router if need be (unless ``router`` is false), then the given services
        (default: all not yet started) in pipeline order, each once those its ``after``
        names are ready; with ``wait``, return when every one started is ready (LaunchError
        if not in time)."""
        if router:
            self.start_router()
        wanted = None if names is None else set(names)
        running = {s.service.name for s in self.started}
        for service in self.pipeline.services:
            if service.name in running or (wanted is not None and service.name not in wanted):
                continue
            if self.stop.is_set():
                return
            self.wait_ready(service.after)
            argv = self.pipeline.argv(service, self.endpoints)
            child = self._spawn(service.name, argv, dict(service.env))
            log.info("started %s pid=%d: stereonav %s", service.name, child.pid,
                     " ".join(argv))
            self.started.append(_Started(service, child))
        if wait:
            self.wait_ready([s.service.name for s in self.started])

    def restart(self, name: str, *, wait: bool = True) -> None:
        """Stop the started service ``name`` and start it afresh (a new process: none of
        the old one's state), with the same command line; with ``wait``, until it is
        ready again."""
        old = [s for s in self.started if s.service.name == name]
        if not old:
            raise KeyError(name)
        old[0].child.stop(self.pipeline.stop_grace_s)
        self.started.remove(old[0])
        self.start([name], wait=False, router=False)
        if wait:
            self.wait_ready([name])

    def child(self, name: str) -> Child:
        if name == "router" and self.router is not None:
            return self.router
        for s in self.started:
            if s.service.name == name:
                return s.child
        raise KeyError(name)

    def _watch(self) -> Watcher | None:
        if self._watcher is None and self.watch is not None:
            self._watcher = self.watch(self.endpoints)
        return self._watcher

    def wait_ready(self, names: Iterable[str], timeout: float | None = None) -> None:
        """Until the named (started) services are ready: ``alive`` ones by their token."""
        pending = [s for s in self.started if s.service.name in set(names) and not s.ready]
        if not pending:
            return
        timeout = self.pipeline.ready_timeout_s if timeout is None else timeout
        deadline = time.monotonic() + timeout
        watcher = self._watch()
        for s in pending:
            if s.service.ready != "alive" or watcher is None:
                if s.service.ready == "alive":
                    log.warning("no watcher: %s counts as ready once started", s.service.name)
                s.ready = True
        while True:
            pending = [s for s in pending if not s.ready]
            for s in pending:
                code = s.child.popen.poll()
                if code is not None:
                    raise LaunchError(f"{s.service.name} exited with code {code} before it "
                                      f"was ready{self._tail(s.child)}")
            if not pending or self.stop.is_set():
                return
            assert watcher is not None
            robot_of = {(self._robot(s.service), s.service.command): s for s in pending}
            left = max(0.0, deadline - time.monotonic())
            missing = watcher.missing(list(robot_of), min(1.0, left), self.stop)
            for key, s in robot_of.items():
                if key not in missing:
                    s.ready = True
                    log.info("%s is alive", s.service.name)
            if all(s.ready for s in pending):
                return
            if time.monotonic() >= deadline:
                late = ", ".join(s.service.name for s in pending if not s.ready)
                raise LaunchError(f"not alive after {timeout:g} s: {late}")

    def _robot(self, service: Service) -> str:
        return service.robot if service.robot is not None else self.pipeline.robot

    def supervise(self, poll_s: float = 0.1) -> int:
        """Until ``stop`` is set (0) or a child whose ``on_exit`` is ``stop`` exits (0 if
        it exited 0, else 1); a router that exits ends it with 1."""
        ignored: set[str] = set()
        while not self.stop.wait(poll_s):
            if self.router is not None and self.router.popen.poll() is not None:
                log.error("the router exited with code %s", self.router.popen.returncode)
                return 1
            for s in self.started:
                code = s.child.popen.poll()
                if code is None or s.service.name in ignored:
                    continue
                if s.service.on_exit == "ignore":
                    log.info("%s exited with code %s", s.service.name, code)
                    ignored.add(s.service.name)
                    continue
                if code != 0:
                    log.error("%s exited with code %s: stopping the pipeline", s.service.name,
                              code)
                return 0 if code == 0 else 1
        return 0

    def close(self) -> None:
        """Stop every child, the last started first and the router last (SIGTERM, then
        SIGKILL after ``stop_grace_s``)."""
        if self._watcher is not None:
            try:
                self._watcher.close()
            finally:
                self._watcher = None
        for s in reversed(self.started):
            s.child.stop(self.pipeline.stop_grace_s)
        if self.router is not None:
            self.router.stop(self.pipeline.stop_grace_s)

    def __enter__(self) -> Launch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _accepts(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.2):
            return True
    except OSError:
        return False
