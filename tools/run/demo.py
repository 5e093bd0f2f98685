"""``stereonav demo``: the whole pipeline on this machine, on the bundled sample.

Starts a Zenoh router and the disparity and decide services as child processes on loopback
(a free port) through the launcher (:mod:`stereonav.common.runtime.launch`; the same
pipeline as ``deploy/pipelines/demo.toml``), waits for their liveliness tokens, replays
the bundled sample once through the camera service, prints each decision as it arrives
next to the sample's expected action, then a summary (frames decided vs sent, action
agreement, latency p50/p99/max) and stops everything. Exit 0 when every frame got its
expected decision, 1 otherwise (the services' logs are printed then). Ctrl-C, SIGTERM or a
closed terminal (SIGHUP) stops it with the summary so far (exit 130); the children are in
their own process groups and get SIGTERM from the kernel if the demo itself is killed
(Linux), so none is left holding the port.
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from stereonav.common.bus.config import zenoh_config
from stereonav.common.bus.session import open_session, undeclare_all
from stereonav.common.bus.status import AliveWatcher
from stereonav.common.datasets import scenes
from stereonav.common.errors import StereonavError, UsageError
from stereonav.common.logic.stats import percentiles
from stereonav.common.runtime.children import Child, free_port, port_is_free
from stereonav.common.runtime.errors import LaunchError
from stereonav.common.runtime.launch import Launch, Pipeline, Router, Service
from stereonav.common.runtime.process import (
    STOP_SIGNALS_WITH_HUP,
    install_stop_handlers,
    run_main,
    setup_logging,
)
from stereonav.common.wire import keys, messages
from stereonav.common.wire.messages import Direction, MessageError

log = logging.getLogger(__name__)

ROBOT = "demo"
SERVICES = ("disparity", "decide")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav demo",
        description="Run router + camera + disparity + decide on the bundled sample and "
                    "check every decision against the sample's expected actions.")
    parser.add_argument("--fps", type=float, default=10.0,
                        help="replay rate of the sample (default 10)")
    parser.add_argument("--port", type=int, default=0,
                        help="router port on 127.0.0.1 (default: a free one)")
    parser.add_argument("--timeout", type=float, default=60.0, metavar="S",
                        help="give up after S seconds in all (default 60)")
    parser.add_argument("--quiet", action="store_true", help="print the summary only")
    parser.add_argument("--log-dir", metavar="DIR",
                        help="keep the children's logs in DIR (default: a temporary folder, "
                             "shown when something fails)")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output from the demo itself")
    return parser


@dataclass
class Tally:
    expected: list[str]
    decisions: dict[int, Direction] = field(default_factory=dict)
    stale: int = 0
    bad: int = 0
    lock: threading.Lock = field(default_factory=threading.Lock)
    event: threading.Event = field(default_factory=threading.Event)

    def add(self, d: Direction) -> Direction | None:
        with self.lock:
            if d.stale:
                self.stale += 1
                return None
            if d.seq in self.decisions:
                return None
            self.decisions[d.seq] = d
            if len(self.decisions) >= len(self.expected):
                self.event.set()
            return d


def format_decision(d: Direction, expected: str | None) -> str:
    mark = "ok" if d.action == expected else f"WRONG (expected {expected})"
    return (f"  {d.seq:>4}  {d.action:<8} {d.angle_deg:+6.1f} deg  back {d.backward:4.2f}  "
            f"T {d.left_pct:5.1f} {d.center_pct:5.1f} {d.right_pct:5.1f} %  "
            f"{d.latency_ms:6.1f} ms  {mark}")


def summary(tally: Tally, sent: int | None) -> tuple[list[str], bool]:
    """The summary lines and whether all went well; ``sent`` None: not known (yet)."""
    n = len(tally.expected)
    got = tally.decisions
    agree = sum(1 for seq, d in got.items()
                if seq < n and d.action == tally.expected[seq])
    lat = percentiles([d.latency_ms for d in got.values()])
    lines = [
        ("" if sent is None else f"frames sent {sent}, ")
        + f"decided {len(got)} of {n}; actions agree with the sample's expected actions: "
        f"{agree}/{n}",
    ]
    if got:
        lines.append(f"latency capture -> decision (ms): p50 {lat['p50']:.1f}  "
                     f"p99 {lat['p99']:.1f}  max {lat['max']:.1f}")
    ok = sent == n and len(got) == n and agree == n
    return lines, ok


def run(args: argparse.Namespace, log_dir: Path, out: TextIO, stop: threading.Event) -> int:
    expected = scenes.expected_actions()
    port = args.port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    children: list[Child] = []
    tally = Tally(expected)
    printed: queue.SimpleQueue[Direction] = queue.SimpleQueue()
    started = time.monotonic()

    def remaining() -> float:
        return args.timeout - (time.monotonic() - started)

    def interrupted() -> int:
        """Stopped by a signal: what was decided so far, then 130."""
        with tally.lock:
            lines, _ = summary(tally, None)
        print(f"stereonav demo: interrupted; so far {lines[0]}", file=out, flush=True)
        for line in lines[1:]:
            print(line, file=out, flush=True)
        return 130

    def fail(message: str) -> int:
        print(f"stereonav demo: {message}", file=sys.stderr)
        for child in children:
            print(f"----- {child.name} ({child.log_path})\n{child.text()[-4000:]}",
                  file=sys.stderr)
        return 1

    conf = zenoh_config("client", [endpoint])
    session = None
    sub = None
    pipeline = Pipeline(
        services=(Service("disparity"), Service("decide"),
                  Service("camera", after=SERVICES,
                          flags=(("source", "sample"), ("fps", f"{args.fps:g}")))),
        router=Router(listen=(endpoint,)), robot=ROBOT, name="demo")
    launch = Launch(pipeline, watch=lambda endpoints: AliveWatcher.on(session), log_dir=log_dir,
                    stop=stop)
    try:
        try:
            launch.start_router(timeout=max(1.0, remaining()))
        except LaunchError as exc:
            return fail(str(exc))
        launch.start(SERVICES, wait=False)
        children.extend([launch.child("router"), *(launch.child(n) for n in SERVICES)])
        session = open_session(conf, stop, what="demo", timeout=remaining())
        if session is None:
            return interrupted() if stop.is_set() else fail(
                f"router did not come up on {endpoint}")

        def on_direction(sample: object) -> None:
            try:
                d = messages.decode_direction(sample.payload.to_bytes())  # type: ignore[attr-defined]
            except MessageError as exc:
                tally.bad += 1
                log.warning("bad direction: %s", exc)
                return
            new = tally.add(d)
            if new is not None and not args.quiet:
                printed.put(new)      # printed by the main thread (a callback must not block)

        sub = session.declare_subscriber(keys.direction_key(ROBOT), on_direction)
        try:
            try:
                launch.wait_ready(SERVICES, timeout=5.0)
            except LaunchError:
                if not all(c.alive() for c in children):
                    raise
                print("waiting for the services (a first start compiles the stereo kernels, "
                      "which can take a while)...", file=out, flush=True)
                launch.wait_ready(SERVICES, timeout=max(1.0, remaining()))
        except LaunchError as exc:
            return fail(f"services not up in time: {exc}" if "not alive" in str(exc)
                        else str(exc))
        if stop.is_set():
            return interrupted()
        if not args.quiet:
            print(f"router {endpoint}; disparity and decide up after "
                  f"{time.monotonic() - started:.1f} s; replaying {len(expected)} frames at "
                  f"{args.fps:g} fps", file=out, flush=True)
            print(f"  {'seq':>4}  {'action':<8} {'angle':>10}  {'indicator':<9}  "
                  f"{'T_L   T_C   T_R':>19}    {'latency':>7}  check", file=out, flush=True)
        launch.start(["camera"], wait=False)
        camera = launch.child("camera")
        children.append(camera)
        def drain(wait: float) -> None:
            try:
                d = printed.get(timeout=wait)
            except queue.Empty:
                return
            while True:
                exp = expected[d.seq] if d.seq < len(expected) else None
                print(format_decision(d, exp), file=out, flush=True)
                try:
                    d = printed.get_nowait()
                except queue.Empty:
                    return

        while camera.alive() and not stop.is_set() and remaining() > 0:
            drain(0.05)
        if stop.is_set():
            drain(0.01)
            return interrupted()
        if camera.alive():
            return fail(f"timed out after {args.timeout:g} s (replay not finished)")
        if camera.popen.returncode != 0:
            return fail(f"camera failed (exit {camera.popen.returncode})")
        # the last decisions are a frame time behind the camera
        tally.event.wait(min(5.0, max(0.5, remaining())))
        drain(0.01)
        sent = _sent(camera)
        with tally.lock:
            lines, ok = summary(tally, sent if sent is not None else len(expected))
        for line in lines:
            print(line, file=out, flush=True)
        if not ok:
            return fail("some decisions are missing or wrong")
        print("demo ok", file=out, flush=True)
        return 0
    finally:
        if sub is not None:
            undeclare_all(sub)
        launch.close()          # the camera first, then decide, disparity, the router last
        if session is not None:
            session.close()


def _sent(camera: Child) -> int | None:
    """Pairs published, from the camera's last log line."""
    for line in reversed(camera.text().splitlines()):
        if "pairs published" in line:
            try:
                return int(line.rsplit(":", 1)[1].split()[0])
            except (IndexError, ValueError):
                return None
    return None


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    return run_main("demo", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    if not args.fps > 0:
        raise UsageError("--fps must be > 0")
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be 0..65535, got {args.port}")
    if args.port and not port_is_free(args.port):
        # checked before any child starts: they would otherwise reach whatever listens there
        raise UsageError(f"port {args.port} on 127.0.0.1 is in use; choose another --port, "
                         "or leave it out for a free one")
    try:
        scenes.sample_dir()
    except scenes.SceneError as exc:     # a broken install, not the user's input
        raise StereonavError(str(exc)) from None
    stop = install_stop_handlers(signals=STOP_SIGNALS_WITH_HUP)
    try:
        if args.log_dir:
            log_dir = Path(args.log_dir)
            log_dir.mkdir(parents=True, exist_ok=True)
            return run(args, log_dir, sys.stdout, stop)
        with tempfile.TemporaryDirectory(prefix="stereonav-demo-") as tmp:
            return run(args, Path(tmp), sys.stdout, stop)
    except BrokenPipeError:    # e.g. `stereonav demo | head`: everything was stopped
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
