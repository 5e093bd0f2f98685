from __future__ import annotations

import math

import numpy as np
import pytest

from stereonav.common.method.traversability import (
    Traversability,
    TraversabilityError,
    disparity_from_threshold,
    near_cutoff,
    near_distance_m,
    threshold_from_disparity,
    threshold_from_distance,
    traversability,
    windows,
)

D = 64  # near when d * 255 / 63 > 120, i.e. d >= 30


def test_windows_geometry_320x240():
    # W' = 280, w = 93, one column left over at the right (x = 299)
    assert windows(320, 240) == ((20, 20, 113, 220), (113, 20, 206, 220), (206, 20, 299, 220))


def test_windows_other_border_and_exact_fit():
    assert windows(100, 50, border=5) == ((5, 5, 35, 45), (35, 5, 65, 45), (65, 5, 95, 45))
    assert windows(3, 1, border=0) == ((0, 0, 1, 1), (1, 0, 2, 1), (2, 0, 3, 1))


@pytest.mark.parametrize(("args", "message"), [
    ((42, 100), "need width >= 2 \\* border \\+ 3 = 43"),
    ((100, 40), "need height >= 2 \\* border \\+ 1 = 41"),
    ((100, 100, -1), "border must be an integer >= 0"),
    ((100.0, 100), "width must be an integer"),
])
def test_windows_bad_geometry(args, message):
    with pytest.raises(ValueError, match=message):
        windows(*args)


def test_empty_map_is_fully_traversable():
    disp = np.zeros((240, 320), np.uint8)
    assert traversability(disp, D) == Traversability(0.0, 0.0, 0.0)


def test_obstacle_covering_half_of_left_window():
    disp = np.zeros((240, 320), np.uint8)
    # left window: x 20..112 (93 columns), y 20..219 (200 rows); fill its top 100 rows
    disp[20:120, 20:113] = 40
    t = traversability(disp, D)
    assert t == Traversability(50.0, 0.0, 0.0)


def test_exact_percentages_per_window():
    disp = np.zeros((240, 320), np.uint8)
    disp[20:220, 113:206] = 63           # whole centre window
    disp[20:30, 206:299] = 30            # 10 of 200 rows of the right window, at the cutoff
    disp[20:220, 20:51] = 29             # 31 columns of the left window, just below cutoff
    t = traversability(disp, D)
    assert t.left_pct == 0.0
    assert t.center_pct == 100.0
    assert t.right_pct == pytest.approx(5.0, abs=1e-12)


def test_border_frame_and_leftover_columns_not_counted():
    disp = np.zeros((240, 320), np.uint8)
    disp[:20, :] = 63        # top frame
    disp[220:, :] = 63       # bottom frame
    disp[:, :20] = 63        # left frame
    disp[:, 300:] = 63       # right frame
    disp[:, 299] = 63        # the W' mod 3 = 1 leftover column
    assert traversability(disp, D) == Traversability(0.0, 0.0, 0.0)
    disp[100, 298] = 63      # last counted column of the right window
    t = traversability(disp, D)
    assert t.right_pct == pytest.approx(100.0 / (93 * 200), abs=1e-12)
    assert (t.left_pct, t.center_pct) == (0.0, 0.0)


def test_border_parameter():
    disp = np.full((60, 90), 63, np.uint8)
    disp[10:50, 10:80] = 0
    # a border of 10 excludes all the near pixels; a border of 0 sees them
    assert traversability(disp, D, border=10) == Traversability(0.0, 0.0, 0.0)
    t0 = traversability(disp, D, border=0)
    # windows of 30 columns: left has 10 near columns + 10 rows of frame top/bottom
    assert t0.left_pct == pytest.approx(100.0 * (30 * 60 - 20 * 40) / (30 * 60))
    assert t0.center_pct == pytest.approx(100.0 * (30 * 20) / (30 * 60))


def test_threshold_is_on_the_8bit_view():
    disp = np.zeros((100, 100), np.uint8)
    disp[20:80, 20:40] = 29      # 29 * 255 / 63 = 117.4 -> not near at 120
    disp[20:80, 40:60] = 30      # 30 * 255 / 63 = 121.4 -> near at 120
    # windows with border 20 on 100 px: w = 20: [20,40), [40,60), [60,80)
    t = traversability(disp, D)
    assert t == Traversability(0.0, 100.0, 0.0)
    t = traversability(disp, D, threshold=117.0)
    assert t == Traversability(100.0, 100.0, 0.0)
    t = traversability(disp, D, threshold=121.5)
    assert t == Traversability(0.0, 0.0, 0.0)


def test_threshold_exactly_on_a_level_is_strict():
    # D = 256: the 8-bit view is d itself; d > 120 is near, d == 120 is not
    disp = np.zeros((41, 43), np.uint8)
    disp[20, 20] = 120
    disp[20, 21] = 121
    assert traversability(disp, 256) == Traversability(0.0, 100.0, 0.0)
    disp[20, 21] = 120
    assert traversability(disp, 256) == Traversability(0.0, 0.0, 0.0)


def test_threshold_extremes():
    disp = np.zeros((41, 43), np.uint8)
    disp[20, 20:23] = [0, 1, 63]
    assert traversability(disp, D, threshold=0) == Traversability(0.0, 100.0, 100.0)
    assert traversability(disp, D, threshold=255) == Traversability(0.0, 0.0, 0.0)


def test_near_cutoff_values():
    assert near_cutoff(120, 64) == 30
    assert near_cutoff(120, 16) == 8       # 120 * 15 / 255 = 7.06
    assert near_cutoff(120, 256) == 121
    assert near_cutoff(255, 64) == 64      # nothing is near
    assert near_cutoff(0, 64) == 1


def test_threshold_from_disparity_round_trips_exactly():
    for d_levels in (2, 16, 17, 64, 100, 128, 256):
        for px in range(d_levels):
            thr = threshold_from_disparity(px, d_levels)
            assert near_cutoff(thr, d_levels) == px + 1, (d_levels, px)
            assert disparity_from_threshold(thr, d_levels) == pytest.approx(px)
    assert threshold_from_disparity(29.6, 64) == pytest.approx(29.6 * 255 / 63)


def test_distance_conversions_match_method_example():
    # METHOD: D = 64, 320 px wide, f = 277 px, B = 0.12 m, Thres 120 -> about 1.1 m
    z = near_distance_m(120, 64, 277.0, 0.12)
    assert z == pytest.approx(277 * 0.12 / (120 * 63 / 255))
    assert 1.05 < z < 1.15
    thr = threshold_from_distance(z, 277.0, 0.12, 64)
    assert thr == pytest.approx(120.0)
    # the same at 640 px (f = 554) with D = 128: within 1 %
    assert near_distance_m(120, 128, 554.0, 0.12) == pytest.approx(z, rel=0.01)
    assert near_distance_m(0, 64, 277.0, 0.12) == math.inf
    # 2 m is farther: smaller disparity, smaller threshold
    assert threshold_from_distance(2.0, 277.0, 0.12, 64) == pytest.approx(
        277 * 0.12 / 2.0 * 255 / 63)


def test_distance_threshold_counts_the_right_pixels():
    f, b = 277.0, 0.12
    thr = threshold_from_distance(1.5, f, b, 64)    # d > 22.16 px is near
    disp = np.zeros((41, 43), np.uint8)
    disp[20, 20:23] = [22, 23, 21]
    assert traversability(disp, 64, thr) == Traversability(0.0, 100.0, 0.0)
    assert f * b / 23 < 1.5 < f * b / 22


@pytest.mark.parametrize(("call", "message"), [
    (lambda: threshold_from_distance(0.5, 277, 0.12, 64), "closer than the nearest"),
    (lambda: threshold_from_distance(0, 277, 0.12, 64), "distance_m must be a number > 0"),
    (lambda: threshold_from_distance(1, -277, 0.12, 64), "focal_px must be a number > 0"),
    (lambda: threshold_from_distance(1, 277, math.nan, 64), "baseline_m must be"),
    (lambda: threshold_from_disparity(64, 64), "must be in 0..63 px"),
    (lambda: threshold_from_disparity(-1, 64), "must be in 0..63 px"),
    (lambda: near_distance_m(300, 64, 277, 0.12), "threshold must be a number in 0..255"),
    (lambda: near_cutoff(120, 1), "max_disparity must be an integer >= 2"),
])
def test_helper_errors(call, message):
    with pytest.raises(TraversabilityError, match=message):
        call()


@pytest.mark.parametrize(("disp", "kwargs", "message"), [
    (np.zeros((240, 320), np.uint16), {}, "2-D uint8 array, got uint16"),
    (np.zeros((240, 320, 3), np.uint8), {}, "2-D uint8 array"),
    ([[0, 1]], {}, "2-D uint8 array, got list"),
    (np.zeros((240, 320), np.uint8), {"max_disparity": 1}, "max_disparity must be"),
    (np.zeros((240, 320), np.uint8), {"max_disparity": 64.0}, "max_disparity must be"),
    (np.zeros((240, 320), np.uint8), {"threshold": -1}, "threshold must be a number in 0..255"),
    (np.zeros((240, 320), np.uint8), {"threshold": 256}, "threshold must be"),
    (np.zeros((240, 320), np.uint8), {"threshold": math.nan}, "threshold must be"),
    (np.zeros((400, 320), np.uint8), {"border": 159}, "no room for three windows"),
    (np.zeros((40, 320), np.uint8), {}, "leaves no rows"),
    (np.full((240, 320), 64, np.uint8), {}, "holds 64, above max_disparity - 1 = 63"),
])
def test_bad_input(disp, kwargs, message):
    kwargs = {"max_disparity": D, **kwargs}
    with pytest.raises(ValueError, match=message):
        traversability(disp, **kwargs)


def test_non_contiguous_map_and_random_agreement():
    rng = np.random.default_rng(3)
    big = rng.integers(0, 64, (300, 500), dtype=np.uint8)
    disp = big[::2, ::1][:, 7:400]            # strided view, 150 x 393
    t = traversability(disp, D, threshold=100)
    (x0, y0, x1, y1), (_, _, x2, _), (_, _, x3, _) = windows(393, 150)
    cut = near_cutoff(100, D)
    w = x1 - x0
    expect = [100.0 * np.mean(disp[y0:y1, a:a + w] >= cut) for a in (x0, x1, x2)]
    assert [t.left_pct, t.center_pct, t.right_pct] == pytest.approx(expect, abs=1e-12)
    assert x3 == x0 + 3 * w
