"""Eq. 1 from a Measurement and an Objective (behaviours.cost)."""

from __future__ import annotations

import numpy as np
import pytest
from fakes import make_measurement

from proprio.behaviours.cost import CostUndefinedError, cost, evaluate, residual, wrap_angle
from proprio.tasks.plan import Objective
from proprio.tasks.terms import CopSpec, FeetSpec

W_C = (1e4, 4e4)
W_P = (1e4, 1e4, 2e4, 1.0, 2.0, 3.0)


def objective(**terms) -> Objective:
    """The CoP and left-foot terms; ``terms`` replaces a spec (None drops it)."""
    specs = {
        "cop": CopSpec(target_m=(0.01, -0.02), weight=W_C),
        "feet": FeetSpec(targets={"left": (0.0, 0.1, 0.0, 0.0, 0.0, 0.0)}, weight=W_P),
        **terms,
    }
    return Objective("right", {k: v for k, v in specs.items() if v is not None})


def test_cost_is_zero_at_the_targets():
    m = make_measurement(cop=(0.01, -0.02), feet={"left": [0, 0.1, 0, 0, 0, 0], "right": [0] * 6})
    assert cost(m, objective()) == pytest.approx(0.0, abs=1e-15)


def test_cost_matches_eq1_by_hand():
    m = make_measurement(
        cop=(0.02, -0.02), feet={"left": [0.0, 0.1, 0.01, 0.1, -0.2, 0.3], "right": [0] * 6}
    )
    # 1/2 (wc_x * 0.01^2 + wp_z * 0.01^2 + wp_a 0.1^2 + wp_b 0.2^2 + wp_g 0.3^2)
    expected = 0.5 * (1e4 * 1e-4 + 2e4 * 1e-4 + 1.0 * 0.01 + 2.0 * 0.04 + 3.0 * 0.09)
    assert cost(m, objective()) == pytest.approx(expected)


def test_residual_squared_is_twice_the_cost_and_ordered_cop_then_feet():
    m = make_measurement(
        cop=(0.03, 0.0), feet={"left": [0.001, 0.1, 0.0, 0.0, 0.0, 0.0], "right": [0] * 6}
    )
    r = residual(m, objective())
    assert r.shape == (8,)
    assert r[0] == pytest.approx(np.sqrt(1e4) * 0.02)
    assert r[1] == pytest.approx(np.sqrt(4e4) * 0.02)
    assert r[2] == pytest.approx(np.sqrt(1e4) * 0.001)
    assert 0.5 * r @ r == pytest.approx(cost(m, objective()))


def test_untargeted_foot_and_missing_cop_term_contribute_nothing():
    obj = objective(cop=None, feet=FeetSpec(targets={"right": (0.0,) * 6}, weight=W_P))
    m = make_measurement(cop=None, feet={"left": [9.0] * 6, "right": [0.0] * 6})
    b = evaluate(m, obj)
    assert b.cost == 0.0 and b.cop_error_mm is None and b.residual.shape == (6,)


def test_angle_errors_wrap():
    m = make_measurement(
        cop=(0.01, -0.02), feet={"left": [0, 0.1, 0, 2 * np.pi - 0.1, 0, 0], "right": [0] * 6}
    )
    assert cost(m, objective()) == pytest.approx(0.5 * 1.0 * 0.01)
    assert wrap_angle(np.pi) == pytest.approx(-np.pi)


def test_errors_in_millimetres():
    m = make_measurement(
        cop=(0.013, -0.016), feet={"left": [0.0, 0.1, 0.002, 0, 0, 0], "right": [0] * 6}
    )
    b = evaluate(m, objective())
    assert b.cop_error_mm == pytest.approx(5.0)
    assert b.foot_error_mm == pytest.approx(2.0)


def test_undefined_cop_with_a_cop_term_raises():
    m = make_measurement(cop=None, cop_undefined_reason="no load")
    with pytest.raises(CostUndefinedError, match="no load"):
        cost(m, objective())


def test_other_floating_base_raises():
    with pytest.raises(CostUndefinedError, match="floating base"):
        cost(make_measurement(base_side="left"), objective())


def test_missing_foot_pose_raises():
    m = make_measurement(feet={"right": [0] * 6})
    with pytest.raises(CostUndefinedError, match="left foot"):
        cost(m, objective())


def test_negative_weight_raises():
    with pytest.raises(CostUndefinedError, match="weights"):
        cost(make_measurement(), objective(cop=CopSpec(target_m=(0.01, -0.02), weight=(-1.0, 1.0))))
