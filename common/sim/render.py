"""What the robot's stereo camera sees: a ray-cast pinhole pair with exact disparity.

Each pixel's ray, from each optical centre, is intersected with the ground plane (z = 0),
the arena walls, the boxes (slabs in their own frame) and the cylinders (side and top);
the nearest hit wins, which is occlusion done right in each view on its own. Rays that hit
nothing see the sky (disparity 0).

Camera frame: X right, Y down, Z forward (the optical axis). A ray through pixel (u, v) is
``(u - c_x)/f X + (v - c_y)/f Y + Z`` in world coordinates, so its parameter at a hit *is*
the depth Z and the exact disparity is ``d = f B / Z`` (float). For a level camera at
height h the ground at row v gives ``d = B (v - c_y) / h``, a wall at depth Z ``f B / Z``.

Texture is anchored in the world: every surface point has coordinates on its surface
(metres) fed to a seeded, band-limited value noise (the octaves of
:func:`stereonav.common.datasets.scenes.texture`, in float32, computed only where an octave
is coarser than two pixel footprints); the footprint depends only on the point and the
rig's centre, so the left and the right view sample the same function, as real surfaces
do. A fixed light gives the faces of a box different shades. Sensor noise
(``camera.noise_std``) is drawn per view and frame from a generator seeded by (world seed,
frame, view): the same frame is the same pixels, whatever the machine.

Vectorised numpy, float64; obstacles are first culled per ray by their bounding circle.
A 320 x 240 pair with a handful of obstacles renders in about 20-40 ms on one core.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from stereonav.common.sim.world import Box, Cylinder, Pose, World

__all__ = ["ENGINES", "SKY", "StereoFrame", "StereoRenderer", "render", "texture"]

log = logging.getLogger(__name__)

#: surface ids: 0 sky, 1 ground, 2..5 walls (x_min, x_max, y_min, y_max); obstacle i has
#: ``OBSTACLE + 4 i + face`` (face 0: box x-side / cylinder side, 1: box y-side, 2: top)
SKY, GROUND, WALL_X_MIN, WALL_X_MAX, WALL_Y_MIN, WALL_Y_MAX, OBSTACLE = 0, 1, 2, 3, 4, 5, 10
#: how a frame is computed: ``numba`` (default: one compiled pass per view) or ``numpy``
#: (the reference); the same pixels and disparities to the bit
ENGINES = ("numba", "numpy")
_LIGHT = np.array([0.35, 0.55, 0.76]) / np.linalg.norm([0.35, 0.55, 0.76])


@dataclass(frozen=True)
class StereoFrame:
    """One rendered pair: uint8 gray images and the exact float32 disparities of the left
    view (the reference of the stereo method) and of the right view (0 where sky)."""

    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray
    right_disparity: np.ndarray


_GRID = 256
#: (cell size in metres, amplitude) of the value-noise octaves (as stereonav synth)
_OCTAVES: tuple[tuple[float, float], ...] = (
    (0.006, 0.8), (0.015, 1.0), (0.04, 0.9), (0.1, 0.7), (0.25, 0.6))
_AMP_SUM = sum(a for _, a in _OCTAVES)


@lru_cache(maxsize=64)
def _grids(seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x5173])
    out = []
    for _ in _OCTAVES:
        g = rng.random(_GRID * _GRID, dtype=np.float32)
        g.flags.writeable = False
        out.append(g)
    return tuple(out)


def texture(seed: int, s: np.ndarray, t: np.ndarray, footprint: np.ndarray | float
            ) -> np.ndarray:
    """Band-limited value noise in [0, 1] (float32) at surface coordinates (s, t) metres;
    an octave fades out where its cell is under two footprints (metres per pixel)."""
    s = np.asarray(s, np.float64)
    t = np.asarray(t, np.float64)
    fp = np.broadcast_to(np.asarray(footprint, np.float64), s.shape)
    acc = np.zeros(s.shape, np.float32)
    for grid, (cell, amp) in zip(_grids(seed), _OCTAVES, strict=True):
        weight = np.clip(cell / fp - 1.0, 0.0, 1.0).astype(np.float32)
        live = np.flatnonzero(weight > 0.0)
        if live.size == 0:
            continue
        gx = s.reshape(-1)[live] / cell
        gy = t.reshape(-1)[live] / cell
        fx0 = np.floor(gx)
        fy0 = np.floor(gy)
        fx = (gx - fx0).astype(np.float32)
        fy = (gy - fy0).astype(np.float32)
        ix = fx0.astype(np.int64) % _GRID
        iy = (fy0.astype(np.int64) % _GRID) * _GRID
        ix1 = (ix + 1) % _GRID
        iy1 = (iy + _GRID) % (_GRID * _GRID)
        sx = fx * fx * (3.0 - 2.0 * fx)
        sy = fy * fy * (3.0 - 2.0 * fy)
        a = grid[iy + ix]
        b = grid[iy + ix1]
        c = grid[iy1 + ix]
        d = grid[iy1 + ix1]
        top = a + (b - a) * sx
        bot = c + (d - c) * sx
        value = top + (bot - top) * sy
        acc.reshape(-1)[live] += (amp * weight.reshape(-1)[live]) * (value - 0.5)
    return 0.5 + acc * np.float32(1.8 / _AMP_SUM)


class StereoRenderer:
    """Renders one world from any pose (the per-pixel ray directions are computed once)."""

    def __init__(self, world: World, *, engine: str = "numba") -> None:
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
        self.world = world
        self.engine = engine
        cam = world.camera
        u = np.arange(cam.width, dtype=np.float64)
        v = np.arange(cam.height, dtype=np.float64)
        self._a = ((u - cam.cx) / cam.focal_px)[None, :]          # along X (right)
        self._b = ((v - cam.cy) / cam.focal_px)[:, None]          # along Y (down)
        self.shape = (cam.height, cam.width)
        self._kernel_inputs: dict[str, np.ndarray] | None = None

    # ------------------------------------------------------------------ geometry
    def _basis(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World vectors of the camera axes X (right), Y (down), Z (forward)."""
        yaw = math.radians(pose.yaw_deg)
        pitch = math.radians(self.world.camera.pitch_deg)
        fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        z_axis = math.cos(pitch) * fwd - math.sin(pitch) * up
        y_axis = -math.cos(pitch) * up - math.sin(pitch) * fwd
        return right, y_axis, z_axis

    def rays(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World components (dx, dy, dz), each H x W, of every pixel's ray (unit depth)."""
        x_axis, y_axis, z_axis = self._basis(pose)
        return tuple(np.ascontiguousarray(np.broadcast_to(  # type: ignore[return-value]
            self._a * x_axis[k] + self._b * y_axis[k] + z_axis[k], self.shape))
            for k in range(3))

    def centres(self, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """World positions of the left and right optical centres."""
        cam = self.world.camera
        x_axis = self._basis(pose)[0]
        mid = np.array([pose.x, pose.y, cam.height_m])
        return mid - 0.5 * cam.baseline_m * x_axis, mid + 0.5 * cam.baseline_m * x_axis

    def cast(self, origin: np.ndarray, rays: tuple[np.ndarray, np.ndarray, np.ndarray]
             ) -> tuple[np.ndarray, np.ndarray]:
        """Depth of the nearest hit (inf for sky) and its surface id, per pixel."""
        dx, dy, dz = rays
        ox, oy, oz = (float(c) for c in origin)
        depth = np.full(self.shape, np.inf)
        sid = np.zeros(self.shape, np.int32)   # OBSTACLE + 4 i + face: int16 overflowed at i 8190
        with np.errstate(divide="ignore", invalid="ignore"):
            if oz > 0.0:
                hit = -oz / dz
                hit[dz >= 0.0] = np.inf
                np.copyto(depth, hit)
                sid[hit < np.inf] = GROUND
            arena = self.world.arena
            if arena.walls:
                tx = (np.where(dx > 0, arena.x_max, arena.x_min) - ox) / dx
                ty = (np.where(dy > 0, arena.y_max, arena.y_min) - oy) / dy
                tx[~(tx >= 0.0)] = np.inf          # parallel to a wall (-inf, nan)
                ty[~(ty >= 0.0)] = np.inf
                along_x = tx <= ty
                hit = np.minimum(tx, ty)
                z = oz + hit * dz
                better = (hit < depth) & (z >= 0.0) & (z <= arena.wall_height)
                depth[better] = hit[better]
                wall = np.where(along_x, np.where(dx > 0, WALL_X_MAX, WALL_X_MIN),
                                np.where(dy > 0, WALL_Y_MAX, WALL_Y_MIN))
                sid[better] = wall[better]
            flat_depth, flat_sid = depth.reshape(-1), sid.reshape(-1)
            fdx, fdy, fdz = dx.reshape(-1), dy.reshape(-1), dz.reshape(-1)
            dxy2 = fdx * fdx + fdy * fdy
            dxy = np.sqrt(dxy2)
            for i, ob in enumerate(self.world.obstacles):
                reach = ob.radius if isinstance(ob, Cylinder) else 0.5 * math.hypot(
                    ob.size_x, ob.size_y)
                cx, cy = ob.x - ox, ob.y - oy
                along = fdx * cx + fdy * cy
                # squared distance of the obstacle's centre from the ray (in the ground plane)
                perp2 = (cx * cx + cy * cy) - along * along / np.maximum(dxy2, 1e-300)
                idx = np.flatnonzero((perp2 <= reach * reach + 1e-9) & (along > -reach * dxy))
                if idx.size == 0:
                    continue
                rx, ry, rz = fdx[idx], fdy[idx], fdz[idx]
                if isinstance(ob, Box):
                    hit, face = _hit_box(ob, ox, oy, oz, rx, ry, rz)
                else:
                    hit, face = _hit_cylinder(ob, ox, oy, oz, rx, ry, rz)
                better = hit < flat_depth[idx]
                flat_depth[idx[better]] = hit[better]
                flat_sid[idx[better]] = OBSTACLE + 4 * i + face[better].astype(np.int32)
        return depth, sid

    # ------------------------------------------------------------------ shading
    def _shade(self, origin: np.ndarray, rig_mid: np.ndarray,
               rays: tuple[np.ndarray, np.ndarray, np.ndarray], depth: np.ndarray,
               sid: np.ndarray) -> np.ndarray:
        world, cam = self.world, self.world.camera
        seed = world.seed * 1009
        gray = np.empty(self.shape)
        flat_sid = sid.reshape(-1)
        flat_gray = gray.reshape(-1)
        d = [r.reshape(-1) for r in rays]
        flat_depth = depth.reshape(-1)
        order = np.argsort(flat_sid, kind="stable")
        ids, starts = np.unique(flat_sid[order], return_index=True)
        bounds = [*starts[1:], order.size]
        for sid_value, lo, hi in zip(ids, starts, bounds, strict=True):
            idx = order[lo:hi]
            s_id = int(sid_value)
            if s_id == SKY:
                az = np.arctan2(d[1][idx], d[0][idx])
                el = d[2][idx] / np.hypot(d[0][idx], d[1][idx])
                tex = texture(seed + 3, az * 8.0, el * 8.0, 8.0 / cam.focal_px)
                flat_gray[idx] = 200.0 + 40.0 * (tex - 0.5)
                continue
            t = flat_depth[idx]
            px = origin[0] + t * d[0][idx]
            py = origin[1] + t * d[1][idx]
            pz = origin[2] + t * d[2][idx]
            material, s, q, normal, base = self._surface(s_id, px, py, pz)
            if world.texture == "none" and s_id != GROUND:
                tex = np.full_like(px, 0.5)  # walls and obstacles: uniform, shaded per face
            else:
                vx, vy, vz = px - rig_mid[0], py - rig_mid[1], pz - rig_mid[2]
                reach = np.sqrt(vx * vx + vy * vy + vz * vz)
                cos_i = np.abs(vx * normal[0] + vy * normal[1] + vz * normal[2]) / reach
                footprint = reach / (cam.focal_px * np.maximum(cos_i, 0.05))
                tex = texture(seed + material, s, q, footprint)
            light = 0.75 + 0.25 * np.maximum(
                normal[0] * _LIGHT[0] + normal[1] * _LIGHT[1] + normal[2] * _LIGHT[2], 0.0)
            flat_gray[idx] = base * light + 255.0 * (tex - 0.5)
        return gray

    def _surface(self, s_id: int, px: np.ndarray, py: np.ndarray, pz: np.ndarray
                 ) -> tuple[int, np.ndarray, np.ndarray, tuple[np.ndarray | float, ...],
                            float]:
        """(texture material, surface coordinates s and q (m), normal, base brightness)."""
        if s_id == GROUND:
            return 2, px, py, (0.0, 0.0, 1.0), 120.0
        if s_id in (WALL_X_MIN, WALL_X_MAX):
            sign = 1.0 if s_id == WALL_X_MIN else -1.0
            return 1, py + 40.0 * (s_id - 2), pz, (sign, 0.0, 0.0), 155.0
        if s_id in (WALL_Y_MIN, WALL_Y_MAX):
            sign = 1.0 if s_id == WALL_Y_MIN else -1.0
            return 1, px + 40.0 * (s_id - 2), pz, (0.0, sign, 0.0), 155.0
        i, face = divmod(s_id - OBSTACLE, 4)
        ob = self.world.obstacles[i]
        material = 100 + i % 32
        base = 100.0 + 70.0 * ((i * 0.618) % 1.0)
        if face == 2:                                   # top, of either kind
            return material, px + 7.0, py + 3.0, (0.0, 0.0, 1.0), base
        if isinstance(ob, Cylinder):
            lx, ly = px - ob.x, py - ob.y
            s = ob.radius * np.arctan2(ly, lx)
            return material, s, pz, (lx / ob.radius, ly / ob.radius, 0.0), base
        lx, ly = ob.local(px, py)
        yaw = math.radians(ob.yaw_deg)
        c, sn = math.cos(yaw), math.sin(yaw)
        if face == 0:                                   # a side facing local +-x
            sign = np.sign(lx)
            return material, ly + 2.0 * sign, pz, (c * sign, sn * sign, 0.0), base
        sign = np.sign(ly)
        return material, lx + 5.0 * sign, pz, (-sn * sign, c * sign, 0.0), base

    # ------------------------------------------------------------------ numba engine
    def _kernel_obstacles(self) -> dict[str, np.ndarray]:
        """The world as :func:`_render_kernels.render_view` takes it, with every value the
        numpy code computes in Python scalars computed here the same way."""
        if self._kernel_inputs is None:
            from stereonav.common.sim._render_kernels import KIND_BOX, KIND_CYLINDER

            world = self.world
            obs = world.obstacles
            kind = np.array([KIND_CYLINDER if isinstance(ob, Cylinder) else KIND_BOX
                             for ob in obs], np.int64)
            geo = np.zeros((len(obs), 8))
            base = np.zeros(len(obs))
            for i, ob in enumerate(obs):
                if isinstance(ob, Cylinder):
                    geo[i] = (ob.x, ob.y, ob.radius, 0.0, ob.height, 1.0, 0.0, ob.radius)
                else:
                    yaw = math.radians(ob.yaw_deg)
                    geo[i] = (ob.x, ob.y, ob.size_x, ob.size_y, ob.height, math.cos(yaw),
                              math.sin(yaw), 0.5 * math.hypot(ob.size_x, ob.size_y))
                base[i] = 100.0 + 70.0 * ((i * 0.618) % 1.0)
            seed = world.seed * 1009
            # texture materials: sky, walls, ground, then the obstacles' (100 + i % 32)
            materials = [3, 1, 2, *(100 + j for j in range(min(len(obs), 32)))]
            a = world.arena
            self._kernel_inputs = {
                "kind": kind, "geo": geo, "base": base,
                "grids": np.stack([np.stack(_grids(seed + m)) for m in materials]),
                "cells": np.array([c for c, _ in _OCTAVES], np.float64),
                "amps": np.array([amp for _, amp in _OCTAVES], np.float32),
                "arena": np.array([a.x_min, a.x_max, a.y_min, a.y_max, a.wall_height]),
                "light": np.ascontiguousarray(_LIGHT, np.float64)}
        return self._kernel_inputs

    def _render_view(self, origin: np.ndarray, mid: np.ndarray,
                     rays: tuple[np.ndarray, np.ndarray, np.ndarray], view: int, frame: int
                     ) -> tuple[np.ndarray, np.ndarray]:
        """The image and the exact disparity of one view by the numba kernels: the numbers
        of :meth:`cast`, :meth:`_shade` and the noise of :meth:`render` to the bit."""
        from stereonav.common.sim._render_kernels import finish_view, render_view

        k = self._kernel_obstacles()
        ox, oy = float(origin[0]), float(origin[1])
        local_o = np.zeros((len(self.world.obstacles), 2))
        for i, ob in enumerate(self.world.obstacles):
            local_o[i] = (ox - ob.x, oy - ob.y) if isinstance(ob, Cylinder) else ob.local(ox, oy)
        depth = np.empty(self.shape)
        gray = np.empty(self.shape)
        render_view(rays[0].reshape(-1), rays[1].reshape(-1), rays[2].reshape(-1),
                    np.ascontiguousarray(origin, np.float64),
                    np.ascontiguousarray(mid, np.float64), k["arena"],
                    bool(self.world.arena.walls), k["kind"], k["geo"], local_o, k["grids"],
                    k["cells"], k["amps"], np.float32(1.8 / _AMP_SUM),
                    float(self.world.camera.focal_px), k["light"], k["base"],
                    getattr(self.world, "texture", "default") == "none",
                    depth.reshape(-1), gray.reshape(-1))
        cam = self.world.camera
        u3 = None
        if cam.noise_std > 0:
            rng = np.random.default_rng([self.world.seed, int(frame), view + 1])
            u3 = rng.random((3, *self.shape)).reshape(3, -1)
        image = np.empty(self.shape, np.uint8)
        disparity = np.empty(self.shape, np.float32)
        finish_view(gray.reshape(-1), u3, 2.0 * cam.noise_std, depth.reshape(-1),
                    cam.focal_px * cam.baseline_m, image.reshape(-1), disparity.reshape(-1))
        return image, disparity

    # ------------------------------------------------------------------ the pair
    def render(self, pose: Pose, frame: int = 0) -> StereoFrame:
        cam = self.world.camera
        rays = self.rays(pose)
        left_c, right_c = self.centres(pose)
        mid = 0.5 * (left_c + right_c)
        images, disps = [], []
        for view, origin in enumerate((left_c, right_c)):
            if self.engine == "numba":
                image, disparity = self._render_view(origin, mid, rays, view, frame)
                images.append(image)
                disps.append(disparity)
                continue
            depth, sid = self.cast(origin, rays)
            gray = self._shade(origin, mid, rays, depth, sid)
            if cam.noise_std > 0:
                # Irwin-Hall(3), std 0.5 per unit: arithmetic only, the same everywhere
                rng = np.random.default_rng([self.world.seed, int(frame), view + 1])
                u3 = rng.random((3, *self.shape))
                gray += (u3[0] + u3[1] + u3[2] - 1.5) * (2.0 * cam.noise_std)
            images.append(np.clip(np.floor(gray + 0.5), 0, 255).astype(np.uint8))
            with np.errstate(divide="ignore"):
                disps.append((cam.focal_px * cam.baseline_m / depth).astype(np.float32))
        return StereoFrame(images[0], images[1], disps[0], disps[1])


def _hit_box(ob: Box, ox: float, oy: float, oz: float, dx: np.ndarray, dy: np.ndarray,
             dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry depth of rays into a box (inf: missed) and the face entered (0 x, 1 y, 2 top)."""
    lox, loy = ob.local(ox, oy)
    yaw = math.radians(ob.yaw_deg)
    c, s = math.cos(yaw), math.sin(yaw)
    ldx, ldy = c * dx + s * dy, -s * dx + c * dy
    near, far = [], []
    for o, d, half_lo, half_hi in ((lox, ldx, -ob.size_x / 2, ob.size_x / 2),
                                   (loy, ldy, -ob.size_y / 2, ob.size_y / 2),
                                   (oz, dz, 0.0, ob.height)):
        t1 = (half_lo - o) / d
        t2 = (half_hi - o) / d
        near.append(np.fmin(t1, t2))
        far.append(np.fmax(t1, t2))
    t_near = np.fmax(np.fmax(near[0], near[1]), near[2])
    t_far = np.fmin(np.fmin(far[0], far[1]), far[2])
    hit = (t_near <= t_far) & (t_near > 1e-9)
    face = np.where(near[2] >= np.fmax(near[0], near[1]), 2,
                    np.where(near[0] >= near[1], 0, 1)).astype(np.int16)
    return np.where(hit, t_near, np.inf), face


def _hit_cylinder(ob: Cylinder, ox: float, oy: float, oz: float, dx: np.ndarray,
                  dy: np.ndarray, dz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Entry depth of rays into a cylinder (inf: missed) and the face (0 side, 2 top)."""
    lx, ly = ox - ob.x, oy - ob.y
    a = dx * dx + dy * dy
    b = 2.0 * (lx * dx + ly * dy)
    c = lx * lx + ly * ly - ob.radius * ob.radius
    disc = b * b - 4.0 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    t_side = (-b - root) / (2.0 * a)
    z = oz + t_side * dz
    side = (disc >= 0.0) & (t_side > 1e-9) & (z >= 0.0) & (z <= ob.height)
    hit = np.where(side, t_side, np.inf)
    face = np.zeros(dx.shape, np.int16)
    if oz > ob.height:
        t_top = np.where(dz < 0.0, (ob.height - oz) / dz, np.inf)
        tx, ty = lx + t_top * dx, ly + t_top * dy
        top = (tx * tx + ty * ty <= ob.radius * ob.radius) & (t_top < hit)
        hit = np.where(top, t_top, hit)
        face[top] = 2
    return hit, face


def render(world: World, pose: Pose | None = None, frame: int = 0) -> StereoFrame:
    """The pair the robot's camera sees at ``pose`` (default: the world's start)."""
    return StereoRenderer(world).render(pose or world.robot.pose, frame)
