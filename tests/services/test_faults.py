"""Faults with real processes: router killed and restarted, a link that goes down and
comes back (two network namespaces), a hung service (SIGSTOP), a publisher at 3x the
sustainable rate for 60 s.

Every process runs with the shipped configs (deploy/zenoh/): lease 1 s, keep-alive every
250 ms, connect retry <= 250 ms; one test checks that common/bus/'s own defaults (no
--config) give the same lease. Timings are asserted with margins for a loaded 2-core
machine; the numbers are printed (pytest -s) for docs/deploy.md.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from stereonav.common.bus.config import zenoh_encoding
from stereonav.common.wire import images, keys, messages
from stereonav.common.wire.messages import Direction
from tests.support.procs import Cluster, Proc

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
ROBOT_CONF = str(ROOT / "deploy" / "zenoh" / "robot.json5")
LAPTOP_CONF = str(ROOT / "deploy" / "zenoh" / "laptop.json5")
ROUTER_CONF = str(ROOT / "deploy" / "zenoh" / "router-local.json5")
LEASE_S = 1.0  # transport/link/tx/lease of the shipped configs
STALE_MS = 500
ROBOT = "robot"


# --------------------------------------------------------------------------- helpers

def start_router(c: Cluster, wait: bool = True) -> Proc:
    proc = c.start("router", "--config", ROUTER_CONF, "--listen", c.endpoint, connect=False)
    deadline = time.monotonic() + 20
    while wait and "listening on" not in proc.log():
        if not proc.alive() or time.monotonic() > deadline:
            raise AssertionError(f"router did not start:\n{proc.log()}")
        time.sleep(0.01)
    return proc


def start_pipeline(c: Cluster, fps: float = 15, camera: bool = True) -> dict[str, Proc]:
    procs = {}
    if camera:
        procs["camera"] = c.start_service("camera", "--config", ROBOT_CONF, "--source",
                                          "sample", "--loop", "--fps", str(fps), "--no-wait")
    procs["disparity"] = c.start_service("disparity", "--config", ROBOT_CONF, timeout=60)
    procs["decide"] = c.start_service("decide", "--config", ROBOT_CONF, "--stale-ms",
                                      str(STALE_MS), timeout=60)
    return procs


class Directions:
    """Every direction the test session receives: (monotonic time, wall ns, Direction)."""

    def __init__(self, session: zenoh.Session) -> None:
        self.items: list[tuple[float, int, Direction]] = []
        self._cond = threading.Condition()
        self._sub = session.declare_subscriber(keys.direction_key(ROBOT), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        now, wall = time.monotonic(), time.time_ns()
        try:
            d = messages.decode_direction(sample.payload.to_bytes())
        except messages.MessageError:
            return
        with self._cond:
            self.items.append((now, wall, d))
            self._cond.notify_all()

    def first(self, predicate: Callable[[float, int, Direction], bool],
              timeout: float) -> tuple[float, int, Direction] | None:
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cond:
            while True:
                for item in self.items[seen:]:
                    if predicate(*item):
                        return item
                seen = len(self.items)
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)

    def fresh_after(self, t: float, timeout: float, wall_ns: int = 0
                    ) -> tuple[float, int, Direction] | None:
        return self.first(lambda when, _w, d: when > t and not d.stale
                          and d.stamp_ns > wall_ns, timeout)

    def stop_after(self, t: float, timeout: float) -> tuple[float, int, Direction] | None:
        return self.first(lambda when, _w, d: when > t and d.action == "stop", timeout)

    def close(self) -> None:
        self._sub.undeclare()


class AliveEvents:
    """Liveliness PUT/DELETE of ``stereonav/robot/alive/*`` with their times."""

    def __init__(self, session: zenoh.Session) -> None:
        self.events: list[tuple[float, str, str]] = []
        self._cond = threading.Condition()
        self._sub = session.liveliness().declare_subscriber(
            keys.alive_pattern(ROBOT), self._on, history=True)

    def _on(self, sample: zenoh.Sample) -> None:
        kind = "put" if sample.kind == zenoh.SampleKind.PUT else "delete"
        with self._cond:
            self.events.append((time.monotonic(), keys.service_of(str(sample.key_expr)),
                                kind))
            self._cond.notify_all()

    def wait(self, service: str, kind: str, after: float, timeout: float) -> float | None:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for t, s, k in self.events:
                    if t > after and s == service and k == kind:
                        return t
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    return None
                self._cond.wait(remaining)

    def close(self) -> None:
        self._sub.undeclare()


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise AssertionError(f"no VmRSS for pid {pid}")


# --------------------------------------------------------------------------- router restart

def test_router_killed_and_restarted(cluster: Cluster) -> None:
    c = cluster
    router = start_router(c)
    procs = start_pipeline(c)
    directions = Directions(c.session)
    try:
        assert directions.fresh_after(0, 60), "no decision before the fault:\n" + c.logs()
        router.kill9()
        time.sleep(1.5)  # every service has noticed and is retrying
        assert all(p.alive() for p in procs.values())
        t_start, wall_start = time.monotonic(), time.time_ns()
        start_router(c, wait=False)
        got = directions.fresh_after(t_start, 10, wall_ns=wall_start)
        assert got is not None, "decisions did not resume:\n" + c.logs()
        resumed = got[0] - t_start
        print(f"\nrouter restart: decisions resumed {resumed:.2f} s after the new router "
              f"process was started")
        assert resumed < 2.0, c.logs()
        # the same service processes, not restarted ones
        assert all(p.alive() for p in procs.values())
        pids = {name: p.pid for name, p in procs.items()}
        statuses = {name: c.status(ROBOT, name) for name in procs}
        assert {name: s["pid"] for name, s in statuses.items()} == pids
    finally:
        directions.close()


def _listening_at(port: int, timeout: float) -> float | None:
    """Monotonic time at which 127.0.0.1:port first accepts a TCP connection (5 ms polls)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.05):
                return time.monotonic()
        except OSError:
            time.sleep(0.005)
    return None


def test_a_service_started_before_the_router_connects_within_half_a_second(
        cluster: Cluster) -> None:
    c = cluster
    decide = c.start("decide", "--robot", ROBOT, "--config", ROBOT_CONF)
    # the test's own session waits for the router too (same retry settings), in a thread
    box: dict[str, AliveEvents] = {}
    opener = threading.Thread(target=lambda: box.setdefault("events", AliveEvents(c.session)),
                              daemon=True)
    opener.start()
    time.sleep(1.5)  # decide is up and retrying
    assert decide.alive(), decide.log()
    start_router(c, wait=False)
    listening = _listening_at(c.port, 20)
    assert listening is not None, c.logs()
    opener.join(10)
    events = box["events"]
    try:
        t = events.wait("decide", "put", 0, 5)
        assert t is not None, c.logs()
        # an upper bound: the test session had to connect as well
        delay = t - listening
        print(f"\nservice first: connected and alive {delay:.3f} s after the router listened")
        assert delay < 0.5, c.logs()
    finally:
        events.close()


# --------------------------------------------------------------------------- hung service

@pytest.mark.parametrize("service", ["disparity", "camera"])
def test_a_hung_service_is_noticed_and_decide_stops(cluster: Cluster, service: str) -> None:
    c = cluster
    start_router(c)
    procs = start_pipeline(c)
    directions = Directions(c.session)
    events = AliveEvents(c.session)
    proc = procs[service]
    try:
        assert directions.fresh_after(0, 60), c.logs()
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGSTOP)
        stop = directions.stop_after(t0, 5)
        gone = events.wait(service, "delete", t0, 5)
        assert stop is not None and gone is not None, c.logs()
        print(f"\nSIGSTOP {service}: decide stop after {stop[0] - t0:.2f} s "
              f"(stale {STALE_MS} ms), liveliness token gone after {gone - t0:.2f} s "
              f"(lease {LEASE_S:g} s)")
        assert stop[0] - t0 < STALE_MS / 1e3 + 0.3
        assert stop[2].stale
        assert LEASE_S * 0.5 < gone - t0 < LEASE_S + 0.75
        # it comes back by itself: token again, decisions again
        t1 = time.monotonic()
        os.kill(proc.pid, signal.SIGCONT)
        back = events.wait(service, "put", t1, 10)
        assert back is not None, c.logs()
        assert directions.fresh_after(t1, 10, wall_ns=time.time_ns()), c.logs()
        print(f"SIGCONT {service}: token back after {back - t1:.2f} s")
        assert proc.alive()
    finally:
        os.kill(proc.pid, signal.SIGCONT)
        events.close()
        directions.close()


def test_without_config_files_a_hung_service_loses_its_token_within_the_lease(
        cluster: Cluster) -> None:
    """common/bus/'s own defaults (no --config anywhere) give the same 1 s lease."""
    c = cluster
    c.start_router()
    proc = c.start_service("decide", robot=ROBOT)
    events = AliveEvents(c.session)
    try:
        assert events.wait("decide", "put", 0, 5) is not None, c.logs()
        t0 = time.monotonic()
        os.kill(proc.pid, signal.SIGSTOP)
        gone = events.wait("decide", "delete", t0, 5)
        assert gone is not None, c.logs()
        print(f"\nSIGSTOP decide, no --config: token gone after {gone - t0:.2f} s")
        assert LEASE_S * 0.5 < gone - t0 < LEASE_S + 0.75
        t1 = time.monotonic()
        os.kill(proc.pid, signal.SIGCONT)
        assert events.wait("decide", "put", t1, 10) is not None, c.logs()
        assert proc.alive()
    finally:
        events.close()


# --------------------------------------------------------------------------- overload

def _sample_frames(count: int = 12) -> list[tuple[np.ndarray, np.ndarray]]:
    from stereonav.common.media.sources import open_source

    source = open_source("sample")
    try:
        frames = []
        for left, right, _ in source:
            frames.append((left, right))
            if len(frames) >= count:
                break
    finally:
        source.close()
    return frames


class Publisher(threading.Thread):
    """Pairs at a fixed rate (seq, stamp_ns = now), like a camera that is too fast."""

    def __init__(self, session: zenoh.Session, frames: list[tuple[np.ndarray, np.ndarray]],
                 rate: float) -> None:
        super().__init__(daemon=True)
        self.pub = session.declare_publisher(keys.pair_key(ROBOT),
                                             encoding=zenoh_encoding(messages.PAIR))
        self.frames = frames
        self.rate = rate
        self.sent = 0
        self.error: Exception | None = None
        self.stop = threading.Event()

    def run(self) -> None:
        try:
            self._run()
        except (zenoh.ZError, messages.MessageError) as exc:
            self.error = exc

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self.stop.is_set():
            period = 1.0 / self.rate  # the test may raise the rate on the way
            left, right = self.frames[self.sent % len(self.frames)]
            pair = images.pair_from_images(left, right, robot=ROBOT, seq=self.sent + 1,
                                             stamp_ns=time.time_ns())
            self.pub.put(messages.encode_pair(pair))
            self.sent += 1
            next_t += period
            delay = next_t - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -1.0:  # far behind: do not burst to catch up
                next_t = time.monotonic()

    def close(self) -> None:
        self.stop.set()
        self.join(5)
        self.pub.undeclare()


def test_three_times_the_sustainable_rate_for_a_minute(cluster: Cluster) -> None:
    c = cluster
    router = start_router(c)
    procs = start_pipeline(c, camera=False)
    procs["router"] = router
    directions = Directions(c.session)
    frames = _sample_frames()
    # warm-up, 5 s flat out: every cache and pool is filled, and what disparity processes
    # per second under overload is the sustainable rate, measured here and now
    warm = Publisher(c.session, frames, 300)
    warm.start()
    time.sleep(1)
    first = c.status(ROBOT, "disparity")
    time.sleep(4)
    last = c.status(ROBOT, "disparity")
    warm.close()
    sustainable = (last["processed"] - first["processed"]) / (last["uptime_s"]
                                                              - first["uptime_s"])
    rate = min(3 * sustainable, 400.0)
    time.sleep(0.5)
    before = c.status(ROBOT, "disparity")
    publisher = Publisher(c.session, frames, rate)
    t0 = time.monotonic()
    publisher.start()
    rss: dict[str, list[tuple[float, float]]] = {name: [] for name in procs}
    last = before
    try:
        while time.monotonic() - t0 < 60:
            for name, proc in procs.items():
                assert proc.alive(), c.logs()
                rss[name].append((time.monotonic() - t0, _rss_mb(proc.pid)))
            time.sleep(2.5)
            # keep it at 3x what disparity actually sustains now (other load varies)
            now = c.status(ROBOT, "disparity")
            recent = (now["processed"] - last["processed"]) / max(
                now["uptime_s"] - last["uptime_s"], 1e-3)
            publisher.rate = min(max(publisher.rate, 3 * recent), 400.0)
            last = now
    finally:
        publisher.close()
    elapsed = time.monotonic() - t0
    for name, proc in procs.items():
        rss[name].append((elapsed, _rss_mb(proc.pid)))
    time.sleep(0.5)  # the last frames leave the pipeline
    after = c.status(ROBOT, "disparity")
    directions.close()

    received = after["received"] - before["received"]
    processed = after["processed"] - before["processed"]
    dropped = after["dropped"] - before["dropped"]
    rejected = sum(after["rejected"].values()) - sum(before["rejected"].values())
    latencies = [(t - t0, (wall - d.stamp_ns) / 1e6) for t, wall, d in directions.items
                 if t >= t0 and not d.stale]
    lat = np.array([v for _, v in latencies])
    thirds = [np.array([v for t, v in latencies if k * elapsed / 3 <= t < (k + 1) * elapsed / 3])
              for k in range(3)]
    growth = {name: max(v for _, v in series) - series[0][1] for name, series in rss.items()}
    print(f"\noverload: sustainable {sustainable:.0f} Hz at the start (disparity, measured), "
          f"rate raised to {publisher.rate:.0f} Hz on the way; published "
          f"{publisher.sent / elapsed:.0f} Hz for {elapsed:.0f} s; disparity received "
          f"{received}, processed {processed} ({processed / elapsed:.0f} Hz), dropped "
          f"{dropped}, rejected {rejected}")
    print("latency p50/p99/max ms: " + " / ".join(f"{np.percentile(lat, q):.0f}"
                                                  for q in (50, 99, 100))
          + "; p99 per third: " + ", ".join(f"{np.percentile(x, 99):.0f}" for x in thirds))
    print("memory growth over the 60 s (MB): "
          + ", ".join(f"{n} {g:+.1f} (rss {rss[n][-1][1]:.0f})" for n, g in growth.items()))

    # an overload, whatever rate this test's own thread managed on this host now
    assert publisher.sent > 2.5 * processed or publisher.rate >= 400.0
    assert publisher.error is None, publisher.error
    assert received > 0.9 * publisher.sent
    # a real overload (load from other processes changes what is sustainable a bit) ...
    assert received > 1.5 * processed
    # ... whose backlog the freshest-frame policy drops, and counts in its status
    assert dropped > received / 4
    assert abs(received - processed - dropped - rejected) <= 5
    assert rejected == 0
    assert all(g < 20 for g in growth.values()), growth
    assert len(lat) > 10 * elapsed  # decisions kept coming
    # the freshest frame, never a backlog: measured against the time disparity takes per
    # frame here and now (1 / the sustainable rate), the p99 stays within a few frames ...
    p99 = [float(np.percentile(x, 99)) for x in thirds]
    frame_ms = 1e3 / max(sustainable, 1e-3)
    assert max(p99) < 20 * frame_ms + 200, (p99, frame_ms)
    assert p99[2] < 2 * p99[0] + 100  # ... and does not grow over the minute


# --------------------------------------------------------------------------- link down

NS_ROBOT = f"snav-robot-{os.getpid()}"
NS_LAPTOP = f"snav-laptop-{os.getpid()}"
VETH_ROBOT = f"snr{os.getpid() % 100000}"
VETH_LAPTOP = f"snl{os.getpid() % 100000}"
ROBOT_IP = "10.231.7.1"
LAPTOP_IP = "10.231.7.2"


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


@pytest.fixture
def netns() -> Iterator[None]:
    """Two network namespaces joined by a veth pair; removed again whatever happens."""
    if shutil.which("ip") is None:
        pytest.skip("needs iproute2 ('ip') to create network namespaces")
    if os.geteuid() != 0:
        pytest.skip("needs root (CAP_NET_ADMIN, CAP_SYS_ADMIN) to create network namespaces")
    try:
        _ip("netns", "add", NS_ROBOT)
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"cannot create a network namespace here: {exc.stderr.decode().strip()}")
    try:
        _ip("netns", "add", NS_LAPTOP)
        _ip("link", "add", VETH_ROBOT, "type", "veth", "peer", "name", VETH_LAPTOP)
        _ip("link", "set", VETH_ROBOT, "netns", NS_ROBOT)
        _ip("link", "set", VETH_LAPTOP, "netns", NS_LAPTOP)
        _ip("-n", NS_ROBOT, "addr", "add", f"{ROBOT_IP}/24", "dev", VETH_ROBOT)
        _ip("-n", NS_LAPTOP, "addr", "add", f"{LAPTOP_IP}/24", "dev", VETH_LAPTOP)
        for ns, dev in ((NS_ROBOT, VETH_ROBOT), (NS_LAPTOP, VETH_LAPTOP)):
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
        yield
    finally:
        for ns in (NS_ROBOT, NS_LAPTOP):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)


class NsProcs:
    """Processes started inside a namespace (``ip netns exec``); all stopped at the end."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.procs: list[Proc] = []

    def start(self, ns: str, name: str, *args: str, code: str | None = None) -> Proc:
        run = ["-c", code] if code else ["-m", "stereonav.tools.cli", name]
        argv = ["ip", "netns", "exec", ns, sys.executable, *run, *args]
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "PYTHONPATH": str(ROOT)}
        proc = Proc(name, argv, self.tmp_path / f"{ns}-{name}-{len(self.procs)}.log", env)
        self.procs.append(proc)
        return proc

    def logs(self) -> str:
        return "\n".join(f"----- {p.name}\n{p.log()}" for p in self.procs)

    def close(self) -> None:
        for proc in sorted(self.procs, key=lambda p: p.name == "router"):
            proc.stop()


#: decide, with a probe: every stop it publishes is also printed as ``STOP <monotonic time>``
#: (CLOCK_MONOTONIC is shared by all network namespaces). The link is down, so nothing on
#: the laptop side could receive it over Zenoh: decide is a client of the robot's router.
DECIDE_PROBE = """
import sys, time
import stereonav.services.decide as decide
publish_stop = decide.DecideService.publish_stop
def probe(self, *args, **kwargs):
    print(f"STOP {time.monotonic():.6f}", flush=True)
    return publish_stop(self, *args, **kwargs)
decide.DecideService.publish_stop = probe
sys.exit(decide.main(sys.argv[1:]))
"""


def _stops(text: str) -> list[float]:
    return [float(line.split()[1]) for line in text.splitlines() if line.startswith("STOP ")]


def _json_lines(text: str) -> list[dict[str, Any]]:
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{"):
            try:
                out.append(json.loads(line))
            except ValueError:
                continue
    return out


def _wait(predicate: Callable[[], bool], timeout: float, period: float = 0.02) -> float | None:
    """Monotonic time at which ``predicate`` first held (polled), or None."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return time.monotonic()
        time.sleep(period)
    return None


def test_link_down_and_back(netns: None, tmp_path: Path) -> None:
    port = 7447  # each namespace has its own ports: nothing else listens there
    robot_ep, router_ep = f"tcp/127.0.0.1:{port}", f"tcp/{ROBOT_IP}:{port}"
    p = NsProcs(tmp_path)
    try:
        router = p.start(NS_ROBOT, "router", "--config", ROUTER_CONF, "--listen", robot_ep,
                         "--listen", router_ep)
        assert _wait(lambda: "listening on" in router.log(), 20), p.logs()
        common = ["--robot", ROBOT, "--config", ROBOT_CONF, "--connect", robot_ep]
        p.start(NS_ROBOT, "camera", *common, "--source", "sample", "--loop", "--fps", "15",
                "--no-wait")
        p.start(NS_ROBOT, "disparity", *common)
        # the robot's view of the decisions (it is what drives the motors)
        echo = p.start(NS_ROBOT, "echo", "--robot", ROBOT, "--config", ROBOT_CONF,
                       "--connect", robot_ep, "--json")
        decide = p.start(NS_LAPTOP, "decide", "--robot", ROBOT, "--config", LAPTOP_CONF,
                         "--connect", router_ep, "--stale-ms", str(STALE_MS),
                         code=DECIDE_PROBE)

        def fresh_seen(after: int = 0) -> Callable[[], bool]:
            return lambda: any(not d.get("stale") and d.get("stamp_ns", 0) > after
                               for d in _json_lines(echo.log()))

        assert _wait(lambda: fresh_seen()() or not all(x.alive() for x in p.procs), 90, 0.1)
        assert all(x.alive() for x in p.procs) and fresh_seen()(), \
            "no decision across the link:\n" + p.logs()

        t_down = time.monotonic()
        _ip("-n", NS_LAPTOP, "link", "set", VETH_LAPTOP, "down")
        assert _wait(lambda: any(t > t_down for t in _stops(decide.log())), 5), \
            "decide did not stop:\n" + p.logs()
        t_stop = min(t for t in _stops(decide.log()) if t > t_down)
        print(f"\nlink down: decide on the laptop says stop after {t_stop - t_down:.2f} s "
              f"(--stale-ms {STALE_MS})")
        assert t_stop - t_down < STALE_MS / 1e3 + 0.2
        time.sleep(2.0)  # down for longer than the lease: both sides drop the session

        wall_up = time.time_ns()
        _ip("-n", NS_LAPTOP, "link", "set", VETH_LAPTOP, "up")
        t_up = time.monotonic()
        t_back = _wait(fresh_seen(wall_up), 15, 0.05)
        assert t_back is not None, "decisions did not resume:\n" + p.logs()
        print(f"link up: decisions reach the robot again after {t_back - t_up:.2f} s")
        assert all(proc.alive() for proc in p.procs), p.logs()
    finally:
        p.close()


# --------------------------------------------------------------------------- soak (issue 12)

#: the issue's soak: 10,000 hostile payloads then 60 s of normal traffic
#: (STEREONAV_SOAK=full); the default is a shorter run of the same mix
FULL_SOAK = os.environ.get("STEREONAV_SOAK") == "full"
SOAK_PAYLOADS = 10_000 if FULL_SOAK else 2_000
SOAK_SECONDS = 60.0 if FULL_SOAK else 20.0


def _with_field(payload: bytes, raw: bytes) -> bytes:
    """A msgpack map payload (fixmap) with one more entry, ``raw`` = key + value bytes."""
    assert 0x80 <= payload[0] <= 0x8E
    return bytes([payload[0] + 1]) + payload[1:] + raw


def _hostile(rng: np.random.Generator, n: int) -> Iterator[tuple[str, bytes]]:
    """``n`` payloads an attacker might send, on pair and disparity keys of the real robot
    and of 300 made-up ones: mutated valid messages, junk, a 10 MB nil array beside a valid
    pair, png/jpeg headers claiming 4096 x 4096, cut-off jpegs, unknown ext fields, old,
    future and repeated stamps, maps of another robot, payloads at the size limit."""
    frames = _sample_frames(2)
    left, right = frames[0]
    now = time.time_ns()
    pair = messages.encode_pair(images.pair_from_images(left, right, robot=ROBOT, seq=1,
                                                          stamp_ns=now))
    jpeg = messages.encode_pair(images.pair_from_images(left, right, robot=ROBOT, seq=1,
                                                          stamp_ns=now, encoding="jpeg"))
    disp = messages.encode_disparity(images.disparity_from_array(
        np.zeros((240, 320), np.uint8), robot=ROBOT, seq=1, stamp_ns=now, max_disparity=64))
    import cv2
    _, png_img = cv2.imencode(".png", np.zeros((4096, 4096), np.uint8))
    huge_png = png_img.tobytes()
    _, jpg_img = cv2.imencode(".jpg", np.zeros((4096, 4096), np.uint8))
    cut_jpeg = jpg_img.tobytes()[:800]
    nil_array = _with_field(pair, b"\xa4junk\xdd" + (10_000_000).to_bytes(4, "big")
                            + b"\xc0" * 10_000_000)
    import msgpack
    m = msgpack.unpackb(pair)
    claims = [msgpack.packb({**m, "width": 4096, "height": 4096, "encoding": enc,
                             "left": img, "right": img})
              for enc, img in (("png", huge_png), ("jpeg", cut_jpeg))]
    at_limit = msgpack.packb({**m, "left": b"\x00" * 6_000_000, "right": b"\x00" * 6_000_000})
    for i in range(n):
        robot = ROBOT if rng.random() < 0.5 else f"made-up-{int(rng.integers(300))}"
        kind = int(rng.integers(10))
        if i % 500 == 0:
            yield keys.pair_key(robot), nil_array
            continue
        if i % 200 == 0:
            yield keys.pair_key(robot), at_limit
            continue
        if kind <= 3:                               # a mutated valid payload
            base = (pair, jpeg, disp, disp)[kind]
            data = bytearray(base)
            for pos in rng.integers(0, len(data), size=int(rng.integers(1, 8))):
                data[pos] = int(rng.integers(256))
            if rng.random() < 0.3:
                data = data[:int(rng.integers(1, len(data)))]
            yield (keys.disparity_key(robot) if base is disp else keys.pair_key(robot),
                   bytes(data))
        elif kind == 4:
            yield keys.pair_key(robot), claims[int(rng.integers(2))]
        elif kind == 5:
            yield keys.disparity_key(robot), bytes(rng.integers(0, 256, int(rng.integers(
                1, 4096)), dtype=np.uint8))
        elif kind == 6:
            yield keys.disparity_key(robot), _with_field(disp, b"\xa1x\xc7\x03\xff" + b"abc")
        elif kind == 7:                              # old, future, repeated
            stamp = (0, now - 3600 * 10**9, now + 3600 * 10**9, now)[int(rng.integers(4))]
            yield keys.disparity_key(robot), msgpack.packb({**msgpack.unpackb(disp),
                                                           "stamp_ns": stamp, "robot": robot})
        elif kind == 8:
            yield keys.disparity_key(robot), msgpack.packb({**msgpack.unpackb(disp),
                                                           "robot": "someone-else"})
        else:
            yield keys.pair_key(robot), msgpack.packb({**m, "timings": {str(j): [None] * 50
                                                                         for j in range(50)}})


def test_soak_hostile_payloads_then_normal_traffic_memory_returns(cluster: Cluster) -> None:
    """Measured before: a 90 MB nil array took disparity to 1.23 GB (and it stayed at
    ~455 MB); decide grew from 103 to 247 MB over a fuzz run, the router from 179 to 232.
    Now: after a first burst of the same mix (it costs a one-off ~20-30 MB: Zenoh's buffer
    pools and the code paths of rejection, measured flat over 3 further rounds of 2,000),
    the hostile payloads, then normal traffic; every process's RSS is back within 20 MB of
    where it was before them."""
    c = cluster
    router = start_router(c)
    procs = {"router": router}
    procs["disparity"] = c.start("disparity", "--robot", "*", "--config", ROBOT_CONF)
    procs["decide"] = c.start("decide", "--robot", "*", "--config", ROBOT_CONF,
                              "--stale-ms", str(STALE_MS))
    c.wait_alive("*", "disparity", 60, procs["disparity"])
    c.wait_alive("*", "decide", 60, procs["decide"])
    directions = Directions(c.session)
    normal = Publisher(c.session, _sample_frames(), 10)
    normal.start()
    try:
        assert directions.fresh_after(0, 60), c.logs()
        time.sleep(10)                                      # caches, pools, the first robots
        start = {name: _rss_mb(p.pid) for name, p in procs.items()}
        for key, payload in _hostile(np.random.default_rng(11), 500):   # the first burst
            c.put(key, payload)
        time.sleep(5)
        before = {name: _rss_mb(p.pid) for name, p in procs.items()}
        rng = np.random.default_rng(12)
        t0 = time.monotonic()
        sent = 0
        for key, payload in _hostile(rng, SOAK_PAYLOADS):
            c.put(key, payload)
            sent += 1
        hostile_s = time.monotonic() - t0
        peak = {name: _rss_mb(p.pid) for name, p in procs.items()}
        time.sleep(SOAK_SECONDS)
        after = {name: _rss_mb(p.pid) for name, p in procs.items()}
        assert all(p.alive() for p in procs.values()), c.logs()
        fresh = directions.fresh_after(time.monotonic() - 2, 5)
        statuses = {name: c.status(ROBOT, name) for name in ("disparity", "decide")}
    finally:
        normal.close()
        directions.close()
    print(f"\nsoak: {sent} hostile payloads in {hostile_s:.0f} s, then {SOAK_SECONDS:g} s of "
          f"normal traffic; RSS MB at the start / after a first burst of 500 / after the "
          f"hostile payloads / at the end: "
          + ", ".join(f"{n} {start[n]:.0f} / {before[n]:.0f} / {peak[n]:.0f} / "
                      f"{after[n]:.0f}" for n in procs))
    for name, s in statuses.items():
        print(f"  {name}: rejected {dict(sorted(s['rejected'].items()))}, "
              f"robots held {len(s['robots'])}")
    assert fresh is not None, "decisions stopped:\n" + c.logs()
    assert sum(statuses["disparity"]["rejected"].values()) > 0
    growth = {n: after[n] - before[n] for n in procs}
    assert all(g < 20 for g in growth.values()), growth
