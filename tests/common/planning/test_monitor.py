"""The safety monitor on scans ray-cast from constructed walls: the unseen flank, the
corridor that must not slow, the stop that holds, one stray ray against memory."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pytest

from stereonav.common.planning import MonitorParams, Pose2D, SafetyMonitor
from stereonav.common.planning.monitor import approach_clearance, sweep_gap

Segment = tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class Scan:
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray


def cast(pose: Pose2D, walls: list[Segment], *, fov_deg: float = 60.0, n: int = 121) -> Scan:
    """A scan from ``pose`` of the segments ``walls`` (odometry frame): the nearest hit per
    ray, +inf where nothing is within 5 m."""
    half = math.radians(fov_deg / 2)
    inc = 2 * half / (n - 1)
    ranges = np.full(n, np.inf)
    for i in range(n):
        a = pose.yaw - half + i * inc
        dx, dy = math.cos(a), math.sin(a)
        for (x1, y1), (x2, y2) in walls:
            ex, ey = x2 - x1, y2 - y1
            den = dx * ey - dy * ex
            if abs(den) < 1e-12:
                continue
            t = ((x1 - pose.x) * ey - (y1 - pose.y) * ex) / den
            u = ((x1 - pose.x) * dy - (y1 - pose.y) * dx) / den
            if t > 0 and 0 <= u <= 1 and t < ranges[i] and t <= 5.0:
                ranges[i] = t
    return Scan(-half, inc, 0.05, 5.0, ranges.astype(np.float32))


def test_an_unseen_flank_beside_the_path_stops_until_it_is_seen_free() -> None:
    # a box's face at x = 1.0, y 0.25..0.45, seen from the left of the later path; the
    # box behind it (toward the path, as a turned box's corner) was never in view
    face: list[Segment] = [((1.0, 0.25), (1.0, 0.45))]
    mon = SafetyMonitor(MonitorParams(stop_m=0.03))
    seen_from = Pose2D(0.0, 0.5, 0.0)
    mon.add_scan(cast(seen_from, face), 0.0, seen_from)
    here = Pose2D(0.95, -0.04, 0.0)
    # beside the face now, looking ahead: what lies behind it is out of view
    mon.add_scan(cast(here, face), 0.2, here)
    v = mon.check(0.3, 0.0, 0.25, here)
    # the seen face stays 0.29 m from the centre along the sweep, outside the stop zone
    # (0.25 + 0.03 m); the cells hidden behind it, nearer, are not
    assert v.action == "stop" and v.linear_mps == 0.0
    # the robot backs off and looks: nothing behind the face, seen free -> released
    look = Pose2D(0.5, -0.04, math.radians(30))
    for k in range(3):
        mon.add_scan(cast(look, face), 0.4 + 0.2 * k, look)
    mon.add_scan(cast(here, face), 1.2, here)
    assert mon.check(0.3, 0.0, 1.25, here).action == "pass"


def corridor(x0: float, x1: float, half_width: float) -> list[Segment]:
    return [((x0, half_width), (x1, half_width)), ((x0, -half_width), (x1, -half_width))]


def test_a_straight_corridor_with_walls_017_m_off_the_disc_is_driven_at_speed() -> None:
    walls = corridor(-1.0, 4.0, 0.42)          # disc 0.25 m: 0.17 m each side
    mon = SafetyMonitor()
    back = Pose2D(-1.5, 0.0, 0.0)              # the walls seen on the way in
    mon.add_scan(cast(back, walls), -0.2, back)
    actions = []
    for k in range(15):                        # 3 s at 0.3 m/s, a scan every 0.2 s
        pose = Pose2D(0.06 * k, 0.0, 0.0)
        mon.add_scan(cast(pose, walls), 0.2 * k, pose)
        v = mon.check(0.3, 0.0, 0.2 * k + 0.05, pose)
        actions.append(v.action)
        assert v.linear_mps == pytest.approx(0.3)
    assert set(actions) == {"pass"} and mon.counts["slow"] == 0
    # a wall across the corridor 0.3 m ahead of the disc (its stop zone reached within
    # 1 s): approached, slowed
    ahead = [*walls, ((1.75, -0.42), (1.75, 0.42))]
    pose = Pose2D(1.2, 0.0, 0.0)
    mon.add_scan(cast(pose, ahead), 3.2, pose)
    mon.add_scan(cast(pose, ahead), 3.4, pose)     # where it saw free floor: seen twice
    v = mon.check(0.3, 0.0, 3.45, pose)
    assert (v.action, v.linear_mps) == ("slow", pytest.approx(0.12))
    # turning toward a side wall is approaching it too
    v = mon.check(0.3, 1.0, 3.45, Pose2D(0.9, 0.0, 0.0))
    assert v.action == "slow"


def test_approach_clearance_is_flat_along_a_parallel_wall_and_falls_toward_one() -> None:
    wall = np.stack([np.linspace(-1, 2, 301), np.full(301, 0.42)], axis=1)
    now, along = approach_clearance(wall, 0.3, 0.0, 0.3)
    assert now == pytest.approx(0.42, abs=1e-3) and along == pytest.approx(now, abs=1e-3)
    now, along = approach_clearance(wall, 0.3, 0.5, 0.3)    # curving left, toward it
    assert along < now - 0.03


def test_a_held_stop_does_not_creep_on_the_zone_edge() -> None:
    # a wall across the path whose scans jitter by a centimetre around the stop zone's
    # edge (0.1 m of travel + 0.25 + 0.03 m): stopped once, it stays stopped
    mon = SafetyMonitor(MonitorParams(stop_m=0.03, memory_s=0.0))   # the latest scan only
    verdicts = []
    for k in range(20):
        d = 0.38 + (0.005 if k % 2 else -0.005)
        mon.add_scan(cast(Pose2D(), [((d, -1.0), (d, 1.0))]), 0.05 * k, Pose2D())
        verdicts.append(mon.check(0.3, 0.0, 0.05 * k + 0.01, Pose2D()).action)
    assert verdicts[0] == "stop" and set(verdicts) == {"stop"}
    # the wall moves away beyond the release margin: the way is clear
    mon.add_scan(cast(Pose2D(), [((0.47, -1.0), (0.47, 1.0))]), 1.0, Pose2D())
    assert mon.check(0.3, 0.0, 1.01, Pose2D()).action != "stop"


def test_one_stray_ray_where_memory_saw_free_does_not_stop_a_second_does() -> None:
    mon = SafetyMonitor()
    back = Pose2D(-0.6, 0.0, 0.0)
    for k in range(5):                          # open floor ahead, seen free from 0.6 m back
        mon.add_scan(cast(back, []), 0.2 * k, back)
    stray = cast(Pose2D(), [((0.33, -0.02), (0.33, 0.02))])    # a false near ray or two
    mon.add_scan(stray, 1.0, Pose2D())
    assert mon.check(0.3, 0.0, 1.05, Pose2D()).action == "pass"
    mon.add_scan(stray, 1.2, Pose2D())          # seen again: an obstacle
    assert mon.check(0.3, 0.0, 1.25, Pose2D()).action == "stop"
    # in space never seen a first ray counts at once
    fresh = SafetyMonitor()
    fresh.add_scan(stray, 0.0, Pose2D())
    assert fresh.check(0.3, 0.0, 0.05, Pose2D()).action == "stop"


def test_a_door_017_m_wider_than_the_disc_each_side_is_entered_at_speed() -> None:
    # a wall across at x = 1.0 with a 0.84 m door: heading straight through, the jambs come
    # no nearer than 0.17 m to the disc; that is no obstacle being approached
    door: list[Segment] = [((1.0, 0.42), (1.0, 2.0)), ((1.0, -0.42), (1.0, -2.0))]
    mon = SafetyMonitor()
    for k in range(13):                        # up to 0.66 m: the disc 0.09 m short of the door
        pose = Pose2D(0.055 * k, 0.0, 0.0)
        mon.add_scan(cast(pose, door), 0.2 * k, pose)
        assert mon.check(0.3, 0.0, 0.2 * k + 0.05, pose).action == "pass", k
    # curving toward a jamb is approaching it
    pose = Pose2D(0.66, 0.0, 0.0)
    assert mon.check(0.3, 0.8, 2.45, pose).action in ("slow", "stop")


def circle(cx: float, cy: float, r: float, n: int = 72) -> list[Segment]:
    pts = [(cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n))
           for k in range(n + 1)]
    return list(itertools.pairwise(pts))


def flank_points(mon: SafetyMonitor, cx: float, cy: float, r: float, a0: float,
                 a1: float) -> int:
    """How many judged points lie on the circle's arc between normals a0..a1 (deg)."""
    pts = mon.points(Pose2D())               # odometry frame at the origin pose
    d = np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)
    a = np.degrees(np.arctan2(pts[:, 1] - cy, pts[:, 0] - cx))
    return int(((d < r + 0.05) & (a > a0) & (a < a1)).sum())


def test_an_obstacle_first_seen_2_m_ahead_is_remembered_whole() -> None:
    # world 522's cylinder 4 (1.97, 0.68, r 0.26) seen from the start: its near face and
    # the flank behind it (normals -80..-30 deg, the side the robot later turned into,
    # out of the view) lie 2.0-2.2 m ahead; the grid held only 1 m ahead of a robot that
    # had not yet recentred it, and lost them
    obstacle = circle(1.97, 0.68, 0.26)
    mon = SafetyMonitor()
    for k in range(3):
        pose = Pose2D(0.05 * k, 0.0, 0.0)
        mon.add_scan(cast(pose, obstacle, n=290), 0.2 * k, pose)
    assert flank_points(mon, 1.97, 0.68, 0.26, -80.0, -30.0) >= 2
    assert flank_points(mon, 1.97, 0.68, 0.26, -180.0, -100.0) >= 5    # the face


def test_a_ray_in_the_left_band_reading_the_background_clears_nothing_near() -> None:
    # the left camera's leftmost columns cannot match a near surface (its match would lie
    # left of the right image): the stereo reads the background behind it there. Such a
    # ray says nothing of the cells nearer than the band allows
    mon = SafetyMonitor()
    pose = Pose2D()
    face = [((1.5, 0.55), (1.5, 0.95))]              # 1.5 m ahead, 20-32 deg left
    mon.add_scan(cast(pose, face, n=290), 0.0, pose)
    held = flank_points(mon, 1.5, 0.75, 0.3, -180.0, 180.0)
    assert held >= 5
    # the same face read as a wall 2.9 m away on the rays left of 25 degrees
    blind = cast(pose, [((2.9, -2.0), (2.9, 3.0))], n=290)
    angles = blind.angle_min_rad + blind.angle_increment_rad * np.arange(290)
    near_rays = np.asarray(cast(pose, face, n=290).ranges_m)
    ranges = np.where(angles > math.radians(25.0), np.asarray(blind.ranges_m), near_rays)
    stray = Scan(blind.angle_min_rad, blind.angle_increment_rad, 0.05, 5.0,
                 ranges.astype(np.float32))
    for k in range(5):
        mon.add_scan(stray, 0.2 + 0.2 * k, pose)
    assert flank_points(mon, 1.5, 0.75, 0.3, -180.0, 180.0) == held
    # without the band rule the same rays clear it
    plain = SafetyMonitor(MonitorParams(focal_px=0.0))
    plain.add_scan(cast(pose, face, n=290), 0.0, pose)
    for k in range(5):
        plain.add_scan(stray, 0.2 + 0.2 * k, pose)
    assert flank_points(plain, 1.5, 0.75, 0.3, -180.0, 180.0) < held


def test_three_frames_of_stray_rays_on_floor_seen_free_are_not_remembered() -> None:
    # doorway 524: floor seen free on the way in (eight looks from 1.0-1.6 m), then three
    # frames in a row of false near rays there at the image's edge; once they are out of
    # the latest scans the memory must not hold the robot on them (within 0.55 m of the
    # camera nothing is ever seen free again: it held the robot 10 s, 0.42 m from anything)
    stray: list[Segment] = [((1.0, -0.52), (1.0, -0.48))]
    mon = SafetyMonitor()
    for k in range(10):
        back = Pose2D(-0.6 + 0.01 * k, 0.0, 0.0)
        mon.add_scan(cast(back, [], n=290), 0.2 * k, back)
    here = Pose2D(0.3, -0.1, 0.0)
    for k in range(3):
        mon.add_scan(cast(here, stray, n=290), 2.0 + 0.2 * k, here)
        # while in the latest scan, from its second frame: an obstacle
        assert (flank_points(mon, 1.0, -0.5, 0.02, -180, 180) > 0) == (k > 0)
    mon.add_scan(cast(here, [], fov_deg=20.0, n=97), 2.6, here)   # out of view now
    assert flank_points(mon, 1.0, -0.5, 0.02, -180, 180) == 0
    # a fourth frame: seen as often as it had been seen free lately, it is remembered
    mon.add_scan(cast(here, stray, n=290), 2.8, here)
    mon.add_scan(cast(here, [], fov_deg=20.0, n=97), 3.0, here)
    assert flank_points(mon, 1.0, -0.5, 0.02, -180, 180) > 0


def test_floor_seen_free_is_no_obstacle_when_a_face_hides_it_from_a_new_viewpoint() -> None:
    # doorway 507: floor beside a jamb seen free from 1-1.5 m straight on, then, from the
    # door's mouth off to the side, behind the jamb's face: it was seen, it is no flank
    jamb: list[Segment] = [((1.0, 0.3), (1.0, 0.5))]
    floor = (1.12, 0.45)                     # 12 cm behind the jamb's face, seen free first

    def held(mon: SafetyMonitor) -> bool:
        pts = mon.points(Pose2D())
        return bool((np.hypot(pts[:, 0] - floor[0], pts[:, 1] - floor[1]) < 0.04).any())

    for looks in (3, 1):
        mon = SafetyMonitor()
        for k in range(looks):               # beside the jamb, seeing the floor behind it
            pose = Pose2D(0.0, 1.2, math.radians(-20.0))
            mon.add_scan(cast(pose, jamb, n=290), 0.2 * k, pose)
        assert not held(mon)
        mouth = Pose2D(0.2, 0.2, math.radians(15.0))     # the floor now behind the face
        mon.add_scan(cast(mouth, jamb, n=290), 1.0, mouth)
        mon.add_scan(cast(mouth, jamb, n=290), 1.2, mouth)
        assert held(mon) == (looks == 1), looks


def test_what_was_hit_from_afar_and_seen_through_from_nearer_is_forgotten() -> None:
    # dense 608: two frames (0.85 and 0.70 m away) put a false face 0.15 m in front of a
    # real one; from 0.63 m the camera saw through it to the real face; then it lay beside
    # the path, within 0.55 m of the camera, where nothing is ever seen
    # free: it held the robot 10 s. The nearer look is the better one (stereo's depth
    # error grows as the range squared): what it saw through is no obstacle.
    false_face: list[Segment] = [((1.0, -0.22), (1.0, -0.12))]
    real_face: list[Segment] = [((1.15, -0.5), (1.15, 0.1))]
    here = Pose2D(0.72, -0.05, 0.0)      # the false face 0.3 m off, under min_free_m
    for through_m, stopped in ((0.0, True), (0.02, False)):
        mon = SafetyMonitor(MonitorParams(through_m=through_m))
        for k, x in enumerate((0.15, 0.3)):
            pose = Pose2D(x, 0.0, 0.0)
            mon.add_scan(cast(pose, false_face + real_face, n=290), 0.2 * k, pose)
        near = Pose2D(0.4, 0.0, 0.0)                     # 0.63 m from it: seen through
        mon.add_scan(cast(near, real_face, n=290), 0.4, near)
        mon.add_scan(cast(here, real_face, n=290), 0.6, here)
        assert (mon.check(0.3, 0.0, 0.65, here).action == "stop") == stopped, through_m
    # a face hit from nearer than it was seen through from stays an obstacle
    mon = SafetyMonitor(MonitorParams(through_m=0.02))
    far = Pose2D(-0.2, 0.0, 0.0)
    mon.add_scan(cast(far, real_face, n=290), 0.0, far)
    for k, x in enumerate((0.15, 0.3)):
        pose = Pose2D(x, 0.0, 0.0)
        mon.add_scan(cast(pose, false_face + real_face, n=290), 0.2 + 0.2 * k, pose)
    mon.add_scan(cast(here, real_face, n=290), 0.6, here)
    assert mon.check(0.3, 0.0, 0.65, here).action == "stop"


def test_a_stop_on_a_point_beside_the_way_releases_for_an_arc_that_passes_it() -> None:
    # corridor 622: stopped turning right toward a point ahead-right of the disc; the
    # planner's next command, straight on, passes it 4 cm from the disc (outside the 3 cm
    # zone): the hold lets it go (its margin is the scan's centimetre of jitter; at 5 cm it
    # held the robot there for good)
    point: list[Segment] = [((0.24, -0.265), (0.24, -0.255))]
    for release_m, held in ((0.01, False), (0.05, True)):
        mon = SafetyMonitor(MonitorParams(memory_s=0.0, release_m=release_m))
        mon.add_scan(cast(Pose2D(), point, fov_deg=120.0, n=481), 0.0, Pose2D())
        assert mon.check(0.25, -0.8, 0.01, Pose2D()).action == "stop"
        assert (mon.check(0.125, 0.0, 0.06, Pose2D()).action == "stop") == held, release_m


def test_a_point_remembered_over_metres_of_drift_counts_nearer() -> None:
    """A box's side along the path, 0.301 m left of it (x 2.0..2.3), seen once from the
    start; then 1.9 m driven blind. Passing it keeps 0.051 m from the disc, outside the
    0.03 m stop zone; but 1.9 m of 2 % odometry drift may have put it 0.038 m nearer,
    inside: a stop. With ``drift_m_per_m=0`` (exact odometry) it passes; seen again from
    where the robot is, it passes too."""
    side: list[Segment] = [((2.0, 0.301), (2.3, 0.301))]
    blind = Scan(-math.radians(30), math.radians(0.5), 0.05, 5.0,
                 np.full(121, np.nan, np.float32))

    def passing(params: MonitorParams, look_again: bool = False) -> str:
        mon = SafetyMonitor(params)
        mon.add_scan(cast(Pose2D(), side), 0.0, Pose2D())
        for k in range(1, 20):
            mon.add_scan(blind, 0.1 * k, Pose2D(0.1 * k, 0.0, 0.0))
        here = Pose2D(1.9, 0.0, 0.0)
        if look_again:
            look = Pose2D(1.9, 0.0, math.radians(45))       # turned 45 degrees left
            mon.add_scan(cast(look, side), 2.0, look)
        return mon.check(0.3, 0.0, 2.05, here).action

    assert passing(MonitorParams(drift_m_per_m=0.0)) == "pass"
    assert passing(MonitorParams(drift_m_per_m=0.02)) == "stop"
    assert passing(MonitorParams(drift_m_per_m=0.02), look_again=True) == "pass"


def test_sweep_gap_and_approach_clearance_count_a_point_s_drift() -> None:
    pts = np.array([[0.5, 0.3], [0.6, -0.4]])
    assert sweep_gap(pts, 0.3, 0.0, 1.0) == pytest.approx(0.3, abs=1e-9)
    assert sweep_gap(pts, 0.3, 0.0, 1.0, np.array([0.05, 0.2])) == pytest.approx(0.2)
    now, along = approach_clearance(pts, 0.3, 0.0, 1.0, 0.25, np.array([0.05, 0.0]))
    assert along == pytest.approx(0.25) and now == pytest.approx(math.hypot(0.5, 0.3) - 0.05)
