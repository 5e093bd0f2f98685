"""stereonav sim: the simulated robot driven by the real disparity and decide services."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stereonav.common.media.recording import open_recording
from stereonav.common.sim.run import SimParams
from stereonav.common.sim.world import parse_world, random_world, save_world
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
