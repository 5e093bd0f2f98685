"""stereonav sim-bench: the same worlds for every configuration, one table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stereonav.tools.sim import sim_bench


def test_unknown_configuration_is_exit_2(capsys) -> None:
    assert sim_bench.main(["--configs", "paper,bold"]) == 2
    assert "--configs: unknown bold" in capsys.readouterr().err


@pytest.mark.slow
def test_a_tiny_bench_drives_the_same_worlds_per_configuration(tmp_path: Path,
                                                               capsys) -> None:
    rc = sim_bench.main(["--worlds", "2", "--seed", "5", "--duration", "2", "--fps", "5",
                         "--configs", "paper,safer+near", "--json",
                         "--log-dir", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "| paper | " in out and "| safer+near | " in out
    doc = json.loads(out.strip().splitlines()[-1])
    assert set(doc["configs"]) == {"paper", "safer+near"}
    for name, runs in doc["runs"].items():
        assert len(runs) == 2 and doc["configs"][name]["runs"] == 2
        assert all(r["frames"] == r["decided"] for r in runs)
    assert 0 <= doc["configs"]["paper"]["collision_free_pct"] <= 100


def _decide_follows(flags: list[str]) -> bool:
    """Whether decide started with these flags follows the search's path."""
    from stereonav.services import decide

    return bool(decide.build_parser().parse_args(flags).follow)


def test_each_footprint_configuration_starts_decide_in_its_mode() -> None:
    from stereonav.tools.sim.sim import follower_default

    configs = sim_bench.CONFIGS
    flags = configs["follow+monitor"].decide_flags()
    assert flags[flags.index("--planner") + 1] == "footprint"
    assert _decide_follows(flags)
    assert not _decide_follows(configs["vfh+monitor"].decide_flags())
    # footprint+monitor is decide's default mode, whichever that is
    assert _decide_follows([]) == follower_default()
    assert _decide_follows(configs["footprint+monitor"].decide_flags()) == follower_default()
    assert all(configs[n].monitor for n in ("follow+monitor", "vfh+monitor",
                                            "footprint+monitor"))


def test_once_the_follower_is_the_default_vfh_mode_asks_for_it_off(monkeypatch) -> None:
    from stereonav.tools.sim import sim

    monkeypatch.setattr(sim, "follower_default", lambda: True)
    assert sim.FOLLOW_OFF_FLAG in sim_bench.CONFIGS["vfh+monitor"].decide_flags()
    for name in ("follow+monitor", "footprint+monitor"):
        flags = sim_bench.CONFIGS[name].decide_flags()
        assert "--follow" not in flags and sim.FOLLOW_OFF_FLAG not in flags
    monkeypatch.setattr(sim, "follower_default", lambda: False)
    assert sim.FOLLOW_OFF_FLAG not in sim_bench.CONFIGS["vfh+monitor"].decide_flags()
    assert "--follow" in sim_bench.CONFIGS["follow+monitor"].decide_flags()


def test_in_process_the_footprint_configurations_get_decides_planner_params(
        monkeypatch, capsys) -> None:
    """In process, each mode is built as decide builds it (``--follow``: FollowParams(),
    VFH+: none), the default one with the planner's own defaults."""
    from stereonav.common.planning.follow import FollowParams
    from stereonav.common.planning.footprint import FootprintParams

    assert sim_bench.footprint_params(None) is None
    assert sim_bench.footprint_params(True) == FootprintParams(follow=FollowParams())
    assert sim_bench.footprint_params(False) == FootprintParams(follow=None)
    got: list[object] = []
    real = sim_bench.LocalPlanner

    def spy(*args: object, **kwargs: object) -> object:
        got.append(kwargs.get("planner_params"))
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(sim_bench, "LocalPlanner", spy)
    assert sim_bench.main(["--in-process", "--exact", "--worlds", "1", "--seed", "3",
                           "--duration", "0.4", "--fps", "5", "--configs",
                           "follow+monitor,vfh+monitor,footprint+monitor"]) == 0
    assert got == [FootprintParams(follow=FollowParams()), FootprintParams(follow=None),
                   None]
    assert "| vfh+monitor | " in capsys.readouterr().out


def test_exact_disparity_needs_the_in_process_bench(capsys) -> None:
    assert sim_bench.main(["--exact", "--configs", "paper"]) == 2
    assert "--exact needs --in-process" in capsys.readouterr().err


@pytest.mark.slow
def test_an_in_process_bench_scores_success_and_draws_the_failures(tmp_path: Path,
                                                                   capsys) -> None:
    rc = sim_bench.main(["--in-process", "--exact", "--worlds", "1", "--seed", "3",
                         "--duration", "2", "--fps", "5", "--set", "corridor",
                         "--configs", "footprint+monitor,truth", "--json",
                         "--plots", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    doc = json.loads(out.strip().splitlines()[-1])
    assert doc["set"] == "corridor" and set(doc["configs"]) == {"footprint+monitor", "truth"}
    for name, row in doc["configs"].items():
        # 2 s at 0.3 m/s cannot make 3 m: unhurt but no success, and its picture written
        assert row["collision_free_pct"] == 100.0 and row["success_pct"] == 0.0
        assert (tmp_path / f"{name}-corridor-3-exact.png").is_file()
        run = doc["runs"][name][0]
        assert run["displacement_m"] > 0.1
        # every run's trace; a failed one's kind (2 s: under 2.8 m driven) and plot
        assert run["trace"]["net_m"] == pytest.approx(run["displacement_m"], abs=1e-3)
        assert run["trace"]["duration_s"] == 2.0 and "closest" in run["trace"]
        assert run["kind"] == "crawled" and run["plot"] == f"{name}-corridor-3-exact.png"
    assert "[crawled]" in out


def _bench_json(argv: list[str], capsys) -> dict:  # type: ignore[no-untyped-def, type-arg]
    rc = sim_bench.main([*argv, "--json"])
    out = capsys.readouterr().out
    assert rc == 0, out
    return json.loads(out.strip().splitlines()[-1])  # type: ignore[no-any-return]


def _digests(doc: dict) -> dict[str, list[str]]:  # type: ignore[type-arg]
    return {name: [r["path_digest"] for r in runs] for name, runs in doc["runs"].items()}


def test_jobs_out_of_range_is_exit_2(capsys) -> None:
    assert sim_bench.main(["--jobs", "0"]) == 2
    assert "--jobs must be 1.." in capsys.readouterr().err


@pytest.mark.slow
def test_two_jobs_give_the_rows_and_paths_of_one(capsys) -> None:
    argv = ["--in-process", "--exact", "--worlds", "2", "--seed", "1000", "--duration", "3",
            "--fps", "5", "--configs", "footprint+monitor,paper"]
    one = _bench_json([*argv, "--jobs", "1"], capsys)
    two = _bench_json([*argv, "--jobs", "2"], capsys)
    assert one["configs"] == two["configs"] and two["jobs"] == 2
    assert _digests(one) == _digests(two)
    assert all(len(d) == 2 for d in _digests(two).values())


@pytest.mark.slow
def test_through_the_services_lockstep_drives_the_in_process_paths(tmp_path: Path,
                                                                   capsys) -> None:
    """The services in lockstep drive exactly the paths of the in-process bench, the
    footprint planner's memory and the monitor included: stamps on the simulated clock,
    each decision judged with its own scan, the second world on a fresh decide (one that
    kept the first world's grid and start heading drove another path); and so do two jobs,
    each with its own router, disparity and decide."""
    argv = ["--worlds", "2", "--seed", "1000", "--duration", "3", "--fps", "5"]
    services = _bench_json([*argv, "--configs", "footprint+monitor,paper+monitor",
                            "--log-dir", str(tmp_path)], capsys)
    local = _bench_json([*argv, "--configs", "footprint+monitor,paper+monitor",
                         "--in-process"], capsys)
    assert _digests(services) == _digests(local)
    assert services["configs"] == local["configs"]
    assert all(r["missed_frames"] == 0 for runs in services["runs"].values() for r in runs)
    jobs = _bench_json([*argv, "--configs", "footprint+monitor", "--jobs", "2"], capsys)
    assert _digests(jobs)["footprint+monitor"] == _digests(local)["footprint+monitor"]


@pytest.mark.slow
def test_a_whole_monitor_heavy_dense_run_is_the_same_through_the_services(
        tmp_path: Path, capsys) -> None:
    """Dense 620, 20 s, where the monitor slows and stops the robot often (81 and 20
    output periods on df89fa4), so every scan and odometry pose must pair with its own
    frame through the bus. In the table of 6c64a43 it drove another path through the
    services than in process (2.76 against 2.81 m)."""
    argv = ["--worlds", "1", "--seed", "620", "--set", "dense", "--duration", "20",
            "--fps", "5", "--configs", "footprint+monitor"]
    services = _bench_json([*argv, "--frame-timeout", "30", "--log-dir", str(tmp_path)],
                           capsys)
    local = _bench_json([*argv, "--in-process"], capsys)
    assert _digests(services) == _digests(local)
    run = services["runs"]["footprint+monitor"][0]
    assert run["missed_frames"] == 0 and run["monitor_slows"] + run["monitor_stops"] > 0


def test_an_interrupted_bench_prints_the_table_of_the_runs_that_finished(monkeypatch,
                                                                         capsys) -> None:
    import threading

    from stereonav.common.sim.run import Summary

    stop = threading.Event()
    calls: list[tuple[str, int]] = []

    def fake_run(self, name: str, i: int) -> tuple[Summary, dict[str, object]]:  # type: ignore[no-untyped-def]
        calls.append((name, i))
        if len(calls) == 3:          # Ctrl-C during the third run: it is cut short
            stop.set()
        return Summary(collided=i == 1, collision_time_s=None, collision_with=None,
                       distance_m=3.5, displacement_m=3.2 - i, min_clearance_m=0.1 * (i + 1),
                       frames=10, decided=10, missed_frames=0, stops=0, backward_frames=0,
                       mean_abs_angle_change_deg=0.0, max_abs_angle_change_deg=0.0,
                       sim_time_s=2.0, end_pose={}, mode="lockstep", path_digest="x",
                       fps=1.0, wall_s=1.0), {}

    monkeypatch.setattr(sim_bench, "install_stop_handlers", lambda: stop)
    monkeypatch.setattr(sim_bench.Runner, "run", fake_run)
    rc = sim_bench.main(["--in-process", "--worlds", "5", "--seed", "7", "--configs", "paper",
                         "--json"])
    out = capsys.readouterr().out
    assert rc == 130
    assert "STOPPED:" in out and "2 of 5 runs" in out
    assert "| paper | 50 % (1 of 2) | 50 % (1 of 2) | 2.70 m | 0.100 m, 0.150 m |" in out
    doc = json.loads(out.strip().splitlines()[-1])
    assert doc["stopped"] and [r["seed"] for r in doc["runs"]["paper"]] == [7, 8]

    # the services failing on the third run: the same table, exit 1, the error said
    from stereonav.common.sim.errors import SimError

    calls.clear()
    stop.clear()

    def failing_run(self, name: str, i: int) -> Summary:  # type: ignore[no-untyped-def]
        if i == 2:
            raise SimError("decide died (exit -9)")
        return fake_run(self, name, i)

    monkeypatch.setattr(sim_bench.Runner, "run", failing_run)
    rc = sim_bench.main(["--in-process", "--worlds", "5", "--seed", "7", "--configs", "paper"])
    captured = capsys.readouterr()
    assert rc == 1 and "2 of 5 runs" in captured.out and "STOPPED:" in captured.out
    assert "decide died" in captured.err


def test_an_unknown_texture_is_exit_2(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        sim_bench.main(["--texture", "marble"])
    assert exc.value.code == 2
    assert "--texture: invalid choice: 'marble'" in capsys.readouterr().err


@pytest.mark.slow
def test_an_untextured_bench_renders_blank_faces_and_stays_unhurt(tmp_path: Path, capsys,
                                                                  monkeypatch) -> None:
    """--texture none reaches the renderer (every world it draws is untextured), and the
    footprint planner with the monitor, on the stereo of blank faces, touches nothing."""
    from stereonav.common.sim import render

    seen: list[str] = []
    original = render.StereoRenderer.__init__

    def spy(self, world):  # type: ignore[no-untyped-def]
        seen.append(world.texture)
        original(self, world)

    monkeypatch.setattr(render.StereoRenderer, "__init__", spy)
    rc = sim_bench.main(["--in-process", "--texture", "none", "--worlds", "1", "--seed", "0",
                         "--duration", "3", "--fps", "5", "--configs", "footprint+monitor",
                         "--json", "--plots", str(tmp_path)])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert seen == ["none"]
    doc = json.loads(out.strip().splitlines()[-1])
    assert doc["texture"] == "none" and "texture none" in out
    assert doc["configs"]["footprint+monitor"]["collision_free_pct"] == 100.0
    assert (tmp_path / "footprint+monitor-random-0-untextured.png").is_file()
