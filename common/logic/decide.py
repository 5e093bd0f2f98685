"""One disparity message -> one direction message (the decide service's logic)."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, replace
from typing import Any

from stereonav.common.logic.errors import PipelineError
from stereonav.common.method import blindness, fuzzy, traversability
from stereonav.common.method.decision import decide_from_map
from stereonav.common.wire import images
from stereonav.common.wire.messages import Camera, Direction, Disparity, MessageError

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------- decide

#: the rule bases ``--rules`` chooses: the paper's four rules, or those plus the rule for
#: "only the centre is blocked" (IF T_L large AND T_C not large AND T_R large THEN left),
#: which the paper's rules leave to the default "forward" (docs/library.md, "Know the rule base")
RULE_BASES: dict[str, tuple[fuzzy.Rule, ...]] = {
    "paper": fuzzy.DEFAULT_RULES,
    "safer": (*fuzzy.DEFAULT_RULES, fuzzy.Rule("large", "not large", "large", "angle", "left")),
    # issue 19's "one blocked side" prototype: the safer base plus L only -> right and
    # R only -> left (a side window that is not large alone steers away from it)
    "sides": (*fuzzy.DEFAULT_RULES, fuzzy.Rule("large", "not large", "large", "angle", "left"),
              fuzzy.Rule("not large", "large", "large", "angle", "right"),
              fuzzy.Rule("large", "large", "not large", "angle", "left")),
}


@dataclass(frozen=True)
class DecideParams:
    """What turns a disparity map into a direction.

    The near threshold is given one of three ways (at most one): ``threshold`` (8-bit
    units, the paper's 120), ``threshold_px`` (disparity pixels) or ``near_m`` (metres;
    needs the camera, from the message or from ``focal_px``/``baseline_m``).
    """

    threshold: float | None = None
    threshold_px: float | None = None
    near_m: float | None = None
    border: int = traversability.DEFAULT_BORDER
    backward_threshold: float = fuzzy.DEFAULT_SYSTEM.backward_threshold
    focal_px: float | None = None
    baseline_m: float | None = None
    rules: str = "paper"
    #: a blind view (by the message's ``view`` measures) is a stop; 0 switches a
    #: measure off (stereonav.common.method.blindness)
    blind_texture_pct: float = blindness.DEFAULT_MIN_TEXTURED_PCT
    blind_confident_pct: float = blindness.DEFAULT_MIN_CONFIDENT_PCT
    blind_correlation: float = blindness.DEFAULT_MIN_CORRELATION

    def __post_init__(self) -> None:
        try:
            blindness.check_thresholds(self.blind_texture_pct, self.blind_confident_pct,
                                       self.blind_correlation)
        except ValueError as exc:
            raise PipelineError(str(exc)) from None
        if self.rules not in RULE_BASES:
            raise PipelineError(f"--rules must be one of {', '.join(RULE_BASES)}, got "
                                f"{self.rules!r}")
        given = [n for n in ("threshold", "threshold_px", "near_m") if getattr(self, n) is not None]
        if len(given) > 1:
            raise PipelineError(f"give only one of --threshold, --threshold-px, --near-m "
                                f"(got {', '.join(given)})")
        if self.threshold is not None and not 0.0 <= self.threshold <= 255.0:
            raise PipelineError(f"--threshold must be in 0..255 (8-bit units), got "
                                f"{self.threshold}")
        if self.threshold_px is not None and not self.threshold_px >= 0.0:
            raise PipelineError(f"--threshold-px must be >= 0, got {self.threshold_px}")
        if self.near_m is not None and not self.near_m > 0.0:
            raise PipelineError(f"--near-m must be > 0, got {self.near_m}")
        if self.border < 0:
            raise PipelineError(f"--border must be >= 0, got {self.border}")
        if not 0.0 <= self.backward_threshold <= 1.0:
            raise PipelineError(f"--backward-threshold must be in 0..1, got "
                                f"{self.backward_threshold}")
        if (self.focal_px is None) != (self.baseline_m is None):
            raise PipelineError("give --focal-px and --baseline-m together")
        for name in ("focal_px", "baseline_m"):
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise PipelineError(f"--{name.replace('_', '-')} must be > 0, got {value}")

    @property
    def camera(self) -> Camera | None:
        if self.focal_px is None or self.baseline_m is None:
            return None
        return Camera(self.focal_px, self.baseline_m)

    def system(self) -> fuzzy.FuzzySystem:
        return replace(fuzzy.DEFAULT_SYSTEM, backward_threshold=self.backward_threshold,
                       rules=RULE_BASES[self.rules])

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def threshold_for(disp: Disparity, params: DecideParams) -> float:
    """The 8-bit near threshold for this map (its max_disparity and camera matter for
    ``threshold_px`` and ``near_m``). MessageError when the message cannot serve them."""
    d = disp.max_disparity
    if params.threshold_px is not None:
        if d < 2 or params.threshold_px > d - 1:
            raise MessageError("bad_field", f"--threshold-px {params.threshold_px} is beyond "
                                            f"this map's range 0..{d - 1} px")
        return traversability.threshold_from_disparity(params.threshold_px, d)
    if params.near_m is not None:
        camera = disp.camera or params.camera
        if camera is None:
            raise MessageError("missing_field", "field 'camera' is needed for --near-m "
                                                "(or pass --focal-px and --baseline-m)")
        try:
            return traversability.threshold_from_distance(params.near_m, camera.focal_px,
                                                          camera.baseline_m, d)
        except ValueError as exc:
            raise MessageError("bad_field", str(exc)) from None
    return traversability.DEFAULT_THRESHOLD if params.threshold is None else params.threshold


def decide_from_disparity(disp: Disparity, params: DecideParams = DecideParams(), *,
                          system: fuzzy.FuzzySystem | None = None,
                          now_ns: int | None = None) -> Direction:
    """The Direction for one disparity message (same robot, seq, stamp_ns).

    ``latency_ms`` = ``now_ns`` (default: the clock now, after the decision) minus the
    pair's capture ``stamp_ns``. Raises MessageError when the map is unusable.
    """
    arr = images.disparity_array(disp)
    threshold = threshold_for(disp, params)
    try:
        t, decision = decide_from_map(arr, disp.max_disparity, threshold, params.border,
                                      system if system is not None else params.system())
    except ValueError as exc:
        raise MessageError("bad_field", f"disparity map unusable: {exc}") from None
    now = time.time_ns() if now_ns is None else now_ns
    blind = blind_reason(disp, params)
    if blind is not None:   # the shares are kept for a viewer; nothing here may move
        return Direction(robot=disp.robot, seq=disp.seq, stamp_ns=disp.stamp_ns,
                         angle_deg=0.0, backward=0.0, action="stop", left_pct=t.left_pct,
                         center_pct=t.center_pct, right_pct=t.right_pct,
                         latency_ms=(now - disp.stamp_ns) / 1e6, reason=blind)
    return Direction(robot=disp.robot, seq=disp.seq, stamp_ns=disp.stamp_ns,
                     angle_deg=decision.angle_deg, backward=decision.backward,
                     action=decision.action, left_pct=t.left_pct, center_pct=t.center_pct,
                     right_pct=t.right_pct, latency_ms=(now - disp.stamp_ns) / 1e6)


def blind_reason(disp: Disparity, params: DecideParams) -> str | None:
    """``"blind: ..."`` when the map comes from a view the camera cannot see, by the
    message's ``view`` measures against the thresholds. None when the map can be decided,
    also for a map without the measures (another producer): it is decided as the paper
    does, so a producer of maps should send them (docs/messages.md)."""
    if max(params.blind_texture_pct, params.blind_confident_pct,
           params.blind_correlation) <= 0.0:
        return None
    if disp.view is not None:
        return blindness.blind_reason(
            blindness.ViewQuality(disp.view.textured_pct, disp.view.confident_pct,
                                  disp.view.correlation),
            params.blind_texture_pct, params.blind_confident_pct, params.blind_correlation)
    return None


def is_blind(direction: Direction) -> bool:
    """A stop for a blind view (:func:`blind_reason`), not a fail-safe or planner stop."""
    return direction.action == "stop" and direction.reason.startswith(BLIND)


#: the first word of every blind stop's reason
BLIND = "blind"


def stop_direction(robot: str, reason: str, *, seq: int = 0, stamp_ns: int | None = None,
                   now_ns: int | None = None) -> Direction:
    """The fail-safe ``stop`` (``stale``), carrying the last seq/stamp seen for the robot
    (0 and now when none was seen); ``latency_ms`` is the age of that last input."""
    now = time.time_ns() if now_ns is None else now_ns
    stamp = now if stamp_ns is None else stamp_ns
    return Direction(robot=robot, seq=seq, stamp_ns=stamp, angle_deg=0.0, backward=0.0,
                     action="stop", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                     latency_ms=max(0.0, (now - stamp) / 1e6), stale=True, reason=reason)




# --------------------------------------------------------------------------- footprint

#: ``decide --planner``: the paper's fuzzy rules (the default, unchanged) or the footprint
#: planner (scan + odometry + grid memory + VFH+ + search, common/planning)
PLANNERS = ("paper", "footprint")


@dataclass(frozen=True)
class ScanSettings:
    """The camera's mounting when the map's camera block has none (``decide
    --camera-height-m`` ...), and how the map becomes a scan (perception's ScanParams)."""

    height_m: float | None = None
    pitch_deg: float = 0.0
    mount_x_m: float = 0.0
    mount_y_m: float = 0.0
    scan: Any = None

    def __post_init__(self) -> None:
        if self.height_m is not None and not (math.isfinite(self.height_m)
                                              and self.height_m > 0):
            raise PipelineError(f"--camera-height-m must be > 0, got {self.height_m}")
        if not -45.0 <= self.pitch_deg <= 45.0:
            raise PipelineError(f"--camera-pitch-deg must be in -45..45, got {self.pitch_deg}")

    def camera(self, disp: Disparity, params: DecideParams) -> Camera:
        """The camera the scan is computed with: the map's block (mounting included when
        it carries one), else the flags'."""
        block = disp.camera or params.camera
        if block is None:
            raise MessageError("missing_field", "field 'camera' is needed for a scan "
                                                "(or pass --focal-px and --baseline-m)")
        if block.mounted:
            return block
        if self.height_m is None:
            raise MessageError("missing_field", "the camera block has no height_m (the "
                                                "camera's mounting): pass --camera-height-m")
        return replace(block, height_m=self.height_m, pitch_deg=self.pitch_deg,
                       mount_x_m=self.mount_x_m, mount_y_m=self.mount_y_m)


def scan_of(disp: Disparity, settings: ScanSettings, params: DecideParams) -> Any:
    """The scan of one map (:func:`stereonav.common.perception.scan.scan_from_disparity`)."""
    from stereonav.common.perception.errors import ScanError
    from stereonav.common.perception.scan import scan_from_disparity

    camera = settings.camera(disp, params)
    try:
        return scan_from_disparity(images.disparity_array(disp), camera, settings.scan)
    except ScanError as exc:
        raise MessageError("bad_field", f"no scan from this map: {exc}") from None


def scan_to_message(scan: Any, disp: Disparity, settings: ScanSettings,
                    params: DecideParams) -> Any:
    """The Scan message of ``scan`` (computed from ``disp`` by :func:`scan_of`): the map's
    robot, seq and stamp, with the camera block the scan was computed with (its mounting
    places the scan in ``base_link``) and the map's max disparity (with the focal length
    and baseline: the rig's nearest measurable range), for the safety monitor."""
    return scan.to_message(disp.robot, disp.seq, disp.stamp_ns,
                           camera=settings.camera(disp, params),
                           max_disparity=disp.max_disparity)


def parse_goal(text: str | None) -> tuple[float, float] | None:
    """``--goal X,Y`` (metres) -> (x, y); None stays None."""
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise PipelineError(f"--goal must be X,Y in metres, got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PipelineError(f"--goal must be finite, got {text!r}")
    return x, y


class FootprintDecider:
    """``decide --planner footprint``: each map -> scan -> planner step at the odometry
    pose -> a Direction carrying ``linear_mps`` / ``angular_radps`` (and the paper's
    window shares, for readers that show them). No odometry: a stop (reason says so)."""

    def __init__(self, planner_params: Any = None, settings: ScanSettings = ScanSettings(),
                 params: DecideParams = DecideParams()) -> None:
        from stereonav.common.planning.footprint import FootprintParams, FootprintPlanner

        self.planner = FootprintPlanner(planner_params or FootprintParams())
        self.settings = settings
        self.params = params
        self.system = params.system()
        self.last_scan: Any = None
        #: the odometry frame the planner's grid is kept in (:attr:`OdometryInput.frame`)
        self.odom_frame: int | None = None
        #: how often the planner started afresh because the odometry frame changed
        self.resets = 0

    def warm_up(self, width: int = 320, height: int = 240) -> None:
        """Decide two made-up maps (the ground and a wall 1.5 m ahead, seen by a level
        camera 0.6 m up) on a spare planner with the same parameters, so this process's
        first real map does not pay for loading the scan's and the planner's compiled code
        (0.2 s on a loaded machine: a frame at 5 fps). This decider's state is untouched."""
        import numpy as np

        from stereonav.common.planning.geometry import Pose2D

        spare = FootprintDecider(self.planner.params, self.settings, self.params)
        focal_px, baseline_m, height_m = 277.0, 0.12, 0.6
        camera = Camera(focal_px, baseline_m, height_m=height_m, pitch_deg=0.0,
                        mount_x_m=0.0, mount_y_m=baseline_m / 2)
        rows = np.arange(height, dtype=np.float64)[:, None] - (height - 1) / 2.0
        ground = np.broadcast_to(baseline_m * rows / height_m, (height, width))
        wall = np.zeros((height, width))
        wall[:, width // 3:2 * width // 3] = focal_px * baseline_m / 1.5
        d = np.clip(np.rint(np.maximum(ground, wall)), 0, 63).astype(np.uint8)
        for k in range(2):
            disp = images.disparity_from_array(d, robot="warmup", seq=k,
                                               stamp_ns=k * 200_000_000, max_disparity=64,
                                               camera=camera)
            try:
                spare.decide(disp, Pose2D(0.05 * k, 0.0, 0.0))
            except MessageError as exc:     # a setting real maps may satisfy
                log.debug("footprint warm-up skipped: %s", exc)
                return

    def decide(self, disp: Disparity, odom: Any, *, now_ns: int | None = None,
               odom_frame: int | None = None) -> Direction:
        """``odom``: the robot's pose (``Pose2D``, odometry frame) at the map's capture, or
        None when there is no fresh odometry. ``odom_frame``: which odometry frame that pose
        is in (:attr:`OdometryInput.frame`); when it changes (the odometry restarted: its
        seq went back or another source took over) the planner starts afresh, as its grid,
        start heading and path are in the frame that is gone."""
        if odom_frame is not None and odom_frame != self.odom_frame:
            from stereonav.common.planning.footprint import FootprintPlanner

            if self.odom_frame is not None:
                self.planner = FootprintPlanner(self.planner.params)
                self.resets += 1
            self.odom_frame = odom_frame
        base = decide_from_disparity(disp, self.params, system=self.system, now_ns=now_ns)
        scan = scan_of(disp, self.settings, self.params)
        self.last_scan = scan
        if is_blind(base):      # a blind view never moves the robot, whatever the planner
            return replace(base, linear_mps=0.0, angular_radps=0.0)
        if odom is None:
            return replace(base, action="stop", angle_deg=0.0, linear_mps=0.0,
                           angular_radps=0.0, reason="no fresh odometry")
        camera = self.settings.camera(disp, self.params)
        cmd = self.planner.step(scan, odom, disp.stamp_ns / 1e9,
                                mount_x_m=camera.mount_x_m or 0.0,
                                mount_y_m=camera.mount_y_m or 0.0)
        return replace(base, action=cmd.action, angle_deg=cmd.angle_deg,
                       backward=1.0 if cmd.linear_mps < 0 else 0.0,
                       linear_mps=float(cmd.linear_mps), angular_radps=float(cmd.angular_radps),
                       reason=cmd.reason)


class OdometryInput:
    """The latest Odometry of one robot, checked like every input: the key's robot, a
    stamp not older than ``max_age_ms`` nor in the future beyond ``max_skew_ms``, a rising
    seq. :meth:`pose` is None when there is none fresh (the footprint planner then stops).
    :attr:`frame` counts the odometry frames seen: it goes up when the odometry restarts
    (a seq not above the last one's with a later stamp: the publisher restarted and
    integrates from its origin again) or its ``source`` changes (another integrator, its
    own origin): poses of different frames must not be mixed."""

    def __init__(self, robot: str, max_age_ms: float, max_skew_ms: float) -> None:
        from stereonav.common.logic.freshness import Freshness

        self.robot = robot
        self.freshness = Freshness(max_age_ms, max_skew_ms, what="odometry")
        self.latest: Any = None
        self._last: tuple[int, int] | None = None
        self.frame = 0

    def take(self, payload: bytes, now_ns: int) -> None:
        """Decode and check one payload (MessageError when refused)."""
        from stereonav.common.logic.disparity import check_key_robot
        from stereonav.common.wire.messages import decode_odom

        odom = decode_odom(payload)
        check_key_robot("odometry", odom.robot, self.robot)
        self.freshness.check(self.robot, odom.seq, odom.stamp_ns, now_ns, self._last)
        if self.latest is not None and self._last is not None and (
                odom.seq <= self._last[0] or odom.source != self.latest.source):
            self.frame += 1
        self._last = (odom.seq, odom.stamp_ns)
        self.latest = odom

    def pose(self, now_ns: int) -> Any:
        """The latest pose (``planning.Pose2D``) if it is fresh, else None."""
        from stereonav.common.planning.geometry import Pose2D

        odom = self.latest
        if odom is None or now_ns - odom.stamp_ns > self.freshness.max_age_ns:
            return None
        return Pose2D(odom.x_m, odom.y_m, odom.yaw_rad)
