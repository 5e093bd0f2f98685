"""The install adds one package, ``stereonav``, to site-packages, and it carries its data."""

from __future__ import annotations

import re
import subprocess
import sys
import sysconfig
from importlib import metadata, resources
from pathlib import Path


def _installed() -> metadata.Distribution:
    purelib = sysconfig.get_paths()["purelib"]
    found = [d for d in metadata.distributions(path=[purelib])
             if d.metadata["Name"] == "stereonav"]
    assert found, f"stereonav is not installed in {purelib}: pip install '.[test]'"
    return found[0]


def test_site_packages_gains_only_stereonav() -> None:
    dist = _installed()
    files = [Path(str(f)) for f in dist.files or []
             if not str(f).startswith("..")]            # ../../bin/stereonav: the script
    # an editable install's finder module is compiled into site-packages' own __pycache__
    tops = {f.parts[0] for f in files if f.parts[0] != "__pycache__"
            or not f.name.startswith("__editable__")}
    editable = {t for t in tops if t.startswith("__editable__")}
    if editable:                                       # pip install -e: a finder maps names
        finder = next(Path(str(dist.locate_file(t))) for t in editable if t.endswith(".py"))
        mapped = set(re.findall(r"'([\w.]+)': '", finder.read_text()))
        assert mapped and all(name.split(".")[0] == "stereonav" for name in mapped), mapped
        tops -= editable
    assert tops <= {"stereonav", f"stereonav-{dist.version}.dist-info"}, sorted(tops)


def test_the_short_names_are_not_importable_outside_the_repo(tmp_path: Path) -> None:
    code = ("import importlib.util as u; "
            "print([n for n in ('common', 'services', 'tools') if u.find_spec(n)])")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_package_data_is_installed() -> None:
    sample = resources.files("stereonav.common.datasets") / "sample"
    assert (sample / "manifest.json").is_file()
    assert len(list((sample / "left").iterdir())) == 60
    assert (resources.files("stereonav.tools.inspect") / "web" / "index.html").is_file()
    assert (resources.files("stereonav.common") / "py.typed").is_file()


def test_the_license_is_the_unmodified_apache_2_0_text() -> None:
    """pyproject declares Apache-2.0; LICENSE is apache.org's LICENSE-2.0.txt byte for byte
    (its well-known MD5)."""
    import hashlib

    root = Path(__file__).resolve().parents[1]
    text = (root / "LICENSE").read_bytes()
    assert hashlib.md5(text).hexdigest() == "3b83ef96387f14655fc854ddc3c6bd57"
    assert "Apache-2.0" in (root / "pyproject.toml").read_text()
