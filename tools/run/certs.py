"""``stereonav certs``: a CA, one TLS certificate per service, and a Zenoh config for each.

    stereonav certs ~/stereonav-certs --hosts robot.local,192.168.1.20

writes ``ca.pem`` (+ ``ca.key``, keep it safe), ``<service>.pem`` / ``<service>.key`` and
``<service>.json5`` for every service. ``router.json5`` turns on TLS, mutual TLS and the
access control (only ``camera`` puts on ``pair``, ``disparity`` on ``disparity``, ``decide``
on ``direction``; each service alone declares its liveliness token and answers its status);
each other ``<service>.json5`` connects to the router with that service's identity. With
``--install-dir DIR`` the configs point at DIR and the files the target machine needs
(``ca.pem`` and each service's ``.pem``, ``.key``, ``.json5``, never ``ca.key``) go to
``OUT_DIR/install/``, the folder to copy. Start each service with ``--config
DIR/<service>.json5``. See docs/deploy.md.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from stereonav.common.runtime import process
from stereonav.common.security.certs import (
    DEFAULT_DAYS,
    DEFAULT_HOSTS,
    DEFAULT_ROUTER_LISTEN,
    DEFAULT_SERVICES,
    create_pki,
)

log = logging.getLogger(__name__)


def _csv(text: str) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav certs",
        description="Create a CA, one TLS certificate per service (CN = service name) and a "
                    "ready Zenoh config per service (mutual TLS; the router's has the "
                    "access control).",
    )
    parser.add_argument("out_dir", metavar="OUT_DIR", help="folder to write into (created)")
    parser.add_argument("--services", type=_csv, default=list(DEFAULT_SERVICES),
                        help=f"comma-separated identities (default: "
                             f"{','.join(DEFAULT_SERVICES)})")
    parser.add_argument("--hosts", type=_csv, default=list(DEFAULT_HOSTS),
                        help=f"names and addresses of the robot as clients reach it, put in "
                             f"the router certificate (default: {','.join(DEFAULT_HOSTS)}); "
                             f"add the robot's name/IP for a laptop, e.g. "
                             f"robot.local,192.168.1.20")
    parser.add_argument("--days", type=int, default=DEFAULT_DAYS,
                        help="validity in days (default: %(default)s)")
    parser.add_argument("--connect", action="append", metavar="EP",
                        help="router endpoint written into the service configs (repeatable; "
                             "default: tls/FIRST_HOST:7447); services also take --connect "
                             "at run time")
    parser.add_argument("--listen", action="append", metavar="EP",
                        help=f"endpoint of router.json5 (repeatable; default: "
                             f"{DEFAULT_ROUTER_LISTEN})")
    parser.add_argument("--ca-dir", metavar="DIR",
                        help="sign with the existing CA in DIR (ca.pem + ca.key) instead of "
                             "creating one, e.g. to add a service later")
    parser.add_argument("--install-dir", metavar="DIR",
                        help="absolute folder the files will be copied to on the target "
                             "machine (e.g. /etc/stereonav/certs); the configs point there "
                             "and what that machine needs (not ca.key) is written to "
                             "OUT_DIR/install/ (default: OUT_DIR, for this machine)")
    parser.add_argument("--force", action="store_true", help="overwrite existing files")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    process.setup_logging(args.verbose, default=logging.WARNING)
    return process.run_main("certs", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    pki = create_pki(
        args.out_dir,
        services=args.services,
        hosts=args.hosts,
        days=args.days,
        connect=args.connect or (),
        listen=args.listen or [DEFAULT_ROUTER_LISTEN],
        ca_dir=args.ca_dir,
        install_dir=args.install_dir,
        force=args.force,
    )
    print(f"CA: {pki.ca_cert}" + (f" (private key: {pki.ca_key}, keep it off the robot)"
                                  if args.ca_dir is None else ""))
    width = max(len(name) for name in pki.certs)
    for name, (cert, key) in pki.certs.items():
        print(f"  {name:<{width}}  {cert.name}  {key.name}  {pki.configs[name].name}")
    if args.install_dir:
        # the configs name files under --install-dir: they work once copied there; the
        # bundle holds only what the machine needs (never ca.key)
        files = pki.bundle_files()
        print(f"Copy the {len(files)} files in {pki.bundle}/ (ca.pem and each service's "
              f".pem, .key, .json5; not the CA's private key) to {args.install_dir}/ on the "
              f"target machine, e.g.:\n"
              f"  scp {pki.bundle}/* HOST:{args.install_dir}/\n"
              "then start each service with its config, e.g.:")
    else:
        print("Start each service with its config, e.g.:")
    for name in ("router", "camera", "disparity", "decide", "drive"):
        if name in pki.configs:
            config = pki.configs[name]
            shown = Path(args.install_dir) / config.name if args.install_dir else config
            print(f"  stereonav {name} --config {shown}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
