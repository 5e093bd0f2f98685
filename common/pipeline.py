"""The services' logic without Zenoh: one pair -> disparity, one disparity -> direction,
freshest-frame mailboxes and the fail-safe state machine (pacing: common/pacing.py).

``services/`` wraps these in thin Zenoh shells; everything here is testable in-process.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any, Generic, TypeVar

import numpy as np

from common import fuzzy, messages, stereo, traversability
from common.messages import Camera, Direction, Disparity, MessageError, Pair

log = logging.getLogger(__name__)

T = TypeVar("T")

#: how often the fail-safe repeats ``stop`` for a stale robot (20 a second)
STOP_PERIOD_S = 0.05
DEFAULT_STALE_MS = 500.0


class PipelineError(ValueError):
    """Unusable service parameters (bad flag values); the message says what to change."""


# --------------------------------------------------------------------------- disparity

DEFAULT_STEREO = stereo.StereoParams()


def check_key_robot(kind: str, msg_robot: str, key_robot: str) -> None:
    """A message must name the robot whose key it came on (else ``bad_field``)."""
    if msg_robot != key_robot:
        raise MessageError("bad_field", f"{kind} of robot {msg_robot!r} published on robot "
                                        f"{key_robot!r}'s key")


def process_pair(pair: Pair, params: stereo.StereoParams = DEFAULT_STEREO, *,
                 max_size: tuple[int, int] = (messages.MAX_WIDTH, messages.MAX_HEIGHT),
                 ) -> Disparity:
    """Disparity message of one pair (same robot, seq, stamp_ns and camera).

    ``timings_ms`` holds ``decode`` (payload images -> arrays), ``stereo`` (the disparity
    computation) and ``total``. Raises :class:`MessageError` when the pair's images cannot
    be used (sizes, encoding, too large, too small for the parameters: ``bad_field``).
    """
    t0 = time.perf_counter()
    left, right = messages.pair_images(pair, max_size=max_size)
    t1 = time.perf_counter()
    try:
        disp = stereo.compute_disparity(left, right, params)
    except ValueError as exc:  # e.g. an image narrower than max_disparity
        raise MessageError("bad_field", f"pair unusable for stereo: {exc}") from None
    t2 = time.perf_counter()
    timings = {"decode": (t1 - t0) * 1e3, "stereo": (t2 - t1) * 1e3, "total": (t2 - t0) * 1e3}
    return messages.disparity_from_array(
        disp, robot=pair.robot, seq=pair.seq, stamp_ns=pair.stamp_ns,
        max_disparity=params.max_disparity, timings_ms=timings, camera=pair.camera)


# --------------------------------------------------------------------------- decide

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
    backward_threshold: float = 0.65
    focal_px: float | None = None
    baseline_m: float | None = None

    def __post_init__(self) -> None:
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

        return replace(fuzzy.DEFAULT_SYSTEM, backward_threshold=self.backward_threshold)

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
    arr = messages.disparity_array(disp)
    threshold = threshold_for(disp, params)
    try:
        t = traversability.traversability(arr, disp.max_disparity, threshold, params.border)
    except ValueError as exc:
        raise MessageError("bad_field", f"disparity map unusable: {exc}") from None
    decision = fuzzy.decide(t.left_pct, t.center_pct, t.right_pct,
                            system if system is not None else params.system())
    now = time.time_ns() if now_ns is None else now_ns
    return Direction(robot=disp.robot, seq=disp.seq, stamp_ns=disp.stamp_ns,
                     angle_deg=decision.angle_deg, backward=decision.backward,
                     action=decision.action, left_pct=t.left_pct, center_pct=t.center_pct,
                     right_pct=t.right_pct, latency_ms=(now - disp.stamp_ns) / 1e6)


def stop_direction(robot: str, reason: str, *, seq: int = 0, stamp_ns: int | None = None,
                   now_ns: int | None = None) -> Direction:
    """The fail-safe ``stop`` (``stale``), carrying the last seq/stamp seen for the robot
    (0 and now when none was seen); ``latency_ms`` is the age of that last input."""
    now = time.time_ns() if now_ns is None else now_ns
    stamp = now if stamp_ns is None else stamp_ns
    return Direction(robot=robot, seq=seq, stamp_ns=stamp, angle_deg=0.0, backward=0.0,
                     action="stop", left_pct=0.0, center_pct=0.0, right_pct=0.0,
                     latency_ms=max(0.0, (now - stamp) / 1e6), stale=True, reason=reason)


# --------------------------------------------------------------------------- freshest frame

class LatestSlots(Generic[T]):
    """Freshest-item mailboxes, one per key (robot): ``put`` overwrites, never queues.

    ``take`` hands out the pending item that has waited longest (fair across robots).
    Thread-safe: producers are Zenoh callback threads, the consumer is the service loop.
    """

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._items: dict[str, tuple[int, T]] = {}
        self._order = 0
        self._closed = False
        self._woken = False

    def put(self, key: str, item: T) -> bool:
        """Store ``item`` for ``key``; True when it overwrote one never taken (a drop)."""
        with self._cond:
            dropped = key in self._items
            self._order += 1
            # an overwritten item keeps its place in line (its robot has waited that long)
            order = self._items[key][0] if dropped else self._order
            self._items[key] = (order, item)
            self._cond.notify()
            return dropped

    def take(self, timeout: float | None = None) -> tuple[str, T] | None:
        """The longest-waiting pending (key, item), or None after ``timeout`` / ``close``."""
        deadline = None if timeout is None else time.monotonic() + timeout
        with self._cond:
            while not self._items and not self._closed and not self._woken:
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return None
                self._cond.wait(remaining)
            self._woken = False
            if not self._items:
                return None
            key = min(self._items, key=lambda k: self._items[k][0])
            return key, self._items.pop(key)[1]

    def wake(self) -> None:
        """Make a waiting (or the next) ``take`` return at once, with None if nothing waits."""
        with self._cond:
            self._woken = True
            self._cond.notify_all()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)


# --------------------------------------------------------------------------- fail-safe

@dataclass
class _RobotState:
    last_input: float            # monotonic time of the last disparity (or of start)
    ever_input: bool
    seq: int = 0
    stamp_ns: int | None = None
    lost_reason: str = ""        # non-empty: its disparity service's token went away
    lost_wall_ns: int = 0        # when it went away (wall clock, as receive times)
    last_stop: float = -math.inf


class FailSafe:
    """Per-robot stale detection for the decide service.

    A robot is *stale* when no disparity arrived for ``stale_ms``, or when the liveliness
    token of the disparity service serving it disappeared (``lost``). While stale,
    :meth:`due` returns it every ``period_s`` (the caller publishes ``stop``). Input
    (:meth:`seen`) or the token coming back (:meth:`regained`) ends it.

    Robots are tracked once seen; ``watch(robot)`` tracks one from the start (a service
    with a fixed robot id says stop when nothing has ever arrived).
    """

    def __init__(self, stale_ms: float = DEFAULT_STALE_MS, period_s: float = STOP_PERIOD_S,
                 clock: Callable[[], float] = time.monotonic,
                 wall: Callable[[], int] = time.time_ns) -> None:
        if not stale_ms > 0:
            raise PipelineError(f"--stale-ms must be > 0, got {stale_ms}")
        self.stale_s = stale_ms / 1e3
        self.period_s = period_s
        self._clock = clock
        self._wall = wall
        self._robots: dict[str, _RobotState] = {}
        self._lock = threading.Lock()

    def watch(self, robot: str) -> None:
        with self._lock:
            self._robots.setdefault(robot, _RobotState(self._clock(), False))

    def seen(self, robot: str, seq: int = 0, stamp_ns: int | None = None,
             received_ns: int | None = None) -> bool:
        """A disparity for ``robot`` arrived. True when this ended a stale period.

        A map received (``received_ns``, wall clock) before its service's token went away
        does not end a liveliness loss: only input that arrived after the loss does.
        """
        now = self._clock()
        with self._lock:
            state = self._robots.get(robot)
            if state is None:
                self._robots[robot] = _RobotState(now, True, seq, stamp_ns)
                return False
            was_stale = self._stale(state, now)
            state.last_input, state.ever_input = now, True
            state.seq, state.stamp_ns = seq, stamp_ns
            if (state.lost_reason and received_ns is not None
                    and received_ns <= state.lost_wall_ns):
                return False
            state.lost_reason = ""
            state.last_stop = -math.inf
            return was_stale

    def lost(self, robots: Iterable[str] | None, reason: str) -> list[str]:
        """The disparity service of ``robots`` (None = every tracked robot) went away.
        Returns the robots affected; they are due a stop at once."""
        with self._lock:
            names = list(self._robots) if robots is None else [r for r in robots
                                                               if r in self._robots]
            wall = self._wall()
            for name in names:
                self._robots[name].lost_reason = reason
                self._robots[name].lost_wall_ns = wall
                self._robots[name].last_stop = -math.inf
            return names

    def regained(self, robots: Iterable[str] | None) -> None:
        with self._lock:
            names = list(self._robots) if robots is None else list(robots)
            for name in names:
                state = self._robots.get(name)
                if state is not None:
                    # still stale by the timer until a disparity actually arrives
                    state.lost_reason = ""

    def _stale(self, state: _RobotState, now: float) -> bool:
        return bool(state.lost_reason) or now - state.last_input > self.stale_s

    def is_stale(self, robot: str) -> bool:
        with self._lock:
            state = self._robots.get(robot)
            return state is not None and self._stale(state, self._clock())

    def stale_robots(self) -> list[str]:
        now = self._clock()
        with self._lock:
            return sorted(r for r, s in self._robots.items() if self._stale(s, now))

    def robots(self) -> list[str]:
        with self._lock:
            return sorted(self._robots)

    def due(self) -> list[tuple[str, str, int, int | None]]:
        """Stale robots due a ``stop`` now: (robot, reason, last seq, last stamp_ns)."""
        now = self._clock()
        out = []
        with self._lock:
            for robot, state in self._robots.items():
                if not self._stale(state, now) or now - state.last_stop < self.period_s:
                    continue
                # keep a steady rhythm; resync when far behind (a long pause)
                state.last_stop = (state.last_stop + self.period_s
                                   if now - state.last_stop < 2 * self.period_s else now)
                if state.lost_reason:
                    reason = state.lost_reason
                else:
                    age_ms = (now - state.last_input) * 1e3
                    what = "no disparity" if state.ever_input else "no disparity yet"
                    reason = f"{what} for {age_ms:.0f} ms"
                out.append((robot, reason, state.seq, state.stamp_ns))
        return out

    def next_due_in(self) -> float:
        """Seconds until the earliest robot may become due (for the service's wait)."""
        now = self._clock()
        best = math.inf
        with self._lock:
            for state in self._robots.values():
                if self._stale(state, now):
                    wait = state.last_stop + self.period_s - now
                else:
                    wait = state.last_input + self.stale_s - now + 1e-3
                best = min(best, wait)
        return self.period_s if best == math.inf else max(0.0, best)


# --------------------------------------------------------------------------- flags

def parse_size(text: str) -> tuple[int, int]:
    """``"640x480"`` -> ``(640, 480)``; PipelineError for anything else."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise PipelineError(f"size must be WIDTHxHEIGHT, e.g. 640x480, got {text!r}") from None
    if w < 1 or h < 1:
        raise PipelineError(f"size must be positive, got {text!r}")
    return w, h


class RateLimitedLog:
    """At most one log line per reason and ``period_s``; the next one says how many were
    held back (a flood of bad payloads must not flood the log)."""

    def __init__(self, logger: logging.Logger, period_s: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._log, self._period, self._clock = logger, period_s, clock
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}
        self._lock = threading.Lock()

    def warning(self, reason: str, msg: str, *args: Any) -> bool:
        now = self._clock()
        with self._lock:
            if now - self._last.get(reason, -math.inf) < self._period:
                self._held[reason] = self._held.get(reason, 0) + 1
                return False
            self._last[reason] = now
            held = self._held.pop(reason, 0)
        if held:
            msg += f" ({held} more like it not logged)"
        self._log.warning(msg, *args)
        return True


# --------------------------------------------------------------------------- statistics

def percentiles(values: Iterable[float], qs: Iterable[float] = (50, 99)) -> dict[str, float]:
    """``{"p50": ..., "p99": ..., "max": ...}`` of ``values`` (NaN when empty)."""
    arr = np.asarray(list(values), dtype=np.float64)
    out: dict[str, float] = {}
    for q in qs:
        out[f"p{q:g}"] = float(np.percentile(arr, q)) if arr.size else math.nan
    out["max"] = float(arr.max()) if arr.size else math.nan
    return out


class RecentTimes:
    """The last ``n`` durations (ms) of a stage, for the status queryable's percentiles."""

    def __init__(self, n: int = 256) -> None:
        self._values: deque[float] = deque(maxlen=n)
        self._lock = threading.Lock()

    def add(self, ms: float) -> None:
        with self._lock:
            self._values.append(float(ms))

    def summary(self) -> dict[str, float]:
        with self._lock:
            values = list(self._values)
        out = percentiles(values)
        out["last"] = values[-1] if values else math.nan
        out["n"] = len(values)
        return {k: (None if isinstance(v, float) and math.isnan(v) else v)  # type: ignore[misc]
                for k, v in out.items()}
