"""The view frame: colour map scale, windows, arrow direction, words, layout."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from stereonav.common.media import render
from stereonav.common.method import traversability
from stereonav.common.wire import messages

W, H = 200, 120


def _direction(action: str, angle: float, **kw: object) -> messages.Direction:
    fields: dict[str, object] = dict(robot="r", seq=7, stamp_ns=1, angle_deg=angle,
                                     backward=0.5, action=action, left_pct=10.0,
                                     center_pct=85.0, right_pct=45.0, latency_ms=33.0)
    fields.update(kw)
    return messages.Direction(**fields)  # type: ignore[arg-type]


def test_8bit_scale_is_d_times_255_over_d_minus_1() -> None:
    disp = np.array([[0, 1, 31, 63]], np.uint8)
    np.testing.assert_array_equal(render.disparity_to_8bit(disp, 64), [[0, 4, 125, 255]])
    assert render.disparity_to_8bit(np.array([[200]], np.uint8), 64)[0, 0] == 255
    with pytest.raises(ValueError):
        render.disparity_to_8bit(np.zeros((2, 2, 2), np.uint8), 64)


def test_colormap_near_is_red_far_is_blue() -> None:
    disp = np.array([[0, 63]], np.uint8)
    cmap = render.disparity_colormap(disp, 64)
    far, near = cmap[0, 0].astype(int), cmap[0, 1].astype(int)
    assert far[0] > far[2] and near[2] > near[0]          # BGR


def test_one_colour_map_with_a_legend_in_the_bottom_frame() -> None:
    """The view used jet and disparity-image turbo, with no legend: now turbo for both, and
    the scale (far 0 ... D - 1 px near) drawn where the windows never look."""
    assert render.COLORMAP == cv2.COLORMAP_TURBO     # disparity-image's default too
    disp = np.full((H, W), 30, np.uint8)
    view = render.render_view(None, disp, 64, _direction("forward", 0.0), min_width=W)
    panel = view[:H, W:]
    border = traversability.DEFAULT_BORDER
    row = panel[H - border // 2]
    ramp = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[None, :], cv2.COLORMAP_TURBO)[0]
    hits = [int(np.argmin(np.abs(ramp.astype(int) - px.astype(int)).sum(axis=1)))
            for px in row if np.abs(ramp.astype(int) - px.astype(int)).sum(axis=1).min() < 6]
    assert len(hits) > W // 3 and hits[0] < 10 and hits[-1] > 245     # far -> near, in order
    assert hits == sorted(hits)
    # inside the frame the map is untouched
    np.testing.assert_array_equal(panel[H // 2, W // 2],
                                  render.disparity_colormap(disp, 64)[0, 0])


def test_draw_windows_dims_the_frame_and_outlines_each_window() -> None:
    img = np.full((H, W, 3), 200, np.uint8)
    render.draw_windows(img, (10.0, 50.0, 90.0))
    assert (img[5, 5] < 100).all() and (img[H - 3, W - 3] < 100).all()   # dimmed frame
    wins = traversability.windows(W, H)
    for (x0, y0, _x1, _y1), expect in zip(wins, ((40, 220), (40, 220), (40, 40)), strict=True):
        line = img[(y0 + _y1) // 2, x0]
        assert tuple(line[:2]) == expect                    # green .. yellow .. red (BGR)
    inner = img[H // 2, (wins[0][0] + wins[0][2]) // 2]
    assert (inner == 200).all()                             # window inside untouched


def test_window_colours_follow_the_fuzzy_ramp() -> None:
    green, yellow, red = (render._pct_colour(p) for p in (5.0, 50.0, 95.0))
    assert green == (40, 220, 80) and red == (40, 40, 255)
    assert yellow[1] > 150 and yellow[2] > 200


@pytest.mark.parametrize(("angle", "side"), [(-25.0, "left"), (0.0, "centre"), (25.0, "right")])
def test_arrow_points_where_the_angle_says(angle: float, side: str) -> None:
    img = np.zeros((H, W, 3), np.uint8)
    render.draw_arrow(img, angle, "forward" if side == "centre" else side)
    ys, xs = np.nonzero(img.any(axis=2))
    tip_x = xs[ys == ys.min()].mean()                      # highest drawn pixels = the tip
    # the arrow is 0.4 H long from the bottom centre: tip offset 0.4 H sin(angle)
    assert tip_x - W / 2 == pytest.approx(0.4 * H * np.sin(np.radians(angle)), abs=4)
    assert ys.min() < H * 0.6                              # it points up (ahead)


def test_backward_arrow_points_down_and_stop_draws_a_cross() -> None:
    img = np.zeros((H, W, 3), np.uint8)
    render.draw_arrow(img, -2.6, "backward")
    ys, xs = np.nonzero(img[:, :, 2] > 150)               # red
    assert ys.max() > H * 0.7 and abs(xs.mean() - W / 2) < 4
    cross = np.zeros((H, W, 3), np.uint8)
    render.draw_arrow(cross, 0.0, "stop")
    ys, xs = np.nonzero(cross.any(axis=2))
    assert abs(ys.mean() - H / 2) < 3 and abs(xs.mean() - W / 2) < 3


def test_action_words() -> None:
    assert render.action_words("left") == "TURN LEFT"
    assert render.action_words("backward") == "MOVE BACKWARDS"
    assert render.action_words("stop", stale=True, reason="no pairs") == "STOP (stale: no pairs)"


def test_the_status_line_steers_in_rep_103_signs() -> None:
    """+ turns left, as cmd_vel's angular.z (the Direction's angle_deg is + right)."""
    left = messages.Direction("r", 3, 1, -17.1, 0.2, "left", 1.0, 80.0, 40.0, 12.5)
    right = messages.Direction("r", 4, 1, 20.0, 0.2, "right", 1.0, 80.0, 40.0, 9.0)
    assert render.details_line(left) == "steer +17.1 deg left   latency 12 ms   seq 3"
    assert render.details_line(right).startswith("steer -20.0 deg right")


def test_the_backward_bar_is_labelled() -> None:
    """Text under the move-backwards bar (bottom right) says what it is; without a
    decision there is no bar and no label."""
    rng = np.random.default_rng(0)
    left = rng.integers(0, 255, (240, 320), dtype=np.uint8)
    disp = np.zeros((240, 320), np.uint8)
    d = messages.Direction("r", 3, 1, 0.0, 0.72, "backward", 1.0, 80.0, 40.0, 12.5)
    with_bar = render.render_view(left, disp, 64, d)
    without = render.render_view(left, disp, 64, None)
    x0 = int(640 * 0.72)
    under_bar = (slice(240 + (with_bar.shape[0] - 240) // 2, None), slice(x0, 640))
    assert (with_bar[under_bar] > 200).sum() > 100       # the label's letters
    assert (without[under_bar] > 200).sum() == 0


def test_render_view_layout_and_panels() -> None:
    rng = np.random.default_rng(1)
    left = rng.integers(0, 256, (H, W), dtype=np.uint8)
    disp = np.zeros((H, W), np.uint8)
    disp[:, W // 2:] = 63
    view = render.render_view(left, disp, 64, _direction("left", -17.1), min_width=W)
    assert view.dtype == np.uint8 and view.shape[1] == 2 * W and view.shape[0] > H + 40
    # left panel is the gray image (where nothing is drawn)
    np.testing.assert_array_equal(view[60, 5], [left[60, 5]] * 3)
    # right panel is the colour map: far (blue) on the left half, near (red) on the right half
    cmap = render.disparity_colormap(disp, 64)
    np.testing.assert_array_equal(view[60, W + 60], cmap[60, 60])
    np.testing.assert_array_equal(view[60, W + 150], cmap[60, 150])
    # the status bar has text in the action colour (TURN LEFT: yellow)
    bar = view[H:, : W]
    assert (np.abs(bar.astype(int) - render.action_colour("left")).sum(axis=2) < 60).sum() > 30


def test_render_view_without_inputs_and_with_resize() -> None:
    blank = render.render_view(None, None, 64, None, size=(160, 100), min_width=160)
    assert blank.shape[1] == 320 and blank.shape[0] > 100
    bigger = np.zeros((2 * H, 2 * W), np.uint8)
    view = render.render_view(bigger, np.zeros((H, W), np.uint8), 64,
                              {"action": "forward", "angle_deg": 0.0, "backward": 0.5,
                               "left_pct": 0, "center_pct": 0, "right_pct": 0,
                               "latency_ms": 1, "seq": 1}, min_width=W)
    assert view.shape[1] == 2 * W


def test_small_maps_are_enlarged_whole_times_for_readable_text() -> None:
    disp = (np.arange(96 * 72).reshape(72, 96) % 64).astype(np.uint8)
    view = render.render_view(None, disp, 64, None)            # min_width 320 -> zoom 4
    assert view.shape[1] == 2 * 384
    cmap = render.disparity_colormap(disp, 64)
    # inside the windows (not on an outline), each map pixel is a sharp 4x4 block
    np.testing.assert_array_equal(view[4 * 30 + 1, 384 + 4 * 30 + 2], cmap[30, 30])
    np.testing.assert_array_equal(view[4 * 40 + 3, 384 + 4 * 50], cmap[40, 50])


def test_encode_jpeg() -> None:
    data = render.encode_jpeg(np.zeros((8, 8, 3), np.uint8))
    assert data[:2] == b"\xff\xd8"


def test_the_scan_panel_puts_left_obstacles_left_and_unknown_apart() -> None:
    ranges = np.full(61, np.inf, np.float32)
    ranges[50:55] = 1.0               # +0.33 .. +0.4 rad: to the left, 1 m away
    ranges[:10] = np.nan              # the rightmost rays unknown
    scan = messages.Scan("r", 0, 1, -0.5, 1 / 60, 0.2, 2.0, ranges)
    panel = render.draw_scan(320, 240, scan)
    red = (panel[..., 2] > 200) & (panel[..., 1] < 80) & (panel[..., 0] < 80)
    ys, xs = np.nonzero(red)
    assert xs.size > 10 and xs.max() < 160, "left of the centre line"
    # 1 m of 2 m above the camera's point (the panel's bottom centre)
    assert 240 - 12 - ys.mean() == pytest.approx(0.5 * (240 - 24) * math.cos(0.36), rel=0.15)
    grey = (np.abs(panel.astype(int) - render.SCAN_UNKNOWN).sum(axis=2) < 6)
    assert np.nonzero(grey)[1].mean() > 160, "the unknown rays are on the right"
    view = render.render_view(None, np.zeros((60, 80), np.uint8), 64, None, scan=scan)
    assert view.shape[1] == 3 * render.render_view(None, np.zeros((60, 80), np.uint8), 64,
                                                   None).shape[1] // 2
