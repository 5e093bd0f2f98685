"""The roofline's useful-work count and the machine's measured multiply-add peak."""

from __future__ import annotations

import pytest

from stereonav.common.method import roofline, stereo


def test_useful_work_is_38_multiply_adds_per_pixel_and_disparity_for_the_paper():
    params = stereo.StereoParams(max_disparity=64)
    assert roofline.multiply_adds_per_pixel_disparity(params) == 38
    assert roofline.multiply_adds(640, 480, params) == 640 * 480 * 64 * 38
    small = stereo.StereoParams(max_disparity=16, window=5)
    assert roofline.multiply_adds(100, 10, small) == 100 * 10 * 16 * 10


def test_peak_is_a_positive_rate_that_grows_with_nothing_but_the_machine():
    first = roofline.peak_multiply_adds(0.005)
    second = roofline.peak_multiply_adds(0.02)
    # at least 100 M multiply-adds/s: any machine with a vector unit, even shared
    assert first > 1e8 and second > 1e8


def test_a_peak_sample_counts_its_work_by_wall_and_cpu_time():
    sample = roofline.measure_peak(0.01)
    assert sample.multiply_adds > 0 and sample.wall_s > 0 and sample.cpu_s > 0
    assert sample.per_s == pytest.approx(sample.multiply_adds / sample.wall_s)
    assert sample.per_cpu_s == pytest.approx(sample.multiply_adds / sample.cpu_s)


def _pair(h: int, w: int, d: int) -> tuple:
    import numpy as np

    rng = np.random.default_rng(3)
    base = rng.integers(0, 256, (h, w + d), dtype=np.uint8)
    return base[:, d // 2 : d // 2 + w].copy(), base[:, :w].copy()


def test_the_staged_kernel_with_every_stage_is_the_exact_kernel_and_a_missing_stage_skips():
    import numpy as np

    kernels = stereo._kernels()
    if kernels is None:
        pytest.skip("numba not installed")
    left, right = _pair(45, 150, 40)
    params = stereo.StereoParams(max_disparity=40)
    el, er = stereo.enhance(left), stereo.enhance(right)
    full = stereo._disparity_numba(kernels, el, er, params)
    assert np.array_equal(stereo._disparity_numba(kernels, el, er, params, kernels.STAGE_ALL),
                          full)
    assert np.array_equal(stereo.compute_disparity(left, right, params), full)
    weights = np.zeros(19, np.float32)
    weights[:] = stereo.aggregation_weights(19)
    buf = np.zeros(kernels.wta_scratch_floats(45, 150, 40), np.float32)
    for mask in (kernels.STAGE_ALL & ~kernels.STAGE_OUTPUT,
                 (kernels.STAGE_ALL | kernels.STAGE_IN_L1) & ~kernels.STAGE_OUTPUT):
        out = np.full((45, 150), 200, np.uint8)  # no output stage: untouched
        kernels.wta_stage_tasks(el, er, 40, weights, np.float32(10.2), 1, out, mask, buf, 0, 1)
        assert (out == 200).all()
    out = np.full((45, 150), 200, np.uint8)  # every stage of one band: the map
    kernels.wta_stage_tasks(el, er, 40, weights, np.float32(10.2), 1, out, kernels.STAGE_ALL,
                            buf, 0, 1)
    assert np.array_equal(out, full)


def test_a_stage_profile_splits_the_frame_and_counts_in_peak_slots():
    if stereo._kernels() is None:
        pytest.skip("numba not installed")
    left, right = _pair(40, 120, 32)
    prof = roofline.stage_profile(left, right, stereo.StereoParams(max_disparity=32), runs=2)
    assert set(prof.stages_cpu_s) == set(roofline.STAGES)
    assert set(prof.cached_cpu_s) == {"costs", "vertical", "horizontal", "aggregation"}
    assert all(v >= 0 for v in [*prof.stages_cpu_s.values(), *prof.cached_cpu_s.values()])
    assert prof.frame_cpu_s > 0 and prof.peak_per_cpu_s > 1e8 and prof.runs == 2
    assert prof.useful == 38 and (prof.width, prof.height, prof.max_disparity) == (120, 40, 32)
    # a slot is one multiply-add at the peak rate per pixel and disparity
    assert prof.slots(1.0) == pytest.approx(prof.peak_per_cpu_s / (120 * 40 * 32))
    assert prof.share == pytest.approx(38 / prof.slots(prof.frame_cpu_s))
    assert prof.ceiling > 0 and prof.aggregation_ceiling > 0


@pytest.mark.parametrize(("params", "words"), [
    (stereo.StereoParams(max_disparity=32, window=9), "19-tap kernel only"),
    (stereo.StereoParams(max_disparity=32, precision="fast"), "precision must be exact"),
])
def test_a_stage_profile_of_another_kernel_is_refused_plainly(params, words):
    if stereo._kernels() is None:
        pytest.skip("numba not installed")
    left, right = _pair(30, 100, 32)
    with pytest.raises(stereo.StereoError, match=words):
        roofline.stage_profile(left, right, params, runs=1)
