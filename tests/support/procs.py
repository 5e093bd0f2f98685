"""Start stereonav routers, services and tools as real processes for tests.

``Cluster`` (also the ``cluster`` fixture of tests/conftest.py) owns a router on a free
127.0.0.1 port, the processes started against it (``python -m stereonav.tools.cli NAME
--connect tcp/127.0.0.1:PORT ...``, output in ``tmp_path/NAME-N.log``) and one Zenoh
client session for the test itself; everything is stopped (SIGTERM, then SIGKILL) and
closed at exit, whatever happened. The processes are a pipeline of the launcher
(:mod:`stereonav.common.runtime.launch`), the one that ``stereonav up`` runs: the same
start, the same teardown (the last started first, the router last).

    with Cluster(tmp_path) as c:
        c.start_router()
        c.start_service("disparity")          # waits for stereonav/robot/alive/disparity
        got = c.collect(keys.direction_key("robot"))
        ...
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import zenoh

from stereonav.common.runtime.children import Child, free_port
from stereonav.common.runtime.launch import Launch, Pipeline, Router, Service
from stereonav.common.wire import keys

ROOT = Path(__file__).resolve().parents[2]


class Proc(Child):
    """One child process (any ``argv``, run from the repository root) with its log file;
    the launcher makes the cluster's own with Child's keywords."""

    def __init__(self, name: str, argv: Sequence[str] | None = None,
                 log_path: Path | None = None, env: dict[str, str] | None = None,
                 **options: Any) -> None:
        options.setdefault("cwd", ROOT)
        super().__init__(name, (), argv=argv, log_path=log_path, env=env, **options)

    def log(self) -> str:
        return self.text()


class Collector:
    """Every sample on a key, decoded by ``decode`` (None: raw bytes), with receive times."""

    def __init__(self, session: zenoh.Session, key: str,
                 decode: Callable[[bytes], Any] | None) -> None:
        self.items: list[tuple[float, str, Any]] = []
        self._decode = decode
        self._cond = threading.Condition()
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        payload = sample.payload.to_bytes()
        value = self._decode(payload) if self._decode else payload
        with self._cond:
            self.items.append((now, str(sample.key_expr), value))
            self._cond.notify_all()

    def values(self) -> list[Any]:
        with self._cond:
            return [v for _, _, v in self.items]

    def wait_for(self, predicate: Callable[[list[Any]], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        with self._cond:
            while not predicate([v for _, _, v in self.items]):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return False
                self._cond.wait(remaining)
            return True

    def close(self) -> None:
        self._sub.undeclare()


class Cluster:
    """A router, processes and a test session on loopback; a context manager."""

    def __init__(self, tmp_path: Path, port: int | None = None) -> None:
        self.tmp_path = Path(tmp_path)
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        #: every process started, and those a test adds (stopped first at exit)
        self.procs: list[Proc] = []
        self.launch = Launch(Pipeline(services=(), router=Router(listen=(self.endpoint,)),
                                      stop_grace_s=3.0, name="cluster"),
                             log_dir=self.tmp_path, child_type=Proc, cwd=ROOT)
        self._session: zenoh.Session | None = None
        self._collectors: list[Collector] = []
        self._counter = 0

    # processes
    def start(self, name: str, *args: str, connect: bool = True,
              env: dict[str, str] | None = None) -> Proc:
        """``python -m stereonav.tools.cli NAME [--connect ENDPOINT] ARGS`` (no waiting)."""
        self._counter += 1
        instance = f"{name}-{self._counter}"
        self.launch.add(Service(instance, command=name, args=tuple(args), robot="",
                                connect=(self.endpoint,) if connect else (), ready="started",
                                env=tuple((env or {}).items())))
        self.launch.start([instance], wait=False, router=False)
        proc = self.launch.child(instance)
        assert isinstance(proc, Proc)
        self.procs.append(proc)
        return proc

    def start_router(self) -> Proc:
        """The cluster's router, once its port accepts connections and it has said so."""
        self.launch.start_router()
        proc = self.launch.router
        assert isinstance(proc, Proc)
        self.procs.append(proc)
        deadline = time.monotonic() + 20
        while "listening on" not in proc.log():
            if not proc.alive() or time.monotonic() > deadline:
                raise AssertionError(f"router did not start:\n{proc.log()}")
            time.sleep(0.02)
        return proc

    def start_service(self, name: str, *args: str, robot: str = "robot",
                      timeout: float = 30.0) -> Proc:
        """Start a service and wait for its liveliness token."""
        proc = self.start(name, "--robot", robot, *args)
        self.wait_alive(robot, name, timeout, proc)
        return proc

    # the test's own session
    @property
    def session(self) -> zenoh.Session:
        if self._session is None:
            conf = zenoh.Config()
            conf.insert_json5("mode", '"client"')
            conf.insert_json5("connect/endpoints", json.dumps([self.endpoint]))
            conf.insert_json5("connect/timeout_ms", "-1")
            conf.insert_json5("connect/retry", '{"period_init_ms": 50, "period_max_ms": 250}')
            conf.insert_json5("scouting/multicast/enabled", "false")
            self._session = zenoh.open(conf)
        return self._session

    def alive(self, robot: str = "*", service: str = "*") -> set[str]:
        """The alive keys ``stereonav/<robot>/alive/<service>`` (instances merged)."""
        replies = self.session.liveliness().get(keys.alive_pattern(robot, service),
                                                timeout=2.0)
        return {keys.service_token(str(r.ok.key_expr)) for r in replies if r.ok is not None}

    def wait_alive(self, robot: str, service: str, timeout: float = 30.0,
                   proc: Proc | None = None) -> None:
        deadline = time.monotonic() + timeout
        while True:
            found = self.alive(robot, service) | self.alive("*", service)
            if f"stereonav/{robot}/alive/{service}" in found or (
                    f"stereonav/*/alive/{service}" in found):
                return
            if proc is not None and not proc.alive():
                raise AssertionError(f"{service} exited ({proc.popen.returncode}):\n"
                                     f"{proc.log()}")
            if time.monotonic() > deadline:
                raise AssertionError(f"{service} not alive after {timeout} s"
                                     + (f":\n{proc.log()}" if proc else ""))
            time.sleep(0.05)

    def wait_gone(self, robot: str, service: str, timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if f"stereonav/{robot}/alive/{service}" not in self.alive(robot, service):
                return True
            time.sleep(0.05)
        return False

    def status(self, robot: str, service: str, timeout: float = 3.0) -> dict[str, Any]:
        """The JSON status of one service (AssertionError if it does not answer)."""
        for reply in self.session.get(f"stereonav/{robot}/status/{service}", timeout=timeout):
            if reply.ok is not None:
                return json.loads(reply.ok.payload.to_bytes())
        raise AssertionError(f"no status from {robot}/{service}")

    def wait_status(self, robot: str, service: str,
                    predicate: Callable[[dict[str, Any]], bool],
                    timeout: float = 10.0) -> dict[str, Any]:
        """Poll the status until ``predicate`` holds and return it; AssertionError (with
        the last status and the logs) if it does not within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            status = self.status(robot, service)
            if predicate(status):
                return status
            if time.monotonic() > deadline:
                raise AssertionError(f"{robot}/{service}: the status never met the "
                                     f"condition within {timeout:g} s; last status "
                                     f"{json.dumps(status)}\n{self.logs()}")
            time.sleep(0.02)

    def collect(self, key: str, decode: Callable[[bytes], Any] | None = None) -> Collector:
        collector = Collector(self.session, key, decode)
        self._collectors.append(collector)
        return collector

    def put(self, key: str, payload: bytes, block: bool = True) -> None:
        """Publish from the test (no Zenoh encoding set); ``block``: never dropped on
        congestion (a burst of big payloads arrives whole)."""
        cc = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
        self.session.put(key, payload, congestion_control=cc)

    def logs(self) -> str:
        return "\n".join(f"----- {p.name} {p.argv[3:]}\n{p.log()}" for p in self.procs)

    # teardown
    def close(self) -> None:
        for collector in self._collectors:
            try:
                collector.close()
            except zenoh.ZError:
                pass
        self._collectors.clear()
        # what a test added first, then the pipeline: the last started first, router last
        owned = {id(s.child) for s in self.launch.started} | {id(self.launch.router)}
        for proc in self.procs:
            if id(proc) not in owned:
                proc.stop()
        self.launch.close()
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> Cluster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
