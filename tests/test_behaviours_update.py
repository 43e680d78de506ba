"""The step of an update: finite-difference gradient, fixed-step descent and Armijo backtracking.

The leaf-level tests tick the leaves an update has after its probes
(:func:`proprio.behaviours.builder.step_leaves`: propose, move, judge) in a
Sequence, on the fake driver.
"""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from fakes import (
    NAO_LEG_LIMITS,
    ROLL_JOINTS,
    FakeDriver,
    FakeSensor,
    bb,
    make_measurement,
    reset_blackboard,
    roll_model,
    roll_spec,
    start_search,
    tick_statuses,
)
from py_trees.common import Status

from proprio.behaviours.blackboard import Probe
from proprio.behaviours.builder import step_leaves
from proprio.behaviours.collaborators import MissingCollaboratorError
from proprio.behaviours.convergence import convergence_reason
from proprio.behaviours.cost import evaluate
from proprio.behaviours.optimizers.armijo import armijo_sufficient_decrease
from proprio.behaviours.optimizers.base import GradientError
from proprio.behaviours.optimizers.gradient_descent import (
    central_difference_gradient,
    descent_step,
)

R, F, S = Status.RUNNING, Status.FAILURE, Status.SUCCESS

# f(q) = 1/2 (q - q*)^T A (q - q*) + 0.3
A = np.array([[4.0, 1.0, 0.0, 0.0], [1.0, 3.0, 0.5, 0.0], [0.0, 0.5, 2.0, 0.0], [0, 0, 0, 1.0]])
Q_STAR = np.array([0.1, -0.2, 0.05, 0.0])


def quad(q: np.ndarray) -> float:
    e = q - Q_STAR
    return float(0.5 * e @ A @ e + 0.3)


def quad_grad(q: np.ndarray) -> np.ndarray:
    return A @ (q - Q_STAR)


def probes_for(f, base: np.ndarray, h_plus: list[float], h_minus: list[float]) -> list[Probe]:
    out = []
    for i, j in enumerate(ROLL_JOINTS):
        for sign, h in ((1, h_plus[i]), (-1, h_minus[i])):
            q = base.copy()
            q[i] += sign * h
            out.append(
                Probe(
                    "probe",
                    j,
                    sign,
                    sign * h,
                    dict(zip(ROLL_JOINTS, q, strict=True)),
                    f(q),
                    np.zeros(0),
                    None,
                )
            )
    return out


def test_central_difference_is_exact_on_a_quadratic():
    base = np.array([0.02, 0.01, -0.03, 0.04])
    g = central_difference_gradient(probes_for(quad, base, [0.02] * 4, [0.02] * 4), ROLL_JOINTS)
    np.testing.assert_allclose(g, quad_grad(base), rtol=1e-9, atol=1e-12)


def test_shortened_and_one_sided_differences_use_the_commanded_offsets():
    base = np.array([0.02, 0.01, -0.03, 0.04])
    probes = probes_for(quad, base, [0.005, 0.0, 0.02, 0.02], [0.02, 0.02, 0.0, 0.02])
    g = central_difference_gradient(probes, ROLL_JOINTS)
    # one-sided: f(q) - f(q - h e_1) over h, exact up to the curvature term A_11 h / 2
    expected_1 = (quad(base) - quad(base - np.array([0, 0.02, 0, 0]))) / 0.02
    assert g[1] == pytest.approx(expected_1)
    assert g[0] == pytest.approx(quad_grad(base)[0] + 0.5 * A[0, 0] * (0.005 - 0.02))
    assert g[3] == pytest.approx(quad_grad(base)[3])


def test_zero_span_gives_zero_derivative():
    base = np.zeros(4)
    g = central_difference_gradient(probes_for(quad, base, [0.0] * 4, [0.0] * 4), ROLL_JOINTS)
    assert np.all(g == 0.0)


def test_missing_probe_raises():
    probes = probes_for(quad, np.zeros(4), [0.02] * 4, [0.02] * 4)[:-1]
    with pytest.raises(GradientError, match="RAnkleRoll"):
        central_difference_gradient(probes, ROLL_JOINTS)


def test_descent_step_and_its_bound():
    g = np.array([1.0, -4.0, 0.5])
    np.testing.assert_allclose(descent_step(g, 0.01, 1.0), [-0.01, 0.04, -0.005])
    d = descent_step(g, 1.0, 0.1)  # scaled uniformly: direction kept
    np.testing.assert_allclose(d, -g * 0.1 / 4.0)


def test_armijo_condition():
    g = np.array([2.0, 0.0])
    d = np.array([-0.1, 0.0])  # g.d = -0.2
    assert armijo_sufficient_decrease(1.0, 0.9, g, d, c=0.5)
    assert not armijo_sufficient_decrease(1.0, 0.95, g, d, c=0.5)


# --- the leaf ---------------------------------------------------------------


def model_cost(spec, q: dict[str, float]) -> float:
    cop, feet = roll_model().outputs(q)
    return evaluate(make_measurement(cop=cop, feet=feet), spec.objective).cost


def prepared(spec, driver: FakeDriver, f=None):
    """A search state at q = 0 with a base cost and the 8 probes of the model."""
    state = start_search(driver, spec)
    f = f or (lambda q: model_cost(spec, dict(zip(ROLL_JOINTS, q, strict=True))))
    base = state.base_vector()
    state.record_base(f(base), None)
    state.probes = probes_for(f, base, [spec.perturbation_rad] * 4, [spec.perturbation_rad] * 4)
    return state


def update_leaf(d, s=None, spec=None, logger=None) -> py_trees.composites.Sequence:
    """The step of the search on the blackboard (without its base measurement)."""
    spec = spec if spec is not None else bb("search").spec
    leaves = [x for x in step_leaves(spec) if x.name != "Measure f(q_k)"]
    step = py_trees.composites.Sequence(name="step", memory=True, children=leaves)
    kwargs = {"driver": d} if s is None else {"driver": d, "sensor": s}
    if logger is not None:
        kwargs["logger"] = logger
    for node in step.iterate():
        node.setup(**kwargs)
    return step


def test_gradient_descent_moves_to_q_minus_eta_g():
    d = FakeDriver(polls_per_move=2)
    spec = roll_spec(step=0.01, max_step_rad=1.0)
    state = prepared(spec, d)
    g = central_difference_gradient(state.probes, ROLL_JOINTS)
    leaf = update_leaf(d)
    assert tick_statuses(leaf, 10) == [R, R, S]
    expected = dict(zip(ROLL_JOINTS, -0.01 * g, strict=True))
    assert d.commands == [pytest.approx(expected)]
    state = bb("search")
    assert state.base_q == pytest.approx(expected)
    assert state.updates == 1 and state.probes == [] and len(state.gradients) == 1
    assert state.searches == 0  # the base measurement that follows is a separate leaf


def test_gradient_step_is_bounded_and_clipped_to_limits():
    d = FakeDriver(polls_per_move=0)
    spec = roll_spec(step=10.0, max_step_rad=0.05)
    state = prepared(spec, d)
    g = central_difference_gradient(state.probes, ROLL_JOINTS)
    update_leaf(d).tick_once()
    step = np.array([d.commands[0][j] for j in ROLL_JOINTS])
    assert np.max(np.abs(step)) == pytest.approx(0.05)
    np.testing.assert_allclose(step / np.linalg.norm(step), -g / np.linalg.norm(g), atol=1e-12)

    reset_blackboard()
    hi = NAO_LEG_LIMITS["RAnkleRoll"][1]
    d = FakeDriver(polls_per_move=0, initial={"RAnkleRoll": hi - 0.01})
    prepared(spec, d)
    update_leaf(d).tick_once()
    assert d.commands[0]["RAnkleRoll"] <= hi
    assert any("RAnkleRoll" in c["joints"] for c in bb("search").clamped)


def test_fall_during_the_update_move_fails():
    d = FakeDriver(move_script=[(0, "fallen")])
    prepared(roll_spec(), d)
    assert tick_statuses(update_leaf(d), 3) == [F]
    assert bb("abort").kind == "fallen" and bb("search").updates == 0


def test_armijo_backtracks_until_sufficient_decrease():
    d = FakeDriver(polls_per_move=1)
    s = FakeSensor(d, roll_model())
    spec = roll_spec(kind="armijo", step=0.05, max_step_rad=1.0, cop_target=(0.0, -0.004))
    state = prepared(spec, d)
    f0 = state.history[-1]
    g = central_difference_gradient(state.probes, ROLL_JOINTS)
    # the expected trials, computed independently of the leaf
    t, expected_trials = 1.0, []
    for _ in range(spec.optimizer.max_trials):
        q = -0.05 * t * g
        expected_trials.append(dict(zip(ROLL_JOINTS, q, strict=True)))
        if model_cost(spec, expected_trials[-1]) <= f0 - spec.optimizer.c * 0.05 * t * g @ g:
            break
        t *= spec.optimizer.shrink
    assert len(expected_trials) >= 2, "the test needs at least one rejected trial"
    statuses = tick_statuses(update_leaf(d, s), 50)
    assert statuses[-1] == S and statuses.count(S) == 1
    assert d.commands == [pytest.approx(c) for c in expected_trials]
    state = bb("search")
    assert state.clamped == []
    assert state.armijo_trials == len(expected_trials) == state.searches == s.calls
    assert state.history == [f0, pytest.approx(model_cost(spec, expected_trials[-1]))]
    assert state.history[-1] < f0 and state.updates == 1
    assert state.base_q == pytest.approx(expected_trials[-1])


def test_armijo_without_decrease_returns_to_the_base_point():
    d = FakeDriver(polls_per_move=0)
    s = FakeSensor(d, roll_model())
    spec = roll_spec(kind="armijo", step=0.01)
    # probes of an upside-down cost: the "descent" direction climbs the real cost
    state = prepared(spec, d)
    state.probes = probes_for(
        lambda q: -model_cost(spec, dict(zip(ROLL_JOINTS, q, strict=True))),
        state.base_vector(),
        [0.02] * 4,
        [0.02] * 4,
    )
    f0 = state.history[-1]
    statuses = tick_statuses(update_leaf(d, s), 50)
    assert statuses[-1] == S
    n = spec.optimizer.max_trials
    assert len(d.commands) == n + 1
    assert d.commands[-1] == pytest.approx({j: 0.0 for j in ROLL_JOINTS})
    state = bb("search")
    assert state.armijo_trials == n and state.armijo_failures == 1
    assert state.history == [f0, f0] and state.base_q == pytest.approx(
        {j: 0.0 for j in ROLL_JOINTS}
    )
    assert convergence_reason(state.history, state.updates, spec.convergence) == "min_improvement"


class RowLog:
    def __init__(self):
        self.rows = []

    def write(self, row):
        self.rows.append(dict(row))


@pytest.mark.parametrize("climbs", [False, True])
def test_armijo_trial_rows_say_whether_the_update_took_them(climbs):
    d = FakeDriver(polls_per_move=0)
    s = FakeSensor(d, roll_model())
    spec = roll_spec(kind="armijo", step=0.05, max_step_rad=1.0, cop_target=(0.0, -0.004))
    state = prepared(spec, d)
    if climbs:  # probes of an upside-down cost: every trial climbs the real cost
        state.probes = probes_for(
            lambda q: -model_cost(spec, dict(zip(ROLL_JOINTS, q, strict=True))),
            state.base_vector(),
            [0.02] * 4,
            [0.02] * 4,
        )
    log = RowLog()
    leaf = update_leaf(d, s, logger=log)
    assert tick_statuses(leaf, 50)[-1] == S
    accepted = [r["accepted"] for r in log.rows]
    assert [r["kind"] for r in log.rows] == ["trial"] * len(accepted)
    assert len(accepted) >= 2  # at least one rejected trial either way
    assert accepted == [False] * len(accepted) if climbs else [False] * (len(accepted) - 1) + [True]
    assert all(r["update"] == 0 for r in log.rows)


def test_armijo_needs_a_sensor():
    d = FakeDriver(polls_per_move=0)
    prepared(roll_spec(kind="armijo"), d)
    with pytest.raises(MissingCollaboratorError, match="sensor"):
        update_leaf(d)
