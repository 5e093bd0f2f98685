"""The simulator's world as data: a JSON file, strictly validated, and random worlds.

Frame: x forward at yaw 0, y to the left, z up, metres; yaw in degrees, counter-clockwise
(REP 103). A world is an arena (a rectangle, optionally walled), obstacles standing on the
ground (boxes and cylinders), the robot's start pose and radius, the stereo camera on the
robot and a seed that fixes the textures (and the sensor noise): :data:`EXAMPLE` is one
(``stereonav sim-world --example`` writes it).

Unknown fields are errors (a typo must not silently mean "default"). Every problem is a
:class:`WorldError` naming the field: ``obstacles[1].radius: must be > 0, got -0.3``.
docs/sim.md documents every field.
"""

from __future__ import annotations

import json
import logging
import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from stereonav.common.sim.errors import WorldError

__all__ = [
    "WORLD_SETS",
    "Arena",
    "Box",
    "CameraRig",
    "Cylinder",
    "Obstacle",
    "Pose",
    "RobotStart",
    "World",
    "WorldError",
    "load_world",
    "parse_world",
    "random_world",
    "save_world",
    "world_of_set",
]

log = logging.getLogger(__name__)


#: the world of docs/sim.md (``stereonav sim-world --example``)
EXAMPLE: dict[str, Any] = {
    "arena": {"x_min": -10, "x_max": 10, "y_min": -10, "y_max": 10, "walls": True},
    "obstacles": [{"type": "box", "x": 3.0, "y": 0.0, "size_x": 0.6, "size_y": 1.2,
                   "height": 1.0, "yaw_deg": 0},
                  {"type": "cylinder", "x": 5.0, "y": -1.0, "radius": 0.3, "height": 1.0}],
    "robot": {"x": 0, "y": 0, "yaw_deg": 0, "radius": 0.25},
    "camera": {"width": 320, "height": 240, "focal_px": 277, "baseline_m": 0.12,
               "height_m": 0.6, "pitch_deg": 0},
    "seed": 7,
}


# --------------------------------------------------------------------------- field checks

def _number(m: Mapping[str, Any], key: str, where: str, *, default: float | None = None,
            minimum: float | None = None, above: float | None = None,
            maximum: float | None = None) -> float:
    name = f"{where}.{key}" if where else key
    if key not in m:
        if default is None:
            raise WorldError(f"{name}: missing (a number is required)")
        return float(default)
    value = m[key]
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(float(value)):
        raise WorldError(f"{name}: must be a finite number, got {value!r}")
    value = float(value)
    if above is not None and not value > above:
        raise WorldError(f"{name}: must be > {above:g}, got {value:g}")
    if minimum is not None and not value >= minimum:
        raise WorldError(f"{name}: must be >= {minimum:g}, got {value:g}")
    if maximum is not None and not value <= maximum:
        raise WorldError(f"{name}: must be <= {maximum:g}, got {value:g}")
    return value


def _integer(m: Mapping[str, Any], key: str, where: str, *, default: int,
             minimum: int, maximum: int) -> int:
    name = f"{where}.{key}" if where else key
    value = m.get(key, default)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise WorldError(f"{name}: must be an integer, got {value!r}")
    if not minimum <= int(value) <= maximum:
        raise WorldError(f"{name}: must be in {minimum}..{maximum}, got {value}")
    return int(value)


def _map(value: Any, name: str, allowed: tuple[str, ...]) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise WorldError(f"{name}: must be an object, got {type(value).__name__}")
    for key in value:
        if key not in allowed:
            raise WorldError(f"{name}.{key}: unknown field (known: {', '.join(allowed)})")
    return value


# --------------------------------------------------------------------------- the parts

#: the largest simulated camera: the services' default --max-size (a 4096 x 4096 one took
#: 15 s and 3.2 GB per frame, and its pairs would be refused anyway)
MAX_CAMERA_SIZE = (1920, 1200)
#: the most obstacles a world may hold (each costs a pass over the rays per frame)
MAX_OBSTACLES = 10_000


@dataclass(frozen=True)
class Pose:
    """Where the robot is: position (m) and heading (degrees, counter-clockwise from +x)."""

    x: float
    y: float
    yaw_deg: float


@dataclass(frozen=True)
class Arena:
    """The rectangle the robot lives in; ``walls`` puts a wall ``wall_height`` high on
    each side (without walls the ground goes on for ever and the robot may leave)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    walls: bool = True
    wall_height: float = 2.5

    FIELDS = ("x_min", "x_max", "y_min", "y_max", "walls", "wall_height")

    @classmethod
    def parse(cls, value: Any) -> Arena:
        m = _map(value, "arena", cls.FIELDS)
        x_min = _number(m, "x_min", "arena")
        x_max = _number(m, "x_max", "arena", above=x_min)
        y_min = _number(m, "y_min", "arena")
        y_max = _number(m, "y_max", "arena", above=y_min)
        walls = m.get("walls", True)
        if not isinstance(walls, bool):
            raise WorldError(f"arena.walls: must be true or false, got {walls!r}")
        height = _number(m, "wall_height", "arena", default=2.5, above=0.0)
        return cls(x_min, x_max, y_min, y_max, walls, height)

    def wall_distance(self, x: float, y: float) -> float:
        """Distance from (x, y) to the nearest wall (inf without walls; negative outside)."""
        if not self.walls:
            return math.inf
        return min(x - self.x_min, self.x_max - x, y - self.y_min, self.y_max - y)


@dataclass(frozen=True)
class Box:
    """A box standing on the ground: centre (x, y), sides ``size_x`` x ``size_y`` before
    the rotation by ``yaw_deg`` (counter-clockwise), ``height`` metres tall."""

    x: float
    y: float
    size_x: float
    size_y: float
    height: float
    yaw_deg: float = 0.0

    FIELDS = ("type", "x", "y", "size_x", "size_y", "height", "yaw_deg")

    @classmethod
    def parse(cls, m: Mapping[str, Any], where: str) -> Box:
        _map(m, where, cls.FIELDS)
        return cls(_number(m, "x", where), _number(m, "y", where),
                   _number(m, "size_x", where, above=0.0),
                   _number(m, "size_y", where, above=0.0),
                   _number(m, "height", where, above=0.0),
                   _number(m, "yaw_deg", where, default=0.0))

    def local(self, x: Any, y: Any) -> tuple[Any, Any]:
        """World (x, y) in the box's own frame (centre at 0, sides along the axes)."""
        yaw = math.radians(self.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = x - self.x, y - self.y
        return c * dx + s * dy, -s * dx + c * dy

    def distance(self, x: float, y: float) -> float:
        """Signed distance from (x, y) to the box's footprint (negative inside)."""
        lx, ly = self.local(x, y)
        qx, qy = abs(lx) - self.size_x / 2.0, abs(ly) - self.size_y / 2.0
        outside = math.hypot(max(qx, 0.0), max(qy, 0.0))
        return outside + min(max(qx, qy), 0.0)

    def corners(self) -> list[tuple[float, float]]:
        yaw = math.radians(self.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        hx, hy = self.size_x / 2.0, self.size_y / 2.0
        return [(self.x + c * px - s * py, self.y + s * px + c * py)
                for px, py in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))]

    def to_json(self) -> dict[str, Any]:
        return {"type": "box", **asdict(self)}


@dataclass(frozen=True)
class Cylinder:
    """A vertical cylinder standing on the ground: centre (x, y), ``radius``, ``height``."""

    x: float
    y: float
    radius: float
    height: float

    FIELDS = ("type", "x", "y", "radius", "height")

    @classmethod
    def parse(cls, m: Mapping[str, Any], where: str) -> Cylinder:
        _map(m, where, cls.FIELDS)
        return cls(_number(m, "x", where), _number(m, "y", where),
                   _number(m, "radius", where, above=0.0),
                   _number(m, "height", where, above=0.0))

    def distance(self, x: float, y: float) -> float:
        """Signed distance from (x, y) to the cylinder's footprint (negative inside)."""
        return math.hypot(x - self.x, y - self.y) - self.radius

    def to_json(self) -> dict[str, Any]:
        return {"type": "cylinder", **asdict(self)}


Obstacle = Box | Cylinder
_OBSTACLE_TYPES: dict[str, type[Box] | type[Cylinder]] = {"box": Box, "cylinder": Cylinder}


@dataclass(frozen=True)
class RobotStart:
    """The robot's start pose and the radius of its footprint (a disc)."""

    x: float = 0.0
    y: float = 0.0
    yaw_deg: float = 0.0
    radius: float = 0.25

    FIELDS = ("x", "y", "yaw_deg", "radius")

    @property
    def pose(self) -> Pose:
        return Pose(self.x, self.y, self.yaw_deg)

    @classmethod
    def parse(cls, value: Any) -> RobotStart:
        m = _map(value, "robot", cls.FIELDS)
        return cls(_number(m, "x", "robot", default=0.0), _number(m, "y", "robot", default=0.0),
                   _number(m, "yaw_deg", "robot", default=0.0),
                   _number(m, "radius", "robot", default=0.25, above=0.0))


@dataclass(frozen=True)
class CameraRig:
    """The stereo camera on the robot: a rectified pinhole pair (principal point at the
    image centre, ``((W-1)/2, (H-1)/2)``), optical centres on the robot's lateral axis
    through its position, the left one ``baseline_m / 2`` to the left, ``height_m`` above
    the ground, looking along the heading, tilted down by ``pitch_deg``; ``noise_std``:
    sensor noise (gray levels), independent in each view and frame."""

    width: int = 320
    height: int = 240
    focal_px: float = 277.0
    baseline_m: float = 0.12
    height_m: float = 0.6
    pitch_deg: float = 0.0
    noise_std: float = 0.0

    FIELDS = ("width", "height", "focal_px", "baseline_m", "height_m", "pitch_deg",
              "noise_std")

    @classmethod
    def parse(cls, value: Any) -> CameraRig:
        m = _map(value, "camera", cls.FIELDS)
        return cls(_integer(m, "width", "camera", default=320, minimum=32,
                            maximum=MAX_CAMERA_SIZE[0]),
                   _integer(m, "height", "camera", default=240, minimum=32,
                            maximum=MAX_CAMERA_SIZE[1]),
                   _number(m, "focal_px", "camera", default=277.0, above=0.0),
                   _number(m, "baseline_m", "camera", default=0.12, above=0.0),
                   _number(m, "height_m", "camera", default=0.6, above=0.0),
                   _number(m, "pitch_deg", "camera", default=0.0, minimum=-45.0,
                           maximum=45.0),
                   _number(m, "noise_std", "camera", default=0.0, minimum=0.0, maximum=50.0))

    @property
    def cx(self) -> float:
        return (self.width - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height - 1) / 2.0


# --------------------------------------------------------------------------- the world

#: the surface textures a world may have: ``default`` (every surface textured), ``none``
#: (walls and obstacles uniformly shaded, one brightness per face: where stereo fails;
#: the ground and the sky keep theirs)
TEXTURES = ("default", "none")


@dataclass(frozen=True)
class World:
    arena: Arena
    obstacles: tuple[Obstacle, ...] = ()
    robot: RobotStart = field(default_factory=RobotStart)
    camera: CameraRig = field(default_factory=CameraRig)
    seed: int = 0
    texture: str = "default"

    def __post_init__(self) -> None:
        if self.texture not in TEXTURES:
            raise WorldError(f"texture: must be one of {', '.join(TEXTURES)}, got "
                             f"{self.texture!r}")

    def clearance(self, x: float, y: float, radius: float) -> tuple[float, int | None]:
        """Gap (m) between a disc at (x, y) and the nearest wall or obstacle (<= 0: they
        touch), and what is nearest: an obstacle index, or None for a wall."""
        best, what = self.arena.wall_distance(x, y) - radius, None
        for i, ob in enumerate(self.obstacles):
            gap = ob.distance(x, y) - radius
            if gap < best:
                best, what = gap, i
        return best, what

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "arena": asdict(self.arena), "obstacles": [o.to_json() for o in self.obstacles],
            "robot": asdict(self.robot), "camera": asdict(self.camera), "seed": self.seed}
        if self.texture != "default":
            out["texture"] = self.texture
        return out


WORLD_FIELDS = ("arena", "obstacles", "robot", "camera", "seed", "texture")


def parse_world(value: Any) -> World:
    """A :class:`World` from the decoded JSON (WorldError naming the field when bad)."""
    m = _map(value, "", WORLD_FIELDS) if isinstance(value, Mapping) else None
    if m is None:
        raise WorldError(f"the world must be a JSON object, got {type(value).__name__}")
    if "arena" not in m:
        raise WorldError("arena: missing (x_min, x_max, y_min, y_max are required)")
    arena = Arena.parse(m["arena"])
    raw = m.get("obstacles", [])
    if not isinstance(raw, list):
        raise WorldError(f"obstacles: must be a list, got {type(raw).__name__}")
    if len(raw) > MAX_OBSTACLES:
        raise WorldError(f"obstacles: {len(raw)} of them, at most {MAX_OBSTACLES}")
    obstacles: list[Obstacle] = []
    for i, item in enumerate(raw):
        where = f"obstacles[{i}]"
        if not isinstance(item, Mapping):
            raise WorldError(f"{where}: must be an object, got {type(item).__name__}")
        kind = item.get("type")
        if kind not in _OBSTACLE_TYPES:
            raise WorldError(f"{where}.type: must be one of {', '.join(_OBSTACLE_TYPES)}, "
                             f"got {kind!r}")
        obstacles.append(_OBSTACLE_TYPES[kind].parse(item, where))
    robot = RobotStart.parse(m.get("robot", {}))
    camera = CameraRig.parse(m.get("camera", {}))
    seed = _integer(m, "seed", "", default=0, minimum=0, maximum=2**32 - 1)
    texture = m.get("texture", "default")
    if not isinstance(texture, str) or texture not in TEXTURES:
        raise WorldError(f"texture: must be one of {', '.join(TEXTURES)}, got {texture!r}")
    world = World(arena, tuple(obstacles), robot, camera, seed, texture)
    if arena.walls and arena.wall_distance(robot.x, robot.y) <= robot.radius:
        raise WorldError(f"robot: the start ({robot.x:g}, {robot.y:g}) with radius "
                         f"{robot.radius:g} is not inside the arena's walls")
    for i, ob in enumerate(obstacles):
        if ob.distance(robot.x, robot.y) <= robot.radius:
            raise WorldError(f"obstacles[{i}]: overlaps the robot's start "
                             f"({robot.x:g}, {robot.y:g}, radius {robot.radius:g})")
    return world


def load_world(path: str | os.PathLike[str]) -> World:
    """Read and validate a world file; WorldError says the file and the field."""
    try:
        with open(path, encoding="utf-8") as fh:
            value = json.load(fh)
    except OSError as exc:
        raise WorldError(f"{path}: cannot read: {exc.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise WorldError(f"{path}: not JSON: {exc}") from None
    except RecursionError:
        raise WorldError(f"{path}: nested too deeply to be a world file") from None
    try:
        return parse_world(value)
    except WorldError as exc:
        raise WorldError(f"{path}: {exc}") from None


def save_world(world: World, path: str | os.PathLike[str]) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(world.to_json(), fh, indent=1)
        fh.write("\n")


# --------------------------------------------------------------------------- random worlds

def random_world(seed: int, obstacles: int = 8, *, length_m: float = 8.0,
                 width_m: float = 6.0, keep_clear_m: float = 1.0,
                 camera: CameraRig | None = None) -> World:
    """A walled ``length_m`` x ``width_m`` arena with ``obstacles`` boxes and cylinders
    (sides/diameters 0.3..1.0 m, 0.5..1.5 m tall) placed at random ahead of a robot that
    starts 1 m from the rear wall, heading along +x (within +-15 degrees). No obstacle
    comes closer than ``keep_clear_m`` to the start or overlaps another. Same seed, same
    world. The camera default has sensor noise 1.5 (as ``stereonav synth``)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**32:
        raise WorldError(f"seed: must be an integer in 0..{2**32 - 1}, got {seed!r}")
    if isinstance(obstacles, bool) or not isinstance(obstacles, int) \
            or not 0 <= obstacles <= 200:
        raise WorldError(f"obstacles: must be an integer in 0..200, got {obstacles!r}")
    if not (length_m >= 4.0 and width_m >= 3.0):
        raise WorldError(f"arena: at least 4 x 3 m, got {length_m:g} x {width_m:g}")
    rng = np.random.default_rng([seed, 0x51A])
    arena = Arena(-1.0, length_m - 1.0, -width_m / 2.0, width_m / 2.0, True, 2.5)
    robot = RobotStart(0.0, 0.0, float(round(rng.uniform(-15.0, 15.0), 1)), 0.25)
    placed: list[Obstacle] = []
    attempts = 0
    while len(placed) < obstacles and attempts < 200 * max(1, obstacles):
        attempts += 1
        x = float(round(rng.uniform(0.8, arena.x_max - 0.5), 2))
        y = float(round(rng.uniform(arena.y_min + 0.5, arena.y_max - 0.5), 2))
        height = float(round(rng.uniform(0.5, 1.5), 2))
        ob: Obstacle
        if rng.random() < 0.5:
            ob = Box(x, y, float(round(rng.uniform(0.3, 1.0), 2)),
                     float(round(rng.uniform(0.3, 1.0), 2)), height,
                     float(round(rng.uniform(0.0, 90.0), 1)))
            reach = math.hypot(ob.size_x, ob.size_y) / 2.0
        else:
            ob = Cylinder(x, y, float(round(rng.uniform(0.15, 0.5), 2)), height)
            reach = ob.radius
        if ob.distance(robot.x, robot.y) < keep_clear_m + robot.radius:
            continue
        if arena.wall_distance(x, y) < reach:
            continue
        if any(_overlap(ob, reach, other) for other in placed):
            continue
        placed.append(ob)
    cam = camera if camera is not None else CameraRig(noise_std=1.5)
    return World(arena, tuple(placed), robot, cam, seed)


def _overlap(ob: Obstacle, reach: float, other: Obstacle) -> bool:
    other_reach = (other.radius if isinstance(other, Cylinder)
                   else math.hypot(other.size_x, other.size_y) / 2.0)
    return math.hypot(ob.x - other.x, ob.y - other.y) < reach + other_reach + 0.1


# --------------------------------------------------------------------------- world sets

#: the world kinds of ``sim-bench --set`` (docs/sim.md)
WORLD_SETS = ("random", "dense", "posts", "corridor", "doorway")


def _wall(x0: float, y0: float, x1: float, y1: float, height: float = 1.0) -> Box:
    """An axis-aligned box from corner (x0, y0) to (x1, y1)."""
    return Box(round((x0 + x1) / 2, 4), round((y0 + y1) / 2, 4), round(abs(x1 - x0), 4),
               round(abs(y1 - y0), 4), height, 0.0)


def world_of_set(kind: str, seed: int) -> World:
    """World ``seed`` of a set: ``random`` (:func:`random_world`, 8 obstacles), ``dense``
    (16), ``posts`` (4 random obstacles plus 3-5 thin posts, 6-12 cm across, on the start
    heading's line 1.5-6 m ahead, so they are really met), ``corridor`` (a cross wall 1.6 m
    ahead with a 0.8-0.9 m opening that continues as a 2.4 m corridor) and ``doorway`` (a
    cross wall 2-3.5 m ahead with a 0.8-0.9 m door, plus 3 random obstacles). The same
    kind and seed give the same world."""
    if kind not in WORLD_SETS:
        raise WorldError(f"--set must be one of {', '.join(WORLD_SETS)}, got {kind!r}")
    if kind == "random":
        return random_world(seed, 8)
    if kind == "dense":
        return random_world(seed, 16)
    rng = np.random.default_rng([seed, 0x5E7, WORLD_SETS.index(kind)])
    if kind == "posts":
        base = random_world(seed, 4)
        yaw = math.radians(base.robot.yaw_deg)
        posts: list[Obstacle] = []
        x = 1.5
        for _ in range(int(rng.integers(3, 6))):
            x += float(rng.uniform(0.0, 1.0))
            if x > 6.0:
                break
            off = float(rng.uniform(-0.15, 0.15))
            px = x * math.cos(yaw) - off * math.sin(yaw)
            py = x * math.sin(yaw) + off * math.cos(yaw)
            post = Cylinder(round(px, 3), round(py, 3), round(float(rng.uniform(0.03, 0.06)), 3),
                            round(float(rng.uniform(0.6, 1.5)), 2))
            if all(_clear_of(post, other, 0.1) for other in base.obstacles) \
                    and base.arena.wall_distance(post.x, post.y) > 0.3:
                posts.append(post)
            x += 0.8
        return World(base.arena, (*base.obstacles, *posts), base.robot, base.camera, seed)
    arena = Arena(-1.0, 7.0, -3.0, 3.0, True, 2.5)
    robot = RobotStart(0.0, 0.0, float(round(rng.uniform(-5.0, 5.0), 1)), 0.25)
    width = float(round(rng.uniform(0.8, 0.9), 3))
    camera = CameraRig(noise_std=1.5)
    if kind == "corridor":
        x0, y0 = 1.6, float(round(rng.uniform(-0.6, 0.6), 3))
        lo, hi = y0 - width / 2, y0 + width / 2
        obs: list[Obstacle] = [_wall(x0, arena.y_min, x0 + 0.2, lo),
                               _wall(x0, hi, x0 + 0.2, arena.y_max),
                               _wall(x0 + 0.2, lo - 0.2, x0 + 2.6, lo),
                               _wall(x0 + 0.2, hi, x0 + 2.6, hi + 0.2)]
        return World(arena, tuple(obs), robot, camera, seed)
    x0 = float(round(rng.uniform(2.0, 3.5), 2))
    y0 = float(round(rng.uniform(-1.5, 1.5), 3))
    lo, hi = y0 - width / 2, y0 + width / 2
    obs = [_wall(x0, arena.y_min, x0 + 0.2, lo), _wall(x0, hi, x0 + 0.2, arena.y_max)]
    extra = random_world(seed, 12).obstacles
    for ob in extra:
        if len(obs) >= 5:
            break
        reach = ob.radius if isinstance(ob, Cylinder) else math.hypot(ob.size_x, ob.size_y) / 2
        # keep the door and its approach free: nothing within 0.8 m of the door's line
        if abs(ob.x - (x0 + 0.1)) < reach + 0.8:
            continue
        obs.append(ob)
    return World(arena, tuple(obs), robot, camera, seed)


def _clear_of(ob: Obstacle, other: Obstacle, gap: float) -> bool:
    reach = ob.radius if isinstance(ob, Cylinder) else math.hypot(ob.size_x, ob.size_y) / 2
    return other.distance(ob.x, ob.y) > reach + gap
