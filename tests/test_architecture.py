"""The three floors: common/ <- services/ <- tools/, imports only downward.

common/ imports nothing of ours above it; a service imports only common/ (never another
service); tools/ import common/ (they start services as processes, not as modules).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
OURS = ("common", "services", "tools")


def _our_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
        else:
            continue
        found.update(name for name in names if name.split(".")[0] in OURS)
    return found


def _modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


@pytest.mark.parametrize("path", _modules("common"), ids=lambda p: p.name)
def test_common_imports_nothing_above_it(path: Path) -> None:
    above = {name for name in _our_imports(path) if not name.startswith("common")}
    assert not above, f"{path.relative_to(ROOT)} imports {sorted(above)}"


@pytest.mark.parametrize("path", _modules("services"), ids=lambda p: p.name)
def test_services_import_only_common(path: Path) -> None:
    bad = {name for name in _our_imports(path) if not name.startswith("common")}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", _modules("tools"), ids=lambda p: p.name)
def test_tools_do_not_import_services(path: Path) -> None:
    bad = {name for name in _our_imports(path) if name.startswith("services")}
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_the_checker_sees_imports(tmp_path: Path) -> None:
    sample = tmp_path / "x.py"
    sample.write_text("import os\nfrom services.camera import main\nimport tools.cli as c\n")
    assert _our_imports(sample) == {"services.camera", "services.camera.main", "tools.cli"}
