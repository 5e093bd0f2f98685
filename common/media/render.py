"""Drawing the stereonav view of one frame (pure numpy/OpenCV, BGR uint8 images).

The view is the left image (with the steering arrow) beside the disparity colour map (with
the excluded 20 px frame dimmed, the three windows and their percentages, and a legend of
the colour map in the bottom frame: far = 0 px, near = D - 1 px), above a status
bar that says the action in words, the steering (REP 103 signs: + left), the labelled
move-backwards indicator bar (its 0.65 threshold marked) and the latency.
When a scan is given (a ``messages.Scan`` or a perception ``Scan``), a third panel shows
it from above: the camera at the bottom centre, range rings every metre, each ray green
where seen free, grey where unknown, and a red point at each obstacle.
Used by ``stereonav view`` (video, PNGs, live page) and by the Foxglove channels of
``stereonav record``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from stereonav.common.method import traversability

log = logging.getLogger(__name__)

#: one colour map everywhere (the view, the live page, Foxglove, ``disparity-image``):
#: turbo, dark blue = far (small disparity), dark red = near; a legend says so in the view
COLORMAP = cv2.COLORMAP_TURBO
BACKWARD_THRESHOLD = 0.65         # the indicator above which the robot moves backwards
FONT = cv2.FONT_HERSHEY_SIMPLEX

_ACTION_WORDS = {
    "forward": "FORWARD",
    "left": "TURN LEFT",
    "right": "TURN RIGHT",
    "backward": "MOVE BACKWARDS",
    "stop": "STOP",
}
_ACTION_COLOURS = {                # BGR
    "forward": (80, 200, 80),
    "left": (40, 200, 230),
    "right": (40, 200, 230),
    "backward": (60, 60, 235),
    "stop": (40, 40, 220),
}


def action_words(action: str, *, stale: bool = False, reason: str = "") -> str:
    """The action as the view writes it: ``TURN LEFT``, ``STOP (stale: no pairs)``..."""
    words = _ACTION_WORDS.get(action, action.upper())
    if stale:
        words = f"{words} (stale{': ' + reason if reason else ''})"
    return words


def action_colour(action: str) -> tuple[int, int, int]:
    return _ACTION_COLOURS.get(action, (200, 200, 200))


def disparity_to_8bit(disp: np.ndarray, max_disparity: int) -> np.ndarray:
    """The disparity map as the 8-bit image the thresholds apply to: d * 255 / (D - 1)."""
    disp = np.asarray(disp)
    if disp.ndim != 2:
        raise ValueError(f"disparity must be a HxW array, got shape {disp.shape}")
    if int(max_disparity) < 2:
        raise ValueError(f"max_disparity must be >= 2, got {max_disparity}")
    scaled = disp.astype(np.float32) * (255.0 / (int(max_disparity) - 1))
    return np.clip(np.rint(scaled), 0, 255).astype(np.uint8)


def disparity_colormap(disp: np.ndarray, max_disparity: int) -> np.ndarray:
    """A BGR colour map of a disparity map (turbo on the 8-bit scale: red = near)."""
    return cv2.applyColorMap(disparity_to_8bit(disp, max_disparity), COLORMAP)


def to_bgr(image: np.ndarray) -> np.ndarray:
    """A contiguous BGR uint8 copy of a gray (HxW) or BGR (HxWx3) image."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"image must be uint8, got {image.dtype}")
    if image.ndim == 2:
        return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    if image.ndim == 3 and image.shape[2] == 3:
        return np.ascontiguousarray(image).copy()
    if image.ndim == 3 and image.shape[2] == 1:
        return cv2.cvtColor(image[:, :, 0], cv2.COLOR_GRAY2BGR)
    raise ValueError(f"image must be HxW or HxWx3, got shape {image.shape}")


def _scale(width: int) -> float:
    return max(0.35, min(1.2, width / 700.0))


def put_text(img: np.ndarray, text: str, org: tuple[int, int], scale: float,
             colour: tuple[int, int, int] = (255, 255, 255), *, thickness: int = 1,
             background: tuple[int, int, int] | None = (0, 0, 0), anchor: str = "left") -> None:
    """Text with an optional filled box behind it; ``anchor`` left|centre of ``org``."""
    (tw, th), base = cv2.getTextSize(text, FONT, scale, thickness)
    x, y = int(org[0]), int(org[1])
    if anchor == "centre":
        x -= tw // 2
    if background is not None:
        pad = max(1, round(3 * scale))
        cv2.rectangle(img, (x - pad, y - th - pad), (x + tw + pad, y + base + pad - 1),
                      background, cv2.FILLED)
    cv2.putText(img, text, (x, y), FONT, scale, colour, thickness, cv2.LINE_AA)


def _pct_colour(pct: float) -> tuple[int, int, int]:
    """Green at <= 20 % (traversable), red at >= 80 %, through yellow (the fuzzy ramp)."""
    t = min(1.0, max(0.0, (pct - 20.0) / 60.0))
    if t < 0.5:
        return (40, 220, round(80 + 2 * t * 175))
    return (40, round(220 * (1.0 - (t - 0.5) * 2) + 40 * (t - 0.5) * 2), 255)


def draw_windows(img: np.ndarray, pcts: Sequence[float] | None, *,
                 border: int = traversability.DEFAULT_BORDER, zoom: int = 1) -> None:
    """In place: dim the excluded frame, outline the three windows, write their percentages.

    ``zoom``: the image is the disparity map enlarged ``zoom`` times (windows are computed
    at the map's own size, then scaled)."""
    h, w = img.shape[:2]
    try:
        wins = [tuple(v * zoom for v in win)
                for win in traversability.windows(w // zoom, h // zoom, border)]
    except ValueError:
        log.debug("image %dx%d too small for windows with border %d", w, h, border)
        return
    b = border * zoom
    if b > 0:
        mask = np.ones((h, w), bool)
        mask[b:h - b, b:w - b] = False
        img[mask] = (img[mask] * 0.35).astype(np.uint8)
    scale = _scale(w) * 1.1
    thick = max(1, round(w / 400))
    for i, (x0, y0, x1, y1) in enumerate(wins):
        colour = (255, 255, 255) if pcts is None else _pct_colour(float(pcts[i]))
        cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), colour, thick)
        if pcts is not None:
            label = f"{float(pcts[i]):.1f}%"
            (_, th), _ = cv2.getTextSize(label, FONT, scale, 1)
            put_text(img, label, ((x0 + x1) // 2, y0 + th + 2 * thick + 4), scale, colour,
                     anchor="centre")


def draw_legend(img: np.ndarray, max_disparity: int, *,
                border: int = traversability.DEFAULT_BORDER, zoom: int = 1) -> None:
    """In place: the colour scale, 0 (far) to D - 1 px (near), in the bottom frame of the
    disparity panel (outside the windows, where nothing is judged); skipped when the frame
    is too thin to read."""
    h, w = img.shape[:2]
    b = border * zoom
    if b < 12 or w < 160:
        return
    scale = _scale(w) * 0.9
    far, near = "far 0", f"{int(max_disparity) - 1} px near"
    (fw, th), _ = cv2.getTextSize(far, FONT, scale, 1)
    (nw, _), _ = cv2.getTextSize(near, FONT, scale, 1)
    x0, x1 = fw + 12, w - nw - 12
    if x1 - x0 < 32:
        return
    y0, y1 = h - b + b // 4, h - b // 4
    ramp = np.linspace(0, 255, x1 - x0).astype(np.uint8)[None, :]
    img[y0:y1, x0:x1] = cv2.applyColorMap(np.repeat(ramp, y1 - y0, axis=0), COLORMAP)
    mid = (y0 + y1) // 2 + th // 2
    put_text(img, far, (6, mid), scale, (230, 230, 230), background=None)
    put_text(img, near, (x1 + 6, mid), scale, (230, 230, 230), background=None)


def draw_arrow(img: np.ndarray, angle_deg: float, action: str) -> None:
    """In place: the steering arrow from the bottom centre (0 = ahead, -30 = left)."""
    h, w = img.shape[:2]
    colour = action_colour(action)
    thick = max(2, round(w / 120))
    base = (w // 2, h - max(6, h // 20))
    length = 0.4 * h
    if action == "stop":
        r = int(0.12 * min(w, h))
        c = (w // 2, h // 2)
        cv2.line(img, (c[0] - r, c[1] - r), (c[0] + r, c[1] + r), colour, thick, cv2.LINE_AA)
        cv2.line(img, (c[0] - r, c[1] + r), (c[0] + r, c[1] - r), colour, thick, cv2.LINE_AA)
        return
    if action == "backward":
        start = (w // 2, int(h * 0.45))
        end = (w // 2, int(h * 0.45 + length * 0.8))
    else:
        theta = math.radians(float(angle_deg))
        start = base
        end = (round(base[0] + length * math.sin(theta)),
               round(base[1] - length * math.cos(theta)))
    cv2.arrowedLine(img, start, end, (0, 0, 0), thick + 2, cv2.LINE_AA, tipLength=0.25)
    cv2.arrowedLine(img, start, end, colour, thick, cv2.LINE_AA, tipLength=0.25)


def details_line(direction: Any) -> str:
    """``steer +17.1 deg left   latency 12 ms   seq 3``: the steering in REP 103's signs
    (+ turns left, as cmd_vel's angular.z; the Direction's ``angle_deg`` is + right)."""
    steer = -float(_get(direction, "angle_deg", 0.0))
    side = " left" if steer > 0.05 else " right" if steer < -0.05 else ""
    return (f"steer {steer:+.1f} deg{side}   "
            f"latency {float(_get(direction, 'latency_ms', 0.0)):.0f} ms   "
            f"seq {_get(direction, 'seq', '?')}")


SCAN_FREE = (60, 140, 60)            # BGR: seen free
SCAN_UNKNOWN = (70, 70, 70)          # unknown (NaN)
SCAN_CLEAR = (120, 120, 120)         # the ray up to an obstacle
SCAN_HIT = (40, 40, 240)             # the obstacle


def draw_scan(width: int, height: int, scan: Any) -> np.ndarray:
    """A top-down panel of a scan (``angle_min_rad``, ``angle_increment_rad``,
    ``range_max_m``, ``ranges_m``): x forward is up, positive angles (left) to the left."""
    img = np.full((height, width, 3), 24, np.uint8)
    ranges = np.asarray(scan.ranges_m, np.float64)
    n = ranges.size
    range_max = float(scan.range_max_m)
    margin = max(8, height // 20)
    origin = (width / 2.0, height - margin)
    half_fov = max(abs(scan.angle_min_rad),
                   abs(scan.angle_min_rad + (n - 1) * scan.angle_increment_rad), 1e-3)
    # the fan fits the panel: up to range_max ahead, and sideways at its widest angle
    side = max(math.sin(min(half_fov, math.pi / 2)), 1e-3)
    px_per_m = min((height - 2 * margin) / range_max, (width / 2 - margin) / (range_max * side))
    angles = scan.angle_min_rad + scan.angle_increment_rad * np.arange(n)
    dx, dy = -np.sin(angles), -np.cos(angles)           # image x right, y down

    def point(r: np.ndarray) -> np.ndarray:
        return np.stack([origin[0] + r * px_per_m * dx, origin[1] + r * px_per_m * dy],
                        axis=1).round().astype(np.int32)

    far = point(np.full(n, range_max))
    hit = np.isfinite(ranges)
    ends = point(np.where(hit, ranges, range_max))
    o = (round(origin[0]), round(origin[1]))
    thick = 1 if n > width / 2 else 2
    for i in range(n):
        colour = SCAN_CLEAR if hit[i] else SCAN_FREE if ranges[i] > 0 else SCAN_UNKNOWN
        cv2.line(img, o, (int(ends[i, 0]), int(ends[i, 1])), colour, thick)
    for metre in range(1, int(range_max) + 1):          # range rings, every metre
        radius = round(metre * px_per_m)
        cv2.ellipse(img, o, (radius, radius), -90.0, -math.degrees(half_fov),
                    math.degrees(half_fov), (110, 110, 110), 1, cv2.LINE_AA)
        put_text(img, f"{metre} m", (o[0] + 4, o[1] - radius - 2), _scale(width) * 0.7,
                 (170, 170, 170), background=None)
    cv2.polylines(img, [far[[0, -1]].reshape(-1, 1, 2)], False, (90, 90, 90), 1)
    dot = max(2, round(width / 160))
    for x, y in ends[hit]:
        cv2.circle(img, (int(x), int(y)), dot, SCAN_HIT, cv2.FILLED)
    cv2.circle(img, o, dot + 2, (230, 230, 230), cv2.FILLED)
    finite = ranges[hit]
    label = (f"scan {n} rays  nearest {finite.min():.2f} m" if finite.size
             else f"scan {n} rays  no obstacle")
    put_text(img, label, (6, int(18 * _scale(width)) + 4), _scale(width), (255, 255, 255))
    free = float(np.isposinf(ranges).mean()) * 100.0
    unknown = float(np.isnan(ranges).mean()) * 100.0
    put_text(img, f"free {free:.0f}%  unknown {unknown:.0f}%",
             (6, int(40 * _scale(width)) + 6), _scale(width) * 0.85, (220, 220, 220),
             background=None)
    return img


def unknown_scan_like(scan: Any) -> Any:
    """A copy of ``scan`` with every ray unknown (NaN): drawn for a frame whose scan is
    missing, so a run with scans keeps its three panels."""
    import dataclasses

    return dataclasses.replace(scan, ranges_m=np.full(np.asarray(scan.ranges_m).size,
                                                      np.nan, np.float32))


def _placeholder(width: int, height: int, text: str) -> np.ndarray:
    img = np.full((height, width, 3), 48, np.uint8)
    put_text(img, text, (width // 2, height // 2), _scale(width), (200, 200, 200),
             background=None, anchor="centre")
    return img


def _get(direction: Any, name: str, default: Any = None) -> Any:
    if direction is None:
        return default
    if isinstance(direction, dict):
        return direction.get(name, default)
    return getattr(direction, name, default)


def render_view(
    left: np.ndarray | None,
    disp: np.ndarray | None,
    max_disparity: int,
    direction: Any = None,
    *,
    border: int = traversability.DEFAULT_BORDER,
    title: str = "",
    size: tuple[int, int] | None = None,
    min_width: int = 320,
    scan: Any = None,
) -> np.ndarray:
    """The whole view of one frame as one BGR image.

    ``left``: gray or BGR image (or None); ``disp``: uint8 disparity map (or None);
    ``direction``: a ``messages.Direction`` (or a dict with its fields, or None: no
    decision known). ``size`` = (width, height) of each panel when neither image is given.
    Panels take the disparity map's size (enlarged a whole number of times, pixels kept
    square and sharp, up to ``min_width`` for readable text); the left image is resized to
    it if needed. ``scan``: a Scan, drawn from above in a third panel (none: two panels).
    """
    if disp is not None:
        height, width = np.asarray(disp).shape[:2]
    elif left is not None:
        height, width = np.asarray(left).shape[:2]
    else:
        width, height = size or (320, 240)
    zoom = max(1, -(-int(min_width) // int(width)))
    width, height = width * zoom, height * zoom

    if left is not None:
        left_panel = to_bgr(left)
        if left_panel.shape[:2] != (height, width):
            shrink = left_panel.shape[1] > width
            left_panel = cv2.resize(left_panel, (width, height),
                                    interpolation=cv2.INTER_AREA if shrink else cv2.INTER_NEAREST)
    else:
        left_panel = _placeholder(width, height, "no image")
    if disp is not None:
        disp_panel = disparity_colormap(disp, max_disparity)
        if zoom > 1:
            disp_panel = cv2.resize(disp_panel, (width, height), interpolation=cv2.INTER_NEAREST)
    else:
        disp_panel = _placeholder(width, height, "no disparity")

    action = _get(direction, "action")
    if direction is not None:
        pcts = (_get(direction, "left_pct", 0.0), _get(direction, "center_pct", 0.0),
                _get(direction, "right_pct", 0.0))
        draw_arrow(left_panel, float(_get(direction, "angle_deg", 0.0)), str(action))
    else:
        pcts = None
    if disp is not None:
        draw_windows(disp_panel, pcts, border=border, zoom=zoom)
        draw_legend(disp_panel, max_disparity, border=border, zoom=zoom)

    scale = _scale(width)
    bar_h = max(44, round(cv2.getTextSize("Ag", FONT, scale * 1.3, 2)[0][1] * 3.4))
    panels = 2 if scan is None else 3
    canvas = np.zeros((height + bar_h, panels * width, 3), np.uint8)
    canvas[:height, :width] = left_panel
    canvas[:height, width:2 * width] = disp_panel
    if scan is not None:
        canvas[:height, 2 * width:] = draw_scan(width, height, scan)
        cv2.line(canvas, (2 * width, 0), (2 * width, height - 1), (0, 0, 0), 1)
    canvas[height:] = (32, 32, 32)
    cv2.line(canvas, (width, 0), (width, height - 1), (0, 0, 0), 1)

    if title:
        put_text(canvas, title, (6, int(18 * scale) + 4), scale, (255, 255, 255))
    line1 = height + int(bar_h * 0.45)
    line2 = height + int(bar_h * 0.85)
    if direction is None:
        put_text(canvas, "no decision", (10, line1), scale * 1.3, (180, 180, 180),
                 thickness=2, background=None)
        return canvas
    stale = bool(_get(direction, "stale", False))
    words = action_words(str(action), stale=stale, reason=str(_get(direction, "reason", "")))
    put_text(canvas, words, (10, line1), scale * 1.3, action_colour(str(action)),
             thickness=2, background=None)
    backward = float(_get(direction, "backward", 0.0))
    put_text(canvas, details_line(direction), (10, line2), scale, (220, 220, 220),
             background=None)
    # the move-backwards indicator as a bar, with the 0.65 threshold marked, labelled
    bx0, bx1 = int(2 * width * 0.72), 2 * width - 12     # under the first two panels
    by0, by1 = height + int(bar_h * 0.22), height + int(bar_h * 0.5)
    put_text(canvas, f"backward {backward:.2f}, line {BACKWARD_THRESHOLD:g}", (bx0, line2),
             scale, (220, 220, 220), background=None)
    cv2.rectangle(canvas, (bx0, by0), (bx1, by1), (90, 90, 90), 1)
    fill = bx0 + round((bx1 - bx0) * min(1.0, max(0.0, backward)))
    cv2.rectangle(canvas, (bx0, by0), (fill, by1),
                  (60, 60, 235) if backward > BACKWARD_THRESHOLD else (160, 160, 160), cv2.FILLED)
    tx = bx0 + round((bx1 - bx0) * BACKWARD_THRESHOLD)
    cv2.line(canvas, (tx, by0 - 3), (tx, by1 + 3), (255, 255, 255), 1)
    return canvas


def encode_jpeg(image: np.ndarray, quality: int = 85) -> bytes:
    ok, buf = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()
