"""The drive service's logic without Zenoh: directions in, one CmdVel per output period.

:class:`DriveLoop` wraps the :class:`~stereonav.common.logic.velocity.VelocitySmoother`
and numbers the commands. A command is marked ``stale`` (with its ``reason``) when it is a
fail-safe zero: no direction yet, none for ``timeout_s``, a stale (fail-safe) decision from
decide, or the service exiting. An explicit ``stop`` decision gives zero, not stale.
"""

from __future__ import annotations

import threading

from stereonav.common.logic.velocity import VelocityParams, VelocitySmoother
from stereonav.common.wire.messages import CmdVel, Direction

EXIT_REASON = "drive service exiting"


class DriveLoop:
    """Thread-safe: :meth:`on_direction` from the subscriber callback, :meth:`tick` from
    the output loop. Clocks are passed in (``now_s`` monotonic seconds, ``wall_ns``)."""

    def __init__(self, robot: str, params: VelocityParams) -> None:
        self.robot = robot
        self.params = params
        self.smoother = VelocitySmoother(params)
        self.seq = 0
        self.zeros = 0
        self.last: CmdVel | None = None
        self._lock = threading.Lock()

    def on_direction(self, direction: Direction, now_s: float) -> None:
        with self._lock:
            self.smoother.update(direction, now_s)

    def _why_halt(self, now_s: float) -> str:
        last = self.smoother.last_direction
        if last is None:
            return "no direction yet"
        if self.smoother.timed_out(now_s):
            return f"no direction for {self.params.timeout_s:g} s"
        if last.stale:
            return f"decide: {last.reason or 'stale'}"
        return ""

    def tick(self, now_s: float, wall_ns: int) -> CmdVel:
        """The command for this output period."""
        with self._lock:
            linear, angular = self.smoother.step(now_s)
            why = self._why_halt(now_s)
            last = self.smoother.last_direction
            zero = linear == 0.0 and angular == 0.0
            if why and zero:
                stale, reason = True, why
            elif why:
                stale, reason = False, f"slowing down: {why}"
            elif last is not None and last.action == "stop":
                stale, reason = False, "stop decision"
            else:
                stale, reason = False, ""
            return self._emit(linear, angular, stale, reason, wall_ns)

    def final(self, wall_ns: int) -> CmdVel:
        """The last command, sent on exit: zero, stale."""
        with self._lock:
            return self._emit(0.0, 0.0, True, EXIT_REASON, wall_ns)

    def _emit(self, linear: float, angular: float, stale: bool, reason: str,
              wall_ns: int) -> CmdVel:
        cmd = CmdVel(robot=self.robot, seq=self.seq, stamp_ns=wall_ns, linear_x_mps=linear,
                     angular_z_radps=angular, stale=stale, reason=reason)
        self.seq += 1
        if linear == 0.0 and angular == 0.0:
            self.zeros += 1
        self.last = cmd
        return cmd
