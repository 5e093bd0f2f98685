"""datasets/evaluation.py: Middlebury-style scores on hand-made maps with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from stereonav.common.datasets.evaluation import (
    EvaluationError,
    check_range,
    decode_ground_truth,
    evaluate,
    from_opencv_fixed,
    score_region,
)


def test_scores_count_invalid_as_bad_and_exclude_it_from_mae_and_density():
    gt = np.array([[10.0, 10.0, 10.0, 10.0, 0.0]])  # last pixel unknown: never evaluated
    disp = np.array([[10.0, 11.5, 13.0, np.nan, 99.0]])
    s = score_region(disp, gt, np.ones(gt.shape, bool))
    assert s.pixels == 4
    assert s.bad[1.0] == pytest.approx(100 * 3 / 4)  # 11.5, 13 and the invalid one
    assert s.bad[2.0] == pytest.approx(100 * 2 / 4)  # 13 and the invalid one
    assert s.mae == pytest.approx((0 + 1.5 + 3) / 3)
    assert s.density == pytest.approx(75.0)


def test_threshold_is_strictly_greater():
    gt = np.full((1, 3), 5.0)
    s = score_region(np.array([[6.0, 4.0, 7.0]]), gt, np.ones((1, 3), bool))
    assert s.bad[1.0] == pytest.approx(100 / 3)  # only 7 is off by more than 1
    assert s.bad[2.0] == 0.0


def test_masks_select_regions_and_default_to_known_gt():
    gt = np.full((2, 2), 4.0)
    disp = np.array([[4.0, 9.0], [4.0, 4.0]])
    nonocc = np.array([[255, 0], [255, 255]], np.uint8)
    ev = evaluate(disp, gt, nonocc)
    assert ev.nonocc.bad[1.0] == 0.0 and ev.nonocc.pixels == 3
    assert ev.all.bad[1.0] == pytest.approx(25.0) and ev.all.pixels == 4
    js = ev.to_jsonable()
    assert js["nonocc"]["bad"] == {"1": 0.0, "2": 0.0} and js["all"]["pixels"] == 4


def test_decode_and_opencv_fixed_point():
    np.testing.assert_allclose(decode_ground_truth(np.array([[0, 16, 40]], np.uint8), 16),
                               [[0.0, 1.0, 2.5]])
    d = from_opencv_fixed(np.array([[-16, 0, 24]], np.int16))
    assert np.isnan(d[0, 0]) and d[0, 1] == 0.0 and d[0, 2] == 1.5


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: decode_ground_truth(np.zeros((2, 2), np.uint8), 0), "scale"),
        (lambda: evaluate(np.zeros((2, 3)), np.ones((2, 2))), "ground truth"),
        (lambda: evaluate(np.zeros((2, 2)), np.ones((2, 2)), np.zeros((3, 3), np.uint8)), "mask"),
        (lambda: evaluate(np.zeros((2, 2)), np.zeros((2, 2))), "no pixel"),
    ],
)
def test_bad_input_raises_evaluation_error(call, words):
    with pytest.raises(EvaluationError) as info:
        call()
    assert words in str(info.value)
    assert isinstance(info.value, ValueError)


def test_check_range_tells_a_missing_scale_from_a_small_range():
    rng = np.random.default_rng(3)
    true = rng.uniform(1, 30, (60, 80))
    estimate = true + rng.normal(0, 0.3, true.shape)
    check_range(estimate, true, 32, 1.0)                        # fits: nothing to say
    near = true.copy()
    near[:2] = 40.0                                             # 2 of 60 rows (3.3 %) beyond
    check_range(estimate, near, 32, 1.0)                        # a few: scored as bad
    with pytest.raises(EvaluationError, match=r"stored scaled; pass --scale 8 "):
        check_range(estimate, true * 8, 32, 1.0)                # stored x8, read as x1
    with pytest.raises(EvaluationError, match=r"wrong scale\? pass --scale 8 "):
        check_range(estimate, true * 8 / 16, 32, 16.0)          # x8 read as x16: in range
    with pytest.raises(EvaluationError, match=r"nearer than the range; pass --max-disparity 32"):
        check_range(np.minimum(estimate, 15), true, 16, 1.0)   # the range is too small
