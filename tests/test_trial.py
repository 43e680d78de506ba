"""The leaves of an update's step, tick by tick: propose, move, measure, judge."""

from __future__ import annotations

import numpy as np
import py_trees
import pytest
from fakes import (
    ROLL_JOINTS,
    FakeDriver,
    FakeSensor,
    bb,
    make_measurement,
    roll_model,
    roll_spec,
    start_search,
    tick_statuses,
)
from py_trees.common import Status

from proprio.behaviours.blackboard import Probe
from proprio.behaviours.cost import evaluate
from proprio.behaviours.optimizers.base import TrialState
from proprio.behaviours.optimizers.gradient_descent import central_difference_gradient
from proprio.behaviours.trial import (
    KEY_TRIAL,
    JudgeTrial,
    MeasureTrial,
    MoveToTrial,
    ProposeStep,
    Returning,
    UpdateOver,
)

R, F, S = Status.RUNNING, Status.FAILURE, Status.SUCCESS


def model_cost(spec, q):
    cop, feet = roll_model().outputs(q)
    return evaluate(make_measurement(cop=cop, feet=feet), spec.objective).cost


def searching(spec, driver):
    """A search at q = 0 with its base cost and the 8 central probes of the roll model."""
    state = start_search(driver, spec)
    state.record_base(model_cost(spec, state.base_q), None)
    for j in ROLL_JOINTS:
        for sign in (1, -1):
            q = dict(state.base_q)
            q[j] += sign * spec.perturbation_rad
            c = model_cost(spec, q)
            state.probes.append(
                Probe("probe", j, sign, sign * spec.perturbation_rad, q, c, np.zeros(0), None)
            )
    return state


def set_trial(phase, target, scratch=None):
    trial = TrialState(bb("search"), phase, dict(target), scratch=scratch)
    py_trees.blackboard.Blackboard.set(f"/proprio/{KEY_TRIAL}", trial)
    return trial


def leaf(cls, driver, sensor=None, **kw):
    node = cls(**kw)
    node.setup(**({"driver": driver} | ({"sensor": sensor} if sensor else {})))
    return node


def test_propose_writes_the_gradient_step_and_moves_nothing():
    d = FakeDriver()
    spec = roll_spec(step=0.01, max_step_rad=1.0)
    state = searching(spec, d)
    g = central_difference_gradient(state.probes, ROLL_JOINTS)
    assert tick_statuses(leaf(ProposeStep, d), 3) == [S]
    trial = bb(KEY_TRIAL)
    assert trial.phase == "step" and trial.owns(bb("search"))
    assert trial.target == pytest.approx(dict(zip(ROLL_JOINTS, -0.01 * g, strict=True)))
    assert d.commands == [] and len(bb("search").gradients) == 1


def test_propose_without_the_probes_it_needs_fails_the_tree():
    d = FakeDriver()
    state = searching(roll_spec(), d)
    state.probes = state.probes[:-1]  # RAnkleRoll - is missing
    assert tick_statuses(leaf(ProposeStep, d), 3) == [F]
    assert bb("abort").kind == "internal" and "RAnkleRoll" in bb("abort").reason


def test_the_move_runs_until_the_robot_settled():
    d = FakeDriver(polls_per_move=2)
    searching(roll_spec(), d)
    set_trial("trial", {"LHipRoll": 0.02})
    assert tick_statuses(leaf(MoveToTrial, d), 10) == [R, R, S]
    assert d.commands == [{"LHipRoll": 0.02}] and bb("search").timeouts == []


def test_a_settle_timeout_is_recorded_and_a_fall_fails():
    d = FakeDriver(move_script=[(0, "timeout"), (1, "fallen")])
    searching(roll_spec(), d)
    set_trial("trial", {"LHipRoll": 0.02})
    assert tick_statuses(leaf(MoveToTrial, d), 3) == [S]
    assert bb("search").timeouts[0]["reason"] == "timeout"
    assert tick_statuses(leaf(MoveToTrial, d), 3) == [R, F]
    assert bb("abort").kind == "fallen"


def test_an_interrupted_move_is_cancelled():
    d = FakeDriver(polls_per_move=5)
    searching(roll_spec(), d)
    set_trial("trial", {"LHipRoll": 0.02})
    move = leaf(MoveToTrial, d)
    assert tick_statuses(move, 1) == [R]
    move.stop(Status.INVALID)
    assert d.moves[-1].cancelled


@pytest.mark.parametrize(
    ("phase", "returning", "over"),
    [("trial", F, F), ("return", S, F), ("return_refresh", S, F), ("done", F, S)],
)
def test_the_conditions_read_the_trial_phase(phase, returning, over):
    d = FakeDriver()
    searching(roll_spec(), d)
    set_trial(phase, {})
    assert tick_statuses(Returning(), 1) == [returning]
    assert tick_statuses(UpdateOver(), 1) == [over]


def test_measure_trial_is_one_search():
    d = FakeDriver()
    spec = roll_spec()
    searching(spec, d)
    trial = set_trial("trial", {"LHipRoll": 0.02})
    d.q.update(trial.target)
    rows = []
    measure = MeasureTrial()
    measure.setup(driver=d, sensor=FakeSensor(d, roll_model()), logger=type("L", (), {
        "write": lambda self, row: rows.append(row)})())  # fmt: skip
    assert tick_statuses(measure, 1) == [S]
    trial = bb(KEY_TRIAL)
    assert trial.trials == 1 and bb("search").searches == 1
    moved = {**dict.fromkeys(ROLL_JOINTS, 0.0), "LHipRoll": 0.02}
    assert trial.sample.cost == pytest.approx(model_cost(spec, moved))
    # its log row waits for the verdict, which it then carries
    assert rows == [] and trial.held.row["kind"] == "trial"
    trial.log_judged(accepted=True)
    assert [(r["kind"], r["accepted"]) for r in rows] == [("trial", True)]


def test_taking_a_step_makes_it_the_base_point():
    d = FakeDriver()
    searching(roll_spec(), d)
    set_trial("step", {j: 0.01 for j in ROLL_JOINTS})
    assert tick_statuses(leaf(JudgeTrial, d), 1) == [S]
    state = bb("search")
    assert state.base_q == pytest.approx({j: 0.01 for j in ROLL_JOINTS})
    assert state.updates == 1 and state.probes == [] and bb(KEY_TRIAL).phase == "done"


def test_after_a_return_the_base_cost_is_recorded_again():
    d = FakeDriver()
    state = searching(roll_spec(kind="armijo"), d)
    f0 = state.history[-1]
    set_trial("return", dict(state.base_q))
    assert tick_statuses(leaf(JudgeTrial, d), 1) == [S]
    state = bb("search")
    assert state.history == [f0, f0] and state.updates == 1 and state.armijo_failures == 1


def test_after_a_return_for_fresh_probes_no_update_is_counted():
    d = FakeDriver()
    state = searching(roll_spec(kind="trust_region"), d)
    set_trial("return_refresh", dict(state.base_q))
    assert tick_statuses(leaf(JudgeTrial, d), 1) == [S]
    state = bb("search")
    assert state.updates == 0 and state.probes == [] and len(state.history) == 1
    assert bb(KEY_TRIAL).phase == "done"
