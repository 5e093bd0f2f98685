"""``stereonav plot``: four OpenCV-drawn panels with the recorded values where they belong."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.media.recording import Recorder, Recording
from stereonav.common.wire import messages
from stereonav.tools.inspect import plot

T0 = 1_700_000_000_000_000_000


def write_directions(path: Path, n: int = 40) -> None:
    """Angle +20 for the first half, -20 after; frame 30 is a stale stop; latency 10..49."""
    with Recorder(path, foxglove=False) as rec:
        for i in range(n):
            stale = i == 30
            rec.write_message(messages.Direction(
                robot="r", seq=i, stamp_ns=T0 + i * 100_000_000,
                angle_deg=0.0 if stale else (20.0 if i < n // 2 else -20.0),
                backward=0.5, action="stop" if stale else ("right" if i < n // 2 else "left"),
                left_pct=0.0, center_pct=90.0, right_pct=0.0, latency_ms=10.0 + i,
                stale=stale, reason="no disparity" if stale else ""),
                log_time_ns=T0 + i * 100_000_000 + 5_000_000)


def test_series_and_plot_geometry(tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    write_directions(run)
    with Recording(run) as rec:
        s = plot.load_series(rec, None)
    assert s.robot == "r" and len(s.action) == 40
    assert s.t[0] == 0.0 and s.t[-1] == pytest.approx(3.9)
    assert s.stale.sum() == 1 and s.action[30] == "stop"
    img = plot.plot_series(s, 1200, 900)
    assert img.shape == (900, 1200, 3)
    # the steering line in REP 103 signs (+ left, as cmd_vel): the first half turns right
    # (angle_deg +20) and is drawn at -20, the second half turns left and is drawn at +20
    left, right, top, gap = 110, 30, 78, 38
    panel_h = (900 - top - 50 - 3 * gap) // 4
    p = plot.Panel(left, top, 1200 - right, top + panel_h, 0.0, 3.9, -30, 30)

    def column_hits(t: float) -> np.ndarray:
        x = round(float(p.px(t)))
        col = img[p.y0 + 1:p.y1, x].astype(int)
        return p.y0 + 1 + np.nonzero(np.abs(col - plot.LINE).sum(axis=1) < 80)[0]

    for t, angle in ((1.0, -20.0), (2.5, 20.0)):
        ys = column_hits(t)
        assert ys.size and abs(ys.mean() - float(p.py(angle))) < 3, (t, ys)
    # the stale stop is a red mark in the action panel, row "stop"
    pa = plot.Panel(left, top + 2 * (panel_h + gap), 1200 - right,
                    top + 2 * (panel_h + gap) + panel_h, 0.0, 3.9, -0.5, 4.5)
    x = round(float(pa.px(s.t[30])))
    y = round(float(pa.py(plot.ACTIONS.index("stop"))))
    assert tuple(img[y, x]) == plot.RED


def test_nice_ticks() -> None:
    assert plot.nice_ticks(0, 3.9, 10) == [0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5]
    assert plot.nice_ticks(0, 100, 4) == [0, 50, 100]
    assert plot.nice_ticks(-30, 30, 4) == [-20, 0, 20]


def test_cli_writes_a_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    write_directions(run)
    out = tmp_path / "plot.png"
    assert plot.main([str(run), "-o", str(out), "--size", "800x600"]) == 0
    img = cv2.imread(str(out))
    assert img.shape == (600, 800, 3)
    assert "40 decisions of robot r" in capsys.readouterr().err
    assert (img < 100).any() and (img == 255).all(axis=2).mean() > 0.5


def test_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    write_directions(run, 3)
    assert plot.main([str(run), "-o", str(tmp_path / "x.svg")]) == 2
    assert ".png" in capsys.readouterr().err
    assert plot.main([str(run), "-o", str(tmp_path / "x.png"), "--robot", "zz"]) == 2
    err = capsys.readouterr().err       # --robot was given: say which robots there are
    assert f"{run} has no recorded directions of robot 'zz' (it has: r)" in err
    assert "choose one" not in err
    assert plot.main([str(run), "-o", str(tmp_path / "x.png"), "--size", "big"]) == 2
    empty = tmp_path / "empty.mcap"
    Recorder(empty).close()
    assert plot.main([str(empty), "-o", str(tmp_path / "x.png")]) == 2
    assert "no recorded directions" in capsys.readouterr().err
