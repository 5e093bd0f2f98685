"""A calibration file is checked when read (common/calibration/checks.py): every case of
issue 20 (NaN or zero in K1, a principal point off the image, a huge distortion, T = 0,
1000 distortion coefficients, zero P, K1 as text, a declared 10^5 x 10^5 matrix) is one
line naming the field, before OpenCV allocates or rectifies anything."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stereonav.common.calibration import checks
from stereonav.common.calibration.errors import CalibrationError
from stereonav.common.calibration.rectification import Rectifier

GOOD = {
    "K1": "[277., 0., 159.5, 0., 277., 119.5, 0., 0., 1.]",
    "K2": "[277., 0., 159.5, 0., 277., 119.5, 0., 0., 1.]",
    "D1": "[0., 0., 0., 0., 0.]", "D2": "[0., 0., 0., 0., 0.]",
    "R": "[1., 0., 0., 0., 1., 0., 0., 0., 1.]", "T": "[-0.12, 0., 0.]",
}


def _mat(rows: int, cols: int, data: str) -> str:
    return f"!!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: {data}"


def _yaml(path: Path, **override: str) -> Path:
    """A calibration YAML as a person or a crafted file writes it (no OpenCV writer)."""
    fields = {**GOOD, **override}
    shape = {"K1": (3, 3), "K2": (3, 3), "R": (3, 3), "T": (3, 1), "D1": (1, 5),
             "D2": (1, 5), "P1": (3, 4), "P2": (3, 4)}
    lines = ["%YAML:1.0", "---", "image_width: 320", "image_height: 240"]
    for name, data in fields.items():
        if data.startswith(("!!", "'", '"')) or name not in shape:
            lines.append(f"{name}: {data}")
        else:
            n = data.count(",") + 1
            rows, cols = shape[name] if shape[name][0] * shape[name][1] == n else (1, n)
            lines.append(f"{name}: {_mat(rows, cols, data)}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_a_good_handwritten_calibration_loads(tmp_path: Path) -> None:
    rect = Rectifier(_yaml(tmp_path / "good.yaml"))
    left, _ = rect(np.full((240, 320), 90, np.uint8), np.full((240, 320), 90, np.uint8))
    assert left.mean() == pytest.approx(90.0) and rect.baseline_m == pytest.approx(0.12)


K_NAN = "[.nan, 0., 159.5, 0., 277., 119.5, 0., 0., 1.]"
K_ZERO = "[0., 0., 159.5, 0., 0., 119.5, 0., 0., 1.]"
K_OFF = "[277., 0., 900., 0., 277., 119.5, 0., 0., 1.]"
EYE = "[1., 0., 0., 0., 1., 0., 0., 0., 1.]"
P_ZERO = "[" + ", ".join(["0."] * 12) + "]"


@pytest.mark.parametrize("override, words", [
    ({"K1": K_NAN}, "K1 holds a value that is not finite"),
    ({"K1": K_ZERO}, "K1 focal lengths must be > 0"),
    ({"K2": K_OFF}, "K2 principal point (900, 119.5) is outside the 320x240"),
    ({"D1": "[300., 0., 0., 0., 0.]"}, "the rectification scales the image by"),
    ({"R1": EYE, "R2": EYE, "D1": "[300., 0., 0., 0., 0.]",
      "P1": "[277., 0., 159.5, 0., 0., 277., 119.5, 0., 0., 0., 1., 0.]",
      "P2": "[277., 0., 159.5, -33.24, 0., 277., 119.5, 0., 0., 0., 1., 0.]"},
     "left rectification maps only"),
    ({"T": "[0., 0., 0.]"}, "T gives a baseline of 0 m, outside 0.005..5 m"),
    ({"T": "[-120., 0., 0.]"}, "in millimetres"),
    ({"D1": "[" + ", ".join(["0."] * 1000) + "]"}, "D1 declares 1 x 1000 values"),
    ({"R1": EYE, "R2": EYE, "P1": P_ZERO, "P2": P_ZERO}, "P1 focal lengths must be > 0"),
    ({"K1": "'not a matrix'"}, "K1 must be numbers, got text"),
    ({"K1": _mat(100000, 100000, "[1., 2.]")}, "K1 declares 100000 x 100000 values"),
    ({"R": "[1., 0., 0., 0., 2., 0., 0., 0., 1.]"}, "R is not a rotation matrix"),
])
def test_a_bad_calibration_is_refused_naming_the_field(tmp_path: Path, override: dict[str, str],
                                                       words: str) -> None:
    path = _yaml(tmp_path / "bad.yaml", **override)
    with pytest.raises(CalibrationError) as err:
        rect = Rectifier(path)
        rect(np.zeros((240, 320), np.uint8), np.zeros((240, 320), np.uint8))
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_huge_file_is_not_parsed(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_bytes(b"%YAML:1.0\n---\n" + b"#" * (checks.MAX_CALIBRATION_BYTES + 1))
    with pytest.raises(CalibrationError, match="is not a calibration file"):
        Rectifier(path)
