"""``stereonav sim-bench``: how often each configuration gets through the worlds of a set.

The same random worlds (``stereonav sim-world --random SEED + i``) are driven, in lockstep,
by each configuration of the real services: the paper's rule base or the safer one (plus
the centre-only rule), each with unmatched pixels as the paper has them (far) or as near
(``disparity --unknown near``). One set of services per configuration serves all its
worlds. Prints a Markdown table (collision-free share, mean distance driven, mean of the
runs' smallest clearance, stops per run, mean |angle change| per frame); ``--json`` prints
every run's summary too, as one JSON object on the last line of stdout.

Success is no collision AND a net displacement of at least ``--min-displacement`` (3 m)
within the run: a robot that sits unhurt does not succeed. ``--set`` picks the worlds
(random, dense, posts, corridor, doorway; common/sim/world.py). ``--in-process`` runs the
services' logic in this process (no bus, much faster; the planner configurations
footprint, footprint+monitor and truth run only there until decide's footprint planner
has the odometry message on the bus), ``--exact`` feeds it the renderer's exact disparity.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import tempfile
from contextlib import closing
from dataclasses import replace
from pathlib import Path
from statistics import fmean
from typing import Any, TextIO

from stereonav.common.errors import UsageError
from stereonav.common.logic.decide import DecideParams
from stereonav.common.planning.monitor import MonitorParams
from stereonav.common.runtime.process import install_stop_handlers, run_main, setup_logging
from stereonav.common.sim.errors import SimError
from stereonav.common.sim.run import (
    InProcessLink,
    LocalPlanner,
    RunResult,
    SimParams,
    Summary,
    plot_run,
    run,
)
from stereonav.common.sim.world import TEXTURES, WORLD_SETS, World, random_world, world_of_set
from stereonav.tools.sim.sim import Config, ServiceRig, run_world

log = logging.getLogger(__name__)

#: the configurations through the services, by name
CONFIGS: dict[str, Config] = {
    "paper": Config("paper", "paper"),
    "paper+near": Config("paper", "near"),
    "safer": Config("safer", "paper"),
    "safer+near": Config("safer", "near"),
    "paper+monitor": Config("paper", "paper", monitor=True),
    "sides": Config("sides", "paper", near_m=1.5),
    "footprint": Config(planner="footprint"),
    "footprint+monitor": Config(planner="footprint", monitor=True),
}
#: the configurations through the services compared by default (today's table)
DEFAULT_SERVICES = "paper,paper+near,safer,safer+near"
#: the configurations in process: (planner, rules, near_m, monitor)
LOCAL_CONFIGS: dict[str, tuple[str, str, float | None, bool]] = {
    "paper": ("paper", "paper", None, False),
    "paper+monitor": ("paper", "paper", None, True),
    "sides": ("paper", "sides", 1.5, False),
    "footprint": ("footprint", "paper", None, False),
    "footprint+monitor": ("footprint", "paper", None, True),
    "truth": ("truth", "paper", None, False),
}
DEFAULT_LOCAL = "paper,paper+monitor,sides,footprint,footprint+monitor,truth"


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
    parser.add_argument("--configs", default=None, metavar="A,B",
                        help=f"configurations, comma-separated: through the services "
                             f"{', '.join(CONFIGS)} (default: {DEFAULT_SERVICES}); "
                             f"--in-process {', '.join(LOCAL_CONFIGS)} (default: all)")
    parser.add_argument("--set", dest="world_set", choices=WORLD_SETS, default="random",
                        help="the kind of worlds (default random; --obstacles applies to "
                             "random only)")
    parser.add_argument("--in-process", action="store_true",
                        help="run the services' logic in this process (no bus)")
    parser.add_argument("--exact", action="store_true",
                        help="--in-process: the renderer's exact disparity, not stereo")
    parser.add_argument("--texture", choices=TEXTURES, default="default",
                        help="none: walls and obstacles without texture (uniformly shaded; "
                             "the stereo cannot match them: blind, never free)")
    parser.add_argument("--odom-noise", type=float, default=0.0, metavar="F",
                        help="odometry drift: F per metre driven and per radian turned "
                             "(0.02 = 2 %%; default 0)")
    parser.add_argument("--realtime", action="store_true",
                        help="simulated time is wall time (latency counts); default lockstep")
    parser.add_argument("--plots", metavar="DIR",
                        help="write the top-down PNG of every run that did not succeed to "
                             "DIR/CONFIG-SET-SEED[-exact][-odomF][-untextured].png")
    parser.add_argument("--min-displacement", type=float, default=3.0, metavar="M",
                        help="success needs a net displacement of M metres (default 3)")
    parser.add_argument("--robot", default="sim", metavar="ID",
                        help="robot id on the bus (default %(default)s)")
    parser.add_argument("--json", action="store_true",
                        help="print every result as one JSON object (last line)")
    parser.add_argument("--log-dir", metavar="DIR", help="keep the services' logs in DIR")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def succeeded(r: Summary, min_displacement_m: float = 3.0) -> bool:
    """No collision and at least ``min_displacement_m`` from the start."""
    return not r.collided and r.displacement_m >= min_displacement_m


def aggregate(runs: list[Summary], min_displacement_m: float = 3.0) -> dict[str, float]:
    return {
        "runs": len(runs),
        "collision_free_pct": 100.0 * sum(not r.collided for r in runs) / len(runs),
        "success_pct": 100.0 * sum(succeeded(r, min_displacement_m) for r in runs) / len(runs),
        "mean_displacement_m": fmean(r.displacement_m for r in runs),
        "monitor_stops_per_run": fmean(r.monitor_stops for r in runs),
        "mean_distance_m": fmean(r.distance_m for r in runs),
        "mean_min_clearance_m": fmean(max(r.min_clearance_m, 0.0) for r in runs),
        "stops_per_run": fmean(r.stops for r in runs),
        "backward_frames_per_run": fmean(r.backward_frames for r in runs),
        "mean_abs_angle_change_deg": fmean(r.mean_abs_angle_change_deg for r in runs),
        "missed_frames": sum(r.missed_frames for r in runs),
        "collisions_with_walls": sum(r.collision_with == "wall" for r in runs),
    }


def table(rows: dict[str, dict[str, float]]) -> list[str]:
    lines = ["| configuration | collision-free | success | mean net displacement | "
             "mean distance | mean min clearance | "
             "stops / run | backward frames / run | mean abs angle change |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, a in rows.items():
        lines.append(f"| {name} | {a['collision_free_pct']:.0f} % ({a['runs']} runs) | "
                     f"{a['success_pct']:.0f} % | {a['mean_displacement_m']:.2f} m | "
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
    known = LOCAL_CONFIGS if args.in_process else CONFIGS
    default = DEFAULT_LOCAL if args.in_process else DEFAULT_SERVICES
    names = [n.strip() for n in (args.configs or default).split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise UsageError(f"--configs: unknown {', '.join(unknown) or '(none given)'}; "
                         f"choose from {', '.join(known)}"
                         + ("" if args.in_process else " (more with --in-process)"))
    if args.exact and not args.in_process:
        raise UsageError("--exact needs --in-process (the services run the stereo method)")
    base_params = SimParams(duration_s=args.duration, fps=args.fps,
                            mode="realtime" if args.realtime else "lockstep",
                            odom_noise_m=args.odom_noise, odom_noise_rad=args.odom_noise)
    if args.world_set == "random":
        worlds: list[World] = [random_world(args.seed + i, args.obstacles)
                               for i in range(args.worlds)]
    else:
        worlds = [world_of_set(args.world_set, args.seed + i) for i in range(args.worlds)]
    if args.texture != "default":
        worlds = [replace(w, texture=args.texture) for w in worlds]
    stop = install_stop_handlers()
    results: dict[str, list[Summary]] = {}

    def picture(name: str, i: int, world: World, result: RunResult) -> None:
        if args.plots is None or succeeded(result.summary, args.min_displacement):
            return
        import cv2

        folder = Path(args.plots)
        folder.mkdir(parents=True, exist_ok=True)
        tag = ("-exact" if args.exact else "") + (f"-odom{args.odom_noise:g}"
                                                  if args.odom_noise else "") \
            + ("-untextured" if args.texture == "none" else "")
        path = folder / f"{name}-{args.world_set}-{args.seed + i}{tag}.png"
        if not cv2.imwrite(str(path), plot_run(world, result)):
            raise SimError(f"cannot write {path}")

    def report(name: str, i: int, s: Summary) -> None:
        print(f"{name:<17} world {args.seed + i:>4}: "
              f"{'COLLIDED ' + str(s.collision_with) if s.collided else 'ok':<24}"
              f" net {s.displacement_m:5.2f} m  {s.distance_m:5.2f} m  clearance "
              f"{s.min_clearance_m:6.3f} m  stops {s.stops}"
              + (f"  monitor {s.monitor_stops}/{s.monitor_slows}"
                 if s.monitor_stops or s.monitor_slows else ""), file=out, flush=True)

    if args.in_process:
        for name in names:
            planner, rules, near_m, monitor = LOCAL_CONFIGS[name]
            params = replace(base_params, monitor=MonitorParams() if monitor else None)
            runs: list[Summary] = []
            for i, world in enumerate(worlds):
                if stop.is_set():
                    return 130
                local = LocalPlanner(world, planner, fps=args.fps, exact=args.exact,
                                     decide_params=DecideParams(rules=rules, near_m=near_m))
                result = run(world, InProcessLink(local, odom=True), params,
                             should_stop=stop.is_set)
                runs.append(result.summary)
                report(name, i, result.summary)
                picture(name, i, world, result)
            results[name] = runs
    else:
        with tempfile.TemporaryDirectory(prefix="stereonav-sim-bench-") as tmp:
            for name in names:
                log_dir = Path(args.log_dir or tmp) / name
                log_dir.mkdir(parents=True, exist_ok=True)
                runs = []
                config = CONFIGS[name]
                params = replace(base_params,
                                 monitor=MonitorParams() if config.monitor else None)
                with closing(_start(ServiceRig(args.robot, config, log_dir,
                                               stop=stop))) as rig:
                    base = 0
                    for i, world in enumerate(worlds):
                        if stop.is_set():
                            return 130
                        result = run_world(rig, world, params, base_seq=base)
                        rig.check_children()
                        base += result.summary.frames
                        runs.append(result.summary)
                        report(name, i, result.summary)
                        picture(name, i, world, result)
                results[name] = runs
    rows = {name: aggregate(runs, args.min_displacement) for name, runs in results.items()}
    what = (f"{args.obstacles} obstacles" if args.world_set == "random" else "")
    print(f"\n{args.worlds} {args.world_set} worlds (seeds {args.seed}.."
          f"{args.seed + args.worlds - 1}{', ' + what if what else ''}), {args.duration:g} s "
          f"each at {args.fps:g} fps, {base_params.mode}"
          f"{', in process' if args.in_process else ', through the services'}"
          f"{', exact disparity' if args.exact else ''}"
          f"{f', texture {args.texture}' if args.texture != 'default' else ''}"
          f"{f', odometry drift {args.odom_noise:g}' if args.odom_noise else ''}; success = "
          f"no collision and net displacement >= {args.min_displacement:g} m", file=out)
    for line in table(rows):
        print(line, file=out)
    if args.json:
        doc: dict[str, Any] = {
            "worlds": args.worlds, "seed": args.seed, "set": args.world_set,
            "obstacles": args.obstacles, "duration_s": args.duration, "fps": args.fps,
            "in_process": args.in_process, "exact": args.exact, "odom_noise": args.odom_noise,
            "texture": args.texture,
            "mode": base_params.mode, "configs": rows,
            "runs": {name: [r.to_json() for r in runs] for name, runs in results.items()}}
        print(json.dumps(doc), file=out, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
