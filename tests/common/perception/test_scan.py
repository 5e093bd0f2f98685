"""The scan: real ranges from rendered pairs through the method's own stereo, ground out,
unknown kept apart from free, angles counter-clockwise (REP 103)."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

from stereonav.common.method.stereo import StereoParams, compute_disparity
from stereonav.common.perception.errors import ScanError
from stereonav.common.perception.scan import (
    Scan,
    ScanParams,
    describe,
    scan_from_disparity,
    scan_from_pair,
    scan_message,
)
from stereonav.common.sim.render import render
from stereonav.common.sim.run import camera_block
from stereonav.common.sim.world import Arena, Box, CameraRig, RobotStart, World
from stereonav.common.wire import images, messages


def _world(x_wall: float | None, obstacles: tuple[Box, ...] = (), pitch_deg: float = 0.0,
           seed: int = 3) -> World:
    walls = x_wall is not None
    return World(Arena(-20.0, x_wall if walls else 20.0, -20.0, 20.0, walls=walls),
                 obstacles, RobotStart(0.0, 0.0, 0.0), CameraRig(pitch_deg=pitch_deg),
                 seed=seed)


@lru_cache(maxsize=16)
def _seen(x_wall: float | None, obstacles: tuple[Box, ...] = (), pitch_deg: float = 0.0,
          seed: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray, messages.Camera]:
    world = _world(x_wall, obstacles, pitch_deg, seed)
    frame = render(world)
    disparity = compute_disparity(frame.left, frame.right, StereoParams())
    return frame.left, frame.right, disparity, camera_block(world)


@pytest.mark.parametrize("x_wall, pitch_deg", [(1.0, 0.0), (1.5, 0.0), (1.5, 10.0)])
def test_a_frontal_wall_is_within_3_percent_of_its_true_range(x_wall, pitch_deg):
    _, _, disparity, camera = _seen(x_wall, pitch_deg=pitch_deg)
    scan = scan_from_disparity(disparity, camera)
    truth = x_wall / np.cos(scan.angles_rad())      # horizontal range to the plane x = x_wall
    seen = np.isfinite(scan.ranges_m)
    assert seen.mean() > 0.9, "the wall is seen on nearly every ray"
    error = np.abs(scan.ranges_m[seen] / truth[seen] - 1.0)
    assert error.max() < 0.03, f"worst ray {error.max():.3%} off"
    assert np.median(error) < 0.015
    assert not np.isposinf(scan.ranges_m).any(), "a wall is never 'free'"
    # what is not seen is the band at the left edge (the highest indices) the right image
    # does not see: unknown, not free
    unseen = np.flatnonzero(~seen)
    assert unseen.min() > 0.85 * scan.ranges_m.size and np.isnan(scan.ranges_m[unseen]).all()


def test_rays_are_uniform_counter_clockwise_from_the_rightmost():
    _, _, disparity, camera = _seen(1.5)
    scan = scan_from_disparity(disparity, camera)
    half = math.atan((320 - 1) / 2 / camera.focal_px)
    assert scan.angle_min_rad == pytest.approx(-half)
    assert scan.angle_max_rad == pytest.approx(half)
    # one ray per column at the centre: f * field of view + 1
    assert scan.ranges_m.size == math.floor(2 * half * camera.focal_px) + 1
    assert scan.ranges_m.dtype == np.float32
    assert scan.range_min_m == ScanParams().range_min_m
    assert scan.range_max_m == ScanParams().range_max_m


def test_the_ground_alone_is_free():
    left, right, disparity, camera = _seen(None)
    scan = scan_from_pair(left, right, disparity, camera)
    r = scan.ranges_m
    assert np.isposinf(r).mean() > 0.9, describe(scan)
    false = np.degrees(scan.angles_rad()[np.isfinite(r)])
    assert false.size == 0, f"false obstacles at {false} degrees"
    # what is not free is the left band, whose near ground only the left camera sees:
    # unknown
    assert np.flatnonzero(np.isnan(r)).min() > 0.9 * r.size


def test_the_ground_stays_out_when_the_camera_looks_down():
    left, right, disparity, camera = _seen(None, pitch_deg=8.0)
    scan = scan_from_pair(left, right, disparity, camera)
    assert np.isfinite(scan.ranges_m).sum() == 0
    assert np.isposinf(scan.ranges_m).mean() > 0.9
    assert np.flatnonzero(np.isnan(scan.ranges_m)).min() > 0.85 * scan.ranges_m.size
    # the same map read as if the camera were level: the ground rises in front of it, a
    # ramp: never free (its near part lies in front of any cluster on it, so mostly
    # unknown rather than blocked: CLUSTER_SCATTER)
    level = messages.Camera(camera.focal_px, camera.baseline_m, height_m=camera.height_m,
                            pitch_deg=0.0)
    ramp = scan_from_disparity(disparity, level).ranges_m
    assert np.isposinf(ramp).mean() < 0.05


def test_a_blank_map_is_unknown_not_free():
    camera = messages.Camera(277.0, 0.12, height_m=0.6)
    scan = scan_from_disparity(np.zeros((240, 320), np.uint8), camera)
    assert np.isnan(scan.ranges_m).all()
    # an untextured pair: the method matches nothing, so nothing is free either
    blank = np.full((240, 320), 128, np.uint8)
    disparity = compute_disparity(blank, blank, StereoParams())
    assert np.isnan(scan_from_pair(blank, blank, disparity, camera).ranges_m).all()


def test_an_untextured_wall_with_sensor_noise_is_never_free():
    """The method matches a blank, noisy wall at random: some pixels far, some near, some
    below the ground. Blocked or unknown, never seen free (with or without the left-right
    check)."""
    world = World(Arena(-20.0, 1.5, -20.0, 20.0), (), RobotStart(0.0, 0.0, 0.0),
                  CameraRig(noise_std=2.0), seed=3)
    frame = render(world)
    rng = np.random.default_rng(1)
    views = []
    for image, exact in ((frame.left, frame.disparity), (frame.right, frame.right_disparity)):
        wall = np.abs(exact - 277.0 * 0.12 / 1.5) < 3.0         # the wall, in this view
        flat = image.astype(np.float64)
        flat[wall] = 150.0 + rng.normal(0.0, 2.0, int(wall.sum()))
        views.append(np.clip(flat, 0, 255).astype(np.uint8))
    left, right = views
    disparity = compute_disparity(left, right, StereoParams())
    camera = camera_block(world)
    for scan in (scan_from_disparity(disparity, camera),
                 scan_from_pair(left, right, disparity, camera)):
        assert not np.isposinf(scan.ranges_m).any(), describe(scan)


@pytest.mark.parametrize("y", [0.55, 0.62, 0.7])
def test_a_low_box_only_the_left_camera_sees_is_never_free(y):
    """At the left edge the right camera does not see a near box (the band): the stereo
    cannot match it, while the sight lines above it reach the far ground. Its rays are
    unknown, never free."""
    box = Box(1.2, y, 0.3, 0.3, 0.4)                 # lower than the camera (0.6 m)
    left, right, disparity, camera = _seen(None, (box,))
    corners = [(box.x + sx * 0.15, box.y + sy * 0.15) for sx in (-1, 1) for sy in (-1, 1)]
    bearings = [math.atan2(cy, cx) for cx, cy in corners]
    for scan in (scan_from_disparity(disparity, camera),
                 scan_from_pair(left, right, disparity, camera)):
        angles = scan.angles_rad()
        behind = (angles >= min(bearings)) & (angles <= max(bearings))
        assert behind.sum() >= 5
        assert not np.isposinf(scan.ranges_m[behind]).any(), np.degrees(angles[behind])


def test_a_box_off_to_the_left_lands_at_positive_angles():
    box = Box(2.0, 0.6, 0.4, 0.4, 0.5)      # near face x = 1.8 m, y = 0.4 .. 0.8 m (left)
    left, right, disparity, camera = _seen(None, (box,))
    scan = scan_from_pair(left, right, disparity, camera)
    angles = np.degrees(scan.angles_rad())
    hit = np.isfinite(scan.ranges_m)
    assert hit.sum() >= 20
    assert (angles[hit] > 0).mean() > 0.95
    on_face = hit & (angles > math.degrees(math.atan2(0.45, 1.8))) \
        & (angles < math.degrees(math.atan2(0.75, 1.8)))
    truth = 1.8 / np.cos(np.radians(angles[on_face]))
    assert on_face.sum() >= 30
    assert np.abs(scan.ranges_m[on_face] / truth - 1).max() < 0.05
    assert np.isposinf(scan.ranges_m[angles < -2.0]).mean() > 0.9, "free on the right"


def test_min_support_ignores_a_few_stray_pixels():
    camera = messages.Camera(277.0, 0.12, height_m=0.6)
    d = np.zeros((240, 320), np.uint8)
    d[100:103, 160] = 30                      # 3 pixels at 1.1 m, 0.6 m up: a speck
    # min_extent_m=0: min_support alone (by default the speck is also far shorter than
    # a surface 0.1 m tall at 1.1 m, 26 rows)
    assert np.isnan(scan_from_disparity(d, camera, ScanParams(min_support=4, min_extent_m=0))
                    .ranges_m).all()
    assert np.isnan(scan_from_disparity(d, camera, ScanParams(min_support=3)).ranges_m).all()
    scan = scan_from_disparity(d, camera, ScanParams(min_support=3, min_extent_m=0))
    (i,) = np.flatnonzero(np.isfinite(scan.ranges_m))
    assert abs(scan.angles_rad()[i]) < 0.01
    z = 277.0 * 0.12 / 30
    assert scan.ranges_m[i] == pytest.approx(z, rel=1e-5)


def test_the_kth_nearest_point_is_the_range():
    camera = messages.Camera(277.0, 0.12, height_m=0.6)
    d = np.zeros((240, 320), np.uint8)
    d[60:100, 200] = 20                       # a post at 1.66 m, above the ground
    d[60, 200] = 60                           # one pixel claims 0.55 m
    scan = scan_from_disparity(d, camera, ScanParams(min_support=4))
    finite = scan.ranges_m[np.isfinite(scan.ranges_m)]
    horizontal = 277 * 0.12 / 20 * math.hypot(1.0, (200 - 159.5) / 277)
    assert finite.size == 1 and finite[0] == pytest.approx(horizontal, rel=1e-5)
    assert scan.angles_rad()[np.isfinite(scan.ranges_m)][0] < 0, "right of centre"


def test_heights_outside_the_band_are_not_obstacles():
    camera = messages.Camera(277.0, 0.12, height_m=0.6)
    d = np.zeros((240, 320), np.uint8)
    # a thing high above: rows far above the horizon at 1.1 m are ~0.6 m over the camera
    d[0:20, 150:170] = 30
    high = scan_from_disparity(d, camera, ScanParams(max_height_m=1.0, min_extent_m=0))
    assert not np.isfinite(high.ranges_m).any()
    assert np.isfinite(scan_from_disparity(d, camera, ScanParams(max_height_m=2.0,
                                                                 min_extent_m=0)).ranges_m).any()


def test_unknown_mask_leaves_pixels_out():
    _, _, disparity, camera = _seen(1.5)
    everything = np.ones(disparity.shape, bool)
    assert np.isnan(scan_from_disparity(disparity, camera, unknown=everything).ranges_m).all()


def test_bins_and_message_round_trip():
    _, _, disparity, camera = _seen(1.5)
    scan = scan_from_disparity(disparity, camera, ScanParams(bins=90))
    assert scan.ranges_m.size == 90
    disp = images.disparity_from_array(disparity, robot="r1", seq=7, stamp_ns=123,
                                       max_disparity=64, camera=camera)
    msg = scan_message(messages.decode_disparity(messages.encode_disparity(disp)),
                       ScanParams(bins=90))
    assert (msg.robot, msg.seq, msg.stamp_ns, msg.frame_id) == ("r1", 7, 123, "stereonav_scan")
    back = messages.decode_scan(messages.encode_scan(msg))
    assert back == msg
    again = Scan.from_message(back)
    np.testing.assert_array_equal(again.ranges_m, scan.ranges_m)
    assert again.angle_min_rad == scan.angle_min_rad


@pytest.mark.parametrize("camera, words", [
    (None, "camera block"),
    (messages.Camera(277.0, 0.12), "--height-m"),
])
def test_a_camera_without_mounting_is_a_clear_error(camera, words):
    with pytest.raises(ScanError, match=words):
        scan_from_disparity(np.zeros((4, 4), np.uint8), camera)


@pytest.mark.parametrize("kwargs", [
    {"min_height_m": -0.1}, {"max_height_m": 0.05}, {"range_min_m": 0.0},
    {"range_max_m": 0.1}, {"min_support": 0}, {"bins": 1}, {"bins": 5000},
    {"free_reach_m": 10.0}, {"ground_tolerance_px": -1}, {"range_max_m": float("nan")},
    {"edge_left_rays": -1}, {"edge_right_rays": 1.5}, {"edge_jump_m": 0.0},
])
def test_bad_params_are_rejected(kwargs):
    with pytest.raises(ScanError):
        ScanParams(**kwargs)


def test_bad_maps_are_rejected():
    camera = messages.Camera(277.0, 0.12, height_m=0.6)
    with pytest.raises(ScanError, match="H x W"):
        scan_from_disparity(np.zeros((4, 4, 3), np.uint8), camera)
    with pytest.raises(ScanError, match=r"0 \.\. 255"):
        scan_from_disparity(np.full((4, 4), 300, np.int32), camera)
    with pytest.raises(ScanError, match="unknown mask"):
        scan_from_disparity(np.zeros((4, 4), np.uint8), camera, unknown=np.zeros((3, 4), bool))


@pytest.mark.parametrize("obstacles, pitch_deg", [((), 0.0), ((Box(2.0, 0.6, 0.4, 0.4, 0.5),),
                                                                 6.0)])
def test_the_numpy_path_agrees_with_the_numba_kernel(monkeypatch, obstacles, pitch_deg):
    from stereonav.common.perception import scan as scan_module

    if scan_module._kernels() is None:
        pytest.skip("numba is not installed: only the numpy path runs")
    left, right, disparity, camera = _seen(2.5, obstacles, pitch_deg)
    fast = scan_from_pair(left, right, disparity, camera).ranges_m
    monkeypatch.setattr(scan_module, "_kernels", lambda: None)
    slow = scan_from_pair(left, right, disparity, camera).ranges_m
    assert np.array_equal(np.isnan(fast), np.isnan(slow))
    assert np.array_equal(np.isposinf(fast), np.isposinf(slow))
    both = np.isfinite(fast)
    assert both.sum() > 100
    # the same bins; the ranges differ by float rounding only (float32 vs float64 sums)
    diff = np.abs(slow[both] / fast[both] - 1)
    assert diff.max() < 1e-5


@pytest.mark.parametrize("seed", [0, 1, 5])
def test_on_random_worlds_no_ray_an_obstacle_blocks_reads_free(seed):
    """Against the renderer's exact disparity (every pixel right, the band kept): where the
    truth has an obstacle within range, stereo says an obstacle or unknown, never free;
    where both see one, the ranges agree (median within 1 %)."""
    from stereonav.common.sim.render import StereoRenderer
    from stereonav.common.sim.world import Pose, random_world

    world = random_world(seed)
    renderer = StereoRenderer(world)
    camera = camera_block(world)
    yaw = math.radians(world.robot.yaw_deg)
    pose = Pose(world.robot.x + 0.8 * math.cos(yaw), world.robot.y + 0.8 * math.sin(yaw),
                world.robot.yaw_deg)
    frame = renderer.render(pose, 1)
    exact = np.rint(np.nan_to_num(frame.disparity, posinf=0.0)).clip(0, 255).astype(np.uint8)
    truth = scan_from_disparity(exact, camera, ScanParams(min_support=2, min_free_support=2),
                                exact=True).ranges_m
    disparity = compute_disparity(frame.left, frame.right, StereoParams())
    blocked = np.isfinite(truth)
    assert blocked.sum() > 20
    for scan in (scan_from_disparity(disparity, camera),
                 scan_from_pair(frame.left, frame.right, disparity, camera)):
        r = scan.ranges_m
        assert not np.isposinf(r[blocked]).any(), np.degrees(scan.angles_rad()[blocked
                                                                               & np.isposinf(r)])
        both = blocked & np.isfinite(r)
        assert np.median(np.abs(r[both] / truth[both] - 1)) < 0.01


def _ahead(world: World, metres: float):
    from stereonav.common.sim.world import Pose

    yaw = math.radians(world.robot.yaw_deg)
    return Pose(world.robot.x + metres * math.cos(yaw), world.robot.y + metres * math.sin(yaw),
                world.robot.yaw_deg)


@pytest.mark.parametrize("kind, seed", [("random", 1), ("posts", 1)])
def test_scattered_mismatches_make_no_near_ray(kind, seed):
    """The method's mismatches (low texture, occlusions) scatter pixels of large, differing
    disparities over a column. Before the cluster rule, 0.8 m into these worlds, the stereo
    scan had 24 (random 1) and 51 (posts 1) rays nearer than 1 m where the exact scan has
    nothing nearer (each one enough to fill a grid cell); now none."""
    from stereonav.common.sim.render import StereoRenderer
    from stereonav.common.sim.world import world_of_set

    world = world_of_set(kind, seed)
    frame = StereoRenderer(world).render(_ahead(world, 0.8), 1)
    camera = camera_block(world)
    exact = np.rint(np.nan_to_num(frame.disparity, posinf=0.0)).clip(0, 63).astype(np.uint8)
    truth = scan_from_disparity(exact, camera).ranges_m
    stereo = scan_from_disparity(compute_disparity(frame.left, frame.right, StereoParams()),
                                 camera).ranges_m
    near = np.isfinite(stereo) & (stereo < 1.0)
    phantom = near & ~(truth < stereo + np.maximum(0.25, 0.25 * stereo))
    assert not phantom.any(), (np.flatnonzero(phantom), stereo[phantom], truth[phantom])
    # and the old rule (min_support alone) does see them: the test can fail
    old = scan_from_disparity(compute_disparity(frame.left, frame.right, StereoParams()),
                              camera, ScanParams(min_extent_m=0)).ranges_m
    assert (np.isfinite(old) & (old < 1.0) & ~(truth < old + 0.25)).sum() >= 5


@pytest.mark.parametrize("radius, distance", [(0.03, 1.0), (0.06, 1.0), (0.03, 2.0),
                                              (0.03, 0.6)])
def test_a_thin_post_is_seen_at_its_range(radius, distance):
    """A post 6 or 12 cm across (the bench's ``posts`` set) straight ahead, 1.5 m tall:
    every ray through its middle reads its near face within 5 %, none reads free (rays
    from the left camera, the map's reference: the post stands in front of it)."""
    from stereonav.common.sim.world import Cylinder

    post = Cylinder(distance + radius, CameraRig().baseline_m / 2.0, radius, 1.5)
    world = World(Arena(-20.0, 20.0, -20.0, 20.0, walls=False), (post,),
                  RobotStart(0.0, 0.0, 0.0), CameraRig(), seed=3)
    frame = render(world)
    camera = camera_block(world)
    scan = scan_from_disparity(compute_disparity(frame.left, frame.right, StereoParams()),
                               camera)
    half = math.atan2(0.6 * radius, distance)           # the middle 60 % of its width
    middle = np.abs(scan.angles_rad()) <= half
    assert middle.sum() >= 2
    r = scan.ranges_m[middle]
    assert np.isfinite(r).all(), r
    assert np.abs(r / distance - 1.0).max() < 0.05, r


def test_the_numpy_left_band_is_the_kernels():
    from stereonav.common.perception import scan as scan_module

    kernels = scan_module._kernels()
    if kernels is None:
        pytest.skip("numba is not installed: only the numpy path runs")
    rng = np.random.default_rng(4)
    for top in (3, 17, 40, 63):
        d = rng.integers(0, top + 1, (30, 120)).astype(np.uint8)
        np.testing.assert_array_equal(scan_module._left_band(d), kernels.left_band(d))


@pytest.mark.parametrize("kind, seed", [("random", 0), ("random", 1), ("doorway", 0)])
def test_untextured_obstacles_are_never_free_nor_seen_behind_themselves(kind, seed):
    """``texture: none`` with the bench's sensor noise (1.5): the method matches noise on
    the blank faces, random disparities in patches. Where the exact scan has an obstacle
    within range_max, the stereo ray is blocked no farther than it (within 25 %) or
    unknown, never free, never a random cluster behind it (which would clear the grid
    through the obstacle; without CLUSTER_SCATTER 17 and 29 rays of random 0 and 1 were).
    Away from the left band: in the leftmost max-disparity (64) columns the method can only
    return disparities up to the column (not done there). Not covered either: a blank
    face the method matches *coherently* wrong (random 2: a cylinder at 1.4 m read as one
    surface at 2.3 m on 6 rays; no rule on the map alone can tell)."""
    import dataclasses

    from stereonav.common.sim.render import StereoRenderer
    from stereonav.common.sim.world import world_of_set

    world = dataclasses.replace(world_of_set(kind, seed), texture="none")
    frame = StereoRenderer(world).render(_ahead(world, 0.8), 1)
    camera = camera_block(world)
    exact = np.rint(np.nan_to_num(frame.disparity, posinf=0.0)).clip(0, 63).astype(np.uint8)
    truth = scan_from_disparity(exact, camera).ranges_m
    scan = scan_from_disparity(compute_disparity(frame.left, frame.right, StereoParams()),
                               camera)
    column = (camera.focal_px * -np.tan(scan.angles_rad()) + (world.camera.width - 1) / 2.0)
    blocked = np.isfinite(truth) & (column >= 64)
    assert blocked.sum() > 50
    r = scan.ranges_m[blocked]
    assert not np.isposinf(r).any()
    behind = np.isfinite(r) & (r > truth[blocked] * 1.25 + 0.05)
    assert not behind.any(), (np.flatnonzero(blocked)[behind], r[behind], truth[blocked][behind])


@pytest.mark.parametrize("x_wall", [0.3, 0.45])
def test_a_wall_nearer_than_the_disparity_range_is_never_free(x_wall):
    """Nearer than f B / 63 = 0.53 m the method returns garbage (the true disparity lies
    beyond its search range): the rays are unknown or blocked, never free."""
    world = World(Arena(-20.0, x_wall, -20.0, 20.0), (), RobotStart(0.0, 0.0, 0.0),
                  CameraRig(noise_std=1.5), seed=3)
    frame = render(world)
    disparity = compute_disparity(frame.left, frame.right, StereoParams())
    scan = scan_from_disparity(disparity, camera_block(world))
    assert not np.isposinf(scan.ranges_m).any(), describe(scan)


def test_erode_edges_takes_the_last_rays_before_a_jump_across_unknown_rays():
    from stereonav.common.perception.scan import erode_edges

    nan, inf = float("nan"), float("inf")
    r = np.array([2.0, 1.0, 1.0, 1.0, 1.0, 1.1, nan, nan, inf, 1.0, 1.0, 1.2, 2.5],
                 np.float32)
    out = erode_edges(r, 3, 1, 0.3)
    # left of the first surface (index 6 on): two unknown rays, then free: its last three
    # rays go; to its right (index 0) a farther ray: its first one goes
    assert np.isnan(out[[1, 3, 4, 5]]).all() and np.isfinite(out[2])
    # the second surface: free to its right, 2.5 m to its left
    assert np.isnan(out[[9, 10, 11]]).all()
    assert out[0] == 2.0 and out[12] == 2.5 and out[8] == inf
    # a surface next to a nearer one is not an edge; unknown is never the far side
    flat = np.array([1.0, 1.0, 1.05, 1.1, nan, nan, nan], np.float32)
    assert np.array_equal(erode_edges(flat, 3, 1, 0.3), flat, equal_nan=True)
    assert np.array_equal(erode_edges(r, 0, 0, 0.3), r, equal_nan=True)


@pytest.mark.parametrize("x, y_edge", [(1.5, 0.2), (2.0, 0.3), (2.5, 0.1)])
def test_a_jambs_range_is_not_carried_past_its_left_edge(x, y_edge):
    """A jamb (a box whose left edge is at ``y_edge``, nothing behind it within 3 m): the
    stereo's window carries its range 4-5 rays (2-4 cm at these ranges) past its edge,
    into the door; eroded, at most 2, and every ray of its face well inside the edge
    still reads it."""
    jamb = Box(x + 0.1, y_edge - 1.0, 0.2, 2.0, 1.0, 0.0)
    world = World(Arena(-20.0, 6.0, -20.0, 20.0, walls=True), (jamb,),
                  RobotStart(0.0, 0.0, 0.0), CameraRig(), seed=3)
    frame = render(world)
    camera = camera_block(world)
    disparity = compute_disparity(frame.left, frame.right, StereoParams())
    edge = math.atan2(y_edge - CameraRig().baseline_m / 2.0, x)   # from the left camera
    counts = []
    for params in (ScanParams(edge_left_rays=0, edge_right_rays=0),
                   ScanParams(edge_left_rays=3, edge_right_rays=1)):
        scan = scan_from_disparity(disparity, camera, params)
        a, r = scan.angles_rad(), scan.ranges_m
        past = (a > edge) & np.isfinite(r) & (np.abs(r - x / np.cos(a)) < 0.1 * x)
        face = (a < edge - 0.02) & (a > edge - 0.3)
        assert np.isfinite(r[face]).mean() > 0.95
        counts.append(int(past.sum()))
    assert counts[0] >= 4 and counts[1] <= 2, counts
