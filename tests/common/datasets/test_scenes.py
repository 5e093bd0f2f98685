"""Synthetic scenes: exact correspondence between the views, exact ground truth, scenarios."""

from __future__ import annotations

import numpy as np
import pytest

from stereonav.common.datasets import scenes
from stereonav.common.datasets.scenes import Box, Scene, SceneCamera, SceneError

CAM = SceneCamera()


def _visible_in_both(r: scenes.Rendered) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ys, xs, d) of left pixels whose partner x - d is in the right image and shows the
    same surface (same disparity there): the non-occluded pixels."""
    h, w = r.disparity.shape
    ys, xs = np.mgrid[0:h, 0:w]
    d = r.disparity.astype(np.float64)
    xr = np.round(xs - d).astype(int)
    inside = xr >= 0
    same = np.zeros_like(inside)
    same[inside] = np.abs(r.right_disparity[ys[inside], xr[inside]] - d[inside]) < 1e-4
    return ys[same], xs[same], d[same]


def test_whole_pixel_surfaces_match_exactly() -> None:
    scene = scenes.scenario_scene("right", 0.5, CAM, seed=3)
    r = scenes.render(scene)
    assert r.left.dtype == np.uint8 and r.left.shape == (240, 320)
    assert r.disparity.dtype == np.float32 and r.right_disparity.shape == (240, 320)
    ys, xs, d = _visible_in_both(r)
    whole = d == np.round(d)
    assert whole.sum() > 30000
    yy, xx, dd = ys[whole], xs[whole], d[whole].astype(int)
    # wall and boxes at whole-pixel disparity: L(x, y) == R(x - d, y), bit for bit
    assert np.array_equal(r.left[yy, xx], r.right[yy, xx - dd])
    # and the texture is not flat: neighbours differ
    assert np.abs(np.diff(r.left.astype(int), axis=1)).mean() > 4


def test_ground_plane_matches_at_sub_pixel_disparity() -> None:
    r = scenes.render(scenes.scenario_scene("open", 0.0, CAM, seed=3))
    cy, h = CAM.cy, CAM.camera_height_m
    for row in (150, 190, 230):
        expected = CAM.baseline_m * (row - cy) / h
        cols = r.disparity[row, 60:260]
        assert np.allclose(cols, expected, atol=1e-5), row  # ground, one disparity per row
        d = float(expected)
        # right(x') == left(x' + d): sample the left row at x' + d by linear interpolation
        xr = np.arange(60, 250, dtype=np.float64)
        left_row = r.left[row].astype(np.float64)
        interp = np.interp(xr + d, np.arange(CAM.width), left_row)
        err = np.abs(interp - r.right[row, 60:250])
        assert np.median(err) < 4.0, (row, np.median(err))
        # whereas a disparity one pixel off matches clearly worse
        off = np.abs(np.interp(xr + d + 1.0, np.arange(CAM.width), left_row) - r.right[row, 60:250])
        assert np.median(off) > 2 * np.median(err)


def test_ground_truth_values_and_occlusion() -> None:
    near = Box(100, 180, 40, top_m=1.0)  # taller than the camera: covers every row
    far = Box(230, 270, 10, top_m=0.3)
    r = scenes.render(Scene(CAM, wall_disparity_px=5, boxes=(near, far), seed=1))
    gt = r.disparity
    assert gt[10, 10] == 5.0  # wall above the horizon
    row = 100
    assert np.all(gt[:, 100:180] == 40.0)
    assert gt[row, 99] == 5.0 and gt[row, 180] == 5.0
    # right view: the box is shifted left by its disparity
    assert np.all(r.right_disparity[row, 60:140] == 40.0) and r.right_disparity[row, 140] == 5.0
    # a left pixel just left of the box is occluded: its partner x - 5 lies on the box
    assert r.right_disparity[row, 95 - 5] == 40.0
    # the far box stands on the ground: its last row is the one above its contact line
    bottom = CAM.cy + CAM.focal_px * CAM.camera_height_m / CAM.depth_of(10)
    last = int(np.ceil(bottom)) - 1
    assert gt[last, 250] == 10.0
    assert gt[last + 1, 250] == pytest.approx(CAM.ground_disparity(last + 1))
    assert gt[last + 1, 250] > 10.0
    # below the horizon, the ground disparity grows toward the bottom
    col = gt[:, 20]
    assert np.all(col[:140] == 5.0) and np.all(np.diff(col[150:]) > 0)
    assert col[239] == pytest.approx(CAM.baseline_m * (239 - CAM.cy) / CAM.camera_height_m)


def test_open_ground_stays_below_threshold() -> None:
    gt = scenes.render_disparity(scenes.scenario_scene("open", 1.0, CAM))
    thr = scenes.threshold_px(64)
    assert thr == pytest.approx(29.647, abs=1e-3)
    inner = gt[20:-20, 20:-20]
    assert inner.max() < 0.7 * thr
    assert gt[-1].max() < thr  # even the lowest row
    assert scenes.auto_camera_height(320, 240, 0.12, 64) == pytest.approx(0.6)
    assert scenes.auto_camera_height(640, 480, 0.12, 64) > 1.0  # D too small for 640 px


EXPECTED = {"open": "forward", "left": "right", "right": "left", "front": "forward",
            "everywhere": "backward"}


@pytest.mark.parametrize("progress", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("name", scenes.SCENARIOS)
def test_scenario_truth(name: str, progress: float) -> None:
    truth = scenes.truth_of(scenes.render_disparity(scenes.scenario_scene(name, progress, CAM)))
    assert truth.action == EXPECTED[name]
    t = (truth.left_pct, truth.center_pct, truth.right_pct)
    # margins: "free" windows far below 20 %, blocked ones far above it
    free = {"open": (0, 1, 2), "left": (2,), "right": (0,), "front": (0, 2), "everywhere": ()}
    for k in range(3):
        if k in free[name]:
            assert t[k] < 5.0, (name, t)
        else:
            assert t[k] > 35.0, (name, t)
    if name == "everywhere":
        assert min(t) > 95.0 and truth.backward > 0.65
    if name in ("open", "front"):  # no rule fires: the defaults of the fuzzy system
        assert truth.angle_deg == 0.0 and truth.backward == pytest.approx(0.5)


@pytest.mark.parametrize(("width", "height", "levels"),
                         [(320, 240, 16), (320, 240, 32), (640, 480, 64), (640, 480, 128)])
def test_scenarios_at_other_sizes_and_levels(width: int, height: int, levels: int) -> None:
    cam = SceneCamera(width, height, scenes.default_focal(width), 0.12,
                      scenes.auto_camera_height(width, height, 0.12, levels))
    for name in scenes.SCENARIOS:
        for progress in (0.0, 1.0):
            scene = scenes.scenario_scene(name, progress, cam, max_disparity=levels)
            gt = scenes.render_disparity(scene)
            assert gt[20:-20, 20:-20].max() < levels
            assert scenes.truth_of(gt, levels).action == EXPECTED[name], (name, progress)


def test_deterministic_and_seeded() -> None:
    a = scenes.render(scenes.scenario_scene("left", 0.3, CAM, seed=5, noise_std=1.5))
    b = scenes.render(scenes.scenario_scene("left", 0.3, CAM, seed=5, noise_std=1.5))
    c = scenes.render(scenes.scenario_scene("left", 0.3, CAM, seed=6, noise_std=1.5))
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert not np.array_equal(a.left, c.left)
    assert np.array_equal(a.disparity, c.disparity)  # the seed changes textures only
    clean = scenes.render(scenes.scenario_scene("left", 0.3, CAM, seed=5))
    noise = a.left.astype(int) - clean.left.astype(int)
    assert 0.8 < noise.std() < 2.2 and abs(noise.mean()) < 0.2


def test_frame_plan() -> None:
    plan = scenes.frame_plan("sequence", 60)
    assert len(plan) == 60
    names = [n for n, _ in plan]
    assert [names.count(n) for n in scenes.SCENARIOS] == [12] * 5
    assert names[:12] == ["open"] * 12 and names[-1] == "everywhere"
    assert plan[12] == ("left", 0.0) and plan[23] == ("left", 1.0)
    assert scenes.frame_plan("front", 1) == [("front", 0.0)]
    assert [n for n, _ in scenes.frame_plan("sequence", 7)] == [
        "open", "left", "right", "right", "front", "everywhere", "everywhere"]
    with pytest.raises(SceneError, match="unknown scenario"):
        scenes.frame_plan("sideways", 3)
    with pytest.raises(SceneError, match="frames"):
        scenes.frame_plan("open", 0)


def test_bad_input() -> None:
    with pytest.raises(SceneError, match="width"):
        SceneCamera(width=10)
    with pytest.raises(SceneError, match="focal_px"):
        SceneCamera(focal_px=-1.0)
    with pytest.raises(SceneError, match="col1"):
        Box(10, 5, 30)
    with pytest.raises(SceneError, match="disparity_px"):
        Box(0, 5, 30.5)  # type: ignore[arg-type]
    with pytest.raises(SceneError, match="wall_disparity_px"):
        Scene(wall_disparity_px=0)
    with pytest.raises(SceneError, match="progress"):
        scenes.scenario_scene("open", 1.5)
    with pytest.raises(SceneError, match="unknown scenario"):
        scenes.scenario_scene("sequence")


def test_manifest_round_trip(tmp_path) -> None:
    plan = scenes.frame_plan("sequence", 5)
    truths = [scenes.truth_of(scenes.render_disparity(scenes.scenario_scene(n, p, CAM, seed=2)))
              for n, p in plan]
    m = scenes.build_manifest(CAM, plan, truths, seed=2, max_disparity=64, scenario="sequence",
                              noise_std=0.0, disparity_format="png16")
    import json

    (tmp_path / "manifest.json").write_text(json.dumps(m))
    loaded = scenes.load_manifest(tmp_path)
    assert scenes.expected_actions(loaded) == ["forward", "right", "left", "forward", "backward"]
    assert loaded["frames"][1]["disparity"] == "disparity/000001.png"
    again = scenes.scene_for_frame(loaded, 2)
    assert again == scenes.scenario_scene("right", 0.0, CAM, seed=2)
    (tmp_path / "manifest.json").write_text('{"format": "other"}')
    with pytest.raises(SceneError, match="not a stereonav-synth manifest"):
        scenes.load_manifest(tmp_path)
    with pytest.raises(SceneError, match="no manifest"):
        scenes.load_manifest(tmp_path / "nowhere")


def test_sample_pairs_are_the_manifests_frames_gray_and_resized_on_request():
    manifest = scenes.load_manifest()
    full = scenes.sample_pairs()
    assert len(full) == len(manifest["frames"]) == 60
    left, right = full[0]
    assert left.dtype == np.uint8 and left.ndim == 2 and left.shape == right.shape
    small = scenes.sample_pairs((left.shape[1] // 2, left.shape[0] // 2))
    assert small[0][0].shape == (left.shape[0] // 2, left.shape[1] // 2)
    # same size asked: the very pixels, not a resampled copy
    same = scenes.sample_pairs((left.shape[1], left.shape[0]))
    assert np.array_equal(same[7][1], full[7][1])
