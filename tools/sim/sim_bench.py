"""``stereonav sim-bench``: how often each configuration gets through random worlds unhurt.

The same random worlds (``stereonav sim-world --random SEED + i``) are driven, in lockstep,
by each configuration of the real services: the paper's rule base or the safer one (plus
the centre-only rule), each with unmatched pixels as the paper has them (far) or as near
(``disparity --unknown near``). One set of services per configuration serves all its
worlds. Prints a Markdown table (collision-free share, mean distance driven, mean of the
runs' smallest clearance, stops per run, mean |angle change| per frame); ``--json`` prints
every run's summary too, as one JSON object on the last line of stdout.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
from contextlib import closing
from pathlib import Path
from statistics import fmean
from typing import Any, TextIO

from stereonav.common.errors import UsageError
from stereonav.common.runtime.process import install_stop_handlers, run_main, setup_logging
from stereonav.common.sim.errors import SimError
from stereonav.common.sim.run import SimParams, Summary
from stereonav.common.sim.world import World, random_world
from stereonav.tools.sim.sim import Config, ServiceRig, run_world

log = logging.getLogger(__name__)

#: the configurations compared by default, by name
CONFIGS: dict[str, Config] = {
    "paper": Config("paper", "paper"),
    "paper+near": Config("paper", "near"),
    "safer": Config("safer", "paper"),
    "safer+near": Config("safer", "near"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav sim-bench",
        description="Drive the same random worlds with each configuration of the services; "
                    "print a table of collision-free share, distance, clearance and stops.")
    parser.add_argument("--worlds", type=int, default=50, metavar="N",
                        help="random worlds (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the first world; world i uses SEED + i (default 0)")
    parser.add_argument("--obstacles", type=int, default=8, metavar="N",
                        help="obstacles per world (default %(default)s)")
    parser.add_argument("--duration", type=float, default=20.0, metavar="S",
                        help="simulated seconds per run (default %(default)g)")
    parser.add_argument("--fps", type=float, default=10.0,
                        help="camera frames per simulated second (default %(default)g)")
    parser.add_argument("--configs", default=",".join(CONFIGS), metavar="A,B",
                        help=f"configurations, comma-separated, of {', '.join(CONFIGS)} "
                             "(default: all)")
    parser.add_argument("--robot", default="sim", metavar="ID",
                        help="robot id on the bus (default %(default)s)")
    parser.add_argument("--json", action="store_true",
                        help="print every result as one JSON object (last line)")
    parser.add_argument("--log-dir", metavar="DIR", help="keep the services' logs in DIR")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def aggregate(runs: list[Summary]) -> dict[str, float]:
    return {
        "runs": len(runs),
        "collision_free_pct": 100.0 * sum(not r.collided for r in runs) / len(runs),
        "mean_distance_m": fmean(r.distance_m for r in runs),
        "mean_min_clearance_m": fmean(max(r.min_clearance_m, 0.0) for r in runs),
        "stops_per_run": fmean(r.stops for r in runs),
        "backward_frames_per_run": fmean(r.backward_frames for r in runs),
        "mean_abs_angle_change_deg": fmean(r.mean_abs_angle_change_deg for r in runs),
        "missed_frames": sum(r.missed_frames for r in runs),
        "collisions_with_walls": sum(r.collision_with == "wall" for r in runs),
    }


def table(rows: dict[str, dict[str, float]]) -> list[str]:
    lines = ["| configuration | collision-free | mean distance | mean min clearance | "
             "stops / run | backward frames / run | mean abs angle change |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for name, a in rows.items():
        lines.append(f"| {name} | {a['collision_free_pct']:.0f} % ({a['runs']} runs) | "
                     f"{a['mean_distance_m']:.2f} m | {a['mean_min_clearance_m']:.3f} m | "
                     f"{a['stops_per_run']:.2f} | {a['backward_frames_per_run']:.1f} | "
                     f"{a['mean_abs_angle_change_deg']:.2f} deg |")
    return lines


def _start(rig: ServiceRig) -> ServiceRig:
    """The rig started; a start that fails (e.g. the machine too busy for the services to
    come up in time) is tried once more before the bench gives up."""
    try:
        return rig.__enter__()
    except SimError as exc:
        log.warning("services did not start (%s); trying once more", exc)
        return rig.__enter__()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    return run_main("sim-bench", lambda: _main(args, sys.stdout))


def _main(args: argparse.Namespace, out: TextIO) -> int:
    if not 1 <= args.worlds <= 10000:
        raise UsageError(f"--worlds must be 1..10000, got {args.worlds}")
    names = [n.strip() for n in args.configs.split(",") if n.strip()]
    unknown = [n for n in names if n not in CONFIGS]
    if unknown or not names:
        raise UsageError(f"--configs: unknown {', '.join(unknown) or '(none given)'}; "
                         f"choose from {', '.join(CONFIGS)}")
    params = SimParams(duration_s=args.duration, fps=args.fps)
    worlds: list[World] = [random_world(args.seed + i, args.obstacles)
                           for i in range(args.worlds)]
    stop = install_stop_handlers()
    results: dict[str, list[Summary]] = {}
    with tempfile.TemporaryDirectory(prefix="stereonav-sim-bench-") as tmp:
        for name in names:
            log_dir = Path(args.log_dir or tmp) / name
            log_dir.mkdir(parents=True, exist_ok=True)
            runs: list[Summary] = []
            with closing(_start(ServiceRig(args.robot, CONFIGS[name], log_dir, stop=stop))) \
                    as rig:
                base = 0
                for i, world in enumerate(worlds):
                    if stop.is_set():
                        return 130
                    result = run_world(rig, world, params, base_seq=base)
                    rig.check_children()
                    base += result.summary.frames
                    runs.append(result.summary)
                    s = result.summary
                    print(f"{name:<11} world {args.seed + i:>4}: "
                          f"{'COLLIDED ' + str(s.collision_with) if s.collided else 'ok':<24}"
                          f" {s.distance_m:5.2f} m  clearance {s.min_clearance_m:6.3f} m  "
                          f"stops {s.stops}", file=out, flush=True)
            results[name] = runs
    rows = {name: aggregate(runs) for name, runs in results.items()}
    print(f"\n{args.worlds} random worlds (seeds {args.seed}..{args.seed + args.worlds - 1}, "
          f"{args.obstacles} obstacles), {args.duration:g} s each at {args.fps:g} fps, "
          f"lockstep", file=out)
    for line in table(rows):
        print(line, file=out)
    if args.json:
        doc: dict[str, Any] = {
            "worlds": args.worlds, "seed": args.seed, "obstacles": args.obstacles,
            "duration_s": args.duration, "fps": args.fps, "configs": rows,
            "runs": {name: [r.to_json() for r in runs] for name, runs in results.items()}}
        print(json.dumps(doc), file=out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
