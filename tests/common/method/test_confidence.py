"""Unknown pixels: the unmatched left band and the left-right check, and what
traversability does with them."""

from __future__ import annotations

import numpy as np
import pytest

from stereonav.common.method.confidence import right_disparity, unknown_mask
from stereonav.common.method.stereo import StereoParams, compute_disparity
from stereonav.common.method.traversability import traversability
from stereonav.common.sim.render import render
from stereonav.common.sim.world import Arena, Box, CameraRig, World

PARAMS = StereoParams(max_disparity=64)


@pytest.fixture(scope="module")
def near_left() -> tuple[object, np.ndarray, np.ndarray]:
    """A tall box close on the left: its left band (x < d) has no counterpart."""
    world = World(Arena(-10, 10, -10, 10), (Box(1.2, 0.9, 0.4, 1.2, 1.5),),
                  camera=CameraRig(noise_std=1.5), seed=2)
    frame = render(world)
    disp = compute_disparity(frame.left, frame.right, PARAMS)
    return frame, disp, unknown_mask(frame.left, frame.right, PARAMS, disparity=disp)


def test_the_unmatched_band_is_unknown_and_good_matches_are_not(near_left) -> None:
    frame, disp, unknown = near_left
    x = np.arange(disp.shape[1])[None, :]
    band = x < frame.disparity                      # truly no counterpart in the right view
    assert band.sum() > 5000
    assert unknown[band].mean() > 0.9
    correct = ~band & (np.abs(disp - frame.disparity) <= 1.0)
    assert unknown[correct].mean() < 0.02


def test_right_disparity_is_the_mirror_of_the_method() -> None:
    rng = np.random.default_rng(4)
    right = rng.integers(0, 256, (60, 160), dtype=np.uint8)
    left = np.roll(right, 7, axis=1)                # left x = right x - 7... so d = 7
    d_r = right_disparity(left, right, StereoParams(max_disparity=16))
    assert np.mean(d_r[20:-20, 20:-30] == 7) > 0.99
    d_l = compute_disparity(left, right, StereoParams(max_disparity=16))
    assert np.mean(d_l[20:-20, 30:-20] == 7) > 0.99
    with pytest.raises(ValueError, match="tolerance"):
        unknown_mask(left, right, StereoParams(max_disparity=16), tolerance=-1)


def test_traversability_counts_unknown_as_near_or_leaves_it_out(near_left) -> None:
    frame, disp, unknown = near_left
    truth = np.clip(np.round(frame.disparity), 0, 63).astype(np.uint8)
    t_true = traversability(truth, 64)
    paper = traversability(disp, 64)
    near = traversability(disp, 64, unknown=unknown)
    ignore = traversability(disp, 64, unknown=unknown, unknown_as="ignore")
    # the paper's map calls the unmatched band far: the left share is 12 points too low
    assert t_true.left_pct - paper.left_pct > 8.0
    assert abs(near.left_pct - t_true.left_pct) < 3.0
    assert abs(ignore.left_pct - t_true.left_pct) < 3.0
    assert ignore.center_pct < 1.0 and near.center_pct < 5.0
    assert traversability(disp, 64, unknown=np.zeros_like(unknown)) == paper


def test_traversability_unknown_by_hand() -> None:
    disp = np.zeros((50, 70), np.uint8)
    disp[:, 5:25] = 40                     # border 5, windows of 20: the left one is near
    unknown = np.zeros(disp.shape, bool)
    unknown[:, 25:45] = True               # the whole centre window unknown
    assert traversability(disp, 64, border=5, unknown=unknown).center_pct == 100.0
    t = traversability(disp, 64, border=5, unknown=unknown, unknown_as="ignore")
    assert (t.left_pct, t.center_pct, t.right_pct) == (100.0, 100.0, 0.0)
    unknown[:, 45:55] = True               # half the right window
    assert traversability(disp, 64, border=5, unknown=unknown).right_pct == 50.0
    assert traversability(disp, 64, border=5, unknown=unknown,
                          unknown_as="ignore").right_pct == 0.0
    with pytest.raises(ValueError, match="unknown_as"):
        traversability(disp, 64, border=5, unknown=unknown, unknown_as="far")
    with pytest.raises(ValueError, match="boolean array"):
        traversability(disp, 64, border=5, unknown=unknown[:10])
