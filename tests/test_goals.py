"""Goals, judged apart from the stopping rules: what a transition reports as met."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from fakes import FakeDriver, FakeSensor, bb, roll_model, roll_plan, roll_spec
from py_trees.common import Status

from proprio.behaviours import TrajectoryStore, build_tree, run_until_done
from proprio.behaviours.blackboard import TransitionResult
from proprio.behaviours.cost import CostBreakdown
from proprio.behaviours.goals import goal_misses, misses_text
from proprio.tasks.plan import GoalSpec


def breakdown(cop_mm=None, foot_mm=None, load=None) -> CostBreakdown:
    """A breakdown whose CoP is ``cop_mm`` off in y, the left foot ``foot_mm`` off in x,
    and the left shoe's load share ``load`` off its target (None: no such term)."""
    return CostBreakdown(
        cost=0.0,
        residual=np.zeros(0),
        cop_error_m=None if cop_mm is None else np.array([0.0, cop_mm / 1000.0]),
        foot_errors={}
        if foot_mm is None
        else {"left": np.array([foot_mm / 1000.0, 0, 0, 0, 0, 0])},
        load_errors={} if load is None else {"left": load},
    )


def test_within_every_goal_is_met() -> None:
    assert goal_misses(breakdown(4.9, 4.9, 0.04), GoalSpec()) == ()
    assert misses_text(()) == "met"


@pytest.mark.parametrize(
    ("b", "missed"),
    [
        (breakdown(cop_mm=7.4, foot_mm=1.0), ("CoP 7.4 mm > 5",)),
        (breakdown(cop_mm=1.0, foot_mm=8.1), ("foot 8.1 mm > 5",)),
        (breakdown(cop_mm=1.0, load=-0.08), ("left load share off by 0.08 > 0.05",)),
        (breakdown(cop_mm=7.4, foot_mm=8.1), ("CoP 7.4 mm > 5", "foot 8.1 mm > 5")),
    ],
)
def test_each_goal_is_judged_in_its_own_unit(b: CostBreakdown, missed: tuple[str, ...]) -> None:
    assert goal_misses(b, GoalSpec()) == missed


def test_a_term_the_objective_lacks_is_not_judged() -> None:
    assert goal_misses(breakdown(cop_mm=None, foot_mm=2.0), GoalSpec()) == ()


def test_non_finite_errors_and_no_measurement_miss() -> None:
    assert goal_misses(breakdown(cop_mm=float("nan")), GoalSpec()) == ("CoP nan mm > 5",)
    assert goal_misses(None, GoalSpec()) == ("not measured",)


def test_the_task_sets_the_goals() -> None:
    assert goal_misses(breakdown(foot_mm=8.1), GoalSpec(foot_mm=10.0)) == ()
    assert goal_misses(breakdown(foot_mm=2.0), GoalSpec(foot_mm=1.0)) == ("foot 2.0 mm > 1",)


def _run(spec):
    d = FakeDriver(polls_per_move=1)
    tree = build_tree(roll_plan(spec))
    tree.setup(driver=d, sensor=FakeSensor(d, roll_model()), store=TrajectoryStore())
    return run_until_done(tree, max_ticks=20_000)


def test_a_search_that_stops_off_its_goal_reports_a_miss_not_a_success() -> None:
    # rolls cannot move the CoP forward: the search stops normally 10 mm off in x
    spec = roll_spec(cop_target=(0.01, -0.02), min_improvement=1e-4, max_updates=50)
    assert _run(spec) == Status.SUCCESS
    (result,) = bb("results")
    assert result.converged and result.reason == "min_improvement"
    assert not result.met
    assert result.misses == (f"CoP {result.cop_error_mm:.1f} mm > 5",)


def test_a_search_that_reaches_its_goal_is_met_and_a_tighter_goal_is_not() -> None:
    assert _run(roll_spec(cost_threshold=1e-3)) == Status.SUCCESS
    (result,) = bb("results")
    assert result.met and result.misses == () and result.cop_error_mm < 1.0
    tight = dataclasses.replace(roll_spec(cost_threshold=1e-3), goals=GoalSpec(cop_mm=1e-4))
    assert _run(tight) == Status.SUCCESS
    (result,) = bb("results")
    assert not result.met and result.misses[0].startswith("CoP ")


def test_results_keep_met_and_misses_through_json() -> None:
    r = TransitionResult(
        name="a", updates=1, searches=2, initial_cost=1.0, final_cost=0.5,
        converged=True, reason="min_improvement", cop_error_mm=7.4, foot_error_mm=1.0,
        met=False, misses=("CoP 7.4 mm > 5",),
    )  # fmt: skip
    d = r.to_dict()
    assert d["met"] is False and d["misses"] == ["CoP 7.4 mm > 5"]
    assert TransitionResult.from_dict(d) == r


GOALS_TASK = """
name: goals
defaults:
  goals: {foot_mm: 3.0}
sequence:
  - transition:
      name: a_b
      base: right
      joints: [LHipRoll, RHipRoll]
      cop: [0, 0.03]
      goals: {cop_mm: 2.0}
  - transition:
      name: b_a
      base: right
      joints: [LHipRoll, RHipRoll]
      cop: [0, 0.05]
  - mirror: {of: a_b, name: a_b_mirrored}
"""


def test_goals_inherit_field_by_field_and_mirror_with_their_transition(tmp_path) -> None:
    from fakes import resolve_text

    a_b, b_a, mirrored = resolve_text(tmp_path, GOALS_TASK).transitions
    assert a_b.goals == GoalSpec(cop_mm=2.0, foot_mm=3.0, load=0.05)
    assert b_a.goals == GoalSpec(cop_mm=5.0, foot_mm=3.0, load=0.05)
    assert mirrored.goals == a_b.goals
