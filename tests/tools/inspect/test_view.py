"""``stereonav view RUN.mcap -o``: video and PNG rendering of a recorded run."""

from __future__ import annotations

import subprocess
import sys
from fractions import Fraction
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from stereonav.common.media import render
from stereonav.common.media.recording import Recorder
from stereonav.common.method import fuzzy
from stereonav.common.wire import images, messages
from stereonav.tools.inspect import view

T0 = 1_700_000_000_000_000_000
PERIOD = 50_000_000          # 20 fps
ROOT = Path(__file__).resolve().parents[3]


def _left(i: int) -> np.ndarray:
    return np.random.default_rng(i).integers(0, 256, (80, 120), dtype=np.uint8)


def _disp(i: int) -> np.ndarray:
    d = np.zeros((80, 120), np.uint8)
    d[:, 50:70] = 40 + i
    return d


def write_run(path: Path, n: int, *, skip_direction: tuple[int, ...] = (),
              skip_pair: tuple[int, ...] = (), period: int = PERIOD,
              jitter_ns: int = 0, metadata: dict[str, str] | None = None) -> None:
    rng = np.random.default_rng(3)
    with Recorder(path, foxglove=False, metadata=metadata) as rec:
        for i in range(n):
            stamp = T0 + i * period + int(rng.integers(0, jitter_ns + 1))
            if i not in skip_pair:
                rec.write_message(images.pair_from_images(_left(i), _left(i), robot="bot",
                                                            seq=i, stamp_ns=stamp),
                                  log_time_ns=stamp + 1)
            rec.write_message(images.disparity_from_array(_disp(i), robot="bot", seq=i,
                                                            stamp_ns=stamp, max_disparity=64),
                              log_time_ns=stamp + 2)
            if i not in skip_direction:
                rec.write_message(messages.Direction(
                    robot="bot", seq=i, stamp_ns=stamp, angle_deg=-20.0 + i,
                    backward=0.5, action="left", left_pct=1.0, center_pct=90.0,
                    right_pct=50.0, latency_ms=20.0), log_time_ns=stamp + 3)


def test_video_has_one_frame_per_disparity_map(tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, 15)
    out = tmp_path / "out.mp4"
    assert view.main([str(run), "-o", str(out)]) == 0
    cap = cv2.VideoCapture(str(out))
    try:
        assert cap.isOpened()
        assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(20.0, abs=0.01)
        n = 0
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            n += 1
            shape = frame.shape
    finally:
        cap.release()
    assert n == 15
    expected = render.render_view(_left(0), _disp(0), 64, None).shape
    assert shape[1] == expected[1] and abs(shape[0] - expected[0]) <= 1


def test_a_10_fps_run_plays_at_exactly_10_fps(tmp_path: Path) -> None:
    """Stamps of a 10 fps run are 100 ms apart give or take the camera's scheduling: the
    video's rate is exactly 10/1 (it was 7823/782, from the median gap of the stamps)."""
    import av

    run = tmp_path / "run.mcap"
    write_run(run, 12, period=100_000_000, jitter_ns=2_000_000)
    out = tmp_path / "out.mp4"
    assert view.main([str(run), "-o", str(out)]) == 0
    with av.open(str(out)) as container:
        stream = container.streams.video[0]
        assert stream.average_rate == 10 and stream.frames == 12
        assert float(stream.duration * stream.time_base) == pytest.approx(1.2)


def test_a_lockstep_sim_run_plays_at_its_simulated_rate(tmp_path: Path) -> None:
    """A lockstep simulator run at 10 frames per simulated second, 6.5 per wall second
    (stamps are wall time): its recording says fps 10, and the video plays at 10."""
    import av

    from stereonav.common.media.recording import Recording

    run = tmp_path / "run.mcap"
    write_run(run, 8, period=153_846_154, metadata={"world": "w.json", "fps": "10"})
    with Recording(run) as rec:
        assert rec.metadata() == {"world": "w.json", "fps": "10"}
    out = tmp_path / "out.mp4"
    assert view.main([str(run), "-o", str(out)]) == 0
    with av.open(str(out)) as container:
        assert container.streams.video[0].average_rate == 10
    assert view.recorded_fps("junk") is None and view.recorded_fps("0") is None


@pytest.mark.parametrize(("measured", "nominal"), [
    (10.0038, Fraction(10)), (9.93, Fraction(10)), (29.97, Fraction(30000, 1001)),
    (30.02, Fraction(30)), (12.5, Fraction(25, 2)), (59.94, Fraction(60000, 1001)),
    (7.3, Fraction(73, 10))])
def test_nominal_frame_rates(measured: float, nominal: Fraction) -> None:
    from stereonav.common.media.video import nominal_fps

    assert nominal_fps(measured) == nominal


def test_png_folder_matches_the_render_of_each_frame(tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, 4)
    out = tmp_path / "frames"
    assert view.main([str(run), "-o", f"{out}/", "--limit", "3"]) == 0
    files = sorted(out.glob("*.png"))
    assert [f.name for f in files] == ["frame_000000.png", "frame_000001.png",
                                       "frame_000002.png"]
    img = cv2.imread(str(files[2]))
    direction = messages.Direction(robot="bot", seq=2, stamp_ns=T0 + 2 * PERIOD,
                                   angle_deg=-18.0, backward=0.5, action="left",
                                   left_pct=1.0, center_pct=90.0, right_pct=50.0,
                                   latency_ms=20.0)
    expected = render.render_view(_left(2), _disp(2), 64, direction, title="bot  seq 2")
    np.testing.assert_array_equal(img, expected)


def test_recorded_direction_is_matched_by_seq_else_computed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, 5, skip_direction=(3,), skip_pair=(1,))
    calls: list[dict[str, Any]] = []
    real = render.render_view

    def spy(left: Any, disp: Any, max_d: int, direction: Any, **kw: Any) -> np.ndarray:
        calls.append({"left": left, "disp": disp, "direction": direction, **kw})
        return real(left, disp, max_d, direction, **kw)

    monkeypatch.setattr(render, "render_view", spy)
    from stereonav.common.media.recording import Recording

    with Recording(run) as rec:
        seqs = [seq for seq, _, _ in view.iter_views(rec, "bot")]
    assert seqs == [0, 1, 2, 3, 4]
    assert [c["direction"].angle_deg if isinstance(c["direction"], messages.Direction)
            else None for c in calls] == [-20.0, -19.0, -18.0, None, -16.0]
    computed = calls[3]["direction"]
    # 20 of the centre window's 26 columns are near (43 px > 120 on the 8-bit scale)
    assert computed["center_pct"] == pytest.approx(100 * 20 / 26)
    assert computed["left_pct"] == computed["right_pct"] == 0.0
    assert computed["action"] == fuzzy.decide(0.0, 100 * 20 / 26, 0.0).action
    assert "computed" in calls[3]["title"]
    assert calls[1]["left"] is None                       # pair 1 was not recorded
    np.testing.assert_array_equal(calls[4]["left"], _left(4))
    np.testing.assert_array_equal(calls[4]["disp"], _disp(4))


def _scan(i: int) -> messages.Scan:
    ranges = np.full(60, np.inf, np.float32)
    ranges[20:40] = 1.0 + 0.1 * i               # an obstacle ahead, nearer each frame
    ranges[:5] = np.nan
    return messages.Scan("bot", i, T0 + i * PERIOD, -0.5, 1.0 / 59, 0.2, 3.0, ranges)


def test_recorded_scans_are_drawn_in_a_third_panel(tmp_path: Path) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, 4)
    with Recorder(run.with_name("scans.mcap"), foxglove=False) as rec:
        for i in range(4):
            stamp = T0 + i * PERIOD
            rec.write_message(images.disparity_from_array(_disp(i), robot="bot", seq=i,
                                                            stamp_ns=stamp, max_disparity=64),
                              log_time_ns=stamp + 2)
            if i != 2:                                 # frame 2 has no scan
                rec.write_message(_scan(i), log_time_ns=stamp + 4)
    out = tmp_path / "frames"
    assert view.main([str(run.with_name("scans.mcap")), "-o", f"{out}/"]) == 0
    files = sorted(out.glob("*.png"))
    assert len(files) == 4
    first = cv2.imread(str(files[0]))
    two_panels = render.render_view(None, _disp(0), 64, None)
    assert first.shape[1] == 3 * two_panels.shape[1] // 2     # a third panel, same size
    # the obstacle's red points, free green rays, unknown grey ones: all drawn
    scan_part = first[:, 2 * (first.shape[1] // 3):]
    assert ((scan_part[..., 2] > 200) & (scan_part[..., 1] < 80)).sum() > 20
    assert (np.abs(scan_part.astype(int) - render.SCAN_FREE).sum(axis=2) < 10).sum() > 100
    # a frame without its scan keeps the size, all unknown, and says so
    third = cv2.imread(str(files[2]))
    assert third.shape == first.shape
    # a run without scans keeps two panels
    plain = tmp_path / "plain"
    assert view.main([str(run), "-o", f"{plain}/", "--limit", "1"]) == 0
    assert cv2.imread(str(next(plain.glob("*.png")))).shape[1] == two_panels.shape[1]


def test_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, 2)
    assert view.main([str(run), "-o", str(tmp_path / "x.gif")]) == 2
    assert "-o must be" in capsys.readouterr().err
    assert view.main([str(tmp_path / "none.mcap"), "-o", str(tmp_path / "x.mp4")]) == 2
    assert "no such recording" in capsys.readouterr().err
    assert view.main([str(run)]) == 2
    assert "give RUN.mcap and -o" in capsys.readouterr().err
    assert view.main([str(run), "-o", str(tmp_path / "x.mp4"), "--robot", "other"]) == 2
    err = capsys.readouterr().err       # --robot was given: say which robots there are
    assert f"{run} has no stereonav messages of robot 'other' (it has: bot)" in err
    assert "choose one" not in err
    assert view.main(["--live", "--serve", "localhost"]) == 2
    assert "HOST:PORT" in capsys.readouterr().err


def test_rendering_does_not_load_the_live_server() -> None:
    code = ("import sys; from stereonav.tools.inspect import view; "
            "print(sorted(m for m in ('stereonav.tools.inspect.live_view', 'http.server') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "[]", out.stderr


_PLAY_PAGE = """<html><body><video id="v" muted></video><script>
const v = document.getElementById('v'); const log = [];
const out = (t) => { log.push(t); document.body.setAttribute('data-result', log.join(';')); };
v.addEventListener('loadeddata', () => out('loaded ' + v.videoWidth + 'x' + v.videoHeight));
v.addEventListener('playing', () => out('playing'));
v.addEventListener('error', () => out('error ' + (v.error && v.error.code)));
out('can ' + v.canPlayType('video/mp4; codecs="avc1.640028"') + '|'
    + v.canPlayType('video/webm; codecs="vp9"'));
v.src = location.hash.slice(1); v.play().catch(e => out('play failed'));
</script></body></html>"""


def _chromium_plays(page: Path, video: Path) -> str:
    """What headless Chromium reports for ``video``: 'can ...;loaded WxH;playing'."""
    import re
    import shutil

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    assert browser is not None
    out = subprocess.run(
        [browser, "--headless=new", "--no-sandbox", "--disable-gpu",
         "--autoplay-policy=no-user-gesture-required", "--virtual-time-budget=5000",
         "--dump-dom", f"{page.as_uri()}#{video.name}"],
        capture_output=True, text=True, timeout=90)
    found = re.search(r'data-result="([^"]*)"', out.stdout)
    return found.group(1) if found else f"no result: {out.stderr[-500:]}"


def test_mp4_is_h264_and_webm_is_vp9_that_browsers_play(tmp_path: Path) -> None:
    """-o .mp4 is H.264 (the MP4 sample entry is avc1), -o .webm is VP9; headless Chromium,
    when installed, loads and plays both (and refuses OpenCV's mp4v, the old output)."""
    from stereonav.common.media.video import mp4_codecs

    run = tmp_path / "run.mcap"
    write_run(run, 12)
    mp4, webm = tmp_path / "run.mp4", tmp_path / "run.webm"
    assert view.main([str(run), "-o", str(mp4)]) == 0
    assert view.main([str(run), "-o", str(webm)]) == 0
    assert mp4_codecs(mp4) == ["avc1"]
    data = webm.read_bytes()
    assert data[:4] == b"\x1a\x45\xdf\xa3" and b"webm" in data[:64] and b"V_VP9" in data
    old = tmp_path / "mp4v.mp4"
    writer = cv2.VideoWriter(str(old), cv2.VideoWriter.fourcc(*"mp4v"), 20, (120, 80))
    for i in range(5):
        writer.write(cv2.cvtColor(_left(i), cv2.COLOR_GRAY2BGR))
    writer.release()
    assert mp4_codecs(old) == ["mp4v"]
    import shutil

    if not (shutil.which("chromium") or shutil.which("chromium-browser")):
        pytest.skip("no chromium: codecs checked by their MP4/WebM ids only (install the "
                    "chromium package to check playback too)")
    page = tmp_path / "play.html"
    page.write_text(_PLAY_PAGE, encoding="utf-8")
    w, h = cv2.VideoCapture(str(mp4)).read()[1].shape[1::-1]
    for video in (mp4, webm):
        assert _chromium_plays(page, video) == f"can probably|probably;loaded {w}x{h};playing"
    assert "error 4" in _chromium_plays(page, old)


def test_mp4_without_pyav_says_what_to_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run.mcap"
    write_run(run, 2)
    monkeypatch.setitem(sys.modules, "av", None)         # import av -> ImportError
    assert view.main([str(run), "-o", str(tmp_path / "x.mp4")]) == 2
    err = capsys.readouterr().err
    assert "stereonav[video]" in err and "-o RUN.webm" in err
