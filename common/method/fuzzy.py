"""The fuzzy decision of stereonav: traversability of three windows in, a direction out.

A Mamdani fuzzy inference system (docs/method.md section 3).

Inputs: ``T_L``, ``T_C``, ``T_R``, the percentage of "near" pixels in the left, centre and
right window of the disparity map (0..100; smaller = more traversable). All three have one
term, **Large** (= traversable): 1 for T <= 20 %, falling linearly to 0 at T >= 80 %
(``Trapezoid(0, 0, 20, 80)``); "not Large" is ``1 - Large``.

Outputs, each sampled at 101 evenly spaced points over its range:

- **angle**, -30..+30 degrees (0 = straight ahead, negative = left, positive = right):
  Left = trapezoid (-30, -30, -20, 0), Forward = triangle (-12, 0, 12),
  Right = trapezoid (0, 20, 30, 30);
- **backward** ("move backwards" indicator), 0..1: Large = trapezoid (0.1, 1, 1, 1).

Rules:

1. IF T_L is Large AND T_C is not Large AND T_R is not Large THEN angle is Left
2. IF T_L is not Large AND T_C is Large AND T_R is not Large THEN angle is Forward
3. IF T_L is not Large AND T_C is not Large AND T_R is Large THEN angle is Right
4. IF T_L is not Large AND T_C is not Large AND T_R is not Large THEN backward is Large

Inference: AND = min; each rule clips its output term at its firing strength (min);
aggregation over rules = max; defuzzification = discrete centroid over the samples,
``sum(x_i * mu(x_i)) / sum(mu(x_i))``. An output no rule fires for (all-zero aggregate)
is the middle of its range: angle 0, backward 0.5 -- so a scene open everywhere gives
exactly 0 degrees and 0.5.

Action: ``"backward"`` when the indicator exceeds 0.65; otherwise ``"forward"`` when
``|angle| < 1`` degree, else ``"left"`` (angle < 0) or ``"right"`` (angle > 0).

Everything above is data in one frozen :class:`FuzzySystem` (:data:`DEFAULT_SYSTEM`);
change it with :func:`dataclasses.replace`, e.g.
``replace(DEFAULT_SYSTEM, backward_threshold=0.7)`` or
``DEFAULT_SYSTEM.with_term("angle", "forward", Trapezoid(-15, 0, 0, 15))``.
The sampled output curves are computed once, when the system is built.
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from stereonav.common.method.errors import FuzzyError as FuzzyError

log = logging.getLogger(__name__)

#: action names; ``decide_batch`` returns indices into this tuple (``ACTIONS[code]``).
ACTIONS: tuple[str, ...] = ("forward", "left", "right", "backward")
FORWARD, LEFT, RIGHT, BACKWARD = 0, 1, 2, 3

#: the two outputs of the system, in the order of ``decide_batch``'s results.
OUTPUTS: tuple[str, ...] = ("angle", "backward")
#: the three inputs, in argument order.
INPUTS: tuple[str, ...] = ("left", "center", "right")
#: what a rule may require of an input.
CONDITIONS: tuple[str, ...] = ("large", "not large", "any")


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@dataclass(frozen=True)
class Trapezoid:
    """Trapezoidal membership function: 0 up to ``a``, rising to 1 at ``b``, 1 on [b, c],
    falling to 0 at ``d``. ``a == b`` (or ``c == d``) makes a vertical side: 1 from ``b``
    on (up to ``c``). A triangle is ``Trapezoid(a, b, b, d)`` (see :meth:`triangle`).
    Same convention as MATLAB's ``trapmf``."""

    a: float
    b: float
    c: float
    d: float

    def __post_init__(self) -> None:
        values = (self.a, self.b, self.c, self.d)
        if not all(_is_real(v) and math.isfinite(v) for v in values):
            raise FuzzyError(f"Trapezoid corners must be finite numbers, got {values}")
        for name, v in zip("abcd", values, strict=True):
            object.__setattr__(self, name, float(v))
        if not self.a <= self.b <= self.c <= self.d:
            raise FuzzyError(f"Trapezoid corners must satisfy a <= b <= c <= d, got {values}")

    @classmethod
    def triangle(cls, a: float, peak: float, d: float) -> Trapezoid:
        return cls(a, peak, peak, d)

    def __call__(self, x: Any) -> np.ndarray:
        """Membership of ``x`` (scalar or array), as a float64 array of the same shape."""
        x = np.asarray(x, dtype=np.float64)
        a, b, c, d = self.a, self.b, self.c, self.d
        rise = np.where(x >= b, 1.0, (x - a) / (b - a) if b > a else 0.0)
        fall = np.where(x <= c, 1.0, (d - x) / (d - c) if d > c else 0.0)
        mu = np.minimum(rise, fall)
        mu = np.where((x < a) | (x > d), 0.0, mu)
        return np.clip(mu, 0.0, 1.0)


@dataclass(frozen=True)
class Rule:
    """IF left is <left> AND center is <center> AND right is <right> THEN <output> is <term>.

    Conditions are ``"large"``, ``"not large"`` or ``"any"`` (input not used); ``output``
    is ``"angle"`` or ``"backward"``; ``term`` names one of that output's terms.
    """

    left: str
    center: str
    right: str
    output: str
    term: str

    def __post_init__(self) -> None:
        for name in INPUTS:
            cond = getattr(self, name)
            if cond not in CONDITIONS:
                raise FuzzyError(f"rule condition on {name} must be one of {CONDITIONS}, "
                                 f"got {cond!r}")
        if self.output not in OUTPUTS:
            raise FuzzyError(f"rule output must be one of {OUTPUTS}, got {self.output!r}")

    def __str__(self) -> str:
        parts = [f"T_{n[0].upper()} is {getattr(self, n)}" for n in INPUTS
                 if getattr(self, n) != "any"]
        return f"IF {' AND '.join(parts) or 'TRUE'} THEN {self.output} is {self.term}"


DEFAULT_RULES: tuple[Rule, ...] = (
    Rule("large", "not large", "not large", "angle", "left"),
    Rule("not large", "large", "not large", "angle", "forward"),
    Rule("not large", "not large", "large", "angle", "right"),
    Rule("not large", "not large", "not large", "backward", "large"),
)

Terms = tuple[tuple[str, Trapezoid], ...]


def _as_terms(value: Mapping[str, Trapezoid] | Iterable[tuple[str, Trapezoid]], what: str
              ) -> Terms:
    items = tuple(value.items()) if isinstance(value, Mapping) else tuple(value)
    out = []
    for item in items:
        if (not isinstance(item, tuple | list) or len(item) != 2
                or not isinstance(item[0], str) or not isinstance(item[1], Trapezoid)):
            raise FuzzyError(f"{what} must map term names to Trapezoid, got {item!r}")
        out.append((item[0], item[1]))
    names = [n for n, _ in out]
    if not names:
        raise FuzzyError(f"{what} needs at least one term")
    if len(set(names)) != len(names):
        raise FuzzyError(f"{what} has duplicate term names: {names}")
    return tuple(out)


@dataclass(frozen=True)
class _Compiled:
    """Precomputed arrays of a system (sample points, sampled term curves, rule indices)."""

    xs: tuple[np.ndarray, np.ndarray]          # samples of angle, backward
    curves: tuple[np.ndarray, np.ndarray]      # (n_terms, samples) per output
    mids: tuple[float, float]
    # per rule: (conditions per input as 0 any / 1 large / 2 not large, output idx, term idx)
    rules: tuple[tuple[tuple[int, int, int], int, int], ...]


@dataclass(frozen=True)
class FuzzySystem:
    """The whole fuzzy decision as data. Defaults are docs/method.md section 3.

    ``large``: the input term "Large" (traversable), the same for T_L, T_C, T_R (in %).
    ``angle_terms`` / ``backward_terms``: output terms by name (a dict is accepted and
    stored as a tuple of ``(name, Trapezoid)`` pairs). ``angle_range`` /
    ``backward_range``: output ranges, each sampled at ``samples`` evenly spaced points
    for the discrete centroid. ``backward_threshold``: the indicator above which the
    action is "backward". ``forward_deadband_deg``: ``|angle|`` below which the action is
    "forward".
    """

    large: Trapezoid = Trapezoid(0.0, 0.0, 20.0, 80.0)
    angle_range: tuple[float, float] = (-30.0, 30.0)
    angle_terms: Terms = (
        ("left", Trapezoid(-30.0, -30.0, -20.0, 0.0)),
        ("forward", Trapezoid.triangle(-12.0, 0.0, 12.0)),
        ("right", Trapezoid(0.0, 20.0, 30.0, 30.0)),
    )
    backward_range: tuple[float, float] = (0.0, 1.0)
    backward_terms: Terms = (("large", Trapezoid(0.1, 1.0, 1.0, 1.0)),)
    rules: tuple[Rule, ...] = DEFAULT_RULES
    samples: int = 101
    backward_threshold: float = 0.65
    forward_deadband_deg: float = 1.0
    _compiled: _Compiled = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.large, Trapezoid):
            raise FuzzyError(f"large must be a Trapezoid, got {self.large!r}")
        set_(self, "angle_terms", _as_terms(self.angle_terms, "angle_terms"))
        set_(self, "backward_terms", _as_terms(self.backward_terms, "backward_terms"))
        set_(self, "rules", tuple(self.rules))
        ranges = []
        for name in ("angle_range", "backward_range"):
            try:
                lo_hi = tuple(float(v) for v in getattr(self, name))
            except (TypeError, ValueError):
                lo_hi = ()
            if len(lo_hi) != 2 or not all(map(math.isfinite, lo_hi)) or lo_hi[0] >= lo_hi[1]:
                raise FuzzyError(f"{name} must be (low, high) with low < high, "
                                 f"got {getattr(self, name)!r}")
            set_(self, name, lo_hi)
            ranges.append(lo_hi)
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) \
                or self.samples < 2:
            raise FuzzyError(f"samples must be an integer >= 2, got {self.samples!r}")
        lo, hi = ranges[1]
        if not (_is_real(self.backward_threshold) and lo <= self.backward_threshold <= hi):
            raise FuzzyError(f"backward_threshold must be a number in {lo:g}..{hi:g} "
                             f"(backward_range), got {self.backward_threshold!r}")
        if not (_is_real(self.forward_deadband_deg) and self.forward_deadband_deg >= 0):
            raise FuzzyError(f"forward_deadband_deg must be a number >= 0, "
                             f"got {self.forward_deadband_deg!r}")
        if not self.rules:
            raise FuzzyError("the system needs at least one rule")

        terms = (self.angle_terms, self.backward_terms)
        xs = tuple(np.linspace(lo, hi, self.samples) for lo, hi in ranges)
        curves = tuple(np.stack([mf(x) for _, mf in t]) for t, x in zip(terms, xs, strict=True))
        for c in curves:
            c.setflags(write=False)
        for x in xs:
            x.setflags(write=False)
        code = {"any": 0, "large": 1, "not large": 2}
        compiled_rules = []
        for rule in self.rules:
            if not isinstance(rule, Rule):
                raise FuzzyError(f"rules must be Rule objects, got {rule!r}")
            out = OUTPUTS.index(rule.output)
            names = [n for n, _ in terms[out]]
            if rule.term not in names:
                raise FuzzyError(f"rule {rule} names term {rule.term!r}, but {rule.output} "
                                 f"has only {names}")
            idx = [code[getattr(rule, n)] for n in INPUTS]
            conds = (idx[0], idx[1], idx[2])
            compiled_rules.append((conds, out, names.index(rule.term)))
        mids = ((ranges[0][0] + ranges[0][1]) / 2.0, (ranges[1][0] + ranges[1][1]) / 2.0)
        set_(self, "_compiled", _Compiled((xs[0], xs[1]), (curves[0], curves[1]), mids,
                                          tuple(compiled_rules)))

    def term(self, output: str, name: str) -> Trapezoid:
        """The membership function of one output term, e.g. ``term("angle", "left")``."""
        if output not in OUTPUTS:
            raise FuzzyError(f"output must be one of {OUTPUTS}, got {output!r}")
        terms = dict(self.angle_terms if output == "angle" else self.backward_terms)
        if name not in terms:
            raise FuzzyError(f"{output} has no term {name!r} (has {list(terms)})")
        return terms[name]

    def with_term(self, output: str, name: str, mf: Trapezoid) -> FuzzySystem:
        """A copy with one output term replaced (or added, if ``name`` is new)."""
        if output not in OUTPUTS:
            raise FuzzyError(f"output must be one of {OUTPUTS}, got {output!r}")
        terms = dict(self.angle_terms if output == "angle" else self.backward_terms)
        terms[name] = mf
        if output == "angle":
            return replace(self, angle_terms=terms)  # type: ignore[arg-type]  # normalised
        return replace(self, backward_terms=terms)  # type: ignore[arg-type]  # in post_init

    def describe(self) -> str:
        """The system as readable text (terms, rules, thresholds)."""
        lines = [f"input term Large (T_L, T_C, T_R in %): {self.large}"]
        for out, terms, rng in (("angle", self.angle_terms, self.angle_range),
                                ("backward", self.backward_terms, self.backward_range)):
            lines.append(f"{out} {rng[0]:g}..{rng[1]:g}, {self.samples} samples:")
            lines += [f"  {n}: {mf}" for n, mf in terms]
        lines += [f"rule {i}: {r}" for i, r in enumerate(self.rules, 1)]
        lines.append(f"backward when indicator > {self.backward_threshold:g}; "
                     f"forward when |angle| < {self.forward_deadband_deg:g} deg")
        return "\n".join(lines)


DEFAULT_SYSTEM = FuzzySystem()


@dataclass(frozen=True)
class Decision:
    """The direction of movement: steering angle (deg, negative = left), move-backwards
    indicator (0..1) and the action taken from them."""

    angle_deg: float
    backward: float
    action: str


def _check_input(name: str, values: np.ndarray) -> None:
    bad = ~((values >= 0.0) & (values <= 100.0))   # also catches NaN
    if bad.any():
        idx = int(np.flatnonzero(bad)[0])
        raise FuzzyError(f"{name}_pct must be a percentage in 0..100, got "
                         f"{float(values.flat[idx])!r} at index {idx}")


_CHUNK = 4096   # inputs inferred at once by decide_batch (4096 x 101 floats = 3.3 MB)


def _infer(system: FuzzySystem, inputs: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Mamdani inference for 1-D arrays of T_L, T_C, T_R: (angle, backward)."""
    comp = system._compiled
    n = inputs[0].size
    large = np.stack([system.large(v) for v in inputs])        # (3, n)
    degree = (np.ones(n), large, 1.0 - large)                  # any / large / not large
    agg = [np.zeros((n, x.size)) for x in comp.xs]
    for conds, out, term in comp.rules:
        strength = np.ones(n)
        for i, c in enumerate(conds):
            if c:
                strength = np.minimum(strength, degree[c][i])
        clipped = np.minimum(strength[:, None], comp.curves[out][term][None, :])
        np.maximum(agg[out], clipped, out=agg[out])
    results = []
    for out in range(2):
        num = (agg[out] * comp.xs[out]).sum(axis=1)
        den = agg[out].sum(axis=1)
        fired = den > 0.0                      # no rule fired -> middle of the range
        value = np.full(n, comp.mids[out])
        value[fired] = num[fired] / den[fired]
        results.append(value)
    return results[0], results[1]


def decide_batch(left: Any, center: Any, right: Any,
                 system: FuzzySystem = DEFAULT_SYSTEM
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised :func:`decide` over arrays of T_L, T_C, T_R (any shape, broadcast).

    Returns ``(angle_deg, backward, action)``: two float64 arrays and an int8 array of
    action codes, all of the broadcast shape; ``ACTIONS[code]`` is the action name
    (``np.asarray(ACTIONS)[codes]`` gives an array of strings).
    Raises :class:`FuzzyError` (a ``ValueError``) naming the first input outside 0..100
    or NaN.
    """
    try:
        arrays = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64)
                                       for v in (left, center, right)))
    except (TypeError, ValueError) as exc:
        raise FuzzyError(f"left, center and right must be numbers or arrays of one "
                         f"shape: {exc}") from None
    shape = arrays[0].shape
    flat = [a.reshape(-1) for a in arrays]
    for name, values in zip(INPUTS, flat, strict=True):
        _check_input(name, values)
    n = flat[0].size
    angle = np.empty(n)
    backward = np.empty(n)
    for lo in range(0, n, _CHUNK):                 # bounded memory for big batches
        hi = min(n, lo + _CHUNK)
        angle[lo:hi], backward[lo:hi] = _infer(system, [v[lo:hi] for v in flat])
    action = np.where(angle < 0.0, LEFT, RIGHT).astype(np.int8)
    action[np.abs(angle) < system.forward_deadband_deg] = FORWARD
    action[backward > system.backward_threshold] = BACKWARD
    return angle.reshape(shape), backward.reshape(shape), action.reshape(shape)


def decide(left_pct: float, center_pct: float, right_pct: float,
           system: FuzzySystem = DEFAULT_SYSTEM) -> Decision:
    """The decision for one frame's traversability (percentages 0..100)."""
    for name, value in zip(INPUTS, (left_pct, center_pct, right_pct), strict=True):
        if not _is_real(value):
            raise FuzzyError(f"{name}_pct must be a number, got {value!r}")
        if not 0.0 <= value <= 100.0:   # also catches NaN
            raise FuzzyError(f"{name}_pct must be a percentage in 0..100, got "
                             f"{float(value)!r}")
    angle, backward, action = decide_batch(left_pct, center_pct, right_pct, system)
    return Decision(float(angle), float(backward), ACTIONS[int(action)])
