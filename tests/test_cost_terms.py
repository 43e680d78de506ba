"""The cost-term registry: one term object per part of Eq. 1, in residual order.

Each term gives its residual rows, their layout, its mirror rule and its
task-file keys; the cost, the warm-start row map and the schema are built
by looping over the registry, so these checks hold for every term at once.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fakes import make_measurement

from proprio.behaviours.cost import evaluate
from proprio.tasks import json_schema
from proprio.tasks.plan import MirrorRule, Objective
from proprio.tasks.schema import BUILTIN_SETTINGS
from proprio.tasks.terms import (
    TERMS,
    ClearanceSpec,
    CopSpec,
    FeetSpec,
    LoadSpec,
    PostureSpec,
    TorsoSpec,
    mirror_objective,
    readings,
    residual_layout,
    source_row,
    term,
)

RULE = MirrorRule()

EVERY_TERM = Objective.of(
    "right",
    CopSpec(target_m=(0.01, -0.02), weight=(1e4, 4e4)),
    FeetSpec(
        targets={"left": (0.0, 0.1, 0.0, 0.01, 0.0, -0.02), "right": (0.0,) * 6},
        weight=(1e4, 1e4, 1e4, 1e3, 1e3, 1e3),
    ),
    LoadSpec(targets={"left": 0.3, "right": 0.7}, weight=300.0),
    TorsoSpec(target_rad=(0.02, 0.1), weight=(1e3, 100.0)),
    PostureSpec(targets={"RKneePitch": 0.7, "LHipRoll": 0.05}, weight=10.0),
    ClearanceSpec(min_gap_m=0.006, weight=1e6),
)


def _measured():  # noqa: ANN202
    return replace(
        make_measurement(
            cop=(0.015, -0.01),
            feet={"left": [0.002, 0.098, 0.001, 0.0, 0.01, 0.0], "right": [0.0] * 6},
            grf_side_n={"left": 20.0, "right": 33.0},
        ),
        torso_tilt_rad=(0.01, 0.12),
        joints_rad={"RKneePitch": 0.6, "LHipRoll": 0.0},
        shoe_gap_m=0.004,
    )


def test_the_registry_order_is_the_residual_order() -> None:
    assert [t.name for t in TERMS] == ["cop", "feet", "load", "torso", "posture", "clearance"]
    b = evaluate(_measured(), EVERY_TERM)
    layout = residual_layout(EVERY_TERM)
    assert b.residual.shape == (len(layout),)
    keys = [k for k, _, _ in layout]
    assert keys == (
        ["cop"] * 2
        + ["left"] * 6
        + ["right"] * 6
        + ["load:left", "load:right", "torso", "torso"]
        + ["posture:RKneePitch", "posture:LHipRoll", "clearance"]
    )
    # each term's rows, one after the other, in the registry's order
    start = 0
    for t in TERMS:
        rows, _ = t.residual(EVERY_TERM.terms[t.name], _measured())
        np.testing.assert_array_equal(b.residual[start : start + len(rows)], rows)
        assert len(t.rows(EVERY_TERM.terms[t.name])) == len(rows), t.name
        start += len(rows)
    assert b.cost == pytest.approx(0.5 * float(b.residual @ b.residual))


def test_the_breakdown_reports_every_terms_raw_error() -> None:
    b = evaluate(_measured(), EVERY_TERM)
    assert set(b.errors) == {t.name for t in TERMS}
    np.testing.assert_allclose(b.cop_error_m, [0.005, 0.01])
    assert b.load_errors["left"] == pytest.approx(20.0 / 53.0 - 0.3)
    np.testing.assert_allclose(b.torso_error_rad, [-0.01, 0.02])
    assert b.errors["clearance"] == pytest.approx(0.002)


def test_the_layout_weights_are_the_residual_weights() -> None:
    """r = sqrt(w) e: each row divided by its layout weight is the raw error."""
    b = evaluate(_measured(), EVERY_TERM)
    sw = np.array([w for _, _, w in residual_layout(EVERY_TERM)])
    e = b.residual / sw
    np.testing.assert_allclose(e[:2], b.cop_error_m)
    np.testing.assert_allclose(e[2:8], b.foot_errors["left"])
    np.testing.assert_allclose(e[14], b.load_errors["left"])
    np.testing.assert_allclose(e[-1], b.errors["clearance"])


def test_mirroring_twice_is_the_identity_for_every_term() -> None:
    once = mirror_objective(EVERY_TERM, RULE)
    assert once.base_side == "left" and set(once.terms) == set(EVERY_TERM.terms)
    assert once.term("posture").targets == {"LKneePitch": 0.7, "RHipRoll": -0.05}
    assert once.term("load").targets == {"right": 0.3, "left": 0.7}
    assert mirror_objective(once, RULE) == EVERY_TERM
    for key, c, _ in residual_layout(once):
        src, sign = source_row(key, c, mirror=True, rule=RULE)
        back, sign_back = source_row(src, c, mirror=True, rule=RULE)
        assert (back, sign * sign_back) == (key, 1.0), (key, c)
        assert source_row(key, c, mirror=False, rule=RULE) == (key, 1.0)


def test_a_mirrored_measurement_costs_what_the_original_does() -> None:
    """The mirror rules of the specs and of the rows agree: the reflected robot,
    measured against the mirrored objective, has the same cost."""
    m = _measured()
    flipped = replace(
        m,
        base_side="left",
        cop_base=m.cop_base * [1, -1],
        feet_base={"right": m.feet_base["left"] * [1, -1, 1, -1, 1, -1], "left": np.zeros(6)},
        grf_side_n={"left": m.grf_side_n["right"], "right": m.grf_side_n["left"]},
        torso_tilt_rad=(-m.torso_tilt_rad[0], m.torso_tilt_rad[1]),
        joints_rad={"LKneePitch": 0.6, "RHipRoll": 0.0},
    )
    mirrored = mirror_objective(EVERY_TERM, RULE)
    assert evaluate(flipped, mirrored).cost == pytest.approx(evaluate(m, EVERY_TERM).cost)


def test_only_the_posture_term_needs_the_joint_readings() -> None:
    assert readings(EVERY_TERM) == {"joints_rad"}
    without = Objective("right", {k: v for k, v in EVERY_TERM.terms.items() if k != "posture"})
    assert readings(without) == frozenset()


def test_every_term_has_its_keys_in_the_schema_and_a_builtin_weight_or_none() -> None:
    defs = json_schema()["$defs"]
    for t in TERMS:
        assert defs["Weights"]["properties"][t.weight_key].get("description"), t.name
        for key in t.item_fields():
            assert key in defs["TransitionItem"]["properties"], (t.name, key)
        for key in t.setting_fields():
            for model in ("Settings", "TransitionItem", "MirrorItem", "Profile"):
                assert key in defs[model]["properties"], (t.name, key, model)
        if t.builtin_weight is not None:
            assert BUILTIN_SETTINGS["weights"][t.weight_key] == t.builtin_weight
    with pytest.raises(KeyError, match="no cost term 'tilt'"):
        term("tilt")
