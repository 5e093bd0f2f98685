"""``stereonav foxglove --serve HOST:PORT [--robot ID|*]``: the bus live in Foxglove.

Runs a Foxglove WebSocket server (the foxglove-sdk package, protocol
``foxglove.websocket.v1``; default 127.0.0.1:8765, bound there only) that streams, per
robot, the same channels a recording carries (common/media/foxglove.py):
``foxglove/<robot>/left`` and ``foxglove/<robot>/disparity`` (``foxglove.CompressedImage``:
the left image, the disparity colour map with the windows drawn),
``foxglove/<robot>/direction`` (JSON schema, plotted field by field) and
``foxglove/<robot>/cmd_vel`` when a drive service publishes velocity commands. In Foxglove:
Open connection -> Foxglove WebSocket -> ``ws://HOST:PORT``; the layout
``deploy/foxglove/stereonav.json`` shows them all.

Freshest message per key: the Zenoh callbacks only store the payload; one worker decodes,
converts and logs the newest of each key, and converts only what a client subscribed to.

Hostile viewers and made-up robots: a WebSocket handshake from a web page whose Origin is
neither loopback nor in ``--allow-origin`` is refused (tools/inspect/foxglove_gate.py);
with ``--robot '*'`` at most ``--max-robots`` robots get channels (others are refused
before their payload is copied), and a robot silent for ``--forget-s`` loses its channels.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
import time
from collections import Counter
from typing import Any

import zenoh

from stereonav.common.bus.config import add_zenoh_arguments, check_robot, zenoh_config
from stereonav.common.bus.session import run_session, undeclare_all
from stereonav.common.errors import UsageError, import_extra
from stereonav.common.logic.slots import DEFAULT_FORGET_S, LatestSlots, RobotGate
from stereonav.common.media import foxglove as fx
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.wire import keys, messages

log = logging.getLogger(__name__)

DEFAULT_SERVE = "127.0.0.1:8765"
#: with ``--robot '*'``: the robots that get channels at a time (4 channels each)
DEFAULT_MAX_FOXGLOVE_ROBOTS = 16
#: the bus topics bridged (each has a Foxglove companion)
KINDS = tuple(fx.WHAT)


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:8765`` for IPv6) -> (host, port); UsageError if malformed."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise UsageError(f"--serve takes HOST:PORT (e.g. {DEFAULT_SERVE}), not {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise UsageError(f"bad port in --serve {text!r}") from None
    if not 0 <= port <= 65535:
        raise UsageError(f"port {port} out of range 0..65535")
    return host.strip("[]"), port


class Bridge:
    """Bus payloads in (:meth:`on_sample`, any thread), Foxglove messages out (:meth:`pump`,
    one worker thread). Channels are made on a topic's first message."""

    def __init__(self, context: Any, jpeg_quality: int = 85, *,
                 gate: RobotGate | None = None) -> None:
        self._foxglove = _sdk()
        self.context = context
        self.jpeg_quality = jpeg_quality
        #: which robots get channels (``--robot '*'``); None: every one (a fixed robot)
        self.gate = gate
        self._housekept = float("-inf")
        self.slots: LatestSlots[bytes] = LatestSlots()
        self.channels: dict[str, Any] = {}
        self.sent: Counter[str] = Counter()
        self.rejected: Counter[str] = Counter()
        self._last_warning = 0.0

    def on_sample(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        if self.gate is not None:      # a refused robot's payload is never copied
            try:
                refused = self.gate.admit(keys.robot_of(key))
            except ValueError:
                refused = "bad_key"
            if refused:
                self.rejected[refused] += 1
                return
        self.slots.put(key, sample.payload.to_bytes())

    def forget_silent(self, now: float | None = None) -> list[str]:
        """Once a second: close the channels of robots silent for ``--forget-s``."""
        now = time.monotonic() if now is None else now
        if self.gate is None or now - self._housekept < 1.0:
            return []
        self._housekept = now
        gone = self.gate.forget_silent()
        for robot in gone:
            for kind in KINDS:
                name = fx.topic_for(kind, robot)
                channel = self.channels.pop(name, None) if name else None
                if channel is not None:
                    channel.close()
            log.info("Foxglove: robot %s silent for --forget-s: its channels closed", robot)
        return gone

    def declare(self, robot: str) -> None:
        """Make every channel of ``robot`` now. A client that subscribes the moment a new
        channel is advertised can be told it is unknown (foxglove-sdk 0.30 advertises before
        it registers), so channels are made together, before their data: at start for one
        robot, on a new robot's first message with ``--robot '*'``."""
        for kind in KINDS:
            self._channel(kind, robot, create=True)

    def _channel(self, kind: str, robot: str, create: bool = False) -> Any:
        name = fx.topic_for(kind, robot)
        spec = fx.channel_spec(kind)
        if name is None or spec is None:
            return None
        channel = self.channels.get(name)
        if channel is None and not create:
            self.declare(robot)
            return None          # this message goes; the next one finds subscribers
        if channel is None:
            schema = self._foxglove.Schema(name=spec.schema_name, encoding=spec.schema_encoding,
                                           data=spec.schema_data)
            channel = self._foxglove.Channel(name, schema=schema,
                                             message_encoding=spec.message_encoding,
                                             context=self.context)
            self.channels[name] = channel
            log.info("Foxglove channel %s (%s)", name, spec.schema_name)
        return channel

    def pump(self, timeout: float = 0.1) -> bool:
        """Convert and log the freshest waiting message, if any (True if one was taken)."""
        got = self.slots.take(timeout)
        if got is None:
            return False
        key, payload = got
        try:
            kind = keys.topic_of(key)
            msg = messages.decode_for_key(key, payload)
            if msg.robot != keys.robot_of(key):     # its channel is the key's robot's
                raise messages.MessageError("bad_field", f"a message of robot {msg.robot!r} "
                                                         "on another robot's key")
        except (messages.MessageError, ValueError) as exc:
            self._reject(getattr(exc, "reason", "bad_key"), f"{key}: {exc}")
            return True
        channel = self._channel(kind, msg.robot)
        if channel is None or not channel.has_sinks():
            return True
        try:
            data = fx.message_data(kind, msg, self.jpeg_quality)
        except (messages.MessageError, ValueError) as exc:
            self._reject("no_image", f"{key} seq {msg.seq}: {exc}")
            return True
        channel.log(data, log_time=max(0, int(msg.stamp_ns)))
        self.sent[channel.topic()] += 1
        return True

    def _reject(self, reason: str, detail: str) -> None:
        self.rejected[reason] += 1
        now = time.monotonic()
        if now - self._last_warning > 5.0:        # one line per 5 s at most
            self._last_warning = now
            log.warning("not shown in Foxglove: %s (%d rejected so far)", detail,
                        sum(self.rejected.values()))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav foxglove",
        description="Serve the bus live to Foxglove over its WebSocket protocol: left image, "
                    "disparity colour map, direction and velocity command of each robot.")
    parser.add_argument("--serve", default=DEFAULT_SERVE, metavar="HOST:PORT",
                        help=f"address of the Foxglove WebSocket server (default "
                             f"{DEFAULT_SERVE}; binds only there, no password: keep it "
                             "on loopback or a trusted network)")
    parser.add_argument("--jpeg-quality", type=int, default=85, metavar="Q",
                        help="JPEG quality of the left image of raw pairs (default 85)")
    parser.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                        help="also accept WebSocket connections from pages of this origin, "
                             "e.g. https://app.foxglove.dev (repeatable; loopback pages and "
                             "clients sending no Origin are always accepted)")
    parser.add_argument("--max-robots", type=int, default=DEFAULT_MAX_FOXGLOVE_ROBOTS,
                        metavar="N", help="with --robot '*': channels for at most N robots "
                                          "at a time (default %(default)s)")
    parser.add_argument("--forget-s", type=float, default=DEFAULT_FORGET_S, metavar="S",
                        help="with --robot '*': close a robot's channels after S silent "
                             "seconds (default %(default)g)")
    add_zenoh_arguments(parser, allow_wildcard_robot=True)
    return parser


def _sdk() -> Any:
    return import_extra("foxglove", "foxglove", "the Foxglove server")


def server_error(exc: BaseException, host: str, port: int) -> str:
    """What to do when the Foxglove server (or its Origin gate, an OSError) cannot listen,
    in place of foxglove-sdk's own text (``FoxgloveError: Failed to bind port: Address
    already in use (os error 98)``) or Python's (``[Errno 98] Address already in use``)."""
    text = str(exc)
    where = f"[{host}]:{port}" if ":" in host else f"{host}:{port}"
    if "os error 98" in text or "already in use" in text:
        return (f"port {port} is in use on {host} (another stereonav foxglove or Foxglove "
                f"bridge?): stop it, or serve on another port with --serve {host}:PORT")
    if "os error 99" in text or "assign requested address" in text:
        return (f"{host} is not an address of this machine: serve on one of its addresses "
                f"(--serve 127.0.0.1:{port}, or 0.0.0.0:{port} for every interface)")
    if "os error 13" in text or "ermission denied" in text:
        return f"not allowed to listen on {where}: choose a port above 1023 (--serve)"
    reason = text.removeprefix("FoxgloveError: ").splitlines()[0] if text else type(exc).__name__
    return f"cannot serve Foxglove on {where}: {reason}"


def serve(session: zenoh.Session, robot: str, host: str, port: int, jpeg_quality: int,
          stop: threading.Event, *, allow_origin: tuple[str, ...] = (),
          max_robots: int = DEFAULT_MAX_FOXGLOVE_ROBOTS, forget_s: float = DEFAULT_FORGET_S) -> int:
    foxglove = _sdk()

    from stereonav.tools.inspect.foxglove_gate import OriginGate

    context = foxglove.Context()
    try:        # on a free loopback port: clients reach it through the Origin gate only
        server = foxglove.start_server(name="stereonav", host="127.0.0.1", port=0,
                                       context=context)
    except RuntimeError as exc:
        raise UsageError(server_error(exc, "127.0.0.1", 0)) from None
    try:
        door = OriginGate(host, port, ("127.0.0.1", server.port), allow_origin)
    except OSError as exc:
        server.stop()
        raise UsageError(server_error(exc, host, port)) from None
    gate = None if robot != keys.WILDCARD else RobotGate(max_robots, None, forget_s)
    bridge = Bridge(context, jpeg_quality, gate=gate)
    if robot != keys.WILDCARD:
        bridge.declare(robot)
    subs = [session.declare_subscriber(keys.topic_key(robot, kind), bridge.on_sample)
            for kind in KINDS]
    where = f"[{host}]" if ":" in host else host
    print(f"Foxglove: open ws://{where}:{door.port} (Open connection -> Foxglove "
          f"WebSocket); layout deploy/foxglove/stereonav.json; robot {robot}",
          file=sys.stderr, flush=True)
    try:
        while not stop.is_set():
            bridge.pump(0.1)
            bridge.forget_silent()
    finally:
        undeclare_all(*subs)
        bridge.slots.close()
        door.close()
        server.stop()
        log.info("Foxglove server stopped; sent %s", dict(bridge.sent))
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("foxglove", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    robot = check_robot(args.robot, allow_wildcard=True)
    host, port = parse_address(args.serve)
    if not 0 <= args.jpeg_quality <= 100:
        raise UsageError(f"--jpeg-quality must be in 0..100, got {args.jpeg_quality}")
    RobotGate(args.max_robots, None, args.forget_s)     # the flags' checks, before Zenoh
    _sdk()                                     # the extra's error before any connecting
    conf = zenoh_config(args.mode, args.connect, args.listen, args.config)
    return run_session(conf, lambda session, stop: serve(
        session, robot, host, port, args.jpeg_quality, stop,
        allow_origin=tuple(args.allow_origin), max_robots=args.max_robots,
        forget_s=args.forget_s), what="foxglove")


if __name__ == "__main__":
    sys.exit(main())
