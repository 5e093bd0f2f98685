"""Direction -> velocity command for a differential-drive base (the drive service's logic).

Two steps, both pure:

1. :func:`target_velocity` maps one decision to ``(linear_x_mps, angular_z_radps)`` with
   ROS REP 103 signs (x forward, positive yaw turns left). stereonav's angle is negative to
   the left, so ``angular_z_radps = -turn_gain_per_s * radians(angle_deg)``: a left decision
   turns left with ``angular_z > 0``.

   - ``forward`` / ``left`` / ``right``: ``forward_mps``, slowed by up to ``turn_slowdown``
     (a fraction) as ``|angle_deg|`` grows to ``full_turn_deg``:
     ``linear = forward_mps * (1 - turn_slowdown * min(1, |angle| / full_turn_deg))``;
   - ``backward``: ``-backward_mps`` straight back (no turn);
   - ``stop``, or any ``stale`` message: ``(0.0, 0.0)``;
   - a direction carrying ``linear_mps`` and ``angular_radps`` (a planner's velocity,
     e.g. ``decide --planner footprint``, which may turn in place): those, whatever the
     action says (save stop and stale).

   The result is clipped to the velocity limits.

2. :class:`VelocitySmoother` limits it like Nav2's velocity smoother (open loop, each axis
   on its own, ``scale_velocities`` off): at a fixed ``rate_hz`` each output moves toward
   the target by at most ``max_accel / rate_hz`` when speeding up (same sign, larger
   magnitude) and ``max_decel / rate_hz`` when slowing down or crossing zero. With no
   update for ``timeout_s`` the target is zero. ``hard_stop`` (default on) makes a stop, a
   stale decision or the timeout zero *at once* instead of decelerating, as Nav2's
   collision monitor does after the smoother: a fail-safe stop reaches the base within
   one output period.

Defaults are Nav2's bringup values (``nav2_params.yaml``, ``velocity_smoother``):
max_velocity [0.5, 0.0, 2.0], min_velocity [-0.5, 0.0, -2.0], max_accel [2.5, 0.0, 3.2],
max_decel [-2.5, 0.0, -3.2] (given here as positive magnitudes), smoothing_frequency 20.0,
velocity_timeout 1.0. The policy's own defaults: ``forward_mps`` 0.3 (60 % of the limit,
room for the smoother), ``backward_mps`` 0.1 (a cautious reverse with no rear view),
``turn_gain_per_s`` 2.0 (the paper's full 30 degree turn -> 1.05 rad/s), ``turn_slowdown``
0.5 (half speed at a full turn).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from stereonav.common.logic.errors import VelocityError
from stereonav.common.wire.messages import Direction

__all__ = ["VelocityError", "VelocityParams", "VelocitySmoother", "target_velocity"]


#: the largest magnitude each limit may take: beyond any mobile base this stack drives
#: (a typo such as 150 for 1.50 m/s is refused at start instead of driving the base; the
#: CmdVel message itself carries at most 100 m/s): field -> (bound, unit)
UPPER_LIMITS: dict[str, tuple[float, str]] = {
    "max_linear_mps": (10.0, "m/s"), "min_linear_mps": (10.0, "m/s"),
    "max_angular_radps": (20.0, "rad/s"), "max_accel_mps2": (50.0, "m/s^2"),
    "max_decel_mps2": (50.0, "m/s^2"), "max_accel_radps2": (100.0, "rad/s^2"),
    "max_decel_radps2": (100.0, "rad/s^2"), "rate_hz": (1000.0, "Hz"),
    "timeout_s": (60.0, "s"), "turn_gain_per_s": (50.0, "1/s"),
    "full_turn_deg": (180.0, "degrees"),
}


@dataclass(frozen=True)
class VelocityParams:
    """Velocity limits (Nav2 bringup defaults), output rate, timeout and the policy."""

    max_linear_mps: float = 0.5
    min_linear_mps: float = -0.5
    max_angular_radps: float = 2.0
    max_accel_mps2: float = 2.5
    max_decel_mps2: float = 2.5
    max_accel_radps2: float = 3.2
    max_decel_radps2: float = 3.2
    rate_hz: float = 20.0
    timeout_s: float = 1.0
    forward_mps: float = 0.3
    backward_mps: float = 0.1
    turn_gain_per_s: float = 2.0
    turn_slowdown: float = 0.5
    full_turn_deg: float = 30.0
    hard_stop: bool = True

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "hard_stop":
                if not isinstance(value, bool):
                    raise VelocityError(f"{f.name} must be true or false, got {value!r}")
                continue
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value):
                raise VelocityError(f"{f.name} must be a finite number, got {value!r}")
        positive = ("max_linear_mps", "max_angular_radps", "max_accel_mps2", "max_decel_mps2",
                    "max_accel_radps2", "max_decel_radps2", "rate_hz", "timeout_s",
                    "full_turn_deg")
        for name in positive:
            if not getattr(self, name) > 0.0:
                raise VelocityError(f"{name} must be > 0, got {getattr(self, name)}")
        for name, (hi, unit) in UPPER_LIMITS.items():
            value = abs(getattr(self, name))
            if value > hi:
                raise VelocityError(f"{name} must be at most {hi:g} {unit} in magnitude "
                                    f"(a mobile robot's range), got {getattr(self, name)}")
        if not self.min_linear_mps <= 0.0:
            raise VelocityError(f"min_linear_mps must be <= 0 (a reverse limit), got "
                                f"{self.min_linear_mps}")
        if not 0.0 <= self.forward_mps <= self.max_linear_mps:
            raise VelocityError(f"forward_mps must be in 0..max_linear_mps "
                                f"({self.max_linear_mps}), got {self.forward_mps}")
        if not 0.0 <= self.backward_mps <= -self.min_linear_mps:
            raise VelocityError(f"backward_mps must be in 0..-min_linear_mps "
                                f"({-self.min_linear_mps}), got {self.backward_mps}")
        if not self.turn_gain_per_s >= 0.0:
            raise VelocityError(f"turn_gain_per_s must be >= 0, got {self.turn_gain_per_s}")
        if not 0.0 <= self.turn_slowdown <= 1.0:
            raise VelocityError(f"turn_slowdown must be in 0..1, got {self.turn_slowdown}")

    @property
    def period_s(self) -> float:
        """One output period, ``1 / rate_hz``."""
        return 1.0 / self.rate_hz

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _clip(value: float, lo: float, hi: float) -> float:
    return min(hi, max(lo, value))


def target_velocity(direction: Direction, params: VelocityParams) -> tuple[float, float]:
    """(linear_x_mps, angular_z_radps) before smoothing; stale or stop -> (0.0, 0.0);
    REP 103: stereonav's negative angle is left -> angular_z > 0."""
    if direction.stale or direction.action == "stop":
        return 0.0, 0.0
    if direction.linear_mps is not None and direction.angular_radps is not None:
        # a planner's own velocity (Direction's optional fields), within the limits
        if not (math.isfinite(direction.linear_mps) and math.isfinite(direction.angular_radps)):
            return 0.0, 0.0
        return (_clip(direction.linear_mps, params.min_linear_mps, params.max_linear_mps) + 0.0,
                _clip(direction.angular_radps, -params.max_angular_radps,
                      params.max_angular_radps) + 0.0)
    if direction.action == "backward":
        return _clip(-params.backward_mps, params.min_linear_mps, 0.0), 0.0
    angle = float(direction.angle_deg)
    if not math.isfinite(angle):
        return 0.0, 0.0
    turn = min(1.0, abs(angle) / params.full_turn_deg)
    linear = params.forward_mps * (1.0 - params.turn_slowdown * turn)
    angular = -params.turn_gain_per_s * math.radians(angle)
    return (_clip(linear, params.min_linear_mps, params.max_linear_mps) + 0.0,
            _clip(angular, -params.max_angular_radps, params.max_angular_radps) + 0.0)


def _limited(current: float, target: float, accel: float, decel: float, dt: float) -> float:
    """One step of Nav2's ``applyConstraints`` (eta = 1): accelerate when the target has the
    same sign and a larger magnitude, decelerate otherwise (also when crossing zero)."""
    dv = target - current
    step = accel * dt if current * target >= 0.0 and abs(target) >= abs(current) else decel * dt
    return current + _clip(dv, -step, step)


class VelocitySmoother:
    """Acceleration-limited commands at a fixed rate toward the latest decision's target.

    Call :meth:`update` with every decision and :meth:`step` once per output period
    (``params.period_s``); ``now_s`` is any monotonic clock in seconds. Not thread-safe:
    the caller serialises (the drive service holds a lock).
    """

    def __init__(self, params: VelocityParams) -> None:
        self.params = params
        self._target = (0.0, 0.0)
        self._halt = True              # the target is a stop (stale, stop, or nothing yet)
        self._last_update_s: float | None = None
        self._valid_until_s: float | None = None
        self._command = (0.0, 0.0)
        self.last_direction: Direction | None = None

    def update(self, direction: Direction, now_s: float,
               valid_until_s: float | None = None) -> None:
        """Take ``direction`` as the latest decision (received at ``now_s``). With
        ``valid_until_s`` its target also ends then (:meth:`expired`), even before the
        timeout: the drive service passes the moment the direction grows too old by its
        capture stamp."""
        self._target = target_velocity(direction, self.params)
        self._halt = direction.stale or direction.action == "stop"
        self._last_update_s = now_s
        self._valid_until_s = valid_until_s
        self.last_direction = direction

    def timed_out(self, now_s: float) -> bool:
        """True when no decision arrived for ``timeout_s`` (or none ever did)."""
        return (self._last_update_s is None
                or now_s - self._last_update_s > self.params.timeout_s)

    def expired(self, now_s: float) -> bool:
        """True when the latest decision's ``valid_until_s`` has passed."""
        return self._valid_until_s is not None and now_s > self._valid_until_s

    @property
    def command(self) -> tuple[float, float]:
        """The last command :meth:`step` returned."""
        return self._command

    def held_to(self, linear: float, angular: float) -> None:
        """The base was sent ``(linear, angular)`` instead of the last :meth:`step`'s
        command (a safety monitor stopped it): the next step accelerates from there, so a
        stop released ramps up from zero instead of jumping to the speed it cut."""
        self._command = (float(linear), float(angular))

    def step(self, now_s: float) -> tuple[float, float]:
        """The command for the next output period (1/rate_hz): acceleration-limited
        toward the target, zero target when no update for timeout_s or past the
        decision's ``valid_until_s``."""
        p = self.params
        halt = self._halt or self.timed_out(now_s) or self.expired(now_s)
        target = (0.0, 0.0) if halt else self._target
        if halt and p.hard_stop:
            self._command = (0.0, 0.0)
            return self._command
        dt = p.period_s
        linear = _limited(self._command[0], target[0], p.max_accel_mps2, p.max_decel_mps2, dt)
        angular = _limited(self._command[1], target[1], p.max_accel_radps2,
                           p.max_decel_radps2, dt)
        self._command = (_clip(linear, p.min_linear_mps, p.max_linear_mps) + 0.0,
                         _clip(angular, -p.max_angular_radps, p.max_angular_radps) + 0.0)
        return self._command
