"""One disparity message -> one direction (common/logic/decide.py)."""

from __future__ import annotations

import numpy as np
import pytest

from stereonav.common.logic.decide import (
    DecideParams,
    decide_from_disparity,
    stop_direction,
    threshold_for,
)
from stereonav.common.logic.errors import PipelineError
from stereonav.common.method import traversability
from stereonav.common.wire import images, messages
from stereonav.common.wire.messages import Camera, MessageError


def _disp(value: int, w: int = 200, h: int = 100, d: int = 64, region=None,
          camera: Camera | None = None) -> messages.Disparity:
    arr = np.zeros((h, w), np.uint8)
    if region is None:
        arr[:] = value
    else:
        x0, x1 = region
        arr[:, x0:x1] = value
    return images.disparity_from_array(arr, robot="r1", seq=7, stamp_ns=1_000_000_000,
                                         max_disparity=d, camera=camera)


def test_safer_rules_steer_away_from_a_centre_only_obstacle():
    # inner area x in [20, 180): centre window [73, 126) near, both sides free
    disp = _disp(50, region=(73, 126))
    assert decide_from_disparity(disp).action == "forward"      # the paper's blind spot
    safer = decide_from_disparity(disp, DecideParams(rules="safer"))
    assert safer.action == "left" and safer.angle_deg < -15
    with pytest.raises(PipelineError, match="--rules must be one of paper, safer"):
        DecideParams(rules="bold")


def test_decide_open_scene_is_forward_with_latency_from_the_stamp():
    d = decide_from_disparity(_disp(0), now_ns=1_025_000_000)
    assert (d.robot, d.seq, d.stamp_ns) == ("r1", 7, 1_000_000_000)
    assert d.action == "forward" and d.angle_deg == 0.0 and d.backward == pytest.approx(0.5)
    assert d.latency_ms == pytest.approx(25.0)
    assert not d.stale


def test_decide_obstacle_left_and_centre_turns_right():
    # inner area x in [20, 180): windows 53 px wide from 20: left [20, 73), centre [73, 126)
    d = decide_from_disparity(_disp(50, region=(0, 126)))
    assert (d.left_pct, d.center_pct, d.right_pct) == (100.0, 100.0, 0.0)
    assert d.action == "right" and d.angle_deg > 15


def test_everything_near_means_backward_and_the_threshold_flag_matters():
    disp = _disp(50)
    assert decide_from_disparity(disp).action == "backward"
    # 50 px at D=64 is 202 in 8 bits: a threshold above that sees nothing near
    assert decide_from_disparity(disp, DecideParams(threshold=210)).action == "forward"
    assert decide_from_disparity(disp, DecideParams(threshold_px=50)).action == \
        "forward"
    assert decide_from_disparity(disp, DecideParams(threshold_px=49)).action == \
        "backward"


def test_backward_threshold_changes_the_action():
    disp = _disp(50)
    high = DecideParams(backward_threshold=0.99)
    assert decide_from_disparity(disp, high).action != "backward"


def test_near_m_uses_the_camera_of_the_message_or_the_flags():
    cam = Camera(277.0, 0.12)            # d = 50 px is 0.66 m away
    disp = _disp(50, camera=cam)
    assert decide_from_disparity(disp, DecideParams(near_m=0.6)).action == "forward"
    with pytest.raises(MessageError, match="closer than the nearest"):
        decide_from_disparity(disp, DecideParams(near_m=0.3))
    assert decide_from_disparity(disp, DecideParams(near_m=1.0)).action == "backward"
    bare = _disp(50)
    with pytest.raises(MessageError) as err:
        decide_from_disparity(bare, DecideParams(near_m=1.0))
    assert err.value.reason == "missing_field"
    flags = DecideParams(near_m=1.0, focal_px=277.0, baseline_m=0.12)
    assert decide_from_disparity(bare, flags).action == "backward"
    expect = traversability.threshold_from_distance(1.0, 277.0, 0.12, 64)
    assert threshold_for(bare, flags) == pytest.approx(expect)


@pytest.mark.parametrize("kwargs, words", [
    ({"threshold": 100, "near_m": 1.0}, "only one"),
    ({"threshold": 300}, "0..255"),
    ({"near_m": -1}, "> 0"),
    ({"focal_px": 277.0}, "together"),
    ({"backward_threshold": 2}, "0..1"),
    ({"border": -1}, ">= 0"),
])
def test_bad_decide_parameters_say_what_to_change(kwargs, words):
    with pytest.raises(PipelineError, match=words):
        DecideParams(**kwargs)


def test_stop_direction_carries_the_last_input():
    d = stop_direction("r1", "no disparity for 600 ms", seq=9, stamp_ns=10**9,
                                now_ns=10**9 + 600_000_000)
    assert d.action == "stop" and d.stale and d.reason.startswith("no disparity")
    assert (d.seq, d.stamp_ns, d.latency_ms) == (9, 10**9, pytest.approx(600.0))
    assert messages.decode_direction(messages.encode_direction(d)) == d


def test_a_blind_view_is_a_stop_and_textured_maps_keep_the_papers_rules():
    """Through the disparity logic (which measures the view) and decide: a black pair was
    ``forward`` before; now a stop whose reason says blind. The 60 sample frames keep their
    expected actions (24 forward, 12 right, 12 left, 12 backward)."""
    import cv2

    from stereonav.common.datasets import scenes
    from stereonav.common.logic.disparity import process_pair

    def decided(left, right, params=None):
        params = DecideParams() if params is None else params
        pair = images.pair_from_images(left, right, robot="r1", seq=1, stamp_ns=1)
        return decide_from_disparity(process_pair(pair), params, now_ns=2)

    black = np.zeros((240, 320), np.uint8)
    stop = decided(black, black)
    assert stop.action == "stop" and stop.reason.startswith("blind: ") and not stop.stale
    assert stop.angle_deg == 0.0 and stop.backward == 0.0
    off = DecideParams(blind_texture_pct=0, blind_confident_pct=0, blind_correlation=0)
    assert decided(black, black, off).action == "forward"       # the paper's reading
    folder = scenes.sample_dir()
    actions = [decided(cv2.imread(str(a), 0), cv2.imread(str(b), 0)).action
               for a, b in zip(sorted((folder / "left").glob("*.png")),
                               sorted((folder / "right").glob("*.png")), strict=True)]
    assert actions == scenes.expected_actions()


def test_a_map_without_view_measures_is_decided_as_the_paper_does():
    """A map from another producer (no ``view`` field) cannot be judged: the paper's rules
    (an all-zero map is open ground); with the measures of a black view it is a stop."""
    assert _disp(0).view is None
    assert decide_from_disparity(_disp(0), now_ns=2_000_000_000).action == "forward"
    blind = images.disparity_from_array(
        np.zeros((100, 200), np.uint8), robot="r1", seq=7, stamp_ns=1, max_disparity=64,
        view=messages.View(textured_pct=0.0, confident_pct=100.0, correlation=1.0))
    d = decide_from_disparity(blind, now_ns=2)
    assert d.action == "stop" and d.reason.startswith("blind: a window has 0.0 % textured")
    assert decide_from_disparity(blind, DecideParams(blind_texture_pct=0), now_ns=2
                                 ).action == "forward"
    with pytest.raises(PipelineError, match=r"--blind-correlation must be in 0\.\.1"):
        DecideParams(blind_correlation=2.0)


# --------------------------------------------------------------------------- odometry restarts

def _odom_payload(seq: int, stamp_ns: int, yaw: float, source: str = "drive") -> bytes:
    return messages.encode_odom(messages.Odometry("r1", seq, stamp_ns, 0.0, 0.0, yaw, 0.0,
                                                  0.0, source))


def test_odometry_input_counts_a_new_frame_when_the_odometry_restarts_or_changes_source():
    from stereonav.common.logic.decide import OdometryInput

    odom = OdometryInput("r1", 500.0, 100.0)
    t = 1_000_000_000
    for seq in (5, 6, 7):                       # rising: one frame
        odom.take(_odom_payload(seq, t + seq, 0.0), t + seq)
    assert odom.frame == 0
    odom.take(_odom_payload(0, t + 100, 0.0), t + 100)     # restarted: seq 0, later stamp
    assert odom.frame == 1
    odom.take(_odom_payload(1, t + 200, 0.0), t + 200)
    assert odom.frame == 1
    odom.take(_odom_payload(2, t + 300, 0.0, source="ros2"), t + 300)  # another integrator
    assert odom.frame == 2
    with pytest.raises(MessageError):            # a replay is still refused, no new frame
        odom.take(_odom_payload(2, t + 300, 0.0, source="ros2"), t + 400)
    assert odom.frame == 2


def test_the_footprint_planner_starts_afresh_when_the_odometry_frame_changes():
    from stereonav.common.logic.decide import FootprintDecider, OdometryInput
    from stereonav.common.sim.render import StereoRenderer
    from stereonav.common.sim.run import camera_block
    from stereonav.common.sim.world import random_world

    world = random_world(3)
    camera = camera_block(world)
    frame = StereoRenderer(world).render(world.robot.pose, 0)
    d = np.clip(np.rint(frame.disparity), 0, 63).astype(np.uint8)
    odom = OdometryInput("r1", 500.0, 100.0)
    decider = FootprintDecider()
    t0 = 1_000_000_000

    def step(k: int, odom_seq: int, yaw: float) -> None:
        stamp = t0 + k * 200_000_000
        odom.take(_odom_payload(odom_seq, stamp, yaw), stamp)
        disp = images.disparity_from_array(d, robot="r1", seq=k, stamp_ns=stamp,
                                           max_disparity=64, camera=camera)
        decider.decide(disp, odom.pose(stamp), now_ns=stamp, odom_frame=odom.frame)

    for k in range(3):
        step(k, 10 + k, 0.0)
    first = decider.planner
    assert first.grid.updates == 3 and first.goal_heading == 0.0
    assert first.grid.occupied_points().size > 0      # the obstacles ahead, in frame 0
    # drive restarted: its odometry starts from its origin again, the robot now reading
    # yaw 1.0 there; the old grid and start heading belong to a frame that is gone
    step(3, 0, 1.0)
    assert decider.resets == 1 and decider.planner is not first
    assert decider.planner.grid.updates == 1
    assert decider.planner.goal_heading == pytest.approx(1.0)
    step(4, 1, 1.0)                                   # same frame: kept
    assert decider.resets == 1 and decider.planner.grid.updates == 2


def test_the_footprint_warm_up_runs_the_planner_on_a_spare_and_leaves_its_own_alone(
        monkeypatch) -> None:
    """decide --planner footprint warms up before it says it is ready: two made-up maps
    through the scan and the planner's search on a planner of its own parameters, so the
    first real map does not load compiled code; the decider's own planner sees nothing."""
    from stereonav.common.logic.decide import FootprintDecider
    from stereonav.common.planning import footprint
    from stereonav.common.planning.follow import FollowParams

    steps: list[tuple[int, float]] = []
    real = footprint.FootprintPlanner.step

    def counted(self, scan, odom, *args, **kwargs):  # type: ignore[no-untyped-def]
        cmd = real(self, scan, odom, *args, **kwargs)
        steps.append((id(self), float(np.isfinite(scan.ranges_m).sum())))
        return cmd

    monkeypatch.setattr(footprint.FootprintPlanner, "step", counted)
    params = footprint.FootprintParams(follow=FollowParams())
    decider = FootprintDecider(params)
    own = decider.planner
    decider.warm_up()
    assert len(steps) == 2 and all(who != id(own) for who, _ in steps)
    assert all(hits > 20 for _, hits in steps)        # the wall was in the scan
    assert decider.planner is own and own.grid.updates == 0 and decider.last_scan is None
    assert own.params == params


def test_the_scan_message_carries_the_rig_it_was_measured_with() -> None:
    from stereonav.common.logic.decide import ScanSettings, scan_of, scan_to_message

    ground = np.clip(np.rint(0.12 * (np.arange(240.0)[:, None] - 119.5) / 0.6
                             * np.ones((1, 320))), 0, 63).astype(np.uint8)
    bare = messages.Camera(277.0, 0.12)           # no mounting: decide's flags give it
    disp = images.disparity_from_array(ground, robot="r", seq=5, stamp_ns=10**18,
                                       max_disparity=64, camera=bare)
    settings = ScanSettings(height_m=0.6, pitch_deg=0.0, mount_x_m=0.1, mount_y_m=0.06)
    params = DecideParams()
    msg = scan_to_message(scan_of(disp, settings, params), disp, settings, params)
    assert (msg.robot, msg.seq, msg.stamp_ns, msg.max_disparity) == ("r", 5, 10**18, 64)
    assert msg.camera == messages.Camera(277.0, 0.12, height_m=0.6, pitch_deg=0.0,
                                         mount_x_m=0.1, mount_y_m=0.06)
    assert messages.decode_scan(messages.encode_scan(msg)) == msg
