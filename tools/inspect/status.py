"""``stereonav status``: the live services of one robot (or all) and their counters.

    stereonav status --connect tcp/robot.local:7447
    stereonav status --robot robot1 --json

Services are found by their liveliness tokens (``stereonav/<robot>/alive/<service>``) and
asked for their counters through their status queryables
(``stereonav/<robot>/status/<service>``). One row per service process (two processes
serving the same robot and service are told apart as ``service@host:pid``): received, processed,
dropped (overwritten before being processed: the freshest-frame policy), rejected (bad
payloads; total and the most frequent reason), fps, the safety interventions (decide's
blind and stale-input stops, drive's monitor stops and slowdowns) and the last error.

Without ``--connect`` it looks for ``stereonav router`` on this machine
(tcp/127.0.0.1:7447) and says so when none answers there. When no service of the robot
given with ``--robot`` answers, the robots that are live are named.

Exit code: 0 when at least one service answered, 1 when none did (or the router is not
reachable within ``--timeout``), 2 for bad options.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import asdict, dataclass, field
from typing import Any

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_robot,
    describe,
    tool_config,
    zenoh_log_to_stderr,
)
from stereonav.common.bus.session import open_session
from stereonav.common.bus.status import describe_robots, live_robots
from stereonav.common.errors import StereonavError, UsageError
from stereonav.common.runtime.process import install_stop_handlers, run_main, setup_logging
from stereonav.common.wire import keys

log = logging.getLogger(__name__)

LAST_ERROR_WIDTH = 48


@dataclass
class Row:
    """One service of one robot as shown by ``stereonav status``."""

    robot: str
    service: str
    host: str = ""
    pid: int | None = None
    alive: bool = False
    answered: bool = False
    received: int | None = None
    processed: int | None = None
    dropped: int | None = None
    rejected: int | None = None
    top_reason: str = ""
    fps: float | None = None
    last_error: str = ""
    #: the safety interventions the service counts, e.g. ``blind 3 stale 12`` (decide),
    #: ``monitor stop 4 slow 20`` (drive); empty when it counts none
    safety: str = ""
    status: dict[str, Any] = field(default_factory=dict)


def _split(key: str, kind: str) -> tuple[str, str] | None:
    """(robot, service) of ``stereonav/<robot>/<kind>/<service>`` (robot may be ``*``; an
    alive key may end in ``/<instance>``)."""
    parts = str(key).split("/")
    size_ok = len(parts) == 4 or (len(parts) == 5 and kind == keys.ALIVE)
    if not size_ok or parts[0] != keys.PREFIX or parts[2] != kind:
        return None
    return parts[1], parts[3]


def _int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _safety(body: dict[str, Any], robot: str) -> str:
    """What a status says the service did to keep the robot safe, in a few words:
    decide's stops for a blind view (this robot's) and for stale input, drive's safety
    monitor interventions (output periods)."""
    parts: list[str] = []
    blind = body.get("blind_stops")
    if isinstance(blind, dict) and _int(blind.get(robot)):
        parts.append(f"blind {blind[robot]}")
    if _int(body.get("stops_sent")):
        parts.append(f"stale {body['stops_sent']}")
    monitor = body.get("monitor")
    if isinstance(monitor, dict):
        counts = [f"{k.replace('_', '-')} {v}" for k, v in sorted(monitor.items())
                  if isinstance(k, str) and _int(v)]
        if counts:
            parts.append("monitor " + " ".join(counts))
    return " ".join(parts)


def rows_from(alive_keys: list[str], statuses: list[tuple[str, Any]]) -> list[Row]:
    """Merge liveliness keys and (reply key, JSON status) pairs into sorted rows.

    Pure: the part of ``stereonav status`` that tests feed directly. Malformed statuses
    are shown as answered with empty counters and a note in ``last_error``.
    """
    rows: dict[tuple[str, str, str, int | None], Row] = {}

    def row(robot: str, service: str, host: str = "", pid: int | None = None) -> Row:
        return rows.setdefault((robot, service, host, pid), Row(robot, service, host, pid))

    for key, body in statuses:
        parsed = _split(key, keys.STATUS)
        if isinstance(body, dict):
            robot = body.get("robot") if isinstance(body.get("robot"), str) else None
            service = body.get("service") if isinstance(body.get("service"), str) else None
            if parsed:
                robot, service = robot or parsed[0], service or parsed[1]
            if not robot or not service:
                continue
            # two processes serving the same robot and service are two rows, told apart by
            # host and pid
            host = str(body["host"]) if isinstance(body.get("host"), str) else ""
            r = row(robot, service, host, _int(body.get("pid")))
            r.answered = True
            r.status = body
            r.received = _int(body.get("received"))
            r.processed = _int(body.get("processed"))
            r.dropped = _int(body.get("dropped"))
            rejected = body.get("rejected")
            if isinstance(rejected, dict):
                counts = {str(k): v for k, v in rejected.items() if _int(v) is not None}
                r.rejected = sum(counts.values())
                if counts:
                    r.top_reason = max(counts.items(), key=lambda kv: (kv[1], kv[0]))[0]
            else:
                r.rejected = _int(rejected)
            fps = body.get("fps")
            r.fps = float(fps) if isinstance(fps, int | float) and not isinstance(fps, bool) \
                else None
            error = body.get("last_error")
            r.last_error = error if isinstance(error, str) else ""
            r.safety = _safety(body, robot)
        elif parsed:
            r = row(*parsed)
            r.answered = True
            r.last_error = "(status reply is not a JSON object)"
    for key in alive_keys:
        parsed = _split(key, keys.ALIVE)
        if parsed:
            matching = [r for r in rows.values() if (r.robot, r.service) == parsed]
            for r in matching or [row(*parsed)]:
                r.alive = True
    return sorted(rows.values(), key=lambda r: (r.robot, r.service, r.host, r.pid or 0))


def _label(row: Row, rows: list[Row]) -> str:
    """The service's name, with ``@host:pid`` when another row has the same robot and
    service (two processes serving one robot)."""
    twins = sum((r.robot, r.service) == (row.robot, row.service) for r in rows)
    if twins < 2 or row.pid is None:
        return row.service
    return f"{row.service}@{row.host or '?'}:{row.pid}"


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.1f}"
    return str(value)


def format_table(rows: list[Row]) -> str:
    head = ["ROBOT", "SERVICE", "ALIVE", "RECEIVED", "PROCESSED", "DROPPED", "REJECTED",
            "TOP REASON", "FPS", "SAFETY", "LAST ERROR"]
    body = []
    for r in rows:
        error = r.last_error.replace("\n", " ")
        if len(error) > LAST_ERROR_WIDTH:
            error = error[:LAST_ERROR_WIDTH - 3] + "..."
        if not r.answered:
            error = error or "(no status reply)"
        body.append([r.robot, _label(r, rows), "yes" if r.alive else "no", _cell(r.received),
                     _cell(r.processed), _cell(r.dropped), _cell(r.rejected),
                     r.top_reason or "-", _cell(r.fps), r.safety or "-", error or "-"])
    widths = [max(len(h), *(len(line[i]) for line in body)) if body else len(h)
              for i, h in enumerate(head)]
    numeric = {3, 4, 5, 6, 8}

    def fmt(cells: list[str]) -> str:
        return "  ".join(c.rjust(w) if i in numeric else c.ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()

    return "\n".join([fmt(head), *(fmt(line) for line in body)])


def collect(session: Any, robot: str, timeout: float) -> list[Row]:
    """Ask the bus: liveliness tokens and status queryables of ``robot`` (or ``*``)."""
    alive_handler = session.liveliness().get(keys.alive_pattern(robot), timeout=timeout)
    status_handler = session.get(keys.status_key(robot, "*"), timeout=timeout)
    alive = [str(reply.ok.key_expr) for reply in alive_handler if reply.ok is not None]
    statuses: list[tuple[str, Any]] = []
    for reply in status_handler:
        if reply.ok is None:
            continue
        key = str(reply.ok.key_expr)
        try:
            statuses.append((key, json.loads(reply.ok.payload.to_bytes())))
        except ValueError:
            statuses.append((key, None))
    return rows_from(alive, statuses)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav status",
        description="List the live stereonav services and their counters.",
    )
    parser.add_argument("--json", action="store_true",
                        help="print one JSON list (every field of every status)")
    parser.add_argument("--timeout", type=float, default=2.0, metavar="S",
                        help="seconds to wait for the router and for the answers "
                             "(default: %(default)s)")
    add_zenoh_arguments(parser, allow_wildcard_robot=True)
    parser.set_defaults(robot="*")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    return run_main("status", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    if not 0 < args.timeout <= 600:
        raise UsageError(f"--timeout must be in (0, 600] seconds, got {args.timeout}")
    robot = check_robot(args.robot, allow_wildcard=True)
    conf, hint = tool_config(args.mode, args.connect, args.listen, args.config)
    if args.json:
        zenoh_log_to_stderr()             # stdout holds the JSON only
    # a status query must not wait forever for a router that is not there
    conf.insert_json5("connect/timeout_ms", str(int(args.timeout * 1000)))
    conf.insert_json5("connect/exit_on_failure", "true")
    stop = install_stop_handlers()
    session = open_session(conf, stop, what="stereonav status", hint=hint)
    if session is None:
        return 130
    started = time.monotonic()
    with session:
        if json.loads(conf.get_json("mode") or "null") in (None, "peer"):
            time.sleep(min(0.5, args.timeout / 2))  # let scouting find the peers first
        rows = collect(session, robot, max(0.1, args.timeout - (time.monotonic() - started)))
        others = live_robots(session) if not rows and robot != keys.WILDCARD else None
    if args.json:
        print(json.dumps([asdict(r) for r in rows], indent=1))
    elif rows:
        print(format_table(rows))
    if not rows:
        where = f"; {describe_robots(others)}" if others is not None else ""
        raise StereonavError(f"no stereonav service answered for robot {robot!r} "
                             f"({describe(conf)}){where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
