"""Frame sources over real files written to tmp_path: layouts, globs, options, video,
rectification."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from stereonav.common.media.sources import (
    Frame,
    FrameSource,
    SourceError,
    open_source,
    parse_spec,
    split_side_by_side,
)
from tests.support import damage_a_chunk
from tests.support.pairs import noise, write_pairs


@pytest.mark.parametrize(
    ("lname", "rname"),
    [("left", "right"), ("image_2", "image_3"), ("image_0", "image_1"),
     ("image_02/data", "image_03/data")],
)
def test_folder_layouts(tmp_path: Path, lname: str, rname: str) -> None:
    pairs = write_pairs(tmp_path, lname, rname, 4)
    with open_source(tmp_path) as src:
        assert isinstance(src, FrameSource)
        assert src.count == 4 and len(src) == 4
        frames = list(src)
    assert [f.index for f in frames] == [0, 1, 2, 3]
    for f, (left, right) in zip(frames, pairs, strict=True):
        assert np.array_equal(f.left, left) and np.array_equal(f.right, right)
        assert f.recorded_stamp_ns is None
    # a frame unpacks as (left, right, recorded_stamp_ns), as design.md describes
    left, right, stamp = frames[2]
    assert np.array_equal(left, pairs[2][0]) and stamp is None


def test_sorted_name_order(tmp_path: Path) -> None:
    (tmp_path / "left").mkdir()
    (tmp_path / "right").mkdir()
    for name, seed in (("b.png", 1), ("a.png", 0), ("c.png", 2)):
        cv2.imwrite(str(tmp_path / "left" / name), noise(seed))
        cv2.imwrite(str(tmp_path / "right" / name), noise(seed + 10))
    (tmp_path / "left" / "notes.txt").write_text("not an image")
    frames = list(open_source(str(tmp_path)))
    assert len(frames) == 3
    assert np.array_equal(frames[0].left, noise(0)) and np.array_equal(frames[2].left, noise(2))


@pytest.mark.parametrize(
    ("lname", "rname"),
    [("im2.png", "im6.png"), ("im2.ppm", "im6.ppm"), ("im0.png", "im1.png"),
     ("scene1.row3.col3.ppm", "scene1.row3.col4.ppm")],
)
def test_middlebury_names(tmp_path: Path, lname: str, rname: str) -> None:
    left, right = noise(1, (30, 40, 3)), noise(2, (30, 40, 3))
    cv2.imwrite(str(tmp_path / lname), left)
    cv2.imwrite(str(tmp_path / rname), right)
    frames = list(open_source(tmp_path))
    assert len(frames) == 1
    assert frames[0].left.shape == (30, 40, 3)
    assert np.array_equal(frames[0].left, left) and np.array_equal(frames[0].right, right)


def test_gray_option_and_16bit(tmp_path: Path) -> None:
    left, right = noise(1, (30, 40, 3)), noise(2, (30, 40, 3))
    cv2.imwrite(str(tmp_path / "im2.png"), left)
    cv2.imwrite(str(tmp_path / "im6.png"), (right.astype(np.uint16) * 257))
    f = next(open_source(tmp_path, gray=True))
    assert f.left.shape == (30, 40) and f.left.dtype == np.uint8
    assert np.array_equal(f.left, cv2.cvtColor(left, cv2.COLOR_BGR2GRAY))
    assert np.array_equal(f.right, cv2.cvtColor(right, cv2.COLOR_BGR2GRAY))


def test_glob_flags(tmp_path: Path) -> None:
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"frame{i}_L.png"), noise(i))
        cv2.imwrite(str(tmp_path / f"frame{i}_R.png"), noise(i + 50))
    with pytest.raises(SourceError, match="no stereo layout"):
        open_source(tmp_path)
    src = open_source(tmp_path, left_glob="*_L.png", right_glob="*_R.png")
    frames = list(src)
    assert len(frames) == 3
    assert np.array_equal(frames[1].left, noise(1)) and np.array_equal(frames[1].right, noise(51))
    with pytest.raises(SourceError, match="both"):
        open_source(tmp_path, left_glob="*_L.png")
    with pytest.raises(SourceError, match="matches left_glob"):
        open_source(tmp_path, left_glob="*_X.png", right_glob="*_R.png")
    with pytest.raises(SourceError, match="distinct"):
        open_source(tmp_path, left_glob="*.png", right_glob="*_R.png")
    for spec in ("sample", str(tmp_path / "run.mcap")):
        with pytest.raises(SourceError, match="folder source only"):
            open_source(spec, left_glob="*_L.png", right_glob="*_R.png")
    assert len(open_source("sample", left_glob=None, right_glob=None)) == 60


def test_start_count_loop(tmp_path: Path) -> None:
    pairs = write_pairs(tmp_path, "left", "right", 5)
    src = open_source(tmp_path, start=2)
    assert src.count == 3
    assert [f.index for f in src] == [2, 3, 4]
    src = open_source(tmp_path, start=1, count=2)
    assert src.count == 2 and [f.index for f in src] == [1, 2]
    src = open_source(tmp_path, count=99)
    assert src.count == 5
    with open_source(tmp_path, start=3, loop=True) as src:
        got = [next(src) for _ in range(5)]
    assert [f.index for f in got] == [3, 4, 3, 4, 3]
    assert np.array_equal(got[2].left, pairs[3][0])
    with open_source(tmp_path, start=1, count=2, loop=True) as src:
        assert [next(src).index for _ in range(5)] == [1, 2, 1, 2, 1]
    # closing stops the iteration
    src = open_source(tmp_path, loop=True)
    next(src)
    src.close()
    assert list(src) == []
    with pytest.raises(SourceError, match="past the end"):
        open_source(tmp_path, start=5)
    for bad in ({"start": -1}, {"count": 0}, {"start": 1.5}, {"size": (0, 10)}):
        with pytest.raises(SourceError):
            open_source(tmp_path, **bad)
    with pytest.raises(SourceError, match="unknown source option"):
        open_source(tmp_path, colour=True)


def test_mismatched_counts_and_sizes(tmp_path: Path) -> None:
    write_pairs(tmp_path, "left", "right", 3)
    (tmp_path / "right" / "0002.png").unlink()
    with pytest.raises(SourceError, match="3 left images but 2 right images"):
        open_source(tmp_path)
    other = tmp_path / "sizes"
    write_pairs(other, "left", "right", 2)
    cv2.imwrite(str(other / "right" / "0001.png"), noise(9, (40, 64)))
    src = open_source(other)
    next(src)
    with pytest.raises(SourceError, match="same size"):
        next(src)
    empty = tmp_path / "empty"
    (empty / "left").mkdir(parents=True)
    (empty / "right").mkdir()
    with pytest.raises(SourceError, match="no images"):
        open_source(empty)
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "im2.png").write_bytes(b"not a png")
    (tmp_path / "broken" / "im6.png").write_bytes(b"not a png")
    with pytest.raises(SourceError, match="cannot read image"):
        next(open_source(tmp_path / "broken"))


def test_resize_scales_camera(tmp_path: Path) -> None:
    write_pairs(tmp_path, "left", "right", 2)
    (tmp_path / "manifest.json").write_text('{"camera": {"focal_px": 50.0, "baseline_m": 0.1}}')
    src = open_source(tmp_path, size="32x24")
    assert src.camera.focal_px == 50.0
    f = next(src)
    assert f.left.shape == (24, 32) and f.right.shape == (24, 32)
    assert src.camera.focal_px == pytest.approx(25.0) and src.camera.baseline_m == 0.1
    assert np.array_equal(f.left, cv2.resize(noise(0), (32, 24), interpolation=cv2.INTER_AREA))


def test_bundled_sample_spec() -> None:
    with open_source("sample", count=2) as src:
        assert src.count == 2
        frames = list(src)
        assert src.camera is not None and src.camera.focal_px == pytest.approx(277.0)
    assert frames[0].left.shape == (240, 320) and frames[0].left.dtype == np.uint8


def _write_video(path: Path, frames: list[np.ndarray], fourcc: str) -> None:
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 10.0, (w, h), True)
    if not writer.isOpened():
        pytest.skip(f"this OpenCV build cannot write {fourcc} into {path.suffix}")
    for f in frames:
        writer.write(f)
    writer.release()


def test_side_by_side_video(tmp_path: Path) -> None:
    lefts = [noise(i, (32, 40, 3)) for i in range(6)]
    rights = [noise(100 + i, (32, 40, 3)) for i in range(6)]
    path = tmp_path / "sbs.avi"
    _write_video(path, [np.hstack([a, b]) for a, b in zip(lefts, rights, strict=True)], "FFV1")
    with open_source(str(path)) as src:
        assert src.kind == "video" and src.count == 6
        frames = list(src)
    assert [f.index for f in frames] == list(range(6))
    for f, a, b in zip(frames, lefts, rights, strict=True):  # FFV1 is lossless
        assert np.array_equal(f.left, a) and np.array_equal(f.right, b)
    with open_source(path, start=4, loop=True) as src:
        got = [next(src) for _ in range(4)]
    assert [f.index for f in got] == [4, 5, 4, 5]
    assert np.array_equal(got[2].left, lefts[4])
    with open_source(path, start=1, count=2, gray=True) as src:
        frames = list(src)
    assert [f.index for f in frames] == [1, 2] and frames[0].left.ndim == 2


def test_a_video_declaring_frames_beyond_the_limit_is_refused_before_decoding(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from stereonav.common.wire import limits

    path = tmp_path / "sbs.avi"
    _write_video(path, [noise(i, (32, 40, 3)) for i in range(2)], "FFV1")
    monkeypatch.setattr(limits, "MAX_IMAGE_SIDE", 16)     # 40 x 32 is then two 20 x 32 > 16
    with pytest.raises(SourceError, match=r"declares frames of 40x32 exceeds the limit 32x16"):
        open_source(path)
    monkeypatch.setattr(limits, "MAX_IMAGE_SIDE", 32)
    with open_source(path) as src:
        assert src.count == 2


def test_odd_width_video_and_bad_file(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="even width"):
        split_side_by_side(noise(0, (32, 41, 3)))
    a, b = split_side_by_side(noise(0, (32, 40, 3)))
    assert a.shape == b.shape == (32, 20, 3)
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"\0" * 100)
    with pytest.raises(SourceError, match="cannot open video"):
        open_source(junk)


def test_parse_spec() -> None:
    assert parse_spec("device:0").devices == (0,)
    assert parse_spec("device:/dev/video4").devices == ("/dev/video4",)
    assert parse_spec("0,2").devices == (0, 2)
    assert parse_spec("/dev/video0,/dev/video2").devices == ("/dev/video0", "/dev/video2")
    assert parse_spec("/dev/video9").kind == "devices"
    assert parse_spec("run.mcap").kind == "mcap"
    assert parse_spec("sample").kind == "sample"
    for bad, msg in (("", "empty"), ("device:cam", "bad camera device"), ("0,1,2", "LEFT,RIGHT"),
                     ("nowhere/at/all", "no file or folder"), ("missing.avi", "no video file")):
        with pytest.raises(SourceError, match=msg):
            parse_spec(bad)


def test_missing_device() -> None:
    with pytest.raises(SourceError, match="cannot open camera device"):
        open_source("device:/dev/video_stereonav_missing")


def test_missing_recording(tmp_path: Path) -> None:
    with pytest.raises(SourceError, match="no recording"):
        open_source(tmp_path / "absent.mcap")


def test_frame_is_frozen() -> None:
    f = Frame(noise(0), noise(1), 3)
    with pytest.raises(AttributeError):
        f.index = 4  # type: ignore[misc]
    assert f.width == 64 and f.height == 48 and f.recorded_stamp_ns is None


def test_mcap_recording(tmp_path: Path) -> None:
    """``.mcap`` goes to the MCAP pair source; start/count/size still apply."""
    from stereonav.common.media.recording import Recorder
    from stereonav.common.wire import images, messages

    path = tmp_path / "run.mcap"
    cam = messages.Camera(80.0, 0.12)
    with Recorder(path, foxglove=False) as rec:
        for i in range(4):
            pair = images.pair_from_images(
                noise(i), noise(i + 10), robot="bot", seq=i, stamp_ns=1_000_000_000 + i * 10**8,
                camera=cam,
            )
            rec.write_message(pair, log_time_ns=1_000_000_000 + i * 10**8)
    with open_source(path) as src:
        assert src.kind == "mcap" and src.count == 4
        frames = list(src)
    assert [f.recorded_stamp_ns for f in frames] == [1_000_000_000 + i * 10**8 for i in range(4)]
    assert all(np.array_equal(f.left, noise(i)) for i, f in enumerate(frames))
    assert all(np.array_equal(f.right, noise(i + 10)) for i, f in enumerate(frames))
    with open_source(str(path), start=1, count=2, size=(32, 24)) as src:
        frames = list(src)
        assert src.camera is not None and src.camera.focal_px == pytest.approx(40.0)
    assert len(frames) == 2 and frames[0].left.shape == (24, 32)
    assert frames[0].recorded_stamp_ns == 1_100_000_000
    with open_source(path, loop=True) as src:
        stamps = [next(src).recorded_stamp_ns for _ in range(6)]
    assert stamps[4] == stamps[0] and stamps[5] == stamps[1]
    with pytest.raises(SourceError):
        open_source(path, robot="other")


def test_a_junk_or_damaged_mcap_is_a_source_error(tmp_path: Path) -> None:
    from stereonav.common.media.recording import Recorder
    from stereonav.common.wire import images

    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"definitely not a recording\n" * 20)
    with pytest.raises(SourceError, match=r"junk\.mcap is not an MCAP file"):
        open_source(junk)
    path = tmp_path / "run.mcap"
    with Recorder(path, foxglove=False, chunk_size=4000) as rec:
        for i in range(12):
            pair = images.pair_from_images(noise(i), noise(i + 10), robot="bot", seq=i,
                                             stamp_ns=10**9 + i * 10**8)
            rec.write_message(pair, log_time_ns=10**9 + i * 10**8)
    bad = tmp_path / "bad.mcap"
    damage_a_chunk(path, bad)
    with open_source(bad) as src, pytest.raises(SourceError, match="corrupt or truncated"):
        list(src)
