"""One pair message -> one disparity message (common/logic/disparity.py)."""

from __future__ import annotations

import numpy as np
import pytest

from stereonav.common.logic.disparity import (
    check_key_robot,
    check_scale,
    downscaled_disparity,
    process_pair,
)
from stereonav.common.method import stereo
from stereonav.common.wire import images, messages
from stereonav.common.wire.messages import Camera, MessageError


def _pair(w: int = 160, h: int = 120, shift: int = 8, seq: int = 3, **kw) -> messages.Pair:
    rng = np.random.default_rng(seq)
    right = rng.integers(0, 256, (h, w + shift), dtype=np.uint8)
    left = right[:, :w].copy()            # left(x) = right(x - shift) over the valid part
    right = right[:, shift:shift + w].copy()
    return images.pair_from_images(left, right, robot="r1", seq=seq, stamp_ns=123_456,
                                     **kw)


def test_process_pair_keeps_identity_and_measures_the_shift():
    cam = Camera(277.0, 0.12)
    pair = _pair(camera=cam)
    params = stereo.StereoParams(max_disparity=16)
    disp = process_pair(pair, params)
    assert (disp.robot, disp.seq, disp.stamp_ns, disp.camera) == ("r1", 3, 123_456, cam)
    assert (disp.width, disp.height, disp.max_disparity) == (160, 120, 16)
    arr = images.disparity_array(disp)
    inner = arr[20:-20, 40:-20]
    assert np.median(inner) == 8
    assert set(disp.timings_ms) == {"decode", "stereo", "view", "total"}
    assert disp.view is not None and disp.view.textured_pct > 50.0
    assert disp.timings_ms["total"] >= disp.timings_ms["stereo"] > 0


def test_process_pair_rejects_images_too_small_for_the_parameters():
    pair = _pair(w=40, h=30)
    with pytest.raises(MessageError) as err:
        process_pair(pair, stereo.StereoParams(max_disparity=64))
    assert err.value.reason == "bad_field"


def test_process_pair_rejects_beyond_max_size():
    with pytest.raises(MessageError) as err:
        process_pair(_pair(), max_size=(100, 100))
    assert err.value.reason == "too_large"


def test_process_pair_unknown_near_marks_what_the_stereo_cannot_match():
    pair = _pair(shift=8)            # left x < 8 has no counterpart in the right image
    params = stereo.StereoParams(max_disparity=16)
    paper = images.disparity_array(process_pair(pair, params))
    near_disp = process_pair(pair, params, unknown="near")
    near = images.disparity_array(near_disp)
    assert "confidence" in near_disp.timings_ms
    changed = near != paper
    assert np.all(near[changed] == 15)                # unknown -> D - 1, nothing else moves
    assert changed[20:-20, :8].mean() > 0.9           # the unmatched band
    assert changed[20:-20, 40:-20].mean() < 0.01      # matched pixels stay as they were
    with pytest.raises(ValueError, match="unknown must be one of paper, near"):
        process_pair(pair, params, unknown="far")


def test_check_key_robot_names_both_robots():
    check_key_robot("pair", "r1", "r1")
    with pytest.raises(MessageError, match="pair of robot 'r2' published on robot 'r1'") as err:
        check_key_robot("pair", "r2", "r1")
    assert err.value.reason == "bad_field"


@pytest.mark.parametrize("scale", [0.5, 0.25])
def test_a_downscaled_pair_gives_a_full_size_map_in_full_resolution_units(scale):
    pair = _pair(w=320, h=120, shift=16)
    params = stereo.StereoParams(max_disparity=32)
    disp = process_pair(pair, params, scale=scale)
    assert (disp.width, disp.height, disp.max_disparity) == (320, 120, 32)
    arr = images.disparity_array(disp)
    assert np.median(arr[30:-30, 80:-40]) == 16   # the shift, as at full resolution
    assert arr.max() <= 31 and set(np.unique(arr)) <= set(range(0, 32, round(1 / scale)))


def test_downscaled_disparity_at_scale_1_is_the_exact_map():
    left, right = images.pair_images(_pair())
    params = stereo.StereoParams(max_disparity=16)
    assert np.array_equal(downscaled_disparity(left, right, params, 1.0),
                          stereo.compute_disparity(left, right, params))


def test_only_the_listed_scales_are_taken():
    assert check_scale(0.5) == 0.5
    for bad in (0.3, 0.0, 2.0):
        with pytest.raises(ValueError, match=r"one of 1, 0\.5, 0\.25"):
            check_scale(bad)
    with pytest.raises(ValueError):
        process_pair(_pair(), stereo.StereoParams(max_disparity=16), scale=0.3)
