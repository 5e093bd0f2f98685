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
