"""The root errors and the optional extras: a feature whose extra is not installed is a
one-line error naming the extra; the core (every service, the demo, record) imports none.

A missing package is simulated with ``sys.modules[name] = None`` (what Python's import
does then is what it does for a package that is not installed: ModuleNotFoundError).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from stereonav.common.errors import MissingExtraError, StereonavError, import_extra

ROOT = Path(__file__).resolve().parents[2]

#: the top-level packages each extra of pyproject.toml installs (import names)
EXTRAS = {"ros2": ("rosbags", "xxhash"), "foxglove": ("foxglove",), "video": ("av",),
          "security": ("cryptography",)}
DISTRIBUTIONS = {"foxglove": "foxglove-sdk"}


def _missing(monkeypatch: pytest.MonkeyPatch, *names: str) -> None:
    for name in names:
        for loaded in [m for m in sys.modules if m == name or m.startswith(name + ".")]:
            monkeypatch.delitem(sys.modules, loaded)
        monkeypatch.setitem(sys.modules, name, None)


def test_import_extra_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    _missing(monkeypatch, "rosbags")
    with pytest.raises(MissingExtraError) as info:
        import_extra("rosbags.typesys", "ros2", "ROS 2 messages (CDR)")
    assert str(info.value) == ("ROS 2 messages (CDR) needs the ros2 extra: "
                               "pip install 'stereonav[ros2]'")
    assert isinstance(info.value, StereonavError) and isinstance(info.value, ImportError)
    assert import_extra("json", "none", "x") is json


def test_rmw_zenoh_identities_without_xxhash(monkeypatch: pytest.MonkeyPatch) -> None:
    from stereonav.common.ros2 import rmw_zenoh

    _missing(monkeypatch, "xxhash")
    with pytest.raises(MissingExtraError, match=r"pip install 'stereonav\[ros2\]'"):
        rmw_zenoh.gid_of("@ros2_lv/0/x")


def test_ros2_messages_without_rosbags(monkeypatch: pytest.MonkeyPatch) -> None:
    from stereonav.common.ros2 import cdr

    _missing(monkeypatch, "rosbags")
    cdr.typestore.cache_clear()
    try:
        with pytest.raises(MissingExtraError, match=r"pip install 'stereonav\[ros2\]'"):
            cdr.encode_twist(0.1, 0.0)
    finally:
        cdr.typestore.cache_clear()


def test_recording_without_foxglove_sdk_has_no_foxglove_channels(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from stereonav.common.media import foxglove
    from stereonav.common.media.recording import Recorder
    from stereonav.common.wire import messages

    assert foxglove.available()
    _missing(monkeypatch, "foxglove")
    assert not foxglove.available()
    recorder = Recorder(tmp_path / "run.mcap")
    assert recorder.foxglove is False
    d = messages.Direction(robot="r", seq=1, stamp_ns=1, angle_deg=0.0, backward=0.0,
                           action="forward", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                           latency_ms=0.0)
    recorder.write("stereonav/r/direction", messages.encode_direction(d), log_time_ns=2)
    recorder.close()
    assert recorder.stats.messages == 1 and recorder.stats.foxglove_messages == 0
    with pytest.raises(MissingExtraError, match=r"pip install 'stereonav\[foxglove\]'"):
        foxglove.channel_spec("pair")


@pytest.mark.parametrize(("argv", "module", "code", "line"), [
    (["record", "OUT", "--foxglove"], "foxglove", 1,
     "stereonav record: record --foxglove needs the foxglove extra: "
     "pip install 'stereonav[foxglove]'"),
    (["foxglove"], "foxglove", 1,
     "stereonav foxglove: the Foxglove server needs the foxglove extra: "
     "pip install 'stereonav[foxglove]'"),
    (["certs", "OUT"], "cryptography", 2,
     "stereonav certs: creating certificates needs the security extra: "
     "pip install 'stereonav[security]'"),
])
def test_a_command_without_its_extra_says_which_in_one_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        argv: list[str], module: str, code: int, line: str) -> None:
    from stereonav.tools import cli

    _missing(monkeypatch, module)
    argv = [str(tmp_path / "out.mcap") if a == "OUT" else a for a in argv]
    assert cli.main(argv) == code
    assert capsys.readouterr().err == line + "\n"


def test_mp4_without_pyav_names_the_extra(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    from stereonav.common.media import video

    _missing(monkeypatch, "av")
    with pytest.raises(StereonavError, match=r"pip install 'stereonav\[video\]'"):
        video.VideoWriter(tmp_path / "run.mp4", 10.0, (64, 48))


_CORE_ONLY = """
import importlib, json, pkgutil, sys
for name in json.loads(sys.argv[1]):
    sys.modules[name] = None
import stereonav.common, stereonav.services, stereonav.tools
loaded = []
for pkg in (stereonav.common, stereonav.services, stereonav.tools):
    for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
        importlib.import_module(info.name)
        loaded.append(info.name)
from stereonav.tools import cli
for command in ("router", "camera", "disparity", "decide", "drive", "demo", "record",
                "status", "echo", "view", "sim"):
    try:
        cli.main([command, "--help"])
    except SystemExit as exc:
        assert exc.code == 0, (command, exc.code)
print(len(loaded))
"""


def test_the_core_imports_no_extra() -> None:
    """With every extra's package missing, every module imports and every service's and
    the robot tools' parsers work: the extras are imported only where they are used."""
    missing = [name for names in EXTRAS.values() for name in names]
    out = subprocess.run([sys.executable, "-c", _CORE_ONLY, json.dumps(missing)],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    assert int(out.stdout.strip().splitlines()[-1]) > 50


def test_the_extras_are_the_packages_pyproject_lists() -> None:
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    for extra, packages in EXTRAS.items():
        names = [req.split(">")[0].split("=")[0].split("[")[0] for req in extras[extra]]
        assert [DISTRIBUTIONS.get(p, p) for p in packages] == names, (extra, names)
    assert extras["all"] == ["stereonav[ros2,foxglove,video,security]"]
    assert "stereonav[all]" in extras["test"]
    core = {req.split(">")[0].split("=")[0] for req in project["dependencies"]}
    assert core == {"eclipse-zenoh", "numpy", "opencv-python-headless", "msgpack", "mcap",
                    "numba"}

