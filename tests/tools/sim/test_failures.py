"""The kind of a failed run, read from constructed trajectories (20 s at 20 Hz)."""

from __future__ import annotations

import math

import pytest

from stereonav.tools.sim import failures

DT = 0.05
TICKS = 400


def _legs(*legs: tuple[float, float, float]) -> list[tuple[float, float]]:
    """A path from (0, 0): legs of (heading deg, speed m/s, seconds), then standing still
    to 20 s."""
    x, y = 0.0, 0.0
    path = [(x, y)]
    for heading, speed, seconds in legs:
        for _ in range(round(seconds / DT)):
            x += speed * DT * math.cos(math.radians(heading))
            y += speed * DT * math.sin(math.radians(heading))
            path.append((x, y))
    path += [(x, y)] * (TICKS + 1 - len(path))
    assert len(path) == TICKS + 1
    return path


def _kind(path: list[tuple[float, float]], *, collided: bool = False,
          monitor_stops: int = 0) -> str:
    t = failures.trace(path, DT)
    return failures.kind(collided=collided, net_m=t["net_m"], driven_m=t["driven_m"],
                         peak_net_m=t["peak_net_m"], still_s=t["still_s"],
                         monitor_stops=monitor_stops)


def test_the_trace_says_how_far_when_and_how_it_ended() -> None:
    # 4.05 m straight out in 13.5 s, then 1.1 m back in 3.67 s, then still
    path = _legs((0, 0.3, 13.5), (180, 0.3, 1.1 / 0.3))
    t = failures.trace(path, DT, end_yaw_deg=180.04)
    assert t["peak_net_m"] == pytest.approx(4.05, abs=1e-3)
    assert t["peak_t_s"] == pytest.approx(13.5)
    assert t["net_m"] == pytest.approx(2.95, abs=0.01)
    assert t["driven_m"] == pytest.approx(5.15, abs=0.01)
    # standing from 17.15 s, and within 5 cm of the end from 3 periods before
    assert t["still_s"] == pytest.approx(20.0 - 13.5 - 3.65 + 0.15)
    assert t["moved_last_m"] == 0.0
    assert t["end"] == [2.96, 0.0, 180.0]        # 73 periods back: 1.095 m
    assert t["duration_s"] == 20.0


def test_the_trace_names_what_was_nearest_at_the_end_and_at_the_closest_approach() -> None:
    # a post at (2, 0.4): passed at 0.15 m at t = 6.67 s; the run ends at x = 3.5, nearer
    # the wall at x = 3.8 (0.3 m minus nothing: the clearance callback gives gaps)
    def clearance(x: float, y: float) -> tuple[float, int | None]:
        post = math.hypot(x - 2.0, y - 0.4) - 0.25
        wall = 3.8 - x
        return (post, 0) if post < wall else (wall, None)

    t = failures.trace(_legs((0, 0.3, 3.5 / 0.3)), DT, clearance=clearance)
    assert t["closest"] == {"name": "obstacle 0", "clearance_m": 0.15, "t_s": 6.65}
    assert t["end_nearest"] == "a wall" and t["end_clearance_m"] == pytest.approx(0.3, abs=0.01)


@pytest.mark.parametrize(("what", "path", "extra", "expected"), [
    ("a contact, whatever else", _legs((0, 0.3, 5)), {"collided": True,
                                                       "monitor_stops": 300}, "touched"),
    ("stood 15 s, the monitor holding it", _legs((0, 0.3, 5)), {"monitor_stops": 300},
     "held by the monitor"),
    ("the monitor's stops under 2 s are not the story", _legs((0, 0.3, 5)),
     {"monitor_stops": 39}, "stood"),
    # the truth planner's U-turn at x 4.05 (doorway 538: 2.99 m net, 5.1 m driven)
    ("4.05 m out, 1.1 m back", _legs((0, 0.3, 13.5), (180, 0.3, 1.1 / 0.3)), {},
     "U-turn"),
    ("3 m out at 10 s, back to 2.1 m, standing there", _legs((0, 0.3, 10), (180, 0.3, 3)),
     {}, "U-turn"),
    ("2.4 m out and back: not far enough for a U-turn",
     _legs((0, 0.3, 8), (180, 0.3, 8), (90, 0.1, 4)), {}, "turned back / dithered"),
    ("out 1.5 m, then 15 s standing (the planner's own stop)", _legs((0, 0.3, 5)), {},
     "stood"),
    # dense 612: 4.77 m driven for 1.09 m net, still moving at the end
    ("up 2 m, back down past the start, moving", _legs((60, 0.3, 7), (240, 0.3, 6),
                                                       (0, 0.3, 7)), {},
     "turned back / dithered"),
    ("a 2.1 m crawl, moving to the end", _legs((0, 0.105, 20)), {}, "crawled"),
    ("1.9 m round a corner at 0.1 m/s", _legs((0, 0.1, 10), (90, 0.1, 9)), {}, "crawled"),
    # random 629: 2.51 m net, 3.44 m driven, in a gap when the time ran out
    ("round an obstacle, moving at the end", _legs((45, 0.172, 8), (-20, 0.172, 12)), {},
     "out of time on a detour"),
    ("1.8 m out on a 3 m way, moving", _legs((0, 0.15, 6), (110, 0.15, 8), (0, 0.15, 6)),
     {}, "fell short"),
    # random 605: 2.68 m out, turning in front of a wall for the last 2 s (5 cm moved)
    ("2.7 m out, then turning in place for 4 s", _legs((-30, 0.178, 16)), {},
     "out of time on a detour"),
])
def test_each_kind_by_the_first_rule_that_holds(what: str, path: list[tuple[float, float]],
                                                extra: dict, expected: str) -> None:  # type: ignore[type-arg]
    assert _kind(path, **extra) == expected, what


def test_every_kind_is_listed_with_its_meaning_in_rule_order() -> None:
    assert list(failures.KINDS) == ["touched", "held by the monitor", "U-turn", "stood",
                                    "turned back / dithered", "crawled",
                                    "out of time on a detour", "fell short"]


def test_a_run_of_the_json_gets_its_kind_from_its_trace_or_none_without_one() -> None:
    path = _legs((0, 0.3, 13.5), (180, 0.3, 1.1 / 0.3))
    run = {"collided": False, "displacement_m": 2.95, "distance_m": 5.15,
           "monitor_stops": 0, "trace": failures.trace(path, DT)}
    assert failures.kind_of_run(run) == "U-turn"
    assert failures.kind_of_run({**run, "monitor_stops": 120}) == "held by the monitor"
    del run["trace"]
    assert failures.kind_of_run(run) is None


def test_a_trace_needs_a_start_and_a_positive_period() -> None:
    with pytest.raises(ValueError, match="start"):
        failures.trace([], DT)
    with pytest.raises(ValueError, match="dt_s"):
        failures.trace([(0.0, 0.0)], 0.0)
    assert failures.trace([(1.0, 2.0)], DT)["net_m"] == 0.0
