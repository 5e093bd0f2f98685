"""Synthetic rectified stereo scenes with exact ground-truth disparity, and the bundled sample.

A scene is a camera looking horizontally over a flat ground plane towards a back wall, with
fronto-parallel boxes (obstacles) standing on the ground. Every surface carries a seeded,
band-limited texture defined in *world* coordinates (metres on the surface), so the left and
the right view sample the same continuous function: left pixel ``x`` and right pixel
``x - d`` see the same world point, ``d = f * B / Z``. Boxes and the wall sit at whole-pixel
disparities, so their texture values are bit-identical in the two views; the ground plane's
disparity is constant along each image row (``d = B * (y - cy) / h``) and sub-pixel exact.
Occlusion is handled with a disparity buffer (the nearest surface wins) in each view.

Geometry (camera frame, metres): X to the right, Y down, Z forward; the left camera is at
the origin, the right camera at X = B; the ground is the plane Y = ``camera_height_m``.
Pixel centres are at integer coordinates, the principal point at ((W-1)/2, (H-1)/2).

Rendering uses only IEEE-exact arithmetic (+, -, *, /, floor) on float64, so the same seed
gives the same pixels on every machine; PNG bytes may still differ between zlib versions.

The bundled sample (``sample_dir()``, ``load_manifest()``) was written by
``stereonav synth common/datasets/sample --scenario sequence --frames 60 --seed 7 --disparity none``
(sensor noise 1.5 gray levels, the default).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from stereonav.common.datasets.errors import SceneError

log = logging.getLogger(__name__)

#: scenarios, in the order of the ``sequence`` scenario
SCENARIOS: tuple[str, ...] = ("open", "left", "right", "front", "everywhere")
#: every value accepted for ``scenario`` (``sequence`` = the five above, one after another)
ALL_SCENARIOS: tuple[str, ...] = (*SCENARIOS, "sequence")

#: the paper's traversability threshold on the 8-bit disparity image, and its border
THRESHOLD = 120.0
BORDER = 20

MANIFEST_FORMAT = "stereonav-synth"
MANIFEST_VERSION = 1


# --------------------------------------------------------------------------- camera


@dataclass(frozen=True)
class SceneCamera:
    """A rectified stereo camera over flat ground (pitch 0, roll 0)."""

    width: int = 320
    height: int = 240
    focal_px: float = 277.0
    baseline_m: float = 0.12
    camera_height_m: float = 0.6

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not 64 <= v <= 4096:
                raise SceneError(f"{name} must be an integer from 64 to 4096, got {v!r}")
        for name in ("focal_px", "baseline_m", "camera_height_m"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise SceneError(f"{name} must be a positive number, got {v!r}")

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0

    def depth_of(self, disparity_px: float) -> float:
        """Depth Z (m) of a surface at ``disparity_px``."""
        return self.focal_px * self.baseline_m / disparity_px

    def ground_disparity(self, row: float) -> float:
        """Disparity of the ground plane at image row ``row`` (0 at and above the horizon)."""
        return max(0.0, self.baseline_m * (row - self.cy) / self.camera_height_m)

    def to_json(self) -> dict[str, Any]:
        return {
            "width": self.width,
            "height": self.height,
            "focal_px": self.focal_px,
            "baseline_m": self.baseline_m,
            "cx": self.cx,
            "cy": self.cy,
            "camera_height_m": self.camera_height_m,
            "pitch_deg": 0.0,
        }


def default_focal(width: int) -> float:
    """The focal length (px) of a 60 degree horizontal field of view, as 277 px at 320 wide."""
    return 277.0 * width / 320.0


def threshold_px(max_disparity: int, threshold: float = THRESHOLD) -> float:
    """Disparity (px) above which a pixel counts as near: ``threshold * (D-1) / 255``."""
    return threshold * (max_disparity - 1) / 255.0


def auto_camera_height(
    width: int, height: int, baseline_m: float, max_disparity: int = 64, border: int = BORDER
) -> float:
    """Camera height (m) keeping the ground at the lowest counted row at <= 0.7 of the
    near threshold, and at least 0.6 m (so open ground is never seen as an obstacle)."""
    cy = (height - 1) / 2.0
    lowest = height - 1 - border
    need = baseline_m * (lowest - cy) / (threshold_px(max_disparity) * 0.7)
    return max(0.6, math.ceil(need * 100.0) / 100.0)


# --------------------------------------------------------------------------- scene


@dataclass(frozen=True)
class Box:
    """The front face of a box standing on the ground, fronto-parallel.

    ``col0``/``col1``: left-image columns it covers (pixel centres ``col0 .. col1-1``; may lie
    outside the image); ``disparity_px``: whole pixels; ``top_m``: height above the ground.
    """

    col0: float
    col1: float
    disparity_px: int
    top_m: float = 1.2
    texture: int = 0
    brightness: float = 140.0

    def __post_init__(self) -> None:
        if not self.col1 > self.col0:
            raise SceneError(f"box col1 must exceed col0, got {self.col0}..{self.col1}")
        d = self.disparity_px
        if isinstance(d, bool) or not isinstance(d, int) or d < 1:
            raise SceneError(f"box disparity_px must be a whole number >= 1, got {d!r}")


@dataclass(frozen=True)
class Scene:
    camera: SceneCamera = field(default_factory=SceneCamera)
    wall_disparity_px: int = 4
    boxes: tuple[Box, ...] = ()
    seed: int = 0
    noise_std: float = 0.0  # per-view sensor noise (gray levels), independent in each view

    def __post_init__(self) -> None:
        d = self.wall_disparity_px
        if isinstance(d, bool) or not isinstance(d, int) or d < 1:
            raise SceneError(f"wall_disparity_px must be a whole number >= 1, got {d!r}")


@dataclass(frozen=True)
class Rendered:
    left: np.ndarray  # uint8 H x W
    right: np.ndarray  # uint8 H x W
    disparity: np.ndarray  # float32 H x W, left view, exact
    right_disparity: np.ndarray  # float32 H x W, right view, exact


# --------------------------------------------------------------------------- texture

_GRID = 256
#: (cell size in metres, amplitude) of the value-noise octaves
_OCTAVES: tuple[tuple[float, float], ...] = (
    (0.006, 0.8),
    (0.015, 1.0),
    (0.04, 0.9),
    (0.1, 0.7),
    (0.25, 0.6),
)
_AMP_SUM = sum(a for _, a in _OCTAVES)


@lru_cache(maxsize=64)
def _grids(seed: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x5CE7E])
    out = []
    for _ in _OCTAVES:
        g = rng.random((_GRID, _GRID))
        g.flags.writeable = False
        out.append(g)
    return tuple(out)


def _value_noise(grid: np.ndarray, gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    fx0 = np.floor(gx)
    fy0 = np.floor(gy)
    fx = gx - fx0
    fy = gy - fy0
    sx = fx * fx * (3.0 - 2.0 * fx)
    sy = fy * fy * (3.0 - 2.0 * fy)
    ix = fx0.astype(np.int64) % _GRID
    iy = fy0.astype(np.int64) % _GRID
    ix1 = (ix + 1) % _GRID
    iy1 = (iy + 1) % _GRID
    a = grid[iy, ix]
    b = grid[iy, ix1]
    c = grid[iy1, ix]
    d = grid[iy1, ix1]
    top = a + (b - a) * sx
    bot = c + (d - c) * sx
    return top + (bot - top) * sy


def texture(seed: int, s: np.ndarray, t: np.ndarray, footprint: np.ndarray | float) -> np.ndarray:
    """Band-limited noise in [0, 1] at surface coordinates (s, t) metres.

    Octaves finer than two pixel footprints (``footprint``: metres per pixel) fade out, so a
    far surface is not aliased; the fading depends only on the surface point's depth, which
    both views share.
    """
    acc = np.zeros(np.broadcast(s, t).shape)
    for grid, (cell, amp) in zip(_grids(seed), _OCTAVES, strict=True):
        weight = np.clip(cell / footprint - 1.0, 0.0, 1.0)
        acc += (amp * weight) * (_value_noise(grid, s / cell, t / cell) - 0.5)
    return 0.5 + acc * (1.8 / _AMP_SUM)


# --------------------------------------------------------------------------- rendering


def _render_view(
    scene: Scene, right: bool, textured: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    cam = scene.camera
    h, w = cam.height, cam.width
    f, b, ch = cam.focal_px, cam.baseline_m, cam.camera_height_m
    xs = np.arange(w, dtype=np.float64)[None, :]
    ys = np.arange(h, dtype=np.float64)[:, None]
    disp = np.full((h, w), -1.0)
    gray = np.zeros((h, w))

    def put(mask: np.ndarray, d: Any, value: Callable[[], np.ndarray]) -> None:
        disp[mask] = d
        if textured:
            gray[mask] = value()

    # back wall: everywhere, at a whole-pixel disparity
    dw = float(scene.wall_disparity_px)
    zw = f * b / dw
    u = np.broadcast_to(xs + (dw if right else 0.0), (h, w))
    yy = np.broadcast_to(ys, (h, w))
    mask = dw > disp

    def wall_value() -> np.ndarray:
        s = (u[mask] - cam.cx) * zw / f
        t = (yy[mask] - cam.cy) * zw / f
        tex = texture(scene.seed * 1009 + 1, s, t, zw / f)
        shade = 0.85 + 0.15 * np.clip(0.5 + s / 8.0, 0.0, 1.0)
        return 150.0 * shade + 255.0 * (tex - 0.5)

    put(mask, dw, wall_value)

    # ground: rows below the horizon; disparity constant along a row
    rows = ys[:, 0] - cam.cy
    ground_rows = rows > 0.5
    dg_row = np.where(ground_rows, b * rows / ch, 0.0)
    dg = np.broadcast_to(dg_row[:, None], (h, w))
    mask = (dg > disp) & ground_rows[:, None]
    if mask.any():

        def ground_value() -> np.ndarray:
            ug = (xs + dg) if right else np.broadcast_to(xs, (h, w))
            r = np.broadcast_to(rows[:, None], (h, w))[mask]
            z = f * ch / r
            s = (ug[mask] - cam.cx) * ch / r
            footprint = np.maximum(z / f, z * z / (f * ch))
            tex = texture(scene.seed * 1009 + 2, s, z, footprint)
            shade = 1.0 - 0.3 * np.clip(z / 12.0, 0.0, 1.0)
            return 125.0 * shade + 255.0 * (tex - 0.5)

        put(mask, dg[mask], ground_value)

    # boxes
    for box in scene.boxes:
        d = float(box.disparity_px)
        z = f * b / d
        y_bottom = cam.cy + f * ch / z
        y_top = cam.cy + f * (ch - box.top_m) / z
        r0 = max(0, math.ceil(y_top))  # rows whose pixel centre lies on the face
        r1 = min(h, math.ceil(y_bottom))
        if r1 <= r0:
            continue
        u = xs + (d if right else 0.0)
        cols = ((u >= box.col0 - 0.5) & (u < box.col1 - 0.5))[0]
        if not cols.any():
            continue
        sub = (slice(r0, r1), cols)
        mask = np.zeros((h, w), bool)
        mask[sub] = True
        mask &= d > disp
        if not mask.any():
            continue

        def box_value(box: Box = box, u: np.ndarray = u, mask: np.ndarray = mask,
                      z: float = z) -> np.ndarray:
            x_left = (box.col0 - 0.5 - cam.cx) * z / f
            s = (np.broadcast_to(u, (h, w))[mask] - cam.cx) * z / f - x_left
            t = (yy[mask] - cam.cy) * z / f - (ch - box.top_m)
            tex = texture(scene.seed * 1009 + 100 + box.texture, s, t, z / f)
            shade = 0.8 + 0.2 * np.clip(t / max(box.top_m, 1e-6), 0.0, 1.0)
            return box.brightness * shade + 255.0 * (tex - 0.5)

        put(mask, d, box_value)

    if scene.noise_std > 0 and textured:
        # Irwin-Hall(3): sum of three uniforms, std 0.5 -> arithmetic only, reproducible
        rng = np.random.default_rng([int(scene.seed) & 0xFFFFFFFF, 2 if right else 1])
        u3 = rng.random((3, *gray.shape))
        gray += (u3[0] + u3[1] + u3[2] - 1.5) * (2.0 * scene.noise_std)
    return np.clip(np.floor(gray + 0.5), 0, 255).astype(np.uint8), disp


def render(scene: Scene) -> Rendered:
    """Left image, right image (uint8 grayscale) and exact disparity (float32) of each view.

    ``disparity`` is the left view's (left pixel x matches right pixel x - d);
    ``right_disparity`` the right view's (right pixel x matches left pixel x + d).
    """
    left, disp = _render_view(scene, right=False)
    right, rdisp = _render_view(scene, right=True)
    return Rendered(left, right, disp.astype(np.float32), rdisp.astype(np.float32))


def render_disparity(scene: Scene) -> np.ndarray:
    """The exact left-view disparity alone (float32), without texturing: fast."""
    return _render_view(scene, right=False, textured=False)[1].astype(np.float32)


# --------------------------------------------------------------------------- scenarios


def _windows(width: int, border: int = BORDER) -> tuple[float, float]:
    """(x of the left window's start, window width) of the traversability windows."""
    return float(border), float((width - 2 * border) // 3)


def near_range(max_disparity: int) -> tuple[int, int]:
    """Whole-pixel disparities of a near obstacle: 1.15 to 1.5 times the threshold."""
    thr = threshold_px(max_disparity)
    lo = math.ceil(thr * 1.15)
    hi = max(lo, min(math.floor(thr * 1.5), max_disparity - 8))
    return lo, hi


def scenario_scene(
    name: str,
    progress: float = 0.0,
    camera: SceneCamera | None = None,
    *,
    max_disparity: int = 64,
    seed: int = 0,
    noise_std: float = 0.0,
) -> Scene:
    """The scene of scenario ``name`` at ``progress`` 0..1 (the obstacle approaching).

    - ``open``: ground, back wall, two far boxes (well below the threshold) -> forward
    - ``left``: a near box over the left and most of the centre window -> right
    - ``right``: the mirror image -> left
    - ``front``: a near box in the centre window only, both sides free -> forward: no rule
      of the paper's rule base covers "only the centre blocked", so the angle stays 0 and
      the move-backwards indicator 0.5
    - ``everywhere``: a near wall filling the view -> backward
    """
    if name not in SCENARIOS:
        raise SceneError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    if not 0.0 <= progress <= 1.0:
        raise SceneError(f"progress must be in [0, 1], got {progress}")
    cam = camera or SceneCamera()
    W = float(cam.width)
    ch = cam.camera_height_m  # box heights follow the camera height
    x0, ww = _windows(cam.width)
    thr = threshold_px(max_disparity)
    lo, hi = near_range(max_disparity)
    p = progress
    d_near = round(lo + p * (hi - lo))
    far = max(1, round(thr * (0.2 + 0.2 * p)))
    wall = max(1, round(thr * 0.12))
    far_boxes = (
        Box(x0 + 0.15 * ww, x0 + 0.55 * ww, far, top_m=0.8 * ch, texture=1, brightness=110.0),
        Box(x0 + 2.3 * ww, x0 + 2.75 * ww, max(1, far - 1), 1.2 * ch, texture=2, brightness=170.0),
    )
    boxes: tuple[Box, ...]
    if name == "open":
        boxes = far_boxes
    elif name == "left":
        edge = x0 + ww * (1.45 + 0.1 * p)
        boxes = (far_boxes[1], Box(-0.5 * W, edge, d_near, 2 * ch, texture=3, brightness=120.0))
    elif name == "right":
        edge = x0 + ww * (1.6 - 0.1 * p)
        boxes = (far_boxes[0], Box(edge, 1.5 * W, d_near, 2 * ch, texture=4, brightness=160.0))
    elif name == "front":
        d_front = round(lo + p * 0.4 * (hi - lo))
        boxes = (
            *far_boxes,
            Box(x0 + ww * 1.42, x0 + ww * 1.9, d_front, 1.5 * ch, texture=5, brightness=100.0),
        )
    else:  # everywhere
        return Scene(cam, wall_disparity_px=d_near + 2, boxes=(), seed=seed, noise_std=noise_std)
    return Scene(cam, wall_disparity_px=wall, boxes=boxes, seed=seed, noise_std=noise_std)


def frame_plan(scenario: str, frames: int) -> list[tuple[str, float]]:
    """(scenario, progress) of each frame; ``sequence`` splits the frames into the five
    scenarios of ``SCENARIOS`` in order (as evenly as possible)."""
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise SceneError(f"frames must be a whole number >= 1, got {frames!r}")
    if scenario not in ALL_SCENARIOS:
        raise SceneError(
            f"unknown scenario {scenario!r}; choose one of {', '.join(ALL_SCENARIOS)}"
        )
    if scenario != "sequence":
        return [(scenario, i / (frames - 1) if frames > 1 else 0.0) for i in range(frames)]
    plan: list[tuple[str, float]] = []
    n = len(SCENARIOS)
    for k, name in enumerate(SCENARIOS):
        a, b = k * frames // n, (k + 1) * frames // n
        m = b - a
        plan += [(name, j / (m - 1) if m > 1 else 0.0) for j in range(m)]
    return plan


# --------------------------------------------------------------------------- truth


@dataclass(frozen=True)
class Truth:
    """The method applied to the exact disparity: traversability and the fuzzy decision."""

    left_pct: float
    center_pct: float
    right_pct: float
    angle_deg: float
    backward: float
    action: str

    def to_json(self) -> dict[str, Any]:
        return {
            "left_pct": round(self.left_pct, 3),
            "center_pct": round(self.center_pct, 3),
            "right_pct": round(self.right_pct, 3),
            "angle_deg": round(self.angle_deg, 3),
            "backward": round(self.backward, 4),
            "action": self.action,
        }


def to_8bit(disparity: np.ndarray, max_disparity: int) -> np.ndarray:
    """A float disparity map as the 8-bit image value d * 255 / (D-1) (float, not rounded)."""
    return np.asarray(disparity, np.float64) * (255.0 / (max_disparity - 1))


def truth_of(disparity: np.ndarray, max_disparity: int = 64) -> Truth:
    """Traversability + fuzzy decision of an exact (float) disparity map.

    A pixel is near when ``d * 255 / (D-1) > threshold`` for its float ``d`` (no rounding);
    the windows, border and fuzzy system are the method's defaults.
    """
    from stereonav.common.method.decision import decide_from_map

    thr = threshold_px(max_disparity)
    d = np.asarray(disparity, np.float64)
    # a uint8 map with the same near pixels as the float one: near -> D-1, else 0
    near = np.where(d > thr, max_disparity - 1, 0).astype(np.uint8)
    t, dec = decide_from_map(near, max_disparity)
    return Truth(
        float(t.left_pct),
        float(t.center_pct),
        float(t.right_pct),
        float(dec.angle_deg),
        float(dec.backward),
        str(dec.action),
    )


# --------------------------------------------------------------------------- sample


def sample_dir() -> Path:
    """The folder of the bundled sample sequence (``left/``, ``right/``, ``manifest.json``)."""
    path = Path(str(resources.files(__package__) / "sample"))
    if not (path / "manifest.json").is_file():
        raise SceneError(f"the bundled sample is missing: no manifest.json in {path}")
    return path


def load_manifest(path: str | Path | None = None) -> dict[str, Any]:
    """The manifest of a synth folder (default: the bundled sample), checked for shape.

    ``path``: a folder holding ``manifest.json``, or the file itself.
    """
    p = Path(path) if path is not None else sample_dir()
    if p.is_dir():
        p = p / "manifest.json"
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneError(f"no manifest at {p}") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise SceneError(f"cannot read manifest {p}: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise SceneError(f"{p} is not a {MANIFEST_FORMAT} manifest")
    if data.get("version") != MANIFEST_VERSION:
        raise SceneError(f"{p}: unsupported manifest version {data.get('version')!r}")
    cam = data.get("camera")
    frames = data.get("frames")
    if not isinstance(cam, dict) or not isinstance(frames, list):
        raise SceneError(f"{p}: manifest needs a 'camera' object and a 'frames' list")
    for key in ("focal_px", "baseline_m", "width", "height"):
        if not isinstance(cam.get(key), int | float):
            raise SceneError(f"{p}: camera.{key} missing or not a number")
    for i, fr in enumerate(frames):
        if not isinstance(fr, dict) or fr.get("index") != i:
            raise SceneError(f"{p}: frames[{i}] must be an object with index {i}")
        for key in ("left", "right", "scenario", "expected_action"):
            if not isinstance(fr.get(key), str):
                raise SceneError(f"{p}: frames[{i}].{key} missing or not a string")
    return data


def sample_pairs(size: tuple[int, int] | None = None) -> list[tuple[np.ndarray, np.ndarray]]:
    """The bundled sample sequence's pairs (gray uint8), in the manifest's order, resized to
    ``size`` (width, height) when it is given and differs (area filter when shrinking)."""
    import cv2  # the package's readers are numpy-only; reading image files needs OpenCV

    folder = sample_dir()
    out = []
    for frame in load_manifest()["frames"]:
        pair = []
        for side in ("left", "right"):
            img = cv2.imread(str(folder / frame[side]), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise SceneError(f"cannot read {folder / frame[side]}")
            if size is not None and (img.shape[1], img.shape[0]) != size:
                interp = cv2.INTER_AREA if size[0] < img.shape[1] else cv2.INTER_LINEAR
                img = cv2.resize(img, size, interpolation=interp)
            pair.append(img)
        out.append((pair[0], pair[1]))
    return out


def expected_actions(manifest: dict[str, Any] | None = None) -> list[str]:
    """The expected action of each frame of a manifest (default: the bundled sample)."""
    m = manifest if manifest is not None else load_manifest()
    return [str(fr["expected_action"]) for fr in m["frames"]]


def scene_for_frame(manifest: dict[str, Any], index: int) -> Scene:
    """The scene of frame ``index`` of a synth manifest (to regenerate its ground truth)."""
    gen = manifest.get("generator")
    if not isinstance(gen, dict):
        raise SceneError("manifest has no 'generator' section; it was not written by synth")
    cam = manifest["camera"]
    camera = SceneCamera(
        int(cam["width"]),
        int(cam["height"]),
        float(cam["focal_px"]),
        float(cam["baseline_m"]),
        float(cam["camera_height_m"]),
    )
    fr = manifest["frames"][index]
    return scenario_scene(
        fr["scenario"],
        float(fr["progress"]),
        camera,
        max_disparity=int(gen["max_disparity"]),
        seed=int(gen["seed"]),
        noise_std=float(gen.get("noise_std", 0.0)),
    )


def build_manifest(
    camera: SceneCamera,
    plan: Sequence[tuple[str, float]],
    truths: Sequence[Truth],
    *,
    seed: int,
    max_disparity: int,
    scenario: str,
    noise_std: float,
    disparity_format: str | None,
) -> dict[str, Any]:
    frames = []
    ext = {"png16": "png", "npy": "npy"}.get(disparity_format or "", "")
    for i, ((name, progress), truth) in enumerate(zip(plan, truths, strict=True)):
        entry: dict[str, Any] = {
            "index": i,
            "left": f"left/{i:06d}.png",
            "right": f"right/{i:06d}.png",
            "scenario": name,
            "progress": progress,
            "expected_action": truth.action,
            "truth": truth.to_json(),
        }
        if ext:
            entry["disparity"] = f"disparity/{i:06d}.{ext}"
        frames.append(entry)
    return {
        "format": MANIFEST_FORMAT,
        "version": MANIFEST_VERSION,
        "camera": camera.to_json(),
        "generator": {
            "scenario": scenario,
            "frames": len(plan),
            "seed": seed,
            "max_disparity": max_disparity,
            "threshold": THRESHOLD,
            "border": BORDER,
            "noise_std": noise_std,
        },
        "disparity": (
            None
            if disparity_format is None
            else {"format": disparity_format, "scale": 256 if disparity_format == "png16" else 1}
        ),
        "frames": frames,
    }
