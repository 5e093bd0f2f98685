"""Stereo pairing by header stamp and the calibration from the two CameraInfos."""

from __future__ import annotations

import numpy as np
import pytest

from stereonav.common.ros2 import cdr
from stereonav.common.ros2.errors import CdrError
from stereonav.common.ros2.sync import LEFT, RIGHT, StereoSync, stereo_camera

MS = 1_000_000


def image(stamp_ns: int, shape: tuple[int, ...] = (4, 6)) -> cdr.RosImage:
    return cdr.RosImage(stamp_ns, "cam", "mono8", np.zeros(shape, np.uint8))


def info(fx: float, tx: float) -> cdr.RosCameraInfo:
    return cdr.RosCameraInfo(0, "cam", 640, 480, (fx, 0, 320, tx, 0, fx, 240, 0, 0, 0, 1, 0))


def test_exact_stamps_pair() -> None:
    sync = StereoSync()
    assert sync.add(LEFT, image(100 * MS)) is None
    assert sync.add(RIGHT, image(101 * MS)) is None          # 1 ms off: no pair
    pair = sync.add(RIGHT, image(100 * MS))
    assert pair is not None and pair.stamp_ns == 100 * MS
    assert pair.left.stamp_ns == pair.right.stamp_ns == 100 * MS
    assert sync.unpaired == 0                                # the 101 ms one still waits


def test_tolerance_pairs_the_nearest_and_drops_older() -> None:
    sync = StereoSync(tolerance_ns=5 * MS)
    for t in (100, 133, 166):
        sync.add(LEFT, image(t * MS))
    pair = sync.add(RIGHT, image(135 * MS))
    assert pair is not None and pair.left.stamp_ns == 133 * MS
    assert sync.unpaired == 1                                # the left at 100 ms
    pair = sync.add(RIGHT, image(168 * MS))
    assert pair is not None and pair.left.stamp_ns == 166 * MS


def test_waiting_images_are_bounded() -> None:
    sync = StereoSync(keep=2)
    for t in range(5):
        assert sync.add(LEFT, image(t * MS)) is None
    assert sync.unpaired == 3


def test_size_mismatch_is_an_error_for_that_pair() -> None:
    sync = StereoSync()
    sync.add(LEFT, image(1, (4, 6)))
    with pytest.raises(CdrError) as err:
        sync.add(RIGHT, image(1, (4, 8)))
    assert err.value.reason == "pair_size_mismatch"
    assert sync.add(LEFT, image(2)) is None                  # carries on


def test_camera_from_camera_infos() -> None:
    assert stereo_camera(info(500.0, 0.0), info(500.0, -60.0)) == (500.0, pytest.approx(0.12))
    assert stereo_camera(info(500.0, 0.0), None) is None
    assert stereo_camera(info(500.0, 0.0), info(500.0, 0.0)) is None   # not a stereo right
    sync = StereoSync()
    assert sync.camera() is None
    sync.set_info(LEFT, info(400.0, 0.0))
    sync.set_info(RIGHT, info(400.0, -40.0))
    assert sync.camera() == (400.0, pytest.approx(0.1))


@pytest.mark.parametrize("p, side, words", [
    ((1e-300, 0, 159.5, -1e10, 0, 1e-300, 119.5, 0, 0, 0, 1, 0), "right",
     "P[0] (fx) gives a focal length of 1e-300 px"),
    ((277.0, 0, 159.5, -1e10, 0, 277.0, 119.5, 0, 0, 0, 1, 0), "right",
     "right CameraInfo P[3] / P[0] gives a baseline of 3.61011e+07 m"),
    ((277.0, 0, 159.5, 0.0, 0, 277.0, 119.5, 0, 0, 0, 1, 0), "right",
     "a baseline of -0 m"),
    ((277.0, 0, 900.0, 0.0, 0, 277.0, 119.5, 0, 0, 0, 1, 0), "left",
     "principal point (900, 119.5) is outside the 320x240 image"),
])
def test_camera_info_is_judged_by_what_it_implies(p, side, words) -> None:
    from stereonav.common.ros2.cdr import RosCameraInfo
    from stereonav.common.ros2.errors import CdrError
    from stereonav.common.ros2.sync import check_camera_info

    info = RosCameraInfo(stamp_ns=1, frame_id="cam", width=320, height=240,
                         p=tuple(float(v) for v in p))
    with pytest.raises(CdrError) as err:
        check_camera_info(side, info)
    assert err.value.reason == "bad_field" and words in str(err.value)
    good = RosCameraInfo(stamp_ns=1, frame_id="cam", width=320, height=240,
                         p=(277.0, 0, 159.5, -33.24, 0, 277.0, 119.5, 0, 0, 0, 1, 0))
    assert check_camera_info("right", good) is good
