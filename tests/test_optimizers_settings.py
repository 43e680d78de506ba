"""Selecting the optimizers in a task file: schema, plan, validation."""

from __future__ import annotations

from dataclasses import replace

import pytest
from fakes import roll_plan, roll_spec

from proprio.behaviours import PlanBuildError, build_tree
from proprio.drivers.nao_joints import NAO_JOINT_LIMITS
from proprio.sensing.rig import default_rig
from proprio.tasks import load_task, resolve
from proprio.tasks.plan import NoiseSpec, OptimizerSpec

TASK = """\
name: t
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
defaults:
  optimizer: {kind: trust_region, tr_radius: 0.02, noise: {samples: 3}}
sequence:
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, 0.01]
      feet: {left: [0, 0.112, 0], right: [0, 0, 0]}
  - transition:
      name: lm
      base: right
      joints: roll
      cop: [0, 0.01]
      feet: {left: [0, 0.112, 0], right: [0, 0, 0]}
      optimizer: {kind: levenberg_marquardt, jacobian_refresh: 4, noise: {max_repeats: 2}}
  - mirror: {of: a_b, name: e_f, optimizer: {kind: spsa, noise: {enabled: false}}}
"""


def test_optimizers_are_chosen_per_task_and_per_transition(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text(TASK)
    plan = resolve(
        load_task(path),
        measured=None,
        joint_names=tuple(NAO_JOINT_LIMITS),
        joint_limits=NAO_JOINT_LIMITS,
        rig=default_rig(),
    )
    a_b, lm, e_f = (t.optimizer for t in plan.transitions)
    assert (a_b.kind, a_b.tr_radius, a_b.noise) == ("trust_region", 0.02, NoiseSpec(samples=3))
    assert (lm.kind, lm.jacobian_refresh) == ("levenberg_marquardt", 4)
    assert lm.noise == NoiseSpec(samples=3, max_repeats=2)  # merged per field
    assert e_f.kind == "spsa" and e_f.noise_handling is None
    assert a_b.spsa_alpha == pytest.approx(0.602)  # built-in defaults fill the rest
    assert a_b.warm_replay_correct_mm is None  # replays are driven as stored unless asked
    build_tree(plan)
    path.write_text(
        TASK.replace("tr_radius: 0.02,", "tr_radius: 0.02, warm_replay_correct_mm: 12,")
    )
    plan = resolve(
        load_task(path),
        measured=None,
        joint_names=tuple(NAO_JOINT_LIMITS),
        joint_limits=NAO_JOINT_LIMITS,
        rig=default_rig(),
    )
    assert plan.transitions[0].optimizer.warm_replay_correct_mm == 12.0


def test_warm_replay_is_a_setting_with_a_default(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text(
        TASK.replace(
            "- mirror: {of: a_b, name: e_f,",
            "- mirror: {of: a_b, name: e_f, warm: {replay: model},",
        )
    )
    plan = resolve(
        load_task(path),
        measured=None,
        joint_names=tuple(NAO_JOINT_LIMITS),
        joint_limits=NAO_JOINT_LIMITS,
        rig=default_rig(),
    )
    assert [t.warm_start for t in plan.transitions] == ["trajectory", "trajectory", "model"]
    path.write_text(
        TASK.replace("tr_radius: 0.02,", "tr_radius: 0.02}\n  warm: {replay: jump}\n  dummy: {")
    )
    with pytest.raises(Exception, match=r"defaults\.warm\.replay"):
        load_task(path)


def test_unknown_or_bad_settings_are_rejected_at_load(tmp_path):
    for bad in (
        "jacobian_refresh: 0",
        "tr_accept: 1.5",
        "kind: dfols",
        "noise: {k: -1}",
        "warm_replay_correct_mm: -1",
    ):
        path = tmp_path / "bad.yaml"
        path.write_text(TASK.replace("tr_radius: 0.02", bad))
        with pytest.raises(Exception, match="optimizer"):
            load_task(path)


@pytest.mark.parametrize(
    ("optimizer", "match"),
    [
        (OptimizerSpec(kind="levenberg_marquardt", jacobian_refresh=0), "jacobian_refresh"),
        (OptimizerSpec(kind="trust_region", tr_accept=1.0), "trust_region"),
        (OptimizerSpec(kind="spsa", spsa_alpha=0.0), "spsa"),
        (OptimizerSpec(kind="trust_region", noise=NoiseSpec(samples=1)), "noise"),
        (
            OptimizerSpec(kind="gradient_descent", warm_replay_correct_mm=6.0),
            "warm_replay_correct_mm needs a measured model",
        ),
    ],
)
def test_the_builder_rejects_settings_that_cannot_work(optimizer, match):
    with pytest.raises(PlanBuildError, match=match):
        build_tree(roll_plan(replace(roll_spec(), optimizer=optimizer)))
