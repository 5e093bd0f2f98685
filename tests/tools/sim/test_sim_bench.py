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
        assert doc["runs"][name][0]["displacement_m"] > 0.1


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
