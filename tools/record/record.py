"""``stereonav record OUT.mcap``: record the bus into an MCAP file (Foxglove-ready).

Subscribes to the pair, disparity, direction, cmd_vel, scan and odom keys of one robot (or
every robot with ``--robot '*'``; ``--topics`` to choose) and writes every message as
received (msgpack, one channel per key, log time = receive time, publish time = the
message's ``stamp_ns``), plus Foxglove channels (left image, disparity colour map, scan as
a LaserScan, direction, cmd_vel and odometry as JSON) unless ``--no-foxglove`` or the
foxglove extra is not installed. A live
count goes to stderr once a second. Ctrl-C (SIGINT) or SIGTERM finishes the file (last
chunk, summary, index) before exiting.
"""

from __future__ import annotations

import argparse
import logging
import os
import queue
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from stereonav.common.bus.config import add_zenoh_arguments, check_robot, tool_config
from stereonav.common.bus.session import run_session
from stereonav.common.bus.status import describe_robots, live_robots
from stereonav.common.errors import UsageError, import_extra
from stereonav.common.media import foxglove
from stereonav.common.media.recording import KINDS, Recorder, RecordingError
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.wire import keys, messages

log = logging.getLogger(__name__)

QUEUE_LIMIT = 2048          # messages waiting for the writer before new ones are dropped


def parse_topics(text: str) -> list[str]:
    """``"pair,direction"`` -> ``["pair", "direction"]`` (UsageError for unknown names)."""
    topics = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [t for t in topics if t not in KINDS]
    if unknown or not topics:
        raise UsageError(f"--topics takes a comma list of {', '.join(KINDS)}; got {text!r}")
    return list(dict.fromkeys(topics))


def _size(n: int) -> str:
    """Bytes for people: 512 B, 12.3 kB, 4.5 MB."""
    if n < 1000:
        return f"{n} B"
    return f"{n / 1e3:.1f} kB" if n < 1_000_000 else f"{n / 1e6:.1f} MB"


class StatusLine:
    """The live count on stderr: rewritten in place on a terminal, one line a second else."""

    def __init__(self, stream: TextIO, interval_s: float = 1.0) -> None:
        self.stream = stream
        self.interval_s = interval_s
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self._next = time.monotonic() + interval_s
        self._width = 0

    def due(self) -> bool:
        return time.monotonic() >= self._next

    def show(self, text: str) -> None:
        self._next = time.monotonic() + self.interval_s
        if self.tty:
            pad = max(0, self._width - len(text))
            self._width = len(text)
            self.stream.write("\r" + text + " " * pad)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()


def _summary(rec: Recorder, elapsed: float, dropped: int) -> str:
    stats = rec.stats
    per = ", ".join(f"{k} {stats.per_kind.get(k, 0)}" for k in KINDS if k in stats.per_kind)
    text = (f"{stats.messages} messages ({per or 'none'}), {_size(stats.bytes)} of payloads, "
            f"{elapsed:.1f} s")
    if stats.rejected:
        text += f", rejected {dict(sorted(stats.rejected.items()))}"
    if dropped:
        text += f", dropped {dropped} (writer too slow)"
    return text


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav record",
        description="Record pairs, disparity maps, directions, commands, scans and odometry "
                    "into an MCAP file "
                    "(opens in Foxglove as it is). Stop with Ctrl-C: the file is finished "
                    "and complete.",
    )
    parser.add_argument("out", metavar="OUT.mcap", help="file to write")
    parser.add_argument("--topics", default=",".join(KINDS),
                        help=f"comma list of {','.join(KINDS)} (default: all {len(KINDS)})")
    parser.add_argument("--foxglove", action=argparse.BooleanOptionalAction, default=None,
                        help="also write the left image, disparity colour map, scan and the "
                             "other messages as Foxglove channels (default: on when the "
                             "foxglove extra is installed)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="stop by itself after S seconds")
    parser.add_argument("-f", "--force", action="store_true", help="overwrite OUT if it exists")
    parser.add_argument("-q", "--quiet", action="store_true", help="no live count on stderr")
    add_zenoh_arguments(parser, allow_wildcard_robot=True)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    return run_main("record", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    topics = parse_topics(args.topics)
    robot = check_robot(args.robot, allow_wildcard=True)
    out = Path(args.out)
    if out.exists() and not args.force:
        raise UsageError(f"{out} exists (use --force to overwrite)")
    if not out.parent.is_dir():
        raise UsageError(f"no folder {out.parent} for {out.name}")
    if args.duration is not None and args.duration <= 0:
        raise UsageError("--duration must be > 0 seconds")
    if args.foxglove is None:
        args.foxglove = foxglove.available()
        if not args.foxglove:
            log.info("no Foxglove channels: the foxglove extra is not installed "
                     "(pip install 'stereonav[foxglove]')")
    elif args.foxglove:
        import_extra("foxglove", "foxglove", "record --foxglove")
    conf, hint = tool_config(args.mode, args.connect, args.listen, args.config)

    def body(session: Any, stop: threading.Event) -> int:
        recorder = Recorder(out, foxglove=args.foxglove,
                            metadata={"robot": robot, "topics": ",".join(topics)})
        try:
            return record(session, recorder, robot, topics, args, stop)
        finally:
            try:
                recorder.close()
            except OSError as exc:
                log.error("cannot finish %s: %s", out, exc)

    return run_session(conf, body, what="record", hint=hint)


def record(session: Any, recorder: Recorder, robot: str, topics: list[str],
           args: argparse.Namespace, stop: threading.Event) -> int:
    """Write what arrives until ``stop`` (or ``--duration``), then finish the file."""
    pending: queue.Queue[tuple[str, bytes, int]] = queue.Queue(QUEUE_LIMIT)
    dropped = [0]
    failed: list[OSError] = []

    def on_sample(sample: Any) -> None:
        try:
            pending.put_nowait((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))
        except queue.Full:
            dropped[0] += 1

    def write(item: tuple[str, bytes, int]) -> None:
        key, payload, received = item
        try:
            recorder.write(key, payload, log_time_ns=received)
        except messages.MessageError as exc:
            log.warning("rejected payload on %s: %s", key, exc)
        except RecordingError as exc:
            log.warning("ignored %s: %s", key, exc)
        except OSError as exc:                  # disk full, file gone...
            log.error("cannot write %s: %s: stopping", args.out, exc)
            failed.append(exc)
            stop.set()

    status = StatusLine(sys.stderr)
    started = time.monotonic()
    deadline = None if args.duration is None else started + args.duration
    subscribers = [session.declare_subscriber(keys.topic_key(robot, t), on_sample) for t in topics]
    log.info("recording %s of robot %s into %s", ",".join(topics), robot, args.out)
    while not stop.is_set():
        try:
            write(pending.get(timeout=0.1))
        except queue.Empty:
            pass
        now = time.monotonic()
        if deadline is not None and now >= deadline:
            break
        if not args.quiet and status.due():
            status.show(f"recording {args.out}: {_summary(recorder, now - started, dropped[0])}")
    for sub in subscribers:
        sub.undeclare()
    while not failed:                        # what arrived before the undeclare
        try:
            write(pending.get_nowait())
        except queue.Empty:
            break
    try:
        recorder.close()
    except OSError as exc:
        failed.append(exc)
    if failed:
        print(f"stereonav record: {args.out} is incomplete: {failed[0]}", file=sys.stderr)
        return 1
    if not args.quiet:
        status.end()
    on_disk = os.path.getsize(args.out)
    print(f"wrote {args.out}: {_summary(recorder, time.monotonic() - started, dropped[0])}; "
          f"the file is {_size(on_disk)}", file=sys.stderr)
    if not recorder.stats.messages:
        whose = "any robot" if robot == keys.WILDCARD else f"robot {robot!r}"
        print(f"stereonav record: nothing arrived from {whose}; "
              f"{describe_robots(live_robots(session))}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
