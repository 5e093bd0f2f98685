"""``stereonav router``: a Zenoh router started from Python (no separate zenohd needed).

Services and tools connect to it with ``--connect tcp/HOST:7447``. It prints the endpoints
it listens on (one ``listening on ENDPOINT`` line each, on stdout: the actual locators
when the config enables the admin space, else the configured ``listen/endpoints``, from
``--listen`` or the ``--config`` file) and runs until SIGINT/SIGTERM. ``scouting/delay``
is 0 unless the config file sets it: the router is up at once, not after Zenoh's 500 ms.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import threading

import zenoh

from stereonav.common.bus.config import add_zenoh_arguments, zenoh_config
from stereonav.common.bus.session import run_session
from stereonav.common.runtime.process import run_main, run_until_signal, setup_logging

log = logging.getLogger(__name__)

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"
#: Zenoh waits this long (ms) in ``zenoh.open`` to gather routing information (default 500)
SCOUTING_DELAY_MS = 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav router",
        description="A Zenoh router for the stereonav services (runs until Ctrl-C).")
    add_zenoh_arguments(parser, robot=False, mode=False)
    return parser


def router_config(args: argparse.Namespace) -> zenoh.Config:
    """``zenoh_config`` in router mode, plus ``scouting/delay: 0`` when unset."""
    conf = zenoh_config("router", args.connect, args.listen, args.config)
    if conf.get_json("scouting/delay") == zenoh.Config().get_json("scouting/delay"):
        conf.insert_json5("scouting/delay", json.dumps(SCOUTING_DELAY_MS))
    return conf


def configured_endpoints(conf: zenoh.Config) -> list[str]:
    """``listen/endpoints`` of a router config (a list, or a per-mode map)."""
    value = json.loads(conf.get_json("listen/endpoints") or "[]")
    if isinstance(value, dict):
        value = value.get("router", [])
    return [str(e) for e in value] if isinstance(value, list) else []


def listening_endpoints(session: zenoh.Session) -> list[str]:
    """The locators the router listens on, from its admin space (empty unless the config
    enables ``adminspace``)."""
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
    setup_logging(args.verbose)
    if not args.listen and not args.config:
        args.listen = [DEFAULT_LISTEN]
    return run_main("router", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    conf = router_config(args)

    def serve(session: zenoh.Session, stop: threading.Event) -> None:
        for endpoint in listening_endpoints(session) or configured_endpoints(conf):
            print(f"listening on {endpoint}", flush=True)
        log.info("router %s up", session.zid())
        run_until_signal(stop)

    return run_session(conf, serve, what="router")


if __name__ == "__main__":
    sys.exit(main())
