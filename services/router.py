"""``stereonav router``: a Zenoh router started from Python (no separate zenohd needed).

Services and tools connect to it with ``--connect tcp/HOST:7447``. It prints the endpoints
it listens on (one ``listening on ENDPOINT`` line each, on stdout) and runs until
SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys

from common import bus

log = logging.getLogger(__name__)

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav router",
        description="A Zenoh router for the stereonav services (runs until Ctrl-C).")
    bus.add_zenoh_arguments(parser, robot=False, mode=False)
    return parser


def listening_endpoints(session: object) -> list[str]:
    """The locators the router listens on, from its admin space (best effort)."""
    import zenoh

    assert isinstance(session, zenoh.Session)
    zid = str(session.zid())
    for reply in session.get(f"@/{zid}/router", timeout=2.0):
        if reply.ok is None:
            continue
        try:
            info = json.loads(reply.ok.payload.to_bytes())
        except ValueError:
            continue
        locators = info.get("locators")
        if isinstance(locators, list):
            return [str(x) for x in locators]
    return []


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    bus.setup_logging(args.verbose)
    if not args.listen and not args.config:
        args.listen = [DEFAULT_LISTEN]
    try:
        conf = bus.zenoh_config(args, mode="router")
    except bus.BusError as exc:
        print(f"stereonav router: {exc}", file=sys.stderr)
        return 2
    stop = bus.install_stop_handlers()
    try:
        session = bus.open_session(conf, stop, what="router")
    except bus.BusError as exc:
        print(f"stereonav router: {exc}", file=sys.stderr)
        return 1
    if session is None:
        return 0
    with session:
        endpoints = listening_endpoints(session) or list(args.listen)
        for endpoint in endpoints:
            print(f"listening on {endpoint}", flush=True)
        log.info("router %s up", session.zid())
        bus.run_until_signal(stop)
    return 0


if __name__ == "__main__":
    sys.exit(main())
