"""``stereonav echo``: print each decision (Direction) as it arrives, one line each.

``robot seq action angle indicator latency`` (stops add their reason), or with
``--json`` one JSON object per line (the message's wire map). ``--count N`` exits after N
messages, ``--timeout S`` after S seconds (exit 1 if nothing arrived by then, naming the
robots that are live). ``--cmd-vel`` (``--topic cmd_vel``) prints drive's velocity commands
(``robot seq linear m/s angular rad/s``, REP 103: positive angular turns left), ``--topic
scan`` scans (``robot seq rays nearest range and bearing, free and unknown shares``),
``--topic odom`` odometry (``robot seq x y yaw v w source``). Without ``--connect`` it looks
for ``stereonav router`` on this machine (tcp/127.0.0.1:7447) and says so when none answers
there.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import queue
import sys
import threading
import time
from typing import TextIO

import zenoh

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_robot,
    tool_config,
    zenoh_log_to_stderr,
)
from stereonav.common.bus.errors import BusError
from stereonav.common.bus.session import open_session, router_problem, undeclare_all
from stereonav.common.bus.status import describe_robots, live_robots
from stereonav.common.errors import UsageError
from stereonav.common.runtime.process import install_stop_handlers, run_main, setup_logging
from stereonav.common.wire import keys, messages
from stereonav.common.wire.messages import CmdVel, Direction, MessageError

log = logging.getLogger(__name__)

#: the topics echo prints
TOPICS = (keys.DIRECTION, keys.CMD_VEL, keys.SCAN, keys.ODOM)
#: silent this long (no --timeout), echo says once which robots are live
SILENCE_NOTE_S = 5.0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav echo",
        description="Print each direction (stereonav/<robot>/direction) as it arrives, or "
                    "drive's velocity commands, the scans or the odometry (--topic).")
    parser.add_argument("--topic", choices=TOPICS, default=keys.DIRECTION,
                        help="what to print: direction (default), cmd_vel, scan or odom")
    parser.add_argument("--cmd-vel", dest="topic", action="store_const", const=keys.CMD_VEL,
                        help="the velocity commands drive sends to the base (--topic cmd_vel)")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument("--count", type=int, metavar="N", help="exit after N messages")
    parser.add_argument("--timeout", type=float, metavar="S", help="exit after S seconds")
    parser.add_argument("--no-stale", action="store_true",
                        help="leave out the fail-safe stop messages")
    add_zenoh_arguments(parser, allow_wildcard_robot=True)
    return parser


def format_line(d: Direction) -> str:
    """``robot seq action angle indicator latency`` (+ ``STALE reason``, or the reason of
    another stop, e.g. ``blind: ...``)."""
    line = (f"{d.robot:<12} {d.seq:>6} {d.action:<8} {d.angle_deg:+6.1f} deg "
            f"back {d.backward:4.2f} {d.latency_ms:7.1f} ms")
    if d.stale:
        line += f"  STALE {d.reason}"
    elif d.action == "stop" and d.reason:
        line += f"  {d.reason}"
    return line


def format_cmd_vel(c: CmdVel) -> str:
    """``robot seq linear angular`` (+ ``STALE reason``): REP 103, + angular = left."""
    line = (f"{c.robot:<12} {c.seq:>6} linear {c.linear_x_mps:+6.2f} m/s "
            f"angular {c.angular_z_radps:+6.2f} rad/s")
    if c.stale:
        line += f"  STALE {c.reason}"
    return line


def format_scan_line(s: messages.Scan) -> str:
    """``robot seq rays nearest`` (range and bearing, degrees counter-clockwise) and the
    shares of free (+inf) and unknown (NaN) rays."""
    import numpy as np

    r = np.asarray(s.ranges_m, np.float32)
    finite = np.isfinite(r)
    if finite.any():
        i = int(np.argmin(np.where(finite, r, np.inf)))
        bearing = math.degrees(s.angle_min_rad + i * s.angle_increment_rad)
        nearest = f"nearest {float(r[i]):5.2f} m at {bearing:+6.1f} deg"
    else:
        nearest = "nearest  none"
    return (f"{s.robot:<12} {s.seq:>6} scan {r.size:>4} rays  {nearest}  "
            f"free {100 * float(np.isposinf(r).mean()):5.1f} %  "
            f"unknown {100 * float(np.isnan(r).mean()):5.1f} %")


def format_odom_line(o: messages.Odometry) -> str:
    """``robot seq x y yaw v w source``."""
    return (f"{o.robot:<12} {o.seq:>6} odom x {o.x_m:+8.3f} m  y {o.y_m:+8.3f} m  "
            f"yaw {math.degrees(o.yaw_rad):+7.1f} deg  v {o.linear_mps:+5.2f} m/s  "
            f"w {o.angular_radps:+5.2f} rad/s  {o.source}").rstrip()


def format_any(msg: messages.Message) -> str:
    if isinstance(msg, messages.Scan):
        return format_scan_line(msg)
    if isinstance(msg, messages.Odometry):
        return format_odom_line(msg)
    if isinstance(msg, CmdVel):
        return format_cmd_vel(msg)
    assert isinstance(msg, Direction)
    return format_line(msg)


def format_json(d: messages.Message) -> str:
    return json.dumps(messages.to_jsonable(d), separators=(",", ":"))


def _silent(session: zenoh.Session, robot: str, what: str, seconds: float) -> str:
    """"no WHAT for robot R within S s; live robots here: ..." (``robot`` ``*``: any)."""
    whose = "from any robot" if robot == keys.WILDCARD else f"for robot {robot!r}"
    try:
        robots = describe_robots(live_robots(session))
    except zenoh.ZError:
        robots = "the live robots could not be asked"
    return f"no {what} {whose} within {seconds:g} s; {robots}"


def run(session: zenoh.Session, robot: str, args: argparse.Namespace,
        stop: threading.Event, out: TextIO = sys.stdout) -> int:
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    topic = getattr(args, "topic", keys.DIRECTION)
    sub = session.declare_subscriber(
        keys.topic_key(robot, topic),
        lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes())))
    what = {keys.DIRECTION: "decision", keys.CMD_VEL: "velocity command"}.get(topic, topic)
    started = time.monotonic()
    deadline = None if args.timeout is None else started + args.timeout
    noted = False
    seen = 0
    try:
        while not stop.is_set():
            if args.count is not None and seen >= args.count:
                break
            wait = 0.1 if deadline is None else min(0.1, deadline - time.monotonic())
            if wait <= 0:
                break
            if not noted and not seen and time.monotonic() - started > SILENCE_NOTE_S:
                noted = True
                print(f"stereonav echo: {_silent(session, robot, what, SILENCE_NOTE_S)}; "
                      "still listening", file=sys.stderr, flush=True)
            try:
                key, payload = inbox.get(timeout=wait)
            except queue.Empty:
                continue
            try:
                d = messages.decode(topic, payload)
            except MessageError as exc:
                log.warning("bad %s on %s: %s", topic, key, exc)
                continue
            if args.no_stale and getattr(d, "stale", False):
                continue
            seen += 1
            print(format_json(d) if args.json else format_any(d), file=out, flush=True)
    except BrokenPipeError:    # the reader went away (| head)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    finally:
        undeclare_all(sub)
    if args.timeout is not None and seen == 0 and not stop.is_set():
        print(f"stereonav echo: {_silent(session, robot, what, args.timeout)}",
              file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    return run_main("echo", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    robot = check_robot(args.robot, allow_wildcard=True)
    if args.count is not None and args.count < 1:
        raise UsageError(f"--count must be >= 1, got {args.count}")
    if args.timeout is not None and not args.timeout > 0:
        raise UsageError(f"--timeout must be > 0, got {args.timeout:g}")
    conf, hint = tool_config(args.mode, args.connect, args.listen, args.config)
    zenoh_log_to_stderr()                 # stdout holds the messages only
    stop = install_stop_handlers()
    session = open_session(conf, stop, what="echo", timeout=args.timeout, hint=hint)
    if session is None:
        if stop.is_set():
            return 0
        raise BusError(f"cannot reach {router_problem(conf)} (gave up after "
                       f"{args.timeout:g} s){hint}")
    with session:
        return run(session, robot, args, stop)


if __name__ == "__main__":
    sys.exit(main())
