"""stereonav sim: the simulated robot driven by the real disparity and decide services."""

from __future__ import annotations

import dataclasses
import itertools
import json
from collections import Counter
from pathlib import Path

import pytest

from stereonav.common.media.recording import open_recording
from stereonav.common.sim.run import SimParams
from stereonav.common.sim.world import parse_world, random_world, save_world
from stereonav.tools.record import export_ros2
from stereonav.tools.sim import sim
from stereonav.tools.sim.sim import Config, ServiceRig, run_world

#: a wall-like box 2.6 m ahead, 4 m wide: every window fills as the robot comes closer
HEAD_ON_WALL = {"arena": {"x_min": -3, "x_max": 8, "y_min": -4, "y_max": 4},
                "obstacles": [{"type": "box", "x": 2.6, "y": 0.0, "size_x": 0.4,
                               "size_y": 4.0, "height": 1.5}],
                "camera": {"noise_std": 1.5}, "seed": 11}
#: a thin post straight ahead, nothing else near: only the centre window sees it
CENTRE_ONLY = {"arena": {"x_min": -3, "x_max": 12, "y_min": -6, "y_max": 6},
               "obstacles": [{"type": "cylinder", "x": 2.5, "y": 0.0, "radius": 0.15,
                              "height": 1.2}],
               "camera": {"noise_std": 1.5}, "seed": 12}


def _last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


def test_a_malformed_world_is_exit_2_naming_the_field(tmp_path: Path, capsys) -> None:
    bad = dict(CENTRE_ONLY, obstacles=[{"type": "cylinder", "x": 2.5, "y": 0.0,
                                        "radius": -1, "height": 1.2}])
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(bad))
    assert sim.main(["--world", str(path)]) == 2
    assert "obstacles[0].radius: must be > 0, got -1" in capsys.readouterr().err


def test_service_flags_with_connect_are_exit_2(tmp_path: Path, capsys) -> None:
    save_world(parse_world(CENTRE_ONLY), tmp_path / "w.json")
    assert sim.main(["--world", str(tmp_path / "w.json"), "--connect", "tcp/127.0.0.1:9",
                     "--rules", "safer"]) == 2
    assert "--rules: the running services' own settings apply" in capsys.readouterr().err


def test_follow_starts_decide_with_the_path_follower_and_needs_the_footprint_planner(
        tmp_path: Path, capsys) -> None:
    from stereonav.services import decide

    config = sim.config_from(sim.build_parser().parse_args(
        ["--world", "w.json", "--planner", "footprint", "--follow"]))
    assert decide.build_parser().parse_args(config.decide_flags()).follow
    save_world(parse_world(CENTRE_ONLY), tmp_path / "w.json")
    assert sim.main(["--world", str(tmp_path / "w.json"), "--follow"]) == 2
    assert "--follow needs --planner footprint" in capsys.readouterr().err


@pytest.mark.slow
def test_head_on_wall_with_safer_rules_backs_off_and_never_touches(tmp_path: Path,
                                                                    capsys) -> None:
    save_world(parse_world(HEAD_ON_WALL), tmp_path / "wall.json")
    rc = sim.main(["--world", str(tmp_path / "wall.json"), "--rules", "safer",
                   "--duration", "10", "--fps", "5", "--json",
                   "--plot", str(tmp_path / "wall.png"), "--record", str(tmp_path / "w.mcap"),
                   "--log-dir", str(tmp_path / "logs")])
    out = capsys.readouterr().out
    assert rc == 0, out
    s = _last_json(out)
    assert not s["collided"] and s["min_clearance_m"] > 0.3
    assert s["backward_frames"] > 5 and s["stops"] >= 2         # it backs off, again and again
    assert s["frames"] == 50 and s["decided"] == 50
    assert (tmp_path / "wall.png").stat().st_size > 1000
    with open_recording(tmp_path / "w.mcap") as rec:
        assert rec.count("pair") == 50 and rec.count("direction") >= 50
        assert rec.count("disparity") >= 49


@pytest.mark.slow
def test_a_centre_only_obstacle_shows_the_paper_rules_blind_spot(tmp_path: Path) -> None:
    world = parse_world(CENTRE_ONLY)
    params = SimParams(duration_s=12.0, fps=5.0)
    frames = {}
    for rules in ("paper", "safer"):
        with ServiceRig("blind", Config(rules=rules), tmp_path / rules) as rig:
            result = run_world(rig, world, params)
        frames[rules] = result.frames
        if rules == "paper":
            assert result.summary.collided and result.summary.collision_with == "obstacles[0]"

    def centre_only(f) -> bool:
        return f.inputs is not None and f.inputs[1] > 50 and max(f.inputs[0], f.inputs[2]) < 20

    blind = [f for f in frames["paper"] if centre_only(f)]
    assert len(blind) >= 3 and all(f.action == "forward" and f.angle_deg == 0.0 for f in blind)
    first_safer = next(f for f in frames["safer"] if centre_only(f))
    assert first_safer.action == "left" and first_safer.angle_deg < -15


@pytest.mark.slow
def test_lockstep_runs_through_the_services_repeat_bit_for_bit(tmp_path: Path) -> None:
    world = random_world(4, 8)
    params = SimParams(duration_s=3.0, fps=5.0)
    with ServiceRig("repeat", Config(), tmp_path) as rig:
        a = run_world(rig, world, params)
        b = run_world(rig, world, params, base_seq=a.summary.frames)
    strip = ("fps", "wall_s")
    assert {k: v for k, v in a.summary.to_json().items() if k not in strip} == \
        {k: v for k, v in b.summary.to_json().items() if k not in strip}
    assert a.summary.decided == a.summary.frames == 15
    assert [f.inputs for f in a.frames] == [f.inputs for f in b.frames]


@pytest.mark.slow
def test_a_footprint_run_records_what_the_pipeline_carried_and_exports_a_full_bag(
        tmp_path: Path, capsys) -> None:
    from rosbags.rosbag2 import Reader

    small = random_world(4, 4)
    world = dataclasses.replace(small, camera=dataclasses.replace(
        small.camera, width=160, height=120, focal_px=138.5, pitch_deg=4.0))
    save_world(world, tmp_path / "w.json")
    run = tmp_path / "run.mcap"
    assert sim.main(["--world", str(tmp_path / "w.json"), "--planner", "footprint",
                     "--duration", "2", "--fps", "5", "--lockstep", "--no-plot", "--json",
                     "--record", str(run), "--log-dir", str(tmp_path / "logs")]) == 0
    s = _last_json(capsys.readouterr().out)
    assert s["frames"] == s["decided"] == 10
    with open_recording(run) as rec:
        counts = {kind: rec.count(kind) for kind in
                  ("pair", "disparity", "direction", "scan", "cmd_vel", "odom")}
        got = list(rec.decoded())
    # every frame's pair, odometry, map and scan; 40 ticks of 50 ms and drive's exit zero
    assert counts["pair"] == counts["odom"] == counts["disparity"] == counts["scan"] == 10
    assert counts["cmd_vel"] == 41 and counts["direction"] >= 10
    pairs = {m.seq: m for m in got if type(m).__name__ == "Pair"}
    assert pairs[0].camera.height_m == 0.6 and pairs[0].camera.pitch_deg == 4.0
    scans = [m for m in got if type(m).__name__ == "Scan"]
    assert all(m.stamp_ns == pairs[m.seq].stamp_ns for m in scans)  # the map's capture time
    cmds = [m for m in got if type(m).__name__ == "CmdVel"]
    assert [m.seq for m in cmds] == list(range(41))
    assert all(a.stamp_ns <= b.stamp_ns for a, b in itertools.pairwise(cmds))
    assert cmds[0].stamp_ns >= pairs[0].stamp_ns and cmds[-1].stamp_ns >= pairs[9].stamp_ns
    assert max(m.linear_x_mps for m in cmds) > 0.1
    assert (cmds[-1].linear_x_mps, cmds[-1].angular_z_radps, cmds[-1].stale) == (0, 0, True)

    out = tmp_path / "bag"
    assert export_ros2.main([str(run), "-o", str(out)]) == 0
    assert "skipped: Direction" in capsys.readouterr().out     # directions have no ROS type
    with Reader(out) as reader:
        types = Counter(conn.msgtype for conn, _, _ in reader.messages())
    assert types["sensor_msgs/msg/Image"] == 2 * counts["pair"]
    assert types["stereo_msgs/msg/DisparityImage"] == counts["disparity"]
    assert types["sensor_msgs/msg/LaserScan"] == counts["scan"]
    assert types["geometry_msgs/msg/Twist"] == counts["cmd_vel"]
    assert types["nav_msgs/msg/Odometry"] == counts["odom"]
    assert types["tf2_msgs/msg/TFMessage"] == 1          # the mounting from the camera block
