"""``stereonav sim-world``: write a simulator world file (random, or the documented example)."""

from __future__ import annotations

import argparse
import sys

from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.common.sim.world import EXAMPLE, parse_world, random_world, save_world


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav sim-world",
        description="Write a world for stereonav sim: a random one (walled 8 x 6 m arena, "
                    "boxes and cylinders ahead of the robot, none on its start) or the "
                    "example of docs/sim.md.")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--random", type=int, metavar="SEED", help="a random world from SEED")
    what.add_argument("--example", action="store_true", help="the documented example")
    parser.add_argument("--obstacles", type=int, default=8, metavar="N",
                        help="obstacles of a random world (default %(default)s)")
    parser.add_argument("-o", "--output", required=True, metavar="W.json")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("sim-world", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    world = (parse_world(EXAMPLE) if args.example
             else random_world(args.random, args.obstacles))
    save_world(world, args.output)
    print(f"wrote {args.output}: {len(world.obstacles)} obstacles, arena "
          f"{world.arena.x_max - world.arena.x_min:g} x {world.arena.y_max - world.arena.y_min:g}"
          f" m, seed {world.seed}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
