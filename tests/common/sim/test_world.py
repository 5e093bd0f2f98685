"""World files: strict validation naming the field, round trip, random worlds."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from stereonav.common.errors import UsageError
from stereonav.common.sim.world import (
    EXAMPLE,
    WORLD_SETS,
    Box,
    Cylinder,
    WorldError,
    load_world,
    parse_world,
    random_world,
    save_world,
    world_of_set,
)


def _with(path: str, value: object) -> dict:
    world = json.loads(json.dumps(EXAMPLE))
    *parents, last = path.split(".")
    node = world
    for part in parents:
        node = node[int(part)] if isinstance(node, list) else node[part]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return world


def test_the_issue_example_parses() -> None:
    world = parse_world(EXAMPLE)
    assert world.obstacles == (Box(3.0, 0.0, 0.6, 1.2, 1.0, 0.0), Cylinder(5.0, -1.0, 0.3, 1.0))
    assert world.seed == 7 and world.camera.focal_px == 277.0 and world.robot.radius == 0.25
    # the box's near face is 2.7 m ahead, the disc's edge 0.25 m in front of the centre
    assert world.clearance(0.0, 0.0, 0.25) == (pytest.approx(2.45), 0)


@pytest.mark.parametrize(("path", "value", "message"), [
    ("obstacles.1.radius", -0.3, "obstacles[1].radius: must be > 0, got -0.3"),
    ("obstacles.0.size_y", "wide", "obstacles[0].size_y: must be a finite number"),
    ("obstacles.0.type", "cone", "obstacles[0].type: must be one of box, cylinder"),
    ("obstacles.1.colour", "red", "obstacles[1].colour: unknown field"),
    ("obstacles.1.height", KeyError, "obstacles[1].height: missing"),
    ("arena.x_max", -20, "arena.x_max: must be > -10"),
    ("arena.walls", 1, "arena.walls: must be true or false"),
    ("camera.width", 320.5, "camera.width: must be an integer"),
    ("camera.pitch_deg", 80, "camera.pitch_deg: must be <= 45"),
    ("robot.radius", 0, "robot.radius: must be > 0"),
    ("seed", -1, "seed: must be in 0..4294967295"),
    ("texture", "plain", "texture: must be one of default, none"),
    ("texture", 0, "texture: must be one of default, none"),
    ("speed", 3, "speed: unknown field"),
    ("obstacles.0.x", 0.2, "obstacles[0]: overlaps the robot's start"),
    ("robot.x", 9.9, "robot: the start (9.9, 0)"),
])
def test_a_malformed_world_names_the_field(path: str, value: object, message: str) -> None:
    with pytest.raises(WorldError) as err:
        parse_world(_with(path, value))
    assert message in str(err.value)
    assert isinstance(err.value, UsageError)


def test_load_names_the_file_and_round_trips(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(_with("obstacles.1.radius", -0.3)))
    with pytest.raises(WorldError, match=r"bad\.json: obstacles\[1\]\.radius: must be > 0"):
        load_world(bad)
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(WorldError, match="not JSON"):
        load_world(tmp_path / "broken.json")
    with pytest.raises(WorldError, match="cannot read"):
        load_world(tmp_path / "missing.json")
    world = parse_world(EXAMPLE)
    save_world(world, tmp_path / "w.json")
    assert load_world(tmp_path / "w.json") == world
    assert "texture" not in world.to_json()           # the default: files stay as they were
    blank = parse_world({**EXAMPLE, "texture": "none"})
    assert blank.texture == "none" and blank.to_json()["texture"] == "none"
    save_world(blank, tmp_path / "blank.json")
    assert load_world(tmp_path / "blank.json") == blank


def test_random_worlds_repeat_and_keep_the_start_clear() -> None:
    a, b = random_world(3, 10), random_world(3, 10)
    assert a == b and a != random_world(4, 10)
    assert len(a.obstacles) == 10
    for seed in range(20):
        w = random_world(seed, 8)
        assert parse_world(w.to_json()) == w          # valid by the file's own rules
        gap, _ = w.clearance(w.robot.x, w.robot.y, w.robot.radius)
        near_obstacle = min(o.distance(w.robot.x, w.robot.y) for o in w.obstacles)
        assert gap > 0 and near_obstacle >= 1.0 + w.robot.radius
    with pytest.raises(WorldError, match="obstacles: must be an integer"):
        random_world(1, -2)


def test_box_distance_is_to_the_rotated_footprint() -> None:
    box = Box(0.0, 0.0, 2.0, 1.0, 1.0, yaw_deg=90.0)     # now 1 m along x, 2 m along y
    assert box.distance(1.5, 0.0) == pytest.approx(1.0)
    assert box.distance(0.0, 2.0) == pytest.approx(1.0)
    assert box.distance(0.0, 0.0) == pytest.approx(-0.5)
    assert box.distance(1.5, 2.0) == pytest.approx(2.0 ** 0.5)


@pytest.mark.parametrize("kind", WORLD_SETS)
def test_every_world_set_is_repeatable_and_starts_clear(kind: str) -> None:
    for seed in range(5):
        w = world_of_set(kind, seed)
        assert w == world_of_set(kind, seed)
        clearance, _ = w.clearance(w.robot.x, w.robot.y, w.robot.radius)
        assert clearance > 0.3


def test_posts_are_thin_and_stand_on_the_start_heading() -> None:
    met = 0
    for seed in range(10):
        w = world_of_set("posts", seed)
        yaw = math.radians(w.robot.yaw_deg)
        posts = [o for o in w.obstacles if isinstance(o, Cylinder) and o.radius <= 0.06]
        assert posts, seed
        for p in posts:
            assert 0.03 <= p.radius <= 0.06
            off = -p.x * math.sin(yaw) + p.y * math.cos(yaw)   # distance from the line
            met += abs(off) <= 0.15 + 1e-9
    assert met >= 20


@pytest.mark.parametrize("kind", ["corridor", "doorway"])
def test_passages_are_0_8_to_0_9_m_wide(kind: str) -> None:
    for seed in range(5):
        w = world_of_set(kind, seed)
        cross = sorted((o for o in w.obstacles if isinstance(o, Box) and o.size_y > 1.0
                        and o.size_x <= 0.2), key=lambda o: o.y)
        gap = (cross[1].y - cross[1].size_y / 2) - (cross[0].y + cross[0].size_y / 2)
        assert 0.8 <= gap <= 0.9


def test_an_unknown_world_set_names_the_choices() -> None:
    with pytest.raises(WorldError, match="--set must be one of random, dense"):
        world_of_set("maze", 0)


def test_hostile_world_files_are_one_line(tmp_path: Path) -> None:
    """A 100k-deep JSON world was a RecursionError traceback; a 4096 x 4096 camera cost
    15 s and 3.2 GB a frame; now each is a WorldError naming what to change."""
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(WorldError, match=r"deep\.json: nested too deeply"):
        load_world(deep)
    with pytest.raises(WorldError, match=r"camera\.width: must be in 32\.\.1920, got 4096"):
        parse_world({"arena": EXAMPLE["arena"], "camera": {"width": 4096, "height": 4096}})
    with pytest.raises(WorldError, match="obstacles: 10001 of them, at most 10000"):
        parse_world({"arena": EXAMPLE["arena"], "obstacles": [{}] * 10_001})
