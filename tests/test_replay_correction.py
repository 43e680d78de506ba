"""The replay correction: a warm start that would replay its source's own corrections."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from fakes import (
    ROLL_JOINTS,
    FakeDriver,
    FakeSensor,
    make_measurement,
    roll_model,
    roll_plan,
    roll_spec,
)
from fakes import feet_objective as objective
from py_trees.common import Status

from proprio.behaviours import TrajectoryStore, build_tree, run_until_done
from proprio.behaviours.cost import evaluate
from proprio.behaviours.optimizers.warm import (
    predicted_goal_errors_mm,
    replay_correction,
    residual_layout,
    transfer_jacobian,
    transfer_residual,
)
from proprio.tasks.mirroring import mirror_posture
from proprio.tasks.optimizers import optimizer_settings
from proprio.tasks.plan import MirrorRule
from proprio.tasks.terms import LoadSpec, mirror_objective

RULE = MirrorRule()


def test_a_motion_transfers_as_the_jacobian_does():
    # J_src y is what a displacement y did to the source; mirrored, the same
    # displacement (mirrored) does transfer_residual of it to the destination
    rng = np.random.default_rng(1)
    src = objective(LoadSpec(targets={"left": 0.0}, weight=100.0))
    dst = mirror_objective(src)
    J = rng.normal(size=(len(residual_layout(src)), 4))
    y = dict(zip(ROLL_JOINTS, rng.normal(size=4), strict=True))
    dst_joints = tuple(mirror_posture(dict.fromkeys(ROLL_JOINTS, 0.0), RULE))
    y_dst = mirror_posture(y, RULE)
    J_dst = transfer_jacobian(J, ROLL_JOINTS, src, dst_joints, dst, mirror=True, rule=RULE)
    moved = transfer_residual(
        J @ np.array([y[j] for j in ROLL_JOINTS]), src, dst, mirror=True, rule=RULE
    )
    np.testing.assert_allclose(moved, J_dst @ np.array([y_dst[j] for j in dst_joints]))
    assert transfer_residual(np.zeros(3), src, dst, mirror=True, rule=RULE) is None


def test_predicted_errors_are_the_reported_ones():
    obj = objective()
    m = make_measurement(
        cop=(0.003, -0.004),
        feet={"left": np.array([0.002, 0.1 - 0.006, 0.0, 0.1, 0.0, 0.0]), "right": np.zeros(6)},
    )
    b = evaluate(m, obj)
    cop_mm, foot_mm = predicted_goal_errors_mm(b.residual, obj)
    assert cop_mm == pytest.approx(b.cop_error_mm) == pytest.approx(5.0)
    assert foot_mm == pytest.approx(b.foot_error_mm)


def linear_case():
    rng = np.random.default_rng(2)
    obj = objective(LoadSpec(targets={"left": 0.0}, weight=100.0))
    J = rng.normal(size=(len(residual_layout(obj)), 4))
    return obj, J


def test_no_correction_for_a_replay_predicted_to_land_near_its_goals():
    obj, J = linear_case()
    r = np.zeros(J.shape[0])
    r[1] = 100.0 * 0.004  # CoP y 4 mm off (sqrt(w) = 100)
    assert replay_correction(J, r, obj, np.full(4, 0.2), limit_mm=6.0, slack_rad=0.03) is None


def test_a_correction_brings_the_goals_back_and_leaves_the_rest():
    obj, J = linear_case()
    layout = residual_layout(obj)
    goal = np.array([t in ("cop", "left", "right") for t, _, _ in layout])
    c_true = np.array([0.05, -0.02, 0.03, 0.01])
    # the load row does not see c_true: the correction can mend the goals alone
    J[~goal] -= np.outer(J[~goal] @ c_true, c_true) / (c_true @ c_true)
    # a replay predicted to end where -c_true would put the goals
    r = np.where(goal, -(J @ c_true), 0.0)
    before = max(predicted_goal_errors_mm(r, obj))
    # the replay moved each joint by -2 c_true: taking half of it back mends the goals
    c = replay_correction(J, r, obj, -2.0 * c_true, limit_mm=0.1, slack_rad=0.0)
    assert c is not None
    assert max(predicted_goal_errors_mm(r + J @ c, obj)) < 0.05 * before
    assert np.abs(J[~goal] @ c).max() < 1e-3 * np.abs(J @ c_true).max()


def test_a_correction_never_moves_a_joint_more_than_its_replay_did_plus_the_slack():
    obj, J = linear_case()
    r = np.zeros(J.shape[0])
    r[1] = 100.0 * 0.05  # 50 mm off: far more than small moves can mend
    displacement = np.array([0.0, 0.01, -0.02, 0.03])
    c = replay_correction(J, r, obj, displacement, limit_mm=6.0, slack_rad=0.005)
    assert c is not None
    assert np.all(np.abs(c) <= np.abs(displacement) + 0.005 + 1e-12)
    # without slack a joint the replay did not move stays where the replay puts it
    c0 = replay_correction(J, r, obj, displacement, limit_mm=6.0, slack_rad=0.0)
    assert c0 is not None and c0[0] == 0.0
    assert replay_correction(J, r, obj, np.zeros(4), limit_mm=6.0, slack_rad=0.0) is None


class RowLog:
    def __init__(self):
        self.rows = []

    def write(self, row):
        self.rows.append(dict(row))


@pytest.mark.parametrize(("correct_mm", "lands_near"), [(None, False), (2.0, True)])
def test_a_repetition_lands_near_its_goal_only_when_corrected(correct_mm, lands_near):
    # a->b starts from a stance that puts the CoP 10 mm to the left (y +10 mm)
    # and takes it to -10 mm: its motion is the step *and* a correction.
    # b->c brings the CoP to 0; a->b@2 replays a->b relatively from there: as
    # stored it lands at -20 mm, 10 mm off its goal; corrected (the replay
    # predicted 10 mm off) half of it is taken back and it lands on the goal
    opt = optimizer_settings(kind="trust_region", replay_correct_mm=correct_mm)
    first = replace(roll_spec("a->b", cop_target=(0.0, -0.01)), optimizer=opt)
    centre = replace(roll_spec("b->c", cop_target=(0.0, 0.0)), optimizer=opt)
    again = replace(roll_spec("a->b@2", cop_target=(0.0, -0.01), start_from="a->b"), optimizer=opt)
    d = FakeDriver(polls_per_move=1)
    log, store = RowLog(), TrajectoryStore()
    plan = roll_plan(first, centre, again, start_posture={"LHipRoll": 0.1, "RHipRoll": 0.1})
    tree = build_tree(plan)
    tree.setup(driver=d, sensor=FakeSensor(d, roll_model()), store=store, logger=log)
    assert run_until_done(tree, max_ticks=50_000) == Status.SUCCESS
    first_row = next(r for r in log.rows if r["transition"] == "a->b")
    assert first_row["cop_error_mm"] == pytest.approx(20.0, abs=1.0)
    start = next(r for r in log.rows if r["transition"] == "a->b@2" and r["kind"] == "base")
    assert (start["cop_error_mm"] < 1.0) is lands_near
    predicted = store.get("a->b@2").result.replay_predicted_mm
    if lands_near:  # the result says what the plain replay was predicted to do
        assert predicted == pytest.approx(10.0, abs=1.5)
    else:
        assert start["cop_error_mm"] == pytest.approx(10.0, abs=1.5)
        assert predicted is None
