"""Retries, on_miss and guards in task files: what resolves, and what is refused where."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from proprio.cli import main
from proprio.drivers.nao_joints import NAO_JOINT_LIMITS
from proprio.runner import plan_for_display
from proprio.sensing.rig import default_rig
from proprio.tasks import TaskError, validate_file
from proprio.tasks.plan import GuardSpec

HEAD = """\
name: retries
joint_groups:
  roll: [LHipRoll, LAnkleRoll, RHipRoll, RAnkleRoll]
"""

A_B = """\
  - transition:
      name: a_b
      base: right
      joints: roll
      cop: [0, 0.015]
      feet: {left: [0, 0.112, 0], right: [0, 0, 0]}
"""


def plan(tmp_path: Path, text: str):
    path = tmp_path / "task.yaml"
    path.write_text(text)
    return validate_file(
        path,
        joint_names=tuple(NAO_JOINT_LIMITS),
        joint_limits=NAO_JOINT_LIMITS,
        rig=default_rig(),
    )


def refused(tmp_path: Path, text: str) -> TaskError:
    with pytest.raises(TaskError) as info:
        plan(tmp_path, text)
    return info.value


def line_of(tmp_path: Path, marker: str) -> int:
    lines = (tmp_path / "task.yaml").read_text().splitlines()
    return next(i for i, line in enumerate(lines, start=1) if marker in line)


# --- what resolves ---------------------------------------------------------------


def test_the_walk_declares_its_retries_per_profile_and_stops_on_a_miss():
    t = {x.name: x for x in plan_for_display("walk").transitions}
    labels = {name: [r.label for r in t[name].retries] for name in ("a_b", "b_unload", "b_d")}
    assert labels == {
        "a_b": ["the ankle rolls apart", "the CoP first"],
        "b_unload": ["search on from here", "in smaller probes"],
        "b_d": ["search on from here", "again from the entry"],
    }
    assert all(x.on_miss == "stop" and x.attempts == 3 for x in t.values())
    apart, cop_first = t["a_b"].retries
    assert apart.joints == ("LHipRoll", "LAnkleRoll")
    assert apart.coupled == (("RHipRoll", "LHipRoll", 1.0), ("RAnkleRoll", "LAnkleRoll", 1.0))
    assert dict(cop_first.weights) == {"cop": (1.0e5, 1.0e5)} and cop_first.restart == "here"
    assert cop_first.joints is None and cop_first.coupled is None
    smaller = t["unload_left"].retries[1]  # the mirror takes them over
    assert (smaller.perturbation_rad, smaller.max_step_rad) == (0.005, 0.015)
    assert t["left_forward"].retries[1].restart == "entry"
    # the weight shifts (and the closing centre step, a shift profile) reject a trial
    # that slips the free foot; nothing else is guarded
    shifts = {"a_b", "onto_left", "onto_right", "close_onto_left", "close_centre"}
    shifts |= {f"{n}@2" for n in shifts}
    for name, x in t.items():
        want = GuardSpec(free_slip_max_mm=2.0) if name in shifts else GuardSpec()
        assert x.guards == want and x.max_entry_error_mm is None, name


def test_a_retry_keeps_the_targets_and_searches_cold(tmp_path):
    p = plan(
        tmp_path,
        HEAD
        + textwrap.dedent(
            """\
        defaults:
          convergence: {max_updates: 20}
          warm_convergence: {max_updates: 3}
          retries:
            - {label: the CoP first, weights: {cop: [1.0e5, 1.0e5]}, max_updates: 7}
            - {label: fewer joints, restart: entry, joints: [LHipRoll], perturbation_rad: 0.004}
        sequence:
          - transition:
              name: a_b
              base: right
              joints: [LHipRoll]
              coupled: {RHipRoll: {joint: LHipRoll, ratio: 1}}
              cop: [0, 0.015]
          - mirror: {of: a_b, name: b_a}
        """
        ),
    )
    a_b, b_a = p.transitions
    first, second = a_b.retries
    assert first.convergence.max_updates == 7 and second.convergence.max_updates == 20
    searched = first.apply(a_b)
    assert searched.objective.cop.target_m == a_b.objective.cop.target_m
    assert searched.objective.cop.weight == (1.0e5, 1.0e5) != a_b.objective.cop.weight
    assert searched.goals == a_b.goals and searched.start_from is None
    # the mirror is warm-started (warm_convergence), its retries search cold
    assert b_a.convergence.max_updates == 3
    assert b_a.retries[0].apply(b_a).convergence.max_updates == 7
    assert b_a.retries[1].joints == ("RHipRoll",)  # mirrored with the transition
    assert second.apply(a_b).perturbation_rad == 0.004


def test_attempts_caps_the_retries_and_on_miss_and_guards_inherit(tmp_path):
    p = plan(
        tmp_path,
        HEAD
        + textwrap.dedent(
            """\
        defaults:
          on_miss: continue
          guards: {free_load_max: 0.2}
          optimizer: {kind: trust_region}
          retries: [{label: one}, {label: two}]
        profiles:
          slide:
            attempts: 2
            max_entry_error_mm: 8
            guards: {start_free_load_max: 0.1}
        sequence:
        """
        )
        + A_B
        + "      profile: slide\n"
        + A_B.replace("a_b", "b_c")
        + "      retries: []\n",
    )
    a_b, b_c = p.transitions
    assert [r.label for r in a_b.retries] == ["one"] and a_b.attempts == 2
    assert a_b.guards == GuardSpec(start_free_load_max=0.1, free_load_max=0.2)
    assert a_b.max_entry_error_mm == 8.0 and a_b.on_miss == "continue"
    assert b_c.retries == () and b_c.attempts == 1


# --- what is refused -------------------------------------------------------------


@pytest.mark.parametrize(
    ("retry", "key"),
    [
        ("{label: x, goals: {cop_mm: 10}}", "goals"),
        ("{label: x, cop: [0, 0]}", "cop"),
        ("{label: x, warm: {replay: final}}", "warm"),
        ("{label: x, on_miss: continue}", "on_miss"),
    ],
)
def test_a_retry_cannot_change_the_goals_the_targets_or_what_a_miss_does(tmp_path, retry, key):
    error = refused(
        tmp_path, HEAD + f"defaults:\n  retries:\n    - {retry}   # here\nsequence:\n" + A_B
    )
    assert error.path == f"defaults.retries[0].{key}"
    assert error.line == line_of(tmp_path, "# here")
    assert f"cannot set {key!r}" in error.problem


def test_at_least_one_attempt_and_no_more_than_the_retries_give(tmp_path):
    error = refused(tmp_path, HEAD + "defaults:\n  attempts: 0\nsequence:\n" + A_B)
    assert error.path == "defaults.attempts" and error.value == 0
    assert "at least one attempt" in error.problem
    error = refused(
        tmp_path, HEAD + "sequence:\n" + A_B + "      attempts: 3\n      retries: [{label: x}]\n"
    )
    assert error.path == "sequence[0].transition.attempts" and error.value == 3
    assert "2 retries" in error.problem and "declares 1 retry" in error.problem


@pytest.mark.parametrize("value", [1.5, -0.1])
def test_a_load_share_guard_is_a_fraction(tmp_path, value):
    error = refused(
        tmp_path, HEAD + f"defaults:\n  guards: {{start_free_load_max: {value}}}\nsequence:\n" + A_B
    )
    assert error.path == "defaults.guards.start_free_load_max" and error.value == value
    assert "in [0, 1]" in error.problem


def test_an_unknown_joint_in_a_retry_is_refused_where_it_is_written(tmp_path):
    error = refused(
        tmp_path,
        HEAD
        + "profiles:\n  p:\n    retries:\n      - {label: x, joints: [LHipRol]}   # here\n"
        + "sequence:\n"
        + A_B,
    )
    assert error.path == "profiles.p.retries[0].joints[0]" and error.value == "LHipRol"
    assert error.line == line_of(tmp_path, "# here") and "did you mean 'LHipRoll'" in error.problem
    error = refused(
        tmp_path, HEAD + "sequence:\n" + A_B + "      retries: [{label: x, joints: nope}]\n"
    )
    assert error.path == "sequence[0].transition.retries[0].joints" and error.value == "nope"


def test_a_retry_keeps_every_coupled_leader_searched(tmp_path):
    error = refused(
        tmp_path,
        HEAD
        + textwrap.dedent(
            """\
        sequence:
          - transition:
              name: a_b
              base: right
              joints: [LHipRoll, LAnklePitch]
              coupled: {RHipRoll: {joint: LHipRoll, ratio: 1}}
              cop: [0, 0.015]
              retries: [{label: pitch only, joints: [LAnklePitch]}]
        """
        ),
    )
    assert error.path == "sequence[0].transition.retries[0].joints"
    assert "'RHipRoll' follows 'LHipRoll'" in error.problem


ANKLES_APART = """\
sequence:
  - transition:
      name: a_b
      base: right
      joints: [LHipRoll]
      coupled:
        LAnkleRoll: {joint: LHipRoll, ratio: -1}
        RHipRoll: {joint: LHipRoll, ratio: 1}
        RAnkleRoll: {joint: LHipRoll, ratio: -1}
      cop: [0, 0.015]
      optimizer: {kind: trust_region}
      retries:
        - label: the ankles apart
          joints: [LHipRoll, LAnkleRoll]
          coupled:
            RHipRoll: {joint: LHipRoll, ratio: 1}
            RAnkleRoll: {joint: LAnkleRoll, ratio: RATIO}   # here
  - mirror: {of: a_b, name: a_b_left}
"""


def test_a_retry_may_search_with_its_own_couplings_and_a_mirror_mirrors_them(tmp_path):
    t = {x.name: x for x in plan(tmp_path, HEAD + ANKLES_APART.replace("RATIO", "1")).transitions}
    (retry,) = t["a_b"].retries
    assert retry.coupled == (("RHipRoll", "LHipRoll", 1.0), ("RAnkleRoll", "LAnkleRoll", 1.0))
    searched = retry.apply(t["a_b"])
    assert searched.joints == ("LHipRoll", "LAnkleRoll") and searched.coupled == retry.coupled
    # the first attempt keeps the transition's couplings
    assert ("LAnkleRoll", "LHipRoll", -1.0) in t["a_b"].coupled
    (mirrored,) = t["a_b_left"].retries
    assert mirrored.joints == ("RHipRoll", "RAnkleRoll")
    # both joints of each pair are roll joints, negated alike: the ratios keep their signs
    assert mirrored.coupled == (("LHipRoll", "RHipRoll", 1.0), ("LAnkleRoll", "RAnkleRoll", 1.0))


def test_a_retry_without_couplings_keeps_the_transitions(tmp_path):
    text = HEAD + ANKLES_APART.replace("RATIO", "1")
    text = text.replace(
        """          joints: [LHipRoll, LAnkleRoll]
          coupled:
            RHipRoll: {joint: LHipRoll, ratio: 1}
            RAnkleRoll: {joint: LAnkleRoll, ratio: 1}   # here
""",
        "",
    )
    (retry,) = {x.name: x for x in plan(tmp_path, text).transitions}["a_b"].retries
    assert retry.coupled is None
    t = {x.name: x for x in plan(tmp_path, text).transitions}["a_b"]
    assert retry.apply(t).coupled == t.coupled


def test_a_retrys_couplings_are_refused_where_they_are_written(tmp_path):
    # a ratio whose probe would move the follower more than the step bound
    error = refused(tmp_path, HEAD + ANKLES_APART.replace("RATIO", "50"))
    assert error.path == "sequence[0].transition.retries[0].coupled.RAnkleRoll.ratio"
    assert error.value == 50 and "max_step_rad" in error.problem
    assert error.line == line_of(tmp_path, "# here")
    # a follower the retry searches
    text = HEAD + ANKLES_APART.replace("RATIO", "1").replace(
        "joints: [LHipRoll, LAnkleRoll]", "joints: [LHipRoll, LAnkleRoll, RAnkleRoll]"
    )
    error = refused(tmp_path, text)
    assert error.path == "sequence[0].transition.retries[0].coupled.RAnkleRoll"
    assert "searched in this transition" in error.problem
    # a leader the retry does not search
    text = HEAD + ANKLES_APART.replace("RATIO", "1").replace(
        "joints: [LHipRoll, LAnkleRoll]", "joints: [LHipRoll]"
    )
    error = refused(tmp_path, text)
    assert error.path == "sequence[0].transition.retries[0].coupled.RAnkleRoll.joint"
    assert error.value == "LAnkleRoll" and "must follow one of the searched joints" in error.problem


def test_settings_a_kind_lacks_are_refused(tmp_path):
    error = refused(
        tmp_path, HEAD + "sequence:\n" + A_B + "      retries: [{label: x, probes: central}]\n"
    )
    assert error.path == "sequence[0].transition.retries[0].probes"
    assert "'gradient_descent' does not have" in error.problem
    error = refused(tmp_path, HEAD + "sequence:\n" + A_B + "      guards: {free_load_max: 0.2}\n")
    assert error.path == "sequence[0].transition.guards" and "trust_region" in error.problem


def test_proprio_validate_refuses_a_bad_retry_with_file_line_and_value(tmp_path, capsys):
    path = tmp_path / "task.yaml"
    path.write_text(
        HEAD
        + "defaults:\n  retries:\n    - {label: x, goals: {cop_mm: 10}}\n"
        + "sequence:\n"
        + A_B
    )
    assert main(["validate", str(path)]) == 2
    (out,) = capsys.readouterr().out.splitlines()
    assert out.startswith(f"FAIL {path}:6: defaults.retries[0].goals: a retry searches again")
    assert out.endswith("(value: {'cop_mm': 10})")
