"""mypy over the whole source, as the installed namespace: strict on the method and the wire
format (pyproject's [tool.mypy]), checked typing everywhere else."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("common", "services", "tools")


@pytest.mark.slow
def test_mypy_is_clean(tmp_path: Path) -> None:
    # mypy does not run setuptools' import hooks: give it the namespace as links
    package = tmp_path / "stereonav"
    package.mkdir()
    for folder in FOLDERS:
        (package / folder).symlink_to(ROOT / folder, target_is_directory=True)
    env = {**os.environ, "MYPYPATH": str(tmp_path)}
    args = [sys.executable, "-m", "mypy", "--config-file", str(ROOT / "pyproject.toml"),
            "--cache-dir", str(tmp_path / ".mypy_cache"), "--no-error-summary"]
    for folder in FOLDERS:
        args += ["-p", f"stereonav.{folder}"]
    out = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=600)
    shutil.rmtree(tmp_path / ".mypy_cache", ignore_errors=True)
    assert out.returncode == 0, out.stdout[-6000:] + out.stderr[-2000:]
