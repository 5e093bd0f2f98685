"""The renderer's per-pixel work compiled with numba: the numpy code of
:mod:`stereonav.common.sim.render` pixel by pixel, the same numbers to the bit.

Every operation is the numpy one in the same order and precision (float64 geometry, the
texture's float32 arithmetic with float32 constants, no fused multiply-add: numba contracts
nothing without ``fastmath``; division by zero gives inf or NaN as in numpy,
``error_model="numpy"``), so a frame is the same pixels whichever engine drew it
(``tests/common/sim/test_render.py`` compares them on many poses and worlds). What it
saves is numpy's temporaries and per-surface gathers: a frame costs about a third.
Obstacles come as arrays, one row each (``KIND_BOX``/``KIND_CYLINDER``), with every value
the numpy code computes in Python scalars (sines, half-diagonals, the origin in a box's
frame) computed in Python beforehand (``StereoRenderer._kernel_obstacles``), so no
transcendental is evaluated differently.

``cache=True``: compiled once per install, as the stereo kernels
(:mod:`stereonav.common.method._kernels`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

KIND_BOX, KIND_CYLINDER = 0, 1
#: surface ids, as render.py
_SKY, _GROUND, _WXMIN, _WXMAX, _WYMIN, _WYMAX, _OBSTACLE = 0, 1, 2, 3, 4, 5, 10
_GRID = 256
_MASK = _GRID - 1
_F32_HALF = np.float32(0.5)
_F32_TWO = np.float32(2.0)
_F32_THREE = np.float32(3.0)


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fmin(a: float, b: float) -> float:
    """np.fmin: the other operand when one is NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a <= b else b


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _fmax(a: float, b: float) -> float:
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


@njit(cache=True, nogil=True, error_model="numpy")
def texture_at(grids: np.ndarray, cells: np.ndarray, amps: np.ndarray, s: float, t: float,
               fp: float, scale: np.float32) -> np.float32:
    """render.texture at one point: ``grids[k]`` the octave's 256 x 256 values (flat),
    ``cells``/``amps`` its cell size and amplitude, ``scale`` = float32(1.8 / sum amps)."""
    acc = np.float32(0.0)
    for k in range(cells.size):
        cell = cells[k]
        w64 = cell / fp - 1.0
        if w64 < 0.0:
            w64 = 0.0
        if w64 > 1.0:
            w64 = 1.0
        weight = np.float32(w64)
        if not weight > np.float32(0.0):
            continue
        gx = s / cell
        gy = t / cell
        fx0 = np.floor(gx)
        fy0 = np.floor(gy)
        fx = np.float32(gx - fx0)
        fy = np.float32(gy - fy0)
        # x % 256 with Python's (numpy's) sign rule is x & 255 in two's complement
        ix = np.int64(fx0) & _MASK
        iy = (np.int64(fy0) & _MASK) * _GRID
        ix1 = (ix + 1) & _MASK
        iy1 = (iy + _GRID) & (_GRID * _GRID - 1)
        sx = fx * fx * (_F32_THREE - _F32_TWO * fx)
        sy = fy * fy * (_F32_THREE - _F32_TWO * fy)
        g = grids[k]
        a = g[iy + ix]
        b = g[iy + ix1]
        c = g[iy1 + ix]
        d = g[iy1 + ix1]
        top = a + (b - a) * sx
        bot = c + (d - c) * sx
        value = top + (bot - top) * sy
        acc += (amps[k] * weight) * (value - _F32_HALF)
    return _F32_HALF + acc * scale


@njit(cache=True, nogil=True, error_model="numpy")
def _sign(x: float) -> float:
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x      # 0.0, -0.0 or NaN, as np.sign


@njit(cache=True, nogil=True, error_model="numpy")
def render_view(dx: np.ndarray, dy: np.ndarray, dz: np.ndarray, origin: np.ndarray,
                mid: np.ndarray, arena: np.ndarray, walls: bool,
                kind: np.ndarray, geo: np.ndarray, local_o: np.ndarray,
                grids: np.ndarray, cells: np.ndarray, amps: np.ndarray,
                scale: np.float32, focal: float, light: np.ndarray, base: np.ndarray,
                plain: bool, depth: np.ndarray, gray: np.ndarray) -> None:
    """Cast and shade one view into ``depth`` (inf: sky) and ``gray`` (float64, before
    noise), both flat like the rays ``dx, dy, dz``.

    ``arena``: x_min, x_max, y_min, y_max, wall_height. Obstacle i: ``kind[i]``, ``geo[i]``
    = x, y, size_x or radius, size_y, height, cos yaw, sin yaw, reach (bounding radius);
    ``local_o[i]`` = the origin in its frame (boxes) or origin - centre (cylinders).
    ``grids[m]``: the octaves of texture material m (0 sky, 1 wall, 2 ground,
    3 + j obstacle material 100 + j); ``base[i]`` an obstacle's brightness; ``plain``: walls
    and obstacles untextured (the world's ``texture: none``; ground and sky keep theirs)."""
    ox, oy, oz = origin[0], origin[1], origin[2]
    n = dx.size
    n_ob = kind.size
    # per obstacle: its centre from the origin, |c|^2, reach^2 + 1e-9 (the cull's margin)
    cull = np.empty((n_ob, 4))
    for i in range(n_ob):
        cx = geo[i, 0] - ox
        cy = geo[i, 1] - oy
        cull[i, 0] = cx
        cull[i, 1] = cy
        cull[i, 2] = cx * cx + cy * cy
        cull[i, 3] = geo[i, 7] * geo[i, 7] + 1e-9
    inf = np.inf
    for p in range(n):
        rx, ry, rz = dx[p], dy[p], dz[p]
        best = inf
        sid = _SKY
        # ground
        if oz > 0.0:
            if rz >= 0.0:
                hit = inf
            else:
                hit = -oz / rz
            best = hit
            if hit < inf:
                sid = _GROUND
        # walls
        if walls:
            tx = ((arena[1] if rx > 0 else arena[0]) - ox) / rx
            ty = ((arena[3] if ry > 0 else arena[2]) - oy) / ry
            if not tx >= 0.0:
                tx = inf
            if not ty >= 0.0:
                ty = inf
            along_x = tx <= ty
            hit = tx if tx <= ty else ty        # np.minimum (no NaN left)
            z = oz + hit * rz
            if hit < best and z >= 0.0 and z <= arena[4]:
                best = hit
                if along_x:
                    sid = _WXMAX if rx > 0 else _WXMIN
                else:
                    sid = _WYMAX if ry > 0 else _WYMIN
        # obstacles, culled by their bounding circle as the numpy code does
        dxy2 = rx * rx + ry * ry
        dxy = math.sqrt(dxy2)
        for i in range(n_ob):
            reach = geo[i, 7]
            cx = cull[i, 0]
            cy = cull[i, 1]
            along = rx * cx + ry * cy
            # the numpy code's cull (perp^2 = |c|^2 - along^2 / |d|^2 <= reach^2 + 1e-9)
            # times |d|^2, without the division: the two differ only for rays passing
            # 1e-9 m^2 outside the bounding circle, which hit nothing either way
            if not (cull[i, 2] * dxy2 - along * along <= cull[i, 3] * dxy2
                    and along > -reach * dxy):
                continue
            if kind[i] == KIND_BOX:
                c, s = geo[i, 5], geo[i, 6]
                lox, loy = local_o[i, 0], local_o[i, 1]
                ldx = c * rx + s * ry
                ldy = -s * rx + c * ry
                t1 = (-geo[i, 2] / 2 - lox) / ldx
                t2 = (geo[i, 2] / 2 - lox) / ldx
                n0 = _fmin(t1, t2)
                f0 = _fmax(t1, t2)
                t1 = (-geo[i, 3] / 2 - loy) / ldy
                t2 = (geo[i, 3] / 2 - loy) / ldy
                n1 = _fmin(t1, t2)
                f1 = _fmax(t1, t2)
                t1 = (0.0 - oz) / rz
                t2 = (geo[i, 4] - oz) / rz
                n2 = _fmin(t1, t2)
                f2 = _fmax(t1, t2)
                t_near = _fmax(_fmax(n0, n1), n2)
                t_far = _fmin(_fmin(f0, f1), f2)
                if t_near <= t_far and t_near > 1e-9:
                    hit = t_near
                else:
                    hit = inf
                if n2 >= _fmax(n0, n1):
                    face = 2
                elif n0 >= n1:
                    face = 0
                else:
                    face = 1
            else:
                r = geo[i, 2]
                lx, ly = local_o[i, 0], local_o[i, 1]
                a = rx * rx + ry * ry
                b = 2.0 * (lx * rx + ly * ry)
                cc = lx * lx + ly * ly - r * r
                disc = b * b - 4.0 * a * cc
                root = math.sqrt(disc if disc > 0.0 else 0.0)
                t_side = (-b - root) / (2.0 * a)
                z = oz + t_side * rz
                if disc >= 0.0 and t_side > 1e-9 and z >= 0.0 and z <= geo[i, 4]:
                    hit = t_side
                else:
                    hit = inf
                face = 0
                if oz > geo[i, 4]:
                    t_top = (geo[i, 4] - oz) / rz if rz < 0.0 else inf
                    ttx = lx + t_top * rx
                    tty = ly + t_top * ry
                    if ttx * ttx + tty * tty <= r * r and t_top < hit:
                        hit = t_top
                        face = 2
            if hit < best:
                best = hit
                sid = _OBSTACLE + 4 * i + face
        depth[p] = best
        # ---- shading
        if sid == _SKY:
            az = math.atan2(ry, rx)
            el = rz / math.hypot(rx, ry)
            tex = texture_at(grids[0], cells, amps, az * 8.0, el * 8.0,
                             8.0 / focal, scale)
            gray[p] = np.float32(200.0) + np.float32(40.0) * (tex - _F32_HALF)
            continue
        t = best
        px = ox + t * rx
        py = oy + t * ry
        pz = oz + t * rz
        if sid == _GROUND:
            m, s_c, q_c, nx, ny, nz, bright = 2, px, py, 0.0, 0.0, 1.0, 120.0
        elif sid == _WXMIN or sid == _WXMAX:
            sg = 1.0 if sid == _WXMIN else -1.0
            m, s_c, q_c, nx, ny, nz, bright = (1, py + 40.0 * (sid - 2), pz, sg, 0.0, 0.0,
                                               155.0)
        elif sid == _WYMIN or sid == _WYMAX:
            sg = 1.0 if sid == _WYMIN else -1.0
            m, s_c, q_c, nx, ny, nz, bright = (1, px + 40.0 * (sid - 2), pz, 0.0, sg, 0.0,
                                               155.0)
        else:
            i = (sid - _OBSTACLE) // 4
            face = (sid - _OBSTACLE) % 4
            m = 3 + i % 32
            bright = base[i]
            if face == 2:
                s_c, q_c, nx, ny, nz = px + 7.0, py + 3.0, 0.0, 0.0, 1.0
            elif kind[i] == KIND_CYLINDER:
                r = geo[i, 2]
                lx = px - geo[i, 0]
                ly = py - geo[i, 1]
                s_c, q_c, nx, ny, nz = r * math.atan2(ly, lx), pz, lx / r, ly / r, 0.0
            else:
                c, sn = geo[i, 5], geo[i, 6]
                ex, ey = px - geo[i, 0], py - geo[i, 1]
                lx = c * ex + sn * ey
                ly = -sn * ex + c * ey
                if face == 0:
                    sg = _sign(lx)
                    s_c, q_c, nx, ny, nz = ly + 2.0 * sg, pz, c * sg, sn * sg, 0.0
                else:
                    sg = _sign(ly)
                    s_c, q_c, nx, ny, nz = lx + 5.0 * sg, pz, -sn * sg, c * sg, 0.0
        vx, vy, vz = px - mid[0], py - mid[1], pz - mid[2]
        reach = math.sqrt(vx * vx + vy * vy + vz * vz)
        cos_i = abs(vx * nx + vy * ny + vz * nz) / reach
        footprint = reach / (focal * (cos_i if cos_i > 0.05 else 0.05))
        if plain and sid != _GROUND:
            tex = _F32_HALF            # uniform, shaded per face (255 (tex - 0.5) = 0)
        else:
            tex = texture_at(grids[m], cells, amps, s_c, q_c, footprint, scale)
        lit = nx * light[0] + ny * light[1] + nz * light[2]
        shade = 0.75 + 0.25 * (lit if lit > 0.0 else 0.0)
        gray[p] = bright * shade + np.float64(np.float32(255.0) * (tex - _F32_HALF))


@njit(cache=True, nogil=True, error_model="numpy")
def finish_view(gray: np.ndarray, u3: np.ndarray | None, noise_scale: float,
                depth: np.ndarray, fb: float, image: np.ndarray, disparity: np.ndarray
                ) -> None:
    """The numpy tail of a view, pixel by pixel: Irwin-Hall noise from ``u3`` (3 x n
    uniforms, or None) times ``noise_scale``, rounding and clipping to uint8 ``image``, and
    the exact ``disparity`` = float32(``fb`` / depth)."""
    for p in range(gray.size):
        g = gray[p]
        if u3 is not None:
            g += (u3[0, p] + u3[1, p] + u3[2, p] - 1.5) * noise_scale
        v = np.floor(g + 0.5)
        if v < 0.0:
            v = 0.0
        elif v > 255.0:
            v = 255.0
        image[p] = np.uint8(v)
        disparity[p] = np.float32(fb / depth[p])
