"""The shipped pipelines (deploy/pipelines/): each parses, names real commands and files,
and the demo's runs to its end through ``stereonav up``."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from stereonav.common.runtime.launch import load_pipeline
from stereonav.tools.run.up import check_commands

ROOT = Path(__file__).resolve().parents[2]
PIPELINES = ROOT / "deploy" / "pipelines"


@pytest.mark.parametrize("name", ["robot", "laptop", "demo"])
def test_shipped_pipelines_parse_and_name_real_commands_and_files(name: str) -> None:
    path = PIPELINES / f"{name}.toml"
    p = load_pipeline(path)
    check_commands(p, str(path))
    for s in p.services:
        config = s.config or p.config
        assert config is None or Path(config).is_file(), (name, s.name, config)
    if p.router is not None and p.router.config:
        assert Path(p.router.config).is_file()


def test_the_robot_runs_the_router_and_the_laptop_joins_it() -> None:
    robot = load_pipeline(PIPELINES / "robot.toml")
    laptop = load_pipeline(PIPELINES / "laptop.toml")
    assert robot.router is not None and robot.router.listen == ("tcp/0.0.0.0:7447",)
    assert [s.name for s in robot.services] == ["disparity", "decide", "camera"]
    assert laptop.router is None and laptop.connect == ("tcp/robot.local:7447",)
    assert [s.name for s in laptop.services] == ["decide"]


@pytest.mark.slow
def test_the_demo_pipeline_replays_the_sample_and_ends_well(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "stereonav.tools.cli", "up",
                          str(PIPELINES / "demo.toml"), "--log-dir", str(tmp_path)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    assert "camera done: 60 pairs published" in out.stdout, out.stdout[-3000:]
    decisions = [ln for ln in out.stdout.splitlines() if ln.startswith("echo ")]
    assert len(decisions) >= 50, out.stdout[-3000:]       # freshest frame: a few may drop
    assert (tmp_path / "camera.log").read_text().count("pairs published") == 1
