"""``stereonav echo``: print each decision (Direction) as it arrives, one line each; with
``--cmd-vel`` each velocity command of ``drive`` (CmdVel) instead.

``robot seq action angle indicator latency`` (stale stops add their reason), for commands
``robot seq linear m/s angular rad/s`` (REP 103: positive angular turns left), or with
``--json`` one JSON object per line (the message's wire map). ``--count N`` exits after N
messages, ``--timeout S`` after S seconds (exit 1 if nothing arrived by then, naming the
robots that are live). Without ``--connect`` it looks for ``stereonav router`` on this
machine (tcp/127.0.0.1:7447) and says so when none answers there.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import queue
import sys
import threading
import time
from collections.abc import Callable
from typing import TextIO

import zenoh

from stereonav.common.bus.config import add_zenoh_arguments, check_robot, tool_config
from stereonav.common.bus.errors import BusError
from stereonav.common.bus.session import open_session, router_problem, undeclare_all
from stereonav.common.bus.status import describe_robots, live_robots
from stereonav.common.errors import UsageError
from stereonav.common.runtime.process import install_stop_handlers, run_main, setup_logging
from stereonav.common.wire import keys, messages
from stereonav.common.wire.messages import CmdVel, Direction, MessageError

log = logging.getLogger(__name__)

#: silent this long (no --timeout), echo says once which robots are live
SILENCE_NOTE_S = 5.0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav echo",
        description="Print each direction (stereonav/<robot>/direction) as it arrives, or "
                    "with --cmd-vel each velocity command of drive (stereonav/<robot>/cmd_vel).")
    parser.add_argument("--cmd-vel", action="store_true",
                        help="the velocity commands drive sends to the base, not the directions")
    parser.add_argument("--json", action="store_true", help="one JSON object per line")
    parser.add_argument("--count", type=int, metavar="N", help="exit after N messages")
    parser.add_argument("--timeout", type=float, metavar="S", help="exit after S seconds")
    parser.add_argument("--no-stale", action="store_true",
                        help="leave out the fail-safe stop messages")
    add_zenoh_arguments(parser, allow_wildcard_robot=True)
    return parser


def format_line(d: Direction) -> str:
    """``robot seq action angle indicator latency`` (+ ``STALE reason``)."""
    line = (f"{d.robot:<12} {d.seq:>6} {d.action:<8} {d.angle_deg:+6.1f} deg "
            f"back {d.backward:4.2f} {d.latency_ms:7.1f} ms")
    if d.stale:
        line += f"  STALE {d.reason}"
    return line


def format_cmd_vel(c: CmdVel) -> str:
    """``robot seq linear angular`` (+ ``STALE reason``): REP 103, + angular = left."""
    line = (f"{c.robot:<12} {c.seq:>6} linear {c.linear_x_mps:+6.2f} m/s "
            f"angular {c.angular_z_radps:+6.2f} rad/s")
    if c.stale:
        line += f"  STALE {c.reason}"
    return line


def format_json(d: Direction | CmdVel) -> str:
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
    cmd_vel = bool(getattr(args, "cmd_vel", False))
    what = "velocity command" if cmd_vel else "decision"
    key_of = keys.cmd_vel_key if cmd_vel else keys.direction_key
    decode: Callable[[bytes], Direction | CmdVel] = (
        messages.decode_cmd_vel if cmd_vel else messages.decode_direction)
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    sub = session.declare_subscriber(
        key_of(robot), lambda s: inbox.put((str(s.key_expr), s.payload.to_bytes())))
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
                msg = decode(payload)
            except MessageError as exc:
                log.warning("bad %s on %s: %s", "cmd_vel" if cmd_vel else "direction", key, exc)
                continue
            if args.no_stale and msg.stale:
                continue
            seen += 1
            if args.json:
                line = format_json(msg)
            else:
                line = format_cmd_vel(msg) if isinstance(msg, CmdVel) else format_line(msg)
            print(line, file=out, flush=True)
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
