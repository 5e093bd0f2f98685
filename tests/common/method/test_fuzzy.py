from __future__ import annotations

import dataclasses
import itertools
import re

import numpy as np
import pytest

from stereonav.common.method import fuzzy
from stereonav.common.method.fuzzy import (
    ACTIONS,
    DEFAULT_SYSTEM,
    Decision,
    FuzzyError,
    FuzzySystem,
    Rule,
    Trapezoid,
    decide,
    decide_batch,
)

# tests/common is on sys.path (pytest's default rootdir-less 'prepend' import mode)
from tests.common.method.fuzzy_reference import reference_decide

# docs/method.md section 3: (scene, T_L, T_C, T_R, angle, move backwards, action)
PAPER_ROWS = [
    ("5(a)", 0.03, 1.68, 1.14, 0.0, 0.50, "forward"),
    ("5(b)", 0.03, 0.02, 0.80, 0.0, 0.50, "forward"),
    ("5(c)", 19.82, 9.82, 5.87, 0.0, 0.50, "forward"),
    ("5(d)", 54.05, 5.65, 5.23, 0.0, 0.50, "forward"),
    ("5(e)", 4.95, 6.00, 3.91, 0.0, 0.50, "forward"),
    ("5(f)", 5.20, 8.16, 9.34, 0.0, 0.50, "forward"),
    ("5(i)", 13.06, 14.60, 9.01, 0.0, 0.50, "forward"),
    ("5(k)", 9.84, 8.44, 8.08, 0.0, 0.50, "forward"),
    ("5(l)", 0.85, 0.13, 3.81, 0.0, 0.50, "forward"),
    ("6(a)", 8.75, 89.62, 44.53, -17.1, 0.50, "left"),
    ("6(d)", 3.94, 73.83, 82.03, -19.0, 0.50, "left"),
    ("7(a)", 81.45, 66.78, 7.62, 18.6, 0.50, "right"),
    ("7(c)", 67.27, 80.19, 9.28, 18.6, 0.50, "right"),
    ("8", 70.94, 87.21, 73.51, -2.6, 0.69, "backward"),
]


@pytest.mark.parametrize(("scene", "t_l", "t_c", "t_r", "angle", "back", "action"), PAPER_ROWS,
                         ids=[r[0] for r in PAPER_ROWS])
def test_reproduces_paper_rows(scene, t_l, t_c, t_r, angle, back, action):
    d = decide(t_l, t_c, t_r)
    assert isinstance(d, Decision)
    assert d.angle_deg == pytest.approx(angle, abs=0.2)
    assert d.backward == pytest.approx(back, abs=0.01)
    assert d.action == action


def test_open_scene_is_exactly_straight_and_half():
    d = decide(0.0, 0.0, 0.0)
    assert d == Decision(0.0, 0.5, "forward")


def test_blocked_everywhere_moves_backwards():
    d = decide(100.0, 100.0, 100.0)
    # rule 4 fires fully: centroid of trapezoid (0.1, 1, 1, 1) sampled at 0, 0.01, .., 1
    xs = np.linspace(0, 1, 101)
    mu = np.clip((xs - 0.1) / 0.9, 0, 1)
    assert d.backward == pytest.approx((xs * mu).sum() / mu.sum(), abs=1e-12)
    assert d.backward > 0.7
    assert d.angle_deg == 0.0           # no angle rule fires -> middle of the range
    assert d.action == "backward"


def test_only_left_open_steers_hard_left():
    d = decide(0.0, 100.0, 100.0)
    xs = np.linspace(-30, 30, 101)
    mu = DEFAULT_SYSTEM.term("angle", "left")(xs)
    assert d.angle_deg == pytest.approx((xs * mu).sum() / mu.sum(), abs=1e-12)
    assert d.angle_deg < -15
    assert (d.backward, d.action) == (0.5, "left")
    mirror = decide(100.0, 100.0, 0.0)
    assert mirror.angle_deg == pytest.approx(-d.angle_deg, abs=1e-12)
    assert mirror.action == "right"


def test_only_centre_open_goes_forward_exactly():
    d = decide(100.0, 0.0, 100.0)
    assert d.angle_deg == pytest.approx(0.0, abs=1e-12)
    assert d.action == "forward"


def test_agrees_with_plain_reference_on_random_inputs():
    rng = np.random.default_rng(12345)
    n = 3000
    # half uniform over 0..100, half concentrated in the interesting 20..80 band
    vals = np.concatenate([rng.uniform(0, 100, (n // 2, 3)), rng.uniform(15, 85, (n // 2, 3))])
    angle, back, codes = decide_batch(vals[:, 0], vals[:, 1], vals[:, 2])
    fired_angle = 0
    for i, (t_l, t_c, t_r) in enumerate(vals):
        ref_angle, ref_back, ref_action = reference_decide(t_l, t_c, t_r)
        assert angle[i] == pytest.approx(ref_angle, abs=1e-9), (t_l, t_c, t_r)
        assert back[i] == pytest.approx(ref_back, abs=1e-9), (t_l, t_c, t_r)
        assert ACTIONS[codes[i]] == ref_action, (t_l, t_c, t_r)
        fired_angle += ref_angle != 0.0
    # the sample exercises the rules, not just the "nothing fires" corner
    assert fired_angle > n // 4
    assert {ACTIONS[c] for c in codes} == set(ACTIONS)


def test_agrees_with_reference_on_edge_values():
    edges = [0.0, 20.0, 50.0, 80.0, 100.0]
    triples = list(itertools.product(edges, repeat=3))
    arr = np.array(triples)
    angle, back, codes = decide_batch(arr[:, 0], arr[:, 1], arr[:, 2])
    for i, triple in enumerate(triples):
        ref = reference_decide(*triple)
        assert angle[i] == pytest.approx(ref[0], abs=1e-9), triple
        assert back[i] == pytest.approx(ref[1], abs=1e-9), triple
        assert ACTIONS[codes[i]] == ref[2], triple
        d = decide(*triple)
        assert d.angle_deg == pytest.approx(ref[0], abs=1e-9)
        assert d.backward == pytest.approx(ref[1], abs=1e-9)
        assert d.action == ref[2]


def test_batch_matches_scalar_and_keeps_shape():
    rng = np.random.default_rng(7)
    vals = rng.uniform(0, 100, (3, 4, 50))
    angle, back, codes = decide_batch(*vals)
    assert angle.shape == back.shape == codes.shape == (4, 50)
    assert angle.dtype == np.float64 and codes.dtype == np.int8
    for idx in np.ndindex(4, 50):
        d = decide(*(float(v[idx]) for v in vals))
        assert d.angle_deg == pytest.approx(angle[idx], abs=1e-12)
        assert d.backward == pytest.approx(back[idx], abs=1e-12)
        assert d.action == ACTIONS[codes[idx]]


def test_batch_broadcasts_scalars_and_lists():
    angle, back, codes = decide_batch([0.0, 100.0], 100.0, 100.0)
    assert angle.shape == (2,)
    assert angle[0] < -15 and back[0] == 0.5 and ACTIONS[codes[0]] == "left"
    assert angle[1] == 0.0 and ACTIONS[codes[1]] == "backward"
    assert list(np.asarray(ACTIONS)[codes]) == ["left", "backward"]


def test_empty_batch():
    angle, back, codes = decide_batch([], [], [])
    assert angle.shape == back.shape == codes.shape == (0,)


@pytest.mark.parametrize(("args", "message"), [
    ((-0.1, 0, 0), "left_pct must be a percentage in 0..100, got -0.1"),
    ((0, 100.5, 0), "center_pct must be a percentage in 0..100, got 100.5"),
    ((0, 0, float("nan")), "right_pct must be a percentage in 0..100, got nan"),
    ((0, float("inf"), 0), "center_pct must be a percentage in 0..100, got inf"),
    (("5", 0, 0), "left_pct must be a number"),
    ((None, 0, 0), "left_pct must be a number"),
])
def test_bad_inputs_are_value_errors(args, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        decide(*args)


def test_bad_batch_input_names_index():
    with pytest.raises(FuzzyError, match=r"right_pct .* got 101\.0 at index 2"):
        decide_batch([1, 2, 3], [1, 2, 3], [1, 2, 101])
    with pytest.raises(FuzzyError, match=r"center_pct .* got nan at index 0"):
        decide_batch([1.0], [np.nan], [1.0])
    with pytest.raises(FuzzyError, match="one shape"):
        decide_batch([1, 2], [1, 2, 3], [1])


def test_backward_threshold_is_configurable():
    d = decide(70.94, 87.21, 73.51)
    assert d.action == "backward"
    braver = dataclasses.replace(DEFAULT_SYSTEM, backward_threshold=0.7)
    d2 = decide(70.94, 87.21, 73.51, braver)
    assert (d2.angle_deg, d2.backward) == (d.angle_deg, d.backward)
    assert d2.action == "left"        # angle -2.6 is outside the 1 degree dead band
    assert braver == FuzzySystem(backward_threshold=0.7)
    wide = dataclasses.replace(braver, forward_deadband_deg=3.0)
    assert decide(70.94, 87.21, 73.51, wide).action == "forward"


def test_changing_a_membership_function_changes_the_angle():
    base = decide(8.75, 89.62, 44.53)
    narrow_left = DEFAULT_SYSTEM.with_term("angle", "left", Trapezoid(-30, -30, -28, -20))
    assert narrow_left.term("angle", "left") == Trapezoid(-30, -30, -28, -20)
    d = decide(8.75, 89.62, 44.53, narrow_left)
    assert d.angle_deg < base.angle_deg - 3     # the left term moved further left
    # the default is untouched
    assert decide(8.75, 89.62, 44.53) == base
    # a dict of terms is accepted and normalised to a hashable tuple
    sys2 = dataclasses.replace(DEFAULT_SYSTEM, angle_terms=dict(DEFAULT_SYSTEM.angle_terms))
    assert sys2 == DEFAULT_SYSTEM and hash(sys2) == hash(DEFAULT_SYSTEM)


def test_changing_input_term_and_samples():
    # Large up to 50 %: T_C = 44.53 is now fully large, so 6(a) mixes forward and left
    lenient = dataclasses.replace(DEFAULT_SYSTEM, large=Trapezoid(0, 0, 50, 90))
    d = decide(8.75, 89.62, 44.53, lenient)
    assert d.angle_deg != pytest.approx(decide(8.75, 89.62, 44.53).angle_deg, abs=0.5)
    fine = dataclasses.replace(DEFAULT_SYSTEM, samples=1001)
    # a finer centroid stays close to the 101-sample one
    assert decide(8.75, 89.62, 44.53, fine).angle_deg == pytest.approx(-17.09, abs=0.2)


def test_custom_rule_table():
    rules = (*DEFAULT_SYSTEM.rules, Rule("any", "large", "any", "angle", "forward"))
    system = dataclasses.replace(DEFAULT_SYSTEM, rules=rules)
    # the centre is partly open (Large = 1/3): the extra rule pulls the left turn toward 0
    d_default = decide(3.94, 60.0, 82.03)
    d_custom = decide(3.94, 60.0, 82.03, system)
    assert d_default.angle_deg < -15
    assert d_default.angle_deg + 3 < d_custom.angle_deg < 0
    assert "IF T_C is large THEN angle is forward" in system.describe()


@pytest.mark.parametrize(("changes", "message"), [
    ({"samples": 1}, "samples must be an integer >= 2"),
    ({"angle_range": (30, -30)}, "angle_range must be"),
    ({"backward_range": "ab"}, "backward_range must be"),
    ({"backward_range": None}, "backward_range must be"),
    ({"backward_threshold": float("nan")}, "backward_threshold must be a number in 0..1"),
    ({"backward_threshold": 1.5}, "backward_threshold must be a number in 0..1"),
    ({"forward_deadband_deg": -1}, "forward_deadband_deg"),
    ({"rules": ()}, "at least one rule"),
    ({"rules": (Rule("large", "any", "any", "angle", "sideways"),)}, "names term 'sideways'"),
    ({"angle_terms": {}}, "at least one term"),
    ({"angle_terms": {"left": (1, 2, 3, 4)}}, "must map term names to Trapezoid"),
])
def test_inconsistent_system_is_rejected(changes, message):
    with pytest.raises(FuzzyError, match=message):
        dataclasses.replace(DEFAULT_SYSTEM, **changes)


def test_bad_rule_and_trapezoid():
    with pytest.raises(FuzzyError, match="condition on center"):
        Rule("large", "big", "any", "angle", "left")
    with pytest.raises(FuzzyError, match="rule output"):
        Rule("large", "any", "any", "speed", "left")
    with pytest.raises(FuzzyError, match="a <= b <= c <= d"):
        Trapezoid(0, 2, 1, 3)
    with pytest.raises(FuzzyError, match="finite"):
        Trapezoid(0, 1, 2, float("inf"))


def test_trapezoid_shapes():
    tri = Trapezoid.triangle(-12, 0, 12)
    assert tri(np.array([-12, -6, 0, 6, 12, 20])).tolist() == [0, 0.5, 1, 0.5, 0, 0]
    shoulder = Trapezoid(-30, -30, -20, 0)
    assert shoulder(np.array([-31, -30, -25, -20, -10, 0])).tolist() == [0, 1, 1, 1, 0.5, 0]
    right = Trapezoid(0.1, 1, 1, 1)
    assert right(np.array([0, 0.1, 0.55, 1.0])).tolist() == pytest.approx([0, 0, 0.5, 1])


def test_curves_are_precomputed_once():
    compiled = DEFAULT_SYSTEM._compiled
    assert compiled.curves[0].shape == (3, 101)
    assert compiled.curves[1].shape == (1, 101)
    assert not compiled.curves[0].flags.writeable
    decide(10, 20, 30)
    assert DEFAULT_SYSTEM._compiled is compiled
    assert fuzzy.INPUTS == ("left", "center", "right")


def test_big_batch_is_chunked_consistently():
    rng = np.random.default_rng(99)
    n = 3 * fuzzy._CHUNK + 17
    vals = rng.uniform(0, 100, (3, n))
    angle, back, codes = decide_batch(*vals)
    for lo in range(0, n, 1000):
        a, b, c = decide_batch(*vals[:, lo:lo + 1000])
        assert np.allclose(a, angle[lo:lo + 1000], rtol=0, atol=1e-12)
        assert np.allclose(b, back[lo:lo + 1000], rtol=0, atol=1e-12)
        assert np.array_equal(c, codes[lo:lo + 1000])
    for i in rng.integers(0, n, 50):
        ref = reference_decide(*vals[:, i])
        assert angle[i] == pytest.approx(ref[0], abs=1e-9)
        assert back[i] == pytest.approx(ref[1], abs=1e-9)
