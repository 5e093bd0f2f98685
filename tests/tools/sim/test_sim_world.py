"""stereonav sim-world: random worlds and the documented example as files."""

from __future__ import annotations

from pathlib import Path

from stereonav.common.sim.world import load_world, random_world
from stereonav.tools.sim import sim_world


def test_random_and_example_worlds(tmp_path: Path, capsys) -> None:
    assert sim_world.main(["--random", "3", "--obstacles", "5", "-o",
                           str(tmp_path / "r.json")]) == 0
    assert load_world(tmp_path / "r.json") == random_world(3, 5)
    assert "5 obstacles" in capsys.readouterr().out
    assert sim_world.main(["--example", "-o", str(tmp_path / "e.json")]) == 0
    world = load_world(tmp_path / "e.json")
    assert len(world.obstacles) == 2 and world.seed == 7
    assert sim_world.main(["--random", "-1", "-o", str(tmp_path / "x.json")]) == 2
    assert "seed: must be an integer" in capsys.readouterr().err
