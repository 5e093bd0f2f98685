"""``stereonav up PIPELINE.toml``: start a pipeline described in a file, and stop it.

    stereonav up deploy/pipelines/robot.toml            # router + camera + ... on the robot
    stereonav up deploy/pipelines/laptop.toml --connect tcp/robot.local:7447
    stereonav up my.toml --dry-run                      # the command lines, nothing started

Starts the router (if the file has a ``[router]``), then each service in file order (after
those its ``after`` names are alive), waits for their liveliness tokens, prints every
child's output prefixed by its name, and runs until Ctrl-C / SIGTERM / SIGHUP (exit 0) or
until a service exits (exit 0 if it ended well, else 1); then it stops the services, the
last started first, and the router last. Children die with it, even on SIGKILL (Linux).
The file format: :mod:`stereonav.common.runtime.launch` and docs/deploy.md.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from stereonav.common.bus.status import AliveWatcher
from stereonav.common.runtime.errors import PipelineError
from stereonav.common.runtime.launch import Launch, Pipeline, load_pipeline
from stereonav.common.runtime.process import (
    STOP_SIGNALS_WITH_HUP,
    install_stop_handlers,
    run_main,
    setup_logging,
)
from stereonav.tools.cli import COMMANDS

log = logging.getLogger(__name__)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav up",
        description="Start the router and services a pipeline file describes, stream their "
                    "output, stop them all on Ctrl-C.")
    parser.add_argument("pipeline", metavar="PIPELINE.toml",
                        help="the pipeline file (deploy/pipelines/ has the robot's and the "
                             "laptop's)")
    parser.add_argument("--robot", metavar="ID",
                        help="robot id of every service that does not name its own "
                             "(overrides [pipeline] robot)")
    parser.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                        help="where the services connect (overrides [pipeline] connect; "
                             "repeatable)")
    parser.add_argument("--log-dir", metavar="DIR",
                        help="also write each child's output to DIR/NAME.log")
    parser.add_argument("--quiet", action="store_true",
                        help="do not print the children's output (with --log-dir: only there)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the command line of each child and exit")
    parser.add_argument("-v", "--verbose", action="count", default=0,
                        help="more log output from the launcher")
    return parser


def check_commands(pipeline: Pipeline, where: str) -> None:
    """Every service runs a stereonav command (PipelineError naming the key if not)."""
    for s in pipeline.services:
        if s.command not in COMMANDS or s.command in ("up", "router"):
            known = ", ".join(n for n in COMMANDS if n not in ("up", "router"))
            raise PipelineError(f"{where}: services.{s.name}.command: {s.command!r} is not a "
                                f"stereonav command a pipeline runs (one of: {known})")


def watcher_for(pipeline: Pipeline, stop: threading.Event
                ) -> Callable[[Sequence[str]], AliveWatcher]:
    """What :class:`Launch` opens once the router is up: a client session of the launcher
    (with the pipeline's ``config``, e.g. its TLS identity) that watches the tokens."""
    def watch(endpoints: Sequence[str]) -> AliveWatcher:
        return AliveWatcher(endpoints, pipeline.config, stop=stop,
                            timeout=pipeline.ready_timeout_s)
    return watch


def describe(launch: Launch) -> list[str]:
    """``stereonav ...`` of each child, in start order."""
    p = launch.pipeline
    lines = []
    if p.router is not None:
        argv = ["router", *(a for e in p.router.listen for a in ("--listen", e))]
        if p.router.config:
            argv += ["--config", p.router.config]
        lines.append(f"router: stereonav {shlex.join(argv + list(p.router.args))}")
    for s in p.services:
        after = f"  (after {', '.join(s.after)})" if s.after else ""
        lines.append(f"{s.name}: stereonav {shlex.join(p.argv(s, launch.endpoints))}{after}")
    return lines


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("up", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    pipeline = load_pipeline(args.pipeline)
    check_commands(pipeline, args.pipeline)
    if args.robot:
        pipeline = replace(pipeline, robot=args.robot)
    if args.connect:
        pipeline = replace(pipeline, connect=tuple(args.connect))
    stop = install_stop_handlers(signals=STOP_SIGNALS_WITH_HUP)
    log_dir = None
    if args.log_dir:
        log_dir = Path(args.log_dir)
        log_dir.mkdir(parents=True, exist_ok=True)
    launch = Launch(pipeline, watch=watcher_for(pipeline, stop),
                    echo=None if args.quiet else sys.stdout, log_dir=log_dir, stop=stop)
    if args.dry_run:
        for line in describe(launch):
            print(line)
        return 0
    started = time.monotonic()
    with launch:
        names = ", ".join(s.name for s in pipeline.services)
        router = launch.pipeline.router
        where = (f"router on {', '.join(router.listen)}; " if router
                 else f"router at {', '.join(launch.endpoints) or 'the default endpoint'}; ")
        print(f"stereonav up: {pipeline.name}: {where}starting {names}", flush=True)
        launch.start()
        if stop.is_set():
            return 0
        print(f"stereonav up: {pipeline.name} is up after {time.monotonic() - started:.1f} s "
              "(Ctrl-C stops it)", flush=True)
        code = launch.supervise()
        print(f"stereonav up: stopping {pipeline.name}", flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
