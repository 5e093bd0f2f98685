from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.method import fuzzy, stereo, traversability
from stereonav.tools import cli
from stereonav.tools.inspect import disparity_image

H, W = 240, 320
BACK_D, PATCH_D = 5, 40          # background far, patch near (>= 30 at D = 64)
PATCH = (slice(60, 180), slice(40, 100))    # rows, columns: inside the left window


def _texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    noise = rng.integers(0, 256, (h, w), dtype=np.uint8)
    return cv2.GaussianBlur(noise, (3, 3), 0)


@pytest.fixture(scope="module")
def pair(tmp_path_factory) -> tuple[Path, Path, np.ndarray, np.ndarray]:
    """A textured plane at disparity 5 with a near patch (disparity 40) in the left window.

    Left pixel (x, y) matches right pixel (x - d, y).
    """
    rng = np.random.default_rng(42)
    pad = PATCH_D                          # texture columns left of the right image
    texture = _texture(rng, H, W + pad)    # right image = texture[:, pad:]
    right = np.ascontiguousarray(texture[:, pad:])
    disparity = np.full((H, W), BACK_D)
    disparity[PATCH] = PATCH_D
    cols = np.arange(W)[None, :] - disparity + pad
    left = texture[np.arange(H)[:, None], cols]
    folder = tmp_path_factory.mktemp("pair")
    lp, rp = folder / "left.png", folder / "right.png"
    cv2.imwrite(str(lp), left)
    cv2.imwrite(str(rp), right)
    return lp, rp, left, right


def _run(capsys, argv: list[str]) -> tuple[int, str, str]:
    code = disparity_image.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_json_matches_library_and_sees_the_patch(pair, tmp_path, capsys):
    lp, rp, left, right = pair
    out_png = tmp_path / "disp.png"
    code, out, err = _run(capsys, [str(lp), str(rp), "-o", str(out_png), "--json"])
    assert code == 0, err
    result = json.loads(out)
    for key in ("left_pct", "center_pct", "right_pct", "angle_deg", "backward", "action",
                "width", "height", "max_disparity", "ms"):
        assert key in result
    assert (result["width"], result["height"], result["max_disparity"]) == (W, H, 64)
    assert result["ms"] > 0 and result["warmup_ms"] >= 0

    # the library directly gives the same numbers
    disp = stereo.compute_disparity(left, right, stereo.StereoParams(max_disparity=64))
    trav = traversability.traversability(disp, 64)
    dec = fuzzy.decide(trav.left_pct, trav.center_pct, trav.right_pct)
    assert result["left_pct"] == trav.left_pct
    assert result["center_pct"] == trav.center_pct
    assert result["right_pct"] == trav.right_pct
    assert (result["angle_deg"], result["backward"], result["action"]) == (
        dec.angle_deg, dec.backward, dec.action)

    # the patch covers 60 x 120 of the 93 x 200 left window: 38.7 %
    assert result["left_pct"] == pytest.approx(100 * 60 * 120 / (93 * 200), abs=2.0)
    assert result["center_pct"] < 2.0 and result["right_pct"] < 2.0
    # left obstructed a bit (Large 0.7), centre and right open: nothing fires -> 0, 0.5
    assert result["angle_deg"] == 0.0 and result["backward"] == 0.5
    assert result["action"] == "forward"

    img = cv2.imread(str(out_png), cv2.IMREAD_UNCHANGED)
    assert img.shape == (H, W) and img.dtype == np.uint8
    assert np.array_equal(img, traversability.to_8bit(disp, 64))
    assert img[120, 70] == 162          # round(40 * 255 / 63)
    assert img[120, 200] == 20          # round(5 * 255 / 63)


def test_text_block_and_colormap_with_windows(pair, tmp_path, capsys):
    lp, rp, _, _ = pair
    out_png = tmp_path / "color.png"
    code, out, err = _run(capsys, [str(lp), str(rp), "-o", str(out_png), "--colormap",
                                   "--draw-windows", "--focal-px", "277",
                                   "--baseline-m", "0.12"])
    assert code == 0, err
    assert "T_L " in out and "T_C " in out and "T_R " in out
    assert "action    forward" in out
    assert "near: d >= 30 px (threshold 120, closer than 1.12 m)" in out
    assert f"wrote     {out_png}" in out
    img = cv2.imread(str(out_png), cv2.IMREAD_UNCHANGED)
    assert img.shape == (H, W, 3)
    # window outlines are white: top-left corner of the left window at (20, 20)
    assert img[20, 20].tolist() == [255, 255, 255]
    assert img[20, 113].tolist() == [255, 255, 255]   # left edge of the centre window


def test_jet_colormap_and_obstacle_steering(pair, tmp_path, capsys):
    lp, rp, _, _ = pair
    out_png = tmp_path / "jet.png"
    # with the near threshold at 1 px everything is near but the far plane, d = 5, too
    code, out, _ = _run(capsys, [str(lp), str(rp), "-o", str(out_png), "--cmap", "jet",
                                 "--threshold-px", "4", "--json"])
    assert code == 0
    r = json.loads(out)
    assert r["near_disparity_px"] == 5
    assert min(r["left_pct"], r["center_pct"], r["right_pct"]) > 90
    assert r["action"] == "backward" and r["backward"] > 0.65
    assert cv2.imread(str(out_png)).shape == (H, W, 3)


def test_backward_threshold_and_near_m(pair, capsys):
    lp, rp, _, _ = pair
    code, out, _ = _run(capsys, [str(lp), str(rp), "--threshold-px", "4",
                                 "--backward-threshold", "0.99", "--json"])
    assert code == 0
    assert json.loads(out)["action"] == "forward"      # indicator high, but below 0.99
    # near closer than 1 m at f 277 px, B 0.12 m: d > 33.24 px: only the patch
    code, out, _ = _run(capsys, [str(lp), str(rp), "--near-m", "1.0", "--focal-px", "277",
                                 "--baseline-m", "0.12", "--json"])
    r = json.loads(out)
    assert code == 0 and r["near_disparity_px"] == 34
    assert r["near_distance_m"] == pytest.approx(1.0)
    assert r["left_pct"] > 30 and r["center_pct"] < 2


def test_threshold_zero_counts_every_nonzero_disparity(pair, capsys):
    lp, rp, _, _ = pair
    argv = [str(lp), str(rp), "--threshold", "0", "--focal-px", "277", "--baseline-m", "0.12"]
    code, out, _ = _run(capsys, [*argv, "--json"])
    r = json.loads(out)             # strict JSON: no Infinity
    assert code == 0 and r["near_disparity_px"] == 1 and r["near_distance_m"] is None
    assert r["action"] == "backward"
    code, out, _ = _run(capsys, argv)
    assert "near: d >= 1 px (threshold 0, at any distance)" in out


def test_via_the_dispatcher(pair, capsys):
    lp, rp, _, _ = pair
    assert cli.main(["disparity-image", str(lp), str(rp), "--max-disparity", "48",
                     "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["max_disparity"] == 48


def _error(capsys, argv: list[str]) -> str:
    code, out, err = _run(capsys, argv)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("stereonav disparity-image: ")
    return lines[0]


def test_error_missing_file(pair, tmp_path, capsys):
    _, rp, _, _ = pair
    err = _error(capsys, [str(tmp_path / "nope.png"), str(rp)])
    assert "nope.png: no such file" in err


def test_error_unreadable_file(pair, tmp_path, capsys):
    lp, _, _, _ = pair
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"this is not an image")
    err = _error(capsys, [str(lp), str(junk)])
    assert "right image" in err and "cannot read image" in err


def test_error_different_sizes(pair, tmp_path, capsys):
    lp, _, left, _ = pair
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), left[:, :300])
    err = _error(capsys, [str(lp), str(small)])
    assert "left is 320 x 240 but right is 300 x 240" in err


def test_error_too_narrow_for_d(tmp_path, capsys):
    img = np.random.default_rng(0).integers(0, 256, (100, 70), dtype=np.uint8)
    p = tmp_path / "narrow.png"
    cv2.imwrite(str(p), img)
    err = _error(capsys, [str(p), str(p), "--max-disparity", "64"])
    assert "narrower than max_disparity + window" in err


def test_error_border_too_large(pair, capsys):
    lp, rp, _, _ = pair
    err = _error(capsys, [str(lp), str(rp), "--border", "200"])
    assert "border" in err


@pytest.mark.parametrize(("extra", "message"), [
    (["--threshold", "300"], "threshold must be a number in 0..255"),
    (["--threshold-px", "70"], "disparity threshold must be in 0..63 px"),
    (["--near-m", "1"], "--near-m needs --focal-px and --baseline-m"),
    (["--focal-px", "277"], "give --focal-px and --baseline-m together"),
    (["--focal-px", "-1", "--baseline-m", "0.1"], "focal_px must be a number > 0"),
    (["--near-m", "0.1", "--focal-px", "277", "--baseline-m", "0.12"], "closer than the"),
    (["--max-disparity", "1"], "--max-disparity must be >= 2"),
    (["--backward-threshold", "nan"], "--backward-threshold must be in 0..1, got nan"),
    (["--backward-threshold", "-0.1"], "--backward-threshold must be in 0..1, got -0.1"),
])
def test_error_bad_options(pair, capsys, extra, message):
    lp, rp, _, _ = pair
    assert message in _error(capsys, [str(lp), str(rp), *extra])


def test_error_bad_output(pair, tmp_path, capsys):
    lp, rp, _, _ = pair
    err = _error(capsys, [str(lp), str(rp), "-o", str(tmp_path / "no" / "d.png")])
    assert "does not exist" in err
    err = _error(capsys, [str(lp), str(rp), "-o", str(tmp_path / "d.xyz")])
    assert "unknown image type" in err


TSUKUBA = Path(__file__).resolve().parents[2] / "data" / "middlebury" / "tsukuba"


@pytest.mark.skipif(not (TSUKUBA / "scene1.row3.col3.ppm").exists(),
                    reason="tests/data/middlebury not bundled yet")
def test_tsukuba(tmp_path, capsys):
    out_png = tmp_path / "tsukuba.png"
    code, out, err = _run(capsys, [str(TSUKUBA / "scene1.row3.col3.ppm"),
                                   str(TSUKUBA / "scene1.row3.col4.ppm"), "-o", str(out_png),
                                   "--max-disparity", "16", "--json"])
    assert code == 0, err
    r = json.loads(out)
    assert (r["width"], r["height"]) == (384, 288)
    # the lamp and the head (d >= 8 at D = 16) fill the centre and right, not the left
    assert r["left_pct"] < r["right_pct"] < r["center_pct"]
    assert r["action"] == "left" and r["angle_deg"] < -10
    assert cv2.imread(str(out_png), cv2.IMREAD_UNCHANGED).shape == (288, 384)
