"""``stereonav replay RUN.mcap``: republish every recorded topic at its recorded pace.

The payloads go out exactly as recorded (msgpack bytes untouched), on their recorded keys,
in recorded order, paced by the recorded receive times (``--rate`` 0.5 / 1 / 2 / max).
``--robot-as ID`` republishes under another robot id (the ``robot`` field of each message
is rewritten to match its key). To run a fresh pipeline on recorded pairs instead, use
``stereonav camera --source RUN.mcap`` (new seq and stamps, like a live camera).

Before publishing it asks the bus who is alive: when a live service already publishes a
key the replay would publish (``camera`` pairs, ``disparity`` maps, ``decide``
directions, ``drive`` velocity commands of that robot), it refuses, naming them, since
every message would then arrive twice, once recorded and late; ``--topics`` (only what
nothing live publishes), ``--robot-as`` (another robot id) or ``--force`` (beside them,
with a warning) say what to do instead.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from stereonav.common.bus.config import (
    add_zenoh_arguments,
    check_robot,
    zenoh_config,
    zenoh_encoding,
)
from stereonav.common.bus.session import run_session, wait_for_subscriber
from stereonav.common.errors import StereonavError, UsageError
from stereonav.common.logic.pacing import StampPacer, parse_rate
from stereonav.common.media.recording import KINDS, Recording, RecordingError
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.runtime.progress import ProgressBar
from stereonav.common.wire import keys, messages

log = logging.getLogger(__name__)



class ReplayError(UsageError):
    """Bad input for ``stereonav replay``."""


#: the live service that publishes each topic (a replay beside it doubles the topic)
LIVE_PUBLISHER: dict[str, str] = {keys.PAIR: "camera", keys.DISPARITY: "disparity",
                                  keys.DIRECTION: "decide", keys.CMD_VEL: "drive"}


def live_publishers(session: Any, targets: Sequence[tuple[str, str]],
                    timeout: float = 1.0) -> dict[str, str]:
    """Of the keys ``targets`` (kind, robot) a replay would publish, those a live service
    publishes already: ``{key: service}`` (from the liveliness tokens, a many-robot
    service's ``*`` token included)."""
    found: dict[str, str] = {}
    for kind, robot in targets:
        service = LIVE_PUBLISHER.get(kind)
        if service is None:
            continue
        replies = session.liveliness().get(keys.alive_pattern(robot, service),
                                           timeout=timeout)
        if any(r.ok is not None for r in replies):
            found[keys.topic_key(robot, kind)] = service
    return found


def clash_message(clash: dict[str, str], topics: Sequence[str]) -> str:
    """What to say when live services publish on keys the replay would publish."""
    who = ", ".join(f"{service} on {key}" for key, service in clash.items())
    busy = {keys.topic_of(key) for key in clash}
    free = [t for t in topics if t not in busy]
    instead = [f"--topics {','.join(free)} (only what nothing live publishes)"] if free else []
    instead += ["--robot-as ID (another robot id)", "--force (publish beside them)"]
    return (f"live services already publish what this replay would: {who}; every such "
            f"message would arrive twice, the recorded one late. Use "
            + ", or ".join(instead))


def parse_topics(text: str) -> list[str]:
    topics = [t.strip() for t in text.split(",") if t.strip()]
    if not topics or any(t not in KINDS for t in topics):
        raise ReplayError(f"--topics takes a comma list of {', '.join(KINDS)}; got {text!r}")
    return list(dict.fromkeys(topics))


def retarget(kind: str, payload: bytes, robot: str) -> bytes:
    """The payload with its ``robot`` field set to ``robot`` (MessageError if it is bad)."""
    msg = messages.decode(kind, payload)
    return messages.encode(dataclasses.replace(msg, robot=robot))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav replay",
        description="Republish the recorded pairs, disparity maps and directions of an MCAP "
                    "file on the bus, at the recorded pace.")
    parser.add_argument("run", metavar="RUN.mcap")
    parser.add_argument("--rate", default="1", metavar="X|max",
                        help="speed: 1 = recorded pace (default), 0.5, 2, ... or max")
    parser.add_argument("--loop", action="store_true", help="start over at the end, forever")
    parser.add_argument("--from", dest="from_s", type=float, default=0.0, metavar="SECONDS",
                        help="start SECONDS into the recording")
    parser.add_argument("--topics", default=",".join(KINDS),
                        help="comma list of pair,disparity,direction (default: all three)")
    parser.add_argument("--robot-as", default=None, metavar="ID",
                        help="republish under this robot id instead of the recorded one")
    parser.add_argument("--progress", action="store_true",
                        help="progress bar on stderr even when it is not a terminal")
    parser.add_argument("--no-wait", action="store_true",
                        help="do not wait for a subscriber before the first message")
    parser.add_argument("--wait-timeout", type=float, default=None, metavar="S",
                        help="start anyway after S seconds without a subscriber")
    parser.add_argument("--force", action="store_true",
                        help="replay even when live services publish the same topics "
                             "(they are then doubled; a warning says which)")
    add_zenoh_arguments(parser, allow_wildcard_robot=True)
    parser.set_defaults(robot="*")
    for action in parser._actions:          # the shared flag, with its meaning here
        if action.dest == "robot":
            action.help = "recorded robot to replay (default '*': every robot)"
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("replay", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    rate = parse_rate(args.rate)
    topics = parse_topics(args.topics)
    robot = check_robot(args.robot, allow_wildcard=True)
    robot_as = check_robot(args.robot_as) if args.robot_as else None
    if args.from_s < 0:
        raise ReplayError("--from must be >= 0 seconds")
    if args.wait_timeout is not None and args.wait_timeout < 0:
        raise ReplayError("--wait-timeout must be >= 0")
    conf = zenoh_config(args.mode, args.connect, args.listen, args.config)
    with Recording(args.run) as run:
        channels = [c for c in run.channels if c.kind in topics
                    and (robot == "*" or c.robot == robot)]
        if not channels:
            raise ReplayError(f"{args.run} holds no {','.join(topics)} messages"
                              + ("" if robot == "*" else f" of robot {robot}"))
        # start and end come from the summary: known for a complete file only
        span_ns = None if run.start_ns is None or run.end_ns is None \
            else run.end_ns - run.start_ns
        if args.from_s and span_ns is not None and args.from_s * 1e9 > span_ns:
            raise ReplayError(f"--from {args.from_s:g} s is past the end of {args.run} "
                              f"(it spans {span_ns / 1e9:.1f} s)")
        if robot_as and len({c.robot for c in channels}) > 1:
            raise ReplayError("--robot-as needs one recorded robot: choose it with --robot")
        try:
            return run_session(conf, lambda session, stop: replay(
                session, run, channels, args, rate, robot, robot_as, topics, stop),
                what="replay")
        except RecordingError as exc:   # e.g. a damaged chunk partway: a failure
            raise StereonavError(str(exc)) from exc


def replay(session: Any, run: Recording, channels: list[Any], args: argparse.Namespace,
           rate: float | None, robot: str, robot_as: str | None, topics: list[str],
           stop: threading.Event) -> int:
    import zenoh

    targets = list(dict.fromkeys((c.kind, robot_as or c.robot) for c in channels))
    clash = live_publishers(session, targets)
    if clash and not args.force:
        raise ReplayError(clash_message(
            clash, [t for t in topics if any(c.kind == t for c in channels)]))
    if clash:
        log.warning("--force: replaying beside live %s",
                    ", ".join(f"{service} on {key}" for key, service in clash.items()))
    publishers: dict[str, Any] = {}

    def publisher(kind: str, key: str) -> Any:
        if key not in publishers:
            publishers[key] = session.declare_publisher(   # BLOCK: a replay loses nothing
                key, encoding=zenoh_encoding(kind), express=True,
                congestion_control=zenoh.CongestionControl.BLOCK)
        return publishers[key]

    for c in channels:                      # declared up front: subscribers can match them
        publisher(c.kind, keys.topic_key(robot_as, c.kind) if robot_as else c.topic)
    if not args.no_wait and not wait_for_subscriber(list(publishers.values()), stop,
                                                        args.wait_timeout):
        if stop.is_set():
            return 0
        log.warning("no subscriber after %g s: replaying anyway", args.wait_timeout)

    origin = run.start_ns
    if origin is None:
        first = next(run.messages(topics, robot=robot), None)
        origin = first.log_time_ns if first else 0
    start_ns = origin + int(args.from_s * 1e9) if args.from_s else None
    total = sum(c.count or 0 for c in channels) if (run.complete and not args.from_s) else None
    bar = (ProgressBar(None if args.loop else total, sys.stderr, unit="msg/s")
           if args.progress or sys.stderr.isatty() else None)
    pacer = StampPacer(rate, stop=stop)
    sent = rejected = 0
    try:
        while not stop.is_set():
            produced = 0
            for rec in run.messages(topics, robot=robot, start_ns=start_ns):
                if not pacer.wait(rec.log_time_ns):
                    break
                key, payload = rec.topic, rec.data
                if robot_as:
                    key = keys.topic_key(robot_as, rec.kind)
                    try:
                        payload = retarget(rec.kind, payload, robot_as)
                    except messages.MessageError as exc:
                        rejected += 1
                        log.warning("skipping bad recorded %s: %s", rec.kind, exc)
                        continue
                publisher(rec.kind, key).put(payload)
                sent += 1
                produced += 1
                if bar is not None:
                    bar.update(sent)
            if not args.loop or produced == 0:
                break
        if bar is not None:
            bar.finish(sent)
        if not stop.is_set():
            time.sleep(0.2)                 # let the last messages leave
    finally:
        for pub in publishers.values():
            pub.undeclare()
    print(f"replayed {sent} messages from {args.run}"
          + (f" ({rejected} bad ones skipped)" if rejected else ""), file=sys.stderr)
    if sent == 0 and start_ns is not None and not stop.is_set():
        print(f"stereonav replay: no {','.join(topics)} messages at or after --from "
              f"{args.from_s:g} s", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
