"""stereonav: obstacle avoidance for mobile robots from one stereo camera.

The method (docs/method.md) in a few names::

    from stereonav.common import compute_disparity, decide_from_map

    disp = compute_disparity(left, right)            # uint8, 0..63 by default
    windows, decision = decide_from_map(disp, 64)    # shares of near pixels, fuzzy decision
    decision.action, decision.angle_deg, decision.backward

The library is in areas, each a subpackage with one purpose: ``method`` (the paper),
``wire`` (keys and messages, see :mod:`stereonav.common.wire`), ``bus`` (the only area that
imports Zenoh), ``logic`` (what the services do, without Zenoh), ``media`` (sources,
recordings, rendering), ``datasets`` (synthetic scenes, the sample, evaluation), ``ros2``
(ROS 2 messages and rmw_zenoh names) and ``sim`` (the closed-loop simulator). Importing
this face loads numpy and OpenCV, not Zenoh, and compiles nothing.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from stereonav.common.errors import StereonavError, UsageError
    from stereonav.common.method.decision import decide_from_map
    from stereonav.common.method.fuzzy import (
        DEFAULT_SYSTEM,
        Decision,
        FuzzySystem,
        Rule,
        Trapezoid,
        decide,
        decide_batch,
    )
    from stereonav.common.method.stereo import StereoParams, compute_disparity, enhance, warm_up
    from stereonav.common.method.traversability import Traversability, traversability

#: name -> module that defines it; resolved on first use, so that importing any part of
#: the library (``stereonav.common.bus``, say) does not load numpy and OpenCV with the face
_FACE = {
    "StereonavError": "errors", "UsageError": "errors",
    "decide_from_map": "method.decision",
    "DEFAULT_SYSTEM": "method.fuzzy", "Decision": "method.fuzzy", "FuzzySystem": "method.fuzzy",
    "Rule": "method.fuzzy", "Trapezoid": "method.fuzzy", "decide": "method.fuzzy",
    "decide_batch": "method.fuzzy",
    "StereoParams": "method.stereo", "compute_disparity": "method.stereo",
    "enhance": "method.stereo", "warm_up": "method.stereo",
    "Traversability": "method.traversability", "traversability": "method.traversability",
}

__all__ = [
    "DEFAULT_SYSTEM",
    "Decision",
    "FuzzySystem",
    "Rule",
    "StereoParams",
    "StereonavError",
    "Trapezoid",
    "Traversability",
    "UsageError",
    "compute_disparity",
    "decide",
    "decide_batch",
    "decide_from_map",
    "enhance",
    "traversability",
    "warm_up",
]


def __getattr__(name: str) -> Any:
    module = _FACE.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
