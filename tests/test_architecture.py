"""The house rules, checked on the source: floors, areas, packaging, no import circles.

Every check reads every import of a module, those inside functions (lazy) included.
Floors: ``stereonav.common`` <- ``stereonav.services`` <- ``stereonav.tools``; a service
imports only the library (never another service); the tools reach services only through
the CLI's registry (module paths as strings), never by importing them.
Areas of the library (docs/design.md): each imports only the areas its row names (no
import runs up); only ``common/bus`` imports zenoh; the method imports only numpy, OpenCV,
numba, the standard library and itself. No import circle, lazy imports included.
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
#: (docs/design.md); ``errors`` is the root module every area may use. The order is the
#: floors', bottom first.
MAY_IMPORT: dict[str, set[str]] = {
    "method": set(),
    "wire": set(),
    "runtime": set(),
    "security": set(),
    "motion": {"wire"},
    "perception": {"method", "wire"},
    "planning": {"method", "wire", "perception", "motion"},
    "logic": {"method", "wire", "perception", "motion", "planning"},
    "datasets": {"method", "wire"},
    "calibration": {"method", "datasets", "wire"},
    "media": {"method", "wire", "datasets", "logic", "calibration", "perception"},
    "sim": {"method", "wire", "logic", "datasets", "media", "perception", "motion", "planning"},
    "bus": {"wire", "logic", "media", "runtime"},
    "ros2": {"wire", "logic", "media", "bus", "perception", "motion"},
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


def _is_type_checking(node: ast.AST) -> bool:
    test = node.test if isinstance(node, ast.If) else None
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def imports(path: Path, *, run_only: bool = False) -> set[str]:
    """Absolute names a module imports anywhere in it, functions included (``from a import
    b`` gives ``a`` and ``a.b``). ``run_only`` leaves out ``if TYPE_CHECKING:`` blocks,
    which never run."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        if run_only and _is_type_checking(node):
            return
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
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


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> our modules it imports, lazy imports included (an import inside a function
    runs too, later), each name resolved to the module it lands in through ``stereonav.*``
    (``from stereonav.common.media.sources import Frame`` is the package's face). A package
    imported by one of its own submodules is left out: Python initialises the package
    first, so that is no circle."""
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        deps = set()
        for imported in ours(imports(path, run_only=True)):
            while imported and imported not in modules:
                imported = imported.rpartition(".")[0]
            if imported and imported != name and not name.startswith(imported + "."):
                deps.add(imported)
        graph[name] = deps
    return graph


def find_circle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``graph`` (``[a, b, a]``), or None."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for d in sorted(graph.get(n, ())):
            if state.get(d) == 1:
                return [*stack[stack.index(d):], d]
            if d not in state:
                found = visit(d)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_no_import_circles() -> None:
    """No circle among our modules, lazy imports included (issue 18: a lazy import that
    closes a circle only hides it until the day someone moves it to the top)."""
    circle = find_circle(import_graph({module_name(p): p for p in ALL}))
    assert circle is None, "import circle: " + " -> ".join(circle or [])


def test_the_circle_check_sees_lazy_imports(tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text("from stereonav.x import b\n")
    b.write_text("def f():\n    from stereonav.x.c import thing\n")
    c.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                 "    from stereonav.x import a\ndef g():\n    import stereonav.x.a\n")
    graph = import_graph({"stereonav.x.a": a, "stereonav.x.b": b, "stereonav.x.c": c})
    assert graph == {"stereonav.x.a": {"stereonav.x.b"}, "stereonav.x.b": {"stereonav.x.c"},
                     "stereonav.x.c": {"stereonav.x.a"}}
    assert find_circle(graph) == ["stereonav.x.a", "stereonav.x.b", "stereonav.x.c",
                                  "stereonav.x.a"]
    c.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                 "    from stereonav.x import a\n")
    assert find_circle(import_graph({"stereonav.x.a": a, "stereonav.x.b": b,
                                     "stereonav.x.c": c})) is None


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
    sample.write_text("import os\nfrom typing import TYPE_CHECKING\n"
                      "from stereonav.services.camera import main\n"
                      "def f():\n    import stereonav.tools.cli as c\n"
                      "if TYPE_CHECKING:\n    from stereonav.common.wire import keys\n")
    assert ours(imports(sample)) == {"stereonav.services.camera",
                                     "stereonav.services.camera.main", "stereonav.tools.cli",
                                     "stereonav.common.wire", "stereonav.common.wire.keys"}
    assert ours(imports(sample, run_only=True)) == {"stereonav.services.camera",
                                                    "stereonav.services.camera.main",
                                                    "stereonav.tools.cli"}


def test_test_folders_mirror_the_tree() -> None:
    """Each folder of tests/ is a folder of the repository (tests/docs checks docs/), or one
    of the test-only folders: helpers, data, golden vectors."""
    test_only = {"support", "data", "vectors", "__pycache__"}
    folders = {p.name for p in (ROOT / "tests").iterdir()
               if p.is_dir() and not p.name.startswith(".")} - test_only
    unmirrored = sorted(f for f in folders if not (ROOT / f).is_dir())
    assert not unmirrored, f"tests/ folders with no counterpart in the tree: {unmirrored}"
