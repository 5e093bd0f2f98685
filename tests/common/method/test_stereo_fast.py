"""``StereoParams(precision="fast")``: the triangle-aggregated opt-in path (docs/method.md
section 1): its numba kernel against its OpenCV model, and its accuracy against the exact
path on the bundled Middlebury pairs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stereonav.common.datasets.evaluation import evaluate
from stereonav.common.method import stereo
from stereonav.common.method.stereo import StereoParams, compute_disparity
from tests.common.method.test_stereo import load_pair, textured_pair

FAST = StereoParams(precision="fast")


def model(left: np.ndarray, right: np.ndarray, params: StereoParams) -> np.ndarray:
    """The fast path's OpenCV model on the same enhanced gray images."""
    lg, rg = stereo.to_gray(left), stereo.to_gray(right)
    if params.enhance:
        lg, rg = stereo.enhance(lg, params.log_sigma), stereo.enhance(rg, params.log_sigma)
    return stereo._disparity_fast_opencv(lg, rg, params)


def test_precision_defaults_to_exact_and_rejects_other_values():
    assert StereoParams().precision == "exact"
    assert stereo.PRECISIONS == ("exact", "fast")
    for bad in ("Fast", "", "approx", None, 1):
        with pytest.raises(ValueError, match="precision must be one of exact, fast"):
            StereoParams(precision=bad)  # type: ignore[arg-type]


def test_triangle_weights_are_two_boxes_convolved():
    w = stereo.triangle_weights(19)
    assert w.tolist() == [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1]
    assert stereo.triangle_weights(5).tolist() == [1, 2, 3, 2, 1]


@pytest.mark.parametrize(
    ("h", "w", "d", "window", "enh", "seed"),
    [
        (40, 90, 16, 19, False, 0),
        (61, 130, 32, 19, True, 1),  # odd height: bands of unequal rows
        (30, 100, 64, 19, False, 2),
        (7, 60, 16, 9, True, 3),  # fewer rows than the box: reflections of reflections
        (50, 120, 48, 15, True, 4),
        (33, 150, 80, 19, True, 5),  # D not a multiple of 16
        (50, 120, 48, 21, True, 6),  # beyond the 16-bit kernel: the OpenCV model itself
    ],
)
def test_numba_kernel_equals_its_opencv_model_bit_for_bit(h, w, d, window, enh, seed):
    left, right = textured_pair(h, w, seed)
    params = StereoParams(max_disparity=d, window=window, enhance=enh, precision="fast")
    assert np.array_equal(compute_disparity(left, right, params), model(left, right, params))


def test_larger_truncation_rounds_the_top_and_equals_the_model():
    left, right = textured_pair(40, 100, 7)
    params = StereoParams(max_disparity=32, truncation=0.5, precision="fast")
    assert stereo.fast_top(params) == round(5 * 0.5 * 255)
    assert np.array_equal(compute_disparity(left, right, params), model(left, right, params))


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_any_thread_count_gives_the_same_fast_map(monkeypatch, threads):
    left, right = textured_pair(97, 160, 8)
    expected = compute_disparity(left, right, FAST)
    monkeypatch.setattr(stereo, "_threads", lambda: threads)
    monkeypatch.setattr(stereo, "FAST_BAND_ROWS", 16)
    assert np.array_equal(compute_disparity(left, right, FAST), expected)


def test_without_numba_the_fast_model_gives_the_same_map(monkeypatch):
    left, right = textured_pair(48, 120, 9)
    expected = compute_disparity(left, right, FAST)
    monkeypatch.setattr(stereo, "_KERNELS", None)
    monkeypatch.setattr(stereo, "_KERNELS_TRIED", True)
    assert np.array_equal(compute_disparity(left, right, FAST), expected)


def test_fast_recovers_the_shift_and_differs_from_exact_only_a_little():
    left, right = textured_pair(80, 160, 10)
    fast = compute_disparity(left, right, StereoParams(max_disparity=16, precision="fast"))
    exact = compute_disparity(left, right, StereoParams(max_disparity=16))
    inner = (slice(12, -12), slice(30, 70))  # left half, away from the borders: d = 3
    assert (fast[inner] == 3).mean() > 0.99
    assert (fast == exact).mean() > 0.95


def test_timed_stages_runs_the_fast_path():
    left, right = textured_pair(40, 100, 11)
    disp, times = stereo.timed_stages(left, right, FAST)
    assert np.array_equal(disp, compute_disparity(left, right, FAST))
    assert set(times) == {"gray", "enhance", "match"}


#: issue 22 item 3: at most this many points more bad pixels than the exact path
BAD_POINTS_MORE = 0.3


@pytest.mark.parametrize(("name", "d"), [("tsukuba", 16), ("venus", 32), ("teddy", 64)])
def test_middlebury_bad_pixels_within_0_3_points_of_the_exact_path(name, d):
    left, right, gt, nonocc, allm = load_pair(name)
    exact = evaluate(compute_disparity(left, right, StereoParams(max_disparity=d)),
                     gt, nonocc, allm)
    fast = evaluate(compute_disparity(left, right, dataclasses.replace(
        FAST, max_disparity=d)), gt, nonocc, allm)
    for t in (1.0, 2.0):
        assert fast.nonocc.bad[t] <= exact.nonocc.bad[t] + BAD_POINTS_MORE, t
        assert fast.all.bad[t] <= exact.all.bad[t] + BAD_POINTS_MORE, t
    assert fast.nonocc.density == 100.0


#: issue 22 item 3: the fast path takes the exact path's action on this share of the
#: bundled sample's frames
SAME_ACTION = 0.98


@pytest.mark.parametrize("size", [
    (320, 240),  # measured: 60 of 60
    pytest.param((640, 480), marks=pytest.mark.slow),  # measured: 59 of 60
])
def test_fast_takes_the_exact_paths_action_on_98_percent_of_the_sample(size):
    from stereonav.common.datasets import scenes
    from stereonav.common.method.decision import decide_from_map

    exact, fast = StereoParams(), FAST
    same = 0
    pairs = scenes.sample_pairs(size)
    for left, right in pairs:
        a = decide_from_map(compute_disparity(left, right, exact), 64)[1].action
        b = decide_from_map(compute_disparity(left, right, fast), 64)[1].action
        same += a == b
    assert same / len(pairs) >= SAME_ACTION, f"{same} of {len(pairs)}"
