"""The bundled sample: the contract the end-to-end tests rely on.

Every frame of ``common/datasets/sample`` must give its manifest's expected action when run through
stereo (D = 64) + traversability + fuzzy, and the generator must reproduce it.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.datasets import scenes
from stereonav.common.method.fuzzy import decide
from stereonav.common.method.stereo import StereoParams, compute_disparity
from stereonav.common.method.traversability import traversability

ACTIONS = ["forward"] * 12 + ["right"] * 12 + ["left"] * 12 + ["forward"] * 12 + ["backward"] * 12


@pytest.fixture(scope="module")
def manifest() -> dict:
    return scenes.load_manifest()


def test_package_data(manifest: dict) -> None:
    root = scenes.sample_dir()
    assert root.is_dir() and root.name == "sample"
    files = [p for p in root.rglob("*") if p.is_file()]
    total = sum(p.stat().st_size for p in files)
    assert total < 10 * 1024 * 1024, f"sample is {total / 1e6:.1f} MB"
    lefts = sorted((root / "left").glob("*.png"))
    rights = sorted((root / "right").glob("*.png"))
    assert len(lefts) == len(rights) == len(manifest["frames"]) == 60
    assert [p.name for p in lefts] == [p.name for p in rights]


def test_manifest_consistent(manifest: dict) -> None:
    root = scenes.sample_dir()
    cam = manifest["camera"]
    assert (cam["width"], cam["height"]) == (320, 240)
    assert cam["focal_px"] == 277.0 and cam["baseline_m"] == 0.12
    assert manifest["generator"]["max_disparity"] == 64
    assert scenes.expected_actions(manifest) == ACTIONS
    names = [f["scenario"] for f in manifest["frames"]]
    assert names == [n for n in scenes.SCENARIOS for _ in range(12)]
    for fr in manifest["frames"]:
        assert fr["truth"]["action"] == fr["expected_action"]
        for key in ("left", "right"):
            img = cv2.imread(str(root / fr[key]), cv2.IMREAD_UNCHANGED)
            assert img is not None and img.shape == (240, 320) and img.dtype == np.uint8


def test_ground_truth_regenerates(manifest: dict) -> None:
    """Ground truth is not shipped: regenerate it and check the recorded truth."""
    for i, fr in enumerate(manifest["frames"]):
        gt = scenes.render_disparity(scenes.scene_for_frame(manifest, i))
        truth = scenes.truth_of(gt, manifest["generator"]["max_disparity"])
        assert truth.action == fr["expected_action"], i
        assert truth.to_json() == fr["truth"], i


@pytest.mark.parametrize("index", [0, 17, 30, 41, 59])
def test_generator_reproduces_pixels(manifest: dict, index: int) -> None:
    root = scenes.sample_dir()
    r = scenes.render(scenes.scene_for_frame(manifest, index))
    fr = manifest["frames"][index]
    assert np.array_equal(cv2.imread(str(root / fr["left"]), cv2.IMREAD_UNCHANGED), r.left)
    assert np.array_equal(cv2.imread(str(root / fr["right"]), cv2.IMREAD_UNCHANGED), r.right)


def test_stereo_gives_expected_action_on_every_frame(manifest: dict) -> None:
    root = Path(scenes.sample_dir())
    params = StereoParams(max_disparity=manifest["generator"]["max_disparity"])
    wrong = []
    for fr in manifest["frames"]:
        left = cv2.imread(str(root / fr["left"]), cv2.IMREAD_GRAYSCALE)
        right = cv2.imread(str(root / fr["right"]), cv2.IMREAD_GRAYSCALE)
        disp = compute_disparity(left, right, params)
        t = traversability(disp, params.max_disparity)
        action = decide(t.left_pct, t.center_pct, t.right_pct).action
        if action != fr["expected_action"]:
            wrong.append((fr["index"], fr["expected_action"], action, t))
    assert not wrong
