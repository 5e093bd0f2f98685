"""``stereonav sim-table``: the issue's whole benchmark table in one command.

Runs every row of the table (docs/planner.md section 4, "The table at scale") as its own
``stereonav sim-bench`` process on the same seeds, one row after the other, and writes into
``--out DIR``:

- ``ROW.log``: that sim-bench's output (one line per run, its table, its JSON last line);
- ``ROW.json``: the sim-bench JSON of the row (settings, the row's numbers, every run),
  with ``table_row``: when it ran (UTC), its wall time and the one-minute load average
  sampled while it ran;
- ``plots/ROW/``: the top-down picture of every run that did not succeed (``--plots``);
- ``table.md``: the docs' table (one Markdown row per row run), the issue's targets
  (met / not met / not run), and every failed run listed for reading;
- ``table.json``: all of it, with the commit measured.

A row whose ``ROW.json`` is already there (same seeds, finished) is not run again unless
``--force``: an interrupted table goes on where it stopped, and ``--report`` only rewrites
``table.md`` / ``table.json`` from what is there. Lockstep rows repeat bit for bit on any
machine; the realtime rows depend on the load, so they run first by default.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from statistics import fmean
from typing import Any

from stereonav.common.errors import UsageError
from stereonav.common.runtime.process import run_main, setup_logging
from stereonav.tools.sim.failures import KINDS, kind_of_run, plot_name
from stereonav.tools.sim.sim import follower_default


@dataclass(frozen=True)
class Row:
    """One row of the table: one sim-bench configuration on one world set."""

    key: str                    # file stem and --rows name
    config: str                 # sim-bench --configs
    label: str                  # the table's first column
    world_set: str = "random"
    realtime: bool = False
    odom_noise: float = 0.0
    texture: str = "default"
    in_process: bool = False
    exact: bool = False

    def how(self) -> str:
        if self.config == "truth":
            return "true map, in process"
        return ("exact disparity" if self.exact else "stereo") + \
            (", in process" if self.in_process else ", services") + \
            (", **realtime**" if self.realtime else ", lockstep")

    def argv(self, seed: int, worlds: int, jobs: int, plots: Path,
             duration_s: float = 20.0) -> list[str]:
        args = ["--configs", self.config, "--set", self.world_set, "--seed", str(seed),
                "--worlds", str(worlds), "--duration", f"{duration_s:g}", "--fps", "5",
                "--jobs", str(jobs), "--plots", str(plots), "--json"]
        if self.realtime:
            args.append("--realtime")
        elif not self.in_process:
            # lockstep: a frame missed because the machine was slow would change the path
            args += ["--frame-timeout", f"{LOCKSTEP_FRAME_TIMEOUT_S:g}"]
        if self.odom_noise:
            args += ["--odom-noise", f"{self.odom_noise:g}"]
        if self.texture != "default":
            args += ["--texture", self.texture]
        if self.in_process:
            args.append("--in-process")
        if self.exact:
            args.append("--exact")
        return args


#: lockstep rows wait this long (wall s) for each decision: longer than sim-bench's 5 s,
#: so a loaded machine slows the row down instead of changing its paths
LOCKSTEP_FRAME_TIMEOUT_S = 30.0


def table_rows(follower: bool) -> tuple[Row, ...]:
    """Every row, in the default order, for a footprint planner whose default mode is the
    path follower (``follower``) or VFH+ steering: the rows of the issue's targets
    (TARGETS) run the default (``footprint+monitor``), the realtime row at their head (the
    only one whose result depends on the load: it should have the machine to itself,
    before anything else has run); then the upper bounds (the planner on the true map);
    then the extras: the other mode on every set (``vfh-*`` or ``follow-*``) and its drift
    row, posts, no monitor, the paper's rules, untextured, the other mode in real time,
    realtime on doorway and the other sets' upper bounds last (a table cut short by the
    clock loses only those)."""
    fm = f"footprint + monitor ({'path follower' if follower else 'VFH+ mode'}, the default)"
    other, config = ("vfh", "vfh+monitor") if follower else ("follow", "follow+monitor")
    om = ("footprint + monitor, VFH+ mode (`decide --no-follow`)" if follower
          else "footprint + monitor, path follower (`decide --follow`)")
    return (
        Row("realtime", "footprint+monitor", fm, realtime=True),
        Row("random", "footprint+monitor", f"**{fm}**"),
        Row("dense", "footprint+monitor", fm, world_set="dense"),
        Row("corridor", "footprint+monitor", fm, world_set="corridor"),
        Row("doorway", "footprint+monitor", fm, world_set="doorway"),
        Row("drift", "footprint+monitor", f"{fm}, odometry drift 2 %/m and 2 %/rad",
            odom_noise=0.02),
        Row("paper-monitor", "paper+monitor", "paper + monitor"),
        # the planner given the true map: its path does not depend on the disparity (it
        # only fills the decision's window shares), so the exact disparity is used
        Row("truth", "truth", "truth (planner on the true map: upper bound)",
            in_process=True, exact=True),
        Row("truth-dense", "truth", "truth (upper bound)", world_set="dense",
            in_process=True, exact=True),
        # the footprint planner's other mode, beside the default on every set
        Row(f"{other}-random", config, om),
        Row(f"{other}-dense", config, om, world_set="dense"),
        Row(f"{other}-corridor", config, om, world_set="corridor"),
        Row(f"{other}-doorway", config, om, world_set="doorway"),
        Row(f"{other}-drift", config, f"{om}, odometry drift 2 %/m and 2 %/rad",
            odom_noise=0.02),
        Row("posts", "footprint+monitor", fm, world_set="posts"),
        Row("footprint", "footprint", "footprint (no monitor)"),
        Row("paper", "paper", "paper"),
        Row("untextured", "footprint+monitor", f"{fm}, `--texture none`", texture="none"),
        Row(f"{other}-realtime", config, om, realtime=True),
        Row("realtime-doorway", "footprint+monitor", fm, world_set="doorway", realtime=True),
        Row("truth-corridor", "truth", "truth (upper bound)", world_set="corridor",
            in_process=True, exact=True),
        Row("truth-doorway", "truth", "truth (upper bound)", world_set="doorway",
            in_process=True, exact=True),
        Row("truth-posts", "truth", "truth (upper bound)", world_set="posts",
            in_process=True, exact=True),
    )


#: whether the rows' default planner is the path follower (decide's default)
FOLLOWER_DEFAULT = follower_default()
ROWS: tuple[Row, ...] = table_rows(FOLLOWER_DEFAULT)
BY_KEY = {row.key: row for row in ROWS}


@dataclass(frozen=True)
class Target:
    """One of the issue's targets: a share of one row at least ``min_pct``."""

    text: str
    row: str
    measure: str                # "collision_free" or "success"
    min_pct: float


#: issue 19, item 6 (the footprint planner scored with the monitor, as shipped; the rows
#: without it are listed too when run)
TARGETS: tuple[Target, ...] = (
    Target("footprint + monitor, random: 100 % collision-free (lockstep)", "random",
           "collision_free", 100.0),
    Target("the same: >= 95 % success (lockstep)", "random", "success", 95.0),
    Target("the same `--realtime`: >= 90 % success", "realtime", "success", 90.0),
    Target("dense: 100 % collision-free", "dense", "collision_free", 100.0),
    Target("dense: >= 80 % success", "dense", "success", 80.0),
    Target("corridor: >= 90 % success", "corridor", "success", 90.0),
    Target("doorway: >= 90 % success", "doorway", "success", 90.0),
    Target("odometry drift 2 %: >= 90 % success", "drift", "success", 90.0),
    Target("paper + monitor: 100 % collision-free", "paper-monitor", "collision_free", 100.0),
    Target("footprint without the monitor, random: 100 % collision-free", "footprint",
           "collision_free", 100.0),
    Target("footprint without the monitor, random: >= 95 % success", "footprint", "success",
           95.0),
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav sim-table",
        description="Run every row of the benchmark table (one sim-bench per row, the same "
                    "seeds) and write the Markdown rows, the targets and the JSON.")
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="where the rows' logs, JSON, plots and table.md go")
    parser.add_argument("--seed", type=int, default=600,
                        help="seed of the first world (default %(default)s)")
    parser.add_argument("--worlds", type=int, default=50, metavar="N",
                        help="worlds per row (default %(default)s)")
    parser.add_argument("--duration", type=float, default=20.0, metavar="S",
                        help="simulated seconds per run (default %(default)g: the issue's "
                             "score; other values for a quick look)")
    parser.add_argument("--jobs", type=int, default=2, metavar="N",
                        help="sim-bench --jobs of the lockstep rows (their results do not "
                             "depend on it; default %(default)s)")
    parser.add_argument("--realtime-jobs", type=int, default=None, metavar="N",
                        help="sim-bench --jobs of the realtime rows, whose runs share the "
                             "CPU (default: --jobs)")
    parser.add_argument("--rows", metavar="A,B",
                        help=f"rows to run, in this order (default: all: "
                             f"{', '.join(BY_KEY)})")
    parser.add_argument("--force", action="store_true",
                        help="run rows again even if their JSON is there")
    parser.add_argument("--report", action="store_true",
                        help="run nothing: write table.md / table.json from the rows there")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the sim-bench command of each row and exit")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    setup_logging(args.verbose)
    return run_main("sim-table", lambda: _main(args))


def _rows(spec: str | None) -> list[Row]:
    if spec is None:
        return list(ROWS)
    keys = [k.strip() for k in spec.split(",") if k.strip()]
    unknown = [k for k in keys if k not in BY_KEY]
    if unknown or not keys:
        raise UsageError(f"--rows: unknown {', '.join(unknown) or '(none given)'}; "
                         f"choose from {', '.join(BY_KEY)}")
    return [BY_KEY[k] for k in keys]


def _command(row: Row, args: argparse.Namespace, out: Path) -> list[str]:
    return [sys.executable, "-m", "stereonav.tools.cli", "sim-bench",
            *row.argv(args.seed, args.worlds, _jobs(row, args), out / "plots" / row.key,
                      args.duration)]


def _jobs(row: Row, args: argparse.Namespace) -> int:
    if row.realtime and args.realtime_jobs is not None:
        return int(args.realtime_jobs)
    return int(args.jobs)


def _main(args: argparse.Namespace) -> int:
    if not 1 <= args.worlds <= 10000:
        raise UsageError(f"--worlds must be 1..10000, got {args.worlds}")
    rows = _rows(args.rows)
    out = Path(args.out)
    if args.dry_run:
        for row in rows:
            print(f"{row.key}: stereonav {' '.join(_command(row, args, out)[3:])}")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    rc = 0
    if not args.report:
        for row in rows:
            if not args.force and _finished(out / f"{row.key}.json", args):
                print(f"{row.key}: already measured ({out / (row.key + '.json')})", flush=True)
                continue
            rc = _run_row(row, args, out)
            if rc == 130:
                break
            write_report(out, args.seed, args.worlds)   # after each row: partial tables too
    write_report(out, args.seed, args.worlds)
    print(f"table: {out / 'table.md'}", flush=True)
    return rc


def _finished(path: Path, args: argparse.Namespace) -> bool:
    doc = _load(path)
    return (doc is not None and not doc.get("stopped") and doc.get("seed") == args.seed
            and doc.get("worlds") == args.worlds and doc.get("duration_s") == args.duration)


def _load(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and "configs" in doc else None


class _LoadSampler:
    """The one-minute load average every ``period_s`` while a row runs."""

    def __init__(self, period_s: float = 10.0) -> None:
        self.samples: list[float] = [os.getloadavg()[0]]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, args=(period_s,), daemon=True)
        self._thread.start()

    def _loop(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            self.samples.append(os.getloadavg()[0])

    def close(self) -> dict[str, float]:
        self._stop.set()
        self._thread.join()
        self.samples.append(os.getloadavg()[0])
        return {"min": min(self.samples), "mean": round(fmean(self.samples), 2),
                "max": max(self.samples)}


def _now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S")


def _run_row(row: Row, args: argparse.Namespace, out: Path) -> int:
    """One sim-bench; its JSON (last stdout line) saved with when and under what load."""
    cmd = _command(row, args, out)
    print(f"{row.key}: stereonav {' '.join(cmd[3:])}", flush=True)
    started, t0, load = _now(), time.monotonic(), _LoadSampler()
    log_path = out / f"{row.key}.log"
    with log_path.open("w") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True)
        assert proc.stdout is not None
        last = ""
        try:
            for line in proc.stdout:
                log.write(line)
                log.flush()
                if line.startswith("{"):
                    last = line
                elif line.strip():
                    print(f"  {row.key}: {line.rstrip()}", flush=True)
            rc = proc.wait()
        except KeyboardInterrupt:      # the child got the Ctrl-C too: its partial table
            rc = proc.wait()
            last = last or _last_json(log_path)
            rc = 130
    info = {"key": row.key, "started_utc": started, "ended_utc": _now(),
            "wall_s": round(time.monotonic() - t0, 1), "load_1min": load.close(),
            "returncode": rc, "command": " ".join(["stereonav", *cmd[3:]])}
    try:
        doc = json.loads(last)
    except ValueError:
        print(f"{row.key}: sim-bench gave no result (exit {rc}); see {log_path}",
              file=sys.stderr, flush=True)
        return rc or 1
    doc["table_row"] = info
    (out / f"{row.key}.json").write_text(json.dumps(doc))
    return rc


def _last_json(path: Path) -> str:
    lines = [ln for ln in path.read_text().splitlines() if ln.startswith("{")]
    return lines[-1] if lines else ""


def markdown_row(row: Row, doc: dict[str, Any]) -> str:
    """The docs' table row of one sim-bench result."""
    a = doc["configs"][row.config]
    runs = doc["runs"][row.config]
    n = int(a["runs"])
    seeds = f"{doc['seed']}-{doc['seed'] + doc['worlds'] - 1}"
    wall = fmean(r["wall_s"] for r in runs) if runs else 0.0
    stopped = f" (stopped: {n} of {doc['worlds']})" if doc.get("stopped") else ""
    return (f"| {row.label} | {row.how()} | {doc['set']} {seeds}{stopped} | {n} | "
            f"{a['collision_free_pct']:.0f} % ({a['collision_free']:.0f} of {n}) | "
            f"{a['success_pct']:.0f} % ({a['successes']:.0f} of {n}) | "
            f"{a['mean_displacement_m']:.2f} m | "
            f"{a['worst_min_clearance_m']:.3f} m, {a['mean_min_clearance_m']:.3f} m | "
            f"{a['monitor_stops_per_run']:.1f} / {a['monitor_slows_per_run']:.1f} | "
            f"{a['missed_frames']:.0f} | {wall:.0f} s |")


HEADER = ("| configuration | how | set, seeds | runs | collision-free | success | mean net | "
          "min clearance: worst, mean | monitor stops / slows per run | missed frames | "
          "wall per run |\n|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")


def target_line(target: Target, docs: dict[str, dict[str, Any]]) -> str | None:
    """``| target | measured | met |``; None for an optional row not run."""
    doc = docs.get(target.row)
    if doc is None:
        return (None if target.row == "footprint"
                else f"| {target.text} | not run | not measured |")
    row = BY_KEY[target.row]
    a = doc["configs"][row.config]
    count = a["collision_free" if target.measure == "collision_free" else "successes"]
    pct = a[f"{target.measure}_pct"]
    met = pct >= target.min_pct
    partial = " (stopped early)" if doc.get("stopped") else ""
    return (f"| {target.text} | {pct:.0f} % ({count:.0f} of {a['runs']:.0f}){partial} | "
            f"{'yes' if met else '**no**'} |")


def failures(row: Row, doc: dict[str, Any], min_displacement: float) -> list[str]:
    """One line per run that did not succeed, with its kind (tools/sim/failures.py) and
    what to read its plot (``plots/ROW/FILE``) for."""
    lines = []
    for r in doc["runs"][row.config]:
        if not r["collided"] and r["displacement_m"] >= min_displacement:
            continue
        what = (f"COLLIDED with {r['collision_with']} at {r['collision_time_s']:.1f} s"
                if r["collided"] else "unhurt")
        found = r.get("kind") or kind_of_run(r)
        t = r.get("trace") or {}
        peak = (f" (peak {t['peak_net_m']:.2f} m at {t['peak_t_s']:.1f} s)"
                if "peak_net_m" in t else "")
        closest = t.get("closest")
        near = (f" ({closest['name']} at {closest['t_s']:.1f} s)" if closest else "")
        line = (f"- {r['seed']}{f' [{found}]' if found else ''}: {what}; net "
                f"{r['displacement_m']:.2f} m{peak}, driven {r['distance_m']:.2f} m, min "
                f"clearance {r['min_clearance_m']:.3f} m{near}, monitor stopped / slowed "
                f"{r['monitor_stops']} / {r['monitor_slows']}, missed frames "
                f"{r['missed_frames']}")
        if "end" in t:
            end = t["end"]
            facing = f" facing {end[2]:.0f} deg" if len(end) > 2 else ""
            nearest = (f", {t['end_clearance_m']:.2f} m from {t['end_nearest']}"
                       if "end_nearest" in t else "")
            line += (f"; ends at ({end[0]:.2f}, {end[1]:.2f}){facing}{nearest}, "
                     f"{t['moved_last_m']:.2f} m in the last 2 s, still {t['still_s']:.1f} s")
        plot = r.get("plot") or plot_name(row.config, doc["set"], int(r["seed"]), _tag(doc))
        lines.append(f"{line}; plot {row.key}/{plot}")
    return lines


def kinds_line(row: Row, doc: dict[str, Any], min_displacement: float) -> str | None:
    """``kinds: 3 U-turn, 2 stood, ...`` of a row's failed runs (most first); None when
    none failed or the runs carry no trace."""
    counts: dict[str, int] = {}
    for r in doc["runs"][row.config]:
        if not r["collided"] and r["displacement_m"] >= min_displacement:
            continue
        found = r.get("kind") or kind_of_run(r)
        if found is None:
            return None
        counts[found] = counts.get(found, 0) + 1
    if not counts:
        return None
    order = list(KINDS)
    ranked = sorted(counts.items(), key=lambda kv: (-kv[1], order.index(kv[0])))
    return "kinds: " + ", ".join(f"{n} {k}" for k, n in ranked)


def _tag(doc: dict[str, Any]) -> str:
    """sim-bench's plot-name suffix of a row's settings."""
    return (("-exact" if doc.get("exact") else "")
            + (f"-odom{doc['odom_noise']:g}" if doc.get("odom_noise") else "")
            + ("-untextured" if doc.get("texture") == "none" else ""))


def _commit() -> str | None:
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no"], check=True, capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + (" (with uncommitted changes)" if dirty else "")


def write_report(out: Path, seed: int, worlds: int) -> dict[str, Any]:
    """table.md and table.json from the rows' JSON files in ``out`` (in the table's order)."""
    docs = {row.key: doc for row in ROWS
            if (doc := _load(out / f"{row.key}.json")) is not None
            and doc.get("seed") == seed and doc.get("worlds") == worlds}
    infos = [docs[k].get("table_row", {}) for k in docs]
    starts = [i["started_utc"] for i in infos if "started_utc" in i]
    ends = [i["ended_utc"] for i in infos if "ended_utc" in i]
    commit = _commit()
    durations = sorted({f"{d.get('duration_s', 0):g}" for d in docs.values()})
    lines = [f"Seeds {seed}-{seed + worlds - 1}, {worlds} worlds per row, "
             f"{'/'.join(durations) or '?'} s per run at 5 fps; "
             f"commit {commit or 'unknown'}; rows run "
             f"{min(starts) if starts else '?'} to {max(ends) if ends else '?'} UTC; the "
             f"footprint planner's default mode: "
             f"{'the path follower' if FOLLOWER_DEFAULT else 'VFH+ steering'}.", "",
             HEADER]
    lines += [markdown_row(BY_KEY[k], d) for k, d in docs.items()]
    lines += ["", "| row | ran (UTC) | wall | load average (1 min): min, mean, max | jobs |",
              "|---|---|---:|---:|---:|"]
    for k, d in docs.items():
        i = d.get("table_row", {})
        ld = i.get("load_1min", {})
        lines.append(f"| {k} | {i.get('started_utc', '?')} - {i.get('ended_utc', '?')[11:]} "
                     f"| {i.get('wall_s', d.get('wall_s', 0)):.0f} s | "
                     f"{ld.get('min', 0):.1f}, {ld.get('mean', 0):.1f}, {ld.get('max', 0):.1f}"
                     f" | {d.get('jobs', '?')} |")
    lines += ["", "| target | measured | met |", "|---|---|---|"]
    lines += [t for target in TARGETS if (t := target_line(target, docs)) is not None]
    missing = [row.key for row in ROWS if row.key not in docs]
    if missing:
        lines += ["", f"Rows not run: {', '.join(missing)}."]
    lines += ["", "Failed runs, each with its kind (the first rule that holds, "
                  "tools/sim/failures.py), and its plot in plots/ (read it):", "",
              *[f"- {k}: {v}" for k, v in KINDS.items()]]
    for k, d in docs.items():
        row = BY_KEY[k]
        fails = failures(row, d, d.get("min_displacement_m", 3.0))
        a = d["configs"][row.config]
        label = row.label.replace("**", "")
        how = row.how().replace("**", "")
        tally = kinds_line(row, d, d.get("min_displacement_m", 3.0))
        lines += ["", f"**{label}, {d['set']} ({how}): {len(fails)} of {a['runs']:.0f} "
                      f"failed**{'; ' + tally if tally else ''}", *fails]
    (out / "table.md").write_text("\n".join(lines) + "\n")
    report = {"seed": seed, "worlds": worlds, "commit": commit, "missing": missing,
              "follower_default": FOLLOWER_DEFAULT,
              "rows": {k: {"row": BY_KEY[k].__dict__, **d} for k, d in docs.items()},
              "targets": [{"text": t.text, "row": t.row, "measure": t.measure,
                           "min_pct": t.min_pct,
                           "pct": (docs[t.row]["configs"][BY_KEY[t.row].config]
                                   [f"{t.measure}_pct"] if t.row in docs else None)}
                          for t in TARGETS]}
    (out / "table.json").write_text(json.dumps(report))
    return report


if __name__ == "__main__":
    sys.exit(main())
