"""``stereonav bench --pipeline``: capture-to-decision latency through a router.

Starts a router and the disparity and decide services (child processes on loopback),
publishes the bundled sample's pairs resized to each ``--sizes`` entry, and measures for
each size:

1. at ``--rate`` (30 Hz): latency from the pair's ``stamp_ns`` (set when published) to the
   decision's arrival back here, p50/p99; the compute in it (the disparity service's
   decode + stereo ``timings_ms`` of that very frame, plus the decide service's median
   compute time from its status) and the overhead beyond compute (latency - compute:
   serialisation, three hops through the router, waiting);
2. at twice the rate the pipeline can sustain (1000 / compute p50 ms): p99 latency against
   three compute times (freshest-frame input keeps it bounded), and the frames dropped
   (from the services' status queryables);

and the resident memory of each service (VmRSS, and its peak VmHWM, from /proc).
With each measurement: the CPU time each process spent per decided frame (router, disparity,
decide, and this process as the camera, from /proc), the wall time of each hop (pair:
publish -> disparity service; disparity: publish -> arrival here, as at decide; direction:
decision -> arrival here), the time each process's threads waited for a core (schedstat),
Zenoh alone for each hop's message (one way, and the three hops in sequence) against the
overhead and the overhead less the disparity service's wait, and, in this process without
Zenoh, each stage's wall and CPU time per frame (read, encode, decode, enhancement,
matching, traversability + fuzzy).
``--load N`` runs N busy processes (one busy core each, ending by themselves after the
run's expected time) beside the pipeline: what stays when the robot's other work takes a
core. A table, or ``--json``. Timings are noisy on a shared machine: compare within one run.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import zenoh

from stereonav.common.bus.config import zenoh_config, zenoh_encoding
from stereonav.common.bus.session import open_session, undeclare_all
from stereonav.common.bus.shm import ShmPayloads
from stereonav.common.bus.status import AliveWatcher, declare_alive, query_status, wait_alive
from stereonav.common.datasets import scenes
from stereonav.common.errors import UsageError
from stereonav.common.logic import decide as decide_logic
from stereonav.common.logic.pacing import RatePacer
from stereonav.common.logic.stats import percentiles
from stereonav.common.method import blindness, stereo
from stereonav.common.runtime.children import free_port
from stereonav.common.runtime.errors import LaunchError
from stereonav.common.runtime.launch import Launch, Pipeline, Router, Service
from stereonav.common.runtime.process import (
    bound_heap,
    install_stop_handlers,
    parse_size,
    run_main,
    setup_logging,
)
from stereonav.common.wire import images, keys, messages

log = logging.getLogger(__name__)

ROBOT = "bench"
SERVICES = ("disparity", "decide")
#: pings of the transport probe (at --rate) before the pipeline runs
PROBE_COUNT = 100
DEFAULT_SIZES = "320x240,640x480"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav bench --pipeline",
        description="Capture-to-decision latency of router + disparity + decide.")
    parser.add_argument("--seconds", type=float, default=5.0,
                        help="duration of each measurement (default 5)")
    parser.add_argument("--sizes", default=DEFAULT_SIZES, metavar="WxH,...",
                        help=f"frame sizes (default {DEFAULT_SIZES})")
    parser.add_argument("--rate", type=float, default=30.0, metavar="HZ",
                        help="camera rate of the first measurement (default 30)")
    parser.add_argument("--max-disparity", type=int, default=64, metavar="D",
                        help="disparity levels of the disparity service (default 64)")
    parser.add_argument("--mode", choices=("peer", "client"), default="client",
                        help="how the services and the camera side join the router: client "
                             "(every message through the router, default) or peer (direct "
                             "links between the processes, the router only for discovery)")
    parser.add_argument("--load", type=int, default=0, metavar="N",
                        help="run N busy processes beside the pipeline (default 0); they "
                             "end with the run, and by themselves after its expected time")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


@dataclass
class Inbox:
    """Decisions and disparity timings by seq, filled by Zenoh callbacks."""

    #: seq -> (receive ns, stamp ns, the direction's latency_ms: decided at decide)
    arrivals: dict[int, tuple[int, int, float]] = field(default_factory=dict)
    timings: dict[int, dict[str, float]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_direction(self, sample: zenoh.Sample) -> None:
        now = time.time_ns()
        try:
            d = messages.decode_direction(sample.payload.to_bytes())
        except messages.MessageError:
            return
        if not d.stale:
            with self.lock:
                self.arrivals.setdefault(d.seq, (now, d.stamp_ns, d.latency_ms))

    def on_disparity(self, sample: zenoh.Sample) -> None:
        now = time.time_ns()
        try:
            d = messages.decode_disparity(sample.payload.to_bytes())
        except messages.MessageError:
            return
        with self.lock:
            self.timings[d.seq] = {**d.timings_ms, "_arrival_ms": (now - d.stamp_ns) / 1e6}



def memory_kb(pid: int) -> dict[str, int]:
    """VmRSS and VmHWM (kB) of a process, from /proc/<pid>/status."""
    out: dict[str, int] = {}
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return out
    for line in text.splitlines():
        name, _, value = line.partition(":")
        if name in ("VmRSS", "VmHWM"):
            out[name.lower() + "_kb"] = int(value.split()[0])
    return out


def cpu_ms(pid: int) -> float:
    """CPU time (user + system, every thread) a process has used so far, in ms."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) * 1e3 / os.sysconf("SC_CLK_TCK")


def thread_counters(pid: int) -> dict[str, tuple[float, float]]:
    """Per live thread of a process: (context switches, ms it was runnable but waited for
    a core: the scheduler's run-queue time from ``schedstat``), so far."""
    out: dict[str, tuple[float, float]] = {}
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tasks:
        try:
            text = Path(f"/proc/{pid}/task/{tid}/status").read_text()
            sched = Path(f"/proc/{pid}/task/{tid}/schedstat").read_text().split()
        except OSError:  # the thread ended meanwhile
            continue
        switches = sum(int(line.split()[-1]) for line in text.splitlines()
                       if "ctxt_switches:" in line)
        out[tid] = (float(switches), int(sched[1]) / 1e6 if len(sched) >= 2 else 0.0)
    return out


def proc_counters(pid: int, since: dict[str, float] | None = None) -> dict[str, float]:
    """A process's counters: ``cpu_ms`` (user + system, every thread), ``minflt`` (minor
    page faults: fresh memory mapped), ``ctxsw`` (voluntary + involuntary context
    switches: thread wake-ups and preemptions), ``runq_wait_ms`` (time its threads were
    runnable but waited for a core) and ``threads`` (now). Unlike wall times, fault and
    switch counts do not grow when the machine is busy.

    So far; or, given an earlier reading as ``since``, the change since it: switches and
    run-queue time thread by thread (a thread that ended meanwhile takes its counts with
    it, so they are not summed over the threads now alive), a thread started since counted
    whole."""
    out: dict[str, float] = {"cpu_ms": cpu_ms(pid)}
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
        out["minflt"] = float(fields[7])
        out["threads"] = float(fields[17])
    except OSError:
        return {**out, "minflt": float("nan"), "ctxsw": float("nan"),
                "threads": float("nan"), "runq_wait_ms": float("nan")}
    tasks = thread_counters(pid)
    out["ctxsw"] = sum(c for c, _ in tasks.values())
    out["runq_wait_ms"] = sum(w for _, w in tasks.values()) if tasks else float("nan")
    if since is not None:
        before = {tid: (since.get(f"ctxsw:{tid}", 0.0), since.get(f"runq:{tid}", 0.0))
                  for tid in tasks}
        out["cpu_ms"] -= since["cpu_ms"]
        out["minflt"] -= since["minflt"]
        out["ctxsw"] = sum(c - before[tid][0] for tid, (c, _) in tasks.items())
        out["runq_wait_ms"] = sum(w - before[tid][1] for tid, (_, w) in tasks.items())
        return out
    for tid, (c, w) in tasks.items():  # for a later reading's ``since``
        out[f"ctxsw:{tid}"] = c
        out[f"runq:{tid}"] = w
    return out


#: keys of the transport probe: this process puts pings, the pong child puts each back
PING_KEY = "stereonav/bench-probe/ping"
PONG_KEY = "stereonav/bench-probe/pong"
#: the probe's payload, a small message (a Direction is about 150 bytes)
PING_BYTES = 100


def pong(endpoint: str, mode: str) -> int:
    """The transport probe's other process: every ping straight back as a pong."""
    stop = install_stop_handlers()
    session = open_session(zenoh_config(mode, [endpoint]), stop, what="bench pong",
                           timeout=30)
    if session is None:
        return 1
    publisher = session.declare_publisher(PONG_KEY, express=True)

    def echo(sample: zenoh.Sample) -> None:
        sample.payload.to_bytes()        # the copy out every subscriber of stereonav makes
        publisher.put(sample.payload)    # the same payload back (shared memory stays shared)

    sub = session.declare_subscriber(PING_KEY, echo)
    token = declare_alive(session, ROBOT, "pong")
    try:
        stop.wait()
    finally:
        undeclare_all(token, sub, publisher)
        session.close()
    return 0


def zenoh_one_way(session: zenoh.Session, stop: threading.Event, count: int, rate: float,
                  payload_bytes: int = PING_BYTES, shared: ShmPayloads | None = None
                  ) -> dict[str, Any]:
    """Zenoh's own one-way latency between two processes, on the pipeline's links: half the
    round trip of a ``payload_bytes`` message to the pong child and back, one every
    1 / rate s (as frames come), p50/p99 over ``count`` (the child must be up:
    :func:`wait_alive`). With ``shared``, each ping is put as the services put a payload
    of that size (copied into shared memory from 64 kB); the pong copies it out as a
    subscriber does and sends the same payload back. So a hop of the pipeline costs
    this plus stereonav's own work (encoding, decoding, the hand-over to the loop)."""
    got: dict[int, int] = {}
    lock = threading.Lock()
    payload_bytes = max(8, payload_bytes)

    def on_pong(sample: zenoh.Sample) -> None:
        now = time.perf_counter_ns()
        data = sample.payload.to_bytes()
        with lock:
            got.setdefault(int.from_bytes(data[:8], "little"), now)

    sub = session.declare_subscriber(PONG_KEY, on_pong)
    publisher = session.declare_publisher(PING_KEY, express=True)
    sent: dict[int, int] = {}
    filler = bytes(payload_bytes - 8)
    try:
        pacer = RatePacer(rate)
        for i in range(count + 5):  # the first 5: links and routes warming up
            if stop.is_set():
                break
            pacer.wait()
            sent[i] = time.perf_counter_ns()
            ping = i.to_bytes(8, "little") + filler
            publisher.put(ping if shared is None else shared.wrap(ping))
        time.sleep(0.5)
    finally:
        undeclare_all(sub, publisher)
    with lock:
        one_way = [(got[i] - sent[i]) / 2e6 for i in sent if i >= 5 and i in got]
    return {"payload_bytes": payload_bytes, "rate_hz": rate, "sent": max(0, len(sent) - 5),
            "returned": len(one_way), "one_way_ms": _rounded(percentiles(one_way)),
            "mean_ms": round(float(np.mean(one_way)), 3) if one_way else None,
            # every ping: the three hops' distributions are combined (chain_p50_ms)
            "samples_ms": [round(v, 4) for v in one_way]}


def chain_p50_ms(samples: list[list[float]]) -> float | None:
    """The median of a message's latency through the hops in sequence, Zenoh alone: the
    p50 of ``a + b + c`` over every combination of one measured one-way latency per hop
    (independent hops). A frame crosses the three hops one after the other, so its
    overhead is a sum; on a shared host each hop's latency is skewed (a few wake-ups wait
    for a core), and the median of a sum of skewed latencies is above the sum of their
    medians: this is the figure a frame's overhead p50 can be held to, hop for hop."""
    if not samples or any(not s for s in samples):
        return None
    total = np.zeros(1)
    for s in samples:
        total = np.add.outer(total, np.asarray(s, np.float64)).ravel()
        if total.size > 2_000_000:  # bound the work: a random subset is as good a median
            total = np.random.default_rng(0).choice(total, 1_000_000, replace=False)
    return float(np.median(total))


#: pings per message size of each run's probe (:func:`hop_payload_bytes`)
HOP_PROBE_COUNT = 60


def hop_payload_bytes(frames: list[tuple[np.ndarray, np.ndarray]], max_disparity: int
                      ) -> dict[str, int]:
    """The payload sizes of a frame's three hops: its pair, its disparity map (with the
    timings and view a service adds) and its direction, as encoded for this run."""
    left, right = frames[0]
    pair = images.pair_from_images(left, right, robot=ROBOT, seq=2**31, stamp_ns=time.time_ns())
    disp = images.disparity_from_array(
        np.zeros(left.shape[:2], np.uint8), robot=ROBOT, seq=2**31, stamp_ns=time.time_ns(),
        max_disparity=max_disparity, view=messages.View(99.99, 99.99, 0.999),
        timings_ms=dict.fromkeys(("transit", "wait", "decode", "stereo", "view", "total"),
                                 12.345))
    direction = decide_logic.decide_from_disparity(disp)
    return {"pair": len(messages.encode_pair(pair)),
            "disparity": len(messages.encode_disparity(disp)),
            "direction": len(messages.encode_direction(replace(direction, latency_ms=12.345)))}


def bus_against_zenoh(nominal: dict[str, Any], probes: dict[str, dict[str, Any]]
                      ) -> dict[str, Any]:
    """The pipeline's hops against Zenoh alone for the same messages (p50s): each hop over
    its message's one-way latency, and the overhead beyond compute over the three one-way
    latencies together (the issue's measure: at most 1.5 x), with what the three hops leave
    unexplained (the disparity service's wait for its loop, decoding before the stereo,
    decide's hand-over)."""
    own = {hop: probes[hop]["one_way_ms"]["p50"] for hop in ("pair", "disparity", "direction")}
    hops = {hop: nominal["hop_ms"][hop]["p50"] for hop in own}
    overhead = nominal["overhead_ms"]["p50"]
    total = sum(v for v in own.values() if v is not None) if all(own.values()) else None
    chain = chain_p50_ms([probes[hop].get("samples_ms") or [] for hop in own])
    means = {hop: probes[hop].get("mean_ms") for hop in own}
    return {
        "zenoh_one_way_ms": own,
        "hop_over_one_way": {hop: (round(hops[hop] / own[hop], 2)
                                   if hops[hop] is not None and own[hop] else None)
                             for hop in own},
        "zenoh_three_hops_ms": None if total is None else round(total, 3),
        "overhead_over_one_way": (round(overhead / total, 2)
                                  if overhead is not None and total else None),
        # the three hops as a frame crosses them: p50 of their sum (chain_p50_ms)
        "zenoh_chain_p50_ms": None if chain is None else round(chain, 3),
        "overhead_over_chain": (round(overhead / chain, 2)
                                if overhead is not None and chain else None),
        "overhead_beyond_wait_over_chain": (
            round(nominal["overhead_beyond_wait_ms"]["p50"] / chain, 2)
            if nominal.get("overhead_beyond_wait_ms", {}).get("p50") is not None and chain
            else None),
        "zenoh_one_way_mean_ms": means,
    }


#: one busy core until the deadline (argv[1], time.time() seconds)
_BUSY = "import sys, time\nend = float(sys.argv[1])\nwhile time.time() < end:\n    pass\n"


class BusyLoad:
    """``n`` busy processes, each ending by itself at ``time.time() + seconds`` (and
    terminated by :meth:`stop` or on leaving the ``with`` block, whichever is first)."""

    def __init__(self, n: int, seconds: float) -> None:
        deadline = time.time() + seconds
        self.procs = [subprocess.Popen([sys.executable, "-c", _BUSY, repr(deadline)],
                                       stdin=subprocess.DEVNULL)
                      for _ in range(n)]

    def stop(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.terminate()
        for proc in self.procs:
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def __enter__(self) -> BusyLoad:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _median_ms(values: list[float]) -> float:
    return float(np.median(values)) if values else float("nan")


def stage_breakdown(size: tuple[int, int], frames: list[tuple[np.ndarray, np.ndarray]],
                    max_disparity: int, rounds: int = 20) -> dict[str, dict[str, float]]:
    """Median wall and CPU ms per frame of each stage, in this process (no Zenoh).

    ``read``: the sample's two PNGs decoded and resized (what ``--source sample`` does; a
    live camera's read is the driver's); ``pair_encode``: images -> Pair -> msgpack;
    ``pair_decode``: msgpack -> Pair -> images; ``gray``/``enhance``/``match``: the stereo
    (:func:`stereo.timed_stages`); ``view``: the blind-view measures the disparity service
    adds to every map (:func:`blindness.view_quality`); ``disparity_encode``; ``decide``:
    disparity decode, traversability, fuzzy, direction encode.
    """
    params = stereo.StereoParams(max_disparity=max_disparity)
    folder = scenes.sample_dir()
    manifest = scenes.load_manifest()["frames"]
    stages: dict[str, list[tuple[float, float]]] = {}

    def timed(name: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
        w0, c0 = time.perf_counter(), time.thread_time()
        out = fn(*args, **kwargs)
        stages.setdefault(name, []).append(((time.perf_counter() - w0) * 1e3,
                                            (time.thread_time() - c0) * 1e3))
        return out

    def read(i: int) -> None:
        for side in ("left", "right"):
            img = cv2.imread(str(folder / manifest[i % len(manifest)][side]),
                             cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise scenes.SceneError(f"cannot read {folder}/{manifest[i][side]}")
            cv2.resize(img, size, interpolation=cv2.INTER_AREA if size[0] < img.shape[1]
                       else cv2.INTER_LINEAR)

    def encode_pair(left: np.ndarray, right: np.ndarray, seq: int) -> bytes:
        return messages.encode_pair(images.pair_from_images(
            left, right, robot=ROBOT, seq=seq, stamp_ns=time.time_ns()))

    def decode_pair(payload: bytes) -> tuple[np.ndarray, np.ndarray]:
        return images.pair_images(messages.decode_pair(payload))

    def encode_disparity(disp: np.ndarray, seq: int) -> bytes:
        return messages.encode_disparity(images.disparity_from_array(
            disp, robot=ROBOT, seq=seq, stamp_ns=time.time_ns(),
            max_disparity=max_disparity, timings_ms={}))

    def decide(payload: bytes) -> bytes:
        return messages.encode_direction(decide_logic.decide_from_disparity(
            messages.decode_disparity(payload)))

    for i in range(rounds + 1):
        left, right = frames[i % len(frames)]
        timed("read", read, i)
        payload = timed("pair_encode", encode_pair, left, right, i)
        gl, gr = timed("pair_decode", decode_pair, payload)
        disp, times = stereo.timed_stages(gl, gr, params)
        for name, (wall, cpu) in times.items():
            stages.setdefault(name, []).append((wall, cpu))
        timed("view", blindness.view_quality, gl, gr, params)
        out = timed("disparity_encode", encode_disparity, disp, i)
        timed("decide", decide, out)
    return {name: {"wall_ms": round(_median_ms([w for w, _ in v[1:]]), 3),
                   "cpu_ms": round(_median_ms([c for _, c in v[1:]]), 3)}
            for name, v in stages.items()}


class Bench:
    def __init__(self, session: zenoh.Session, args: argparse.Namespace,
                 pids: dict[str, int] | None = None,
                 stop: threading.Event | None = None) -> None:
        self.session = session
        self.args = args
        self.stop = threading.Event() if stop is None else stop
        self.pids = {**(pids or {}), "camera": os.getpid()}
        self.inbox = Inbox()
        self.seq = 0
        self.publisher = session.declare_publisher(
            keys.pair_key(ROBOT), encoding=zenoh_encoding(messages.PAIR), express=True)
        self.shared = ShmPayloads()  # as the camera publishes
        self.put_ms: dict[int, float] = {}

    def status(self, service: str) -> dict[str, Any]:
        found = query_status(self.session, ROBOT, service, timeout=3.0)
        return found[0] if found else {}

    def publish(self, frames: list[tuple[np.ndarray, np.ndarray]], rate: float,
                seconds: float) -> range:
        pacer = RatePacer(rate)
        first = self.seq
        end = time.monotonic() + seconds
        i = 0
        while time.monotonic() < end:
            pacer.wait()
            left, right = frames[i % len(frames)]
            stamp_ns = time.time_ns()
            pair = images.pair_from_images(left, right, robot=ROBOT, seq=self.seq,
                                             stamp_ns=stamp_ns)
            self.publisher.put(self.shared.wrap(messages.encode_pair(pair)))
            # the camera's own part of the pair's hop: message made, copied, handed to Zenoh
            self.put_ms[self.seq] = (time.time_ns() - stamp_ns) / 1e6
            self.seq += 1
            i += 1
        return range(first, self.seq)

    def measure(self, frames: list[tuple[np.ndarray, np.ndarray]], rate: float,
                seconds: float, settle: float) -> dict[str, Any]:
        before = {s: self.status(s) for s in SERVICES}
        cpu0 = {name: proc_counters(pid) for name, pid in self.pids.items()}
        seqs = self.publish(frames, rate, seconds)
        time.sleep(settle)
        cpu1 = {name: proc_counters(pid, since=cpu0[name]) for name, pid in self.pids.items()}
        after = {s: self.status(s) for s in SERVICES}
        decide_ms = (after["decide"].get("compute_ms") or {}).get("p50") or 0.0
        publish_ms = (after["disparity"].get("publish_ms") or {}).get("p50")
        decide_wait_ms = (after["decide"].get("wait_ms") or {}).get("p50")
        with self.inbox.lock:
            arrivals = {s: self.inbox.arrivals[s] for s in seqs if s in self.inbox.arrivals}
            timings = {s: self.inbox.timings[s] for s in seqs if s in self.inbox.timings}
        latency, compute, overhead, wait, leg1, leg2 = [], [], [], [], [], []
        transit: list[float] = []
        hop_disparity, at_decide, hop_direction = [], [], []
        parts: list[tuple[float, float, float, float, float]] = []
        for seq, (recv_ns, stamp_ns, decided_ms) in arrivals.items():
            lat = (recv_ns - stamp_ns) / 1e6
            latency.append(lat)
            t = timings.get(seq)
            if t is not None:
                c = t.get("total", 0.0) + decide_ms
                compute.append(c)
                overhead.append(lat - c)
                wait.append(t.get("wait", 0.0))
                # overhead up to the disparity map's arrival here, and after it
                leg1.append(t["_arrival_ms"] - t.get("total", 0.0))
                transit.append(t.get("transit", 0.0))
                leg2.append(lat - t["_arrival_ms"] - decide_ms)
                # published about when the service's timings end; here as at decide
                hop_disparity.append(t["_arrival_ms"] - t.get("transit", 0.0)
                                     - t.get("wait", 0.0) - t.get("total", 0.0))
                at_decide.append(decided_ms - t["_arrival_ms"])
                # the overhead's parts, which add up to it frame by frame
                parts.append((t.get("transit", 0.0), t.get("wait", 0.0), hop_disparity[-1],
                              at_decide[-1] - decide_ms, lat - decided_ms))
            hop_direction.append(lat - decided_ms)

        def delta(service: str, name: str) -> int:
            return int(after[service].get(name, 0)) - int(before[service].get(name, 0))

        handled = {name: len(seqs) for name in self.pids}
        handled.update({s: delta(s, "processed") for s in SERVICES if s in self.pids})

        return {
            "rate_hz": round(rate, 2), "seconds": seconds, "sent": len(seqs),
            "decided": len(arrivals),
            "dropped": {s: delta(s, "dropped") for s in SERVICES},
            "latency_ms": _rounded(percentiles(latency)),
            "compute_ms": _rounded(percentiles(compute)),
            "overhead_ms": _rounded(percentiles(overhead)),
            "wait_ms": _rounded(percentiles(wait)),
            "pair_transit_ms": _rounded(percentiles(transit)),
            "overhead_to_disparity_ms": _rounded(percentiles(leg1)),
            "overhead_after_disparity_ms": _rounded(percentiles(leg2)),
            "decide_compute_ms": round(decide_ms, 3),
            "camera_publish_ms": _rounded(percentiles(
                [self.put_ms[s] for s in seqs if s in self.put_ms])),
            # decide's hand-over from Zenoh's callback to its loop (its status, recent frames)
            "decide_wait_ms": None if decide_wait_ms is None else round(decide_wait_ms, 3),
            # the overhead less the disparity service's wait (for the previous pair's
            # stereo, when pairs come faster than it, and its hand-over): the bus's part
            "overhead_beyond_wait_ms": _rounded(percentiles(
                [sum(p) - p[1] for p in parts])),
            # the disparity service's own part of the map's hop: encode + put (its status)
            "disparity_publish_ms": None if publish_ms is None else round(publish_ms, 3),
            "hop_ms": {"pair": _rounded(percentiles(transit)),
                       "disparity": _rounded(percentiles(hop_disparity)),
                       "direction": _rounded(percentiles(hop_direction))},
            "decide_wait_and_compute_ms": _rounded(percentiles(at_decide)),
            # means add up where medians do not: overhead = pair hop + wait + map hop
            # (decode, encode, put, Zenoh) + decide beyond its median compute + direction hop
            "overhead_mean_ms": round(float(np.mean([sum(p) for p in parts])), 3)
            if parts else None,
            "overhead_parts_mean_ms": dict(zip(
                ("pair", "wait", "disparity", "decide", "direction"),
                (round(float(v), 3) for v in np.mean(parts, axis=0)), strict=True))
            if parts else None,
            "cpu_ms_per_frame": {name: round(cpu1[name]["cpu_ms"] / len(arrivals), 2)
                                 if arrivals else None for name in self.pids},
            # per frame each process handled: the camera side and the router carry every
            # frame sent, the services every frame they processed (drops cost little)
            **{f"{what}_per_handled": {
                name: round(cpu1[name][what] / handled[name], 2)
                if handled[name] else None for name in self.pids}
               for what in ("cpu_ms", "minflt", "ctxsw", "runq_wait_ms")},
            "threads": {name: cpu1[name]["threads"] for name in self.pids},
        }

    def run_size(self, size: tuple[int, int]) -> dict[str, Any]:
        frames = scenes.sample_pairs(size)
        self.measure(frames, 5.0, 1.0, 0.5)           # warm-up: allocations at this size
        # Zenoh alone, for each hop's message at this size: just before the frames (the
        # pipeline idle), and again while they run (the same contention for the cores)
        sizes = hop_payload_bytes(frames, self.args.max_disparity)
        probes = {hop: zenoh_one_way(self.session, self.stop, HOP_PROBE_COUNT, self.args.rate,
                                     n, self.shared) for hop, n in sizes.items()}
        during: dict[str, dict[str, Any]] = {}
        per_hop = max(10, int(self.args.seconds * self.args.rate / len(sizes)) - 10)

        def probe_during() -> None:
            for hop, n in sizes.items():
                during[hop] = zenoh_one_way(self.session, self.stop, per_hop, self.args.rate,
                                            n, self.shared)

        prober = threading.Thread(target=probe_during, name="bench-probe", daemon=True)
        prober.start()
        nominal = self.measure(frames, self.args.rate, self.args.seconds, 1.0)
        prober.join()
        nominal.update(bus_against_zenoh(nominal, probes))
        if len(during) == len(sizes):
            nominal["during_frames"] = bus_against_zenoh(nominal, during)
        compute = nominal["compute_ms"]["p50"]
        sustain = 1000.0 / compute if compute and compute > 0 else self.args.rate
        overload = self.measure(frames, 2.0 * sustain, self.args.seconds,
                                max(1.0, 3 * compute / 1e3))
        # against the compute measured in the same phase (under overload the machine is
        # busier, so each frame's compute is slower too)
        p99 = overload["latency_ms"]["p99"]
        busy = overload["compute_ms"]["p50"] or compute
        overload["p99_under_3x_compute"] = bool(p99 is not None and busy
                                                and p99 < 3.0 * busy)
        return {"size": f"{size[0]}x{size[1]}", "width": size[0], "height": size[1],
                "sustainable_hz": round(sustain, 1), "nominal": nominal,
                "overload": overload, "zenoh_one_way": probes,
                "zenoh_one_way_during": during,
                "stages": stage_breakdown(size, frames, self.args.max_disparity)}


def _rounded(d: dict[str, float]) -> dict[str, float | None]:
    return {k: (None if v != v else round(v, 3)) for k, v in d.items()}


def _fmt(v: float | None, spec: str = ".1f") -> str:
    return "-" if v is None else format(v, spec)


def table(result: dict[str, Any]) -> str:
    head = (f"{'size':<8} {'phase':<9} {'rate':>7} {'sent':>5} {'decided':>7} "
            f"{'dropped':>7} {'lat p50':>8} {'lat p99':>8} {'compute':>8} "
            f"{'overhead':>9} {'wait':>6}")
    lines = ["capture -> decision through the router (ms; compute = decode + stereo + decide, "
             "overhead = latency - compute)", head, "-" * len(head)]
    for run in result["runs"]:
        for phase in ("nominal", "overload"):
            m = run[phase]
            label = "rate" if phase == "nominal" else "2x sust."
            dropped = sum(m["dropped"].values())
            lines.append(
                f"{run['size']:<8} {label:<9} {m['rate_hz']:>5.1f}Hz {m['sent']:>5} "
                f"{m['decided']:>7} {dropped:>7} {_fmt(m['latency_ms']['p50']):>8} "
                f"{_fmt(m['latency_ms']['p99']):>8} {_fmt(m['compute_ms']['p50']):>8} "
                f"{_fmt(m['overhead_ms']['p50']):>9} {_fmt(m['wait_ms']['p50']):>6}")
        o = run["overload"]
        verdict = "yes" if o["p99_under_3x_compute"] else "NO"
        lines.append(f"{'':<8} sustainable about {run['sustainable_hz']:.1f} Hz; at 2x: p99 "
                     f"{_fmt(o['latency_ms']['p99'])} ms < 3 x compute "
                     f"{_fmt(3 * (o['compute_ms']['p50'] or 0))} ms: {verdict}")
    for run in result["runs"]:
        lines.append("")
        lines.extend(breakdown_table(run))
    t = result["zenoh_one_way"]
    lines.append("")
    lines.append(f"Zenoh alone, one way between two processes ({t['payload_bytes']} bytes at "
                 f"{t['rate_hz']:g} Hz, half the round trip through the same router, "
                 f"{t['returned']} of {t['sent']}): p50 {_fmt(t['one_way_ms']['p50'], '.2f')} "
                 f"ms, p99 {_fmt(t['one_way_ms']['p99'], '.2f')} ms")
    lines.extend(bus_table(result))
    lines.append("")
    lines.append("resident memory (MB): " + ", ".join(
        f"{name} {m.get('vmrss_kb', 0) / 1024:.0f} (peak {m.get('vmhwm_kb', 0) / 1024:.0f})"
        for name, m in result["memory"].items()))
    lines.append(f"machine: {result['machine']['cpus']} CPUs, load average "
                 f"{result['machine']['load_1min']:.2f} at the start, "
                 f"{result['machine']['load_1min_end']:.2f} at the end, "
                 f"{result['load']} busy processes beside the pipeline (shared: numbers "
                 "are noisy)")
    return "\n".join(lines)


def bus_table(result: dict[str, Any]) -> list[str]:
    """Each hop of the paced run against Zenoh alone for the same message, p50 ms: measured
    just before the frames, and while they ran."""
    lines = ["the bus against Zenoh alone, same messages, same run (p50 ms: pipeline / Zenoh "
             "one way = ratio)"]
    for run in result["runs"]:
        m = run["nominal"]
        own = m["zenoh_one_way_ms"]
        hops = "  ".join(
            f"{hop} ({run['zenoh_one_way'][hop]['payload_bytes']} B) "
            f"{_fmt(m['hop_ms'][hop]['p50'], '.2f')} / {_fmt(own[hop], '.2f')} = "
            f"{_fmt(m['hop_over_one_way'][hop], '.1f')} x" for hop in own)
        lines.append(f"  {run['size']:<8} {hops}")
        lines.append(f"  {'':<8} overhead beyond compute {_fmt(m['overhead_ms']['p50'], '.2f')}"
                     f" / three hops {_fmt(m['zenoh_three_hops_ms'], '.2f')} = "
                     f"{_fmt(m['overhead_over_one_way'], '.2f')} x (target 1.5 x); / the "
                     f"three hops in sequence (p50 of their sum) "
                     f"{_fmt(m.get('zenoh_chain_p50_ms'), '.2f')} = "
                     f"{_fmt(m.get('overhead_over_chain'), '.2f')} x")
        d = m.get("during_frames")
        if d:
            lines.append(f"  {'':<8} Zenoh alone while the frames ran: " + ", ".join(
                f"{hop} {_fmt(d['zenoh_one_way_ms'][hop], '.2f')} "
                f"({_fmt(d['hop_over_one_way'][hop], '.1f')} x)" for hop in own)
                + f"; overhead / three hops = {_fmt(d['overhead_over_one_way'], '.2f')} x, "
                f"/ in sequence {_fmt(d.get('overhead_over_chain'), '.2f')} x")
        parts = m.get("overhead_parts_mean_ms")
        if parts:
            lines.append(f"  {'':<8} overhead mean {_fmt(m['overhead_mean_ms'], '.2f')} = "
                         + " + ".join(f"{name} {_fmt(v, '.2f')}" for name, v in parts.items())
                         + f"; less the disparity wait, p50 "
                         f"{_fmt(m['overhead_beyond_wait_ms']['p50'], '.2f')} = "
                         f"{_fmt(m.get('overhead_beyond_wait_over_chain'), '.2f')} x in sequence"
                         + "; Zenoh alone, mean: " + ", ".join(
                             f"{hop} {_fmt(v, '.2f')}"
                             for hop, v in m["zenoh_one_way_mean_ms"].items()))
    return lines


#: (label, stage key) of the in-process breakdown, in pipeline order
STAGES = (("camera read (2 PNG + resize)", "read"), ("pair encode", "pair_encode"),
          ("pair decode", "pair_decode"), ("stereo: gray/copies", "gray"),
          ("stereo: LoG enhancement", "enhance"),
          ("stereo: costs + aggregation + WTA", "match"),
          ("blind-view check (texture, correlation, 1/4 L-R)", "view"),
          ("disparity encode", "disparity_encode"),
          ("decide: decode + traversability + fuzzy + encode", "decide"))


def breakdown_table(run: dict[str, Any]) -> list[str]:
    """Per-stage wall and CPU ms of one size (in-process stages, hops, process CPU)."""
    m = run["nominal"]
    lines = [f"{run['size']} at {m['rate_hz']:.0f} Hz, per frame (ms)   wall p50   CPU p50"]
    for label, key in STAGES:
        st = run["stages"].get(key, {})
        lines.append(f"  {label:<48} {_fmt(st.get('wall_ms'), '.2f'):>8} "
                     f"{_fmt(st.get('cpu_ms'), '.2f'):>8}")
    hops = m["hop_ms"]
    for label, key in (("hop pair: publish -> disparity (incl. encode)", "pair"),
                       ("hop disparity: publish -> decide", "disparity"),
                       ("hop direction: decision -> camera side", "direction")):
        lines.append(f"  {label:<48} {_fmt(hops[key]['p50'], '.2f'):>8} {'':>8}")
    lines.append(f"  {'pair hop, in the camera: encode + copy + put':<48} "
                 f"{_fmt(m.get('camera_publish_ms', {}).get('p50'), '.2f'):>8}")
    lines.append(f"  {'map hop, in the service: encode + put':<48} "
                 f"{_fmt(m.get('disparity_publish_ms'), '.2f'):>8}")
    lines.append(f"  {'disparity service: wait for a core/slot':<48} "
                 f"{_fmt(m['wait_ms']['p50'], '.2f'):>8}")
    lines.append(f"  {'decide: hand-over to its loop':<48} "
                 f"{_fmt(m.get('decide_wait_ms'), '.2f'):>8}")
    lines.append("  whole processes, per frame handled    CPU ms   faults  switches  threads"
                 "   CPU ms per decided frame   waited for a core ms")
    for name in ("camera", "router", *SERVICES):
        lines.append(f"    {name:<34} {_fmt(m['cpu_ms_per_handled'].get(name), '.1f'):>7} "
                     f"{_fmt(m['minflt_per_handled'].get(name), '.0f'):>8} "
                     f"{_fmt(m['ctxsw_per_handled'].get(name), '.0f'):>9} "
                     f"{_fmt(m['threads'].get(name), '.0f'):>8} "
                     f"{_fmt(m['cpu_ms_per_frame'].get(name), '.1f'):>10} "
                     f"{_fmt(m['runq_wait_ms_per_handled'].get(name), '.2f'):>22}")
    return lines


def run(args: argparse.Namespace, sizes: list[tuple[int, int]], log_dir: Path) -> int:
    load_start = os.getloadavg()[0]
    # bounded: the run's expected length (start-up, per size three phases and the
    # breakdown) with a generous margin; stopped as soon as the run ends
    busy = BusyLoad(args.load, 90.0 + len(sizes) * (3 * args.seconds + 30.0))
    try:
        return _run(args, sizes, log_dir, load_start)
    finally:
        busy.stop()


def _run(args: argparse.Namespace, sizes: list[tuple[int, int]], log_dir: Path,
         load_start: float) -> int:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    stop = install_stop_handlers()
    pipeline = Pipeline(
        services=(*(Service(name, mode=args.mode,
                            flags=(("max-disparity", args.max_disparity),)
                            if name == "disparity" else ()) for name in SERVICES),
                  # the transport probe's other process (stereonav bench --pipeline --pong)
                  Service("pong", command="bench", robot="", connect=(),
                          args=("--pipeline", "--pong", endpoint, args.mode))),
        router=Router(listen=(endpoint,)), robot=ROBOT, ready_timeout_s=60, name="bench")
    session = None
    launch = Launch(pipeline, watch=lambda endpoints: AliveWatcher.on(session),
                    log_dir=log_dir, stop=stop)
    conf = zenoh_config(args.mode, [endpoint])
    subs: list[Any] = []
    try:
        launch.start_router()
        launch.start(wait=False)
        children = [launch.child(name) for name in ("router", *SERVICES)]
        session = open_session(conf, stop, what="bench", timeout=30)
        if session is None:
            print("stereonav bench: the router did not come up", file=sys.stderr)
            return 1
        try:
            launch.wait_ready(SERVICES)
        except LaunchError as exc:
            print(f"stereonav bench: services not up: {exc}", file=sys.stderr)
            return 1
        if wait_alive(session, [keys.alive_key(ROBOT, "pong")], timeout=60, stop=stop):
            print("stereonav bench: the transport probe (pong) is not up", file=sys.stderr)
            return 1
        bench = Bench(session, args, {name: child.popen.pid for name, child in
                                      zip(("router", *SERVICES), children[:3], strict=True)},
                      stop)
        subs = [session.declare_subscriber(keys.direction_key(ROBOT), bench.inbox.on_direction),
                session.declare_subscriber(keys.disparity_key(ROBOT), bench.inbox.on_disparity),
                bench.publisher]
        time.sleep(0.3)
        transport = zenoh_one_way(session, stop, PROBE_COUNT, args.rate)
        runs = []
        for size in sizes:
            if stop.is_set():
                return 130
            log.info("measuring %dx%d", *size)
            runs.append(bench.run_size(size))
        names = ("router", *SERVICES)
        result = {
            "runs": runs,
            "memory": {name: memory_kb(child.popen.pid)
                       for name, child in zip(names, children[:3], strict=True)},
            "machine": {"cpus": os.cpu_count(), "load_1min": load_start,
                        "load_1min_end": os.getloadavg()[0]},
            "max_disparity": args.max_disparity,
            "load": args.load,
            "zenoh_one_way": transport,
        }
        print(json.dumps(result, indent=2) if args.json else table(result), flush=True)
        return 0
    finally:
        undeclare_all(*subs)
        launch.close()
        if session is not None:
            session.close()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--pong"] and len(argv) == 3:  # the transport probe's child
        return run_main("bench pong", lambda: pong(argv[1], argv[2]))
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    bound_heap()  # this process publishes as the camera service does (services/camera.py)
    return run_main("bench", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    sizes = [parse_size(s) for s in args.sizes.split(",") if s.strip()]
    if not sizes:
        raise UsageError("--sizes needs at least one WxH")
    if not args.seconds > 0:
        raise UsageError(f"--seconds must be > 0, got {args.seconds:g}")
    if not args.rate > 0:
        raise UsageError(f"--rate must be > 0, got {args.rate:g}")
    if not 0 <= args.load <= 64:
        raise UsageError(f"--load must be 0..64 busy processes, got {args.load}")
    for w, _ in sizes:
        if w <= args.max_disparity + 40:
            raise UsageError(f"width {w} is too small for --max-disparity "
                             f"{args.max_disparity}")
    try:
        with tempfile.TemporaryDirectory(prefix="stereonav-bench-") as tmp:
            return run(args, sizes, Path(tmp))
    except BrokenPipeError:    # the reader went away (| head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
