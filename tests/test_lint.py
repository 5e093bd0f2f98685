"""ruff is part of the test command: the tree stays lint-clean."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    # the pinned ruff of the test extra, beside this Python; a missing one is a failure
    ruff = Path(sys.executable).with_name("ruff")
    if not ruff.exists():
        ruff = Path(shutil.which("ruff") or ruff)
    assert ruff.exists(), "ruff is in the test extra: pip install '.[test]'"
    result = subprocess.run(
        [ruff, "check", "common", "services", "tools", "tests"],
        cwd=ROOT, capture_output=True, text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr
