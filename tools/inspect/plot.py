"""``stereonav plot RUN.mcap -o OUT.png``: angle, indicator, action and latency over time.

Four stacked panels sharing the time axis (seconds since the first recorded direction): the
steering angle (-30..30 deg, in REP 103's signs as cmd_vel: + turns left; the Direction's
``angle_deg`` is + right), the move-backwards indicator (0..1, with the 0.65 threshold),
the action (one row per action; stale fail-safe stops in red) and the latency (ms, capture
to decision). Lines follow the fresh decisions; while the fail-safe stops (stale) the
panels get light red bands. Drawn with OpenCV, no plotting library.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from stereonav.common.errors import UsageError
from stereonav.common.media import render
from stereonav.common.media.recording import Recording
from stereonav.common.runtime import process
from stereonav.common.wire import messages

log = logging.getLogger(__name__)

BG = (255, 255, 255)
AXIS = (40, 40, 40)
GRID = (225, 225, 225)
LINE = (180, 90, 20)          # BGR: blue-ish
RED = (40, 40, 220)
STALE_BAND = (215, 215, 250)  # light red behind the panels while the fail-safe stops
FONT = cv2.FONT_HERSHEY_SIMPLEX
ACTIONS = ("forward", "left", "right", "backward", "stop")


class PlotError(UsageError):
    """Bad input for ``stereonav plot``."""


@dataclass(frozen=True)
class Series:
    """The decisions of one robot, in time order."""

    robot: str
    t: np.ndarray             # seconds since the first decision (log time)
    angle: np.ndarray
    backward: np.ndarray
    action: list[str]
    stale: np.ndarray
    latency: np.ndarray


def load_series(run: Recording, robot: str | None) -> Series:
    robot = run.choose_robot(robot, "direction")
    rows: list[tuple[int, messages.Direction]] = []
    for rec in run.messages(["direction"], robot=robot):
        try:
            rows.append((rec.log_time_ns, rec.decode()))
        except messages.MessageError as exc:
            log.warning("skipping bad recorded direction: %s", exc)
    if not rows:
        raise PlotError(f"{run.path} holds no readable directions of {robot}")
    t0 = rows[0][0]
    return Series(
        robot=robot,
        t=np.array([(t - t0) / 1e9 for t, _ in rows]),
        angle=np.array([d.angle_deg for _, d in rows]),
        backward=np.array([d.backward for _, d in rows]),
        action=[d.action for _, d in rows],
        stale=np.array([d.stale for _, d in rows], bool),
        latency=np.array([d.latency_ms for _, d in rows]),
    )


def nice_ticks(lo: float, hi: float, target: int = 6) -> list[float]:
    """Round tick values (1, 2, 5 x 10^k steps) covering [lo, hi]."""
    if not math.isfinite(lo) or not math.isfinite(hi) or hi <= lo:
        return [lo]
    raw = (hi - lo) / max(1, target)
    mag = 10 ** math.floor(math.log10(raw))
    step = next(m * mag for m in (1, 2, 5, 10) if m * mag >= raw)
    first = math.ceil(lo / step - 1e-9) * step
    ticks = []
    v = first
    while v <= hi + 1e-9 * step:
        ticks.append(round(v, 10))
        v += step
    return ticks


def _fmt(v: float) -> str:
    return f"{v:g}" if abs(v) < 1e5 else f"{v:.2e}"


@dataclass
class Panel:
    x0: int
    y0: int
    x1: int
    y1: int
    tmin: float
    tmax: float
    ymin: float
    ymax: float

    def px(self, t: np.ndarray | float) -> np.ndarray:
        return self.x0 + (np.asarray(t) - self.tmin) / (self.tmax - self.tmin) * (self.x1 - self.x0)

    def py(self, v: np.ndarray | float) -> np.ndarray:
        return self.y1 - (np.asarray(v) - self.ymin) / (self.ymax - self.ymin) * (self.y1 - self.y0)


def _text(img: np.ndarray, text: str, org: tuple[int, int], scale: float = 0.45,
          colour: tuple[int, int, int] = AXIS, anchor: str = "left") -> None:
    (w, h), _ = cv2.getTextSize(text, FONT, scale, 1)
    x, y = org
    if anchor == "right":
        x -= w
    elif anchor == "centre":
        x -= w // 2
    elif anchor == "middle-right":
        x -= w
        y += h // 2
    cv2.putText(img, text, (int(x), int(y)), FONT, scale, colour, 1, cv2.LINE_AA)


def draw_axes(img: np.ndarray, p: Panel, title: str, yticks: Sequence[float],
              ylabels: Sequence[str] | None = None, xlabels: bool = False) -> None:
    for v in yticks:
        y = round(float(p.py(v)))
        cv2.line(img, (p.x0, y), (p.x1, y), GRID, 1)
    for v in nice_ticks(p.tmin, p.tmax, 10):
        x = round(float(p.px(v)))
        cv2.line(img, (x, p.y0), (x, p.y1), GRID, 1)
        cv2.line(img, (x, p.y1), (x, p.y1 + 4), AXIS, 1)
        if xlabels:
            _text(img, _fmt(v), (x, p.y1 + 18), anchor="centre")
    cv2.rectangle(img, (p.x0, p.y0), (p.x1, p.y1), AXIS, 1)
    for i, v in enumerate(yticks):
        y = round(float(p.py(v)))
        cv2.line(img, (p.x0 - 4, y), (p.x0, y), AXIS, 1)
        label = ylabels[i] if ylabels is not None else _fmt(v)
        _text(img, label, (p.x0 - 8, y), anchor="middle-right")
    _text(img, title, (p.x0, p.y0 - 7), 0.5)


def _polyline(img: np.ndarray, p: Panel, t: np.ndarray, v: np.ndarray,
              colour: tuple[int, int, int]) -> None:
    if t.size == 0:
        return
    pts = np.stack([p.px(t), p.py(np.clip(v, p.ymin, p.ymax))], axis=1)
    pts = np.round(pts).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [pts], False, colour, 2, cv2.LINE_AA)
    if t.size == 1:
        cv2.circle(img, tuple(pts[0, 0]), 3, colour, cv2.FILLED)


def plot_series(s: Series, width: int = 1200, height: int = 900, title: str = "") -> np.ndarray:
    """The four panels as one BGR image."""
    img = np.full((height, width, 3), BG, np.uint8)
    left, right, top, bottom = 110, 30, 78, 50
    gap = 38
    panel_h = (height - top - bottom - 3 * gap) // 4
    tmax = float(s.t[-1]) if s.t.size and s.t[-1] > 0 else 1.0
    fresh_latency = s.latency[~s.stale]
    lat_max = float(np.max(fresh_latency)) if fresh_latency.size else 1.0
    lat_top = nice_ticks(0, max(1.0, lat_max * 1.1), 4)
    lat_hi = lat_top[-1] if lat_top[-1] >= lat_max else lat_top[-1] + (lat_top[1] - lat_top[0])

    def panel(i: int, ymin: float, ymax: float) -> Panel:
        y0 = top + i * (panel_h + gap)
        return Panel(left, y0, width - right, y0 + panel_h, 0.0, tmax, ymin, ymax)

    stale = s.stale
    fresh = ~stale
    _text(img, title or f"stereonav run: robot {s.robot}, {int(fresh.sum())} decisions, "
                        f"{int(stale.sum())} stale stops (red bands)", (left, 26), 0.6)

    def stale_bands(p: Panel) -> None:
        for t in s.t[stale]:
            x = round(float(p.px(t)))
            cv2.line(img, (x, p.y0 + 1), (x, p.y1 - 1), STALE_BAND, 3)

    # 1. angle
    p = panel(0, -30, 30)
    stale_bands(p)
    # REP 103, as cmd_vel's angular.z: + turns left (the message's angle_deg is + right)
    draw_axes(img, p, "steering (deg; + left, - right: REP 103, as cmd_vel)",
              [-30, -15, 0, 15, 30], ["-30 R", "-15", "0", "+15", "+30 L"])
    _polyline(img, p, s.t[fresh], -s.angle[fresh], LINE)
    # 2. indicator
    p = panel(1, 0, 1)
    stale_bands(p)
    draw_axes(img, p, "move-backwards indicator (dashed: 0.65 threshold)",
              [0, 0.25, 0.5, 0.75, 1.0])
    y = round(float(p.py(render.BACKWARD_THRESHOLD)))
    for x in range(p.x0, p.x1, 12):
        cv2.line(img, (x, y), (min(x + 6, p.x1), y), RED, 1)
    _polyline(img, p, s.t[fresh], s.backward[fresh], (30, 140, 230))
    # 3. action
    p = panel(2, -0.5, len(ACTIONS) - 0.5)
    draw_axes(img, p, "action (red: stale fail-safe stop)", list(range(len(ACTIONS))),
              list(ACTIONS))
    for i, (t, action) in enumerate(zip(s.t, s.action, strict=True)):
        row = ACTIONS.index(action) if action in ACTIONS else len(ACTIONS) - 1
        x = round(float(p.px(t)))
        yy = round(float(p.py(row)))
        colour = RED if stale[i] else render.action_colour(action)
        cv2.rectangle(img, (x - 1, yy - 6), (x + 1, yy + 6), colour, cv2.FILLED)
    # 4. latency
    p = panel(3, 0, lat_hi)
    stale_bands(p)
    draw_axes(img, p, "latency (ms, capture to decision)",
              [v for v in nice_ticks(0, lat_hi, 4) if v <= lat_hi], xlabels=True)
    _polyline(img, p, s.t[fresh], s.latency[fresh], (60, 160, 60))
    _text(img, "time (s)", ((left + width - right) // 2, height - 10), 0.5, anchor="centre")
    return img


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stereonav plot",
        description="Plot the angle, indicator, action and latency of a recorded run.")
    parser.add_argument("run", metavar="RUN.mcap")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.png",
                        help="image file (.png, .jpg)")
    parser.add_argument("--robot", default=None, help="robot to plot (default: the only one)")
    parser.add_argument("--size", default="1200x900", help="image size WxH (default 1200x900)")
    parser.add_argument("-v", "--verbose", action="count", default=0)
    return parser


def plot_size(text: str) -> tuple[int, int]:
    """``--size`` of the plot: ``WIDTHxHEIGHT`` within 400x300..8000x8000."""
    try:
        w, h = process.parse_size(text)
    except UsageError:
        raise PlotError(f"--size must look like 1200x900, not {text!r}") from None
    if not (400 <= w <= 8000 and 300 <= h <= 8000):
        raise PlotError("--size must be between 400x300 and 8000x8000")
    return w, h


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    process.setup_logging(args.verbose, default=logging.WARNING)
    return process.run_main("plot", lambda: _main(args))


def _main(args: argparse.Namespace) -> int:
    width, height = plot_size(args.size)
    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg"):
        raise PlotError(f"-o must end in .png or .jpg, not {out.name!r}")
    if not out.parent.is_dir():
        raise PlotError(f"no folder {out.parent} for {out.name}")
    with Recording(args.run) as run:
        series = load_series(run, args.robot)
    image = plot_series(series, width, height)
    if not cv2.imwrite(str(out), image):
        raise PlotError(f"cannot write {out}")
    print(f"wrote {out}: {len(series.action)} decisions of robot {series.robot} over "
          f"{series.t[-1]:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
