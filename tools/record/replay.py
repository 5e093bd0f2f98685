"""``stereonav replay RUN.mcap``: republish the recorded stereonav messages at their pace.

A recording is untrusted input: only stereonav's own message kinds go out, each decoded
and validated first (a bad one is skipped and counted), on the key of the robot the
message names (``stereonav/<robot>/<kind>``) or the ``--robot-as`` one (its ``robot``
field rewritten) -- never on the topic the file names, so a crafted file cannot put a
ROS 2 key or anything else on the bus. Velocity commands (``cmd_vel``) are replayed only
with ``--allow-cmd-vel``: a recorded command moves whatever robot listens. Valid payloads
go out as recorded (msgpack bytes untouched), in recorded order, paced by the recorded
receive times (``--rate`` 0.5 / 1 / 2 / max; a gap longer than ``--max-gap`` is waited
as that). To run a fresh pipeline on recorded pairs instead, use
``stereonav camera --source RUN.mcap`` (new seq and stamps, like a live camera).

Before publishing on a key it asks the bus who is alive there: when a live service already
publishes that key (``camera`` pairs, ``disparity`` maps, ``decide`` directions, ``drive``
velocity commands of that robot), it refuses, naming them, since every message would then
arrive twice, once recorded and late; ``--topics`` (only what nothing live publishes),
``--robot-as`` (another robot id) or ``--force`` (beside them, with a warning) say what to
do instead. The check is made on the key a message would go to, whatever the file's
metadata says.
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
from stereonav.common.logic.pacing import DEFAULT_MAX_GAP_S, StampPacer, parse_rate
from stereonav.common.media.recording import (
    KINDS,
    Recording,
    RecordingError,
    add_chunk_argument,
    chunk_limit,
)
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.runtime.progress import ProgressBar
from stereonav.common.wire import keys, messages

log = logging.getLogger(__name__)



class ReplayError(UsageError):
    """Bad input for ``stereonav replay``."""


#: what a replay publishes unless told: never a velocity command
DEFAULT_TOPICS: tuple[str, ...] = (keys.PAIR, keys.DISPARITY, keys.DIRECTION, keys.SCAN)
#: the most keys (robot x kind) one replay publishes on; messages for more are skipped
MAX_KEYS = 256

#: the live service that publishes each topic (a replay beside it doubles the topic)
LIVE_PUBLISHER: dict[str, str] = {keys.PAIR: "camera", keys.DISPARITY: "disparity",
                                  keys.DIRECTION: "decide", keys.CMD_VEL: "drive",
                                  keys.SCAN: "decide", keys.ODOM: "drive"}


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


def parse_topics(text: str, allow_cmd_vel: bool = False) -> list[str]:
    topics = [t.strip() for t in text.split(",") if t.strip()]
    if not topics or any(t not in KINDS for t in topics):
        raise ReplayError(f"--topics takes a comma list of {', '.join(KINDS)}; got {text!r}")
    if keys.CMD_VEL in topics and not allow_cmd_vel:
        raise ReplayError("--topics cmd_vel replays recorded velocity commands, which move "
                          "whatever robot listens: add --allow-cmd-vel to mean it")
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
    parser.add_argument("--topics", default=None,
                        help=f"comma list of {','.join(KINDS)} (default: "
                             f"{','.join(DEFAULT_TOPICS)}; with --allow-cmd-vel also cmd_vel)")
    parser.add_argument("--allow-cmd-vel", action="store_true",
                        help="also replay recorded velocity commands "
                             "(stereonav/<robot>/cmd_vel): they move a live robot")
    parser.add_argument("--max-gap", type=float, default=DEFAULT_MAX_GAP_S, metavar="S",
                        help="wait at most S seconds between two recorded messages "
                             "(default %(default)g)")
    add_chunk_argument(parser)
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
    default = ",".join((*DEFAULT_TOPICS, keys.CMD_VEL) if args.allow_cmd_vel
                       else DEFAULT_TOPICS)
    topics = parse_topics(args.topics or default, args.allow_cmd_vel)
    StampPacer(rate, max_gap_s=args.max_gap)          # the flag's check, before Zenoh
    max_chunk = chunk_limit(args.max_chunk_mb)
    robot = check_robot(args.robot, allow_wildcard=True)
    robot_as = check_robot(args.robot_as) if args.robot_as else None
    if args.from_s < 0:
        raise ReplayError("--from must be >= 0 seconds")
    if args.wait_timeout is not None and args.wait_timeout < 0:
        raise ReplayError("--wait-timeout must be >= 0")
    conf = zenoh_config(args.mode, args.connect, args.listen, args.config)
    with Recording(args.run, max_chunk_bytes=max_chunk) as run:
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

    publishers: dict[str, Any] = {}
    free = [t for t in topics if any(c.kind == t for c in channels)]

    def publisher(kind: str, target: str) -> Any | None:
        """The publisher of ``target``'s ``kind`` key, declared after the live check of
        that very key (None beyond MAX_KEYS keys)."""
        key = keys.topic_key(target, kind)
        if key in publishers:
            return publishers[key]
        if len(publishers) >= MAX_KEYS:
            return None
        clash = live_publishers(session, [(kind, target)])
        if clash and not args.force:
            raise ReplayError(clash_message(clash, free))
        if clash:
            log.warning("--force: replaying beside live %s",
                        ", ".join(f"{service} on {k}" for k, service in clash.items()))
        publishers[key] = session.declare_publisher(   # BLOCK: a replay loses nothing
            key, encoding=zenoh_encoding(kind), express=True,
            congestion_control=zenoh.CongestionControl.BLOCK)
        return publishers[key]

    # the keys the channels announce, checked and declared up front so subscribers can
    # match them; a message naming another robot gets its key checked when it comes
    for kind, target in dict.fromkeys((c.kind, robot_as or c.robot) for c in channels):
        try:
            keys.validate_robot(target)
        except ValueError:                  # metadata naming no valid robot: no key
            continue
        publisher(kind, target)
    if not args.no_wait and publishers and not wait_for_subscriber(
            list(publishers.values()), stop, args.wait_timeout):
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
    pacer = StampPacer(rate, stop=stop, max_gap_s=args.max_gap)
    sent = 0
    skipped: dict[str, int] = {}
    try:
        while not stop.is_set():
            produced = 0
            for rec in run.messages(topics, robot=robot, start_ns=start_ns):
                if not pacer.wait(rec.log_time_ns):
                    break
                why, payload, target = checked(rec, robot, robot_as)
                pub = None if why else publisher(rec.kind, target)
                if why or pub is None:
                    why = why or "too_many_keys"
                    if why not in skipped:
                        log.warning("skipping recorded %s: %s", rec.kind, why)
                    skipped[why] = skipped.get(why, 0) + 1
                    continue
                pub.put(payload)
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
    bad = sum(skipped.values())
    print(f"replayed {sent} messages from {args.run}"
          + (f" ({bad} bad ones skipped: "
             + ", ".join(f"{n} {why.split(':')[0]}" for why, n in skipped.items()) + ")"
             if bad else "")
          + (f"; {pacer.gaps_capped} gaps longer than {args.max_gap:g} s shortened"
             if pacer.gaps_capped else ""), file=sys.stderr)
    if sent == 0 and start_ns is not None and not stop.is_set():
        print(f"stereonav replay: no {','.join(topics)} messages at or after --from "
              f"{args.from_s:g} s", file=sys.stderr)
        return 2
    return 0


def checked(rec: Any, robot: str, robot_as: str | None) -> tuple[str, bytes, str]:
    """(why it is skipped or "", the payload to publish, the robot whose key it goes on):
    the message decoded and validated; its own ``robot`` field, not the file's metadata,
    says whose it is."""
    try:
        msg = messages.decode(rec.kind, rec.data)
    except messages.MessageError as exc:
        return f"{exc.reason}: {exc}", b"", ""
    if robot != keys.WILDCARD and msg.robot != robot:
        return f"other_robot: a message of robot {msg.robot!r} in a channel of {robot!r}", \
            b"", ""
    if robot_as is None:
        return "", rec.data, msg.robot
    return "", messages.encode(dataclasses.replace(msg, robot=robot_as)), robot_as


if __name__ == "__main__":
    sys.exit(main())
