"""The public faces: what docs/library.md shows imports, stays cheap, and says what it exports."""

from __future__ import annotations

import subprocess
import sys

import stereonav.common as face
from stereonav.common import wire


def _run(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_the_method_face_imports_what_the_library_page_shows() -> None:
    from stereonav.common import (  # noqa: F401
        DEFAULT_SYSTEM,
        Decision,
        FuzzySystem,
        StereoParams,
        Traversability,
        compute_disparity,
        decide,
        decide_batch,
        traversability,
        warm_up,
    )

    assert callable(traversability) and DEFAULT_SYSTEM.backward_threshold == 0.65
    assert set(face.__all__) == set(face._FACE)
    for name in face.__all__:
        assert getattr(face, name) is not None


def test_the_face_end_to_end_on_a_blank_pair() -> None:
    import numpy as np

    from stereonav.common import compute_disparity, decide_from_map

    left = np.zeros((120, 160), np.uint8)
    disp = compute_disparity(left, left)
    windows, decision = decide_from_map(disp, 64)
    # nothing near in any window: the paper's rules drive straight on
    assert (windows.left_pct, windows.center_pct, windows.right_pct) == (0.0, 0.0, 0.0)
    assert decision.action == "forward" and abs(decision.angle_deg) < 1e-9


def test_importing_the_face_loads_no_zenoh_and_compiles_nothing() -> None:
    out = _run("import sys; import stereonav.common as c; c.StereoParams; c.decide; "
               "print('zenoh' in sys.modules, 'numba' in sys.modules)")
    assert out == "False False"


def test_importing_any_area_does_not_load_the_method() -> None:
    out = _run("import sys; import stereonav.common.bus.config; "
               "print('cv2' in sys.modules, 'stereonav.common.method.stereo' in sys.modules)")
    assert out == "False False"


def test_the_wire_face_is_the_codec() -> None:
    d = wire.Direction("r", 1, 2, -10.0, 0.2, "left", 1.0, 2.0, 3.0, 4.0)
    assert wire.decode_direction(wire.encode_direction(d)) == d
    assert issubclass(wire.MessageError, ValueError)
    assert set(wire.__all__) <= set(dir(wire))
    try:
        wire.decode_direction(b"\x80")
    except wire.MessageError as exc:
        assert exc.reason in wire.REASONS
    else:
        raise AssertionError("an empty map is not a Direction")


def test_the_package_ships_py_typed() -> None:
    from importlib import resources

    assert resources.files("stereonav.common").joinpath("py.typed").is_file()
