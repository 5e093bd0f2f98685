"""``stereonav laptop``: the laptop side of a split deployment, in one command.

    stereonav laptop --connect tcp/robot.local:7447                   # topology B: decide
    stereonav laptop --connect tcp/robot.local:7447 --with-disparity  # topology C
    stereonav laptop --connect tls/robot.local:7447 --certs ~/stereonav-certs   # mutual TLS

Starts ``decide`` (and ``disparity`` with ``--with-disparity``) as child processes, clients
of the robot's router, through the launcher (:mod:`stereonav.common.runtime.launch`, as
``stereonav up deploy/pipelines/laptop.toml`` does; their output comes prefixed by their
name), and stops them together: Ctrl-C (or SIGTERM) stops every child; if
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
from pathlib import Path

from stereonav.common.errors import UsageError
from stereonav.common.runtime.launch import Launch, Pipeline, Service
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


def plan(args: argparse.Namespace) -> Pipeline:
    """The pipeline of children to start (LaptopError if the options are bad)."""
    if not (args.connect or args.config or args.certs):
        raise LaptopError("say where the robot's router is: --connect tcp/ROBOT:7447 "
                          "(or --config FILE / --certs DIR whose files name it)")
    try:
        keys.validate_robot(args.robot, allow_wildcard=True)
    except ValueError as exc:
        raise LaptopError(f"--robot: {exc}") from None
    if args.config and not Path(args.config).is_file():
        raise LaptopError(f"--config {args.config}: no such file")
    names = ["decide"] + (["disparity"] if args.with_disparity else [])
    services = []
    for name in names:
        config = None
        if args.certs:
            path = Path(args.certs) / f"{name}.json5"
            if not path.is_file():
                raise LaptopError(f"--certs {args.certs}: no {path.name} there (make it "
                                  f"with: stereonav certs {args.certs} --services {name} "
                                  f"--ca-dir CA_DIR)")
            config = str(path)
        extra = args.decide_args if name == "decide" else args.disparity_args
        try:
            extra_args = shlex.split(extra)
        except ValueError as exc:
            raise LaptopError(f"--{name}-args: {exc}") from None
        verbose = ["-" + "v" * args.verbose] if args.verbose else []
        services.append(Service(name, config=config, args=(*verbose, *extra_args)))
    return Pipeline(services=tuple(services), robot=args.robot, connect=tuple(args.connect),
                    config=args.config, stop_grace_s=STOP_GRACE_S, name="laptop")


def run(pipeline: Pipeline, stop: threading.Event) -> int:
    """Start the children (their output prefixed on our stdout), wait for ``stop`` or for
    one of them to exit; stop them all. No liveliness wait: the robot's router may come
    later, and each service waits for it by itself."""
    with Launch(pipeline, echo=sys.stdout, stop=stop) as launch:
        launch.start(wait=False)
        for s in launch.started:
            print(f"started {s.service.name} pid={s.child.pid}", flush=True)
        launch.supervise()
        ended_by_child = not stop.is_set()
        if ended_by_child:
            print("stereonav laptop: a child exited (its output is above); stopping the "
                  "others", file=sys.stderr)
    return 1 if ended_by_child else 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    return run_main("laptop", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    pipeline = plan(args)
    stop = install_stop_handlers(signals=STOP_SIGNALS_WITH_HUP)
    names = " and ".join(s.name for s in pipeline.services)
    print(f"stereonav laptop: starting {names} (Ctrl-C stops them)", flush=True)
    return run(pipeline, stop)


if __name__ == "__main__":
    sys.exit(main())
