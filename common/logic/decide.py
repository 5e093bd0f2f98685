"""One disparity message -> one direction message (the decide service's logic)."""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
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
    #: a blind view (the message's ``view``, or a uniform map) is a stop; 0 switches a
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
        from dataclasses import replace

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


