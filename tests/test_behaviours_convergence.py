"""CheckConvergence: each stopping rule, their order, and what the leaf records."""

from __future__ import annotations

import pytest
from fakes import FakeDriver, bb, roll_spec, start_search
from py_trees.common import Status

from proprio.behaviours.convergence import CheckConvergence, convergence_reason
from proprio.tasks.plan import ConvergenceSpec

SPEC = ConvergenceSpec(cost_threshold=0.01, min_improvement=1e-3, max_updates=5)


@pytest.mark.parametrize(
    "history, updates, reason",
    [
        ([1.0], 0, None),
        ([1.0, 0.5], 1, None),
        ([1.0, 0.009], 1, "cost_threshold"),
        ([0.009], 0, "cost_threshold"),  # already there before any update
        ([1.0, 0.5, 0.4995], 2, "min_improvement"),
        ([1.0, 0.5, 0.5005], 2, "min_improvement"),  # a tiny increase also stalls
        ([1.0, 0.8, 0.6, 0.4, 0.2, 0.1], 5, "max_updates"),
        ([0.02, 0.0095], 5, "cost_threshold"),  # threshold wins over the budget
        ([0.5, 0.5], 5, "min_improvement"),  # stall wins over the budget
    ],
)
def test_rules(history, updates, reason):
    assert convergence_reason(history, updates, SPEC) == reason


def test_a_recheck_defers_only_the_improvement_rule():
    stalled = [1.0, 0.5, 0.4995]
    assert convergence_reason(stalled, 2, SPEC, recheck=True) is None
    assert convergence_reason([1.0, 0.009], 1, SPEC, recheck=True) == "cost_threshold"
    assert convergence_reason([0.5, 0.5], 5, SPEC, recheck=True) == "max_updates"


def test_the_relative_improvement_rule_ends_a_search_stuck_far_from_its_goal():
    # at 3x the load-cell noise a search stuck at f ~ 12 moved by 0.01-0.1 per
    # update: the absolute rule never fired and it ran to max_updates
    rel = ConvergenceSpec(
        cost_threshold=0.01, min_improvement=1e-3, max_updates=5, min_relative_improvement=0.002
    )
    stuck = [12.3, 12.28]
    assert convergence_reason(stuck, 1, SPEC) is None
    assert convergence_reason(stuck, 1, rel) == "min_improvement"
    # far off and still gaining more than the fraction: it goes on
    assert convergence_reason([12.3, 12.2], 1, rel) is None
    # near the goal the absolute threshold is the larger one, as without the rule
    assert convergence_reason([0.1, 0.0995], 1, rel) == "min_improvement"
    assert convergence_reason([0.1, 0.0985], 1, rel) is None
    assert convergence_reason(stuck, 1, rel, recheck=True) is None


def test_zero_update_budget_stops_at_once():
    assert convergence_reason([1.0], 0, ConvergenceSpec(0.0, 0.0, 0)) == "max_updates"


def check(history, updates, spec):
    d = FakeDriver()
    state = start_search(d, spec)
    state.history, state.updates = list(history), updates
    leaf = CheckConvergence()
    leaf.tick_once()
    return leaf.status, bb("search")


def test_leaf_fails_while_no_rule_holds():
    status, state = check([1.0, 0.5], 1, roll_spec(cost_threshold=0.01))
    assert status == Status.FAILURE and state.reason is None and not state.converged


@pytest.mark.parametrize(
    "history, updates, reason, converged",
    [
        ([1.0, 0.0005], 1, "cost_threshold", True),
        ([1.0, 0.5, 0.5], 2, "min_improvement", True),
        ([1.0, 0.9, 0.8], 2, "max_updates", False),
    ],
)
def test_leaf_records_reason_and_converged(history, updates, reason, converged):
    spec = roll_spec(cost_threshold=1e-3, min_improvement=1e-6, max_updates=2)
    status, state = check(history, updates, spec)
    assert status == Status.SUCCESS
    assert (state.reason, state.converged) == (reason, converged)
