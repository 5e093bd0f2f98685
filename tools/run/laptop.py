"""``stereonav laptop``: the laptop side of a split deployment, in one command.

    stereonav laptop --connect tcp/robot.local:7447                   # topology B: decide
    stereonav laptop --connect tcp/robot.local:7447 --with-disparity  # topology C
    stereonav laptop --connect tls/robot.local:7447 --certs ~/stereonav-certs   # mutual TLS

Starts ``decide`` (and ``disparity`` with ``--with-disparity``) as child processes, clients
of the robot's router, and stops them together: Ctrl-C (or SIGTERM) stops every child; if
one child exits on its own the others are stopped too and the exit code is 1. A closed
terminal (SIGHUP) stops them the same way, and if the laptop process itself is killed
(even SIGKILL) each child gets SIGTERM from the kernel (a parent-death signal, Linux) and
stops: nothing is left running. With
``--certs DIR`` each child gets its own identity, ``DIR/<service>.json5`` as written by
``stereonav certs``. Each child prints ``started <service> pid=<pid>`` on start.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

from stereonav.common.errors import UsageError
from stereonav.common.runtime.children import Child, stop_all
from stereonav.common.runtime.process import (
    STOP_SIGNALS_WITH_HUP,
    install_stop_handlers,
    run_main,
    setup_logging,
)
from stereonav.common.wire import keys

log = logging.getLogger(__name__)

#: seconds a child gets to stop after SIGTERM before it is killed
STOP_GRACE_S = 5.0


class LaptopError(UsageError):
    """Bad options for ``stereonav laptop``."""


@dataclass
class Planned:
    """One child to start: its service and full command line."""

    service: str
    argv: list[str]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav laptop",
        description="Run the laptop side (decide, and disparity with --with-disparity) as "
                    "child processes connected to the robot's router; Ctrl-C stops them all.",
    )
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="the robot's router, e.g. tcp/robot.local:7447 (repeatable)")
    parser.add_argument("--robot", default="robot", metavar="ID",
                        help="robot id, or '*' for every robot (default: robot)")
    parser.add_argument("--with-disparity", action="store_true",
                        help="also run disparity here (topology C: the robot sends pairs)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--config", metavar="FILE.json5",
                       help="zenoh config for every child (e.g. deploy/zenoh/laptop.json5)")
    group.add_argument("--certs", metavar="DIR",
                       help="folder of `stereonav certs`: each child uses DIR/<service>.json5")
    parser.add_argument("--decide-args", default="", metavar="ARGS",
                        help="extra options for decide, one quoted string "
                             "(e.g. \"--stale-ms 300\")")
    parser.add_argument("--disparity-args", default="", metavar="ARGS",
                        help="extra options for disparity, one quoted string")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output, passed on to the children")
    return parser


def plan(args: argparse.Namespace) -> list[Planned]:
    """The children to start, with their full command lines (LaptopError if bad)."""
    if not (args.connect or args.config or args.certs):
        raise LaptopError("say where the robot's router is: --connect tcp/ROBOT:7447 "
                          "(or --config FILE / --certs DIR whose files name it)")
    try:
        keys.validate_robot(args.robot, allow_wildcard=True)
    except ValueError as exc:
        raise LaptopError(f"--robot: {exc}") from None
    services = ["decide"] + (["disparity"] if args.with_disparity else [])
    children = []
    for service in services:
        argv = [sys.executable, "-m", "stereonav.tools.cli", service, "--robot", args.robot]
        for endpoint in args.connect:
            argv += ["--connect", endpoint]
        if args.config:
            if not Path(args.config).is_file():
                raise LaptopError(f"--config {args.config}: no such file")
            argv += ["--config", args.config]
        if args.certs:
            config = Path(args.certs) / f"{service}.json5"
            if not config.is_file():
                raise LaptopError(f"--certs {args.certs}: no {config.name} there (make it "
                                  f"with: stereonav certs {args.certs} --services {service} "
                                  f"--ca-dir CA_DIR)")
            argv += ["--config", str(config)]
        if args.verbose:
            argv.append("-" + "v" * args.verbose)
        extra = args.decide_args if service == "decide" else args.disparity_args
        try:
            argv += shlex.split(extra)
        except ValueError as exc:
            raise LaptopError(f"--{service}-args: {exc}") from None
        children.append(Planned(service, argv))
    return children


def run(planned: list[Planned], stop: threading.Event) -> int:
    """Start the children, wait for ``stop`` or for one of them to exit; stop them all."""
    code = 0
    children: list[Child] = []
    try:
        for item in planned:
            child = Child(item.service, argv=item.argv, new_group=True, die_with_parent=True)
            children.append(child)
            print(f"started {child.name} pid={child.pid}", flush=True)
        while not stop.wait(0.1):
            for child in children:
                status = child.popen.poll()
                if status is not None:
                    print(f"stereonav laptop: {child.name} exited with code {status}; "
                          f"stopping the others", file=sys.stderr)
                    code = 1
                    stop.set()
                    break
    finally:
        stop_all(children, STOP_GRACE_S)
    return code


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    return run_main("laptop", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    children = plan(args)
    stop = install_stop_handlers(signals=STOP_SIGNALS_WITH_HUP)
    names = " and ".join(c.service for c in children)
    print(f"stereonav laptop: starting {names} (Ctrl-C stops them)", flush=True)
    return run(children, stop)


if __name__ == "__main__":
    sys.exit(main())
