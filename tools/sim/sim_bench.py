"""``stereonav sim-bench``: how often each configuration gets through the worlds of a set.

The same worlds (``--set``: random, dense, posts, corridor, doorway; common/sim/world.py;
seeds SEED .. SEED + N - 1) are driven by each configuration of the real services, in
lockstep unless ``--realtime``; one set of services per configuration serves all its
worlds (decide restarted between worlds for the footprint planner, which has memory).
``--in-process`` runs the services' logic in this process instead (no bus; in lockstep
the same paths, tested), with ``truth`` (the planner on the true map) and ``--exact``
(the renderer's exact disparity). ``--jobs N``: N worker processes, each with its own
services; the same rows as one.

Prints one line per run, then a Markdown table per configuration: collision-free and
success shares (success: no collision AND a net displacement of at least
``--min-displacement``, 3 m: a robot that sits unhurt does not succeed), mean net
displacement, smallest clearance (worst and mean), the monitor's interventions, stops,
missed frames, distance, |angle change|; ``--json`` prints settings, rows and every run's
summary as one JSON object on the last line of stdout, each run with the ``trace`` of its
path (tools/sim/failures.py: how far and when, standing or moving at the end, what was
nearest) and, when it failed, its ``kind`` (U-turn, turned back, held by the monitor, ...)
and its ``plot``.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from statistics import fmean
from typing import Any, TextIO

from stereonav.common.errors import UsageError
from stereonav.common.logic.decide import DecideParams
from stereonav.common.planning.follow import FollowParams
from stereonav.common.planning.footprint import FootprintParams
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
from stereonav.tools.sim import failures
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
    # the footprint planner as decide has it by default (today VFH+ mode, or the path
    # follower once that is the default), and each of its two modes whatever the default
    "footprint": Config(planner="footprint"),
    "footprint+monitor": Config(planner="footprint", monitor=True),
    "follow+monitor": Config(planner="footprint", monitor=True, follow=True),
    "vfh+monitor": Config(planner="footprint", monitor=True, follow=False),
}
#: the configurations through the services compared by default (today's table)
DEFAULT_SERVICES = "paper,paper+near,safer,safer+near"
#: the configurations in process: (planner, rules, near_m, monitor, follow); follow as
#: :attr:`Config.follow` (None: the footprint planner's default mode)
LOCAL_CONFIGS: dict[str, tuple[str, str, float | None, bool, bool | None]] = {
    "paper": ("paper", "paper", None, False, None),
    "paper+monitor": ("paper", "paper", None, True, None),
    "sides": ("paper", "sides", 1.5, False, None),
    "footprint": ("footprint", "paper", None, False, None),
    "footprint+monitor": ("footprint", "paper", None, True, None),
    "follow+monitor": ("footprint", "paper", None, True, True),
    "vfh+monitor": ("footprint", "paper", None, True, False),
    "truth": ("truth", "paper", None, False, None),
}
DEFAULT_LOCAL = "paper,paper+monitor,sides,footprint,footprint+monitor,truth"


def footprint_params(follow: bool | None) -> FootprintParams | None:
    """The planner parameters decide starts with for ``Config.follow`` (None: its
    defaults), as ``decide --planner footprint`` builds them."""
    if follow is None:
        return None
    return FootprintParams(follow=FollowParams() if follow else None)


#: at most this many worker processes (each with its own services through the bus)
MAX_JOBS = 64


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
    parser.add_argument("--frame-timeout", type=float, default=5.0, metavar="S",
                        help="lockstep: wall seconds to wait for a decision before the frame "
                             "counts as missed (default %(default)g; more on a loaded machine)")
    parser.add_argument("--plots", metavar="DIR",
                        help="write the top-down PNG of every run that did not succeed to "
                             "DIR/CONFIG-SET-SEED[-exact][-odomF][-untextured].png")
    parser.add_argument("--min-displacement", type=float, default=3.0, metavar="M",
                        help="success needs a net displacement of M metres (default 3)")
    parser.add_argument("--robot", default="sim", metavar="ID",
                        help="robot id on the bus (default %(default)s)")
    parser.add_argument("--json", action="store_true",
                        help="print every result as one JSON object (last line)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="run N worlds at a time, each worker process with its own "
                             "services (router on a free loopback port, disparity, decide) "
                             "or in process; lockstep results are those of --jobs 1 "
                             "(default 1)")
    parser.add_argument("--log-dir", metavar="DIR", help="keep the services' logs in DIR")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def succeeded(r: Summary, min_displacement_m: float = 3.0) -> bool:
    """No collision and at least ``min_displacement_m`` from the start."""
    return not r.collided and r.displacement_m >= min_displacement_m


def aggregate(runs: list[Summary], min_displacement_m: float = 3.0) -> dict[str, float]:
    n = len(runs)
    free = sum(not r.collided for r in runs)
    wins = sum(succeeded(r, min_displacement_m) for r in runs)
    return {
        "runs": n,
        "collision_free": free,
        "collision_free_pct": 100.0 * free / n,
        "successes": wins,
        "success_pct": 100.0 * wins / n,
        "mean_displacement_m": fmean(r.displacement_m for r in runs),
        "mean_distance_m": fmean(r.distance_m for r in runs),
        "mean_min_clearance_m": fmean(max(r.min_clearance_m, 0.0) for r in runs),
        "worst_min_clearance_m": min(max(r.min_clearance_m, 0.0) for r in runs),
        "monitor_stops_per_run": fmean(r.monitor_stops for r in runs),
        "monitor_slows_per_run": fmean(r.monitor_slows for r in runs),
        "monitor_no_scan_per_run": fmean(r.monitor_no_scan for r in runs),
        "stops_per_run": fmean(r.stops for r in runs),
        "backward_frames_per_run": fmean(r.backward_frames for r in runs),
        "mean_abs_angle_change_deg": fmean(r.mean_abs_angle_change_deg for r in runs),
        "missed_frames": sum(r.missed_frames for r in runs),
        "collisions_with_walls": sum(r.collision_with == "wall" for r in runs),
    }


def table(rows: dict[str, dict[str, float]]) -> list[str]:
    """The Markdown table: per configuration what a robot person asks first (contact,
    success, how far, how close, how often the monitor stepped in), then the rest."""
    lines = ["| configuration | collision-free | success | mean net displacement | "
             "min clearance: worst, mean | monitor stops / slows per run | stops / run | "
             "missed frames | mean distance | mean abs angle change |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for name, a in rows.items():
        n = a["runs"]
        lines.append(f"| {name} | {a['collision_free_pct']:.0f} % ({a['collision_free']:.0f} "
                     f"of {n:.0f}) | {a['success_pct']:.0f} % ({a['successes']:.0f} of "
                     f"{n:.0f}) | {a['mean_displacement_m']:.2f} m | "
                     f"{a['worst_min_clearance_m']:.3f} m, {a['mean_min_clearance_m']:.3f} m | "
                     f"{a['monitor_stops_per_run']:.1f} / {a['monitor_slows_per_run']:.1f} | "
                     f"{a['stops_per_run']:.2f} | {a['missed_frames']:.0f} | "
                     f"{a['mean_distance_m']:.2f} m | "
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


#: what a run gives: its summary, and its trace (+ kind and plot when it failed)
Outcome = tuple[Summary, dict[str, Any]]


@dataclass(frozen=True)
class Bench:
    """What every run of one sim-bench shares; picklable, so each ``--jobs`` worker
    process gets a copy and runs any (configuration, world) of it on its own."""

    in_process: bool
    exact: bool
    world_set: str
    seed: int
    obstacles: int
    params: SimParams
    plots: str | None
    tag: str
    min_displacement: float
    robot: str
    log_dir: str
    verbose: int = 0
    texture: str = "default"

    def world(self, i: int) -> World:
        if self.world_set == "random":
            world = random_world(self.seed + i, self.obstacles)
        else:
            world = world_of_set(self.world_set, self.seed + i)
        return world if self.texture == "default" else replace(world, texture=self.texture)


class Runner:
    """Runs (configuration, world index) tasks of a :class:`Bench` in this process. Through
    the services it keeps one set (a router on a free loopback port, disparity, decide)
    per configuration up across worlds, restarting decide between worlds for a planner
    with memory (footprint), so no world inherits the last one's map or heading."""

    def __init__(self, bench: Bench, stop: threading.Event, log_name: str = "") -> None:
        self.bench = bench
        self.stop = stop
        self.log_name = log_name
        self._rig: ServiceRig | None = None
        self._rig_config = ""
        self._base = 0
        self._runs_on_rig = 0

    def _rig_for(self, name: str) -> ServiceRig:
        if self._rig is not None and self._rig_config == name:
            return self._rig
        self.close()
        log_dir = Path(self.bench.log_dir) / name
        if self.log_name:
            log_dir = log_dir / self.log_name
        log_dir.mkdir(parents=True, exist_ok=True)
        self._rig = _start(ServiceRig(self.bench.robot, CONFIGS[name], log_dir, stop=self.stop,
                                      lockstep=self.bench.params.mode == "lockstep"))
        self._rig_config, self._base, self._runs_on_rig = name, 0, 0
        return self._rig

    def run(self, name: str, i: int) -> Outcome:
        b = self.bench
        world = b.world(i)
        if b.in_process:
            planner, rules, near_m, monitor, follow = LOCAL_CONFIGS[name]
            params = replace(b.params, monitor=MonitorParams() if monitor else None)
            local = LocalPlanner(world, planner, fps=b.params.fps, exact=b.exact,
                                 planner_params=footprint_params(follow),
                                 decide_params=DecideParams(rules=rules, near_m=near_m))
            result = run(world, InProcessLink(local, odom=True), params,
                         should_stop=self.stop.is_set)
        else:
            config = CONFIGS[name]
            params = replace(b.params, monitor=MonitorParams() if config.monitor else None)
            rig = self._rig_for(name)
            if config.planner == "footprint" and self._runs_on_rig:
                rig.fresh_decide()
            result = run_world(rig, world, params, base_seq=self._base)
            rig.check_children()
            self._base += result.summary.frames
            self._runs_on_rig += 1
        s = result.summary
        radius = world.robot.radius
        t = failures.trace([(x, y) for x, y, _ in result.path],
                           1.0 / b.params.velocity.rate_hz,
                           clearance=lambda x, y: world.clearance(x, y, radius),
                           end_yaw_deg=s.end_pose["yaw_deg"])
        extra: dict[str, Any] = {"trace": t}
        if not succeeded(s, b.min_displacement):
            extra["kind"] = failures.kind(
                collided=s.collided, net_m=s.displacement_m, driven_m=s.distance_m,
                peak_net_m=t["peak_net_m"], still_s=t["still_s"],
                monitor_stops=s.monitor_stops)
            caption = (f"{b.seed + i}: {extra['kind']}; net {s.displacement_m:.2f} m (peak "
                       f"{t['peak_net_m']:.2f} m at {t['peak_t_s']:.1f} s), driven "
                       f"{s.distance_m:.2f} m, still {t['still_s']:.1f} s at the end, monitor "
                       f"stopped / slowed {s.monitor_stops} / {s.monitor_slows}")
            extra["plot"] = self._picture(name, i, world, result, caption)
        return s, extra

    def _picture(self, name: str, i: int, world: World, result: RunResult,
                 caption: str) -> str | None:
        """The failed run's top-down PNG (its kind and numbers written under it); its file
        name."""
        b = self.bench
        if b.plots is None:
            return None
        import cv2
        import numpy as np

        folder = Path(b.plots)
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / failures.plot_name(name, b.world_set, b.seed + i, b.tag)
        image = plot_run(world, result)
        strip = np.full((28, image.shape[1], 3), 255, np.uint8)
        cv2.putText(strip, caption, (8, 19), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 200), 1,
                    cv2.LINE_AA)
        if not cv2.imwrite(str(path), np.vstack([image, strip])):
            raise SimError(f"cannot write {path}")
        return path.name

    def close(self) -> None:
        if self._rig is not None:
            self._rig.close()
            self._rig = None


#: the Runner of a --jobs worker process
_WORKER: Runner | None = None


def _worker_start(bench: Bench) -> None:
    """A --jobs worker: the parent handles Ctrl-C (it ends the pool); its own services
    are stopped when it exits, or die with it (their parent-death signal)."""
    import multiprocessing
    import multiprocessing.util

    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    setup_logging(bench.verbose, default=logging.WARNING)
    name = multiprocessing.current_process().name
    _WORKER = Runner(bench, threading.Event(), log_name=name)
    multiprocessing.util.Finalize(None, _WORKER.close, exitpriority=10)


def _worker_run(task: tuple[str, int]) -> Outcome:
    assert _WORKER is not None
    return _WORKER.run(*task)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose, default=logging.WARNING)
    return run_main("sim-bench", lambda: _main(args, sys.stdout))


def _main(args: argparse.Namespace, out: TextIO) -> int:
    if not 1 <= args.worlds <= 10000:
        raise UsageError(f"--worlds must be 1..10000, got {args.worlds}")
    if not 1 <= args.jobs <= MAX_JOBS:
        raise UsageError(f"--jobs must be 1..{MAX_JOBS}, got {args.jobs}")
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
                            frame_timeout_s=args.frame_timeout,
                            odom_noise_m=args.odom_noise, odom_noise_rad=args.odom_noise)
    stop = install_stop_handlers()
    tag = ("-exact" if args.exact else "") + (f"-odom{args.odom_noise:g}"
                                              if args.odom_noise else "") \
        + ("-untextured" if args.texture == "none" else "")
    results: dict[str, list[Summary]] = {name: [] for name in names}
    extras: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    tasks = [(name, i) for name in names for i in range(args.worlds)]
    wall0 = time.monotonic()

    def report(name: str, i: int, outcome: Outcome) -> None:
        s, extra = outcome
        results[name].append(s)
        extras[name].append(extra)
        print(f"{name:<17} world {args.seed + i:>4}: "
              f"{'COLLIDED ' + str(s.collision_with) if s.collided else 'ok':<24}"
              f" net {s.displacement_m:5.2f} m  {s.distance_m:5.2f} m  clearance "
              f"{s.min_clearance_m:6.3f} m  stops {s.stops}"
              + (f"  monitor {s.monitor_stops}/{s.monitor_slows}"
                 if s.monitor_stops or s.monitor_slows else "")
              + (f"  [{extra['kind']}]" if "kind" in extra else ""), file=out, flush=True)

    with tempfile.TemporaryDirectory(prefix="stereonav-sim-bench-") as tmp:
        bench = Bench(in_process=args.in_process, exact=args.exact, world_set=args.world_set,
                      seed=args.seed, obstacles=args.obstacles, params=base_params,
                      plots=args.plots, tag=tag, min_displacement=args.min_displacement,
                      robot=args.robot, log_dir=args.log_dir or tmp, verbose=args.verbose,
                      texture=args.texture)
        failure = None
        if args.jobs == 1:
            runner = Runner(bench, stop)
            try:
                for name, i in tasks:
                    outcome = None if stop.is_set() else runner.run(name, i)
                    if outcome is None or stop.is_set():     # a run cut short: not counted
                        break
                    report(name, i, outcome)
            except SimError as exc:    # the services failed: keep what was measured
                failure = exc
            finally:
                runner.close()
        else:
            import multiprocessing

            # spawn: a fresh interpreter per worker (no forked Zenoh or numba threads)
            ctx = multiprocessing.get_context("spawn")
            with ctx.Pool(min(args.jobs, len(tasks)), initializer=_worker_start,
                          initargs=(bench,)) as pool:
                answers = pool.imap(_worker_run, tasks, chunksize=1)
                for name, i in tasks:
                    got: Outcome | None = None
                    while got is None and not stop.is_set() and failure is None:
                        try:
                            got = answers.next(timeout=0.5)
                        except multiprocessing.TimeoutError:
                            continue
                        except SimError as exc:
                            failure = exc
                    if got is None:
                        pool.terminate()
                        break
                    report(name, i, got)
                else:
                    pool.close()
                    pool.join()
    wall = time.monotonic() - wall0
    done = sum(len(runs) for runs in results.values())
    stopped = done < len(tasks)
    if failure is not None:
        print(f"stereonav sim-bench: {failure} (stopped after {done} of {len(tasks)} runs)",
              file=sys.stderr, flush=True)
        if not done:
            raise failure
    if not done:
        return 130
    # interrupted: the table of the runs that finished (those cut short are not counted)
    results = {name: runs for name, runs in results.items() if runs}
    rows = {name: aggregate(runs, args.min_displacement) for name, runs in results.items()}
    what = (f"{args.obstacles} obstacles" if args.world_set == "random" else "")
    print(f"\n{'STOPPED: ' if stopped else ''}{args.worlds} {args.world_set} worlds "
          f"(seeds {args.seed}.."
          f"{args.seed + args.worlds - 1}{', ' + what if what else ''}), {args.duration:g} s "
          f"each at {args.fps:g} fps, {base_params.mode}"
          f"{', in process' if args.in_process else ', through the services'}"
          f"{', exact disparity' if args.exact else ''}"
          f"{f', texture {args.texture}' if args.texture != 'default' else ''}"
          f"{f', odometry drift {args.odom_noise:g}' if args.odom_noise else ''}; success = "
          f"no collision and net displacement >= {args.min_displacement:g} m; "
          f"{done} of {len(tasks)} runs in {wall:.0f} s wall, {args.jobs} job(s)", file=out)
    for line in table(rows):
        print(line, file=out)
    if args.json:
        doc: dict[str, Any] = {
            "worlds": args.worlds, "seed": args.seed, "set": args.world_set,
            "obstacles": args.obstacles, "duration_s": args.duration, "fps": args.fps,
            "in_process": args.in_process, "exact": args.exact, "odom_noise": args.odom_noise,
            "texture": args.texture,
            "mode": base_params.mode, "jobs": args.jobs, "wall_s": round(wall, 1),
            "min_displacement_m": args.min_displacement, "configs": rows,
            "stopped": stopped,
            "runs": {name: [{"seed": args.seed + i, **r.to_json(), **extras[name][i]}
                            for i, r in enumerate(runs)]
                     for name, runs in results.items()}}
        print(json.dumps(doc), file=out, flush=True)
    return 1 if failure is not None else 130 if stopped else 0


if __name__ == "__main__":
    sys.exit(main())
