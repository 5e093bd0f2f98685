"""What kind of failure a benchmark run is, from its trajectory: the first reading of a
failed run, before its top-down plot is looked at.

:func:`trace` condenses a run's path (one position per output period) into the numbers a
reader asks for first: how far it got and when, whether it came back, whether it was
still moving at the end or had stood still, where it ended and what was nearest.
:func:`kind` names the failure by the first of these rules that holds (``KINDS``, in
order; thresholds below):

1. ``touched``: the run collided.
2. ``held by the monitor``: the monitor stopped the robot for at least ``HELD_STOPS``
   output periods (2 s at 20 Hz): the monitor's part in the miss is large enough to read.
3. ``U-turn``: the robot was at least ``UTURN_PEAK_M`` from the start, and ended at least
   ``UTURN_DROP_M`` nearer to it than that: it got far and came back.
4. ``stood``: for the last ``STOOD_S`` it stayed within ``STILL_M`` of where it ended
   (turning in place or still) without the monitor holding it: the planner's own stop.
5. ``turned back / dithered``: it drove at least ``BACK_EXTRA_M`` more than its net
   displacement and at least ``BACK_RATIO`` times it: the way chosen was given up.
6. ``crawled``: it drove less than ``CRAWL_DRIVEN_M`` in the whole run (0.14 m/s over
   20 s, half the speed limit): slowness is the story, whatever the way.
7. ``out of time on a detour``: at least ``DETOUR_NET_M`` out and still under way at the
   end (moving or turning: it did not stand, rule 4): 20 s too short for its way.
8. ``fell short``: none of the above (moving, not far enough, no pattern).

The rules are deliberately coarse: a kind says which plot to read for what; the reading
(docs/planner.md section 4) still looks at the plot.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

#: the kinds, in the order their rules are tried, with what each means
KINDS: dict[str, str] = {
    "touched": "collided",
    "held by the monitor": "the monitor stopped the robot for 2 s or more",
    "U-turn": "got 2.5 m or more out, then came back 0.5 m or more",
    "stood": "stood (still or turning in place) for the last 5 s, not held by the monitor",
    "turned back / dithered": "drove 1.5 m and 1.5 times more than its net displacement",
    "crawled": "drove under 2.8 m in the run",
    "out of time on a detour": "2 m or more out, still moving or turning at the end",
    "fell short": "none of the above",
}
HELD_STOPS = 40
UTURN_PEAK_M = 2.5
UTURN_DROP_M = 0.5
STOOD_S = 5.0
STILL_M = 0.05
BACK_EXTRA_M = 1.5
BACK_RATIO = 1.5
#: the trace's "moved in the last" window (for the reader; no rule uses it)
MOVING_S = 2.0
DETOUR_NET_M = 2.0
CRAWL_DRIVEN_M = 2.8


def plot_name(config: str, world_set: str, seed: int, tag: str = "") -> str:
    """The file name of a failed run's picture in sim-bench's ``--plots DIR``
    (``tag``: ``-exact``, ``-odomF``, ``-untextured`` as the run's settings)."""
    return f"{config}-{world_set}-{seed}{tag}.png"


def trace(path: Sequence[tuple[float, float]], dt_s: float, *,
          clearance: Callable[[float, float], tuple[float, int | None]] | None = None,
          end_yaw_deg: float | None = None) -> dict[str, Any]:
    """The numbers of a path of positions, ``path[k]`` at ``k * dt_s`` (``path[0]`` the
    start). ``clearance(x, y)``: the gap to the nearest wall or obstacle and which (an
    index, None for a wall), as ``World.clearance`` for the robot's radius; given, the
    trace says what was nearest at the end and at the closest approach."""
    if not path:
        raise ValueError("a trace needs at least the start position")
    if not dt_s > 0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    x0, y0 = path[0]
    nets = [math.hypot(x - x0, y - y0) for x, y in path]
    steps = [math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(path)]
    peak = max(range(len(nets)), key=nets.__getitem__)
    window = min(len(steps), round(MOVING_S / dt_s))
    xe, ye = path[-1]
    still = 0
    for x, y in reversed(path[:-1]):
        if math.hypot(x - xe, y - ye) > STILL_M:
            break
        still += 1
    out: dict[str, Any] = {
        "net_m": round(nets[-1], 3), "driven_m": round(sum(steps), 3),
        "peak_net_m": round(nets[peak], 3), "peak_t_s": round(peak * dt_s, 2),
        "moved_last_m": round(sum(steps[len(steps) - window:]), 3),
        "still_s": round(still * dt_s, 2), "duration_s": round((len(path) - 1) * dt_s, 2),
        "end": [round(xe, 2), round(ye, 2)]
        + ([] if end_yaw_deg is None else [round(end_yaw_deg, 1)])}
    if clearance is not None:
        gap, what = clearance(xe, ye)
        out["end_nearest"] = _name(what)
        out["end_clearance_m"] = round(gap, 3)
        best = min(range(len(path)), key=lambda k: clearance(*path[k])[0])
        gap, what = clearance(*path[best])
        out["closest"] = {"name": _name(what), "clearance_m": round(gap, 3),
                          "t_s": round(best * dt_s, 2)}
    return out


def _name(what: int | None) -> str:
    return "a wall" if what is None else f"obstacle {what}"


def kind(*, collided: bool, net_m: float, driven_m: float, peak_net_m: float,
         still_s: float, monitor_stops: int = 0) -> str:
    """The failure's kind (a key of ``KINDS``) by the module's rules, in their order."""
    if collided:
        return "touched"
    if monitor_stops >= HELD_STOPS:
        return "held by the monitor"
    if peak_net_m >= UTURN_PEAK_M and net_m <= peak_net_m - UTURN_DROP_M:
        return "U-turn"
    if still_s >= STOOD_S:
        return "stood"
    if driven_m >= net_m + BACK_EXTRA_M and driven_m >= BACK_RATIO * net_m:
        return "turned back / dithered"
    if driven_m < CRAWL_DRIVEN_M:
        return "crawled"
    if net_m >= DETOUR_NET_M:
        return "out of time on a detour"
    return "fell short"


def kind_of_run(run: dict[str, Any]) -> str | None:
    """The kind of one run of sim-bench's JSON (its summary and ``trace``); None for a run
    without a trace (written by an older sim-bench)."""
    t = run.get("trace")
    if not isinstance(t, dict):
        return None
    return kind(collided=bool(run["collided"]), net_m=t["net_m"],
                driven_m=float(run["distance_m"] if "distance_m" in run else t["driven_m"]),
                peak_net_m=t["peak_net_m"], still_s=t["still_s"],
                monitor_stops=int(run.get("monitor_stops", 0)))
