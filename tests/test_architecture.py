"""The house rules, checked on the source: floors, areas, packaging, no import circles.

Floors: ``stereonav.common`` <- ``stereonav.services`` <- ``stereonav.tools``; a service
imports only the library (never another service); the tools reach services only through
the CLI's registry (module paths as strings), never by importing them.
Areas of the library (docs/design.md): only ``common/bus`` imports zenoh; the method
imports only numpy, OpenCV, numba, the standard library and itself.
"""

from __future__ import annotations

import ast
import sys
import tomllib
from collections.abc import Iterable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"common": "stereonav.common", "services": "stereonav.services",
           "tools": "stereonav.tools"}
#: the areas of the library and what each may import of the library besides itself
#: (docs/design.md); ``errors`` is the root module every area may use
MAY_IMPORT: dict[str, set[str]] = {
    "method": set(),
    "wire": set(),
    "ros2": {"wire"},
    "logic": {"method", "wire"},
    "datasets": {"method", "wire"},
    "media": {"method", "wire", "datasets", "logic"},
    "sim": {"method", "wire", "logic", "datasets", "media"},
    "bus": {"wire", "logic", "media", "ros2"},
}
AREAS = tuple(MAY_IMPORT)
METHOD_MAY_IMPORT = {"numpy", "cv2", "numba", "llvmlite"}  # llvmlite: numba's own backend


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    parts[0] = FOLDERS[parts[0]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports(path: Path, *, top_level_only: bool = False) -> set[str]:
    """Absolute names a module imports (``from a import b`` gives ``a`` and ``a.b``)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    nodes: Iterable[ast.AST] = tree.body if top_level_only else ast.walk(tree)
    found: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        elif isinstance(node, ast.If) and top_level_only:   # `if TYPE_CHECKING:` is not run
            continue
    return found


def ours(names: Iterable[str]) -> set[str]:
    return {n for n in names if n.split(".")[0] == "stereonav"}


def sources(folder: str) -> list[Path]:
    return sorted((ROOT / folder).rglob("*.py"))


ALL = [p for folder in FOLDERS for p in sources(folder)]


def _id(p: Path) -> str:
    return str(p.relative_to(ROOT))


@pytest.mark.parametrize("path", sources("common"), ids=_id)
def test_common_imports_nothing_above_it(path: Path) -> None:
    above = {n for n in ours(imports(path)) if not n.startswith("stereonav.common")}
    assert not above, f"{_id(path)} imports {sorted(above)}"


@pytest.mark.parametrize("path", sources("services"), ids=_id)
def test_services_import_only_the_library(path: Path) -> None:
    bad = {n for n in ours(imports(path)) if not n.startswith("stereonav.common")}
    assert not bad, f"{_id(path)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", sources("tools"), ids=_id)
def test_tools_reach_services_only_through_the_cli_registry(path: Path) -> None:
    bad = {n for n in ours(imports(path)) if n.startswith("stereonav.services")}
    assert not bad, f"{_id(path)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", sources("common"), ids=_id)
def test_only_the_bus_imports_zenoh(path: Path) -> None:
    uses = {n for n in imports(path) if n.split(".")[0] == "zenoh"}
    if path.relative_to(ROOT).parts[1] != "bus":
        assert not uses, f"{_id(path)} imports zenoh: only common/bus/ may"


@pytest.mark.parametrize("path", sources("common/method"), ids=_id)
def test_the_method_imports_only_numpy_opencv_numba_and_itself(path: Path) -> None:
    bad = set()
    for name in imports(path):
        top = name.split(".")[0]
        if top == "stereonav":
            if not (name.startswith("stereonav.common.method")
                    or name.startswith("stereonav.common.errors")):
                bad.add(name)
        elif top not in METHOD_MAY_IMPORT and top not in sys.stdlib_module_names \
                and top != "__future__":
            bad.add(name)
    assert not bad, f"{_id(path)} imports {sorted(bad)}"


@pytest.mark.parametrize("path", sources("common"), ids=_id)
def test_each_area_imports_only_the_areas_below_it(path: Path) -> None:
    parts = path.relative_to(ROOT / "common").parts
    if len(parts) == 1:
        return                       # the face and the root errors
    area = parts[0]
    used = {n.split(".")[2] for n in ours(imports(path)) if n.startswith("stereonav.common.")}
    bad = used - MAY_IMPORT.get(area, set()) - {area, "errors"}
    assert not bad, f"{_id(path)} ({area}) imports the areas {sorted(bad)}"


def test_common_is_made_of_named_areas() -> None:
    folders = {p.name for p in (ROOT / "common").iterdir()
               if p.is_dir() and (p / "__init__.py").exists()}
    assert folders <= set(AREAS), f"unknown areas {sorted(folders - set(AREAS))}"
    loose = {p.name for p in (ROOT / "common").glob("*.py")}
    assert loose == {"__init__.py", "errors.py"}, f"modules outside an area: {sorted(loose)}"
    for area in folders:
        doc = ast.get_docstring(ast.parse((ROOT / "common" / area / "__init__.py").read_text()))
        assert doc, f"common/{area}/__init__.py says nothing of what the area holds"


def test_every_package_is_installed() -> None:
    """pyproject's explicit package list names every folder with an ``__init__.py``."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = {module_name(p) for p in ALL if p.name == "__init__.py"}
    assert found == listed, (f"missing from pyproject: {sorted(found - listed)}; "
                             f"listed but absent: {sorted(listed - found)}")


def test_no_import_circles() -> None:
    """Module-level imports among our modules form no cycle (a lazy import inside a
    function does not count: it runs after both modules exist)."""
    names = {module_name(p): p for p in ALL}
    graph: dict[str, set[str]] = {}
    for name, path in names.items():
        deps = set()
        for imported in ours(imports(path, top_level_only=True)):
            while imported and imported not in names:
                imported = imported.rpartition(".")[0]
            if imported and imported != name:
                deps.add(imported)
        graph[name] = deps
    # packages import their parents implicitly: a package's own __init__ is not a cycle
    for name in graph:
        graph[name] = {d for d in graph[name] if not name.startswith(d + ".")}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph[n]):
            if state.get(d) == 1:
                cycle = [*stack[stack.index(d):], d]
                raise AssertionError("import circle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_no_test_imports_the_checkout_folders() -> None:
    """Tests import ``stereonav.*`` (the installed package), never ``common``/``tools``."""
    bad = []
    for path in sorted((ROOT / "tests").rglob("*.py")):
        tops = {n.split(".")[0] for n in imports(path)}
        if tops & set(FOLDERS):
            bad.append(_id(path))
    assert not bad, f"these tests import the checkout's folders: {bad}"


def test_no_test_installs_system_packages() -> None:
    """Tests skip with a message saying what to install; only .ci/run installs (issue 12)."""
    words = ("apt-get", "apt", "dnf", "yum", "brew", "snap")
    bad = []
    for path in sorted((ROOT / "tests").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.List | ast.Tuple) and len(node.elts) >= 2:
                first, second = node.elts[0], node.elts[1]
                if (isinstance(first, ast.Constant) and first.value in words
                        and isinstance(second, ast.Constant) and second.value == "install"):
                    bad.append(f"{_id(path)}:{node.lineno}")
    assert not bad, f"these tests run a system package manager: {bad}"


def test_the_checker_sees_imports(tmp_path: Path) -> None:
    sample = tmp_path / "x.py"
    sample.write_text("import os\nfrom stereonav.services.camera import main\n"
                      "def f():\n    import stereonav.tools.cli as c\n")
    assert ours(imports(sample)) == {"stereonav.services.camera",
                                     "stereonav.services.camera.main", "stereonav.tools.cli"}
    assert ours(imports(sample, top_level_only=True)) == {"stereonav.services.camera",
                                                          "stereonav.services.camera.main"}
