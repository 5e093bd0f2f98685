"""A deliberately plain re-implementation of docs/method.md section 3, for cross-checking.

Written from the METHOD text alone, with Python loops and floats, sharing nothing with
``stereonav.common.method.fuzzy`` (no import of it). Slow on purpose: clarity over speed.
"""

from __future__ import annotations


def input_large(t: float) -> float:
    """'Large' (traversable): 1 for T <= 20 %, falling linearly to 0 at T >= 80 %."""
    if t <= 20.0:
        return 1.0
    if t >= 80.0:
        return 0.0
    return (80.0 - t) / 60.0


def angle_left(x: float) -> float:
    """Trapezoid (-30, -30, -20, 0)."""
    if x <= -20.0:
        return 1.0 if x >= -30.0 else 0.0
    if x >= 0.0:
        return 0.0
    return (0.0 - x) / 20.0


def angle_forward(x: float) -> float:
    """Triangle (-12, 0, 12)."""
    if x <= -12.0 or x >= 12.0:
        return 0.0
    if x <= 0.0:
        return (x + 12.0) / 12.0
    return (12.0 - x) / 12.0


def angle_right(x: float) -> float:
    """Trapezoid (0, 20, 30, 30)."""
    if x >= 20.0:
        return 1.0 if x <= 30.0 else 0.0
    if x <= 0.0:
        return 0.0
    return x / 20.0


def backward_large(x: float) -> float:
    """Trapezoid (0.1, 1, 1, 1)."""
    if x <= 0.1:
        return 0.0
    if x >= 1.0:
        return 1.0
    return (x - 0.1) / 0.9


def centroid(points: list[float], mu: list[float], empty: float) -> float:
    """sum(x * mu) / sum(mu); ``empty`` when the aggregate is zero everywhere."""
    num = 0.0
    den = 0.0
    for x, m in zip(points, mu, strict=True):
        num += x * m
        den += m
    if den == 0.0:
        return empty
    return num / den


def reference_decide(t_l: float, t_c: float, t_r: float,
                     backward_threshold: float = 0.65,
                     deadband: float = 1.0) -> tuple[float, float, str]:
    """(angle_deg, backward, action) for one triple of percentages."""
    l_large, c_large, r_large = input_large(t_l), input_large(t_c), input_large(t_r)
    l_not, c_not, r_not = 1.0 - l_large, 1.0 - c_large, 1.0 - r_large

    w_left = min(l_large, c_not, r_not)       # rule 1
    w_forward = min(l_not, c_large, r_not)    # rule 2
    w_right = min(l_not, c_not, r_large)      # rule 3
    w_back = min(l_not, c_not, r_not)         # rule 4

    angles = [-30.0 + 60.0 * i / 100.0 for i in range(101)]
    angle_mu = []
    for x in angles:
        angle_mu.append(max(min(w_left, angle_left(x)),
                            min(w_forward, angle_forward(x)),
                            min(w_right, angle_right(x))))
    indicators = [i / 100.0 for i in range(101)]
    back_mu = [min(w_back, backward_large(x)) for x in indicators]

    angle = centroid(angles, angle_mu, 0.0)
    back = centroid(indicators, back_mu, 0.5)
    if back > backward_threshold:
        action = "backward"
    elif abs(angle) < deadband:
        action = "forward"
    elif angle < 0.0:
        action = "left"
    else:
        action = "right"
    return angle, back, action
