"""stereonav sim-table: every row of the benchmark table from one command."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stereonav.tools.sim import sim_table


def test_an_unknown_row_is_exit_2(capsys, tmp_path: Path) -> None:
    assert sim_table.main(["--out", str(tmp_path), "--rows", "random,bogus"]) == 2
    assert "--rows: unknown bogus" in capsys.readouterr().err


def test_the_dry_run_lists_each_rows_sim_bench_realtime_first(capsys, tmp_path: Path) -> None:
    assert sim_table.main(["--out", str(tmp_path), "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split(":")[0] for ln in lines] == list(sim_table.BY_KEY)
    assert lines[0].startswith("realtime: stereonav sim-bench --configs footprint+monitor "
                               "--set random --seed 600 --worlds 50 --duration 20 --fps 5 "
                               "--jobs 2")
    assert lines[0].endswith(f"--plots {tmp_path}/plots/realtime --json --realtime")
    drift = next(ln for ln in lines if ln.startswith("drift:"))
    assert "--odom-noise 0.02" in drift and "--realtime" not in drift
    assert "--frame-timeout 30" in drift and "--frame-timeout" not in lines[0]
    truth = next(ln for ln in lines if ln.startswith("truth:"))
    assert "--in-process --exact" in truth and "--frame-timeout" not in truth
    assert not list(tmp_path.iterdir())         # a dry run writes nothing


def test_the_targets_rows_come_first_then_the_upper_bounds_all_on_the_same_seeds(
        capsys, tmp_path: Path) -> None:
    assert sim_table.main(["--out", str(tmp_path), "--dry-run", "--seed", "700"]) == 0
    lines = capsys.readouterr().out.splitlines()
    keys = [ln.split(":")[0] for ln in lines]
    targets = {t.row for t in sim_table.TARGETS} - {"footprint"}    # footprint: optional
    truths = [k for k in keys if k.startswith("truth")]
    assert keys[0] == "realtime"
    assert set(keys[:len(targets)]) == targets
    assert keys[len(targets):len(targets) + 2] == ["truth", "truth-dense"]
    assert keys[-4:] == ["realtime-doorway", *truths[2:]]
    assert all(" --seed 700 --worlds 50 --duration 20 --fps 5 " in ln for ln in lines)


@pytest.mark.parametrize("follower", [False, True])
def test_the_targets_run_the_default_planner_and_the_other_mode_is_an_extra(
        follower: bool) -> None:
    """Whichever mode is the footprint planner's default, the target rows run it
    (``footprint+monitor``, decide without a mode flag) and the other mode's rows, its
    drift row among them, come after the upper bounds, on every set."""
    rows = sim_table.table_rows(follower)
    keys = [r.key for r in rows]
    assert len(set(keys)) == len(keys)
    by_key = {r.key: r for r in rows}
    assert all(by_key[t.row].config in ("footprint+monitor", "paper+monitor", "footprint")
               for t in sim_table.TARGETS)
    other, config = ("vfh", "vfh+monitor") if follower else ("follow", "follow+monitor")
    extras = [r for r in rows if r.config == config]
    assert [r.key for r in extras] == [f"{other}-{k}" for k in (
        "random", "dense", "corridor", "doorway", "drift", "realtime")]
    assert {r.world_set for r in extras} == {"random", "dense", "corridor", "doorway"}
    assert by_key[f"{other}-drift"].odom_noise == 0.02
    assert by_key[f"{other}-realtime"].realtime
    assert keys.index(f"{other}-random") > keys.index("truth-dense")
    assert ("path follower" in by_key["random"].label) == follower
    assert "VFH+" in (by_key["random"] if not follower else extras[0]).label


def test_the_dry_run_gives_every_row_the_same_seeds_and_the_other_modes_config(
        capsys, tmp_path: Path) -> None:
    assert sim_table.main(["--out", str(tmp_path), "--dry-run", "--seed", "800"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(sim_table.ROWS)
    assert all(" --seed 800 --worlds 50 --duration 20 --fps 5 " in ln for ln in lines)
    other = "vfh" if sim_table.FOLLOWER_DEFAULT else "follow"
    drift = next(ln for ln in lines if ln.startswith(f"{other}-drift:"))
    assert f"--configs {other}+monitor " in drift and "--odom-noise 0.02" in drift


def test_the_realtime_rows_can_run_with_their_own_jobs(capsys, tmp_path: Path) -> None:
    assert sim_table.main(["--out", str(tmp_path), "--dry-run", "--jobs", "3",
                           "--realtime-jobs", "2", "--rows", "realtime,random"]) == 0
    realtime, random = capsys.readouterr().out.splitlines()
    assert "--jobs 2 " in realtime and "--jobs 3 " in random


def _run(seed: int, collided: bool, net: float) -> dict:  # type: ignore[type-arg]
    return {"seed": seed, "collided": collided, "collision_with": "obstacles[2]"
            if collided else None, "collision_time_s": 7.5 if collided else None,
            "displacement_m": net, "distance_m": net + 0.5, "min_clearance_m":
            0.0 if collided else 0.1, "monitor_stops": 3, "monitor_slows": 4,
            "missed_frames": 0, "wall_s": 6.0}


def _doc(config: str, world_set: str, runs: list[dict]) -> dict:  # type: ignore[type-arg]
    from stereonav.common.sim.run import Summary
    from stereonav.tools.sim.sim_bench import aggregate

    fields = {f: 0 for f in Summary.__dataclass_fields__}
    summaries = [Summary(**{**fields, "collided": r["collided"], "displacement_m":
                            r["displacement_m"], "distance_m": r["distance_m"],
                            "min_clearance_m": r["min_clearance_m"],
                            "monitor_stops": 3, "monitor_slows": 4}) for r in runs]
    return {"seed": 600, "worlds": len(runs), "set": world_set, "duration_s": 20.0,
            "jobs": 2, "stopped": False, "min_displacement_m": 3.0,
            "configs": {config: aggregate(summaries)}, "runs": {config: runs},
            "table_row": {"started_utc": "2026-12-20 03:21:00",
                          "ended_utc": "2026-12-20 03:30:00", "wall_s": 540.0,
                          "load_1min": {"min": 1.5, "mean": 2.1, "max": 2.8}}}


def test_the_report_scores_the_targets_and_lists_every_failed_run(tmp_path: Path) -> None:
    # random: 19 of 20 succeed (95 %, met); dense: one contact, 10 of 20 (not met)
    random = [_run(600 + i, False, 3.5 if i else 2.1) for i in range(20)]
    dense = [_run(600 + i, i == 4, 3.2 if i % 2 else 1.0) for i in range(20)]
    (tmp_path / "random.json").write_text(json.dumps(_doc("footprint+monitor", "random",
                                                          random)))
    (tmp_path / "dense.json").write_text(json.dumps(_doc("footprint+monitor", "dense", dense)))
    report = sim_table.write_report(tmp_path, 600, 20)
    text = (tmp_path / "table.md").read_text()
    fm = sim_table.BY_KEY["dense"].label        # footprint + monitor (its default mode)
    assert f"| **{fm}** | stereo, services, lockstep | random 600-619 | 20 | " \
           "100 % (20 of 20) | 95 % (19 of 20) | 3.43 m |" in text
    assert "| dense: 100 % collision-free | 95 % (19 of 20) | **no** |" in text
    assert "| dense: >= 80 % success | 50 % (10 of 20) | **no** |" in text
    assert "| the same: >= 95 % success (lockstep) | 95 % (19 of 20) | yes |" in text
    assert "| doorway: >= 90 % success | not run | not measured |" in text
    assert "footprint without the monitor" not in text      # optional row, not run
    assert "- 600: unhurt; net 2.10 m" in text
    assert "- 604: COLLIDED with obstacles[2] at 7.5 s; net 1.00 m" in text
    assert text.count("\n- 6") == 1 + 10
    assert f"**{fm}, dense (stereo, services, lockstep): 10 of 20 failed**" in text
    assert "| random | 2026-12-20 03:21:00 - 03:30:00 | 540 s | 1.5, 2.1, 2.8 | 2 |" in text
    assert "realtime" in report["missing"] and "random" not in report["missing"]
    saved = json.loads((tmp_path / "table.json").read_text())
    assert saved["rows"]["dense"]["configs"]["footprint+monitor"]["successes"] == 10


def test_the_report_gives_each_failure_its_kind_numbers_and_plot(tmp_path: Path) -> None:
    from stereonav.tools.sim import failures

    runs = [_run(600 + i, False, 3.5) for i in range(4)]
    # 601: the U-turn (4.05 m out at 13.5 s, back to 2.96 m); 602 an old run, no trace
    path = [(0.015 * k, 0.0) for k in range(271)] + \
        [(4.05 - 0.015 * k, 0.0) for k in range(1, 74)]
    path += [path[-1]] * (401 - len(path))
    trace = failures.trace(path, 0.05, end_yaw_deg=180.0,
                           clearance=lambda x, y: (abs(3.0 - y) - 0.25, None))
    runs[1] = {**_run(601, False, trace["net_m"]), "distance_m": trace["driven_m"],
               "trace": trace, "kind": "U-turn",
               "plot": "footprint+monitor-random-601.png"}
    runs[2] = _run(602, False, 2.5)
    (tmp_path / "random.json").write_text(json.dumps(_doc("footprint+monitor", "random",
                                                          runs)))
    sim_table.write_report(tmp_path, 600, 4)
    text = (tmp_path / "table.md").read_text()
    # a row with a run of an older sim-bench (no trace) gets no tally of kinds
    fm = sim_table.BY_KEY["dense"].label
    assert f"**{fm}, random (stereo, services, lockstep): 2 of 4 failed**\n" \
        in text
    line = next(ln for ln in text.splitlines() if ln.startswith("- 601"))
    assert line.startswith("- 601 [U-turn]: unhurt; net 2.96 m (peak 4.05 m at 13.5 s), "
                           "driven 5.14 m, min clearance 0.100 m (a wall at 0.0 s)")
    assert line.endswith("; ends at (2.96, 0.00) facing 180 deg, 2.75 m from a wall, "
                         "0.00 m in the last 2 s, still 3.0 s; "
                         "plot random/footprint+monitor-random-601.png")
    assert "- 602: unhurt; net 2.50 m" in text            # no trace: no kind
    assert "plot random/footprint+monitor-random-602.png" in text
    assert "- U-turn: got 2.5 m or more out, then came back 0.5 m or more" in text
    del runs[2]
    (tmp_path / "random.json").write_text(json.dumps(_doc("footprint+monitor", "random",
                                                          runs)))
    sim_table.write_report(tmp_path, 600, 3)
    assert "lockstep): 1 of 3 failed**; kinds: 1 U-turn\n" in (tmp_path / "table.md").read_text()


def test_rows_of_other_seeds_are_left_out_of_the_report(tmp_path: Path) -> None:
    doc = _doc("footprint+monitor", "random", [_run(600, False, 3.5)])
    (tmp_path / "random.json").write_text(json.dumps(doc))
    report = sim_table.write_report(tmp_path, 500, 1)
    assert report["rows"] == {} and "random" in report["missing"]


@pytest.mark.slow
def test_a_tiny_table_runs_its_row_once_and_resumes(tmp_path: Path, capsys) -> None:
    argv = ["--out", str(tmp_path), "--rows", "truth", "--seed", "3", "--worlds", "1",
            "--duration", "2", "--jobs", "1"]
    assert sim_table.main(argv) == 0
    doc = json.loads((tmp_path / "truth.json").read_text())
    assert doc["seed"] == 3 and doc["exact"] and doc["in_process"]
    assert doc["table_row"]["command"].startswith("stereonav sim-bench --configs truth")
    text = (tmp_path / "table.md").read_text()
    # 2 s at 0.3 m/s cannot make 3 m: unhurt, no success, its picture written
    assert "| truth (planner on the true map: upper bound) | true map, in process | " \
           "random 3-3 | 1 | 100 % (1 of 1) | 0 % (0 of 1) |" in text
    assert (tmp_path / "plots" / "truth" / "truth-random-3-exact.png").is_file()
    capsys.readouterr()
    assert sim_table.main(argv) == 0                 # already there: not run again
    assert "truth: already measured" in capsys.readouterr().out
