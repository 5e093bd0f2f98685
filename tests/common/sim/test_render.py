"""The renderer against analytic disparity, and its determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereonav.common.sim.render import GROUND, StereoRenderer, render
from stereonav.common.sim.world import Arena, Box, CameraRig, Pose, World

CAM = CameraRig(width=160, height=120, focal_px=138.5, baseline_m=0.12, height_m=0.6)


def _world(**kw: object) -> World:
    arena = kw.pop("arena", Arena(-50, 50, -50, 50, walls=False))
    return World(arena, kw.pop("obstacles", ()), camera=kw.pop("camera", CAM),  # type: ignore[arg-type]
                 **kw)  # type: ignore[arg-type]


def test_ground_disparity_of_a_level_camera_is_b_times_v_minus_cy_over_h() -> None:
    f = render(_world())
    v = np.arange(CAM.height, dtype=np.float64)[:, None]
    expected = np.broadcast_to(CAM.baseline_m * (v - CAM.cy) / CAM.height_m, f.disparity.shape)
    below = v[:, 0] > CAM.cy
    np.testing.assert_allclose(f.disparity[below], expected[below], rtol=1e-6)
    assert np.all(f.disparity[~below] == 0.0)          # the horizon and above: sky, d = 0
    np.testing.assert_allclose(f.right_disparity[below], expected[below], rtol=1e-6)


def test_ground_disparity_of_a_pitched_camera() -> None:
    pitch = 10.0
    cam = CameraRig(width=160, height=120, focal_px=138.5, height_m=0.6, pitch_deg=pitch)
    f = render(_world(camera=cam))
    p = math.radians(pitch)
    v = np.arange(cam.height, dtype=np.float64)
    d_row = cam.baseline_m * ((v - cam.cy) * math.cos(p) + cam.focal_px * math.sin(p)) \
        / cam.height_m
    seen = d_row > 0
    np.testing.assert_allclose(f.disparity[seen], np.repeat(d_row[seen, None], cam.width, 1),
                               rtol=1e-6)


@pytest.mark.parametrize(("yaw_deg", "arena"), [
    (0.0, Arena(-10, 4.0, -10, 10, wall_height=10.0)),
    (90.0, Arena(-10, 10, -10, 4.0, wall_height=10.0)),
    (-135.0, Arena(-4.0 / math.sqrt(2) * 2, 10, -10, 10, wall_height=10.0)),
])
def test_a_wall_at_depth_z_has_disparity_f_b_over_z(yaw_deg: float, arena: Arena) -> None:
    f = StereoRenderer(_world(arena=arena)).render(Pose(0.0, 0.0, yaw_deg))
    upper = f.disparity[: int(CAM.cy)]                    # above the horizon: all wall
    if yaw_deg in (0.0, 90.0):
        np.testing.assert_allclose(upper, CAM.focal_px * CAM.baseline_m / 4.0, rtol=1e-6)
    else:   # the x_min wall seen at 45 degrees: depth varies across, constant along columns
        assert np.all(upper > 0) and np.ptp(upper, axis=0).max() < 1e-4


def test_a_fronto_parallel_box_face_and_the_right_view_agree() -> None:
    # near face at x = 2.7 m: d = f B / 2.7 in the middle of the image
    box = Box(3.0, 0.0, 0.6, 1.2, 1.0)
    f = render(_world(obstacles=(box,), seed=3))
    d_face = CAM.focal_px * CAM.baseline_m / 2.7
    assert f.disparity[50, 80] == pytest.approx(d_face, rel=1e-6)
    # every left pixel on the face sees the same world point as right pixel x - d
    rows, cols = np.nonzero(np.abs(f.disparity - d_face) < 1e-4)
    assert rows.size > 500
    xr = np.round(cols - f.disparity[rows, cols]).astype(int)
    # the sub-pixel disparity, so compare with the right image interpolated at x - d
    frac = (cols - f.disparity[rows, cols]) - np.floor(cols - f.disparity[rows, cols])
    x0 = np.floor(cols - f.disparity[rows, cols]).astype(int)
    right = f.right.astype(float)
    interp = right[rows, x0] * (1 - frac) + right[rows, x0 + 1] * frac
    assert np.median(np.abs(interp - f.left[rows, cols])) < 8.0
    np.testing.assert_allclose(f.right_disparity[rows, xr], d_face, rtol=1e-5)


def test_textures_are_world_anchored_and_frames_reproducible() -> None:
    cam = CameraRig(width=160, height=120, focal_px=138.5, noise_std=2.0)
    world = _world(camera=cam, obstacles=(Box(3.0, 0.0, 0.6, 1.2, 1.0),), seed=5)
    r = StereoRenderer(world)
    a, b = r.render(Pose(0, 0, 0), frame=4), r.render(Pose(0, 0, 0), frame=4)
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    c = r.render(Pose(0, 0, 0), frame=5)
    assert not np.array_equal(a.left, c.left)             # fresh noise each frame
    assert np.abs(a.left.astype(int) - c.left).mean() < 4   # ... and nothing else changed
    other = StereoRenderer(World(world.arena, world.obstacles, camera=cam, seed=6))
    assert np.abs(other.render(Pose(0, 0, 0), 4).left.astype(int) - a.left).mean() > 10


def test_texture_none_shades_walls_and_obstacles_uniformly() -> None:
    """``texture: none``: a box face and a wall are one gray each (plus sensor noise),
    the ground keeps its texture; the geometry (exact disparity) is the same."""
    cam = CameraRig(width=160, height=120, focal_px=138.5, noise_std=1.5)
    arena = Arena(-5, 6, -5, 5, walls=True)
    obstacles = (Box(3.0, 0.0, 0.6, 1.2, 1.0),)
    textured = render(_world(arena=arena, camera=cam, obstacles=obstacles, seed=5))
    blank = render(_world(arena=arena, camera=cam, obstacles=obstacles, seed=5,
                          texture="none"))
    np.testing.assert_array_equal(blank.disparity, textured.disparity)
    face = np.abs(blank.disparity - cam.focal_px * cam.baseline_m / 2.7) < 1e-4
    wall = np.abs(blank.disparity - cam.focal_px * cam.baseline_m / 6.0) < 1e-4
    wall[cam.height // 2:] = False                          # above the horizon only
    ground = np.zeros_like(face)
    ground[-20:] = True
    assert face.sum() > 500 and wall.sum() > 500
    for region in (face, wall):
        assert blank.left[region].std() < 2.5               # the sensor noise (1.5) alone
        assert textured.left[region].std() > 20
    assert blank.left[ground].std() > 10                    # the ground is still textured


def test_surface_ids_see_the_ground_below_the_horizon() -> None:
    r = StereoRenderer(_world())
    left, _ = r.centres(Pose(0, 0, 0))
    depth, sid = r.cast(left, r.rays(Pose(0, 0, 0)))
    assert np.all(sid[int(CAM.cy) + 1:] == GROUND)
    assert np.all(np.isinf(depth[: int(CAM.cy) + 1]))


def test_an_obstacle_with_index_8190_or_more_renders() -> None:
    """The surface id was int16 (OBSTACLE + 4 i + face): the simulator crashed as soon as
    an obstacle with index >= 8,190 was visible. 8,200 small boxes behind the camera and
    the last one in front of it."""
    hidden = tuple(Box(-20.0 - 0.01 * i, 0.0, 0.05, 0.05, 0.05) for i in range(8199))
    world = World(Arena(-40.0, 20.0, -10.0, 10.0), (*hidden, Box(3.0, 0.0, 0.6, 1.2, 1.0)),
                  camera=CAM)
    frame = render(world, Pose(0.0, 0.0, 0.0))
    centre = frame.disparity[CAM.height // 2, CAM.width // 2]
    assert centre == pytest.approx(CAM.focal_px * CAM.baseline_m / (3.0 - 0.3), rel=0.02)


def _same_frames(world: World, poses: list[Pose]) -> None:
    fast, reference = StereoRenderer(world), StereoRenderer(world, engine="numpy")
    for k, pose in enumerate(poses):
        a, b = fast.render(pose, frame=k), reference.render(pose, frame=k)
        for name in ("left", "right", "disparity", "right_disparity"):
            x, y = getattr(a, name), getattr(b, name)
            assert x.dtype == y.dtype and np.array_equal(x, y), (name, pose, int((x != y).sum()))


@pytest.mark.parametrize("world_set", ["random", "dense", "posts", "corridor", "doorway"])
def test_the_numba_engine_draws_the_numpy_engines_pixels_to_the_bit(world_set: str) -> None:
    """The default engine is the reference computed pixel by pixel: every image and exact
    disparity equal, noise included, from the start and from poses all over the arena
    (facing walls, beside and against obstacles)."""
    from stereonav.common.sim.world import world_of_set

    rng = np.random.default_rng(11)
    for seed in (0, 1):
        world = world_of_set(world_set, seed)
        poses = [world.robot.pose] + [
            Pose(float(rng.uniform(-0.8, 6.8)), float(rng.uniform(-2.8, 2.8)),
                 float(rng.uniform(-180.0, 180.0))) for _ in range(2)]
        _same_frames(world, poses)


def test_the_engines_agree_on_tops_pitch_rotated_boxes_and_open_arenas() -> None:
    """A camera above the obstacles (box and cylinder tops), pitched down, boxes turned, no
    walls (sky) and noise: the cases the random worlds rarely show."""
    from stereonav.common.sim.world import Cylinder

    cam = CameraRig(width=96, height=72, focal_px=83.0, height_m=1.6, pitch_deg=25.0,
                    noise_std=3.0)
    obstacles = (Box(2.0, 0.3, 0.6, 1.0, 0.8, yaw_deg=33.0), Cylinder(2.5, -0.8, 0.3, 1.0),
                 Box(1.2, -0.2, 0.2, 0.2, 2.4, yaw_deg=-70.0), Cylinder(4.0, 1.0, 0.05, 2.0))
    for arena in (Arena(-50, 50, -50, 50, walls=False), Arena(-1, 6, -3, 3)):
        world = _world(camera=cam, obstacles=obstacles, seed=3, arena=arena)
        _same_frames(world, [Pose(0, 0, 0), Pose(0.5, 0.0, 12.0), Pose(1.6, 0.3, -40.0),
                             Pose(2.0, -1.6, 90.0), Pose(3.0, 0.0, 180.0)])


def test_an_unknown_engine_is_refused() -> None:
    with pytest.raises(ValueError, match="engine"):
        StereoRenderer(_world(), engine="opengl")


def test_the_engines_agree_on_untextured_worlds() -> None:
    """``texture: none`` (walls and obstacles one shade per face) in both engines."""
    import dataclasses

    from stereonav.common.sim.world import random_world

    if "texture" not in {f.name for f in dataclasses.fields(World)}:
        pytest.skip("the world's texture field comes with the untextured worlds (branch scan)")
    world = dataclasses.replace(random_world(2), texture="none")
    _same_frames(world, [world.robot.pose, Pose(2.0, 1.0, -60.0)])
    plain = StereoRenderer(world).render(world.robot.pose)
    textured = StereoRenderer(random_world(2)).render(world.robot.pose)
    assert not np.array_equal(plain.left, textured.left)
