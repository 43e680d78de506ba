"""Broyden rank-1 Jacobian updates and Levenberg-Marquardt with ``jacobian_refresh``."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import py_trees
import pytest
from fakes import FakeDriver, FakeSensor, reset_blackboard, roll_model, roll_plan, roll_spec
from py_trees.common import Status

from proprio.behaviours import TrajectoryStore, ascii_tree, build_tree, run_until_done
from proprio.behaviours.optimizers.broyden import broyden_update, needs_jacobian
from proprio.behaviours.optimizers.leaves import NeedProbes
from proprio.tasks.optimizers import optimizer_settings


class RowLog:
    def __init__(self):
        self.rows = []

    def write(self, row):
        self.rows.append(dict(row))


def lm_spec(refresh: int, **kw):
    spec = roll_spec(**kw)
    return replace(
        spec, optimizer=optimizer_settings(kind="levenberg_marquardt", jacobian_refresh=refresh)
    )


def solve(spec, *, polls: int = 1):
    d = FakeDriver(polls_per_move=polls)
    s = FakeSensor(d, roll_model())
    log, store = RowLog(), TrajectoryStore()
    tree = build_tree(roll_plan(spec))
    tree.setup(driver=d, sensor=s, store=store, logger=log)
    status = run_until_done(tree, max_ticks=50_000)
    return status, store.results()[0], log.rows, tree


# --- pure functions -----------------------------------------------------------


def test_broyden_update_meets_the_secant_and_changes_nothing_across_it():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(5, 3))
    dq = np.array([0.01, -0.02, 0.005])
    dr = rng.normal(size=5) * 0.01
    J1 = broyden_update(J, dq, dr)
    np.testing.assert_allclose(J1 @ dq, dr, atol=1e-12)
    v = np.cross(dq, [1.0, 0.0, 0.0])  # orthogonal to dq
    np.testing.assert_allclose(J1 @ v, J @ v, atol=1e-12)
    assert np.linalg.matrix_rank(J1 - J) == 1


def test_broyden_recovers_a_linear_map_from_orthogonal_steps():
    A = np.array([[1.0, 2.0, 0.0], [0.0, -1.0, 3.0], [4.0, 0.0, 1.0], [0.5, 0.5, 0.5]])
    J = np.zeros_like(A)
    for dq in np.eye(3) * 0.01:
        J = broyden_update(J, dq, A @ dq)
    np.testing.assert_allclose(J, A, atol=1e-12)


def test_broyden_ignores_a_vanishing_step_and_checks_shapes():
    J = np.ones((2, 2))
    np.testing.assert_array_equal(broyden_update(J, np.zeros(2), np.ones(2)), J)
    with pytest.raises(ValueError, match="secant"):
        broyden_update(J, np.zeros(3), np.ones(2))


@pytest.mark.parametrize(
    ("has", "age", "refresh", "rose", "need"),
    [
        (False, 0, 5, False, True),  # nothing measured yet
        (True, 1, 1, False, True),  # refresh 1: the paper's probes every update
        (True, 1, 5, False, False),  # Broyden
        (True, 4, 5, False, False),
        (True, 5, 5, False, True),  # every N updates
        (True, 1, 5, True, False),  # a fresh J's step rose: damping, not probes
        (True, 2, 5, True, True),  # a Broyden step rose: measure again
    ],
)
def test_needs_jacobian(has, age, refresh, rose, need):
    assert needs_jacobian(has_jacobian=has, age=age, refresh=refresh, cost_rose=rose) is need


# --- the tree -----------------------------------------------------------------


def test_refresh_one_builds_the_paper_update_unchanged():
    text = ascii_tree(build_tree(roll_plan(lm_spec(1))))
    assert "NeedProbes?" not in text and text.count("Perturb ") == 8


def test_refresh_guards_the_probes_with_need_jacobian():
    tree = build_tree(roll_plan(lm_spec(4)))
    guards = [n for n in tree.root.iterate() if isinstance(n, NeedProbes)]
    assert len(guards) == 1
    inverter = guards[0].parent
    assert isinstance(inverter, py_trees.decorators.Inverter)
    selector = inverter.parent
    assert isinstance(selector, py_trees.composites.Selector) and selector.memory
    probes = selector.children[1]
    assert [c.name for c in probes.children][:2] == ["Perturb LHipRoll +", "Measure LHipRoll +"]
    assert len(probes.children) == 16
    update = selector.parent
    assert [c.name for c in update.children] == [
        "Jacobian",
        "Propose levenberg_marquardt step",
        "Move to step",
        "Take step",
        "Measure f(q_k)",
    ]


def test_broyden_updates_cost_one_search_and_converge():
    status, full, _, _ = solve(lm_spec(1, cost_threshold=1e-6))
    reset_blackboard()
    status_b, broyden, rows, _ = solve(lm_spec(10, cost_threshold=1e-6))
    assert status == status_b == Status.SUCCESS
    assert broyden.reason == "cost_threshold" and broyden.final_cost < 1e-6
    probes = [r for r in rows if r["kind"] == "probe"]
    assert len(probes) == 8  # measured once; every later update Broyden-updates J
    assert broyden.searches == 1 + 8 + broyden.updates
    assert broyden.searches < full.searches / 2


def test_refresh_every_n_updates():
    _, result, rows, _ = solve(lm_spec(2, cost_threshold=1e-12, min_improvement=0.0, max_updates=5))
    probe_updates = sorted({r["update"] for r in rows if r["kind"] == "probe"})
    assert result.updates == 5
    assert probe_updates[:3] == [0, 2, 4]
