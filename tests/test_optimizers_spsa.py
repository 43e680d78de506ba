"""SPSA: random directions, gains, the two-probe gradient, PerturbAll and the tree."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fakes import (
    NAO_LEG_LIMITS,
    ROLL_JOINTS,
    FakeDriver,
    FakeSensor,
    bb,
    roll_model,
    roll_plan,
    roll_spec,
    start_search,
    tick_statuses,
)
from py_trees.common import Status

from proprio.behaviours import TrajectoryStore, ascii_tree, build_tree, run_until_done
from proprio.behaviours.optimizers.spsa import spsa_directions, spsa_gains, spsa_gradient
from proprio.behaviours.perturb import PerturbAll
from proprio.tasks.optimizers import optimizer_settings


def spsa_spec(step=0.01, **kw):
    spec = roll_spec(**kw)
    return replace(spec, optimizer=optimizer_settings(kind="spsa", step=step, seed=3))


def test_directions_are_random_signs_reproducible_per_update():
    a = spsa_directions(1, 0, 6)
    assert set(np.unique(a)) <= {-1.0, 1.0} and a.shape == (6,)
    np.testing.assert_array_equal(a, spsa_directions(1, 0, 6))
    draws = np.array([spsa_directions(1, k, 6) for k in range(200)])
    assert abs(draws.mean()) < 0.1  # balanced
    assert len({tuple(d) for d in draws}) > 30  # and varied


def test_gains_decay_as_spall():
    a0, c0 = spsa_gains(0, a=1.0, c=0.01, stability=2.0, alpha=0.602, gamma=0.101)
    assert a0 == pytest.approx(1.0 / 3.0**0.602) and c0 == pytest.approx(0.01)
    a9, c9 = spsa_gains(9, a=1.0, c=0.01, stability=2.0, alpha=0.602, gamma=0.101)
    assert a9 == pytest.approx(1.0 / 12.0**0.602) and c9 == pytest.approx(0.01 / 10**0.101)


def test_gradient_from_two_points_and_its_mean_over_directions():
    g_true = np.array([1.0, -2.0, 0.5, 3.0])

    def f(q):
        return float(g_true @ q + 0.5 * q @ q)

    c = 0.01
    est = []
    for k in range(4000):
        delta = spsa_directions(0, k, 4)
        est.append(spsa_gradient(f(c * delta), f(-c * delta), c * delta, -c * delta))
    np.testing.assert_allclose(np.mean(est, axis=0), g_true, atol=0.2)
    # a side shortened at a limit uses the offsets commanded; equal sides give 0
    g = spsa_gradient(1.0, 0.0, np.array([0.01, 0.0]), np.array([-0.005, 0.0]))
    np.testing.assert_allclose(g, [1.0 / 0.015, 0.0])


def test_perturb_all_moves_every_joint_with_the_same_signs_both_ways():
    d = FakeDriver(polls_per_move=1)
    spec = spsa_spec()
    start_search(d, spec)
    plus, minus = PerturbAll(1), PerturbAll(-1)
    for leaf in (plus, minus):
        leaf.setup(driver=d)
        assert tick_statuses(leaf, 5) == [Status.RUNNING, Status.SUCCESS]
    up = np.array([d.commands[0][j] for j in ROLL_JOINTS])
    down = np.array([d.commands[1][j] for j in ROLL_JOINTS])
    np.testing.assert_allclose(up, -down)
    np.testing.assert_allclose(np.abs(up), spec.perturbation_rad)  # c_0 = perturbation
    delta = bb("optimizer").own.delta
    np.testing.assert_allclose(np.sign(up), delta)
    assert bb("search").pending.joint is None and bb("search").pending.sign == -1


def test_perturb_all_is_clipped_at_the_limits():
    hi = NAO_LEG_LIMITS["RHipRoll"][1]
    d = FakeDriver(polls_per_move=0, initial={"RHipRoll": hi})
    start_search(d, spsa_spec())
    for sign in (1, -1):
        leaf = PerturbAll(sign)
        leaf.setup(driver=d)
        tick_statuses(leaf, 3)
    assert all(c["RHipRoll"] <= hi for c in d.commands)


def test_spsa_tree_costs_three_searches_per_update_and_descends():
    text = ascii_tree(build_tree(roll_plan(spsa_spec())))
    assert text.count("Perturb all") == 2 and "Measure f(q_k)" in text
    assert "Perturb LHipRoll" not in text
    d = FakeDriver(polls_per_move=1)
    s = FakeSensor(d, roll_model())
    store = TrajectoryStore()
    tree = build_tree(roll_plan(spsa_spec(max_updates=20, min_improvement=0.0)))
    tree.setup(driver=d, sensor=s, store=store)
    assert run_until_done(tree, max_ticks=50_000) == Status.SUCCESS
    r = store.results()[0]
    assert r.searches == 1 + 3 * r.updates
    assert r.final_cost < 0.2 * r.initial_cost
